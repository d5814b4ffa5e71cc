"""Atomic product folders (issue 10 item 4): the old products or the complete new ones,
whatever stops a run."""

from __future__ import annotations

import json
import os
import signal

import pytest

from kiseki.apps import estimate as estimate_app
from kiseki.cli import main
from kiseki.errors import InputError
from kiseki.io import staging
from kiseki.io.staging import MARKER, staged_folder


def _old_products(path):
    with staged_folder(path, "old") as tmp:
        (tmp / "summary.json").write_text('{"status": "complete", "run": "old"}')
        (tmp / "stale.csv").write_text("x\n")
    return path


def test_a_products_folder_is_replaced_whole(tmp_path):
    out = _old_products(tmp_path / "out")
    with staged_folder(out, "new") as tmp:
        (tmp / "summary.json").write_text('{"status": "complete", "run": "new"}')
    assert sorted(p.name for p in out.iterdir()) == [MARKER, "summary.json"]
    assert json.loads((out / "summary.json").read_text())["run"] == "new"
    assert [p.name for p in tmp_path.iterdir()] == ["out"]  # no temporary folder left


@pytest.mark.parametrize("stop", [RuntimeError("disk full"), KeyboardInterrupt()])
def test_a_stopped_run_leaves_the_old_folder(tmp_path, stop):
    out = _old_products(tmp_path / "out")
    with pytest.raises(type(stop)), staged_folder(out, "new") as tmp:
        (tmp / "summary.json").write_text("{")
        raise stop
    assert json.loads((out / "summary.json").read_text())["run"] == "old"
    assert (out / "stale.csv").exists() and [p.name for p in tmp_path.iterdir()] == ["out"]


def test_a_failed_first_run_says_so(tmp_path):
    out = tmp_path / "out"
    with pytest.raises(ValueError), staged_folder(out, "kiseki estimate x"):
        raise ValueError("the smoother diverged at 13:52:01")
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "failed" and "diverged" in summary["error"]
    assert summary["command"] == "kiseki estimate x" and "kiseki_version" in summary


def test_someone_elses_folder_needs_force(tmp_path):
    (tmp_path / "mine.txt").write_text("keep me")
    with pytest.raises(InputError, match="--force"):
        staging.check_replaceable(tmp_path)
    staging.check_replaceable(tmp_path, force=True)
    empty = tmp_path / "empty"
    empty.mkdir()
    staging.check_replaceable(empty)  # an empty folder is no one's products


def test_old_products_left_aside_by_a_kill_are_put_back(tmp_path):
    out = _old_products(tmp_path / "out")
    aside = tmp_path / ".out.kiseki-old-999999999"  # a pid that cannot be alive
    os.rename(out, aside)
    dead_tmp = tmp_path / ".out.kiseki-999999999-abcd"
    dead_tmp.mkdir()
    staging._recover(out)
    assert json.loads((out / "summary.json").read_text())["run"] == "old"
    assert not aside.exists() and not dead_tmp.exists()


def test_sigterm_while_writing_keeps_the_old_products(tmp_path, monkeypatch, capsys):
    sim = tmp_path / "sim"
    assert main(["simulate", "hayabusa", "--out", str(sim)]) == 0
    out = _old_products(tmp_path / "est")
    real = estimate_app.write_estimate

    def write_then_terminated(prod, folder, plots=True):
        real(prod, folder, plots=plots)
        os.kill(os.getpid(), signal.SIGTERM)  # arrives as the last file is written

    monkeypatch.setattr(estimate_app, "write_estimate", write_then_terminated)
    code = main(["estimate", "--sensors", str(sim / "sensors.toml"), "--initial",
                 str(sim / "initial.toml"), "--vehicle", str(sim / "vehicle.toml"),
                 "--no-plots", "--out", str(out), str(sim / "measurements.tdm")])
    assert code == 128 + signal.SIGTERM
    assert "terminated (SIGTERM)" in capsys.readouterr().err
    assert json.loads((out / "summary.json").read_text())["run"] == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["est", "sim"]
