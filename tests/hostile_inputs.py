"""A catalogue of hostile inputs for every command, and seeded mutations of every reader's
files: what a careless or hostile user gives kiseki.

Each case is a name and a function ``(sim, est, work) -> argv`` that writes what it needs
into ``work`` and returns the command line (without ``kiseki``). ``sim`` is a folder written
by ``kiseki simulate hayabusa`` and ``est`` one written by ``kiseki estimate`` on it. Used by
``tests/test_hostile.py`` (in process, a time bound per case) and by
``benchmarks/bench_safety.py`` (real processes, timed).
"""

from __future__ import annotations

import os
import re
from collections.abc import Callable
from importlib import resources
from pathlib import Path

import numpy as np

DATA = Path(__file__).parent / "data"
ECSV = DATA / "simulated-5-network" / "2024-03-10T21_33_20_UFO_Muenchen.ecsv"

Builder = Callable[[Path, Path, Path], list[str]]


def hayabusa_toml() -> str:
    return resources.files("kiseki").joinpath("scenarios/hayabusa.toml").read_text("utf-8")


def estimate_args(sim: Path, out: Path, *files, sensors=None, initial=None) -> list[str]:
    return ["estimate", "--sensors", str(sensors or sim / "sensors.toml"), "--initial",
            str(initial or sim / "initial.toml"), "--vehicle", str(sim / "vehicle.toml"),
            "--no-plots", "--out", str(out), *[str(f) for f in files]]


def _tdm_with(sim: Path, work: Path, name: str, edit: Callable[[list[str]], None]) -> Path:
    lines = (sim / "measurements.tdm").read_text().split("\n")
    edit(lines)
    path = work / name
    path.write_text("\n".join(lines))
    return path


def _last_pair(lines: list[str]) -> list[int]:
    """Indices of the last ANGLE_1 / ANGLE_2 pair of the first segment."""
    stop = lines.index("DATA_STOP")
    return [stop - 2, stop - 1]


def _retime(lines: list[str], idx: list[int], old: str, new: str) -> None:
    for i in idx:
        lines[i] = lines[i].replace(old, new, 1)


def _hour_typo(sim, est, work):
    def edit(lines):
        idx = _last_pair(lines)
        hh = lines[idx[0]].split()[2][11:13]
        _retime(lines, idx, f"T{hh}:", f"T{int(hh) + 1:02d}:")
    return estimate_args(sim, work / "out", _tdm_with(sim, work, "hour.tdm", edit))


def _year_typo_tdm(sim, est, work):
    def edit(lines):
        _retime(lines, _last_pair(lines), "2010-", "2011-")
    return estimate_args(sim, work / "out", _tdm_with(sim, work, "year.tdm", edit))


def _year_typo_jsonl(sim, est, work):
    lines = (sim / "measurements.jsonl").read_text().split("\n")
    lines[30] = lines[30].replace('"2010-', '"2011-')
    path = work / "year.jsonl"
    path.write_text("\n".join(lines))
    return estimate_args(sim, work / "out", path)


def _segment_a_year_later(sim, est, work):
    text = (sim / "measurements.tdm").read_text()
    head, *segments = text.split("META_START")
    (work / "first.tdm").write_text("META_START".join([head, *segments[:-1]]))
    (work / "later.tdm").write_text(head + "META_START" + segments[-1].replace("2010-", "2011-"))
    return estimate_args(sim, work / "out", work / "first.tdm", work / "later.tdm")


def _sensors_with(sim: Path, work: Path, old: str, new: str) -> Path:
    path = work / "sensors.toml"
    path.write_text((sim / "sensors.toml").read_text().replace(old, new))
    return path


def _sigma_tiny(sim, est, work):
    s = _sensors_with(sim, work, "sigma_arcsec = 72.0", "sigma_arcsec = 1e-6")
    return estimate_args(sim, work / "out", sim / "measurements.tdm", sensors=s)


def _sigma_400_digits(sim, est, work):
    s = _sensors_with(sim, work, "sigma_arcsec = 72.0", "sigma_arcsec = " + "7" * 400)
    return estimate_args(sim, work / "out", sim / "measurements.tdm", sensors=s)


def _sensors_nested_deep(sim, est, work):
    s = _sensors_with(sim, work, "sigma_arcsec = 72.0",
                      "sigma_arcsec = " + "[" * 20_000 + "]" * 20_000)
    return estimate_args(sim, work / "out", sim / "measurements.tdm", sensors=s)


def _sensor_id_with_a_line_break(sim, est, work):
    s = _sensors_with(sim, work, 'id = "COOBER_PEDY"', 'id = "COOBER\\nPEDY"')
    return estimate_args(sim, work / "out", sim / "measurements.tdm", sensors=s)


def _initial_with(sim: Path, work: Path, edit: Callable[[str], str]) -> Path:
    path = work / "initial.toml"
    path.write_text(edit((sim / "initial.toml").read_text()))
    return path


def _initial_covariance_tiny(sim, est, work):
    i = _initial_with(sim, work, lambda t: re.sub(r"\b(1000000\.0|2500\.0)\b", "1e-20", t))
    return estimate_args(sim, work / "out", sim / "measurements.tdm", initial=i)


def _initial_underground(sim, est, work):
    def edit(text):
        m = re.search(r"position_m = \[([^\]]*)\]", text)
        r = np.array([float(v) for v in m.group(1).split(",")])
        r *= (np.linalg.norm(r) - 190e3) / np.linalg.norm(r)  # ~70 km below the surface
        return text.replace(m.group(0), "position_m = [" + ", ".join(
            repr(float(v)) for v in r) + "]")
    i = _initial_with(sim, work, edit)
    return estimate_args(sim, work / "out", sim / "measurements.tdm", initial=i)


def _track_file(sim: Path, work: Path, content: bytes) -> Path:
    """The simulation's sensors with the first one given as a track file of ``content``."""
    (work / "track.csv").write_bytes(content)
    path = work / "sensors.toml"
    path.write_text(re.sub(r'(id = "COOBER_PEDY"\n)latitude_deg.*\nlongitude_deg.*\n'
                           r"height_m.*\n", r'\1track = "track.csv"\n',
                           (sim / "sensors.toml").read_text()))
    return path


def _track_garbage(sim, est, work):
    s = _track_file(sim, work, np.random.default_rng(1).bytes(3000))
    return estimate_args(sim, work / "out", sim / "measurements.tdm", sensors=s)


def _track_header_only(sim, est, work):
    s = _track_file(sim, work, b"epoch_utc,latitude_deg,longitude_deg,height_m\n")
    return estimate_args(sim, work / "out", sim / "measurements.tdm", sensors=s)


def _scenario(work: Path, edit: Callable[[str], str], name: str = "scenario.toml") -> Path:
    path = work / name
    path.write_text(edit(hayabusa_toml()))
    return path


def _scenario_sigma_tiny(sim, est, work):
    p = _scenario(work, lambda t: re.sub(r"sigma_arcsec = [0-9.]+", "sigma_arcsec = 1e-6", t))
    return ["study", str(p), "--runs", "1", "--rates", "1", "--no-plots", "--out",
            str(work / "out")]


def _scenario_key(old: str, new: str) -> Builder:
    def build(sim, est, work):
        p = _scenario(work, lambda t: t.replace(old, new))
        return ["simulate", str(p), "--out", str(work / "out")]
    return build


def _scenario_max_step_tiny(sim, est, work):
    p = _scenario(work, lambda t: t.replace("max_step_s = 0.25", "max_step_s = 1e-9"))
    return ["study", str(p), "--no-plots", "--out", str(work / "out")]


def _compare_garbage_estimate(sim, est, work):
    (work / "est.csv").write_bytes(b"epoch_utc,x_m\n" + bytes(range(128, 256)) * 4)
    return ["compare", str(work / "est.csv"), "--reference", str(sim / "truth.csv"),
            "--no-plots", "--out", str(work / "out")]


def _compare_nan_reference(sim, est, work):
    lines = (sim / "truth.csv").read_text().split("\n")
    k = next(i for i, ln in enumerate(lines) if ln.startswith("epoch_utc")) + 3
    cells = lines[k].split(",")
    cells[1] = "nan"
    lines[k] = ",".join(cells)
    (work / "ref.csv").write_text("\n".join(lines))
    return ["compare", str(est / "trajectory.oem"), "--reference", str(work / "ref.csv"),
            "--no-plots", "--out", str(work / "out")]


def _compare_truncated(name: str, keep: int) -> Builder:
    """The estimate cut after its ``keep``-th line of data (a state line: the OEM's
    ephemeris comes before its covariances), on a clean line boundary, with the folder's
    ``summary.json`` beside it (a copy of the folder that stopped part-way)."""
    def build(sim, est, work):
        (work / "summary.json").write_bytes((est / "summary.json").read_bytes())
        lines = (est / name).read_text().split("\n")
        data = [i for i, ln in enumerate(lines) if ln[:1].isdigit()]
        (work / name).write_text("\n".join(lines[:data[keep] + 1]) + "\n")
        return ["compare", str(work / name), "--reference", str(sim / "truth.csv"),
                "--no-plots", "--out", str(work / "out")]
    return build


def _fifo(sim, est, work):
    os.mkfifo(work / "fifo.tdm")
    return estimate_args(sim, work / "out", work / "fifo.tdm")


def _not_kiseki_folder(sim, est, work):
    (work / "out").mkdir()
    (work / "out" / "thesis.tex").write_text("years of work\n")
    return estimate_args(sim, work / "out", sim / "measurements.tdm")


def _argv(*args: str, out: bool = True) -> Builder:
    def build(sim, est, work):
        return [*args, *(["--out", str(work / "out")] if out else [])]
    return build


#: The cases issue 10 lists, and a few of their relatives.
CATALOGUE: dict[str, Builder] = {
    "study --rates inf": _argv("study", "--rates", "inf", "--runs", "1", "--no-plots"),
    "simulate --run 1e20": _argv("simulate", "hayabusa", "--run", "99999999999999999999"),
    "study --sites 99": _argv("study", "--sites", "99", "--runs", "1", "--no-plots"),
    "study --density-perturbation inf": _argv("study", "stardust", "--runs", "1",
                                              "--density-perturbation", "inf", "--no-plots"),
    "study --runs 10000000": _argv("study", "--runs", "10000000", "--no-plots"),
    "simulate --rate 1e6": _argv("simulate", "hayabusa", "--rate", "1e6"),
    "study --rates 1e6": _argv("study", "--rates", "1e6", "--runs", "1", "--no-plots"),
    "scenario max_step_s 1e-9": _scenario_max_step_tiny,
    "scenario sigma 1e-6": _scenario_sigma_tiny,
    "scenario rate_hz": _scenario_key("rates_hz", "rate_hz"),
    "scenario [studdy]": _scenario_key("[study]", "[studdy]"),
    "scenario max_stp_s": _scenario_key("max_step_s", "max_stp_s"),
    "scenario site_counts 1.7": _scenario_key("site_counts = [1, 2, 3]", "site_counts = [1.7]"),
    "sensor sigma 1e-6": _sigma_tiny,
    "sensor sigma of 400 digits": _sigma_400_digits,
    "sensors TOML nested 20,000 deep": _sensors_nested_deep,
    "sensor id with a line break": _sensor_id_with_a_line_break,
    "initial covariance 1e-20": _initial_covariance_tiny,
    "initial 70 km underground": _initial_underground,
    "TDM last pair an hour late": _hour_typo,
    "TDM last pair a year late": _year_typo_tdm,
    "JSON line a year late": _year_typo_jsonl,
    "TDM segment a year late": _segment_a_year_later,
    "track file garbage": _track_garbage,
    "track file header only": _track_header_only,
    "compare garbage estimate": _compare_garbage_estimate,
    "compare NaN reference": _compare_nan_reference,
    "compare truncated CSV": _compare_truncated("trajectory.csv", 30),
    "compare truncated OEM": _compare_truncated("trajectory.oem", 30),
    "measurements /dev/zero": lambda sim, est, work: estimate_args(sim, work / "out",
                                                                   "/dev/zero"),
    "measurements FIFO": _fifo,
    "--out holds someone's files": _not_kiseki_folder,
}

#: Replacement tokens for numbers: the extremes a mutation tries.
TOKENS = ("nan", "inf", "-inf", "1e308", "-1e308", "0", "-0", "1.7", "99999999999999999999",
          "", "\"x\"", "1e-300")
_NUMBER = re.compile(r"-?\d+\.?\d*(?:[eE][-+]?\d+)?")


def mutate(data: bytes, seed: int) -> bytes:
    """One seeded mutation of a file: truncation, a number replaced by an extreme, a line
    deleted, duplicated or swapped, or bytes that are not UTF-8 inserted. The kind of damage
    is ``seed % 6`` (so six seeds try each on a file); where it strikes is drawn."""
    rng = np.random.default_rng([seed, len(data)])
    op = seed % 6
    lines = data.split(b"\n")
    if op == 0:
        return data[:int(rng.integers(0, max(1, len(data))))]
    if op == 1:
        text = data.decode("utf-8", errors="replace")
        found = list(_NUMBER.finditer(text))
        if found:
            m = found[int(rng.integers(len(found)))]
            token = TOKENS[int(rng.integers(len(TOKENS)))]
            return (text[:m.start()] + token + text[m.end():]).encode()
        return data
    i, j = (int(v) for v in rng.integers(0, len(lines), 2))
    if op == 2:
        del lines[i]
    elif op == 3:
        lines.insert(i, lines[i])
    elif op == 4:
        lines[i], lines[j] = lines[j], lines[i]
    else:
        at = int(rng.integers(0, max(1, len(data))))
        return data[:at] + bytes(rng.integers(128, 256, 6).astype(np.uint8)) + data[at:]
    return b"\n".join(lines)


def _mutated(kind: str, seed: int) -> Builder:
    """A case with one file of ``kind`` mutated, run through the command that reads it."""
    def build(sim, est, work):
        def put(src: Path, name: str) -> Path:
            path = work / name
            path.write_bytes(mutate(src.read_bytes(), seed))
            return path
        out = work / "out"
        if kind == "tdm":
            return estimate_args(sim, out, put(sim / "measurements.tdm", "m.tdm"))
        if kind == "jsonl":
            return estimate_args(sim, out, put(sim / "measurements.jsonl", "m.jsonl"))
        if kind == "ecsv":  # one station: read, then refused for want of a second (fast)
            return ["estimate", "--no-plots", "--out", str(out), str(put(ECSV, "m.ecsv"))]
        if kind == "sensors":
            return estimate_args(sim, out, sim / "measurements.tdm",
                                 sensors=put(sim / "sensors.toml", "s.toml"))
        if kind == "initial":
            return estimate_args(sim, out, sim / "measurements.tdm",
                                 initial=put(sim / "initial.toml", "i.toml"))
        if kind == "vehicle":
            args = estimate_args(sim, out, sim / "measurements.tdm")
            args[args.index("--vehicle") + 1] = str(put(sim / "vehicle.toml", "v.toml"))
            return args
        if kind == "scenario":
            src = work / "base.toml"
            src.write_text(hayabusa_toml())
            return ["simulate", str(put(src, "scenario.toml")), "--out", str(out)]
        if kind == "track":
            (work / "t0.csv").write_text(_TRACK)
            s = _track_file(sim, work, mutate(_TRACK.encode(), seed))
            return estimate_args(sim, out, sim / "measurements.tdm", sensors=s)
        if kind == "reference":
            return ["compare", str(est / "trajectory.oem"), "--reference",
                    str(put(sim / "truth.csv", "ref.csv")), "--no-plots", "--out", str(out)]
        if kind == "estimate-oem":
            return ["compare", str(put(est / "trajectory.oem", "e.oem")), "--reference",
                    str(sim / "truth.csv"), "--no-plots", "--out", str(out)]
        raise ValueError(kind)
    return build


#: A fixed site as a track (lat, lon, height at four epochs), for the track reader's fuzz.
_TRACK = "epoch_utc,latitude_deg,longitude_deg,height_m\n" + "".join(
    f"2010-06-13T13:{m:02d}:00,-29.013,134.755,220.0\n" for m in (50, 51, 53, 55))

KINDS = ("tdm", "jsonl", "ecsv", "sensors", "initial", "vehicle", "scenario", "track",
         "reference", "estimate-oem")
#: Mutations per reader (seeds 0 .. N-1): each kind of damage once.
MUTATIONS_PER_KIND = 6

FUZZ: dict[str, Builder] = {f"fuzz {k} {s}": _mutated(k, s) for k in KINDS
                            for s in range(MUTATIONS_PER_KIND)}
