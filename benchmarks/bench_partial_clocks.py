"""Clock offsets from partial views over many noise realisations (issue 20's figure).

    python benchmarks/bench_partial_clocks.py               # 100 realisations, ~3 minutes
    python benchmarks/bench_partial_clocks.py --runs 5      # a smoke run

The simulated five-network fireball with no clock right (``tests/test_partial_clocks.py``:
four cameras 0.05-2 s off, FRIPON's camera cut to the last 15 % of the flight and 9.5 s
behind), one noise realisation per seed, each estimated as ``kiseki estimate`` would (no
flags). Printed: per camera, how often the estimated offset (relative to the reference
camera) lies within 3 sigma of the truth, and how often every camera kept points.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np
from bench_filter import machine

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from test_partial_clocks import OFFSETS, _partial_event  # noqa: E402

from kiseki.estimation.model import GATED  # noqa: E402
from kiseki.estimation.solve import solve_series  # noqa: E402
from kiseki.products.estimate import clock_offsets  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=100)
    a = ap.parse_args()
    print(machine())
    inside = {k: 0 for k in OFFSETS}
    all_kept = failed = 0
    worst = {k: 0.0 for k in OFFSETS}
    t0 = time.perf_counter()
    for seed in range(1, a.runs + 1):
        with tempfile.TemporaryDirectory() as tmp, warnings.catch_warnings():
            warnings.simplefilter("ignore")
            try:
                est = solve_series(_partial_event(Path(tmp), seed=seed))
            except Exception as exc:  # noqa: BLE001 - a failed run is a figure too
                failed += 1
                print(f"  seed {seed}: {type(exc).__name__}: {str(exc)[:120]}")
                continue
        offsets = clock_offsets(est)
        ref = est.clock_search.reference
        for cam, truth in OFFSETS.items():
            c = offsets.get(cam)
            if cam == ref:
                inside[cam] += 1
                continue
            if not isinstance(c, dict) or not c.get("sigma_s"):
                continue
            z = abs(c["offset_s"] - (truth - OFFSETS[ref])) / c["sigma_s"]
            worst[cam] = max(worst[cam], z)
            inside[cam] += z <= 3.0
        status = est.result.status
        kept = [np.any(est.observations.valid[:, j] & (status[:, j] != GATED))
                for j in range(len(est.observations.sensors))]
        all_kept += all(kept)
    n = a.runs - failed
    print(f"{a.runs} realisations ({failed} failed) in {time.perf_counter() - t0:.0f} s")
    for cam in OFFSETS:
        print(f"  {cam:10s} offset within 3 sigma of the truth in {inside[cam]}/{n} runs "
              f"({100 * inside[cam] / max(n, 1):.0f} %), worst {worst[cam]:.1f} sigma")
    print(f"  every camera kept points in {all_kept}/{n}")


if __name__ == "__main__":
    main()
