"""Atmospheric density: the exponential model of eq. (9) and a perturbation for truth runs.

* :func:`exponential_density`: ``rho = rho0 exp(-(h_ellp - h0) / H)`` with the Vallado /
  CIRA-72 bands (``data/exponential-atmosphere-vallado.csv``, provenance beside it), and its
  derivative with respect to height.
* :class:`DensityPerturbation`: ``ln(rho_true / rho_model)`` as a Brownian walk in altitude,
  zero at the entry interface (the paper's "random walk versus altitude", after its ref. [17];
  size after GRAM-95, ref. [20]). Seeded; vectorised over Monte Carlo runs.

The formulas are the kernels :func:`density` and :func:`walk_at` (``kiseki.numerics``); the
dynamics call them for every state, :func:`exponential_density` and
:func:`interpolate_walk` are their array forms. A sampled walk travels as one packed array
``[top_m, step_m, values...]`` (empty: no perturbation), see :func:`pack_walk`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from importlib import resources

import numpy as np

from kiseki.numerics import arg, flat, jit


def _load_table() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    text = resources.files("kiseki").joinpath("data/exponential-atmosphere-vallado.csv")
    with text.open("r") as fh:
        rows = np.loadtxt(fh, delimiter=",", skiprows=1)
    return rows[:, 0] * 1e3, rows[:, 1], rows[:, 2] * 1e3


#: Band base heights (m), base densities (kg/m^3) and scale heights (m).
BASE_HEIGHT_M, BASE_DENSITY_KG_M3, SCALE_HEIGHT_M = _load_table()
#: The bands as the kernels take them: rows base height, base density, scale height.
ATMOSPHERE = arg(np.stack([BASE_HEIGHT_M, BASE_DENSITY_KG_M3, SCALE_HEIGHT_M]))
#: The packed walk of an unperturbed atmosphere.
NO_WALK = np.zeros(0)


@jit(inner=True)
def walk_at(walk, h):
    """A sampled walk ``[top_m, step_m, values...]`` at height ``h``: linear between grid
    points, clamped at both ends (0 for the empty walk)."""
    count = walk.shape[0] - 2
    if count <= 0:
        return 0.0
    u = (walk[0] - h) / walk[1]
    u = min(max(u, 0.0), count - 1.000001)
    i = int(u)
    f = u - i
    return walk[2 + i] * (1.0 - f) + walk[3 + i] * f


@jit(inner=True)
def density(h, atm, walk):
    """Density (kg/m^3) and its height derivative (kg/m^4) at ellipsoidal height ``h`` (m):
    eq. (9), ``rho = rho0 exp(-(h - h0) / H)`` in the band whose base is the last at or below
    ``h`` (the first band below its base, the last above 1000 km), times ``exp(walk(h))``
    for a perturbed atmosphere (the derivative takes the walk as locally constant)."""
    i = 0
    for b in range(1, atm.shape[1]):
        if atm[0, b] <= h:
            i = b
    rho = atm[1, i] * math.exp(-(h - atm[0, i]) / atm[2, i])
    drho = -rho / atm[2, i]
    if walk.shape[0] > 2:
        f = math.exp(walk_at(walk, h))
        return rho * f, drho * f
    return rho, drho


@jit
def _density_many(h, atm, walk, rho, drho):
    for i in range(h.shape[0]):
        rho[i], drho[i] = density(h[i], atm, walk)


@jit
def _walk_many(walks, h, out):
    for i in range(h.shape[0]):
        out[i] = walk_at(walks[i], h[i])


def exponential_density(height_m) -> tuple[np.ndarray, np.ndarray]:
    """Density (kg/m^3) and its height derivative (kg/m^4) of the exponential model, eq. (9).

    ``height_m`` is the height above the WGS84 ellipsoid, any shape. Below 0 m the first band
    is extrapolated; above 1000 km the last band is.
    """
    h = np.asarray(height_m, dtype=float)
    hf = flat(h, 0)
    rho, drho = np.empty_like(hf), np.empty_like(hf)
    _density_many(hf, ATMOSPHERE, NO_WALK, rho, drho)
    return rho.reshape(h.shape), drho.reshape(h.shape)


def pack_walk(values: np.ndarray, grid_m: np.ndarray) -> np.ndarray:
    """Sampled walks ``(..., n)`` on the descending uniform ``grid_m`` ``(n,)`` packed as the
    kernels take them, ``(..., 2 + n)``."""
    values = np.asarray(values, dtype=float)
    head = np.broadcast_to([float(grid_m[0]), float(grid_m[0] - grid_m[1])],
                           values.shape[:-1] + (2,))
    return arg(np.concatenate([head, values], axis=-1))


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
    between, clamped at both ends (:func:`walk_at`).
    """
    h = flat(height_m, 0)
    out = np.empty_like(h)
    _walk_many(pack_walk(walk, grid_m), h, out)
    return out
