"""Every format kiseki writes, opened by someone else's reader: ccsds-ndm for CCSDS TDM, OEM
and RDM; fastkml for KML and KMZ; gpxpy for GPX; geojson for GeoJSON (RFC 7946)."""

import json
import zipfile

import geojson
import gpxpy
import numpy as np
import pytest
from astropy.time import Time
from ccsds_ndm.ndm_io import NdmIo
from fastkml import kml

from kiseki.cli import main
from kiseki.errors import InputError
from kiseki.geoid import geoid_height_m
from kiseki.io import kml as kiseki_kml
from kiseki.io.estimate_products import write_measurements_tdm
from kiseki.io.formats import read_measurement_files
from kiseki.io.oem import OemSegment, read_oem, write_oem
from kiseki.io.tdm import TdmSegment, read_tdm, write_tdm
from kiseki.io.trajectory_csv import read_trajectory_csv

#: Printed precision of a KML altitude (0.1 m) and a geoid height read twice (same grid).
one_decimetre = 0.1
#: OEM positions are written in km with 16 digits: 1 mm is loose.
one_millimetre_km = 1e-6


@pytest.fixture(scope="module")
def products(tmp_path_factory):
    """``kiseki simulate``, ``estimate --land`` (a capsule) and ``land`` of a meteorite (its
    fall line: GPX and KML carry more)."""
    root = tmp_path_factory.mktemp("outside")
    sim, est, met = root / "sim", root / "est", root / "met"
    assert main(["simulate", "hayabusa", "--out", str(sim)]) == 0
    assert main(["estimate", "--sensors", str(sim / "sensors.toml"), "--initial",
                 str(sim / "initial.toml"), "--vehicle", str(sim / "vehicle.toml"),
                 "--out", str(est), "--no-smoother", "--no-plots", "--land", "--samples",
                 "20", str(sim / "measurements.tdm")]) == 0
    assert main(["land", str(est), "--mass-kg", "2", "--samples", "20", "--no-plots",
                 "--out", str(met)]) == 0
    return sim, est, met


def test_tdm_opens_in_ccsds_ndm_in_the_frame_given(products, tmp_path):
    sim, est, _ = products
    for path in (sim / "measurements.tdm", est / "measurements_used.tdm"):
        tdm = NdmIo().from_path(path)
        ours = read_tdm(path)
        assert len(tdm.body.segment) == len(ours) == 3
        for seg, mine in zip(tdm.body.segment, ours, strict=True):
            assert seg.metadata.participant_1 == mine.participant
            assert seg.metadata.reference_frame.value == "ICRF"  # as simulate wrote it
            # One record per angle (TDM 503.0-B-2: keyword, epoch, value).
            assert len(seg.data.observation) == 2 * len(mine)
            first = seg.data.observation[0]
            assert first.angle_1.value == pytest.approx(mine.angle_1_deg[0], abs=1e-9)
    # Each frame kiseki reads is written back as given (GCRF, EME2000 and ICRF).
    text = (sim / "measurements.tdm").read_text()
    for frame in ("GCRF", "EME2000", "ICRF"):
        src = tmp_path / f"{frame}.tdm"
        src.write_text(text.replace("REFERENCE_FRAME = ICRF", f"REFERENCE_FRAME = {frame}"))
        out = tmp_path / f"{frame}_used.tdm"
        write_measurements_tdm(out, read_measurement_files([src]))
        assert {s.reference_frame for s in read_tdm(out)} == {frame}
        if frame != "GCRF":  # ccsds-ndm knows no GCRF for TDM; kiseki keeps what it read
            assert NdmIo().from_path(out).body.segment[0].metadata.reference_frame.value \
                == frame


def test_a_bearing_segment_opens_in_ccsds_ndm(tmp_path):
    epochs = Time(["2010-06-13T13:51:40", "2010-06-13T13:51:41"], scale="utc")
    path = tmp_path / "bearing.tdm"
    write_tdm(path, [TdmSegment.create("DF1", "AZEL", epochs, [120.0, 121.5], None)])
    seg = NdmIo().from_path(path).body.segment[0]
    assert [o.angle_1.value for o in seg.data.observation] == [120.0, 121.5]
    assert all(o.angle_2 is None for o in seg.data.observation)


def test_oem_opens_in_ccsds_ndm(products):
    _, est, _ = products
    oem = NdmIo().from_path(est / "trajectory.oem")
    seg = oem.body.segment[0]
    ours = read_oem(est / "trajectory.oem")[0]
    assert seg.metadata.ref_frame == "GCRF" and seg.metadata.center_name == "EARTH"
    assert len(seg.data.state_vector) == len(ours.epochs)
    assert len(seg.data.covariance_matrix) == len(ours.epochs)
    last = seg.data.state_vector[-1]
    np.testing.assert_allclose([last.x.value, last.y.value, last.z.value],
                               ours.states[-1, :3] / 1e3, atol=one_millimetre_km)


def test_rdm_opens_in_ccsds_ndm(products):
    _, est, met = products
    for folder in (est / "landing", met):
        rdm = NdmIo().from_path(folder / "landing.rdm")
        impact = rdm.body.segment.data.ground_impact_parameters
        s = json.loads((folder / "landing.json").read_text())
        assert impact.nominal_impact_lat.value == pytest.approx(
            s["predicted_point"]["latitude_deg"], abs=1e-6)
        assert impact.nominal_impact_lon.value == pytest.approx(
            s["predicted_point"]["longitude_deg"], abs=1e-6)
        assert impact.impact_3_confidence.value == pytest.approx(98.9)


def _placemarks(text: bytes):
    doc = kml.KML.from_string(text).features[0]
    return {f.name: f for f in doc.features}


def test_kml_and_kmz_open_in_fastkml_with_sea_level_altitudes(products):
    _, est, met = products
    marks = _placemarks((est / "trajectory.kml").read_bytes())
    [track] = [f for n, f in marks.items() if n.endswith("trajectory (kiseki)")]
    assert {"COOBER_PEDY", "TARCOOLA", "WOOMERA"} <= set(marks)
    coords = np.array(list(track.geometry.coords))
    _, _, cols = read_trajectory_csv(est / "trajectory.csv")
    np.testing.assert_allclose(coords[:, 0], cols["longitude_deg"], atol=1e-6)
    # KML's absolute mode is above mean sea level: the ellipsoidal height less N (EGM2008).
    n = geoid_height_m(cols["latitude_deg"], cols["longitude_deg"])
    np.testing.assert_allclose(coords[:, 2], cols["height_m"] - n, atol=one_decimetre)
    assert "mean sea level" in track.description and "EGM2008" in track.description
    for folder in (est / "landing", met):
        with zipfile.ZipFile(folder / "landing.kmz") as z:
            marks = _placemarks(z.read("doc.kml"))
        assert {"predicted landing", "1-sigma", "2-sigma", "3-sigma", "nominal track"} \
            <= set(marks)
        assert "mean sea level" in marks["nominal track"].description
    assert "fall line" in marks  # the meteorite's, with a placemark per mass
    assert sum(n.endswith(" kg") for n in marks) >= 2


def test_kml_without_the_geoid_extra_says_its_altitudes_are_ellipsoidal(monkeypatch):
    def missing(*_):
        raise InputError("the geoid model is not installed")

    monkeypatch.setattr(kiseki_kml, "geoid_height_m", missing)
    text = kiseki_kml.kml_text("X", [-30.0, -30.1], [136.0, 136.1], [50e3, 40e3])
    [track] = _placemarks(text.encode()).values()
    assert [c[2] for c in track.geometry.coords] == [50e3, 40e3]
    assert "heights above the WGS84 ellipsoid, not above mean sea level" in track.description
    assert "kiseki[geoid]" in track.description


def test_gpx_opens_in_gpxpy_with_the_ellipses_as_routes(products):
    _, est, met = products
    for folder in (est / "landing", met):
        gpx = gpxpy.parse((folder / "landing.gpx").read_text())
        s = json.loads((folder / "landing.json").read_text())
        assert gpx.waypoints[0].name == "predicted landing"
        assert gpx.waypoints[0].latitude == pytest.approx(
            s["predicted_point"]["latitude_deg"], abs=1e-6)
        routes = {r.name: r for r in gpx.routes}
        assert {"1-sigma", "2-sigma", "3-sigma"} <= set(routes)
        ring = routes["3-sigma"].points
        assert len(ring) > 10 and (ring[0].latitude, ring[0].longitude) == (
            ring[-1].latitude, ring[-1].longitude)
    assert "fall line" in routes and len(gpx.waypoints) == 1 + len(s["fall_line"])


def _signed_area(ring) -> float:
    r = np.asarray(ring, dtype=float)
    return 0.5 * float(np.sum(r[:-1, 0] * r[1:, 1] - r[1:, 0] * r[:-1, 1]))


def test_geojson_is_valid_with_counter_clockwise_rings(products):
    _, est, met = products
    for folder in (est / "landing", met):
        collection = geojson.loads((folder / "landing.geojson").read_text())
        assert collection.is_valid, collection.errors()
        polygons = [f for f in collection["features"] if f["geometry"]["type"] == "Polygon"]
        assert [f["properties"]["name"] for f in polygons] == ["1-sigma", "2-sigma",
                                                               "3-sigma"]
        for f in polygons:
            [ring] = f["geometry"]["coordinates"]
            assert ring[0] == ring[-1] and len(ring) >= 4
            assert _signed_area(ring) > 0.0  # RFC 7946 3.1.6: exterior rings CCW


def test_a_written_oem_reopens_in_ccsds_ndm_after_kiseki_writes_it(tmp_path):
    """A state with its covariance as ``kiseki land`` reads it: both readers agree."""
    epochs = Time(["2010-06-13T13:52:00"], scale="utc")
    x = np.array([[-3.9e6, -4.3e6, -3.3e6, 1.0e3, -1.2e3, 0.5e3]])
    cov = np.diag([100.0] * 3 + [5.0] * 3)[None] ** 2
    path = tmp_path / "state.oem"
    write_oem(path, [OemSegment("CAPSULE", "CAPSULE", "EARTH", "GCRF", "UTC", epochs, x,
                                cov, epochs)])
    seg = NdmIo().from_path(path).body.segment[0]
    assert seg.data.state_vector[0].x.value == pytest.approx(-3.9e3)
    assert len(seg.data.covariance_matrix) == 1
