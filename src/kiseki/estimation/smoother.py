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
