"""Platform tracks (aircraft logs) and reference trajectories from files.

Tracks: CSV with ``epoch_utc, latitude_deg, longitude_deg, height_m`` (WGS84; extra columns
ignored), or CCSDS OEM in an Earth-fixed frame (``ITRF...``: positions and velocities used
as they are) or an inertial one (``GCRF``, ``EME2000``, ``ICRF``: rotated to ITRS with
astropy at each epoch).
"""

from __future__ import annotations

import csv
from pathlib import Path

import astropy.units as u
import numpy as np
from astropy.time import Time

from kiseki import _offline  # noqa: F401  (astropy offline before it is used)
from kiseki.epochs import parse_utc
from kiseki.errors import InputError
from kiseki.io.guard import check_input_file
from kiseki.io.oem import read_oem
from kiseki.sensors import Track

TRACK_COLUMNS = ("epoch_utc", "latitude_deg", "longitude_deg", "height_m")
INERTIAL_FRAMES = ("GCRF", "EME2000", "ICRF")


def read_track(path: str | Path) -> Track:
    """A :class:`~kiseki.sensors.Track` from a CSV or OEM file (chosen by content)."""
    path = check_input_file(path, "track file")
    try:
        head = path.read_text(encoding="utf-8", errors="replace")[:200]
    except OSError as exc:
        raise InputError(f"cannot read track file ({exc})", source=path) from exc
    if "CCSDS_OEM_VERS" in head:
        return _track_from_oem(path)
    return _track_from_csv(path)


def _track_from_csv(path: Path) -> Track:
    try:
        with open(path, newline="", encoding="utf-8-sig") as fh:
            rows = list(csv.reader(fh))
    except UnicodeDecodeError as exc:
        raise InputError(f"track file is not UTF-8 text ({exc.reason} at byte {exc.start}); "
                         "expected CSV " + ",".join(TRACK_COLUMNS) + " or a CCSDS OEM",
                         source=path) from None
    except csv.Error as exc:
        raise InputError(f"not a readable CSV ({exc})", source=path) from None
    if not rows or [c.strip() for c in rows[0][:4]] != list(TRACK_COLUMNS):
        raise InputError("expected a header starting " + ",".join(TRACK_COLUMNS), source=path,
                         line=1)
    epochs, values = [], []
    for i, row in enumerate(rows[1:], start=2):
        if not row or not "".join(row).strip():
            continue
        if len(row) < 4:
            raise InputError(f"expected 4 columns, got {len(row)}", source=path, line=i)
        epochs.append(parse_utc(row[0], source=f"{path}:{i}", field="epoch_utc"))
        try:
            lat, lon, h = (float(v) for v in row[1:4])
        except ValueError as exc:
            raise InputError(f"not a number ({exc})", source=path, line=i) from exc
        if not (np.isfinite([lat, lon, h]).all() and -90 <= lat <= 90 and -360 <= lon <= 360):
            raise InputError(f"latitude/longitude/height out of range: {lat}, {lon}, {h}",
                             source=path, line=i)
        values.append((lat, lon, h))
    if not values:
        raise InputError("track file has a header and no points (expected rows of "
                         + ",".join(TRACK_COLUMNS) + ")", source=path, line=len(rows) or 1)
    v = np.array(values)
    return Track.from_geodetic(Time(epochs, scale="utc"), v[:, 0], v[:, 1], v[:, 2],
                               source=str(path))


def _track_from_oem(path: Path) -> Track:
    segments = read_oem(path, expect_frames=None)
    if len(segments) != 1:
        raise InputError(f"a track OEM must hold one segment, found {len(segments)}",
                         source=path)
    seg = segments[0]
    frame = seg.ref_frame.upper()
    if frame.startswith("ITRF"):
        return Track(seg.epochs, seg.states[:, 0:3], seg.states[:, 3:6], str(path))
    if frame not in INERTIAL_FRAMES:
        raise InputError(f"REF_FRAME '{seg.ref_frame}' is not supported for a track (use an "
                         "ITRF frame or one of " + ", ".join(INERTIAL_FRAMES) + ")",
                         source=path, field="REF_FRAME")
    r, v = inertial_to_itrs(seg.epochs, seg.states[:, 0:3], seg.states[:, 3:6])
    return Track(seg.epochs, r, v, str(path))


def inertial_to_itrs(epochs: Time, r_m: np.ndarray, v_m_s: np.ndarray):
    """GCRS positions and velocities ``(N, 3)`` to ITRS (astropy, IAU 2006/2000A)."""
    # astropy.coordinates costs 0.15 s to import; only inertial tracks need it
    from astropy.coordinates import GCRS, ITRS, CartesianDifferential, CartesianRepresentation

    rep = CartesianRepresentation(r_m.T * u.m, differentials=CartesianDifferential(
        v_m_s.T * u.m / u.s))
    c = GCRS(rep, obstime=epochs).transform_to(ITRS(obstime=epochs))
    return (c.cartesian.xyz.to_value(u.m).T,
            c.cartesian.differentials["s"].d_xyz.to_value(u.m / u.s).T)


def write_track_csv(path: str | Path, epochs: Time, latitude_deg, longitude_deg,
                    height_m) -> None:
    t = epochs.utc
    t.precision = 6
    with open(path, "w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(TRACK_COLUMNS)
        for e, a, b, c in zip(t.isot, latitude_deg, longitude_deg, height_m, strict=True):
            w.writerow([e, f"{a:.9f}", f"{b:.9f}", f"{c:.3f}"])
