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

import numpy as np

from kiseki.apps.options import (
    WIND_SIGMA_STILL_AIR_M_S,
    WIND_SIGMA_WITH_FILE_M_S,
)
from kiseki.descent.bodies import HAYABUSA_RECOVERY, Meteorite
from kiseki.descent.live import capsule_from_vehicle, check_start_height, start_from_state
from kiseki.descent.predict import LandingPrediction, predict_landing
from kiseki.descent.profile import Profile
from kiseki.descent.start import EndPoint
from kiseki.errors import InputError
from kiseki.estimation.model import GaussianState
from kiseki.frames import enu_basis, itrs_to_geodetic
from kiseki.io.landing_inputs import read_landing_source
from kiseki.io.landing_products import write_landing
from kiseki.io.scenario import load_scenario
from kiseki.io.staging import staged_folder
from kiseki.io.summary import run_header
from kiseki.io.weather_model import is_netcdf, read_netcdf_profile
from kiseki.io.wind_profile import read_dfn_profile

#: Wind 1-sigma per component (m/s) when none is given: with a wind file (the forecast's
#: error) and without one (still air stands in for the unknown wind: an assumption).
#: A start climbing faster than this (m/s) never descends to the recovery trigger.
MAX_CLIMB_M_S = 1.0


def check_landing_args(args) -> None:
    """Option values in range, before any reading."""
    if args.samples < 2:
        raise InputError(f"must be at least 2, got {args.samples}", field="--samples")
    if args.wind_sigma_m_s is not None and not 0.0 <= args.wind_sigma_m_s <= 50.0:
        raise InputError(f"must be within 0..50 m/s, got {args.wind_sigma_m_s}",
                         field="--wind-sigma-m-s")
    if args.mass_kg is not None and not 1e-5 <= args.mass_kg <= 1e5:
        raise InputError(f"{args.mass_kg:g} kg outside 1e-05..100000 kg", field="--mass-kg")
    if args.density_kg_m3 is not None and not 500.0 <= args.density_kg_m3 <= 9000.0:
        raise InputError(f"{args.density_kg_m3:g} kg/m^3 outside 500..9000 (stony 3000-3700,"
                         " iron 7800)", field="--density-kg-m3")
    if args.capsule and args.mass_kg is not None:
        raise InputError("give either --capsule or --mass-kg, not both", field="--capsule")
    for name in ("sigma_ln_mass", "sigma_ln_cd"):
        v = getattr(args, name)
        if not 0.0 <= v <= 3.0:
            raise InputError(f"must be within 0..3, got {v}",
                             field="--" + name.replace("_", "-"))
    if args.ground_m is not None and not -500.0 <= args.ground_m <= 9000.0:
        raise InputError(f"{args.ground_m:g} m outside -500..9000 m", field="--ground-m")


def body_from_args(args, start, vehicle=None):
    """The falling body: ``--capsule``, a meteorite (``--mass-kg`` or the end point's mass),
    or the estimate's vehicle as a capsule."""
    if args.capsule:
        scenario = load_scenario(args.capsule)
        return capsule_from_vehicle(scenario.vehicle,
                                    None if args.no_parachute else HAYABUSA_RECOVERY)
    mass = args.mass_kg if args.mass_kg is not None else getattr(start, "mass_kg", None)
    if mass is not None:
        density = args.density_kg_m3 or getattr(start, "density_kg_m3", None) or 3400.0
        return Meteorite(float(mass), float(density), args.shape,
                         sigma_ln_mass=args.sigma_ln_mass, sigma_ln_cd=args.sigma_ln_cd)
    if vehicle is not None:
        return capsule_from_vehicle(vehicle, None if args.no_parachute else HAYABUSA_RECOVERY)
    raise InputError("the body is unknown: give --mass-kg (a meteorite) or --capsule "
                     "SCENARIO", field="--mass-kg")


def profile_from_args(args, start) -> Profile:
    """The wind profile at the start point and epoch (US76 in still air without a file)."""
    x = start.to_itrs(np.asarray(start.mean, dtype=float))
    lat, lon, _ = itrs_to_geodetic(x[:3])
    if args.wind is None:
        sigma = WIND_SIGMA_STILL_AIR_M_S if args.wind_sigma_m_s is None else args.wind_sigma_m_s
        return Profile.standard().with_wind_sigma(sigma)
    sigma = WIND_SIGMA_WITH_FILE_M_S if args.wind_sigma_m_s is None else args.wind_sigma_m_s
    path = Path(args.wind)
    if not path.is_file():
        raise InputError("file not found", source=path, field="--wind")
    if is_netcdf(path) or path.suffix.lower() in (".nc", ".nc4", ".netcdf"):
        return read_netcdf_profile(path, float(np.degrees(lat)), float(np.degrees(lon)),
                                   start.epoch, sigma)
    return read_dfn_profile(path, sigma)


def check_descends(start, body) -> None:
    """A start that climbs never reaches the ground or the recovery trigger: refused."""
    x = start.to_itrs(np.asarray(start.mean, dtype=float))
    lat, lon, h = itrs_to_geodetic(x[:3])
    climb = float(enu_basis(lat, lon)[2] @ x[3:6])
    if climb > MAX_CLIMB_M_S:
        trigger = getattr(getattr(body, "recovery", None), "canopy_height_m", None)
        what = (f"the recovery trigger (parachute at {trigger / 1e3:g} km)" if trigger
                else "the ground")
        raise InputError(f"the start state at {float(h) / 1e3:.1f} km climbs at "
                         f"{climb:.0f} m/s: it never descends to {what}", field="state")


def predict(args, start, body, profile) -> LandingPrediction:
    ground = args.ground_m if args.ground_m is not None else (
        start.ground_height_m if isinstance(start, EndPoint) and start.ground_height_m
        is not None else 0.0)
    check_descends(start, body)
    return predict_landing(start, body, profile, samples=args.samples, method=args.method,
                           seed=args.seed, ground_height_m=ground)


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
    check_landing_args(args)
    src = read_landing_source(args.source)
    if not isinstance(src.start, EndPoint):
        check_start_height(src.start, src.source)
    body = body_from_args(args, src.start)
    profile = profile_from_args(args, src.start)
    p = predict(args, src.start, body, profile)
    command = getattr(args, "command_line", None)
    # Written beside --out and swapped in whole, as every other command's products.
    with staged_folder(args.out, command, getattr(args, "force", False)) as folder:
        written = write_landing(p, folder, object_name=src.object_name, source=src.source,
                                body=body, stations=src.stations, plots=not args.no_plots,
                                header=run_header(command))
    report(p, written, args.out, time.perf_counter() - t0)
    return 0


def land_estimate(est, args, out, shown=None) -> list[Path]:
    """``kiseki estimate --land``: the landing of an estimate's final state, into ``out``
    (the staged folder); the report names ``shown``, where the files will be once the
    estimate's folder is swapped into place (default ``out``)."""
    t0 = time.perf_counter()
    check_landing_args(args)
    earth = est.observations.earth
    state = GaussianState(float(est.result.t_s[-1]), est.x[-1], est.p[-1])
    start = start_from_state(state, earth, f"final state of the {est.estimator} estimate")
    body = body_from_args(args, start, None if args.vehicle is None else est.vehicle)
    profile = profile_from_args(args, start)
    p = predict(args, start, body, profile)
    stations = [s for s in est.observations.sensors if s.track is None]
    written = write_landing(p, out, object_name=est.vehicle.name, source="kiseki estimate",
                            body=body, stations=stations, plots=not args.no_plots,
                            header=run_header(getattr(args, "command_line", None)))
    report(p, written, out if shown is None else shown, time.perf_counter() - t0)
    return written
