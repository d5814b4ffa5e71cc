"""The descent's drag and its landing products against a symmetry and outside readers.

* Galilean invariance: drag depends on the velocity relative to the air only, so a body
  moving at ``W + u`` in a uniform wind ``W`` feels the drag of one moving at ``u`` in still
  air (the Mach number included: transonic ``u``, where C_D changes fastest); the two
  accelerations differ by the Coriolis term of ``W`` alone, ``-2 w x W``.
* Ellipse rings read back by someone else's reader (geojson: RFC 7946 positions are
  ``[lon, lat]``; KML 2.2 ``lon,lat,alt``; gpxpy for GPX ``lat=`` / ``lon=``), turned into
  east-north metres with astropy's WGS84 geodetic-to-Cartesian conversion, lie at
  Mahalanobis distance ``k`` of the prediction's mean and covariance.
* A trajectory's KML read by fastkml: ``lon,lat,alt`` with altitudes above the geoid.
"""

import io
import json
import xml.etree.ElementTree as ET
import zipfile

import geojson
import gpxpy
import numpy as np
import pytest
from astropy import units as u
from astropy.coordinates import EarthLocation
from astropy.time import Time
from fastkml import kml

from kiseki.descent.bodies import Meteorite
from kiseki.descent.drag import DRAG_TABLES
from kiseki.descent.flight import FlightParameters, ballistic_rates
from kiseki.descent.predict import predict_landing
from kiseki.descent.profile import Profile
from kiseki.descent.start import EndPoint
from kiseki.frames import ERA_RATE_RAD_S, enu_basis, geodetic_to_itrs
from kiseki.geoid import geoid_height_m
from kiseki.io.kml import kml_text
from kiseki.io.landing import to_geojson, to_gpx, to_kmz
from kiseki.sensors import Sensor


def test_drag_in_a_uniform_wind_is_still_air_drag_of_the_air_relative_velocity():
    still = Profile.standard(top_m=30e3)
    ones = np.ones_like(still.height_m)
    wind_en = np.array([40.0, -25.0])
    windy = Profile(still.height_m, still.density_kg_m3, still.temperature_k,
                    still.pressure_pa, wind_en[0] * ones, wind_en[1] * ones,
                    0.0 * ones, "uniform wind")
    lat, lon = np.radians(-29.3), np.radians(137.5)
    r = geodetic_to_itrs(lat, lon, 10e3)
    e, n, up = enu_basis(lat, lon)
    wind = wind_en[0] * e + wind_en[1] * n
    p = FlightParameters(np.full(1, 2e-3), np.ones(1))
    table = DRAG_TABLES["sphere"]
    # 300 m/s at 10 km, where sound goes at 299.5 m/s: Mach 1.0 in the air, 1.09 over ground.
    for u_air in (300.0 * (0.6 * e - 0.8 * up), 280.0 * (-0.6 * n - 0.8 * up)):
        rates_w, drag_w = ballistic_rates(np.r_[r, wind + u_air][None], windy, table, p)
        rates_s, drag_s = ballistic_rates(np.r_[r, u_air][None], still, table, p)
        np.testing.assert_allclose(drag_w, drag_s, rtol=1e-12)
        coriolis = -2.0 * np.cross([0.0, 0.0, ERA_RATE_RAD_S], wind)
        np.testing.assert_allclose(rates_w[0, 3:] - rates_s[0, 3:], coriolis, atol=1e-9)


@pytest.fixture(scope="module")
def prediction():
    start = EndPoint(Time("2015-11-27T10:43:51.6"),
                     np.array([-29.2654, 137.4779, 18017.0, 3103.0, 21.8, 82.6]),
                     np.array([0.0008, 0.0008, 100.0, 300.0, 0.02, 0.02]), "test")
    return predict_landing(start, Meteorite(1.0), method="unscented")


def _mahalanobis(p, lat_deg, lon_deg):
    """Independent of kiseki's frames: astropy's WGS84 Cartesian, the tangent plane at the
    prediction's origin (east = (-sin lon, cos lon, 0), north = (-sin lat cos lon, ...))."""
    def xyz(lat, lon):
        loc = EarthLocation.from_geodetic(lon * u.deg, lat * u.deg,
                                          p.ground_height_m * u.m)
        return np.stack([loc.x.to_value(u.m), loc.y.to_value(u.m), loc.z.to_value(u.m)], -1)

    la0, lo0 = np.radians(p.origin_lat_deg), np.radians(p.origin_lon_deg)
    east = np.array([-np.sin(lo0), np.cos(lo0), 0.0])
    north = np.array([-np.sin(la0) * np.cos(lo0), -np.sin(la0) * np.sin(lo0), np.cos(la0)])
    d = xyz(np.asarray(lat_deg), np.asarray(lon_deg)) - xyz(p.origin_lat_deg,
                                                            p.origin_lon_deg)
    en = np.stack([d @ east, d @ north], -1) - p.mean_en_m
    return np.sqrt(np.einsum("...i,ij,...j->...", en, np.linalg.inv(p.covariance_en_m2), en))


def _check_ring(p, k, lat, lon, digits=7):
    """Positions written to 1e-7 deg (1.1 cm; the geojson reader keeps 6 digits, 11 cm):
    k to the half-diagonal of that grid over the minor axis."""
    a_minor = p.ellipse_axes_m(1.0)[1]
    step_m = 10.0**-digits * np.pi / 180.0 * 6.4e6
    np.testing.assert_allclose(_mahalanobis(p, lat, lon), k, atol=step_m / a_minor)


def test_geojson_rings_are_lon_lat_at_k_sigma(prediction):
    p = prediction
    coll = geojson.loads(to_geojson(p))
    rings = {f["properties"]["name"]: np.array(f["geometry"]["coordinates"][0])
             for f in coll["features"] if f["geometry"]["type"] == "Polygon"}
    assert sorted(rings) == ["1-sigma", "2-sigma", "3-sigma"]
    for k in (1, 2, 3):
        ring = rings[f"{k}-sigma"]
        _check_ring(p, k, ring[:, 1], ring[:, 0], digits=6)


def test_kml_and_gpx_ellipses_at_k_sigma(prediction):
    p = prediction
    doc = zipfile.ZipFile(io.BytesIO(to_kmz(p))).read("doc.kml").decode()
    ns = {"k": "http://www.opengis.net/kml/2.2"}
    found = 0
    for mark in ET.fromstring(doc).iter(f"{{{ns['k']}}}Placemark"):
        name = mark.find("k:name", ns).text
        if name.endswith("-sigma"):
            text = mark.find(".//k:coordinates", ns).text.split()
            lon, lat, _ = np.array([t.split(",") for t in text], dtype=float).T
            _check_ring(p, int(name[0]), lat, lon)
            found += 1
    assert found == 3
    gpx = gpxpy.parse(to_gpx(p))
    routes = {r.name: r for r in gpx.routes}
    for k in (1, 2, 3):
        pts = routes[f"{k}-sigma"].points
        _check_ring(p, k, np.array([q.latitude for q in pts]),
                    np.array([q.longitude for q in pts]))
    assert json.loads(to_geojson(p))["features"][0]["geometry"]["coordinates"] == [
        p.point_lon_deg, p.point_lat_deg]


def test_trajectory_kml_positions_are_lon_lat_alt_above_the_geoid():
    """KML 2.2 (OGC 07-147r2, 9.8): ``lon,lat,alt``, altitudes in ``absolute`` mode above
    mean sea level: the ellipsoidal height less the geoid height (EGM2008)."""
    lat, lon, h = np.array([-30.1, -30.4]), np.array([136.2, 136.9]), np.array([60e3, 35e3])
    site = Sensor("WOOMERA", -31.2, 136.8, 160.0, 60.0)
    doc = kml.KML.from_string(kml_text("X", lat, lon, h, (site,)).encode()).features[0]
    marks = {f.name: f for f in doc.features}
    coords = np.array(list(marks["X trajectory (kiseki)"].geometry.coords))
    np.testing.assert_allclose(coords[:, 0], lon, atol=1e-7)  # written to 7 decimals
    np.testing.assert_allclose(coords[:, 1], lat, atol=1e-7)
    n = geoid_height_m(lat, lon)
    assert np.all(np.abs(n) > 1.0)  # the test tells h - N from h + N only where N is not 0
    np.testing.assert_allclose(coords[:, 2], h - n, atol=0.05)  # altitudes to 0.1 m
    point = list(marks["WOOMERA"].geometry.coords)[0]
    assert point[:2] == pytest.approx((136.8, -31.2), abs=1e-7)
