"""Read DFN darkflight's end-point configuration (``*.cfg``, INI style).

``[met]``: ``lat0``, ``lon0`` (deg), ``z0`` (m), ``vtot0`` (m/s), ``zenangle`` (zenith angle
of the path, deg), ``azimuth0`` (direction of motion, deg east of north), their 1-sigma
``dlat``, ``dlon``, ``dz``, ``dvtot``, ``dzenith``, ``dazimuth0``, the body ``mass0`` (kg) and
``rdens0`` (kg/m^3), and ``exposure_time`` (UTC ISO 8601; the epoch of the end point).
``[montecarlo]`` and ``[gnd]`` (``gndlvl``, m) are kept as they are in
:attr:`EndPoint.settings` and :attr:`EndPoint.ground_height_m`.
"""

from __future__ import annotations

import configparser
import math
from os import PathLike
from pathlib import Path

import numpy as np
from astropy.time import Time

from kiseki import _offline  # noqa: F401  (astropy offline before it is used)
from kiseki.descent.start import EndPoint
from kiseki.errors import InputError

_KEYS = (("lat0", "dlat", -90.0, 90.0), ("lon0", "dlon", -180.0, 360.0),
         ("z0", "dz", -500.0, 150e3), ("vtot0", "dvtot", 0.0, 75e3),
         ("zenangle", "dzenith", 0.0, 90.0), ("azimuth0", "dazimuth0", -360.0, 360.0))


def _line_of(lines: list[str], section: str, key: str) -> int | None:
    current = None
    for n, raw in enumerate(lines, start=1):
        s = raw.strip()
        if s.startswith("[") and s.endswith("]"):
            current = s[1:-1].strip()
        elif current == section and s.split("=", 1)[0].strip() == key:
            return n
    return None


def read_darkflight_cfg(path: str | PathLike[str]) -> EndPoint:
    """The ``[met]`` end point of a darkflight ``.cfg`` file, with 1-sigma each."""
    source = str(path)
    try:
        text = Path(path).read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"cannot read the end-point file: {exc}", source=source) from None
    lines = text.splitlines()
    cfg = configparser.ConfigParser(interpolation=None, inline_comment_prefixes=("#",))
    try:
        cfg.read_string(text, source=source)
    except configparser.Error as exc:
        raise InputError(f"not an INI-style darkflight file: {exc}".splitlines()[0],
                         source=source) from None
    if not cfg.has_section("met"):
        raise InputError("no [met] section (the end point)", source=source)
    met = cfg["met"]

    def number(key: str, low: float, high: float, section: str = "met") -> float:
        line = _line_of(lines, section, key)
        if key not in cfg[section]:
            raise InputError(f"missing in [{section}]", source=source, field=key)
        raw = cfg[section][key]
        try:
            v = float(raw)
        except ValueError:
            raise InputError(f"'{raw}' is not a number", source=source, line=line,
                             field=key) from None
        if not (math.isfinite(v) and low <= v <= high):
            raise InputError(f"{v:g} outside {low:g}..{high:g}", source=source, line=line,
                             field=key)
        return v

    mean, sigma = [], []
    for key, skey, low, high in _KEYS:
        mean.append(number(key, low, high))
        sigma.append(number(skey, 0.0, abs(high - low)))
    if "exposure_time" not in met:
        raise InputError("missing the end-point epoch", source=source, field="exposure_time")
    try:
        epoch = Time(met["exposure_time"].strip(), format="isot", scale="utc")
    except ValueError:
        raise InputError(f"'{met['exposure_time']}' is not an ISO 8601 UTC time",
                         source=source, line=_line_of(lines, "met", "exposure_time"),
                         field="exposure_time") from None
    mass = number("mass0", 1e-6, 1e6) if "mass0" in met else None
    dens = number("rdens0", 500.0, 9000.0) if "rdens0" in met else None
    ground = (number("gndlvl", -500.0, 9000.0, "gnd")
              if cfg.has_section("gnd") and "gndlvl" in cfg["gnd"] else None)
    settings = {s: dict(cfg[s]) for s in cfg.sections() if s != "met"}
    return EndPoint(epoch, np.array(mean), np.array(sigma), met.get("name", Path(path).stem),
                    mass, dens, ground, settings)
