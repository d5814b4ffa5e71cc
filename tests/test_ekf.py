"""EKF: twin experiments (NEES/NIS in chi-square bands), gating, masking, immutability."""

import dataclasses

import numpy as np
import pytest
from scipy.stats import chi2

from kiseki.estimation.consistency import mean_chi2_band, nees
from kiseki.estimation.ekf import predict, run_ekf, update
from kiseki.estimation.model import ABSENT, ACCEPTED, GATED
from kiseki.simulation.simulate import simulate_case


@pytest.fixture(scope="module")
def twin(hayabusa):
    """30 runs, 3 sites, 1 Hz."""
    c = simulate_case(hayabusa, 1.0, np.arange(30))
    model, obs, init, truth = c.model, c.observations, c.initial, c.truth
    return model, obs, init, truth, run_ekf(model, obs, init)


def test_nees_inside_band(twin):
    model, obs, init, truth, res = twin
    e = res.x[..., :6] - truth.x
    mean = nees(e, res.p[..., :6, :6]).mean(axis=0)
    lo, hi = mean_chi2_band(6, 30)
    assert np.mean((mean >= lo) & (mean <= hi)) >= 0.9


def test_nis_inside_band(twin):
    model, obs, init, truth, res = twin
    dof = res.dof[0, 0]
    assert dof == 6 and np.all(res.dof >= 4)
    full = res.dof == 6
    mean = np.where(full, res.nis, np.nan)
    frac = np.nanmean(mean.mean(axis=0) <= chi2.ppf(0.975, 6 * 30) / 30)
    assert frac >= 0.9
    assert abs(np.nanmean(mean) / 6 - 1) < 0.1


def test_density_scale_estimate_consistent(twin):
    model, obs, init, truth, res = twin
    i = model.config.parameters.index("log_density_scale")
    err = res.x[..., -1, i] - truth.log_density_scale[:, -1]
    z = err / np.sqrt(res.p[..., -1, i, i])
    assert abs(np.mean(z**2) - 1) < 0.6  # 30 samples of chi2(1)


def test_outlier_is_gated_and_equals_absent(twin):
    model, obs, init, truth, res = twin
    one = dataclasses.replace(obs, values_rad=obs.values_rad[:1].copy(),
                              sigma_rad=obs.sigma_rad[:1], valid=obs.valid[:1].copy())
    start = dataclasses.replace(init, x=init.x[:1], p=init.p[:1])
    one.values_rad[0, 20, 1, 1] += np.radians(1.0)  # 50 sigma off
    bad = run_ekf(model, one, start)
    assert bad.status[0, 20, 1] == GATED
    assert np.count_nonzero(bad.status == GATED) == 1
    absent = dataclasses.replace(one, valid=one.valid.copy())
    absent.valid[0, 20, 1] = False
    ref = run_ekf(model, absent, start)
    assert ref.status[0, 20, 1] == ABSENT
    np.testing.assert_allclose(bad.x, ref.x, rtol=0, atol=1e-9)
    np.testing.assert_allclose(bad.p, ref.p, rtol=1e-12, atol=1e-12)


def test_masked_sensor_equals_removed_sensor(twin):
    model, obs, init, truth, res = twin
    masked = dataclasses.replace(obs, valid=obs.valid.copy())
    masked.valid[..., 2] = False
    a = run_ekf(model, masked, init)
    b = run_ekf(model, obs.take_sensors([0, 1]), init)
    np.testing.assert_allclose(a.x, b.x, rtol=0, atol=1e-8)


def test_predict_and_update_do_not_change_inputs(twin):
    model, obs, init, truth, res = twin
    x_before, p_before = init.x.copy(), init.p.copy()
    pr = predict(model, init, obs.t_s[0] + 1.0)
    x_pred, p_pred = pr.state.x.copy(), pr.state.p.copy()
    up = update(model, pr, obs.site_m[1], obs.values_rad[:, 1], obs.sigma_rad[:, 1],
                obs.valid[:, 1])
    assert np.array_equal(init.x, x_before) and np.array_equal(init.p, p_before)
    assert np.array_equal(pr.state.x, x_pred) and np.array_equal(pr.state.p, p_pred)
    assert np.all(up.status == ACCEPTED)
    # Joseph form keeps the covariance symmetric positive definite.
    p = up.state.p
    assert np.allclose(p, np.swapaxes(p, -1, -2))
    assert np.all(np.linalg.eigvalsh(p) > 0)


