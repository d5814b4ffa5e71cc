"""The unscented filter against closed forms that its default settings cannot reach.

The default sigma points (``alpha = 1, beta = 0, kappa = 0``, the cubature rule) have no
centre point, and the test tracks never cross RA = 0: slips in the centre weights or in the
circular RA mean passed every other test. Here:

* the linear Gaussian closed form (the Kalman filter of ``test_estimators_linear.py``) with
  non-default ``alpha, beta, kappa``: any set of scaled-UT weights must reproduce it exactly;
* a quadratic measurement ``z = x_0^2``, whose sigma-point variance has a closed form that
  depends on every weight, and for Julier's ``kappa = 3 - n`` equals the exact Gaussian
  moment (Isserlis);
* a prediction whose sigma points straddle RA = 0/360 deg: the UKF update must agree with the
  EKF's, which needs no mean.
"""

from dataclasses import dataclass

import numpy as np
import pytest
import test_estimators_linear as linear

from kiseki.estimation import ekf, ukf
from kiseki.estimation.model import FilterConfig, GaussianState, Model, Prediction
from kiseki.estimation.parameters import ParameterRegistry
from kiseki.estimation.ukf import SigmaPoints, run_ukf
from kiseki.measurements import RaDec, radec

#: The linear case's module fixture, under this name here.
linear_case = linear.case

#: Non-default sigma-point parameters: a centre point with a negative mean weight and a
#: covariance weight that differs from it by 1 - alpha^2 + beta.
SCALED = [dict(alpha=0.5, beta=2.0, kappa=1.0), dict(alpha=0.3, beta=2.0, kappa=0.0),
          dict(alpha=1.0, beta=0.0, kappa=-3.0)]


@pytest.mark.parametrize("params", SCALED)
def test_ukf_with_scaled_sigma_points_equals_the_kalman_filter(linear_case, params):
    model, obs, init, _ = linear_case
    x_ref, p_ref = linear._closed_form_kf(obs, init.x, init.p)
    res = run_ukf(model, obs, init, sigma=SigmaPoints(6, **params))
    # Same tolerances as the default-parameter test (round-off of a 40-step filter).
    np.testing.assert_allclose(res.x, x_ref, rtol=1e-8, atol=1e-7)
    np.testing.assert_allclose(res.p, p_ref, rtol=1e-7, atol=1e-9)


@dataclass(frozen=True)
class SquareAndLinear(linear.LinearPair):
    """One sensor seeing ``[x_0^2, x_1]`` with noise ``sigma`` (for the UT closed form);
    residual, variance and mean as the linear model's. For the UKF only: the inherited
    ``evaluate`` (the linear Jacobian) is not this model's."""

    def predict(self, x, site, axes=None):
        return np.stack([x[..., 0] ** 2, x[..., 1]], axis=-1)[..., None, :]


def _quadratic_update(params, m, var):
    n = 6
    model = Model(linear.LinearDynamics(), FilterConfig(parameters=ParameterRegistry(),
                                                        gate_probability=1.0),
                  SquareAndLinear())
    x = np.array([m, 1.0, 2.0, 0.1, 0.2, 0.3])
    p = np.diag([var, 2.0, 3.0, 0.5, 0.5, 0.5])
    pred = Prediction(GaussianState(0.0, x, p), p)
    sigma_z = 1e-3
    up = ukf.update(model, pred, np.zeros((1, 3)), np.array([[m * m + var, 1.0]]),
                    np.array([sigma_z]), np.array([True]), SigmaPoints(n, **params))
    return up, sigma_z


@pytest.mark.parametrize("params", SCALED + [dict(alpha=1.0, beta=0.0, kappa=0.0)])
def test_sigma_point_variance_of_a_square_has_its_closed_form(params):
    """Sigma points ``x +- sqrt((n + lambda) P)`` along the axes of a diagonal ``P`` give for
    ``y = x_0^2`` (mean ``m``, variance ``P``): mean ``m^2 + P`` (exact) and variance
    ``4 m^2 P + (alpha^2 (n + kappa - 1) + beta) P^2`` with the weights of Wan & van der Merwe
    (2000, eq. 15). Exact Gaussian variance (Isserlis): ``4 m^2 P + 2 P^2``."""
    m, var, n = 3.0, 4.0, 6
    up, sigma_z = _quadratic_update(params, m, var)
    a, b, k = params["alpha"], params["beta"], params["kappa"]
    expected = 4 * m * m * var + (a * a * (n + k - 1) + b) * var * var + sigma_z**2
    # innovation_sigma is sqrt(P_zz + R) of the predicted moments; round-off only.
    np.testing.assert_allclose(up.innovation_sigma[0, 0] ** 2, expected, rtol=1e-12)
    # The observation is the exact mean m^2 + P: the innovation must vanish.
    assert abs(up.innovation[0, 0]) < 1e-12


def test_julier_kappa_gives_the_exact_gaussian_variance_of_a_square():
    """Julier & Uhlmann (1997): ``kappa = 3 - n`` (``alpha = 1, beta = 0``) matches the
    Gaussian fourth moment; scaled to ``alpha = 0.5``, ``beta = 2 - 2 alpha^2`` restores it."""
    m, var, n = 3.0, 4.0, 6
    for a, b in ((1.0, 0.0), (0.5, 2.0 - 2.0 * 0.25)):  # alpha^2 (n + kappa - 1) + beta = 2
        up, sigma_z = _quadratic_update(dict(alpha=a, beta=b, kappa=3.0 - n), m, var)
        np.testing.assert_allclose(up.innovation_sigma[0, 0] ** 2,
                                   4 * m * m * var + 2 * var * var + sigma_z**2, rtol=1e-12)


def test_circular_mean_across_ra_zero():
    ra = np.array([2 * np.pi - 0.01, 0.01, 2 * np.pi - 0.03, 0.03])
    values = np.stack([ra, np.full(4, 0.4)], axis=-1)[:, None, :]  # (L, S, 2)
    got = RaDec().mean(values, np.full(4, 0.25))
    # The circular mean is 0 (mod 2 pi); the arithmetic one would be pi.
    assert abs(np.angle(np.exp(1j * got[0, 0]))) < 1e-15
    assert got[0, 1] == pytest.approx(0.4)


def test_ukf_update_across_ra_zero_agrees_with_the_ekf(earth, hayabusa):
    """A prediction 200 m wide at 100 km range, its line of sight at RA = 0.0001 rad: the
    sigma points straddle RA = 0. The EKF update (no mean needed) is the reference."""
    model = Model.build(earth, hayabusa.vehicle, FilterConfig(gate_probability=1.0))
    site = np.array([[4.0e6, 0.0, 4.9e6]])
    los = 100e3 * np.array([np.cos(0.3) * np.cos(1e-4), np.cos(0.3) * np.sin(1e-4),
                            np.sin(0.3)])
    x = np.concatenate([site[0] + los, [-7000.0, 8000.0, -3000.0], [0.0]])
    p = np.diag([200.0**2] * 3 + [10.0**2] * 3 + [0.01])
    pred = Prediction(GaussianState(0.0, x, p), p)
    truth = x[:3] + np.array([30.0, -120.0, 60.0])
    observed = radec(truth - site[0])[None]
    sigma = np.array([np.radians(10.0 / 3600.0)])
    valid = np.array([True])
    ref = ekf.update(model, pred, site, observed, sigma, valid)
    got = ukf.update(model, pred, site, observed, sigma, valid)
    assert np.all(got.status == ref.status)
    # The UKF keeps the second-order terms the EKF drops: spread 2 mrad, so ~(2e-3)^2 =
    # 4e-6 rad in the predicted angles and ~0.4 m in position at 100 km. Measured: 0.06 m in
    # position, 6.2e-7 rad in the innovation, 5.4e-5 relative in the position sigmas. An
    # arithmetic RA mean puts the predicted RA near 180 deg: an innovation of ~pi.
    np.testing.assert_allclose(got.state.x[:3], ref.state.x[:3], atol=0.2)
    np.testing.assert_allclose(got.innovation, ref.innovation, atol=2e-6)
    np.testing.assert_allclose(np.sqrt(np.diagonal(got.state.p)[:3]),
                               np.sqrt(np.diagonal(ref.state.p)[:3]), rtol=2e-4)
