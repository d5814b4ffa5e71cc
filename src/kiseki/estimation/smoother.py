"""Rauch-Tung-Striebel smoother over a finished EKF or UKF pass (post-flight reconstruction).

Backward recursion on the kept moments (Sarkka, *Bayesian Filtering and Smoothing*, 2013,
eqs. 8.6 and 9.1): with ``C_{k+1}`` the covariance of ``x_k|k`` with ``x_{k+1}|k``,

    G_k = C_{k+1} P_{k+1|k}^-1
    x_k|K = x_k|k + G_k (x_{k+1}|K - x_{k+1}|k)
    P_k|K = P_k|k + G_k (P_{k+1}|K - P_{k+1|k}) G_k^T

For the EKF ``C = P_k|k Phi^T``; for the UKF it comes from the sigma points, so one recursion
serves both (and the Cramer-Rao bound's smoothed form). Batched over leading axes.

Computed so that a nearly singular ``P_{k+1|k}`` (a long, low arc, ``docs/numerics.md``)
cannot break it. The gains do not depend on the smoothed values, so they are solved for the
whole arc at once (:func:`smoother_gains`), on the correlation matrix of ``P_{k+1|k}`` held to
:data:`~kiseki.estimation.health.CONDITION_FLOOR` where it is below it. The covariance is
taken in the Joseph form of the backward step,

    P_k|K = [I, -G_k] J_k [I, -G_k]^T + G_k P_{k+1}|K G_k^T,
    J_k = [[P_k|k, C_{k+1}], [C_{k+1}^T, P_{k+1|k}]],

the covariance of ``x_k - G_k x_{k+1}`` given the data to ``k`` plus the smoothed part: a sum
of positive semi-definite terms for any ``G_k``, in which an error of ``G_k`` enters in second
order (the textbook form takes it in first order, and with a gain solved against rounding
noise compounds it backwards into variances of -1e47 m^2). The first term is computed for
every epoch at once, so the backward loop is two small products per epoch.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from kiseki.errors import NumericalError
from kiseki.estimation import compiled
from kiseki.estimation.ekf import run_ekf
from kiseki.estimation.health import CONDITION_FLOOR, correlation, hold_to_floor
from kiseki.estimation.sequential import FilterResult


@dataclass(frozen=True)
class SmootherResult:
    """Smoothed means ``(..., K, n)`` and covariances ``(..., K, n, n)``."""

    t_s: np.ndarray
    x: np.ndarray
    p: np.ndarray
    seconds: float = 0.0


def smoother_gains(p_pred: np.ndarray, cross: np.ndarray) -> np.ndarray:
    """RTS gains ``G = C P_pred^-1`` ``(..., n, n)`` for any leading axes (epochs, runs).

    ``P_pred = D R D`` with ``D`` the 1-sigma diagonal, so ``G^T = D^-1 R^-1 D^-1 C^T``; ``R``
    is held to the conditioning floor where it is below it (elsewhere it is used as is), so
    the solve never divides by rounding noise.
    """
    d, r = correlation(p_pred)
    finite = np.all(np.isfinite(r), axis=(-2, -1))
    if not np.all(finite):  # a diverged pass: NaN gains there (the checks report it), no raise
        r = np.where(finite[..., None, None], r, np.eye(r.shape[-1]))
    r = hold_to_floor(r, scaled=True)
    gt = np.linalg.solve(r, np.swapaxes(cross, -1, -2) / d[..., :, None]) / d[..., :, None]
    if not np.all(finite):
        gt = np.where(finite[..., None, None], gt, np.nan)
    return np.swapaxes(gt, -1, -2)


def rts(p: np.ndarray, p_pred: np.ndarray, cross: np.ndarray, x: np.ndarray | None = None,
        x_pred: np.ndarray | None = None, threads: bool = True
        ) -> tuple[np.ndarray | None, np.ndarray]:
    """The backward recursion on arrays ``(..., K, n[, n])``; means are optional.

    Gains and the Joseph form of the module docstring; the smoothed covariances are held to
    the conditioning floor where they fall below it (none do on a well-conditioned arc).
    """
    k_count = p.shape[-3]
    p_s = np.array(p, copy=True)
    x_s = None if x is None else np.array(x, copy=True)
    if k_count < 2:
        return x_s, p_s
    if compiled.enabled():  # the same recursion, one run at a time, compiled
        n = p.shape[-1]
        has = x is not None
        dummy = np.zeros((k_count, n))
        runs = list(np.ndindex(p.shape[:-3]))

        def one(i: int) -> None:
            r = runs[i]
            failed = compiled._rts(
                compiled.arg(p[r]), compiled.arg(p_pred[r]), compiled.arg(cross[r]),
                compiled.arg(x[r]) if has else dummy, compiled.arg(x_pred[r]) if has else dummy,
                has, CONDITION_FLOOR, x_s[r] if has else dummy, p_s[r])
            if failed >= 0:  # a gain the kernel could not solve: this run on the pure path
                with compiled.switched_off():
                    xr, pr = rts(p[r], p_pred[r], cross[r], x[r] if has else None,
                                 x_pred[r] if has else None)
                p_s[r] = pr
                if has:
                    x_s[r] = xr

        if threads:
            for _ in compiled.each_run(len(runs), one):
                pass
        else:  # the caller already runs on threads
            for i in range(len(runs)):
                one(i)
        return x_s, hold_to_floor(p_s)
    pp = p_pred[..., 1:, :, :]
    c = cross[..., 1:, :, :]
    g = smoother_gains(pp, c)  # G_k for k = 0 .. K-2
    gt = np.swapaxes(g, -1, -2)
    gc = g @ np.swapaxes(c, -1, -2)  # G C^T
    joint = p[..., :-1, :, :] - gc
    joint -= np.swapaxes(gc, -1, -2)
    joint += g @ pp @ gt  # [I, -G] J [I, -G]^T
    del gc
    for k in range(k_count - 2, -1, -1):
        if x_s is not None:
            dx = x_s[..., k + 1, :] - x_pred[..., k + 1, :]
            x_s[..., k, :] = x[..., k, :] + (g[..., k, :, :] @ dx[..., None])[..., 0]
        ps = joint[..., k, :, :] + g[..., k, :, :] @ p_s[..., k + 1, :, :] @ gt[..., k, :, :]
        p_s[..., k, :, :] = 0.5 * (ps + np.swapaxes(ps, -1, -2))
    return x_s, hold_to_floor(p_s)


def rts_smooth(result: FilterResult) -> SmootherResult:
    """Smooth a :class:`FilterResult`; the last epoch equals the filter's."""
    t0 = time.perf_counter()
    x_s, p_s = rts(result.p, result.p_pred, result.cross, result.x, result.x_pred)
    return SmootherResult(result.t_s, x_s, p_s, time.perf_counter() - t0)


@dataclass(frozen=True)
class IteratedSmoothing:
    """The last filter pass and its smoothed trajectory, and how the iteration went.

    ``initial`` is the smoothed state at the initial epoch (which may precede the first
    measurement); ``converged`` ``(...,)`` per run; ``last_change_sigma`` the largest
    position change of the last pass over its 1-sigma (per run)."""

    result: FilterResult
    smoothed: SmootherResult
    initial: np.ndarray
    iterations: int
    converged: np.ndarray
    last_change_sigma: np.ndarray


def _smoothed_initial(result: FilterResult, smoothed: SmootherResult, x0: np.ndarray,
                      same_epoch: bool) -> np.ndarray:
    """One more RTS step, back to the initial epoch (the first step's linearisation point)."""
    if same_epoch:
        return smoothed.x[..., 0, :]
    g = smoother_gains(result.p_pred[..., 0, :, :], result.cross[..., 0, :, :])
    dx = smoothed.x[..., 0, :] - result.x_pred[..., 0, :]
    return x0 + (g @ dx[..., None])[..., 0]


def iterated_smooth(model, observations, initial, first: FilterResult | None = None,
                    tolerance_sigma: float = 1e-3, tolerance_m: float = 0.5,
                    max_iterations: int = 10) -> IteratedSmoothing:
    """Iterated extended Kalman smoother (Bell 1994): Gauss-Newton on the whole arc.

    Each pass reruns the EKF with the dynamics and the measurement model linearised about
    the previous smoothed trajectory (and the smoothed initial state, for the step from
    the initial epoch) instead of the running estimate, then smooths. One RTS pass
    linearises about filtered states that may sit far from the final answer early in the
    arc (a fireball's ``ln(beta)`` is unknown until drag bites), so its trajectory can break
    the dynamics by metres per second per step; at convergence the smoothed trajectory
    obeys the dynamics up to the process noise and is a maximum a posteriori estimate.

    A run has converged when no smoothed position moved by more than ``tolerance_m`` or
    ``tolerance_sigma`` of its 1-sigma, and no measurement changed its gate decision, in
    the last pass. Passes stop when every run has converged, after ``max_iterations``, or
    when a pass goes non-finite or fails numerically (the previous pass is kept).
    """
    result = run_ekf(model, observations, initial) if first is None else first
    smoothed = rts_smooth(result)
    t_first = float(result.t_s[0])
    same = float(initial.t_s) == t_first
    x_init = _smoothed_initial(result, smoothed, initial.x, same)
    batch = result.x.shape[:-2]
    converged = np.zeros(batch, dtype=bool)
    change = np.full(batch, np.inf)
    done = 0
    while done < max_iterations and not np.all(converged):
        done += 1
        try:
            new_result = run_ekf(model, observations, initial, about=(x_init, smoothed.x))
        except NumericalError:
            break  # a pass that fails numerically: keep the last one, "not converged"
        new = rts_smooth(new_result)
        if not np.all(np.isfinite(new.x)):
            break  # keep the last finite pass; its runs stay "not converged"
        moved = np.linalg.norm(new.x[..., 0:3] - smoothed.x[..., 0:3], axis=-1)
        sigma = np.sqrt(np.trace(new.p[..., 0:3, 0:3], axis1=-2, axis2=-1))
        small = (moved <= tolerance_m) | (moved <= tolerance_sigma * sigma)
        same_gate = np.all(new_result.status == result.status, axis=(-2, -1))
        converged = np.all(small, axis=-1) & same_gate
        change = np.max(moved / sigma, axis=-1)
        result, smoothed = new_result, new
        x_init = _smoothed_initial(result, smoothed, initial.x, same)
    return IteratedSmoothing(result, smoothed, x_init, done, converged, change)
