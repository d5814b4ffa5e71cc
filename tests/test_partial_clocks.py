"""Issue 20, parts 2 and 3: clocks from partial views, and products that span the accepted
data. The simulated five-network fireball (:mod:`kiseki.simulation_fireball`) with no clock
right: four cameras 0.05-2 s off, and FRIPON's camera cut to the last 15 % of the flight
with its clock 9.5 s behind (in GCRS its lines of sight, from a site Earth rotation moved by
~3 km, missed the others' line by more than the 500 m gates and it was rejected)."""

from __future__ import annotations

import csv
import json
import warnings
from dataclasses import replace

import numpy as np
import pytest

from kiseki.estimation import clocks
from kiseki.estimation.model import GATED
from kiseki.estimation.solve import solve_series
from kiseki.ingest import ingest
from kiseki.io.estimate_products import write_estimate
from kiseki.io.formats import read_measurement_files
from kiseki.products.estimate import (
    clock_offsets,
    derive,
    final_state,
    product_rows,
    report_text,
)
from kiseki.products.schema import undescribed
from kiseki.simulation_fireball import write_five_network_event
from kiseki.simulation_hard import PARTIAL, PARTIAL_OFFSETS, partial_view_event

OFFSETS = PARTIAL_OFFSETS


def _partial_event(folder, seed: int = 5):
    paths = write_five_network_event(partial_view_event(seed), folder)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return read_measurement_files(paths)


@pytest.fixture(scope="module")
def partial(tmp_path_factory):
    """The series as read from the GFE files, and the estimate ``kiseki estimate`` makes."""
    series = _partial_event(tmp_path_factory.mktemp("partial"))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        est = solve_series(series)
    return series, est


def _truth(reference: str) -> dict[str, float]:
    """Each camera's clock minus the reference camera's, as the search reports them."""
    return {k: v - OFFSETS[reference] for k, v in OFFSETS.items()}


def test_the_search_finds_a_partial_view_seconds_off_with_no_clock_right(partial):
    """Before the filter: every offset within 20 ms of the truth (measured: 11 ms for the
    partial camera, whose cubic is fitted to the decelerating end; 2 ms for the others),
    nothing off the line, the partial camera shifted by its 8.9 s."""
    series, _ = partial
    _, _, _, search = clocks.synchronise(series)
    truth = _truth(search.reference)
    assert search.off_line == ()
    twenty_ms = 0.020
    for sid, off in zip(search.sensors, search.offset_s, strict=True):
        assert abs(off - truth[sid]) < twenty_ms, (sid, off, truth[sid])
    assert abs(search.applied_s[PARTIAL] - truth[PARTIAL]) < twenty_ms


def test_the_filter_gives_every_offset_within_three_sigma_and_keeps_every_point(partial):
    """After the filter's refinement: each camera's offset within 3 sigma of its truth
    (measured: 0.8, 1.4, 1.1 and 1.5 sigma, sigmas 0.6-1.1 ms), and every point of the
    partial camera accepted."""
    _, est = partial
    c = clock_offsets(est)
    truth = _truth(c["reference"])
    for sid in OFFSETS:
        if sid == c["reference"]:
            continue
        got = c[sid]
        assert got["determined"] is True
        # The search's rate beside its offset (none for the partial view, whose 15 % of
        # the track cannot tell one from the speed there): no rate here, none applied.
        if sid == PARTIAL:
            assert "search_clock_rate" not in got
        else:
            assert abs(got["search_clock_rate"]) < 5.0 * got["search_clock_rate_sigma"]
            assert got["clock_rate_applied"] is False
        assert abs(got["offset_s"] - truth[sid]) < 3 * got["sigma_s"], (sid, got, truth[sid])
    obs, res = est.observations, est.result
    j = [s.id for s in obs.sensors].index(PARTIAL)
    assert np.count_nonzero(obs.valid[:, j]) >= 30
    assert not np.any(res.status[obs.valid[:, j], j] == GATED)


def test_the_coarse_scan_finds_a_camera_the_first_guesses_gave_up(partial, monkeypatch):
    """The fallback alone: the partial camera declared off the line (as GCRS did), the
    scan of its lines of sight against the others' trajectory over +-10 s finds its offset
    (within 20 ms, measured 11 ms) and its points join the fit."""
    series, _ = partial
    obs, _, _ = ingest(series)
    ids = [s.id for s in obs.sensors]
    monkeypatch.setattr(clocks, "off_line_cameras", lambda o: [ids.index(PARTIAL)])
    search = clocks.find_clock_offsets(obs)
    assert search.scanned == (PARTIAL,) and search.off_line == ()
    i = search.sensors.index(PARTIAL)
    assert abs(search.offset_s[i] - _truth(search.reference)[PARTIAL]) < 0.020


def test_a_camera_no_offset_puts_on_the_trajectory_is_warned_about(partial):
    """The partial camera's tags moved 30 s further (beyond the +-10 s searched): no first
    guess and no scan finds it; warned about by name, left as it is (offset NaN)."""
    series, _ = partial
    late = clocks.shift_series(series, {PARTIAL: -30.0})
    obs, _, _ = ingest(late)
    with pytest.warns(UserWarning, match=r"camera 'FRST01'.*beyond the 10 s searched"):
        search = clocks.find_clock_offsets(obs)
    assert np.isnan(search.offset_s[search.sensors.index(PARTIAL)])


def test_the_refined_offsets_are_in_every_products_epochs(partial, tmp_path):
    """The filter's refinement of each clock (beyond the search's shift) moves that
    camera's epochs in residuals.csv, its light curve and the measurements used, by the
    refinement (to the microsecond the files print)."""
    _, est = partial
    prod = derive(est)
    write_estimate(prod, tmp_path, plots=False)
    c = clock_offsets(est)
    refined = c[PARTIAL]["filter_refinement_s"]
    assert abs(refined) > 1e-4  # the case must test something: 0.58 ms measured (11 ms
    # before the clock search's degree rose with the data), 290 times the tolerance below
    tf = est.observations.earth.time_frame
    obs = est.observations
    j = [s.id for s in obs.sensors].index(PARTIAL)
    want = obs.t_s[obs.valid[:, j]] - refined
    with open(tmp_path / "residuals.csv") as f:
        got = [r["epoch_utc"] for r in csv.DictReader(f) if r["sensor"] == PARTIAL]
    from astropy.time import Time

    got_t = tf.from_time(Time(got, scale="utc"))
    microsecond = 2e-6
    np.testing.assert_allclose(got_t, want, atol=microsecond)
    (used,) = [s for s in prod.series_used if s.sensor_id == PARTIAL]
    (given,) = [s for s in est.series if s.sensor_id == PARTIAL]
    np.testing.assert_allclose((given.epochs - used.epochs).to_value("s"),
                               refined, atol=1e-9)
    with open(tmp_path / f"lightcurve_{PARTIAL}.csv") as f:
        curve = [r["epoch_utc"] for r in csv.DictReader(f)]
    np.testing.assert_allclose(tf.from_time(Time(curve, scale="utc")),
                               tf.from_time(used.epochs), atol=microsecond)


def test_a_clock_the_filter_could_not_determine_is_not_reported_as_a_result(partial):
    """Every point of one camera rejected: its clock refinement is the prior's, so the
    report says it was not determined (never "+0.000 +- 0.020 s"), and no epoch moves."""
    _, est = partial
    obs = est.observations
    j = [s.id for s in obs.sensors].index("AMS77")
    status = est.result.status.copy()
    status[obs.valid[:, j], j] = GATED
    gated = replace(est, result=replace(est.result, status=status))
    c = clock_offsets(gated)["AMS77"]
    assert c["determined"] is False and c["not_determined_because"] == "every point rejected"
    assert c["offset_s"] == est.clock_search.applied_s["AMS77"]
    prod = derive(gated)
    assert "AMS77: 161 points, 161 rejected" in prod.report
    line = [ln for ln in prod.report.splitlines() if ln.startswith("  AMS77")][0]
    # The search's shift (applied before the filter) is said beside, without a sigma.
    assert "clock not determined (every point rejected; search applied +" in line
    assert "+-" not in line  # no sigma: neither the clock's nor a pointing bias's (a prior)
    assert "AMS77" not in prod.light_curves  # rejected entirely: not on the reference clock
    assert report_text(prod.summary) == prod.report
    assert undescribed("estimate", prod.summary) == []  # not_determined_because: described


def test_no_product_row_beyond_the_last_accepted_point(partial, tmp_path):
    """The last 0.8 s of measurements rejected (as a camera whose tags run past every
    accepted point would be): the trajectory's rows, the final state (where --land starts),
    the summary's last point, the light curves and ``no_cams`` stop at the last accepted
    point; residuals.csv keeps every measurement."""
    _, est = partial
    obs = est.observations
    status = est.result.status.copy()
    cut = obs.t_s > obs.t_s[-1] - 0.8
    status[cut] = np.where(obs.valid[cut], GATED, status[cut])
    trimmed = replace(est, result=replace(est.result, status=status))
    accepted = obs.valid & (status != GATED)
    last = obs.t_s[np.flatnonzero(accepted.any(axis=1))[-1]]
    rows = product_rows(trimmed)
    assert obs.t_s[rows[-1]] == last and rows.size < obs.t_s.size
    assert final_state(trimmed).t_s == last
    prod = derive(trimmed)
    write_estimate(prod, tmp_path, plots=False)
    tf = obs.earth.time_frame
    from astropy.time import Time

    with open(tmp_path / "trajectory.csv") as f:
        epochs = [r[0] for r in csv.reader(f) if r and r[0][:2] == "20"]
    assert tf.from_time(Time(epochs[-1], scale="utc")) == pytest.approx(last, abs=2e-6)
    summary = json.loads((tmp_path / "summary.json").read_text())
    final = tf.from_time(Time(summary["final_state"]["epoch_utc"], scale="utc"))
    assert final == pytest.approx(last, abs=2e-6)
    for curve in prod.light_curves.values():
        assert tf.from_time(Time(curve["epoch_utc"][-1], scale="utc")) <= last + 2e-6
    np.testing.assert_array_equal(prod.no_cams, accepted[rows].sum(axis=1))
    with open(tmp_path / "residuals.csv") as f:
        assert sum(1 for _ in f) - 1 == obs.count


@pytest.mark.parametrize("seed", [1, 3, 11])
def test_other_noise_draws_give_every_offset_within_three_sigma(seed, tmp_path):
    """Three more noise draws of the same event, those that broke the first version: with
    the reference chosen by points per along-track variance (N L / s^2) the partial view,
    close and sharp, became the reference in 8 of 12 draws (its end-only cubic biased every
    other offset: 10-16 sigma); draw 11 has a camera 0.25 s off, left unshifted by the
    search and held by a 20 ms prior (140 sigma). Measured over draws 1-12: 48 of 48
    offsets within 3 sigma (largest 2.1), no point of the partial view rejected."""
    series = _partial_event(tmp_path, seed)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        est = solve_series(series)
    c = clock_offsets(est)
    assert c["reference"] != PARTIAL
    truth = _truth(c["reference"])
    for sid in OFFSETS:
        if sid != c["reference"]:
            assert abs(c[sid]["offset_s"] - truth[sid]) < 3 * c[sid]["sigma_s"], (sid, c[sid])
    obs, res = est.observations, est.result
    j = [s.id for s in obs.sensors].index(PARTIAL)
    assert not np.any(res.status[obs.valid[:, j], j] == GATED)


def test_a_clock_left_unshifted_gets_a_prior_that_covers_what_the_search_measured():
    """The filter's prior for a camera the search did not shift (under 0.25 s) is at least
    the offset measured; a shifted one keeps the given sigma about its shift."""
    from kiseki.estimation.solve import clock_priors

    search = clocks.ClockSearch(("A", "B", "C"), np.array([0.0, 0.24, 3.0]),
                                np.array([0.0, 0.002, 0.002]), "A", "quality",
                                np.ones(3), np.full(3, 50), applied_s={"C": 3.0})
    assert clock_priors(search) == {"A": 0.02, "B": 0.24, "C": 0.02}
    assert clock_priors(search, 0.5)["B"] == 0.5
