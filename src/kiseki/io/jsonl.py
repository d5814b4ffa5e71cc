"""One JSON object per line: the form a live station streams.

Each line: ``{"epoch": "2014-11-25T15:21:15.386Z", "sensor": "DFNSMALL36",
"ra_deg": 123.4, "dec_deg": -12.3, "sigma_arcsec": 90}`` or with ``az_deg`` / ``el_deg``
instead (azimuth east of north), or ``az_deg`` alone: the bearing of a radio beacon from a
direction-finding station (its sigma as ``sigma_deg`` or ``sigma_arcsec``);
``sigma_arcsec`` is optional (the sensor's then), and so is ``flag`` (``"exclude"`` leaves the
point out). Blank lines are skipped; every fault names the line.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
from astropy.time import Time

from kiseki import _offline  # noqa: F401  (astropy offline before it is used)
from kiseki.epochs import parse_utc
from kiseki.errors import InputError
from kiseki.io.guard import check_input_file
from kiseki.observations import AngleSeries


def json_objects(path: str | Path):
    """``(line number, object)`` for each non-blank line of a JSON-lines file (UTF-8, a BOM
    allowed); a line that is not a JSON object is an error naming it."""
    path = check_input_file(Path(path))
    try:
        text = path.read_text(encoding="utf-8-sig")
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"cannot read file ({exc})", source=path) from exc
    for i, line in enumerate(text.splitlines(), start=1):
        if not line.strip():
            continue
        try:
            rec = json.loads(line)
        except json.JSONDecodeError as exc:
            raise InputError(f"not JSON ({exc.msg})", source=path, line=i) from exc
        if not isinstance(rec, dict):
            raise InputError("expected a JSON object", source=path, line=i)
        yield i, rec


def read_jsonl(path: str | Path) -> list[AngleSeries]:
    """Read angle lines, grouped into one series per (sensor, convention)."""
    path = Path(path)
    groups: dict[tuple[str, str], list] = {}
    conventions: dict[str, tuple[str, int]] = {}
    for i, rec in json_objects(path):
        for key in ("epoch", "sensor"):
            if key not in rec:
                raise InputError("missing", source=path, line=i, field=key)
        if {"ra_deg", "dec_deg"} <= rec.keys():
            kind, k1, k2 = "RADEC", "ra_deg", "dec_deg"
        elif {"az_deg", "el_deg"} <= rec.keys():
            kind, k1, k2 = "AZEL", "az_deg", "el_deg"
        elif "az_deg" in rec and not {"ra_deg", "dec_deg"} & rec.keys():
            kind, k1, k2 = "AZ", "az_deg", None  # a bearing: azimuth alone
        else:
            raise InputError("expected ra_deg/dec_deg, az_deg/el_deg, or az_deg alone (a "
                             "bearing)", source=path, line=i)
        if kind == "RADEC" and {"az_deg", "el_deg"} & rec.keys():
            raise InputError("mixed angle conventions in one line", source=path, line=i)
        sensor = rec["sensor"]
        if not isinstance(sensor, (str, int)) or isinstance(sensor, bool) or sensor == "":
            raise InputError(f"expected a sensor id (text), got {sensor!r}", source=path,
                             line=i, field="sensor")
        sensor = str(sensor)
        if conventions.setdefault(sensor, (kind, i))[0] != kind:
            raise InputError(f"mixed angle conventions: sensor '{sensor}' gives {kind} here "
                             f"and {conventions[sensor][0]} on line {conventions[sensor][1]}; "
                             "keep one per sensor", source=path, line=i, field=k1)
        for key in (k1, k2 or k1, "sigma_arcsec"):
            v = rec.get(key, 0.0)
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                raise InputError(f"expected a number, got {v!r}", source=path, line=i,
                                 field=key)
        a1, a2 = float(rec[k1]), (0.0 if k2 is None else float(rec[k2]))
        sig = float(rec["sigma_arcsec"]) if "sigma_arcsec" in rec else math.nan
        if kind == "AZ" and "sigma_deg" in rec:  # a bearing's sigma, in degrees
            v = rec["sigma_deg"]
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not v > 0:
                raise InputError(f"expected a number > 0, got {v!r}", source=path, line=i,
                                 field="sigma_deg")
            sig = float(v) * 3600.0
        if not (math.isfinite(a1) and math.isfinite(a2) and abs(a2) <= 90.0
                and abs(a1) <= 720.0):
            raise InputError(f"angles out of range: {a1}, {a2}", source=path, line=i,
                             field=k2)
        if "sigma_arcsec" in rec and not (sig > 0):
            raise InputError(f"must be > 0, got {sig}", source=path, line=i,
                             field="sigma_arcsec")
        epoch = parse_utc(str(rec["epoch"]), source=f"{path}:{i}", field="epoch")
        flag = rec.get("flag")
        if flag is not None and not isinstance(flag, str):
            raise InputError(f"expected a string, got {flag!r}", source=path, line=i,
                             field="flag")
        groups.setdefault((sensor, kind), []).append(
            (epoch, a1, a2, sig, i, flag or ""))
    if not groups:
        raise InputError("no measurements in the file", source=path)
    out = []
    for (sensor, kind), recs in groups.items():
        recs.sort(key=lambda r: r[0].jd)
        epochs = Time([r[0] for r in recs])
        dt = np.diff((epochs - epochs[0]).to_value("s"))
        dup = np.flatnonzero(dt < 1e-6)
        if dup.size:
            raise InputError(f"sensor '{sensor}' has two measurements at "
                             f"{epochs[dup[0] + 1].isot}", source=path,
                             line=recs[dup[0] + 1][4])
        sig = np.array([r[3] for r in recs])
        flags = np.array([r[5] for r in recs], dtype=object)
        out.append(AngleSeries(sensor, kind, epochs, np.mod([r[1] for r in recs], 360.0),
                               None if kind == "AZ" else np.array([r[2] for r in recs]),
                               None if np.all(np.isnan(sig)) else sig,
                               np.array([r[4] for r in recs]), str(path),
                               flags=flags if any(flags) else None, id_field="sensor"))
    return out


def write_jsonl(path: str | Path, series) -> None:
    """Write RA/Dec points as JSON lines, in time order across sensors.

    ``series``: iterable of ``(epochs, sensor_id, radec_deg (N, 2), sigma_arcsec (N,))``.
    """
    recs = []
    for epochs, sensor, radec_deg, sigma in series:
        utc = epochs.utc.copy()
        utc.precision = 6  # microseconds: the epochs must match the TDM's and initial.toml's
        for e, (ra, dec), sg in zip(utc.isot, radec_deg, sigma, strict=True):
            recs.append((e, json.dumps({"epoch": e + "Z", "sensor": sensor,
                                        "ra_deg": round(float(ra), 9),
                                        "dec_deg": round(float(dec), 9),
                                        "sigma_arcsec": round(float(sg), 4)})))
    recs.sort(key=lambda r: r[0])
    Path(path).write_text("".join(r[1] + "\n" for r in recs), encoding="utf-8")
