"""Clock offsets from partial views over many noise realisations (issue 20's figures).

    python benchmarks/bench_partial_clocks.py                        # partial-view event, 100
    python benchmarks/bench_partial_clocks.py --event hard --search  # hard event, search only
    python benchmarks/bench_partial_clocks.py --event hard --runs 10 # hard event, estimated
    python benchmarks/bench_partial_clocks.py --runs 5               # a smoke run

Two events, one noise realisation per seed:

- ``partial``: the simulated five-network fireball with no clock right
  (``tests/test_partial_clocks.py``: four cameras 0.05-2 s off, FRIPON's camera cut to the
  last 15 % of the flight and 9.5 s behind);
- ``hard``: :mod:`kiseki.simulation_hard` (a fragmenting body from 17 to 4 km/s, every clock
  off and one 7.3 s behind seeing the last 18 %, Student-t jitter and random-walk timing
  trends, a clock rate, anisotropic noise, a 0.2 deg pointing error, dropped and irregular
  frames, and a camera with a wrong station whose tags run past the end); the truth of a
  clock is the camera's mean timing error.

Each realisation is estimated as ``kiseki estimate`` would (no flags) or, with
``--search``, run through the clock search alone (:func:`~kiseki.estimation.clocks.synchronise`,
a few seconds a run). Printed per camera: how often its offset was found, how often it lies
within 3 sigma of the truth (relative to the reference camera), the median error and sigma,
the worst error in sigmas; and (estimated) how often every camera that should be kept kept
points, the camera to be rejected kept none, and no product row lay beyond the last accepted
point.
"""

from __future__ import annotations

import argparse
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np
from bench_filter import machine

from kiseki.estimation.clocks import synchronise
from kiseki.estimation.model import GATED
from kiseki.estimation.solve import solve_series
from kiseki.io.formats import read_measurement_files
from kiseki.products.estimate import clock_offsets, product_rows
from kiseki.simulation_fireball import write_five_network_event
from kiseki.simulation_hard import (
    PARTIAL_OFFSETS,
    REJECTED,
    partial_view_event,
    simulate_hard_event,
)


def _read(ev, folder: Path):
    """The event's files as written, read back (their faults warn: named by their tests)."""
    paths = write_five_network_event(ev, folder)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return read_measurement_files(paths)


def _partial(folder: Path, seed: int):
    return (_read(partial_view_event(seed), folder), PARTIAL_OFFSETS,
            dict.fromkeys(PARTIAL_OFFSETS, 0.0), ())


def _hard(folder: Path, seed: int):
    ev = simulate_hard_event(seed)
    return (_read(ev, folder), ev.mean_timing_error_s(),
            {c.camera_id: c.rate for c in ev.cameras}, (REJECTED,))


EVENTS = {"partial": _partial, "hard": _hard}


def _offsets(series, search_only: bool):
    """``({camera: (offset_s, sigma_s, rate, rate_sigma, pointing_offset_s,
    pointing_sigma_s) or None}, reference, estimate or None)``; the rates (s/s) and the
    offset with its sigma fitted beside a pointing error along the track (an uncalibrated
    camera's) are the search's (NaN when estimated)."""
    if search_only:
        _, _, _, s = synchronise(series)
        return ({c: (float(o), float(g), float(r), float(rg), float(po), float(pg))
                 if np.isfinite(o) else None
                 for c, o, g, r, rg, po, pg in zip(
                     s.sensors, s.offset_s, s.sigma_s, s.rate, s.rate_sigma,
                     s.pointing_offset_s, s.pointing_sigma_s, strict=True)},
                s.reference, None)
    est = solve_series(series)
    c = clock_offsets(est)
    out = {k: (v["offset_s"], v["sigma_s"], np.nan, np.nan, np.nan, np.nan)
           if isinstance(v, dict) and v.get("determined", True) and v.get("sigma_s")
           is not None else None
           for k, v in c.items() if k not in ("reference", "reference_chosen_by")}
    return out, c["reference"], est


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=100)
    ap.add_argument("--event", choices=sorted(EVENTS), default="partial")
    ap.add_argument("--search", action="store_true", help="the clock search alone")
    ap.add_argument("--first-seed", type=int, default=1,
                    help="seeds run from this one (to add realisations to a run)")
    a = ap.parse_args()
    print(machine())
    stats: dict[str, dict] = {}
    all_kept = rejected_ok = rows_ok = failed = 0
    t0 = time.perf_counter()
    for seed in range(a.first_seed, a.first_seed + a.runs):
        with tempfile.TemporaryDirectory() as tmp, warnings.catch_warnings():
            warnings.simplefilter("ignore")
            series, truth, rates, to_reject = EVENTS[a.event](Path(tmp), seed)
            try:
                found, ref, est = _offsets(series, a.search)
            except Exception as exc:  # noqa: BLE001 - a failed run is a figure too
                failed += 1
                print(f"  seed {seed}: {type(exc).__name__}: {str(exc)[:160]}")
                continue
        line = []
        for cam in truth:
            st = stats.setdefault(cam, {"found": 0, "inside": 0, "err": [], "sig": [],
                                        "z": [], "rate": [], "rate_z": [],
                                        "point_sig": [], "point_err": [],
                                        "point_in": 0})
            got = found.get(cam)
            if cam == ref:
                st["found"] += 1
                st["inside"] += 1
                continue
            if got is None or not got[1]:
                continue
            err = got[0] - (truth[cam] - truth[ref])
            st["found"] += 1
            st["err"].append(abs(err))
            st["sig"].append(got[1])
            st["z"].append(abs(err) / got[1])
            st["inside"] += abs(err) <= 3.0 * got[1]
            if np.isfinite(got[5]):  # fitted beside a pointing error along the track
                freed = got[4] - (truth[cam] - truth[ref])
                st["point_sig"].append(got[5])
                st["point_err"].append(abs(freed))
                st["point_in"] += abs(freed) <= 3.0 * got[5]
            line.append(f"{cam} {1e3 * err:+.1f}+-{1e3 * got[1]:.1f} ms")
            if np.isfinite(got[2]):
                rate_err = got[2] - (rates[cam] - rates[ref])
                st["rate"].append(rate_err)
                st["rate_z"].append(abs(rate_err) / got[3])
        print(f"  seed {seed} (ref {ref}): {', '.join(line)}", flush=True)
        if est is not None:
            obs, status = est.observations, est.result.status
            kept = {s.id: bool(np.any(obs.valid[:, j] & (status[:, j] != GATED)))
                    for j, s in enumerate(obs.sensors)}
            all_kept += all(v for k, v in kept.items() if k not in to_reject)
            rejected_ok += not any(kept.get(k, False) for k in to_reject)
            accepted = obs.valid & (status != GATED)
            last = obs.t_s[np.flatnonzero(accepted.any(axis=1))[-1]]
            rows_ok += bool(obs.t_s[product_rows(est)[-1]] <= last)
    n = a.runs - failed
    print(f"{a.event} event, {'clock search alone' if a.search else 'estimated'}: "
          f"{a.runs} realisations ({failed} failed) in {time.perf_counter() - t0:.0f} s")
    for cam, st in stats.items():
        if not st["err"]:
            print(f"  {cam:10s} offset found in {st['found']}/{n} runs")
            continue
        print(f"  {cam:10s} found {st['found']}/{n}, within 3 sigma of the truth in "
              f"{st['inside']}/{n} ({100 * st['inside'] / max(n, 1):.0f} %); median error "
              f"{1e3 * np.median(st['err']):.1f} ms, median sigma "
              f"{1e3 * np.median(st['sig']):.1f} ms, worst {max(st['z']):.1f} sigma")
    if not a.search:
        print(f"  every camera to be kept kept points in {all_kept}/{n}; the camera(s) to "
              f"be rejected kept none in {rejected_ok}/{n}; no product row beyond the last "
              f"accepted point in {rows_ok}/{n}")
        return
    print("  fitted beside a pointing error along the track (uncalibrated cameras' "
          "pointing_offset_s, reported and not applied):")
    for cam, st in stats.items():
        if st["point_sig"]:
            print(f"  {cam:10s} within 3 sigma in {st['point_in']}/{len(st['point_sig'])}; "
                  f"median error {1e3 * np.median(st['point_err']):.1f} ms, median sigma "
                  f"{1e3 * np.median(st['point_sig']):.1f} ms")
    print("  clock rates (the search's, against the reference's; truth as simulated):")
    for cam, st in stats.items():
        if st["rate"]:
            r = np.array(st["rate"])
            print(f"  {cam:10s} rate error mean {1e3 * r.mean():+.2f} ms/s, scatter "
                  f"{1e3 * r.std():.2f} ms/s; within 3 sigma in "
                  f"{np.count_nonzero(np.array(st['rate_z']) <= 3)}/{r.size}")


if __name__ == "__main__":
    main()
