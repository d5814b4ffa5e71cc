"""Rauch-Tung-Striebel smoother over a finished EKF or UKF pass (post-flight reconstruction).

Backward recursion on the kept moments (Sarkka, *Bayesian Filtering and Smoothing*, 2013,
eqs. 8.6 and 9.1): with ``C_{k+1}`` the covariance of ``x_k|k`` with ``x_{k+1}|k``,

    G_k = C_{k+1} P_{k+1|k}^-1
    x_k|K = x_k|k + G_k (x_{k+1}|K - x_{k+1}|k)
    P_k|K = P_k|k + G_k (P_{k+1}|K - P_{k+1|k}) G_k^T

For the EKF ``C = P_k|k Phi^T``; for the UKF it comes from the sigma points, so one recursion
serves both (and the Cramer-Rao bound's smoothed form). Batched over leading axes.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from kiseki.estimation.ekf import predict, run_ekf, update
from kiseki.estimation.sequential import FilterResult, run_filter


@dataclass(frozen=True)
class SmootherResult:
    """Smoothed means ``(..., K, n)`` and covariances ``(..., K, n, n)``."""

    t_s: np.ndarray
    x: np.ndarray
    p: np.ndarray
    seconds: float = 0.0


def rts(p: np.ndarray, p_pred: np.ndarray, cross: np.ndarray, x: np.ndarray | None = None,
        x_pred: np.ndarray | None = None) -> tuple[np.ndarray | None, np.ndarray]:
    """The backward recursion on arrays ``(..., K, n[, n])``; means are optional."""
    k_count = p.shape[-3]
    p_s = np.array(p, copy=True)
    x_s = None if x is None else np.array(x, copy=True)
    for k in range(k_count - 2, -1, -1):
        pp = p_pred[..., k + 1, :, :]
        gt = np.linalg.solve(pp, np.swapaxes(cross[..., k + 1, :, :], -1, -2))
        g = np.swapaxes(gt, -1, -2)  # G_k
        if x_s is not None:
            dx = x_s[..., k + 1, :] - x_pred[..., k + 1, :]
            x_s[..., k, :] = x[..., k, :] + (g @ dx[..., None])[..., 0]
        ps = p[..., k, :, :] + g @ (p_s[..., k + 1, :, :] - pp) @ gt
        p_s[..., k, :, :] = 0.5 * (ps + np.swapaxes(ps, -1, -2))
    return x_s, p_s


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
    g = np.swapaxes(np.linalg.solve(result.p_pred[..., 0, :, :],
                                    np.swapaxes(result.cross[..., 0, :, :], -1, -2)), -1, -2)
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
    when a pass goes non-finite (the previous pass is kept).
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
        ref = {float(t): smoothed.x[..., k, :] for k, t in enumerate(result.t_s)}
        if not same:
            ref[float(initial.t_s)] = x_init

        def pred(m, state, t_s, ref=ref):
            return predict(m, state, t_s, about=ref.get(float(state.t_s)))

        def upd(m, pr, site, z, sigma, valid, axes=None, ref=ref):
            return update(m, pr, site, z, sigma, valid, about=ref[float(pr.state.t_s)],
                          axes=axes)

        new_result = run_filter(pred, upd, model, observations, initial)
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
