"""Make ``frames_reference.csv``: GCRS positions of the Hayabusa sites from astropy.

astropy's ``EarthLocation.get_gcrs_posvel`` (ERFA, IAU 2006/2000A, IERS-B from the
astropy-iers-data package) is the independent authority for kiseki's frames. Run from the
repository root: ``python tests/authorities/make_frames_reference.py``.
"""

import csv
from pathlib import Path

import astropy.units as u
from astropy.coordinates import EarthLocation
from astropy.time import Time, TimeDelta
from astropy.utils import iers

iers.conf.auto_download = False

SITES = {
    "COOBER_PEDY": (-29.013, 134.755, 220.0),
    "TARCOOLA": (-30.708, 134.571, 120.0),
    "WOOMERA": (-31.199, 136.825, 165.0),
}
REFERENCE = Time("2010-06-13T13:51:00", scale="utc")
OFFSETS_S = (-600.0, -300.0, 0.0, 55.0, 120.0, 300.0, 600.0)

out = Path(__file__).with_name("frames_reference.csv")
with open(out, "w", newline="") as fh:
    w = csv.writer(fh)
    w.writerow(["site", "latitude_deg", "longitude_deg", "height_m", "offset_s", "x_m", "y_m",
                "z_m", "vx_m_s", "vy_m_s", "vz_m_s"])
    for name, (lat, lon, h) in SITES.items():
        loc = EarthLocation.from_geodetic(lon * u.deg, lat * u.deg, h * u.m)
        for dt in OFFSETS_S:
            p, v = loc.get_gcrs_posvel(REFERENCE + TimeDelta(dt, format="sec"))
            w.writerow([name, lat, lon, h, dt, *(f"{c:.6f}" for c in p.xyz.to_value(u.m)),
                        *(f"{c:.9f}" for c in v.xyz.to_value(u.m / u.s))])
print(f"wrote {out}")
