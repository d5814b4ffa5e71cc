"""CCSDS OEM reading and writing."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from astropy.time import Time, TimeDelta
from kvn_helpers import (
    Edit,
    append_lines,
    assert_located,
    delete_lines,
    parametrize_bad_cases,
    read_error,
    set_line,
    write_lines,
)

from kiseki.io.oem import OemSegment, read_oem, write_oem

one_microsecond = 1e-6  # s
one_micrometre = 1e-6  # m
one_micrometre_per_second = 1e-6  # m/s
# Covariances are written with 16 significant digits; compare to one part in 10**12.
covariance_relative_tolerance = 1e-12

BASE = """\
CCSDS_OEM_VERS = 2.0
COMMENT hand-written test ephemeris
CREATION_DATE = 2010-06-14T00:00:00
ORIGINATOR = TEST

META_START
OBJECT_NAME = HAYABUSA
OBJECT_ID = 2003-019A
CENTER_NAME = EARTH
REF_FRAME = GCRF
TIME_SYSTEM = TAI
START_TIME = 2010-164T13:51:34
USEABLE_START_TIME = 2010-164T13:51:34
USEABLE_STOP_TIME = 2010-164T13:51:36
STOP_TIME = 2010-06-13T13:51:36
INTERPOLATION = HERMITE
INTERPOLATION_DEGREE = 3
META_STOP

COMMENT accelerations on the first line are ignored
2010-06-13T13:51:34.000 6478.137 0.0 0.0 0.0 7.5 -1.25 0.001 0.002 0.003
2010-164T13:51:35.000Z 6478.1 7.5 -1.25 -0.0375 7.5 -1.25
2010-06-13T13:51:36.000 6478.0 15.0 -2.5 -7.5e-2 7.4999 -1.2501

COVARIANCE_START
EPOCH = 2010-06-13T13:51:34.000
COV_REF_FRAME = GCRF
1.0
0.1 4.0
0.0 0.0 9.0
1e-4 0.0 0.0 1e-6
0.0 2e-4 0.0 0.0 4e-6
0.0 0.0 3e-4 0.0 0.0 9e-6
COVARIANCE_STOP
""".splitlines()


def _write(tmp_path: Path, lines: list[str], name: str = "traj.oem") -> Path:
    return write_lines(tmp_path / name, lines)


def test_hand_written_file(tmp_path: Path) -> None:
    path = _write(tmp_path, BASE)
    (seg,) = read_oem(path)
    assert (seg.object_name, seg.object_id) == ("HAYABUSA", "2003-019A")
    assert (seg.center_name, seg.ref_frame, seg.time_system) == ("EARTH", "GCRF", "TAI")
    assert seg.source == str(path)
    # TAI - UTC = 34 s in 2010.
    expected = Time("2010-06-13T13:51:00", scale="utc") + TimeDelta([0, 1, 2], format="sec")
    assert seg.epochs.scale == "utc"
    np.testing.assert_allclose((seg.epochs - expected).to_value("s"), 0.0,
                               atol=one_microsecond)
    assert seg.states.shape == (3, 6)
    np.testing.assert_allclose(seg.states[0, :3], [6478137.0, 0.0, 0.0], atol=one_micrometre)
    np.testing.assert_allclose(seg.states[0, 3:], [0.0, 7500.0, -1250.0],
                               atol=one_micrometre_per_second)
    np.testing.assert_allclose(seg.states[2, 3:], [-75.0, 7499.9, -1250.1],
                               atol=one_micrometre_per_second)
    assert seg.covariances is not None and seg.covariance_epochs is not None
    assert seg.covariances.shape == (1, 6, 6)
    c = seg.covariances[0]
    # km^2 -> m^2, km^2/s -> m^2/s, km^2/s^2 -> m^2/s^2: all x 1e6.
    np.testing.assert_allclose(np.diag(c), [1e6, 4e6, 9e6, 1.0, 4.0, 9.0],
                               rtol=covariance_relative_tolerance)
    assert c[0, 1] == c[1, 0] == pytest.approx(1e5)
    assert c[4, 1] == c[1, 4] == pytest.approx(200.0)
    np.testing.assert_array_equal(c, c.T)
    np.testing.assert_allclose((seg.covariance_epochs - expected[0]).to_value("s"), 0.0,
                               atol=one_microsecond)


def test_frames_and_center_can_be_relaxed(tmp_path: Path) -> None:
    lines = set_line(9, "CENTER_NAME = MARS")(set_line(10, "REF_FRAME = ITRF")(BASE))
    lines = set_line(27, "COV_REF_FRAME = ITRF")(lines)
    (seg,) = read_oem(_write(tmp_path, lines), expect_center=None, expect_frames=None)
    assert (seg.center_name, seg.ref_frame) == ("MARS", "ITRF")
    (seg,) = read_oem(_write(tmp_path, lines), expect_center="Mars", expect_frames=["itrf"])
    assert seg.ref_frame == "ITRF"


BAD_CASES = [
    ("version-not-first", set_line(1, "ORIGINATOR = X"), 1, "CCSDS_OEM_VERS", "first line"),
    ("version-unsupported", set_line(1, "CCSDS_OEM_VERS = 9.0"), 1, "CCSDS_OEM_VERS",
     "unsupported OEM version"),
    ("wrong-body", set_line(9, "CENTER_NAME = MARS"), 9, "CENTER_NAME",
     "trajectory is for the wrong body"),
    ("frame", set_line(10, "REF_FRAME = ITRF"), 10, "REF_FRAME", "'ITRF' is not accepted"),
    ("time-system", set_line(11, "TIME_SYSTEM = MET"), 11, "TIME_SYSTEM", "'MET' is not supported"),
    ("missing-object-id", delete_lines(8), 17, "OBJECT_ID", "required"),
    ("missing-stop-time", delete_lines(15), 17, "STOP_TIME", "required"),
    ("bad-start-time", set_line(12, "START_TIME = soon"), 12, "START_TIME", "not a CCSDS epoch"),
    ("duplicate-keyword", set_line(16, "OBJECT_NAME = OTHER"), 16, "OBJECT_NAME", "twice"),
    ("missing-meta-stop", delete_lines(18), 20, "META_STOP", "missing META_STOP"),
    ("missing-meta-stop-eof", delete_lines(*range(18, 41)), 6, "META_STOP",
     "not closed"),
    ("malformed-number", set_line(22, "2010-164T13:51:35.000Z 6478.1 7.5 -1.25 -0.0375 7,5 -1.25"),
     22, None, "vy '7,5' is not a number"),
    ("nan-state", set_line(22, "2010-164T13:51:35.000Z 6478.1 nan -1.25 -0.0375 7.5 -1.25"),
     22, None, "not finite"),
    ("too-few-columns", set_line(22, "2010-164T13:51:35.000Z 6478.1 7.5 -1.25 -0.0375 7.5"),
     22, None, "found 6"),
    ("eight-columns", set_line(22, "2010-164T13:51:35.000Z 6478.1 7.5 -1.25 -0.0375 7.5 1 2"),
     22, None, "found 8"),
    ("bad-epoch", set_line(22, "2010-06-31T13:51:35 6478.1 7.5 -1.25 -0.0375 7.5 -1.25"),
     22, None, "day 31"),
    ("epochs-not-increasing", set_line(23, "2010-06-13T13:51:35 6478.0 15 -2.5 -0.075 7.5 -1.25"),
     23, None, "epochs must increase"),
    ("epochs-decreasing", set_line(23, "2010-06-13T13:51:30 6478.0 15 -2.5 -0.075 7.5 -1.25"),
     23, None, "epochs must increase"),
    ("no-ephemeris", delete_lines(21, 22, 23), 18, "META_STOP", "no ephemeris lines"),
    ("keyword-in-data", set_line(22, "EPOCH = 2010-06-13T13:51:35"), 22, "EPOCH",
     "in ephemeris data"),
    ("missing-covariance-stop", delete_lines(34), 25, "COVARIANCE_STOP", "not closed"),
    ("missing-covariance-stop-meta", set_line(34, "META_START"), 34, "COVARIANCE_STOP",
     "missing COVARIANCE_STOP"),
    ("covariance-row-length", set_line(29, "0.1 4.0 5.0"), 29, None, "must have 2 values"),
    ("covariance-short", delete_lines(33), 33, None, "5 of 6 rows"),
    ("covariance-number", set_line(30, "0.0 0.0 x"), 30, None, "is not a number"),
    ("covariance-negative-variance", set_line(30, "0.0 0.0 -9.0"), 30, None, "negative"),
    ("covariance-frame", set_line(27, "COV_REF_FRAME = RTN"), 27, "COV_REF_FRAME",
     "differs from REF_FRAME"),
    ("covariance-epoch", set_line(26, "EPOCH = 2010-06-13X13:51:34"), 26, "EPOCH",
     "not a CCSDS epoch"),
    ("covariance-empty", delete_lines(*range(26, 34)), 25, "COVARIANCE_START", "no matrices"),
    ("data-after-covariance", append_lines("2010-06-13T13:51:37 6478 0 0 0 7.5 0"), 35, None,
     "after COVARIANCE_STOP"),
    ("outside-segment", set_line(5, "2010-06-13T13:51:34 6478 0 0 0 7.5 0"), 5, None,
     "outside a segment"),
]


@parametrize_bad_cases(BAD_CASES)
def test_bad_input_is_located(tmp_path: Path, edit: Edit, line: int, field: str | None,
                              fragment: str) -> None:
    path = _write(tmp_path, edit(BASE), name="bad.oem")
    assert_located(read_oem, path, line, field, fragment)


def test_file_not_found_and_no_segments(tmp_path: Path) -> None:
    read_error(read_oem, tmp_path / "missing.oem", "file not found")
    path = _write(tmp_path, BASE[:4], name="header.oem")
    assert read_error(read_oem, path, "no segments").source == str(path)


def _sample_segments() -> list[OemSegment]:
    rng = np.random.default_rng(11)
    t0 = Time("2010-06-13T13:51:00", scale="utc")
    n, m = 20, 4
    epochs = t0 + TimeDelta(np.cumsum(rng.uniform(0.1, 1.0, n)), format="sec")
    states = np.hstack([rng.normal(0.0, 4.0e6, (n, 3)), rng.normal(0.0, 5.0e3, (n, 3))])
    a = rng.normal(size=(m, 6, 6)) * np.array([100.0, 100.0, 100.0, 1.0, 1.0, 1.0])[:, None]
    covariances = a @ a.swapaxes(1, 2)  # symmetric, positive definite
    with_cov = OemSegment(
        object_name="HAYABUSA", object_id="2003-019A", center_name="EARTH", ref_frame="GCRF",
        time_system="UTC", epochs=epochs, states=states, covariances=covariances,
        covariance_epochs=epochs[::5],
    )
    tt_epochs = (epochs[-1] + TimeDelta(np.arange(1, 6) * 0.5, format="sec")).tt
    without_cov = OemSegment(
        object_name="CAPSULE", object_id="2003-019B", center_name="EARTH",
        ref_frame="EME2000", time_system="TAI", epochs=tt_epochs, states=states[:5] * 0.5,
    )
    return [with_cov, without_cov]


def test_round_trip_with_covariances(tmp_path: Path) -> None:
    segments = _sample_segments()
    path = tmp_path / "round.oem"
    write_oem(path, segments, originator="UNIT-TEST", comments=("estimate", "second line"))
    back = read_oem(path)
    assert len(back) == 2
    for wrote, got in zip(segments, back, strict=True):
        for name in ("object_name", "object_id", "center_name", "ref_frame", "time_system"):
            assert getattr(got, name) == getattr(wrote, name)
        assert got.epochs.scale == "utc"
        np.testing.assert_allclose((got.epochs - wrote.epochs).to_value("s"), 0.0,
                                   atol=one_microsecond)
        np.testing.assert_allclose(got.states[:, :3], wrote.states[:, :3], rtol=0,
                                   atol=one_micrometre)
        np.testing.assert_allclose(got.states[:, 3:], wrote.states[:, 3:], rtol=0,
                                   atol=one_micrometre_per_second)
    got, wrote = back[0], segments[0]
    assert got.covariances is not None and wrote.covariances is not None
    assert got.covariance_epochs is not None and wrote.covariance_epochs is not None
    np.testing.assert_allclose(got.covariances, wrote.covariances,
                               rtol=covariance_relative_tolerance)
    np.testing.assert_allclose((got.covariance_epochs - wrote.covariance_epochs).to_value("s"),
                               0.0, atol=one_microsecond)
    assert back[1].covariances is None and back[1].covariance_epochs is None

    text = path.read_text(encoding="utf-8").splitlines()
    assert text[0] == "CCSDS_OEM_VERS = 2.0"
    assert {"COMMENT estimate", "COMMENT second line", "ORIGINATOR = UNIT-TEST"} <= set(text)
    assert text.count("COV_REF_FRAME = GCRF") == 4
    start = text.index("COVARIANCE_START")
    assert [len(row.split()) for row in text[start + 3: start + 9]] == [1, 2, 3, 4, 5, 6]


def test_writer_refuses_invalid_segments(tmp_path: Path) -> None:
    good = _sample_segments()[0]
    path = tmp_path / "out.oem"
    with pytest.raises(ValueError, match="no segments"):
        write_oem(path, [])
    with pytest.raises(ValueError, match="shape"):
        OemSegment("A", "B", "EARTH", "GCRF", "UTC", good.epochs, good.states[:, :3])
    with pytest.raises(ValueError, match="both"):
        OemSegment("A", "B", "EARTH", "GCRF", "UTC", good.epochs, good.states,
                   covariances=good.covariances)
    assert good.covariances is not None
    bad = good.covariances.copy()
    bad[0, 0, 1] += 1.0
    asymmetric = OemSegment("A", "B", "EARTH", "GCRF", "UTC", good.epochs, good.states,
                            covariances=bad, covariance_epochs=good.covariance_epochs)
    with pytest.raises(ValueError, match="symmetric"):
        write_oem(path, [asymmetric])
    unknown = OemSegment("A", "B", "EARTH", "GCRF", "MET", good.epochs, good.states)
    with pytest.raises(ValueError, match="time_system"):
        write_oem(path, [unknown])


def test_writer_errors_are_located(tmp_path: Path) -> None:
    """The writer's refusals are the located input error (file, field), like every reader's."""
    from kiseki.errors import InputError

    good = _sample_segments()[0]
    path = tmp_path / "out.oem"
    with pytest.raises(InputError) as caught:
        write_oem(path, [])
    assert caught.value.source == str(path)
    with pytest.raises(InputError) as caught:
        OemSegment("A", "B", "EARTH", "GCRF", "UTC", good.epochs, good.states[:, :3],
                   source="given.oem")
    assert (caught.value.source, caught.value.field) == ("given.oem", "OemSegment.states")
    cases = {
        "TIME_SYSTEM": OemSegment("A", "B", "EARTH", "GCRF", "MET", good.epochs, good.states),
        "X": OemSegment("A", "B", "EARTH", "GCRF", "UTC", good.epochs,
                        np.where(np.arange(6) == 2, np.nan, good.states)),
        "OBJECT_NAME": OemSegment("A\nB", "B", "EARTH", "GCRF", "UTC", good.epochs,
                                  good.states),
    }
    for keyword, seg in cases.items():
        with pytest.raises(InputError) as caught:
            write_oem(path, [seg])
        assert (caught.value.source, caught.value.field) == (str(path), keyword)
        assert str(caught.value).startswith(f"{path}, field '{keyword}': ")
    twice = Time([good.epochs[0], good.epochs[0]])
    with pytest.raises(InputError, match=r"field 'EPOCH'.*increase strictly") as caught:
        write_oem(path, [OemSegment("A", "B", "EARTH", "GCRF", "UTC", twice,
                                    good.states[:2])])
    assert caught.value.source == str(path)
