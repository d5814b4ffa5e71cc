"""Dynamics: analytic Jacobians against central finite differences, and physical checks."""

import dataclasses

import numpy as np
import pytest

from kiseki.dynamics import ReentryDynamics
from kiseki.propagate import propagate
from kiseki.vehicle import Vehicle

ten_centimetres = 0.1


def _state_at(earth, hayabusa, seconds):
    dyn = ReentryDynamics(earth, hayabusa.vehicle)
    return propagate(dyn, hayabusa.entry.state_gcrs(earth), seconds)


def _fd_jacobian(dyn, x):
    n = x.size
    steps = np.array([1.0] * 3 + [1e-3] * 3 + [1e-6] * (n - 6))
    jac = np.zeros((x.size, n))
    for j in range(n):
        d = np.zeros(n)
        d[j] = steps[j]
        jac[:, j] = (dyn.rates(x + d) - dyn.rates(x - d)) / (2 * steps[j])
    return jac


@pytest.mark.parametrize("lift", [0.0, 0.3])
@pytest.mark.parametrize("j2", [False, True])
@pytest.mark.parametrize("seconds", [45.0, 80.0])
def test_jacobian_matches_finite_differences(earth, hayabusa, lift, j2, seconds):
    vehicle = dataclasses.replace(hayabusa.vehicle, cl=lift)
    dyn = ReentryDynamics(earth, vehicle, j2=j2, cd_index=6, log_density_scale_index=7,
                          log_beta_index=8)
    x6 = _state_at(earth, hayabusa, seconds)
    x = np.concatenate([x6, [1.2, 0.15, np.log(vehicle.ballistic_coefficient_kg_m2) + 0.3]])
    _, jac = dyn.rates_and_jacobian(x)
    fd = _fd_jacobian(dyn, x)
    scale = np.abs(fd).max(axis=1, keepdims=True) + 1e-30
    assert np.max(np.abs(jac - fd) / scale) < 1e-6


def test_jacobian_batched_equals_single(earth, hayabusa):
    dyn = ReentryDynamics(earth, hayabusa.vehicle, log_density_scale_index=6)
    xs = np.stack([np.concatenate([_state_at(earth, hayabusa, s), [0.1 * s / 80]])
                   for s in (40.0, 60.0, 80.0)])
    rates, jac = dyn.rates_and_jacobian(xs)
    for i in range(3):
        r1, j1 = dyn.rates_and_jacobian(xs[i])
        np.testing.assert_allclose(rates[i], r1, rtol=1e-14)
        np.testing.assert_allclose(jac[i], j1, rtol=1e-13, atol=1e-20)


def test_height_neglecting_polar_motion_is_within_ten_centimetres(earth, hayabusa):
    dyn = ReentryDynamics(earth, hayabusa.vehicle)
    for s in (0.0, 40.0, 90.0):
        x = _state_at(earth, hayabusa, s)
        exact = earth.height_m(x[:3], s)
        assert abs(dyn.height_m(x) - exact) < ten_centimetres


def test_drag_opposes_earth_relative_velocity(earth, hayabusa):
    x = _state_at(earth, hayabusa, 80.0)
    full = ReentryDynamics(earth, hayabusa.vehicle).rates(x)[3:]
    vac = ReentryDynamics(earth, dataclasses.replace(hayabusa.vehicle, cd=1e-12)).rates(x)[3:]
    drag = full - vac
    v_er = x[3:] - np.cross(earth.omega_gcrs_rad_s, x[:3])
    cosang = drag @ v_er / (np.linalg.norm(drag) * np.linalg.norm(v_er))
    assert cosang < -0.999999999
    # Its size is rho S C_D v^2 / 2m.
    h = earth.height_m(x[:3], 80.0)
    from kiseki.atmosphere import exponential_density

    rho = exponential_density(h)[0]
    v = hayabusa.vehicle
    expected = rho * v.reference_area_m2 * v.cd * (v_er @ v_er) / (2 * v.mass_kg)
    assert np.isclose(np.linalg.norm(drag), expected, rtol=1e-5)  # h to cm


def test_lift_is_perpendicular_and_upward(earth, hayabusa):
    x = _state_at(earth, hayabusa, 70.0)
    base = ReentryDynamics(earth, hayabusa.vehicle).rates(x)[3:]
    lifted = ReentryDynamics(earth, dataclasses.replace(hayabusa.vehicle, cl=0.2)).rates(x)[3:]
    lift = lifted - base
    v_er = x[3:] - np.cross(earth.omega_gcrs_rad_s, x[:3])
    assert abs(lift @ v_er) / (np.linalg.norm(lift) * np.linalg.norm(v_er)) < 1e-12
    assert lift @ x[:3] > 0


def test_vehicle_from_diameter():
    v = Vehicle.from_diameter(16.7, 0.40, 1.14)
    assert np.isclose(v.reference_area_m2, 0.12566370614359174)
    assert np.isclose(v.ballistic_coefficient_kg_m2, 16.7 / (1.14 * 0.12566370614359174))
