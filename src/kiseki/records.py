"""One measurement record: the JSON object a station streams and a JSON-lines file holds.

The one reader of that object. The file reader (:mod:`kiseki.io.jsonl`), a replay
(:func:`kiseki.io.campaign.read_message_lines`) and the live service
(:func:`kiseki.service.protocol.parse_message`) all call :func:`parse_record`, so a line is
accepted, refused and decoded alike wherever it comes from: a file line the service would
refuse is dropped from the file (with a warning naming the file, the line and the reason)
and the rest of the file kept.

A record::

    {"sensor": "WOOMERA", "epoch": "2010-06-13T13:52:10.603429Z",
     "ra_deg": 168.7, "dec_deg": 2.74, "sigma_arcsec": 72.0}

* ``sensor``: the sensor id, text of 1 to 64 characters (a number is refused: ``7`` and
  ``"007"`` are not the same camera);
* ``epoch``: ISO 8601 UTC, :func:`kiseki.epochs.parse_epoch` (the one epoch parser);
* the angles: ``ra_deg``/``dec_deg``, ``az_deg``/``el_deg`` (azimuth east of north), or
  ``az_deg`` alone (a beacon bearing); an RA or azimuth within -360..720 deg (read
  modulo 360, into [0, 360)), a declination or elevation within -90..90 deg; finite
  numbers (not text, not true);
* ``sigma_arcsec`` (optional: the sensor's then), in [0.001, 36000] arcsec, or for a
  bearing ``sigma_deg`` instead;
* ``frame`` (optional, RA/Dec only): ``"GCRS"`` (the default: GCRS/ICRF axes) or
  ``"EME2000"`` (J2000 mean equator and equinox: the 23 mas frame bias is applied,
  :func:`kiseki.ingest.eme2000_to_gcrs`);
* ``flag`` (optional): text; ``"exclude"`` (any case) leaves the point out (counted), any
  other flag is carried along;
* ``seq`` (the service requires it; optional in a file): an integer from 0 to 2**53.

No other key is accepted. A refusal is a :class:`Refusal`: a short machine-readable
``reason`` (``malformed``, ``out_of_range``, ``too_large``) and a sentence.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass

from kiseki.epochs import EpochOutOfRange, UtcEpoch, parse_epoch
from kiseki.errors import InputError
from kiseki.measurements import MIN_SIGMA_ARCSEC, SIGMA_FLOOR_MESSAGE

#: Longest accepted record, bytes (a measurement is about 150).
MAX_RECORD_BYTES = 4096
#: Largest accepted sigma, arcsec (10 degrees: beyond that a point carries nothing).
MAX_SIGMA_ARCSEC = 36000.0
#: Largest sequence number (JSON integers beyond 2^53 do not survive every client).
MAX_SEQ = 2**53
#: Longest sensor id and flag (characters).
MAX_ID_CHARS = 64
#: The RA/Dec frames a record may name.
FRAMES = ("GCRS", "EME2000")
#: The flag that leaves a point out (compared without case).
EXCLUDE_FLAG = "exclude"

ALLOWED_KEYS = frozenset(("sensor", "seq", "epoch", "ra_deg", "dec_deg", "az_deg", "el_deg",
                          "sigma_arcsec", "sigma_deg", "flag", "frame"))


class Refusal(InputError):
    """A refused record: ``reason`` (``malformed``, ``out_of_range``, ``too_large``, or one
    of the service's stream reasons) and ``detail`` (a sentence). An :class:`InputError`,
    so a file reader can name where it was."""

    def __init__(self, reason: str, detail: str) -> None:
        self.reason = reason
        self.detail = detail
        super().__init__(detail)

    def __str__(self) -> str:
        return f"{self.reason}: {self.detail}"

    def as_json(self) -> dict:
        return {"ok": False, "reason": self.reason, "error": self.detail}


@dataclass(frozen=True)
class Record:
    """A checked measurement record. ``kind`` ``RADEC``, ``AZEL`` or ``AZ`` (a bearing);
    angles in degrees (the RA or azimuth in [0, 360));
    ``sigma_arcsec`` or None (the sensor's; a bearing's
    ``sigma_deg`` turned into arcsec); ``epoch`` the parsed epoch; ``seq`` or None;
    ``fields`` the object as given (what the service's log keeps)."""

    sensor: str
    epoch: UtcEpoch
    kind: str
    angle1_deg: float
    angle2_deg: float | None
    sigma_arcsec: float | None
    frame: str
    flag: str
    seq: int | None
    fields: dict

    @property
    def exclude(self) -> bool:
        return self.flag.strip().lower() == EXCLUDE_FLAG


def decode_record(text: str | bytes | bytearray) -> dict:
    """The JSON object of one record's text; :class:`Refusal` for text that is too long,
    not UTF-8, not JSON or not an object."""
    if isinstance(text, (bytes, bytearray)):
        if len(text) > MAX_RECORD_BYTES:
            raise Refusal("too_large", f"a record is at most {MAX_RECORD_BYTES} bytes")
        try:
            text = text.decode("utf-8")
        except UnicodeDecodeError as exc:
            raise Refusal("malformed", "not UTF-8 text") from exc
    if len(text) > MAX_RECORD_BYTES:
        raise Refusal("too_large", f"a record is at most {MAX_RECORD_BYTES} bytes")
    try:
        rec = json.loads(text)
    except (ValueError, RecursionError) as exc:  # ValueError: also a 5,000-digit number
        raise Refusal("malformed", f"not JSON ({getattr(exc, 'msg', exc)})") from exc
    if not isinstance(rec, dict):
        raise Refusal("malformed", "expected a JSON object")
    return rec


def short(v) -> str:
    """A value for a refusal: at most 40 characters of it (an integer may have 4,000
    digits, which Python will not even print)."""
    if isinstance(v, int) and not isinstance(v, bool) and abs(v) > 10**30:
        return f"an integer of about {int((v.bit_length() - 1) * math.log10(2)) + 1} digits"
    text = repr(v)
    return text if len(text) <= 40 else text[:37] + "..."


def _number(rec: dict, key: str) -> float:
    v = rec[key]
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise Refusal("malformed", f"field '{key}': expected a finite number, got {short(v)}")
    try:
        f = float(v)  # an integer of 400 digits does not fit a float
    except OverflowError:
        f = math.inf
    if not math.isfinite(f):
        raise Refusal("malformed", f"field '{key}': expected a finite number, got {short(v)}")
    return f


def _kind(keys) -> tuple[str, str, str | None]:
    if {"ra_deg", "dec_deg"} <= keys and not {"az_deg", "el_deg"} & keys:
        return "RADEC", "ra_deg", "dec_deg"
    if {"az_deg", "el_deg"} <= keys and not {"ra_deg", "dec_deg"} & keys:
        return "AZEL", "az_deg", "el_deg"
    if "az_deg" in keys and not {"ra_deg", "dec_deg", "el_deg"} & keys:
        return "AZ", "az_deg", None
    raise Refusal("malformed", "expected ra_deg/dec_deg, az_deg/el_deg, or az_deg alone (a "
                               "bearing)")


def _sigma(rec: dict, kind: str) -> float | None:
    sigma = _number(rec, "sigma_arcsec") if "sigma_arcsec" in rec else None
    if "sigma_deg" in rec:
        if kind != "AZ" or sigma is not None:
            raise Refusal("malformed", "sigma_deg is for a bearing without sigma_arcsec")
        sigma = 3600.0 * _number(rec, "sigma_deg")
    if sigma is not None and not 0.0 < sigma <= MAX_SIGMA_ARCSEC:
        raise Refusal("out_of_range", f"sigma {sigma} arcsec outside (0, {MAX_SIGMA_ARCSEC}]")
    if sigma is not None and sigma < MIN_SIGMA_ARCSEC:  # the floor the sensor tables keep
        raise Refusal("out_of_range", SIGMA_FLOOR_MESSAGE.format(sigma))
    return sigma


def parse_record(rec: str | bytes | dict, *, require_seq: bool = False) -> Record:
    """Check one record (text, bytes or an already decoded object): a :class:`Record`, or
    :class:`Refusal` if it is not a well-formed, in-range measurement (module docstring).
    ``require_seq``: the service's messages must carry ``seq``."""
    if not isinstance(rec, dict):
        rec = decode_record(rec)
    extra = sorted(set(rec) - ALLOWED_KEYS)
    if extra:
        raise Refusal("malformed", f"unknown field(s) {', '.join(map(repr, extra))} (expected "
                                   f"{', '.join(sorted(ALLOWED_KEYS))})")
    for key in ("sensor", "seq", "epoch") if require_seq else ("sensor", "epoch"):
        if key not in rec:
            raise Refusal("malformed", f"field '{key}' missing")
    sensor = rec["sensor"]
    if not isinstance(sensor, str) or not sensor or len(sensor) > MAX_ID_CHARS:
        raise Refusal("malformed", f"field 'sensor': expected a sensor id (text of 1 to "
                                   f"{MAX_ID_CHARS} characters), got {short(sensor)}")
    seq = rec.get("seq")
    if seq is not None and (isinstance(seq, bool) or not isinstance(seq, int)
                            or not 0 <= seq <= MAX_SEQ):
        raise Refusal("malformed", f"field 'seq': expected an integer from 0 to 2**53, got "
                                   f"{short(seq)}")
    kind, k1, k2 = _kind(rec.keys())
    a1 = _number(rec, k1)
    a2 = None if k2 is None else _number(rec, k2)
    if not -360.0 <= a1 <= 720.0:
        raise Refusal("out_of_range", f"field '{k1}': {a1} outside -360..720 deg")
    if a2 is not None and not -90.0 <= a2 <= 90.0:
        raise Refusal("out_of_range", f"field '{k2}': {a2} outside -90..90 deg")
    a1 = a1 % 360.0
    a1 = 0.0 if a1 >= 360.0 else a1  # -1e-20 % 360 rounds to 360
    sigma = _sigma(rec, kind)
    frame = rec.get("frame", "GCRS")
    if frame not in FRAMES or (kind != "RADEC" and "frame" in rec):
        raise Refusal("malformed", f"field 'frame': {' or '.join(FRAMES)} for RA/Dec, got "
                                   f"{short(frame)}")
    flag = rec.get("flag", "")
    if not isinstance(flag, str) or len(flag) > MAX_ID_CHARS:
        raise Refusal("malformed", f"field 'flag': expected text (\"exclude\" to leave the "
                                   f"point out), got {short(flag)}")
    try:
        epoch = parse_epoch(rec["epoch"])
    except EpochOutOfRange as exc:
        raise Refusal("out_of_range", f"field 'epoch': {exc.message}") from exc
    except InputError as exc:
        raise Refusal("malformed", f"field 'epoch': {exc.message}") from exc
    return Record(sensor, epoch, kind, a1, a2, sigma, frame, flag, seq, dict(rec))
