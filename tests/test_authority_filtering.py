"""The filter's noise and consistency statistics against textbooks and published tables.

* Continuous white acceleration noise of power spectral density ``q`` on a double
  integrator over a step ``T``: ``Q = q [[T^3/3, T^2/2], [T^2/2, T]]`` per axis (Bar-Shalom,
  Li & Kirubarajan 2001, eq. 6.2.2-12); here from Van Loan's matrix exponential (Van Loan
  1978, "Computing integrals involving the matrix exponential", IEEE TAC 23, 395), which
  integrates ``Phi(s) G q G^T Phi(s)^T`` over the step without the closed form, and from the
  semigroup property: two half steps, the first carried through the second's transition,
  are one full step.
* Chi-square quantiles against the published table (Abramowitz & Stegun, table 26.8; NIST
  e-Handbook 1.3.6.7.4): 2 dof at 2.5 % and 97.5 %: 0.0506 and 7.378; 10 dof: 3.247 and
  20.483; 20 dof at 99 %: 37.566.
"""

from types import SimpleNamespace

import numpy as np
import pytest
from astropy.time import Time
from scipy.linalg import expm

from kiseki.estimation.consistency import chi2_quantile, divergence_flags, mean_chi2_band
from kiseki.estimation.model import FilterConfig, Model
from kiseki.estimation.noise import TRUNCATED_VARIANCE_3, _robust_abs
from kiseki.estimation.parameters import ParameterRegistry
from kiseki.frames import EarthRotation
from kiseki.vehicle import Vehicle

#: Power spectral density of the acceleration noise (m^2/s^3), a plausible manoeuvre level.
Q_ACC = 0.7


@pytest.fixture(scope="module")
def model():
    when = Time("2010-06-13T13:50:00", scale="utc")
    return Model.build(EarthRotation.at(when), Vehicle(16.7, 0.1257, 1.14, 0.0, "c"),
                       FilterConfig(parameters=ParameterRegistry(),
                                    acceleration_noise_m2_s3=Q_ACC))


def _q(model, dt):
    x = np.r_[6478137.0, 0.0, 0.0, 0.0, 7000.0, 0.0]
    return model.add_process_noise(np.zeros((6, 6)), x, x, dt)


def _van_loan(q, dt):
    """``Q`` of ``x' = A x + G w``, ``E[w w^T] = q I delta``, for the 3-axis double
    integrator, by Van Loan's method: expm of ``[[-A, G q G^T], [0, A^T]] dt``."""
    a = np.zeros((6, 6))
    a[:3, 3:] = np.eye(3)
    g = np.vstack([np.zeros((3, 3)), np.eye(3)])
    m = np.zeros((12, 12))
    m[:6, :6] = -a
    m[:6, 6:] = g @ (q * np.eye(3)) @ g.T
    m[6:, 6:] = a.T
    e = expm(m * dt)
    phi = e[6:, 6:].T
    return phi @ e[:6, 6:], phi


@pytest.mark.parametrize("dt", [0.05, 1.0, 7.5])
def test_acceleration_noise_is_van_loans_integral(model, dt):
    want, _ = _van_loan(Q_ACC, dt)
    # expm of a nilpotent block matrix is exact to rounding.
    np.testing.assert_allclose(_q(model, dt), want, rtol=1e-12, atol=1e-15)


def test_two_half_steps_of_acceleration_noise_are_one_full_step(model):
    dt = 4.0
    half = _q(model, dt / 2)
    _, phi_half = _van_loan(Q_ACC, dt / 2)
    two = phi_half @ half @ phi_half.T + half
    np.testing.assert_allclose(two, _q(model, dt), rtol=1e-12)


def test_chi_square_band_is_two_sided_at_the_published_quantiles():
    lo, hi = mean_chi2_band(2, 1, 0.95)
    # Table values are given to 4 significant digits.
    assert lo == pytest.approx(0.0506, abs=5e-5) and hi == pytest.approx(7.378, abs=5e-4)
    lo, hi = mean_chi2_band(2, 5, 0.95)  # the mean of 5: chi-square(10) / 5
    assert lo == pytest.approx(3.247 / 5, abs=1e-4) and hi == pytest.approx(20.483 / 5,
                                                                           abs=1e-4)
    assert chi2_quantile(0.99, 20) == pytest.approx(37.566, abs=5e-4)


def _result(nis, dof):
    return SimpleNamespace(nis=np.asarray(nis, float), dof=np.asarray(dof, int))


def test_divergence_flag_at_the_windowed_chi_square_quantile():
    """Ten epochs of 2 dof each sum to 20 dof: the 99 % quantile is 37.566 (table)."""
    k = 15
    dof = np.full(k, 2)
    below = divergence_flags(_result(np.full(k, 3.7), dof), window=10, probability=0.99)
    above = divergence_flags(_result(np.full(k, 3.8), dof), window=10, probability=0.99)
    assert not below.any()  # 37.0 < 37.566
    assert not above[:9].any() and above[9:].all()  # 38.0 > 37.566 once 10 epochs are in
    # An epoch without measurements (dof 0) adds nothing, whatever its NIS field holds.
    nis = np.full(k, 3.7)
    dof_gap = dof.copy()
    nis[12], dof_gap[12] = 1e6, 0
    gap = divergence_flags(_result(nis, dof_gap), window=10, probability=0.99)
    assert not gap.any()


def test_robust_sigma_constants_and_a_normal_sample_with_wild_points():
    """1.4826 is 1 / Phi^-1(3/4) (the MAD of a unit normal); 0.97333 the variance of a unit
    normal truncated at +-3 (scipy's truncnorm); a normal sample of known sigma with 1 % of
    points 50 sigma off gives that sigma back."""
    from scipy.special import ndtri
    from scipy.stats import truncnorm

    assert 1.4826 == pytest.approx(1.0 / ndtri(0.75), rel=5e-5)
    assert TRUNCATED_VARIANCE_3 == pytest.approx(truncnorm(-3, 3).var(), abs=1e-5)  # 5 digits
    rng = np.random.default_rng(24)
    sigma = 2.5e-4
    x = sigma * rng.standard_normal(400_000)
    x[::100] = 50 * sigma * rng.choice([-1.0, 1.0], x[::100].size)
    # 396,000 good values: their RMS is known to 1/sqrt(2 N) = 0.11 %; the wild points
    # widen the MAD's cut a little (0.1 %): 0.5 % holds both (a truncation left
    # uncorrected is 1.3 % low).
    assert _robust_abs(x) == pytest.approx(sigma, rel=0.005)
