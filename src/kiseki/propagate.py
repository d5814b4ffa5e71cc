"""Propagation: fixed-step RK4 of the state with its state transition matrix, and events.

The state takes classical RK4 steps; each step's transition matrix is ``exp(A_mid dt)`` with
the Jacobian near the step midpoint (see :func:`rk4_transition`): second-order accurate, not
the exact derivative of the RK4 map (within 0.2 % of it, tested against the variational
equations integrated by ``scipy.integrate.solve_ivp``).
Step error and convergence order are checked in ``tests/test_propagate.py``; at the default
0.25 s step it is centimetres over a Hayabusa arc, far below any filter uncertainty.

The kernels (:func:`rk4_step`, :func:`rk4_transition`, :func:`propagate_state`,
:func:`transition`) are the one implementation; :func:`propagate` and :func:`propagate_stm`
are their forms for states ``(..., n)`` (on threads over the cores).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from kiseki.dynamics import ReentryDynamics, rates
from kiseki.errors import InputError
from kiseki.numerics import cores, each_run, flat, jit, mm

#: Default largest RK4 step, s.
DEFAULT_MAX_STEP_S = 0.25
#: The most RK4 steps one propagation takes (about four minutes with the transition matrix
#: on the 2-core VM): more is a mistyped epoch or step size, refused rather than run for
#: hours (issue 10).
MAX_SUBSTEPS = 2_000_000


@jit(inner=True)
def _stage(x, h, k, out):
    """``out = x + h k``: the state at an RK4 stage."""
    for i in range(x.shape[0]):
        out[i] = x[i] + h * k[i]


@jit(inner=True)
def _combine(x, dt, k1, k2, k3, k4):
    """``x + dt / 6 (k1 + 2 k2 + 2 k3 + k4)``: the RK4 step."""
    out = np.empty(x.shape[0])
    for i in range(x.shape[0]):
        out[i] = x[i] + (dt / 6.0) * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
    return out


@jit(inner=True)
def _rk4(x, dt, f, di, atm, walk, jacobian, a):
    """The classical RK4 step of ``x`` over ``dt``; with ``jacobian``, the dynamics' Jacobian
    at the second stage (near the step midpoint) into ``a``."""
    n = x.shape[0]
    k1, k2, k3, k4, y = np.empty(n), np.empty(n), np.empty(n), np.empty(n), np.empty(n)
    rates(x, f, di, atm, walk, False, k1, a)
    _stage(x, 0.5 * dt, k1, y)
    rates(y, f, di, atm, walk, jacobian, k2, a)
    _stage(x, 0.5 * dt, k2, y)
    rates(y, f, di, atm, walk, False, k3, a)
    _stage(x, dt, k3, y)
    rates(y, f, di, atm, walk, False, k4, a)
    return _combine(x, dt, k1, k2, k3, k4)


@jit(inner=True)
def rk4_step(x, dt, f, di, atm, walk):
    """One classical RK4 step of length ``dt`` (s) of the state ``x`` ``(n,)``."""
    return _rk4(x, dt, f, di, atm, walk, False, np.empty((1, 1)))


@jit(inner=True)
def rk4_transition(x, dt, f, di, atm, walk):
    """One RK4 step of the state ``(n,)`` and the transition matrix of the step.

    The state takes the classical RK4 step. The transition matrix of the step is
    ``exp(A_mid dt)`` (4th-order series, ``I + A h + (A h)^2 (I/2 + A h / 6 + (A h)^2 / 24)``),
    ``A_mid`` being the Jacobian at the second RK4 stage, near the step midpoint: the
    midpoint rule of the variational equation, whose local error is third order in ``dt``
    (first Magnus term). The Jacobian costs one evaluation per step instead of four.
    """
    n = x.shape[0]
    a = np.empty((n, n))
    x_new = _rk4(x, dt, f, di, atm, walk, True, a)
    ah = np.empty((n, n))
    for i in range(n):
        for j in range(n):
            ah[i, j] = a[i, j] * dt
    ah2 = mm(ah, ah)
    inner = np.empty((n, n))
    for i in range(n):
        for j in range(n):
            inner[i, j] = ah2[i, j] * (1.0 / 24.0) + ah[i, j] * (1.0 / 6.0) + (
                0.5 if i == j else 0.0)
    series = mm(ah2, inner)
    phi = np.empty((n, n))
    for i in range(n):
        for j in range(n):
            phi[i, j] = (ah[i, j] + (1.0 if i == j else 0.0)) + series[i, j]
    return x_new, phi


@jit
def _stage_many(x, h, k, out):
    for b in range(x.shape[0]):
        _stage(x[b], h[b], k[b], out[b])


@jit
def _combine_many(x, dt, k1, k2, k3, k4, out):
    for b in range(x.shape[0]):
        out[b] = _combine(x[b], dt[b], k1[b], k2[b], k3[b], k4[b])


def rk4_with(rates, x: np.ndarray, dt: np.ndarray, k1: np.ndarray | None = None
             ) -> np.ndarray:
    """One classical RK4 step of states ``(N, n)``, each over its own ``dt`` ``(N,)``, with
    any rates function ``rates(x (N, n)) -> (N, n)`` (the descent's, in numpy); ``k1`` the
    rates at ``x`` when the caller has them. The same stage and step kernels as the
    dynamics' own :func:`rk4_step`."""
    x, dt = flat(x, 1), flat(dt, 0)
    k1 = flat(rates(x) if k1 is None else k1, 1)
    y = np.empty(x.shape)
    _stage_many(x, 0.5 * dt, k1, y)
    k2 = flat(rates(y), 1)
    _stage_many(x, 0.5 * dt, k2, y)
    k3 = flat(rates(y), 1)
    _stage_many(x, dt, k3, y)
    k4 = flat(rates(y), 1)
    out = np.empty(x.shape)
    _combine_many(x, dt, k1, k2, k3, k4, out)
    return out


@jit
def substeps(duration_s, max_step_s):
    """``(steps, step)`` of a propagation over ``duration_s`` in equal steps of at most
    ``max_step_s``; ``steps`` 0 where it is refused (not finite, or more than
    :data:`MAX_SUBSTEPS`)."""
    if not (math.isfinite(duration_s) and math.isfinite(max_step_s) and max_step_s > 0):
        return 0, 0.0
    steps = abs(duration_s) / max_step_s
    if steps > MAX_SUBSTEPS:
        return 0, 0.0
    k = max(1, int(math.ceil(steps - 1e-9)))
    return k, duration_s / k


@jit(inner=True)
def propagate_state(x, dt, max_step_s, f, di, atm, walk):
    """State after ``dt`` (``ok`` False where :func:`substeps` refuses it)."""
    steps, h = substeps(dt, max_step_s)
    if steps == 0:
        return x.copy(), False
    xf = x.copy()
    for _ in range(steps):
        xf = rk4_step(xf, h, f, di, atm, walk)
    return xf, True


@jit(inner=True)
def transition(x, dt, max_step_s, f, di, atm, walk):
    """State and transition matrix ``dx(t+T)/dx(t)`` after ``dt``; ``ok`` False where
    :func:`substeps` refuses it."""
    steps, h = substeps(dt, max_step_s)
    if steps == 0:
        return x.copy(), np.eye(x.shape[0]), False
    xf, phi = rk4_transition(x, h, f, di, atm, walk)
    for _ in range(steps - 1):
        xf, step = rk4_transition(xf, h, f, di, atm, walk)
        phi = mm(step, phi)
    return xf, phi, True


@jit
def _propagate_many(x, dt, max_step_s, f, di, atm, walks, out):
    for b in range(x.shape[0]):
        out[b], _ = propagate_state(x[b], dt, max_step_s, f, di, atm,
                                    walks[min(b, walks.shape[0] - 1)])


@jit
def _transition_many(x, dt, max_step_s, f, di, atm, walks, out_x, out_phi):
    for b in range(x.shape[0]):
        out_x[b], out_phi[b], _ = transition(x[b], dt, max_step_s, f, di, atm,
                                             walks[min(b, walks.shape[0] - 1)])


def check_steps(duration_s, max_step_s: float) -> None:
    """Raise the located :class:`~kiseki.errors.InputError` where a propagation over
    ``duration_s`` (any shape) would be refused by :func:`substeps`."""
    for d in np.ravel(np.asarray(duration_s, dtype=float)):
        if substeps(float(d), float(max_step_s))[0] == 0:
            steps = abs(d) / max_step_s if max_step_s > 0 else math.inf
            if not (np.isfinite(d) and np.isfinite(max_step_s) and max_step_s > 0):
                raise InputError(f"cannot propagate {d} s in steps of {max_step_s} s "
                                 "(finite numbers expected); check the epochs and max_step_s")
            raise InputError(f"propagating {d:.6g} s in steps of at most {max_step_s:g} s "
                             f"takes {steps:.3g} RK4 steps (the limit is {MAX_SUBSTEPS:.0e}: "
                             "hours of computing); check the epochs and max_step_s")


def _on_cores(kernel, dyn: ReentryDynamics, x: np.ndarray, duration_s: float,
              max_step_s: float, *outs: np.ndarray) -> None:
    """``kernel`` (a ``_..._many`` loop) over the states ``x`` ``(N, n)`` into ``outs``, in
    one chunk per usable core (each state with its own density walk where it has one)."""
    check_steps(duration_s, max_step_s)
    walks = dyn.walks_for((x.shape[0],))
    parts = min(x.shape[0], cores()) if x.shape[0] >= 8 else 1
    edges = np.linspace(0, x.shape[0], parts + 1).astype(int)

    def work(i: int) -> None:
        a, b = edges[i], edges[i + 1]
        kernel(x[a:b], float(duration_s), float(max_step_s), dyn.f, dyn.di, dyn.atm,
               walks if walks.shape[0] == 1 else walks[a:b], *(o[a:b] for o in outs))

    for _ in each_run(parts, work):
        pass


def propagate(dyn: ReentryDynamics, x: np.ndarray, duration_s: float,
              max_step_s: float = DEFAULT_MAX_STEP_S) -> np.ndarray:
    """State after ``duration_s`` (may be negative): RK4, equal steps of at most ``max_step_s``."""
    x = np.asarray(x, dtype=float)
    xf = flat(x, 1)
    out = np.empty(xf.shape)
    _on_cores(_propagate_many, dyn, xf, duration_s, max_step_s, out)
    return out.reshape(x.shape)


def propagate_stm(dyn: ReentryDynamics, x: np.ndarray, duration_s: float,
                  max_step_s: float = DEFAULT_MAX_STEP_S) -> tuple[np.ndarray, np.ndarray]:
    """State and transition matrix ``dx(t+T)/dx(t)`` after ``duration_s``."""
    x = np.asarray(x, dtype=float)
    xf = flat(x, 1)
    out_x, out_phi = np.empty(xf.shape), np.empty(xf.shape + x.shape[-1:])
    _on_cores(_transition_many, dyn, xf, duration_s, max_step_s, out_x, out_phi)
    return out_x.reshape(x.shape), out_phi.reshape(x.shape + x.shape[-1:])


@dataclass(frozen=True)
class Crossing:
    """Where each trajectory crosses a height going down.

    Attributes
    ----------
    t_s:
        Time of the crossing after the start, ``(...)``; NaN where it was not reached.
    x:
        State at the crossing, ``(..., n)``.
    """

    t_s: np.ndarray
    x: np.ndarray


def descend_to_height(dyn: ReentryDynamics, x0: np.ndarray, height_m: float, *,
                      step_s: float = DEFAULT_MAX_STEP_S, max_duration_s: float = 3600.0
                      ) -> Crossing:
    """Propagate until each trajectory first descends through ``height_m`` (an event).

    RK4 steps of ``step_s`` (:func:`propagate`); the step that brackets the crossing is
    refined by bisection on RK4 sub-steps to 1 us. Use ``height_m = 0`` for ground impact
    on the ellipsoid.
    """
    x = np.asarray(x0, dtype=float)
    batch = x.shape[:-1]
    t_hit = np.full(batch, np.nan)
    x_hit = np.full(x.shape, np.nan)
    t = 0.0
    done = dyn.height_m(x) <= height_m
    t_hit[done] = 0.0
    x_hit[done] = x[done]
    bisections = int(np.ceil(np.log2(step_s / 1e-6)))
    while not np.all(done) and t < max_duration_s:
        x_new = propagate(dyn, x, step_s, step_s)
        crossed = (dyn.height_m(x_new) <= height_m) & ~done
        for i in zip(*np.nonzero(crossed), strict=True) if batch else ([()] if crossed else []):
            lo, hi = 0.0, step_s
            for _ in range(bisections):
                mid = 0.5 * (lo + hi)
                if dyn.height_m(propagate(dyn, x[i], mid, mid)) <= height_m:
                    hi = mid
                else:
                    lo = mid
            t_hit[i] = t + hi
            x_hit[i] = propagate(dyn, x[i], hi, hi)
        done = done | crossed
        x = x_new
        t += step_s
    return Crossing(t_hit, x_hit)
