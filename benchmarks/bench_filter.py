"""Speed figures of the core issue; prints them (never asserted in unit tests).

    python benchmarks/bench_filter.py            # full figures
    python benchmarks/bench_filter.py --quick    # a smoke run (used by the tests)

1. Single-filter throughput: one EKF (density-scale state, gate on) over the Hayabusa
   3-site 20 Hz case, measurement updates (one RA/Dec pair from one camera) per second,
   propagation included. Median of repeats.
2. The whole default study (1 and 20 Hz; 1, 2, 3 sites; 30 runs each) without plots.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import time

import numpy as np

from kiseki.estimation.ekf import run_ekf
from kiseki.io.scenario import load_scenario
from kiseki.simulation.simulate import simulate_case
from kiseki.simulation.study import run_study


def machine() -> str:
    """CPU, cores (and how many this process may use), OS, Python, numpy, load."""
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as fh:
            for line in fh:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    try:
        usable = len(os.sched_getaffinity(0))
    except AttributeError:
        usable = os.cpu_count()
    load = ", load average {:.1f} {:.1f} {:.1f}".format(*os.getloadavg())
    return (f"{cpu}, {os.cpu_count()} logical cores ({usable} usable), "
            f"{platform.system()} {platform.release()}, Python {platform.python_version()}, "
            f"numpy {np.__version__}{load}")


def single_filter(repeats: int) -> tuple[float, int, float]:
    c = simulate_case(load_scenario("hayabusa"), 20.0, np.arange(1), rate_index=1, single=True)
    model, one, start = c.model, c.observations, c.initial
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        run_ekf(model, one, start)
        times.append(time.perf_counter() - t)
    best = statistics.median(times)
    count = int(np.count_nonzero(one.valid))
    return count / best, count, best


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="few repeats, small study")
    args = ap.parse_args()
    print(f"machine: {machine()}")
    rate, count, seconds = single_filter(2 if args.quick else 7)
    print(f"single EKF, Hayabusa 3 sites 20 Hz: {count} measurement updates in "
          f"{seconds * 1e3:.0f} ms (median) = {rate:,.0f} updates/s "
          f"({seconds / (count / 3) * 1e6:.0f} us per epoch of 3 cameras)")
    sc = load_scenario("hayabusa")
    runs = 3 if args.quick else sc.runs
    t = time.perf_counter()
    result = run_study(sc, runs=runs)
    wall = time.perf_counter() - t
    updates = sum(c.measurements for c in result.configurations)
    print(f"default study (rates {list(sc.rates_hz)} Hz, sites {list(sc.site_counts)}, "
          f"{runs} runs each): {wall:.1f} s wall, {updates:,} measurement updates, "
          f"{updates / wall:,.0f} updates/s over the Monte Carlo batches")
    for c in result.configurations:
        print(f"  {c.sites} site(s) {c.rate_hz:>4g} Hz: {c.wall_time_s:.2f} s")


if __name__ == "__main__":
    main()
