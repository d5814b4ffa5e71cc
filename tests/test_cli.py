"""The command line as a user runs it: study, simulate -> estimate, and bad input."""

import json
import subprocess
import sys

import numpy as np
import pytest

from kiseki.cli import main
from kiseki.io.oem import read_oem
from kiseki.io.trajectory_csv import read_trajectory_csv


def test_study_small(tmp_path, capsys):
    out = tmp_path / "study"
    assert main(["study", "hayabusa", "--runs", "3", "--rates", "1", "--sites", "1", "3",
                 "--out", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    configs = summary["configurations"]
    assert [c["sites"] for c in configs] == [1, 3]
    for c in configs:
        assert c["rate_hz"] == 1.0 and c["runs"] == 3
        assert len(c["since_first_s"]) == len(c["rms_position_m"]) == len(c["rms_velocity_m_s"])
        assert 0.0 <= c["nees_in_band_fraction"] <= 1.0
        assert "rejected_measurements" in c and "wall_time_s" in c
    for name in ("single_run.png", "rms_1hz.png", "nees_1hz.png", "density_scale.png",
                 "errors_3sites_1hz.csv"):
        assert (out / name).stat().st_size > 0
    assert "3 site(s)" in capsys.readouterr().out


@pytest.fixture(scope="module")
def simulated(tmp_path_factory):
    out = tmp_path_factory.mktemp("sim")
    assert main(["simulate", "hayabusa", "--out", str(out)]) == 0
    return out


def _estimate_args(sim, out, *tdm, sensors=None, initial=None, vehicle=None):
    return ["estimate", "--sensors", str(sensors or sim / "sensors.toml"),
            "--initial", str(initial or sim / "initial.toml"),
            "--vehicle", str(vehicle or sim / "vehicle.toml"), "--out", str(out),
            "--no-plots", *[str(t) for t in (tdm or [sim / "measurements.tdm"])]]


def test_simulate_then_estimate_round_trip(simulated, tmp_path):
    out = tmp_path / "est"
    assert main(_estimate_args(simulated, out)[:-2] + [str(simulated / "measurements.tdm")]
                ) == 0
    t_true, x_true, _ = read_trajectory_csv(simulated / "truth.csv")
    t_est, x_est, extra = read_trajectory_csv(out / "trajectory.csv")
    assert np.allclose((t_est - t_true).to_value("s"), 0.0, atol=1e-6)
    err = x_est - x_true
    sig = np.stack([extra[f"sigma_{c}"] for c in ("x_m", "y_m", "z_m")], axis=1)
    assert np.all(np.abs(err[-20:, :3]) < 4 * sig[-20:])
    assert np.linalg.norm(err[-1, :3]) < 200.0
    seg = read_oem(out / "trajectory.oem")[0]
    assert seg.states.shape == x_est.shape and seg.covariances.shape == (len(x_est), 6, 6)
    np.testing.assert_allclose(seg.states, x_est, atol=1e-5)
    summary = json.loads((out / "summary.json").read_text())
    assert set(summary["sensors"]) == {"COOBER_PEDY", "TARCOOLA", "WOOMERA"}
    assert (out / "residuals.csv").read_text().count("\n") == 1 + 3 * len(x_est)


def _expect_input_error(capsys, argv, *needles):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "kiseki: error: " in err
    for n in needles:
        assert n in err, err
    return err


def _edit(src, dst, old, new, count=1):
    text = src.read_text()
    assert old in text
    dst.write_text(text.replace(old, new, count))
    return dst


def test_malformed_toml(simulated, tmp_path, capsys):
    bad = tmp_path / "sensors.toml"
    bad.write_text("[[sensor]]\nid = 'A'\nlatitude_deg = = 3\n")
    _expect_input_error(capsys, _estimate_args(simulated, tmp_path / "o", sensors=bad),
                        "sensors.toml:3", "malformed TOML")


def test_negative_sigma(simulated, tmp_path, capsys):
    bad = _edit(simulated / "sensors.toml", tmp_path / "sensors.toml", "sigma_arcsec = 72.0",
                "sigma_arcsec = -72.0")
    _expect_input_error(capsys, _estimate_args(simulated, tmp_path / "o", sensors=bad),
                        "sensors.toml", "sensor[0].sigma_arcsec", "must be > 0")


def test_missing_initial_field(simulated, tmp_path, capsys):
    bad = _edit(simulated / "initial.toml", tmp_path / "initial.toml", "velocity_m_s",
                "speed_m_s")
    _expect_input_error(capsys, _estimate_args(simulated, tmp_path / "o", initial=bad),
                        "initial.toml", "velocity_m_s", "missing")


def test_malformed_tdm(simulated, tmp_path, capsys):
    bad = _edit(simulated / "measurements.tdm", tmp_path / "m.tdm", "DATA_START\n",
                "DATA_START\nthis is not a keyword line\n")
    _expect_input_error(capsys, _estimate_args(simulated, tmp_path / "o", bad), "m.tdm:")


def test_unknown_sensor(simulated, tmp_path, capsys):
    bad = _edit(simulated / "measurements.tdm", tmp_path / "m.tdm",
                "PARTICIPANT_1   = TARCOOLA", "PARTICIPANT_1   = NOWHERE")
    _expect_input_error(capsys, _estimate_args(simulated, tmp_path / "o", bad), "m.tdm",
                        "PARTICIPANT_1", "unknown sensor id 'NOWHERE'")


def _data_line(path, n, key):
    lines = path.read_text().splitlines()
    idx = [i for i, s in enumerate(lines) if s.startswith(key)][n]
    return idx, lines


def test_nan_and_out_of_range_angles(simulated, tmp_path, capsys):
    src = simulated / "measurements.tdm"
    for value, word in (("nan", "ANGLE_2"), ("95.0", "ANGLE_2")):
        idx, lines = _data_line(src, 3, "ANGLE_2")
        parts = lines[idx].split()
        lines[idx] = " ".join(parts[:-1] + [value])
        bad = tmp_path / "m.tdm"
        bad.write_text("\n".join(lines) + "\n")
        _expect_input_error(capsys, _estimate_args(simulated, tmp_path / "o", bad),
                            f"m.tdm:{idx + 1}", word)


def test_timestamps_out_of_order(simulated, tmp_path, capsys):
    idx, lines = _data_line(simulated / "measurements.tdm", 4, "ANGLE_1")
    lines[idx], lines[idx + 2] = lines[idx + 2], lines[idx]
    lines[idx + 1], lines[idx + 3] = lines[idx + 3], lines[idx + 1]
    bad = tmp_path / "m.tdm"
    bad.write_text("\n".join(lines) + "\n")
    err = _expect_input_error(capsys, _estimate_args(simulated, tmp_path / "o", bad), "m.tdm:")
    assert "order" in err or "increasing" in err


def test_site_that_never_sees_the_track(simulated, tmp_path, capsys):
    text = (simulated / "sensors.toml").read_text()
    bad = tmp_path / "sensors.toml"
    bad.write_text(text.replace("latitude_deg = -31.199", "latitude_deg = 31.199")
                   .replace("longitude_deg = 136.825", "longitude_deg = -43.175"))
    _expect_input_error(capsys, _estimate_args(simulated, tmp_path / "o", sensors=bad),
                        "WOOMERA", "never sees the track")


def test_scenario_errors(tmp_path, capsys):
    from importlib import resources

    text = resources.files("kiseki").joinpath("scenarios/hayabusa.toml").read_text()
    bad = tmp_path / "mine.toml"
    bad.write_text(text.replace("latitude_deg = -29.013", "latitude_deg = 29.013")
                   .replace("longitude_deg = 134.755", "longitude_deg = -45.245"))
    _expect_input_error(capsys, ["study", str(bad), "--runs", "1", "--out",
                                 str(tmp_path / "o")], "COOBER_PEDY", "never sees")
    bad.write_text(text.replace("sigma_arcsec = 72.0", "sigma_arcsec = -1.0"))
    _expect_input_error(capsys, ["study", str(bad), "--out", str(tmp_path / "o")],
                        "mine.toml", "sigma_arcsec")
    _expect_input_error(capsys, ["study", str(tmp_path / "absent.toml")], "absent.toml",
                        "no such scenario")


def test_exit_code_and_no_traceback_from_a_real_process(simulated, tmp_path):
    bad = _edit(simulated / "sensors.toml", tmp_path / "sensors.toml", "sigma_arcsec = 72.0",
                "sigma_arcsec = nan")
    proc = subprocess.run([sys.executable, "-m", "kiseki"]
                          + _estimate_args(simulated, tmp_path / "o", sensors=bad),
                          capture_output=True, text=True)
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    assert "sensors.toml" in proc.stderr


def test_round_trip_through_json_lines(simulated, tmp_path):
    """The simulated JSON lines carry microsecond epochs: they start at the initial state."""
    assert main(_estimate_args(simulated, tmp_path / "e", simulated / "measurements.jsonl")) == 0


@pytest.mark.parametrize("args, message", [
    (["simulate", "hayabusa", "--sites", "5"], "has 3 sensor(s), asked for 5"),
    (["simulate", "hayabusa", "--rate", "0"], "field '--rate'"),
    (["simulate", "hayabusa", "--run", "-1"], "field '--run'"),
])
def test_simulate_arguments(tmp_path, capsys, args, message):
    assert main([*args, "--out", str(tmp_path / "s")]) == 2
    assert message in capsys.readouterr().err


def test_output_folder_problems_are_caught_before_the_run(simulated, tmp_path, capsys):
    afile = tmp_path / "afile"
    afile.write_text("x")
    for out, message in ((afile, "exists and is not a folder"), ("", "must name a folder"),
                         (afile / "sub", "cannot write")):
        assert main(_estimate_args(simulated, out)) == 2
        assert message in capsys.readouterr().err


def test_the_same_data_twice_and_a_diverged_filter(simulated, tmp_path, capsys):
    args = _estimate_args(simulated, tmp_path / "e", simulated / "measurements.tdm",
                          simulated / "measurements.jsonl")
    assert main(args) == 2
    err = capsys.readouterr().err
    assert "two measurements at" in err and "measurements.jsonl:1" in err
    # An initial state ten minutes early: the filter cannot follow; outputs kept, exit 2.
    text = (simulated / "initial.toml").read_text()
    early = tmp_path / "early.toml"
    early.write_text(text.replace("13:51:", "13:41:", 1))
    assert main(_estimate_args(simulated, tmp_path / "e2", initial=early)) == 2
    err = capsys.readouterr().err
    assert "cannot be trusted" in err and (tmp_path / "e2" / "trajectory.csv").exists()


def test_compare_missing_and_binary_files(simulated, tmp_path, capsys):
    out = str(tmp_path / "c")
    assert main(["compare", str(tmp_path / "none.oem"), "--reference",
                 str(simulated / "truth.csv"), "--out", out]) == 2
    assert "file not found" in capsys.readouterr().err
    binary = tmp_path / "b.csv"
    binary.write_bytes(bytes(range(256)))
    assert main(["compare", str(simulated / "truth.csv"), "--reference", str(binary),
                 "--out", out]) == 2
    assert "not a text file" in capsys.readouterr().err


def test_typos_and_contradictions_in_input_files(simulated, tmp_path, capsys):
    vehicle = tmp_path / "v.toml"
    vehicle.write_text((simulated / "vehicle.toml").read_text().replace("mass_kg", "mas_kg"))
    assert main(_estimate_args(simulated, tmp_path / "e", vehicle=vehicle)) == 2
    assert "'mas_kg': unknown key; did you mean 'mass_kg'?" in capsys.readouterr().err
    vehicle.write_text((simulated / "vehicle.toml").read_text() + "diameter_m = 0.4\n")
    assert main(_estimate_args(simulated, tmp_path / "e", vehicle=vehicle)) == 2
    assert "not both" in capsys.readouterr().err
    initial = tmp_path / "i.toml"
    initial.write_text((simulated / "initial.toml").read_text() + "sigma_position_m = 1.0\n")
    assert main(_estimate_args(simulated, tmp_path / "e", initial=initial)) == 2
    assert "not both" in capsys.readouterr().err


def _exits(capsys, argv) -> tuple[int, str, str]:
    with pytest.raises(SystemExit) as caught:
        main(argv)
    out, err = capsys.readouterr()
    return caught.value.code, out, err


def test_version(capsys):
    from kiseki._version import __version__

    code, out, _ = _exits(capsys, ["--version"])
    assert code == 0 and out.strip() == f"kiseki {__version__}"


def test_a_mistyped_flag_or_command_gets_the_closest_name_of_that_command(capsys):
    code, _, err = _exits(capsys, ["estimate", "--senors", "s.toml", "--out", "o", "m.tdm"])
    assert code == 2
    assert "usage: kiseki estimate" in err and "usage: kiseki [-h]" not in err
    assert "kiseki estimate: error: unrecognized argument '--senors': did you mean " \
           "'--sensors'?" in err
    code, _, err = _exits(capsys, ["simulate", "hayabusa", "--ot", "x"])
    assert code == 2 and "did you mean '--out'?" in err  # before "--out is required"
    code, _, err = _exits(capsys, ["land", "est", "--out", "x", "--sampels=10"])
    assert code == 2 and "did you mean '--samples'?" in err
    code, _, err = _exits(capsys, ["compare", "a.oem", "--out", "x", "--zzzzzz"])
    assert code == 2 and "see kiseki compare --help" in err
    code, _, err = _exits(capsys, ["estmate", "--out", "x"])
    assert code == 2 and "unknown command 'estmate': did you mean 'estimate'?" in err
    # An abbreviation argparse takes is left to it, as is everything after "--".
    code, _, err = _exits(capsys, ["simulate", "--help-me"])
    assert code == 2 and "did you mean '--help'?" in err


def test_help_shows_the_defaults(capsys):
    expect = {"study": ["--runs", "30 for hayabusa", "(default: hayabusa)"],
              "estimate": ["(default: 0.9999)", "(default: 1000)", "(default: 0)",
                           "(default: iterated_smoother"],
              "land": ["(default: 1000)", "(default: 0)", "(default: sphere)"],
              "simulate": ["(default: 0)"],
              "replay": ["(default: 30.0)", "(default 1x)"]}
    for command, needles in expect.items():
        code, out, _ = _exits(capsys, [command, "--help"])
        text = " ".join(out.split())  # help wraps lines
        assert code == 0
        for needle in needles:
            assert needle in text, (command, needle)
        assert "(default: None)" not in text and "(default: False)" not in text
