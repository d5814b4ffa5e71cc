"""Landing prediction: speed (1,000 samples) and calibration (simulated truths).

    python benchmarks/bench_landing.py            # speed, then 200-run calibrations
    python benchmarks/bench_landing.py --runs 50  # quicker calibration

Capsule: the Hayabusa scenario's nominal trajectory where it crosses 35 km, with a stated
covariance (100 m per position axis, 5 m/s per velocity axis, 1-sigma, ITRS), US76 with an
assumed 3 m/s wind sigma per component in still mean air, the Hayabusa capsule and recovery
of ``kiseki.descent.bodies``. Meteorite: the Murrili end point (DFN's sigmas) and WRF profile
from ``tests/data/dfn-murrili-darkflight`` (2 m/s wind sigma), a 1.68 kg
sphere with 20 % mass and 10 % drag 1-sigma.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
from astropy.time import TimeDelta

from kiseki.descent import HAYABUSA_CAPSULE, CartesianStart, Meteorite, Profile, predict_landing
from kiseki.descent.calibration import GAUSSIAN_FRACTIONS, calibrate
from kiseki.io.darkflight_cfg import read_darkflight_cfg
from kiseki.io.scenario import load_scenario
from kiseki.io.wind_profile import read_dfn_profile
from kiseki.propagate import descend_to_height
from kiseki.simulation.simulate import nominal_dynamics

MURRILI = Path(__file__).resolve().parents[1] / "tests" / "data" / "dfn-murrili-darkflight"


def hayabusa_35km() -> CartesianStart:
    scenario = load_scenario("hayabusa")
    earth = scenario.earth()
    dyn = nominal_dynamics(scenario, earth)
    cross = descend_to_height(dyn, scenario.entry.state_gcrs(earth), 35e3)
    x = np.asarray(cross.x).reshape(6)
    epoch = earth.time_frame.reference + TimeDelta(float(cross.t_s), format="sec")
    cov = np.diag([100.0, 100.0, 100.0, 5.0, 5.0, 5.0]) ** 2
    start = CartesianStart.from_gcrs(epoch, x, np.zeros((6, 6)), "Hayabusa nominal at 35 km")
    return CartesianStart(start.epoch, start.mean, cov, start.description)


def murrili():
    end = read_darkflight_cfg(MURRILI / "DN151127_01_end_point.cfg")
    prof = read_dfn_profile(MURRILI / "DN151127_01_wind_profile.csv", 2.0)
    return end, prof


def timed(label, fn, repeat=3):
    best = np.inf
    for _ in range(repeat):
        t = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t)
    print(f"{label}: {best:.2f} s (best of {repeat})")
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=200)
    ap.add_argument("--samples", type=int, default=200, help="per calibration prediction")
    ap.add_argument("--method", default="unscented")
    args = ap.parse_args()
    capsule_start = hayabusa_35km()
    still = Profile.standard(top_m=40e3).with_wind_sigma(3.0)
    p = timed("capsule, 1000 samples from 35 km", lambda: predict_landing(
        capsule_start, HAYABUSA_CAPSULE, still, samples=1000, seed=0))
    a, b, az = p.ellipse_axes_m(3)
    print(f"  3-sigma ellipse {2 * a / 1e3:.2f} km x {2 * b / 1e3:.2f} km (full axes), "
          f"major axis azimuth {az:.0f} deg; descent {p.impact_t_s / 60:.1f} min")
    body = Meteorite(1.68, 3400.0, "sphere", sigma_ln_mass=0.2, sigma_ln_cd=0.1)
    if MURRILI.is_dir():
        end, prof = murrili()
        ground = -15.0
    else:
        print("Murrili data absent: the meteorite uses a stated end point in US76")
        from tests.test_descent_predict import _end_point
        end, prof, ground = _end_point(), Profile.standard(top_m=25e3).with_wind_sigma(2.0), 0.0
    timed("meteorite, 1000 samples from the end point (with fall line and density grid)",
          lambda: predict_landing(end, body, prof, samples=1000, seed=0,
                                  ground_height_m=ground))
    if args.runs <= 0:
        return
    expect = ", ".join(f"{k}: {100 * v:.1f} %" for k, v in GAUSSIAN_FRACTIONS.items())
    print(f"calibration ({args.runs} runs, {args.method}, {args.samples} samples for MC); "
          f"a 2-D Gaussian gives {expect}")
    for label, start, b, pr, g in [("capsule", capsule_start, HAYABUSA_CAPSULE, still, 0.0),
                                   ("meteorite", end, body, prof, ground)]:
        t = time.perf_counter()
        c = calibrate(start, b, pr, runs=args.runs, samples=args.samples, method=args.method,
                      seed=11, ground_height_m=g)
        f = c.fractions
        print(f"  {label}: inside 1 sigma {100 * f[1]:.1f} %, 2 sigma {100 * f[2]:.1f} %, "
              f"3 sigma {100 * f[3]:.1f} %; median miss {np.median(c.miss_m):.0f} m "
              f"({time.perf_counter() - t:.0f} s)")


if __name__ == "__main__":
    main()
