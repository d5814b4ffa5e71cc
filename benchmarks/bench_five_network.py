"""The simulated five-network fireball (tests/data/simulated-5-network) through the whole
``kiseki estimate`` pipeline (no plots), against its truth: each camera's clock offset and
sigma against the truth's, the speed at the first point, the position RMS error, and the
wall time of each stage. ``--repeats N`` times the pipeline N times (the fastest printed).

    python benchmarks/bench_five_network.py
"""

from __future__ import annotations

import argparse
import csv
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np
from scipy.interpolate import CubicHermiteSpline

from kiseki.apps.estimate import estimate_files
from kiseki.io.estimate_products import write_estimate
from kiseki.io.trajectory_csv import read_trajectory_csv
from kiseki.products.estimate import clock_offsets, derive

EVENT = Path(__file__).resolve().parents[1] / "tests" / "data" / "simulated-5-network"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=1)
    args = ap.parse_args()
    files = sorted(EVENT.glob("*.ecsv"))
    best = np.inf
    for _ in range(args.repeats):
        t0 = time.perf_counter()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            est = estimate_files(None, None, None, files)
        t1 = time.perf_counter()
        prod = derive(est)
        t2 = time.perf_counter()
        write_estimate(prod, tempfile.mkdtemp(), plots=False)
        t3 = time.perf_counter()
        best = min(best, t3 - t0)
    print(f"read + clock search + solves ({est.noise.solves} solves): {t1 - t0:.2f} s; "
          f"derive (orbit sampled): {t2 - t1:.2f} s; write: {t3 - t2:.2f} s; "
          f"whole pipeline (fastest of {args.repeats}): {best:.2f} s")
    with open(EVENT / "truth_cameras.csv") as f:
        cams = {c["camera_id"]: c for c in csv.DictReader(f)}
    clocks = clock_offsets(est)
    print(f"reference clock: {clocks['reference']} (by {clocks['reference_chosen_by']})")
    print("camera     offset_s  truth_s   error_ms  sigma_ms | sigma\"  truth\"  ratio  from")
    for sid, c in cams.items():
        got = clocks[sid]
        sig = est.noise.sigma_arcsec[sid]
        print(f"{sid:10s} {got['offset_s']:+8.4f} {float(c['clock_offset_s']):+8.4f} "
              f"{1e3 * (got['offset_s'] - float(c['clock_offset_s'])):+8.2f} "
              f"{1e3 * got['sigma_s']:8.2f} | {sig:6.1f} {float(c['sigma_arcsec']):6.1f} "
              f"{sig / float(c['sigma_arcsec']):6.3f}  {est.noise.source[sid]}")
    epochs, states, _ = read_trajectory_csv(EVENT / "truth.csv")
    earth = est.observations.earth
    spline = CubicHermiteSpline(earth.time_frame.from_time(epochs), states[:, :3],
                                states[:, 3:6], axis=0)
    t = est.observations.t_s
    err = np.linalg.norm(est.x[:, :3] - spline(t), axis=-1)
    dv = np.linalg.norm(est.x[0, 3:6]) - np.linalg.norm(spline(t[0], 1))
    rejected = int(np.count_nonzero(est.result.status == 2))
    print(f"position error RMS {np.sqrt(np.mean(err**2)):.1f} m (max {err.max():.1f} m); "
          f"speed at the first point {dv:+.2f} m/s; {rejected} of "
          f"{est.observations.count} points rejected")


if __name__ == "__main__":
    main()
