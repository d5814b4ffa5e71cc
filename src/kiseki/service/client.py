"""Streaming measurements to a running service as the stations would (``kiseki replay``).

:func:`schedule` gives each message its station's sequence number (its index among that
station's messages in epoch order, so a second replay of the same files sends the same
numbers and the service drops what it already has) and its send time, the epoch offset
divided by the speed. :func:`stream` sends them by HTTP POST (standard library only), one
keep-alive connection per station, retrying a message through a lost connection (a service
restart) for up to ``retry_s``: the service answers a resent message it already logged as a
duplicate, so nothing is counted twice.
"""

from __future__ import annotations

import http.client
import json
import time
from collections import Counter
from dataclasses import dataclass, field
from urllib.parse import urlsplit

import numpy as np
from astropy.time import Time

from kiseki import _offline  # noqa: F401  (astropy offline before it is used)
from kiseki.epochs import parse_utc
from kiseki.errors import InputError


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
    epochs = Time([parse_utc(r["epoch"], source=f"{r.get('_source')}:{r.get('_line')}",
                             field="epoch") for r in records])
    t = (epochs - epochs.min()).to_value("s")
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
           retry_s: float = 30.0, timeout_s: float = 10.0, progress=None) -> StreamReport:
    """Send every message at ``offset / speed`` after the start (``speed`` 0: at once)."""
    missing = sorted({m["sensor"] for m in sched.messages} - tokens.keys())
    if missing:
        raise InputError(f"no token for station(s) {', '.join(missing)}", field="--token-file")
    conns = {sid: _Station(url, sid, tok, timeout_s) for sid, tok in tokens.items()}
    rep = StreamReport()
    start = time.monotonic()
    for k, msg in enumerate(sched.messages):
        if speed > 0:
            due = start + sched.offset_s[k] / speed
            wait = due - time.monotonic()
            if wait > 0:
                time.sleep(wait)
            rep.lateness_s.append(max(0.0, time.monotonic() - due))
        body = (json.dumps(msg) + "\n").encode()
        give_up = time.monotonic() + retry_s
        while True:
            try:
                status, ans = conns[msg["sensor"]].post(body)
                if status != 503:  # 503: the service could not log it (a full disk): again
                    break
                exc = ans.get("acks", [ans])[0].get("error", "503")
            except (OSError, http.client.HTTPException) as e:
                exc = e
            if time.monotonic() > give_up:
                raise InputError(f"cannot reach the service at {url} ({exc})",
                                 field="--to") from None
            rep.retries += 1
            time.sleep(0.2)
        rep.sent += 1
        if status == 401:
            raise InputError(f"the service refused station {msg['sensor']!r}: "
                             f"{ans.get('error')}", field="--token-file")
        for a in ans.get("acks", [ans]):
            if a.get("ok") and a.get("duplicate"):
                rep.duplicates += 1
            elif a.get("ok"):
                rep.accepted += 1
            else:
                rep.refused[a.get("reason", "?")] += 1
        if progress is not None:
            progress(k + 1, len(sched.messages))
    for c in conns.values():
        if c.conn is not None:
            c.conn.close()
    return rep
