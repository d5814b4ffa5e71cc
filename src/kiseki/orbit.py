"""What meteor researchers expect from a fireball: speeds, radiants and the orbit.

From one state of the trajectory (GCRS position and velocity at an epoch, normally the
first point of the smoothed estimate), after Ceplecha (1987), *Geometric, dynamic, orbital
and photometric data on meteoroids from photographic fireball networks*, Bull. Astron.
Inst. Czechosl. 38, 222-234:

1. **Initial (pre-atmospheric) speed** ``v_inf``: the speed relative to the rotating Earth,
   ``|v - omega x r|`` (what the stations see), and the **apparent radiant**, the direction
   it comes from, ``-(v - omega x r)``.
2. **Earth's rotation** removed: the GCRS velocity ``v`` itself (``v_inf + omega x r``, the
   observer's diurnal motion added back).
3. **Zenith attraction** (Earth's gravity, a point mass): the geocentric speed
   ``v_g = sqrt(|v|^2 - 2 GM / |r|)`` and the geocentric radiant, the rotation-corrected one
   moved away from the geocentric zenith ``r / |r|`` by ``dz``, with
   ``tan(dz / 2) = (|v| - v_g) / (|v| + v_g) tan(z / 2)`` (``z`` its zenith distance):
   the incoming asymptote of the Keplerian hyperbola through the state.
4. **Heliocentric orbit**: the meteoroid at the epoch, Earth's heliocentric position and
   velocity (ERFA ``epv00``, the ephemeris built into ERFA/astropy: nothing is downloaded)
   plus ``r`` and the geocentric velocity at infinity ``v_g`` along the geocentric
   radiant's opposite; ecliptic and equinox J2000 (ERFA ``ecm06`` at J2000, IAU 2006, frame
   bias included); osculating elements about the Sun: ``a``, ``e``, ``i``, argument of
   perihelion ``omega``, ascending node ``Omega``, perihelion distance ``q``, and the
   Tisserand parameter with respect to Jupiter
   ``T_J = a_J / a + 2 cos(i) sqrt((a / a_J) (1 - e^2))`` (``a_J`` = 5.2029 AU).

Radiants are J2000 (mean equator and equinox: the 23 mas frame bias from GCRS), degrees.
Beware: the time the meteoroid took to leave the Earth's sphere of influence (hours) is
neglected (Ceplecha's approximation), as are the Moon and the Earth's oblateness in the
zenith attraction; these move the orbit far less than the measurement noise does for a
fireball network's typical 0.1 km/s speed uncertainty.

Every function broadcasts over leading axes of the states: uncertainties come from
:func:`sample_meteor_orbit`, which draws states from their covariance and evaluates them
as one batch.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np
from astropy.time import Time

from kiseki import _offline  # noqa: F401  (astropy offline before it is used)
from kiseki.dynamics import MU_EARTH_M3_S2
from kiseki.epochs import SECONDS_PER_DAY
from kiseki.frames import EarthRotation, frame_bias_matrix
from kiseki.measurements import radec

#: Heliocentric gravitational constant (m^3/s^2; IAU 2015 nominal / DE430).
MU_SUN_M3_S2 = 1.32712440018e20
#: Astronomical unit (m, IAU 2012).
AU_M = 149_597_870_700.0
#: Jupiter's semimajor axis for the Tisserand parameter (AU; Standish's J2000 mean
#: elements, JPL "Keplerian elements for approximate positions of the major planets").
A_JUPITER_AU = 5.20288700


@dataclass(frozen=True)
class MeteorOrbit:
    """Speeds, radiants and heliocentric orbit of a meteoroid; each field ``(...)``.

    Attributes
    ----------
    speed_initial_m_s:
        ``v_inf``, relative to the rotating Earth (the stations).
    speed_inertial_m_s:
        ``|v|`` in GCRS (Earth's rotation removed).
    speed_geocentric_m_s:
        ``v_g``, the geocentric speed at infinity (zenith attraction removed).
    radiant_apparent_ra_deg, radiant_apparent_dec_deg:
        The apparent radiant (J2000): opposite the Earth-relative velocity.
    radiant_geocentric_ra_deg, radiant_geocentric_dec_deg:
        The geocentric radiant (J2000): rotation and zenith attraction removed.
    zenith_attraction_deg:
        ``dz``, the zenith attraction applied.
    a_au, e, i_deg, omega_deg, node_deg, q_au:
        Heliocentric osculating elements (ecliptic and equinox J2000): semimajor axis
        (negative for a hyperbola), eccentricity, inclination, argument of perihelion,
        longitude of the ascending node, perihelion distance.
    tisserand_jupiter:
        ``T_J``.
    """

    speed_initial_m_s: np.ndarray
    speed_inertial_m_s: np.ndarray
    speed_geocentric_m_s: np.ndarray
    radiant_apparent_ra_deg: np.ndarray
    radiant_apparent_dec_deg: np.ndarray
    radiant_geocentric_ra_deg: np.ndarray
    radiant_geocentric_dec_deg: np.ndarray
    zenith_attraction_deg: np.ndarray
    a_au: np.ndarray
    e: np.ndarray
    i_deg: np.ndarray
    omega_deg: np.ndarray
    node_deg: np.ndarray
    q_au: np.ndarray
    tisserand_jupiter: np.ndarray

    def as_dict(self) -> dict[str, float]:
        """Scalar fields as plain floats (for ``summary.json``)."""
        return {f.name: float(getattr(self, f.name)) for f in fields(self)}


#: Fields that are angles on a circle (their spread is taken on the circle).
CIRCULAR_FIELDS = ("radiant_apparent_ra_deg", "radiant_geocentric_ra_deg", "omega_deg",
                   "node_deg")


def _bias() -> np.ndarray:
    """GCRS -> J2000 mean equator and equinox (the frame bias), ``(3, 3)``."""
    return frame_bias_matrix(Time(2451545.0, format="jd", scale="tt"))


def _ra_dec_deg(u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    ra_dec = np.degrees(radec(u))
    return ra_dec[..., 0], ra_dec[..., 1]


def _unit(x: np.ndarray) -> np.ndarray:
    return x / np.linalg.norm(x, axis=-1, keepdims=True)


def geocentric_radiant(r_gcrs_m: np.ndarray, v_gcrs_m_s: np.ndarray
                       ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Zenith attraction (Ceplecha 1987): the geocentric radiant unit vector ``(..., 3)``
    (GCRS axes), ``v_g`` ``(...)`` (m/s) and ``dz`` ``(...)`` (rad) of inertial states.

    ``v_g^2 = |v|^2 - 2 GM / |r|``; the radiant ``-v / |v|`` turns away from the
    geocentric zenith ``r / |r|`` by ``dz = 2 atan((|v| - v_g) / (|v| + v_g) tan(z / 2))``.
    A state bound to the Earth (``|v|^2 < 2 GM / |r|``) gives NaN.
    """
    r = np.asarray(r_gcrs_m, dtype=float)
    v = np.asarray(v_gcrs_m_s, dtype=float)
    speed = np.linalg.norm(v, axis=-1)
    rn = np.linalg.norm(r, axis=-1)
    with np.errstate(invalid="ignore"):
        v_g = np.sqrt(speed**2 - 2.0 * MU_EARTH_M3_S2 / rn)
    radiant = -v / speed[..., None]
    zenith = r / rn[..., None]
    cos_z = np.clip(np.sum(radiant * zenith, axis=-1), -1.0, 1.0)
    z = np.arccos(cos_z)
    dz = 2.0 * np.arctan((speed - v_g) / (speed + v_g) * np.tan(z / 2.0))
    # Unit vector in the vertical plane, perpendicular to the zenith, towards the radiant.
    across = _unit(radiant - cos_z[..., None] * zenith)
    zg = (z + dz)[..., None]
    u_g = np.cos(zg) * zenith + np.sin(zg) * across
    return u_g, v_g, dz


def earth_heliocentric_ecliptic(epoch: Time) -> tuple[np.ndarray, np.ndarray]:
    """Earth's heliocentric position (m) and velocity (m/s), ecliptic and equinox J2000,
    from ERFA ``epv00`` (built in, about 5 km and 1 mm/s against DE405 over 1900-2100)."""
    import erfa

    tdb = epoch.tdb
    pvh, _ = erfa.epv00(tdb.jd1, tdb.jd2)
    m = np.asarray(erfa.ecm06(2451545.0, 0.0))
    pos = np.asarray(pvh["p"]) * AU_M
    vel = np.asarray(pvh["v"]) * AU_M / SECONDS_PER_DAY
    return pos @ m.T, vel @ m.T


def keplerian_elements(r_m: np.ndarray, v_m_s: np.ndarray, mu_m3_s2: float = MU_SUN_M3_S2
                       ) -> dict[str, np.ndarray]:
    """Osculating elements ``a`` (m), ``e``, ``i``, ``omega``, ``Omega`` (rad), ``q`` (m)
    of states ``(..., 3)`` about a body of ``mu``: the eccentricity-vector method
    (``e = (v x h) / mu - r / |r|``; Vallado, *Fundamentals of Astrodynamics*, RV2COE)."""
    r = np.asarray(r_m, dtype=float)
    v = np.asarray(v_m_s, dtype=float)
    rn = np.linalg.norm(r, axis=-1)
    h = np.cross(r, v)
    hn = np.linalg.norm(h, axis=-1)
    e_vec = np.cross(v, h) / mu_m3_s2 - r / rn[..., None]
    e = np.linalg.norm(e_vec, axis=-1)
    energy = 0.5 * np.sum(v * v, axis=-1) - mu_m3_s2 / rn
    a = -mu_m3_s2 / (2.0 * energy)
    i = np.arccos(np.clip(h[..., 2] / hn, -1.0, 1.0))
    node_vec = np.stack([-h[..., 1], h[..., 0], np.zeros_like(hn)], axis=-1)
    node = np.mod(np.arctan2(node_vec[..., 1], node_vec[..., 0]), 2 * np.pi)
    nn = np.linalg.norm(node_vec, axis=-1)
    cos_w = np.sum(node_vec * e_vec, axis=-1) / (nn * e)
    omega = np.arccos(np.clip(cos_w, -1.0, 1.0))
    omega = np.where(e_vec[..., 2] < 0, 2 * np.pi - omega, omega)
    q = hn**2 / mu_m3_s2 / (1.0 + e)
    return {"a": a, "e": e, "i": i, "omega": omega, "node": node, "q": q}


def meteor_orbit(epoch: Time, r_gcrs_m, v_gcrs_m_s, earth=None) -> MeteorOrbit:
    """Speeds, radiants and heliocentric orbit of GCRS states at one epoch.

    Parameters
    ----------
    epoch:
        The epoch of the states (scalar Time).
    r_gcrs_m, v_gcrs_m_s:
        GCRS position (m) and velocity (m/s) ``(..., 3)``, e.g. the first smoothed state.
    earth:
        A :class:`kiseki.frames.EarthRotation` for the Earth's angular velocity (default:
        one at ``epoch``).
    """

    r = np.asarray(r_gcrs_m, dtype=float)
    v = np.asarray(v_gcrs_m_s, dtype=float)
    earth = earth or EarthRotation.at(epoch)
    bias = _bias()
    v_rel = v - np.cross(earth.omega_gcrs_rad_s, r)
    app_ra, app_dec = _ra_dec_deg(-v_rel @ bias.T)
    u_g, v_g, dz = geocentric_radiant(r, v)
    geo_ra, geo_dec = _ra_dec_deg(u_g @ bias.T)
    pos_e, vel_e = earth_heliocentric_ecliptic(epoch)
    import erfa

    m = np.asarray(erfa.ecm06(2451545.0, 0.0))  # ICRS (~GCRS axes) -> ecliptic J2000
    r_h = pos_e + r @ m.T
    v_h = vel_e + (-(v_g[..., None]) * u_g) @ m.T
    el = keplerian_elements(r_h, v_h)
    a_au = el["a"] / AU_M
    with np.errstate(invalid="ignore"):
        t_j = A_JUPITER_AU / a_au + 2.0 * np.cos(el["i"]) * np.sqrt(
            a_au / A_JUPITER_AU * (1.0 - el["e"] ** 2))
    return MeteorOrbit(np.linalg.norm(v_rel, axis=-1), np.linalg.norm(v, axis=-1), v_g,
                       app_ra, app_dec, geo_ra, geo_dec, np.degrees(dz), a_au, el["e"],
                       np.degrees(el["i"]), np.degrees(el["omega"]), np.degrees(el["node"]),
                       el["q"] / AU_M, t_j)


@dataclass(frozen=True)
class OrbitWithUncertainty:
    """:func:`meteor_orbit` of a state and its spread over states drawn from the
    covariance.

    Attributes
    ----------
    nominal:
        The orbit of the state itself.
    sigma:
        Per field, the standard deviation over the samples (angles on the circle:
        the RMS of the wrapped differences from the nominal).
    samples:
        The orbits of the drawn states (each field ``(samples,)``); an unbound (``e >=
        1``) sample keeps its hyperbolic elements, ``T_J`` NaN.
    """

    nominal: MeteorOrbit
    sigma: dict[str, float]
    samples: MeteorOrbit


def sample_meteor_orbit(epoch: Time, state_gcrs: np.ndarray, covariance: np.ndarray,
                        samples: int = 2000, seed: int = 0) -> OrbitWithUncertainty:
    """The orbit with uncertainties from sampling a state's covariance.

    Parameters
    ----------
    epoch:
        The state's epoch.
    state_gcrs:
        ``[r, v]`` ``(6,)`` (m, m/s), GCRS (more elements are ignored).
    covariance:
        Its covariance ``(n, n)``, n >= 6 (the first 6 x 6 block is used).
    samples, seed:
        Number of draws and the generator seed (reproducible).
    """
    x = np.asarray(state_gcrs, dtype=float)[:6]
    p = np.asarray(covariance, dtype=float)[:6, :6]
    rng = np.random.default_rng(seed)
    draws = rng.multivariate_normal(x, 0.5 * (p + p.T), size=samples, method="cholesky")
    nominal = meteor_orbit(epoch, x[:3], x[3:])
    sampled = meteor_orbit(epoch, draws[:, :3], draws[:, 3:])
    sigma = {}
    for f in fields(MeteorOrbit):
        vals = np.asarray(getattr(sampled, f.name), dtype=float)
        ok = np.isfinite(vals)
        if f.name in CIRCULAR_FIELDS:
            d = (vals[ok] - float(getattr(nominal, f.name)) + 180.0) % 360.0 - 180.0
            sigma[f.name] = float(np.sqrt(np.mean(d**2))) if d.size else float("nan")
        else:
            sigma[f.name] = float(np.std(vals[ok])) if ok.any() else float("nan")
    return OrbitWithUncertainty(nominal, sigma, sampled)
