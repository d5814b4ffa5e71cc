"""Writing one simulated run as the input files of ``kiseki estimate`` (the run itself is
``simulation.simulate.simulate_run``; this module only formats it)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from kiseki.io.inputs import write_initial, write_sensors, write_vehicle
from kiseki.io.jsonl import write_jsonl
from kiseki.io.tdm import TdmSegment, write_tdm
from kiseki.io.tracks import write_track_csv
from kiseki.io.trajectory_csv import write_trajectory_csv
from kiseki.simulation.simulate import SimulatedRun


def write_simulation(sim: SimulatedRun, out) -> list:
    """Write one simulated run as the input files of ``kiseki estimate``.

    ``truth.csv`` (true states at the observation epochs), ``measurements.tdm`` (one RADEC
    segment per sensor, ICRF axes), ``measurements.jsonl`` (the same points as JSON lines,
    with the per-point sigma a TDM cannot carry, e.g. blooming), ``sensors.toml``,
    ``initial.toml`` (the filter's initial estimate: truth plus a draw from the prior, with
    the prior covariance), ``vehicle.toml`` and a track CSV per moving sensor.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    scenario, obs, epochs = sim.scenario, sim.observations, sim.t_s
    tf = sim.earth.time_frame
    written = [out / n for n in ("truth.csv", "measurements.tdm", "sensors.toml",
                                 "initial.toml", "vehicle.toml", "measurements.jsonl")]
    write_trajectory_csv(written[0], sim.truth)
    segments = []
    for j, s in enumerate(obs.sensors):
        ok = obs.valid[:, j]
        segments.append(TdmSegment.create(
            s.id, "RADEC", tf.to_time(epochs[ok]), np.degrees(obs.values_rad[ok, j, 0]),
            np.degrees(obs.values_rad[ok, j, 1]), reference_frame="ICRF",
            metadata={"PARTICIPANT_2": scenario.vehicle.name}))
    write_jsonl(written[5], [
        (tf.to_time(epochs[obs.valid[:, j]]), s.id,
         np.degrees(obs.values_rad[obs.valid[:, j], j]),
         np.degrees(obs.sigma_rad[obs.valid[:, j], j]) * 3600.0)
        for j, s in enumerate(obs.sensors)])
    write_tdm(written[1], segments, comments=(
        f"kiseki simulate {scenario.name}: run {sim.run}, {sim.rate_hz:g} Hz, "
        f"{sim.sites} site(s)",
        "topocentric RA/Dec in GCRS (ICRF) axes, geometric, degrees"))
    tracks = {}
    for sid, (track_epochs, lat_deg, lon_deg, h) in sim.track_geodetic.items():
        name = f"{sid.lower()}_track.csv"
        write_track_csv(out / name, track_epochs, lat_deg, lon_deg, h)
        tracks[sid] = name
        written.append(out / name)
    write_sensors(written[2], obs.sensors, tracks)
    write_initial(written[3], sim.initial)
    write_vehicle(written[4], scenario.vehicle)
    return written
