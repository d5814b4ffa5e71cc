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

**One formula, two number types.** The equations are written once, component by component.
A single state ``(n,)`` is evaluated in plain Python floats (``math``), which is several
times faster than numpy on 3-vectors; a batch ``(..., n)`` runs the same lines on numpy arrays
of the batch shape. The tests check both against each other and against finite differences.

Symbols follow the paper: ``v_er``, ``t1i`` (unit ``v_er``), ``R_it``; lift acts along
``-t3i``, which equals the unit component of ``r`` perpendicular to ``v_er``.
"""

from __future__ import annotations

import math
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
_A_OVER_B = WGS84_A_M / WGS84_B_M

DensityModel = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]


def _cross_matrix(w) -> np.ndarray:
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


def _height_parts(sqrt, xc, yc, zc):
    """Bowring (one iteration) on CIRS-axis components: ``h, sin(lat), cos(lat), p``.

    Height good to 1e-8 m up to 2000 km (latitude to 3e-9 rad).
    """
    p = sqrt(xc * xc + yc * yc)
    t = zc * _A_OVER_B / p  # tan of the parametric latitude
    cb = 1.0 / sqrt(1.0 + t * t)
    sb = t * cb
    num = zc + _EP2 * WGS84_B_M * sb * sb * sb
    den = p - WGS84_E2 * WGS84_A_M * cb * cb * cb
    inv = 1.0 / sqrt(num * num + den * den)
    sl, cl = num * inv, den * inv
    h = p * cl + zc * sl - WGS84_A_M * sqrt(1.0 - WGS84_E2 * sl * sl)
    return h, sl, cl, p


def height_and_normal(r_cirs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Ellipsoidal height (m) and unit normal ``(..., 3)`` of CIRS-axis positions.

    The normal is the gradient of the height with respect to position.
    """
    x, y, z = r_cirs[..., 0], r_cirs[..., 1], r_cirs[..., 2]
    h, sl, cl, p = _height_parts(np.sqrt, x, y, z)
    return h, np.stack([cl * x / p, cl * y / p, sl], axis=-1)


def _matmul3(a, b):
    return [[a[i][0] * b[0][j] + a[i][1] * b[1][j] + a[i][2] * b[2][j] for j in range(3)]
            for i in range(3)]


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
        simulations pass a perturbed one. It receives a float for a single state and an
        array for a batch.
    cd_index, log_density_scale_index, log_beta_index:
        Where ``C_D``, ``ln(rho / rho_model)`` and ``ln(beta)`` (``beta = m / (C_D S)``,
        kg/m^2) sit in the state, or ``None`` when they are not state elements (then the
        vehicle's values are used). Drag and lift scale with ``exp(s) beta_0 / beta``.
    """

    earth: EarthRotation
    vehicle: Vehicle
    j2: bool = True
    density: DensityModel = exponential_density
    cd_index: int | None = None
    log_density_scale_index: int | None = None
    log_beta_index: int | None = None

    def __post_init__(self) -> None:
        # Constants of the hot path, as Python floats, computed once.
        q = self.earth.q
        const = {
            "_q": [[float(v) for v in row] for row in q],
            "_q_t": np.ascontiguousarray(q.T),
            "_omega": [float(v) for v in self.earth.omega_gcrs_rad_s],
            "_omega_x": _cross_matrix([float(v) for v in self.earth.omega_gcrs_rad_s]).tolist(),
            "_drag_k": self.vehicle.reference_area_m2 / (2.0 * self.vehicle.mass_kg),
            "_j2_k": -1.5 * J2_EARTH * MU_EARTH_M3_S2 * R_EARTH_M**2,
            "_log_beta0": (float(np.log(self.vehicle.ballistic_coefficient_kg_m2))
                           if self.vehicle.cd > 0 else 0.0),
        }
        for key, value in const.items():
            object.__setattr__(self, key, value)

    @property
    def size(self) -> int:
        """State dimension ``n``."""
        extra = [i for i in (self.cd_index, self.log_density_scale_index, self.log_beta_index)
                 if i is not None]
        return 6 + len(extra)

    def rates(self, x: np.ndarray) -> np.ndarray:
        """``dx/dt`` for states ``(..., n)``; parameters have zero rate."""
        return self._evaluate(x, jacobian=False)[0]

    def rates_and_jacobian(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``dx/dt`` ``(..., n)`` and its Jacobian ``d(dx/dt)/dx`` ``(..., n, n)``."""
        return self._evaluate(x, jacobian=True)

    def height_m(self, x: np.ndarray) -> np.ndarray:
        """``h_ellp`` of states ``(..., n)`` as the dynamics see it."""
        x = np.asarray(x)
        if x.ndim == 1:
            q, (rx, ry, rz) = self._q, x[0:3].tolist()
            return np.float64(_height_parts(math.sqrt, *(row[0] * rx + row[1] * ry
                                                         + row[2] * rz for row in q))[0])
        rc = x[..., 0:3] @ self._q_t
        return _height_parts(np.sqrt, rc[..., 0], rc[..., 1], rc[..., 2])[0]

    def _evaluate(self, x: np.ndarray, jacobian: bool):
        x = np.asarray(x, dtype=float)
        n = x.shape[-1]
        if x.ndim == 1:
            c = x.tolist()
            sqrt, exp = math.sqrt, math.exp
        else:
            c = [x[..., i] for i in range(n)]
            sqrt, exp = np.sqrt, np.exp
        veh = self.vehicle
        rx, ry, rz, vx, vy, vz = c[0:6]
        r = (rx, ry, rz)
        q = self._q
        wx, wy, wz = self._omega

        # Gravity: point mass (+ J2 about the CIP, the third row of Q).
        r2 = rx * rx + ry * ry + rz * rz
        rn = sqrt(r2)
        mu_r3 = MU_EARTH_M3_S2 / (r2 * rn)
        xc = q[0][0] * rx + q[0][1] * ry + q[0][2] * rz
        yc = q[1][0] * rx + q[1][1] * ry + q[1][2] * rz
        zc = q[2][0] * rx + q[2][1] * ry + q[2][2] * rz  # = pole . r
        pole = q[2]
        if self.j2:
            c5 = self._j2_k / (r2 * r2 * rn)
            g = 1.0 - 5.0 * zc * zc / r2
            f = c5 * g - mu_r3
            e = 2.0 * c5 * zc
            acc = [f * rx + e * pole[0], f * ry + e * pole[1], f * rz + e * pole[2]]
        else:
            acc = [-mu_r3 * rx, -mu_r3 * ry, -mu_r3 * rz]

        # Atmosphere at h_ellp (eq. 9).
        h, sl, cl, p = _height_parts(sqrt, xc, yc, zc)
        rho, drho_dh = self.density(h)
        dyn_rho = rho
        if self.log_density_scale_index is not None:
            dyn_rho = rho * exp(c[self.log_density_scale_index])
        if self.log_beta_index is not None:
            dyn_rho = dyn_rho * exp(self._log_beta0 - c[self.log_beta_index])
        cd = c[self.cd_index] if self.cd_index is not None else veh.cd

        # Drag, eq. (7) rotated by R_it (eq. 8): -rho S C_D |v_er| v_er / (2 m), with the
        # Earth-relative velocity v_er = v - omega x r (eq. 5).
        u = (vx - (wy * rz - wz * ry), vy - (wz * rx - wx * rz), vz - (wx * ry - wy * rx))
        speed2 = u[0] * u[0] + u[1] * u[1] + u[2] * u[2]
        speed = sqrt(speed2)
        k_drag = dyn_rho * cd * self._drag_k
        ks = k_drag * speed
        a_drag = (-ks * u[0], -ks * u[1], -ks * u[2])
        for i in range(3):
            acc[i] = acc[i] + a_drag[i]

        # Lift, eq. (6): rho S C_L |v_er|^2 / (2 m) along -t3i, the unit component of r
        # perpendicular to v_er.
        has_lift = veh.cl != 0.0
        if has_lift:
            t1 = (u[0] / speed, u[1] / speed, u[2] / speed)
            t1r = t1[0] * rx + t1[1] * ry + t1[2] * rz
            rperp = (rx - t1r * t1[0], ry - t1r * t1[1], rz - t1r * t1[2])
            rp = sqrt(rperp[0] * rperp[0] + rperp[1] * rperp[1] + rperp[2] * rperp[2])
            el = (rperp[0] / rp, rperp[1] / rp, rperp[2] / rp)
            q_lift = dyn_rho * veh.cl * self._drag_k * speed2
            a_lift = (q_lift * el[0], q_lift * el[1], q_lift * el[2])
            for i in range(3):
                acc[i] = acc[i] + a_lift[i]

        rate = np.zeros(x.shape)
        rate[..., 0] = vx
        rate[..., 1] = vy
        rate[..., 2] = vz
        rate[..., 3] = acc[0]
        rate[..., 4] = acc[1]
        rate[..., 5] = acc[2]
        if not jacobian:
            return rate, None

        # Gravity gradient: mu/r^3 (3 r r^T / r^2 - I) (+ J2 terms).
        k3 = 3.0 * mu_r3 / r2
        grav = [[k3 * r[i] * r[j] - (mu_r3 if i == j else 0.0) for j in range(3)]
                for i in range(3)]
        if self.j2:
            bracket = [g * r[i] + 2.0 * zc * pole[i] for i in range(3)]
            gc5 = -5.0 * c5 / r2
            gg_p, gg_r = -10.0 * zc / r2, 10.0 * zc * zc / (r2 * r2)
            for i in range(3):
                for j in range(3):
                    grad_g = gg_p * pole[j] + gg_r * r[j]
                    grav[i][j] = grav[i][j] + bracket[i] * gc5 * r[j] + c5 * (
                        r[i] * grad_g + (g if i == j else 0.0) + 2.0 * pole[i] * pole[j])

        # Drag: d a / d v_er, and the density gradient d ln(rho)/d r = (rho'/rho) Q^T n_c.
        kk = -ks / speed2
        dver = [[kk * u[i] * u[j] - (ks if i == j else 0.0) for j in range(3)]
                for i in range(3)]
        nc = (cl * xc / p, cl * yc / p, sl)
        lr = drho_dh / (rho + 1e-300)  # rho underflows to 0 far above the atmosphere
        lgrad = [lr * (q[0][j] * nc[0] + q[1][j] * nc[1] + q[2][j] * nc[2]) for j in range(3)]
        ddir = [[a_drag[i] * lgrad[j] for j in range(3)] for i in range(3)]
        if has_lift:
            eye = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))
            proj_t1 = [[eye[i][j] - t1[i] * t1[j] for j in range(3)] for i in range(3)]
            proj_e = [[(eye[i][j] - el[i] * el[j]) / rp for j in range(3)] for i in range(3)]
            # d r_perp / d v_er = -[(t1.r) I + t1 r^T] (I - t1 t1^T) / |v_er|
            m = [[-(t1r * eye[i][j] + t1[i] * r[j]) / speed for j in range(3)] for i in range(3)]
            pe_drp = _matmul3(proj_e, _matmul3(m, proj_t1))
            pe_pt = _matmul3(proj_e, proj_t1)
            kq = 2.0 * q_lift / speed2
            for i in range(3):
                for j in range(3):
                    dver[i][j] = dver[i][j] + el[i] * kq * u[j] + q_lift * pe_drp[i][j]
                    ddir[i][j] = ddir[i][j] + a_lift[i] * lgrad[j] + q_lift * pe_pt[i][j]
        # d v_er / d r = -[omega x]:  d a / d r = G + direct - (d a / d v_er) [omega x].
        dvo = _matmul3(dver, self._omega_x)

        jac = np.zeros(x.shape + (n,))
        jac[..., 0, 3] = jac[..., 1, 4] = jac[..., 2, 5] = 1.0
        for i in range(3):
            for j in range(3):
                jac[..., 3 + i, j] = grav[i][j] + ddir[i][j] - dvo[i][j]
                jac[..., 3 + i, 3 + j] = dver[i][j]
        if self.cd_index is not None:
            for i in range(3):
                jac[..., 3 + i, self.cd_index] = a_drag[i] / cd
        for index, sign in ((self.log_density_scale_index, 1.0), (self.log_beta_index, -1.0)):
            if index is not None:
                for i in range(3):
                    jac[..., 3 + i, index] = sign * (a_drag[i] + (a_lift[i] if has_lift
                                                                  else 0.0))
        return rate, jac
