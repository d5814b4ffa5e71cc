"""The exponential atmosphere against the Vallado table, and the density perturbation."""

import csv
from pathlib import Path

import numpy as np

from kiseki.atmosphere import (
    BASE_DENSITY_KG_M3,
    BASE_HEIGHT_M,
    SCALE_HEIGHT_M,
    DensityPerturbation,
    exponential_density,
    interpolate_walk,
)


def _reference():
    path = Path(__file__).parent / "authorities" / "exponential-atmosphere-vallado.csv"
    with open(path) as fh:
        return [tuple(float(v) for v in row) for row in list(csv.reader(fh))[1:]]


def test_table_is_the_reference():
    rows = _reference()
    assert len(rows) == BASE_HEIGHT_M.size == 28
    for (h0, rho0, sh), a, b, c in zip(rows, BASE_HEIGHT_M, BASE_DENSITY_KG_M3, SCALE_HEIGHT_M,
                                       strict=True):
        assert a == h0 * 1e3 and b == rho0 and c == sh * 1e3
    assert BASE_DENSITY_KG_M3[list(BASE_HEIGHT_M).index(350e3)] == 9.518e-12


def test_density_at_band_bases_and_inside():
    rho, _ = exponential_density(BASE_HEIGHT_M)
    np.testing.assert_allclose(rho, BASE_DENSITY_KG_M3, rtol=1e-14)
    # 85 km: band 80 km, rho0 1.905e-5, H 5.799 km.
    rho, drho = exponential_density(85e3)
    assert np.isclose(rho, 1.905e-5 * np.exp(-5.0 / 5.799), rtol=1e-12)
    assert np.isclose(drho, -rho / 5799.0, rtol=1e-12)


def test_continuity_between_bands():
    """Extrapolating a band to the next base gives the next rho0 within 0.01 % (0.14 % at
    25 km), as the reference README states."""
    for i in range(BASE_HEIGHT_M.size - 1):
        top = BASE_DENSITY_KG_M3[i] * np.exp(
            -(BASE_HEIGHT_M[i + 1] - BASE_HEIGHT_M[i]) / SCALE_HEIGHT_M[i])
        tol = 1.5e-3 if i == 0 else 1.1e-4
        assert abs(top / BASE_DENSITY_KG_M3[i + 1] - 1) < tol, BASE_HEIGHT_M[i]


def test_derivative_by_finite_differences():
    h = np.array([36e3, 55e3, 77e3, 95e3, 115e3, 190e3])
    _, d = exponential_density(h)
    fd = (exponential_density(h + 1.0)[0] - exponential_density(h - 1.0)[0]) / 2.0
    np.testing.assert_allclose(d, fd, rtol=1e-6)


def test_perturbation_walk_statistics():
    pert = DensityPerturbation(0.02, 200e3)
    walk = pert.sample(np.random.default_rng(7), 4000)
    grid = pert.grid_m()
    i = int(np.argmin(np.abs(grid - 50e3)))
    var = walk[:, i].var()
    assert np.isclose(var, pert.variance_at(50e3), rtol=0.08)
    assert np.isclose(np.sqrt(pert.variance_at(50e3)), 0.245, atol=0.01)  # about 25 %
    assert np.all(walk[:, 0] == 0.0)
    # Seeded: the same generator seed gives the same walk.
    again = pert.sample(np.random.default_rng(7), 4000)
    assert np.array_equal(walk, again)
    # Interpolation reproduces grid values.
    vals = interpolate_walk(walk[:3], grid, np.full(3, grid[i]))
    np.testing.assert_allclose(vals, walk[:3, i])
