"""The shared primitives of frames.py (unit vectors of angles, the frame bias), each checked
against astropy/ERFA, an authority outside kiseki."""

import numpy as np
from astropy import units as u
from astropy.coordinates import ICRS, SkyCoord
from astropy.time import Time

from kiseki import _offline  # noqa: F401  (astropy offline before it is used)
from kiseki.frames import enu_direction, gcrs_to_j2000, j2000_to_gcrs, unit_vector
from kiseki.measurements import radec

RNG = np.random.default_rng(19)
RA = RNG.uniform(0.0, 2.0 * np.pi, 50)
DEC = np.arcsin(RNG.uniform(-1.0, 1.0, 50))
#: 1e-15 rad is a few units in the last place of a unit vector's components.
ULP = 1e-15
MAS = np.radians(1e-3 / 3600.0)


def test_unit_vector_is_astropys_cartesian_and_radec_inverts_it():
    c = SkyCoord(ra=RA * u.rad, dec=DEC * u.rad, frame=ICRS).cartesian.xyz.value.T
    np.testing.assert_allclose(unit_vector(RA, DEC), c, atol=ULP)
    back = radec(unit_vector(RA, DEC))
    np.testing.assert_allclose(back, np.stack([RA, DEC], axis=-1), atol=1e-13)


def _frame_rotation(axis: int, angle: float) -> np.ndarray:
    """R1, R2, R3 (frame rotations, IERS Conventions sign)."""
    c, s = np.cos(angle), np.sin(angle)
    i, j = (axis + 1) % 3, (axis + 2) % 3
    m = np.eye(3)
    m[i, i] = m[j, j] = c
    m[i, j], m[j, i] = s, -s
    return m


def _angle(a, b):
    """Angle between unit vectors, accurate at micro-arcseconds (atan2, not acos)."""
    return np.arctan2(np.linalg.norm(np.cross(a, b), axis=-1), np.sum(a * b, axis=-1))


def test_frame_bias_is_the_iers_conventions_one():
    """IERS Conventions (2010) eq. (5.21): ``x_J2000 = B x_GCRS`` with
    ``B = R1(-eta0) R2(xi0) R3(da0)``, xi0 = -16.6170 mas, eta0 = -6.8192 mas,
    da0 = -14.6 mas. kiseki's (ERFA bp06) agrees to 0.01 mas (the second-order terms and
    the IAU 2006 values are below that); the bias itself is 23 mas."""
    xi0, eta0, da0 = -16.6170 * MAS, -6.8192 * MAS, -14.6 * MAS
    b = _frame_rotation(0, -eta0) @ _frame_rotation(1, xi0) @ _frame_rotation(2, da0)
    epoch = Time("2014-11-25T10:44:00", scale="utc")
    u_gcrs = unit_vector(RA, DEC)
    u_j2000 = gcrs_to_j2000(u_gcrs, epoch.tt)
    assert _angle(u_j2000, u_gcrs @ b.T).max() < 0.01 * MAS
    assert 15 * MAS < _angle(u_j2000, u_gcrs).max() < 30 * MAS  # not zero, not doubled
    assert _angle(j2000_to_gcrs(u_j2000, epoch.tt), u_gcrs).max() < 1e-6 * MAS


def test_enu_direction_azimuth_east_of_north():
    """Azimuth east of north, elevation up (IAU convention): north, east, zenith."""
    np.testing.assert_allclose(enu_direction(0.0, 0.0), [0.0, 1.0, 0.0], atol=ULP)
    np.testing.assert_allclose(enu_direction(np.pi / 2, 0.0), [1.0, 0.0, 0.0], atol=ULP)
    np.testing.assert_allclose(enu_direction(1.0, np.pi / 2), [0.0, 0.0, 1.0], atol=ULP)
    d = enu_direction(RA[:, None], DEC[None, :])
    assert d.shape == (50, 50, 3)
    np.testing.assert_allclose(np.linalg.norm(d, axis=-1), 1.0, atol=ULP)
