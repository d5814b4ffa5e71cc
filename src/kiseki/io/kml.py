"""KML: a track as a LineString (absolute altitude) with the stations as placemarks."""

from __future__ import annotations

from pathlib import Path
from xml.sax.saxutils import escape


def kml_text(name: str, latitude_deg, longitude_deg, height_m, stations=()) -> str:
    """The KML document of a track (heights above the WGS84 ellipsoid) and stations."""
    coords = " ".join(f"{lo:.7f},{la:.7f},{h:.1f}" for la, lo, h in
                      zip(latitude_deg, longitude_deg, height_m, strict=True))
    marks = "".join(
        f"<Placemark><name>{escape(s.id)}</name><Point><coordinates>{s.longitude_deg:.7f},"
        f"{s.latitude_deg:.7f},{s.height_m:.1f}</coordinates></Point></Placemark>"
        for s in stations)
    return (
        '<?xml version="1.0" encoding="UTF-8"?>\n'
        '<kml xmlns="http://www.opengis.net/kml/2.2"><Document>'
        f"<name>{escape(name)}</name>"
        '<Style id="track"><LineStyle><color>ff00a5ff</color><width>3</width></LineStyle>'
        "</Style>"
        f"<Placemark><name>{escape(name)} trajectory (kiseki)</name>"
        "<description>Heights above the WGS84 ellipsoid; Google Earth reads absolute "
        "altitudes as above sea level, which differs by the geoid height (up to about "
        "100 m).</description>"
        "<styleUrl>#track</styleUrl><LineString><extrude>1</extrude>"
        "<altitudeMode>absolute</altitudeMode>"
        f"<coordinates>{coords}</coordinates></LineString></Placemark>{marks}"
        "</Document></kml>\n")


def write_kml(path: str | Path, name: str, latitude_deg, longitude_deg, height_m,
              stations=()) -> None:
    """Write :func:`kml_text` to ``path``."""
    Path(path).write_text(kml_text(name, latitude_deg, longitude_deg, height_m, stations),
                          encoding="utf-8")
