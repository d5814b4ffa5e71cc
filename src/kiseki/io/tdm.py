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

The KVN machinery shared with :mod:`kiseki.io.oem` (line reading, epochs, numbers, header,
located errors) is in :mod:`kiseki.io.kvn`.
"""

from __future__ import annotations

import dataclasses
import re
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from os import PathLike

import numpy as np
from astropy.time import Time, TimeDelta

from kiseki import _offline  # noqa: F401  (astropy offline before it is used)
from kiseki import epochs as _epochs  # noqa: F401  (configures astropy offline first)
from kiseki.errors import InputError
from kiseki.io.kvn import (
    KEYWORD_RE,
    CalendarEpoch,
    KvnLine,
    KvnReader,
    RawBlock,
    check_increasing,
    check_value,
    epochs_to_utc,
    format_epochs,
    isot_to_utc,
    parse_epoch,
    parse_number,
    read_kvn_lines,
    write_kvn,
)
from kiseki.io.rows import Rows

__all__ = ["TdmSegment", "read_tdm", "write_tdm"]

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
        ``(N,)`` declination or elevation [deg], or ``None`` for an AZEL segment that has
        ``ANGLE_1`` lines alone (a bearing: azimuth only, e.g. a direction-finding station;
        TDM 503.0-B-2 makes every data line independent, so a segment may carry one angle).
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
    angle_2_deg: np.ndarray | None
    lines: np.ndarray
    metadata: dict[str, str] = field(default_factory=dict)
    source: str = ""

    def __post_init__(self) -> None:
        def fault(message: str, name: str) -> InputError:
            return InputError(message, source=self.source or None, field=f"TdmSegment.{name}")

        if not isinstance(self.epochs, Time) or self.epochs.ndim != 1:
            raise fault("expected a 1-D astropy Time", "epochs")
        n = self.epochs.size
        for name in ("angle_1_deg", "angle_2_deg", "lines"):
            if getattr(self, name) is None and name == "angle_2_deg":
                if self.angle_type != "AZEL":
                    raise fault("only an AZEL segment may carry azimuths alone", name)
                continue
            if np.shape(getattr(self, name)) != (n,):
                raise fault(f"expected shape ({n},) like epochs, got "
                            f"{np.shape(getattr(self, name))}", name)

    def __len__(self) -> int:
        return int(self.epochs.size)

    @classmethod
    def create(
        cls,
        participant: str,
        angle_type: str,
        epochs: Time,
        angle_1_deg: np.ndarray | Sequence[float],
        angle_2_deg: np.ndarray | Sequence[float] | None,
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
        InputError
            For an unknown angle type, frame or time system, or mismatched lengths (the
            field: ``angle_type``, ``reference_frame``, ...).
        """
        if angle_type not in ANGLE_TYPES:
            raise InputError(f"expected one of {ANGLE_TYPES}, got {angle_type!r}",
                             field="angle_type")
        if time_system not in TDM_TIME_SYSTEMS:
            raise InputError(f"expected one of {TDM_TIME_SYSTEMS}, got {time_system!r}",
                             field="time_system")
        if angle_type == "AZEL":
            reference_frame = None
        elif reference_frame not in RADEC_FRAMES:
            raise InputError(f"expected one of {RADEC_FRAMES}, got {reference_frame!r}",
                             field="reference_frame")
        t = Time(epochs).utc.reshape(-1)
        return cls(
            participant=participant,
            angle_type=angle_type,
            reference_frame=reference_frame,
            time_system=time_system,
            epochs=t,
            angle_1_deg=np.asarray(angle_1_deg, dtype=float).reshape(-1),
            angle_2_deg=None if angle_2_deg is None
            else np.asarray(angle_2_deg, dtype=float).reshape(-1),
            lines=np.zeros(len(t), dtype=int),
            metadata=dict(metadata or {}),
            source="",
        )


#: The corrections that change angle data (the others are of range, Doppler, frequency).
_ANGLE_CORRECTIONS = ("CORRECTION_ANGLE_1", "CORRECTION_ANGLE_2",
                      "CORRECTION_ABERRATION_YEARLY", "CORRECTION_ABERRATION_DIURNAL")
#: A data line's parts as the fast path reads them: a calendar epoch (seconds below 60: a
#: leap second, a day-of-year epoch or anything unusual goes the line-by-line way) and a
#: decimal number.
_EPOCH = (r"\d{4}-(?:0[1-9]|1[0-2])-(?:0[1-9]|[12]\d|3[01])T(?:[01]\d|2[0-3]):[0-5]\d:"
          r"[0-5]\d(?:\.\d+)?")
_NUM = r"[+-]?(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][+-]?\d+)?"
_LINE = r"^[ \t]*ANGLE_{n}[ \t]*=[ \t]*{epoch}[ \t]+({num})[ \t\r]*"
#: Two lines of one epoch (ANGLE_1 then ANGLE_2), and one ANGLE_1 line (a bearing).
_PAIR_RE = re.compile(_LINE.format(n=1, epoch=f"({_EPOCH})", num=_NUM) + "\n"
                      + _LINE.format(n=2, epoch="\\1", num=_NUM) + "$", re.M)
_SINGLE_RE = re.compile(_LINE.format(n=1, epoch=f"({_EPOCH})", num=_NUM) + "$", re.M)


@dataclass
class _Record:
    """One ``ANGLE_n = epoch value`` data line."""

    keyword: str
    epoch: CalendarEpoch
    value: float
    line: int


class _TdmReader(KvnReader):
    """State machine over the content lines of one TDM file."""

    def read(self, lines: list[KvnLine]) -> list[TdmSegment]:
        i = self.check_header(lines, "TDM", TDM_VERSIONS)
        segments: list[TdmSegment] = []
        in_header = True
        while i < len(lines):
            ln = lines[i]
            if ln.keyword == "META_START" and ln.value is None:
                in_header = False
                meta, where, i = self._metadata(lines, i)
                segment, i = self._data(lines, i, meta)
                segments.append(self._applied(segment, where))
                continue
            if in_header and self.header_line(ln, HEADER_KEYWORDS):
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

    def _metadata(self, lines: list[KvnLine], i: int
                  ) -> tuple[dict[str, str], dict[str, int], int]:
        """Read from META_START at ``i`` to META_STOP; return metadata, the line of each
        keyword and the next index."""
        meta, where, i = self.metadata_block(lines, i,
                                             ends=("META_START", "DATA_START", "DATA_STOP"))
        self._check_metadata(meta, where, lines[i].number)
        return meta, where, i + 1

    def _number(self, meta: dict[str, str], where: dict[str, int], key: str) -> float:
        return parse_number(meta[key], what=key, source=self.source, line=where[key],
                            field=key)

    def _applied(self, seg: TdmSegment, where: dict[str, int]) -> TdmSegment:
        """The segment with what its metadata says about its values applied, or a located
        refusal of what kiseki cannot apply (CCSDS 503.0-B-2 section 3.3.4):

        - ``CORRECTION_ANGLE_1/2`` with ``CORRECTIONS_APPLIED = NO``: added to the angles
          (``YES``: already in them);
        - ``INTEGRATION_INTERVAL`` with ``INTEGRATION_REF = START`` or ``END``: the epochs
          moved to the middle of the integration, where an angle averaged over it belongs;
        - ``TIMETAG_REF = TRANSMIT``, a transmit or receive delay, an aberration correction
          not applied: refused (kiseki reads receive-time tags of corrected angles).

        The segment's metadata then says what its values are (``CORRECTIONS_APPLIED = YES``,
        ``INTEGRATION_REF = MIDDLE``), so that it is written back as it now reads."""
        meta = dict(seg.metadata)

        def refuse(key: str, why: str) -> InputError:
            return self.error(f"{key} = {meta[key]}: {why}", line=where[key], field=key)

        for key in meta:
            if (key.startswith(("TRANSMIT_DELAY_", "RECEIVE_DELAY_"))
                    and self._number(meta, where, key) != 0.0):
                raise refuse(key, "kiseki does not apply signal delays to the time tags; "
                             "give the epochs at the camera (delays folded in) and 0 here")
        if meta.get("TIMETAG_REF", "RECEIVE") != "RECEIVE":
            raise refuse("TIMETAG_REF", "kiseki reads angles tagged when the light is "
                         "received (RECEIVE, the default)" if meta["TIMETAG_REF"] ==
                         "TRANSMIT" else "expected TRANSMIT or RECEIVE")
        given = [k for k in _ANGLE_CORRECTIONS if k in meta
                 and self._number(meta, where, k) != 0.0]
        if given and "CORRECTIONS_APPLIED" not in meta:
            raise refuse(given[0], "a correction without CORRECTIONS_APPLIED (YES: it is in "
                         "the angles, NO: kiseki adds it)")
        applied = meta.get("CORRECTIONS_APPLIED", "YES")
        if applied not in ("YES", "NO"):
            raise refuse("CORRECTIONS_APPLIED", "expected YES or NO")
        a1, a2 = seg.angle_1_deg, seg.angle_2_deg
        if applied == "NO":
            for key in ("CORRECTION_ABERRATION_YEARLY", "CORRECTION_ABERRATION_DIURNAL"):
                if key in meta and self._number(meta, where, key) != 0.0:
                    raise refuse(key, "an aberration correction not yet applied: kiseki "
                                 "does not apply it (give corrected angles and "
                                 "CORRECTIONS_APPLIED = YES)")
            if "CORRECTION_ANGLE_1" in meta:
                a1 = np.mod(a1 + self._number(meta, where, "CORRECTION_ANGLE_1"), 360.0)
            if "CORRECTION_ANGLE_2" in meta:
                if a2 is None:
                    raise refuse("CORRECTION_ANGLE_2", "a correction of ANGLE_2 in a "
                                 "segment without ANGLE_2 data")
                a2 = a2 + self._number(meta, where, "CORRECTION_ANGLE_2")
                if np.any(np.abs(a2) > 90.0):
                    raise refuse("CORRECTION_ANGLE_2", "the corrected ANGLE_2 leaves "
                                 "[-90, 90] deg")
            meta["CORRECTIONS_APPLIED"] = "YES"
        epochs = seg.epochs
        if "INTEGRATION_INTERVAL" in meta:
            interval = self._number(meta, where, "INTEGRATION_INTERVAL")
            ref = meta.get("INTEGRATION_REF", "MIDDLE")
            shift = {"START": 0.5, "MIDDLE": 0.0, "END": -0.5}.get(ref)
            if shift is None:
                raise refuse("INTEGRATION_REF", "expected START, MIDDLE or END")
            if not 0.0 <= interval <= 3600.0:
                raise refuse("INTEGRATION_INTERVAL", "expected 0 to 3600 s")
            if shift:
                epochs = epochs + TimeDelta(shift * interval, format="sec")
                meta["INTEGRATION_REF"] = "MIDDLE"
        if a1 is seg.angle_1_deg and a2 is seg.angle_2_deg and epochs is seg.epochs:
            return seg
        return dataclasses.replace(seg, epochs=epochs, angle_1_deg=a1 + 0.0, angle_2_deg=a2,
                                   metadata=meta)

    def _check_metadata(self, meta: dict[str, str], where: dict[str, int], stop_line: int
                        ) -> None:
        self.check_metadata(meta, where, stop_line, REQUIRED_METADATA, TDM_TIME_SYSTEMS)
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
        if i + 1 < len(lines) and isinstance(lines[i + 1], RawBlock):
            block = lines[i + 1]
            ended = i + 2 < len(lines) and lines[i + 2].keyword == "DATA_STOP" \
                and lines[i + 2].value is None
            fast = self._fast_segment(block, meta, angle_type, time_system) if ended else None
            if fast is not None:
                return fast, i + 3
            lines[i + 1:i + 2] = block.lines()  # line by line: every check, located
        names = _ANGLE_NAMES[angle_type]
        points: list[tuple[_Record, _Record]] = []
        pending: _Record | None = None
        i += 1
        # An AZEL segment with ANGLE_1 lines alone holds bearings (azimuth only).
        stop = next((j for j in range(i, len(lines)) if lines[j].keyword in
                     ("DATA_STOP", "META_START", "DATA_START")), len(lines))
        bearing = angle_type == "AZEL" and not any(
            ln.keyword == "ANGLE_2" for ln in lines[i:stop]) and any(
            ln.keyword == "ANGLE_1" for ln in lines[i:stop])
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
                raise self.unclosed("DATA_STOP", "data", start, ln)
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
            if bearing:
                if points and rec.epoch.key <= points[-1][0].epoch.key:
                    raise self.error(
                        f"timestamps out of order: {rec.epoch.text} is not after "
                        f"{points[-1][0].epoch.text} (line {points[-1][0].line})",
                        line=rec.line, field=rec.keyword)
                points.append((rec, None))
            elif pending is None:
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
        raise self.unclosed("DATA_STOP", "data", start)

    def _fast_segment(self, block: RawBlock, meta: dict[str, str], angle_type: str,
                      time_system: str) -> TdmSegment | None:
        """The segment of a data block read at once, or ``None`` when any line is not of
        the plain form (comments, blank lines, leap seconds, day-of-year epochs, an
        unpaired or out-of-order line, a value out of range): the line-by-line reading then
        finds and names it. Equal to the line-by-line reading where both apply."""
        n_lines = block.text.count("\n") + 1
        pairs = _PAIR_RE.findall(block.text)
        if 2 * len(pairs) == n_lines and pairs:
            epochs, a1, a2 = zip(*pairs, strict=True)
            step = 2
        elif angle_type == "AZEL" and "ANGLE_2" not in block.text:
            singles = _SINGLE_RE.findall(block.text)
            if len(singles) != n_lines or not singles:
                return None
            epochs, a1 = zip(*singles, strict=True)
            a2, step = None, 1
        else:
            return None
        v1 = np.array(a1, dtype=float) + 0.0  # -0 is 0
        v2 = None if a2 is None else np.array(a2, dtype=float)
        if not (np.all(np.isfinite(v1)) and np.all((v1 >= 0.0) & (v1 < 360.0))):
            return None
        if v2 is not None and not np.all(np.abs(v2) <= 90.0):  # NaN fails too
            return None
        try:
            t = isot_to_utc(np.array(epochs), time_system)
        except ValueError:  # a day that is not in its month
            return None
        if t.size > 1 and not np.all(np.diff(t.jd1) + np.diff(t.jd2) > 0.0):
            return None
        return self._built(meta, angle_type, time_system, t, v1, v2,
                           block.number + step * np.arange(len(epochs)))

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
        return self._built(
            meta, angle_type, time_system, epochs,
            np.array([a1.value for a1, _ in points], dtype=float),
            None if points[0][1] is None else np.array([a2.value for _, a2 in points],
                                                       dtype=float),
            np.array(lines, dtype=int))

    def _built(self, meta: dict[str, str], angle_type: str, time_system: str, epochs: Time,
               angle_1_deg, angle_2_deg, lines) -> TdmSegment:
        """The segment of a data block, read at once or line by line."""
        return TdmSegment(
            participant=meta["PARTICIPANT_1"], angle_type=angle_type,
            reference_frame=meta.get("REFERENCE_FRAME") if angle_type == "RADEC" else None,
            time_system=time_system, epochs=epochs, angle_1_deg=angle_1_deg,
            angle_2_deg=angle_2_deg, lines=lines, metadata=dict(meta), source=self.source)


def tdm_declared_span(seg: TdmSegment) -> tuple[Time | None, Time | None]:
    """A segment's START_TIME and STOP_TIME (UTC; ``None`` where absent or unreadable)."""
    out = []
    for key in ("START_TIME", "STOP_TIME"):
        text = seg.metadata.get(key)
        try:
            e = parse_epoch(text, seg.time_system, source=seg.source or "", line=0)
            out.append(epochs_to_utc([e], seg.time_system, source=seg.source or "",
                                     lines=[0])[0])
        except (InputError, TypeError):
            out.append(None)
    return out[0], out[1]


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
    return _TdmReader(source).read(read_kvn_lines(path, raw_data=True))


def _segment_lines(seg: TdmSegment, index: int) -> list[str]:
    """KVN lines of one segment (META and DATA blocks)."""
    what = f"segment {index} ({seg.participant})"
    if seg.angle_type not in ANGLE_TYPES:
        raise InputError(f"{what}: angle_type must be RADEC or AZEL, got {seg.angle_type!r}",
                         field="ANGLE_TYPE")
    if seg.time_system not in TDM_TIME_SYSTEMS:
        raise InputError(f"{what}: time_system must be one of {TDM_TIME_SYSTEMS}, "
                         f"got {seg.time_system!r}", field="TIME_SYSTEM")
    if seg.angle_type == "RADEC" and seg.reference_frame not in RADEC_FRAMES:
        raise InputError(f"{what}: RADEC needs reference_frame in {RADEC_FRAMES}, "
                         f"got {seg.reference_frame!r}", field="REFERENCE_FRAME")
    if len(seg) == 0:
        raise InputError(f"{what}: no measurements to write", field="ANGLE_1")
    a1 = np.asarray(seg.angle_1_deg, dtype=float)
    bearing = seg.angle_2_deg is None
    a2 = np.zeros(a1.shape) if bearing else np.asarray(seg.angle_2_deg, dtype=float)
    if not (np.all(np.isfinite(a1)) and np.all(np.isfinite(a2))):
        bad = ~(np.isfinite(a1) & np.isfinite(a2))
        k = int(np.flatnonzero(bad)[0])
        raise InputError(f"{what}: angles must be finite (point {k} is not)",
                         field="ANGLE_1" if not np.isfinite(a1[k]) else "ANGLE_2")
    if np.any(np.abs(a2) > 90.0):
        k = int(np.flatnonzero(np.abs(a2) > 90.0)[0])
        raise InputError(f"{what}: angle_2_deg must lie in [-90, 90] deg (point {k}: "
                         f"{a2[k]:g})", field="ANGLE_2")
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
        if not KEYWORD_RE.match(key):
            raise InputError(f"{what}: metadata keyword {key!r} is not an upper-case CCSDS "
                             "keyword", field=key)
        check_value(meta[key], key)
        out.append(f"{key:<{width}} = {meta[key]}")
    out += ["META_STOP", "DATA_START"]
    line = "ANGLE_{} = %s %.{}f"
    if bearing:
        out.append(Rows(line.format(1, ANGLE_DECIMALS), (epochs, a1)))
    else:
        pair = line.format(1, ANGLE_DECIMALS) + "\n" + line.format(2, ANGLE_DECIMALS)
        out.append(Rows(pair, (epochs, a1, epochs, a2)))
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
    InputError
        Naming ``path`` and the keyword at fault, if there are no segments, or a segment
        cannot be written as a valid TDM (unknown
        angle type, frame or time system, no points, non-finite or out-of-range angles, or
        epochs that are not strictly increasing at 1 us resolution).
    """
    write_kvn(path, "TDM", segments, _segment_lines, originator, comments)
