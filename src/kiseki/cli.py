"""The ``kiseki`` command: ``study``, ``simulate`` and ``estimate``.

Bad input prints one line naming the file and field and exits with code 2 (no traceback).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from kiseki.errors import InputError

EXIT_INPUT = 2


def _progress_factory():
    """A tqdm bar per configuration when tqdm is installed and stderr is a terminal."""
    try:
        from tqdm import tqdm
    except ImportError:
        return None

    def factory(description: str, total: int):
        bar = tqdm(total=total, desc=description, unit="epoch", leave=False, disable=None)

        def update(k: int, n: int) -> None:
            bar.update(k - bar.n)
            if k == n:
                bar.close()

        return update

    return factory


def _cmd_study(args) -> int:
    from kiseki.report import write_study
    from kiseki.scenario import load_scenario
    from kiseki.study import run_study

    scenario = load_scenario(args.scenario)
    if args.density_perturbation is not None:
        import dataclasses

        if not args.density_perturbation >= 0:
            raise InputError("must be >= 0", field="--density-perturbation")
        scenario = dataclasses.replace(scenario, perturbation=dataclasses.replace(
            scenario.perturbation, sigma_per_sqrt_km=args.density_perturbation))
    out = Path(args.out or f"{scenario.name}-study")
    print(f"kiseki study {scenario.name}: {args.runs or scenario.runs} runs per configuration",
          file=sys.stderr)
    result = run_study(scenario, runs=args.runs, rates_hz=args.rates, site_counts=args.sites,
                       estimators=args.estimators, progress_factory=_progress_factory(),
                       chunk_runs=args.chunk_runs, scheduler=args.scheduler)
    written = write_study(result, out, plots=not args.no_plots)
    for c in result.configurations:
        for e in c.estimators.values():
            s = e.summary()["final_window"]
            r = e.bound_ratio(c.bound)
            rej = f", rejected {int(e.rejected.sum())}" if e.status is not None else ""
            form = "+".join(c.formulation) or "r,v"
            print(f"{c.sites} site(s) {c.rate_hz:>4g} Hz {form:>17} {e.name:>12}: last "
                  f"{s['seconds']:.0f} s RMS position max {s['max_rms_position_m']:8.1f} m, "
                  f"RMS velocity mean "
                  f"{s['mean_rms_velocity_m_s']:6.2f} max {s['max_rms_velocity_m_s']:6.2f} m/s, "
                  f"RMSE/bound {r['position_final_window']:.2f} (pos) "
                  f"{r['velocity_final_window']:.2f} (vel), NEES in band "
                  f"{100 * float(e.nees_in_band.mean()):5.1f} % of epochs{rej}")
    print(f"wall time {result.wall_time_s:.1f} s; wrote {len(written)} files to {out}/")
    return 0


def _cmd_simulate(args) -> int:
    from kiseki.scenario import load_scenario
    from kiseki.simulate import write_simulation

    scenario = load_scenario(args.scenario)
    written = write_simulation(scenario, args.out, run=args.run, rate_hz=args.rate,
                               sites=args.sites)
    print(f"wrote {', '.join(p.name for p in written)} to {args.out}/")
    return 0


def _cmd_estimate(args) -> int:
    from kiseki.estimation.model import FilterConfig
    from kiseki.estimation.parameters import ParameterRegistry
    from kiseki.io.inputs import read_initial, read_sensors, read_vehicle
    from kiseki.pipeline import estimate, write_estimate

    t0 = time.perf_counter()
    sensors = read_sensors(args.sensors) if args.sensors else ()
    initial = read_initial(args.initial) if args.initial else None
    vehicle = read_vehicle(args.vehicle) if args.vehicle else None
    choice = args.estimate or ("log_density_scale" if vehicle is not None else "log_beta")
    names = [] if choice == "none" else [choice]
    config = FilterConfig(parameters=ParameterRegistry.of(*names),
                          gate_probability=args.gate_probability)
    solutions = {}
    if args.solution:  # read first: a bad solution file must not cost a whole run
        from kiseki.compare import read_dfn_solution

        solutions = {Path(s).name: read_dfn_solution(s) for s in args.solution}
    est = estimate(sensors, initial, vehicle, args.measurements, config,
                   smooth=not args.no_smoother, refracted=args.refracted,
                   clock_offsets=args.clock_offsets)
    written = write_estimate(est, args.out, plots=not args.no_plots)
    if solutions:
        import json

        from kiseki.compare import compare_with_solution

        path = Path(args.out) / "summary.json"
        summary = json.loads(path.read_text())
        summary["solutions"] = {name: compare_with_solution(est, sol)
                                for name, sol in solutions.items()}
        path.write_text(json.dumps(summary, indent=1) + "\n")
        for name, c in summary["solutions"].items():
            line = f"against {name}: RMS position difference " \
                   f"{c.get('rms_position_difference_m', float('nan')):.0f} m"
            if "speed_difference_first_m_s" in c:
                line += (f", speed at first common epoch {c['speed_difference_first_m_s']:+.0f}"
                         f" m/s, radiant {c['radiant_difference_deg']:.3f} deg")
            print(line)
    res = est.result
    rejected = int((res.status == 2).sum())
    print(f"{est.observations.count} measurements from {len(est.observations.sensors)} "
          f"sensor(s) at {res.t_s.size} epochs, {rejected} rejected; "
          f"{time.perf_counter() - t0:.2f} s; wrote {len(written)} files to {args.out}/")
    if rejected > 0.5 * est.observations.count:
        print(f"kiseki: error: {rejected} of {est.observations.count} measurements were "
              "rejected by the innovation gate, so the estimate cannot be trusted; check the "
              "initial state, the stations and the clocks (the products are written for "
              "inspection)", file=sys.stderr)
        return EXIT_INPUT
    return 0


def _cmd_compare(args) -> int:
    import csv
    import json

    from kiseki.compare import compare
    from kiseki.io.reference import read_reference

    est_path = Path(args.estimate)
    for path, field in ((est_path, "estimate"), (Path(args.reference), "--reference")):
        if not path.is_file():
            raise InputError("file not found", source=path, field=field)
    reference = read_reference(args.reference, args.body)
    cov = None
    if "CCSDS_OEM_VERS" in est_path.read_text(encoding="utf-8", errors="replace")[:200]:
        from kiseki.io.oem import read_oem

        seg = read_oem(est_path)[0]
        epochs, states = seg.epochs, seg.states
        if seg.covariances is not None and len(seg.covariances) == len(epochs):
            cov = seg.covariances
    else:
        from kiseki.io.trajectory_csv import read_trajectory_csv

        epochs, states, _ = read_trajectory_csv(est_path)
    cmp = compare(epochs, states, reference, cov)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    utc = epochs.utc
    utc.precision = 6
    with open(out / "comparison.csv", "w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(["epoch_utc", "dx_m", "dy_m", "dz_m", "dvx_m_s", "dvy_m_s", "dvz_m_s",
                    "radial_m", "along_m", "cross_m", "radial_m_s", "along_m_s", "cross_m_s"])
        for k in range(len(epochs)):
            w.writerow([utc.isot[k]] + [f"{v:.4f}" for v in np.concatenate([
                cmp.dr_gcrs_m[k], cmp.dv_gcrs_m_s[k], cmp.dr_rsw_m[k], cmp.dv_rsw_m_s[k]])])
    summary = cmp.summary()
    (out / "comparison.json").write_text(json.dumps(summary, indent=1) + "\n")
    from kiseki.report import plotting_available

    if plotting_available() and not args.no_plots:
        from kiseki.plots import reference_comparison

        reference_comparison(cmp, out)
    print(f"{summary['epochs']} epochs: RMS position difference "
          f"{summary['rms_position_m']:.1f} m, RMS velocity difference "
          f"{summary['rms_velocity_m_s']:.2f} m/s; wrote {out}/")
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="kiseki", description=(
        "Trajectory estimation of entry capsules and fireballs from optical angles."))
    sub = p.add_subparsers(dest="command", required=True)

    s = sub.add_parser("study", help="Monte Carlo study of a scenario (default: hayabusa)")
    s.add_argument("scenario", nargs="?", default="hayabusa",
                   help="embedded scenario name or a scenario TOML file")
    s.add_argument("--out", help="output folder (default: SCENARIO-study)")
    s.add_argument("--runs", type=int, help="Monte Carlo runs per configuration")
    s.add_argument("--rates", type=float, nargs="+", help="measurement rates, Hz")
    s.add_argument("--sites", type=int, nargs="+", help="site counts (first N sensors)")
    s.add_argument("--estimators", nargs="+",
                   help="estimators to compare: ekf ukf smoother ukf_smoother "
                        "iterated_smoother batch (default: the scenario's [study] "
                        "estimators, else ekf)")
    s.add_argument("--density-perturbation", type=float, metavar="PER_SQRT_KM",
                   help="override the truth's density random walk (0 switches it off)")
    s.add_argument("--chunk-runs", type=int,
                   help="split the Monte Carlo runs into batches of this many (less peak "
                        "memory; the unit of work sent to a Dask cluster)")
    s.add_argument("--scheduler", help="dask.distributed scheduler address (tcp://host:8786) "
                   "to spread chunks of runs over a cluster (the cluster extra)")
    s.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    s.set_defaults(func=_cmd_study)

    s = sub.add_parser("simulate", help="write one simulated run as estimate input files")
    s.add_argument("scenario", help="embedded scenario name or a scenario TOML file")
    s.add_argument("--out", required=True, help="output folder")
    s.add_argument("--run", type=int, default=0, help="Monte Carlo run index (seeded)")
    s.add_argument("--rate", type=float, help="measurement rate, Hz (default: the first)")
    s.add_argument("--sites", type=int, help="use the first N sensors (default: all)")
    s.set_defaults(func=_cmd_simulate)

    s = sub.add_parser("estimate", help="estimate a trajectory from measurement files")
    s.add_argument("measurements", nargs="+",
                   help="CCSDS TDM (KVN), fireball-network ECSV or JSON-lines files, any mix")
    s.add_argument("--sensors", help="sensors TOML (not needed for ECSV files, which carry "
                                     "their station)")
    s.add_argument("--initial", help="initial state TOML (default: from the data, two or "
                                     "more stations)")
    s.add_argument("--vehicle", help="vehicle TOML (default: a fireball of unknown make, "
                                     "its ballistic parameter estimated)")
    s.add_argument("--out", required=True, help="output folder")
    s.add_argument("--estimate", choices=["log_density_scale", "cd", "log_beta", "none"],
                   help="parameter estimated beside position and velocity (default: "
                        "log_density_scale with a vehicle, log_beta without)")
    s.add_argument("--refracted", action="append", default=[], metavar="FILE",
                   help="this measurement file's Az/El elevations are apparent (refraction "
                        "included): remove it (Bennett 1982). Repeat per file. Default: "
                        "refraction-free, as star-calibrated all-sky positions are")
    s.add_argument("--clock-offsets", action="store_true",
                   help="estimate a constant clock offset for every sensor but the first")
    s.add_argument("--no-smoother", action="store_true",
                   help="write the filtered (real-time) trajectory instead of the smoothed")
    s.add_argument("--solution", nargs="+",
                   help="published solution tables (DFN *_all_timesteps.ecsv) to compare with")
    s.add_argument("--gate-probability", type=float, default=0.9999,
                   help="per-sensor innovation gate probability (1 switches it off)")
    s.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    s.set_defaults(func=_cmd_estimate)

    s = sub.add_parser("compare", help="compare an estimate with a reference trajectory")
    s.add_argument("estimate", help="trajectory.csv or trajectory.oem from kiseki estimate")
    s.add_argument("--reference", required=True,
                   help="reference trajectory: CCSDS OEM, trajectory CSV, or NAIF SPK (.bsp)")
    s.add_argument("--body", type=int, help="NAIF id of the object in an SPK")
    s.add_argument("--out", required=True, help="output folder")
    s.add_argument("--no-plots", action="store_true", help="skip the PNG plot")
    s.set_defaults(func=_cmd_compare)
    return p


def _check_out(out) -> None:
    """The output folder exists or can be made, and is writable; checked before any work."""
    if out is None:
        return
    if str(out).strip() == "":
        raise InputError("must name a folder", field="--out")
    path = Path(out)
    if path.exists() and not path.is_dir():
        raise InputError(f"'{out}' exists and is not a folder", field="--out")
    try:
        path.mkdir(parents=True, exist_ok=True)
        probe = path / ".kiseki-write-test"
        probe.write_text("")
        probe.unlink()
    except OSError as exc:
        raise InputError(f"cannot write to '{out}' ({exc.strerror or exc})",
                         field="--out") from None


def _check_args(args) -> None:
    _check_out(getattr(args, "out", None))
    if getattr(args, "runs", None) is not None and args.runs < 1:
        raise InputError("must be at least 1", field="--runs")
    if getattr(args, "run", None) is not None and args.run < 0:
        raise InputError("must be >= 0", field="--run")
    if getattr(args, "rate", None) is not None and not args.rate > 0:
        raise InputError(f"must be > 0, got {args.rate}", field="--rate")
    for n in np.atleast_1d(getattr(args, "sites", None) or []):
        if n < 1:
            raise InputError(f"must be at least 1, got {n}", field="--sites")
    for r in getattr(args, "rates", None) or []:
        if not r > 0:
            raise InputError(f"rates must be > 0, got {r}", field="--rates")
    if getattr(args, "gate_probability", None) is not None and not (
            0.5 <= args.gate_probability <= 1.0):
        raise InputError("must be between 0.5 and 1", field="--gate-probability")


def _show_warning(message, category, filename, lineno, file=None, line=None):
    """Warnings as one line each, like errors (no source path or code line)."""
    print(f"kiseki: warning: {message}", file=sys.stderr if file is None else file)


def main(argv: list[str] | None = None) -> int:
    import warnings

    args = build_parser().parse_args(argv)
    shown = warnings.showwarning
    warnings.showwarning = _show_warning
    try:
        with warnings.catch_warnings():
            # Library chatter a user cannot act on (far-future ERFA years, poor polyfit
            # conditioning): kiseki checks these itself and says what matters.
            import erfa

            warnings.simplefilter("default")  # shown, once per place, never raised
            warnings.simplefilter("ignore", erfa.ErfaWarning)
            warnings.simplefilter("ignore", np.exceptions.RankWarning)
            _check_args(args)
            return args.func(args)
    except InputError as exc:
        print(f"kiseki: error: {exc}", file=sys.stderr)
        return EXIT_INPUT
    except OSError as exc:  # writing the products: disk full, permissions, a folder in the way
        name = f"{exc.filename}: " if exc.filename else ""
        print(f"kiseki: error: {name}{exc.strerror or exc}", file=sys.stderr)
        return EXIT_INPUT
    except KeyboardInterrupt:
        print("kiseki: interrupted", file=sys.stderr)
        return 130
    finally:
        warnings.showwarning = shown


if __name__ == "__main__":
    sys.exit(main())
