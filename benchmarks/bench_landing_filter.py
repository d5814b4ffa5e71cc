"""Capsule landing calibration from the FILTER state at 35 km (issue 12, figures).

    python benchmarks/bench_landing_filter.py              # 200 runs
    python benchmarks/bench_landing_filter.py --runs 50

The Hayabusa scenario, 3 sites at 1 Hz (``simulate_case``): the EKF on every run (one
batch), stopped at the last epoch where the run's truth is still at or above 35 km. The
prediction starts from the filter's state and covariance there (``predict_from_state``);
the truth at that epoch flies to the ground with its own drag scale, parachute height and
sink speed and wind error drawn from the same priors (US76, an assumed 3 m/s wind sigma per
component correlated over 2 km). Prints the fractions of truths inside 1/2/3 sigma, the
3-sigma ellipse from run 0's filter state, and the time of one prediction.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from kiseki.descent import HAYABUSA_CAPSULE, Profile
from kiseki.descent.calibration import GAUSSIAN_FRACTIONS, calibrate_against_truths
from kiseki.descent.landing import LandingSetup, predict_from_state, start_from_state
from kiseki.estimation.ekf import run_ekf
from kiseki.estimation.model import GaussianState
from kiseki.io.scenario import load_scenario
from kiseki.simulation.simulate import simulate_case

START_HEIGHT_M = 35e3


def filter_states(runs: int):
    """``(earth, t_s (R,), truth GCRS (R, 6), filter means (R, n), covariances (R, n, n))``
    at each run's last epoch at or above START_HEIGHT_M."""
    scenario = load_scenario("hayabusa")
    case = simulate_case(scenario, 1.0, np.arange(runs))
    res = run_ekf(case.model, case.observations, case.initial)
    truth = case.truth
    earth = truth.earth
    t = case.observations.t_s
    k_truth = np.searchsorted(truth.t_s, t)
    h = earth.height_m(truth.x[:, k_truth, :3], t[None, :])  # (R, K)
    k = np.array([np.flatnonzero(hr >= START_HEIGHT_M)[-1] for hr in h])
    r = np.arange(runs)
    return (earth, t[k], truth.x[r, k_truth[k]], res.x[r, k], res.p[r, k])


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=200)
    ap.add_argument("--samples", type=int, default=200, help="Monte Carlo samples per run")
    ap.add_argument("--method", default="unscented")
    args = ap.parse_args()
    t0 = time.perf_counter()
    earth, t_s, truth, x, p = filter_states(args.runs)
    print(f"EKF on {args.runs} runs: {time.perf_counter() - t0:.1f} s; heights of the start "
          f"{np.min(earth.height_m(truth[:, :3], t_s)) / 1e3:.2f}-"
          f"{np.max(earth.height_m(truth[:, :3], t_s)) / 1e3:.2f} km; filter 1-sigma "
          f"position {np.median(np.sqrt(np.trace(p[:, :3, :3], axis1=1, axis2=2))):.0f} m, "
          f"velocity {np.median(np.sqrt(np.trace(p[:, 3:6, 3:6], axis1=1, axis2=2))):.1f} "
          "m/s (median)")
    profile = Profile.standard(top_m=40e3).with_wind_sigma(3.0)
    starts = [start_from_state(GaussianState(float(t_s[r]), x[r], p[r]), earth)
              for r in range(args.runs)]
    truth_itrs = np.stack([start_from_state(GaussianState(float(t_s[r]), truth[r],
                                                          np.zeros((6, 6))), earth).mean
                           for r in range(args.runs)])
    for method, n in (("monte_carlo", 1000), ("unscented", 0)):
        best = np.inf
        for _ in range(3):
            t = time.perf_counter()
            pr = predict_from_state(GaussianState(float(t_s[0]), x[0], p[0]), earth,
                                    LandingSetup(HAYABUSA_CAPSULE, profile, method,
                                                 max(n, 2)))
            best = min(best, time.perf_counter() - t)
        a, b, az = pr.ellipse_axes_m(3)
        print(f"one prediction from run 0's filter state, {method} ({pr.samples} samples): "
              f"{best:.2f} s (best of 3); 3-sigma ellipse {2 * a / 1e3:.2f} km x "
              f"{2 * b / 1e3:.2f} km (full axes), azimuth {az:.0f} deg")
    t = time.perf_counter()
    c = calibrate_against_truths(truth_itrs, starts, HAYABUSA_CAPSULE, profile,
                                 samples=args.samples, method=args.method, seed=5)
    expect = ", ".join(f"{k}: {100 * v:.1f} %" for k, v in GAUSSIAN_FRACTIONS.items())
    f = c.fractions
    print(f"calibration ({args.runs} runs, {args.method}; a 2-D Gaussian gives {expect}): "
          f"inside 1 sigma {100 * f[1]:.1f} %, 2 sigma {100 * f[2]:.1f} %, 3 sigma "
          f"{100 * f[3]:.1f} %; median miss {np.median(c.miss_m):.0f} m "
          f"({time.perf_counter() - t:.0f} s)")


if __name__ == "__main__":
    main()
