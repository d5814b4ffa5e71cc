"""Writing one simulated run as the input files of ``kiseki estimate``."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from kiseki.errors import InputError
from kiseki.frames import itrs_to_geodetic
from kiseki.io.inputs import InitialState, write_initial, write_sensors, write_vehicle
from kiseki.io.jsonl import write_jsonl
from kiseki.io.tdm import TdmSegment, write_tdm
from kiseki.io.tracks import write_track_csv
from kiseki.io.trajectory_csv import write_trajectory_csv
from kiseki.simulation.scenario import Scenario
from kiseki.simulation.simulate import (
    epoch_grid,
    initial_estimates,
    observation_window,
    simulate_observations,
    simulate_truth,
)


def write_simulation(scenario: Scenario, out, run: int = 0, rate_hz: float | None = None,
                     sites: int | None = None) -> list:
    """Write one run of a scenario as the input files of ``kiseki estimate``.

    ``truth.csv`` (true states at the observation epochs), ``measurements.tdm`` (one RADEC
    segment per sensor, ICRF axes), ``measurements.jsonl`` (the same points as JSON lines,
    with the per-point sigma a TDM cannot carry, e.g. blooming), ``sensors.toml``,
    ``initial.toml`` (the filter's initial estimate: truth plus a draw from the prior, with
    the prior covariance) and ``vehicle.toml``.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    rate = scenario.rates_hz[0] if rate_hz is None else rate_hz
    sites = len(scenario.sensors) if sites is None else sites
    if not 1 <= sites <= len(scenario.sensors):
        raise InputError(f"scenario '{scenario.name}' has {len(scenario.sensors)} sensor(s), "
                         f"asked for {sites}", field="--sites")
    earth = scenario.earth()
    t_start, t_end = observation_window(scenario, earth)
    epochs = epoch_grid(t_start, t_end, rate)
    runs = np.array([run])
    truth = simulate_truth(scenario, earth, epochs, runs)
    rate_index = scenario.rates_hz.index(rate) if rate in scenario.rates_hz else 0
    obs = simulate_observations(scenario, truth, epochs, rate_index).take_sensors(range(sites))
    x0, p0 = initial_estimates(scenario, truth.x[:, 0], runs)
    tf = earth.time_frame
    written = [out / n for n in ("truth.csv", "measurements.tdm", "sensors.toml",
                                 "initial.toml", "vehicle.toml", "measurements.jsonl")]
    write_trajectory_csv(written[0], earth, epochs, truth.x[0],
                         extra={"log_density_scale": truth.log_density_scale[0]})
    segments = []
    for j, s in enumerate(obs.sensors):
        ok = obs.valid[0, :, j]
        segments.append(TdmSegment.create(
            s.id, "RADEC", tf.to_time(epochs[ok]), np.degrees(obs.values_rad[0, ok, j, 0]),
            np.degrees(obs.values_rad[0, ok, j, 1]), reference_frame="ICRF",
            metadata={"PARTICIPANT_2": scenario.vehicle.name}))
    write_jsonl(written[5], [
        (tf.to_time(epochs[obs.valid[0, :, j]]), s.id,
         np.degrees(obs.values_rad[0, obs.valid[0, :, j], j]),
         np.degrees(obs.sigma_rad[0, obs.valid[0, :, j], j]) * 3600.0)
        for j, s in enumerate(obs.sensors)])
    write_tdm(written[1], segments, comments=(
        f"kiseki simulate {scenario.name}: run {run}, {rate:g} Hz, {sites} site(s)",
        "topocentric RA/Dec in GCRS (ICRF) axes, geometric, degrees"))
    tracks = {}
    for s in obs.sensors:
        if s.track is not None:
            name = f"{s.id.lower()}_track.csv"
            lat, lon, h = itrs_to_geodetic(s.track.r_itrs_m)
            write_track_csv(out / name, s.track.epochs, np.degrees(lat), np.degrees(lon), h)
            tracks[s.id] = name
            written.append(out / name)
    write_sensors(written[2], obs.sensors, tracks)
    write_initial(written[3], InitialState(tf.to_time(epochs[0]), x0[0], p0))
    write_vehicle(written[4], scenario.vehicle)
    return written
