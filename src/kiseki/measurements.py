"""Optical measurement model: topocentric right ascension and declination, eqs. (11)-(12).

``rho_n = r - r_n`` is the line of sight from sensor ``n`` to the capsule in GCRS axes;
``alpha_t = atan2(rho_2, rho_1)``, ``delta_t = asin(rho_3 / |rho|)``. Angles are geometric
(no light time, aberration or refraction: at tens of km these are below the fireball-camera
noise; corrections will plug in as modifiers of the predicted angles).

Noise is isotropic on the sky: one ``sigma`` applies to declination and to
``RA * cos(dec)``, so the RA variance is ``(sigma / cos dec)^2``. Azimuth (east of north)
and elevation convert to RA/Dec through the site's local WGS84 east-north-up frame.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from kiseki.frames import EarthRotation, enu_basis


def radec(rho_m: np.ndarray) -> np.ndarray:
    """Topocentric ``[alpha, delta]`` (rad) of line-of-sight vectors ``(..., 3)``, eq. (12).

    RA is in ``[0, 2 pi)``.
    """
    x, y, z = rho_m[..., 0], rho_m[..., 1], rho_m[..., 2]
    out = np.empty(rho_m.shape[:-1] + (2,))
    out[..., 0] = np.mod(np.arctan2(y, x), 2.0 * np.pi)
    out[..., 1] = np.arctan2(z, np.sqrt(x * x + y * y))
    return out


def radec_jacobian(rho_m: np.ndarray) -> np.ndarray:
    """``d[alpha, delta] / d rho``, shape ``(..., 2, 3)`` (equal to ``d/dr`` of the capsule)."""
    return radec_and_jacobian(rho_m)[1]


def radec_and_jacobian(rho_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:func:`radec` and :func:`radec_jacobian` together, sharing the work."""
    x, y, z = rho_m[..., 0], rho_m[..., 1], rho_m[..., 2]
    p2 = x * x + y * y
    p = np.sqrt(p2)
    inv_p2 = 1.0 / p2
    r2 = p2 + z * z
    k = -z / (p * r2)
    ang = np.empty(rho_m.shape[:-1] + (2,))
    ang[..., 0] = np.mod(np.arctan2(y, x), 2.0 * np.pi)
    ang[..., 1] = np.arctan2(z, p)
    jac = np.zeros(rho_m.shape[:-1] + (2, 3))
    jac[..., 0, 0] = -y * inv_p2
    jac[..., 0, 1] = x * inv_p2
    jac[..., 1, 0] = x * k
    jac[..., 1, 1] = y * k
    jac[..., 1, 2] = p / r2
    return ang, jac


def wrap_angle(a):
    """Wrap angle differences to ``(-pi, pi]`` (RA residuals across 0/360 deg)."""
    return np.pi - np.mod(np.pi - np.asarray(a, dtype=float), 2.0 * np.pi)


def radec_residual(observed: np.ndarray, predicted: np.ndarray) -> np.ndarray:
    """``observed - predicted`` for ``[..., alpha, delta]`` with RA wrapped."""
    d = observed - predicted
    return np.stack([wrap_angle(d[..., 0]), d[..., 1]], axis=-1)


def radec_covariance(dec_rad, sigma_rad) -> np.ndarray:
    """Diagonal ``[var(alpha), var(delta)]`` for isotropic on-sky noise ``sigma``: ``(..., 2)``."""
    s2 = np.asarray(sigma_rad, dtype=float) ** 2
    c = np.cos(dec_rad)
    out = np.empty(np.broadcast_shapes(np.shape(s2), np.shape(c)) + (2,))
    out[..., 0] = s2 / (c * c)
    out[..., 1] = s2
    return out


def azel_to_direction_itrs(az_rad, el_rad, lat_rad, lon_rad) -> np.ndarray:
    """Unit line of sight in ITRS from azimuth (east of north) and elevation at a site."""
    az = np.asarray(az_rad, dtype=float)
    el = np.asarray(el_rad, dtype=float)
    ce = np.cos(el)
    enu = np.stack(np.broadcast_arrays(ce * np.sin(az), ce * np.cos(az), np.sin(el)), axis=-1)
    return np.einsum("...i,...ij->...j", enu, enu_basis(lat_rad, lon_rad))


def azel_to_radec(az_rad, el_rad, lat_rad, lon_rad, earth: EarthRotation, t_s) -> np.ndarray:
    """Topocentric ``[alpha, delta]`` in GCRS axes from azimuth/elevation at times ``t_s``."""
    u = azel_to_direction_itrs(az_rad, el_rad, lat_rad, lon_rad)
    return radec(earth.to_gcrs(u, t_s))


def radec_to_azel(radec_rad, lat_rad, lon_rad, earth: EarthRotation, t_s) -> np.ndarray:
    """Azimuth (east of north, ``[0, 2 pi)``) and elevation of GCRS-axis directions."""
    ra, dec = radec_rad[..., 0], radec_rad[..., 1]
    u = np.stack([np.cos(dec) * np.cos(ra), np.cos(dec) * np.sin(ra), np.sin(dec)], axis=-1)
    u_itrs = earth.to_itrs(u, t_s)
    enu = np.einsum("...ij,...j->...i", enu_basis(lat_rad, lon_rad), u_itrs)
    az = np.mod(np.arctan2(enu[..., 0], enu[..., 1]), 2.0 * np.pi)
    el = np.arcsin(np.clip(enu[..., 2], -1.0, 1.0))
    return np.stack([az, el], axis=-1)


def elevation_rad(r_gcrs_m, site_gcrs_m, lat_rad, lon_rad, earth: EarthRotation, t_s):
    """Elevation of a target above a site's horizon (geodetic), rad."""
    rho = np.asarray(r_gcrs_m) - np.asarray(site_gcrs_m)
    return radec_to_azel(radec(rho), lat_rad, lon_rad, earth, t_s)[..., 1]


@dataclass(frozen=True)
class RaDec:
    """The measurement model the estimators use: a pair of angles per sensor.

    Every estimator asks a measurement model for predicted values and their Jacobian with
    respect to the whole state, residuals, noise variances and (for sigma points) a mean.
    Another pair-of-values model with these methods plugs in unchanged (the tests use a
    linear one).

    ``clock_index`` gives, per sensor, the state index of its clock offset ``dt`` (s) or
    ``None``: a camera whose clock runs ``dt`` behind saw, at its time stamp ``t``, the
    object where it was at ``t + dt``; to first order ``r(t + dt) = r + v dt``.
    """

    dim: int = 2
    clock_index: tuple[int | None, ...] = ()

    @property
    def position_only(self) -> bool:
        """True when the angles depend on position alone (no clock offsets)."""
        return not any(i is not None for i in self.clock_index)

    def _position(self, x: np.ndarray) -> np.ndarray:
        """Positions seen by each sensor ``(..., S or 1, 3)``."""
        r = x[..., None, 0:3]
        if not any(i is not None for i in self.clock_index):
            return r
        dt = np.stack([x[..., i] if i is not None else np.zeros(x.shape[:-1])
                       for i in self.clock_index], axis=-1)  # (..., S)
        return r + x[..., None, 3:6] * dt[..., None]

    def evaluate(self, x: np.ndarray, site_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Predicted ``[alpha, delta]`` ``(..., S, 2)`` and their Jacobian with respect to the
        state ``(..., S, 2, n)`` for states ``(..., n)`` seen from sites ``(S, 3)``."""
        pred, jr = radec_and_jacobian(self._position(x) - site_m)
        n = x.shape[-1]
        jac = np.zeros(jr.shape[:-1] + (n,))
        jac[..., 0:3] = jr
        for s, i in enumerate(self.clock_index):
            if i is not None:
                dt = x[..., i][..., None, None]
                jac[..., s, :, 3:6] = jr[..., s, :, :] * dt
                jac[..., s, :, i] = np.einsum("...ij,...j->...i", jr[..., s, :, :],
                                              x[..., 3:6])
        return pred, jac

    def predict(self, x: np.ndarray, site_m: np.ndarray) -> np.ndarray:
        return radec(self._position(x) - site_m)

    def residual(self, observed: np.ndarray, predicted: np.ndarray) -> np.ndarray:
        return radec_residual(observed, predicted)

    def variance(self, predicted: np.ndarray, sigma_rad: np.ndarray) -> np.ndarray:
        return radec_covariance(predicted[..., 1], sigma_rad)

    def mean(self, values: np.ndarray, weights: np.ndarray) -> np.ndarray:
        """Weighted mean over sigma points: ``values`` ``(..., L, S, 2)``, ``weights``
        ``(L,)`` -> ``(..., S, 2)``; RA as a circular mean."""
        w = weights[:, None]
        ra = values[..., 0]
        out = np.empty(values.shape[:-3] + values.shape[-2:])
        out[..., 0] = np.mod(np.arctan2(np.sum(w * np.sin(ra), axis=-2),
                                        np.sum(w * np.cos(ra), axis=-2)), 2.0 * np.pi)
        out[..., 1] = np.sum(w * values[..., 1], axis=-2)
        return out
