"""CCSDS Tracking Data Message (TDM), KVN form (CCSDS 503.0-B-2): angle data only.

kiseki reads and writes the two angle observables of a TDM: ``ANGLE_1`` and ``ANGLE_2``, which
are right ascension and declination (``ANGLE_TYPE = RADEC``) or azimuth and elevation
(``ANGLE_TYPE = AZEL``), in degrees. Every other data keyword (``RANGE``, ``DOPPLER_*``, ...)
is refused with a located :class:`~kiseki.errors.InputError`, so that a file is never read
half-way without notice.

A file holds one or more segments, each a metadata block (``META_START`` ... ``META_STOP``)
followed by a data block (``DATA_START`` ... ``DATA_STOP``). Epochs in a file are in the
segment's ``TIME_SYSTEM`` (UTC, TAI, TT or GPS); in memory they are astropy
:class:`~astropy.time.Time` objects in the UTC scale.

This module also holds the small KVN helpers (file reading, line splitting, epoch and number
parsing, epoch formatting) that :mod:`kiseki.io.oem` shares.
"""

from __future__ import annotations

import calendar
import math
import re
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from datetime import date, timedelta
from decimal import Decimal
from os import PathLike
from pathlib import Path

import numpy as np
from astropy.time import Time, TimeDelta

from kiseki import epochs as _epochs  # noqa: F401  (configures astropy offline first)
from kiseki.errors import InputError

__all__ = ["TdmSegment", "read_tdm", "write_tdm"]

# --------------------------------------------------------------------------------------------
# KVN helpers shared with kiseki.io.oem
# --------------------------------------------------------------------------------------------

#: GPS time runs a constant 19 s behind TAI (TAI - GPS = 19 s).
GPS_MINUS_TAI_S = -19.0

#: CCSDS time system name -> astropy scale in which calendar text in that system is parsed.
#: GPS calendar text is parsed as TAI and shifted by :data:`GPS_MINUS_TAI_S`.
TIME_SYSTEM_SCALES: dict[str, str] = {
    "UTC": "utc",
    "TAI": "tai",
    "TT": "tt",
    "GPS": "tai",
    "TDB": "tdb",
    "TCB": "tcb",
    "TCG": "tcg",
}

_EPOCH_RE = re.compile(
    r"^(?P<year>\d{4})-(?:(?P<month>\d{2})-(?P<day>\d{2})|(?P<doy>\d{3}))"
    r"T(?P<hour>\d{2}):(?P<minute>\d{2}):(?P<second>\d{2}(?:\.\d+)?)Z?$"
)
_NUMBER_RE = re.compile(r"^[+-]?(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][+-]?\d+)?$")
_NON_FINITE = {"nan", "+nan", "-nan", "inf", "+inf", "-inf", "infinity", "+infinity", "-infinity"}
_KEYWORD_RE = re.compile(r"^[A-Z][A-Z0-9_]*$")

#: Decimals of seconds written in epochs (microseconds).
EPOCH_DECIMALS = 6


@dataclass(frozen=True)
class KvnLine:
    """One content line of a KVN file (not blank, not ``COMMENT``).

    Attributes
    ----------
    number:
        1-based line number in the file.
    keyword:
        The keyword left of ``=``, or the whole line for a bare word (``META_START``) or for a
        line of plain values (OEM ephemeris data); ``None`` for the latter.
    value:
        The text right of ``=`` (stripped), or ``None`` when the line has no ``=``.
    text:
        The stripped line.
    """

    number: int
    keyword: str | None
    value: str | None
    text: str


def read_kvn_lines(path: str | PathLike[str]) -> list[KvnLine]:
    """Read a KVN file into its content lines, skipping blank and ``COMMENT`` lines.

    Raises
    ------
    InputError
        If the file is missing, unreadable or not UTF-8, or a ``KEY = value`` line has a
        keyword that is not upper-case letters, digits and underscores.
    """
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8-sig")
    except FileNotFoundError as exc:
        raise InputError("file not found", source=p) from exc
    except UnicodeDecodeError as exc:
        raise InputError(f"file is not UTF-8 text ({exc.reason} at byte {exc.start})",
                         source=p) from exc
    except OSError as exc:
        raise InputError(f"cannot read file ({exc.strerror or exc})", source=p) from exc
    out: list[KvnLine] = []
    # Split on "\n" only: str.splitlines also breaks on form feeds etc., which would make
    # line numbers disagree with what an editor shows.
    for number, raw in enumerate(text.split("\n"), start=1):
        stripped = raw.strip()
        if not stripped:
            continue
        if stripped.startswith("COMMENT") and (len(stripped) == 7 or stripped[7].isspace()):
            continue
        if "=" in stripped:
            key, _, value = stripped.partition("=")
            key = key.strip()
            if not _KEYWORD_RE.match(key):
                raise InputError(
                    f"malformed keyword '{key}' (expected KEY = value with an upper-case "
                    "CCSDS keyword)",
                    source=p, line=number, field=key or None,
                )
            out.append(KvnLine(number, key, value.strip(), stripped))
        elif _KEYWORD_RE.match(stripped):
            out.append(KvnLine(number, stripped, None, stripped))
        else:
            out.append(KvnLine(number, None, None, stripped))
    return out


def parse_number(
    token: str, *, what: str, source: str, line: int, field: str | None = None
) -> float:
    """Parse one finite decimal number (``12``, ``-1.5``, ``3.2e-4``).

    Raises :class:`InputError` (naming ``what``) for text that is not a number or not finite.
    """
    if token.lower() in _NON_FINITE:
        raise InputError(f"{what} is not finite ({token})", source=source, line=line,
                         field=field)
    if not _NUMBER_RE.match(token):
        raise InputError(f"{what} '{token}' is not a number", source=source, line=line,
                         field=field)
    value = float(token)
    if not math.isfinite(value):
        raise InputError(f"{what} is not finite ({token})", source=source, line=line,
                         field=field)
    return value


@dataclass(frozen=True)
class CalendarEpoch:
    """An epoch as written in a file, in the file's time system (validated, not converted).

    Attributes
    ----------
    key:
        ``(year, day_of_year, hour, minute, second)`` with an exact :class:`~decimal.Decimal`
        second; comparing keys orders epochs of one time system (leap seconds included).
    isot:
        The same instant as ``YYYY-MM-DDThh:mm:ss[.f]`` text for astropy.
    text:
        The epoch as written.
    """

    key: tuple[int, int, int, int, Decimal]
    isot: str
    text: str


def _is_leap_second_day(year: int, month: int, day: int) -> bool:
    """True when the UTC day ends with a positive leap second (from astropy's leap table)."""
    start = date(year, month, day)
    t0 = Time(start.isoformat(), format="iso", scale="utc")
    t1 = Time((start + timedelta(days=1)).isoformat(), format="iso", scale="utc")
    return round(float((t1.tai - t0.tai).to_value("s"))) == 86401


def parse_epoch(
    text: str, time_system: str, *, source: str, line: int, field: str | None = None
) -> CalendarEpoch:
    """Validate a CCSDS epoch ``YYYY-MM-DDThh:mm:ss[.f][Z]`` or ``YYYY-DDDThh:mm:ss[.f][Z]``.

    A second of 60 (leap second) is accepted only in UTC at 23:59 of a day that has one.
    """
    m = _EPOCH_RE.match(text)

    def bad(why: str) -> InputError:
        return InputError(
            f"epoch '{text}' {why} (expected YYYY-MM-DDThh:mm:ss[.fff] or "
            "YYYY-DDDThh:mm:ss[.fff])",
            source=source, line=line, field=field,
        )

    if m is None:
        raise bad("is not a CCSDS epoch")
    year = int(m["year"])
    if m["doy"] is not None:
        doy = int(m["doy"])
        if not 1 <= doy <= (366 if calendar.isleap(year) else 365):
            raise bad(f"has day of year {doy} outside {year}")
        d = date(year, 1, 1) + timedelta(days=doy - 1)
        month, day = d.month, d.day
    else:
        month, day = int(m["month"]), int(m["day"])
        if not 1 <= month <= 12:
            raise bad(f"has month {month}")
        if not 1 <= day <= calendar.monthrange(year, month)[1]:
            raise bad(f"has day {day}, not in {year}-{month:02d}")
        doy = date(year, month, day).timetuple().tm_yday
    hour, minute = int(m["hour"]), int(m["minute"])
    second = Decimal(m["second"])
    if hour > 23 or minute > 59:
        raise bad("has an hour above 23 or a minute above 59")
    if second >= 60:
        leap_ok = (
            second < 61
            and time_system == "UTC"
            and (hour, minute) == (23, 59)
            and _is_leap_second_day(year, month, day)
        )
        if not leap_ok:
            raise bad("has seconds of 60 or more where there is no UTC leap second")
    isot = f"{year:04d}-{month:02d}-{day:02d}T{hour:02d}:{minute:02d}:{m['second']}"
    return CalendarEpoch((year, doy, hour, minute, second), isot, text)


def epochs_to_utc(
    epochs: Sequence[CalendarEpoch], time_system: str, *, source: str, lines: Sequence[int],
    field: str | None = None,
) -> Time:
    """Convert validated calendar epochs in ``time_system`` to one UTC :class:`Time` array."""
    scale = TIME_SYSTEM_SCALES[time_system]
    try:
        t = Time([e.isot for e in epochs], format="isot", scale=scale)
    except ValueError:  # pragma: no cover - parse_epoch validates first; locate just in case
        for e, number in zip(epochs, lines, strict=True):
            try:
                Time(e.isot, format="isot", scale=scale)
            except ValueError as exc:
                raise InputError(f"epoch '{e.text}' cannot be read", source=source,
                                 line=number, field=field) from exc
        raise
    if time_system == "GPS":
        t = t + TimeDelta(-GPS_MINUS_TAI_S, format="sec")
    return t.utc


def format_epochs(t: Time, time_system: str) -> list[str]:
    """ISO epochs ``YYYY-MM-DDThh:mm:ss.ffffff`` of ``t`` in ``time_system``."""
    t = Time(t)
    if time_system == "GPS":
        shown = t.tai + TimeDelta(GPS_MINUS_TAI_S, format="sec")
    else:
        shown = getattr(t, TIME_SYSTEM_SCALES[time_system])
    shown = shown.copy()
    shown.precision = EPOCH_DECIMALS
    return [str(s) for s in np.atleast_1d(shown.isot)]


def check_increasing(texts: Sequence[str], what: str) -> None:
    """Raise ValueError unless fixed-width ISO ``texts`` increase strictly (as written)."""
    for i in range(1, len(texts)):
        if texts[i] <= texts[i - 1]:
            raise ValueError(
                f"{what}: epochs must increase strictly as written (with {EPOCH_DECIMALS} "
                f"decimals); {texts[i]} follows {texts[i - 1]}"
            )


def header_lines(message: str, originator: str, comments: Iterable[str]) -> list[str]:
    """Version 2.0 KVN header lines: version, comments, CREATION_DATE (now, UTC), ORIGINATOR."""
    check_value(originator, "ORIGINATOR")
    created = Time.now().utc
    created.precision = 3
    out = [f"CCSDS_{message}_VERS = 2.0"]
    out += comment_lines(comments)
    out += [f"CREATION_DATE = {created.isot}", f"ORIGINATOR = {originator}"]
    return out


def comment_lines(comments: Iterable[str]) -> list[str]:
    """``COMMENT`` lines, one per line of each comment."""
    if isinstance(comments, str):
        comments = [comments]
    return [f"COMMENT {part}".rstrip() for c in comments for part in str(c).splitlines()]


def check_value(value: str, keyword: str) -> None:
    """Raise ValueError for a KVN value that cannot be written on one line."""
    if not isinstance(value, str) or not value.strip() or "\n" in value or "\r" in value:
        raise ValueError(f"{keyword}: expected a non-empty one-line text, got {value!r}")


# --------------------------------------------------------------------------------------------
# TDM
# --------------------------------------------------------------------------------------------

ANGLE_TYPES = ("RADEC", "AZEL")
RADEC_FRAMES = ("EME2000", "ICRF", "GCRF")
TDM_TIME_SYSTEMS = ("UTC", "TAI", "TT", "GPS")
TDM_VERSIONS = ("1.0", "2.0")
REQUIRED_METADATA = ("TIME_SYSTEM", "PARTICIPANT_1", "ANGLE_TYPE")
HEADER_KEYWORDS = ("CREATION_DATE", "ORIGINATOR", "MESSAGE_ID")

#: PARTICIPANT_2 written when none is given: the observed object (PATH = 2,1).
DEFAULT_TARGET = "UNKNOWN"

#: Decimals of degrees written for angles (1e-10 deg, for a 1e-9 deg round trip).
ANGLE_DECIMALS = 10

_ANGLE_NAMES = {
    "RADEC": ("right ascension", "declination"),
    "AZEL": ("azimuth", "elevation"),
}

# Metadata keywords written first, in the order of CCSDS 503.0-B-2 table 3-3.
_METADATA_ORDER = (
    "TRACK_ID", "DATA_TYPES", "TIME_SYSTEM", "START_TIME", "STOP_TIME",
    "PARTICIPANT_1", "PARTICIPANT_2", "PARTICIPANT_3", "PARTICIPANT_4", "PARTICIPANT_5",
    "MODE", "PATH", "PATH_1", "PATH_2",
)


@dataclass(frozen=True, eq=False)
class TdmSegment:
    """One TDM segment of angle measurements from one sensor.

    Attributes
    ----------
    participant:
        ``PARTICIPANT_1``: the sensor identifier.
    angle_type:
        ``"RADEC"`` (right ascension, declination) or ``"AZEL"`` (azimuth, elevation).
    reference_frame:
        ``REFERENCE_FRAME`` of RADEC angles (``EME2000``, ``ICRF`` or ``GCRF``); ``None`` for
        AZEL.
    time_system:
        ``TIME_SYSTEM`` of the epochs in the file (``UTC``, ``TAI``, ``TT`` or ``GPS``).
    epochs:
        ``(N,)`` measurement epochs, UTC scale.
    angle_1_deg:
        ``(N,)`` right ascension or azimuth [deg].
    angle_2_deg:
        ``(N,)`` declination or elevation [deg].
    lines:
        ``(N,)`` 1-based line number of each point's ``ANGLE_1`` record (0 when not from a
        file).
    metadata:
        Every metadata keyword of the segment with its value as written.
    source:
        The file the segment was read from (``""`` when not from a file).
    """

    participant: str
    angle_type: str
    reference_frame: str | None
    time_system: str
    epochs: Time
    angle_1_deg: np.ndarray
    angle_2_deg: np.ndarray
    lines: np.ndarray
    metadata: dict[str, str] = field(default_factory=dict)
    source: str = ""

    def __post_init__(self) -> None:
        if not isinstance(self.epochs, Time) or self.epochs.ndim != 1:
            raise ValueError("TdmSegment.epochs: expected a 1-D astropy Time")
        n = self.epochs.size
        for name in ("angle_1_deg", "angle_2_deg", "lines"):
            if np.shape(getattr(self, name)) != (n,):
                raise ValueError(
                    f"TdmSegment.{name}: expected shape ({n},) like epochs, "
                    f"got {np.shape(getattr(self, name))}"
                )

    def __len__(self) -> int:
        return int(self.epochs.size)

    @classmethod
    def create(
        cls,
        participant: str,
        angle_type: str,
        epochs: Time,
        angle_1_deg: np.ndarray | Sequence[float],
        angle_2_deg: np.ndarray | Sequence[float],
        reference_frame: str | None = "EME2000",
        time_system: str = "UTC",
        metadata: Mapping[str, str] | None = None,
    ) -> TdmSegment:
        """Build a segment in code (``lines`` all 0, ``source`` empty).

        Parameters
        ----------
        participant:
            Sensor identifier (``PARTICIPANT_1``).
        angle_type:
            ``"RADEC"`` or ``"AZEL"``.
        epochs:
            ``(N,)`` epochs in any astropy scale; stored as UTC.
        angle_1_deg, angle_2_deg:
            ``(N,)`` RA and Dec, or azimuth and elevation [deg].
        reference_frame:
            Frame of RADEC angles (``EME2000``, ``ICRF``, ``GCRF``); ignored (stored as
            ``None``) for AZEL.
        time_system:
            Time system for writing epochs (``UTC``, ``TAI``, ``TT``, ``GPS``).
        metadata:
            Further metadata keywords to write (e.g. ``PARTICIPANT_2``).

        Raises
        ------
        ValueError
            For an unknown angle type, frame or time system, or mismatched lengths.
        """
        if angle_type not in ANGLE_TYPES:
            raise ValueError(f"angle_type: expected one of {ANGLE_TYPES}, got {angle_type!r}")
        if time_system not in TDM_TIME_SYSTEMS:
            raise ValueError(
                f"time_system: expected one of {TDM_TIME_SYSTEMS}, got {time_system!r}"
            )
        if angle_type == "AZEL":
            reference_frame = None
        elif reference_frame not in RADEC_FRAMES:
            raise ValueError(
                f"reference_frame: expected one of {RADEC_FRAMES}, got {reference_frame!r}"
            )
        t = Time(epochs).utc.reshape(-1)
        return cls(
            participant=participant,
            angle_type=angle_type,
            reference_frame=reference_frame,
            time_system=time_system,
            epochs=t,
            angle_1_deg=np.asarray(angle_1_deg, dtype=float).reshape(-1),
            angle_2_deg=np.asarray(angle_2_deg, dtype=float).reshape(-1),
            lines=np.zeros(len(t), dtype=int),
            metadata=dict(metadata or {}),
            source="",
        )


@dataclass
class _Record:
    """One ``ANGLE_n = epoch value`` data line."""

    keyword: str
    epoch: CalendarEpoch
    value: float
    line: int


class _TdmReader:
    """State machine over the content lines of one TDM file."""

    def __init__(self, source: str) -> None:
        self.source = source

    def error(self, message: str, line: int | None = None, field: str | None = None
              ) -> InputError:
        return InputError(message, source=self.source, line=line, field=field)

    def read(self, lines: list[KvnLine]) -> list[TdmSegment]:
        if not lines:
            raise self.error("file is empty (expected CCSDS_TDM_VERS = 2.0 first)",
                             field="CCSDS_TDM_VERS")
        first = lines[0]
        if first.keyword != "CCSDS_TDM_VERS" or first.value is None:
            raise self.error(
                f"expected 'CCSDS_TDM_VERS = 2.0' as the first line, found '{first.text}'",
                line=first.number, field="CCSDS_TDM_VERS",
            )
        if first.value not in TDM_VERSIONS:
            raise self.error(
                f"unsupported TDM version '{first.value}' (expected 1.0 or 2.0)",
                line=first.number, field="CCSDS_TDM_VERS",
            )
        segments: list[TdmSegment] = []
        i = 1
        in_header = True
        while i < len(lines):
            ln = lines[i]
            if ln.keyword == "META_START" and ln.value is None:
                in_header = False
                meta, i = self._metadata(lines, i)
                segment, i = self._data(lines, i, meta)
                segments.append(segment)
                continue
            if in_header and ln.keyword in HEADER_KEYWORDS and ln.value is not None:
                if ln.keyword == "CREATION_DATE":
                    parse_epoch(ln.value, "UTC", source=self.source, line=ln.number,
                                field=ln.keyword)
                i += 1
                continue
            if ln.keyword == "DATA_START":
                raise self.error("DATA_START without a metadata block before it "
                                 "(expected META_START ... META_STOP)", line=ln.number,
                                 field="DATA_START")
            name = f"'{ln.keyword}'" if ln.keyword else f"'{ln.text}'"
            raise self.error(
                f"{name} is outside a segment (expected META_START)",
                line=ln.number, field=ln.keyword,
            )
        if not segments:
            raise self.error("no segments in file (expected META_START ... META_STOP, "
                             "DATA_START ... DATA_STOP)")
        return segments

    def _metadata(self, lines: list[KvnLine], i: int) -> tuple[dict[str, str], int]:
        """Read from META_START at ``i`` to META_STOP; return metadata and the next index."""
        start = lines[i]
        meta: dict[str, str] = {}
        where: dict[str, int] = {}
        i += 1
        while i < len(lines):
            ln = lines[i]
            if ln.keyword == "META_STOP" and ln.value is None:
                self._check_metadata(meta, where, ln.number)
                return meta, i + 1
            if ln.keyword in ("META_START", "DATA_START", "DATA_STOP"):
                raise self.error(
                    f"missing META_STOP: metadata block from line {start.number} ends with "
                    f"'{ln.text}'",
                    line=ln.number, field="META_STOP",
                )
            if ln.value is None:
                raise self.error(f"expected 'KEY = value' in metadata, found '{ln.text}'",
                                 line=ln.number, field=ln.keyword)
            assert ln.keyword is not None
            if ln.keyword in meta:
                raise self.error(f"metadata keyword given twice (first at line "
                                 f"{where[ln.keyword]})", line=ln.number, field=ln.keyword)
            meta[ln.keyword] = ln.value
            where[ln.keyword] = ln.number
            i += 1
        raise self.error(f"missing META_STOP: metadata block from line {start.number} is not "
                         "closed", line=start.number, field="META_STOP")

    def _check_metadata(self, meta: dict[str, str], where: dict[str, int], stop_line: int
                        ) -> None:
        for key in REQUIRED_METADATA:
            if key not in meta:
                raise self.error("required metadata keyword is missing", line=stop_line,
                                 field=key)
        if meta["TIME_SYSTEM"] not in TDM_TIME_SYSTEMS:
            raise self.error(
                f"TIME_SYSTEM '{meta['TIME_SYSTEM']}' is not supported (expected one of "
                f"{', '.join(TDM_TIME_SYSTEMS)})",
                line=where["TIME_SYSTEM"], field="TIME_SYSTEM",
            )
        angle_type = meta["ANGLE_TYPE"]
        if angle_type not in ANGLE_TYPES:
            raise self.error(
                f"ANGLE_TYPE '{angle_type}' is not supported (expected RADEC or AZEL)",
                line=where["ANGLE_TYPE"], field="ANGLE_TYPE",
            )
        if angle_type == "RADEC":
            if "REFERENCE_FRAME" not in meta:
                raise self.error("RADEC angles need a REFERENCE_FRAME (EME2000, ICRF or GCRF)",
                                 line=stop_line, field="REFERENCE_FRAME")
            if meta["REFERENCE_FRAME"] not in RADEC_FRAMES:
                raise self.error(
                    f"REFERENCE_FRAME '{meta['REFERENCE_FRAME']}' is not supported for RADEC "
                    "(expected EME2000, ICRF or GCRF)",
                    line=where["REFERENCE_FRAME"], field="REFERENCE_FRAME",
                )

    def _data(self, lines: list[KvnLine], i: int, meta: dict[str, str]
              ) -> tuple[TdmSegment, int]:
        """Read DATA_START ... DATA_STOP from index ``i``; return the segment and next index."""
        if i >= len(lines):
            raise self.error("missing DATA_START after META_STOP", line=lines[-1].number,
                             field="DATA_START")
        start = lines[i]
        if start.keyword != "DATA_START" or start.value is not None:
            raise self.error(f"expected DATA_START after META_STOP, found '{start.text}'",
                             line=start.number, field="DATA_START")
        time_system = meta["TIME_SYSTEM"]
        angle_type = meta["ANGLE_TYPE"]
        names = _ANGLE_NAMES[angle_type]
        points: list[tuple[_Record, _Record]] = []
        pending: _Record | None = None
        i += 1
        while i < len(lines):
            ln = lines[i]
            if ln.keyword == "DATA_STOP" and ln.value is None:
                if pending is not None:
                    raise self._unpaired(pending)
                if not points:
                    raise self.error(f"data segment from line {start.number} has no "
                                     "measurements", line=start.number, field="DATA_START")
                return self._segment(points, meta, angle_type, time_system), i + 1
            if ln.keyword in ("META_START", "META_STOP", "DATA_START"):
                raise self.error(
                    f"missing DATA_STOP: data block from line {start.number} ends with "
                    f"'{ln.text}'",
                    line=ln.number, field="DATA_STOP",
                )
            if ln.value is None:
                raise self.error(
                    f"expected 'ANGLE_1 = <epoch> <value>' or 'ANGLE_2 = ...', found "
                    f"'{ln.text}'",
                    line=ln.number, field=ln.keyword,
                )
            if ln.keyword not in ("ANGLE_1", "ANGLE_2"):
                raise self.error(
                    f"data keyword '{ln.keyword}' is not supported: only angles "
                    "(ANGLE_1, ANGLE_2) are read",
                    line=ln.number, field=ln.keyword,
                )
            rec = self._record(ln, time_system, names)
            if pending is None:
                if points and rec.epoch.key <= points[-1][0].epoch.key:
                    prev = points[-1][0]
                    raise self.error(
                        f"timestamps out of order: {rec.epoch.text} is not after "
                        f"{prev.epoch.text} (line {prev.line})",
                        line=rec.line, field=rec.keyword,
                    )
                pending = rec
            elif rec.keyword != pending.keyword and rec.epoch.key == pending.epoch.key:
                pair = (pending, rec) if pending.keyword == "ANGLE_1" else (rec, pending)
                points.append(pair)
                pending = None
            else:
                raise self._unpaired(pending)
            i += 1
        raise self.error(f"missing DATA_STOP: data block from line {start.number} is not "
                         "closed", line=start.number, field="DATA_STOP")

    def _unpaired(self, rec: _Record) -> InputError:
        other = "ANGLE_2" if rec.keyword == "ANGLE_1" else "ANGLE_1"
        return self.error(
            f"{rec.keyword} at {rec.epoch.text} has no {other} at the same epoch next to it",
            line=rec.line, field=rec.keyword,
        )

    def _record(self, ln: KvnLine, time_system: str, names: tuple[str, str]) -> _Record:
        assert ln.keyword is not None and ln.value is not None
        parts = ln.value.split()
        if len(parts) != 2:
            raise self.error(f"expected '<epoch> <angle in deg>', found '{ln.value}'",
                             line=ln.number, field=ln.keyword)
        epoch = parse_epoch(parts[0], time_system, source=self.source, line=ln.number,
                            field=ln.keyword)
        first = ln.keyword == "ANGLE_1"
        name = names[0] if first else names[1]
        value = parse_number(parts[1], what=name, source=self.source, line=ln.number,
                             field=ln.keyword)
        if first:
            if value == 0.0:
                value = 0.0  # accept -0 as 0
            if not 0.0 <= value < 360.0:
                raise self.error(f"{name} {value:g} deg is outside [0, 360) deg",
                                 line=ln.number, field=ln.keyword)
        elif not -90.0 <= value <= 90.0:
            raise self.error(f"{name} {value:g} deg is outside [-90, 90] deg",
                             line=ln.number, field=ln.keyword)
        return _Record(ln.keyword, epoch, value, ln.number)

    def _segment(self, points: list[tuple[_Record, _Record]], meta: dict[str, str],
                 angle_type: str, time_system: str) -> TdmSegment:
        lines = [a1.line for a1, _ in points]
        epochs = epochs_to_utc([a1.epoch for a1, _ in points], time_system,
                               source=self.source, lines=lines, field="ANGLE_1")
        return TdmSegment(
            participant=meta["PARTICIPANT_1"],
            angle_type=angle_type,
            reference_frame=meta.get("REFERENCE_FRAME") if angle_type == "RADEC" else None,
            time_system=time_system,
            epochs=epochs,
            angle_1_deg=np.array([a1.value for a1, _ in points], dtype=float),
            angle_2_deg=np.array([a2.value for _, a2 in points], dtype=float),
            lines=np.array(lines, dtype=int),
            metadata=dict(meta),
            source=self.source,
        )


def read_tdm(path: str | PathLike[str]) -> list[TdmSegment]:
    """Read the angle segments of a CCSDS TDM file in KVN form.

    Parameters
    ----------
    path:
        The ``.tdm`` file.

    Returns
    -------
    list[TdmSegment]
        One entry per ``META_START ... DATA_STOP`` segment, in file order; epochs in UTC,
        angles in degrees.

    Raises
    ------
    InputError
        For every malformed, unsupported or out-of-range content, naming the file, the line
        and the keyword.
    """
    source = str(path)
    return _TdmReader(source).read(read_kvn_lines(path))


def _segment_lines(seg: TdmSegment, index: int) -> list[str]:
    """KVN lines of one segment (META and DATA blocks)."""
    what = f"segment {index} ({seg.participant})"
    if seg.angle_type not in ANGLE_TYPES:
        raise ValueError(f"{what}: angle_type must be RADEC or AZEL, got {seg.angle_type!r}")
    if seg.time_system not in TDM_TIME_SYSTEMS:
        raise ValueError(f"{what}: time_system must be one of {TDM_TIME_SYSTEMS}, "
                         f"got {seg.time_system!r}")
    if seg.angle_type == "RADEC" and seg.reference_frame not in RADEC_FRAMES:
        raise ValueError(f"{what}: RADEC needs reference_frame in {RADEC_FRAMES}, "
                         f"got {seg.reference_frame!r}")
    if len(seg) == 0:
        raise ValueError(f"{what}: no measurements to write")
    a1 = np.asarray(seg.angle_1_deg, dtype=float)
    a2 = np.asarray(seg.angle_2_deg, dtype=float)
    if not (np.all(np.isfinite(a1)) and np.all(np.isfinite(a2))):
        raise ValueError(f"{what}: angles must be finite")
    if np.any(np.abs(a2) > 90.0):
        raise ValueError(f"{what}: angle_2_deg must lie in [-90, 90] deg")
    # Same direction, written in [0, 360); values that would print as 360 are written as 0.
    a1 = np.mod(a1, 360.0)
    a1 = np.where(np.round(a1, ANGLE_DECIMALS) >= 360.0, 0.0, a1) + 0.0
    a2 = a2 + 0.0  # no "-0.0"

    epochs = format_epochs(seg.epochs, seg.time_system)
    check_increasing(epochs, what)

    meta: dict[str, str] = {
        "TIME_SYSTEM": seg.time_system,
        "START_TIME": epochs[0],
        "STOP_TIME": epochs[-1],
        "PARTICIPANT_1": seg.participant,
        "PARTICIPANT_2": DEFAULT_TARGET,
        "MODE": "SEQUENTIAL",
        "PATH": "2,1",
    }
    for key, value in seg.metadata.items():
        if key in ("TIME_SYSTEM", "PARTICIPANT_1", "ANGLE_TYPE", "REFERENCE_FRAME"):
            continue  # the dataclass fields rule
        meta[key] = value
    meta["ANGLE_TYPE"] = seg.angle_type
    if seg.reference_frame is not None:
        meta["REFERENCE_FRAME"] = seg.reference_frame
    elif "REFERENCE_FRAME" in seg.metadata:
        meta["REFERENCE_FRAME"] = seg.metadata["REFERENCE_FRAME"]
    ordered = [k for k in _METADATA_ORDER if k in meta] + [
        k for k in meta if k not in _METADATA_ORDER
    ]
    width = max(len(k) for k in ordered)
    out = ["META_START"]
    for key in ordered:
        if not _KEYWORD_RE.match(key):
            raise ValueError(f"{what}: metadata keyword {key!r} is not an upper-case CCSDS "
                             "keyword")
        check_value(meta[key], key)
        out.append(f"{key:<{width}} = {meta[key]}")
    out += ["META_STOP", "DATA_START"]
    for e, v1, v2 in zip(epochs, a1, a2, strict=True):
        out.append(f"ANGLE_1 = {e} {v1:.{ANGLE_DECIMALS}f}")
        out.append(f"ANGLE_2 = {e} {v2:.{ANGLE_DECIMALS}f}")
    out.append("DATA_STOP")
    return out


def write_tdm(
    path: str | PathLike[str],
    segments: Iterable[TdmSegment],
    originator: str = "KISEKI",
    comments: Iterable[str] = (),
) -> None:
    """Write angle segments as a CCSDS TDM (version 2.0, KVN).

    Parameters
    ----------
    path:
        The file to write (replaced if it exists).
    segments:
        One or more segments. Missing PARTICIPANT_2, MODE, PATH, START_TIME and STOP_TIME
        are filled in (``UNKNOWN``, ``SEQUENTIAL``, ``2,1``, first and last epoch).
    originator:
        ``ORIGINATOR`` of the header.
    comments:
        Header comments, one ``COMMENT`` line per line of text.

    Notes
    -----
    Epochs are written in each segment's time system with 6 decimals of seconds (1 us);
    angles with 10 decimals of degrees. ``angle_1_deg`` is written modulo 360 deg.

    Raises
    ------
    ValueError
        If there are no segments, or a segment cannot be written as a valid TDM (unknown
        angle type, frame or time system, no points, non-finite or out-of-range angles, or
        epochs that are not strictly increasing at 1 us resolution).
    """
    segs = list(segments)
    if not segs:
        raise ValueError("write_tdm: no segments to write")
    out = header_lines("TDM", originator, comments)
    for index, seg in enumerate(segs):
        out.append("")
        out += _segment_lines(seg, index)
    Path(path).write_text("\n".join(out) + "\n", encoding="utf-8")
