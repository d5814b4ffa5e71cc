"""kill -9 of the service process in the middle of a stream: after a restart, every
acknowledged message is in the log once, and the estimate equals the uninterrupted one."""

import signal
import threading

import numpy as np
import pytest

pytest.importorskip("uvicorn", reason="the serve extra is not installed")

from live_helpers import (
    TOKENS,
    free_port,
    get_json,
    make_sim,
    start_service,
    stop_service,
    write_campaign,
)

import kiseki
from kiseki.cli import main
from kiseki.io.campaign import read_message_lines
from kiseki.service.client import schedule, stream
from kiseki.service.log import read_records

#: The issue asks the replayed estimate to equal the uninterrupted one to 1e-9 relative
#: (the tracker is deterministic in its input order, so it is in fact equal).
RELATIVE = 1e-9


def test_sigkill_mid_stream_then_restart(tmp_path):
    sim = make_sim(tmp_path / "sim")
    port = free_port()
    campaign = write_campaign(tmp_path, sim, service=f"port = {port}")
    url = f"http://127.0.0.1:{port}"
    sched = schedule(read_message_lines([sim / "measurements.jsonl"]))
    # 20x real time: the 56 s of data take about 3 s, so the kill lands mid-stream
    proc = start_service(campaign, port, tmp_path / "serve.out")
    result = {}
    sender = threading.Thread(target=lambda: result.update(
        rep=stream(sched, url, TOKENS, speed=20.0, retry_s=60.0)), daemon=True)
    sender.start()
    kill_after_s = float(np.random.default_rng().uniform(0.5, 2.0))
    sender.join(kill_after_s)
    assert sender.is_alive(), "the stream ended before the kill"
    stop_service(proc, signal.SIGKILL)
    logged_at_kill = len(read_records((tmp_path / "log.jsonl").read_bytes())[0])
    proc = start_service(campaign, port, tmp_path / "serve.out")
    try:
        sender.join(120.0)
        assert not sender.is_alive(), "the stream did not finish within 2 minutes"
        rep = result["rep"]
        state = get_json(url + "/api/v1/state")
        status = get_json(url + "/api/v1/status")
        # a second replay of the same file: every message a duplicate, exit 0
        assert main(["replay", str(sim / "measurements.jsonl"), "--to", url,
                     "--token-file", str(campaign), "--speed", "max"]) == 0
        again = get_json(url + "/api/v1/status")["counters"]
    finally:
        stop_service(proc)
    n = len(sched.messages)
    assert 0 < logged_at_kill < n and status["replayed"] == logged_at_kill
    assert rep.accepted + rep.duplicates == n and not rep.refused and rep.retries > 0
    recs, _ = read_records((tmp_path / "log.jsonl").read_bytes())
    assert [r["message"] for r in recs] == sched.messages  # each acknowledged one, once
    assert again["duplicates"] - status["counters"]["duplicates"] == n
    trk = kiseki.Tracker.create(kiseki.read_sensors(sim / "sensors.toml"),
                                kiseki.read_initial(sim / "initial.toml"),
                                kiseki.read_vehicle(sim / "vehicle.toml"), reorder_window_s=2.0)
    for m in sched.messages:
        trk.add(m["sensor"], m["epoch"], ra_deg=m["ra_deg"], dec_deg=m["dec_deg"],
                sigma_arcsec=m["sigma_arcsec"])
    assert state["estimate"]["epoch_utc"] == trk.updates[-1].epoch_utc
    np.testing.assert_allclose(np.array(state["estimate"]["x"]), trk.updates[-1].x,
                               rtol=RELATIVE)
    np.testing.assert_allclose(np.array(state["estimate"]["p"]), trk.updates[-1].p,
                               rtol=RELATIVE)
