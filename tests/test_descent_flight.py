"""Descent dynamics against independent authorities: the gravity potential (finite
differences), the textbook eastward deflection of a dropped body, scipy's DOP853 on the same
equations, and the canopy drift in a uniform wind."""

import numpy as np
import pytest
from astropy.time import Time
from scipy.integrate import solve_ivp

from kiseki.descent.drag import DRAG_TABLES, SHAPE_FACTORS, brick_shape_factor, mean_area_m2
from kiseki.descent.flight import (
    RHO_SEA_LEVEL_KG_M3,
    FlightParameters,
    ballistic_rates,
    fly,
    gravity_itrs,
)
from kiseki.descent.profile import Profile
from kiseki.descent.start import CartesianStart, EndPoint, check_covariance
from kiseki.dynamics import J2_EARTH, MU_EARTH_M3_S2, R_EARTH_M
from kiseki.errors import InputError
from kiseki.frames import (
    ERA_RATE_RAD_S,
    EarthRotation,
    enu_basis,
    geodetic_to_itrs,
    itrs_to_geodetic,
)


def _potential(r):
    rn = np.linalg.norm(r)
    s = r[2] / rn
    return MU_EARTH_M3_S2 / rn * (1.0 - J2_EARTH * (R_EARTH_M / rn) ** 2 * (1.5 * s * s - 0.5))


def test_gravity_is_the_gradient_of_the_j2_potential():
    r = geodetic_to_itrs(np.radians(-29.3), np.radians(137.5), 18e3)
    step = 1.0
    grad = np.array([(_potential(r + step * e) - _potential(r - step * e)) / (2 * step)
                     for e in np.eye(3)])
    # Central differences of a smooth potential at 1 m: error ~1e-9 m/s^2.
    np.testing.assert_allclose(gravity_itrs(r), grad, atol=1e-8)


def _still(top=40e3):
    return Profile.standard(top_m=top)


def test_eastward_deflection_of_a_dropped_body():
    """Vacuum drop from 10 km at rest on the equator: east deflection (1/3) w g t^3
    (Landau & Lifshitz, Mechanics, sec. 39, problem 1)."""
    lat, lon, h = 0.0, 0.3, 10e3
    r0 = geodetic_to_itrs(lat, lon, h)
    x0 = np.concatenate([r0, np.zeros(3)])[None]
    p = FlightParameters(np.zeros(1), np.ones(1))
    land = fly(x0, p, _still(), DRAG_TABLES["sphere"], max_step_s=0.5)
    e, n, _ = enu_basis(lat, lon)
    t = land.t_s[0]
    g = np.linalg.norm(gravity_itrs(r0[None])[0]) - ERA_RATE_RAD_S**2 * np.linalg.norm(r0)
    assert t == pytest.approx(np.sqrt(2 * h / g), rel=2e-3)  # g grows 0.3 % on the way down
    east = (land.r_itrs_m[0] - geodetic_to_itrs(lat, lon, 0.0)) @ e
    # 21.7 m; the formula ignores g's growth with depth (0.3 %) and second-order terms.
    assert east == pytest.approx(ERA_RATE_RAD_S * g * t**3 / 3.0, rel=0.01)


def test_rk4_and_ground_event_against_dop853():
    prof = Profile.standard(top_m=30e3)
    h = np.arange(-1000.0, 30e3 + 1, 500.0)
    prof = Profile(prof.height_m, prof.density_kg_m3, prof.temperature_k, prof.pressure_pa,
                   15.0 * np.sin(h / 4000.0), 5.0 + h / 2000.0, np.zeros(h.size), "windy")
    m = 0.5
    p = FlightParameters(mean_area_m2(m, 3400.0, SHAPE_FACTORS["sphere"]) / m * np.ones(1),
                         np.ones(1))
    lat, lon = np.radians(-29.27), np.radians(137.48)
    r0 = geodetic_to_itrs(lat, lon, 18e3)
    e, n, u = enu_basis(lat, lon)
    v0 = 3000.0 * (0.37 * e - 0.93 * u)
    x0 = np.concatenate([r0, v0])
    land = fly(x0[None], p, prof, DRAG_TABLES["sphere"], ground_height_m=-15.0)

    def rhs(_t, x):
        return ballistic_rates(x[None], prof, DRAG_TABLES["sphere"], p)[0][0]

    def ground(_t, x):
        return itrs_to_geodetic(x[:3])[2] + 15.0
    ground.terminal, ground.direction = True, -1
    ref = solve_ivp(rhs, (0, 2000), x0, method="DOP853", rtol=1e-11, atol=1e-6,
                    events=ground)
    r_ref = ref.y_events[0][0][:3]
    # RK4 steps of up to 4 s, a third of the drag time: measured under 2 m and 10 ms; 2 m bound.
    assert np.linalg.norm(land.r_itrs_m[0] - r_ref) < 2.0
    assert land.t_s[0] == pytest.approx(ref.t_events[0][0], abs=0.05)


def test_canopy_drifts_with_a_uniform_wind():
    base = Profile.standard(top_m=12e3)
    n = base.height_m.size
    prof = Profile(base.height_m, base.density_kg_m3, base.temperature_k, base.pressure_pa,
                   np.full(n, 8.0), np.full(n, -3.0), np.zeros(n), "uniform wind")
    lat, lon = np.radians(-31.0), np.radians(136.0)
    r0 = geodetic_to_itrs(lat, lon, 9e3)
    p = FlightParameters(np.ones(1) * 0.01, np.ones(1), None, np.array([10e3]),
                         np.array([6.0]))
    land = fly(np.concatenate([r0, np.zeros(3)])[None], p, prof, DRAG_TABLES["hayabusa"])
    hs = np.linspace(0.0, 9e3, 9001)
    rho = base.at(hs).density_kg_m3
    t_ref = np.trapezoid(1.0 / (6.0 * np.sqrt(RHO_SEA_LEVEL_KG_M3 / rho)), hs)
    # Quadrature of dh / v_t(h) against RK4 in 10 s steps: measured 1e-5 s.
    assert land.t_s[0] == pytest.approx(t_ref, abs=1.0)
    e, nn, _ = enu_basis(lat, lon)
    d = land.r_itrs_m[0] - geodetic_to_itrs(lat, lon, 0.0)
    # Drift = wind x time; the local east/north turn slowly over 10 km: 1 m bound.
    assert d @ e == pytest.approx(8.0 * t_ref, abs=1.0 + 8.0)
    assert d @ nn == pytest.approx(-3.0 * t_ref, abs=1.0 + 3.0)


def test_shape_factors_from_geometry():
    assert SHAPE_FACTORS["sphere"] == pytest.approx(1.2090, abs=1e-4)
    assert brick_shape_factor(1, 1, 1) == pytest.approx(1.5)
    assert brick_shape_factor(13, 7, 6) == pytest.approx(1.579, abs=1e-3)
    # Carter et al. 2009 sphere fit: continuous at its break (0.658 both sides).
    s = DRAG_TABLES["sphere"]
    assert s(0.722) == pytest.approx(0.6586, abs=1e-3) and s(20.0) == pytest.approx(0.92, 1e-3)


def test_gcrs_start_velocity_by_finite_differences():
    epoch = Time("2010-06-13T13:52:00", scale="utc")
    earth = EarthRotation.at(epoch)
    r = earth.to_gcrs(geodetic_to_itrs(np.radians(-30.0), np.radians(135.0), 35e3), 0.0)
    v = np.array([3000.0, -2000.0, 1000.0])
    start = CartesianStart.from_gcrs(epoch, np.concatenate([r, v]), np.eye(6))
    dt = 1e-3
    fd = (earth.to_itrs(r + v * dt, dt) - earth.to_itrs(r - v * dt, -dt)) / (2 * dt)
    np.testing.assert_allclose(start.mean[3:], fd, atol=1e-4)
    np.testing.assert_allclose(start.mean[:3], earth.to_itrs(r, 0.0), atol=1e-6)


def test_covariance_checks():
    with pytest.raises(InputError, match="positive semi-definite"):
        check_covariance(np.diag([1.0, 1, 1, 1, 1, -1.0]), 6)
    with pytest.raises(InputError, match="6x6"):
        check_covariance(np.eye(5), 6)


def test_end_point_direction():
    ep = EndPoint(Time("2015-11-27T10:43:51"), np.array([-29.0, 137.0, 18e3, 3000.0, 30.0, 90.0]),
                  np.zeros(6))
    x = ep.to_itrs(ep.mean)
    e, n, u = enu_basis(np.radians(-29.0), np.radians(137.0))
    v = x[3:] / 3000.0
    # Moving east (azimuth 90) and down at 30 degrees from the vertical.
    assert v @ e == pytest.approx(0.5) and v @ u == pytest.approx(-np.sqrt(3) / 2)
    assert abs(v @ n) < 1e-12


