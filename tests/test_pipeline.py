"""Estimate from files: RADEC and AZEL inputs give the same answer; EME2000 frame bias."""

import dataclasses

import astropy.units as u
import numpy as np
import pytest

from kiseki.apps.estimate import estimate_files as estimate
from kiseki.apps.simulate import simulate_files
from kiseki.errors import InputError
from kiseki.frames import EarthRotation
from kiseki.ingest import eme2000_to_gcrs as _eme2000_to_gcrs
from kiseki.ingest import to_observations as load_measurements
from kiseki.io.formats import read_measurement_files
from kiseki.io.inputs import read_initial, read_sensors, read_vehicle
from kiseki.io.tdm import TdmSegment, read_tdm, write_tdm
from kiseki.io.trajectory_csv import read_trajectory_csv
from kiseki.measurements import radec_to_azel
from kiseki.simulation.simulate import simulate_run

twenty_mas_rad = np.radians(0.02 / 3600.0)


@pytest.fixture(scope="module")
def sim(tmp_path_factory, hayabusa):
    out = tmp_path_factory.mktemp("sim")
    simulate_files(hayabusa, out, run=1)
    return out


def test_the_simulated_run_is_data_and_the_files_print_it(sim, hayabusa):
    """simulation.simulate_run computes the run (no files); the writer prints it: truth.csv
    holds the run's table (6 decimals: micrometres), initial.toml its initial state."""
    run = simulate_run(hayabusa, run=1)
    epochs, states, extra = read_trajectory_csv(sim / "truth.csv")
    assert len(epochs) == len(run.truth.epoch_utc) == run.t_s.size
    np.testing.assert_allclose(states, run.truth.states, atol=1e-6, rtol=0)
    np.testing.assert_allclose(extra["height_m"], run.truth.columns["height_m"], rtol=1e-8)
    initial = read_initial(sim / "initial.toml")
    np.testing.assert_allclose(initial.x, run.initial.x, atol=1e-6, rtol=0)
    assert abs((initial.epoch - run.initial.epoch).to_value("s")) < 1e-6
    assert run.observations.values_rad.ndim == 3  # one run: no run axis
    with pytest.raises(InputError, match="asked for 9"):
        simulate_run(hayabusa, sites=9)


def test_azel_input_matches_radec(sim, tmp_path):
    sensors = read_sensors(sim / "sensors.toml")
    initial = read_initial(sim / "initial.toml")
    vehicle = read_vehicle(sim / "vehicle.toml")
    earth = EarthRotation.at(initial.epoch)
    segments = []
    for seg in read_tdm(sim / "measurements.tdm"):
        s = next(x for x in sensors if x.id == seg.participant)
        t = earth.time_frame.from_time(seg.epochs)
        rd = np.radians(np.stack([seg.angle_1_deg, seg.angle_2_deg], axis=-1))
        azel = np.degrees(radec_to_azel(rd, s.latitude_rad, s.longitude_rad, earth, t))
        segments.append(TdmSegment.create(seg.participant, "AZEL", seg.epochs, azel[:, 0],
                                          azel[:, 1], reference_frame=None))
    write_tdm(tmp_path / "azel.tdm", segments)
    a = estimate(sensors, initial, vehicle, [sim / "measurements.tdm"])
    b = estimate(sensors, initial, vehicle, [tmp_path / "azel.tdm"])
    np.testing.assert_allclose(a.observations.values_rad, b.observations.values_rad, atol=1e-10)
    np.testing.assert_allclose(a.result.x[:, :6], b.result.x[:, :6], atol=1e-3)


def test_measurements_from_several_files_merge(sim, tmp_path):
    sensors = read_sensors(sim / "sensors.toml")
    initial = read_initial(sim / "initial.toml")
    earth = EarthRotation.at(initial.epoch)
    segs = read_tdm(sim / "measurements.tdm")
    paths = []
    for i, seg in enumerate(segs):
        p = tmp_path / f"cam{i}.tdm"
        write_tdm(p, [seg])
        paths.append(p)
    merged = load_measurements(read_measurement_files(paths), sensors, earth)
    single = load_measurements(read_measurement_files([sim / "measurements.tdm"]), sensors,
                               earth)
    np.testing.assert_array_equal(merged.valid, single.valid)
    np.testing.assert_allclose(merged.values_rad, single.values_rad)


def test_eme2000_frame_bias_is_tens_of_milliarcseconds(hayabusa):
    t = hayabusa.entry.epoch.tt
    rd = np.array([[1.0, -0.5], [4.0, 0.3]])
    moved = _eme2000_to_gcrs(rd, t)
    sep = np.arccos(np.clip(np.sum(_unit(rd) * _unit(moved), axis=-1), -1, 1))
    assert np.all(sep < 2 * twenty_mas_rad) and np.all(sep > 0.1 * twenty_mas_rad)


def _unit(rd):
    ra, dec = rd[..., 0], rd[..., 1]
    return np.stack([np.cos(dec) * np.cos(ra), np.cos(dec) * np.sin(ra), np.sin(dec)], -1)


def test_simulated_jsonl_carries_per_point_sigma(tmp_path):
    """Stardust's blooming triples the noise at the end: the JSON lines carry it, the TDM
    (no per-point sigma in CCSDS TDM) cannot; the same points either way."""
    from kiseki.io.scenario import load_scenario

    sim = tmp_path / "sd"
    simulate_files(load_scenario("stardust"), sim, run=0)
    sensors = read_sensors(sim / "sensors.toml")
    initial = read_initial(sim / "initial.toml")
    earth = EarthRotation.at(initial.epoch)
    tdm = load_measurements(read_measurement_files([sim / "measurements.tdm"]), sensors,
                            earth)
    js = load_measurements(read_measurement_files([sim / "measurements.jsonl"]), sensors,
                           earth)
    np.testing.assert_allclose(js.values_rad, tdm.values_rad, atol=1e-10, equal_nan=True)
    ratio = js.sigma_rad[js.valid] / tdm.sigma_rad[tdm.valid]
    assert ratio.min() == pytest.approx(1.0) and ratio.max() == pytest.approx(3.0, rel=1e-3)


def _epoch_grid_one_point_at_a_time(series, sensors, earth):
    """The epoch grid as ingest built it before (one record per point, sorted by epoch and
    sensor; a point within EPOCH_TOLERANCE_S of the one before shares its epoch): the
    oracle of the vectorised grid."""
    from kiseki.ingest import EPOCH_TOLERANCE_S

    ids = [s.id for s in sensors]
    records = []
    for ser in series:
        t = earth.time_frame.from_time(ser.epochs)
        for k in range(t.size):
            records.append((t[k], ids.index(ser.sensor_id), ser.angle_1_deg[k]))
    records.sort(key=lambda r: (r[0], r[1]))
    times = np.array([r[0] for r in records])
    new = np.concatenate([[True], np.diff(times) > EPOCH_TOLERANCE_S])
    k_of = np.cumsum(new) - 1
    ra = np.full((int(new.sum()), len(ids)), np.nan)
    for (_, j, a1), k in zip(records, k_of, strict=True):
        ra[k, j] = a1
    return times[new], ra


def test_epoch_grid_matches_one_point_at_a_time(sim):
    """Series split and jittered within the epoch tolerance land on the same grid as the
    one-record-per-point construction."""
    sensors = read_sensors(sim / "sensors.toml")
    initial = read_initial(sim / "initial.toml")
    earth = EarthRotation.at(initial.epoch)
    series = read_measurement_files([sim / "measurements.tdm"])
    rng = np.random.default_rng(5)
    pieces = []
    for ser in series:  # each camera in two interleaved halves, a few us of clock jitter
        jitter = rng.uniform(0.0, 2e-6, len(ser.rows))  # later only: none before the start
        moved = dataclasses.replace(ser, epochs=ser.epochs + jitter * u.s)
        pieces += [moved.take(np.arange(0, len(ser.rows), 2)),
                   moved.take(np.arange(1, len(ser.rows), 2))]
    obs = load_measurements(pieces, sensors, earth)
    t_s, ra = _epoch_grid_one_point_at_a_time(pieces, sensors, earth)
    np.testing.assert_array_equal(obs.t_s, t_s)
    ids = [s.id for s in sensors]
    cols = [ids.index(s.id) for s in obs.sensors]
    np.testing.assert_array_equal(obs.valid, np.isfinite(ra[:, cols]))
    got = np.degrees(obs.values_rad[..., 0])
    np.testing.assert_allclose(np.where(obs.valid, got, 0.0),
                               np.where(obs.valid, ra[:, cols], 0.0), atol=1e-9)


def test_the_same_point_twice_names_both(sim):
    """A camera's point given again in another file: the error names the later one (in
    epoch order) and the first."""
    sensors = read_sensors(sim / "sensors.toml")
    initial = read_initial(sim / "initial.toml")
    earth = EarthRotation.at(initial.epoch)
    series = read_measurement_files([sim / "measurements.tdm"])
    again = dataclasses.replace(series[1].take(np.array([7, 5])), source="again.tdm",
                                rows=np.array([40, 41]))
    with pytest.raises(InputError) as info:
        load_measurements(series + [again], sensors, earth)
    msg = str(info.value)
    assert msg.startswith("again.tdm:41")
    assert f"sensor '{series[1].sensor_id}' has two measurements at" in msg
    assert f"(the other: {series[1].source}:{series[1].rows[5]})" in msg
