"""NetCDF weather-model profiles (ERA5 pressure levels, WRF output) against US76.

The test files are made here with xarray from the US Standard Atmosphere 1976 values of the
independent ``ambiance`` package (``tests/authorities/us76_reference.csv``): geopotential
from geometric height by US76 eq. 18, so the reader's inverse must give the heights back,
and its density (ideal gas, dry air) the reference density.
"""

from pathlib import Path

import numpy as np
import pytest
from astropy.time import Time

from kiseki.descent.standard_atmosphere import G0_M_S2, R0_GEOPOTENTIAL_M
from kiseki.errors import InputError
from kiseki.io.weather_model import (
    WRF_R_OVER_CP,
    WRF_THETA0_K,
    geometric_height_m,
    is_netcdf,
    read_netcdf_profile,
)

xr = pytest.importorskip("xarray")
pytest.importorskip("netCDF4")

US76 = np.genfromtxt(Path(__file__).parent / "authorities" / "us76_reference.csv",
                     delimiter=",", names=True)
#: Levels from the surface to 30 km (the authority's rows in that range).
LEVELS = US76[(US76["height_m"] >= 0.0) & (US76["height_m"] <= 30e3)]
EPOCH = Time("2015-11-27T10:50:00", scale="utc")
#: The reference's density is ambiance's; kiseki's gas constant and ambiance's agree to
#: 2e-5 relative (test_descent_atmosphere); 5e-5 leaves room for their rounding.
DENSITY_RTOL = 5e-5


def _geopotential(h):
    return G0_M_S2 * R0_GEOPOTENTIAL_M * h / (R0_GEOPOTENTIAL_M + h)


def _era5(path, **changes):
    lat = np.array([-28.0, -29.0, -30.0, -31.0])  # descending, as ERA5 gives them
    lon = np.array([135.0, 136.0, 137.0, 138.0])
    times = np.array(["2015-11-27T10:00", "2015-11-27T11:00"], dtype="datetime64[ns]")
    shape = (2, LEVELS.size, 4, 4)
    ones = np.ones(shape)
    u = (10.0 + 2.0 * (lon - 136.0))[None, None, None, :] * ones
    u = u + 5.0 * np.arange(2)[:, None, None, None]
    dims = ("valid_time", "pressure_level", "latitude", "longitude")
    data = {
        "z": (dims, _geopotential(LEVELS["height_m"])[None, :, None, None] * ones,
              {"units": "m**2 s**-2"}),
        "t": (dims, LEVELS["temperature_k"][None, :, None, None] * ones, {"units": "K"}),
        "u": (dims, u, {"units": "m s**-1"}),
        "v": (dims, -5.0 * ones, {"units": "m s**-1"}),
    }
    ds = xr.Dataset(data, coords={
        "valid_time": times, "latitude": lat, "longitude": lon,
        "pressure_level": ("pressure_level", LEVELS["pressure_pa"] / 100.0,
                           {"units": "hPa"})})
    for name, fn in changes.items():
        ds[name] = fn(ds[name])
    ds.to_netcdf(path)
    return path


def _wrf(path, alpha_deg=None, top_m=20e3):
    h_stag = np.arange(0.0, top_m + 1.0, 1000.0)
    h = 0.5 * (h_stag[1:] + h_stag[:-1])
    t_k = np.interp(h, US76["height_m"], US76["temperature_k"])
    p = np.exp(np.interp(h, US76["height_m"], np.log(US76["pressure_pa"])))
    theta = t_k / (p / 1e5) ** WRF_R_OVER_CP
    ny = nx = 2
    one = np.ones((1, h.size, ny, nx))
    data = {
        "PH": (("Time", "bottom_top_stag", "south_north", "west_east"),
               np.zeros((1, h_stag.size, ny, nx))),
        "PHB": (("Time", "bottom_top_stag", "south_north", "west_east"),
                _geopotential(h_stag)[None, :, None, None] * np.ones((1, h_stag.size, ny, nx))),
        "P": (("Time", "bottom_top", "south_north", "west_east"), 0.0 * one),
        "PB": (("Time", "bottom_top", "south_north", "west_east"), p[None, :, None, None] * one),
        "T": (("Time", "bottom_top", "south_north", "west_east"),
              (theta - WRF_THETA0_K)[None, :, None, None] * one, {"units": "K"}),
        "U": (("Time", "bottom_top", "south_north", "west_east_stag"),
              8.0 * np.ones((1, h.size, ny, nx + 1)), {"units": "m s-1"}),
        "V": (("Time", "bottom_top", "south_north_stag", "west_east"),
              3.0 * np.ones((1, h.size, ny + 1, nx)), {"units": "m s-1"}),
        "XLAT": (("Time", "south_north", "west_east"), np.array([[[-29.4, -29.4],
                                                                  [-29.2, -29.2]]])),
        "XLONG": (("Time", "south_north", "west_east"), np.array([[[137.4, 137.6],
                                                                   [137.4, 137.6]]])),
    }
    if alpha_deg is not None:
        a = np.radians(alpha_deg)
        data["COSALPHA"] = (("Time", "south_north", "west_east"), np.full((1, ny, nx),
                                                                           np.cos(a)))
        data["SINALPHA"] = (("Time", "south_north", "west_east"), np.full((1, ny, nx),
                                                                           np.sin(a)))
    xr.Dataset(data).to_netcdf(path)
    return path, h, t_k, p


def test_geometric_height_inverts_us76_geopotential():
    h = np.array([0.0, 11e3, 20e3, 50e3])
    # Inverse of US76 eq. 18 to float precision (mm is a million times looser).
    assert np.allclose(geometric_height_m(_geopotential(h)), h, atol=1e-6)


def test_era5_profile_matches_us76_and_interpolates(tmp_path):
    path = _era5(tmp_path / "era5.nc")
    assert is_netcdf(path)
    prof = read_netcdf_profile(path, -29.5, 136.5, EPOCH, wind_sigma_m_s=1.5)
    assert np.allclose(prof.height_m, LEVELS["height_m"], atol=1e-6)
    assert np.allclose(prof.temperature_k, LEVELS["temperature_k"], rtol=1e-12)
    assert np.allclose(prof.density_kg_m3, LEVELS["density_kg_m3"], rtol=DENSITY_RTOL)
    # Bilinear in longitude (u = 10 + 2 (lon - 136) + 5 k), the nearest time (11:00, k = 1).
    assert np.allclose(prof.wind_east_m_s, 16.0) and np.allclose(prof.wind_north_m_s, -5.0)
    assert np.all(prof.wind_sigma_m_s == 1.5)
    assert "ERA5 pressure levels era5.nc" in prof.description
    assert "2015-11-27T11:00" in prof.description and "dry air" in prof.description


def test_wrf_profile_unstaggers_and_rotates(tmp_path):
    path, h, t_k, p = _wrf(tmp_path / "wrfout_d01.nc", alpha_deg=30.0)
    prof = read_netcdf_profile(path, -29.26, 137.54, EPOCH)
    assert np.allclose(prof.height_m, h, atol=1e-6)
    # theta -> T with WRF's R/c_p (exact by construction of the file).
    assert np.allclose(prof.temperature_k, t_k, rtol=1e-10)
    assert np.allclose(prof.pressure_pa, p, rtol=1e-12)
    a = np.radians(30.0)
    assert np.allclose(prof.wind_east_m_s, 8.0 * np.cos(a) - 3.0 * np.sin(a))
    assert np.allclose(prof.wind_north_m_s, 3.0 * np.cos(a) + 8.0 * np.sin(a))
    assert "WRF output wrfout_d01.nc, nearest column (-29.200, 137.600)" in prof.description


def test_profile_ending_below_the_start_is_extended_and_says_so(tmp_path):
    path, *_ = _wrf(tmp_path / "wrf.nc", top_m=15e3)
    prof = read_netcdf_profile(path, -29.26, 137.54, EPOCH).extended_to(35e3)
    assert prof.height_m[-1] >= 35e3
    assert "above its top level 14500 m: US Standard Atmosphere 1976 matched" in \
        prof.description and "wind held at its top value" in prof.description


@pytest.mark.parametrize("changes, field, needle", [
    ({"t": lambda a: a.where(a.pressure_level > 500.0)}, "t", "gap"),
    ({"t": lambda a: a.assign_attrs(units="degC")}, "t", "kelvin"),
    ({"z": lambda a: a.assign_attrs(units="m")}, "z", "geopotential"),
    ({"z": lambda a: a.where(a.pressure_level != a.pressure_level[3], a[:, 1])}, "z",
     "do not increase"),
    # hPa values labelled Pa: against US76 at each level's height, a factor of 100
    ({"pressure_level": lambda a: a.assign_attrs(units="Pa")}, "z", "pressure units"),
    # geopotential height in metres with no units: heights 9.8 times too low
    ({"z": lambda a: (a / G0_M_S2).assign_attrs(units="")}, "z", "not geopotential height"),
])
def test_era5_bad_input(tmp_path, changes, field, needle):
    path = _era5(tmp_path / "bad.nc", **changes)
    with pytest.raises(InputError) as e:
        read_netcdf_profile(path, -29.5, 136.5, EPOCH)
    assert e.value.field == field and needle in str(e.value) and "bad.nc" in str(e.value)


def test_point_and_time_outside_the_file(tmp_path):
    path = _era5(tmp_path / "era5.nc")
    with pytest.raises(InputError, match="outside the grid"):
        read_netcdf_profile(path, -35.0, 136.5, EPOCH)
    with pytest.raises(InputError, match="more than 3 h"):
        read_netcdf_profile(path, -29.5, 136.5, Time("2015-11-28T10:00:00", scale="utc"))
    notnc = tmp_path / "x.nc"
    notnc.write_text("not netcdf")
    with pytest.raises(InputError, match="cannot open as NetCDF"):
        read_netcdf_profile(notnc, -29.5, 136.5, EPOCH)


def test_a_file_of_one_time_far_from_the_event_is_refused(tmp_path):
    """One analysis time a year before the fall was used silently; one time is checked as
    several are."""
    with xr.open_dataset(_era5(tmp_path / "two.nc")) as ds:
        one = ds.isel(valid_time=[0]).load()
    one = one.assign_coords(valid_time=np.array(["2014-11-27T10:00"], dtype="datetime64[ns]"))
    one.to_netcdf(tmp_path / "one.nc")
    with pytest.raises(InputError, match="more than 3 h") as e:
        read_netcdf_profile(tmp_path / "one.nc", -29.5, 136.5, EPOCH)
    assert e.value.field == "valid_time"
    near = one.assign_coords(valid_time=np.array(["2015-11-27T10:00"],
                                                 dtype="datetime64[ns]"))
    near.to_netcdf(tmp_path / "near.nc")
    assert read_netcdf_profile(tmp_path / "near.nc", -29.5, 136.5, EPOCH).height_m.size > 5
