"""Read an atmosphere-and-wind profile: the DFN darkflight CSV.

Format (DFN_darkflight's profile, one level per line, comma separated)::

    # Height,   TempK,   Press,    RHum,    Wind,   WDir
       17.71,  301.25,101446.1, 13.9973,  2.6153, 197.64

``Height`` m (taken above the WGS84 ellipsoid), ``TempK`` K, ``Press`` Pa, ``RHum`` %,
``Wind`` m/s, ``WDir`` degrees the wind blows FROM (meteorological convention, clockwise
from north). Density is that of moist air from ``Press``, ``TempK`` and ``RHum``
(:func:`kiseki.descent.profile.moist_air_density`).

A weather-model grid (NetCDF through xarray, ERA5 levels or WRF output) is the next reader
here; it would return the same :class:`~kiseki.descent.profile.Profile`.
"""

from __future__ import annotations

import math
from os import PathLike
from pathlib import Path

import numpy as np

from kiseki.descent.profile import Profile, moist_air_density
from kiseki.descent.standard_atmosphere import us76
from kiseki.errors import InputError

#: The columns, in order, of a DFN profile.
DFN_COLUMNS = ("Height", "TempK", "Press", "RHum", "Wind", "WDir")
#: Largest accepted height gap between levels, m.
MAX_LEVEL_GAP_M = 5000.0


def _check_header(text: str, source: str, line: int) -> None:
    names = [c.strip() for c in text.lstrip("#").split(",")]
    if len(names) == len(DFN_COLUMNS) and names != list(DFN_COLUMNS):
        raise InputError(f"columns {names} are not the DFN profile's {list(DFN_COLUMNS)}",
                         source=source, line=line)


def read_dfn_profile(path: str | PathLike[str], wind_sigma_m_s: float = 0.0) -> Profile:
    """The DFN profile CSV at ``path`` as a :class:`Profile` (wind sigma per component).

    Raises :class:`InputError` naming the file, line and column for: a line without six
    numbers, NaN or infinite values, heights not strictly increasing or more than
    ``MAX_LEVEL_GAP_M`` apart, temperatures outside 150-350 K (Celsius?), pressures that
    are not Pa (checked against the standard atmosphere at that height: hPa is 100 times
    too small), humidity outside 0-100 %, negative or implausible (> 200 m/s) wind, and
    directions outside 0-360 degrees.
    """
    source = str(path)
    try:
        lines = Path(path).read_text().splitlines()
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"cannot read the wind profile: {exc}", source=source) from None
    rows: list[list[float]] = []
    line_no: list[int] = []
    for n, raw in enumerate(lines, start=1):
        text = raw.strip()
        if not text:
            continue
        if text.startswith("#"):
            _check_header(text, source, n)
            continue
        parts = [p.strip() for p in text.split(",")]
        if len(parts) != len(DFN_COLUMNS):
            raise InputError(f"expected {len(DFN_COLUMNS)} comma-separated values "
                             f"({', '.join(DFN_COLUMNS)}), found {len(parts)}",
                             source=source, line=n)
        values = []
        for name, p in zip(DFN_COLUMNS, parts, strict=True):
            try:
                v = float(p)
            except ValueError:
                raise InputError(f"'{p}' is not a number", source=source, line=n,
                                 field=name) from None
            if not math.isfinite(v):
                raise InputError("missing value (NaN or infinite): the profile has a gap",
                                 source=source, line=n, field=name)
            values.append(v)
        rows.append(values)
        line_no.append(n)
    if len(rows) < 2:
        raise InputError("a wind profile needs at least two levels", source=source)
    a = np.array(rows)
    h, t, p, rh, w, wdir = a.T

    def fail(k: int, field: str, message: str):
        raise InputError(message, source=source, line=line_no[k], field=field)

    for k in range(1, h.size):
        if h[k] <= h[k - 1]:
            fail(k, "Height", f"height {h[k]:g} m is not above the previous level "
                 f"({h[k - 1]:g} m): heights must increase strictly")
        if h[k] - h[k - 1] > MAX_LEVEL_GAP_M:
            fail(k, "Height", f"gap of {h[k] - h[k - 1]:.0f} m from the previous level "
                 f"(at most {MAX_LEVEL_GAP_M:.0f} m)")
    for k in range(h.size):
        if not -1000.0 <= h[k] <= 100e3:
            fail(k, "Height", f"height {h[k]:g} m outside -1000..100000 m (metres expected)")
        if not 150.0 <= t[k] <= 350.0:
            hint = " (Celsius? kelvin expected)" if -100.0 < t[k] < 60.0 else ""
            fail(k, "TempK", f"temperature {t[k]:g} outside 150-350 K{hint}")
        p_std = float(us76(h[k])[1])
        if not 0.3 < p[k] / p_std < 3.0:
            hint = " (hPa? pascal expected)" if 0.3 < 100.0 * p[k] / p_std < 3.0 else ""
            fail(k, "Press", f"pressure {p[k]:g} Pa is {p[k] / p_std:.3g} times the standard "
                 f"atmosphere's at {h[k]:.0f} m{hint}")
        if not 0.0 <= rh[k] <= 100.0:
            fail(k, "RHum", f"relative humidity {rh[k]:g} outside 0-100 %")
        if not 0.0 <= w[k] <= 200.0:
            fail(k, "Wind", f"wind speed {w[k]:g} outside 0-200 m/s")
        if not 0.0 <= wdir[k] <= 360.0:
            fail(k, "WDir", f"wind direction {wdir[k]:g} outside 0-360 degrees")
    d = np.radians(wdir)
    # The wind blows FROM wdir: the air moves toward wdir + 180 degrees.
    east, north = -w * np.sin(d), -w * np.cos(d)
    rho = moist_air_density(t, p, rh)
    sigma = np.full(h.shape, float(wind_sigma_m_s))
    name = Path(path).name
    return Profile(h, rho, t, p, east, north, sigma,
                   f"DFN profile {name} ({h.size} levels, {h[0]:.0f}-{h[-1]:.0f} m; density "
                   f"of moist air from its pressure, temperature, humidity)")
