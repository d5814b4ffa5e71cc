"""Summary JSON files (``summary.json``, ``comparison.json``): one writer."""

from __future__ import annotations

import json
from pathlib import Path

from kiseki._version import __version__


def write_json(path: str | Path, data: dict) -> Path:
    """Write ``data`` as indented JSON with a final newline."""
    path = Path(path)
    path.write_text(json.dumps(data, indent=1) + "\n", encoding="utf-8")
    return path


def run_header(command: str | None = None, status: str = "complete") -> dict:
    """The first keys of a command's summary: kiseki version, command line and status
    (``"complete"``, ``"failed"`` or ``"rejected-majority"``)."""
    return {"kiseki_version": __version__, **({"command": command} if command else {}),
            "status": status}
