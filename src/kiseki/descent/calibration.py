"""Calibration of the predicted ellipses: simulated truths flown under the same model.

Each run draws a truth (start parameters, body parameters and a wind error from their
priors), flies it to the ground, and makes an estimate of the start whose error is a draw
from the start covariance (so the truth is distributed about the estimate as the covariance
says). The prediction from that estimate is then scored by the truth's Mahalanobis distance
in the predicted east-north covariance: a calibrated predictor puts 39.3 % of runs inside
1 sigma, 86.5 % inside 2 and 98.9 % inside 3 (chi-square, 2 degrees of freedom).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from kiseki.descent.flight import fly
from kiseki.descent.predict import _draw, _flight, _setup, predict_landing
from kiseki.descent.profile import Profile
from kiseki.frames import itrs_to_geodetic

#: Fraction of a 2-D Gaussian within k sigma: 1 - exp(-k^2 / 2).
GAUSSIAN_FRACTIONS = {k: 1.0 - np.exp(-0.5 * k * k) for k in (1, 2, 3)}


@dataclass(frozen=True)
class Calibration:
    """``mahalanobis (runs,)`` of each truth in its prediction, ``fractions`` {k: inside k
    sigma}, and ``miss_m (runs,)``, the distance from the predicted point."""

    mahalanobis: np.ndarray
    fractions: dict
    miss_m: np.ndarray


def calibrate(start, body, profile: Profile | None = None, *, runs: int = 20,
              samples: int = 200, method: str = "monte_carlo", seed: int = 0,
              ground_height_m: float = 0.0) -> Calibration:
    """Score ``runs`` predictions against their simulated truths (see the module text)."""
    profile = Profile.standard() if profile is None else profile
    rng = np.random.default_rng([seed, 1])
    setup = _setup(start, body, profile)
    theta, _ = _draw(setup, "monte_carlo", runs, [seed, 2])
    truth = theta[1:]
    x0, fp = _flight(setup, start, body, truth)
    land = fly(x0, fp, setup.profile, body.drag, ground_height_m=ground_height_m)
    lat, lon, _ = itrs_to_geodetic(land.r_itrs_m)
    w, v = np.linalg.eigh(start.covariance)
    s = v * np.sqrt(np.clip(w, 0.0, None))
    estimates = [replace(start, mean=truth[r, :6] + s @ rng.standard_normal(6))
                 for r in range(runs)]
    return _score(estimates, lat, lon, body, profile, samples, method, seed, ground_height_m)


def calibrate_against_truths(truth_itrs: np.ndarray, estimates, body,
                             profile: Profile | None = None, *, samples: int = 200,
                             method: str = "unscented", seed: int = 0,
                             ground_height_m: float = 0.0) -> Calibration:
    """Score predictions from given estimates against given true start states.

    ``truth_itrs (R, 6)``: each run's true ITRS state (m, m/s) at its estimate's epoch (a
    simulated trajectory where it passes the start height); ``estimates``: ``R``
    :class:`~kiseki.descent.start.CartesianStart` (a filter's state and covariance there).
    Each truth flies to the ground with its own body parameters and wind error, drawn from
    the same priors the prediction samples (one batch); each prediction is then scored by
    its truth's Mahalanobis distance, as in :func:`calibrate`.
    """
    truth = np.asarray(truth_itrs, dtype=float)
    runs = truth.shape[0]
    profile = Profile.standard() if profile is None else profile
    setup = _setup(estimates[0], body, profile)
    theta, _ = _draw(setup, "monte_carlo", runs, [seed, 2])
    theta = theta[1:].copy()
    theta[:, :6] = truth
    x0, fp = _flight(setup, estimates[0], body, theta)
    land = fly(x0, fp, setup.profile, body.drag, ground_height_m=ground_height_m)
    lat, lon, _ = itrs_to_geodetic(land.r_itrs_m)
    return _score(estimates, lat, lon, body, profile, samples, method, seed, ground_height_m)


def _score(estimates, lat, lon, body, profile, samples, method, seed, ground_height_m
           ) -> Calibration:
    """Each run's prediction (one batch of samples each) scored by its truth's landing
    point ``lat``/``lon`` (rad): Mahalanobis distance and miss (m)."""
    runs = len(estimates)
    maha, miss = np.empty(runs), np.empty(runs)
    for r, est in enumerate(estimates):
        p = predict_landing(est, body, profile, samples=samples, method=method,
                            seed=[seed, 3, r], ground_height_m=ground_height_m,
                            fall_line_masses_kg=np.array([getattr(body, "mass_kg", 1.0)]),
                            grid_cells=3)
        la, lo = np.degrees(lat[r]), np.degrees(lon[r])
        maha[r] = p.mahalanobis(la, lo)
        miss[r] = np.linalg.norm(p.to_en_m(la, lo) - p.mean_en_m)
    return Calibration(maha, {k: float(np.mean(maha <= k)) for k in (1, 2, 3)}, miss)
