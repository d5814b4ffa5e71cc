"""Every figure of the video-rate issue (14): medians of repeated runs, warm kernels.

    python benchmarks/bench_video_rate.py            # all figures, about 6 minutes on 2 cores
    python benchmarks/bench_video_rate.py --quick    # a smoke run (used by the tests)

To compare two versions of kiseki, run this script in each (or time whole commands
alternately, A B A B, with ``hyperfine``).

1. One EKF, Hayabusa 3 sites 20 Hz: measurement updates (one camera's RA/Dec pair) per
   second, propagation included; the iterated smoother's pass (the EKF relinearised about the
   previous trajectory plus the RTS pass) against the filter alone.
2. Ten cameras at 30 Hz (``benchmarks/scenarios/hayabusa-10x30.toml``): ``kiseki estimate``
   (EKF + iterated smoother, no plots) from the CLI in a fresh process: the process's wall
   time and the command's own (read, solve, write).
3. The default study (``run_study``, no plots); a 1,000-run study from the CLI with its peak
   memory; ``kiseki --help``.
4. Consistency, 3 sites at 20 Hz and 10 sites at 30 Hz: 1,000 runs cut into ten disjoint sets
   of 100 (per set: epochs whose mean NEES is in its 95 % band, worst-epoch RMSE over the
   Cramer-Rao bound); the 1,000-run arc mean of the NEES against its band; and how often a
   100-run set drawn from these 1,000 runs meets "RMSE/bound <= 1.15 at every epoch".
"""

from __future__ import annotations

import argparse
import os
import re
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from bench_filter import machine

from kiseki.estimation.consistency import mean_chi2_band
from kiseki.estimation.ekf import run_ekf
from kiseki.estimation.smoother import iterated_smooth, rts_smooth
from kiseki.io.scenario import load_scenario
from kiseki.numerics import cores
from kiseki.simulation.simulate import simulate_case
from kiseki.simulation.study import run_study

HERE = Path(__file__).resolve().parent
TEN = HERE / "scenarios" / "hayabusa-10x30.toml"


def timed(fn, repeats: int) -> float:
    """Median seconds of ``fn()`` after one warm-up call (the kernels load from the cache)."""
    fn()
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times)


def single_filter(repeats: int) -> None:
    c = simulate_case(load_scenario("hayabusa"), 20.0, np.arange(1), rate_index=1, single=True)
    pairs = int(np.count_nonzero(c.observations.valid))
    fast = timed(lambda: run_ekf(c.model, c.observations, c.initial), repeats)
    print(f"  {pairs} updates in {fast * 1e3:7.1f} ms = {pairs / fast:>9,.0f} "
          f"updates/s ({fast / pairs * 1e6:.2f} us per pair)")
    first = run_ekf(c.model, c.observations, c.initial)
    smooth = rts_smooth(first)
    it = iterated_smooth(c.model, c.observations, c.initial, first=first, max_iterations=1)
    before = it.initial

    def one_pass():
        rts_smooth(run_ekf(c.model, c.observations, c.initial, about=(before, smooth.x)))

    p_fast = timed(one_pass, repeats)
    print(f"  iterated smoother, one pass (EKF about the last trajectory + RTS): "
          f"{p_fast * 1e3:.1f} ms = {p_fast / fast:.2f} x the filter")


def _cli(args: list[str]) -> tuple[float, str]:
    env = dict(os.environ)
    t = time.perf_counter()
    done = subprocess.run([sys.executable, "-m", "kiseki", *args], capture_output=True,
                          text=True, env=env, check=False)
    wall = time.perf_counter() - t
    if done.returncode not in (0,):
        raise SystemExit(f"kiseki {' '.join(args)} failed: {done.stderr[-500:]}")
    return wall, done.stdout + done.stderr


def ten_cameras(repeats: int, tmp: Path) -> None:
    sim = tmp / "sim10"
    _cli(["simulate", str(TEN), "--out", str(sim)])
    args = ["estimate", str(sim / "measurements.tdm"), "--sensors", str(sim / "sensors.toml"),
            "--initial", str(sim / "initial.toml"), "--vehicle", str(sim / "vehicle.toml"),
            "--no-plots", "--force", "--out"]
    walls, owns = [], []
    _cli([*args, str(tmp / "warm")])
    for i in range(repeats):
        wall, text = _cli([*args, str(tmp / f"est{i}")])
        walls.append(wall)
        owns.append(float(re.search(r"; ([0-9.]+) s; wrote", text).group(1)))
    print(f"  process {statistics.median(walls):.2f} s (median of {repeats}), "
          f"the command's own {statistics.median(owns):.2f} s")


def studies(repeats: int, tmp: Path, quick: bool) -> None:
    sc = load_scenario("hayabusa")
    runs, runs_big = (3, 20) if quick else (sc.runs, 1000)
    fast = timed(lambda: run_study(sc, runs=runs), repeats)
    print(f"  default study ({runs} runs x {len(sc.rates_hz) * len(sc.site_counts)} "
          f"configurations, bound included, no plots): {fast:.2f} s")
    # A fresh child, so that the peak memory is this study's alone.
    code = ("import resource, subprocess, sys, time; t = time.perf_counter(); "
            "r = subprocess.run(sys.argv[1:], capture_output=True); "
            "print(time.perf_counter() - t, "
            "resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss, r.returncode)")
    cmd = [sys.executable, "-c", code, sys.executable, "-m", "kiseki", "study", "hayabusa",
           "--runs", str(runs_big), "--no-plots", "--force", "--out", str(tmp / "big")]
    wall, rss_kb, rc = subprocess.run(cmd, capture_output=True, text=True,
                                      check=True).stdout.split()
    print(f"  {runs_big}-run study from the CLI: {float(wall):.1f} s, peak "
          f"{int(rss_kb) / 1e6:.2f} GB (exit {rc})")
    walls = [_cli(["--help"])[0] for _ in range(5)]
    print(f"  kiseki --help: {statistics.median(walls):.2f} s (median of 5)")


def consistency(label: str, scenario, rate: float, sites: int, runs: int, sets: int) -> None:
    t = time.perf_counter()
    res = run_study(scenario, runs=runs, rates_hz=(rate,), site_counts=(sites,))
    c = res.configurations[0]
    e = c.primary
    per = runs // sets
    rows = []
    for i in range(sets):
        sl = slice(i * per, (i + 1) * per)
        lo, hi = mean_chi2_band(6, per)
        m = e.nees[sl].mean(axis=0)
        bp = np.sqrt(np.mean(c.bound.trace_filter[sl, :, 0], axis=0))
        bv = np.sqrt(np.mean(c.bound.trace_filter[sl, :, 1], axis=0))
        rp = np.sqrt(np.mean(np.sum(e.position_error_m[sl] ** 2, -1), 0)) / bp
        rv = np.sqrt(np.mean(np.sum(e.velocity_error_m_s[sl] ** 2, -1), 0)) / bv
        rows.append((np.mean((m >= lo) & (m <= hi)), rp.max(), rv.max()))
    a = np.array(rows)
    print(f"  {label}, {sets} disjoint sets of {per} runs ({time.perf_counter() - t:.0f} s for "
          f"{runs} runs): epochs in band {100 * a[:, 0].min():.1f}-{100 * a[:, 0].max():.1f} % "
          f"(median {100 * np.median(a[:, 0]):.1f} %, {np.sum(a[:, 0] >= 0.95)}/{sets} sets "
          f">= 95 %); worst-epoch RMSE/bound position {a[:, 1].min():.3f}-{a[:, 1].max():.3f}, "
          f"velocity {a[:, 2].min():.3f}-{a[:, 2].max():.3f} ({np.sum(np.max(a[:, 1:], 1) <= 1.15)}"
          f"/{sets} sets <= 1.15 in both)")
    lo, hi = mean_chi2_band(6, runs)
    arc = float(e.nees.mean())
    rp = e.rms_position_m / c.bound.position_m()
    rv = e.rms_velocity_m_s / c.bound.velocity_m_s()
    print(f"    {runs} runs: arc mean NEES {arc:.3f}, band of a {runs}-run mean [{lo:.3f}, "
          f"{hi:.3f}]: {'inside' if lo <= arc <= hi else 'OUTSIDE'}; worst-epoch RMSE/bound "
          f"position {rp.max():.3f}, velocity {rv.max():.3f}")
    rng = np.random.default_rng(1)
    passes = 0
    draws = 200
    for _ in range(draws):
        pick = rng.choice(runs, per, replace=False)
        bp = np.sqrt(np.mean(c.bound.trace_filter[pick, :, 0], axis=0))
        bv = np.sqrt(np.mean(c.bound.trace_filter[pick, :, 1], axis=0))
        rp = np.sqrt(np.mean(np.sum(e.position_error_m[pick] ** 2, -1), 0)) / bp
        rv = np.sqrt(np.mean(np.sum(e.velocity_error_m_s[pick] ** 2, -1), 0)) / bv
        passes += max(rp.max(), rv.max()) <= 1.15
    print(f"    {per}-run sets drawn from these {runs} runs meet RMSE/bound <= 1.15 at every "
          f"epoch {100 * passes / draws:.0f} % of the time ({draws} draws)")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="small settings (a smoke run)")
    args = ap.parse_args()
    print(f"machine: {machine()}; kernels on {cores()} thread(s)")
    repeats = 1 if args.quick else 5
    print("1. single EKF, Hayabusa 3 sites 20 Hz")
    single_filter(repeats)
    with tempfile.TemporaryDirectory() as tmp:
        if not args.quick:
            print("2. ten cameras at 30 Hz: kiseki estimate (EKF + iterated smoother, no plots)")
            ten_cameras(3, Path(tmp))
        print("3. studies")
        studies(1 if args.quick else 3, Path(tmp), args.quick)
    print("4. consistency (EKF; the bound is the Cramer-Rao bound, the filter's own sigma "
          "agrees with it to 0.1 %)")
    runs, sets = (40, 2) if args.quick else (1000, 10)
    consistency("3 sites 20 Hz", load_scenario("hayabusa"), 20.0, 3, runs, sets)
    if not args.quick:
        consistency("10 sites 30 Hz", load_scenario(str(TEN)), 30.0, 10, runs, sets)


if __name__ == "__main__":
    main()
