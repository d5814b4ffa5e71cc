"""RA/Dec model: Jacobian by finite differences, RA wrap-around, Az/El conversion."""

import numpy as np
import pytest

from kiseki.frames import geodetic_to_itrs
from kiseki.measurements import (
    Measurements,
    azel_to_radec,
    radec,
    radec_and_jacobian,
    radec_to_azel,
    wrap_angle,
)


def _residual(observed, predicted):
    """RA/Dec residuals ``(..., 2)`` through the measurement model (RA wrapped)."""
    return Measurements().residual(np.asarray(observed)[..., None, :],
                                   np.asarray(predicted)[..., None, :])[..., 0, :]


def _covariance(dec, sigma):
    """``[var(RA), var(Dec)]`` of isotropic noise at declination ``dec``."""
    return Measurements().variance(np.array([[[0.0, dec]]]), np.array([[sigma]]))[0, 0]


def test_radec_of_axes():
    np.testing.assert_allclose(radec(np.array([1.0, 0, 0])), [0.0, 0.0])
    np.testing.assert_allclose(radec(np.array([0, 1.0, 0])), [np.pi / 2, 0.0])
    np.testing.assert_allclose(radec(np.array([0, -1.0, 1.0])), [1.5 * np.pi, np.pi / 4])


def test_jacobian_matches_finite_differences(rng):
    rho = rng.normal(size=(50, 3)) * 3e5
    jac = radec_and_jacobian(rho)[1]
    for j in range(3):
        d = np.zeros(3)
        d[j] = 1.0
        fd = _residual(radec(rho + d), radec(rho - d)) / 2.0
        np.testing.assert_allclose(jac[:, :, j], fd, rtol=1e-6, atol=1e-14)


def test_ra_residual_wraps():
    obs = np.array([np.radians(0.5), 0.1])
    pred = np.array([np.radians(359.5), 0.1])
    np.testing.assert_allclose(_residual(obs, pred), [np.radians(1.0), 0.0], atol=1e-12)
    assert np.isclose(wrap_angle(np.radians(-359.0)), np.radians(1.0))


def test_covariance_is_isotropic_on_sky():
    var = _covariance(np.radians(60.0), 1e-4)
    assert np.isclose(var[0], 4e-8) and np.isclose(var[1], 1e-8)


@pytest.mark.parametrize("t_s", [0.0, 123.4])
def test_azel_round_trip_and_zenith(earth, rng, t_s):
    lat, lon = np.radians(-31.2), np.radians(136.8)
    az = rng.uniform(0, 2 * np.pi, 100)
    el = rng.uniform(-0.2, 1.5, 100)
    rd = azel_to_radec(az, el, lat, lon, earth, t_s)
    back = radec_to_azel(rd, lat, lon, earth, t_s)
    np.testing.assert_allclose(wrap_angle(back[:, 0] - az), 0.0, atol=1e-12)
    np.testing.assert_allclose(back[:, 1], el, atol=1e-12)
    # A point straight above the site (along the ellipsoid normal) is at elevation 90.
    site = geodetic_to_itrs(lat, lon, 0.0)
    above = geodetic_to_itrs(lat, lon, 100e3)
    los = earth.to_gcrs(above - site, t_s)
    assert np.isclose(radec_to_azel(radec(los), lat, lon, earth, t_s)[1], np.pi / 2,
                      atol=1e-9)
