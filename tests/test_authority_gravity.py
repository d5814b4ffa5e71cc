"""Gravity against outside authorities, not against kiseki's own Jacobian or truth model.

Truth and filter share ``ReentryDynamics``, so a wrong gravity term passes every twin
experiment. Two independent checks:

* the gradient of the J2 geopotential ``U = mu / r [1 - J2 (R / r)^2 P2(sin phi)]``
  (Vallado, *Fundamentals of Astrodynamics and Applications*, 4th ed., eq. 8-21 with only
  the ``n = 2`` zonal term), taken numerically by central differences of the potential;
* the WGS84 normal gravity at the equator and at the pole (NIMA TR8350.2, 3rd ed., Table
  3.4: 9.7803253359 and 9.8321849378 m/s^2), which include the centrifugal acceleration and
  every harmonic of the normal field; J2 alone plus the centrifugal term must come within
  the size of the higher harmonics (J4 ~ -1.6e-6 relative), far inside the J2 term itself
  (1.6e-3 relative: a J2 sign slip moves equatorial gravity by 0.032 m/s^2).
"""

import numpy as np
import pytest

from kiseki.dynamics import J2_EARTH, MU_EARTH_M3_S2, R_EARTH_M, ReentryDynamics
from kiseki.frames import WGS84_A_M, WGS84_B_M
from kiseki.vehicle import Vehicle

#: No drag: C_D = 0 and the velocity is co-rotating (v_er = 0), so only gravity is left.
STILL_AIR = Vehicle(1.0, 1.0, 0.0)
#: WGS84 Earth rotation rate (rad/s), NIMA TR8350.2 Table 3.1.
WGS84_OMEGA_RAD_S = 7.292115e-5
#: WGS84 normal gravity on the ellipsoid, NIMA TR8350.2 Table 3.4 (m/s^2).
NORMAL_GRAVITY_EQUATOR_M_S2 = 9.7803253359
NORMAL_GRAVITY_POLE_M_S2 = 9.8321849378


def _j2_potential(r_cirs: np.ndarray) -> np.ndarray:
    """Vallado eq. 8-21 truncated at J2 (m^2/s^2), positions ``(..., 3)`` in CIRS axes."""
    r = np.linalg.norm(r_cirs, axis=-1)
    s = r_cirs[..., 2] / r
    p2 = 0.5 * (3.0 * s * s - 1.0)
    return MU_EARTH_M3_S2 / r * (1.0 - J2_EARTH * (R_EARTH_M / r) ** 2 * p2)


def _gravity(earth, r_gcrs: np.ndarray) -> np.ndarray:
    """kiseki's gravitational acceleration ``(3,)`` at a GCRS position (no drag)."""
    dyn = ReentryDynamics(earth, STILL_AIR)
    v = np.cross(earth.omega_gcrs_rad_s, r_gcrs)  # co-rotating: v_er = 0
    return dyn.rates(np.concatenate([r_gcrs, v]))[3:]


@pytest.mark.parametrize("lat_deg, lon_deg, height_m", [
    (0.0, 10.0, 100e3), (35.0, 140.0, 80e3), (-62.0, -70.0, 400e3), (89.0, 0.0, 0.0),
    (-30.0, 135.0, 2000e3)])
def test_gravity_is_the_gradient_of_the_j2_potential(earth, lat_deg, lon_deg, height_m):
    r = (R_EARTH_M + height_m) * np.array([
        np.cos(np.radians(lat_deg)) * np.cos(np.radians(lon_deg)),
        np.cos(np.radians(lat_deg)) * np.sin(np.radians(lon_deg)), np.sin(np.radians(lat_deg))])
    q = earth.q  # GCRS -> CIRS axes; J2 is about the CIP
    r_gcrs = q.T @ r
    step_m = 1.0
    grad_cirs = np.array([(_j2_potential(r + step_m * e) - _j2_potential(r - step_m * e))
                          / (2 * step_m) for e in np.eye(3)])
    expected = q.T @ grad_cirs
    got = _gravity(earth, r_gcrs)
    # Central differences of a potential of ~6e7 m^2/s^2 with a 1 m step: round-off
    # ~1e-16 * 6e7 = 6e-9 m/s^2, truncation ~ mu h^2 / r^4 ~ 1e-14: measured up to 7e-9.
    # The J2 term is ~1e-2 m/s^2, so this checks it to ~1e-6 of itself.
    assert np.max(np.abs(got - expected)) < 2e-8


def test_j2_strengthens_gravity_at_the_equator_and_weakens_it_at_the_pole(earth):
    q = earth.q
    r_eq = q.T @ np.array([WGS84_A_M, 0.0, 0.0])
    r_pole = q.T @ np.array([0.0, 0.0, WGS84_B_M])
    a_eq, a_pole = _gravity(earth, r_eq), _gravity(earth, r_pole)
    # Both point to the centre (along -r).
    for a, r in ((a_eq, r_eq), (a_pole, r_pole)):
        assert a @ r / (np.linalg.norm(a) * np.linalg.norm(r)) < -1 + 1e-12
    point_eq = MU_EARTH_M3_S2 / WGS84_A_M**2
    point_pole = MU_EARTH_M3_S2 / WGS84_B_M**2
    # Equator: J2 adds 1.5 J2 (R/a)^2 of the central term; pole: it removes 3 J2 (R/b)^2.
    np.testing.assert_allclose(np.linalg.norm(a_eq) / point_eq - 1.0, 1.5 * J2_EARTH,
                               rtol=1e-9)
    np.testing.assert_allclose(1.0 - np.linalg.norm(a_pole) / point_pole,
                               3.0 * J2_EARTH * (R_EARTH_M / WGS84_B_M) ** 2, rtol=1e-9)


def test_j2_gravity_matches_wgs84_normal_gravity(earth):
    q = earth.q
    a_eq = np.linalg.norm(_gravity(earth, q.T @ np.array([WGS84_A_M, 0.0, 0.0])))
    a_pole = np.linalg.norm(_gravity(earth, q.T @ np.array([0.0, 0.0, WGS84_B_M])))
    g_eq = a_eq - WGS84_OMEGA_RAD_S**2 * WGS84_A_M  # the centrifugal term is outward
    # Measured: equator 4.4e-5 m/s^2, pole 1.2e-4 m/s^2 below the normal gravity: the normal
    # field's J4 and higher terms (J4 mu/a^2 ~ 1.6e-5 times factors of a few), deterministic;
    # the bounds are about twice that. A J2 sign slip moves either by ~3e-2 m/s^2.
    assert abs(g_eq - NORMAL_GRAVITY_EQUATOR_M_S2) < 1e-4
    assert abs(a_pole - NORMAL_GRAVITY_POLE_M_S2) < 2e-4
