"""Propagation: RK4 order, conservation laws, transition matrix, events, step error."""

import dataclasses

import numpy as np
from scipy.linalg import expm

from kiseki.dynamics import MU_EARTH_M3_S2, ReentryDynamics
from kiseki.propagate import descend_to_height, propagate, propagate_stm
from kiseki.simulation.simulate import nominal_dynamics, simulate_case

one_millimetre = 1e-3
one_microsecond = 1e-6


def _orbit():
    r = np.array([7000e3, 0.0, 0.0])
    v = np.array([0.0, 7.0e3, 2.5e3])
    return np.concatenate([r, v])


def _vacuum(earth, hayabusa, j2=False):
    vehicle = dataclasses.replace(hayabusa.vehicle, cd=0.0)
    return ReentryDynamics(earth, vehicle, j2=j2)


def test_rk4_converges_at_fourth_order(earth, hayabusa):
    dyn = _vacuum(earth, hayabusa)
    x0 = _orbit()
    ref = propagate(dyn, x0, 600.0, max_step_s=0.5)
    errors = [np.linalg.norm(propagate(dyn, x0, 600.0, max_step_s=h)[:3] - ref[:3])
              for h in (40.0, 20.0, 10.0)]
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all(np.abs(orders - 4.0) < 0.3), orders


def test_energy_and_angular_momentum_conserved_without_drag(earth, hayabusa):
    x0 = _orbit()
    x1 = propagate(_vacuum(earth, hayabusa), x0, 3000.0, max_step_s=2.0)

    def energy(x):
        return 0.5 * x[3:] @ x[3:] - MU_EARTH_M3_S2 / np.linalg.norm(x[:3])

    assert abs(energy(x1) / energy(x0) - 1) < 1e-10
    h0, h1 = np.cross(x0[:3], x0[3:]), np.cross(x1[:3], x1[3:])
    assert np.linalg.norm(h1 - h0) / np.linalg.norm(h0) < 1e-10
    # With J2 the energy and the angular momentum about the pole are still conserved.
    x1 = propagate(_vacuum(earth, hayabusa, j2=True), x0, 3000.0, max_step_s=2.0)
    pole = earth.q[2]
    assert abs(np.cross(x1[:3], x1[3:]) @ pole / (h0 @ pole) - 1) < 1e-10


def _fd_transition(dyn, x0, duration, max_step):
    steps = np.array([1.0] * 3 + [1e-2] * 3 + [1e-4])
    fd = np.zeros((7, 7))
    for j in range(7):
        d = np.zeros(7)
        d[j] = steps[j]
        fd[:, j] = (propagate(dyn, x0 + d, duration, max_step)
                    - propagate(dyn, x0 - d, duration, max_step)) / (2 * steps[j])
    return fd


def test_transition_matrix_matches_finite_differences(earth, hayabusa):
    """Near peak deceleration (70 s after entry), over 1 s: the midpoint-rule STM agrees
    with the derivative of the RK4 map to 0.2 % of each row's largest element, and the
    error falls as the step squared (second order)."""
    dyn = ReentryDynamics(earth, hayabusa.vehicle, log_density_scale_index=6)
    x0 = propagate(dyn, np.concatenate([hayabusa.entry.state_gcrs(earth), [0.0]]), 70.0)
    errors = []
    for max_step in (0.25, 0.125):
        x1, phi = propagate_stm(dyn, x0, 1.0, max_step)
        np.testing.assert_allclose(x1, propagate(dyn, x0, 1.0, max_step), rtol=1e-15)
        fd = _fd_transition(dyn, x0, 1.0, max_step)
        scale = np.abs(fd).max(axis=1, keepdims=True)
        errors.append(np.max(np.abs(phi - fd) / scale))
    assert errors[0] < 2e-3
    assert 3.0 < errors[0] / errors[1] < 5.0


def test_step_error_far_below_filter_uncertainty(earth, hayabusa):
    """The filter's default 0.25 s RK4 step against a 0.01 s reference, entry to 35 km:
    centimetres (the atmosphere's band kinks cost RK4 some order), while the filter's
    position uncertainty is tens of metres and its velocity uncertainty metres per second."""
    dyn = ReentryDynamics(earth, hayabusa.vehicle)
    x0 = hayabusa.entry.state_gcrs(earth)
    coarse = propagate(dyn, x0, 95.0, max_step_s=0.25)
    fine = propagate(dyn, x0, 95.0, max_step_s=0.01)
    assert np.linalg.norm(coarse[:3] - fine[:3]) < 100 * one_millimetre
    assert np.linalg.norm(coarse[3:] - fine[3:]) < 10 * one_millimetre


def test_descend_to_height_event(earth, hayabusa):
    dyn = ReentryDynamics(earth, hayabusa.vehicle)
    x0 = hayabusa.entry.state_gcrs(earth)
    c = descend_to_height(dyn, x0, 110e3)
    # The ballistic check: 110 km about 40 s after entry, 35 km 55 s later.
    assert 38.0 < c.t_s < 42.0
    assert abs(dyn.height_m(c.x) - 110e3) < 0.05
    c2 = descend_to_height(dyn, c.x, 35e3)
    assert 52.0 < c2.t_s < 58.0
    # Batched: a state already below the height crosses at once.
    both = descend_to_height(dyn, np.stack([x0, c2.x]), 60e3)
    assert both.t_s[1] == 0.0 and both.t_s[0] > 40.0
    ground = descend_to_height(dyn, c2.x, 0.0, step_s=0.5)
    lat, lon, h = earth.geodetic(ground.x[:3], c.t_s + c2.t_s + ground.t_s)
    # Ballistic, no parachute: down near Woomera.
    assert abs(np.degrees(lat) + 31.7) < 0.3 and abs(np.degrees(lon) - 136.5) < 0.5


def test_step_transition_is_the_series_of_the_midpoint_exponential(hayabusa, earth):
    """One RK4 step's transition matrix is ``exp(A_mid h)`` to fourth order (scipy's
    ``expm`` as the authority), ``A_mid`` the Jacobian at the second RK4 stage: low in the
    atmosphere (35 km, drag dominant) with a 1 s step, the difference is the first omitted
    term ``(A h)^5 / 120`` (measured 5.2e-6 against 5.3e-6), far below the 4th-order term
    ``(A h)^4 / 24`` (1.7e-4) that a wrong coefficient would leave."""
    c = simulate_case(hayabusa, 1.0, np.arange(1), single=True)
    dyn = nominal_dynamics(hayabusa, earth)
    x = c.truth.x[0, -1]
    assert 30e3 < dyn.height_m(x) < 40e3
    h = 1.0
    _, a = dyn.rates_and_jacobian(x + 0.5 * h * dyn.rates(x))
    _, phi = propagate_stm(dyn, x, h, max_step_s=h)
    next_term = np.max(np.abs(np.linalg.matrix_power(a * h, 5))) / 120.0
    assert np.max(np.abs(phi - expm(a * h))) < 2.0 * next_term
    assert 10.0 * next_term < np.max(np.abs(np.linalg.matrix_power(a * h, 4))) / 24.0
