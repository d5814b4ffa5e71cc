"""Scenarios: everything a simulation study needs, read from one TOML file.

Embedded scenarios live in ``kiseki/scenarios/*.toml`` and are found by name
(``load_scenario("hayabusa")``); any other argument is a path to the user's own file.
"""

from __future__ import annotations

from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np
from astropy.time import Time

from kiseki.atmosphere import DensityPerturbation
from kiseki.epochs import check_iers_coverage, parse_utc
from kiseki.errors import InputError
from kiseki.estimation.model import FilterConfig
from kiseki.estimation.parameters import KNOWN, ParameterRegistry
from kiseki.frames import EarthRotation, enu_basis, geodetic_to_itrs
from kiseki.io.fields import Fields, load_toml, loads_toml
from kiseki.io.inputs import parse_sensors, parse_vehicle
from kiseki.sensors import Sensor
from kiseki.vehicle import Vehicle


@dataclass(frozen=True)
class Entry:
    """The entry-interface state: WGS84 place, inertial speed and direction (local ENU)."""

    epoch: Time
    latitude_deg: float
    longitude_deg: float
    height_m: float
    speed_m_s: float
    flight_path_angle_deg: float
    heading_deg: float

    def state_gcrs(self, earth: EarthRotation) -> np.ndarray:
        """``[r, v]`` (m, m/s) in GCRS at the entry epoch (``t_s = 0``)."""
        lat, lon = np.radians(self.latitude_deg), np.radians(self.longitude_deg)
        g, az = np.radians(self.flight_path_angle_deg), np.radians(self.heading_deg)
        r_itrs = geodetic_to_itrs(lat, lon, self.height_m)
        v_enu = self.speed_m_s * np.array(
            [np.cos(g) * np.sin(az), np.cos(g) * np.cos(az), np.sin(g)])
        v_itrs = v_enu @ enu_basis(lat, lon)
        t0 = float(earth.time_frame.from_time(self.epoch))
        return np.concatenate([earth.to_gcrs(r_itrs, t0), earth.to_gcrs(v_itrs, t0)])


@dataclass(frozen=True)
class Scenario:
    """A simulation scenario (see ``scenarios/hayabusa.toml`` for every field)."""

    name: str
    description: str
    entry: Entry
    vehicle: Vehicle
    j2: bool
    perturbation: DensityPerturbation
    start_height_m: float
    end_height_m: float
    minimum_elevation_deg: float
    sensors: tuple[Sensor, ...]
    sigma_position_m: float
    sigma_velocity_m_s: float
    filter: FilterConfig
    runs: int
    seed: int
    rates_hz: tuple[float, ...]
    site_counts: tuple[int, ...]
    source: str

    def earth(self) -> EarthRotation:
        """Earth rotation with the entry epoch as reference (``t_s = 0`` at entry)."""
        return EarthRotation.at(self.entry.epoch)


def parse_filter(f: Fields) -> FilterConfig:
    """The ``[filter]`` table -> :class:`FilterConfig` (defaults where fields are absent)."""
    names = f.strings("estimate", ["log_density_scale"])
    for n in names:
        if n not in KNOWN:
            raise f.error("estimate", f"unknown parameter '{n}' (known: {', '.join(KNOWN)})")
    overrides = {}
    for n in names:
        if f.has(n):
            t = f.sub(n)
            o = {}
            if t.has("walk"):
                o["walk"] = t.number("walk", minimum=0.0)
            if t.has("walk_start_height_m"):
                o["walk_start_height_m"] = t.number("walk_start_height_m")
            if t.has("prior_sigma"):
                o["prior_sigma"] = t.number("prior_sigma", positive=True)
            if t.has("prior_mean"):
                o["prior_mean"] = t.number("prior_mean")
            overrides[n] = o
    return FilterConfig(
        parameters=ParameterRegistry.of(*names, **overrides),
        gate_probability=f.number("gate_probability", 0.9999, minimum=0.5, maximum=1.0),
        max_step_s=f.number("max_step_s", 0.25, positive=True),
        acceleration_noise_m2_s3=f.number("acceleration_noise_m2_s3", 0.0, minimum=0.0),
        j2=f.boolean("j2", True),
    )


def parse_scenario(doc: dict, source: str) -> Scenario:
    f = Fields(doc, source)
    e = f.sub("entry")
    epoch = parse_utc(e.string("epoch_utc"), source=source, field="entry.epoch_utc")
    check_iers_coverage(epoch, source=source)
    entry = Entry(
        epoch,
        e.number("latitude_deg", minimum=-90.0, maximum=90.0),
        e.number("longitude_deg", minimum=-360.0, maximum=360.0),
        e.number("height_m", positive=True),
        e.number("speed_m_s", positive=True),
        e.number("flight_path_angle_deg", minimum=-90.0, maximum=90.0),
        e.number("heading_deg", minimum=-360.0, maximum=360.0),
    )
    vehicle = parse_vehicle(f.sub("vehicle"))
    dyn = f.sub("dynamics", required=False)
    atm = f.sub("atmosphere", required=False)
    pert = DensityPerturbation(
        atm.number("perturbation_per_sqrt_km", 0.02, minimum=0.0),
        atm.number("perturbation_start_height_m", entry.height_m, positive=True),
    )
    o = f.sub("observation")
    start_h = o.number("start_height_m", positive=True)
    end_h = o.number("end_height_m", minimum=0.0)
    if end_h >= start_h:
        raise o.error("end_height_m", f"must be below start_height_m ({start_h} m)")
    if start_h > entry.height_m:
        raise o.error("start_height_m", f"must not be above the entry height ({entry.height_m} m)")
    ie = f.sub("initial_error")
    st = f.sub("study", required=False)
    sensors = parse_sensors(f)
    counts = tuple(int(c) for c in st.numbers("site_counts", default=[len(sensors)]))
    for c in counts:
        if not 1 <= c <= len(sensors) or c != int(c):
            raise st.error("site_counts", f"each count must be 1 to {len(sensors)}, got {c}")
    rates = tuple(st.numbers("rates_hz", default=[1.0]))
    if any(r <= 0 for r in rates):
        raise st.error("rates_hz", "rates must be > 0")
    return Scenario(
        name=f.string("name", Path(source).stem),
        description=f.string("description", ""),
        entry=entry,
        vehicle=vehicle,
        j2=dyn.boolean("j2", True),
        perturbation=pert,
        start_height_m=start_h,
        end_height_m=end_h,
        minimum_elevation_deg=o.number("minimum_elevation_deg", 0.0, minimum=-5.0, maximum=90.0),
        sensors=sensors,
        sigma_position_m=ie.number("sigma_position_m", positive=True),
        sigma_velocity_m_s=ie.number("sigma_velocity_m_s", positive=True),
        filter=parse_filter(f.sub("filter", required=False)),
        runs=st.integer("runs", 30, minimum=1),
        seed=st.integer("seed", 0, minimum=0),
        rates_hz=rates,
        site_counts=counts,
        source=source,
    )


def embedded_scenarios() -> list[str]:
    """Names of the scenarios shipped with kiseki."""
    folder = resources.files("kiseki").joinpath("scenarios")
    return sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".toml"))


def load_scenario(name_or_path: str | Path) -> Scenario:
    """An embedded scenario by name, or a scenario TOML file by path."""
    text = str(name_or_path)
    if text in embedded_scenarios():
        res = resources.files("kiseki").joinpath(f"scenarios/{text}.toml")
        return parse_scenario(loads_toml(res.read_text(encoding="utf-8"), source=text), text)
    path = Path(text)
    if not path.exists():
        raise InputError(
            f"no such scenario file (embedded scenarios: {', '.join(embedded_scenarios())})",
            source=text)
    return parse_scenario(load_toml(path), str(path))
