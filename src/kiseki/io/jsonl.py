"""One JSON object per line: the form a live station streams.

Each line is a measurement record (:mod:`kiseki.records`, the one parser the live service
uses too): ``{"epoch": "2014-11-25T15:21:15.386Z", "sensor": "DFNSMALL36",
"ra_deg": 123.4, "dec_deg": -12.3, "sigma_arcsec": 90}`` (``"frame": "EME2000"`` for J2000
mean axes), or with ``az_deg`` / ``el_deg`` instead (azimuth east of north), or ``az_deg``
alone: the bearing of a radio beacon from a direction-finding station (its sigma as
``sigma_deg`` or ``sigma_arcsec``); ``sigma_arcsec`` is optional (the sensor's then), and so
are ``flag`` (``"exclude"`` leaves the point out) and ``seq``. Blank lines are skipped.

A line the service would refuse (not JSON, an unknown key, a sensor id that is not text,
an angle or sigma out of range, a bad epoch), a sensor's second measurement within 1 us of
an epoch it already has, or a sensor changing its angle convention, is dropped: one warning
per file names each such line (``file:line``) and the reason, and the rest of the file is
read. A file with nothing usable left is an error.
"""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import numpy as np
from astropy.time import Time

from kiseki import _offline  # noqa: F401  (astropy offline before it is used)
from kiseki.errors import InputError
from kiseki.ingest import EPOCH_TOLERANCE_S
from kiseki.io.guard import check_input_file
from kiseki.observations import AngleSeries
from kiseki.records import Record, Refusal, parse_record

#: Dropped lines a warning lists by name (the rest are counted).
LISTED_DROPS = 5


def warn_dropped(path: Path, dropped: list[tuple[int, str]]) -> None:
    """One warning naming each dropped line (``file:line: reason``, the first few) of a
    file whose other lines are read."""
    if not dropped:
        return
    named = "; ".join(f"{path}:{i}: {why}" for i, why in dropped[:LISTED_DROPS])
    more = (f"; and {len(dropped) - LISTED_DROPS} more" if len(dropped) > LISTED_DROPS
            else "")
    warnings.warn(f"{path}: {len(dropped)} line(s) dropped, the rest read: {named}{more}",
                  stacklevel=3)


def read_records(path: str | Path) -> list[tuple[int, Record]]:
    """``(line number, record)`` for each usable line of a JSON-lines file (UTF-8, a BOM
    allowed), each through :func:`kiseki.records.parse_record`; a refused line is dropped
    and named in one warning. :class:`InputError` for a file that cannot be read or has no
    usable line."""
    path = check_input_file(Path(path))
    try:
        text = path.read_text(encoding="utf-8-sig")
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"cannot read file ({exc})", source=path) from exc
    out, dropped = [], []
    for i, line in enumerate(text.splitlines(), start=1):
        if not line.strip():
            continue
        try:
            out.append((i, parse_record(line)))
        except Refusal as r:
            dropped.append((i, str(r)))
    warn_dropped(path, dropped)
    if not out:
        first = f" (line {dropped[0][0]}: {dropped[0][1]})" if dropped else ""
        raise InputError(f"no usable measurements in the file{first}", source=path)
    return out


def read_jsonl(path: str | Path) -> list[AngleSeries]:
    """Read measurement lines, grouped into one series per (sensor, convention, frame)."""
    path = Path(path)
    groups: dict[tuple[str, str, str], list[tuple[int, Record]]] = {}
    conventions: dict[str, tuple[str, int]] = {}
    dropped = []
    for i, r in read_records(path):
        kind, first = conventions.setdefault(r.sensor, (r.kind, i))
        if kind != r.kind:
            dropped.append((i, f"sensor '{r.sensor}' gives {r.kind} here and {kind} on line "
                               f"{first}: one angle convention per sensor"))
            continue
        groups.setdefault((r.sensor, r.kind, r.frame), []).append((i, r))
    out = []
    for (sensor, kind, frame), recs in groups.items():
        epochs = Time([r.epoch.iso for _, r in recs], format="isot", scale="utc")
        t = (epochs - epochs[0]).to_value("s")
        order = np.argsort(t, kind="stable")
        epochs, recs, t = epochs[order], [recs[k] for k in order], t[order]
        # a second measurement within 1 us of one the sensor has: dropped, as the service
        # refuses it (duplicate_epoch); the first one kept
        keep = np.ones(len(recs), dtype=bool)
        last = 0
        for k in range(1, len(recs)):
            if t[k] - t[last] < EPOCH_TOLERANCE_S:
                keep[k] = False
                dropped.append((recs[k][0], f"sensor '{sensor}' already has a measurement "
                                            f"at {recs[last][1].epoch.iso} UTC (line "
                                            f"{recs[last][0]})"))
            else:
                last = k
        epochs, recs = epochs[keep], [q for q, k in zip(recs, keep, strict=True) if k]
        sig = np.array([np.nan if r.sigma_arcsec is None else r.sigma_arcsec
                        for _, r in recs])
        flags = np.array([r.flag for _, r in recs], dtype=object)
        out.append(AngleSeries(sensor, kind, epochs,
                               np.array([r.angle1_deg for _, r in recs]),
                               None if kind == "AZ" else np.array([r.angle2_deg
                                                                   for _, r in recs]),
                               None if np.all(np.isnan(sig)) else sig,
                               np.array([i for i, _ in recs]), str(path), frame=frame,
                               flags=flags if any(flags) else None, id_field="sensor"))
    warn_dropped(path, sorted(dropped))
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
