"""kiseki's kernels against the textbook oracles of ``oracles.py``.

Every formula is written once, in numba kernels; these tests hold the EKF arc and its single
steps, the RTS recursion, the iterated smoother's linearised passes, the Cramer-Rao bound and
the floor test against independent numpy implementations on kiseki's own models (every
dynamics and measurement option). The oracles take kiseki's transition matrix and measurement
Jacobian, which ``test_dynamics.py``, ``test_propagate.py`` (``solve_ivp``) and
``test_measurements.py`` check against finite differences.

Tolerances: the oracle solves with LU and inverts where the kernels use Cholesky and the
Joseph form of the smoother, so the two differ by rounding alone: measured at most 7e-10 of a
1-sigma in the means and 3e-11 of ``sigma_i sigma_j`` in the covariances (filters, smoothers
and the bound, on the 2-core AMD EPYC VM); the bounds leave a factor of 15 and 30 for
rounding on other CPUs.
"""

import dataclasses

import numpy as np
import oracles
import pytest

from kiseki.errors import NumericalError
from kiseki.estimation.bound import posterior_crlb
from kiseki.estimation.ekf import predict, run_ekf, update
from kiseki.estimation.health import CONDITION_FLOOR, hold_to_floor
from kiseki.estimation.model import Model
from kiseki.estimation.parameters import CLOCK, ParameterRegistry
from kiseki.estimation.smoother import iterated_smooth, rts_smooth
from kiseki.numerics import cores
from kiseki.simulation.simulate import simulate_case
from kiseki.vehicle import Vehicle

#: Means: differences over their 1-sigma. Covariances: over sigma_i sigma_j.
MEAN_SIGMA = 1e-8
COVARIANCE = 1e-9


def _oracle_pass(model, obs, initial, run=(), about=None):
    model, step, noise, measure, residual, variance = oracles.kiseki_model(model, obs)
    dims = model.measurement.columns(len(obs.sensors))[1]
    x0 = np.broadcast_to(initial.x, np.shape(initial.x))[run]
    p0 = np.broadcast_to(initial.p, np.shape(initial.p))[run]

    def pick(a, tail):
        return a[run] if a.ndim > tail else a

    return oracles.ekf(step, noise, measure, residual, variance, float(initial.t_s), x0, p0,
                       obs.t_s, pick(obs.values_rad, 3), pick(obs.sigma_rad, 2),
                       pick(obs.valid, 2), dims, model.config.gate_probability, about)


def _close(a, b, sigma, what):
    err = np.max(np.abs(a - b) / sigma)
    assert err < MEAN_SIGMA, (what, err)


def _close_cov(a, b, sigma, what):
    err = np.max(np.abs(a - b) / (sigma[..., :, None] * sigma[..., None, :]))
    assert err < COVARIANCE, (what, err)


def _compare(result, ref, run=()):
    """A kernel FilterResult (one run of it) against an oracle pass."""
    sig = np.sqrt(np.diagonal(ref.p, axis1=-2, axis2=-1))
    sig_pred = np.sqrt(np.diagonal(ref.p_pred, axis1=-2, axis2=-1))
    _close(result.x[run], ref.x, sig, "x")
    _close(result.x_pred[run], ref.x_pred, sig_pred, "x_pred")
    _close_cov(result.p[run], ref.p, sig, "p")
    _close_cov(result.p_pred[run], ref.p_pred, sig_pred, "p_pred")
    _close_cov(result.cross[run], ref.cross, sig_pred, "cross")
    assert np.array_equal(result.status[run], ref.status)
    used = result.status[run] != 1
    inn = np.abs(result.innovation[run] - ref.innovation)[used]
    assert np.max(inn / result.innovation_sigma[run][used]) < MEAN_SIGMA
    np.testing.assert_allclose(result.nis[run], ref.nis, rtol=1e-6, atol=1e-9)


@pytest.fixture(scope="module")
def case(hayabusa):
    """One run, three cameras at 5 Hz."""
    return simulate_case(hayabusa, 5.0, np.arange(1), rate_index=1, single=True)


def test_ekf_arc_equals_the_textbook_filter(case):
    res = run_ekf(case.model, case.observations, case.initial)
    _compare(res, _oracle_pass(case.model, case.observations, case.initial))
    assert np.count_nonzero(res.status == 0) > 100


def test_every_run_of_a_batch_equals_the_textbook_filter(hayabusa):
    c = simulate_case(hayabusa, 1.0, np.arange(3))
    res = run_ekf(c.model, c.observations, c.initial)
    for r in range(3):
        _compare(res, _oracle_pass(c.model, c.observations, c.initial, run=(r,)), run=(r,))


def test_threads_do_not_change_a_batch(hayabusa, monkeypatch):
    """Runs go to threads over the cores: the same numbers, bit for bit, on one thread."""
    c = simulate_case(hayabusa, 1.0, np.arange(4))
    a = run_ekf(c.model, c.observations, c.initial)
    monkeypatch.setenv("KISEKI_THREADS", "1")
    assert cores() == 1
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
def test_every_dynamics_option_equals_the_textbook_filter(case, settings):
    model, initial = _variant(case, **settings)
    _compare(run_ekf(model, case.observations, initial),
             _oracle_pass(model, case.observations, initial))


def test_clock_offsets_equal_the_textbook_filter(case):
    ids = [s.id for s in case.observations.sensors]
    reg = ParameterRegistry(case.model.config.parameters.parameters
                            + ParameterRegistry.of(*(CLOCK + i for i in ids[1:])).parameters)
    model, initial = _variant(case, parameters=reg)
    model = model.for_observations(case.observations)
    assert model.measurement.clock_index[0] is None and model.measurement.clock_index[1] > 6
    _compare(run_ekf(model, case.observations, initial),
             _oracle_pass(model, case.observations, initial))


def test_bearings_beside_cameras_equal_the_textbook_filter(hayabusa):
    from test_tracker_bearing import STATIONS, _with_bearings

    c = simulate_case(hayabusa, 1.0, np.arange(1))
    obs, _ = _with_bearings(c, STATIONS, sigma_deg=0.3)
    res = run_ekf(c.model, obs, c.initial)
    _compare(res, _oracle_pass(c.model, obs, c.initial, run=(0,)), run=(0,))
    assert np.count_nonzero(res.status[..., 3:] == 0) > 20


def test_single_steps_equal_the_arc(case):
    """``predict``/``update`` of one state (the tracker's and the live service's step) give
    the arc kernel's numbers."""
    obs, state = case.observations, case.initial
    model = case.model.for_observations(obs)
    arc = run_ekf(model, obs, state)
    for k in range(5):
        pr = predict(model, state, float(obs.t_s[k]))
        up = update(model, pr, obs.site_m[k], obs.values_rad[k], obs.sigma_rad[k],
                    obs.valid[k])
        np.testing.assert_allclose(pr.state.x, arc.x_pred[k], rtol=1e-13)
        np.testing.assert_allclose(up.state.x, arc.x[k], rtol=1e-13)
        np.testing.assert_allclose(up.state.p, arc.p[k], rtol=1e-10, atol=1e-14)
        assert np.array_equal(up.status, arc.status[k])
        state = up.state


def test_smoothers_equal_the_textbook_rts(case):
    """One RTS pass, and the iterated smoother's last pass (the EKF linearised about the
    previous smoothed trajectory, then RTS), against the oracles."""
    res = run_ekf(case.model, case.observations, case.initial)
    sm = rts_smooth(res)
    xs, ps = oracles.rts(res.x, res.p, res.x_pred, res.p_pred, res.cross)
    sig = np.sqrt(np.diagonal(ps, axis1=-2, axis2=-1))
    _close(sm.x, xs, sig, "smoothed x")
    _close_cov(sm.p, ps, sig, "smoothed p")
    it = iterated_smooth(case.model, case.observations, case.initial, max_iterations=2)
    assert it.iterations == 2
    # Rerun the last pass about the trajectory it was linearised at: the oracle's numbers.
    before = iterated_smooth(case.model, case.observations, case.initial, max_iterations=1)
    about = (before.initial, before.smoothed.x)
    last = run_ekf(case.model, case.observations, case.initial, about=about)
    _compare(last, _oracle_pass(case.model, case.observations, case.initial, about=about))
    _close(it.result.x, last.x, np.sqrt(np.diagonal(last.p, axis1=-2, axis2=-1)), "pass")


def test_the_bound_equals_the_textbook_recursion(hayabusa):
    c = simulate_case(hayabusa, 1.0, np.arange(2))
    truth = np.concatenate([c.truth.x, c.truth.log_density_scale[..., None]], axis=-1)
    got = posterior_crlb(c.model, truth, c.observations, c.initial.p[0])
    model, step, noise, measure, _, variance = oracles.kiseki_model(c.model, c.observations)
    dims = model.measurement.columns(len(c.observations.sensors))[1]
    for r in range(2):
        ref = oracles.pcrlb(step, noise, measure, variance, float(c.observations.t_s[0]),
                            truth[r], c.initial.p[0], c.observations.t_s,
                            c.observations.sigma_rad[r], c.observations.valid[r], dims)
        _close_cov(got.p_filter[r], ref, np.sqrt(np.diagonal(ref, axis1=-2, axis2=-1)),
                   "bound")
    xs, ps = oracles.rts(np.zeros(got.p_filter.shape[:-1])[0], got.p_filter[0],
                         np.zeros(got.p_filter.shape[:-1])[0], got.p_pred[0], got.cross[0])
    _close_cov(got.p_smooth[0], ps, np.sqrt(np.diagonal(ps, axis1=-2, axis2=-1)), "smoothed")


def test_the_floor_test_agrees_with_numpys_eigenvalues():
    """Correlation matrices just above and just below the floor, and non-finite ones: only
    those numpy finds below the floor change, to the floor."""
    rng = np.random.default_rng(4)
    v = np.linalg.qr(rng.normal(size=(7, 7)))[0]
    mats = []
    for w_min in (CONDITION_FLOOR * 10, CONDITION_FLOOR / 10, 0.3):
        w = np.r_[w_min, rng.uniform(0.5, 2.0, 6)]
        mats.append((v * w) @ v.T)
    scale = np.diag([1e3, 1e3, 1e3, 1.0, 1.0, 1.0, 0.1])
    p = scale @ np.stack(mats) @ scale
    healthy = p[[0, 2]]
    assert hold_to_floor(healthy) is healthy  # nothing below the floor: the same array
    held = hold_to_floor(p)
    np.testing.assert_array_equal(held[[0, 2]], p[[0, 2]])
    d = np.sqrt(np.diag(held[1]))
    w = np.linalg.eigvalsh(held[1] / np.outer(d, d))
    assert abs(w[0] - CONDITION_FLOOR) < 1e-14 and np.allclose(d, np.sqrt(np.diag(p[1])))
    bad = p.copy()
    bad[2, 3, 3] = np.nan
    out = hold_to_floor(bad)
    assert np.isnan(out[2, 3, 3]) and np.array_equal(out[0], p[0])


def test_a_failure_names_the_epoch_and_the_sensors(case):
    """Sigmas far below the state's uncertainty and no gate make the innovation covariance
    singular: the arc stops there and the caller raises the located error."""
    obs = dataclasses.replace(case.observations, sigma_rad=case.observations.sigma_rad * 1e-12)
    model, initial = _variant(case, gate_probability=1.0)
    with pytest.raises(NumericalError) as err:
        run_ekf(model, obs, initial)
    text = str(err.value)
    assert "measurement update failed" in text and "singular" in text
    assert err.value.epoch_utc is not None and err.value.sensors


@pytest.mark.parametrize("failing_call", [2, 3])
def test_a_failed_pass_keeps_the_one_before(case, monkeypatch, failing_call):
    """The iterated smoother lets the previous pass go while the next runs; when the next
    fails it runs the previous one again: the same numbers as stopping before it."""
    from kiseki.errors import NumericalError
    from kiseki.estimation import smoother

    went = failing_call - 2  # iterated passes that went through before the failing one
    want = iterated_smooth(case.model, case.observations, case.initial, max_iterations=went,
                           tolerance_sigma=0.0, tolerance_m=0.0)
    calls = []

    def flaky(*args, **kwargs):
        calls.append(1)
        if len(calls) == failing_call:
            raise NumericalError("planted failure", t_s=None)
        return run_ekf(*args, **kwargs)

    monkeypatch.setattr(smoother, "run_ekf", flaky)
    got = iterated_smooth(case.model, case.observations, case.initial, max_iterations=5,
                          tolerance_sigma=0.0, tolerance_m=0.0)
    assert got.iterations == went + 1  # the failed one counted
    assert not np.any(got.converged)
    for name in ("x", "p", "x_pred", "p_pred", "cross", "innovation", "status"):
        np.testing.assert_array_equal(getattr(got.result, name), getattr(want.result, name))
    np.testing.assert_array_equal(got.smoothed.x, want.smoothed.x)
