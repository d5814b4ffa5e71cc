"""Cost of each estimator, printed (never asserted in unit tests).

    python benchmarks/bench_estimators.py            # full figures
    python benchmarks/bench_estimators.py --quick    # smoke run

Per-measurement cost of one run (Hayabusa, 3 sites, 1 Hz and 20 Hz) for the EKF, UKF,
RTS smoother (EKF pass + backward pass) and batch least squares; the smoother's overhead on
the EKF; and Monte Carlo throughput (30 runs as one batch).
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
from bench_filter import machine

from kiseki.estimation.batch import run_batch
from kiseki.estimation.ekf import run_ekf
from kiseki.estimation.smoother import rts_smooth
from kiseki.estimation.ukf import run_ukf
from kiseki.io.scenario import load_scenario
from kiseki.simulation.simulate import simulate_case


def case(rate_hz: float, runs: int):
    c = simulate_case(load_scenario("hayabusa"), rate_hz, np.arange(runs), single=runs == 1)
    return c.model, c.observations, c.initial


def timed(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args()
    repeats = 1 if args.quick else 5
    print(f"machine: {machine()}")
    for rate in (1.0, 20.0):
        model, obs, init = case(rate, 1)
        count = int(np.count_nonzero(obs.valid))
        ekf = timed(lambda m=model, o=obs, i=init: run_ekf(m, o, i), repeats)
        res = run_ekf(model, obs, init)
        smooth = timed(lambda r=res: rts_smooth(r), repeats)
        ukf = timed(lambda m=model, o=obs, i=init: run_ukf(m, o, i), repeats)
        print(f"one run, 3 sites, {rate:g} Hz ({count} measurements):")
        print(f"  EKF       {ekf / count * 1e6:8.1f} us per measurement")
        print(f"  UKF       {ukf / count * 1e6:8.1f} us per measurement")
        print(f"  smoother  {(ekf + smooth) / count * 1e6:8.1f} us per measurement "
              f"(EKF pass + backward pass; +{100 * smooth / ekf:.0f} % on the EKF)")
        if rate == 1.0 or not args.quick:
            batch = timed(lambda m=model, o=obs, i=init: run_batch(m, o, i), 1)
            print(f"  batch     {batch / count * 1e6:8.1f} us per measurement")
    runs = 4 if args.quick else 30
    model, obs, init = case(1.0, runs)
    count = int(np.count_nonzero(obs.valid))
    for name, fn in (("EKF", run_ekf), ("UKF", run_ukf)):
        t = timed(lambda f=fn: f(model, obs, init), repeats)
        print(f"Monte Carlo, {runs} runs as one batch, 1 Hz, 3 sites: {name} "
              f"{count / t:,.0f} measurement updates/s ({t:.2f} s)")
    t = timed(lambda: run_batch(model, obs, init), 1)
    print(f"Monte Carlo, {runs} runs as one batch, 1 Hz, 3 sites: batch least squares "
          f"{t:.1f} s ({t / runs:.2f} s per run)")


if __name__ == "__main__":
    main()
