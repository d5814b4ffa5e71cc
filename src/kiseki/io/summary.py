"""Summary JSON files (``summary.json``, ``comparison.json``): one writer."""

from __future__ import annotations

import json
from pathlib import Path


def write_json(path: str | Path, data: dict) -> Path:
    """Write ``data`` as indented JSON with a final newline."""
    path = Path(path)
    path.write_text(json.dumps(data, indent=1) + "\n", encoding="utf-8")
    return path
