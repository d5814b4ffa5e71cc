"""Drag coefficient against Mach number, one table per shape, and area from shape factors.

Tables (Mach, C_D), interpolated linearly in Mach and held beyond their ends:

* ``sphere``: the fit of Carter, Jandir & Kress (2009), "Estimating the drag coefficients
  of meteorites for all Mach number regimes", 40th Lunar and Planetary Science Conference,
  abstract 2059, to sphere data (after Miller & Bailey 1979, J. Fluid Mech. 93, 449, and
  ballistic-range data): ``0.45 M^2 + 0.424`` for ``M <= 0.722``,
  ``2.1 exp(-1.2 (M + 0.35)) - 8.9 exp(-2.2 (M + 0.35)) + 0.92`` above. Tabulated here at
  the nodes below (our evaluation of their formula).
* ``cube``: the same paper's fit for a cube: ``0.60 M^2 + 1.04`` for ``M <= 1.150``,
  ``2.1 exp(-1.16 (M + 0.35)) - 6.5 exp(-2.23 (M + 0.35)) + 1.67`` above.
* ``brick`` and ``cylinder``: the paper's "cubicity" blend between the two,
  ``C_D = C_sphere + c (C_cube - C_sphere)``, with ``c = 0.5`` (an irregular stone) and
  ``c = 0.3`` (a short cylinder). The cubicity values are our assumption, not measured.
* ``hayabusa``: a 45-degree blunt cone. Hypersonic 1.14 (the scenario's C_D, after
  Shoemaker & van der Ha 2009); the supersonic-to-subsonic fall to about 0.8 at Mach 0.5
  follows the shape typical of 45-60 degree sphere-cone capsules (Stardust, Genesis
  sub/transonic tests) and is an ASSUMPTION for Hayabusa: replace it with the capsule's own
  aerodynamic database where available.

Shape factor (Ceplecha et al. 1998, Space Sci. Rev. 84, 327, eq. 8): the mean
cross-section is ``S = A (m / rho_m)^(2/3)``. For a body tumbling with all orientations
equally likely, ``S`` is the mean projected area, a quarter of the surface area (Cauchy's
surface-area formula), which gives ``A`` from geometry alone: sphere
``pi (3 / (4 pi))^(2/3) = 1.209``, cube ``6 / 4 = 1.5``, cylinder with length equal to
diameter ``1.5 pi / (2 pi)^(2/3) = 1.384``, and a brick of sides ``a, b, c``
``(ab + bc + ca) / 2 / (abc)^(2/3)`` (1.58 for Murrili's 13 x 7 x 6 cm).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

_MACH_NODES = np.array([0.0, 0.2, 0.4, 0.5, 0.6, 0.7, 0.722, 0.8, 0.9, 1.0, 1.1, 1.15, 1.2,
                        1.3, 1.5, 1.75, 2.0, 2.5, 3.0, 4.0, 5.0, 7.0, 10.0, 20.0])


def _carter_sphere(m):
    return np.where(m <= 0.722, 0.45 * m**2 + 0.424,
                    2.1 * np.exp(-1.2 * (m + 0.35)) - 8.9 * np.exp(-2.2 * (m + 0.35)) + 0.92)


def _carter_cube(m):
    return np.where(m <= 1.150, 0.60 * m**2 + 1.04,
                    2.1 * np.exp(-1.16 * (m + 0.35)) - 6.5 * np.exp(-2.23 * (m + 0.35)) + 1.67)


@dataclass(frozen=True)
class DragTable:
    """C_D against Mach: ``mach (T,)`` increasing, ``cd (T,)``, and where it comes from."""

    name: str
    mach: np.ndarray
    cd: np.ndarray
    source: str

    def __call__(self, mach) -> np.ndarray:
        """C_D at ``mach`` (any shape), linear between nodes, held beyond the ends."""
        return np.interp(mach, self.mach, self.cd)


def _blend(c: float) -> np.ndarray:
    s, k = _carter_sphere(_MACH_NODES), _carter_cube(_MACH_NODES)
    return s + c * (k - s)


_CARTER = "Carter, Jandir & Kress 2009, LPSC 40, abstract 2059"
DRAG_TABLES: dict[str, DragTable] = {
    "sphere": DragTable("sphere", _MACH_NODES, _carter_sphere(_MACH_NODES),
                        f"{_CARTER} (sphere)"),
    "cube": DragTable("cube", _MACH_NODES, _carter_cube(_MACH_NODES), f"{_CARTER} (cube)"),
    "brick": DragTable("brick", _MACH_NODES, _blend(0.5),
                       f"{_CARTER}, cubicity 0.5 (assumed)"),
    "cylinder": DragTable("cylinder", _MACH_NODES, _blend(0.3),
                          f"{_CARTER}, cubicity 0.3 (assumed)"),
    "hayabusa": DragTable(
        "hayabusa", np.array([0.0, 0.5, 0.8, 1.0, 1.2, 1.5, 2.0, 3.0, 5.0, 10.0]),
        np.array([0.80, 0.80, 0.90, 1.05, 1.12, 1.14, 1.14, 1.14, 1.14, 1.14]),
        "hypersonic 1.14 (Shoemaker & van der Ha 2009); sub/transonic shape assumed"),
}

#: Shape factors ``A = S / V^(2/3)`` with ``S`` the mean projected area (Cauchy).
SHAPE_FACTORS: dict[str, float] = {
    "sphere": float(np.pi * (3.0 / (4.0 * np.pi)) ** (2.0 / 3.0)),
    "cube": 1.5,
    "cylinder": float(1.5 * np.pi / (2.0 * np.pi) ** (2.0 / 3.0)),
}


def brick_shape_factor(a: float, b: float, c: float) -> float:
    """``A`` of a brick with sides ``a, b, c`` (any unit): quarter surface / volume^(2/3)."""
    return float((a * b + b * c + c * a) / 2.0 / (a * b * c) ** (2.0 / 3.0))


def mean_area_m2(mass_kg, density_kg_m3, shape_factor) -> np.ndarray:
    """Mean cross-section ``S = A (m / rho_m)^(2/3)`` (m^2), broadcasting."""
    return np.asarray(shape_factor) * (np.asarray(mass_kg) / np.asarray(density_kg_m3)) ** (
        2.0 / 3.0)
