"""The campaign file of ``kiseki serve``: stations and their tokens, the object, the service.

One TOML file::

    sensors = "sensors.toml"          # or [[sensor]] tables as sensors.toml has them
    initial = "initial.toml"          # optional: or an [initial] table; else a start from data
    vehicle = "vehicle.toml"          # optional: or a [vehicle] table; else a fireball

    [tokens]                          # one secret per station (at least 16 characters)
    COOBER_PEDY = "..."

    [service]
    host = "127.0.0.1"                # anything else needs viewer_token
    port = 8765
    log = "live-log.jsonl"            # the append-only message log (relative to this file)
    reorder_window_s = 2.0
    publish_rate_hz = 50.0            # dashboard updates at most this often
    idle_flush_s = 5.0                # process the reorder window after this long without data
    max_future_s = 10.0               # refuse epochs this far ahead of the wall clock
    max_gap_s = 600.0                 # ... or this far ahead of the latest accepted epoch
    viewer_token = "..."
    header_timeout_s = 10.0           # a connection's request headers complete within this
    body_timeout_s = 10.0             # ... and its body
    max_connections = 1000            # open at once (kept below the process's file limit)

    [landing]                         # optional: predict the landing (needs a vehicle)
    interval_s = 5.0
    method = "unscented"              # or monte_carlo (with samples)
    samples = 200
    ground_height_m = 0.0
    drag_table = "hayabusa"
    canopy_height_m = 10000.0         # with canopy_speed_m_s; omit both for no parachute
    canopy_speed_m_s = 6.0

Paths are relative to the campaign file. Every fault names the file and field.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from kiseki.descent.bodies import Capsule, Recovery
from kiseki.descent.drag import DRAG_TABLES
from kiseki.errors import InputError
from kiseki.estimation.initial import InitialState
from kiseki.io.fields import Fields, load_toml
from kiseki.io.inputs import (
    INITIAL_KEYS,
    SENSOR_KEYS,
    VEHICLE_KEYS,
    parse_initial,
    parse_sensors,
    parse_vehicle,
    read_initial,
    read_sensors,
    read_vehicle,
)
from kiseki.io.jsonl import json_objects
from kiseki.sensors import Sensor
from kiseki.vehicle import Vehicle

LOOPBACK_HOSTS = ("127.0.0.1", "localhost", "::1")
#: Shortest accepted secret: 16 characters (about 95 bits for random printable text).
MIN_TOKEN_CHARS = 16

#: The shortest time between two live landing predictions, s.
MIN_LANDING_INTERVAL_S = 0.5
#: The most Monte Carlo samples of a live landing prediction (one every interval_s).
MAX_LANDING_SAMPLES = 10_000

SERVICE_KEYS = ("host", "port", "log", "reorder_window_s", "publish_rate_hz", "idle_flush_s",
                "max_future_s", "max_gap_s", "viewer_token", "header_timeout_s",
                "body_timeout_s", "max_connections")
LANDING_KEYS = ("interval_s", "method", "samples", "ground_height_m", "drag_table",
                "sigma_ln_cd", "canopy_height_m", "sigma_canopy_height_m", "canopy_speed_m_s",
                "sigma_canopy_speed_m_s")


@dataclass(frozen=True)
class LandingSettings:
    """How often and how the landing is predicted: ``interval_s`` between predictions,
    ``method`` and ``samples`` of :func:`kiseki.descent.predict_landing`, the ``capsule``."""

    interval_s: float
    method: str
    samples: int
    ground_height_m: float
    capsule: Capsule


@dataclass(frozen=True)
class Campaign:
    """Everything ``kiseki serve`` needs (see the module docstring); SI units."""

    source: str
    sensors: tuple[Sensor, ...]
    tokens: dict[str, str]
    initial: InitialState | None
    vehicle: Vehicle | None
    log_path: Path
    host: str = "127.0.0.1"
    port: int = 8765
    reorder_window_s: float = 2.0
    publish_rate_hz: float = 50.0
    idle_flush_s: float = 5.0
    max_future_s: float = 10.0
    max_gap_s: float = 600.0
    viewer_token: str | None = None
    header_timeout_s: float = 10.0
    body_timeout_s: float = 10.0
    max_connections: int = 1000
    landing: LandingSettings | None = None
    extra: dict = field(default_factory=dict)

    @property
    def loopback(self) -> bool:
        return self.host in LOOPBACK_HOSTS


def _secret(t: Fields, key: str) -> str:
    value = t.string(key)
    if not all(33 <= ord(c) < 127 for c in value):  # it travels in an HTTP header
        raise t.error(key, "a token is printable ASCII without spaces (it travels in an "
                           "HTTP header, where other characters never match)")
    if len(value) < MIN_TOKEN_CHARS:
        raise t.error(key, f"a token needs at least {MIN_TOKEN_CHARS} characters, got "
                           f"{len(value)}")
    return value


def _part(f: Fields, key: str, folder: Path, keys, parse, read, required: bool):
    """A part given inline (a table) or as a path to its own file (a string)."""
    if not f.has(key):
        if required:
            raise f.error(key, "missing (a file name or a table)")
        return None
    value = f.table[key]
    if isinstance(value, str):
        path = Path(value) if Path(value).is_absolute() else folder / value
        return read(path)
    if key == "sensor":
        for t in f.tables("sensor"):
            t.check_keys(keys)
        return parse(f, folder)
    t = f.sub(key)
    t.check_keys(keys)
    return parse(t)


def read_campaign(path: str | Path) -> Campaign:
    """Read and check a campaign file (:class:`~kiseki.errors.InputError` on any fault)."""
    path = Path(path)
    f = Fields(load_toml(path), str(path))
    f.check_keys(("sensors", "sensor", "initial", "vehicle", "tokens", "service", "landing"))
    folder = path.parent
    if f.has("sensors") and f.has("sensor"):
        raise f.error("sensor", "give sensors = FILE or [[sensor]] tables, not both")
    if f.has("sensors"):
        name = f.string("sensors")
        sensors = read_sensors(Path(name) if Path(name).is_absolute() else folder / name)
    else:
        sensors = _part(f, "sensor", folder, SENSOR_KEYS, parse_sensors, read_sensors, True)
    initial = _part(f, "initial", folder, INITIAL_KEYS, parse_initial, read_initial, False)
    vehicle = _part(f, "vehicle", folder, VEHICLE_KEYS, parse_vehicle, read_vehicle, False)
    tok = f.sub("tokens")
    ids = [s.id for s in sensors]
    tok.check_keys(ids)
    tokens = {}
    for sid in ids:
        if not tok.has(sid):
            raise tok.error(sid, "missing: every station needs its own token")
        tokens[sid] = _secret(tok, sid)
    if len(set(tokens.values())) != len(tokens):
        raise tok.error(ids[0], "two stations share a token; give each its own")
    s = f.sub("service", required=False)
    s.check_keys(SERVICE_KEYS)
    host = s.string("host", "127.0.0.1")
    viewer = _secret(s, "viewer_token") if s.has("viewer_token") else None
    if host not in LOOPBACK_HOSTS and viewer is None:
        raise s.error("viewer_token", f"bound to '{host}' (not this machine alone), the "
                                      "dashboard needs a viewer_token")
    if viewer is not None and viewer in tokens.values():
        raise s.error("viewer_token", "the viewer token must differ from the stations'")
    port = s.integer("port", 8765, minimum=0)
    if port > 65535:
        raise s.error("port", f"must be <= 65535, got {port}")
    log_name = s.string("log", "live-log.jsonl")
    log_path = Path(log_name) if Path(log_name).is_absolute() else folder / log_name
    landing = None
    if f.has("landing"):
        landing = _landing(f.sub("landing"), vehicle)
    return Campaign(
        str(path), sensors, tokens, initial, vehicle, log_path, host, port,
        reorder_window_s=s.number("reorder_window_s", 2.0, minimum=0.0, maximum=600.0),
        publish_rate_hz=s.number("publish_rate_hz", 50.0, positive=True, maximum=1000.0),
        idle_flush_s=s.number("idle_flush_s", 5.0, minimum=0.0, maximum=3600.0),
        max_future_s=s.number("max_future_s", 10.0, minimum=0.0),
        max_gap_s=s.number("max_gap_s", 600.0, positive=True),
        viewer_token=viewer,
        header_timeout_s=s.number("header_timeout_s", 10.0, positive=True, maximum=600.0),
        body_timeout_s=s.number("body_timeout_s", 10.0, positive=True, maximum=600.0),
        max_connections=_max_connections(s), landing=landing)


def _max_connections(s: Fields) -> int:
    value = s.integer("max_connections", 1000, minimum=1)
    if value > 100_000:
        raise s.error("max_connections", f"must be <= 100000, got {value}")
    return value


def _landing(t: Fields, vehicle: Vehicle | None) -> LandingSettings:
    t.check_keys(LANDING_KEYS)
    if vehicle is None:
        raise t.error("interval_s", "a landing prediction needs the vehicle (give vehicle)")
    method = t.string("method", "unscented")
    if method not in ("unscented", "monte_carlo"):
        raise t.error("method", f"expected unscented or monte_carlo, got '{method}'")
    table = t.string("drag_table", "hayabusa")
    if table not in DRAG_TABLES:
        raise t.error("drag_table", f"unknown drag table '{table}' (one of "
                                    f"{', '.join(sorted(DRAG_TABLES))})")
    recovery = None
    if t.has("canopy_height_m") or t.has("canopy_speed_m_s"):
        recovery = Recovery(t.number("canopy_height_m", minimum=0.0, maximum=50e3),
                            t.number("sigma_canopy_height_m", 0.0, minimum=0.0),
                            t.number("canopy_speed_m_s", minimum=0.5, maximum=100.0),
                            t.number("sigma_canopy_speed_m_s", 0.0, minimum=0.0),
                            "parachute from the campaign file")
    try:
        capsule = Capsule(vehicle.mass_kg, vehicle.reference_area_m2, table,
                          t.number("sigma_ln_cd", 0.05, minimum=0.0), recovery, vehicle.name)
    except InputError as exc:
        raise InputError(exc.message, source=t.source, field=t._name(exc.field or "")) from exc
    interval = t.number("interval_s", 5.0, positive=True, maximum=86400.0)
    if interval < MIN_LANDING_INTERVAL_S:
        raise t.error("interval_s", f"at least {MIN_LANDING_INTERVAL_S:g} s (a prediction "
                                    f"takes 0.1 to 0.3 s; more often only spins a core), got "
                                    f"{interval:g}")
    samples = t.integer("samples", 200, minimum=2)
    if samples > MAX_LANDING_SAMPLES:
        raise t.error("samples", f"at most {MAX_LANDING_SAMPLES} for a live prediction (one "
                                 f"runs every interval_s), got {samples}")
    return LandingSettings(interval, method, samples,
                           t.number("ground_height_m", 0.0, minimum=-500.0, maximum=9000.0),
                           capsule)


def read_tokens(path: str | Path) -> dict[str, str]:
    """Station tokens from a TOML file's ``[tokens]`` table (a campaign file will do)."""
    path = Path(path)
    f = Fields(load_toml(path), str(path))
    t = f.sub("tokens")
    return {sid: _secret(t, sid) for sid in t.table}


def read_message_lines(paths) -> list[dict]:
    """The JSON objects of measurement JSON-lines files (``kiseki simulate``'s
    ``measurements.jsonl``, a station's recording), in file order, with ``_source`` (file)
    and ``_line``; each needs ``sensor`` and ``epoch``."""
    out = []
    for p in paths:
        p = Path(p)
        for i, rec in json_objects(p):
            for key in ("sensor", "epoch"):
                if not isinstance(rec.get(key), str):
                    raise InputError("missing (expected a string)", source=p, line=i,
                                     field=key)
            out.append({**rec, "_source": str(p), "_line": i})
    if not out:
        raise InputError("no measurements in the file(s)", source=", ".join(map(str, paths)))
    return out
