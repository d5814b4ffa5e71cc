"""Streaming measurements to a running service as the stations would (``kiseki replay``).

:func:`schedule` gives each message its station's sequence number (its index among that
station's messages in epoch order, so a second replay of the same files sends the same
numbers and the service drops what it already has) and its send time, the epoch offset
divided by the speed. :func:`stream` sends them by HTTP POST (standard library only), one
keep-alive connection per station, what is due in batches without waiting for each
acknowledgement, retrying through a lost connection (a service restart) for up to
``retry_s``: the service answers a resent message it already logged as a duplicate, so
nothing is counted twice. A service that never answered is reported within ``CONNECT_S``.
"""

from __future__ import annotations

import http.client
import json
import time
from collections import Counter
from dataclasses import dataclass, field
from urllib.parse import urlsplit

import numpy as np

from kiseki.epochs import parse_epoch
from kiseki.errors import InputError

#: A batch spans at most this much data time, s (less than any reorder window in use).
BATCH_SPAN_S = 0.5
#: Most lines in one POST (the service takes up to 1,000).
MAX_BATCH = 500
#: A service that has never answered is reported after this long, s.
CONNECT_S = 2.0
#: Pause between two attempts, s.
RETRY_PAUSE_S = 0.2


@dataclass(frozen=True)
class Scheduled:
    """Messages in send order: ``messages`` (dicts with ``seq``), ``offset_s`` (N,) from
    the first epoch."""

    messages: list[dict]
    offset_s: np.ndarray


@dataclass
class StreamReport:
    """What came back: accepted, duplicates, refused per reason, retries."""

    sent: int = 0
    accepted: int = 0
    duplicates: int = 0
    refused: Counter = field(default_factory=Counter)
    retries: int = 0
    lateness_s: list[float] = field(default_factory=list)


def parse_speed(text: str) -> float:
    """``"1x"``, ``"10"``, ``"0.5x"`` -> factor; ``"max"`` or ``"0"`` -> 0 (no waiting)."""
    t = str(text).strip().lower()
    if t in ("max", "0", "0x"):
        return 0.0
    try:
        v = float(t[:-1] if t.endswith("x") else t)
    except ValueError:
        v = float("nan")
    if not (np.isfinite(v) and v > 0):
        raise InputError(f"expected a factor like 1x, 10x or max, got {text!r}",
                         field="--speed")
    return v


def schedule(records: list[dict]) -> Scheduled:
    """Sort by epoch (stable), number each station's messages from 0, offsets in s."""
    unix_s = np.array([parse_epoch(r["epoch"], source=f"{r.get('_source')}:{r.get('_line')}",
                                   field="epoch").unix_s for r in records])
    t = unix_s - unix_s.min()
    order = np.argsort(t, kind="stable")
    seqs: Counter = Counter()
    out = []
    for k in order:
        r = {key: v for key, v in records[k].items() if not key.startswith("_")}
        r["seq"] = seqs[r["sensor"]]
        seqs[r["sensor"]] += 1
        out.append(r)
    return Scheduled(out, np.asarray(t[order], dtype=float))


class _Station:
    def __init__(self, url: str, station: str, token: str, timeout_s: float) -> None:
        u = urlsplit(url)
        if u.scheme not in ("http",) or not u.hostname:
            raise InputError(f"expected http://HOST:PORT, got {url!r}", field="--to")
        self.host, self.port = u.hostname, u.port or 80
        self.path = (u.path.rstrip("/") or "") + "/api/v1/measurements"
        self.headers = {"Content-Type": "application/x-ndjson", "X-Kiseki-Station": station,
                        "Authorization": f"Bearer {token}"}
        self.timeout_s = timeout_s
        self.conn: http.client.HTTPConnection | None = None

    def post(self, body: bytes) -> tuple[int, dict]:
        if self.conn is None:
            self.conn = http.client.HTTPConnection(self.host, self.port, timeout=self.timeout_s)
        try:
            self.conn.request("POST", self.path, body=body, headers=self.headers)
            resp = self.conn.getresponse()
            data = resp.read()
        except (OSError, http.client.HTTPException):
            self.conn.close()
            self.conn = None
            raise
        return resp.status, json.loads(data) if data else {}


def stream(sched: Scheduled, url: str, tokens: dict[str, str], speed: float = 1.0,
           retry_s: float = 30.0, timeout_s: float = 10.0, progress=None,
           connect_s: float = CONNECT_S) -> StreamReport:
    """Send every message at ``offset / speed`` after the start (``speed`` 0: at once).

    What is due is sent without waiting for each acknowledgement: the messages due by now
    (all of them at ``speed`` 0) go in batches of at most :data:`BATCH_SPAN_S` of data
    and :data:`MAX_BATCH` lines, one POST per station per batch. Within a batch the order
    changes only between stations, and a batch spans less than a reorder window, so the
    service's filter is given the same points in the same epoch groups. A message answered
    ``unavailable`` (503: the service could not log it) is sent again, as is a batch through
    a lost connection (a restart), for up to ``retry_s``; a service that never answered is
    reported after ``connect_s``."""
    missing = sorted({m["sensor"] for m in sched.messages} - tokens.keys())
    if missing:
        raise InputError(f"no token for station(s) {', '.join(missing)}", field="--token-file")
    conns = {sid: _Station(url, sid, tok, timeout_s) for sid, tok in tokens.items()}
    rep = StreamReport()
    state = {"reached": False}
    n = len(sched.messages)
    start = time.monotonic()
    k = 0
    try:
        while k < n:
            if speed > 0:
                wait = start + sched.offset_s[k] / speed - time.monotonic()
                if wait > 0:
                    time.sleep(wait)
            now = time.monotonic()
            j = k + 1
            while (j < n and j - k < MAX_BATCH
                   and sched.offset_s[j] - sched.offset_s[k] <= BATCH_SPAN_S
                   and (speed == 0 or start + sched.offset_s[j] / speed <= now)):
                j += 1
            if speed > 0:
                rep.lateness_s += [max(0.0, now - (start + o / speed))
                                   for o in sched.offset_s[k:j]]
            by_station: dict[str, list[dict]] = {}
            for msg in sched.messages[k:j]:
                by_station.setdefault(msg["sensor"], []).append(msg)
            for sid, batch in by_station.items():
                _send(conns[sid], batch, url, retry_s, connect_s, rep, state)
            k = j
            if progress is not None:
                progress(k, n)
    finally:
        for c in conns.values():
            if c.conn is not None:
                c.conn.close()
    return rep


def _send(conn: _Station, batch: list[dict], url: str, retry_s: float, connect_s: float,
          rep: StreamReport, state: dict) -> None:
    """One station's batch, sent (again) until every message has its answer."""
    give_up = time.monotonic() + (retry_s if state["reached"] else connect_s)
    pending = batch
    while True:
        why = None
        try:
            body = "".join(json.dumps(m) + "\n" for m in pending).encode()
            status, ans = conn.post(body)
            state["reached"] = True
        except (OSError, http.client.HTTPException) as exc:
            why = exc
        if why is None:
            if status == 401:
                raise InputError(f"the service refused station {pending[0]['sensor']!r}: "
                                 f"{ans.get('error')}", field="--token-file")
            acks = ans.get("acks", [ans])
            if len(acks) != len(pending):  # a refusal of the whole request (413, 422)
                acks = [ans] * len(pending)
            again = []
            for m, a in zip(pending, acks, strict=True):
                if a.get("reason") == "unavailable":
                    again.append(m)
                    why = a.get("error")
                    continue
                rep.sent += 1
                if a.get("ok") and a.get("duplicate"):
                    rep.duplicates += 1
                elif a.get("ok"):
                    rep.accepted += 1
                else:
                    rep.refused[a.get("reason", "?")] += 1
            pending = again
            if not pending:
                return
        if time.monotonic() > give_up:
            what = "cannot reach" if state["reached"] else "no service answers"
            raise InputError(f"{what} at {url} ({why})", field="--to") from None
        rep.retries += 1
        time.sleep(RETRY_PAUSE_S)
