"""Landing prediction: the Murrili fall against its find, Monte Carlo against the unscented
transform, calibration, bad input, and the DFN end-point reader."""

from pathlib import Path

import numpy as np
import pytest
from astropy.time import Time

from kiseki.descent import HAYABUSA_CAPSULE, CartesianStart, Meteorite, Profile, predict_landing
from kiseki.descent.calibration import calibrate
from kiseki.descent.start import EndPoint
from kiseki.errors import InputError
from kiseki.frames import enu_basis, geodetic_to_itrs
from kiseki.io.darkflight_cfg import read_darkflight_cfg
from kiseki.io.wind_profile import read_dfn_profile

MURRILI = Path(__file__).parent / "data" / "dfn-murrili-darkflight"  # copied from the shared data
#: The find (Meteoritical Bulletin) and the lake-bed ground level.
FIND_LAT_DEG, FIND_LON_DEG, GROUND_M = -29.26089, 137.53765, -15.0
#: Wind uncertainty we assume for the WRF profile (DFN's file states none): 2 m/s per
#: component, correlated over 2 km of height.
WIND_SIGMA_M_S = 2.0


def _distance_to_polyline(points_en, p):
    a, b = points_en[:-1], points_en[1:]
    ab = b - a
    s = np.clip(np.sum((p - a) * ab, axis=1) / np.sum(ab * ab, axis=1), 0.0, 1.0)
    return float(np.min(np.linalg.norm(a + s[:, None] * ab - p, axis=1)))


def test_murrili_fall_line_and_prediction():
    end = read_darkflight_cfg(MURRILI / "DN151127_01_end_point.cfg")
    prof = read_dfn_profile(MURRILI / "DN151127_01_wind_profile.csv", WIND_SIGMA_M_S)
    # A sphere of H5 bulk density; the stone's mass from the find, with DFN's stated
    # end-point sigmas, the wind sigma above, and 10 % (1-sigma) on the drag.
    body = Meteorite(1.68, 3400.0, "sphere", sigma_ln_cd=0.1)
    p = predict_landing(end, body, prof, samples=300, seed=1, ground_height_m=GROUND_M)
    find = p.to_en_m(FIND_LAT_DEG, FIND_LON_DEG)
    line = p.fall_line
    assert line.mass_kg[0] == pytest.approx(0.01) and line.mass_kg[-1] == pytest.approx(10.0)
    to_line = _distance_to_polyline(p.to_en_m(line.lat_deg, line.lon_deg), find)
    to_point = float(np.linalg.norm(find - p.mean_en_m))
    # Measured: 4 m to the fall line, 266 m to the 1.68 kg prediction (1000 samples; with
    # 300 the mean moves by ~10 m of Monte Carlo noise). Issue targets: 150 m and 400 m.
    assert to_line < 150.0
    assert to_point < 400.0
    # Inside the 2-sigma region (measured 1.7 sigma), so inside 3 sigma too.
    assert p.mahalanobis(FIND_LAT_DEG, FIND_LON_DEG) < 2.0
    assert "DFN profile" in p.atmosphere and "2 m/s" in p.atmosphere
    assert p.strewn_field.pdf.shape == (81, 81)
    # The density grid integrates to about 1 (it spans +-4 sigma).
    f = p.strewn_field
    cell = np.diff(f.east_m)[0] * np.diff(f.north_m)[0]
    assert np.sum(f.pdf) * cell == pytest.approx(1.0, abs=0.03)
    assert p.impact_epoch > end.epoch


def _end_point():
    return EndPoint(Time("2015-11-27T10:43:51.6"),
                    np.array([-29.2654, 137.4779, 18017.0, 3103.0, 21.8, 82.6]),
                    np.array([0.0008, 0.0008, 100.0, 300.0, 0.02, 0.02]), "test")


def test_monte_carlo_and_unscented_agree():
    prof = Profile.standard(top_m=25e3).with_wind_sigma(2.0)
    body = Meteorite(1.0, 3400.0, "sphere", sigma_ln_cd=0.1)
    mc = predict_landing(_end_point(), body, prof, samples=400, seed=2)
    ut = predict_landing(_end_point(), body, prof, method="unscented")
    sig = np.sqrt(np.diag(mc.covariance_en_m2))
    # Means within 0.25 sigma (MC noise 0.05 sigma at 400 samples, plus UT's
    # linearisation); spreads within 20 % (MC noise on a sigma: 3.5 %).
    assert np.all(np.abs(mc.mean_en_m - ut.mean_en_m) < 0.25 * sig)
    np.testing.assert_allclose(np.sqrt(np.diag(ut.covariance_en_m2)), sig, rtol=0.2)
    assert ut.samples % 2 == 0 and ut.samples < 200


def test_calibration_small():
    prof = Profile.standard(top_m=25e3).with_wind_sigma(2.0)
    body = Meteorite(1.0, 3400.0, "sphere", sigma_ln_cd=0.1, sigma_ln_mass=0.2)
    c = calibrate(_end_point(), body, prof, runs=12, samples=60, method="unscented", seed=5)
    # 12 runs only (seconds): a binomial check that nothing is grossly off; the 200-run
    # figures come from benchmarks/bench_landing.py.
    assert c.fractions[3] >= 10 / 12
    assert 1 / 12 <= c.fractions[1] <= 11 / 12


def test_capsule_under_canopy_lands_slowly():
    lat, lon = np.radians(-30.5), np.radians(136.0)
    r = geodetic_to_itrs(lat, lon, 35e3)
    e, n, u = enu_basis(lat, lon)
    v = 1500.0 * (0.6 * e - 0.8 * u)
    start = CartesianStart(Time("2010-06-13T13:52:20"), np.concatenate([r, v]),
                           np.diag([100.0, 100, 100, 5, 5, 5]) ** 2)
    prof = Profile.standard(top_m=40e3)
    p = predict_landing(start, HAYABUSA_CAPSULE, prof, samples=100, seed=0)
    # 10 km at 6 m/s at sea level (faster higher up): 15-35 minutes under canopy.
    assert 900.0 < p.impact_t_s < 2400.0
    assert p.fall_line is None and p.strewn_field is None
    assert p.track_height_m[0] == pytest.approx(35e3, abs=1.0)


def test_bad_input():
    with pytest.raises(InputError, match="mass_kg"):
        Meteorite(-1.0)
    with pytest.raises(InputError, match="density_kg_m3"):
        Meteorite(1.0, 30000.0)
    with pytest.raises(InputError, match="method"):
        predict_landing(_end_point(), Meteorite(1.0), method="nope")
    with pytest.raises(InputError, match="positive semi-definite"):
        CartesianStart(Time("2010-06-13T13:52:20"), np.zeros(6), -np.eye(6))


CFG = """[met]
name = X
mass0 = 1.68
rdens0 = 3500.0
lat0 = -29.2
dlat = 0.0008
lon0 = 137.4
dlon = 0.0008
z0 = {z0}
dz = 100
vtot0 = 3102.8
dvtot = 300
zenangle = 21.8
dzenith = 0.02
azimuth0 = 82.6
dazimuth0 = 0.02
exposure_time = 2015-11-27T10:43:51.626

[gnd]
gndlvl = -15.0
"""


def test_end_point_reader(tmp_path):
    path = tmp_path / "x.cfg"
    path.write_text(CFG.format(z0="18017.4"))
    ep = read_darkflight_cfg(path)
    assert ep.mean[2] == 18017.4 and ep.sigma[3] == 300.0 and ep.ground_height_m == -15.0
    path.write_text(CFG.format(z0="eighteen"))
    with pytest.raises(InputError) as err:
        read_darkflight_cfg(path)
    assert err.value.line == 9 and err.value.field == "z0"
    path.write_text(CFG.format(z0="18017.4").replace("dvtot = 300\n", ""))
    with pytest.raises(InputError, match="missing"):
        read_darkflight_cfg(path)


def test_products_are_well_formed():
    import io
    import json
    import xml.etree.ElementTree as ET
    import zipfile

    from kiseki.io.landing import to_geojson, to_gpx, to_kmz, to_rdm
    p = predict_landing(_end_point(), Meteorite(1.0), samples=50, seed=0,
                        fall_line_masses_kg=np.array([0.1, 1.0]), grid_cells=5)
    gj = json.loads(to_geojson(p))
    assert gj["features"][0]["geometry"]["coordinates"] == [p.point_lon_deg, p.point_lat_deg]
    kml = zipfile.ZipFile(io.BytesIO(to_kmz(p))).read("doc.kml")
    assert ET.fromstring(kml).tag.endswith("kml")
    gpx = ET.fromstring(to_gpx(p))
    # The point and two masses as waypoints; the three ellipses and the fall line as routes.
    assert [e.tag.split("}")[1] for e in gpx].count("wpt") == 3
    assert [e.tag.split("}")[1] for e in gpx].count("rte") == 4
    rdm = to_rdm(p, "DN151127_01")
    assert "NOMINAL_IMPACT_EPOCH = " + p.impact_epoch.utc.isot in rdm
    # CCSDS 508.1-B-1: the mandatory keywords, in the order of tables 3-1 to 3-3, and KVN
    # without META/DATA blocks.
    keys = [ln.split("=")[0].strip() for ln in rdm.splitlines() if "=" in ln]
    mandatory = ["CCSDS_RDM_VERS", "CREATION_DATE", "ORIGINATOR", "MESSAGE_ID", "OBJECT_NAME",
                 "INTERNATIONAL_DESIGNATOR", "CONTROLLED_REENTRY", "CENTER_NAME",
                 "TIME_SYSTEM", "EPOCH_TZERO", "ORBIT_LIFETIME", "REENTRY_ALTITUDE"]
    assert [k for k in keys if k in mandatory] == mandatory
    assert "META_START" not in rdm and "DATA_START" not in rdm
    conf = [float(ln.split("=")[1].split("[")[0]) for ln in rdm.splitlines()
            if "_CONFIDENCE =" in ln]
    assert conf == sorted(conf) and len(conf) == 3  # 3.5.16: increasing
    assert keys.index("IMPACT_REF_FRAME") < keys.index("NOMINAL_IMPACT_LON")


def test_a_start_at_or_below_the_ground_is_refused():
    """A DFN end point below its own ground level flew for 0 s and reported a landing:
    refused, naming the two heights."""
    from kiseki.descent.landing import LandingSetup, predict_from_start
    from kiseki.errors import InputError

    body = Meteorite(1.0, 3400.0, "sphere", sigma_ln_cd=0.1)
    setup = LandingSetup(body, Profile.standard(top_m=25e3), samples=20,
                         ground_height_m=18_500.0)
    with pytest.raises(InputError, match="18017 m, at or below the ground at 18500 m"):
        predict_from_start(_end_point(), setup, source="end.cfg")
