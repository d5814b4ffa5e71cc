"""Time sanity (issue 10 item 2): isolated epochs, declared spans, bounded integration."""

from __future__ import annotations

import numpy as np
import pytest

from kiseki.errors import InputError
from kiseki.io.guard import check_input_file
from kiseki.propagate import MAX_SUBSTEPS, propagate
from kiseki.simulation.simulate import nominal_dynamics
from kiseki.time_sanity import integration_steps, isolated_points


def test_a_point_alone_is_isolated_and_a_pause_is_not():
    t = np.arange(50.0)  # 1 Hz
    assert not isolated_points(t).any()
    late = np.append(t, 49.0 + 3600.0)  # the last point an hour late
    assert np.flatnonzero(isolated_points(late)).tolist() == [50]
    early = np.insert(t, 0, -365.25 * 86400.0)  # a year early
    assert np.flatnonzero(isolated_points(early)).tolist() == [0]
    middle = np.sort(np.append(t, 25.5 + 7200.0))
    assert np.flatnonzero(isolated_points(middle)).tolist() == [50]
    # Two groups of points an hour apart are two passes, not typos: nothing dropped.
    two_passes = np.concatenate([t, t + 3600.0])
    assert not isolated_points(two_passes).any()
    # A gap under a minute never isolates (a camera that lost the object for a while).
    assert not isolated_points(np.append(t, 49.0 + 55.0)).any()
    assert not isolated_points(np.array([0.0, 1e6])).any()  # too few points for a cadence


def test_integration_steps_count_every_gap():
    assert integration_steps(np.array([0.0, 1.0, 1.1, 11.1]), 0.25) == 4 + 1 + 40


def test_propagation_is_bounded(hayabusa, earth):
    x0 = hayabusa.entry.state_gcrs(earth)
    dyn_year = 365.25 * 86400.0
    dyn = nominal_dynamics(hayabusa, earth)
    with pytest.raises(InputError, match="RK4 steps"):
        propagate(dyn, x0, dyn_year, 0.25)
    with pytest.raises(InputError, match="RK4 steps"):
        propagate(dyn, x0, 1.0, 1.0 / (2 * MAX_SUBSTEPS))
    with pytest.raises(InputError, match="finite"):
        propagate(dyn, x0, float("nan"), 0.25)


def test_readers_refuse_devices_and_folders(tmp_path):
    with pytest.raises(InputError, match="not a regular file"):
        check_input_file("/dev/zero")
    with pytest.raises(InputError, match="folder"):
        check_input_file(tmp_path)
    with pytest.raises(InputError, match="not found"):
        check_input_file(tmp_path / "nothing.tdm")
