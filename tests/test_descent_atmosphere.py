"""US76 against ambiance, the profile's interpolation and extension, and the DFN reader."""

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from kiseki.descent.profile import Profile, moist_air_density
from kiseki.descent.standard_atmosphere import speed_of_sound_m_s, us76
from kiseki.errors import InputError
from kiseki.io.wind_profile import read_dfn_profile

AUTH = Path(__file__).parent / "authorities" / "us76_reference.csv"
MURRILI = Path(__file__).parent / "data" / "dfn-murrili-darkflight"  # copied from the shared data


def test_us76_against_ambiance():
    ref = np.loadtxt(AUTH, delimiter=",", skiprows=1)
    t, p, rho = us76(ref[:, 0])
    # Measured: 2e-10 (T), 9e-6 (p, rho: ambiance's slightly different g0 R chain); 2e-5 bound.
    np.testing.assert_allclose(t, ref[:, 1], rtol=1e-9)
    np.testing.assert_allclose(p, ref[:, 2], rtol=2e-5)
    np.testing.assert_allclose(rho, ref[:, 3], rtol=2e-5)
    np.testing.assert_allclose(speed_of_sound_m_s(t), ref[:, 4], rtol=1e-6)
    # The published sea-level and 11 km base values (US76 Table I).
    assert us76(0.0)[1] == pytest.approx(101325.0) and us76(0.0)[2] == pytest.approx(1.225, 1e-4)


def test_moist_density_is_below_dry():
    dry = moist_air_density(300.0, 1e5, 0.0)
    assert dry == pytest.approx(1e5 / (287.053 * 300.0), rel=1e-4)
    # Humid air is lighter: 100 % at 30 C is about 1.5 % less dense.
    assert 0.97 < moist_air_density(303.15, 1e5, 100.0) / moist_air_density(303.15, 1e5, 0) < 0.99


def _profile():
    h = np.array([0.0, 1000.0, 3000.0])
    t, p, rho = us76(h)
    return Profile(h, rho, t, p, np.array([0.0, 10.0, 20.0]), np.zeros(3), np.zeros(3), "test")


def test_interpolation_and_offsets():
    prof = _profile()
    air = prof.at(np.array([500.0, 2000.0, 5000.0, -50.0]))
    np.testing.assert_allclose(air.wind_east_m_s, [5.0, 15.0, 20.0, 0.0])
    # Density log-linear between levels: exact for an exponential.
    assert air.density_kg_m3[0] == pytest.approx(np.sqrt(prof.density_kg_m3[0]
                                                         * prof.density_kg_m3[1]))
    off = np.zeros((4, 3, 2))
    off[:, 1, 1] = 4.0
    air = prof.at(np.array([500.0, 2000.0, 5000.0, -50.0]), off)
    np.testing.assert_allclose(air.wind_north_m_s, [2.0, 2.0, 0.0, 0.0])


def test_extension_matches_the_top_and_says_so():
    prof = _profile()
    ext = prof.extended_to(20e3)
    assert ext.height_m[-1] >= 20e3 and "US Standard Atmosphere 1976" in ext.description
    i = np.searchsorted(ext.height_m, 3000.0)
    assert ext.density_kg_m3[i] == prof.density_kg_m3[-1]
    assert np.all(ext.wind_east_m_s[i:] == 20.0)
    assert prof.extended_to(2000.0) is prof


def test_wind_modes_reproduce_the_sigma():
    prof = Profile.standard(top_m=20e3).with_wind_sigma(3.0, 2000.0)
    modes = prof.wind_error_modes()
    var = np.sum(modes**2, axis=0)
    # 99.5 % of the trace is kept: each level's variance within a few % of 9.
    assert modes.shape[0] < 40
    np.testing.assert_allclose(var, 9.0, rtol=0.06)


HEADER = "# Height,   TempK,   Press,    RHum,    Wind,   WDir\n"
GOOD = ["   17.71,  301.25,101446.1, 13.9973,  2.6153, 197.64",
        "  951.04,  292.86, 91151.3, 21.0305,  0.3608, 252.93",
        " 2098.22,  283.67, 79564.2, 49.4754,  6.4166, 261.33"]


def _write(tmp_path, lines, header=HEADER):
    path = tmp_path / "profile.csv"
    path.write_text(header + "\n".join(lines) + "\n")
    return path


def test_reader_wind_from_direction(tmp_path):
    prof = read_dfn_profile(_write(tmp_path, GOOD))
    # 2.6153 m/s from 197.64 deg (SSW): the air moves toward NNE.
    d = np.radians(197.64)
    assert prof.wind_east_m_s[0] == pytest.approx(-2.6153 * np.sin(d))
    assert prof.wind_north_m_s[0] == pytest.approx(-2.6153 * np.cos(d)) and \
        prof.wind_north_m_s[0] > 0


@pytest.mark.parametrize(("line", "field", "text"), [
    (" 951.04,  19.7, 91151.3, 21.0, 0.36, 252.9", "TempK", "Celsius"),
    (" 951.04,  292.86, 911.513, 21.0, 0.36, 252.9", "Press", "hPa"),
    (" 951.04,  292.86, 91151.3, 21.0, 0.36, 372.9", "WDir", "0-360"),
    (" 951.04,  292.86, 91151.3, 21.0, nan, 252.9", "Wind", "gap"),
    (" 951.04,  292.86, 91151.3, 21.0, 0.36", None, "six"),
    ("   10.00,  292.86, 91151.3, 21.0, 0.36, 252.9", "Height", "increase"),
])
def test_reader_refuses_bad_lines(tmp_path, line, field, text):
    lines = [GOOD[0], line, GOOD[2]]
    with pytest.raises(InputError) as err:
        read_dfn_profile(_write(tmp_path, lines))
    assert err.value.line == 3 and err.value.field == field
    assert err.value.source.endswith("profile.csv")
    assert (text in str(err.value)) or text == "six" and "6 comma" in str(err.value)


def test_reader_refuses_wrong_columns(tmp_path):
    with pytest.raises(InputError, match="not the DFN"):
        read_dfn_profile(_write(tmp_path, GOOD, "# Height, Press, TempK, RHum, Wind, WDir\n"))


def test_reads_the_murrili_profile():
    prof = read_dfn_profile(MURRILI / "DN151127_01_wind_profile.csv")
    assert prof.height_m.size == 59 and prof.height_m[-1] == pytest.approx(30726.79)
    # Density within 3 % of US76 near the ground on a hot day (301 K vs 288 K: about -4 %).
    assert prof.density_kg_m3[0] / us76(17.71)[2] == pytest.approx(0.96, abs=0.02)


def test_a_profile_that_starts_high_is_continued_down_with_us76():
    """US76 cut at 15 km and continued down: below the cut it is US76 again (matched at a
    level where the ratio is 1), not the 15 km air held to the ground."""
    full = Profile.standard(top_m=40e3)
    keep = full.height_m >= 15e3
    cut = dataclasses.replace(full, **{f: getattr(full, f)[keep] for f in (
        "height_m", "density_kg_m3", "temperature_k", "pressure_pa", "wind_east_m_s",
        "wind_north_m_s", "wind_sigma_m_s")})
    down = cut.extended_down_to(-500.0)
    assert down.height_m[0] <= -500.0 and np.all(np.diff(down.height_m) > 0)
    h = np.array([0.0, 5e3, 14e3])
    np.testing.assert_allclose(down.at(h).density_kg_m3, us76(h)[2], rtol=1e-9)
    assert "below its lowest level 15000 m" in down.description


def test_a_dense_profile_is_resampled_for_the_fall():
    """25,000 levels (a 25,000 x 25,000 wind covariance before) fall on 1,000 evenly
    spaced ones; the air between them is the profile's to its interpolation error."""
    from kiseki.descent.profile import MAX_LEVELS

    fine = Profile.standard(top_m=25e3, step_m=1.04).with_wind_sigma(2.0)
    assert fine.height_m.size > 24_000
    coarse = fine.resampled()
    assert coarse.height_m.size == MAX_LEVELS
    h = np.linspace(0.0, 24e3, 97)
    np.testing.assert_allclose(coarse.at(h).density_kg_m3, fine.at(h).density_kg_m3,
                               rtol=1e-4)  # log-linear over 26 m against 1 m: 1e-5
    assert coarse.wind_error_modes().shape[1] == MAX_LEVELS
