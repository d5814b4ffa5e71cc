"""CCSDS Orbit Ephemeris Message (OEM), KVN form (CCSDS 502.0-B-3).

An OEM holds one or more segments; each is a metadata block (``META_START`` ... ``META_STOP``),
ephemeris lines ``epoch x y z vx vy vz [ax ay az]`` in km, km/s (and km/s**2), and an optional
covariance block (``COVARIANCE_START`` ... ``COVARIANCE_STOP``) of 6x6 lower-triangular
matrices in km**2, km**2/s and km**2/s**2.

In memory everything is SI: states in m and m/s, covariances in m**2, m**2/s and m**2/s**2,
epochs as astropy :class:`~astropy.time.Time` in the UTC scale. Accelerations, when present,
are accepted and ignored.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from os import PathLike

import numpy as np
from astropy.time import Time

from kiseki import _offline  # noqa: F401  (astropy offline before it is used)
from kiseki.errors import InputError
from kiseki.io.kvn import (
    TIME_SYSTEM_SCALES,
    CalendarEpoch,
    KvnLine,
    KvnReader,
    check_increasing,
    check_value,
    epochs_to_utc,
    format_epochs,
    parse_epoch,
    parse_number,
    read_kvn_lines,
    write_kvn,
)
from kiseki.io.rows import Rows, literal, percent

__all__ = ["OemSegment", "read_oem", "write_oem"]

OEM_VERSIONS = ("1.0", "2.0", "3.0")
HEADER_KEYWORDS = ("CREATION_DATE", "ORIGINATOR", "MESSAGE_ID", "CLASSIFICATION")
REQUIRED_METADATA = (
    "OBJECT_NAME", "OBJECT_ID", "CENTER_NAME", "REF_FRAME", "TIME_SYSTEM",
    "START_TIME", "STOP_TIME",
)
#: Metadata keywords whose values are epochs in the segment's TIME_SYSTEM.
_EPOCH_METADATA = ("START_TIME", "STOP_TIME", "USEABLE_START_TIME", "USEABLE_STOP_TIME")

#: Metres per kilometre: file lengths are km, memory lengths are m.
M_PER_KM = 1000.0
#: Covariance scale km**2 -> m**2 (also km**2/s -> m**2/s and km**2/s**2 -> m**2/s**2).
M2_PER_KM2 = M_PER_KM**2

#: Significant digits written for states and covariances (full double precision).
NUMBER_FORMAT = " .15e"

_STATE_NAMES = ("x", "y", "z", "vx", "vy", "vz", "ax", "ay", "az")


@dataclass(frozen=True, eq=False)
class OemSegment:
    """One OEM segment: an ephemeris of one object, with optional covariances.

    Attributes
    ----------
    object_name:
        ``OBJECT_NAME``.
    object_id:
        ``OBJECT_ID`` (e.g. international designator).
    center_name:
        ``CENTER_NAME``, the origin body (e.g. ``EARTH``).
    ref_frame:
        ``REF_FRAME`` of states and covariances (e.g. ``GCRF``).
    time_system:
        ``TIME_SYSTEM`` of the epochs in the file (``UTC``, ``TAI``, ``TT``, ``GPS``, ``TDB``,
        ``TCB``, ``TCG``).
    epochs:
        ``(N,)`` state epochs, UTC scale.
    states:
        ``(N, 6)`` position [m] and velocity [m/s].
    covariances:
        ``(M, 6, 6)`` state covariances [m**2, m**2/s, m**2/s**2], or ``None``.
    covariance_epochs:
        ``(M,)`` epochs of the covariances, UTC scale, or ``None``.
    source:
        The file the segment was read from (``""`` when not from a file).
    """

    object_name: str
    object_id: str
    center_name: str
    ref_frame: str
    time_system: str
    epochs: Time
    states: np.ndarray
    covariances: np.ndarray | None = None
    covariance_epochs: Time | None = None
    source: str = ""

    def __post_init__(self) -> None:
        def fault(message: str, name: str) -> InputError:
            return InputError(message, source=self.source or None, field=f"OemSegment.{name}")

        if not isinstance(self.epochs, Time) or self.epochs.ndim != 1:
            raise fault("expected a 1-D astropy Time", "epochs")
        n = self.epochs.size
        if np.shape(self.states) != (n, 6):
            raise fault(f"expected shape ({n}, 6), got {np.shape(self.states)}", "states")
        if (self.covariances is None) != (self.covariance_epochs is None):
            raise fault("give both covariances and covariance_epochs, or neither",
                        "covariances")
        if self.covariances is not None and self.covariance_epochs is not None:
            if not isinstance(self.covariance_epochs, Time) or self.covariance_epochs.ndim != 1:
                raise fault("expected a 1-D astropy Time", "covariance_epochs")
            m = self.covariance_epochs.size
            if np.shape(self.covariances) != (m, 6, 6):
                raise fault(f"expected shape ({m}, 6, 6), got {np.shape(self.covariances)}",
                            "covariances")

    def __len__(self) -> int:
        return int(self.epochs.size)


class _OemReader(KvnReader):
    """State machine over the content lines of one OEM file."""

    def __init__(self, source: str, expect_center: str | None,
                 expect_frames: tuple[str, ...] | None) -> None:
        super().__init__(source)
        self.expect_center = expect_center
        self.expect_frames = expect_frames

    def read(self, lines: list[KvnLine]) -> list[OemSegment]:
        i = self.check_header(lines, "OEM", OEM_VERSIONS)
        segments: list[OemSegment] = []
        while i < len(lines):
            ln = lines[i]
            if ln.keyword == "META_START" and ln.value is None:
                segment, i = self._segment(lines, i)
                segments.append(segment)
                continue
            if not segments and self.header_line(ln, HEADER_KEYWORDS):
                i += 1
                continue
            raise self.error(f"'{ln.text}' is outside a segment (expected META_START)",
                             line=ln.number, field=ln.keyword)
        if not segments:
            raise self.error("no segments in file (expected META_START ... META_STOP "
                             "followed by ephemeris lines)")
        return segments

    # -- one segment ----------------------------------------------------------------------

    def _segment(self, lines: list[KvnLine], i: int) -> tuple[OemSegment, int]:
        meta, stop_line, i = self._metadata(lines, i)
        time_system = meta["TIME_SYSTEM"]
        epochs: list[CalendarEpoch] = []
        epoch_lines: list[int] = []
        states: list[list[float]] = []
        while i < len(lines):
            ln = lines[i]
            if ln.keyword in ("META_START", "COVARIANCE_START") and ln.value is None:
                break
            if ln.keyword is not None:
                raise self.error(
                    f"unexpected '{ln.text}' in ephemeris data (expected "
                    "'epoch x y z vx vy vz', COVARIANCE_START or META_START)",
                    line=ln.number, field=ln.keyword,
                )
            epoch, state = self._state_line(ln, time_system)
            if epochs and epoch.key <= epochs[-1].key:
                raise self.error(
                    f"epochs must increase: {epoch.text} is not after {epochs[-1].text} "
                    f"(line {epoch_lines[-1]})",
                    line=ln.number,
                )
            epochs.append(epoch)
            epoch_lines.append(ln.number)
            states.append(state)
            i += 1
        if not states:
            raise self.error("segment has no ephemeris lines after META_STOP",
                             line=stop_line, field="META_STOP")
        self._check_span(meta, epochs, epoch_lines)
        covariances: np.ndarray | None = None
        cov_epochs: Time | None = None
        if i < len(lines) and lines[i].keyword == "COVARIANCE_START":
            covariances, cov_epochs, i = self._covariances(lines, i, meta)
            if i < len(lines) and lines[i].keyword != "META_START":
                ln = lines[i]
                raise self.error(f"unexpected '{ln.text}' after COVARIANCE_STOP (expected "
                                 "META_START or end of file)", line=ln.number,
                                 field=ln.keyword)
        t = epochs_to_utc(epochs, time_system, source=self.source, lines=epoch_lines)
        segment = OemSegment(
            object_name=meta["OBJECT_NAME"],
            object_id=meta["OBJECT_ID"],
            center_name=meta["CENTER_NAME"],
            ref_frame=meta["REF_FRAME"],
            time_system=time_system,
            epochs=t,
            states=np.array(states, dtype=float),
            covariances=covariances,
            covariance_epochs=cov_epochs,
            source=self.source,
        )
        return segment, i

    def _check_span(self, meta: dict[str, str], epochs: list[CalendarEpoch],
                    lines: list[int]) -> None:
        """The ephemeris covers START_TIME to STOP_TIME, as the metadata declares (ODM
        502.0-B-3 section 5.2.3): data ending early is a file cut short."""
        ts = meta["TIME_SYSTEM"]
        for key, ok, edge, line in (("STOP_TIME", lambda e, s: e >= s, epochs[-1], lines[-1]),
                                    ("START_TIME", lambda e, s: e <= s, epochs[0], lines[0])):
            if key not in meta:
                continue
            declared = parse_epoch(meta[key], ts, source=self.source, line=line).key
            if not ok(edge.key, declared):
                raise self.error(
                    f"the ephemeris {'ends' if key == 'STOP_TIME' else 'starts'} at "
                    f"{edge.text}, but {key} is {meta[key]}: the file is cut short or its "
                    "metadata is wrong", line=line, field=key)

    def _metadata(self, lines: list[KvnLine], i: int
                  ) -> tuple[dict[str, str], int, int]:
        """Read META_START at ``i`` to META_STOP; return metadata, stop line, next index."""
        meta, where, i = self.metadata_block(lines, i)
        stop_line = lines[i].number
        self._check_metadata(meta, where, stop_line)
        return meta, stop_line, i + 1

    def _check_metadata(self, meta: dict[str, str], where: dict[str, int], stop_line: int
                        ) -> None:
        self.check_metadata(meta, where, stop_line, REQUIRED_METADATA, TIME_SYSTEM_SCALES)
        time_system = meta["TIME_SYSTEM"]
        center = meta["CENTER_NAME"]
        if self.expect_center is not None and center.upper() != self.expect_center.upper():
            raise self.error(
                f"the trajectory is for the wrong body: CENTER_NAME is '{center}', "
                f"expected '{self.expect_center}'",
                line=where["CENTER_NAME"], field="CENTER_NAME",
            )
        frame = meta["REF_FRAME"]
        if self.expect_frames is not None and frame.upper() not in self.expect_frames:
            raise self.error(
                f"REF_FRAME '{frame}' is not accepted here (expected one of "
                f"{', '.join(self.expect_frames)})",
                line=where["REF_FRAME"], field="REF_FRAME",
            )
        for key in _EPOCH_METADATA:
            if key in meta:
                parse_epoch(meta[key], time_system, source=self.source, line=where[key],
                            field=key)

    def _state_line(self, ln: KvnLine, time_system: str) -> tuple[CalendarEpoch, list[float]]:
        parts = ln.text.split()
        if len(parts) not in (7, 10):
            raise self.error(
                f"expected 7 columns (epoch x y z vx vy vz) or 10 (with ax ay az), found "
                f"{len(parts)}",
                line=ln.number,
            )
        epoch = parse_epoch(parts[0], time_system, source=self.source, line=ln.number)
        values = [
            parse_number(tok, what=name, source=self.source, line=ln.number)
            for tok, name in zip(parts[1:], _STATE_NAMES, strict=False)
        ]
        return epoch, [v * M_PER_KM for v in values[:6]]

    def _covariances(self, lines: list[KvnLine], i: int, meta: dict[str, str]
                     ) -> tuple[np.ndarray, Time, int]:
        """Read COVARIANCE_START at ``i`` to COVARIANCE_STOP; return matrices, epochs, next."""
        start = lines[i]
        time_system = meta["TIME_SYSTEM"]
        frame = meta["REF_FRAME"]
        matrices: list[np.ndarray] = []
        epochs: list[CalendarEpoch] = []
        epoch_lines: list[int] = []
        rows: list[list[float]] | None = None  # rows of the block being read
        i += 1
        while i < len(lines):
            ln = lines[i]
            if ln.keyword == "COVARIANCE_STOP" and ln.value is None:
                self._close_block(rows, ln)
                if not matrices:
                    raise self.error("covariance block has no matrices",
                                     line=start.number, field="COVARIANCE_START")
                t = epochs_to_utc(epochs, time_system, source=self.source, lines=epoch_lines,
                                  field="EPOCH")
                return np.array(matrices) * M2_PER_KM2, t, i + 1
            if ln.keyword == "EPOCH" and ln.value is not None:
                self._close_block(rows, ln)
                epochs.append(parse_epoch(ln.value, time_system, source=self.source,
                                          line=ln.number, field="EPOCH"))
                epoch_lines.append(ln.number)
                matrices.append(np.zeros((6, 6)))
                rows = []
            elif ln.keyword == "COV_REF_FRAME" and ln.value is not None:
                if rows is None or rows:
                    raise self.error("COV_REF_FRAME must follow EPOCH, before the matrix",
                                     line=ln.number, field="COV_REF_FRAME")
                if ln.value.upper() != frame.upper():
                    raise self.error(
                        f"covariance frame '{ln.value}' differs from REF_FRAME '{frame}'; "
                        "only covariances in the ephemeris frame are supported",
                        line=ln.number, field="COV_REF_FRAME",
                    )
            elif ln.keyword is None:
                if rows is None:
                    raise self.error("covariance rows before EPOCH", line=ln.number,
                                     field="EPOCH")
                self._row(ln, rows, matrices[-1])
            elif ln.value is None and ln.keyword in ("META_START", "META_STOP",
                                                     "COVARIANCE_START"):
                raise self.unclosed("COVARIANCE_STOP", "covariance", start, ln)
            else:
                raise self.error(f"unexpected '{ln.text}' in covariance block",
                                 line=ln.number, field=ln.keyword)
            i += 1
        raise self.unclosed("COVARIANCE_STOP", "covariance", start)

    def _row(self, ln: KvnLine, rows: list[list[float]], matrix: np.ndarray) -> None:
        """Add one lower-triangle row (row k has k+1 values) to ``matrix`` (in file units)."""
        k = len(rows)
        parts = ln.text.split()
        if k >= 6:
            raise self.error("covariance matrix has more than 6 rows", line=ln.number)
        if len(parts) != k + 1:
            raise self.error(
                f"covariance row {k + 1} must have {k + 1} values (lower triangle), "
                f"found {len(parts)}",
                line=ln.number,
            )
        values = [parse_number(tok, what=f"covariance element ({k + 1}, {j + 1})",
                               source=self.source, line=ln.number)
                  for j, tok in enumerate(parts)]
        if values[k] < 0.0:
            raise self.error(f"covariance variance ({k + 1}, {k + 1}) is negative "
                             f"({parts[k]})", line=ln.number)
        matrix[k, : k + 1] = values
        matrix[: k + 1, k] = values
        rows.append(values)

    def _close_block(self, rows: list[list[float]] | None, ln: KvnLine) -> None:
        if rows is not None and len(rows) != 6:
            raise self.error(
                f"covariance matrix has {len(rows)} of 6 rows before '{ln.text}'",
                line=ln.number,
            )


def read_oem(
    path: str | PathLike[str],
    *,
    expect_center: str | None = "EARTH",
    expect_frames: Iterable[str] | None = ("GCRF", "EME2000", "ICRF"),
) -> list[OemSegment]:
    """Read a CCSDS OEM file in KVN form.

    Parameters
    ----------
    path:
        The ``.oem`` file.
    expect_center:
        Required ``CENTER_NAME`` (case-insensitive); ``None`` accepts any body.
    expect_frames:
        Accepted ``REF_FRAME`` values (case-insensitive); ``None`` accepts any frame.

    Returns
    -------
    list[OemSegment]
        Segments in file order; states in m and m/s, covariances in m**2, m**2/s, m**2/s**2,
        epochs in UTC.

    Raises
    ------
    InputError
        For malformed, unsupported or unexpected content, naming the file, line and keyword.
    """
    frames = None if expect_frames is None else tuple(f.upper() for f in expect_frames)
    reader = _OemReader(str(path), expect_center, frames)
    return reader.read(read_kvn_lines(path))


#: :data:`NUMBER_FORMAT` as a ``%`` template.
_NUMBER = percent(NUMBER_FORMAT)


def _segment_lines(seg: OemSegment, index: int) -> list[str]:
    what = f"segment {index} ({seg.object_name})"
    if seg.time_system not in TIME_SYSTEM_SCALES:
        raise InputError(f"{what}: time_system must be one of "
                         f"{tuple(TIME_SYSTEM_SCALES)}, got {seg.time_system!r}",
                         field="TIME_SYSTEM")
    if len(seg) == 0:
        raise InputError(f"{what}: no states to write", field="EPOCH")
    states = np.asarray(seg.states, dtype=float)
    if not np.all(np.isfinite(states)):
        k = int(np.flatnonzero(~np.all(np.isfinite(states), axis=1))[0])
        raise InputError(f"{what}: states must be finite (state {k} is not)", field="X")
    epochs = format_epochs(seg.epochs, seg.time_system)
    check_increasing(epochs, what)
    meta = {
        "OBJECT_NAME": seg.object_name,
        "OBJECT_ID": seg.object_id,
        "CENTER_NAME": seg.center_name,
        "REF_FRAME": seg.ref_frame,
        "TIME_SYSTEM": seg.time_system,
        "START_TIME": epochs[0],
        "STOP_TIME": epochs[-1],
    }
    out = ["META_START"]
    for key, value in meta.items():
        check_value(value, key)
        out.append(f"{key:<11} = {value}")
    out += ["META_STOP", ""]
    km = states / M_PER_KM + 0.0  # no "-0.0"
    out.append(Rows(" ".join(["%s"] + [_NUMBER] * km.shape[1]),
                    (epochs, *(km[:, i] for i in range(km.shape[1])))))
    if seg.covariances is not None and seg.covariance_epochs is not None:
        cov = np.asarray(seg.covariances, dtype=float)
        if not np.all(np.isfinite(cov)):
            raise InputError(f"{what}: covariances must be finite", field="COVARIANCE")
        scale = np.max(np.abs(cov), axis=(1, 2), keepdims=True)
        if np.any(np.abs(cov - cov.swapaxes(1, 2)) > 1e-9 * scale):
            raise InputError(f"{what}: covariances must be symmetric", field="COVARIANCE")
        cov_epochs = format_epochs(seg.covariance_epochs, seg.time_system)
        out += ["", "COVARIANCE_START"]
        c = cov / M2_PER_KM2 + 0.0
        # One template per epoch: its EPOCH line, the frame, the lower triangle's 6 rows.
        block = "\n".join([f"EPOCH = %s\nCOV_REF_FRAME = {literal(seg.ref_frame)}"]
                          + [" ".join([_NUMBER] * (k + 1)) for k in range(6)])
        out.append(Rows(block, (cov_epochs, *(c[:, k, i] for k in range(6)
                                              for i in range(k + 1)))))
        out.append("COVARIANCE_STOP")
    return out


def write_oem(
    path: str | PathLike[str],
    segments: Iterable[OemSegment],
    originator: str = "KISEKI",
    comments: Iterable[str] = (),
) -> None:
    """Write ephemeris segments as a CCSDS OEM (version 2.0, KVN).

    Parameters
    ----------
    path:
        The file to write (replaced if it exists).
    segments:
        One or more segments (states in m, m/s; covariances in m**2, m**2/s, m**2/s**2).
    originator:
        ``ORIGINATOR`` of the header.
    comments:
        Header comments, one ``COMMENT`` line per line of text.

    Notes
    -----
    Epochs are written in each segment's time system with 6 decimals of seconds (1 us);
    states in km and km/s and covariances in km**2, km**2/s, km**2/s**2, with 16 significant
    digits (round trip far below 1e-6 m).

    Raises
    ------
    InputError
        Naming ``path`` and the keyword at fault, if there are no segments, or a segment
        cannot be written as a valid OEM (unknown
        time system, no states, non-finite values, asymmetric covariances, or epochs that
        are not strictly increasing at 1 us resolution).
    """
    write_kvn(path, "OEM", segments, _segment_lines, originator, comments)
