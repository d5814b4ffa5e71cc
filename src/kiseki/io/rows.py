"""Text rows of many numbers at once: what the CSV, TDM and OEM writers share.

A writer of a million rows spends its time formatting numbers; one ``%`` template per row
over columns turned into Python lists once costs a fifth of a value-by-value f-string and
gives the same text (``%`` and ``format`` share Python's float formatting: ``"%.6f" % v ==
f"{v:.6f}"`` for every float, ``-0.0`` and rounding included).
"""

from __future__ import annotations

import csv
import io
from collections.abc import Sequence

import numpy as np


def rows(template: str, *columns) -> list[str]:
    """``template % (c0[i], c1[i], ...)`` for every row ``i``: arrays are turned into Python
    numbers once, sequences of text are taken as they are."""
    cols = [c.tolist() if isinstance(c, np.ndarray) else c for c in columns]
    return [template % r for r in zip(*cols, strict=True)]


def csv_text(values: Sequence[str]) -> list[str]:
    """Each text as one CSV field, quoted where :mod:`csv` would quote it (a comma, a
    quote, a line break inside)."""
    out = []
    for v in values:
        buf = io.StringIO()
        csv.writer(buf, lineterminator="").writerow([v])
        out.append(buf.getvalue())
    return out


def percent(spec: str) -> str:
    """The ``%`` template of a ``format`` spec (``".6f"`` -> ``"%.6f"``)."""
    return "%" + spec
