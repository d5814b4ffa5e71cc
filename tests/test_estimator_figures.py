"""The estimators issue's figures on the Hayabusa scenario (30 runs, 1 Hz): every estimator
against the posterior Cramer-Rao bound, consistency, and no divergence with one site."""

import numpy as np
import pytest

from kiseki.simulation.study import run_study

LIMITS = {"ekf": 1.3, "ukf": 1.25, "smoother": 1.15, "batch": 1.15}


@pytest.fixture(scope="module")
def study(hayabusa):
    return run_study(hayabusa, rates_hz=[1.0], site_counts=[1, 3],
                     estimators=tuple(LIMITS))


def test_rmse_within_bound_factors(study):
    three = next(c for c in study.configurations if c.sites == 3)
    for name, limit in LIMITS.items():
        r = three.estimators[name].bound_ratio(three.bound)
        assert r["position_final_window"] < limit, (name, r)
        assert r["velocity_final_window"] < limit, (name, r)
        # A bound is a bound: no estimator beats it by much (30 runs of sampling noise).
        assert r["position_final_window"] > 0.8 and r["velocity_final_window"] > 0.8


def test_every_estimator_consistent(study):
    for c in study.configurations:
        for name, e in c.estimators.items():
            assert np.mean(e.nees_in_band) >= 0.9, (c.sites, name)


def test_one_site_never_diverges(study):
    one = next(c for c in study.configurations if c.sites == 1)
    for name, e in one.estimators.items():
        assert e.diverged_runs().size == 0, name


def test_smoother_never_worse_than_filter(study):
    for c in study.configurations:
        ekf, sm = c.estimators["ekf"], c.estimators["smoother"]
        # Mean squared error over the arc (pointwise it is sampling noise of 30 runs).
        for attr in ("rms_position_m", "rms_velocity_m_s"):
            assert np.mean(getattr(sm, attr) ** 2) <= np.mean(getattr(ekf, attr) ** 2)
        assert np.all(sm.variance[..., :6].sum(axis=-1)
                      <= ekf.variance[..., :6].sum(axis=-1) * (1 + 1e-9))
