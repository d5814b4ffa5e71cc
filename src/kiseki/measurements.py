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


ARCSEC_PER_RAD = np.degrees(1.0) * 3600.0


@dataclass(frozen=True)
class RaDecModel:
    """A camera: topocentric ``[alpha, delta]`` in GCRS axes, eqs. (11)-(12).

    Noise is isotropic on the sky; residuals are shown in arcsec on the sky (RA scaled by
    cos Dec)."""

    kind: str = "radec"
    dim: int = 2
    components: tuple[str, ...] = ("ra_cos_dec", "dec")
    unit: str = "arcsec"
    wrapped: tuple[bool, ...] = (True, False)
    needs_axes: bool = False

    def values(self, rho_m: np.ndarray, axes=None) -> np.ndarray:
        return radec(rho_m)

    def values_and_jacobian(self, rho_m: np.ndarray, axes=None):
        return radec_and_jacobian(rho_m)

    def variance(self, predicted: np.ndarray, sigma_rad) -> np.ndarray:
        return radec_covariance(predicted[..., 1], sigma_rad)

    #: A 1-sigma in radians to the display unit.
    sigma_scale: float = ARCSEC_PER_RAD

    def display_scale(self, predicted: np.ndarray) -> np.ndarray:
        """Factors from residual radians to the display unit ``(..., 2)``."""
        out = np.empty(predicted.shape[:-1] + (2,))
        out[..., 0] = np.cos(predicted[..., 1]) * ARCSEC_PER_RAD
        out[..., 1] = ARCSEC_PER_RAD
        return out


def bearing_and_jacobian(rho_m: np.ndarray, axes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Azimuth (east of north, ``[0, 2 pi)``) of line-of-sight vectors ``(..., 3)`` from a
    site whose local east, north, up axes are the rows of ``axes`` ``(..., 3, 3)``, and its
    derivative with respect to ``rho``: ``(..., 1)``, ``(..., 1, 3)``.

    ``az = atan2(e, n)`` with ``e = E . rho``, ``n = N . rho``; ``d az / d rho =
    (n E - e N) / (e^2 + n^2)``."""
    east, north = axes[..., 0, :], axes[..., 1, :]
    e = np.sum(east * rho_m, axis=-1)
    n = np.sum(north * rho_m, axis=-1)
    h2 = e * e + n * n
    az = np.mod(np.arctan2(e, n), 2.0 * np.pi)[..., None]
    jac = ((n[..., None] * east - e[..., None] * north) / h2[..., None])[..., None, :]
    return az, jac


@dataclass(frozen=True)
class BearingModel:
    """A direction-finding station: the azimuth of a radio beacon (east of north, in the
    station's WGS84 horizon frame), one value with its own sigma; shown in degrees."""

    kind: str = "bearing"
    dim: int = 1
    components: tuple[str, ...] = ("azimuth",)
    unit: str = "deg"
    wrapped: tuple[bool, ...] = (True,)
    needs_axes: bool = True

    def values(self, rho_m: np.ndarray, axes=None) -> np.ndarray:
        return bearing_and_jacobian(rho_m, axes)[0]

    def values_and_jacobian(self, rho_m: np.ndarray, axes=None):
        return bearing_and_jacobian(rho_m, axes)

    def variance(self, predicted: np.ndarray, sigma_rad) -> np.ndarray:
        return (np.asarray(sigma_rad, dtype=float) ** 2)[..., None] * np.ones(
            predicted.shape[-1:])

    #: A 1-sigma in radians to the display unit.
    sigma_scale: float = float(np.degrees(1.0))

    def display_scale(self, predicted: np.ndarray) -> np.ndarray:
        return np.full(predicted.shape[:-1] + (1,), np.degrees(1.0))


#: The measurement kinds, by name: the one registry readers, ingest and estimators use.
MODELS = {m.kind: m for m in (RaDecModel(), BearingModel())}


def model_for_kind(kind: str):
    """The measurement model of a kind (``"radec"``, ``"bearing"``)."""
    return MODELS[kind]


@dataclass(frozen=True)
class Measurements:
    """The measurement model the estimators use: one kind per sensor column.

    Every estimator asks it for predicted values and their Jacobian with respect to the
    whole state, residuals, noise variances and (for sigma points) a mean, as arrays
    ``(..., S, M)`` padded to the widest kind ``M`` (``component_mask`` says which entries
    are real; a padded entry predicts 0 with variance 1 and never enters a gain). Another
    model with these methods plugs in unchanged (the tests use a linear one).

    ``kinds`` gives each column's kind (empty: every column a camera, any number of them).
    ``clock_index`` gives, per sensor, the state index of its clock offset ``dt`` (s) or
    ``None``: a camera whose clock runs ``dt`` behind saw, at its time stamp ``t``, the
    object where it was at ``t + dt``; to first order ``r(t + dt) = r + v dt``.
    """

    kinds: tuple[str, ...] = ()
    clock_index: tuple[int | None, ...] = ()

    @property
    def models(self) -> tuple:
        return tuple(MODELS[k] for k in self.kinds)

    @property
    def dim(self) -> int:
        """Values per sensor column ``M`` (the widest kind)."""
        return max((m.dim for m in self.models), default=2)

    @property
    def dims(self) -> np.ndarray | None:
        """Each column's number of values ``(S,)``, or ``None`` when all are cameras."""
        return None if not self.kinds else np.array([m.dim for m in self.models])

    @property
    def component_mask(self) -> np.ndarray | None:
        """Which padded entries are real ``(S, M)``, or ``None`` when all are."""
        if not self.kinds:
            return None
        return np.arange(self.dim)[None, :] < self.dims[:, None]

    @property
    def position_only(self) -> bool:
        """True when the values depend on position alone (no clock offsets)."""
        return not any(i is not None for i in self.clock_index)

    def _position(self, x: np.ndarray) -> np.ndarray:
        """Positions seen by each sensor ``(..., S or 1, 3)``."""
        r = x[..., None, 0:3]
        if not any(i is not None for i in self.clock_index):
            return r
        dt = np.stack([x[..., i] if i is not None else np.zeros(x.shape[:-1])
                       for i in self.clock_index], axis=-1)  # (..., S)
        return r + x[..., None, 3:6] * dt[..., None]

    def _groups(self):
        """``(model, column indices)`` per kind present."""
        kinds = np.array(self.kinds)
        return [(MODELS[k], np.flatnonzero(kinds == k)) for k in dict.fromkeys(self.kinds)]

    def _values(self, rho: np.ndarray, axes, jacobian: bool):
        if not self.kinds:
            return radec_and_jacobian(rho) if jacobian else (radec(rho), None)
        m_dim = self.dim
        rho = np.broadcast_to(rho, np.broadcast_shapes(rho.shape, (len(self.kinds), 3)))
        val = np.zeros(rho.shape[:-1] + (m_dim,))
        jac = np.zeros(rho.shape[:-1] + (m_dim, 3)) if jacobian else None
        for model, idx in self._groups():
            ax = None if axes is None else axes[..., idx, :, :]
            v, j = model.values_and_jacobian(rho[..., idx, :], ax)
            val[..., idx, :model.dim] = v
            if jacobian:
                jac[..., idx, :model.dim, :] = j
        return val, jac

    def evaluate(self, x: np.ndarray, site_m: np.ndarray, axes: np.ndarray | None = None
                 ) -> tuple[np.ndarray, np.ndarray]:
        """Predicted values ``(..., S, M)`` and their Jacobian with respect to the state
        ``(..., S, M, n)`` for states ``(..., n)`` seen from sites ``(S, 3)`` (with local
        axes ``(S, 3, 3)`` where a kind needs them)."""
        rho = self._position(x) - site_m
        pred, jr = radec_and_jacobian(rho) if not self.kinds else self._values(rho, axes, True)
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

    def predict(self, x: np.ndarray, site_m: np.ndarray, axes: np.ndarray | None = None
                ) -> np.ndarray:
        return self._values(self._position(x) - site_m, axes, False)[0]

    def _wrapped(self) -> np.ndarray:
        """``(S, M)`` or ``(M,)``: which entries are angles wrapped on the circle."""
        if not self.kinds:
            return np.array([True, False])
        out = np.zeros((len(self.kinds), self.dim), dtype=bool)
        for s, m in enumerate(self.models):
            out[s, :m.dim] = m.wrapped
        return out

    def residual(self, observed: np.ndarray, predicted: np.ndarray) -> np.ndarray:
        """``observed - predicted`` ``(..., S, M)``, angles wrapped to ``(-pi, pi]``."""
        if not self.kinds:
            return radec_residual(observed, predicted)
        d = observed - predicted
        return np.where(self._wrapped(), wrap_angle(d), d)

    def variance(self, predicted: np.ndarray, sigma_rad: np.ndarray) -> np.ndarray:
        """Noise variances ``(..., S, M)`` (1 in padded entries)."""
        if not self.kinds:
            return radec_covariance(predicted[..., 1], sigma_rad)
        out = np.ones(predicted.shape)
        sig = np.broadcast_to(sigma_rad, predicted.shape[:-1])
        for model, idx in self._groups():
            out[..., idx, :model.dim] = model.variance(predicted[..., idx, :model.dim],
                                                       sig[..., idx])
        return out

    def display_scale(self, predicted: np.ndarray) -> np.ndarray:
        """Factors from residual radians to each kind's display unit ``(..., S, M)`` (arcsec
        on the sky for cameras, degrees for bearings; NaN in padded entries)."""
        if not self.kinds:
            return MODELS["radec"].display_scale(predicted)
        out = np.full(predicted.shape, np.nan)
        for model, idx in self._groups():
            out[..., idx, :model.dim] = model.display_scale(predicted[..., idx, :model.dim])
        return out

    def sigma_scales(self, sensors: int) -> np.ndarray:
        """Each column's factor from a 1-sigma in radians to its display unit ``(S,)``."""
        models = self.models or (MODELS["radec"],) * sensors
        return np.array([m.sigma_scale for m in models])

    def units(self, sensors: int) -> tuple[str, ...]:
        """Each column's display unit (``"arcsec"``, ``"deg"``)."""
        return tuple(m.unit for m in (self.models or (MODELS["radec"],) * sensors))

    def mean(self, values: np.ndarray, weights: np.ndarray) -> np.ndarray:
        """Weighted mean over sigma points: ``values`` ``(..., L, S, M)``, ``weights``
        ``(L,)`` -> ``(..., S, M)``; wrapped angles as circular means."""
        w = weights[:, None, None]
        wrapped = self._wrapped()
        lin = np.sum(w * values, axis=-3)
        circ = np.mod(np.arctan2(np.sum(w * np.sin(values), axis=-3),
                                 np.sum(w * np.cos(values), axis=-3)), 2.0 * np.pi)
        return np.where(wrapped, circ, lin)


#: The camera-only measurement model (the paper's).
RaDec = Measurements
