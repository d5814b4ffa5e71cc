"""The EKF's epoch step compiled with numba: the same equations as the pure path, fast.

One accelerated path (``STYLE.md``): :func:`~kiseki.estimation.ekf.predict`,
:func:`~kiseki.estimation.ekf.update` and :func:`~kiseki.estimation.ekf.run_ekf` use it when
numba is installed (the ``fast`` extra) and the model is one it knows (:func:`kernel_for`):
kiseki's :class:`~kiseki.dynamics.ReentryDynamics` with the exponential atmosphere, and
:class:`~kiseki.measurements.Measurements` of cameras and bearings, with or without clock
offsets. Anything else, and every run with ``KISEKI_COMPILED=0`` in the environment, takes the
pure path, which the tests keep running; a test checks the two agree to 1e-9.

The kernels mirror, line for line, ``ReentryDynamics._evaluate`` (rates and Jacobian),
:func:`~kiseki.propagate.rk4_transition` and :func:`~kiseki.propagate.propagate_stm`,
``Model.add_process_noise``, ``Measurements.evaluate``/``residual``/``variance`` and
:func:`~kiseki.estimation.model.gated_update` with the Joseph-form covariance. The innovation
covariance is factored by Cholesky (it is symmetric positive definite; the pure path solves it
by LU, which agrees to rounding).

**Failures are the pure path's.** The kernels never raise: an epoch whose numbers leave the
finite range, whose innovation covariance does not factor, or whose propagation would take
more RK4 steps than :data:`~kiseki.propagate.MAX_SUBSTEPS` makes the arc kernel stop and
report it. That one epoch is then run by the pure step, which either raises its located
error (the same message as without numba) or, for a matrix LU solves and Cholesky refuses,
computes it; the arc then continues compiled.

Compiled once per machine into numba's cache (``cache=True``: the first run after an install
spends about 10 s compiling, later runs load it in a fraction of a second).
"""

from __future__ import annotations

import math
import os
import threading
from concurrent.futures import ThreadPoolExecutor
from contextlib import contextmanager
from dataclasses import dataclass

import numpy as np

from kiseki.atmosphere import BASE_DENSITY_KG_M3, BASE_HEIGHT_M, SCALE_HEIGHT_M, exponential_density
from kiseki.dynamics import _A_OVER_B, _EP2, MU_EARTH_M3_S2, ReentryDynamics
from kiseki.frames import WGS84_A_M, WGS84_B_M, WGS84_E2
from kiseki.measurements import Measurements
from kiseki.propagate import MAX_SUBSTEPS

try:  # the ``fast`` extra
    import numba
except ImportError:  # pragma: no cover - exercised where numba is absent
    numba = None

#: Measurement kinds the kernels know, by code.
KIND_CODES = {"radec": 0, "bearing": 1}

# Layout of the float constants of the dynamics (``Kernel.dyn_f``).
_Q, _W, _DRAG_K, _J2_K, _LOG_BETA0, _CD, _CL, _J2, _MAX_STEP, _QA = 0, 9, 12, 13, 14, 15, 16, \
    17, 18, 19
_DYN_F_SIZE = 20


def enabled() -> bool:
    """True when numba is installed and ``KISEKI_COMPILED`` is not ``0``."""
    return (numba is not None and not getattr(_THREAD, "off", 0)
            and os.environ.get("KISEKI_COMPILED", "1") != "0")


def arg(a, dtype=float) -> np.ndarray:
    """``a`` as the kernels take arrays: C-contiguous and writable (a read-only array, such
    as a broadcast view, is another type to numba and would compile every kernel again)."""
    out = np.ascontiguousarray(a, dtype=dtype)
    return out if out.flags.writeable else out.copy()


@contextmanager
def switched_off():
    """Within this block this thread's calls take the pure path (a fallback for one run)."""
    _THREAD.off = getattr(_THREAD, "off", 0) + 1
    try:
        yield
    finally:
        _THREAD.off -= 1


_THREAD = threading.local()


def cores() -> int:
    """The cores this process may use (``KISEKI_THREADS`` caps it)."""
    try:
        usable = len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        usable = os.cpu_count() or 1
    cap = os.environ.get("KISEKI_THREADS", "")
    return max(1, min(usable, int(cap))) if cap.isdigit() and int(cap) > 0 else usable


def each_run(count: int, work):
    """``work(r)`` for every run ``r < count``, on threads over the usable cores (the kernels
    release the GIL; runs are independent, so the results do not depend on the split).
    Yields each run's result in run order as it is ready (an exception is raised here)."""
    workers = min(count, cores())
    if workers <= 1:
        for r in range(count):
            yield work(r)
        return
    with ThreadPoolExecutor(workers) as pool:
        yield from pool.map(work, range(count))


@dataclass(frozen=True)
class Kernel:
    """A model's constants as the kernels take them (built once per model)."""

    dyn_f: np.ndarray  # (_DYN_F_SIZE,)
    dyn_i: np.ndarray  # (3,) cd, ln(density scale), ln(beta) indices; -1 when absent
    atmosphere: np.ndarray  # (3, B) band base heights, densities, scale heights
    walk_per_s: np.ndarray  # (n,) random-walk variance per second
    walk_per_km: np.ndarray  # (n,) random-walk variance per km of descent
    kind: np.ndarray  # (S,) kind code per column
    dims: np.ndarray  # (S,) values per column
    clock: np.ndarray  # (S,) state index of the column's clock offset, -1 when none
    gate: np.ndarray  # (S,) NIS gate per column


def _index(i) -> int:
    return -1 if i is None else int(i)


def kernel_for(model, sensors: int | None) -> Kernel | None:
    """The kernel constants of ``model`` for ``sensors`` columns (``None``: the dynamics
    alone, for a prediction), or ``None`` when the compiled path does not apply (numba
    missing or switched off, or a model it does not know: another dynamics, density, or
    measurement model)."""
    if not enabled():
        return None
    dyn, meas = model.dynamics, model.measurement
    if type(dyn) is not ReentryDynamics or dyn.density is not exponential_density:
        return None
    if type(meas) is not Measurements or any(k not in KIND_CODES for k in meas.kinds):
        return None
    if sensors is None:
        kinds = meas.kinds
        sensors = len(kinds)
    else:
        kinds = meas.kinds or ("radec",) * sensors
    if len(kinds) != sensors or (meas.clock_index and len(meas.clock_index) != sensors):
        return None
    cache = model.__dict__.setdefault("_kernels", {})
    if sensors not in cache:
        cache[sensors] = _build(model, kinds, sensors)
    return cache[sensors]


def _build(model, kinds, sensors: int) -> Kernel:
    dyn = model.dynamics
    veh = dyn.vehicle
    f = np.zeros(_DYN_F_SIZE)
    f[_Q:_Q + 9] = np.ravel(dyn._q)
    f[_W:_W + 3] = dyn._omega
    f[_DRAG_K], f[_J2_K], f[_LOG_BETA0] = dyn._drag_k, dyn._j2_k, dyn._log_beta0
    f[_CD], f[_CL], f[_J2] = veh.cd, veh.cl, 1.0 if dyn.j2 else 0.0
    f[_MAX_STEP] = model.config.max_step_s
    f[_QA] = model.config.acceleration_noise_m2_s3
    n = model.size
    per_s, per_km = np.zeros(n), np.zeros(n)
    reg = model.config.parameters
    if reg.parameters:
        walk_s, walk_km = reg._walk_variances
        per_s[6:], per_km[6:] = walk_s, walk_km
    thresholds = np.broadcast_to(np.asarray(model.gate_thresholds, dtype=float), (sensors,))
    clock = model.measurement.clock_index or (None,) * sensors
    return Kernel(
        dyn_f=f,
        dyn_i=np.array([_index(dyn.cd_index), _index(dyn.log_density_scale_index),
                        _index(dyn.log_beta_index)], dtype=np.int64),
        atmosphere=np.ascontiguousarray(np.stack([BASE_HEIGHT_M, BASE_DENSITY_KG_M3,
                                                  SCALE_HEIGHT_M])),
        walk_per_s=per_s, walk_per_km=per_km,
        kind=np.array([KIND_CODES[k] for k in kinds], dtype=np.int64),
        dims=np.array([2 if k == "radec" else 1 for k in kinds], dtype=np.int64),
        clock=np.array([_index(i) for i in clock], dtype=np.int64),
        gate=np.ascontiguousarray(thresholds, dtype=float))


# ---------------------------------------------------------------------------------------
# The kernels. ``jit`` is numba's when it is installed; without it these stay plain Python
# functions that nothing calls (kernel_for returns None).

def _jit(fn):
    """numba's ``njit`` with its on-disk cache. Where numba finds no writable cache folder
    (a read-only install without a home folder) the kernels would compile again in every
    process (20 s): then they are left unused and the pure path runs."""
    global numba
    if numba is None:
        return fn
    try:
        return numba.njit(cache=True, nogil=True, error_model="numpy")(fn)
    except RuntimeError:  # "cannot cache function ...: no locator available"
        numba = None
        return fn


@_jit
def _mm(a, b):
    """``a @ b`` for small matrices (loops beat a BLAS call at this size)."""
    m, q = a.shape
    n = b.shape[1]
    out = np.zeros((m, n))
    for i in range(m):
        for k in range(q):
            aik = a[i, k]
            if aik != 0.0:
                for j in range(n):
                    out[i, j] += aik * b[k, j]
    return out


@_jit
def _mt(a, b):
    """``a @ b.T`` for small matrices."""
    m, q = a.shape
    n = b.shape[0]
    out = np.empty((m, n))
    for i in range(m):
        for j in range(n):
            t = 0.0
            for k in range(q):
                t += a[i, k] * b[j, k]
            out[i, j] = t
    return out


@_jit
def _mv(a, v):
    """``a @ v``."""
    m, q = a.shape
    out = np.empty(m)
    for i in range(m):
        t = 0.0
        for k in range(q):
            t += a[i, k] * v[k]
        out[i] = t
    return out


@_jit
def _height_parts(xc, yc, zc):
    p = math.sqrt(xc * xc + yc * yc)
    t = zc * _A_OVER_B / p
    cb = 1.0 / math.sqrt(1.0 + t * t)
    sb = t * cb
    num = zc + _EP2 * WGS84_B_M * sb * sb * sb
    den = p - WGS84_E2 * WGS84_A_M * cb * cb * cb
    inv = 1.0 / math.sqrt(num * num + den * den)
    sl, cl = num * inv, den * inv
    h = p * cl + zc * sl - WGS84_A_M * math.sqrt(1.0 - WGS84_E2 * sl * sl)
    return h, sl, cl, p


@_jit
def _height(x, f):
    xc = f[0] * x[0] + f[1] * x[1] + f[2] * x[2]
    yc = f[3] * x[0] + f[4] * x[1] + f[5] * x[2]
    zc = f[6] * x[0] + f[7] * x[1] + f[8] * x[2]
    return _height_parts(xc, yc, zc)[0]


@_jit
def _density(h, atm):
    # The band whose base is the last at or below h (the first band below its base).
    i = 0
    for b in range(1, atm.shape[1]):
        if atm[0, b] <= h:
            i = b
    rho = atm[1, i] * math.exp(-(h - atm[0, i]) / atm[2, i])
    return rho, -rho / atm[2, i]


@_jit
def _rates(x, f, di, atm, jacobian, rate, jac):
    """``dx/dt`` into ``rate`` (and the Jacobian into ``jac`` when asked)."""
    n = x.shape[0]
    rx, ry, rz, vx, vy, vz = x[0], x[1], x[2], x[3], x[4], x[5]
    wx, wy, wz = f[_W], f[_W + 1], f[_W + 2]
    r2 = rx * rx + ry * ry + rz * rz
    rn = math.sqrt(r2)
    mu_r3 = MU_EARTH_M3_S2 / (r2 * rn)
    xc = f[0] * rx + f[1] * ry + f[2] * rz
    yc = f[3] * rx + f[4] * ry + f[5] * rz
    zc = f[6] * rx + f[7] * ry + f[8] * rz
    pole = (f[6], f[7], f[8])
    r = (rx, ry, rz)
    c5 = 0.0
    g = 0.0
    if f[_J2] != 0.0:
        c5 = f[_J2_K] / (r2 * r2 * rn)
        g = 1.0 - 5.0 * zc * zc / r2
        ff = c5 * g - mu_r3
        e = 2.0 * c5 * zc
        ax, ay, az = ff * rx + e * pole[0], ff * ry + e * pole[1], ff * rz + e * pole[2]
    else:
        ax, ay, az = -mu_r3 * rx, -mu_r3 * ry, -mu_r3 * rz
    h, sl, cl, p = _height_parts(xc, yc, zc)
    rho, drho_dh = _density(h, atm)
    dyn_rho = rho
    if di[1] >= 0:
        dyn_rho = rho * math.exp(x[di[1]])
    if di[2] >= 0:
        dyn_rho = dyn_rho * math.exp(f[_LOG_BETA0] - x[di[2]])
    cd = x[di[0]] if di[0] >= 0 else f[_CD]
    u0 = vx - (wy * rz - wz * ry)
    u1 = vy - (wz * rx - wx * rz)
    u2 = vz - (wx * ry - wy * rx)
    u = (u0, u1, u2)
    speed2 = u0 * u0 + u1 * u1 + u2 * u2
    speed = math.sqrt(speed2)
    k_drag = dyn_rho * cd * f[_DRAG_K]
    ks = k_drag * speed
    a_drag = (-ks * u0, -ks * u1, -ks * u2)
    ax, ay, az = ax + a_drag[0], ay + a_drag[1], az + a_drag[2]
    has_lift = f[_CL] != 0.0
    t1 = (0.0, 0.0, 0.0)
    el = (0.0, 0.0, 0.0)
    a_lift = (0.0, 0.0, 0.0)
    t1r = rp = q_lift = 0.0
    if has_lift:
        t1 = (u0 / speed, u1 / speed, u2 / speed)
        t1r = t1[0] * rx + t1[1] * ry + t1[2] * rz
        rperp = (rx - t1r * t1[0], ry - t1r * t1[1], rz - t1r * t1[2])
        rp = math.sqrt(rperp[0] * rperp[0] + rperp[1] * rperp[1] + rperp[2] * rperp[2])
        el = (rperp[0] / rp, rperp[1] / rp, rperp[2] / rp)
        q_lift = dyn_rho * f[_CL] * f[_DRAG_K] * speed2
        a_lift = (q_lift * el[0], q_lift * el[1], q_lift * el[2])
        ax, ay, az = ax + a_lift[0], ay + a_lift[1], az + a_lift[2]
    for i in range(n):
        rate[i] = 0.0
    rate[0], rate[1], rate[2], rate[3], rate[4], rate[5] = vx, vy, vz, ax, ay, az
    if not jacobian:
        return
    k3 = 3.0 * mu_r3 / r2
    grav = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            grav[i, j] = k3 * r[i] * r[j] - (mu_r3 if i == j else 0.0)
    if f[_J2] != 0.0:
        gc5 = -5.0 * c5 / r2
        gg_p, gg_r = -10.0 * zc / r2, 10.0 * zc * zc / (r2 * r2)
        for i in range(3):
            bracket = g * r[i] + 2.0 * zc * pole[i]
            for j in range(3):
                grad_g = gg_p * pole[j] + gg_r * r[j]
                grav[i, j] = grav[i, j] + bracket * gc5 * r[j] + c5 * (
                    r[i] * grad_g + (g if i == j else 0.0) + 2.0 * pole[i] * pole[j])
    kk = -ks / speed2
    dver = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            dver[i, j] = kk * u[i] * u[j] - (ks if i == j else 0.0)
    nc = (cl * xc / p, cl * yc / p, sl)
    lr = drho_dh / (rho + 1e-300)
    lgrad = np.empty(3)
    for j in range(3):
        lgrad[j] = lr * (f[j] * nc[0] + f[3 + j] * nc[1] + f[6 + j] * nc[2])
    ddir = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            ddir[i, j] = a_drag[i] * lgrad[j]
    if has_lift:
        eye = np.eye(3)
        proj_t1 = np.empty((3, 3))
        proj_e = np.empty((3, 3))
        m = np.empty((3, 3))
        for i in range(3):
            for j in range(3):
                proj_t1[i, j] = eye[i, j] - t1[i] * t1[j]
                proj_e[i, j] = (eye[i, j] - el[i] * el[j]) / rp
                m[i, j] = -(t1r * eye[i, j] + t1[i] * r[j]) / speed
        pe_drp = proj_e @ (m @ proj_t1)
        pe_pt = proj_e @ proj_t1
        kq = 2.0 * q_lift / speed2
        for i in range(3):
            for j in range(3):
                dver[i, j] = dver[i, j] + el[i] * kq * u[j] + q_lift * pe_drp[i, j]
                ddir[i, j] = ddir[i, j] + a_lift[i] * lgrad[j] + q_lift * pe_pt[i, j]
    omx = np.array([[0.0, -wz, wy], [wz, 0.0, -wx], [-wy, wx, 0.0]])
    for i in range(n):
        for j in range(n):
            jac[i, j] = 0.0
    jac[0, 3] = jac[1, 4] = jac[2, 5] = 1.0
    for i in range(3):
        for j in range(3):
            dvo = dver[i, 0] * omx[0, j] + dver[i, 1] * omx[1, j] + dver[i, 2] * omx[2, j]
            jac[3 + i, j] = grav[i, j] + ddir[i, j] - dvo
            jac[3 + i, 3 + j] = dver[i, j]
    if di[0] >= 0:
        for i in range(3):
            jac[3 + i, di[0]] = a_drag[i] / cd
    for which in (1, 2):
        index = di[which]
        if index >= 0:
            sign = 1.0 if which == 1 else -1.0
            for i in range(3):
                jac[3 + i, index] = sign * (a_drag[i] + a_lift[i])


@_jit
def _rk4_transition(x, dt, f, di, atm):
    n = x.shape[0]
    k1 = np.empty(n)
    k2 = np.empty(n)
    k3 = np.empty(n)
    k4 = np.empty(n)
    a = np.empty((n, n))
    _rates(x, f, di, atm, False, k1, a)
    _rates(x + (0.5 * dt) * k1, f, di, atm, True, k2, a)
    _rates(x + (0.5 * dt) * k2, f, di, atm, False, k3, a)
    _rates(x + dt * k3, f, di, atm, False, k4, a)
    x_new = x + (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    ah = a * dt
    ah2 = _mm(ah, ah)
    eye = np.eye(n)
    phi = (ah + eye) + _mm(ah2, ah2 * (1.0 / 24.0) + ah * (1.0 / 6.0) + 0.5 * eye)
    return x_new, phi


@_jit
def _substeps(duration_s, max_step_s):
    """``(steps, step)``; steps 0 when the pure path would refuse (it raises there)."""
    if not (math.isfinite(duration_s) and math.isfinite(max_step_s) and max_step_s > 0):
        return 0, 0.0
    steps = abs(duration_s) / max_step_s
    if steps > MAX_SUBSTEPS:
        return 0, 0.0
    k = max(1, int(math.ceil(steps - 1e-9)))
    return k, duration_s / k


@_jit
def _propagate_stm(x, dt, f, di, atm):
    """State and transition matrix after ``dt`` (``propagate_stm``); ``ok`` False where the
    pure path refuses the step count."""
    steps, h = _substeps(dt, f[_MAX_STEP])
    if steps == 0:
        return x.copy(), np.eye(x.shape[0]), False
    xf, phi = _rk4_transition(x, h, f, di, atm)
    for _ in range(steps - 1):
        xf, step = _rk4_transition(xf, h, f, di, atm)
        phi = _mm(step, phi)
    return xf, phi, True


@_jit
def _add_noise(p, x_from, x_to, dt, f, per_s, per_km):
    """``Model.add_process_noise``: the random walks and the acceleration noise, into ``p``."""
    n = p.shape[0]
    descent = abs(_height(x_from, f) - _height(x_to, f)) / 1e3
    for i in range(6, n):
        p[i, i] += per_s[i] * abs(dt) + per_km[i] * descent
    qa = f[_QA]
    if qa > 0.0:
        a = abs(dt)
        for i in range(3):
            p[i, i] += qa * a ** 3 / 3.0
            p[i, 3 + i] += qa * a ** 2 / 2.0
            p[3 + i, i] += qa * a ** 2 / 2.0
            p[3 + i, 3 + i] += qa * a


@_jit
def _finite(x, p):
    for i in range(x.shape[0]):
        if not math.isfinite(x[i]):
            return False
        for j in range(p.shape[1]):
            if not math.isfinite(p[i, j]):
                return False
    return True


@_jit
def _predict(x, p, dt, about, has_about, f, di, atm, per_s, per_km):
    """Mean, covariance and cross covariance after ``dt`` (``ekf.predict``); ``ok`` False
    on a failure."""
    if dt == 0.0:
        return x.copy(), p.copy(), p.copy(), True
    at = about if has_about else x
    xf, phi, ok = _propagate_stm(at, dt, f, di, atm)
    if not ok:
        return x.copy(), p.copy(), p.copy(), False
    xn = xf + _mv(phi, x - at) if has_about else xf
    cross = _mt(p, phi)
    pn = _mm(phi, cross)
    _add_noise(pn, at, xf, dt, f, per_s, per_km)
    return xn, pn, cross, _finite(xn, pn)


@_jit
def _wrap(a):
    return math.pi - (math.pi - a) % (2.0 * math.pi)


@_jit
def _cholesky_solve(a, b):
    """Solve ``a x = b`` for symmetric positive definite ``a`` (in place of a copy);
    ``ok`` False when a pivot is not positive."""
    m = a.shape[0]
    low = np.zeros((m, m))
    for j in range(m):
        s = a[j, j]
        for k in range(j):
            s -= low[j, k] * low[j, k]
        if not (s > 0.0):
            return b, False
        d = math.sqrt(s)
        low[j, j] = d
        for i in range(j + 1, m):
            t = a[i, j]
            for k in range(j):
                t -= low[i, k] * low[j, k]
            low[i, j] = t / d
    out = b.copy()
    cols = b.shape[1]
    for c in range(cols):
        for i in range(m):
            t = out[i, c]
            for k in range(i):
                t -= low[i, k] * out[k, c]
            out[i, c] = t / low[i, i]
        for i in range(m - 1, -1, -1):
            t = out[i, c]
            for k in range(i + 1, m):
                t -= low[k, i] * out[k, c]
            out[i, c] = t / low[i, i]
    return out, True


@_jit
def _spd_inverse(a):
    """The inverse of a symmetric positive definite matrix by Cholesky; ``ok`` False where
    it is not one."""
    return _cholesky_solve(a, np.eye(a.shape[0]))


@_jit
def _measure(lin, site, axes, kind, dims, clock, m):
    """Predicted values ``(S, M)`` and their Jacobian ``(S M, n)`` at the state ``lin``
    (``Measurements.evaluate``), and whether it depends on position alone."""
    n = lin.shape[0]
    s_count = site.shape[0]
    k_rows = s_count * m
    pred = np.zeros((s_count, m))
    hmat = np.zeros((k_rows, n))
    position_only = True
    for s in range(s_count):
        ci = clock[s]
        dtc = lin[ci] if ci >= 0 else 0.0
        if ci >= 0:
            position_only = False
        rho0 = lin[0] + lin[3] * dtc - site[s, 0]
        rho1 = lin[1] + lin[4] * dtc - site[s, 1]
        rho2 = lin[2] + lin[5] * dtc - site[s, 2]
        jr = np.zeros((2, 3))
        if kind[s] == 0:
            p2 = rho0 * rho0 + rho1 * rho1
            pr = math.sqrt(p2)
            inv_p2 = 1.0 / p2
            r2 = p2 + rho2 * rho2
            kk = -rho2 / (pr * r2)
            pred[s, 0] = math.atan2(rho1, rho0) % (2.0 * math.pi)
            pred[s, 1] = math.atan2(rho2, pr)
            jr[0, 0] = -rho1 * inv_p2
            jr[0, 1] = rho0 * inv_p2
            jr[1, 0] = rho0 * kk
            jr[1, 1] = rho1 * kk
            jr[1, 2] = pr / r2
        else:
            e = axes[s, 0, 0] * rho0 + axes[s, 0, 1] * rho1 + axes[s, 0, 2] * rho2
            no = axes[s, 1, 0] * rho0 + axes[s, 1, 1] * rho1 + axes[s, 1, 2] * rho2
            h2 = e * e + no * no
            pred[s, 0] = math.atan2(e, no) % (2.0 * math.pi)
            for j in range(3):
                jr[0, j] = (no * axes[s, 0, j] - e * axes[s, 1, j]) / h2
        for c in range(dims[s]):
            row = s * m + c
            for j in range(3):
                hmat[row, j] = jr[c, j]
            if ci >= 0:
                for j in range(3):
                    hmat[row, 3 + j] = jr[c, j] * dtc
                hmat[row, ci] = jr[c, 0] * lin[3] + jr[c, 1] * lin[4] + jr[c, 2] * lin[5]
    return pred, hmat, position_only


@_jit
def _variance(pred, sigma, kind):
    """Noise variances ``(S, M)`` (``Measurements.variance``; 1 in padded entries)."""
    s_count, m = pred.shape
    rdiag = np.ones((s_count, m))
    for s in range(s_count):
        s2 = sigma[s] * sigma[s]
        if kind[s] == 0:
            cd = math.cos(pred[s, 1])
            rdiag[s, 0] = s2 / (cd * cd)
            rdiag[s, 1] = s2
        else:
            rdiag[s, 0] = s2
    return rdiag


@_jit
def _update(xp, pp, site, observed, sigma, valid, axes, about, has_about, kind, dims,
            clock, gate):
    """The gated Joseph-form update at one epoch (see ``ekf.update``)."""
    n = xp.shape[0]
    s_count, m = observed.shape
    k_rows = s_count * m
    lin = about if has_about else xp
    pred, hmat, position_only = _measure(lin, site, axes, kind, dims, clock, m)
    # Innovations (angles wrapped), linearised about ``about`` when given.
    y = np.zeros((s_count, m))
    rdiag = _variance(pred, sigma, kind)
    for s in range(s_count):
        if valid[s]:
            for c in range(m):
                d = observed[s, c] - pred[s, c]
                wrapped = c == 0
                y[s, c] = _wrap(d) if wrapped else d
            if has_about:
                for c in range(m):
                    row = s * m + c
                    t = 0.0
                    for j in range(n):
                        t += hmat[row, j] * (xp[j] - about[j])
                    y[s, c] -= t
    cols = 3 if position_only else n
    hp = np.zeros((k_rows, n))
    for i in range(k_rows):
        for j in range(n):
            t = 0.0
            for k in range(cols):
                t += hmat[i, k] * pp[k, j]
            hp[i, j] = t
    pzz = np.zeros((k_rows, k_rows))
    for i in range(k_rows):
        for j in range(k_rows):
            t = 0.0
            for k in range(cols):
                t += hp[i, k] * hmat[j, k]
            pzz[i, j] = t
    # Each sensor's NIS over its own block (closed forms for one and two values).
    pd = np.empty((s_count, m))
    nis_s = np.empty(s_count)
    for s in range(s_count):
        for c in range(m):
            pd[s, c] = pzz[s * m + c, s * m + c] + rdiag[s, c]
        if m == 1:
            nis_s[s] = y[s, 0] ** 2 / pd[s, 0]
        else:
            b00, b11 = pd[s, 0], pd[s, 1]
            b01 = pzz[s * m, s * m + 1]
            nis_s[s] = (b11 * y[s, 0] ** 2 - 2.0 * b01 * y[s, 0] * y[s, 1]
                        + b00 * y[s, 1] ** 2) / (b00 * b11 - b01 * b01)
    status = np.empty(s_count, dtype=np.int8)
    mask = np.zeros(k_rows)
    dof = 0
    for s in range(s_count):
        if not valid[s]:
            status[s] = 1
        elif nis_s[s] > gate[s]:
            status[s] = 2
        else:
            status[s] = 0
            dof += dims[s]
            for c in range(dims[s]):
                mask[s * m + c] = 1.0
    s_mat = np.empty((k_rows, k_rows))
    rhs = np.empty((k_rows, n + 1))
    yv = np.empty(k_rows)
    noise = np.empty(k_rows)
    for i in range(k_rows):
        yv[i] = y[i // m, i % m] * mask[i]
        noise[i] = rdiag[i // m, i % m] * mask[i]
        for j in range(k_rows):
            s_mat[i, j] = pzz[i, j] * (mask[i] * mask[j])
        s_mat[i, i] += rdiag[i // m, i % m] if mask[i] > 0.0 else 1.0
        for j in range(n):
            rhs[i, j] = hp[i, j] * mask[i]
        rhs[i, n] = yv[i]
    sol, ok = _cholesky_solve(s_mat, rhs)
    x_new = xp.copy()
    p_new = pp.copy()
    nis = 0.0
    if not ok:
        return x_new, p_new, y, pd, nis_s, status, nis, dof, False
    gain = np.empty((n, k_rows))
    for i in range(k_rows):
        nis += yv[i] * sol[i, n]
        for j in range(n):
            gain[j, i] = sol[i, j]
    for j in range(n):
        t = 0.0
        for i in range(k_rows):
            t += gain[j, i] * yv[i]
        x_new[j] = xp[j] + t
    ikh = np.eye(n)
    for i in range(n):
        for j in range(cols):
            t = 0.0
            for r in range(k_rows):
                t += gain[i, r] * hmat[r, j] * mask[r]
            ikh[i, j] -= t
    gn = gain * noise
    pj = _mt(_mm(ikh, pp), ikh) + _mt(gn, gain)
    for i in range(n):
        for j in range(n):
            p_new[i, j] = 0.5 * (pj[i, j] + pj[j, i])
    ok = _finite(x_new, p_new)
    for s in range(s_count):
        for c in range(m):
            pd[s, c] = math.sqrt(pd[s, c])
    return x_new, p_new, y, pd, nis_s, status, nis, dof, ok


@_jit
def _arc(start, t0, x0, p0, t_s, site, values, sigma, valid, axes, about0, about, has_about,
         f, di, atm, per_s, per_km, kind, dims, clock, gate,
         o_xp, o_pp, o_cross, o_x, o_p, o_inn, o_sig, o_nis_s, o_status, o_nis, o_dof):
    """Epochs ``start ..`` of a single run from ``x0``, ``p0`` at ``t0``, into the output
    arrays ``(K, ...)``; returns the first epoch that failed (the pure step runs it) or the
    number of epochs when all went through. ``about`` ``(K, n)`` (with ``about0`` before
    the first epoch) is the trajectory the iterated smoother linearises about; ``axes``
    has one entry per epoch or a single one."""
    k_count = t_s.shape[0]
    x, p, t = x0, p0, t0
    for k in range(start, k_count):
        if has_about:
            ref = about0 if k == 0 else about[k - 1]
        else:
            ref = x0
        xp, pp, cross, ok = _predict(x, p, t_s[k] - t, ref, has_about, f, di, atm, per_s,
                                     per_km)
        if not ok:
            return k
        ab = about[k] if has_about else xp
        xn, pn, inn, sig, nis_s, status, nis, dof, ok = _update(
            xp, pp, site[k], values[k], sigma[k], valid[k], axes[min(k, axes.shape[0] - 1)],
            ab, has_about, kind, dims, clock, gate)
        if not ok:
            return k
        o_xp[k] = xp
        o_pp[k] = pp
        o_cross[k] = cross
        o_x[k] = xn
        o_p[k] = pn
        o_inn[k] = inn
        o_sig[k] = sig
        o_nis_s[k] = nis_s
        o_status[k] = status
        o_nis[k] = nis
        o_dof[k] = dof
        x, p, t = xn, pn, t_s[k]
    return k_count


@_jit
def _crlb(truth, t0, t_s, p0, site, sigma, valid, axes, f, di, atm, per_s, per_km, kind,
          dims, clock, o_pf, o_pp, o_cross):
    """The PCRLB recursion of one true trajectory ``(K, n)`` (``bound.posterior_crlb``);
    returns the first epoch whose propagation failed, or ``K``."""
    k_count, n = truth.shape
    m = 2 if np.any(dims == 2) else 1
    info, ok = _spd_inverse(p0)
    if not ok:
        return 0
    p_post = p0.copy()
    x_prev = truth[0]
    t_prev = t0
    for k in range(k_count):
        dt = t_s[k] - t_prev
        if dt != 0.0:
            _, phi, ok = _propagate_stm(x_prev, dt, f, di, atm)
            if not ok:
                return k
            q = np.zeros((n, n))
            _add_noise(q, x_prev, truth[k], dt, f, per_s, per_km)
            cross = _mt(p_post, phi)
            pp = _mm(phi, cross) + q
            o_cross[k] = cross
            info, ok = _spd_inverse(pp)  # (Q + F J^-1 F^T)^-1
            if not ok:
                return k
        else:
            pp = p_post.copy()
            o_cross[k] = pp
        o_pp[k] = pp
        ax = axes[min(k, axes.shape[0] - 1)]
        pred, hmat, _ = _measure(truth[k], site[k], ax, kind, dims, clock, m)
        rdiag = _variance(pred, sigma[k], kind)
        for s in range(site.shape[1]):
            if valid[k, s]:
                for c in range(dims[s]):
                    row = s * m + c
                    w = 1.0 / rdiag[s, c]
                    for i in range(n):
                        hi = hmat[row, i] * w
                        if hi != 0.0:
                            for j in range(n):
                                info[i, j] += hi * hmat[row, j]
        pk, ok = _spd_inverse(info)
        if not ok:
            return k
        p_post = 0.5 * (pk + pk.T)
        o_pf[k] = p_post
        x_prev = truth[k]
        t_prev = t_s[k]
    return k_count


@_jit
def _below_floor(p, floor):
    """Which covariances ``(N, n, n)`` have a correlation matrix with an eigenvalue below
    ``floor`` or are not finite (``health.hold_to_floor``'s test, one matrix at a time):
    Cholesky of ``R - floor I`` fails."""
    count, n = p.shape[0], p.shape[1]
    out = np.zeros(count, dtype=np.bool_)
    r = np.empty((n, n))
    d = np.empty(n)
    for c in range(count):
        bad = False
        for i in range(n):
            v = p[c, i, i]
            d[i] = math.sqrt(v) if v > 0.0 else 1.0
        for i in range(n):
            for j in range(n):
                a, b = p[c, i, j], p[c, j, i]
                if not (math.isfinite(a) and math.isfinite(b)):
                    bad = True
                r[i, j] = 0.5 * (a + b) / (d[i] * d[j])
            r[i, i] -= floor
        if not bad:
            for j in range(n):
                s = r[j, j]
                for k in range(j):
                    s -= r[j, k] * r[j, k]
                if not (s > 0.0):
                    bad = True
                    break
                s = math.sqrt(s)
                r[j, j] = s
                for i in range(j + 1, n):
                    t = r[i, j]
                    for k in range(j):
                        t -= r[i, k] * r[j, k]
                    r[i, j] = t / s
        out[c] = bad
    return out


@_jit
def _rts(p, p_pred, cross, x, x_pred, has_mean, floor, o_x, o_p):
    """The RTS backward recursion of one run (``smoother.rts``): gains on the correlation
    matrix of ``P_{k+1|k}`` held to ``floor`` where it is below it, Joseph-form covariance.
    ``o_p`` must hold ``p`` on entry (``o_x`` ``x`` when ``has_mean``). Returns -1, or the
    epoch whose (floored) correlation matrix did not factor (the pure path runs that run)."""
    k_count, n = p.shape[0], p.shape[1]
    d = np.empty(n)
    r = np.empty((n, n))
    for k in range(k_count - 2, -1, -1):
        pp = p_pred[k + 1]
        c = cross[k + 1]
        finite = True
        for i in range(n):
            v = pp[i, i]
            d[i] = math.sqrt(v) if v > 0.0 else 1.0
        for i in range(n):
            for j in range(n):
                if not (math.isfinite(pp[i, j]) and math.isfinite(pp[j, i])):
                    finite = False
                r[i, j] = 0.5 * (pp[i, j] / (d[i] * d[j]) + pp[j, i] / (d[j] * d[i]))
        if finite:
            shifted = r - floor * np.eye(n)
            _, ok = _cholesky_solve(shifted, np.zeros((n, 1)))
            if not ok:  # below the floor: raise the small eigenvalues to it
                w, v = np.linalg.eigh(r)
                for i in range(n):
                    w[i] = max(w[i], floor)
                rf = (v * w) @ v.T
                r = 0.5 * (rf + rf.T)
            rhs = np.empty((n, n))
            for i in range(n):
                for j in range(n):
                    rhs[i, j] = c[j, i] / d[i]
            gt, ok = _cholesky_solve(r, rhs)
            if not ok:
                return k
            for i in range(n):
                for j in range(n):
                    gt[i, j] /= d[i]
        else:  # a diverged pass: NaN gains (the checks report it)
            gt = np.full((n, n), np.nan)
        g = np.ascontiguousarray(gt.T)
        gc = _mt(g, c)
        joint = p[k] - gc - gc.T + _mm(_mm(g, pp), gt)
        if has_mean:
            o_x[k] = x[k] + _mv(g, o_x[k + 1] - x_pred[k + 1])
        ps = joint + _mm(_mm(g, o_p[k + 1]), gt)
        o_p[k] = 0.5 * (ps + ps.T)
    return -1


def cold() -> bool:
    """True when the kernels have not been compiled into numba's cache on this machine yet
    (the first run after an install or an update): the commands say so, since it takes
    about 20 s. Reads numba's cache index of the arc kernel; unknown means not cold."""
    if not enabled():
        return False
    try:
        return not os.path.exists(_arc._cache._cache_file._index_path)
    except (AttributeError, OSError):
        return False


#: What the commands print when :func:`cold` is True.
COLD_NOTICE = ("kiseki: compiling the filter kernels for this machine (once after an install "
               "or an update, about 20 s)")
