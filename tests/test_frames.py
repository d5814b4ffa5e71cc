"""Frames against astropy/ERFA (tests/authorities/frames_reference.csv)."""

import csv
from pathlib import Path

import erfa
import numpy as np
from astropy.time import Time, TimeDelta

from kiseki.frames import EarthRotation, geodetic_to_itrs, itrs_to_geodetic

one_millimetre = 1e-3
#: Earth orientation is frozen at the reference epoch apart from the Earth rotation angle
#: (frames.EarthRotation), so kiseki drifts from astropy linearly in time: measured
#: 1.805 cm and 1.52 um/s at +-600 s (3.0e-5 m per second of offset), 5.7 mm at 200 s.
#: Deterministic (final IERS values for 2010, round-off ~1e-6 m); the bounds leave ~10 %.
two_centimetres = 0.02
two_um_per_s = 2e-6
one_centimetre = 0.01
REFERENCE = Time("2010-06-13T13:51:00", scale="utc")


def _reference_rows():
    path = Path(__file__).parent / "authorities" / "frames_reference.csv"
    with open(path) as fh:
        return list(csv.DictReader(fh))


def test_site_gcrs_matches_astropy_over_ten_minutes():
    earth = EarthRotation.at(REFERENCE)
    for row in _reference_rows():
        lat, lon, h = (float(row[k]) for k in ("latitude_deg", "longitude_deg", "height_m"))
        dt = float(row["offset_s"])
        r, v = earth.site_gcrs(np.radians(lat), np.radians(lon), h, np.array([dt]))
        ref_r = np.array([float(row[k]) for k in ("x_m", "y_m", "z_m")])
        ref_v = np.array([float(row[k]) for k in ("vx_m_s", "vy_m_s", "vz_m_s")])
        assert np.linalg.norm(r[0] - ref_r) < two_centimetres, row
        assert np.linalg.norm(v[0] - ref_v) < two_um_per_s, row


def test_full_rotation_matches_erfa_c2t06a():
    earth = EarthRotation.at(REFERENCE)
    t = REFERENCE + TimeDelta(200.0, format="sec")
    from astropy.utils import iers

    xp, yp = iers.earth_orientation_table.get().pm_xy(t)
    m = erfa.c2t06a(t.tt.jd1, t.tt.jd2, t.ut1.jd1, t.ut1.jd2, xp.to_value("rad"),
                    yp.to_value("rad"))
    site = geodetic_to_itrs(np.radians(-31.2), np.radians(136.8), 165.0)
    ours = earth.to_gcrs(site, 200.0)
    assert np.linalg.norm(ours - m.T @ site) < one_centimetre  # measured 5.7 mm at 200 s


def test_precession_matters():
    """Ignoring bias-precession-nutation (Q = I in the CIO-based chain) moves a site by
    about 4 km in 2010 (the pole has moved 0.06 deg since J2000): far above 1 m."""
    earth = EarthRotation.at(REFERENCE)
    site = geodetic_to_itrs(np.radians(-29.013), np.radians(134.755), 220.0)
    full = earth.to_gcrs(site, 0.0)
    no_q = np.linalg.inv(earth.w @ np.array(_rz(earth.era0_rad))) @ site
    assert 3e3 < np.linalg.norm(full - no_q) < 6e3


def _rz(a):
    c, s = np.cos(a), np.sin(a)
    return [[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]]


def test_geodetic_round_trip_and_erfa(rng):
    lat = rng.uniform(-np.pi / 2, np.pi / 2, 2000)
    lon = rng.uniform(-np.pi, np.pi, 2000)
    h = rng.uniform(-10e3, 2000e3, 2000)
    r = geodetic_to_itrs(lat, lon, h)
    la, lo, hh = itrs_to_geodetic(r)
    assert np.max(np.abs(hh - h)) < one_millimetre
    assert np.max(np.abs(la - lat)) < 1e-12
    e_lon, e_lat, e_h = erfa.gc2gd(1, r)
    assert np.max(np.abs(e_h - hh)) < one_millimetre
    assert np.max(np.abs(e_lat - la)) < 1e-11


def test_height_of_inertial_position_matches_astropy():
    """Height above WGS84 of a GCRS point, against astropy's GCRS -> ITRS -> geodetic."""
    import astropy.units as u
    from astropy.coordinates import GCRS, ITRS, CartesianRepresentation

    earth = EarthRotation.at(REFERENCE)
    r = np.array([-2.9e6, -5.2e6, -3.4e6])
    t = REFERENCE + TimeDelta(60.0, format="sec")
    c = GCRS(CartesianRepresentation(r * u.m), obstime=t).transform_to(ITRS(obstime=t))
    ref = c.earth_location.to_geodetic("WGS84")
    lat, lon, h = earth.geodetic(r, 60.0)
    # astropy's GCRS->ITRS for a finite-distance point is geometric: measured 4e-6 m at 60 s
    # (the frozen-orientation drift above is 2 mm there, along the rotation, not height).
    assert abs(h - ref.height.to_value(u.m)) < one_millimetre
    assert abs(np.degrees(lat) - ref.lat.to_value(u.deg)) < 1e-6


def test_earth_rotation_vector():
    earth = EarthRotation.at(REFERENCE)
    w = earth.omega_gcrs_rad_s
    assert abs(np.linalg.norm(w) - 7.292115e-5) < 1e-10
    # The pole is tilted from the GCRS z axis by precession since J2000 (about 0.05 deg).
    tilt = np.degrees(np.arccos(w[2] / np.linalg.norm(w)))
    assert 0.02 < tilt < 0.1
