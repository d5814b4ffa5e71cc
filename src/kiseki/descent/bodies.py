"""What falls: a meteorite (mass, bulk density, shape) or a capsule with a recovery sequence.

Each body exposes its uncertain parameters as a Gaussian (``parameter_names``,
``parameter_mean()``, ``parameter_covariance()``) and turns a batch of parameter vectors
``(N, k)`` into :class:`~kiseki.descent.flight.FlightParameters`, so Monte Carlo and the
unscented transform treat body, state and wind alike.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from kiseki.descent.drag import DRAG_TABLES, SHAPE_FACTORS, DragTable, brick_shape_factor
from kiseki.descent.flight import FlightParameters
from kiseki.descent.options import CAPSULE_SIGMA_LN_CD, METEORITE_SHAPES
from kiseki.errors import InputError

#: Sides of the Murrili stone, cm (Meteoritical Bulletin): the default brick.
MURRILI_SIDES_CM = (13.0, 7.0, 6.0)


def _check(value: float, low: float, high: float, name: str) -> float:
    v = float(value)
    if not (np.isfinite(v) and low <= v <= high):
        raise InputError(f"{v:g} outside {low:g}..{high:g}", field=name)
    return v


@dataclass(frozen=True)
class Meteorite:
    """A stone in dark flight. Parameters ``(ln mass, bulk density, ln C_D scale)``.

    Attributes
    ----------
    mass_kg, density_kg_m3:
        Nominal mass and bulk density (H5 chondrite about 3400 kg/m^3).
    shape:
        ``sphere``, ``cube``, ``cylinder`` or ``brick`` (drag table and shape factor).
    shape_factor:
        ``A`` of ``S = A (m / rho)^(2/3)``; default from the shape (brick: 13 x 7 x 6).
    sigma_ln_mass, sigma_density_kg_m3, sigma_ln_cd:
        1-sigma of the natural log of mass, of the density, of the log drag scale.
    """

    mass_kg: float
    density_kg_m3: float = 3400.0
    shape: str = "sphere"
    shape_factor: float | None = None
    sigma_ln_mass: float = 0.0
    sigma_density_kg_m3: float = 0.0
    sigma_ln_cd: float = 0.0

    parameter_names = ("ln_mass", "density_kg_m3", "ln_cd_scale")

    def __post_init__(self):
        _check(self.mass_kg, 1e-5, 1e5, "mass_kg")
        _check(self.density_kg_m3, 500.0, 9000.0, "density_kg_m3")
        if self.shape not in METEORITE_SHAPES:
            raise InputError(f"unknown shape '{self.shape}' ({', '.join(METEORITE_SHAPES)})",
                             field="shape")
        for name in ("sigma_ln_mass", "sigma_density_kg_m3", "sigma_ln_cd"):
            _check(getattr(self, name), 0.0, 1e4, name)

    @property
    def drag(self) -> DragTable:
        return DRAG_TABLES[self.shape]

    @property
    def area_factor(self) -> float:
        if self.shape_factor is not None:
            return float(self.shape_factor)
        if self.shape == "brick":
            return brick_shape_factor(*MURRILI_SIDES_CM)
        return SHAPE_FACTORS[self.shape]

    def parameter_mean(self) -> np.ndarray:
        return np.array([np.log(self.mass_kg), self.density_kg_m3, 0.0])

    def parameter_covariance(self) -> np.ndarray:
        return np.diag([self.sigma_ln_mass, self.sigma_density_kg_m3, self.sigma_ln_cd]) ** 2

    def flight_parameters(self, theta: np.ndarray) -> FlightParameters:
        """``theta (N, 3)`` -> per-sample ``S / m`` and C_D scale."""
        m = np.exp(theta[:, 0])
        rho = np.maximum(theta[:, 1], 100.0)
        s = self.area_factor * (m / rho) ** (2.0 / 3.0)
        return FlightParameters(s / m, np.exp(theta[:, 2]))

    @property
    def description(self) -> str:
        return (f"meteorite {self.mass_kg:g} kg, {self.density_kg_m3:g} kg/m^3, {self.shape} "
                f"(shape factor {self.area_factor:.3f}; C_D: {self.drag.source})")


@dataclass(frozen=True)
class Recovery:
    """A parachute: opening height and terminal sink speed at sea level, with 1-sigma."""

    canopy_height_m: float
    sigma_canopy_height_m: float
    canopy_speed_m_s: float
    sigma_canopy_speed_m_s: float
    source: str = ""

    def __post_init__(self):
        _check(self.canopy_height_m, 0.0, 50e3, "canopy_height_m")
        _check(self.canopy_speed_m_s, 0.5, 100.0, "canopy_speed_m_s")


#: Hayabusa SRC: parachute opened near 10 km (JAXA/ISAS recovery reports; the brief of
#: issue 12); the sink speed is an ASSUMPTION (no published figure to hand): 6 +- 1 m/s
#: at sea level, i.e. about 20-25 minutes from 10 km.
HAYABUSA_RECOVERY = Recovery(
    10e3, 500.0, 6.0, 1.0,
    "parachute opening near 10 km (JAXA/ISAS); sink speed 6 +- 1 m/s at sea level assumed")


@dataclass(frozen=True)
class Capsule:
    """A capsule: ``(ln C_D scale, canopy height, ln canopy speed)`` parameters (the speed's
    sigma is taken as a log sigma of ``sigma / speed``).

    Attributes
    ----------
    mass_kg, reference_area_m2:
        Entry mass and frontal area before the parachute.
    drag_table:
        Name in :data:`kiseki.descent.drag.DRAG_TABLES`.
    sigma_ln_cd:
        1-sigma of the log drag scale.
    recovery:
        The parachute, or None (ballistic to the ground).
    name:
        For the outputs.
    """

    mass_kg: float
    reference_area_m2: float
    drag_table: str = "hayabusa"
    sigma_ln_cd: float = CAPSULE_SIGMA_LN_CD
    recovery: Recovery | None = HAYABUSA_RECOVERY
    name: str = "capsule"

    parameter_names = ("ln_cd_scale", "canopy_height_m", "ln_canopy_speed")

    def __post_init__(self):
        _check(self.mass_kg, 0.01, 1e5, "mass_kg")
        _check(self.reference_area_m2, 1e-4, 1e3, "reference_area_m2")
        if self.drag_table not in DRAG_TABLES:
            raise InputError(f"unknown drag table '{self.drag_table}'", field="drag_table")

    @property
    def drag(self) -> DragTable:
        return DRAG_TABLES[self.drag_table]

    def parameter_mean(self) -> np.ndarray:
        r = self.recovery
        return np.array([0.0, np.nan if r is None else r.canopy_height_m,
                         0.0 if r is None else np.log(r.canopy_speed_m_s)])

    def parameter_covariance(self) -> np.ndarray:
        r = self.recovery
        return np.diag([self.sigma_ln_cd, 0.0 if r is None else r.sigma_canopy_height_m,
                        0.0 if r is None else r.sigma_canopy_speed_m_s / r.canopy_speed_m_s]
                       ) ** 2

    def flight_parameters(self, theta: np.ndarray) -> FlightParameters:
        n = theta.shape[0]
        return FlightParameters(np.full(n, self.reference_area_m2 / self.mass_kg),
                                np.exp(theta[:, 0]), None, theta[:, 1],
                                np.exp(theta[:, 2]))

    @property
    def description(self) -> str:
        rec = "no parachute" if self.recovery is None else self.recovery.source
        return (f"{self.name}: {self.mass_kg:g} kg, {self.reference_area_m2:.4f} m^2, "
                f"C_D {self.drag.source}; {rec}")


#: The Hayabusa sample-return capsule (the scenario's 16.7 kg, 0.40 m diameter).
HAYABUSA_CAPSULE = Capsule(16.7, np.pi * 0.2**2, name="Hayabusa SRC")
