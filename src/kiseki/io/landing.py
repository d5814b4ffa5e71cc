"""Landing products a field team opens offline: GeoJSON, KMZ, GPX and CCSDS RDM (KVN).

Plain functions of a :class:`~kiseki.descent.predict.LandingPrediction`; each returns text
(or bytes for KMZ) and writes nothing: the command that calls them owns the files.
Coordinates are WGS84 degrees; the ellipses are the 1-, 2- and 3-sigma regions of the
predicted east-north covariance.
"""

from __future__ import annotations

import io
import json
import zipfile
from xml.sax.saxutils import escape

import numpy as np
from astropy.time import TimeDelta

from kiseki.descent.predict import LandingPrediction


def _ring(latlon: np.ndarray) -> list[list[float]]:
    return [[round(float(lo), 7), round(float(la), 7)] for la, lo in latlon]


def to_geojson(p: LandingPrediction) -> str:
    """A GeoJSON FeatureCollection: predicted point, ellipses, nominal track, fall line."""
    feats = [{"type": "Feature", "geometry": {"type": "Point", "coordinates": [
        p.point_lon_deg, p.point_lat_deg]}, "properties": {
        "name": "predicted landing", "impact_utc": p.impact_epoch.utc.isot,
        "method": p.method, "samples": p.samples, "atmosphere": p.atmosphere,
        "body": p.body}}]
    for k, poly in p.ellipses.items():
        feats.append({"type": "Feature", "geometry": {"type": "Polygon",
                      "coordinates": [_ring(poly)]}, "properties": {"name": f"{k}-sigma"}})
    feats.append({"type": "Feature", "geometry": {"type": "LineString", "coordinates": [
        [float(lo), float(la), float(h)] for la, lo, h in
        zip(p.track_lat_deg, p.track_lon_deg, p.track_height_m, strict=True)]},
        "properties": {"name": "nominal track"}})
    if p.fall_line is not None:
        f = p.fall_line
        feats.append({"type": "Feature", "geometry": {"type": "LineString", "coordinates": [
            [float(lo), float(la)] for la, lo in zip(f.lat_deg, f.lon_deg, strict=True)]},
            "properties": {"name": "fall line", "mass_kg": [float(m) for m in f.mass_kg]}})
    return json.dumps({"type": "FeatureCollection", "features": feats}, indent=1)


def to_kml(p: LandingPrediction) -> str:
    """KML: predicted point, ellipses, nominal track and the fall line with masses."""
    def coords(lat, lon, h=None):
        h = np.zeros_like(lat) if h is None else h
        return " ".join(f"{lo:.7f},{la:.7f},{z:.1f}" for la, lo, z in zip(lat, lon, h,
                                                                              strict=True))
    marks = [f"<Placemark><name>predicted landing</name><description>"
             f"{escape(p.impact_epoch.utc.isot)} UTC; {escape(p.atmosphere)}</description>"
             f"<Point><coordinates>{p.point_lon_deg:.7f},{p.point_lat_deg:.7f},0"
             f"</coordinates></Point></Placemark>"]
    for k, poly in p.ellipses.items():
        marks.append(f"<Placemark><name>{k}-sigma</name><LineString><coordinates>"
                     f"{coords(poly[:, 0], poly[:, 1])}</coordinates></LineString></Placemark>")
    track = coords(p.track_lat_deg, p.track_lon_deg, p.track_height_m)
    marks.append("<Placemark><name>nominal track</name><LineString><altitudeMode>absolute"
                 f"</altitudeMode><coordinates>{track}</coordinates></LineString></Placemark>")
    if p.fall_line is not None:
        f = p.fall_line
        marks.append(f"<Placemark><name>fall line</name><LineString><coordinates>"
                     f"{coords(f.lat_deg, f.lon_deg)}</coordinates></LineString></Placemark>")
        for m, la, lo in zip(f.mass_kg, f.lat_deg, f.lon_deg, strict=True):
            marks.append(f"<Placemark><name>{m:.3g} kg</name><Point><coordinates>"
                         f"{lo:.7f},{la:.7f},0</coordinates></Point></Placemark>")
    return ('<?xml version="1.0" encoding="UTF-8"?>\n<kml xmlns="http://www.opengis.net/kml/2.2">'
            f"<Document><name>landing prediction</name>{''.join(marks)}</Document></kml>\n")


def to_kmz(p: LandingPrediction) -> bytes:
    """The KML of :func:`to_kml` zipped as ``doc.kml`` (KMZ)."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("doc.kml", to_kml(p))
    return buf.getvalue()


def to_gpx(p: LandingPrediction) -> str:
    """GPX 1.1 waypoints: the predicted point and the fall-line masses."""
    pts = [(p.point_lat_deg, p.point_lon_deg, "predicted landing")]
    if p.fall_line is not None:
        f = p.fall_line
        pts += [(la, lo, f"{m:.3g} kg") for m, la, lo in zip(f.mass_kg, f.lat_deg, f.lon_deg,
                                                              strict=True)]
    wpt = "".join(f'<wpt lat="{la:.7f}" lon="{lo:.7f}"><name>{escape(n)}</name></wpt>'
                  for la, lo, n in pts)
    return ('<?xml version="1.0" encoding="UTF-8"?>\n<gpx version="1.1" creator="kiseki" '
            f'xmlns="http://www.topografix.com/GPX/1/1">{wpt}</gpx>\n')


def to_rdm(p: LandingPrediction, object_name: str = "UNKNOWN", originator: str = "KISEKI"
           ) -> str:
    """CCSDS Reentry Data Message (508.1-B-1) in KVN: impact epoch, point and confidence.

    The impact location is the predicted point; ``IMPACT_WINDOW`` the 1st-99th percentiles
    of the samples' times; ``IMPACT_LOCATION_CONFIDENCE`` the 3-sigma ellipse in kilometres
    (``IMPACT_*_SEMI_*`` semi-axes and the major axis azimuth), written as user-defined
    parameters where the standard has no keyword for an ellipse.
    """
    t0 = p.start_epoch.utc
    lo, hi = np.percentile(p.t_s, [1.0, 99.0])
    a, b, az = p.ellipse_axes_m(3.0)

    def when(dt):
        return (t0 + TimeDelta(dt, format="sec")).isot
    lines = [
        "CCSDS_RDM_VERS = 1.0", f"CREATION_DATE = {t0.now().utc.isot}",
        f"ORIGINATOR = {originator}", f"MESSAGE_ID = {originator}-{t0.isot}",
        "META_START", f"OBJECT_NAME = {object_name}", "CENTER_NAME = EARTH",
        "TIME_SYSTEM = UTC", "EPOCH_TZERO = " + t0.isot, "REENTRY_DISINTEGRATION = NONE",
        "REENTRY_UNCERTAINTY_METHOD = "
        + ("MONTE_CARLO" if p.method == "monte_carlo" else "UNSCENTED_TRANSFORM"),
        "META_STOP", "DATA_START",
        f"COMMENT atmosphere: {p.atmosphere}", f"COMMENT body: {p.body}",
        f"PREDICTED_IMPACT_EPOCH = {p.impact_epoch.utc.isot}",
        f"IMPACT_WINDOW_START = {when(lo)}", f"IMPACT_WINDOW_END = {when(hi)}",
        f"NOMINAL_IMPACT_LAT = {p.point_lat_deg:.7f}",
        f"NOMINAL_IMPACT_LON = {p.point_lon_deg:.7f}",
        f"NOMINAL_IMPACT_ALT = {p.ground_height_m / 1e3:.4f}",
        "IMPACT_LOCATION_CONFIDENCE = 98.9",
        f"USER_DEFINED_IMPACT_SEMI_MAJOR_KM = {a / 1e3:.4f}",
        f"USER_DEFINED_IMPACT_SEMI_MINOR_KM = {b / 1e3:.4f}",
        f"USER_DEFINED_IMPACT_MAJOR_AZIMUTH_DEG = {az:.2f}",
        "DATA_STOP",
    ]
    return "\n".join(lines) + "\n"
