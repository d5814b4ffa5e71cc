"""What a station sends: one JSON object per message, checked before anything else sees it.

A message is a line of the JSON-lines measurement schema (:mod:`kiseki.io.jsonl`) plus a
per-station sequence number::

    {"sensor": "WOOMERA", "seq": 17, "epoch": "2010-06-13T13:52:10.603429Z",
     "ra_deg": 168.7, "dec_deg": 2.74, "sigma_arcsec": 72.0}

with ``ra_deg``/``dec_deg``, ``az_deg``/``el_deg`` (azimuth east of north), or ``az_deg``
alone (a beacon bearing, its sigma as ``sigma_deg`` or ``sigma_arcsec``); ``flag`` may be
``"exclude"`` (logged, acknowledged, not filtered). ``seq`` is an integer from 0 that a
station increases by one per message; the service keeps the first message of each
``(sensor, seq)`` and acknowledges a repeat as a duplicate without using it.

:func:`parse_message` turns the text into a :class:`Message` or raises :class:`Refusal`
with a short machine-readable ``reason`` (``malformed``, ``out_of_range``, ...) and a
sentence for the station's operator. Nothing here knows about sockets or files.
"""

from __future__ import annotations

import contextlib
import functools
import json
import math
import re
from dataclasses import dataclass
from datetime import datetime

from kiseki import _offline  # astropy offline before it is used; its EOP table
from kiseki.epochs import check_iers_coverage, parse_utc
from kiseki.errors import InputError
from kiseki.measurements import MIN_SIGMA_ARCSEC, SIGMA_FLOOR_MESSAGE

#: Longest accepted message, bytes (a measurement is about 150).
MAX_MESSAGE_BYTES = 4096
#: Largest accepted sigma, arcsec (10 degrees: beyond that a point carries nothing).
MAX_SIGMA_ARCSEC = 36000.0
#: Largest sequence number (JSON integers beyond 2^53 do not survive every client).
MAX_SEQ = 2**53

ALLOWED_KEYS = frozenset(("sensor", "seq", "epoch", "ra_deg", "dec_deg", "az_deg", "el_deg",
                          "sigma_arcsec", "sigma_deg", "flag", "frame"))
#: Reasons a message is refused (the counters of ``/api/v1/status``).
REASONS = ("unknown_station", "bad_token", "malformed", "out_of_range", "far_future",
           "duplicate_epoch", "wrong_kind", "too_large", "timeout",
           "unavailable", "seq_reused", "held")


class Refusal(Exception):
    """A refused message: ``reason`` (one of :data:`REASONS`) and ``detail`` (a sentence)."""

    def __init__(self, reason: str, detail: str) -> None:
        super().__init__(f"{reason}: {detail}")
        self.reason = reason
        self.detail = detail

    def as_json(self) -> dict:
        return {"ok": False, "reason": self.reason, "error": self.detail}


@dataclass(frozen=True)
class Message:
    """A checked measurement. ``kind`` ``RADEC``, ``AZEL`` or ``AZ`` (a bearing); angles in
    degrees as sent; ``sigma_arcsec`` or None (the sensor's); ``epoch_unix_s`` the epoch as
    POSIX seconds (UTC, for the far-future check); ``record`` the message as a dict (what the
    log keeps)."""

    sensor: str
    seq: int
    epoch: str
    kind: str
    angle1_deg: float
    angle2_deg: float | None
    sigma_arcsec: float | None
    frame: str
    exclude: bool
    epoch_unix_s: float
    record: dict

    def tracker_kwargs(self) -> dict:
        """Keyword arguments of :meth:`kiseki.Tracker.add` for this measurement."""
        a1, a2 = self.angle1_deg, self.angle2_deg
        if self.kind == "RADEC":
            angles = {"ra_deg": a1, "dec_deg": a2}
        elif self.kind == "AZEL":
            angles = {"az_deg": a1, "el_deg": a2}
        else:
            angles = {"az_deg": a1}
        return {**angles, "sigma_arcsec": self.sigma_arcsec, "frame": self.frame}


def _number(rec: dict, key: str) -> float:
    v = rec[key]
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise Refusal("malformed", f"field '{key}': expected a finite number, got "
                                   f"{_short(v)}")
    try:
        f = float(v)  # an integer of 400 digits does not fit a float
    except OverflowError:
        f = math.inf
    if not math.isfinite(f):
        raise Refusal("malformed", f"field '{key}': expected a finite number, got "
                                   f"{_short(v)}")
    return f


def _short(v) -> str:
    """A value for a refusal: at most 40 characters of it (an integer may have 4,000
    digits, which Python will not even print)."""
    if isinstance(v, int) and not isinstance(v, bool) and abs(v) > 10**30:
        return f"an integer of about {int((v.bit_length() - 1) * math.log10(2)) + 1} digits"
    text = repr(v)
    return text if len(text) <= 40 else text[:37] + "..."


def parse_message(text: str | bytes | dict) -> Message:
    """Check one message (text, bytes or an already decoded object); :class:`Refusal` if
    it is not a well-formed, in-range measurement."""
    if isinstance(text, (bytes, bytearray)):
        if len(text) > MAX_MESSAGE_BYTES:
            raise Refusal("too_large", f"a message is at most {MAX_MESSAGE_BYTES} bytes")
        try:
            text = text.decode("utf-8")
        except UnicodeDecodeError as exc:
            raise Refusal("malformed", "not UTF-8 text") from exc
    if isinstance(text, str):
        if len(text) > MAX_MESSAGE_BYTES:
            raise Refusal("too_large", f"a message is at most {MAX_MESSAGE_BYTES} bytes")
        try:
            rec = json.loads(text)
        except (ValueError, RecursionError) as exc:  # ValueError: also a 5,000-digit number
            raise Refusal("malformed", f"not JSON ({getattr(exc, 'msg', exc)})") from exc
    else:
        rec = text
    if not isinstance(rec, dict):
        raise Refusal("malformed", "expected a JSON object")
    extra = sorted(set(rec) - ALLOWED_KEYS)
    if extra:
        raise Refusal("malformed", f"unknown field(s) {', '.join(map(repr, extra))} (expected "
                                   f"{', '.join(sorted(ALLOWED_KEYS))})")
    for key in ("sensor", "seq", "epoch"):
        if key not in rec:
            raise Refusal("malformed", f"field '{key}' missing")
    sensor = rec["sensor"]
    if not isinstance(sensor, str) or not sensor or len(sensor) > 64:
        raise Refusal("malformed", f"field 'sensor': expected a station id, got "
                                   f"{_short(sensor)}")
    seq = rec["seq"]
    if isinstance(seq, bool) or not isinstance(seq, int) or not 0 <= seq <= MAX_SEQ:
        raise Refusal("malformed", f"field 'seq': expected an integer from 0 to 2**53, got "
                                   f"{_short(seq)}")
    keys = rec.keys()
    if {"ra_deg", "dec_deg"} <= keys and not {"az_deg", "el_deg"} & keys:
        kind, k1, k2 = "RADEC", "ra_deg", "dec_deg"
    elif {"az_deg", "el_deg"} <= keys and not {"ra_deg", "dec_deg"} & keys:
        kind, k1, k2 = "AZEL", "az_deg", "el_deg"
    elif "az_deg" in keys and not {"ra_deg", "dec_deg", "el_deg"} & keys:
        kind, k1, k2 = "AZ", "az_deg", None
    else:
        raise Refusal("malformed", "expected ra_deg/dec_deg, az_deg/el_deg, or az_deg alone "
                                   "(a bearing)")
    a1 = _number(rec, k1)
    a2 = None if k2 is None else _number(rec, k2)
    if not -360.0 <= a1 <= 720.0:
        raise Refusal("out_of_range", f"field '{k1}': {a1} outside -360..720 deg")
    if a2 is not None and not -90.0 <= a2 <= 90.0:
        raise Refusal("out_of_range", f"field '{k2}': {a2} outside -90..90 deg")
    sigma = None
    if "sigma_arcsec" in rec:
        sigma = _number(rec, "sigma_arcsec")
    if "sigma_deg" in rec:
        if kind != "AZ" or sigma is not None:
            raise Refusal("malformed", "sigma_deg is for a bearing without sigma_arcsec")
        sigma = 3600.0 * _number(rec, "sigma_deg")
    if sigma is not None and not 0.0 < sigma <= MAX_SIGMA_ARCSEC:
        raise Refusal("out_of_range", f"sigma {sigma} arcsec outside (0, {MAX_SIGMA_ARCSEC}]")
    if sigma is not None and sigma < MIN_SIGMA_ARCSEC:  # the floor the file readers keep
        raise Refusal("out_of_range", SIGMA_FLOOR_MESSAGE.format(sigma))
    frame = rec.get("frame", "GCRS")
    if frame not in ("GCRS", "EME2000") or (kind != "RADEC" and "frame" in rec):
        raise Refusal("malformed", f"field 'frame': GCRS or EME2000 for RA/Dec, got "
                                   f"{_short(frame)}")
    flag = rec.get("flag")
    if flag not in (None, "", "exclude"):
        raise Refusal("malformed", f"field 'flag': expected \"exclude\", got {_short(flag)}")
    epoch = rec["epoch"]
    if not isinstance(epoch, str) or len(epoch) > 40:
        raise Refusal("malformed", f"field 'epoch': expected an ISO 8601 UTC string, got "
                                   f"{_short(epoch)}")
    unix_s = _epoch_unix_s(epoch)
    return Message(sensor, seq, epoch, kind, a1, a2, sigma, frame, flag == "exclude",
                   unix_s, dict(rec))


@functools.cache
def _iers_mjd_range() -> tuple[float, float]:
    table = _offline.earth_orientation_table()
    return float(table["MJD"][0].value), float(table["MJD"][-1].value)


#: MJD of the POSIX epoch 1970-01-01.
_MJD_UNIX = 40587.0


#: The common form of an epoch, which :func:`datetime.fromisoformat` and astropy's ``isot``
#: read alike. ``fromisoformat`` alone also reads forms astropy refuses (``20100613T135156``,
#: ``2010-06-13T13``, a comma decimal), which the filter would then refuse after the message
#: was logged and acknowledged.
_COMMON_EPOCH = re.compile(r"\d{4}-\d{2}-\d{2}T\d{2}:\d{2}:\d{2}(\.\d{1,9})?Z?", re.ASCII)


def _epoch_unix_s(epoch: str) -> float:
    """POSIX seconds of an ISO 8601 UTC epoch, refused if it is not one or lies outside the
    bundled Earth orientation tables. Exactly the epochs the filter takes
    (:func:`kiseki.epochs.parse_utc`, as files): the common form goes through
    :mod:`datetime` (an astropy parse costs about ten times more per message), anything else
    (a leap second, another form astropy reads) through ``parse_utc`` itself."""
    dt = None
    if _COMMON_EPOCH.fullmatch(epoch):
        with contextlib.suppress(ValueError):  # e.g. second 60: astropy decides
            dt = datetime.fromisoformat(epoch[:-1] if epoch.endswith("Z") else epoch)
    if dt is not None and dt.tzinfo is None:
        unix_s = (dt - datetime(1970, 1, 1)).total_seconds()
        lo, hi = _iers_mjd_range()
        if lo <= unix_s / 86400.0 + _MJD_UNIX <= hi:
            return unix_s
    try:
        t = parse_utc(epoch, field="epoch")
        check_iers_coverage(t)
    except InputError as exc:
        raise Refusal("out_of_range" if "Earth orientation" in exc.message else "malformed",
                      f"field 'epoch': {exc.message}") from exc
    return float(t.unix)
