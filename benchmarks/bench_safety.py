"""Safety figures of issue 10, measured with real processes.

1. SIGKILL during each of N runs of ``kiseki estimate`` into a folder that holds older
   products (half at a random moment, half while the products are being written):
   afterwards the folder must be exactly the old products or exactly the complete new ones.
2. Every hostile case of ``tests/hostile_inputs.py`` (the issue's list and the seeded
   mutations) as a process: exit code, whether a traceback was printed, wall time.
3. The constants the refusals rest on: the RK4 step with its transition matrix
   (``kiseki.time_sanity.RK4_STM_STEP_S``), a batched step per run
   (``kiseki.simulation.workload``) and the memory a reader needs per byte
   (``kiseki.io.guard.READ_BYTES_PER_BYTE``).

Run: ``python benchmarks/bench_safety.py [--kills 20] [--seed 0] [--skip-cases]``.
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
import tracemalloc
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "tests"))

from hostile_inputs import CATALOGUE, FUZZ  # noqa: E402

from kiseki.io.staging import MARKER  # noqa: E402
from kiseki.io.trajectory_csv import read_trajectory_csv  # noqa: E402

KISEKI = [sys.executable, "-m", "kiseki.cli"]
#: The issue's bound on each hostile case (s).
CASE_LIMIT_S = 10.0


def kiseki(args, timeout=None) -> subprocess.CompletedProcess:
    return subprocess.run([*KISEKI, *map(str, args)], capture_output=True, text=True,
                          timeout=timeout)


def estimate_args(sim: Path, out: Path, estimator: str) -> list[str]:
    return ["estimate", "--sensors", sim / "sensors.toml", "--initial", sim / "initial.toml",
            "--vehicle", sim / "vehicle.toml", "--estimator", estimator, "--out", out,
            sim / "measurements.tdm"]


def folder_state(out: Path, old_files: set[str], new_files: set[str]) -> str:
    """``"old"``, ``"new"`` or a description of what is wrong."""
    if not out.is_dir():
        return "missing"
    names = {p.name for p in out.iterdir()}
    if "summary.json" not in names:
        return f"no summary.json among {sorted(names)}"
    summary = json.loads((out / "summary.json").read_text())
    kind = "old" if summary["estimator"] == "ekf" else "new"
    expected = old_files if kind == "old" else new_files
    if names != expected:
        return f"{kind} with files {sorted(names ^ expected)} differing"
    read_trajectory_csv(out / "trajectory.csv")  # rows and SHA-256 against summary.json
    if not (out / MARKER).is_file() or summary["status"] != "complete":
        return f"{kind} without its marker or status"
    return kind


def _wait_for_writing(parent: Path, name: str, proc: subprocess.Popen, limit_s: float) -> bool:
    """Wait until the run's temporary folder holds a product file (the run is writing)."""
    t0 = time.perf_counter()
    while time.perf_counter() - t0 < limit_s and proc.poll() is None:
        for tmp in parent.glob(f".{name}.kiseki-*"):
            try:
                if any(tmp.iterdir()):
                    return True
            except FileNotFoundError:
                pass
        time.sleep(0.001)
    return False


def kills(work: Path, n: int, rng: np.random.Generator) -> None:
    """Half the kills at a uniformly random moment of the run, half while it writes (the
    first product file has appeared in its temporary folder; then 0 to 50 ms later)."""
    sim = work / "sim"
    assert kiseki(["simulate", "hayabusa", "--out", sim]).returncode == 0
    out = work / "est"
    ref_new = work / "ref-new"
    t0 = time.perf_counter()
    assert kiseki(estimate_args(sim, ref_new, "iterated_smoother")).returncode == 0
    full_s = time.perf_counter() - t0
    new_files = {p.name for p in ref_new.iterdir()}
    counts: dict[str, int] = {}
    for k in range(n):
        if out.exists():
            subprocess.run(["rm", "-rf", str(out)], check=True)
        assert kiseki(estimate_args(sim, out, "ekf")).returncode == 0
        old_files = {p.name for p in out.iterdir()}
        proc = subprocess.Popen([*KISEKI, *map(str, estimate_args(sim, out,
                                                                  "iterated_smoother"))],
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        t_start = time.perf_counter()
        if k % 2:
            mode = "while writing"
            if _wait_for_writing(work, out.name, proc, 5 * full_s):
                time.sleep(float(rng.uniform(0.0, 0.05)))
            else:
                mode = "(writing not seen)"
        else:
            mode = "at random"
            time.sleep(float(rng.uniform(0.0, 1.1 * full_s)))
        at = time.perf_counter() - t_start
        proc.send_signal(signal.SIGKILL)
        proc.wait()
        state = folder_state(out, old_files, new_files)
        counts[state] = counts.get(state, 0) + 1
        print(f"  kill {k + 1:2d} {mode:18s} at {at:6.3f} s: {state}")
    print(f"SIGKILL during {n} runs (a full run takes {full_s:.2f} s): "
          + ", ".join(f"{v} {s}" for s, v in sorted(counts.items())))
    bad = {s: v for s, v in counts.items() if s not in ("old", "new")}
    print("  every folder old or complete new" if not bad else f"  FAILURES: {bad}")


def cases(work: Path) -> None:
    sim, est = work / "sim", work / "est-ref"
    assert kiseki(["simulate", "hayabusa", "--out", sim]).returncode == 0
    assert kiseki(["estimate", "--sensors", sim / "sensors.toml", "--initial",
                   sim / "initial.toml", "--vehicle", sim / "vehicle.toml", "--no-plots",
                   "--out", est, sim / "measurements.tdm"]).returncode == 0
    rows, slow, tracebacks, codes = [], 0, 0, {}
    for i, (name, build) in enumerate({**CATALOGUE, **FUZZ}.items()):
        case = work / f"case{i}"
        case.mkdir()
        argv = build(sim, est, case)
        t0 = time.perf_counter()
        try:
            p = kiseki(argv, timeout=60)
            code, err = p.returncode, p.stderr
        except subprocess.TimeoutExpired:
            code, err = "hang", ""
        dt = time.perf_counter() - t0
        tb = "Traceback" in err
        tracebacks += tb
        slow += dt > CASE_LIMIT_S
        codes[code] = codes.get(code, 0) + 1
        last = err.strip().splitlines()[-1] if err.strip() else ""
        rows.append((name, code, dt, tb, last))
        print(f"  {name:36s} exit {code!s:4s} {dt:5.2f} s {'TRACEBACK ' if tb else ''}"
              f"{last[:110]}")
    print(f"{len(rows)} hostile cases: exit codes {codes}, {tracebacks} traceback(s), "
          f"{slow} over {CASE_LIMIT_S:g} s, slowest {max(r[2] for r in rows):.2f} s "
          "(process start included)")


def constants(work: Path) -> None:
    import kiseki as k
    from kiseki.io.formats import read_measurement_files
    from kiseki.propagate import propagate, propagate_stm
    from kiseki.simulation.simulate import nominal_dynamics

    sc = k.load_scenario("hayabusa")
    earth = sc.earth()
    dyn = nominal_dynamics(sc, earth)
    x0 = sc.entry.state_gcrs(earth)
    n = 200
    t = time.perf_counter()
    propagate_stm(dyn, x0, n * 0.01, 0.01)
    print(f"RK4 step with transition matrix, one state: {(time.perf_counter() - t) / n * 1e6:.0f}"
          " us")
    x = np.broadcast_to(x0, (100, 6)).copy()
    t = time.perf_counter()
    propagate(dyn, x, n * 0.01, 0.01)
    per_run = (time.perf_counter() - t) / n / 100
    print(f"RK4 step on a batch of 100 runs: {per_run * 1e6:.2f} us per run")
    pairs = 25_000
    base = datetime.datetime(2010, 6, 13, 13, 51, 39)
    lines = ["CCSDS_TDM_VERS = 2.0", "CREATION_DATE = 2026-01-01T00:00:00", "ORIGINATOR = X",
             "META_START", "TIME_SYSTEM = UTC", "PARTICIPANT_1 = COOBER_PEDY",
             "ANGLE_TYPE = RADEC", "REFERENCE_FRAME = ICRF", "META_STOP", "DATA_START"]
    for i in range(pairs):
        e = (base + datetime.timedelta(microseconds=2000 * i)).strftime("%Y-%m-%dT%H:%M:%S.%f")
        lines += [f"ANGLE_1 = {e} 156.3102451532", f"ANGLE_2 = {e} -28.8006907721"]
    path = work / "big.tdm"
    path.write_text("\n".join([*lines, "DATA_STOP", ""]))
    size = os.path.getsize(path)
    tracemalloc.start()
    read_measurement_files([path])
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    print(f"reading a TDM of {pairs} angle pairs ({size / 1e6:.1f} MB): peak "
          f"{peak / size:.1f} bytes of memory per byte")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--kills", type=int, default=20)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--skip-cases", action="store_true")
    ap.add_argument("--skip-constants", action="store_true")
    a = ap.parse_args()
    with tempfile.TemporaryDirectory() as d:
        work = Path(d)
        (work / "k").mkdir()
        kills(work / "k", a.kills, np.random.default_rng(a.seed))
        if not a.skip_cases:
            (work / "c").mkdir()
            cases(work / "c")
        if not a.skip_constants:
            constants(work)


if __name__ == "__main__":
    main()
