"""The one height above the ellipsoid (``frames.geodetic_parts``, Bowring) against ERFA.

It feeds the dynamics' atmosphere (height) and density gradient (the normal, the gradient
of the height), the descent and the products. Its height is stationary in latitude, so a
slip in Bowring's latitude (``e^2`` for ``e'^2``) moves the height by only ~0.1 mm but turns
the normal by an arcsecond: both are checked, against ``erfa.gc2gd`` (WGS84), at the
accuracy the docstring claims.
"""

import erfa
import numpy as np

from kiseki.frames import geodetic_up, itrs_to_geodetic


def test_height_and_normal_match_erfa(rng):
    lat = rng.uniform(-np.pi / 2 + 1e-3, np.pi / 2 - 1e-3, 500)
    lon = rng.uniform(-np.pi, np.pi, 500)
    h = rng.uniform(-1e3, 2000e3, 500)
    r = erfa.gd2gc(1, lon, lat, h)  # WGS84; CIRS axes share the ellipsoid's symmetry axis
    got_lat, got_lon, got_h = itrs_to_geodetic(r)
    normal = geodetic_up(got_lat, got_lon)
    e_lon, e_lat, e_h = erfa.gc2gd(1, r)
    up = np.stack([np.cos(e_lat) * np.cos(e_lon), np.cos(e_lat) * np.sin(e_lon),
                   np.sin(e_lat)], axis=-1)
    # Docstring: height to 1e-8 m, latitude to 1e-12 rad up to 2000 km (two iterations).
    # Measured: 3.7e-9 m (round-off of 7e6 m coordinates is ~1e-9 m) and 3e-16 rad; e^2
    # for e'^2 gives ~1e-4 m and ~5e-6 rad.
    assert np.max(np.abs(got_h - e_h)) < 1e-8
    angle = np.linalg.norm(np.cross(normal, up), axis=-1)  # arccos loses 2e-8 near 1
    assert np.max(angle) < 4e-9
