"""Consistency statistics: NEES, NIS and their chi-square bands."""

from __future__ import annotations

import numpy as np


def chi2_quantile(probability, dof):
    """The chi-square(``dof``) quantile at ``probability`` (``chdtri`` inverts the survival
    function; scipy.stats' ``chi2.ppf`` gives the same to 1e-12 and costs 0.6 s to import;
    scipy.special itself 0.1 s, so it is imported on first use)."""
    from scipy.special import chdtri

    return chdtri(dof, 1.0 - np.asarray(probability, dtype=float))


def nees(error: np.ndarray, covariance: np.ndarray) -> np.ndarray:
    """Normalised estimation error squared ``e^T P^-1 e`` for ``(..., n)`` and ``(..., n, n)``."""
    sol = np.linalg.solve(covariance, error[..., None])[..., 0]
    return (error * sol).sum(axis=-1)


def mean_chi2_band(dof: int, runs: int, probability: float = 0.95) -> tuple[float, float]:
    """Two-sided band of the mean of ``runs`` chi-square(``dof``) variables."""
    a = 0.5 * (1.0 - probability)
    total = dof * runs
    return (float(chi2_quantile(a, total) / runs),
            float(chi2_quantile(1.0 - a, total) / runs))


def divergence_flags(result, window: int = 10, probability: float = 0.9999) -> np.ndarray:
    """Flag epochs where innovations have stayed outside their bounds: the NIS summed over
    the last ``window`` epochs exceeds the chi-square quantile of its summed dof.

    ``result`` is a :class:`~kiseki.estimation.sequential.FilterResult`; returns booleans
    ``(..., K)`` (False until ``window`` epochs have passed).
    """
    nis = np.where(result.dof > 0, result.nis, 0.0)
    dof = result.dof
    c_nis = np.cumsum(nis, axis=-1)
    c_dof = np.cumsum(dof, axis=-1)
    s_nis = c_nis[..., window - 1:] - np.concatenate(
        [np.zeros(c_nis.shape[:-1] + (1,)), c_nis[..., :-window]], axis=-1)
    s_dof = c_dof[..., window - 1:] - np.concatenate(
        [np.zeros(c_dof.shape[:-1] + (1,), dtype=int), c_dof[..., :-window]], axis=-1)
    limit = chi2_quantile(probability, np.maximum(s_dof, 1))
    flags = np.zeros(nis.shape, dtype=bool)
    flags[..., window - 1:] = (s_dof > 0) & (s_nis > limit)
    return flags
