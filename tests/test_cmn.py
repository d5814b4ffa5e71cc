"""Croatian Meteor Network INF files: recognised by content, read (epochs, J2000 frame,
station through the geoid, light curve, bad lines named), and the two-station event of
2017-03-05 run by ``kiseki estimate`` with nothing but the two files."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import warnings
from decimal import Decimal
from pathlib import Path

import numpy as np
import pytest
from astropy.time import Time

from kiseki.errors import InputError
from kiseki.geoid import geoid_height_m
from kiseki.io.cmn import read_cmn
from kiseki.io.formats import read_measurement_files, recognise

HERE = Path(__file__).parent
EVENT = HERE / "data" / "cmn-2017030506"
APO = EVENT / "M_2017030506APO0001.txt"
KOP = EVENT / "M_2017030506KOP0001.txt"


def _edited(src: Path, dest: Path, *pairs: tuple[str, str]) -> Path:
    text = src.read_text()
    for old, new in pairs:
        assert old in text, old
        text = text.replace(old, new, 1)
    dest.write_text(text)
    return dest


def test_recognised_by_content_and_read_as_written(tmp_path):
    """Both files are CMN by their header, under any name; the station is the header's,
    its 135 m above mean sea level plus the EGM2008 undulation; RA/Dec are J2000
    (EME2000), magnitudes the light curve, no per-point errors."""
    assert recognise(APO) == recognise(KOP) == "cmn"
    renamed = tmp_path / "apo.dat"
    renamed.write_bytes(APO.read_bytes())
    assert recognise(renamed) == "cmn"
    apo, kop = read_measurement_files([APO, KOP])
    assert (apo.sensor_id, kop.sensor_id) == ("APO", "KOP")
    assert (apo.kind, apo.frame, apo.id_field) == ("RADEC", "EME2000", "Station_Code")
    assert (len(apo.rows), len(kop.rows)) == (211, 158)  # every row of both files
    sen = apo.sensor
    assert (sen.latitude_deg, sen.longitude_deg) == (45.819722, 17.357222)
    assert sen.height_m == pytest.approx(135.0 + float(geoid_height_m(45.819722, 17.357222)))
    assert 40.0 < sen.height_m - 135.0 < 50.0  # the geoid is ~45 m above WGS84 in Croatia
    assert apo.sigma_arcsec is None and apo.magnitude_label == "mag"
    assert (apo.angle_1_deg[0], apo.angle_2_deg[0], apo.magnitude[0]) == (82.017, 33.95, 1.2)
    assert kop.magnitude[2] == -1.9 and kop.angle_1_deg[-1] == 183.504


def test_julian_dates_to_the_microsecond():
    """Each row's epoch is its Julian date UTC, exactly: checked against decimal arithmetic
    on the file's own digits (seconds after 2017-03-06 00:00 UTC, JD 2457818.5), to 1 us.
    A whole JD in one double is 40 us coarse; the ten decimals are 8.6 us. The first row
    also agrees with the header's ``Time: 22:50:04.134`` (written to the millisecond)."""
    s = read_cmn(APO)
    text = APO.read_text().splitlines()[6:]
    exact = np.array([float((Decimal(line.split()[0]) - Decimal("2457818.5")) * 86400)
                      for line in text])
    got = (s.epochs - Time("2017-03-06T00:00:00", scale="utc")).to_value("s")
    one_us = 1e-6
    np.testing.assert_allclose(got, exact, rtol=0, atol=one_us)
    header = Time("2017-03-05T22:50:04.134", scale="utc")
    assert abs((s.epochs[0] - header).to_value("s")) < 0.5e-3


def test_bad_lines_are_dropped_with_their_place(tmp_path):
    """A copy of KOP's file as a damaged transfer leaves it: a truncated row, text in a
    row, a declination beyond the pole and a Julian date of another day. Each is named
    (file:line and why) in one warning; the other rows are read."""
    bad = _edited(KOP, tmp_path / "M_2017030506KOP0001.txt",
                  ("2457818.4515270717 157.475 +22.571 +9.2", "2457818.4515270717 157.475"),
                  ("2457818.4515275345 157.866 +22.341 -3.6", "2457818.4515275345 157.866 x -3.6"),
                  ("2457818.4515279979 158.423 +22.152", "2457818.4515279979 158.423 +92.152"),
                  ("2457818.4515284607 159.009", "2457819.9515284607 159.009"))
    with pytest.warns(UserWarning) as caught:
        s = read_cmn(bad)
    (msg,) = [str(w.message) for w in caught if "dropped" in str(w.message)]
    assert msg.startswith(f"{bad}: 4 line(s) dropped, the rest read: {bad}:8: expected a "
                          "Julian date, RA, Dec and a magnitude")
    assert f"{bad}:10: expected" in msg and f"{bad}:12: RA 158.423 or Dec +92.152 out of range" \
        in msg and f"{bad}:14: Julian date 2457819.9515284607 is more than a day" in msg
    assert len(s.rows) == 158 - 4 and 8 not in s.rows and 7 in s.rows


def test_header_faults_are_located(tmp_path):
    """A header line that is not CMN's is an error naming the line; a file whose header
    has gone is not recognised as a measurement file at all; the header's time far from
    the first row is a warning."""
    no_lat = _edited(APO, tmp_path / "no_lat.txt", ("Lati: 045.819722 N", "Latitude 45.8"))
    assert recognise(no_lat) == "csv"
    with pytest.raises(InputError, match="not a recognised measurement file"):
        read_measurement_files([no_lat])
    with pytest.raises(InputError, match=r"no_lat.txt:5, field 'Lati': expected 'Lati: \.\.\.'"):
        read_cmn(no_lat)
    south = _edited(APO, tmp_path / "south.txt", ("045.819722 N", "045.819722 S"),
                    ("017.357222 E", "017.357222 W"))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        s = read_cmn(south, heights="ellipsoid")
    assert (s.sensor.latitude_deg, s.sensor.longitude_deg, s.sensor.height_m) == (
        -45.819722, -17.357222, 135.0)
    late = _edited(APO, tmp_path / "late.txt", ("Time: 22:50:04.134", "Time: 22:50:09.134"))
    with pytest.warns(UserWarning, match=r"late.txt: the header's Date/Time "
                                         r"2017-03-05T22:50:09.134 is 5.0 s from the first row"):
        read_cmn(late)


def test_without_the_geoid_reading_is_an_error_at_the_height(monkeypatch):
    """Without the ``geoid`` extra a CMN file is refused where its height is, saying what
    to install (as a GFE file is): a station 45 m off is not taken silently."""
    import kiseki.geoid as geoid

    def missing():
        raise InputError(f"the geoid model is not installed: {geoid.INSTALL_HINT}")

    monkeypatch.setattr(geoid, "_grid", missing)
    with pytest.raises(InputError, match=r"APO0001.txt:6, field 'Height': the station height "
                                         r"is above mean sea level .*kiseki\[geoid\]"):
        read_measurement_files([APO])
    assert read_cmn(APO, heights="ellipsoid").sensor.height_m == 135.0


def test_estimate_runs_the_cmn_event_with_nothing_else(tmp_path):
    """``kiseki estimate --out DIR M_*.txt`` as a user types it: no sensors file, no
    initial state, no per-point errors. What holds today (measured, 2026-12-21): exit 0,
    usable, both stations used, KOP's clock +1.265 +- 0.007 s off APO's, sigmas from the
    residuals APO 76" and KOP 1315". KOP's residuals are a smooth systematic trend
    (+1150" to -2540" in RA over its 3 s; its point-to-point scatter is about APO's), so
    its sigma says the trajectory misses KOP, not that KOP is noisy: issue 21's domain
    (clocks from partial views). Asserted: what the command does, not those figures."""
    out = tmp_path / "cmn"
    env = {**os.environ, "PYTHONPATH": str(HERE.parent / "src")}
    run = subprocess.run([sys.executable, "-m", "kiseki", "estimate", "--no-plots", "--out",
                          str(out), str(APO), str(KOP)], capture_output=True, text=True,
                         env=env, timeout=300)
    assert "Traceback" not in run.stderr + run.stdout
    assert run.returncode == 0, run.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["usable"] is True and summary["rejected_cameras"] == {}
    assert summary["initial_state_from"].startswith("the data")
    assert {s: v["measurements"] for s, v in summary["sensors"].items()} == {"APO": 211,
                                                                           "KOP": 158}
    assert {s: v["from"] for s, v in summary["noise"].items()} == {"APO": "residuals",
                                                                 "KOP": "residuals"}
    kop = summary["clock_offsets"]["KOP"]
    assert summary["clock_offsets"]["reference"] == "APO"
    # The stations' own clocks overlap by 0.7 s; KOP's tags lie a second or more late.
    assert 1.0 < kop["offset_s"] < 1.5 and kop["sigma_s"] < 0.05
    assert (out / "lightcurve_APO.csv").is_file() and (out / "lightcurve_KOP.csv").is_file()
    # The photometric mass (2026-12-25: 0.0073 kg, a lower bound) beside the alpha-beta
    # entry mass (1.83 kg, 1.32-2.53): APO's curve is clipped at -0.4 mag (its last 25
    # points: saturated), KOP's scatters by 0.9 mag with +7..+9.7 mag placeholders (13
    # dropped as spikes), reads 2.8 mag brighter and weighs nothing beside APO's. Said.
    ph, dy = summary["masses"]["photometric"], summary["masses"]["dynamic"]
    assert ph["determined"] and ph["lower_bound"] and ph["saturated_cameras"] == ["APO"]
    assert ph["cameras"]["KOP"]["spikes_dropped"] > 0
    assert ph["cameras"]["APO"]["weight_in_combined"] > 0.9
    assert ph["camera_differences_mag"]["APO - KOP"] > 2.0
    assert dy["determined"] and ph["mass_kg"] < dy["mass_p16_kg"]
    assert "LOWER BOUND" in (out / "report.txt").read_text()


def test_a_sensors_files_sigma_leaves_a_network_cameras_calibration_in():
    """Issue 20's check, the CMN event with each station's sigma given by hand at 60":
    the stations' files name their network (CMN) and give no per-point errors, so they
    keep CMN's calibration as a pointing bias beside the given white sigma. Without it
    (the sensors file's sigma the whole error, main before 2026-12-25) APO held to 60" of
    white noise pulled the two-station solution to 6.45 +- 0.43 km/s, 11.8 combined sigma
    from the run without a sensors file (12.12 +- 0.21); with it 12.65 km/s, +1.9 against
    its formal +- 0.19 km/s. The iterated smoother does not converge on this run (its
    passes wander from 8.3 to 14.4 km/s), so its covariance is widened by the last passes'
    spread: +- 4.3 km/s, +0.1 combined sigma (`benchmarks/cmn_given_sigmas.py`). Asserted:
    the bias's prior is CMN's and the speed within 3 combined sigma."""
    from dataclasses import replace

    from kiseki.apps.estimate import estimate_files
    from kiseki.products.estimate import derive, pointing_biases

    files = [APO, KOP]
    runs = []
    for sensors in ((), tuple(replace(read_cmn(f).sensor, sigma_arcsec=60.0) for f in files)):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # the smoother's passes, KOP's contradiction
            est = estimate_files(sensors, None, None, files)
            runs.append((est, derive(est, None, "test").summary["fireball"]))
    given, fireball = runs[1]
    apo = pointing_biases(given)["APO"]
    assert apo["prior_from"].startswith("CMN network accuracy 60")
    (v, s), (v0, s0) = ((f["speed_initial_m_s"]["value"], f["speed_initial_m_s"]["sigma"])
                        for f in (fireball, runs[0][1]))
    assert abs(v - v0) <= 3.0 * np.hypot(s, s0), (v, s, v0, s0)
    if not given.smoother_converged:  # its passes wander by km/s: the sigma says so
        one_km_s = 1000.0  # measured 4300 m/s (the formal part 193)
        assert s > one_km_s
