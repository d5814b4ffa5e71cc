"""Issue 20, part 4: the hard simulated event (:mod:`kiseki.simulation_hard`) through the
one simulation path, and the clock search on it.

What the event must carry is checked on the event itself (speeds, spacing, timing errors,
the files' faults as the readers report them); the search must find every clock from the
files alone. Its 100-realisation figures (and the estimate's) are
``benchmarks/bench_partial_clocks.py --event hard``."""

from __future__ import annotations

import warnings
from dataclasses import replace

import numpy as np
import pytest

from kiseki.errors import InputError
from kiseki.estimation.clocks import synchronise
from kiseki.estimation.initial import initial_state_from_lines
from kiseki.estimation.systematic import PRIOR_FRACTION
from kiseki.frames import EarthRotation
from kiseki.io.formats import read_measurement_files
from kiseki.simulation_fireball import (
    FIVE_NETWORKS,
    simulate_five_network_event,
    write_five_network_event,
)
from kiseki.simulation_hard import HARD_CAMERAS, REJECTED, FragmentingEntry, simulate_hard_event


@pytest.fixture(scope="module")
def hard(tmp_path_factory):
    """The event, its files, the series as read (with the readers' warnings) and the
    search's result."""
    ev = simulate_hard_event(seed=20)
    paths = write_five_network_event(ev, tmp_path_factory.mktemp("hard"))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        series = read_measurement_files(paths)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        obs, _, _, search = synchronise(series)
    return ev, paths, [str(w.message) for w in caught], search, obs


def _speed(ev):
    earth = EarthRotation.at(ev.epochs[0])
    x = ev.state_gcrs
    return np.linalg.norm(x[:, 3:6] - np.cross(earth.omega_gcrs_rad_s, x[:, :3]), axis=-1)


def test_the_truth_slows_below_a_third_and_breaks_up(hard):
    """17 km/s at entry, below a third of it at the end (measured 3.99 km/s); at each
    fragmentation height the deceleration jumps by what the model says: drag is
    ``rho v^2 / (2 beta)`` and ``beta`` falls by ``keep^(1/3) * factor`` (0.55 and 0.54),
    so the deceleration (finite differences of the speed, 50 ms either side) rises by
    1/0.55; 15 % allows the 100 ms the differences span (density changes 2 % over it)."""
    ev, *_ = hard
    entry = FragmentingEntry()
    speed = _speed(ev)
    assert speed[0] == pytest.approx(entry.speed_m_s, rel=1e-9)
    assert speed[-1] < entry.speed_m_s / 3
    earth = EarthRotation.at(ev.epochs[0])
    t = earth.time_frame.from_time(ev.epochs)
    h = np.array([float(earth.height_m(r, s)) for r, s in zip(ev.state_gcrs[:, :3], t,
                                                               strict=True)])
    for height, keep, factor in entry.fragments:
        k = int(np.flatnonzero(h <= height)[0])  # the first step after the break-up
        before = (speed[k - 11] - speed[k - 1]) / (t[k - 1] - t[k - 11])
        after = (speed[k] - speed[k + 10]) / (t[k + 10] - t[k])
        assert after / before == pytest.approx(1.0 / (keep ** (1 / 3) * factor), rel=0.15)


def test_each_camera_sees_and_times_its_flight_as_its_faults_say(hard):
    """The partial camera saw only the last 18 %; CAMS alone the first 8 %; the AllSky7
    camera's frames irregular (interval scatter 35 % of its period: gamma shape 8) with a
    0.4 s gap; the RMS camera's timing error grows at its rate (2e-3, within what its
    random walk allows); the UFO camera's jitter at its 20 ms; the rejected camera's tags
    run past the end by more than a second; CAMS writes no per-point errors."""
    ev, *_ = hard
    cams = {c.camera_id: (c, true, err, s) for c, true, err, s in
            zip(ev.cameras, ev.true_epochs, ev.timing_error_s, ev.series, strict=True)}
    t_end = (ev.epochs[-1] - ev.epochs[0]).to_value("s")

    def true_s(cid):
        return (cams[cid][1] - ev.epochs[0]).to_value("s")

    assert true_s("FRST01").min() >= 0.82 * t_end
    starts = {cid: true_s(cid).min() for cid in cams}
    assert starts.pop("CAMS0451") < 0.02 * t_end
    assert min(starts.values()) >= 0.08 * t_end
    gaps = np.diff(np.sort(true_s("AMS77")))  # in tag order: 25 ms jitter reorders some
    period = 1.0 / cams["AMS77"][0].rate_hz
    assert gaps.max() > 0.4 and 0.25 < np.std(gaps[gaps < 1.5 * period]) / period < 0.45
    slope = np.polyfit(true_s("DE000A"), cams["DE000A"][2], 1)[0]
    # A random walk of variance q t has a fitted slope of sd sqrt(6 q / (5 T)) over T:
    # 0.5 ms/sqrt(s) over 6.8 s gives 0.21e-3; within three of those (measured 1.80e-3).
    walk_slope_sd = 0.5e-3 * np.sqrt(6.0 / (5.0 * 6.8))
    assert abs(slope - 2e-3) < 3.0 * walk_slope_sd
    # Frame-to-frame: two jitters (20 ms each) and a walk step (0.4 ms); 25 % allows a
    # heavy-tailed sample of 168 (measured 0.93 of sqrt(2) 20 ms).
    step = np.diff(cams["UKF_MUC01"][2])
    assert np.std(step) == pytest.approx(np.sqrt(2.0) * 0.020, rel=0.25)
    tags = (cams[REJECTED][3].epochs - ev.epochs[-1]).to_value("s")
    assert tags.max() > 1.0
    assert cams["CAMS0451"][3].sigma_arcsec is None  # no per-point errors


def test_the_files_faults_are_read_and_named(hard):
    """The readers name every fault the files carry: the non-angle unit, the duplicated
    epoch with different angles, the placeholder metadata."""
    _, paths, messages, *_ = hard
    text = "\n".join(messages)
    assert "FRIPON_Stuttgart.ecsv: column 'ra' has unit 'deg2', which is not an angle" in text
    assert "duplicated epochs with different angles for sensor 'DE000A'" in text
    assert "isodate_calib '0000-00-00T00:00:00' is not ISO 8601" in text
    assert "exposure_time 'N/A' is not a number of seconds" in text


def test_the_search_finds_every_clock_and_leaves_the_wrong_station_out(hard):
    """From the files alone, no clock right: every offset within 15 ms of the truth (the
    camera's mean timing error, relative to the reference). Measured: 0.1 to 8.4 ms, the
    worst for CAMS (0.2 deg pointing error, 90") and UFO (20 ms jitter, 2 ms/sqrt(s) walk);
    the search's sigmas (1.7-2.8 ms) do not cover the walk, which the filter's 3-sigma
    figure is judged on (the benchmark). The wrong station is off the line; the 7.3 s
    camera is shifted."""
    ev, _, _, search, _ = hard
    truth = ev.mean_timing_error_s()
    ref = search.reference
    assert search.off_line == (REJECTED,)
    fifteen_ms = 0.015
    for sid, off in zip(search.sensors, search.offset_s, strict=True):
        if sid != REJECTED:
            assert abs(off - (truth[sid] - truth[ref])) < fifteen_ms, (sid, off)
    assert abs(search.applied_s["FRST01"] - (truth["FRST01"] - truth[ref])) < fifteen_ms
    assert {c.camera_id for c in HARD_CAMERAS} == set(search.sensors)


def test_a_clock_rate_the_data_carry_is_measured_named_and_applied():
    """The five-network event with one camera's tags 5 % fast (a frame rate written 5 %
    wrong): against its own tags the rate is ``0.05 / 1.05`` (tag = true (1 + r)), which
    the search measures within 3 sigma or 1 ms/s (measured 48.2 +- 0.9 ms/s), names in a
    warning and applies to the camera's epochs: the epochs used then follow the true ones
    to within 20 ms over the track (measured 5.3 ms peak to peak; the rate's 3 sigma over
    its 7 s, against 330 ms unapplied); no other camera's (constant offsets) is beyond the
    floor. The hard event's 2 ms/s lies below it: the benchmark measures what the search
    makes of it."""
    cams = tuple(replace(c, rate=0.05 if c.camera_id == "UKF_MUC01" else 0.0,
                         stale_frames=0, duplicated_rows=0) for c in FIVE_NETWORKS)
    ev = simulate_five_network_event(seed=3, cameras=cams)
    with pytest.warns(UserWarning, match=r"camera 'UKF_MUC01': its tags run \+4[78]\.\d "
                                         r"\+- \d\.\d ms per second against .* the rate "
                                         r"is applied to its epochs"):
        _, _, used, search = synchronise(list(ev.series))
    i = search.sensors.index("UKF_MUC01")
    rate, sigma = search.rate[i], search.rate_sigma[i]
    one_ms_per_s = 1e-3
    assert abs(rate - 0.05 / 1.05) < max(3.0 * sigma, one_ms_per_s), (rate, sigma)
    assert set(search.rate_applied) == {"UKF_MUC01"}
    ukf = next(s for s in used if s.sensor_id == "UKF_MUC01")
    true = ev.true_epochs[[c.camera_id for c in cams].index("UKF_MUC01")]
    twenty_ms = 0.020
    assert np.ptp((ukf.epochs - true).to_value("s")) < twenty_ms


def test_the_start_leaves_out_the_camera_off_the_line(hard):
    """The start from the data with the wrong station in it is refused (its lines of sight
    drag the line: RMS miss 5 km); without the camera the search found off the line, the
    start is at the truth's speed (within 5 %: its quadratic over the first 1.5 s of a
    track slowing from 17 km/s, measured 3.3 % low) and where the truth was then (within
    2 km, the start's own position sigma of 3 RMS misses; measured 0.46 km)."""
    ev, _, _, search, obs = hard
    with pytest.raises(InputError, match="do not meet along one straight line"):
        initial_state_from_lines(obs)
    x0, _ = initial_state_from_lines(obs, leave_out=search.off_line)
    earth = EarthRotation.at(ev.epochs[0])
    t = earth.time_frame.from_time(ev.epochs)
    truth = np.array([np.interp(obs.t_s[0], t, ev.state_gcrs[:, i]) for i in range(6)])
    assert np.linalg.norm(x0[3:]) == pytest.approx(np.linalg.norm(truth[3:]), rel=0.05)
    assert np.linalg.norm(x0[:3] - truth[:3]) < 2_000.0


def test_an_uncalibrated_cameras_offset_is_also_fitted_beside_its_pointing_error(tmp_path):
    """Seed 1: CAMS's 0.2 deg pointing error lies along the track, 46 ms of timing at its
    range and speed (the along-track shift of its rotated lines of sight over the speed,
    a diagnosis script's figure), and the search's offset takes it (45.6 ms off; its
    white-noise, long-run and line sigma is 6.1 ms: 7.5 sigma). Fitted beside a pointing
    error along the track (prior 0.5 deg), an uncalibrated camera's offset is freed of it
    where the range and the speed change along the track: within 3 sigma of the truth,
    nearer it than the plain offset, and its sigma well under what the prior alone would
    give (0.5 deg over 0.2 deg times the 46 ms: 115 ms). The cameras whose files give
    per-point errors (RMS, the reference, and FRIPON) have none."""
    ev = simulate_hard_event(seed=1)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the files' faults, named by the tests above
        series = read_measurement_files(write_five_network_event(ev, tmp_path))
        _, _, _, search = synchronise(series)
    truth = ev.mean_timing_error_s()
    i = search.sensors.index("CAMS0451")
    true = truth["CAMS0451"] - truth[search.reference]
    err = search.offset_s[i] - true
    forty_ms = 0.040  # the error is the pointing's 46 ms: still there in the plain offset
    assert abs(err) > max(forty_ms, 3.0 * search.sigma_s[i])
    freed, sigma = search.pointing_offset_s[i] - true, search.pointing_sigma_s[i]
    assert abs(freed) <= 3.0 * sigma, (freed, sigma)
    assert abs(freed) < abs(err)
    prior_alone = 0.115
    assert sigma < 0.5 * prior_alone
    for sid in ("DE000A", "FRST01"):
        assert np.isnan(search.pointing_sigma_s[search.sensors.index(sid)])


def test_a_camera_whose_data_contradict_its_networks_accuracy_carries_what_they_say(tmp_path):
    """Seed 22, estimated as ``kiseki estimate`` would: CAMS (no per-point errors) is 0.2
    deg (720") off where kiseki takes its network's 60". With that prior its smoothed bias
    sat at 225-292" (5-7 of the prior's sigma) and its clock offset took the rest: -36.0 +-
    6.6 ms from its mean timing error (5.5 sigma; 7 of 50 seeds outside 3 sigma). Its own
    data now put its calibration at 377" (likelihood ratio 37 against the 60"), it is
    solved again with that, warned about, and its offset is -25.4 +- 16.0 ms (1.6 sigma).
    The other uncalibrated cameras' data agree with the 60" (ratio 0.0 and 0.3): kept."""
    from kiseki.estimation.solve import solve_series
    from kiseki.products.estimate import clock_offsets, pointing_biases

    ev = simulate_hard_event(seed=22)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the files' faults, named by the tests above
        series = read_measurement_files(write_five_network_event(ev, tmp_path))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        est = solve_series(series)
    said = [str(w.message) for w in caught if "its own data put" in str(w.message)]
    assert len(said) == 1 and "'CAMS0451'" in said[0] and "'AMS77'" not in said[0], said
    biases = pointing_biases(est)
    assert biases["CAMS0451"]["prior_from"].startswith("the camera's own data")
    three_hundred = 300.0  # measured 377" on the sky (a one-sample estimate of 720")
    assert biases["CAMS0451"]["prior_sigma_arcsec"] / PRIOR_FRACTION > three_hundred
    for sid in ("UKF_MUC01", "AMS77"):
        assert "network accuracy" in biases[sid]["prior_from"]
    truth = ev.mean_timing_error_s()
    c = clock_offsets(est)
    err = c["CAMS0451"]["offset_s"] - (truth["CAMS0451"] - truth[c["reference"]])
    assert abs(err) <= 3.0 * c["CAMS0451"]["sigma_s"], (err, c["CAMS0451"]["sigma_s"])
