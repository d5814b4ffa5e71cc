"""A meteoroid on comet 2P/Encke's orbit (the Taurids' parent) through kiseki's orbit chain.

The state is built here from Encke's published elements, not from kiseki's inverse: on the
Earth's heliocentric position (ERFA ``epv00``, ecliptic J2000 by ``ecm06``) the speed is the
vis-viva speed of ``a``, the flight-path angle gives the angular momentum of ``a (1 - e^2)``,
and the orbit plane is tilted by ``i``. Its velocity relative to the Earth is ``v_g`` at
infinity; it is put 100 km above the ground with its radiant at the zenith (so the zenith
attraction does not turn it) and the speed of energy conservation,
``sqrt(v_g^2 + 2 GM / r)``. kiseki must give back ``a``, ``e``, ``i``, ``q = a (1 - e)`` and
the Tisserand parameter JPL lists for Encke, ``T_J = 3.025`` (JPL Small-Body Database:
``a = 2.215`` AU, ``e = 0.848``, ``i = 11.4`` deg).
"""

import erfa
import numpy as np
import pytest
from astropy.time import Time

from kiseki.orbit import meteor_orbit

AU = 149_597_870_700.0
GM_SUN = 1.32712440018e20
GM_EARTH = 3.986004418e14
ENCKE = {"a_au": 2.215, "e": 0.848, "i_deg": 11.4}
#: JPL's Tisserand parameter of 2P/Encke with respect to Jupiter.
ENCKE_T_J = 3.025


def _unit(x):
    return x / np.linalg.norm(x)


def _encke_state(epoch):
    tdb = epoch.tdb
    pvh, _ = erfa.epv00(tdb.jd1, tdb.jd2)
    m = np.asarray(erfa.ecm06(2451545.0, 0.0))  # GCRS axes -> ecliptic J2000
    pos_e = m @ np.asarray(pvh["p"]) * AU
    vel_e = m @ np.asarray(pvh["v"]) * AU / 86400.0
    a, e, inc = ENCKE["a_au"] * AU, ENCKE["e"], np.radians(ENCKE["i_deg"])
    r_geo = np.zeros(3)
    for _ in range(4):  # the geocentric offset moves the heliocentric position by 4e-5
        r_h = pos_e + m @ r_geo
        rn = np.linalg.norm(r_h)
        rhat = r_h / rn
        speed = np.sqrt(GM_SUN * (2.0 / rn - 1.0 / a))
        cos_gamma = np.sqrt(GM_SUN * a * (1.0 - e * e)) / (rn * speed)
        gamma = -np.arccos(cos_gamma)  # inbound, towards perihelion
        zhat = np.array([0.0, 0.0, 1.0])
        u1 = _unit(zhat - rhat[2] * rhat)
        u2 = np.cross(rhat, u1)
        c1 = np.cos(inc) / np.linalg.norm(zhat - rhat[2] * rhat)
        normal = c1 * u1 + np.sqrt(1.0 - c1 * c1) * u2  # angular momentum direction
        along = np.cross(normal, rhat)
        v_h = speed * (cos_gamma * along + np.sin(gamma) * rhat)
        v_inf = m.T @ (v_h - vel_e)  # GCRS axes
        v_g = np.linalg.norm(v_inf)
        radiant = -v_inf / v_g
        # 1e-5 rad off the zenith (exactly at it the vertical plane is undefined): the
        # zenith attraction turns it by 3e-7 rad, far below what the elements resolve.
        zenith = _unit(radiant + 1e-5 * _unit(np.cross(radiant, [0.0, 0.0, 1.0])))
        r_geo = 6478.137e3 * zenith
    speed_here = np.sqrt(v_g**2 + 2.0 * GM_EARTH / np.linalg.norm(r_geo))
    return r_geo, -speed_here * radiant


def test_a_meteoroid_on_enckes_orbit_has_enckes_tisserand_parameter():
    epoch = Time("2015-11-05T18:00:00", scale="utc")  # Taurid season
    r, v = _encke_state(epoch)
    orb = meteor_orbit(epoch, r, v)
    assert float(orb.a_au) == pytest.approx(ENCKE["a_au"], rel=1e-5)
    assert float(orb.e) == pytest.approx(ENCKE["e"], rel=1e-5)
    assert float(orb.i_deg) == pytest.approx(ENCKE["i_deg"], abs=1e-4)
    assert float(orb.q_au) == pytest.approx(ENCKE["a_au"] * (1 - ENCKE["e"]), rel=1e-5)
    # The elements are given to 3-4 digits and JPL's epoch differs: T_J to 0.005.
    assert float(orb.tisserand_jupiter) == pytest.approx(ENCKE_T_J, abs=0.005)
