"""Writes ``era5_hayabusa_sample.nc``: a small file in the layout of ERA5 pressure levels
(CDS NetCDF: ``valid_time``, ``pressure_level`` in hPa, ``latitude`` descending,
``longitude``; ``z`` geopotential m**2 s**-2, ``t`` K, ``u``/``v`` m s**-1, ``r`` %) over
the Hayabusa landing area at 2010-06-13 14:00 UTC, for the docs' ``kiseki land --wind``
example. The values are not a reanalysis: US Standard Atmosphere 1976 temperatures and
geopotentials at the standard levels, a westerly jet (15 m/s at the ground to 45 m/s at
12 km, then back to 10 m/s) and 40 % humidity. Run it again to rebuild the file:

    python tests/data/era5-sample/make_sample.py
"""

from pathlib import Path

import numpy as np
import xarray as xr

from kiseki.descent.standard_atmosphere import G0_M_S2, R0_GEOPOTENTIAL_M, us76

HERE = Path(__file__).resolve().parent
LEVELS_HPA = np.array([1000, 975, 950, 925, 900, 850, 800, 750, 700, 650, 600, 550, 500,
                       450, 400, 350, 300, 250, 225, 200, 175, 150, 125, 100, 70, 50, 30,
                       20, 10, 7, 5, 3, 2, 1], dtype=float)


def height_of_pressure(p_pa: np.ndarray) -> np.ndarray:
    """US76 geometric height (m) of each pressure, by bisection on its pressure."""
    lo, hi = np.full(p_pa.shape, -1000.0), np.full(p_pa.shape, 60e3)
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        above = us76(mid)[1] < p_pa
        hi, lo = np.where(above, mid, hi), np.where(above, lo, mid)
    return 0.5 * (lo + hi)


def main() -> None:
    h = height_of_pressure(LEVELS_HPA * 100.0)
    t = us76(h)[0]
    z = G0_M_S2 * R0_GEOPOTENTIAL_M * h / (R0_GEOPOTENTIAL_M + h)
    jet = np.where(h < 12e3, 15.0 + 30.0 * h / 12e3, 10.0 + 35.0 * np.exp(-(h - 12e3) / 4e3))
    lat = np.arange(-28.0, -34.01, -0.5)
    lon = np.arange(133.0, 139.01, 0.5)
    shape = (1, h.size, lat.size, lon.size)
    dims = ("valid_time", "pressure_level", "latitude", "longitude")
    ones = np.ones(shape)
    ds = xr.Dataset(
        {"z": (dims, z[None, :, None, None] * ones, {"units": "m**2 s**-2"}),
         "t": (dims, t[None, :, None, None] * ones, {"units": "K"}),
         "u": (dims, jet[None, :, None, None] * ones, {"units": "m s**-1"}),
         "v": (dims, -3.0 * ones, {"units": "m s**-1"}),
         "r": (dims, 40.0 * ones, {"units": "%"})},
        coords={"valid_time": np.array(["2010-06-13T14:00"], dtype="datetime64[ns]"),
                "pressure_level": ("pressure_level", LEVELS_HPA, {"units": "hPa"}),
                "latitude": lat, "longitude": lon},
        attrs={"title": "kiseki sample in the ERA5 pressure-level layout (US76, not a "
                        "reanalysis): tests/data/era5-sample/make_sample.py"})
    ds.to_netcdf(HERE / "era5_hayabusa_sample.nc", encoding={
        v: {"zlib": True, "dtype": "float32"} for v in ("z", "t", "u", "v", "r")})


if __name__ == "__main__":
    main()
