"""The service's append-only message log: one JSON line per accepted message, fsync'd.

Every accepted measurement (and every flush of the reorder window the service decides on its
own) is appended here, written, flushed and ``fsync``'d BEFORE the station is told it was
accepted, so a crash loses nothing that was acknowledged. Replaying the records in order
through a fresh :class:`~kiseki.service.core.LiveCore` gives the same estimate (the tracker
is deterministic in the order of its inputs).

A record is ``{"n": 0, "received_unix_s": 1.7e9, "event": "measurement", "message": {...}}``
or ``{"n": 1, "received_unix_s": ..., "event": "flush"}``. A crash in the middle of a write
leaves at most a torn last line, which was never acknowledged: :meth:`MeasurementLog.open`
cuts it off. A bad line anywhere else is an :class:`~kiseki.errors.InputError` naming it.

The log is a file kept by the service itself (like a database), so it lives beside the
service and not in :mod:`kiseki.io`, whose readers and writers are a command's products.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

from kiseki.errors import InputError


class MeasurementLog:
    """An open log: :meth:`append` one record durably; ``records`` what was there on open."""

    def __init__(self, path: Path, fd: int, records: list[dict]) -> None:
        self.path = path
        self._fd = fd
        self.records = records
        self.count = len(records)

    @classmethod
    def open(cls, path: str | Path) -> MeasurementLog:
        """Open (or create) the log, read its records and cut off a torn last line."""
        path = Path(path)
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            data = path.read_bytes() if path.exists() else b""
        except OSError as exc:
            raise InputError(f"cannot open the message log ({exc.strerror or exc})",
                             source=path) from exc
        records, good = read_records(data, path)
        try:
            fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o600)
            if good < len(data):
                os.ftruncate(fd, good)
                os.fsync(fd)
        except OSError as exc:
            raise InputError(f"cannot write the message log ({exc.strerror or exc})",
                             source=path) from exc
        return cls(path, fd, records)

    def append(self, record: dict, sync: bool = True) -> int:
        """Write one record (``n`` is set here) and, with ``sync``, fsync it; returns its
        ``n``. Without ``sync`` the caller must :meth:`sync` before acknowledging (the
        service does so for all the records written meanwhile at once: a group commit)."""
        n = self.count
        line = json.dumps({"n": n, **record}, separators=(",", ":"), allow_nan=False)
        data = (line + "\n").encode("utf-8")
        while data:  # unbuffered: os.write goes straight to the kernel
            written = os.write(self._fd, data)
            data = data[written:]
        self.count += 1
        if sync:
            self.sync()
        return n

    def sync(self) -> int:
        """fsync everything written so far; returns how many records are now durable."""
        count = self.count
        os.fsync(self._fd)
        return count

    def close(self) -> None:
        if self._fd >= 0:
            os.close(self._fd)
            self._fd = -1


def read_records(data: bytes, source: str | Path = "<log>") -> tuple[list[dict], int]:
    """Records of a log's bytes and how many bytes hold whole records (a torn last line,
    never acknowledged, is left out)."""
    records: list[dict] = []
    pos = 0
    lines = data.split(b"\n")
    for i, raw in enumerate(lines, start=1):
        last = i == len(lines)
        if last and raw == b"":
            break
        try:
            rec = json.loads(raw)
            if not isinstance(rec, dict) or rec.get("event") not in ("measurement", "flush"):
                raise ValueError("not a log record")
        except (ValueError, UnicodeDecodeError) as exc:
            if last:  # no newline after it: a write cut short by a crash
                break
            raise InputError(f"corrupt log record ({exc})", source=source, line=i) from exc
        if last:  # a whole record without its newline: also a cut write
            break
        records.append(rec)
        pos += len(raw) + 1
    return records, pos
