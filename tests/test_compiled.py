"""The compiled kernels (numba, the ``fast`` extra) against the pure path they mirror.

Issue 14: the same numbers as the reference path to 1e-9 relative. Every comparison runs the
same call twice, once with ``KISEKI_COMPILED=0``; what is compared is every array a pass
keeps (means, covariances, cross covariances, innovations and their sigmas, NIS, gate
decisions). Measured differences are printed in the asserts' messages; on the 2-core VM
they are at most 4e-9 of a 1-sigma for means (the filter is a long chain of rounding) and
1e-10 of the covariance scale, so the bounds below leave a factor of about 3 to 10.
"""

import dataclasses

import numpy as np
import pytest

from kiseki.errors import NumericalError
from kiseki.estimation import compiled
from kiseki.estimation.bound import posterior_crlb
from kiseki.estimation.ekf import predict, run_ekf, update
from kiseki.estimation.health import CONDITION_FLOOR, hold_to_floor
from kiseki.estimation.model import Model
from kiseki.estimation.parameters import CLOCK, ParameterRegistry
from kiseki.estimation.smoother import iterated_smooth, rts_smooth
from kiseki.simulation.simulate import simulate_case
from kiseki.vehicle import Vehicle

pytestmark = pytest.mark.skipif(not compiled.enabled(), reason="numba is not installed "
                                "(the fast extra) or KISEKI_COMPILED=0")

#: Means: differences over their 1-sigma. Covariances: over sigma_i sigma_j.
MEAN_SIGMA = 3e-8
COVARIANCE = 1e-9


def _pure(monkeypatch, fn, *args, **kwargs):
    with monkeypatch.context() as m:
        m.setenv("KISEKI_COMPILED", "0")
        assert compiled.kernel_for(args[0], None) is None
        return fn(*args, **kwargs)


def _compare_pass(a, b):
    """Every array of two FilterResults."""
    sig = np.sqrt(np.diagonal(b.p, axis1=-2, axis2=-1))
    sig_pred = np.sqrt(np.diagonal(b.p_pred, axis1=-2, axis2=-1))
    for name, s in (("x", sig), ("x_pred", sig_pred)):
        err = np.max(np.abs(getattr(a, name) - getattr(b, name)) / s)
        assert err < MEAN_SIGMA, (name, err)
    for name, s in (("p", sig), ("p_pred", sig_pred), ("cross", None)):
        s = sig_pred if s is None else s
        err = np.max(np.abs(getattr(a, name) - getattr(b, name))
                     / (s[..., :, None] * s[..., None, :]))
        assert err < COVARIANCE, (name, err)
    inn = np.max(np.abs(a.innovation - b.innovation) / b.innovation_sigma)
    assert inn < MEAN_SIGMA, inn
    np.testing.assert_allclose(a.innovation_sigma, b.innovation_sigma, rtol=1e-9)
    np.testing.assert_allclose(a.nis_sensor, b.nis_sensor, rtol=1e-7, atol=1e-12)
    np.testing.assert_allclose(a.nis, b.nis, rtol=1e-7, atol=1e-12)
    assert np.array_equal(a.status, b.status)
    assert np.array_equal(a.dof, b.dof)


@pytest.fixture(scope="module")
def case(hayabusa):
    """One run, three cameras at 5 Hz."""
    return simulate_case(hayabusa, 5.0, np.arange(1), rate_index=1, single=True)


def test_ekf_pass_equals_the_pure_path(case, monkeypatch):
    a = run_ekf(case.model, case.observations, case.initial)
    b = _pure(monkeypatch, run_ekf, case.model, case.observations, case.initial)
    _compare_pass(a, b)
    assert np.count_nonzero(a.status == 0) > 100


def test_batched_runs_equal_the_pure_batch(hayabusa, monkeypatch):
    c = simulate_case(hayabusa, 1.0, np.arange(4))
    a = run_ekf(c.model, c.observations, c.initial)
    b = _pure(monkeypatch, run_ekf, c.model, c.observations, c.initial)
    assert a.x.shape[0] == 4
    _compare_pass(a, b)


def test_threads_do_not_change_a_batch(hayabusa, monkeypatch):
    """Runs go to threads over the cores: the same numbers, bit for bit, on one thread."""
    c = simulate_case(hayabusa, 1.0, np.arange(4))
    a = run_ekf(c.model, c.observations, c.initial)
    monkeypatch.setenv("KISEKI_THREADS", "1")
    assert compiled.cores() == 1
    b = run_ekf(c.model, c.observations, c.initial)
    assert np.array_equal(a.x, b.x) and np.array_equal(a.p, b.p)


def _variant(case, **config) -> tuple[Model, object]:
    """The case's model with other settings and (optionally) another vehicle."""
    vehicle = config.pop("vehicle", case.model.dynamics.vehicle)
    cfg = dataclasses.replace(case.model.config, **config)
    model = Model.build(case.model.dynamics.earth, vehicle, cfg)
    x6, p6 = case.initial.x[:6], case.initial.p[:6, :6]
    return model, model.initial_state(case.initial.t_s, x6, p6)


@pytest.mark.parametrize("settings", [
    # C_D estimated, lift (a lifting capsule), no J2, white acceleration noise
    {"parameters": ParameterRegistry.of("cd"), "j2": False, "acceleration_noise_m2_s3": 1e-2,
     "vehicle": Vehicle(16.7, 0.1257, 1.14, 0.3, "lifting")},
    # ln(beta) and the density scale together, the gate off
    {"parameters": ParameterRegistry.of("log_beta", "log_density_scale"),
     "gate_probability": 1.0},
    # position and velocity alone, small steps
    {"parameters": ParameterRegistry(()), "max_step_s": 0.05},
], ids=["cd-lift-noj2-accel", "beta-scale-nogate", "rv-small-steps"])
def test_every_dynamics_option_equals_the_pure_path(case, monkeypatch, settings):
    model, initial = _variant(case, **settings)
    a = run_ekf(model, case.observations, initial)
    b = _pure(monkeypatch, run_ekf, model, case.observations, initial)
    _compare_pass(a, b)


def test_clock_offsets_equal_the_pure_path(case, monkeypatch):
    ids = [s.id for s in case.observations.sensors]
    reg = ParameterRegistry(case.model.config.parameters.parameters
                            + ParameterRegistry.of(*(CLOCK + i for i in ids[1:])).parameters)
    model, initial = _variant(case, parameters=reg)
    model = model.for_observations(case.observations)
    assert model.measurement.clock_index[0] is None and model.measurement.clock_index[1] > 6
    a = run_ekf(model, case.observations, initial)
    b = _pure(monkeypatch, run_ekf, model, case.observations, initial)
    _compare_pass(a, b)


def test_bearings_beside_cameras_equal_the_pure_path(hayabusa, monkeypatch):
    from test_tracker_bearing import STATIONS, _with_bearings

    c = simulate_case(hayabusa, 1.0, np.arange(2))
    obs, _ = _with_bearings(c, STATIONS, sigma_deg=0.3)
    a = run_ekf(c.model, obs, c.initial)
    b = _pure(monkeypatch, run_ekf, c.model, obs, c.initial)
    _compare_pass(a, b)
    assert np.count_nonzero(a.status[..., 3:] == 0) > 50


def test_single_steps_equal_the_pure_path(case, monkeypatch):
    """``predict``/``update`` of one state (the tracker's and the live service's step),
    also linearised about another point (the iterated smoother's)."""
    obs, state = case.observations, case.initial
    model = case.model.for_observations(obs)
    for k in range(5):
        about = state.x + np.r_[30.0, -20.0, 10.0, 1.0, -2.0, 0.5, 0.01]
        for ab in (None, about):
            pa = predict(model, state, float(obs.t_s[k]) + 0.37, about=ab)
            pb = _pure(monkeypatch, predict, model, state, float(obs.t_s[k]) + 0.37, about=ab)
            np.testing.assert_allclose(pa.state.x, pb.state.x, rtol=1e-12)
            np.testing.assert_allclose(pa.state.p, pb.state.p, rtol=1e-9, atol=1e-12)
            np.testing.assert_allclose(pa.cross, pb.cross, rtol=1e-9, atol=1e-12)
            args = (obs.site_m[k], obs.values_rad[k], obs.sigma_rad[k], obs.valid[k])
            ua = update(model, pa, *args, about=None if ab is None else pa.state.x + 1.0)
            ub = _pure(monkeypatch, update, model, pa, *args,
                       about=None if ab is None else pa.state.x + 1.0)
            np.testing.assert_allclose(ua.state.x, ub.state.x, rtol=1e-12)
            np.testing.assert_allclose(ua.state.p, ub.state.p, rtol=1e-8, atol=1e-12)
            np.testing.assert_allclose(ua.innovation, ub.innovation, rtol=1e-8, atol=1e-15)
            assert np.array_equal(ua.status, ub.status) and ua.dof == ub.dof
        state = ua.state


def test_smoothers_equal_the_pure_path(case, monkeypatch):
    a = rts_smooth(run_ekf(case.model, case.observations, case.initial))
    with monkeypatch.context() as m:
        m.setenv("KISEKI_COMPILED", "0")
        b = rts_smooth(run_ekf(case.model, case.observations, case.initial))
        ib = iterated_smooth(case.model, case.observations, case.initial)
    ia = iterated_smooth(case.model, case.observations, case.initial)
    assert ia.iterations == ib.iterations and np.array_equal(ia.converged, ib.converged)
    for sa, sb in ((a, b), (ia.smoothed, ib.smoothed)):
        sig = np.sqrt(np.diagonal(sb.p, axis1=-2, axis2=-1))
        assert np.max(np.abs(sa.x - sb.x) / sig) < MEAN_SIGMA
        assert np.max(np.abs(sa.p - sb.p) / (sig[..., :, None] * sig[..., None, :])) < COVARIANCE
    _compare_pass(ia.result, ib.result)


def test_the_bound_equals_the_pure_path(hayabusa, monkeypatch):
    c = simulate_case(hayabusa, 1.0, np.arange(3))
    truth = np.concatenate([c.truth.x, c.truth.log_density_scale[..., None]], axis=-1)
    a = posterior_crlb(c.model, truth, c.observations, c.initial.p[0])
    b = _pure(monkeypatch, posterior_crlb, c.model, truth, c.observations, c.initial.p[0])
    for pa, pb in ((a.p_filter, b.p_filter), (a.p_smooth, b.p_smooth)):
        sig = np.sqrt(np.diagonal(pb, axis1=-2, axis2=-1))
        assert np.max(np.abs(pa - pb) / (sig[..., :, None] * sig[..., None, :])) < COVARIANCE


def test_the_floor_test_agrees_with_numpy(monkeypatch):
    """Correlation matrices just above and just below the floor, and non-finite ones."""
    rng = np.random.default_rng(4)
    v = np.linalg.qr(rng.normal(size=(7, 7)))[0]
    mats = []
    for w_min in (CONDITION_FLOOR * 10, CONDITION_FLOOR / 10, 0.3):
        w = np.r_[w_min, rng.uniform(0.5, 2.0, 6)]
        mats.append((v * w) @ v.T)
    scale = np.diag([1e3, 1e3, 1e3, 1.0, 1.0, 1.0, 0.1])
    p = scale @ np.stack(mats) @ scale
    bad = p.copy()
    bad[1] = p[0]
    bad[2, 3, 3] = np.nan
    for arr in (p[[0, 2]], p, bad):
        a = hold_to_floor(arr)
        with monkeypatch.context() as m:
            m.setenv("KISEKI_COMPILED", "0")
            b = hold_to_floor(arr)
        np.testing.assert_allclose(a, b, rtol=1e-12, equal_nan=True)
    healthy = p[[0, 2]]
    assert hold_to_floor(healthy) is healthy  # nothing below the floor: the same array


def test_a_failure_raises_the_pure_paths_error(case, monkeypatch):
    """Sigmas far below the state's uncertainty and no gate make the innovation covariance
    singular: the compiled pass stops there, the pure step raises its located error, word
    for word the same as without the kernels."""
    obs = dataclasses.replace(case.observations, sigma_rad=case.observations.sigma_rad * 1e-12)
    model, initial = _variant(case, gate_probability=1.0)
    with pytest.raises(NumericalError) as a:
        run_ekf(model, obs, initial)
    with pytest.raises(NumericalError) as b:
        _pure(monkeypatch, run_ekf, model, obs, initial)
    assert str(a.value) == str(b.value)
    assert "singular" in str(a.value)
