"""Sensors: where each camera is, as GCRS position and velocity at the measurement epochs.

A :class:`Sensor` sits on a platform. A ground site is a still platform (fixed WGS84
coordinates); an aircraft is a :class:`Track` of logged positions. Everything downstream asks
a sensor only for :meth:`Sensor.states_gcrs` (or :meth:`Sensor.positions_gcrs`) and, for the
local horizon, :meth:`Sensor.geodetic_at`: one sensor model, not two.

Tracks are interpolated in the Earth-fixed frame (ITRS), where an aircraft moves smoothly:
with logged velocities, a cubic Hermite spline (position and velocity continuous, exact at
the log points); without, a not-a-knot cubic spline of position whose derivative gives the
velocity. ``tests/test_sensors.py`` measures the error on a turning 230 m/s flight logged
at 0.5 Hz.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from astropy.time import Time

from kiseki import _offline  # noqa: F401  (astropy offline before it is used)
from kiseki.epochs import TimeFrame
from kiseki.errors import InputError
from kiseki.frames import EarthRotation, enu_basis, geodetic_to_itrs, itrs_to_geodetic

#: Measurement epochs may lie this far outside a track's span (s).
TRACK_TOLERANCE_S = 1e-6


@dataclass(frozen=True)
class Track:
    """Logged platform positions: epochs ``(N,)``, ITRS positions ``(N, 3)`` (m) and, where
    known, ITRS velocities ``(N, 3)`` (m/s, Earth-fixed)."""

    epochs: Time
    r_itrs_m: np.ndarray
    v_itrs_m_s: np.ndarray | None = None
    source: str = "track"

    def __post_init__(self) -> None:
        n = len(self.epochs)
        if n < 4:
            raise InputError(f"a track needs at least 4 points, got {n}", source=self.source)
        dt = np.diff((self.epochs - self.epochs[0]).to_value("s"))
        bad = np.flatnonzero(dt <= 0)
        if bad.size:
            raise InputError(
                f"track times must increase: point {bad[0] + 2} ({self.epochs[bad[0] + 1].isot})"
                f" is not after point {bad[0] + 1}", source=self.source)

    @classmethod
    def from_geodetic(cls, epochs: Time, latitude_deg, longitude_deg, height_m,
                      source: str = "track") -> Track:
        r = geodetic_to_itrs(np.radians(latitude_deg), np.radians(longitude_deg), height_m)
        return cls(epochs, r, None, source)

    def interpolator(self, time_frame: TimeFrame):
        """``t_s -> (r_itrs (K, 3), v_itrs (K, 3))`` on the reference epoch of ``time_frame``."""
        # scipy.interpolate costs 0.3 s to import; only moving platforms need it
        from scipy.interpolate import CubicHermiteSpline, CubicSpline

        t = time_frame.from_time(self.epochs)
        if self.v_itrs_m_s is not None:
            spline = CubicHermiteSpline(t, self.r_itrs_m, self.v_itrs_m_s, axis=0)
        else:
            spline = CubicSpline(t, self.r_itrs_m, axis=0, bc_type="not-a-knot")
        deriv = spline.derivative()

        def at(t_s):
            ts = np.asarray(t_s, dtype=float)
            outside = (ts < t[0] - TRACK_TOLERANCE_S) | (ts > t[-1] + TRACK_TOLERANCE_S)
            if np.any(outside):
                first = time_frame.utc_strings(ts[outside][0])[0]
                raise InputError(
                    f"the track ({self.epochs[0].utc.isot} to {self.epochs[-1].utc.isot} UTC) "
                    f"does not cover the measurement at {first} UTC", source=self.source)
            return spline(ts), deriv(ts)

        return at


@dataclass(frozen=True)
class Sensor:
    """A camera on a still site or on a moving platform.

    Attributes
    ----------
    id:
        Identifier (CCSDS TDM ``PARTICIPANT_1``).
    latitude_deg, longitude_deg, height_m:
        WGS84 geodetic position of a still site (height above the ellipsoid); for a moving
        platform, its first logged position (informative only).
    sigma_arcsec:
        1-sigma isotropic angular noise of one measurement.
    track:
        The platform's logged track, or ``None`` for a still site.
    """

    id: str
    latitude_deg: float
    longitude_deg: float
    height_m: float
    sigma_arcsec: float
    track: Track | None = field(default=None, compare=False)

    @property
    def latitude_rad(self) -> float:
        return float(np.radians(self.latitude_deg))

    @property
    def longitude_rad(self) -> float:
        return float(np.radians(self.longitude_deg))

    @property
    def sigma_rad(self) -> float:
        return float(np.radians(self.sigma_arcsec / 3600.0))

    @property
    def moving(self) -> bool:
        return self.track is not None

    def itrs_states(self, earth: EarthRotation, t_s) -> tuple[np.ndarray, np.ndarray]:
        """Earth-fixed position and velocity ``(K, 3)`` at ``t_s`` ``(K,)``."""
        ts = np.atleast_1d(np.asarray(t_s, dtype=float))
        if self.track is None:
            r = geodetic_to_itrs(self.latitude_rad, self.longitude_rad, self.height_m)
            return np.broadcast_to(r, ts.shape + (3,)).copy(), np.zeros(ts.shape + (3,))
        return self.track.interpolator(earth.time_frame)(ts)

    def states_gcrs(self, earth: EarthRotation, t_s) -> tuple[np.ndarray, np.ndarray]:
        """GCRS position (m) and velocity (m/s) ``(K, 3)``: ``v = R v_itrs + omega x r``."""
        ts = np.atleast_1d(np.asarray(t_s, dtype=float))
        r_itrs, v_itrs = self.itrs_states(earth, ts)
        m = earth.itrs_to_gcrs(ts)
        r = np.einsum("...ij,...j->...i", m, r_itrs)
        v = np.einsum("...ij,...j->...i", m, v_itrs) + np.cross(earth.omega_gcrs_rad_s, r)
        return r, v

    def positions_gcrs(self, earth: EarthRotation, t_s) -> np.ndarray:
        """GCRS positions (m) at times ``t_s`` ``(K,)``: shape ``(K, 3)``."""
        return self.states_gcrs(earth, t_s)[0]

    def enu_axes_gcrs(self, earth: EarthRotation, t_s) -> np.ndarray:
        """The platform's local east, north, up unit vectors in GCRS axes ``(K, 3, 3)``
        (rows), from the WGS84 geodetic frame at ``t_s``."""
        ts = np.atleast_1d(np.asarray(t_s, dtype=float))
        lat, lon = self.geodetic_at(earth, ts)
        return enu_basis(lat, lon) @ earth.gcrs_to_itrs(ts)

    def geodetic_at(self, earth: EarthRotation, t_s) -> tuple[np.ndarray, np.ndarray]:
        """WGS84 latitude and longitude (rad) ``(K,)`` of the platform at ``t_s``."""
        ts = np.atleast_1d(np.asarray(t_s, dtype=float))
        if self.track is None:
            return (np.full(ts.shape, self.latitude_rad), np.full(ts.shape, self.longitude_rad))
        lat, lon, _ = itrs_to_geodetic(self.itrs_states(earth, ts)[0])
        return lat, lon


def geodetic_of_track(track: Track) -> tuple[float, float, float]:
    """WGS84 latitude, longitude (deg) and height (m) of a track's first point."""
    lat, lon, h = itrs_to_geodetic(track.r_itrs_m[0])
    return float(np.degrees(lat)), float(np.degrees(lon)), float(h)


def require_known_sensor(sensor_id: str, sensors, source: str, line: int | None = None,
                         field: str = "PARTICIPANT_1") -> int:
    """Column index of ``sensor_id``; an unknown id is an :class:`InputError`."""
    for i, s in enumerate(sensors):
        if s.id == sensor_id:
            return i
    known = ", ".join(s.id for s in sensors) or "none"
    raise InputError(f"unknown sensor id '{sensor_id}' (known sensors: {known}; give its "
                     "station in a sensors file, --sensors FILE)",
                     source=source, line=line, field=field)
