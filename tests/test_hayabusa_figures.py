"""The core issue's figures on the Hayabusa scenario (30 runs, 1 Hz): measured here, and
reported by ``kiseki study hayabusa``."""

import numpy as np
import pytest

from kiseki.simulation.study import run_study


@pytest.fixture(scope="module")
def study(hayabusa):
    return run_study(hayabusa, rates_hz=[1.0], site_counts=[1, 2, 3])


def test_three_sites_accuracy_and_consistency(study):
    three = next(c for c in study.configurations if c.sites == 3).primary
    w = three.final_window()
    assert np.all(three.rms_position_m[w] < 100.0)
    assert three.rms_velocity_m_s[w].mean() < 25.0
    assert np.all(three.rms_velocity_m_s[w] < 50.0)
    assert np.mean(three.nees_in_band) >= 0.9


def test_fewer_sites_are_worse(study):
    by = {c.sites: c.primary for c in study.configurations}
    w = by[3].final_window()
    for metric in ("rms_position_m", "rms_velocity_m_s"):
        e1, e2, e3 = (getattr(by[n], metric)[w].mean() for n in (1, 2, 3))
        assert e1 > e2 > e3, metric
