"""Reference frames: WGS84 geodetic coordinates, ITRS, and GCRS (the paper's inertial F_i).

Plain array functions at the bottom, one small object on top:

* :func:`geodetic_to_itrs`, :func:`itrs_to_geodetic`, :func:`enu_basis`: WGS84 geometry on
  ``(..., 3)`` arrays (metres, radians); :func:`geodetic_parts` is the one kernel of
  Cartesian-to-geodetic (the dynamics' height, the descent, the products).
* :class:`EarthRotation`: the IAU 2006/2000A celestial-to-terrestrial rotation over one arc.

The full rotation is ``[ITRS] = W R3(ERA) Q [GCRS]`` (IERS Conventions 2010, eq. 5.1, CIO
based): ``Q`` is the bias-precession-nutation matrix (ERFA ``c2i06a``), ``ERA`` the Earth
rotation angle (``era00``) and ``W`` the polar-motion matrix (``pom00``). Over an arc of
minutes, ``Q`` and ``W`` change by micro-arcseconds, so :class:`EarthRotation` evaluates them
once at its reference epoch and advances ``ERA`` linearly in time. ``tests/test_frames.py``
proves the result within 1 m of astropy over +-10 minutes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import erfa
import numpy as np
from astropy.time import Time

from kiseki import _offline  # astropy offline before it is used; its EOP table
from kiseki.epochs import SECONDS_PER_DAY, TimeFrame, check_iers_coverage
from kiseki.numerics import flat, jit

#: WGS84 semi-major axis, m.
WGS84_A_M = 6378137.0
#: WGS84 flattening.
WGS84_F = 1.0 / 298.257223563
WGS84_B_M = WGS84_A_M * (1.0 - WGS84_F)
WGS84_E2 = WGS84_F * (2.0 - WGS84_F)
_EP2 = WGS84_E2 / (1.0 - WGS84_E2)
_A_OVER_B = WGS84_A_M / WGS84_B_M

#: Rate of the Earth rotation angle, rad per SI second of UT1 (IERS Conventions eq. 5.15).
ERA_RATE_RAD_S = 2.0 * np.pi * 1.00273781191135448 / SECONDS_PER_DAY


def geodetic_to_itrs(lat_rad, lon_rad, height_m) -> np.ndarray:
    """WGS84 geodetic latitude, longitude (rad) and ellipsoidal height (m) to ITRS (m).

    Broadcasts its arguments; returns shape ``(..., 3)``.
    """
    lat = np.asarray(lat_rad, dtype=float)
    lon = np.asarray(lon_rad, dtype=float)
    h = np.asarray(height_m, dtype=float)
    sl, cl = np.sin(lat), np.cos(lat)
    n = WGS84_A_M / np.sqrt(1.0 - WGS84_E2 * sl * sl)
    return np.stack(
        np.broadcast_arrays(
            (n + h) * cl * np.cos(lon),
            (n + h) * cl * np.sin(lon),
            (n * (1.0 - WGS84_E2) + h) * sl,
        ),
        axis=-1,
    )


@jit(inner=True)
def geodetic_parts(x, y, z, iterations):
    """Ellipsoidal height ``h`` (m), ``sin`` and ``cos`` of the geodetic latitude, and the
    distance ``p`` from the axis of a point in Earth-centred axes whose z axis is the
    ellipsoid's (ITRS, or CIRS for the dynamics: the ellipsoid is symmetric about the pole).

    Bowring (1976): the parametric latitude ``tan(beta) = a z / (b p)``, then
    ``tan(lat) = (z + e'^2 b sin^3 beta) / (p - e^2 a cos^3 beta)``, ``iterations`` times
    from ``tan(beta) = (b / a) tan(lat)``, and ``h = p cos(lat) + z sin(lat) - a sqrt(1 -
    e^2 sin^2 lat)``. One iteration gives the height within 1e-8 m (the dynamics' height; its
    latitude is good to 3e-9 rad), two the latitude within 1e-12 rad too, of ERFA ``gc2gd``
    from -10 to 2000 km (``tests/test_frames.py``, ``tests/test_authority_height.py``)."""
    p = math.sqrt(x * x + y * y)
    tb = z * _A_OVER_B / p  # tan(beta)
    sl = cl = 0.0
    for i in range(iterations):
        if i:
            tb = sl / (cl * _A_OVER_B)
        cb = 1.0 / math.sqrt(1.0 + tb * tb)
        sb = tb * cb
        num = z + _EP2 * WGS84_B_M * sb * sb * sb
        den = p - WGS84_E2 * WGS84_A_M * cb * cb * cb
        inv = 1.0 / math.sqrt(num * num + den * den)
        sl, cl = num * inv, den * inv
    h = p * cl + z * sl - WGS84_A_M * math.sqrt(1.0 - WGS84_E2 * sl * sl)
    return h, sl, cl, p


@jit
def _geodetic_many(r, out):
    for i in range(r.shape[0]):
        h, sl, cl, _ = geodetic_parts(r[i, 0], r[i, 1], r[i, 2], 2)
        out[i, 0] = math.atan2(sl, cl)
        out[i, 1] = math.atan2(r[i, 1], r[i, 0])
        out[i, 2] = h


def itrs_to_geodetic(r_itrs_m) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """ITRS position ``(..., 3)`` (m) to WGS84 latitude, longitude (rad) and height (m)
    (:func:`geodetic_parts`)."""
    r = np.asarray(r_itrs_m, dtype=float)
    out = np.empty(r.shape)
    rf = flat(r, 1)
    of = np.empty(rf.shape)
    _geodetic_many(rf, of)
    out = of.reshape(r.shape)
    return out[..., 0], out[..., 1], out[..., 2]


@jit(inner=True)
def enu_rows(lat, lon, out):
    """The local east, north and up unit vectors in ITRS at geodetic ``lat``, ``lon`` (rad)
    as the rows of ``out`` (3, 3): ``E = (-sin lon, cos lon, 0)``, ``N = (-sin lat cos lon,
    -sin lat sin lon, cos lat)``, ``U = (cos lat cos lon, cos lat sin lon, sin lat)`` (the
    ellipsoid normal)."""
    sl, cl, so, co = math.sin(lat), math.cos(lat), math.sin(lon), math.cos(lon)
    out[0, 0], out[0, 1], out[0, 2] = -so, co, 0.0
    out[1, 0], out[1, 1], out[1, 2] = -sl * co, -sl * so, cl
    out[2, 0], out[2, 1], out[2, 2] = cl * co, cl * so, sl


@jit
def _enu_many(lat, lon, out):
    for i in range(lat.shape[0]):
        enu_rows(lat[i], lon[i], out[i])


@jit
def _enu_to_itrs_many(lat, lon, enu, out):
    rows = np.empty((3, 3))
    for i in range(lat.shape[0]):
        enu_rows(lat[i], lon[i], rows)
        for j in range(3):
            out[i, j] = enu[i, 0] * rows[0, j] + enu[i, 1] * rows[1, j] + enu[i, 2] * rows[2, j]


def enu_basis(lat_rad, lon_rad) -> np.ndarray:
    """Local east, north, up unit vectors in ITRS as rows: shape ``(..., 3, 3)``
    (:func:`enu_rows`)."""
    lat, lon = np.broadcast_arrays(np.asarray(lat_rad, dtype=float),
                                   np.asarray(lon_rad, dtype=float))
    out = np.empty((lat.size, 3, 3))
    _enu_many(flat(lat, 0), flat(lon, 0), out)
    return out.reshape(lat.shape + (3, 3))


def geodetic_up(lat_rad, lon_rad) -> np.ndarray:
    """Unit ellipsoid normal (geodetic up) in ITRS, shape ``(..., 3)``."""
    return enu_basis(lat_rad, lon_rad)[..., 2, :]


def enu_to_itrs(lat_rad, lon_rad, enu) -> np.ndarray:
    """Vectors ``(..., 3)`` given by east, north, up components at geodetic ``lat``, ``lon``
    (rad) in ITRS axes: ``e E + n N + u U`` (:func:`enu_rows`)."""
    enu = np.asarray(enu, dtype=float)
    lat, lon = np.asarray(lat_rad, dtype=float), np.asarray(lon_rad, dtype=float)
    shape = enu.shape[:-1]
    if not lat.shape == lon.shape == shape:
        shape = np.broadcast_shapes(lat.shape, lon.shape, shape)
        lat, lon = np.broadcast_to(lat, shape), np.broadcast_to(lon, shape)
        enu = np.broadcast_to(enu, shape + (3,))
    out = np.empty((math.prod(shape), 3))
    _enu_to_itrs_many(flat(lat, 0), flat(lon, 0), flat(enu, 1), out)
    return out.reshape(shape + (3,))


def frame_bias_matrix(epoch_tt) -> np.ndarray:
    """ERFA's frame-bias matrix ``rb`` (IAU 2006, ``bp06``): ``u_j2000 = rb u_gcrs`` for
    directions in the EME2000 (J2000 mean) frame; it is constant (23 mas)."""
    return np.reshape(erfa.bp06(np.ravel(epoch_tt.jd1)[0], np.ravel(epoch_tt.jd2)[0])[0],
                      (3, 3))


def j2000_to_gcrs(vectors, epoch_tt) -> np.ndarray:
    """EME2000 (J2000 mean) vectors ``(..., 3)`` to GCRS axes: ``v_gcrs = rb^T v_j2000``
    (rows as vectors: ``v @ rb``), the 23 mas frame bias."""
    return np.asarray(vectors, dtype=float) @ frame_bias_matrix(epoch_tt)


def gcrs_to_j2000(vectors, epoch_tt) -> np.ndarray:
    """GCRS vectors ``(..., 3)`` to EME2000 (J2000 mean) axes: ``v_j2000 = rb v_gcrs``."""
    return np.asarray(vectors, dtype=float) @ frame_bias_matrix(epoch_tt).T


def unit_vector(ra_rad, dec_rad) -> np.ndarray:
    """The unit vector ``(..., 3)`` of right ascension and declination (rad), in the axes
    they are measured in: the inverse of ``measurements.radec`` on the unit sphere."""
    ra, dec = np.asarray(ra_rad, dtype=float), np.asarray(dec_rad, dtype=float)
    return np.stack([np.cos(dec) * np.cos(ra), np.cos(dec) * np.sin(ra), np.sin(dec)], axis=-1)


def enu_direction(azimuth_rad, elevation_rad) -> np.ndarray:
    """Local east, north, up components ``(..., 3)`` of the unit direction at ``azimuth``
    (east of north) and ``elevation`` (above the horizon), in radians; a velocity's heading
    and flight-path angle give its direction the same way."""
    az = np.asarray(azimuth_rad, dtype=float)
    el = np.asarray(elevation_rad, dtype=float)
    ce = np.cos(el)
    return np.stack(np.broadcast_arrays(ce * np.sin(az), ce * np.cos(az), np.sin(el)), axis=-1)


def rotation_z(angle_rad) -> np.ndarray:
    """Frame rotation R3(angle) (IERS sign convention), shape ``(..., 3, 3)``."""
    a = np.asarray(angle_rad, dtype=float)
    c, s = np.cos(a), np.sin(a)
    zero, one = np.zeros_like(a), np.ones_like(a)
    return np.stack(
        [
            np.stack([c, s, zero], axis=-1),
            np.stack([-s, c, zero], axis=-1),
            np.stack([zero, zero, one], axis=-1),
        ],
        axis=-2,
    )


@dataclass(frozen=True)
class EarthRotation:
    """GCRS <-> ITRS over an arc of minutes around a reference epoch.

    Build with :meth:`at`. Times are ``t_s``, SI seconds from ``time_frame.reference``.

    Attributes
    ----------
    time_frame:
        The reference epoch.
    q:
        GCRS -> CIRS matrix (bias, precession, nutation; ERFA ``c2i06a``) at the reference.
    w:
        TIRS -> ITRS polar-motion matrix (ERFA ``pom00``) at the reference.
    era0_rad:
        Earth rotation angle at the reference.
    """

    time_frame: TimeFrame
    q: np.ndarray
    w: np.ndarray
    era0_rad: float

    @classmethod
    def at(cls, reference: Time) -> EarthRotation:
        """The rotation model for an arc around ``reference`` (IERS data bundled, offline)."""
        check_iers_coverage(reference)
        tt = reference.tt
        ut1 = reference.ut1
        q = erfa.c2i06a(tt.jd1, tt.jd2)
        xp, yp = _offline.earth_orientation_table().pm_xy(reference)
        sp = erfa.sp00(tt.jd1, tt.jd2)
        w = erfa.pom00(xp.to_value("rad"), yp.to_value("rad"), sp)
        era0 = float(erfa.era00(ut1.jd1, ut1.jd2))
        return cls(TimeFrame(reference), np.asarray(q), np.asarray(w), era0)

    def gcrs_to_itrs(self, t_s) -> np.ndarray:
        """Rotation matrix GCRS -> ITRS at ``t_s``: shape ``(..., 3, 3)``."""
        era = self.era0_rad + ERA_RATE_RAD_S * np.asarray(t_s, dtype=float)
        return self.w @ rotation_z(era) @ self.q

    def itrs_to_gcrs(self, t_s) -> np.ndarray:
        """Rotation matrix ITRS -> GCRS at ``t_s``: shape ``(..., 3, 3)``."""
        return np.swapaxes(self.gcrs_to_itrs(t_s), -1, -2)

    @property
    def omega_gcrs_rad_s(self) -> np.ndarray:
        """Earth angular velocity in GCRS (rad/s), for ``v_er = v - omega x r`` (eq. 5).

        The rotation is about the CIP, the third row of ``Q``.
        """
        return ERA_RATE_RAD_S * self.q[2]

    def to_itrs(self, r_gcrs_m, t_s) -> np.ndarray:
        """GCRS positions ``(..., 3)`` at ``t_s`` (broadcast) to ITRS."""
        m = self.gcrs_to_itrs(t_s)
        return np.einsum("...ij,...j->...i", m, np.asarray(r_gcrs_m, dtype=float))

    def to_gcrs(self, r_itrs_m, t_s) -> np.ndarray:
        """ITRS positions ``(..., 3)`` at ``t_s`` (broadcast) to GCRS."""
        m = self.itrs_to_gcrs(t_s)
        return np.einsum("...ij,...j->...i", m, np.asarray(r_itrs_m, dtype=float))

    def geodetic(self, r_gcrs_m, t_s) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """WGS84 latitude, longitude (rad) and ellipsoidal height (m) of GCRS positions."""
        return itrs_to_geodetic(self.to_itrs(r_gcrs_m, t_s))

    def height_m(self, r_gcrs_m, t_s) -> np.ndarray:
        """Height above the WGS84 ellipsoid (``h_ellp`` of eq. 9) of GCRS positions."""
        return self.geodetic(r_gcrs_m, t_s)[2]

    def site_gcrs(self, lat_rad, lon_rad, height_m, t_s) -> tuple[np.ndarray, np.ndarray]:
        """GCRS position and velocity (m, m/s) of a fixed site at times ``t_s``.

        ``t_s`` of shape ``(K,)`` and scalar site coordinates give ``(K, 3)`` arrays.
        """
        r_itrs = geodetic_to_itrs(lat_rad, lon_rad, height_m)
        r = self.to_gcrs(r_itrs, t_s)
        v = np.cross(self.omega_gcrs_rad_s, r)
        return r, v
