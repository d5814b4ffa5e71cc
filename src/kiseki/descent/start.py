"""Where a descent starts: a Gaussian over start parameters and their map to ITRS states.

Two parameterisations share one interface (``epoch``, ``mean (6,)``, ``covariance (6, 6)``,
``to_itrs(params (..., 6)) -> (..., 6)``, ``description``):

* :class:`CartesianStart`: position and velocity in ITRS (m, m/s), built from GCRS with
  :meth:`CartesianStart.from_gcrs` (``v_itrs = R (v - w x r)``, the covariance mapped by the
  same linear map);
* :class:`EndPoint`: the end of the luminous flight as DFN's darkflight writes it: latitude,
  longitude (deg, WGS84), height (m), speed (m/s, Earth-fixed), zenith angle of the path and
  azimuth of motion (deg east of north), each with an independent 1-sigma.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from astropy.time import Time, TimeDelta

from kiseki import _offline  # noqa: F401  (astropy offline before it is used)
from kiseki.errors import InputError
from kiseki.frames import EarthRotation, enu_basis, geodetic_to_itrs


def check_covariance(covariance: np.ndarray, size: int, source: str | None = None,
                     name: str = "covariance") -> np.ndarray:
    """A symmetric positive semi-definite ``(size, size)`` matrix, or :class:`InputError`."""
    c = np.asarray(covariance, dtype=float)
    if c.shape != (size, size) or not np.all(np.isfinite(c)):
        raise InputError(f"expected a finite {size}x{size} matrix, got shape {c.shape}",
                         source=source, field=name)
    if not np.allclose(c, c.T, rtol=1e-9, atol=1e-12 * np.max(np.abs(c)) + 1e-300):
        raise InputError("the covariance is not symmetric", source=source, field=name)
    w = np.linalg.eigvalsh(0.5 * (c + c.T))
    if w[0] < -1e-9 * max(w[-1], 1e-300):
        raise InputError(f"the covariance is not positive semi-definite (eigenvalue "
                         f"{w[0]:.3g})", source=source, field=name)
    return 0.5 * (c + c.T)


@dataclass(frozen=True)
class CartesianStart:
    """ITRS state ``mean = [r, v]`` (m, m/s) with its ``covariance (6, 6)`` at ``epoch``."""

    epoch: Time
    mean: np.ndarray
    covariance: np.ndarray
    description: str = "ITRS state"

    def __post_init__(self):
        object.__setattr__(self, "covariance", check_covariance(self.covariance, 6))

    @classmethod
    def from_gcrs(cls, epoch: Time, x_gcrs: np.ndarray, covariance_gcrs: np.ndarray,
                  description: str = "GCRS state") -> CartesianStart:
        """From a GCRS state and covariance (m, m/s) at ``epoch``."""
        return cls.from_state(EarthRotation.at(epoch), 0.0, x_gcrs, covariance_gcrs,
                              description)

    @classmethod
    def from_state(cls, earth: EarthRotation, t_s: float, x_gcrs: np.ndarray,
                   covariance_gcrs: np.ndarray, description: str = "GCRS state"
                   ) -> CartesianStart:
        """From a GCRS state ``(6,)`` and covariance ``(6, 6)`` (m, m/s) at ``t_s`` seconds
        after ``earth``'s reference epoch (a filter's ``GaussianState``): no ERFA call, so
        it costs microseconds."""
        m = earth.gcrs_to_itrs(float(t_s))
        w = np.cross(np.eye(3), earth.omega_gcrs_rad_s)  # rows: e_i x w = -(w x e_i)
        # v_itrs = M (v - w x r): d/dr = -M [w x], and [w x] e_i = w x e_i = -(e_i x w).
        j = np.zeros((6, 6))
        j[:3, :3] = m
        j[3:, 3:] = m
        j[3:, :3] = m @ w.T
        x = np.asarray(x_gcrs, dtype=float)
        check_covariance(covariance_gcrs, 6)
        epoch = earth.time_frame.reference + TimeDelta(float(t_s), format="sec")
        return cls(epoch, j @ x, j @ np.asarray(covariance_gcrs) @ j.T, description)

    def to_itrs(self, params: np.ndarray) -> np.ndarray:
        return np.asarray(params, dtype=float)


@dataclass(frozen=True)
class EndPoint:
    """End of the luminous flight (DFN darkflight ``[met]``), degrees and SI.

    ``mean`` orders the parameters ``(lat_deg, lon_deg, height_m, speed_m_s, zenith_deg,
    azimuth_deg)``; ``sigma`` their 1-sigma. ``mass_kg`` and ``density_kg_m3`` are DFN's
    nominal body where given; ``ground_height_m`` its ground level.
    """

    epoch: Time
    mean: np.ndarray
    sigma: np.ndarray
    name: str = "end point"
    mass_kg: float | None = None
    density_kg_m3: float | None = None
    ground_height_m: float | None = None
    settings: dict = field(default_factory=dict)

    @property
    def covariance(self) -> np.ndarray:
        return np.diag(np.asarray(self.sigma, dtype=float) ** 2)

    @property
    def description(self) -> str:
        return f"end point {self.name}"

    def to_itrs(self, params: np.ndarray) -> np.ndarray:
        """ITRS states ``(..., 6)`` of parameter vectors ``(..., 6)``."""
        p = np.asarray(params, dtype=float)
        lat, lon = np.radians(p[..., 0]), np.radians(p[..., 1])
        z, az = np.radians(p[..., 4]), np.radians(p[..., 5])
        r = geodetic_to_itrs(lat, lon, p[..., 2])
        e, n, u = np.moveaxis(enu_basis(lat, lon), -2, 0)
        horiz = np.sin(z)[..., None]
        d = horiz * (np.sin(az)[..., None] * e + np.cos(az)[..., None] * n) \
            - np.cos(z)[..., None] * u
        return np.concatenate([r, p[..., 3:4] * d], axis=-1)
