"""Sensors on platforms: track interpolation error, velocities, track files, bad tracks."""

import numpy as np
import pytest

from kiseki.errors import InputError
from kiseki.frames import geodetic_to_itrs
from kiseki.io.oem import OemSegment, write_oem
from kiseki.io.tracks import inertial_to_itrs, read_track, write_track_csv
from kiseki.sensors import Sensor, Track
from kiseki.simulation.scenario import Aircraft

one_metre = 1.0
ten_centimetres = 0.1


def _turn_rate(t):
    """1.5 deg/s rate-one-half turn from 20 s to 60 s, rolled in and out over 5 s."""
    def smooth(x):
        x = np.clip(x, 0.0, 1.0)
        return x * x * (3.0 - 2.0 * x)

    return np.radians(1.5) * (smooth((t - 17.5) / 5.0) - smooth((t - 57.5) / 5.0))


def _turning_flight(t):
    """A 230 m/s flight at 12 km: straight, a 1.5 deg/s turn, straight again."""
    dt = 0.001
    fine = np.arange(0.0, t.max() + 1.0, dt)
    hd = np.radians(90.0) + np.concatenate([[0.0], np.cumsum(_turn_rate(fine[:-1]) * dt)])
    east = np.concatenate([[0.0], np.cumsum(230.0 * np.sin(hd[:-1]) * dt)])
    north = np.concatenate([[0.0], np.cumsum(230.0 * np.cos(hd[:-1]) * dt)])
    e = np.interp(t, fine, east)
    n = np.interp(t, fine, north)
    lat = 40.1 + np.degrees(n / 6371e3)
    lon = -118.9 + np.degrees(e / (6371e3 * np.cos(np.radians(40.1))))
    return lat, lon, np.full(t.shape, 12000.0), np.interp(t, fine, hd)


def test_track_interpolation_error_on_a_turning_flight(earth):
    """Logged at 0.5 Hz, interpolated to 1 Hz epochs (cubic spline, no logged velocities):
    within 10 cm through the roll-in and roll-out (measured 6.6 cm there, micrometres on the
    straight legs and in the steady turn); at 250 km range 10 cm is 0.08 arcsec, far below a
    fireball camera's 72 arcsec. Velocity within 0.2 m/s (measured 0.11 m/s)."""
    t_log = np.arange(0.0, 80.01, 2.0)
    lat, lon, h, _ = _turning_flight(t_log)
    track = Track.from_geodetic(earth.time_frame.to_time(t_log), lat, lon, h)
    sensor = Sensor("DC8", lat[0], lon[0], h[0], 72.0, track)
    t = np.arange(1.0, 79.5, 1.0)
    r, v = sensor.itrs_states(earth, t)
    la, lo, hh, _ = _turning_flight(t)
    ref = geodetic_to_itrs(np.radians(la), np.radians(lo), hh)
    err = np.linalg.norm(r - ref, axis=-1)
    assert err.max() < ten_centimetres
    assert np.median(err) < 1e-3
    fd = (geodetic_to_itrs(*(np.radians(a) if i < 2 else a for i, a in
                             enumerate(_turning_flight(t + 0.005)[:3])))
          - geodetic_to_itrs(*(np.radians(a) if i < 2 else a for i, a in
                               enumerate(_turning_flight(t - 0.005)[:3])))) / 0.01
    dv = np.linalg.norm(v - fd, axis=-1)
    assert dv.max() < 0.2
    assert np.median(dv) < 0.01


def test_moving_sensor_gcrs_velocity_is_the_derivative(earth):
    a = Aircraft(40.1, -118.9, 12000.0, 90.0, 230.0)
    track = a.log(earth, 0.0, 60.0, "test")
    s = Sensor("DC8", 40.1, -118.9, 12000.0, 72.0, track)
    t = np.array([10.0, 30.0, 50.0])
    r, v = s.states_gcrs(earth, t)
    fd = (s.positions_gcrs(earth, t + 0.01) - s.positions_gcrs(earth, t - 0.01)) / 0.02
    assert np.linalg.norm(v - fd, axis=-1).max() < 1e-3
    # Earth rotation dominates: about 355 m/s at 40 deg latitude, plus the 230 m/s flight.
    assert 300.0 < np.linalg.norm(v[0]) < 700.0


def test_still_sensor_equals_site(earth):
    s = Sensor("WOOMERA", -31.199, 136.825, 165.0, 72.0)
    t = np.array([0.0, 60.0])
    r, v = s.states_gcrs(earth, t)
    r2, v2 = earth.site_gcrs(s.latitude_rad, s.longitude_rad, s.height_m, t)
    np.testing.assert_allclose(r, r2, atol=1e-6)
    np.testing.assert_allclose(v, v2, atol=1e-9)


def test_track_files_csv_and_oem_agree(earth, tmp_path):
    a = Aircraft(40.1, -118.9, 12000.0, 90.0, 230.0)
    track = a.log(earth, 0.0, 60.0, "test")
    from kiseki.frames import itrs_to_geodetic

    lat, lon, h = itrs_to_geodetic(track.r_itrs_m)
    write_track_csv(tmp_path / "t.csv", track.epochs, np.degrees(lat), np.degrees(lon), h)
    from_csv = read_track(tmp_path / "t.csv")
    np.testing.assert_allclose(from_csv.r_itrs_m, track.r_itrs_m, atol=1e-3)
    # The same track as an Earth-fixed OEM (with velocities) and as an inertial one.
    s = Sensor("DC8", 40.1, -118.9, 12000.0, 72.0, track)
    t = earth.time_frame.from_time(track.epochs)
    r_f, v_f = s.itrs_states(earth, t)
    write_oem(tmp_path / "itrf.oem", [OemSegment("DC8", "DC8", "EARTH", "ITRF2000", "UTC",
                                                 track.epochs, np.hstack([r_f, v_f]), None,
                                                 None, "")])
    np.testing.assert_allclose(read_track(tmp_path / "itrf.oem").r_itrs_m, r_f, atol=1e-6)
    r_i, v_i = s.states_gcrs(earth, t)
    write_oem(tmp_path / "gcrf.oem", [OemSegment("DC8", "DC8", "EARTH", "GCRF", "UTC",
                                                 track.epochs, np.hstack([r_i, v_i]), None,
                                                 None, "")])
    back = read_track(tmp_path / "gcrf.oem")
    np.testing.assert_allclose(back.r_itrs_m, r_f, atol=0.05)  # kiseki vs astropy frames
    r2, v2 = inertial_to_itrs(track.epochs, r_i, v_i)
    np.testing.assert_allclose(v2, v_f, atol=1e-3)


def test_bad_tracks(earth, tmp_path):
    a = Aircraft(40.1, -118.9, 12000.0, 90.0, 230.0)
    track = a.log(earth, 0.0, 30.0, "dc8.csv")
    s = Sensor("DC8", 40.1, -118.9, 12000.0, 72.0, track)
    with pytest.raises(InputError, match="does not cover"):
        s.positions_gcrs(earth, np.array([10.0, 400.0]))
    epochs = track.epochs
    swapped = epochs[[0, 2, 1] + list(range(3, len(epochs)))]
    with pytest.raises(InputError, match="must increase"):
        Track(swapped, track.r_itrs_m, None, "dc8.csv")
    seg = OemSegment("DC8", "DC8", "MARS", "GCRF", "UTC", epochs,
                     np.hstack([track.r_itrs_m, np.zeros_like(track.r_itrs_m)]), None, None, "")
    write_oem(tmp_path / "mars.oem", [seg])
    with pytest.raises(InputError, match="(?i)mars|body|center"):
        read_track(tmp_path / "mars.oem")
    import dataclasses

    write_oem(tmp_path / "teme.oem", [dataclasses.replace(seg, center_name="EARTH",
                                                          ref_frame="TEME")])
    with pytest.raises(InputError, match="TEME"):
        read_track(tmp_path / "teme.oem")
