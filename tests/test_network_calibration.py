"""A camera without per-point errors carries its calibration too (issue 21): a pointing
bias whose prior is its network's published (or kiseki's stated default) accuracy, never a
number from the fit; and a sensors file's sigma that the camera's own residuals contradict
is replaced by the residual sigma (the CMN event's KOP at a given 60" or 120")."""

from dataclasses import replace
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from kiseki.estimation import noise, systematic
from kiseki.estimation.systematic import (
    DEFAULT_ACCURACY,
    NETWORK_ACCURACY,
    PRIOR_FRACTION,
    network_accuracy,
    pointing_columns,
    pointing_priors,
)
from kiseki.ingest import ingest
from kiseki.io.formats import read_measurement_files
from kiseki.measurements import ARCSEC_PER_RAD

HERE = Path(__file__).parent
SIMULATED = sorted((HERE / "data" / "simulated-5-network").glob("*.ecsv"))
CMN = sorted((HERE / "data" / "cmn-2017030506").glob("M_*.txt"))

# The simulated files carry their faults: a duplicated row, a stuck frame grabber.
pytestmark = [pytest.mark.filterwarnings("ignore:.*duplicated epochs"),
              pytest.mark.filterwarnings("ignore:.*stale frame")]


@pytest.fixture(scope="module")
def five():
    series = read_measurement_files(SIMULATED)
    obs, _, used = ingest(series, ())
    return obs, used


def test_the_network_is_the_one_the_file_names(five):
    obs, used = five
    named = {a.sensor_id: network_accuracy([a])[0] for a in used}
    # The simulated files' GFE origin: "<software> (simulated by kiseki)".
    assert named == {"UKF_MUC01": "UFO", "DE000A": "RMS", "FRST01": "FRIPON",
                     "AMS77": "ALLSKY7", "CAMS0451": "CAMS"}
    assert network_accuracy([replace(used[0], metadata=None)]) == (None, DEFAULT_ACCURACY)
    fripon = NETWORK_ACCURACY["FRIPON"]
    assert fripon.arcsec == 60.0 and "Jeanne et al. 2019" in fripon.source
    cmn = read_measurement_files(CMN[:1])
    assert network_accuracy(cmn)[0] == "CMN"


def test_auto_gives_cameras_without_errors_a_bias_and_a_sensors_file_none(five):
    """A network's camera keeps its calibration whoever states its white sigma; a camera
    whose file names no network and whose sigma a sensors file gives (a campaign's own
    instrument) carries a bias only when asked."""
    obs, used = five
    ids = [s.id for s in obs.sensors]
    unknown = noise.unknown_noise_columns(obs, used)
    assert sorted(ids[j] for j in unknown) == ["AMS77", "CAMS0451", "UKF_MUC01"]
    auto = pointing_columns(obs, used, unknown, "auto")
    assert sorted(ids[j] for j in auto) == sorted(ids)  # errors in the file, or none
    assert pointing_columns(obs, used, unknown, False) == []
    # Given by a sensors file (not unknown, no errors in the file), its file naming its
    # network: still carried.
    given = [j for j in unknown if ids[j] != "AMS77"]
    assert network_accuracy([a for a in used if a.sensor_id == "AMS77"])[0] is not None
    assert ids.index("AMS77") in pointing_columns(obs, used, given, "auto")
    # The same camera with no network named: a bias only when asked.
    unnamed = [replace(a, metadata={k: v for k, v in (a.metadata or {}).items()
                                    if k not in ("network", "origin")})
               if a.sensor_id == "AMS77" else a for a in used]
    assert ids.index("AMS77") not in pointing_columns(obs, unnamed, given, "auto")
    assert ids.index("AMS77") in pointing_columns(obs, unnamed, given, True)


def test_the_prior_is_the_network_accuracy_whatever_the_sigma(five):
    """Not fit-dependent: the residual sigma the noise estimate finds (here multiplied by
    ten) changes nothing of the prior of a camera whose prior is its network's."""
    obs, used = five
    j = [s.id for s in obs.sensors].index("AMS77")
    acc = {"AMS77": 60.0 / ARCSEC_PER_RAD}
    sigma, walk = pointing_priors(obs, [j], acc)
    wider = noise.with_sigma(obs, [j], obs.sigma_rad[0] * 10.0)
    assert pointing_priors(wider, [j], acc) == (sigma, walk)
    assert sigma["AMS77"] * ARCSEC_PER_RAD == pytest.approx(60.0 * PRIOR_FRACTION, rel=1e-12)
    span = np.ptp(obs.t_s[obs.valid[:, j]])
    # The walk adds the prior's variance again over the camera's span.
    assert walk["AMS77"] ** 2 * span == pytest.approx(sigma["AMS77"] ** 2, rel=1e-12)
    # Without a network accuracy the prior follows the camera's per-point sigma (file).
    assert pointing_priors(wider, [j])[0]["AMS77"] == pytest.approx(
        10.0 * float(np.median(obs.sigma_rad[obs.valid[:, j], j])) * PRIOR_FRACTION)


def _fake_estimate(obs, found_arcsec, monkeypatch):
    monkeypatch.setattr(noise, "residual_sigma_rad",
                        lambda est: np.asarray(found_arcsec, dtype=float) / ARCSEC_PER_RAD)
    return SimpleNamespace(observations=obs)


def test_a_given_sigma_the_residuals_contradict(five, monkeypatch):
    obs, _ = five
    given = np.array([float(np.median(obs.sigma_rad[obs.valid[:, j], j]))
                      for j in range(len(obs.sensors))]) * ARCSEC_PER_RAD
    factor = noise.CONTRADICTED_FACTOR
    # Inside the factor either way: kept. Beyond it (the CMN KOP: 841" against 60"): not.
    found = given * np.array([1.0, 0.99 * factor, 1.01 * factor, 1.01 / factor, 0.99 / factor])
    bad, back = noise.contradicted_columns(_fake_estimate(obs, found, monkeypatch),
                                           range(5))
    assert bad == [2, 4] and np.allclose(back, found)
    # Too few points to contradict anything.
    few = replace(obs, valid=obs.valid & (np.cumsum(obs.valid, axis=0)
                                          <= noise.MIN_CONTRADICTING_POINTS - 1))
    assert noise.contradicted_columns(_fake_estimate(few, found, monkeypatch),
                                      range(5))[0] == []


def test_every_network_figure_has_a_source():
    for name, acc in NETWORK_ACCURACY.items():
        assert acc.arcsec > 0 and acc.source, name
    assert systematic.DEFAULT_ACCURACY_ARCSEC == DEFAULT_ACCURACY.arcsec


def _posterior(rng, scale2, prior_var, r):
    """A bias drawn from N(0, scale2 * prior_var I), measured with covariance ``r``, and its
    posterior (mean, covariance) under the prior N(0, prior_var I)."""
    b = rng.normal(0.0, np.sqrt(scale2 * prior_var), 2)
    y = rng.multivariate_normal(b, r)
    p = np.linalg.inv(np.eye(2) / prior_var + np.linalg.inv(r))
    return p @ np.linalg.solve(r, y), p


def test_the_datas_scale_is_the_marginal_likelihoods_maximum():
    """Against scipy's multivariate normal: the data's own estimate of the bias (its
    information ``J = P^-1 - I / prior``, estimate ``J^-1 P^-1 b``) has the covariance
    ``q g I + J^-1``; the scale returned is where that density peaks on a fine grid
    (0.2 % steps: within 0.5 %) and the likelihood ratio is the density's (to 1e-6)."""
    from scipy.stats import multivariate_normal

    rng = np.random.default_rng(3)
    q0, prior_var = 1.0, 1.3  # the prior at the point has walked 30 % past the start's
    b, p = _posterior(rng, 30.0, prior_var, np.array([[0.4, 0.1], [0.1, 2.0]]))
    q, lr = systematic.prior_scale(b, p, q0, prior_var, q_max=1e6)
    j = np.linalg.inv(p) - np.eye(2) / prior_var
    z = np.linalg.solve(j, np.linalg.inv(p) @ b)

    def log_density(qq):
        return multivariate_normal.logpdf(z, np.zeros(2), qq * prior_var / q0 * np.eye(2)
                                          + np.linalg.inv(j))

    grid = np.exp(np.linspace(0.0, 8.0, 4001))
    peak = grid[np.argmax([log_density(g) for g in grid])]
    assert q == pytest.approx(peak, rel=0.005)
    assert lr == pytest.approx(2.0 * (log_density(q) - log_density(q0)), abs=1e-6)


def test_a_right_prior_is_rarely_called_contradicted_and_a_wrong_one_is_seen():
    """Biases drawn from the prior itself: the likelihood ratio passes the chi-square(1)
    99 % line in 0.1-0.4 % of 4000 draws (measured, three noise shapes; the bound q >= q0
    halves chi-square's 1 %), asserted under 1 %; drawn ten times wider on the sky (100 in
    variance), the scale is raised in most draws (measured 72-92 % of 400: one sample of
    the bias, so a draw that happens to lie near zero in the directions measured is not
    seen; asserted over 60 %). A direction the data hardly fix says nothing: (q0, 0)."""
    rng = np.random.default_rng(1)
    q0, prior_var = 1.0, 1.3
    for r in (np.diag([0.3, 5.0]), np.diag([0.5, 0.5]), np.array([[0.4, 0.1], [0.1, 50.0]])):
        lr = [systematic.prior_scale(*_posterior(rng, 1.0, prior_var, r), q0, prior_var,
                                     q_max=1e6)[1] for _ in range(4000)]
        assert np.mean(np.array(lr) > systematic.CONTRADICTED_LR) < 0.01
        wide = [systematic.prior_scale(*_posterior(rng, 100.0, prior_var, r), q0, prior_var,
                                       q_max=1e6)[1] for _ in range(400)]
        assert np.mean(np.array(wide) > systematic.CONTRADICTED_LR) > 0.6
    b, p = _posterior(rng, 100.0, prior_var, np.diag([1e3, 1e3]))  # information 0.0013
    assert systematic.prior_scale(b, p, q0, prior_var, q_max=1e6) == (q0, 0.0)


def test_a_camera_far_off_in_a_direction_its_data_fix_to_a_quarter_is_seen():
    """Issue 20's hard event, seed 4: CAMS (no per-point errors, its network's 60" prior,
    0.2 deg = 720" off in truth, alone on the first points). Its smoothed bias at its first
    kept point and covariance, as the solve left them: the data fix one direction to 0.29
    of the prior's information and the other to 1.30. Counting directions down to 0.2 of it
    (MIN_INFORMATION), its data say 669" on the sky, likelihood ratio 49 (the 99 % line
    6.63): it is solved again at that size. At 0.5 the direction that shows the error was
    left out (ratio 0.009) and its speed at the first point was 7.7 sigma off."""
    b = np.array([-0.00013675596147777, 0.0007501109184318])
    p = np.array([[2.0528264507821456e-08, -5.1501417387882413e-09],
                  [-5.1501417387882413e-09, 3.0575208085415181e-08]])
    s0, prior_var = 0.00020568902491473914, 4.230797497037618e-08
    q, lr = systematic.prior_scale(b, p, s0**2, prior_var)
    assert lr > systematic.CONTRADICTED_LR
    on_sky = np.sqrt(q) / PRIOR_FRACTION * ARCSEC_PER_RAD
    assert 500.0 < on_sky < 900.0  # measured 669" (truth 720"): one draw of the bias
