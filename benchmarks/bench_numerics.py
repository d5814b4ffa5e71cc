"""What the covariance safeguards cost: this tree against another kiseki tree, paired runs.

    python benchmarks/bench_numerics.py --baseline OTHER/src          # 7 pairs
    python benchmarks/bench_numerics.py --baseline OTHER/src --pairs 3

``OTHER/src`` is the ``src`` folder of another checkout (``git worktree add`` or
``git archive REF src | tar -x -C DIR``), typically the commit before the change. Each case
is timed in a fresh interpreter per tree, the two trees alternating (A B A B ...) so that
the load of a shared machine falls on both alike. Timed is the process's CPU time (on a
loaded machine, wall time mostly measures the other jobs; both are printed), one BLAS
thread. Printed are each tree's median, the median of the per-pair ratios (this tree over
the baseline) and their spread (min to max). Cases:

1. ``run_ekf``: one EKF (density-scale state, gate on) over the Hayabusa 3-site 20 Hz run
   (``bench_filter.py``'s single-filter figure).
2. ``rts_smooth`` on that pass.
3. ``iterated_smooth`` on the same case (the default estimator of ``kiseki estimate``).
4. ``estimate`` of DN141125_01 (three DFN cameras, start from the data, ``log_beta``
   estimated, the tracker then the iterated smoother), the README example.
5. ``study``: 10 Monte Carlo runs of Hayabusa at 20 Hz, 3 sites, EKF, RTS and iterated
   smoother in one batch (the batched arrays, ``(10, 1116, 7, 7)``).

Each interpreter takes the median of ``--repeats`` timings after one warm-up.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

#: The timed code, run in a child interpreter; prints the median seconds.
CHILD = r"""
import statistics, sys, time
from pathlib import Path
import numpy as np
case, repeats = sys.argv[1], int(sys.argv[2])
if case == "study":
    from kiseki.io.scenario import load_scenario
    from kiseki.simulation.study import run_study
    sc = load_scenario("hayabusa")
    def work():
        run_study(sc, runs=10, rates_hz=[20.0], site_counts=[3],
                  estimators=["ekf", "smoother", "iterated_smoother"])
elif case == "estimate":
    import kiseki
    files = sorted(Path(sys.argv[3]).glob("*.ecsv"))
    series = kiseki.read_measurements(files)
    def work():
        kiseki.estimate(series)
else:
    from kiseki.estimation.ekf import run_ekf
    from kiseki.estimation.smoother import iterated_smooth, rts_smooth
    from kiseki.io.scenario import load_scenario
    from kiseki.simulation.simulate import simulate_case
    c = simulate_case(load_scenario("hayabusa"), 20.0, np.arange(1), rate_index=1,
                      single=True)
    model, obs, start = c.model, c.observations, c.initial
    first = run_ekf(model, obs, start)
    work = {"run_ekf": lambda: run_ekf(model, obs, start),
            "rts_smooth": lambda: rts_smooth(first),
            "iterated_smooth": lambda: iterated_smooth(model, obs, start, first)}[case]
work()
cpu, wall = [], []
for _ in range(repeats):
    t, w = time.process_time(), time.perf_counter()
    work()
    cpu.append(time.process_time() - t)
    wall.append(time.perf_counter() - w)
print(statistics.median(cpu), statistics.median(wall))
"""

CASES = {"run_ekf": 5, "rts_smooth": 15, "iterated_smooth": 3, "estimate": 3, "study": 1}


def timed(src: Path, case: str, repeats: int) -> tuple[float, float]:
    """Median CPU and wall seconds of ``case`` with ``src`` first on the path, in a fresh
    interpreter."""
    env = dict(os.environ, PYTHONPATH=str(src), OPENBLAS_NUM_THREADS="1",
               OMP_NUM_THREADS="1", MKL_NUM_THREADS="1")
    data = ROOT / "tests" / "data" / "dfn-DN141125_01" / "observations"
    out = subprocess.run([sys.executable, "-W", "ignore", "-c", CHILD, case, str(repeats),
                          str(data)], env=env, check=True, capture_output=True, text=True)
    cpu, wall = out.stdout.split()[-2:]
    return float(cpu), float(wall)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--baseline", required=True, type=Path, help="the other tree's src/")
    ap.add_argument("--pairs", type=int, default=7)
    ap.add_argument("--cases", nargs="+", default=list(CASES), choices=list(CASES))
    args = ap.parse_args()
    here = ROOT / "src"
    print(f"this tree {here}, baseline {args.baseline}, {args.pairs} pairs, load average "
          "{:.1f} {:.1f} {:.1f}".format(*os.getloadavg()))
    for case in args.cases:
        a, b = [], []
        for i in range(args.pairs):
            order = (here, args.baseline) if i % 2 == 0 else (args.baseline, here)
            for src in order:
                (a if src == here else b).append(timed(src, case, CASES[case]))
        for j, what in ((0, "cpu"), (1, "wall")):
            ratios = sorted(x[j] / y[j] for x, y in zip(a, b, strict=True))
            print(f"{case:16s} {what:4s} this {statistics.median(x[j] for x in a) * 1e3:8.1f} ms"
                  f"   baseline {statistics.median(y[j] for y in b) * 1e3:8.1f} ms   ratio "
                  f"median {statistics.median(ratios):.3f} (pairs {ratios[0]:.3f} to "
                  f"{ratios[-1]:.3f})")

if __name__ == "__main__":
    main()
