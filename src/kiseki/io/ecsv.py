"""Astropy ECSV as the Desert Fireball Network and the Global Fireball Exchange write it.

Input (one camera per file): ``datetime`` (UTC ISO 8601), and either ``azimuth`` (east of
north) and ``altitude`` or ``ra`` and ``dec`` (J2000), in degrees, with ``err_minus_*`` /
``err_plus_*`` errors where present; the station in the table meta (``obs_latitude``,
``obs_longitude`` in degrees, ``obs_elevation`` in metres, taken as height above the WGS84
ellipsoid: no geoid model), the camera id from ``telescope`` or ``camera_id``.

Per-point sigma: the filters use one isotropic sigma per point, the RMS of the two on-sky
errors, ``sqrt((e_alt^2 + (e_az cos alt)^2) / 2)`` (for RA/Dec: ``e_ra cos dec`` and
``e_dec``), each error the mean of its minus and plus sides.

Output: a trajectory table with the column names of DFN's own solutions (``datetime``,
``latitude``, ``longitude``, ``height``, ``X_geo``..., ``X_eci``..., ``DX_DT_geo``...,
``D_DT_geo``, ``D_DT_eci``, ``beta``, ``pos_err``, ``D_DT_err``).
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
from astropy.table import Table
from astropy.time import Time

from kiseki.errors import InputError
from kiseki.observations import AngleSeries
from kiseki.sensors import Sensor

#: Table meta keys of the station position.
STATION_KEYS = ("obs_latitude", "obs_longitude", "obs_elevation")


def read_ecsv_table(path: str | Path, hint: str = "") -> Table:
    """An astropy ECSV table; an unreadable file is an :class:`InputError` (first line of
    astropy's complaint, then ``hint``)."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            return Table.read(path, format="ascii.ecsv")
    except FileNotFoundError as exc:
        raise InputError("file not found", source=path) from exc
    except Exception as exc:  # astropy raises several kinds for malformed ECSV
        first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise InputError(f"not a readable ECSV table ({first}){hint}", source=path) from exc


def _numbers(t: Table, name: str, source: Path) -> np.ndarray:
    """A column as floats, blank (masked) cells as NaN; text that is not a number is an
    error naming the rows."""
    col = t[name]
    try:
        values = np.ma.filled(np.ma.asarray(col, dtype=float), np.nan)
    except (TypeError, ValueError):
        bad = []
        for i, v in enumerate(col):
            try:
                float(v)
            except (TypeError, ValueError):
                bad.append(i + 1)
        raise InputError(f"not a number in rows {_rows(np.array(bad))}", source=source,
                         field=name) from None
    return np.asarray(values, dtype=float)


def _error(t: Table, name: str, n: int, source: Path) -> np.ndarray | None:
    lo, hi = t.colnames.count(f"err_minus_{name}"), t.colnames.count(f"err_plus_{name}")
    if not (lo or hi):
        return None
    parts = [np.abs(_numbers(t, c, source)) for c in (f"err_minus_{name}",
                                                            f"err_plus_{name}")
             if c in t.colnames]
    return np.mean(parts, axis=0) if parts else np.full(n, np.nan)


def read_fireball_ecsv(path: str | Path, default_sigma_arcsec: float = 120.0) -> AngleSeries:
    """Read one camera's ECSV into an :class:`~kiseki.observations.AngleSeries`.

    Az/El are taken as refraction-free; a file whose elevations are apparent is marked in
    :func:`kiseki.pipeline.read_measurement_files` (``refracted``), the one place for it.
    """
    path = Path(path)
    t = read_ecsv_table(path)
    meta = dict(t.meta)
    missing = [k for k in STATION_KEYS if k not in meta]
    if missing:
        raise InputError("station position missing from the table meta (expected "
                         + ", ".join(STATION_KEYS) + ")", source=path, field=missing[0])
    try:
        lat, lon, h = (float(meta[k]) for k in STATION_KEYS)
    except (TypeError, ValueError) as exc:
        raise InputError(f"station position is not numeric ({exc})", source=path,
                         field="obs_latitude") from exc
    if not (-90 <= lat <= 90 and -360 <= lon <= 360 and np.isfinite(h)):
        raise InputError(f"station position out of range: {lat}, {lon}, {h}", source=path,
                         field="obs_latitude")
    id_field = "telescope" if meta.get("telescope") else "camera_id"
    camera = str(meta.get("telescope") or meta.get("camera_id") or path.stem)
    if "datetime" not in t.colnames:
        raise InputError("no 'datetime' column", source=path, field="datetime")
    has_azel = {"azimuth", "altitude"} & set(t.colnames)
    has_radec = {"ra", "dec"} & set(t.colnames)
    if has_azel and has_radec:
        raise InputError("mixed angle conventions: both azimuth/altitude and ra/dec columns; "
                         "keep one pair per file", source=path, field="azimuth")
    if has_azel and has_azel != {"azimuth", "altitude"}:
        raise InputError("azimuth and altitude must come together", source=path,
                         field=sorted({"azimuth", "altitude"} - has_azel)[0])
    if has_radec and has_radec != {"ra", "dec"}:
        raise InputError("ra and dec must come together", source=path,
                         field=sorted({"ra", "dec"} - has_radec)[0])
    if not (has_azel or has_radec):
        raise InputError("no angle columns (expected azimuth/altitude or ra/dec)",
                         source=path)
    n = len(t)
    if n == 0:
        raise InputError("the table has no rows", source=path)
    rows = np.arange(1, n + 1)
    text = [str(v).strip().rstrip("Z").replace(" ", "T", 1) for v in
            np.ma.filled(np.ma.asarray(t["datetime"], dtype=object), "")]
    try:
        epochs = Time(text, format="isot", scale="utc")
    except ValueError:
        bad = []
        for i, v in enumerate(text):
            try:
                Time(v, format="isot", scale="utc")
            except ValueError:
                bad.append(i + 1)
        raise InputError(f"not an ISO 8601 UTC epoch in rows {_rows(np.array(bad))} "
                         f"('{text[bad[0] - 1]}'; expected e.g. 2014-11-25T15:21:15.386)",
                         source=path, field="datetime") from None
    kind = "AZEL" if has_azel else "RADEC"
    c1, c2 = ("azimuth", "altitude") if has_azel else ("ra", "dec")
    a1 = _numbers(t, c1, path)
    a2 = _numbers(t, c2, path)
    bad = ~(np.isfinite(a1) & np.isfinite(a2)) | (np.abs(a2) > 90.0)
    if np.any(bad):
        raise InputError(f"blank, non-finite or out-of-range angles in rows "
                         f"{_rows(rows[bad])}", source=path, field=c2)
    dt = np.diff((epochs - epochs[0]).to_value("s"))
    dup = np.flatnonzero(np.abs(dt) < 1e-6)
    if dup.size:
        raise InputError(f"duplicated epochs in rows {_rows(rows[dup + 1])}", source=path,
                         field="datetime")
    order = np.argsort((epochs - epochs[0]).to_value("s"), kind="stable")
    e1, e2 = _error(t, c1, n, path), _error(t, c2, n, path)
    if e1 is not None and e2 is not None:
        sigma_deg = np.sqrt((e2**2 + (e1 * np.cos(np.radians(a2))) ** 2) / 2.0)
        sigma = sigma_deg * 3600.0
        unusable = ~(np.isfinite(sigma) & (sigma > 0))
        if unusable.any():
            warnings.warn(f"{path}: blank, zero or non-finite errors in rows "
                          f"{_rows(rows[unusable])}; those points get "
                          f"{default_sigma_arcsec:g} arcsec", stacklevel=2)
        sigma = np.where(unusable, default_sigma_arcsec, sigma)
    else:
        sigma = None
    flags = (np.array([str(v) for v in t["flag"]], dtype=object)[order]
             if "flag" in t.colnames else None)
    sensor = Sensor(camera, lat, lon, h, default_sigma_arcsec)
    return AngleSeries(camera, kind, epochs[order], np.mod(a1[order], 360.0), a2[order],
                       None if sigma is None else sigma[order], rows[order], str(path),
                       frame="EME2000" if kind == "RADEC" else "GCRS", sensor=sensor,
                       flags=flags, id_field=id_field)


def _rows(rows: np.ndarray) -> str:
    shown = ", ".join(str(r) for r in rows[:5])
    return shown + (f" and {rows.size - 5} more" if rows.size > 5 else "")


def write_fireball_ecsv(path: str | Path, epochs: Time, r_itrs: np.ndarray,
                        v_itrs: np.ndarray, r_gcrs: np.ndarray, v_gcrs: np.ndarray,
                        latitude_deg, longitude_deg, height_m, pos_err_m=None,
                        speed_err_m_s=None, beta=None, meta: dict | None = None,
                        beta_err=None, no_cams=None) -> None:
    """Write a trajectory with DFN's solution column names (SI units)."""
    t = epochs.utc
    t.precision = 6
    cols = {"datetime": list(t.isot), "t_rel": np.round((t - t[0]).to_value("s"), 6)}
    if no_cams is not None:
        cols["no_cams"] = np.asarray(no_cams, dtype=int)
    cols.update({"latitude": latitude_deg, "longitude": longitude_deg, "height": height_m})
    for i, a in enumerate("XYZ"):
        cols[f"{a}_geo"] = r_itrs[:, i]
    for i, a in enumerate("XYZ"):
        cols[f"{a}_eci"] = r_gcrs[:, i]
    for i, a in enumerate("XYZ"):
        cols[f"D{a}_DT_geo"] = v_itrs[:, i]
    for i, a in enumerate("XYZ"):
        cols[f"D{a}_DT_eci"] = v_gcrs[:, i]
    cols["D_DT_geo"] = np.linalg.norm(v_itrs, axis=-1)
    cols["D_DT_eci"] = np.linalg.norm(v_gcrs, axis=-1)
    if beta is not None:
        cols["beta"] = beta
    if pos_err_m is not None:
        cols["pos_err"] = pos_err_m
    if speed_err_m_s is not None:
        cols["D_DT_err"] = speed_err_m_s
    if beta_err is not None:
        cols["beta_err"] = beta_err
    table = Table(cols, meta=dict(meta or {}))
    units = {"latitude": "deg", "longitude": "deg", "height": "m", "pos_err": "m",
             "D_DT_err": "m / s", "beta": "kg / m2", "beta_err": "kg / m2", "t_rel": "s",
             "D_DT_geo": "m / s", "D_DT_eci": "m / s"}
    for c in table.colnames:
        if c.endswith(("_geo", "_eci")) and c.startswith(("X", "Y", "Z")):
            table[c].unit = "m"
        elif c.startswith("D") and c.endswith(("_geo", "_eci")):
            table[c].unit = "m / s"
        elif c in units:
            table[c].unit = units[c]
    described = {"pos_err": "1-sigma position error, sqrt(trace of the position covariance)",
                 "D_DT_err": "1-sigma speed error: the velocity covariance along the "
                             "Earth-relative velocity",
                 "beta_err": "1-sigma of beta = m / (C_D S)", "t_rel": "seconds from the first row",
                 "no_cams": "cameras with a measurement at this epoch"}
    for c, text in described.items():
        if c in table.colnames:
            table[c].description = text
    table.write(path, format="ascii.ecsv", overwrite=True)
