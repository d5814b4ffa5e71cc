"""Equations of motion of an entry capsule in GCRS: eqs. (1) to (8) of the seed paper.

``r_ddot = -mu r / |r|^3 (+ J2) + l + d`` with drag and lift from the Earth-relative velocity
``v_er = v - omega x r`` (eq. 5) in a co-rotating exponential atmosphere (eq. 9).

The state is ``x = [r, v, p...]`` (eq. 10 plus optional parameters): ``r`` (m) and ``v``
(m/s) in GCRS, then optionally ``C_D`` and ``ln(density scale)`` at the indices that
:class:`ReentryDynamics` is told. Every function takes ``(..., n)`` arrays; Monte Carlo runs
and sigma points are leading axes.

Height above the ellipsoid (``h_ellp``) is taken in the CIRS axes (GCRS rotated by the
bias-precession-nutation matrix ``Q``): the ellipsoid is symmetric about the CIP, so the
Earth rotation angle drops out and the dynamics are autonomous. Neglecting polar motion
(0.5 arcsec) moves ``h_ellp`` by under 0.1 m (checked in ``tests/test_dynamics.py``).

Symbols follow the paper: ``v_er``, ``t1i`` (unit ``v_er``), ``R_it``; lift acts along
``-t3i``, which equals the unit component of ``r`` perpendicular to ``v_er``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from kiseki.atmosphere import exponential_density
from kiseki.frames import WGS84_A_M, WGS84_B_M, WGS84_E2, EarthRotation
from kiseki.vehicle import Vehicle

#: Earth gravitational parameter (EGM2008 / WGS84), m^3/s^2.
MU_EARTH_M3_S2 = 3.986004418e14
#: Second zonal harmonic (EGM2008, unnormalised).
J2_EARTH = 1.0826358e-3
#: Reference radius for J2, m.
R_EARTH_M = 6378137.0

_EP2 = WGS84_E2 / (1.0 - WGS84_E2)

DensityModel = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]


def _cross_matrix(w: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


def height_and_normal(r_cirs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Ellipsoidal height (m) and unit normal ``(..., 3)`` of CIRS-axis positions.

    The normal is the gradient of the height with respect to position. One Bowring
    iteration: the height is good to 1e-8 m up to 2000 km (the latitude to 3e-9 rad).
    """
    x, y, z = r_cirs[..., 0], r_cirs[..., 1], r_cirs[..., 2]
    p = np.sqrt(x * x + y * y)
    beta = np.arctan2(z * WGS84_A_M, p * WGS84_B_M)
    sb, cb = np.sin(beta), np.cos(beta)
    lat = np.arctan2(z + _EP2 * WGS84_B_M * sb**3, p - WGS84_E2 * WGS84_A_M * cb**3)
    sl, cl = np.sin(lat), np.cos(lat)
    h = p * cl + z * sl - WGS84_A_M * np.sqrt(1.0 - WGS84_E2 * sl * sl)
    normal = np.empty(r_cirs.shape)
    cl_p = cl / p
    normal[..., 0] = x * cl_p
    normal[..., 1] = y * cl_p
    normal[..., 2] = sl
    return h, normal


@dataclass(frozen=True)
class ReentryDynamics:
    """Gravity, drag and lift for a capsule; rates and analytic Jacobians.

    Attributes
    ----------
    earth:
        Earth orientation over the arc (gives ``Q`` and ``omega``).
    vehicle:
        Mass, area and nominal coefficients.
    j2:
        Include the J2 zonal term (about the CIP).
    density:
        ``h_m -> (rho, d rho / d h)``; default the exponential model of eq. (9). Truth
        simulations pass a perturbed one.
    cd_index, log_density_scale_index:
        Where ``C_D`` and ``ln(rho / rho_model)`` sit in the state, or ``None`` when they are
        not state elements (then the vehicle's ``C_D`` and a scale of 1 are used).
    """

    earth: EarthRotation
    vehicle: Vehicle
    j2: bool = True
    density: DensityModel = exponential_density
    cd_index: int | None = None
    log_density_scale_index: int | None = None

    def __post_init__(self) -> None:
        # Constants of the hot path, computed once.
        omega = self.earth.omega_gcrs_rad_s
        const = {
            "_q_t": np.ascontiguousarray(self.earth.q.T),
            "_q": np.ascontiguousarray(self.earth.q),
            "_pole": self.earth.q[2].copy(),
            "_pole_outer2": 2.0 * np.outer(self.earth.q[2], self.earth.q[2]),
            "_omega_x": _cross_matrix(omega),
            "_omega_x_t": np.ascontiguousarray(_cross_matrix(omega).T),
            "_drag_k": self.vehicle.reference_area_m2 / (2.0 * self.vehicle.mass_kg),
            "_j2_k": -1.5 * J2_EARTH * MU_EARTH_M3_S2 * R_EARTH_M**2,
        }
        for key, value in const.items():
            object.__setattr__(self, key, value)

    @property
    def size(self) -> int:
        """State dimension ``n``."""
        extra = [i for i in (self.cd_index, self.log_density_scale_index) if i is not None]
        return 6 + len(extra)

    def rates(self, x: np.ndarray) -> np.ndarray:
        """``dx/dt`` for states ``(..., n)``; parameters have zero rate."""
        return self._evaluate(x, jacobian=False)[0]

    def rates_and_jacobian(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``dx/dt`` ``(..., n)`` and its Jacobian ``d(dx/dt)/dx`` ``(..., n, n)``."""
        return self._evaluate(x, jacobian=True)

    def height_m(self, x: np.ndarray) -> np.ndarray:
        """``h_ellp`` of states ``(..., n)`` as the dynamics see it."""
        return height_and_normal(x[..., 0:3] @ self._q_t)[0]

    def _evaluate(self, x: np.ndarray, jacobian: bool):
        veh = self.vehicle
        r = x[..., 0:3]
        v = x[..., 3:6]

        # Gravity: point mass (+ J2 about the CIP, third row of Q).
        r2 = (r * r).sum(axis=-1)
        rn = np.sqrt(r2)
        mu_r3 = MU_EARTH_M3_S2 / (r2 * rn)
        acc = r * -mu_r3[..., None]
        if self.j2:
            pole = self._pole
            zc = r @ pole
            c5 = self._j2_k / (r2 * r2 * rn)
            g = 1.0 - 5.0 * zc * zc / r2
            bracket = r * g[..., None] + zc[..., None] * (2.0 * pole)
            acc += bracket * c5[..., None]

        # Atmosphere at h_ellp.
        h, normal_c = height_and_normal(r @ self._q_t)
        rho, drho_dh = self.density(h)
        dyn_rho = rho
        if self.log_density_scale_index is not None:
            dyn_rho = rho * np.exp(x[..., self.log_density_scale_index])
        cd = x[..., self.cd_index] if self.cd_index is not None else veh.cd

        # Drag, eq. (7) rotated by R_it (eq. 8): -rho S C_D |v_er| v_er / (2 m).
        v_er = v - r @ self._omega_x_t
        speed = np.sqrt((v_er * v_er).sum(axis=-1))
        k_drag = dyn_rho * cd * self._drag_k
        k_speed = k_drag * speed
        a_drag = v_er * -k_speed[..., None]
        acc += a_drag

        # Lift, eq. (6): magnitude rho S C_L |v_er|^2 / (2 m) along -t3i.
        has_lift = veh.cl != 0.0
        if has_lift:
            t1 = v_er / speed[..., None]
            t1r = (t1 * r).sum(axis=-1)
            r_perp = r - t1r[..., None] * t1
            rp = np.sqrt((r_perp * r_perp).sum(axis=-1))
            e_lift = r_perp / rp[..., None]
            q_lift = dyn_rho * veh.cl * self._drag_k * speed**2
            a_lift = e_lift * q_lift[..., None]
            acc += a_lift

        n = x.shape[-1]
        rate = np.zeros(x.shape)
        rate[..., 0:3] = v
        rate[..., 3:6] = acc
        if not jacobian:
            return rate, None

        eye = _EYE3
        # Gravity gradient: -mu/r^3 (I - 3 rhat rhat^T) (+ J2 terms).
        rhat = r / rn[..., None]
        dg_dr = (rhat[..., :, None] * (3.0 * rhat[..., None, :]) - eye) * mu_r3[..., None, None]
        if self.j2:
            grad_c5 = r * (-5.0 * c5 / r2)[..., None]
            grad_g = pole * (-10.0 * zc / r2)[..., None] + r * (
                10.0 * zc * zc / (r2 * r2))[..., None]
            dg_dr += bracket[..., :, None] * grad_c5[..., None, :] + c5[..., None, None] * (
                r[..., :, None] * grad_g[..., None, :] + g[..., None, None] * eye
                + self._pole_outer2)

        # Drag: d a / d v_er, and d ln(rho) / d r = (rho'/rho) n (n in GCRS: n_c Q).
        log_rho_grad = (normal_c @ self._q) * (drho_dh / rho)[..., None]
        unit = v_er / speed[..., None]
        da_dver = (unit[..., :, None] * unit[..., None, :] + eye) * -k_speed[..., None, None]
        da_dr_direct = a_drag[..., :, None] * log_rho_grad[..., None, :]
        if has_lift:
            proj_t1 = eye - t1[..., :, None] * t1[..., None, :]
            proj_e = (eye - e_lift[..., :, None] * e_lift[..., None, :]) / rp[..., None, None]
            # d r_perp / d v_er = -[(t1.r) I + t1 r^T] (I - t1 t1^T) / |v_er|
            drp_dver = -((t1r[..., None, None] * eye + t1[..., :, None] * r[..., None, :])
                         @ proj_t1) / speed[..., None, None]
            dql_dver = v_er * (2.0 * q_lift / speed**2)[..., None]
            da_dver = (da_dver + e_lift[..., :, None] * dql_dver[..., None, :]
                       + q_lift[..., None, None] * (proj_e @ drp_dver))
            da_dr_direct = (da_dr_direct + a_lift[..., :, None] * log_rho_grad[..., None, :]
                            + q_lift[..., None, None] * (proj_e @ proj_t1))
        # v_er = v - omega x r: d v_er / d r = -[omega x].
        da_dr = dg_dr + da_dr_direct - da_dver @ self._omega_x

        jac = np.zeros(x.shape + (n,))
        jac[..., 0, 3] = jac[..., 1, 4] = jac[..., 2, 5] = 1.0
        jac[..., 3:6, 0:3] = da_dr
        jac[..., 3:6, 3:6] = da_dver
        if self.cd_index is not None:
            jac[..., 3:6, self.cd_index] = a_drag / cd[..., None]
        if self.log_density_scale_index is not None:
            jac[..., 3:6, self.log_density_scale_index] = a_drag + (a_lift if has_lift else 0.0)
        return rate, jac


_EYE3 = np.eye(3)
