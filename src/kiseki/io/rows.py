"""Text rows of many numbers at once: what the CSV, ECSV, TDM and OEM writers share.

A writer of a million rows spends its time formatting numbers; one ``%`` template per row
over columns turned into Python lists a chunk at a time costs a fifth of value-by-value
f-strings, gives the same text (``%`` and ``format`` share Python's float formatting:
``"%.6f" % v == f"{v:.6f}"`` for every float, ``-0.0`` and rounding included) and never
holds more than a chunk of lines in memory.
"""

from __future__ import annotations

import csv
import io
from collections.abc import Iterator, Sequence
from dataclasses import dataclass

import numpy as np

#: Rows formatted and written at a time.
CHUNK_ROWS = 50_000


def rows(template: str, *columns) -> list[str]:
    """``template % (c0[i], c1[i], ...)`` for every row ``i``: arrays are turned into Python
    numbers once, sequences of text are taken as they are."""
    cols = [c.tolist() if isinstance(c, np.ndarray) else c for c in columns]
    return [template % r for r in zip(*cols, strict=True)]


@dataclass(frozen=True)
class Rows:
    """Lines ``template % row`` over ``columns`` (arrays or sequences of one length),
    formatted when written, a chunk at a time: what a writer puts in its list of lines
    where a data block goes (a template may hold several lines per row)."""

    template: str
    columns: tuple

    def __len__(self) -> int:
        return len(self.columns[0]) if self.columns else 0

    def chunks(self, end: str = "\n") -> Iterator[str]:
        """The text, ``CHUNK_ROWS`` rows at a time, each row followed by ``end``."""
        for a in range(0, len(self), CHUNK_ROWS):
            part = rows(self.template, *(c[a:a + CHUNK_ROWS] for c in self.columns))
            yield end.join(part) + end


def write_lines(fh, lines, end: str = "\n") -> None:
    """Write lines (text, or :class:`Rows` formatted a chunk at a time), each followed by
    ``end``."""
    for item in lines:
        if isinstance(item, Rows):
            for text in item.chunks(end):
                fh.write(text)
        else:
            fh.write(item + end)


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


def literal(text: str) -> str:
    """``text`` inside a ``%`` template, as itself."""
    return text.replace("%", "%%")
