"""The product listing: each file a command wrote, with its size, row count and SHA-256.

A command's summary (``summary.json``; ``comparison.json`` for ``compare``, ``landing.json``
for ``land``) ends with ``"products"``: one entry per file written beside it::

    {"file": "trajectory.csv", "bytes": 40212, "rows": 56, "sha256": "9f2c..."}

``file`` is the path relative to the summary's folder (``/``-separated); ``rows`` is given
for CSV files only: the data rows after the header line. kiseki's readers
(:func:`check_listed`) refuse a file that disagrees with the listing found beside it (a
copy cut short, or a file changed after kiseki wrote it), so the CSV files themselves can
be plain: a header line and rows, which any CSV reader opens with its defaults.

A file with no listing beside it (anyone else's, or one copied out alone) is read as it is;
a CSV whose last line has no line break is still refused by its reader as cut short.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Iterable
from pathlib import Path

from kiseki.errors import InputError

#: The summary files that carry a listing, in the order they are looked for.
LISTING_FILES = ("summary.json", "comparison.json", "landing.json")
#: The listing's key in those files.
KEY = "products"
_CHUNK = 1 << 20


def sha256_of(path: Path) -> str:
    """The SHA-256 of a file's bytes, as 64 hexadecimal digits."""
    digest = hashlib.sha256()
    with open(path, "rb") as fh:
        while block := fh.read(_CHUNK):
            digest.update(block)
    return digest.hexdigest()


def csv_rows(path: Path) -> int:
    """Data rows of a CSV file written by kiseki: its lines after the header (blank lines
    and a line without a final line break count as lines too)."""
    with open(path, "rb") as fh:
        lines = sum(block.count(b"\n") for block in iter(lambda: fh.read(_CHUNK), b""))
        fh.seek(0, 2)
        size = fh.tell()
        if size:
            fh.seek(size - 1)
            lines += fh.read(1) != b"\n"
    return max(lines - 1, 0)


def describe(path: Path, folder: Path) -> dict:
    """The listing entry of one file in ``folder``."""
    entry: dict = {"file": path.relative_to(folder).as_posix(), "bytes": path.stat().st_size}
    if path.suffix.lower() == ".csv":
        entry["rows"] = csv_rows(path)
    entry["sha256"] = sha256_of(path)
    return entry


def listing(folder: str | Path, paths: Iterable[str | Path]) -> list[dict]:
    """The listing of ``paths`` (files inside ``folder``), sorted by name, each once; folders
    and missing paths are skipped."""
    folder = Path(folder)
    seen: dict[str, dict] = {}
    for p in paths:
        p = Path(p)
        if p.is_file():
            entry = describe(p, folder)
            seen[entry["file"]] = entry
    return [seen[k] for k in sorted(seen)]


def _entry_for(path: Path) -> tuple[Path, dict] | None:
    """The listing file beside ``path`` (or in its parent folder) that names it, and the
    entry; None when no listing names it."""
    path = Path(path).absolute()
    for folder in (path.parent, path.parent.parent):
        name = path.relative_to(folder).as_posix()
        for listing_name in LISTING_FILES:
            summary = folder / listing_name
            if summary == path or not summary.is_file():
                continue
            try:
                data = json.loads(summary.read_text(encoding="utf-8"))
            except (OSError, ValueError):
                continue  # not a listing (or not readable): nothing to hold the file to
            items = data.get(KEY) if isinstance(data, dict) else None
            if not isinstance(items, list):
                continue
            for entry in items:
                if isinstance(entry, dict) and entry.get("file") == name:
                    return summary, entry
    return None


def check_listed(path: str | Path) -> None:
    """Refuse ``path`` when a listing beside it names it with other rows or another SHA-256:
    the file was cut short or changed after kiseki wrote it (:class:`InputError`)."""
    path = Path(path)
    found = _entry_for(path)
    if found is None:
        return
    summary, entry = found
    rows = entry.get("rows")
    if isinstance(rows, int) and path.suffix.lower() == ".csv":
        have = csv_rows(path)
        if have != rows:
            what = "cut short" if have < rows else "longer than written"
            raise InputError(f"holds {have} rows where {summary.name} beside it lists {rows}: "
                             f"the file is {what} (copied or written incompletely, or "
                             "edited); copy the products folder again", source=path)
    digest = entry.get("sha256")
    if isinstance(digest, str) and sha256_of(path) != digest.lower():
        raise InputError(f"its SHA-256 differs from the one {summary.name} beside it lists: "
                         "the file was changed or cut short after kiseki wrote it; copy the "
                         f"products folder again (or remove its entry from {summary.name} "
                         "to read it as it is)", source=path)
