"""A wind and atmosphere profile from a weather model's NetCDF file (xarray; ``weather`` extra).

Two layouts as users download them, recognised by their variables:

* **ERA5 on pressure levels** (Copernicus CDS): ``z`` geopotential (m^2/s^2), ``t`` (K),
  ``u``, ``v`` (m/s), optionally ``r`` (relative humidity, %) or ``q`` (specific humidity,
  kg/kg), on ``pressure_level`` or ``level`` (hPa), ``latitude``, ``longitude`` (either
  0..360 or -180..180, either order) and ``valid_time`` or ``time``. Interpolated
  bilinearly to the point.
* **WRF output** (``wrfout_*``): ``PH + PHB`` geopotential on the staggered levels
  (averaged to the mass levels), ``P + PB`` pressure (Pa), ``T`` perturbation potential
  temperature (``theta = T + 300 K``, ``T_K = theta (p / 1e5)^(R/c_p)``, ``R/c_p = 0.2857``),
  ``U``, ``V`` on their staggered grids (averaged to the mass points) and rotated from grid
  to Earth axes with ``COSALPHA``/``SINALPHA`` where present, ``QVAPOR`` (mixing ratio)
  where present, ``XLAT``, ``XLONG``; the nearest column to the point.

Heights: geopotential ``Phi`` -> geopotential height ``H = Phi / g0`` -> geometric height
``h = r0 H / (r0 - H)`` (US Standard Atmosphere 1976 eq. 18 inverted, ``r0 = 6356766 m``,
``g0 = 9.80665 m/s^2``). They are heights above mean sea level, taken as ellipsoidal (the
geoid, tens of metres, is neglected, as for DFN's profile). Density of moist air from
pressure, temperature and humidity (ideal gases), of dry air when the file has no humidity.

The time is the file's nearest to the start epoch; an epoch more than
``MAX_TIME_OUTSIDE_S`` outside the file's times, a point outside its grid, a NaN in the
column (a gap), non-increasing heights and units that are not the expected ones raise
:class:`InputError` naming the file and variable.
"""

from __future__ import annotations

from os import PathLike
from pathlib import Path

import numpy as np
from astropy.time import Time

from kiseki import _offline  # noqa: F401  (astropy offline before it is used)
from kiseki.descent.profile import Profile, moist_air_density
from kiseki.descent.standard_atmosphere import (
    G0_M_S2,
    R0_GEOPOTENTIAL_M,
    R_DRY_AIR_J_KG_K,
    us76,
)
from kiseki.errors import InputError

#: R/c_p of dry air as WRF uses it (R_d = 287, c_p = 7 R_d / 2).
WRF_R_OVER_CP = 2.0 / 7.0
#: WRF's base potential temperature, K.
WRF_THETA0_K = 300.0
#: A start epoch this far (s) outside the file's times is refused.
MAX_TIME_OUTSIDE_S = 3.0 * 3600.0
_TEMPERATURE_UNITS = ("k", "kelvin", "degk", "deg_k")
_SPEED_UNITS = ("m s**-1", "m s-1", "m/s", "m s^-1", "meters per second", "m.s-1")
_GEOPOTENTIAL_UNITS = ("m**2 s**-2", "m2 s-2", "m^2/s^2", "m2/s2", "m^2 s^-2", "m**2/s**2")
_HPA_UNITS = ("hpa", "millibars", "mbar", "mb")


def geometric_height_m(geopotential_m2_s2) -> np.ndarray:
    """Geometric height (m) of a geopotential (m^2/s^2): US76 eq. 18 inverted."""
    h_geo = np.asarray(geopotential_m2_s2, dtype=float) / G0_M_S2
    return R0_GEOPOTENTIAL_M * h_geo / (R0_GEOPOTENTIAL_M - h_geo)


#: A level's pressure may differ from US76's at its height by at most this factor: real
#: weather stays within 15 % below 30 km; Pa read as hPa is a factor of 100, geopotential
#: height in metres read as geopotential a factor of 9.8 in height (tens in pressure).
MAX_PRESSURE_RATIO = 2.0


def _check_pressure_against_height(pressure_pa, height_m, path, hname: str) -> None:
    """Each level's pressure against the US76 pressure at its height (the hydrostatic
    authority): a unit read wrong on either puts them a factor of tens apart."""
    ratio = np.asarray(pressure_pa) / us76(np.asarray(height_m))[1]
    k = int(np.argmax(np.abs(np.log(ratio))))
    if not 1.0 / MAX_PRESSURE_RATIO <= ratio[k] <= MAX_PRESSURE_RATIO:
        raise InputError(
            f"a level at {pressure_pa[k]:.0f} Pa has a height of {height_m[k]:.0f} m, where "
            f"the standard atmosphere has {us76(height_m[k])[1]:.0f} Pa (x{ratio[k]:.3g}): "
            "check the pressure units (hPa or Pa) and that the height is geopotential in "
            "m**2 s**-2 (not geopotential height in metres)", source=path, field=hname)


def _open(path: Path):
    try:
        import xarray as xr
    except ImportError:
        raise InputError("reading a NetCDF weather-model file needs xarray: pip install "
                         "'kiseki[weather]'", source=path) from None
    try:
        return xr.open_dataset(path, decode_times=True)
    except Exception as exc:  # noqa: BLE001 - xarray raises many kinds for a bad file
        raise InputError(f"cannot open as NetCDF: {str(exc).splitlines()[0]}",
                         source=path) from None


def _units(ds, name: str) -> str:
    return str(ds[name].attrs.get("units", "")).strip().lower()


def _check_units(ds, path, name: str, allowed: tuple[str, ...], what: str) -> None:
    u = _units(ds, name)
    if u and u not in allowed:
        raise InputError(f"units '{ds[name].attrs.get('units')}' where {what} expected",
                         source=path, field=name)


def _finite(a, path, name: str) -> np.ndarray:
    a = np.asarray(a, dtype=float)
    if not np.all(np.isfinite(a)):
        raise InputError(f"{np.count_nonzero(~np.isfinite(a))} missing values (NaN) in the "
                         "column at the point: the profile has a gap", source=path,
                         field=name)
    return a


def _nearest_time(times, epoch: Time, path, name: str) -> int:
    t = Time(np.asarray(times).astype("datetime64[ns]").astype(str), scale="utc")
    dt = (t - epoch).to_value("s")
    k = int(np.argmin(np.abs(dt)))
    lo, hi = float(np.min(dt)), float(np.max(dt))
    if lo > MAX_TIME_OUTSIDE_S or hi < -MAX_TIME_OUTSIDE_S:
        raise InputError(f"the file's times {t.min().isot}..{t.max().isot} are more than "
                         f"{MAX_TIME_OUTSIDE_S / 3600:g} h from the start {epoch.utc.isot}",
                         source=path, field=name)
    return k


def _era5(ds, path: Path, lat: float, lon: float, epoch: Time, name: str):
    level = "pressure_level" if "pressure_level" in ds.coords else "level"
    if level not in ds.coords:
        raise InputError("no pressure_level or level coordinate", source=path)
    for v in ("z", "t", "u", "v"):
        if level not in ds[v].dims:
            raise InputError(f"not on pressure levels (dims {ds[v].dims})", source=path,
                             field=v)
    _check_units(ds, path, "z", _GEOPOTENTIAL_UNITS, "geopotential in m**2 s**-2")
    _check_units(ds, path, "t", _TEMPERATURE_UNITS, "kelvin")
    for v in ("u", "v"):
        _check_units(ds, path, v, _SPEED_UNITS, "m s**-1")
    lu = _units(ds, level)
    scale = 100.0 if (lu in _HPA_UNITS or not lu) else 1.0 if lu == "pa" else None
    if scale is None:
        raise InputError(f"pressure units '{lu}' (hPa or Pa expected)", source=path,
                         field=level)
    sel = {}
    tname = "valid_time" if "valid_time" in ds.coords else "time" if "time" in ds.coords \
        else None
    if tname is not None and ds[tname].ndim == 1:  # one time or several: the nearest,
        sel[tname] = _nearest_time(ds[tname].values, epoch, path, tname)  # if near enough
    elif tname is not None:  # a scalar time: how near it is checked all the same
        _nearest_time(np.atleast_1d(ds[tname].values), epoch, path, tname)
    for extra in ("number", "expver"):
        if extra in ds.dims:
            sel[extra] = 0
    ds = ds.isel(sel)
    lats = np.asarray(ds["latitude"].values, dtype=float)
    lons = np.asarray(ds["longitude"].values, dtype=float)
    lon_q = lon % 360.0 if np.max(lons) > 180.0 else ((lon + 180.0) % 360.0) - 180.0
    if not (lats.min() <= lat <= lats.max() and lons.min() <= lon_q <= lons.max()):
        raise InputError(f"the point ({lat:.4f}, {lon:.4f}) is outside the grid "
                         f"(latitude {lats.min():g}..{lats.max():g}, longitude "
                         f"{lons.min():g}..{lons.max():g})", source=path, field="latitude")
    col = ds.interp(latitude=lat, longitude=lon_q) if (lats.size > 1 and lons.size > 1) \
        else ds.isel(latitude=0, longitude=0)
    p = _finite(col[level].values, path, level) * scale
    h = geometric_height_m(_finite(col["z"].values, path, "z"))
    t = _finite(col["t"].values, path, "t")
    east = _finite(col["u"].values, path, "u")
    north = _finite(col["v"].values, path, "v")
    if "r" in col:
        rho = moist_air_density(t, p, np.clip(_finite(col["r"].values, path, "r"), 0, 100))
        air = "moist air (relative humidity r)"
    elif "q" in col:
        q = _finite(col["q"].values, path, "q")
        rho = p / (R_DRY_AIR_J_KG_K * t * (1.0 + 0.6078 * q))
        air = "moist air (specific humidity q)"
    else:
        rho, air = p / (R_DRY_AIR_J_KG_K * t), "dry air (no humidity in the file)"
    when = ""
    if tname is not None:
        when = f", {np.datetime_as_string(col[tname].values, unit='m')} UTC"
    return h, t, p, rho, east, north, (f"ERA5 pressure levels {name} at ({lat:.3f}, "
                                       f"{lon:.3f}), bilinear{when}; {air}"), "z"


def _wrf(ds, path: Path, lat: float, lon: float, epoch: Time, name: str):
    k = 0
    if "XTIME" in ds and ds["XTIME"].size >= 1:  # one time too: near enough, or refused
        k = _nearest_time(ds["XTIME"].values, epoch, path, "XTIME")
    elif "Times" in ds and ds["Times"].size >= 1:
        raw = [b"".join(np.atleast_1d(r)).decode() if np.asarray(r).dtype.kind == "S"
               else str(r) for r in ds["Times"].values]
        iso = np.array([s.replace("_", "T") for s in raw], dtype="datetime64[ns]")
        k = _nearest_time(iso, epoch, path, "Times")
    xlat = np.asarray(ds["XLAT"].values, dtype=float)
    xlon = np.asarray(ds["XLONG"].values, dtype=float)
    xlat, xlon = (xlat[k], xlon[k]) if xlat.ndim == 3 else (xlat, xlon)
    if not (xlat.min() <= lat <= xlat.max() and xlon.min() <= lon <= xlon.max()):
        raise InputError(f"the point ({lat:.4f}, {lon:.4f}) is outside the WRF domain",
                         source=path, field="XLAT")
    d2 = (xlat - lat) ** 2 + ((xlon - lon) * np.cos(np.radians(lat))) ** 2
    j, i = np.unravel_index(int(np.argmin(d2)), d2.shape)
    _check_units(ds, path, "T", _TEMPERATURE_UNITS, "kelvin (perturbation potential "
                 "temperature)")
    for v in ("U", "V"):
        _check_units(ds, path, v, _SPEED_UNITS, "m s-1")

    def column(v):
        a = np.asarray(ds[v].values, dtype=float)
        return a[k] if a.ndim == 4 else a

    phi = column("PH") + column("PHB")  # (nz + 1, ny, nx)
    h_stag = geometric_height_m(_finite(phi[:, j, i], path, "PH"))
    h = 0.5 * (h_stag[1:] + h_stag[:-1])
    p = _finite(column("P")[:, j, i] + column("PB")[:, j, i], path, "P")
    theta = _finite(column("T")[:, j, i], path, "T") + WRF_THETA0_K
    t = theta * (p / 1e5) ** WRF_R_OVER_CP
    u3, v3 = column("U"), column("V")
    u = _finite(0.5 * (u3[:, j, i] + u3[:, j, i + 1]), path, "U")
    v = _finite(0.5 * (v3[:, j, i] + v3[:, j + 1, i]), path, "V")
    if "COSALPHA" in ds and "SINALPHA" in ds:
        ca = np.asarray(ds["COSALPHA"].values, dtype=float)
        sa = np.asarray(ds["SINALPHA"].values, dtype=float)
        ca, sa = (ca[k], sa[k]) if ca.ndim == 3 else (ca, sa)
        ca, sa = float(ca[j, i]), float(sa[j, i])
        east, north = u * ca - v * sa, v * ca + u * sa
    else:
        east, north = u, v
    if "QVAPOR" in ds:
        qv = _finite(column("QVAPOR")[:, j, i], path, "QVAPOR")
        # Mixing ratio w: rho = p (1 + w) / (R_d T (1 + w / eps)), eps = R_d / R_v.
        rho = p * (1.0 + qv) / (R_DRY_AIR_J_KG_K * t * (1.0 + qv / 0.622))
        air = "moist air (QVAPOR)"
    else:
        rho, air = p / (R_DRY_AIR_J_KG_K * t), "dry air (no QVAPOR)"
    return h, t, p, rho, east, north, (f"WRF output {name}, nearest column "
                                       f"({xlat[j, i]:.3f}, {xlon[j, i]:.3f}) to "
                                       f"({lat:.3f}, {lon:.3f}); {air}"), "PH"


def read_netcdf_profile(path: str | PathLike[str], latitude_deg: float, longitude_deg: float,
                        epoch: Time, wind_sigma_m_s: float = 0.0) -> Profile:
    """The profile of a NetCDF weather-model file at a point and epoch (see the module text).

    ``wind_sigma_m_s``: 1-sigma per wind component at every level (the file carries none).
    """
    p = Path(path)
    ds = _open(p)
    try:
        names = set(ds.variables)
        if {"z", "t", "u", "v"} <= names:
            reader = _era5
        elif {"PH", "PHB", "P", "PB", "T", "U", "V", "XLAT", "XLONG"} <= names:
            reader = _wrf
        else:
            raise InputError("neither ERA5 pressure levels (z, t, u, v) nor WRF output (PH, "
                             "PHB, P, PB, T, U, V, XLAT, XLONG): found "
                             f"{', '.join(sorted(map(str, names))[:12])}", source=p)
        h, t, pr, rho, east, north, text, hname = reader(ds, p, float(latitude_deg),
                                                         float(longitude_deg), epoch, p.name)
    finally:
        ds.close()
    order = np.argsort(-pr)  # surface first: decreasing pressure
    h, t, pr, rho, east, north = (a[order] for a in (h, t, pr, rho, east, north))
    bad = np.flatnonzero(np.diff(h) <= 0.0)
    if bad.size:
        raise InputError(f"heights do not increase as pressure falls ({h[bad[0]]:.0f} m at "
                         f"{pr[bad[0]]:.0f} Pa, {h[bad[0] + 1]:.0f} m at {pr[bad[0] + 1]:.0f} "
                         "Pa)", source=p, field=hname)
    if not (np.all((t > 150.0) & (t < 350.0))):
        raise InputError(f"temperatures {t.min():.1f}..{t.max():.1f} outside 150-350 K",
                         source=p, field="t" if hname != "PH" else "T")
    if np.any(np.hypot(east, north) > 200.0):
        raise InputError("wind speeds above 200 m/s", source=p, field="u")
    _check_pressure_against_height(pr, h, p, hname)
    sigma = np.full(h.shape, float(wind_sigma_m_s))
    return Profile(h, rho, t, pr, east, north, sigma,
                   f"{text} ({h.size} levels, {h[0]:.0f}-{h[-1]:.0f} m above MSL taken as "
                   "ellipsoidal)")


def is_netcdf(path: str | PathLike[str]) -> bool:
    """True for a NetCDF-3 (``CDF``) or NetCDF-4/HDF5 file, by its first bytes."""
    try:
        with open(path, "rb") as fh:
            head = fh.read(8)
    except OSError:
        return False
    return head.startswith(b"CDF") or head.startswith(b"\x89HDF")
