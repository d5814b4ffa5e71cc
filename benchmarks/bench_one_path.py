"""The figures of the issue "one path per job": a batch through the arc kernel, end to end.

    python benchmarks/bench_one_path.py            # all figures, about 3 minutes on 2 cores
    python benchmarks/bench_one_path.py --quick    # a smoke run (no million pairs)

1. The batch filter pass: the EKF's arc kernel over an ObservationSet (what ``solve`` runs)
   against the streaming ``Tracker`` stepped epoch by epoch over the same epochs (what
   ``solve`` ran before), Hayabusa, 3 sites at 20 Hz; the largest difference in sigma.
2. ``kiseki estimate --no-plots`` of ten cameras at 30 Hz
   (``benchmarks/scenarios/hayabusa-10x30.toml``) in a fresh process, warm kernel cache:
   the process's wall time and peak memory (median of the repeats).
3. The same scenario at 1,800 Hz: 1,000,000 RA/Dec pairs, one run: wall time and peak
   memory of the estimate's process (the simulation is not timed).
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from bench_filter import machine

from kiseki.estimation.ekf import run_ekf
from kiseki.estimation.tracker import Tracker
from kiseki.io.scenario import load_scenario
from kiseki.simulation.simulate import simulate_case

HERE = Path(__file__).resolve().parent
TEN = HERE / "scenarios" / "hayabusa-10x30.toml"
#: Runs a command and prints its wall time (s) and peak resident memory (KB).
_MEASURED = ("import resource, subprocess, sys, time; t = time.perf_counter(); "
             "r = subprocess.run(sys.argv[1:], capture_output=True, text=True); "
             "print(time.perf_counter() - t, "
             "resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss, r.returncode); "
             "print(r.stderr[-400:])")


def kiseki(*args: str) -> tuple[float, float]:
    """Wall time (s) and peak memory (GB) of ``kiseki ARGS`` in a fresh process."""
    done = subprocess.run([sys.executable, "-c", _MEASURED, sys.executable, "-m", "kiseki",
                           *args], capture_output=True, text=True, check=False)
    first, _, rest = done.stdout.partition("\n")
    wall, rss_kb, rc = first.split()
    if rc != "0":
        raise SystemExit(f"kiseki {' '.join(args)} failed: {rest}")
    return float(wall), float(rss_kb) / 1e6


def filter_pass(repeats: int) -> None:
    c = simulate_case(load_scenario("hayabusa"), 20.0, np.arange(1), rate_index=1, single=True)
    obs, model = c.observations, c.model
    arc = run_ekf(model, obs, c.initial)  # warm

    def stream():
        trk = Tracker.create(obs.sensors, vehicle=model.dynamics.vehicle,
                             config=model.config, earth=obs.earth)
        trk.model, trk.state = model.for_observations(obs), c.initial
        trk._done_t = float(c.initial.t_s) - 1.0
        for k in range(obs.t_s.size):
            trk.step(float(obs.t_s[k]), obs.values_rad[k], obs.sigma_rad[k], obs.valid[k])
        return trk.result()

    streamed = stream()
    sig = np.sqrt(np.diagonal(arc.p, axis1=-2, axis2=-1))
    worst = float(np.max(np.abs(streamed.x - arc.x) / sig))
    t_arc, t_stream = [], []
    for _ in range(repeats):
        t = time.perf_counter()
        run_ekf(model, obs, c.initial)
        t_arc.append(time.perf_counter() - t)
        t = time.perf_counter()
        stream()
        t_stream.append(time.perf_counter() - t)
    a, s = statistics.median(t_arc), statistics.median(t_stream)
    print(f"  {obs.t_s.size} epochs: arc kernel {a * 1e3:.1f} ms, tracker stepped "
          f"{s * 1e3:.1f} ms ({s / a:.0f}x); largest difference {worst:.1e} sigma")


def estimate(rate_hz: float | None, repeats: int, tmp: Path) -> None:
    sim = tmp / f"sim{rate_hz}"
    extra = [] if rate_hz is None else ["--rate", str(rate_hz)]
    subprocess.run([sys.executable, "-m", "kiseki", "simulate", str(TEN), "--out", str(sim),
                    "--force", *extra], check=True, capture_output=True)
    args = ["estimate", str(sim / "measurements.tdm"), "--sensors", str(sim / "sensors.toml"),
            "--initial", str(sim / "initial.toml"), "--vehicle", str(sim / "vehicle.toml"),
            "--no-plots", "--force", "--out"]
    kiseki(*args, str(tmp / "warm"))  # the kernels compiled and cached
    with (sim / "measurements.tdm").open(encoding="utf-8") as fh:
        pairs = sum(1 for line in fh if line.startswith("ANGLE_1"))
    runs = [kiseki(*args, str(tmp / f"est{i}")) for i in range(repeats)]
    wall = statistics.median(r[0] for r in runs)
    peak = statistics.median(r[1] for r in runs)
    print(f"  {pairs:,} pairs: {wall:.2f} s end to end (median of {repeats}: "
          f"{', '.join(f'{r[0]:.2f}' for r in runs)}), peak memory {peak:.2f} GB")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="a smoke run")
    a = ap.parse_args()
    print(machine())
    print("1. the batch filter pass")
    filter_pass(2 if a.quick else 10)
    with tempfile.TemporaryDirectory() as tmp:
        print("2. kiseki estimate, ten cameras at 30 Hz, warm cache")
        estimate(None, 1 if a.quick else 7, Path(tmp))
        if not a.quick:
            print("3. kiseki estimate, 1,000,000 pairs")
            estimate(1800.0, 3, Path(tmp))


if __name__ == "__main__":
    main()
