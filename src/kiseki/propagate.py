"""Propagation: fixed-step RK4 of the state with its state transition matrix, and events.

The state takes classical RK4 steps; each step's transition matrix is ``exp(A_mid dt)`` with
the Jacobian near the step midpoint (see :func:`rk4_transition`): second-order accurate, not
the exact derivative of the RK4 map (within 0.2 % of it, tested).
Step error and convergence order are checked in ``tests/test_propagate.py``; at the default
0.25 s step it is centimetres over a Hayabusa arc, far below any filter uncertainty.

Everything is vectorised over leading axes of ``x`` ``(..., n)``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from kiseki.errors import InputError

#: Default largest RK4 step, s.
DEFAULT_MAX_STEP_S = 0.25


class Dynamics(Protocol):
    """What a propagator needs of a dynamics model (:class:`~kiseki.dynamics.ReentryDynamics`)."""

    @property
    def size(self) -> int: ...

    def rates(self, x: np.ndarray) -> np.ndarray: ...

    def rates_and_jacobian(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]: ...

    def height_m(self, x: np.ndarray) -> np.ndarray: ...


def rk4_step(dyn: Dynamics, x: np.ndarray, dt: float) -> np.ndarray:
    """One classical RK4 step of length ``dt`` (s)."""
    k1 = dyn.rates(x)
    k2 = dyn.rates(x + 0.5 * dt * k1)
    k3 = dyn.rates(x + 0.5 * dt * k2)
    k4 = dyn.rates(x + dt * k3)
    return x + (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


def rk4_transition(dyn: Dynamics, x: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """One RK4 step of the state ``(..., n)`` and the transition matrix of the step.

    The state takes the classical RK4 step. The transition matrix of the step is
    ``exp(A_mid dt)`` (4th-order series), ``A_mid`` being the Jacobian at the second RK4
    stage, near the step midpoint: the midpoint rule of the variational equation, whose
    local error is third order in ``dt`` (first Magnus term). The Jacobian costs one
    evaluation per step instead of four.
    """
    k1 = dyn.rates(x)
    k2, a = dyn.rates_and_jacobian(x + (0.5 * dt) * k1)
    k3 = dyn.rates(x + (0.5 * dt) * k2)
    k4 = dyn.rates(x + dt * k3)
    x_new = x + (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    ah = a * dt
    ah2 = ah @ ah
    eye = _eye(x.shape[-1])
    phi = (ah + eye) + ah2 @ (ah2 * (1.0 / 24.0) + ah * (1.0 / 6.0) + 0.5 * eye)
    return x_new, phi


_EYES: dict[int, np.ndarray] = {}


def _eye(n: int) -> np.ndarray:
    """A cached read-only identity matrix."""
    if n not in _EYES:
        e = np.eye(n)
        e.flags.writeable = False
        _EYES[n] = e
    return _EYES[n]


#: The most RK4 steps one propagation takes (about four minutes with the transition matrix
#: on the 2-core VM): more is a mistyped epoch or step size, refused rather than run for
#: hours (issue 10).
MAX_SUBSTEPS = 2_000_000


def _substeps(duration_s: float, max_step_s: float) -> tuple[int, float]:
    if not (np.isfinite(duration_s) and np.isfinite(max_step_s) and max_step_s > 0):
        raise InputError(f"cannot propagate {duration_s} s in steps of {max_step_s} s "
                         "(finite numbers expected); check the epochs and max_step_s")
    steps = abs(duration_s) / max_step_s
    if steps > MAX_SUBSTEPS:
        raise InputError(f"propagating {duration_s:.6g} s in steps of at most {max_step_s:g} s "
                         f"takes {steps:.3g} RK4 steps (the limit is {MAX_SUBSTEPS:.0e}: hours "
                         "of computing); check the epochs and max_step_s")
    n = max(1, int(np.ceil(steps - 1e-9)))
    return n, duration_s / n


def propagate(dyn: Dynamics, x: np.ndarray, duration_s: float,
              max_step_s: float = DEFAULT_MAX_STEP_S) -> np.ndarray:
    """State after ``duration_s`` (may be negative): RK4, equal steps of at most ``max_step_s``."""
    n, h = _substeps(duration_s, max_step_s)
    for _ in range(n):
        x = rk4_step(dyn, x, h)
    return x


def propagate_stm(dyn: Dynamics, x: np.ndarray, duration_s: float,
                  max_step_s: float = DEFAULT_MAX_STEP_S) -> tuple[np.ndarray, np.ndarray]:
    """State and transition matrix ``dx(t+T)/dx(t)`` after ``duration_s``."""
    n, h = _substeps(duration_s, max_step_s)
    x, phi = rk4_transition(dyn, np.asarray(x, dtype=float), h)
    for _ in range(n - 1):
        x, step = rk4_transition(dyn, x, h)
        phi = step @ phi
    return x, phi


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


def descend_to_height(dyn: Dynamics, x0: np.ndarray, height_m: float, *,
                      step_s: float = DEFAULT_MAX_STEP_S, max_duration_s: float = 3600.0
                      ) -> Crossing:
    """Propagate until each trajectory first descends through ``height_m`` (an event).

    The step that brackets the crossing is refined by bisection on RK4 sub-steps to 1 us.
    Use ``height_m = 0`` for ground impact on the ellipsoid.
    """
    x = np.asarray(x0, dtype=float)
    batch = x.shape[:-1]
    t_hit = np.full(batch, np.nan)
    x_hit = np.full(x.shape, np.nan)
    t = 0.0
    done = dyn.height_m(x) <= height_m
    t_hit[done] = 0.0
    x_hit[done] = x[done]
    while not np.all(done) and t < max_duration_s:
        x_new = rk4_step(dyn, x, step_s)
        crossed = (dyn.height_m(x_new) <= height_m) & ~done
        if np.any(crossed):
            lo = np.zeros(np.count_nonzero(crossed))
            hi = np.full_like(lo, step_s)
            xs = x[crossed]
            for _ in range(int(np.ceil(np.log2(step_s / 1e-6)))):
                mid = 0.5 * (lo + hi)
                below = dyn.height_m(_rk4_vardt(dyn, xs, mid)) <= height_m
                hi = np.where(below, mid, hi)
                lo = np.where(below, lo, mid)
            t_hit[crossed] = t + hi
            x_hit[crossed] = _rk4_vardt(dyn, xs, hi)
            done = done | crossed
        x = x_new
        t += step_s
    return Crossing(t_hit, x_hit)


def _rk4_vardt(dyn: Dynamics, x: np.ndarray, dt: np.ndarray) -> np.ndarray:
    """RK4 step with a per-trajectory step length ``dt`` ``(...)``."""
    h = dt[..., None]
    k1 = dyn.rates(x)
    k2 = dyn.rates(x + 0.5 * h * k1)
    k3 = dyn.rates(x + 0.5 * h * k2)
    k4 = dyn.rates(x + h * k3)
    return x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
