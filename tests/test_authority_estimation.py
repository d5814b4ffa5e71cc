"""Estimation details against closed forms and definitions, not against kiseki's own outputs.

* The innovation gate: for 2 degrees of freedom the chi-square CDF is ``1 - exp(-x / 2)``,
  so the quantile at probability ``p`` is ``-2 ln(1 - p)`` (18.42 at 0.9999); each
  sensor's NIS is ``y^T S^-1 y`` with the full 2x2 ``S``, cross term included.
* Isotropic noise on the sky: a direction displaced by a Gaussian of ``sigma`` in the
  tangent plane scatters in RA by ``sigma / cos(dec)`` (sampled here, not derived).
* The density walk: 0.02 per sqrt(km) of descent (README, "The estimators"): its variance
  over a descent of ``d`` km is ``0.02^2 d``, independent of the time taken.
* Per-point sigmas from files are arcseconds: 3600 per degree.
"""

import numpy as np
import pytest
from astropy.time import Time

from kiseki.estimation.model import FilterConfig, Model, gated_update
from kiseki.estimation.parameters import ParameterRegistry
from kiseki.frames import EarthRotation
from kiseki.ingest import to_observations as load_measurements
from kiseki.measurements import Measurements, azel_to_radec, radec
from kiseki.observations import AngleSeries
from kiseki.sensors import Sensor
from kiseki.vehicle import Vehicle


def test_gate_threshold_is_the_two_dof_chi_square_quantile():
    """Closed forms: chi-square(2) quantile -2 ln(1 - p); chi-square(1) (a bearing) is the
    square of the normal quantile, erfinv-based: 2 erfinv(p)^2."""
    from scipy.special import erfinv

    for p in (0.99, 0.9999, 0.999999):
        got = FilterConfig(gate_probability=p).gate_threshold(2)
        assert got == pytest.approx(-2.0 * np.log(1.0 - p), rel=1e-12)
        one = FilterConfig(gate_probability=p).gate_threshold(1)
        assert one == pytest.approx(2.0 * erfinv(p) ** 2, rel=1e-10)


def _gate(y, pzz, rdiag, probability=0.9999):
    model = Model(None, FilterConfig(parameters=ParameterRegistry(),
                                     gate_probability=probability))
    n = 3
    x = np.zeros(n)
    pxz = np.zeros((n, y.size))
    valid = np.ones(y.shape[0], bool)
    return gated_update(model, 0.0, x, y, pzz, pxz, rdiag, valid).update


def test_nis_is_the_full_quadratic_form_and_gates_at_the_quantile():
    rng = np.random.default_rng(4)
    a = rng.standard_normal((4, 4))
    pzz = a @ a.T  # correlated, within and between sensors
    rdiag = np.array([[0.3, 0.5], [0.2, 0.4]])
    y = np.array([[1.0, -2.0], [0.5, 1.5]])
    up = _gate(y, pzz, rdiag, probability=1.0)
    for s in range(2):
        block = pzz[2 * s:2 * s + 2, 2 * s:2 * s + 2] + np.diag(rdiag[s])
        expected = y[s] @ np.linalg.solve(block, y[s])
        np.testing.assert_allclose(up.nis_sensor[s], expected, rtol=1e-12)
    # A sensor at NIS 16 passes the 2-dof gate (18.42) and would fail a 1-dof one (15.14);
    # at NIS 19 it is rejected.
    for nis, accepted in ((16.0, True), (19.0, False)):
        yy = np.array([[np.sqrt(nis), 0.0]])
        got = _gate(yy, np.zeros((2, 2)), np.ones((1, 2)))
        assert got.nis_sensor[0] == pytest.approx(nis)
        assert (got.status[0] == 0) == accepted


def test_ra_variance_of_isotropic_noise_on_the_sky():
    rng = np.random.default_rng(11)
    sigma = 1e-3
    for dec_deg in (0.0, 45.0, 70.0):
        ra, dec = 1.0, np.radians(dec_deg)
        u = np.array([np.cos(dec) * np.cos(ra), np.cos(dec) * np.sin(ra), np.sin(dec)])
        e_ra = np.array([-np.sin(ra), np.cos(ra), 0.0])
        e_dec = np.cross(u, e_ra)
        g = sigma * rng.standard_normal((20000, 2))
        moved = u + g[:, :1] * e_ra + g[:, 1:] * e_dec
        ang = radec(moved)
        spread = np.std(ang, axis=0)
        var = Measurements().variance(np.array([[[0.0, dec]]]), np.array([[sigma]]))[0, 0]
        # 20000 samples: the standard deviation is known to 1/sqrt(2 N) = 0.5 %; 3 sigma.
        np.testing.assert_allclose(spread, np.sqrt(var), rtol=0.015)


def test_density_walk_variance_grows_per_km_of_descent():
    """The process noise the filter adds over a step: walk^2 per km the state came down,
    whatever the step's duration (the kernel ``add_noise`` through ``Model``)."""
    reg = ParameterRegistry.of("log_density_scale")
    walk = reg.parameters[0].walk
    assert walk == 0.02  # per sqrt(km), the documented default
    when = Time("2010-06-13T13:50:00", scale="utc")
    model = Model.build(EarthRotation.at(when), Vehicle(16.7, 0.1257, 1.14, 0.0, "c"),
                        FilterConfig(parameters=reg))
    up = np.array([0.0, 0.0, 1.0])
    base = np.r_[6478137.0 * up, 0.0, 0.0, 0.0, 0.0]
    for dt_s, descent_m in ((1.0, 2500.0), (10.0, 2500.0), (0.05, 40.0)):
        lower = base.copy()
        lower[:3] -= descent_m * up
        drop = model.dynamics.height_m(base) - model.dynamics.height_m(lower)
        assert abs(drop - descent_m) < 0.1  # the height change along the pole, to 0.1 m
        q = model.add_process_noise(np.zeros((7, 7)), base, lower, dt_s)
        np.testing.assert_allclose(q[6, 6], walk**2 * drop / 1000.0, rtol=1e-12)
        assert np.count_nonzero(q) == 1


def test_per_point_sigma_is_read_in_arcseconds():
    when = Time("2014-11-25T10:00:00", scale="utc")
    earth = EarthRotation.at(when)
    site = Sensor("CAM", -31.0, 135.0, 100.0, 90.0)
    zenith = azel_to_radec(np.array([0.0]), np.array([np.pi / 2]), np.radians(-31.0),
                           np.radians(135.0), earth, np.array([0.0]))
    ser = AngleSeries("CAM", "RADEC", Time([when]), np.degrees(zenith[:, 0]),
                      np.degrees(zenith[:, 1]), np.array([36.0]), np.array([1]), "x.jsonl")
    obs = load_measurements([ser], (site,), earth)
    np.testing.assert_allclose(obs.sigma_rad[0, 0], np.pi / 180.0 * 36.0 / 3600.0,
                               rtol=1e-15)
