"""KML: a track as a LineString (absolute altitude) with the stations as placemarks.

KML's ``absolute`` altitude mode reads altitudes as above mean sea level (OGC KML 2.2,
``kml:altitudeModeEnum``), while kiseki's heights are above the WGS84 ellipsoid. With the
``geoid`` extra the two are told apart: KML gets ``H = h - N`` with ``N`` the EGM2008 geoid
height (:mod:`kiseki.geoid`). Without it KML gets the ellipsoidal heights as they are, off
by ``N`` (-107 m to +86 m over the globe), and the track's description says so.
"""

from __future__ import annotations

from pathlib import Path
from xml.sax.saxutils import escape

import numpy as np

from kiseki.errors import InputError
from kiseki.geoid import INSTALL_HINT, geoid_height_m

#: What a KML track's description says of its altitudes, with and without the geoid extra.
MSL_NOTE = ("Altitudes above mean sea level, as KML's absolute mode reads them: kiseki's "
            "heights above the WGS84 ellipsoid less the EGM2008 geoid height ({n})")
ELLIPSOID_NOTE = ("Altitudes are heights above the WGS84 ellipsoid, not above mean sea level "
                  "as KML's absolute mode reads them: a viewer shows the track off by the "
                  "geoid height here (-107 m to +86 m over the globe). The geoid extra "
                  f"converts them: {INSTALL_HINT}")


def kml_altitudes_m(latitude_deg, longitude_deg, height_m) -> tuple[np.ndarray, str]:
    """Altitudes for KML's ``absolute`` mode and the sentence that says what they are:
    above mean sea level (``h - N``, EGM2008) with the ``geoid`` extra, else the
    ellipsoidal heights ``h`` themselves."""
    h = np.asarray(height_m, dtype=float)
    try:
        n = geoid_height_m(latitude_deg, longitude_deg)
    except InputError:  # the geoid extra is not installed
        return h, ELLIPSOID_NOTE
    span = (f"N = {float(np.min(n)):.1f} m" if np.ptp(n) < 0.05 else
            f"N = {float(np.min(n)):.1f} to {float(np.max(n)):.1f} m")
    return h - n, MSL_NOTE.format(n=span)


def kml_text(name: str, latitude_deg, longitude_deg, height_m, stations=()) -> str:
    """The KML document of a track (``height_m`` above the WGS84 ellipsoid, written as
    :func:`kml_altitudes_m` gives them) and stations (on the ground)."""
    altitude, note = kml_altitudes_m(latitude_deg, longitude_deg, height_m)
    coords = " ".join(f"{lo:.7f},{la:.7f},{h:.1f}" for la, lo, h in
                      zip(latitude_deg, longitude_deg, altitude, strict=True))
    marks = "".join(
        f"<Placemark><name>{escape(s.id)}</name><Point><coordinates>{s.longitude_deg:.7f},"
        f"{s.latitude_deg:.7f},0</coordinates></Point></Placemark>"
        for s in stations)
    return (
        '<?xml version="1.0" encoding="UTF-8"?>\n'
        '<kml xmlns="http://www.opengis.net/kml/2.2"><Document>'
        f"<name>{escape(name)}</name>"
        '<Style id="track"><LineStyle><color>ff00a5ff</color><width>3</width></LineStyle>'
        "</Style>"
        f"<Placemark><name>{escape(name)} trajectory (kiseki)</name>"
        f"<description>{escape(note)}.</description>"
        "<styleUrl>#track</styleUrl><LineString><extrude>1</extrude>"
        "<altitudeMode>absolute</altitudeMode>"
        f"<coordinates>{coords}</coordinates></LineString></Placemark>{marks}"
        "</Document></kml>\n")


def write_kml(path: str | Path, name: str, latitude_deg, longitude_deg, height_m,
              stations=()) -> None:
    """Write :func:`kml_text` to ``path``."""
    Path(path).write_text(kml_text(name, latitude_deg, longitude_deg, height_m, stations),
                          encoding="utf-8")
