"""Is the EKF overconfident at video rate? Prints the figures of ``docs/consistency.md``.

    python benchmarks/bench_consistency.py                 # 100 and 1,000 runs, 20 Hz
    python benchmarks/bench_consistency.py --quick         # a smoke run

For one set of Monte Carlo runs (Hayabusa, 3 sites) the filter is run as it is and with each
suspected cause switched off: the gate (``nogate``), the midpoint transition matrix replaced by
the finite-difference Jacobian of the RK4 step map (``exactstm``), the linearisation of the
angles (``iekf``: the update relinearised at its posterior, three passes; ``ukf``: the
unscented filter). Then the same statistic on disjoint sets of runs, and the autocorrelation of
each run's NEES along the arc: how many independent draws the per-epoch band test gets.
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import numpy as np
from bench_filter import machine

from kiseki import propagate as prop
from kiseki.estimation import ekf
from kiseki.estimation.consistency import mean_chi2_band, nees
from kiseki.estimation.sequential import run_filter
from kiseki.estimation.ukf import run_ukf
from kiseki.io.scenario import load_scenario
from kiseki.simulation.simulate import simulate_case


def exact_transition(dyn, x, dt):
    """The RK4 step and its transition matrix by central differences of the step map."""
    x_new = prop.rk4_step(dyn, x, dt)
    eps = np.maximum(np.abs(x) * 1e-7, 1e-6)
    cols = []
    for i in range(x.shape[-1]):
        dx = np.zeros(x.shape)
        dx[..., i] = eps[..., i]
        cols.append((prop.rk4_step(dyn, x + dx, dt) - prop.rk4_step(dyn, x - dx, dt))
                    / (2.0 * eps[..., i])[..., None])
    return x_new, np.stack(cols, axis=-1)


def iterated_update(model, pr, site, z, sigma, valid, about=None, axes=None):
    """The EKF update relinearised at its own posterior (three passes in all)."""
    up = ekf.update(model, pr, site, z, sigma, valid, axes=axes)
    for _ in range(2):
        up = ekf.update(model, pr, site, z, sigma, valid, about=up.state.x, axes=axes)
    return up


def run_variant(name, case):
    model, obs, start = case.model, case.observations, case.initial
    if name == "base":
        return ekf.run_ekf(model, obs, start)
    if name == "nogate":
        cfg = dataclasses.replace(model.config, gate_probability=1.0)
        return ekf.run_ekf(dataclasses.replace(model, config=cfg), obs, start)
    if name == "exactstm":
        original = prop.rk4_transition
        prop.rk4_transition = exact_transition
        try:
            return ekf.run_ekf(model, obs, start)
        finally:
            prop.rk4_transition = original
    if name == "iekf":
        return run_filter(ekf.predict, iterated_update, model, obs, start)
    if name == "ukf":
        return run_ukf(model, obs, start)
    raise ValueError(name)


def statistics(case, result, runs):
    obs = case.observations
    truth = case.truth.x[:, np.searchsorted(case.truth.t_s, obs.t_s)]
    e = nees(result.x[..., :6] - truth, result.p[..., :6, :6])  # (runs, K)
    mean = e.mean(axis=0)
    lo, hi = mean_chi2_band(6, runs)
    err = np.sqrt(np.mean(np.sum((result.x[..., :3] - truth[..., :3]) ** 2, -1), axis=0))
    sig = np.sqrt(np.mean(np.trace(result.p[..., :3, :3], axis1=-2, axis2=-1), axis=0))
    return e, {"mean_nees": float(mean.mean()), "band": (lo, hi),
               "in_band": float(np.mean((mean >= lo) & (mean <= hi))),
               "rms_over_sigma": float(np.sqrt(np.mean(err**2) / np.mean(sig**2))),
               "worst_rms_over_sigma": float(np.max(err / sig))}


def autocorrelation(e: np.ndarray, dt_s: float) -> tuple[dict, float]:
    """Correlation of each run's NEES with itself ``lag`` epochs later; the integrated
    correlation time (epochs)."""
    d = e - e.mean(axis=0)
    k = e.shape[1]

    def corr(lag):
        return float(np.mean(d[:, :k - lag] * d[:, lag:]) / np.mean(d * d))

    stride = 5
    acf = np.array([corr(lag) for lag in range(0, min(k, 2000), stride)])
    tau = 1.0 + 2.0 * stride * float(np.sum(acf[1:][acf[1:] > 0.05]))
    return {lag: round(corr(lag), 3) for lag in (1, 20, 100, 400, 1000) if lag < k}, tau


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--rate", type=float, default=20.0)
    args = ap.parse_args()
    print(f"machine: {machine()}")
    sc = load_scenario("hayabusa")
    rate_index = list(sc.rates_hz).index(args.rate) if args.rate in sc.rates_hz else 0
    small, big, sets = (5, 10, 2) if args.quick else (30, 1000, 3)

    def case_of(first, runs):
        return simulate_case(sc, args.rate, np.arange(first, first + runs), rate_index)

    case = case_of(0, small)
    print(f"{small} runs, 3 sites, {args.rate:g} Hz: each suspected cause switched off")
    for name in ("base", "nogate", "exactstm", "iekf", "ukf"):
        t = time.perf_counter()
        _, s = statistics(case, run_variant(name, case), small)
        print(f"  {name:9s} mean NEES {s['mean_nees']:.3f}, epochs in band "
              f"{100 * s['in_band']:5.1f} %, RMS/sigma {s['rms_over_sigma']:.3f} "
              f"({time.perf_counter() - t:.1f} s)")
    print(f"disjoint sets of {big} runs (EKF): band of the mean "
          f"[{mean_chi2_band(6, big)[0]:.3f}, {mean_chi2_band(6, big)[1]:.3f}]")
    means = []
    for i in range(sets):
        c = case_of(i * big, big)
        e, s = statistics(c, run_variant("base", c), big)
        means.append(s["mean_nees"])
        print(f"  runs {i * big}-{(i + 1) * big - 1}: mean NEES {s['mean_nees']:.3f}, epochs in "
              f"band {100 * s['in_band']:5.1f} %, RMS/sigma {s['rms_over_sigma']:.3f}, worst "
              f"epoch {s['worst_rms_over_sigma']:.3f}")
    print(f"  mean over sets {np.mean(means):.3f} +- {np.std(means, ddof=1) / np.sqrt(sets):.3f}")
    lags, tau = autocorrelation(e, float(c.observations.t_s[1] - c.observations.t_s[0]))
    k = e.shape[1]
    print(f"NEES autocorrelation along a run (lag in epochs): {lags}; integrated correlation "
          f"{tau:.0f} epochs = {tau / args.rate:.1f} s, so {k / tau:.1f} independent draws per "
          f"run over {k} epochs")


if __name__ == "__main__":
    main()
