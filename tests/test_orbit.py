"""The fireball's speeds, radiants and orbit against independent computations: the
Keplerian hyperbola's asymptote for the zenith attraction, astropy's own frame transforms
and a different elements formula for the orbit, the Earth's published mean elements, and
linear error propagation for the sampled uncertainties."""

from __future__ import annotations

import numpy as np
import pytest
from astropy.time import Time

from kiseki.dynamics import MU_EARTH_M3_S2
from kiseki.frames import EarthRotation
from kiseki.orbit import (
    AU_M,
    MU_SUN_M3_S2,
    earth_heliocentric_ecliptic,
    geocentric_radiant,
    keplerian_elements,
    meteor_orbit,
    sample_meteor_orbit,
)
from kiseki.simulation_fireball import FireballEntry, entry_state_gcrs

ENTRY = FireballEntry()
EPOCH = Time(ENTRY.epoch_utc, scale="utc")


@pytest.fixture(scope="module")
def state():
    return entry_state_gcrs(ENTRY, EarthRotation.at(EPOCH))


def _elements_by_angular_momentum(r, v, mu):
    """Elements by another route than kiseki's eccentricity vector: ``a`` from vis-viva,
    ``e`` from ``p = h^2 / mu``, the node from ``h``, ``omega = u - nu`` with the argument
    of latitude ``u`` and the true anomaly ``nu`` (Bate, Mueller & White 1971, 2.4)."""
    rn = np.linalg.norm(r)
    h = np.cross(r, v)
    hn = np.linalg.norm(h)
    a = 1.0 / (2.0 / rn - v @ v / mu)
    p = hn**2 / mu
    e = np.sqrt(1.0 - p / a)
    i = np.arccos(h[2] / hn)
    node = np.arctan2(h[0], -h[1]) % (2 * np.pi)
    u = np.arctan2(r[2] / np.sin(i), r[0] * np.cos(node) + r[1] * np.sin(node))
    nu = np.arctan2(np.sqrt(p / mu) * (r @ v), p - rn)
    omega = (u - nu) % (2 * np.pi)
    return {"a": a, "e": e, "i": i, "omega": omega, "node": node, "q": a * (1 - e)}


def test_zenith_attraction_is_the_asymptote_of_the_hyperbola():
    """Ceplecha's zenith attraction against the incoming asymptote of the geocentric
    Kepler hyperbola through each state, ``-(1/e) P - sqrt(1 - 1/e^2) Q`` (P towards the
    pericentre, Q = h x P / |h|): the same direction to 1e-9 rad (rounding), for a batch of
    states entering at 11.5-70 km/s from 20-80 deg zenith distances."""
    rng = np.random.default_rng(3)
    n = 64
    r = rng.normal(size=(n, 3))
    r *= (6_378_137.0 + 100e3) / np.linalg.norm(r, axis=-1, keepdims=True)
    up = r / np.linalg.norm(r, axis=-1, keepdims=True)
    side = np.cross(up, rng.normal(size=(n, 3)))
    side /= np.linalg.norm(side, axis=-1, keepdims=True)
    z = np.radians(rng.uniform(20, 80, n))
    radiant = np.cos(z)[:, None] * up + np.sin(z)[:, None] * side
    v = -rng.uniform(11.5e3, 70e3, n)[:, None] * radiant
    u_g, v_g, dz = geocentric_radiant(r, v)
    assert u_g.shape == (n, 3) and v_g.shape == (n,) and np.all(dz > 0)
    h = np.cross(r, v)
    e_vec = np.cross(v, h) / MU_EARTH_M3_S2 - up
    e = np.linalg.norm(e_vec, axis=-1, keepdims=True)
    p_hat = e_vec / e
    q_hat = np.cross(h / np.linalg.norm(h, axis=-1, keepdims=True), p_hat)
    asymptote = -p_hat / e - np.sqrt(1 - 1 / e**2) * q_hat
    assert np.max(np.linalg.norm(u_g - asymptote, axis=-1)) < 1e-9
    np.testing.assert_allclose(v_g**2, np.sum(v * v, -1) - 2 * MU_EARTH_M3_S2 / np.linalg.norm(
        r, axis=-1))


def test_earth_at_rest_has_the_earths_orbit():
    """Earth's heliocentric state (ERFA epv00) as an orbit against Standish's J2000 mean
    elements of the Earth-Moon barycentre (a 1.00000261 AU, e 0.01671123, longitude of
    perihelion 102.93768 deg, i 0). The Earth itself swings about the barycentre at
    12.6 m/s (the Moon), which moves its osculating a by up to 2 x 12.6 / 29780 = 8.5e-4 AU,
    e by about 5e-4 and the perihelion by 5e-4 / e = 1.7 deg: the bounds below. Measured at
    J2000: a 1.000452 AU, e 0.017122, perihelion 101.81 deg."""
    pos, vel = earth_heliocentric_ecliptic(Time("2000-01-01T12:00:00", scale="tt"))
    el = keplerian_elements(pos, vel)
    assert el["a"] / AU_M == pytest.approx(1.00000261, abs=1e-3)
    assert el["e"] == pytest.approx(0.01671123, abs=5e-4)
    assert np.degrees(el["i"]) < 0.01
    varpi = np.degrees(el["omega"] + el["node"]) % 360.0
    assert varpi == pytest.approx(102.93768, abs=2.0)


def test_the_orbit_against_astropy_frames_and_another_elements_formula(state):
    """kiseki's heliocentric ecliptic state (ERFA epv00 + ecm06) against astropy's own
    GCRS -> HeliocentricMeanEcliptic(J2000) transform of the same geocentric state (at
    infinity: position r, velocity v_g along the geocentric radiant), and its elements
    against another formula. Measured: 0.56 m/s between the velocities (astropy's
    finite-difference velocity transform and aberration), which moves a by 1.5e-4 AU, e by
    3e-5 and the angles by up to 1.2e-3 deg: the bounds are about twice that."""
    import astropy.units as u
    from astropy.coordinates import (
        GCRS,
        CartesianDifferential,
        CartesianRepresentation,
        HeliocentricMeanEcliptic,
        SkyCoord,
    )

    r, v = state[:3], state[3:]
    orbit = meteor_orbit(EPOCH, r, v)
    u_g, v_g, _ = geocentric_radiant(r, v)
    c = SkyCoord(CartesianRepresentation(r * u.m, differentials=CartesianDifferential(
        -v_g * u_g * u.m / u.s)), frame=GCRS(obstime=EPOCH))
    h = c.transform_to(HeliocentricMeanEcliptic(equinox="J2000", obstime=EPOCH))
    r_h = h.cartesian.xyz.to_value(u.m)
    v_h = h.cartesian.differentials["s"].d_xyz.to_value(u.m / u.s)
    ref = _elements_by_angular_momentum(r_h, v_h, MU_SUN_M3_S2)
    assert orbit.a_au == pytest.approx(ref["a"] / AU_M, abs=3e-4)
    assert orbit.e == pytest.approx(ref["e"], abs=1e-4)
    assert orbit.q_au == pytest.approx(ref["q"] / AU_M, abs=1e-5)
    for name in ("i", "omega", "node"):
        assert getattr(orbit, f"{name}_deg") == pytest.approx(np.degrees(ref[name]),
                                                              abs=3e-3), name
    # The simulated event's meteoroid: an Apollo asteroid orbit (Jupiter-family T_J > 3).
    assert 2.0 < orbit.a_au < 2.6 and 0.9 < orbit.q_au < 1.0 and orbit.tisserand_jupiter > 3
    # Speeds: v_inf is the entry's Earth-relative 13.8 km/s.
    assert orbit.speed_initial_m_s == pytest.approx(ENTRY.speed_m_s, abs=1e-6)


def test_apparent_radiant_is_opposite_the_earth_relative_velocity(state):
    """The apparent radiant against the entry's own azimuth and slope: the direction of
    motion at azimuth 125 deg, 40 deg down, comes from azimuth 305 deg, elevation 40 deg."""
    from kiseki.measurements import radec_to_azel

    earth = EarthRotation.at(EPOCH)
    o = meteor_orbit(EPOCH, state[:3], state[3:], earth)
    import erfa

    rb = np.asarray(erfa.bp06(2451545.0, 0.0)[0])
    ra, dec = np.radians(o.radiant_apparent_ra_deg), np.radians(o.radiant_apparent_dec_deg)
    u_j2000 = np.array([np.cos(dec) * np.cos(ra), np.cos(dec) * np.sin(ra), np.sin(dec)])
    u_gcrs = rb.T @ u_j2000
    rd = np.array([np.arctan2(u_gcrs[1], u_gcrs[0]), np.arcsin(u_gcrs[2])])
    az, el = np.degrees(radec_to_azel(rd, np.radians(ENTRY.latitude_deg),
                                      np.radians(ENTRY.longitude_deg), earth, 0.0))
    assert az == pytest.approx(305.0, abs=1e-6) and el == pytest.approx(40.0, abs=1e-6)


def test_sampled_uncertainties_match_linear_propagation(state):
    """Sampling a small covariance (10 m, 10 m/s per axis) against the linearised spread
    (finite-difference Jacobian): within 10 % for the geocentric speed, radiant Dec and a
    (2000 samples: the sample sigma scatters by 1/sqrt(2 x 2000) = 1.6 %, plus the
    curvature)."""
    cov = np.diag([10.0**2] * 3 + [10.0**2] * 3)
    got = sample_meteor_orbit(EPOCH, state, cov, samples=2000, seed=1)
    assert got.samples.a_au.shape == (2000,)
    names = ("speed_geocentric_m_s", "radiant_geocentric_dec_deg", "a_au")

    def f(x):
        o = meteor_orbit(EPOCH, x[:3], x[3:])
        return np.array([float(getattr(o, n)) for n in names])

    steps = np.array([1.0] * 3 + [0.01] * 3)
    jac = np.stack([(f(state + d) - f(state - d)) / (2 * s) for d, s in
                    zip(np.diag(steps), steps, strict=True)], axis=-1)
    linear = np.sqrt(np.diag(jac @ cov @ jac.T))
    for n, lin in zip(names, linear, strict=True):
        assert got.sigma[n] == pytest.approx(lin, rel=0.1), n
    assert got.nominal.as_dict()["a_au"] == pytest.approx(float(got.nominal.a_au))
