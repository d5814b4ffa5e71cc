"""Trajectory CSV: ``epoch_utc, x_m, y_m, z_m, vx_m_s, vy_m_s, vz_m_s`` (GCRS) first, then
extra columns (covariance diagonal, geodetic position, parameters).

The files are plain CSV: a header line, then one row per epoch, so ``pandas.read_csv`` and
``numpy.genfromtxt(names=True)`` open them with their defaults. A file cut short never passes
as a shorter trajectory: the reader refuses one whose rows or SHA-256 disagree with the
product listing beside it (``summary.json``, :mod:`kiseki.io.listing`) and one whose last
line has no line break is read without that row, with a warning (it may be cut in the
middle of a number). Older kiseki files that open with a
count line (``# kiseki trajectory CSV, 327 rows``) are still read, and held to that count;
files of others (no listing, no count line) are read as they are."""

from __future__ import annotations

import csv
import io
import re
import warnings
from pathlib import Path

import numpy as np

from kiseki.epochs import TimeFrame, parse_utc
from kiseki.errors import InputError
from kiseki.io.guard import check_input_file
from kiseki.io.listing import check_listed
from kiseki.io.rows import Rows, csv_text, write_lines
from kiseki.products.trajectory import STATE_COLUMNS, TrajectoryTable

#: The first line of older kiseki trajectory CSV files (still read, no longer written): the
#: row count that follows.
_COUNT_RE = re.compile(r"#\s*kiseki trajectory CSV, (\d+) rows\s*$")


def write_trajectory_csv(path: str | Path, table: TrajectoryTable) -> None:
    """Write a trajectory's rows (:func:`kiseki.products.trajectory.trajectory_table`)."""
    cols = table.columns
    template = ",".join(["%s"] + ["%.6f"] * 6 + ["%.9g"] * len(cols))
    data = Rows(template, (table.epoch_utc,
                           *(np.asarray(table.states[:, i], dtype=float) for i in range(6)),
                           *(np.asarray(v, dtype=float) for v in cols.values())))
    header = ",".join(csv_text(("epoch_utc",) + STATE_COLUMNS + tuple(cols)))
    with open(path, "w", newline="", encoding="utf-8") as fh:
        write_lines(fh, [header, data], end="\r\n")  # csv's own line ends


def read_trajectory_csv(path: str | Path, time_frame: TimeFrame | None = None):
    """Read a trajectory CSV: returns ``(epochs Time, states (K, 6), extra columns dict)``."""
    path = check_input_file(path)
    check_listed(path)
    try:
        with open(path, newline="", encoding="utf-8-sig") as fh:
            text = fh.read()
            rows = list(csv.reader(io.StringIO(text)))
    except OSError as exc:
        raise InputError(f"cannot read file ({exc})", source=path) from exc
    except UnicodeDecodeError as exc:
        raise InputError(f"not UTF-8 text ({exc.reason} at byte {exc.start}); expected a "
                         "trajectory CSV", source=path) from None
    except csv.Error as exc:
        raise InputError(f"not a readable CSV ({exc})", source=path) from None
    if text and not text.endswith(("\n", "\r")) and len(rows) > 1:
        # The last row may be cut in the middle of a number: left out, the rest is read.
        warnings.warn(f"{path}:{len(rows)}: the last line ends without a line break, so it "
                      "may be cut short (copied or written incompletely): left out",
                      stacklevel=2)
        rows = rows[:-1]
    count = None
    if rows and rows[0] and rows[0][0].startswith("#"):
        found = _COUNT_RE.match(",".join(rows[0]))
        count = int(found.group(1)) if found else None
    # Comment lines are blanked, not removed, so that line numbers stay the file's.
    rows = [[] if r and r[0].startswith("#") else r for r in rows]
    first = next((i for i, r in enumerate(rows) if r), len(rows))
    header_line = first + 1
    rows = rows[first:]
    if not rows or tuple(rows[0][:7]) != ("epoch_utc",) + STATE_COLUMNS:
        raise InputError("expected a header starting epoch_utc," + ",".join(STATE_COLUMNS),
                         source=path, line=header_line)
    header = rows[0]
    epochs, states, extra = [], [], {c: [] for c in header[7:]}
    for i, row in enumerate(rows[1:], start=header_line + 1):
        if not row:
            continue
        if len(row) != len(header):
            raise InputError(f"expected {len(header)} columns, got {len(row)}", source=path,
                             line=i)
        epochs.append(parse_utc(row[0], source=f"{path}:{i}", field="epoch_utc"))
        try:
            values = [float(v) for v in row[1:]]
        except ValueError as exc:
            raise InputError(f"not a number ({exc})", source=path, line=i) from exc
        if not np.all(np.isfinite(values[:6])):
            raise InputError("a position or velocity is not a finite number (NaN or inf)",
                             source=path, line=i)
        states.append(values[:6])
        for c, v in zip(header[7:], values[6:], strict=True):
            extra[c].append(v)
    if count is not None and len(states) != count:
        raise InputError(f"holds {len(states)} rows where its first line promises {count}: "
                         "the file is cut short (copied or written incompletely)",
                         source=path, line=header_line + len(rows))
    from astropy.time import Time

    return (Time(epochs, scale="utc"), np.array(states),
            {c: np.array(v) for c, v in extra.items()})
