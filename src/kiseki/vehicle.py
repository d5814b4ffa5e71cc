"""The entry vehicle: mass, reference area and aerodynamic coefficients.

At zero angle of attack the axial and normal force coefficients are the drag and lift
coefficients (paper Section 5.1). Coefficients are constants here; :meth:`Vehicle.coefficients`
is the single place a Mach or altitude table would plug in.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Vehicle:
    """Capsule properties (SI).

    Attributes
    ----------
    mass_kg:
        Mass ``m``.
    reference_area_m2:
        Reference area ``S``.
    cd:
        Drag coefficient ``C_D``.
    cl:
        Lift coefficient ``C_L`` (lift acts perpendicular to ``v_er``, away from the Earth
        centre: eqs. 3, 4 and 6).
    name:
        Object name for output files.
    """

    mass_kg: float
    reference_area_m2: float
    cd: float
    cl: float = 0.0
    name: str = "capsule"

    @classmethod
    def from_diameter(cls, mass_kg: float, diameter_m: float, cd: float, cl: float = 0.0,
                      name: str = "capsule") -> Vehicle:
        """A capsule whose reference area is its frontal disc of ``diameter_m``."""
        return cls(mass_kg, np.pi * diameter_m**2 / 4.0, cd, cl, name)

    def coefficients(self, height_m, speed_m_s) -> tuple[np.ndarray, np.ndarray]:
        """``(C_D, C_L)`` at the given flight condition (constant for now)."""
        shape = np.broadcast_shapes(np.shape(height_m), np.shape(speed_m_s))
        return np.full(shape, self.cd), np.full(shape, self.cl)

    @property
    def ballistic_coefficient_kg_m2(self) -> float:
        """``m / (C_D S)``."""
        return self.mass_kg / (self.cd * self.reference_area_m2)


#: The object when no vehicle is given: a meteoroid of beta = 100 kg/m^2 (its ``ln(beta)``
#: is estimated: :func:`kiseki.estimation.parameters.default_parameters`).
FIREBALL = Vehicle(100.0, 1.0, 1.0, 0.0, "FIREBALL")
