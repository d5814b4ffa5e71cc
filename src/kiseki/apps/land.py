"""``kiseki land``: read the start, the wind and the body -> predict -> write, nothing else.

The start is an estimate folder, an OEM with covariance or a DFN darkflight ``.cfg``
(:mod:`kiseki.io.landing_inputs`); the wind a DFN profile CSV or a NetCDF weather-model file
(:mod:`kiseki.io.wind_profile`, :mod:`kiseki.io.weather_model`), or none (US76, still
air); the body a meteorite (``--mass-kg``, ``--density-kg-m3``, ``--shape``) or the capsule
of a scenario (``--capsule hayabusa``). ``kiseki estimate --land`` calls
:func:`land_estimate` on the estimate's final state.
"""

from __future__ import annotations

import time
from pathlib import Path

from kiseki.apps.options import landing_flag, landing_options
from kiseki.descent.landing import (
    LandingSetup,
    landing_setup,
    predict_from_start,
    predict_from_state,
    start_from_state,
)
from kiseki.descent.options import LandingOptions
from kiseki.descent.predict import LandingPrediction
from kiseki.errors import InputError
from kiseki.io.landing_inputs import check_wind_file, read_landing_source, read_wind
from kiseki.io.landing_products import write_landing
from kiseki.io.scenario import load_scenario
from kiseki.io.staging import staged_folder
from kiseki.io.summary import run_header
from kiseki.products.estimate import final_state
from kiseki.vehicle import Vehicle


def check_landing_args(args) -> tuple[LandingOptions, Vehicle | None]:
    """The landing options, checked before anything is read or computed: ranges, the wind
    file, the ``--capsule`` scenario (its vehicle, else None)."""
    options = landing_options(args)
    if options.wind is not None:
        check_wind_file(options.wind, landing_flag("wind"))
    vehicle = None
    if options.capsule is not None:
        try:
            vehicle = load_scenario(options.capsule).vehicle
        except InputError as exc:
            raise InputError(exc.message, source=exc.source or options.capsule,
                             line=exc.line, field=exc.field or "--capsule") from None
    return options, vehicle


def setup_for(options: LandingOptions, start, vehicle: Vehicle | None) -> LandingSetup:
    """The landing setup of the options at ``start`` (the wind file read there)."""
    return landing_setup(options, start, read_wind(options.wind, start, landing_flag("wind")),
                         vehicle, landing_flag)


def report(p: LandingPrediction, written, out, seconds: float) -> None:
    a, b, az = p.ellipse_axes_m(3)
    print(f"predicted landing {p.point_lat_deg:.5f}, {p.point_lon_deg:.5f} at "
          f"{p.impact_epoch.utc.isot[:19]} UTC ({p.impact_t_s / 60:.1f} min of descent); "
          f"3-sigma ellipse {a / 1e3:.2f} x {b / 1e3:.2f} km (semi-axes), azimuth {az:.0f} "
          f"deg; {p.method}, {p.samples} samples; {seconds:.2f} s; wrote {len(written)} "
          f"files to {out}/")
    print(f"atmosphere: {p.atmosphere}")


def run(args) -> int:
    """The command."""
    t0 = time.perf_counter()
    options, vehicle = check_landing_args(args)
    src = read_landing_source(args.source)
    setup = setup_for(options, src.start, vehicle)
    p = predict_from_start(src.start, setup, src.source)
    command = getattr(args, "command_line", None)
    # Written beside --out and swapped in whole, as every other command's products.
    with staged_folder(args.out, command, getattr(args, "force", False)) as folder:
        written = write_landing(p, folder, object_name=src.object_name, source=src.source,
                                body=setup.body, stations=src.stations,
                                plots=not args.no_plots, header=run_header(command))
    report(p, written, args.out, time.perf_counter() - t0)
    return 0


def land_estimate(est, args, out, shown=None, checked=None) -> list[Path]:
    """``kiseki estimate --land``: the landing of an estimate's final state, into ``out``
    (the staged folder); the report names ``shown``, where the files will be once the
    estimate's folder is swapped into place (default ``out``). ``checked``: what
    :func:`check_landing_args` gave before the estimate ran (else it runs here)."""
    t0 = time.perf_counter()
    options, vehicle = check_landing_args(args) if checked is None else checked
    if vehicle is None and args.vehicle is not None:
        vehicle = est.vehicle  # the estimate's vehicle is the capsule
    state = final_state(est)  # the last product row: the last accepted data
    earth = est.observations.earth
    description = f"final state of the {est.estimator} estimate"
    setup = setup_for(options, start_from_state(state, earth, description), vehicle)
    p = predict_from_state(state, earth, setup, description)
    stations = [s for s in est.observations.sensors if s.track is None]
    written = write_landing(p, out, object_name=est.vehicle.name, source="kiseki estimate",
                            body=setup.body, stations=stations, plots=not args.no_plots,
                            header=run_header(getattr(args, "command_line", None)))
    report(p, written, out if shown is None else shown, time.perf_counter() - t0)
    return written
