"""Observations ready for an estimator: epochs x sensors, with a validity mask.

One :class:`ObservationSet` serves a single set of files and a Monte Carlo batch alike:
measurement arrays may carry leading run axes, while epochs and sensor positions are
shared. A sensor with nothing at an epoch is masked (``valid`` False), which the filters
treat exactly as an absent measurement.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from kiseki.frames import EarthRotation
from kiseki.sensors import Sensor

#: The per-point flag that leaves a measurement out of the estimate.
EXCLUDE_FLAG = "exclude"

@dataclass(frozen=True)
class ObservationSet:
    """Angle measurements on a common epoch grid.

    Attributes
    ----------
    earth:
        Earth rotation over the arc; its reference epoch is the origin of ``t_s``.
    sensors:
        The ``S`` sensors, in column order.
    t_s:
        Increasing epochs ``(K,)``, SI seconds from ``earth.time_frame.reference``.
    site_m:
        GCRS sensor positions ``(K, S, 3)``.
    radec_rad:
        Measured topocentric ``[alpha, delta]`` ``(..., K, S, 2)``.
    sigma_rad:
        Isotropic 1-sigma noise ``(..., K, S)``.
    valid:
        Which entries hold a measurement ``(..., K, S)``.
    site_velocity_m_s:
        GCRS sensor velocities ``(K, S, 3)`` where known (for light-time and aberration
        corrections).
    """

    earth: EarthRotation
    sensors: tuple[Sensor, ...]
    t_s: np.ndarray
    site_m: np.ndarray
    radec_rad: np.ndarray
    sigma_rad: np.ndarray
    valid: np.ndarray
    site_velocity_m_s: np.ndarray | None = None

    @property
    def batch_shape(self) -> tuple[int, ...]:
        return self.radec_rad.shape[:-3]

    @property
    def count(self) -> int:
        """Number of valid measurements (pairs of angles) per run."""
        return int(np.count_nonzero(self.valid)) // max(1, int(np.prod(self.batch_shape)))

    def take_sensors(self, indices) -> ObservationSet:
        """The same observations restricted to some sensors (by column index)."""
        idx = list(indices)
        return ObservationSet(
            self.earth,
            tuple(self.sensors[i] for i in idx),
            self.t_s,
            self.site_m[:, idx],
            self.radec_rad[..., idx, :],
            self.sigma_rad[..., idx],
            self.valid[..., idx],
            None if self.site_velocity_m_s is None else self.site_velocity_m_s[:, idx],
        )

    def take_epochs(self, mask_or_index) -> ObservationSet:
        """The observations at some epochs."""
        sel = np.asarray(mask_or_index)
        return ObservationSet(
            self.earth,
            self.sensors,
            self.t_s[sel],
            self.site_m[sel],
            self.radec_rad[..., sel, :, :],
            self.sigma_rad[..., sel, :],
            self.valid[..., sel, :],
            None if self.site_velocity_m_s is None else self.site_velocity_m_s[sel],
        )


@dataclass(frozen=True)
class AngleSeries:
    """One sensor's angle measurements from one file: the type every reader produces.

    Attributes
    ----------
    sensor_id:
        The camera (TDM ``PARTICIPANT_1``, ECSV ``telescope`` / ``camera_id``, JSON
        ``sensor``).
    kind:
        ``"RADEC"`` (topocentric, GCRS/ICRF axes unless ``frame`` says EME2000) or
        ``"AZEL"`` (azimuth east of north, elevation).
    epochs:
        Measurement epochs (astropy Time, any scale).
    angle_1_deg, angle_2_deg:
        RA and Dec, or azimuth and elevation, degrees ``(N,)``.
    sigma_arcsec:
        Per-point isotropic 1-sigma ``(N,)``, or ``None`` to use the sensor's.
    rows:
        Line or row numbers in the file ``(N,)``, for messages.
    source:
        The file.
    frame:
        For RADEC: ``"GCRS"`` (ICRF/GCRF axes) or ``"EME2000"``.
    sensor:
        The sensor itself when the file carries its station (ECSV), else ``None``.
    refracted:
        For AZEL: elevations are apparent (include refraction) and are corrected.
    flags:
        Per-point text flags ``(N,)`` from the file (ECSV ``flag`` column, JSON ``flag``),
        or ``None``. A point flagged ``exclude`` (any case) is left out of the estimate
        and counted per sensor; other flags are carried along.
    id_field:
        The field that names the sensor in the file (``PARTICIPANT_1``, ``telescope``,
        ``sensor``), for messages.
    magnitude:
        The light curve ``(N,)`` where the file has one (GFE ``mag`` or ``FLUX_AUTO``,
        named by ``magnitude_label``; blank cells NaN), else ``None``.
    magnitude_label:
        What ``magnitude`` is: ``"mag"`` (apparent magnitude in the file's photometric
        band) or a network's own measure such as FRIPON's ``"FLUX_AUTO"``.
    magnitude_sigma:
        1-sigma of ``magnitude`` ``(N,)`` (GFE ``err_minus_mag`` / ``err_plus_mag``), or
        ``None``.
    metadata:
        The file's table meta (station, camera, ``isodate_calib``, ``exposure_time``, ...)
        as read, or ``None``. Informative: nothing in the estimate reads it.
    """

    sensor_id: str
    kind: str
    epochs: object
    angle_1_deg: np.ndarray
    angle_2_deg: np.ndarray
    sigma_arcsec: np.ndarray | None
    rows: np.ndarray
    source: str
    frame: str = "GCRS"
    sensor: Sensor | None = None
    refracted: bool = False
    flags: np.ndarray | None = None
    id_field: str = "PARTICIPANT_1"  # where the file names the sensor, for messages
    magnitude: np.ndarray | None = None
    magnitude_label: str | None = None
    magnitude_sigma: np.ndarray | None = None
    metadata: dict | None = field(default=None, compare=False)

    def take(self, keep: np.ndarray) -> AngleSeries:
        """The points where ``keep`` is true."""
        from dataclasses import replace

        return replace(self, epochs=self.epochs[keep], angle_1_deg=self.angle_1_deg[keep],
                       angle_2_deg=self.angle_2_deg[keep],
                       sigma_arcsec=None if self.sigma_arcsec is None
                       else self.sigma_arcsec[keep], rows=self.rows[keep],
                       flags=None if self.flags is None else self.flags[keep],
                       magnitude=None if self.magnitude is None else self.magnitude[keep],
                       magnitude_sigma=None if self.magnitude_sigma is None
                       else self.magnitude_sigma[keep])

    def excluded(self) -> np.ndarray:
        """Boolean ``(N,)``: the points the file flags ``exclude``."""
        if self.flags is None:
            return np.zeros(len(self.rows), dtype=bool)
        return np.char.lower(np.char.strip(self.flags.astype(str))) == EXCLUDE_FLAG
