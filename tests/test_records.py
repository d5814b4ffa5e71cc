"""One record parser and one epoch parser: a file line and a station's message are read
alike (kiseki.records, kiseki.epochs.parse_epoch), and the EME2000 frame is honoured on both
sides with the IERS frame bias."""

from __future__ import annotations

import json
import math
import warnings

import erfa
import numpy as np
import pytest

from kiseki.epochs import EpochOutOfRange, parse_epoch
from kiseki.errors import InputError
from kiseki.estimation.tracker import point_series
from kiseki.frames import EarthRotation
from kiseki.ingest import measurement_values
from kiseki.io.campaign import read_message_lines
from kiseki.io.jsonl import read_jsonl
from kiseki.measurements import unit_vector
from kiseki.records import Refusal
from kiseki.sensors import Sensor
from kiseki.service.client import schedule
from kiseki.service.protocol import parse_message

EPOCH = "2010-06-13T13:51:56.603429Z"
BASE = {"sensor": "S1", "epoch": EPOCH, "ra_deg": 168.74, "dec_deg": 2.74,
        "sigma_arcsec": 72.0}
ANCHOR = {"sensor": "ANCHOR", "epoch": "2010-06-13T13:51:50Z", "ra_deg": 10.0,
          "dec_deg": 20.0}
SITE = Sensor("S1", -31.2, 136.8, 160.0, 60.0)

#: (name, record, None if accepted else the reason the service gives)
CASES = [
    ("radec", BASE, None),
    ("radec_eme2000", {**BASE, "frame": "EME2000"}, None),
    ("radec_gcrs_named", {**BASE, "frame": "GCRS"}, None),
    ("epoch_without_z", {**BASE, "epoch": EPOCH[:-1]}, None),
    ("epoch_nanoseconds", {**BASE, "epoch": "2010-06-13T13:51:56.603429512Z"}, None),
    ("leap_second", {**BASE, "epoch": "2016-12-31T23:59:60.5Z"}, None),
    ("ra_negative_convention", {**BASE, "ra_deg": -191.26}, None),
    ("azel", {"sensor": "S1", "epoch": EPOCH, "az_deg": 200.0, "el_deg": 35.0}, None),
    ("bearing_sigma_deg", {"sensor": "S1", "epoch": EPOCH, "az_deg": 12.0, "sigma_deg": 2.0},
     None),
    ("flag_carried", {**BASE, "flag": "M"}, None),
    ("flag_exclude", {**BASE, "flag": "EXCLUDE"}, None),
    ("integer_sensor", {**BASE, "sensor": 7}, "malformed"),
    ("ra_minus_500", {**BASE, "ra_deg": -500.0}, "out_of_range"),
    ("unknown_key", {**BASE, "mag": 1.5}, "malformed"),
    ("dec_91", {**BASE, "dec_deg": 91.0}, "out_of_range"),
    ("ra_text", {**BASE, "ra_deg": "12"}, "malformed"),
    ("ra_true", {**BASE, "ra_deg": True}, "malformed"),
    ("ra_nan", {**BASE, "ra_deg": math.nan}, "malformed"),
    ("ra_huge_integer", {**BASE, "ra_deg": 10**400}, "malformed"),
    ("sigma_zero", {**BASE, "sigma_arcsec": 0.0}, "out_of_range"),
    ("sigma_below_floor", {**BASE, "sigma_arcsec": 1e-4}, "out_of_range"),
    ("sigma_deg_on_radec", {**BASE, "sigma_deg": 1.0}, "malformed"),
    ("frame_icrs", {**BASE, "frame": "ICRS"}, "malformed"),
    ("frame_on_azel", {"sensor": "S1", "epoch": EPOCH, "az_deg": 1.0, "el_deg": 2.0,
                       "frame": "EME2000"}, "malformed"),
    ("mixed_angles", {**BASE, "az_deg": 1.0}, "malformed"),
    ("flag_number", {**BASE, "flag": 3}, "malformed"),
    ("epoch_number", {**BASE, "epoch": 1276437116.6}, "malformed"),
    ("epoch_basic_form", {**BASE, "epoch": "20100613T135156"}, "malformed"),
    ("epoch_hour_only", {**BASE, "epoch": "2010-06-13T13"}, "malformed"),
    ("epoch_space", {**BASE, "epoch": "2010-06-13 13:51:56"}, "malformed"),
    ("epoch_not_a_leap_second", {**BASE, "epoch": "2015-01-01T23:59:60Z"}, "malformed"),
    ("epoch_bad_day", {**BASE, "epoch": "2010-02-30T00:00:00Z"}, "malformed"),
    ("epoch_beyond_tables", {**BASE, "epoch": "2999-01-01T00:00:00Z"}, "out_of_range"),
    ("no_epoch", {k: v for k, v in BASE.items() if k != "epoch"}, "malformed"),
]


def _line(rec: dict) -> str:
    return json.dumps(rec)  # NaN written as NaN, as Python's json reads it


def _read_file(tmp_path, rec: dict):
    """The file reader on an anchor line and ``rec`` (line 2): its series and warnings."""
    p = tmp_path / "m.jsonl"
    p.write_text(_line(ANCHOR) + "\n" + _line(rec) + "\n")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        series = read_jsonl(p)
    return p, {s.sensor_id: s for s in series}, caught


def _gcrs_values(ser, t_s, earth):
    """What the filter takes from a series: GCRS RA/Dec (rad) or a bearing."""
    return measurement_values(ser, SITE, earth, np.array([t_s]))


@pytest.mark.parametrize(("name", "rec", "reason"), CASES, ids=[c[0] for c in CASES])
def test_a_file_line_and_a_message_are_read_alike(tmp_path, name, rec, reason):
    """The same line through the service's parser and the file reader: refused with the
    same reason by one and dropped (file:line and the reason named) by the other, or
    accepted by both with the same values, the same epoch and the same direction in GCRS."""
    text = _line({**rec, "seq": 0})
    p, series, caught = _read_file(tmp_path, rec)
    assert "ANCHOR" in series  # the rest of the file is read
    if reason is not None:
        with pytest.raises(Refusal) as refused:
            parse_message(text)
        assert refused.value.reason == reason
        assert "S1" not in series
        (w,) = [str(c.message) for c in caught]
        assert f"{p}:2: {reason}: {refused.value.detail}" in w
        return
    msg = parse_message(text)
    assert not caught, [str(c.message) for c in caught]
    ser = series["S1"]
    assert len(ser.rows) == 1 and ser.rows[0] == 2 and ser.frame == msg.frame
    assert ser.kind == msg.kind
    assert ser.angle_1_deg[0] == msg.angle1_deg and 0.0 <= msg.angle1_deg < 360.0
    assert (ser.angle_2_deg is None) == (msg.angle2_deg is None)
    if msg.angle2_deg is not None:
        assert ser.angle_2_deg[0] == msg.angle2_deg
    assert (None if ser.sigma_arcsec is None else ser.sigma_arcsec[0]) == msg.sigma_arcsec
    assert bool(ser.excluded()[0]) == msg.exclude
    # the epoch: the service's tracker reads msg.epoch; the file the same instant
    live = point_series(msg.sensor, msg.epoch, **msg.tracker_kwargs())
    assert (live.epochs[0] - ser.epochs[0]).to_value("s") == 0.0
    assert abs(msg.epoch_unix_s - float(ser.epochs[0].unix)) < 1e-6  # float: 0.2 us at 1e9 s
    earth = EarthRotation.at(ser.epochs[0])
    _, from_file = _gcrs_values(ser, 0.0, earth)
    _, from_service = _gcrs_values(live, 0.0, earth)
    np.testing.assert_array_equal(from_file, from_service)


def test_a_long_line_is_too_large_on_both_sides(tmp_path):
    rec = {**BASE, "flag": "x" * 64, "sensor": "S" * 64}
    text = _line({**rec, "seq": 0}) + " " * 4096
    with pytest.raises(Refusal) as refused:
        parse_message(text)
    assert refused.value.reason == "too_large"
    p = tmp_path / "long.jsonl"
    p.write_text(_line(ANCHOR) + "\n" + text + "\n")
    with pytest.warns(UserWarning, match=r"long.jsonl:2: too_large"):
        (s,) = read_jsonl(p)
    assert s.sensor_id == "ANCHOR"


def test_a_file_with_nothing_usable_is_refused_naming_the_first_fault(tmp_path):
    p = tmp_path / "bad.jsonl"
    p.write_text(_line({**BASE, "sensor": 7}) + "\n{not json\n")
    with pytest.warns(UserWarning, match=r"2 line\(s\) dropped.*bad.jsonl:1.*bad.jsonl:2"), \
            pytest.raises(InputError, match=r"bad.jsonl: no usable.*line 1.*'sensor'"):
        read_jsonl(p)


def test_replay_reads_files_as_the_file_reader_does(tmp_path):
    """kiseki replay sends only what the service would accept: the refused line is dropped
    with its location, not sent to be refused."""
    p = tmp_path / "rec.jsonl"
    p.write_text("\n".join(map(_line, [ANCHOR, {**BASE, "ra_deg": -500.0}, BASE])) + "\n")
    with pytest.warns(UserWarning, match=r"rec.jsonl:2: out_of_range"):
        recs = read_message_lines([p])
    assert [r["_line"] for r in recs] == [1, 3]
    sched = schedule(recs)
    assert [m["sensor"] for m in sched.messages] == ["ANCHOR", "S1"]
    assert sched.offset_s[1] == pytest.approx(6.603429, abs=1e-6)


def test_the_one_epoch_parser():
    e = parse_epoch("2010-06-13T13:51:56.5Z")
    assert e.iso == "2010-06-13T13:51:56.5"
    assert e.unix_s == pytest.approx(float(e.time().unix), abs=1e-6)
    assert parse_epoch(" 2010-06-13T13:51:56.5 ").iso == e.iso  # spaces around: ignored
    with pytest.raises(EpochOutOfRange, match="Earth orientation"):
        parse_epoch("2999-01-01T00:00:00")
    assert parse_epoch("2999-01-01T00:00:00", covered=False).iso == "2999-01-01T00:00:00"
    for bad in ("2010-06-13T13:51:56,5", "J2010.5", "2010-06-13T13:51:56+01:00", "nan",
                "2010-06-13T24:00:00", None, float("nan")):
        with pytest.raises(InputError, match="epoch"):
            parse_epoch(bad, field="epoch")


def _bias_iau2000() -> np.ndarray:
    """The IERS 2003 frame bias (IAU 2000) from ERFA's three published offsets (``bi00``:
    dpsi_bias -41.775 mas, deps_bias -6.8192 mas, dalpha0 -14.6 mas), composed as SOFA's
    ``bp00`` does: ``rb = R1(-deps) R2(dpsi sin eps0) R3(dalpha0)``, eps0 84381.448"."""
    dpsi, deps, dra = erfa.bi00()
    eps0 = math.radians(84381.448 / 3600.0)
    return erfa.rx(-deps, erfa.ry(dpsi * math.sin(eps0), erfa.rz(dra, np.eye(3))))


@pytest.mark.parametrize("radec_deg", [(168.74, 2.74), (0.0, 89.0), (270.0, -45.0)])
def test_eme2000_differs_from_gcrs_by_the_frame_bias(tmp_path, radec_deg):
    """The same RA/Dec named EME2000 and GCRS, read from a file and from a message: the
    directions differ by the 23 mas frame bias of the IERS (ERFA's bi00 offsets, not
    kiseki's own matrix or its inverse)."""
    ra, dec = radec_deg
    rb = _bias_iau2000()
    u_j2000 = unit_vector(math.radians(ra), math.radians(dec))
    expect = rb.T @ u_j2000  # u_j2000 = rb u_gcrs
    got = {}
    for frame in ("GCRS", "EME2000"):
        rec = {**BASE, "ra_deg": ra, "dec_deg": dec, "frame": frame}
        p = tmp_path / f"{frame}.jsonl"
        p.write_text(_line(rec) + "\n")
        (ser,) = read_jsonl(p)
        msg = parse_message(_line({**rec, "seq": 0}))
        live = point_series(msg.sensor, msg.epoch, **msg.tracker_kwargs())
        earth = EarthRotation.at(ser.epochs[0])
        _, v_file = _gcrs_values(ser, 0.0, earth)
        _, v_live = _gcrs_values(live, 0.0, earth)
        np.testing.assert_array_equal(v_file, v_live)
        got[frame] = unit_vector(v_file[0, 0], v_file[0, 1])
    sep_mas = math.degrees(np.linalg.norm(np.cross(got["GCRS"], got["EME2000"]))) * 3.6e6
    # the bias is a rotation of about 23 mas; its effect on a direction is 7 to 23 mas
    assert 5.0 < sep_mas < 24.0, sep_mas
    # IAU 2000 (bi00) and IAU 2006 (bp06, kiseki's) biases agree to 0.2 uas: 1 uas = 4.8e-12
    np.testing.assert_allclose(got["EME2000"], expect, atol=4.8e-12)
    np.testing.assert_allclose(got["GCRS"], u_j2000, atol=1e-15)
