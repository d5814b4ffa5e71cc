"""CCSDS TDM (angles) reading and writing."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from astropy.time import Time, TimeDelta
from kvn_helpers import (
    Edit,
    assert_located,
    chain,
    delete_lines,
    insert_line,
    parametrize_bad_cases,
    read_error,
    set_line,
    write_lines,
)

from kiseki.errors import InputError
from kiseki.io.tdm import TdmSegment, read_tdm, write_tdm

one_microsecond = 1e-6  # s
one_nanodegree = 1e-9  # deg
one_microdegree = 1e-6  # deg

# A valid file; the bad-input cases below edit it by (1-based) line number.
BASE = """\
CCSDS_TDM_VERS = 2.0
COMMENT hand-written test file
CREATION_DATE = 2010-06-14T00:00:00
ORIGINATOR = TEST

META_START
COMMENT sensor A
TIME_SYSTEM = UTC
PARTICIPANT_1 = CAM-A
PARTICIPANT_2 = HAYABUSA
MODE = SEQUENTIAL
PATH = 2,1
ANGLE_TYPE = RADEC
REFERENCE_FRAME = EME2000
META_STOP
DATA_START
ANGLE_1 = 2010-06-13T13:51:00.000 120.5
ANGLE_2 = 2010-06-13T13:51:00.000 -30.25
ANGLE_1 = 2010-06-13T13:51:00.500 120.6
ANGLE_2 = 2010-06-13T13:51:00.500 -30.20
DATA_STOP
""".splitlines()


def _write(tmp_path: Path, lines: list[str], name: str = "obs.tdm") -> Path:
    return write_lines(tmp_path / name, lines)


def _azel(*edits: Edit) -> Edit:
    """The base file as AZEL (REFERENCE_FRAME line kept as a comment: same numbering)."""
    return chain(set_line(13, "ANGLE_TYPE = AZEL"), set_line(14, "COMMENT no frame"), *edits)


def test_base_file_is_valid(tmp_path: Path) -> None:
    (seg,) = read_tdm(_write(tmp_path, BASE))
    assert seg.participant == "CAM-A"
    assert seg.lines.tolist() == [17, 19]


# (id, edit, line, field, message fragment)
BAD_CASES = [
    ("version-not-first", set_line(1, "ORIGINATOR = TEST"), 1, "CCSDS_TDM_VERS",
     "first line"),
    ("version-unsupported", set_line(1, "CCSDS_TDM_VERS = 3.0"), 1, "CCSDS_TDM_VERS",
     "unsupported TDM version"),
    ("bad-creation-date", set_line(3, "CREATION_DATE = yesterday"), 3, "CREATION_DATE",
     "not a CCSDS epoch"),
    ("angle-type", set_line(13, "ANGLE_TYPE = RANGE"), 13, "ANGLE_TYPE", "RADEC or AZEL"),
    ("radec-no-frame", delete_lines(14), 14, "REFERENCE_FRAME", "need a REFERENCE_FRAME"),
    ("radec-bad-frame", set_line(14, "REFERENCE_FRAME = ITRF"), 14, "REFERENCE_FRAME",
     "'ITRF' is not supported"),
    ("time-system", set_line(8, "TIME_SYSTEM = UT1"), 8, "TIME_SYSTEM", "'UT1' is not supported"),
    ("missing-participant", delete_lines(9), 14, "PARTICIPANT_1", "required"),
    ("missing-time-system", delete_lines(8), 14, "TIME_SYSTEM", "required"),
    ("duplicate-keyword", set_line(10, "PARTICIPANT_1 = CAM-B"), 10, "PARTICIPANT_1", "twice"),
    ("range-data", set_line(19, "RANGE = 2010-06-13T13:51:00.500 1000.0"), 19, "RANGE",
     "only angles"),
    ("unpaired-middle", delete_lines(18), 17, "ANGLE_1", "no ANGLE_2 at the same epoch"),
    ("unpaired-last", delete_lines(20), 19, "ANGLE_1", "no ANGLE_2 at the same epoch"),
    ("pair-epochs-differ", set_line(18, "ANGLE_2 = 2010-06-13T13:51:00.100 -30.25"), 17,
     "ANGLE_1", "no ANGLE_2"),
    ("angle2-unpaired",
     chain(delete_lines(17), set_line(18, "ANGLE_1 = 2010-06-13T13:51:00.600 1")),
     17, "ANGLE_2", "no ANGLE_1"),
    ("bad-month", set_line(17, "ANGLE_1 = 2010-13-13T13:51:00.000 120.5"), 17, "ANGLE_1",
     "month 13"),
    ("bad-day", set_line(17, "ANGLE_1 = 2010-02-30T13:51:00.000 120.5"), 17, "ANGLE_1",
     "day 30"),
    ("bad-hour", set_line(18, "ANGLE_2 = 2010-06-13T24:51:00.000 -30.25"), 18, "ANGLE_2",
     "hour"),
    ("bad-doy", set_line(17, "ANGLE_1 = 2010-366T13:51:00.000 120.5"), 17, "ANGLE_1",
     "day of year 366"),
    ("no-leap-second", set_line(17, "ANGLE_1 = 2010-06-13T23:59:60.000 120.5"), 17, "ANGLE_1",
     "leap second"),
    ("garbage-epoch", set_line(17, "ANGLE_1 = yesterday 120.5"), 17, "ANGLE_1",
     "not a CCSDS epoch"),
    ("three-tokens", set_line(17, "ANGLE_1 = 2010-06-13 13:51:00 120.5"), 17, "ANGLE_1",
     "expected '<epoch> <angle in deg>'"),
    ("bad-number", set_line(17, "ANGLE_1 = 2010-06-13T13:51:00.000 120.5deg"), 17, "ANGLE_1",
     "not a number"),
    ("nan", set_line(17, "ANGLE_1 = 2010-06-13T13:51:00.000 NaN"), 17, "ANGLE_1", "not finite"),
    ("inf", set_line(18, "ANGLE_2 = 2010-06-13T13:51:00.000 -inf"), 18, "ANGLE_2", "not finite"),
    ("overflow", set_line(18, "ANGLE_2 = 2010-06-13T13:51:00.000 1e999"), 18, "ANGLE_2",
     "not finite"),
    ("ra-360", set_line(17, "ANGLE_1 = 2010-06-13T13:51:00.000 360.0"), 17, "ANGLE_1",
     "right ascension 360 deg is outside [0, 360)"),
    ("ra-negative", set_line(19, "ANGLE_1 = 2010-06-13T13:51:00.500 -0.5"), 19, "ANGLE_1",
     "right ascension"),
    ("dec-too-high", set_line(18, "ANGLE_2 = 2010-06-13T13:51:00.000 90.5"), 18, "ANGLE_2",
     "declination 90.5 deg is outside [-90, 90]"),
    ("az-360", _azel(set_line(17, "ANGLE_1 = 2010-06-13T13:51:00.000 360")), 17, "ANGLE_1",
     "azimuth"),
    ("el-too-low", _azel(set_line(20, "ANGLE_2 = 2010-06-13T13:51:00.500 -90.01")), 20, "ANGLE_2",
     "elevation"),
    ("out-of-order", chain(set_line(19, "ANGLE_1 = 2010-06-13T13:50:59.000 120.6"),
                           set_line(20, "ANGLE_2 = 2010-06-13T13:50:59.000 -30.2")),
     19, "ANGLE_1", "timestamps out of order"),
    ("duplicated-epoch", chain(set_line(19, "ANGLE_1 = 2010-06-13T13:51:00.000 120.6"),
                               set_line(20, "ANGLE_2 = 2010-164T13:51:00Z -30.2")),
     19, "ANGLE_1", "timestamps out of order"),
    ("empty-data", delete_lines(17, 18, 19, 20), 16, "DATA_START", "no measurements"),
    ("missing-data-stop-eof", delete_lines(21), 16, "DATA_STOP", "missing DATA_STOP"),
    ("missing-data-stop-meta", set_line(21, "META_START"), 21, "DATA_STOP", "missing DATA_STOP"),
    ("missing-meta-stop", delete_lines(15), 15, "META_STOP", "missing META_STOP"),
    ("missing-data-start", delete_lines(16), 16, "DATA_START", "expected DATA_START"),
    ("data-before-segment", insert_line(5, "ANGLE_1 = 2010-06-13T13:51:00.000 120.5"), 5,
     "ANGLE_1", "outside a segment"),
    ("data-after-segment", insert_line(22, "ANGLE_2 = 2010-06-13T13:51:00.000 1.0"), 22,
     "ANGLE_2", "outside a segment"),
    ("data-start-without-meta", delete_lines(6, 7, 8, 9, 10, 11, 12, 13, 14, 15), 6, "DATA_START",
     "without a metadata block"),
    ("lowercase-keyword", set_line(17, "angle_1 = 2010-06-13T13:51:00.000 120.5"), 17, "angle_1",
     "upper-case"),
    ("bare-line-in-data", set_line(17, "2010-06-13T13:51:00.000 120.5"), 17, None,
     "expected 'ANGLE_1 = <epoch> <value>'"),
    ("bare-line-in-meta", set_line(11, "SEQUENTIAL"), 11, "SEQUENTIAL", "expected 'KEY = value'"),
]


@parametrize_bad_cases(BAD_CASES)
def test_bad_input_is_located(tmp_path: Path, edit: Edit, line: int, field: str | None,
                              fragment: str) -> None:
    path = _write(tmp_path, edit(BASE), name="bad.tdm")
    err = assert_located(read_tdm, path, line, field, fragment)
    if field is not None:
        assert f"field '{field}'" in str(err)


def test_file_not_found(tmp_path: Path) -> None:
    path = tmp_path / "missing.tdm"
    err = read_error(read_tdm, path, "file not found")
    assert err.source == str(path)
    assert "missing.tdm" in str(err)


def test_not_utf8(tmp_path: Path) -> None:
    path = tmp_path / "latin1.tdm"
    path.write_bytes("CCSDS_TDM_VERS = 2.0\nCOMMENT caf\xe9\n".encode("latin-1"))
    assert read_error(read_tdm, path, "not UTF-8").source == str(path)


def test_no_segments(tmp_path: Path) -> None:
    path = _write(tmp_path, BASE[:5], name="header-only.tdm")
    assert read_error(read_tdm, path, "no segments").source == str(path)


def test_empty_file(tmp_path: Path) -> None:
    path = _write(tmp_path, ["", "COMMENT nothing here"], name="empty.tdm")
    assert read_error(read_tdm, path, "empty").field == "CCSDS_TDM_VERS"


HAND_WRITTEN = """\
COMMENT comments may come before the version line
CCSDS_TDM_VERS = 1.0
CREATION_DATE = 2010-165T00:00:00
ORIGINATOR = WOOMERA

META_START
COMMENT first camera, TAI day-of-year epochs
TIME_SYSTEM = TAI
PARTICIPANT_1 = CAM-A
PARTICIPANT_2 = HAYABUSA
MODE = SEQUENTIAL
PATH = 2,1
ANGLE_TYPE = RADEC
REFERENCE_FRAME = ICRF
META_STOP

DATA_START
COMMENT first point
ANGLE_1 = 2010-164T13:51:34.000 -0.0
ANGLE_2 = 2010-164T13:51:34.000 -90.0
  COMMENT ANGLE_2 first in this pair
ANGLE_2 = 2010-164T13:51:34.250Z 12.75
ANGLE_1 = 2010-164T13:51:34.250Z 359.5

ANGLE_1 = 2010-06-13T13:51:35 10.125
ANGLE_2 = 2010-06-13T13:51:35 90.0
DATA_STOP

META_START
TIME_SYSTEM = GPS
PARTICIPANT_1 = CAM-B
ANGLE_TYPE = AZEL
META_STOP
DATA_START
ANGLE_1 = 2010-164T13:51:15.5 0.0
ANGLE_2 = 2010-164T13:51:15.5 -5.0
DATA_STOP
"""


def test_hand_written_file(tmp_path: Path) -> None:
    path = tmp_path / "hand.tdm"
    path.write_text(HAND_WRITTEN, encoding="utf-8")
    first, second = read_tdm(path)

    # TAI - UTC = 34 s throughout 2010; 2010-164 is 13 June.
    assert first.time_system == "TAI"
    assert first.epochs.scale == "utc"
    expected = Time(
        ["2010-06-13T13:51:00.000", "2010-06-13T13:51:00.250", "2010-06-13T13:51:01.000"],
        scale="utc",
    )
    dt = (first.epochs - expected).to_value("s")
    np.testing.assert_allclose(dt, 0.0, atol=one_microsecond)
    np.testing.assert_allclose(first.angle_1_deg, [0.0, 359.5, 10.125], atol=one_microdegree)
    np.testing.assert_allclose(first.angle_2_deg, [-90.0, 12.75, 90.0], atol=one_microdegree)
    assert not np.signbit(first.angle_1_deg[0])  # -0 read as 0
    assert first.lines.tolist() == [19, 23, 25]
    assert first.participant == "CAM-A"
    assert first.angle_type == "RADEC"
    assert first.reference_frame == "ICRF"
    assert first.source == str(path)
    assert first.metadata["PARTICIPANT_2"] == "HAYABUSA"
    assert first.metadata["PATH"] == "2,1"
    assert first.metadata["TIME_SYSTEM"] == "TAI"

    # GPS = TAI - 19 s, so UTC = GPS - 15 s in 2010.
    assert second.time_system == "GPS"
    assert second.angle_type == "AZEL"
    assert second.reference_frame is None
    dt = (second.epochs - Time("2010-06-13T13:51:00.5", scale="utc")).to_value("s")
    np.testing.assert_allclose(dt, 0.0, atol=one_microsecond)
    assert second.lines.tolist() == [35]


def test_utc_leap_second_epochs(tmp_path: Path) -> None:
    lines = BASE[:16] + [
        "ANGLE_1 = 2008-12-31T23:59:59.5 1.0",
        "ANGLE_2 = 2008-12-31T23:59:59.5 1.0",
        "ANGLE_1 = 2008-12-31T23:59:60.5 2.0",
        "ANGLE_2 = 2008-12-31T23:59:60.5 2.0",
        "ANGLE_1 = 2009-001T00:00:00.5 3.0",
        "ANGLE_2 = 2009-001T00:00:00.5 3.0",
        "DATA_STOP",
    ]
    (seg,) = read_tdm(_write(tmp_path, lines))
    steps = np.diff(seg.epochs.tai.mjd) * 86400.0
    np.testing.assert_allclose(steps, [1.0, 1.0], atol=one_microsecond)


def _sample_segments() -> list[TdmSegment]:
    rng = np.random.default_rng(7)
    t0 = Time("2010-06-13T13:51:00", scale="utc")
    offsets_a = np.cumsum(rng.uniform(0.05, 0.2, 40))
    offsets_b = np.cumsum(rng.uniform(0.05, 0.2, 25))
    radec = TdmSegment.create(
        "CAM-A", "RADEC", t0 + TimeDelta(offsets_a, format="sec"),
        rng.uniform(0.0, 360.0, 40), rng.uniform(-90.0, 90.0, 40),
        reference_frame="EME2000", time_system="UTC",
        metadata={"PARTICIPANT_2": "HAYABUSA"},
    )
    azel = TdmSegment.create(
        "CAM-B", "AZEL", t0 + TimeDelta(offsets_b, format="sec"),
        rng.uniform(0.0, 360.0, 25), rng.uniform(-90.0, 90.0, 25),
        time_system="TAI",
    )
    return [radec, azel]


def test_round_trip_two_sensors(tmp_path: Path) -> None:
    segments = _sample_segments()
    path = tmp_path / "round.tdm"
    write_tdm(path, segments, originator="UNIT-TEST", comments=["two sensors", "line 2"])
    back = read_tdm(path)
    assert len(back) == 2
    for wrote, got in zip(segments, back, strict=True):
        assert got.participant == wrote.participant
        assert got.angle_type == wrote.angle_type
        assert got.reference_frame == wrote.reference_frame
        assert got.time_system == wrote.time_system
        assert len(got) == len(wrote)
        dt = (got.epochs - wrote.epochs).to_value("s")
        np.testing.assert_allclose(dt, 0.0, atol=one_microsecond)
        np.testing.assert_allclose(got.angle_1_deg, wrote.angle_1_deg, atol=one_nanodegree)
        np.testing.assert_allclose(got.angle_2_deg, wrote.angle_2_deg, atol=one_nanodegree)

    radec, azel = back
    assert radec.metadata["PARTICIPANT_2"] == "HAYABUSA"
    assert azel.metadata["PARTICIPANT_2"] == "UNKNOWN"
    for seg in back:
        assert seg.metadata["MODE"] == "SEQUENTIAL"
        assert seg.metadata["PATH"] == "2,1"
    assert "REFERENCE_FRAME" not in azel.metadata
    assert azel.metadata["START_TIME"].startswith("2010-06-13T13:51:34.")  # TAI

    text = path.read_text(encoding="utf-8").splitlines()
    assert text[0] == "CCSDS_TDM_VERS = 2.0"
    assert "COMMENT two sensors" in text and "COMMENT line 2" in text
    assert "ORIGINATOR = UNIT-TEST" in text
    assert any(t.startswith("CREATION_DATE = ") for t in text)


def test_rewrite_of_read_file_is_stable(tmp_path: Path) -> None:
    path = tmp_path / "hand.tdm"
    path.write_text(HAND_WRITTEN, encoding="utf-8")
    first = read_tdm(path)
    again_path = tmp_path / "again.tdm"
    write_tdm(again_path, first)
    again = read_tdm(again_path)
    for a, b in zip(first, again, strict=True):
        defaults = {"PARTICIPANT_2": "UNKNOWN", "MODE": "SEQUENTIAL", "PATH": "2,1"}
        times = {"START_TIME": b.metadata["START_TIME"], "STOP_TIME": b.metadata["STOP_TIME"]}
        assert b.metadata == defaults | a.metadata | times
        np.testing.assert_allclose((b.epochs - a.epochs).to_value("s"), 0.0,
                                   atol=one_microsecond)
        np.testing.assert_allclose(b.angle_1_deg, a.angle_1_deg, atol=one_nanodegree)


def test_writer_wraps_right_ascension(tmp_path: Path) -> None:
    t = Time("2010-06-13T13:51:00", scale="utc") + TimeDelta([0.0, 1.0, 2.0], format="sec")
    seg = TdmSegment.create("CAM-A", "RADEC", t, [-1e-13, 359.99999999999, -10.0],
                            [0.0, 0.0, 0.0])
    path = tmp_path / "wrap.tdm"
    write_tdm(path, [seg])
    (back,) = read_tdm(path)
    np.testing.assert_allclose(back.angle_1_deg, [0.0, 0.0, 350.0], atol=one_nanodegree)


def test_create_and_writer_refuse_invalid_segments(tmp_path: Path) -> None:
    t = Time("2010-06-13T13:51:00", scale="utc") + TimeDelta([0.0, 1.0], format="sec")
    with pytest.raises(ValueError, match="angle_type"):
        TdmSegment.create("CAM-A", "XYZ", t, [1.0, 2.0], [1.0, 2.0])
    with pytest.raises(ValueError, match="reference_frame"):
        TdmSegment.create("CAM-A", "RADEC", t, [1.0, 2.0], [1.0, 2.0], reference_frame="ITRF")
    with pytest.raises(ValueError, match="time_system"):
        TdmSegment.create("CAM-A", "RADEC", t, [1.0, 2.0], [1.0, 2.0], time_system="UT1")
    with pytest.raises(ValueError, match="shape"):
        TdmSegment.create("CAM-A", "RADEC", t, [1.0, 2.0, 3.0], [1.0, 2.0])
    azel = TdmSegment.create("CAM-A", "AZEL", t, [1.0, 2.0], [1.0, 2.0])
    assert azel.reference_frame is None
    assert azel.lines.tolist() == [0, 0]

    path = tmp_path / "out.tdm"
    with pytest.raises(ValueError, match="no segments"):
        write_tdm(path, [])
    same = Time(["2010-06-13T13:51:00", "2010-06-13T13:51:00.0000001"], scale="utc")
    with pytest.raises(ValueError, match="increase strictly"):
        write_tdm(path, [TdmSegment.create("CAM-A", "AZEL", same, [1.0, 2.0], [1.0, 2.0])])
    with pytest.raises(ValueError, match=r"\[-90, 90\]"):
        write_tdm(path, [TdmSegment.create("CAM-A", "AZEL", t, [1.0, 2.0], [1.0, 91.0])])
    with pytest.raises(ValueError, match="finite"):
        write_tdm(path, [TdmSegment.create("CAM-A", "AZEL", t, [np.nan, 2.0], [1.0, 2.0])])


def test_writer_and_create_errors_are_located(tmp_path: Path) -> None:
    """The refusals are the located input error (file, field), like every reader's."""
    from kiseki.errors import InputError

    t = Time("2010-06-13T13:51:00", scale="utc") + TimeDelta([0.0, 1.0], format="sec")
    with pytest.raises(InputError) as caught:
        TdmSegment.create("CAM-A", "RADEC", t, [1.0, 2.0], [1.0, 2.0], reference_frame="ITRF")
    assert caught.value.field == "reference_frame"
    with pytest.raises(InputError) as caught:
        TdmSegment.create("CAM-A", "RADEC", t, [1.0, 2.0, 3.0], [1.0, 2.0])
    assert caught.value.field == "TdmSegment.angle_1_deg"
    path = tmp_path / "out.tdm"
    cases = {
        "ANGLE_2": TdmSegment.create("CAM-A", "AZEL", t, [1.0, 2.0], [1.0, 91.0]),
        "ANGLE_1": TdmSegment.create("CAM-A", "AZEL", t, [1.0, np.nan], [1.0, 2.0]),
        "PARTICIPANT_2": TdmSegment.create("CAM-A", "AZEL", t, [1.0, 2.0], [1.0, 2.0],
                                           metadata={"PARTICIPANT_2": " "}),
        "lower": TdmSegment.create("CAM-A", "AZEL", t, [1.0, 2.0], [1.0, 2.0],
                                   metadata={"lower": "x"}),
    }
    for keyword, seg in cases.items():
        with pytest.raises(InputError) as caught:
            write_tdm(path, [seg])
        assert (caught.value.source, caught.value.field) == (str(path), keyword)
    with pytest.raises(InputError, match="point 1"):
        write_tdm(path, [cases["ANGLE_2"]])


def _plain(seg: TdmSegment) -> tuple:
    """Everything a segment holds, comparable exactly."""
    return (seg.participant, seg.angle_type, seg.reference_frame, seg.time_system,
            seg.epochs.jd1.tolist(), seg.epochs.jd2.tolist(), seg.angle_1_deg.tolist(),
            None if seg.angle_2_deg is None else seg.angle_2_deg.tolist(),
            seg.lines.tolist(), seg.metadata, seg.source)


_VARIANTS = {
    "as kiseki writes": BASE,
    "tai, leading blanks, tabs": [ln.replace("UTC", "TAI") if ln.startswith("TIME") else
                                  "  " + ln.replace(" = ", "\t=  ") if ln.startswith("ANGLE")
                                  else ln for ln in BASE],
    "gps": [ln.replace("UTC", "GPS") for ln in BASE],
    "comment inside the data": BASE[:18] + ["COMMENT a star was lost"] + BASE[18:],
    "blank line inside the data": BASE[:18] + [""] + BASE[18:],
    "crlf": [ln + "\r" for ln in BASE],
    "z suffix": [ln.replace(".000 ", ".000Z ") for ln in BASE],
    "day of year": [ln.replace("2010-06-13T", "2010-164T") for ln in BASE],
    "bearing": _azel(delete_lines(18, 20))(BASE),
}


@pytest.mark.parametrize("name", list(_VARIANTS))
def test_data_blocks_read_at_once_equal_line_by_line(tmp_path: Path, monkeypatch,
                                                     name: str) -> None:
    """The data block read at once (one regular expression over the block) and line by line
    give the same segments, to the bit; a file of the plain form takes the fast way."""
    path = _write(tmp_path, _VARIANTS[name])
    from kiseki.io import tdm

    taken = []
    fast = tdm._TdmReader._fast_segment

    def spy(self, *args):
        out = fast(self, *args)
        taken.append(out is not None)
        return out

    monkeypatch.setattr(tdm._TdmReader, "_fast_segment", spy)
    at_once = [_plain(s) for s in read_tdm(path)]
    monkeypatch.setattr(tdm._TdmReader, "_fast_segment", lambda self, *a: None)
    by_line = [_plain(s) for s in read_tdm(path)]
    assert at_once == by_line
    plain = name in ("as kiseki writes", "tai, leading blanks, tabs", "gps", "bearing",
                     "crlf")
    assert taken == [plain]


def test_long_data_block_is_read_at_once(tmp_path: Path) -> None:
    """100,000 points of one camera, as kiseki writes them: read in well under a second
    (the line-by-line reading took 15 us a line; the block's line numbers stay exact)."""
    n = 100_000
    t = Time("2010-06-13T13:51:00", scale="utc") + TimeDelta(np.arange(n) / 1000.0,
                                                               format="sec")
    seg = TdmSegment("CAM-A", "RADEC", "EME2000", "UTC", t,
                     np.linspace(0.0, 359.0, n), np.linspace(-89.0, 89.0, n), np.zeros(n, int))
    path = tmp_path / "long.tdm"
    write_tdm(path, [seg])
    (back,) = read_tdm(path)
    np.testing.assert_allclose((back.epochs - t).to_value("s"), 0.0, atol=one_microsecond)
    np.testing.assert_allclose(back.angle_1_deg, seg.angle_1_deg, atol=one_nanodegree)
    text = path.read_text().split("\n")
    assert text[back.lines[-1] - 1].startswith("ANGLE_1 = ")
    assert text[back.lines[-1]].startswith("ANGLE_2 = ")
    assert text[back.lines[-1] + 1] == "DATA_STOP"


def _with_meta(*lines: str) -> list[str]:
    """BASE with metadata lines before META_STOP (line 15)."""
    return BASE[:14] + list(lines) + BASE[14:]


def test_angle_corrections_not_applied_are_added(tmp_path: Path) -> None:
    """CCSDS 503.0-B-2 3.3.4: CORRECTION_ANGLE_n is the correction "that has been added or
    should be added to the ANGLE_n data"; CORRECTIONS_APPLIED says which. Added once: the
    segment then says YES and reads back the same."""
    (plain,) = read_tdm(_write(tmp_path, BASE, "plain.tdm"))
    added = _with_meta("CORRECTION_ANGLE_1 = 0.06", "CORRECTION_ANGLE_2 = -0.03",
                       "CORRECTIONS_APPLIED = NO")
    (seg,) = read_tdm(_write(tmp_path, added, "no.tdm"))
    np.testing.assert_allclose(seg.angle_1_deg, plain.angle_1_deg + 0.06, atol=one_nanodegree)
    np.testing.assert_allclose(seg.angle_2_deg, plain.angle_2_deg - 0.03, atol=one_nanodegree)
    assert seg.metadata["CORRECTIONS_APPLIED"] == "YES"
    write_tdm(tmp_path / "again.tdm", [seg])
    (back,) = read_tdm(tmp_path / "again.tdm")
    np.testing.assert_allclose(back.angle_1_deg, seg.angle_1_deg, atol=one_nanodegree)
    already = [ln.replace("= NO", "= YES") for ln in added]
    (seg,) = read_tdm(_write(tmp_path, already, "yes.tdm"))
    np.testing.assert_allclose(seg.angle_1_deg, plain.angle_1_deg, atol=one_nanodegree)


def test_integration_reference_moves_epochs_to_mid_integration(tmp_path: Path) -> None:
    """An angle integrated over INTEGRATION_INTERVAL belongs to its middle: a START tag is
    half an interval early, an END tag half an interval late."""
    (plain,) = read_tdm(_write(tmp_path, BASE, "plain.tdm"))
    for ref, shift in (("START", 0.02), ("MIDDLE", 0.0), ("END", -0.02)):
        lines = _with_meta("INTEGRATION_INTERVAL = 0.04", f"INTEGRATION_REF = {ref}")
        (seg,) = read_tdm(_write(tmp_path, lines, f"{ref}.tdm"))
        np.testing.assert_allclose((seg.epochs - plain.epochs).to_value("s"), shift,
                                   atol=one_microsecond)
        assert seg.metadata["INTEGRATION_REF"] == "MIDDLE"


@pytest.mark.parametrize("extra, field, needle", [
    (("TIMETAG_REF = TRANSMIT",), "TIMETAG_REF", "received"),
    (("TIMETAG_REF = END",), "TIMETAG_REF", "expected TRANSMIT or RECEIVE"),
    (("RECEIVE_DELAY_1 = 0.001",), "RECEIVE_DELAY_1", "delays"),
    (("CORRECTION_ANGLE_1 = 0.06",), "CORRECTION_ANGLE_1", "CORRECTIONS_APPLIED"),
    (("CORRECTION_ANGLE_1 = 0.06", "CORRECTIONS_APPLIED = MAYBE"), "CORRECTIONS_APPLIED",
     "YES or NO"),
    (("CORRECTION_ABERRATION_YEARLY = 0.005", "CORRECTIONS_APPLIED = NO"),
     "CORRECTION_ABERRATION_YEARLY", "aberration"),
    (("INTEGRATION_INTERVAL = 0.04", "INTEGRATION_REF = LATE"), "INTEGRATION_REF",
     "START, MIDDLE or END"),
    (("CORRECTION_ANGLE_2 = 1.0", "CORRECTIONS_APPLIED = NO"), None, "[-90, 90]"),
])
def test_value_changing_keywords_kiseki_cannot_apply_are_refused(tmp_path, extra, field,
                                                                 needle) -> None:
    lines = _with_meta(*extra)
    if field is None:  # Dec of 89.5 + 1: out of range once corrected
        lines = [ln.replace("-30.25", "89.5") for ln in lines]
        field = "CORRECTION_ANGLE_2"
    line = 15 + [e.split(" =")[0] for e in extra].index(field)
    with pytest.raises(InputError) as info:
        read_tdm(_write(tmp_path, lines))
    assert info.value.line == line and info.value.field == field
    assert needle in str(info.value)


def test_zero_delays_and_receive_tags_are_read(tmp_path: Path) -> None:
    (plain,) = read_tdm(_write(tmp_path, BASE, "plain.tdm"))
    lines = _with_meta("TIMETAG_REF = RECEIVE", "RECEIVE_DELAY_1 = 0.0",
                       "TRANSMIT_DELAY_2 = 0", "CORRECTION_RANGE = 12.0")
    (seg,) = read_tdm(_write(tmp_path, lines))
    np.testing.assert_array_equal(seg.angle_1_deg, plain.angle_1_deg)
