"""Astropy ECSV as the Desert Fireball Network and the Global Fireball Exchange write it.

Input (one camera per file) is read by :mod:`kiseki.io.gfe` (the whole GFE v1.2 standard and
DFN's own files: RA/Dec as the measurement with Az/Alt checked beside them, fragments and
velocity picks as separate series, per-point errors, the light curve, MSL heights through
the geoid, duplicated epochs and stale frames dropped with a warning);
:func:`kiseki.io.gfe.read_fireball_ecsv` gives a file's main series,
:func:`kiseki.io.gfe.read_gfe` all.

Output: a trajectory table with the column names of DFN's own solutions (``datetime``,
``latitude``, ``longitude``, ``height``, ``X_geo``..., ``X_eci``..., ``DX_DT_geo``...,
``D_DT_geo``, ``D_DT_eci``, ``beta``, ``pos_err``, ``D_DT_err``).
"""

from __future__ import annotations

import io
import warnings
from pathlib import Path

import numpy as np
import yaml
from astropy.table import Table
from astropy.time import Time

from kiseki import _offline  # noqa: F401  (astropy offline before it is used)
from kiseki.epochs import iso_strings
from kiseki.errors import InputError
from kiseki.io.guard import check_input_file
from kiseki.io.rows import Rows, write_lines


def decode_text(path: Path) -> str:
    """A text file as UTF-8 (with or without BOM), else Windows ANSI (cp1252), else
    latin-1: the encodings GFE allows (section 3)."""
    check_input_file(path)
    try:
        raw = path.read_bytes()
    except FileNotFoundError as exc:
        raise InputError("file not found", source=path) from exc
    except OSError as exc:
        raise InputError(f"cannot read file ({exc})", source=path) from exc
    for encoding in ("utf-8-sig", "cp1252"):
        try:
            return raw.decode(encoding)
        except UnicodeDecodeError:
            pass
    return raw.decode("latin-1")


def check_header(text: str, path) -> None:
    """What astropy's YAML reading of an ECSV header would not say: an alias (``*name``),
    which can expand without bound (a "billion laughs" header hung the reader, growing
    40 MB/s), and a key given twice in one mapping (YAML readers keep the last, silently: a
    station's latitude given twice). Both refused, naming the line."""
    lines = text.splitlines()
    header = []
    for line in lines:
        if not line.startswith("#"):
            break
        header.append(line[2:] if line.startswith("# ") else line[1:])
    body = "\n".join(header)
    try:
        for token in yaml.scan(body):
            if isinstance(token, yaml.AliasToken):
                raise InputError(f"the header uses a YAML alias (*{token.value}); aliases are "
                                 "not read (one can expand without bound)", source=path,
                                 line=token.start_mark.line + 1)
        node = yaml.compose(body)
    except yaml.YAMLError:
        return  # astropy says what is wrong with it
    stack = [] if node is None else [node]
    while stack:
        n = stack.pop()
        pairs = []
        if isinstance(n, yaml.MappingNode):
            pairs = n.value
        elif isinstance(n, yaml.SequenceNode) and n.tag.endswith(":omap"):
            # an ordered map (astropy's meta): one key per item, unique across the items
            pairs = [kv for item in n.value if isinstance(item, yaml.MappingNode)
                     for kv in item.value]
        elif isinstance(n, yaml.SequenceNode):
            stack += n.value
        seen: dict[str, int] = {}
        for key, value in pairs:
            name = str(getattr(key, "value", ""))
            if name in seen:
                raise InputError(f"'{name}' is given twice in one table of the header "
                                 f"(first on line {seen[name]}); which one is meant?",
                                 source=path, line=key.start_mark.line + 1, field=name)
            seen[name] = key.start_mark.line + 1
            stack.append(value)


def read_ecsv_table(path: str | Path, hint: str = "") -> Table:
    """An astropy ECSV table from UTF-8 or ANSI (cp1252 / latin-1) text; an unreadable file
    is an :class:`InputError` (first line of astropy's complaint, then ``hint``)."""
    text = decode_text(Path(path))
    check_header(text, path)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            return Table.read(text.splitlines(), format="ascii.ecsv")
    except Exception as exc:  # astropy raises several kinds for malformed ECSV
        first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise InputError(f"not a readable ECSV table ({first}){hint}", source=path) from exc


def write_fireball_ecsv(path: str | Path, epochs: Time, r_itrs: np.ndarray,
                        v_itrs: np.ndarray, r_gcrs: np.ndarray, v_gcrs: np.ndarray,
                        latitude_deg, longitude_deg, height_m, pos_err_m=None,
                        speed_err_m_s=None, beta=None, meta: dict | None = None,
                        beta_err=None, no_cams=None) -> None:
    """Write a trajectory with DFN's solution column names (SI units)."""
    t = epochs.utc
    cols = {"datetime": iso_strings(t, 6), "t_rel": np.round((t - t[0]).to_value("s"), 6)}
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
    write_ecsv(table, path)


def write_ecsv(table: Table, path: str | Path) -> None:
    """``table`` as ECSV, the text astropy writes: its header from astropy (a table of no
    rows: units, descriptions, meta, datatypes), its rows a chunk at a time through
    :class:`~kiseki.io.rows.Rows` (``repr`` of floats, as astropy writes them; astropy's own
    writer formats a value at a time, 9 s for a trajectory of 100,000 epochs). A table with
    text that would need quoting is astropy's to write whole."""
    columns, cells = [], []
    for name in table.colnames:
        col = table[name]
        kind = col.dtype.kind
        if kind == "f":
            columns.append(np.asarray(col, dtype=float))
            cells.append("%r")
        elif kind in "iu":
            columns.append(np.asarray(col, dtype=np.int64))
            cells.append("%d")
        elif kind in "US" and not any(not v or any(c in v for c in ' "\t\r\n')
                                      for v in col.tolist()):
            columns.append(col.tolist())
            cells.append("%s")
        else:
            table.write(path, format="ascii.ecsv", overwrite=True)
            return
    head = io.StringIO()
    table[:0].write(head, format="ascii.ecsv")
    with open(path, "w", encoding="utf-8", newline="") as fh:
        fh.write(head.getvalue())
        write_lines(fh, [Rows(" ".join(cells), tuple(columns))])
