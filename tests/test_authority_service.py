"""The service acknowledges only what an fsync has covered (docs/live.md, service/log.py).

A SIGKILL leaves the page cache to the kernel, so a restart test cannot tell an
acknowledgement sent before its fsync from one sent after. Here ``os.fsync`` is spied on: it
records how many bytes of the log it covered (the file's size when it was called), and at
every acknowledgement a station receives (an HTTP response, a WebSocket frame) everything
the log held must have been covered by then. In-process, through Starlette's TestClient (no
sockets).
"""

import json
import os

import pytest

pytest.importorskip("starlette", reason="the serve extra is not installed")
pytest.importorskip("httpx2", reason="Starlette's TestClient needs httpx2 (live-test extra)")

from live_helpers import headers, make_sim, messages, write_campaign
from starlette.testclient import TestClient

from kiseki.io.campaign import read_campaign
from kiseki.service.app import create_app
from kiseki.service.core import LiveCore
from kiseki.service.log import MeasurementLog


@pytest.fixture(scope="module")
def sim(tmp_path_factory):
    return make_sim(tmp_path_factory.mktemp("sim"))


@pytest.fixture
def covered(monkeypatch):
    """Byte counts covered by each fsync, in order."""
    done: list[int] = []
    real = os.fsync

    def spy(fd):
        size = os.fstat(fd).st_size
        real(fd)
        done.append(size)

    monkeypatch.setattr(os, "fsync", spy)
    return done


def _synced(covered, log):
    size = log.stat().st_size
    return size > 0 and bool(covered) and max(covered) >= size


def test_http_acknowledgements_follow_the_fsync_that_covers_them(tmp_path, sim, covered):
    app = create_app(read_campaign(write_campaign(tmp_path, sim)))
    log = tmp_path / "log.jsonl"
    with TestClient(app) as client:
        for m in messages(sim)[:6]:
            r = client.post("/api/v1/measurements", content=json.dumps(m),
                            headers=headers(m["sensor"]))
            assert r.status_code == 200 and r.json()["acks"][0]["ok"], r.text
            assert _synced(covered, log), "acknowledged before its record was fsync'd"


def test_websocket_acknowledgements_follow_the_fsync_that_covers_them(tmp_path, sim, covered):
    app = create_app(read_campaign(write_campaign(tmp_path, sim)))
    log = tmp_path / "log.jsonl"
    msgs = [m for m in messages(sim) if m["sensor"] == "WOOMERA"][:4]
    with TestClient(app) as client:
        with client.websocket_connect("/ws/station", headers=headers("WOOMERA")) as ws:
            for m in msgs:
                ws.send_text(json.dumps(m))
                ack = json.loads(ws.receive_text())
                assert ack["ok"] and ack["seq"] == m["seq"], ack
                assert _synced(covered, log), "acknowledged before its record was fsync'd"


def test_a_sync_counts_only_what_was_written_before_it(tmp_path, monkeypatch):
    """A record appended while an fsync runs (the event loop writes on while the worker
    thread syncs) is not among those that fsync made durable."""
    log = MeasurementLog.open(tmp_path / "log.jsonl")
    log.append({"event": "flush", "received_unix_s": 1.0}, sync=False)
    real = os.fsync

    def meanwhile(fd):
        real(fd)
        log.append({"event": "flush", "received_unix_s": 2.0}, sync=False)

    monkeypatch.setattr(os, "fsync", meanwhile)
    assert log.sync() == 1 and log.count == 2
    log.close()


def test_a_duplicate_is_the_same_message_under_its_own_stations_seq(tmp_path, sim):
    """docs/live.md: a repeat of an accepted message under its ``(sensor, seq)`` is a
    duplicate; the same seq with any value changed (here only the sigma) is not, and each
    station counts its own seq."""
    msgs = messages(sim)
    core = LiveCore(read_campaign(write_campaign(tmp_path, sim)),
                    MeasurementLog.open(tmp_path / "log.jsonl"))

    def submit(m):
        return core.submit(m["sensor"], headers(m["sensor"])["Authorization"][7:],
                           json.dumps(m))

    a, b = msgs[0], msgs[1]  # two stations, both at seq 0
    assert a["seq"] == b["seq"] == 0 and a["sensor"] != b["sensor"]
    assert submit(a).ok and not submit(b).duplicate
    assert submit(a).duplicate
    changed = submit({**a, "sigma_arcsec": a["sigma_arcsec"] + 1.0})
    assert not changed.ok and changed.reason == "seq_reused"
    assert core.log.count == 2 and core.duplicates == 1
    core.log.close()
