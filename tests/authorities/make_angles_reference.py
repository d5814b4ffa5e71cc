"""Make ``frame_bias_reference.csv`` and ``refraction_reference.csv`` from astropy (ERFA).

* Frame bias: directions given in GCRS, transformed by astropy to
  ``PrecessedGeocentric(equinox="J2000")``, the mean equator and equinox of J2000
  (EME2000). astropy applies the IAU 2006 bias-precession (``erfa.pfw06`` / ``erfa.fw2m``),
  which at J2000 is the frame bias alone. kiseki must take the EME2000 angles back to the
  GCRS ones.
* Refraction: geometric (refraction-free) AltAz directions at the Coober Pedy site,
  transformed by astropy to an ``AltAz`` frame with Bennett's standard atmosphere (1010 hPa,
  10 C, dry, visual light 0.55 micron), which refracts with ERFA's ``refco`` model. kiseki,
  given the apparent elevation, must give back the geometric one.

Run from the repository root: ``python tests/authorities/make_angles_reference.py``.
"""

import csv
from pathlib import Path

import astropy.units as u
import numpy as np
from astropy.coordinates import GCRS, AltAz, EarthLocation, PrecessedGeocentric, SkyCoord
from astropy.time import Time
from astropy.utils import iers

iers.conf.auto_download = False

HERE = Path(__file__).parent
EPOCH = Time("2014-11-25T10:00:00", scale="utc")

# Frame bias: a spread of directions, both hemispheres, across RA = 0 and near the pole.
RA_DEG = np.array([0.0, 0.001, 45.0, 100.0, 180.0, 200.0, 300.0, 359.999, 12.0, 250.0])
DEC_DEG = np.array([0.0, -20.0, 30.0, -60.0, 10.0, 85.0, -10.0, 45.0, -89.0, 60.0])
gcrs = SkyCoord(ra=RA_DEG * u.deg, dec=DEC_DEG * u.deg, frame=GCRS(obstime=EPOCH))
eme = gcrs.transform_to(PrecessedGeocentric(equinox="J2000", obstime=EPOCH))
with open(HERE / "frame_bias_reference.csv", "w", newline="") as fh:
    w = csv.writer(fh)
    w.writerow(["epoch_utc", "gcrs_ra_deg", "gcrs_dec_deg", "eme2000_ra_deg",
                "eme2000_dec_deg"])
    for k in range(RA_DEG.size):
        w.writerow([EPOCH.isot, f"{RA_DEG[k]:.12f}", f"{DEC_DEG[k]:.12f}",
                    f"{eme.ra.deg[k]:.12f}", f"{eme.dec.deg[k]:.12f}"])

# Refraction: Bennett (1982)'s standard atmosphere.
SITE = (-29.013, 134.755, 220.0)  # latitude_deg, longitude_deg, height_m
PRESSURE_HPA, TEMPERATURE_C, WAVELENGTH_UM = 1010.0, 10.0, 0.55
ALT_DEG = np.array([5.0, 8.0, 10.0, 12.0, 15.0, 20.0, 25.0, 30.0, 40.0, 50.0, 60.0, 75.0,
                    89.0])
loc = EarthLocation.from_geodetic(SITE[1] * u.deg, SITE[0] * u.deg, SITE[2] * u.m)
true = SkyCoord(AltAz(alt=ALT_DEG * u.deg, az=np.full(ALT_DEG.size, 123.0) * u.deg,
                      obstime=EPOCH, location=loc, distance=1e6 * u.km))
apparent = true.transform_to(AltAz(obstime=EPOCH, location=loc,
                                   pressure=PRESSURE_HPA * u.hPa,
                                   temperature=TEMPERATURE_C * u.deg_C, relative_humidity=0.0,
                                   obswl=WAVELENGTH_UM * u.micron))
with open(HERE / "refraction_reference.csv", "w", newline="") as fh:
    w = csv.writer(fh)
    w.writerow(["pressure_hpa", "temperature_c", "wavelength_um", "azimuth_deg",
                "geometric_elevation_deg", "apparent_elevation_deg"])
    for k in range(ALT_DEG.size):
        w.writerow([PRESSURE_HPA, TEMPERATURE_C, WAVELENGTH_UM, f"{apparent.az.deg[k]:.10f}",
                    f"{ALT_DEG[k]:.10f}", f"{apparent.alt.deg[k]:.10f}"])
print(f"wrote {HERE / 'frame_bias_reference.csv'} and {HERE / 'refraction_reference.csv'}")
