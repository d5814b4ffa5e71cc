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

from kiseki.estimation.sequential import FilterResult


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
    """The last filter pass and its smoothed trajectory, and how the iteration went."""

    result: FilterResult
    smoothed: SmootherResult
    iterations: int
    last_change_m: float


def iterated_smooth(model, observations, initial, first: FilterResult | None = None,
                    tolerance_m: float = 0.5, max_iterations: int = 10) -> IteratedSmoothing:
    """Iterated extended Kalman smoother (Bell 1994): Gauss-Newton on the whole arc.

    Each pass reruns the EKF with the dynamics and the measurement model linearised about
    the previous smoothed trajectory instead of the running estimate, then smooths. One RTS
    pass linearises about filtered states that may sit far from the final answer early in
    the arc (a fireball's ``ln(beta)`` is unknown until drag bites), so its trajectory can
    break the dynamics by metres per second per step; at convergence the smoothed
    trajectory obeys the dynamics up to the process noise. Stops when no smoothed position
    moves by more than ``tolerance_m``.
    """
    from kiseki.estimation.ekf import predict, run_ekf, update
    from kiseki.estimation.sequential import run_filter

    result = run_ekf(model, observations, initial) if first is None else first
    smoothed = rts_smooth(result)
    change, done = float("inf"), 0
    while done < max_iterations:
        done += 1
        ref = {float(t): smoothed.x[..., k, :] for k, t in enumerate(result.t_s)}

        def pred(m, state, t_s, ref=ref):
            return predict(m, state, t_s, about=ref.get(float(state.t_s)))

        def upd(m, pr, site, z, sigma, valid, ref=ref):
            return update(m, pr, site, z, sigma, valid, about=ref[float(pr.state.t_s)])

        result = run_filter(pred, upd, model, observations, initial)
        new = rts_smooth(result)
        change = float(np.max(np.linalg.norm(new.x[..., 0:3] - smoothed.x[..., 0:3],
                                             axis=-1)))
        smoothed = new
        if change < tolerance_m:
            break
    return IteratedSmoothing(result, smoothed, done, change)
