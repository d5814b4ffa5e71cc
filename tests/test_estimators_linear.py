"""A linear Gaussian case with closed forms (Kalman filter, batch weighted least squares,
Fisher information): it checks the textbook oracles of ``oracles.py`` (which the kernels are
tested against on kiseki's own models, ``test_kernels.py``) and every estimator that takes
another model: the UKF, the RTS kernel on any pass, the batch fit."""

from dataclasses import dataclass

import numpy as np
import oracles
import pytest
from scipy.linalg import expm

from kiseki.estimation.batch import run_batch
from kiseki.estimation.model import FilterConfig, GaussianState, Model
from kiseki.estimation.parameters import ParameterRegistry
from kiseki.estimation.smoother import rts, rts_smooth
from kiseki.estimation.ukf import run_ukf
from kiseki.observations import ObservationSet
from kiseki.sensors import Sensor

OMEGA = 0.01  # rad/s
A = np.block([[np.zeros((3, 3)), np.eye(3)], [-OMEGA**2 * np.eye(3), np.zeros((3, 3))]])
#: Sensor s observes two position components.
SELECT = (np.array([[1.0, 0, 0], [0, 1.0, 0]]), np.array([[0, 1.0, 0], [0, 0, 1.0]]))


@dataclass(frozen=True)
class LinearDynamics:
    size: int = 6

    def rates(self, x):
        return x @ A.T

    def rates_and_jacobian(self, x):
        return x @ A.T, np.broadcast_to(A, x.shape + (6,)).copy()

    def height_m(self, x):
        return np.zeros(np.shape(x)[:-1])


@dataclass(frozen=True)
class LinearModel(Model):
    """kiseki's Model with the linear dynamics: propagation by the matrix exponential."""

    def propagate(self, x, duration_s):
        return x @ expm(A * duration_s).T


@dataclass(frozen=True)
class LinearPair:
    """Two position components per sensor, noise sigma in metres."""

    dim: int = 2
    position_only: bool = True

    def evaluate(self, x, site, axes=None):
        jac = np.zeros((2, 2, x.shape[-1]))
        jac[..., 0:3] = np.stack(SELECT)  # (S, 2, n)
        pred = np.einsum("sij,...j->...si", jac, x)
        return pred, np.broadcast_to(jac, pred.shape + (x.shape[-1],)).copy()

    def predict(self, x, site, axes=None):
        return np.einsum("sij,...j->...si", np.stack(SELECT), x[..., 0:3])

    def residual(self, observed, predicted):
        return observed - predicted

    def variance(self, predicted, sigma):
        return np.broadcast_to(np.asarray(sigma)[..., None] ** 2, predicted.shape).copy()

    def mean(self, values, weights):
        return np.einsum("l,...lsi->...si", weights, values)


@pytest.fixture(scope="module")
def case():
    rng = np.random.default_rng(3)
    t = np.arange(0.0, 40.0, 1.0)
    x_true0 = np.array([1000.0, -500.0, 300.0, 20.0, 5.0, -8.0])
    states = np.stack([expm(A * tk) @ x_true0 for tk in t])
    sigma = 1.0
    z = np.stack([np.stack([m @ s[:3] for m in SELECT]) for s in states])  # (K, 2, 2)
    z = z + sigma * rng.standard_normal(z.shape)
    sensors = tuple(Sensor(f"S{i}", 0.0, 0.0, 0.0, 1.0) for i in range(2))
    obs = ObservationSet(None, sensors, t, np.zeros((t.size, 2, 3)), z,
                         np.full((t.size, 2), sigma), np.ones((t.size, 2), bool))
    p0 = np.diag([100.0**2] * 3 + [10.0**2] * 3)
    x0 = x_true0 + np.sqrt(np.diag(p0)) * rng.standard_normal(6)
    model = LinearModel(LinearDynamics(), FilterConfig(parameters=ParameterRegistry(),
                                                       gate_probability=1.0), LinearPair())
    return model, obs, GaussianState(0.0, x0, p0), states


def _closed_form_kf(obs, x0, p0):
    xs, ps = [], []
    x, p = x0, p0
    r = np.eye(4) * obs.sigma_rad[0, 0] ** 2
    h = np.zeros((4, 6))
    h[:, :3] = np.vstack(SELECT)
    t_prev = 0.0
    for k, tk in enumerate(obs.t_s):
        f = expm(A * (tk - t_prev))
        x, p = f @ x, f @ p @ f.T
        s = h @ p @ h.T + r
        kg = p @ h.T @ np.linalg.inv(s)
        x = x + kg @ (obs.values_rad[k].reshape(4) - h @ x)
        p = (np.eye(6) - kg @ h) @ p
        xs.append(x)
        ps.append(p)
        t_prev = tk
    return np.array(xs), np.array(ps)


def _closed_form_batch(obs, x0, p0):
    """Weighted least squares for the initial state with the prior, mapped to epochs."""
    h = np.zeros((4, 6))
    h[:, :3] = np.vstack(SELECT)
    info = np.linalg.inv(p0)
    rhs = info @ x0
    w = 1.0 / obs.sigma_rad[0, 0] ** 2
    phis = [expm(A * tk) for tk in obs.t_s]
    for k, f in enumerate(phis):
        hk = h @ f
        info = info + w * hk.T @ hk
        rhs = rhs + w * hk.T @ obs.values_rad[k].reshape(4)
    p_hat = np.linalg.inv(info)
    x_hat = p_hat @ rhs
    return (np.array([f @ x_hat for f in phis]),
            np.array([f @ p_hat @ f.T for f in phis]))


def _oracle_model(obs):
    meas = LinearPair()

    def step(x, dt):
        f = expm(A * dt)
        return f @ x, f

    def measure(x, k):
        return meas.evaluate(x, obs.site_m[k])

    return step, (lambda a, b, dt: np.zeros((6, 6))), measure, meas.residual, meas.variance


def _oracle_pass(obs, init):
    step, noise, measure, residual, variance = _oracle_model(obs)
    return oracles.ekf(step, noise, measure, residual, variance, 0.0, init.x, init.p, obs.t_s,
                       obs.values_rad, obs.sigma_rad, obs.valid, np.array([2, 2]), 1.0)


def test_oracle_ekf_and_ukf_equal_the_kalman_filter(case):
    model, obs, init, _ = case
    x_ref, p_ref = _closed_form_kf(obs, init.x, init.p)
    ref = _oracle_pass(obs, init)
    for res in (ref, run_ukf(model, obs, init)):
        np.testing.assert_allclose(res.x, x_ref, rtol=1e-8, atol=1e-7)
        np.testing.assert_allclose(res.p, p_ref, rtol=1e-7, atol=1e-9)


def test_smoothers_and_batch_equal_weighted_least_squares(case):
    model, obs, init, _ = case
    x_ref, p_ref = _closed_form_batch(obs, init.x, init.p)
    ref = _oracle_pass(obs, init)
    xs, ps = oracles.rts(ref.x, ref.p, ref.x_pred, ref.p_pred, ref.cross)
    kx, kp = rts(ref.p, ref.p_pred, ref.cross, ref.x, ref.x_pred)  # the kernel on any pass
    sm = rts_smooth(run_ukf(model, obs, init))
    for x, p in ((xs, ps), (kx, kp), (sm.x, sm.p)):
        np.testing.assert_allclose(x, x_ref, rtol=1e-8, atol=1e-6)
        np.testing.assert_allclose(p, p_ref, rtol=1e-6, atol=1e-9)
    b = run_batch(model, obs, init)
    assert np.all(b.converged)
    np.testing.assert_allclose(b.x, x_ref, rtol=1e-8, atol=1e-5)
    np.testing.assert_allclose(b.p, p_ref, rtol=1e-5, atol=1e-8)


def test_bound_two_ways_without_process_noise(case):
    """The recursive bound equals the batch Fisher bound at the last epoch, and for a linear
    model the filter covariance is the bound."""
    _, obs, init, states = case
    step, noise, measure, _, variance = _oracle_model(obs)
    dims = np.array([2, 2])
    recursive = oracles.pcrlb(step, noise, measure, variance, 0.0, states, init.p, obs.t_s,
                              obs.sigma_rad, obs.valid, dims)
    batch = oracles.batch_fisher_bound(step, measure, variance, states, init.p, obs.t_s,
                                       obs.sigma_rad, obs.valid, dims)
    np.testing.assert_allclose(recursive[-1], batch[-1], rtol=1e-6)
    np.testing.assert_allclose(_oracle_pass(obs, init).p, recursive, rtol=1e-6, atol=1e-12)
