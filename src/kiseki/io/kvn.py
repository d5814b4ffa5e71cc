"""Key = value notation (KVN): the plain-text form shared by the CCSDS navigation messages.

A KVN file is a sequence of lines, each a ``KEYWORD = value`` pair (``TIME_SYSTEM = UTC``), a
bare keyword that opens or closes a block (``META_START``, ``DATA_STOP``), a line of plain
values (the ephemeris and covariance rows of an OEM), a ``COMMENT`` line or a blank line.
Keywords are upper-case letters, digits and underscores. A message opens with its version
line (``CCSDS_TDM_VERS = 2.0``), then a header (``CREATION_DATE``, ``ORIGINATOR``, ...), then
segments, each a metadata block (``META_START`` ... ``META_STOP``) and its data.

The CCSDS Navigation Data Messages define a KVN form next to their XML form: the Tracking Data
Message (TDM, CCSDS 503.0-B-2, read by :mod:`kiseki.io.tdm`), the Orbit Data Messages (OEM,
OPM, OMM and OCM, CCSDS 502.0-B-3; OEM read by :mod:`kiseki.io.oem`), the Attitude Data
Messages (CCSDS 504.0-B) and the Conjunction Data Message (CCSDS 508.0-B).

This module holds what the message modules share: reading a file into its content lines,
parsing numbers and epochs (in any CCSDS time system, to UTC), formatting epochs and header
lines for writing, and :class:`KvnReader`, the base of the message readers (located errors,
version line, header lines, metadata blocks).
"""

from __future__ import annotations

import calendar
import math
import re
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from datetime import date, timedelta
from decimal import Decimal
from functools import lru_cache
from os import PathLike
from typing import TypeVar

import numpy as np
from astropy.time import Time, TimeDelta

from kiseki import _offline  # noqa: F401  (astropy offline before it is used)
from kiseki.epochs import iso_strings  # (configures astropy offline first)
from kiseki.errors import InputError
from kiseki.io.guard import check_input_file
from kiseki.io.rows import write_lines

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
#: An upper-case CCSDS keyword.
KEYWORD_RE = re.compile(r"^[A-Z][A-Z0-9_]*$")

#: Decimals of seconds written in epochs (microseconds).
EPOCH_DECIMALS = 6

#: A message segment (TdmSegment, OemSegment) for :func:`write_kvn`.
_Segment = TypeVar("_Segment")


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


@dataclass(frozen=True)
class RawBlock:
    """The lines between a ``DATA_START`` and its ``DATA_STOP`` as written, unparsed (what
    :func:`read_kvn_lines` gives with ``raw_data=True``): a reader parses them at once
    (:mod:`kiseki.io.tdm`'s data lines) or asks for its :meth:`lines`.

    ``number`` is the 1-based line number of the block's first line; ``text`` has one
    line per ``"\\n"``."""

    number: int
    text: str
    source: str
    keyword = None  # not a content line: a reader that meets one out of place says so
    value = None

    def lines(self) -> list[KvnLine]:
        """The block's content lines, exactly as :func:`read_kvn_lines` would give them."""
        return _content_lines(self.text, self.number, self.source)


#: A ``DATA_START`` / ``DATA_STOP`` line (blanks around the keyword allowed).
_DATA_START_RE = re.compile(r"^[ \t]*DATA_START[ \t\r]*$", re.M)
_DATA_STOP_RE = re.compile(r"^[ \t]*DATA_STOP[ \t\r]*$", re.M)


def read_kvn_lines(path: str | PathLike[str], raw_data: bool = False
                   ) -> list[KvnLine | RawBlock]:
    """Read a KVN file into its content lines, skipping blank and ``COMMENT`` lines.

    With ``raw_data`` the lines between each ``DATA_START`` and its ``DATA_STOP`` come as
    one :class:`RawBlock` (a million data lines are not a million objects).

    Raises
    ------
    InputError
        If the file is missing, unreadable or not UTF-8, or a ``KEY = value`` line has a
        keyword that is not upper-case letters, digits and underscores.
    """
    p = check_input_file(path)
    try:
        text = p.read_text(encoding="utf-8-sig")
    except FileNotFoundError as exc:
        raise InputError("file not found", source=p) from exc
    except UnicodeDecodeError as exc:
        raise InputError(f"file is not UTF-8 text ({exc.reason} at byte {exc.start})",
                         source=p) from exc
    except OSError as exc:
        raise InputError(f"cannot read file ({exc.strerror or exc})", source=p) from exc
    if not raw_data:
        return _content_lines(text, 1, str(p))
    out: list[KvnLine | RawBlock] = []
    pos, number = 0, 1
    while True:
        start = _DATA_START_RE.search(text, pos)
        if start is None:
            break
        body = text.find("\n", start.end())
        if body < 0:  # DATA_START on the last line
            break
        out += _content_lines(text[pos:body], number, str(p))
        number += text.count("\n", pos, body) + 1
        stop = _DATA_STOP_RE.search(text, body + 1)
        end = len(text) if stop is None else stop.start()
        block = text[body + 1:end]
        if block.endswith("\n"):
            block = block[:-1]
        if block:
            out.append(RawBlock(number, block, str(p)))
        number += text.count("\n", body + 1, end)
        pos = end
        if stop is None:
            return out
    out += _content_lines(text[pos:], number, str(p))
    return out


def _content_lines(text: str, first: int, source: str) -> list[KvnLine]:
    """The content lines of ``text`` whose first line is line ``first`` of ``source``."""
    out: list[KvnLine] = []
    # Split on "\n" only: str.splitlines also breaks on form feeds etc., which would make
    # line numbers disagree with what an editor shows.
    for number, raw in enumerate(text.split("\n"), start=first):
        stripped = raw.strip()
        if not stripped:
            continue
        if stripped.startswith("COMMENT") and (len(stripped) == 7 or stripped[7].isspace()):
            continue
        if "=" in stripped:
            key, _, value = stripped.partition("=")
            key = key.strip()
            if not KEYWORD_RE.match(key):
                raise InputError(
                    f"malformed keyword '{key}' (expected KEY = value with an upper-case "
                    "CCSDS keyword)",
                    source=source, line=number, field=key or None,
                )
            out.append(KvnLine(number, key, value.strip(), stripped))
        elif KEYWORD_RE.match(stripped):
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
    out = _parsed_epoch(text, time_system)
    if isinstance(out, str):
        raise InputError(f"epoch '{text}' {out} (expected YYYY-MM-DDThh:mm:ss[.fff] or "
                         "YYYY-DDDThh:mm:ss[.fff])", source=source, line=line, field=field)
    return out


@lru_cache(maxsize=8192)
def _parsed_epoch(text: str, time_system: str) -> CalendarEpoch | str:
    """The parsed epoch, or what is wrong with it (cached: a TDM gives every epoch on two
    lines, ANGLE_1 and ANGLE_2)."""
    m = _EPOCH_RE.match(text)
    if m is None:
        return "is not a CCSDS epoch"
    year = int(m["year"])
    if m["doy"] is not None:
        doy = int(m["doy"])
        if not 1 <= doy <= (366 if calendar.isleap(year) else 365):
            return f"has day of year {doy} outside {year}"
        d = date(year, 1, 1) + timedelta(days=doy - 1)
        month, day = d.month, d.day
    else:
        month, day = int(m["month"]), int(m["day"])
        if not 1 <= month <= 12:
            return f"has month {month}"
        if not 1 <= day <= calendar.monthrange(year, month)[1]:
            return f"has day {day}, not in {year}-{month:02d}"
        doy = date(year, month, day).timetuple().tm_yday
    hour, minute = int(m["hour"]), int(m["minute"])
    second = Decimal(m["second"])
    if hour > 23 or minute > 59:
        return "has an hour above 23 or a minute above 59"
    if second >= 60:
        leap_ok = (
            second < 61
            and time_system == "UTC"
            and (hour, minute) == (23, 59)
            and _is_leap_second_day(year, month, day)
        )
        if not leap_ok:
            return "has seconds of 60 or more where there is no UTC leap second"
    isot = f"{year:04d}-{month:02d}-{day:02d}T{hour:02d}:{minute:02d}:{m['second']}"
    return CalendarEpoch((year, doy, hour, minute, second), isot, text)


def epochs_to_utc(
    epochs: Sequence[CalendarEpoch], time_system: str, *, source: str, lines: Sequence[int],
    field: str | None = None,
) -> Time:
    """Convert validated calendar epochs in ``time_system`` to one UTC :class:`Time` array."""
    try:
        return isot_to_utc([e.isot for e in epochs], time_system)
    except ValueError:  # pragma: no cover - parse_epoch validates first; locate just in case
        for e, number in zip(epochs, lines, strict=True):
            try:
                isot_to_utc([e.isot], time_system)
            except ValueError as exc:
                raise InputError(f"epoch '{e.text}' cannot be read", source=source,
                                 line=number, field=field) from exc
        raise


def isot_to_utc(isot, time_system: str) -> Time:
    """``YYYY-MM-DDThh:mm:ss[.f]`` texts (a sequence or a string array) in ``time_system``
    as one UTC :class:`Time`; ``ValueError`` for a text astropy cannot read."""
    t = Time(np.asarray(isot), format="isot", scale=TIME_SYSTEM_SCALES[time_system])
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
    return iso_strings(shown, EPOCH_DECIMALS)


def check_increasing(texts: Sequence[str], what: str) -> None:
    """Raise :class:`InputError` (field ``EPOCH``) unless fixed-width ISO ``texts``
    increase strictly (as written)."""
    for i in range(1, len(texts)):
        if texts[i] <= texts[i - 1]:
            raise InputError(
                f"{what}: epochs must increase strictly as written (with {EPOCH_DECIMALS} "
                f"decimals); {texts[i]} (point {i}) follows {texts[i - 1]}", field="EPOCH")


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
    """Raise :class:`InputError` (field ``keyword``) for a KVN value that cannot be written
    on one line."""
    if not isinstance(value, str) or not value.strip() or "\n" in value or "\r" in value:
        raise InputError(f"expected a non-empty one-line text, got {value!r}", field=keyword)


def write_kvn(
    path: str | PathLike[str],
    message: str,
    segments: Iterable[_Segment],
    segment_lines: Callable[[_Segment, int], list[str]],
    originator: str,
    comments: Iterable[str],
) -> None:
    """Write a version 2.0 KVN message: the header, then each segment's lines after a blank.

    ``segment_lines(segment, index)`` gives the lines of one segment. Raises
    :class:`InputError` naming ``path`` (and the keyword at fault) when there are no segments
    (``write_<message>: no segments to write``) or a segment cannot be written.
    """
    segs = list(segments)
    try:
        if not segs:
            raise InputError(f"write_{message.lower()}: no segments to write")
        out = header_lines(message, originator, comments)
        for index, seg in enumerate(segs):
            out.append("")
            out += segment_lines(seg, index)
    except InputError as exc:  # located on the file being written
        raise exc.located(source=path) from None
    with open(path, "w", encoding="utf-8", newline="") as fh:
        write_lines(fh, out)


def _alternatives(options: Sequence[str]) -> str:
    """``"a"``, ``"a or b"``, ``"a, b or c"``."""
    if len(options) <= 1:
        return "".join(options)
    return f"{', '.join(options[:-1])} or {options[-1]}"


class KvnReader:
    """Base of the message readers: located errors and the parts all KVN messages share.

    Parameters
    ----------
    source:
        The file being read, named in every error.
    """

    def __init__(self, source: str) -> None:
        self.source = source

    def error(self, message: str, line: int | None = None, field: str | None = None
              ) -> InputError:
        """An :class:`InputError` located in :attr:`source`."""
        return InputError(message, source=self.source, line=line, field=field)

    def check_header(self, lines: Sequence[KvnLine], message: str, versions: Sequence[str]
                     ) -> int:
        """Check the version line ``CCSDS_<message>_VERS = <version>``; return the next index.

        The version line must be the first content line and give one of ``versions``.
        """
        keyword = f"CCSDS_{message}_VERS"
        if not lines:
            raise self.error(f"file is empty (expected {keyword} = 2.0 first)", field=keyword)
        first = lines[0]
        if first.keyword != keyword or first.value is None:
            raise self.error(
                f"expected '{keyword} = 2.0' as the first line, found '{first.text}'",
                line=first.number, field=keyword,
            )
        if first.value not in versions:
            raise self.error(
                f"unsupported {message} version '{first.value}' (expected "
                f"{_alternatives(versions)})",
                line=first.number, field=keyword,
            )
        return 1

    def header_line(self, ln: KvnLine, keywords: Iterable[str]) -> bool:
        """True when ``ln`` is a ``KEY = value`` header line with a keyword of ``keywords``.

        A ``CREATION_DATE`` is checked to be a UTC epoch.
        """
        if ln.keyword not in keywords or ln.value is None:
            return False
        if ln.keyword == "CREATION_DATE":
            parse_epoch(ln.value, "UTC", source=self.source, line=ln.number, field=ln.keyword)
        return True

    def unclosed(self, stop: str, block: str, start: KvnLine, end: KvnLine | None = None
                 ) -> InputError:
        """The error for a ``block`` from ``start`` that lacks its ``stop`` keyword.

        ``end`` is the line that ends the block instead; ``None`` for the end of the file.
        """
        if end is None:
            return self.error(f"missing {stop}: {block} block from line {start.number} is "
                              "not closed", line=start.number, field=stop)
        return self.error(
            f"missing {stop}: {block} block from line {start.number} ends with '{end.text}'",
            line=end.number, field=stop,
        )

    def metadata_block(self, lines: Sequence[KvnLine], i: int,
                       ends: Iterable[str] | None = None
                       ) -> tuple[dict[str, str], dict[str, int], int]:
        """Read the ``KEY = value`` lines from META_START at ``i`` to META_STOP.

        Returns the metadata, the line number of each keyword, and the index of META_STOP. A
        line with a keyword of ``ends`` (or, for ``ends=None``, any line without ``=``) is
        reported as a missing META_STOP; a keyword given twice is an error.
        """
        start = lines[i]
        ends = None if ends is None else tuple(ends)
        meta: dict[str, str] = {}
        where: dict[str, int] = {}
        i += 1
        while i < len(lines):
            ln = lines[i]
            if ln.keyword == "META_STOP" and ln.value is None:
                return meta, where, i
            ended = ln.value is None if ends is None else ln.keyword in ends
            if ended:
                raise self.unclosed("META_STOP", "metadata", start, ln)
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
        raise self.unclosed("META_STOP", "metadata", start)

    def check_metadata(self, meta: dict[str, str], where: dict[str, int], stop_line: int,
                       required: Iterable[str], time_systems: Iterable[str]) -> None:
        """Check that the ``required`` keywords (TIME_SYSTEM among them) are present and that
        TIME_SYSTEM is one of ``time_systems``.

        A missing keyword is reported at the META_STOP line ``stop_line``.
        """
        for key in required:
            if key not in meta:
                raise self.error("required metadata keyword is missing", line=stop_line,
                                 field=key)
        allowed = tuple(time_systems)
        if meta["TIME_SYSTEM"] not in allowed:
            raise self.error(
                f"TIME_SYSTEM '{meta['TIME_SYSTEM']}' is not supported (expected one of "
                f"{', '.join(allowed)})",
                line=where["TIME_SYSTEM"], field="TIME_SYSTEM",
            )
