"""Atmospheric density: the exponential model of eq. (9) and a perturbation for truth runs.

* :func:`exponential_density`: ``rho = rho0 exp(-(h_ellp - h0) / H)`` with the Vallado /
  CIRA-72 bands (``data/exponential-atmosphere-vallado.csv``, provenance beside it), and its
  derivative with respect to height.
* :class:`DensityPerturbation`: ``ln(rho_true / rho_model)`` as a Brownian walk in altitude,
  zero at the entry interface (the paper's "random walk versus altitude", after its ref. [17];
  size after GRAM-95, ref. [20]). Seeded; vectorised over Monte Carlo runs.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass
from importlib import resources

import numpy as np


def _load_table() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    text = resources.files("kiseki").joinpath("data/exponential-atmosphere-vallado.csv")
    with text.open("r") as fh:
        rows = np.loadtxt(fh, delimiter=",", skiprows=1)
    return rows[:, 0] * 1e3, rows[:, 1], rows[:, 2] * 1e3


#: Band base heights (m), base densities (kg/m^3) and scale heights (m).
BASE_HEIGHT_M, BASE_DENSITY_KG_M3, SCALE_HEIGHT_M = _load_table()
_BANDS = [(float(a), float(b), float(c)) for a, b, c in
          zip(BASE_HEIGHT_M, BASE_DENSITY_KG_M3, SCALE_HEIGHT_M, strict=True)]
_BASES = [b[0] for b in _BANDS]


def exponential_density(height_m) -> tuple[np.ndarray, np.ndarray]:
    """Density (kg/m^3) and its height derivative (kg/m^4) of the exponential model, eq. (9).

    ``height_m`` is the height above the WGS84 ellipsoid, any shape. Below 0 m the first band
    is extrapolated; above 1000 km the last band is. A Python float gives floats (the fast
    path of single-state dynamics).
    """
    if isinstance(height_m, float):
        h0, rho0, scale = _BANDS[max(bisect.bisect_right(_BASES, height_m) - 1, 0)]
        rho = rho0 * math.exp(-(height_m - h0) / scale)
        return rho, -rho / scale
    h = np.asarray(height_m, dtype=float)
    i = np.maximum(np.searchsorted(BASE_HEIGHT_M, h, side="right") - 1, 0)
    scale = SCALE_HEIGHT_M[i]
    rho = BASE_DENSITY_KG_M3[i] * np.exp(-(h - BASE_HEIGHT_M[i]) / scale)
    return rho, -rho / scale


@dataclass(frozen=True)
class DensityPerturbation:
    """``ln(rho_true / rho_model)`` as a Brownian walk in altitude, zero at ``start_height_m``.

    The walk runs downward from the entry interface: its variance at height ``h`` is
    ``sigma_per_sqrt_km**2 * (start - h) / 1 km``. With the default 0.02 per sqrt(km) the
    spread reaches about 25 % (1 sigma) 150 km below the interface, the size of the GRAM-95
    variations the paper cites.

    Attributes
    ----------
    sigma_per_sqrt_km:
        Walk intensity, per square root of km of descent.
    start_height_m:
        Height where the walk starts at zero (the entry interface).
    step_m:
        Grid spacing of the sampled walk; linear in between.
    """

    sigma_per_sqrt_km: float = 0.02
    start_height_m: float = 200e3
    step_m: float = 100.0

    def grid_m(self) -> np.ndarray:
        """Heights of the sampled walk, from the start down to -10 km (descending)."""
        n = int(np.ceil((self.start_height_m + 10e3) / self.step_m)) + 1
        return self.start_height_m - self.step_m * np.arange(n)

    def sample(self, rng: np.random.Generator, runs: int) -> np.ndarray:
        """Walk values on :meth:`grid_m` for ``runs`` independent runs: shape ``(runs, n)``."""
        n = self.grid_m().size
        sd = self.sigma_per_sqrt_km * np.sqrt(self.step_m / 1e3)
        steps = rng.standard_normal((runs, n - 1)) * sd
        return np.concatenate([np.zeros((runs, 1)), np.cumsum(steps, axis=1)], axis=1)

    def variance_at(self, height_m) -> np.ndarray:
        """Prior variance of the walk at ``height_m`` (zero above the start)."""
        descent_km = np.maximum(self.start_height_m - np.asarray(height_m, dtype=float), 0) / 1e3
        return self.sigma_per_sqrt_km**2 * descent_km


def interpolate_walk(walk: np.ndarray, grid_m: np.ndarray, height_m) -> np.ndarray:
    """Evaluate sampled walks ``(runs, n)`` at one height per run, ``(runs,)``.

    ``grid_m`` is the descending grid of :meth:`DensityPerturbation.grid_m`; linear in
    between, clamped at both ends.
    """
    h = np.asarray(height_m, dtype=float)
    step = grid_m[0] - grid_m[1]
    u = np.clip((grid_m[0] - h) / step, 0.0, grid_m.size - 1.000001)
    i = u.astype(int)
    f = u - i
    rows = np.arange(walk.shape[0])
    return walk[rows, i] * (1.0 - f) + walk[rows, i + 1] * f
