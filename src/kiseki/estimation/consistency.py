"""Consistency statistics: NEES, NIS and their chi-square bands."""

from __future__ import annotations

import numpy as np
from scipy.stats import chi2


def nees(error: np.ndarray, covariance: np.ndarray) -> np.ndarray:
    """Normalised estimation error squared ``e^T P^-1 e`` for ``(..., n)`` and ``(..., n, n)``."""
    sol = np.linalg.solve(covariance, error[..., None])[..., 0]
    return (error * sol).sum(axis=-1)


def mean_chi2_band(dof: int, runs: int, probability: float = 0.95) -> tuple[float, float]:
    """Two-sided band of the mean of ``runs`` chi-square(``dof``) variables."""
    a = 0.5 * (1.0 - probability)
    total = dof * runs
    return float(chi2.ppf(a, total) / runs), float(chi2.ppf(1.0 - a, total) / runs)
