"""US Standard Atmosphere 1976 below 86 km: temperature, pressure and density.

The seven layers of constant lapse rate in geopotential height, hydrostatic and ideal gas
(U.S. Standard Atmosphere 1976, NOAA-S/T 76-1562, eqs. 18, 23, 33a/b, 42; Table 4 for the
layer bases and lapse rates). Geopotential height ``H = r0 h / (r0 + h)`` with
``r0 = 6356766 m`` (eq. 18). Above 86 km the last layer is continued (dark flight and
parachute descent start far below). Checked against the independent ``ambiance`` package
(ICAO 1993, identical to US76 below 80 km) in ``tests/test_descent_atmosphere.py``.
"""

from __future__ import annotations

import numpy as np

#: Effective Earth radius for geopotential height, m (US76 eq. 18).
R0_GEOPOTENTIAL_M = 6356766.0
#: Standard gravity, m/s^2.
G0_M_S2 = 9.80665
#: Specific gas constant of dry air, J/(kg K): R* / M0 = 8314.32 / 28.9644 (US76).
R_DRY_AIR_J_KG_K = 8314.32 / 28.9644
#: Ratio of specific heats of air (US76 eq. 50, speed of sound).
GAMMA_AIR = 1.4

#: Layer bases in geopotential height (m) and lapse rates (K/m), US76 Table 4.
_BASE_H_M = np.array([0.0, 11000.0, 20000.0, 32000.0, 47000.0, 51000.0, 71000.0])
_LAPSE_K_M = np.array([-6.5e-3, 0.0, 1.0e-3, 2.8e-3, 0.0, -2.8e-3, -2.0e-3])


def _layer_bases() -> tuple[np.ndarray, np.ndarray]:
    t = [288.15]
    p = [101325.0]
    for i in range(_BASE_H_M.size - 1):
        dh = _BASE_H_M[i + 1] - _BASE_H_M[i]
        t1, p1 = _layer(t[-1], p[-1], _LAPSE_K_M[i], dh)
        t.append(t1)
        p.append(p1)
    return np.array(t), np.array(p)


def _layer(t_b, p_b, lapse, dh):
    """Temperature and pressure ``dh`` (geopotential m) above a layer base."""
    t = t_b + lapse * dh
    with np.errstate(divide="ignore", invalid="ignore"):
        p_grad = p_b * (t_b / t) ** (G0_M_S2 / (R_DRY_AIR_J_KG_K * lapse))
    p_iso = p_b * np.exp(-G0_M_S2 * dh / (R_DRY_AIR_J_KG_K * t_b))
    return t, np.where(lapse == 0.0, p_iso, p_grad)


_BASE_T_K, _BASE_P_PA = _layer_bases()


def geopotential_height_m(height_m) -> np.ndarray:
    """Geopotential height (m') of a geometric height (m), US76 eq. 18."""
    h = np.asarray(height_m, dtype=float)
    return R0_GEOPOTENTIAL_M * h / (R0_GEOPOTENTIAL_M + h)


def us76(height_m) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Temperature (K), pressure (Pa) and density (kg/m^3) at geometric heights (m).

    Any shape; below 0 m the first layer is continued (to -5 km, as US76 tabulates).
    """
    hg = geopotential_height_m(height_m)
    i = np.clip(np.searchsorted(_BASE_H_M, hg, side="right") - 1, 0, _BASE_H_M.size - 1)
    t, p = _layer(_BASE_T_K[i], _BASE_P_PA[i], _LAPSE_K_M[i], hg - _BASE_H_M[i])
    return t, p, p / (R_DRY_AIR_J_KG_K * t)


def speed_of_sound_m_s(temperature_k) -> np.ndarray:
    """``sqrt(gamma R T)`` (m/s) of dry air, US76 eq. 50."""
    return np.sqrt(GAMMA_AIR * R_DRY_AIR_J_KG_K * np.asarray(temperature_k, dtype=float))
