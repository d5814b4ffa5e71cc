"""Covariances that stay covariances (docs/numerics.md), and numerical failures that say where.

The low arc: below 25 km the capsule is slow, drag damps its air-relative velocity within
seconds and, with no process noise on position and velocity, the filter's covariance becomes
singular to working precision. The textbook RTS step (implemented here as the reference,
Sarkka 2013 eq. 8.6, with the raw ``P_pred`` solve kiseki used before) turns that into
negative and NaN variances on this short arc; kiseki's smoother must not.
"""

import dataclasses

import numpy as np
import pytest

import kiseki
from kiseki.apps.simulate import simulate_files
from kiseki.cli import main
from kiseki.errors import InputError, NumericalError
from kiseki.estimation import smoother as smoother_module
from kiseki.estimation import solve as solve_module
from kiseki.estimation.ekf import run_ekf
from kiseki.estimation.health import (
    CONDITION_FLOOR,
    check_estimate,
    diagnose,
    hold_to_floor,
    smallest_correlation_eigenvalue,
)
from kiseki.estimation.model import GaussianState
from kiseki.estimation.sequential import filter_step, run_filter
from kiseki.estimation.smoother import iterated_smooth, rts, rts_smooth, smoother_gains
from kiseki.estimation.ukf import SigmaPoints
from kiseki.simulation.simulate import simulate_case

#: Rounding of a covariance rebuilt from its eigenbasis, relative to the floor it was held to.
FLOOR_ROUNDING = 0.01


def textbook_rts(p, p_pred, cross):
    """The reference: ``G = C P_pred^-1`` by a raw solve, ``P + G (P_s - P_pred) G^T``."""
    p_s = np.array(p, copy=True)
    for k in range(p.shape[0] - 2, -1, -1):
        g = np.linalg.solve(p_pred[k + 1], cross[k + 1].T).T
        ps = p[k] + g @ (p_s[k + 1] - p_pred[k + 1]) @ g.T
        p_s[k] = 0.5 * (ps + ps.T)
    return p_s


@pytest.fixture(scope="module")
def low_arc(hayabusa):
    """The Hayabusa track from 25 km (800 m/s, 45 deg down) to 2 km, one run, 0.25 Hz."""
    entry = dataclasses.replace(hayabusa.entry, latitude_deg=-31.7, longitude_deg=136.5,
                                height_m=25e3, speed_m_s=800.0, flight_path_angle_deg=-45.0)
    scenario = dataclasses.replace(hayabusa, entry=entry, start_height_m=24e3,
                                   end_height_m=2e3)
    case = simulate_case(scenario, 0.25, [0], single=True)
    return case, run_ekf(case.model, case.observations, case.initial)


def raw_filter(case):
    """The filter's own covariances, step by step, before ``run_filter`` holds them to the
    floor: ``p_pred``, ``p`` and ``cross`` ``(K, n, n)``."""
    obs, state, kept = case.observations, case.initial, []
    model = case.model.for_observations(obs)
    for k in range(obs.t_s.size):
        pr, up = filter_step(kiseki.estimation.ekf.predict, kiseki.estimation.ekf.update,
                             model, state, float(obs.t_s[k]), obs.site_m[k],
                             obs.values_rad[k], obs.sigma_rad[k], obs.valid[k])
        kept.append((pr.state.p, up.state.p, pr.cross))
        state = up.state
    return [np.stack(a) for a in zip(*kept, strict=True)]


def test_the_textbook_step_fails_on_the_low_arc(low_arc):
    """The cause is on this arc: the filter's covariance reaches rounding level and the
    textbook step on it gives broken covariances."""
    case, res = low_arc
    p_pred, p, cross = raw_filter(case)
    # Rounding level: measured 6e-16.
    assert np.min(smallest_correlation_eigenvalue(p_pred)) < 1e-14
    p_s = textbook_rts(p, p_pred, cross)
    bad = diagnose(p_s) != ""
    assert np.count_nonzero(bad) > 10  # measured: all 53 epochs
    assert np.count_nonzero(diagnose(rts(p, p_pred, cross)[1]) != "") == 0


def test_low_arc_smoothed_covariances_are_covariances(low_arc):
    case, res = low_arc
    smooth = rts_smooth(res)
    for p in (res.p_pred, res.p, smooth.p):
        assert np.all(diagnose(p) == "")
        assert smallest_correlation_eigenvalue(p).min() >= \
            (1.0 - FLOOR_ROUNDING) * CONDITION_FLOOR
    check_estimate(case.observations, [("smoothed", smooth.x, smooth.p)])
    # The sigmas mean something: every position error inside 4 sigma (measured: 2.6 at
    # worst) and no sigma above the 1 km prior of the first epoch (measured: 52 m).
    err = smooth.x[:, :3] - case.truth.x[0, :, :3]
    sigma = np.sqrt(np.diagonal(smooth.p, axis1=-2, axis2=-1))[:, :3]
    assert np.all(np.abs(err) < 4.0 * sigma)
    assert sigma.max() < 1000.0


def test_low_arc_gain_solves_its_equation(low_arc):
    """Where ``P_pred`` is not at the floor the gain is exact: ``G P_pred = C``."""
    case, res = low_arc
    w = smallest_correlation_eigenvalue(res.p_pred[1:])
    healthy = w > 1e3 * CONDITION_FLOOR
    assert np.count_nonzero(healthy) > 10
    g = smoother_gains(res.p_pred[1:][healthy], res.cross[1:][healthy])
    c = res.cross[1:][healthy]
    # 1e-9 of the largest entry: the solve's rounding times a condition number below 1e7.
    assert np.allclose(g @ res.p_pred[1:][healthy], c, rtol=0.0,
                       atol=1e-9 * np.abs(c).max())


def test_a_diverged_pass_smooths_to_nan_without_raising(low_arc):
    """A filter pass gone non-finite gives NaN where it is, for the checks to report."""
    case, res = low_arc
    p_pred = res.p_pred.copy()
    p_pred[9] = np.nan
    x_s, p_s = rts(res.p, p_pred, res.cross, res.x, res.x_pred)
    assert np.all(np.isnan(x_s[:9])) and np.all(np.isfinite(x_s[9:]))
    assert np.all(diagnose(p_s[9:]) == "")


def test_iterated_smoother_on_the_low_arc(low_arc):
    case, res = low_arc
    it = iterated_smooth(case.model, case.observations, case.initial, first=res)
    assert np.all(it.converged) and np.all(np.isfinite(it.smoothed.x))
    assert np.all(diagnose(it.smoothed.p) == "")
    assert it.spread is None  # converged: nothing widened


def test_an_unconverged_iterations_spread_is_its_last_passes_covariance():
    """Passes that cycle between two states a, b, a (the CMN event's gate cycle): the
    spread is numpy's sample covariance of the three (Delta^2 / 3 along the difference,
    whatever else), zero for a run of the batch that converged, none when all did."""
    rng = np.random.default_rng(0)
    a = rng.normal(size=(2, 4, 3))  # two runs, four epochs, three state components
    b = a + rng.normal(size=a.shape)
    converged = np.array([False, True])
    got = smoother_module.pass_spread([b, a, b, a], converged)  # the last three count
    for k in range(4):
        want = np.cov(np.stack([a[0, k], b[0, k], a[0, k]]), rowvar=False)
        np.testing.assert_allclose(got[0, k], want, rtol=1e-12, atol=1e-15)
    assert np.all(got[1] == 0.0)
    assert smoother_module.pass_spread([a, b], np.array([True, True])) is None


@pytest.fixture(scope="module")
def normal_arc(hayabusa):
    """The embedded Hayabusa scenario at 1 Hz, three sites, one run."""
    return simulate_case(hayabusa, 1.0, [0], single=True)


def test_rts_equals_the_textbook_on_a_normal_arc(normal_arc):
    """Hayabusa at 1 Hz, three sites: no covariance near the floor, so the Joseph form
    and the scaled gain give the textbook numbers to rounding."""
    case = normal_arc
    res = run_ekf(case.model, case.observations, case.initial)
    # Measured 3.7e-4: eight decades above the floor.
    assert smallest_correlation_eigenvalue(res.p_pred).min() > 1e4 * CONDITION_FLOOR
    _, p_new = rts(res.p, res.p_pred, res.cross)
    p_ref = textbook_rts(res.p, res.p_pred, res.cross)
    s = np.sqrt(np.diagonal(p_ref, axis1=-2, axis2=-1))
    # 1e-9 of sigma_i sigma_j: measured 1.2e-12 (rounding of the two forms).
    assert np.max(np.abs(p_new - p_ref) / (s[..., :, None] * s[..., None, :])) < 1e-9


def test_hold_to_floor_changes_only_what_is_below_it():
    rng = np.random.default_rng(5)
    a = rng.normal(size=(4, 6, 6))
    p = a @ np.swapaxes(a, -1, -2) + 0.1 * np.eye(6)
    assert hold_to_floor(p) is p  # healthy: the same array back
    scale = np.array([1e3, 1e3, 1e3, 1.0, 1.0, 1e-2])  # metres, m/s, a parameter
    b = rng.normal(size=(6, 5))
    singular = b @ b.T  # rank 5
    q = p.copy()
    q[2] = singular * np.outer(scale, scale)
    out = hold_to_floor(q)
    assert out is not q and np.array_equal(out[[0, 1, 3]], q[[0, 1, 3]])
    w = smallest_correlation_eigenvalue(out[2])
    assert abs(w - CONDITION_FLOOR) < FLOOR_ROUNDING * CONDITION_FLOOR
    # The sigmas are kept (to the floor's share of a variance).
    assert np.allclose(np.diagonal(out[2]), np.diagonal(q[2]), rtol=1e-11)
    nan = q.copy()
    nan[1, 0, 0] = np.nan
    assert np.isnan(hold_to_floor(nan)[1, 0, 0])  # left for check_estimate to report


def test_check_estimate_names_the_epoch_and_the_sensors(low_arc):
    case, res = low_arc
    obs = case.observations
    p = res.p.copy()
    k = 7
    p[k, 3, 3] = -1.0
    with pytest.raises(NumericalError) as info:
        check_estimate(obs, [("smoothed", res.x, p)])
    text = str(info.value)
    when = obs.earth.time_frame.utc_strings(obs.t_s[k], precision=3)[0]
    seen = [s.id for s, v in zip(obs.sensors, obs.valid[k], strict=True) if v]
    assert text.startswith(f"at {when} UTC, sensor")
    assert all(sid in text for sid in seen)
    assert "smoothed covariance has a variance that is zero or negative" in text
    x = res.x.copy()
    x[k + 2, 0] = np.inf
    with pytest.raises(NumericalError, match="filtered state is not finite"):
        check_estimate(obs, [("filtered", x, res.p)])
    assert isinstance(info.value, InputError)  # the CLI's one line and exit 2


def test_a_failed_step_is_located(low_arc):
    """An overflow or a singular matrix inside a step becomes a NumericalError with the
    epoch in UTC and the sensors with data there."""
    case, res = low_arc
    obs = case.observations
    k_fail = 5

    def predict(model, state, t_s):
        if t_s == float(obs.t_s[k_fail]):
            raise np.linalg.LinAlgError("Singular matrix")
        return kiseki.estimation.ekf.predict(model, state, t_s)

    with pytest.raises(NumericalError) as info:
        run_filter(predict, kiseki.estimation.ekf.update, case.model, obs, case.initial)
    when = obs.earth.time_frame.utc_strings(obs.t_s[k_fail], precision=3)[0]
    assert str(info.value).startswith(f"at {when} UTC, sensor")
    assert "the prediction to this epoch failed (Singular matrix)" in str(info.value)

    def overflow(model, prediction, *args, **kw):
        raise OverflowError("math range error")

    state = GaussianState(case.initial.t_s, case.initial.x, case.initial.p)
    with pytest.raises(NumericalError, match="measurement update failed") as info:
        filter_step(kiseki.estimation.ekf.predict, overflow, case.model, state,
                    float(obs.t_s[0]), obs.site_m[0], obs.values_rad[0], obs.sigma_rad[0],
                    obs.valid[0])
    assert info.value.t_s == float(obs.t_s[0])
    assert info.value.sensors == tuple(np.nonzero(obs.valid[0])[0])


def test_solve_refuses_a_product_that_is_not_a_covariance(monkeypatch, hayabusa,
                                                          normal_arc):
    """However an estimator goes wrong, no NaN covariance reaches the products."""
    case = normal_arc
    real = solve_module.run_estimators

    def broken(*args, **kw):
        runs = real(*args, **kw)
        run = runs["smoother"]
        p = run.smoothed.p.copy()
        p[3, 0, 0] = np.nan
        sm = dataclasses.replace(run.smoothed, p=p)
        return {"smoother": dataclasses.replace(run, p=p, smoothed=sm)}

    monkeypatch.setattr(solve_module, "run_estimators", broken)
    init = kiseki.InitialState(
        case.observations.earth.time_frame.to_time(case.initial.t_s), case.initial.x[:6],
        case.initial.p[:6, :6])
    with pytest.raises(NumericalError, match="smoothed covariance is not finite"):
        solve_module.solve(case.observations, init, hayabusa.vehicle, estimator="smoother")


@pytest.fixture(scope="module")
def two_cameras(tmp_path_factory, hayabusa):
    out = tmp_path_factory.mktemp("two")
    simulate_files(hayabusa, out, run=0, rate_hz=1.0, sites=2)
    return out


def _run(argv, capsys) -> tuple[int, str]:
    code = main([str(a) for a in argv])
    return code, capsys.readouterr().err


def test_cli_tiny_sigma_and_no_gate_is_located(two_cameras, tmp_path, capsys):
    """sigma 1e-6 arcsec with ``--gate-probability 1``: an OverflowError traceback before;
    now the sensors file is refused up front (below the 1 mas floor), naming its field.
    The located numerical errors themselves are tested on the filter above."""
    sim = two_cameras
    tiny = tmp_path / "sensors.toml"
    tiny.write_text((sim / "sensors.toml").read_text().replace("sigma_arcsec = 72.0",
                                                                 "sigma_arcsec = 1e-6"))
    code, err = _run(["estimate", "--sensors", tiny, "--initial", sim / "initial.toml",
                      "--vehicle", sim / "vehicle.toml", "--out", tmp_path / "est",
                      "--gate-probability", "1", "--no-plots", sim / "measurements.tdm"],
                     capsys)
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err
    assert f"{tiny}, field 'sensor[0].sigma_arcsec'" in lines[0]


def test_cli_start_underground_names_the_file(two_cameras, tmp_path, capsys):
    """A start 70 km underground: a LinAlgError traceback before."""
    sim = two_cameras
    text = (sim / "initial.toml").read_text()
    line = next(ln for ln in text.splitlines() if ln.startswith("position_m"))
    r = np.array([float(v) for v in line.split("[")[1].split("]")[0].split(",")])
    deep = r * (1.0 - 180e3 / np.linalg.norm(r))  # the start is at 110 km
    bad = tmp_path / "initial.toml"
    bad.write_text(text.replace(line, f"position_m = [{', '.join(repr(float(v)) for v in deep)}]"))
    code, err = _run(["estimate", "--sensors", sim / "sensors.toml", "--initial", bad,
                      "--vehicle", sim / "vehicle.toml", "--out", tmp_path / "est",
                      "--no-plots", sim / "measurements.tdm"], capsys)
    assert code == 2 and len(err.strip().splitlines()) == 1
    assert f"{bad}, field 'position_m': " in err  # refused when the file is read
    assert "km below the WGS84 ellipsoid" in err


def test_cli_tiny_initial_covariance_has_no_traceback(two_cameras, tmp_path, capsys):
    """An initial covariance of 1e-20: a LinAlgError traceback before; now the file is
    refused when read (no entry state is known to better than 1 mm), naming the field."""
    sim = two_cameras
    text = (sim / "initial.toml").read_text()
    small = tmp_path / "initial.toml"
    small.write_text(text.replace("1000000.0", "1e-20").replace("2500.0", "1e-20"))
    code, err = _run(["estimate", "--sensors", sim / "sensors.toml", "--initial", small,
                      "--vehicle", sim / "vehicle.toml", "--out", tmp_path / "est",
                      "--no-plots", sim / "measurements.tdm"], capsys)
    assert code == 2 and "Traceback" not in err
    assert f"{small}, field 'covariance'" in err.strip().splitlines()[-1]


def test_sigma_points_of_a_covariance_singular_by_rounding():
    """The UKF's Cholesky factor: a covariance with a rounding-level negative eigenvalue
    (as on the long arc at 20 Hz) is factored at the floor instead of failing; a healthy
    one is factored as it is."""
    rng = np.random.default_rng(3)
    b = rng.normal(size=(7, 6))
    scale = np.array([1e2, 1e2, 1e2, 1.0, 1.0, 1.0, 1e-1])
    p = (b @ b.T) * np.outer(scale, scale)
    w, v = np.linalg.eigh(p)
    w[0] = -1e-15 * w[-1]  # rank 6 plus rounding of the wrong sign
    p = (v * w) @ v.T
    sp = SigmaPoints(7)
    with pytest.raises(np.linalg.LinAlgError):
        np.linalg.cholesky(7.0 * p)
    pts = sp.points(np.zeros(7), p)
    assert np.all(np.isfinite(pts))
    wm, wc = sp.weights()
    cov = np.einsum("l,li,lj->ij", wc, pts, pts)
    s = np.sqrt(np.diag(p))
    # The points carry the covariance to its floor share of sigma_i sigma_j (1e-12).
    assert np.max(np.abs(cov - p) / np.outer(s, s)) < 1e-10
    healthy = p + np.diag(scale**2)
    # A healthy covariance is not floored: LAPACK's factor to rounding.
    np.testing.assert_allclose(sp.points(np.zeros(7), healthy),
                               np.concatenate([np.linalg.cholesky(7.0 * healthy).T,
                                               -np.linalg.cholesky(7.0 * healthy).T]),
                               rtol=1e-12, atol=1e-9)
