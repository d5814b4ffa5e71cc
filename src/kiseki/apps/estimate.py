"""``kiseki estimate``: read -> ingest -> solve -> derive -> write, nothing else."""

from __future__ import annotations

import sys
import time
import warnings
from dataclasses import replace
from pathlib import Path

import numpy as np

from kiseki.estimation.model import GATED, FilterConfig
from kiseki.estimation.parameters import ParameterRegistry
from kiseki.estimation.solve import Estimate, solve
from kiseki.ingest import ingest
from kiseki.io.estimate_products import write_estimate
from kiseki.io.formats import read_measurement_files
from kiseki.io.inputs import read_initial, read_sensors, read_vehicle
from kiseki.io.reference import read_dfn_solution
from kiseki.io.staging import staged_folder
from kiseki.products.estimate import REJECTED_MAJORITY, derive

#: A camera with more than this share of its points rejected gets a warning.
REJECTED_SHARE_WARNING = 0.1


def warn_rejected_sensors(est: Estimate) -> None:
    """A warning per sensor with more than a tenth of its points rejected by the gate."""
    obs, res = est.observations, est.result
    for j, s in enumerate(obs.sensors):
        n = int(np.count_nonzero(obs.valid[:, j]))
        r = int(np.count_nonzero(res.status[:, j] == GATED))
        if n and r > REJECTED_SHARE_WARNING * n:
            files = ", ".join(sorted({str(a.source) for a in est.series
                                      if a.sensor_id == s.id}))
            warnings.warn(f"sensor '{s.id}' ({files}): {r} of {n} points rejected by the "
                          "innovation gate; check its station position, its clock, the angle "
                          "convention, and the initial state", stacklevel=2)


def estimate_files(sensors, initial, vehicle, paths, config: FilterConfig | None = None,
                   smooth: bool = True, refracted=(), clock_offsets: bool = False,
                   estimator: str = "iterated_smoother") -> Estimate:
    """Read measurement files, ingest and solve (what the command does before writing);
    ``smooth=False`` gives the EKF alone."""
    series = read_measurement_files(paths, refracted=refracted)
    obs, excluded, used = ingest(series, sensors, initial)
    est = solve(obs, initial, vehicle, config, estimator=estimator if smooth else "ekf",
                clock_offsets=clock_offsets)
    return replace(est, excluded=excluded, series=used)


def write_products(est: Estimate, out, plots: bool = True, solutions=None,
                   command: str | None = None) -> list[Path]:
    """Derive every product of an estimate and write them into ``out``."""
    return write_estimate(derive(est, solutions, command), out, plots=plots)


def run(args, command: str | None = None) -> int:
    """The command: returns the exit code (2 when most points were rejected)."""
    t0 = time.perf_counter()
    # Read: every input file, before any computing.
    sensors = read_sensors(args.sensors) if args.sensors else ()
    initial = read_initial(args.initial) if args.initial else None
    vehicle = read_vehicle(args.vehicle) if args.vehicle else None
    solutions = {Path(s).name: read_dfn_solution(s) for s in args.solution or ()}
    series = read_measurement_files(args.measurements, refracted=args.refracted)
    # Ingest and solve: no files.
    choice = args.estimate or ("log_density_scale" if vehicle is not None else "log_beta")
    names = [] if choice == "none" else [choice]
    config = FilterConfig(parameters=ParameterRegistry.of(*names),
                          gate_probability=args.gate_probability)
    obs, excluded, used = ingest(series, sensors, initial)
    estimator = "ekf" if args.no_smoother else args.estimator
    # Solve, derive and write into a folder that replaces --out only when complete.
    with staged_folder(args.out, command, getattr(args, "force", False)) as folder:
        est = replace(solve(obs, initial, vehicle, config, estimator=estimator,
                            clock_offsets=args.clock_offsets), excluded=excluded, series=used)
        warn_rejected_sensors(est)
        prod = derive(est, solutions, command)
        written = write_estimate(prod, folder, plots=not args.no_plots)
    for name, c in prod.solutions.items():
        line = f"against {name}: RMS position difference " \
               f"{c.get('rms_position_difference_m', float('nan')):.0f} m"
        if "speed_difference_first_m_s" in c:
            line += (f", speed at first common epoch {c['speed_difference_first_m_s']:+.0f}"
                     f" m/s, radiant {c['radiant_difference_deg']:.3f} deg")
        print(line)
    rejected = prod.summary["rejected_measurements"]
    count = obs.count
    print(f"{count} measurements from {len(obs.sensors)} sensor(s) at {obs.t_s.size} epochs, "
          f"{rejected} rejected; {time.perf_counter() - t0:.2f} s; wrote {len(written)} files "
          f"to {args.out}/")
    if rejected > REJECTED_MAJORITY * count:
        print(f"kiseki: error: {rejected} of {count} measurements were rejected by the "
              "innovation gate, so the estimate cannot be trusted; check the initial state, "
              "the stations and the clocks (the products are written for inspection)",
              file=sys.stderr)
        return 2
    return 0
