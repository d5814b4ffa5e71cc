"""Global Fireball Exchange files: the geoid, the reader (the whole v1.2 standard), bad
data named and dropped, and the writer read back by kiseki and by astropy."""

from __future__ import annotations

import csv
import warnings
from pathlib import Path

import numpy as np
import pytest
from astropy.table import Table

from kiseki.errors import InputError
from kiseki.geoid import geoid_height_m, msl_to_ellipsoidal_m
from kiseki.io.gfe import drop_repeated, gfe_file_name, read_fireball_ecsv, read_gfe, write_gfe

HERE = Path(__file__).parent
EXAMPLE = HERE / "data" / "gfe" / "2021-04-07T03_56_41_UFO_EastBarnet.ecsv"
DFN = sorted((HERE / "data" / "dfn-DN141125_01" / "observations").glob("*.ecsv"))


def _quiet_read(path, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return read_gfe(path, **kw)


# --- geoid ---------------------------------------------------------------------------

def test_geoid_against_nga_egm96_check_points():
    """EGM2008 against NGA's published EGM96 values at its six check points (an independent
    model). The two models differ by at most 0.84 m there (measured: -0.07, -0.24, -0.84,
    -0.08, +0.14, +0.10 m; the largest in Mongolia, where EGM96 had little gravity data);
    EGM96's own commission error is 0.5-1 m, so 1 m is the bound."""
    with open(HERE / "authorities" / "egm96-nga-test-points.csv") as f:
        rows = [r for r in csv.DictReader(line for line in f if not line.startswith("#"))]
    lat = np.array([float(r["latitude_deg"]) for r in rows])
    lon = np.array([float(r["longitude_deg"]) for r in rows])
    published = np.array([float(r["undulation_m"]) for r in rows])
    one_metre = 1.0
    np.testing.assert_allclose(geoid_height_m(lat, lon), published, atol=one_metre)
    # The same longitude given west of Greenwich; broadcasting over leading axes.
    np.testing.assert_allclose(geoid_height_m(lat, lon - 360.0), geoid_height_m(lat, lon))
    h = msl_to_ellipsoidal_m(lat[:2, None], lon[:2, None], np.array([[0.0, 100.0]]))
    assert h.shape == (2, 2)
    np.testing.assert_allclose(h[:, 1] - h[:, 0], 100.0)


def test_without_the_geoid_a_gfe_file_is_a_clear_error(monkeypatch):
    import kiseki.geoid as geoid

    def missing():
        raise InputError(f"the geoid model is not installed: {geoid.INSTALL_HINT}")

    monkeypatch.setattr(geoid, "_grid", missing)
    with pytest.raises(InputError, match=r"EastBarnet.ecsv, field 'obs_elevation'.*mean sea "
                                         r"level.*kiseki\[geoid\].*heights='ellipsoid'"):
        _quiet_read(EXAMPLE)
    (s,) = _quiet_read(EXAMPLE, heights="ellipsoid")
    assert s.sensor.height_m == 86.0
    # DFN's own files never ask for it: their heights are taken as ellipsoidal.
    assert read_fireball_ecsv(DFN[0]).sensor.height_m == 149.1


# --- reader --------------------------------------------------------------------------

def test_the_standards_own_example():
    """Appendix 1 of GFE v1.2, as printed. RA/Dec are the measurement; its Az/Alt are
    0.23 deg from its RA/Dec (kiseki 845-847 arcsec; astropy's AltAz, which also applies
    aberration, 862 arcsec): the reader says so, naming the rows, and uses RA/Dec."""
    with pytest.warns(UserWarning, match=r"EastBarnet.ecsv: azimuth/altitude disagree with "
                                         r"ra/dec by more than 3 sigma in rows 1, 2, 3, 4, 5 "
                                         r"and 5 more \(up to 847 arcsec"):
        (s,) = read_gfe(EXAMPLE)
    assert (s.sensor_id, s.kind, s.frame, s.id_field) == ("EastBarnet_NW", "RADEC", "EME2000",
                                                          "camera_id")
    assert s.angle_1_deg[0] == 166.8385898 and s.angle_2_deg[-1] == 20.9758007
    assert s.sigma_arcsec is None  # no per-point errors in the example
    assert s.magnitude_label == "mag" and s.magnitude[0] == 0.16 and s.magnitude[-1] == -0.9
    assert s.metadata["isodate_calib"] == "2021-04-07T03:56:42.590"
    assert s.metadata["exposure_time"] == 4.68
    # obs_elevation 86 m above MSL; EGM2008 puts the geoid 46.4 m above the ellipsoid there.
    assert s.sensor.height_m == pytest.approx(86.0 + geoid_height_m(51.637402, -0.1692))
    assert s.sensor.height_m == pytest.approx(132.36, abs=0.01)


def _gfe_text(meta: str, header: str, rows: list[str], units: dict | None = None) -> str:
    names = header.split(",")
    units = units or {}
    lines = ["# %ECSV 0.9", "# ---", "# datatype:"]
    for n in names:
        kind = "string" if n in ("datetime", "flag", "foo") else "float64"
        u = f" unit: {units[n]}," if n in units else ""
        lines.append(f"# - {{name: {n},{u} datatype: {kind}}}")
    lines += ["# delimiter: ','", "# meta: !!omap", *[f"# - {{{m}}}" for m in meta.split(";")],
              "# schema: astropy-2.0", header, *rows]
    return "\n".join(lines) + "\n"


STATION = "obs_latitude: -30.5;obs_longitude: 135.0;obs_elevation: 100.0"


def test_ansi_text_odd_units_any_order_and_extra_columns(tmp_path):
    """cp1252 text, columns in another order with an extra one, metadata in another order
    with unknown items, ``degrees`` and ``arcsec`` unit labels, RA in hours."""
    meta = ("comment: Besançon à l'heure;camera_id: FR0042;no_frags: 1;" + STATION
            + ";network_private: 7")
    header = "dec,foo,err_plus_altitude,ra,datetime,err_minus_altitude,err_minus_azimuth," \
             "err_plus_azimuth"
    rows = [f"{-40 + 0.01 * k:.6f},x{k},20.0,{1.0 + 0.001 * k:.7f},"
            f"2020-01-01T00:00:0{k}.000,40.0,30.0,30.0" for k in range(5)]
    p = tmp_path / "ansi.ecsv"
    p.write_bytes(_gfe_text(meta, header, rows, {"ra": "hourangle", "dec": "degrees",
                                                  "err_plus_altitude": "arcsec",
                                                  "err_minus_altitude": "arcsec",
                                                  "err_minus_azimuth": "arcsec",
                                                  "err_plus_azimuth": "arcsec"}
                            ).encode("cp1252"))
    (s,) = read_gfe(p)
    assert s.sensor_id == "FR0042" and s.metadata["comment"].startswith("Besançon")
    np.testing.assert_allclose(s.angle_1_deg, 15.0 * (1.0 + 0.001 * np.arange(5)))
    np.testing.assert_allclose(s.angle_2_deg, -40 + 0.01 * np.arange(5))
    # e_alt = (40 + 20) / 2 = 30, e_az = 30 arcsec; sigma = sqrt((30^2 + (30 cos alt)^2) / 2)
    # with alt the file's altitude: none here, so the measured declination stands in.
    cos_dec = np.cos(np.radians(s.angle_2_deg))
    np.testing.assert_allclose(s.sigma_arcsec, np.sqrt((30.0**2 + (30.0 * cos_dec) ** 2) / 2))
    odd = tmp_path / "odd_unit.ecsv"
    odd.write_text(_gfe_text(STATION, "datetime,ra,dec",
                             ["2020-01-01T00:00:00.000,1.0,2.0"], {"ra": "m"}))
    with pytest.warns(UserWarning, match=r"odd_unit.ecsv: column 'ra' has unit 'm', which "
                                         r"is not an angle; read as decimal degrees"):
        (got,) = read_gfe(odd)
    assert got.angle_1_deg[0] == 1.0


def test_fragments_and_velocity_picks_are_separate_series(tmp_path):
    meta = STATION + ";telescope: CAM7;no_frags: 2;mag_label: FLUX_AUTO"
    header = "datetime,ra,dec,raV,decV,ra1,dec1,FLUX_AUTO,FLUX_AUTO1"
    rows = []
    for k in range(6):
        frag1 = f"{20.5 + 0.01 * k:.6f},{-30.5:.6f}" if k >= 3 else ","
        rows.append(f"2020-01-01T00:00:0{k}.000,{20 + 0.01 * k:.6f},{-30 - 0.01 * k:.6f},"
                    f"{20.001 + 0.01 * k:.6f},{-30 - 0.01 * k:.6f},{frag1},{1000 + k},"
                    + (f"{50 + k}" if k >= 3 else ""))
    p = tmp_path / "frags.ecsv"
    p.write_text(_gfe_text(meta, header, rows))
    series = read_gfe(p)
    assert [s.sensor_id for s in series] == ["CAM7", "CAM7.V", "CAM7.frag1"]
    assert [len(s.rows) for s in series] == [6, 6, 3]
    assert list(series[2].rows) == [4, 5, 6]
    assert series[0].magnitude_label == "FLUX_AUTO" and series[0].magnitude[5] == 1005
    assert series[2].magnitude[0] == 53
    with pytest.warns(UserWarning, match=r"2 more series in the file \(CAM7.V, CAM7.frag1\)"):
        assert read_fireball_ecsv(p).sensor_id == "CAM7"
    half = tmp_path / "half.ecsv"
    half.write_text(_gfe_text(STATION, "datetime,ra,dec,ra2", [
        "2020-01-01T00:00:00.000,1.0,2.0,3.0"]))
    with pytest.raises(InputError, match="half.ecsv, field 'dec2': ra2 without dec2"):
        read_gfe(half)


def test_stale_frames_and_duplicated_epochs_are_dropped_and_named(tmp_path):
    """A stuck frame grabber repeats its Az/Alt (its pixels) while the RA/Dec computed at
    each frame's epoch drift with the sky; a duplicated epoch with the same angles loses its
    copy, one with different angles loses every row at it."""
    from dataclasses import replace

    (s,) = _quiet_read(EXAMPLE, heights="ellipsoid")
    n = len(s.rows)
    az = np.linspace(282.26, 282.20, n)
    alt = np.linspace(18.2, 17.1, n)
    az[5:8], alt[5:8] = az[4], alt[4]  # rows 6-8 repeat row 5
    with pytest.warns(UserWarning, match=r"3 stale frame\(s\).*rows 6, 7, 8; dropped"):
        got = drop_repeated(s, (az, alt))
    assert len(got.rows) == n - 3
    ep = s.epochs.copy()
    ep[3] = ep[2]
    a1 = s.angle_1_deg.copy()
    a1[3] = a1[2]
    a2 = s.angle_2_deg.copy()
    a2[3] = a2[2]
    dup = replace(s, epochs=ep, angle_1_deg=a1, angle_2_deg=a2)
    with pytest.warns(UserWarning, match=r"duplicated epochs \(identical rows\).*rows 4;"):
        assert list(drop_repeated(dup).rows) == [1, 2, 3, 5, 6, 7, 8, 9, 10]
    clash = replace(s, epochs=ep)
    with pytest.warns(UserWarning, match=r"different angles.*rows 3, 4; all of them"):
        assert len(drop_repeated(clash).rows) == n - 2


# --- writer --------------------------------------------------------------------------

def test_writer_follows_the_standard_and_reads_back(tmp_path):
    """DFN camera 36 (Az/El, per-point errors) written as GFE: the standard's file name,
    meta and columns; astropy's own ECSV reader takes it; kiseki's reader gives back the
    same directions (to the 1e-9 deg the file keeps), sigma, epochs and station (through the
    geoid and back)."""
    import kiseki.io.gfe as gfe
    from kiseki.frames import EarthRotation
    from kiseki.measurements import azel_to_radec

    s = read_fireball_ecsv(DFN[0])
    path = write_gfe(tmp_path, s, software="KISEKI")
    assert path.name == "2014-11-25T15_21_15_KISEKI_Mulgathing.ecsv"
    assert path.name == gfe_file_name(s.epochs[0], "KISEKI", "Mulgathing")
    t = Table.read(path, format="ascii.ecsv")  # astropy's own reader
    for c in ("datetime", "ra", "dec", "azimuth", "altitude", "err_minus_azimuth",
              "err_plus_altitude"):
        assert c in t.colnames
    for k in ("obs_latitude", "obs_longitude", "obs_elevation", "origin", "location",
              "telescope", "camera_id", "no_frags", "isodate_start_obs", "exposure_time"):
        assert k in t.meta
    assert t.meta["obs_elevation"] == pytest.approx(149.1 - geoid_height_m(-30.6607733333,
                                                                          134.186036667),
                                                    abs=1e-3)
    assert path.read_text().splitlines()[-1].count(",") == len(t.colnames) - 1
    (back,) = read_gfe(path)  # origin kiseki: heights above MSL, converted back
    assert back.kind == "RADEC" and back.sensor_id == "DFNSMALL36"
    assert back.sensor.height_m == pytest.approx(149.1, abs=1e-3)
    assert np.all(back.epochs == s.epochs)
    np.testing.assert_allclose(back.sigma_arcsec, s.sigma_arcsec, rtol=1e-6)
    earth = EarthRotation.at(s.epochs[0])
    t_s = earth.time_frame.from_time(s.epochs)
    rd = azel_to_radec(np.radians(s.angle_1_deg), np.radians(s.angle_2_deg),
                       s.sensor.latitude_rad, s.sensor.longitude_rad, earth, t_s)
    u_in = np.stack([np.cos(rd[:, 1]) * np.cos(rd[:, 0]), np.cos(rd[:, 1]) * np.sin(rd[:, 0]),
                     np.sin(rd[:, 1])], axis=-1)
    u_back = gfe._j2000_to_gcrs_unit(back.angle_1_deg, back.angle_2_deg, back.epochs)
    gap_arcsec = np.degrees(np.linalg.norm(u_in - u_back, axis=-1)) * 3600
    assert gap_arcsec.max() < 1e-4  # the 9 decimals of degrees the writer keeps: 4 uas
    # A fragment and a velocity pick of that camera go in as ra1/dec1 and raV/decV.
    from dataclasses import replace

    frag = replace(s.take(np.arange(len(s.rows)) >= 100), sensor_id="DFNSMALL36.frag1")
    pick = replace(s, sensor_id="DFNSMALL36.V", angle_1_deg=s.angle_1_deg + 1e-3)
    two = write_gfe(tmp_path / "two.ecsv", [s, pick, frag])
    t2 = Table.read(two, format="ascii.ecsv")
    assert {"ra1", "dec1", "raV", "decV", "azimuth1"} <= set(t2.colnames)
    assert t2.meta["no_frags"] == 2
    got = read_gfe(two)
    assert [g.sensor_id for g in got] == ["DFNSMALL36", "DFNSMALL36.V", "DFNSMALL36.frag1"]
    assert len(got[2].rows) == len(s.rows) - 100
    with pytest.raises(InputError, match="not a fragment or velocity pick"):
        write_gfe(tmp_path, [s, read_fireball_ecsv(DFN[1])])


def test_the_docs_example_runs(monkeypatch, capsys):
    import re

    root = HERE.parent
    monkeypatch.chdir(root)
    (block,) = re.findall(r"```python\n(.*?)```", (root / "docs" / "gfe.md").read_text(),
                          flags=re.S)
    exec(compile(block, "docs/gfe.md", "exec"), {})
    assert "5 cameras, 916 points" in capsys.readouterr().out


def test_meta_checks_and_a_grossly_inconsistent_file(tmp_path):
    """A ``no_frags`` that the columns contradict, a malformed ``isodate_calib`` and
    ``exposure_time`` are warnings (the file is read); Az/Alt a degree or more from RA/Dec
    in most rows is an error naming the file; blank Az/Alt cells are not checked."""
    (s,) = _quiet_read(EXAMPLE, heights="ellipsoid")
    path = write_gfe(tmp_path, s, height_msl_m=86.0, meta={"no_frags": 3,
                                                           "isodate_calib": "yesterday",
                                                           "exposure_time": "long"})
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        (back,) = read_gfe(path, heights="ellipsoid")
    text = " | ".join(str(w.message) for w in caught)
    assert "no_frags is 3 but the columns describe 1 fragment" in text
    assert "isodate_calib 'yesterday' is not ISO 8601" in text
    assert "exposure_time 'long' is not a number" in text
    assert "disagree" not in text  # kiseki's own Az/Alt agree with its RA/Dec
    assert back.metadata["isodate_calib"] == "yesterday"
    t = Table.read(path, format="ascii.ecsv")
    t["azimuth"] = t["azimuth"] + 2.0
    t.write(tmp_path / "turned.ecsv", format="ascii.ecsv", delimiter=",")
    with pytest.raises(InputError, match=r"turned.ecsv, field 'azimuth': ra/dec and "
                                         r"azimuth/altitude disagree by more than 1 deg in "
                                         r"10 of 10 rows"):
        _quiet_read(tmp_path / "turned.ecsv", heights="ellipsoid")
    t = Table(Table.read(write_gfe(tmp_path / "good.ecsv", s, height_msl_m=86.0),
                         format="ascii.ecsv"), masked=True)
    t["azimuth"][:6] = np.ma.masked
    t["altitude"][:6] = np.ma.masked
    t["altitude"][6:] += 0.2  # 720 arcsec: beyond 3 x 120, within a degree
    t.write(tmp_path / "blank.ecsv", format="ascii.ecsv", delimiter=",")
    with pytest.warns(UserWarning, match=r"blank.ecsv: azimuth/altitude disagree .* rows "
                                         r"7, 8, 9, 10 \(up to 720 arcsec"):
        (got,) = read_gfe(tmp_path / "blank.ecsv", heights="ellipsoid")
    assert len(got.rows) == 10


# --- files as other software writes them ------------------------------------------------

def _edited(src: Path, dest: Path, *pairs: tuple[str, str]) -> Path:
    """A copy of a real file with text replaced (each replacement must apply)."""
    text = src.read_text(encoding="utf-8")
    for old, new in pairs:
        assert old in text, old
        text = text.replace(old, new)
    dest.write_text(text, encoding="utf-8")
    return dest


def test_a_unit_that_is_not_an_angle_is_read_as_the_standard_says(tmp_path):
    """The standard's example as one network writes it, ``unit: deg2`` on ra and dec (the
    values plainly degrees): read as degrees, the unit GFE fixes, one warning per column
    naming the file; with no unit tags at all, degrees and no warning."""
    (want,) = _quiet_read(EXAMPLE)
    deg2 = _edited(EXAMPLE, tmp_path / "deg2.ecsv",
                   ("{name: ra, unit: deg,", "{name: ra, unit: deg2,"),
                   ("{name: dec, unit: deg,", "{name: dec, unit: deg2,"))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        (got,) = read_gfe(deg2)
    units = [str(w.message) for w in caught if "not an angle" in str(w.message)]
    assert units == [f"{deg2}: column '{c}' has unit 'deg2', which is not an angle; read as "
                     "decimal degrees, the unit GFE fixes for it" for c in ("ra", "dec")]
    np.testing.assert_array_equal(got.angle_1_deg, want.angle_1_deg)
    np.testing.assert_array_equal(got.angle_2_deg, want.angle_2_deg)
    bare = _edited(EXAMPLE, tmp_path / "bare.ecsv",
                   *[(f"{{name: {c}, unit: deg,", f"{{name: {c},")
                     for c in ("ra", "dec", "azimuth", "altitude")])
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        (got,) = read_gfe(bare)
    assert not [w for w in caught if "not an angle" in str(w.message)]
    np.testing.assert_array_equal(got.angle_1_deg, want.angle_1_deg)
    np.testing.assert_array_equal(got.angle_2_deg, want.angle_2_deg)


def test_heights_by_the_datum_of_the_format_not_the_origin(tmp_path):
    """GFE heights are above mean sea level whoever wrote the file: the standard's example
    with DFN as its ``origin``, and a DFN file marked GFE as DFN's own converter marks it
    (``file_standard: GFE_1.2``, its de Bruijn columns carried along), are both turned into
    ellipsoidal heights through the geoid. A file in DFN's native format (de Bruijn timing
    columns, Az/Alt only) keeps DFN's ellipsoidal heights, whatever its ``origin`` says."""
    geoid_ex = float(geoid_height_m(51.637402, -0.1692))
    dfn_origin = _edited(EXAMPLE, tmp_path / "dfn_origin.ecsv",
                         ("{origin: UFOAnalyzer_Ver_224}", "{origin: Desert Fireball Network}"))
    (s,) = _quiet_read(dfn_origin)
    assert s.sensor.height_m == pytest.approx(86.0 + geoid_ex)  # 46.4 m of geoid
    native = read_fireball_ecsv(DFN[0])
    assert native.sensor.height_m == 149.1
    renamed = _edited(DFN[0], tmp_path / "native_other_origin.ecsv",
                      ("{origin: Desert Fireball Network}", "{origin: raw_to_fits}"))
    assert read_fireball_ecsv(renamed).sensor.height_m == 149.1
    as_gfe = _edited(DFN[0], tmp_path / "dfn_as_gfe.ecsv",
                     ("# - {origin: Desert Fireball Network}",
                      "# - {origin: Desert Fireball Network}\n# - {file_standard: GFE_1.2}"))
    geoid_dfn = float(geoid_height_m(native.sensor.latitude_deg, native.sensor.longitude_deg))
    assert read_fireball_ecsv(as_gfe).sensor.height_m == pytest.approx(149.1 + geoid_dfn)
    assert abs(geoid_dfn) > 3.0  # -3.8 m at Mulgathing: well beyond approx's 1e-6 (0.1 mm)


def test_no_light_curve_from_a_column_that_holds_no_data(tmp_path):
    """``mag_label: no_mag_data`` (GFE Appendix 3), its column of zeros as such software
    writes it: no light curve. The same with the column still called ``mag``."""
    zeros = EXAMPLE.read_text(encoding="utf-8")
    for v in ("0.16", "0.11", "-0.04", "-0.34", "-0.48", "-0.64", "-0.52", "-0.53", "-0.78",
              "-0.9"):
        zeros = zeros.replace(f",{v},0.0,0.0", ",0.0,0.0,0.0", 1)
    base = tmp_path / "zeros.ecsv"
    base.write_text(zeros, encoding="utf-8")
    renamed = _edited(base, tmp_path / "no_mag_data.ecsv",
                      ("{mag_label: mag}", "{mag_label: no_mag_data}"),
                      ("{name: mag,", "{name: no_mag_data,"),
                      ("altitude,mag,x_image", "altitude,no_mag_data,x_image"))
    (s,) = _quiet_read(renamed)
    assert s.magnitude is None and s.magnitude_label is None
    kept_name = _edited(base, tmp_path / "none.ecsv", ("{mag_label: mag}", "{mag_label: None}"))
    (s,) = _quiet_read(kept_name)
    assert s.magnitude is None
    (s,) = _quiet_read(EXAMPLE)  # a real label keeps its light curve
    assert s.magnitude_label == "mag" and s.magnitude[0] == 0.16


def _example_with(tmp_path, old: str, new: str):
    text = EXAMPLE.read_text()
    assert old in text
    path = tmp_path / "edited.ecsv"
    path.write_text(text.replace(old, new, 1))
    return path


def test_a_station_key_given_twice_is_refused(tmp_path):
    """YAML readers keep the last of two equal keys silently; the header is checked first."""
    path = _example_with(tmp_path, "# - {obs_longitude: -0.1692}\n",
                   "# - {obs_longitude: -0.1692}\n# - {obs_latitude: 52.0}\n")
    with pytest.raises(InputError) as info:
        read_fireball_ecsv(path)
    assert info.value.line == 16 and info.value.field == "obs_latitude"
    assert "first on line 14" in str(info.value)


def test_a_yaml_alias_bomb_in_the_header_is_refused_at_once(tmp_path):
    """A "billion laughs" header (nine levels of ten aliases) grew 40 MB/s in astropy's
    reader; aliases are refused before any is expanded."""
    bomb = "# - {origin: &a0 lol}\n" + "".join(
        f"# - {{l{i}: &a{i} [{', '.join([f'*a{i - 1}'] * 10)}]}}\n" for i in range(1, 10))
    path = _example_with(tmp_path, "# - {origin: UFOAnalyzer_Ver_224}\n", bomb)
    with pytest.raises(InputError, match="YAML alias") as info:
        read_fireball_ecsv(path)
    assert info.value.line == 18


@pytest.mark.parametrize("old, new, field, needle", [
    ("{obs_elevation: 86.0}", "{obs_elevation: 1e308}", "obs_elevation", "outside -500..20000"),
    ("{obs_latitude: 51.637402}", "{obs_latitude: " + "9" * 400 + "}", "obs_latitude",
     "(400 characters)' is not a number"),
    ("{obs_longitude: -0.1692}", "{obs_longitude: .nan}", "obs_longitude", "outside"),
])
def test_station_meta_out_of_range_names_its_field(tmp_path, old, new, field, needle):
    with pytest.raises(InputError) as info:
        read_fireball_ecsv(_example_with(tmp_path, old, new))
    assert info.value.field == field and needle in str(info.value)
