"""Running a sequential estimator over an ObservationSet, and what it keeps.

:func:`run_filter` folds any ``predict``/``update`` pair (the EKF's, the UKF's) over the
epochs and keeps every predicted and filtered moment and the cross covariances a smoother
needs, in a :class:`FilterResult` with arrays ``(..., K, ...)`` (batch first).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from kiseki.estimation.model import GATED, GaussianState, Model
from kiseki.observations import ObservationSet


@dataclass(frozen=True)
class FilterResult:
    """Every epoch of a sequential pass; arrays are ``(..., K, ...)`` (batch first).

    ``x_pred``/``p_pred`` are the predicted moments at each epoch, ``cross`` the covariance
    of the previous posterior with the prediction, ``x``/``p`` the filtered moments.
    ``status``, ``innovation``, ``innovation_sigma`` and ``nis_sensor`` are per sensor;
    ``nis`` and ``dof`` per epoch; ``seconds`` the wall time of the pass.
    """

    t_s: np.ndarray
    x_pred: np.ndarray
    p_pred: np.ndarray
    cross: np.ndarray
    x: np.ndarray
    p: np.ndarray
    innovation: np.ndarray
    innovation_sigma: np.ndarray
    nis_sensor: np.ndarray
    status: np.ndarray
    nis: np.ndarray
    dof: np.ndarray
    seconds: float = 0.0

    def rejected_counts(self) -> np.ndarray:
        """Gated measurements per sensor, summed over epochs: ``(..., S)``."""
        return np.count_nonzero(self.status == GATED, axis=-2)


def run_filter(predict, update, model: Model, observations: ObservationSet,
               initial: GaussianState, progress=None) -> FilterResult:
    """Fold ``predict(model, state, t)`` and ``update(model, prediction, site, z, sigma,
    valid)`` over every epoch. ``progress`` is an optional callable ``(k, K)``."""
    import time

    t0 = time.perf_counter()
    obs = observations
    k_count = obs.t_s.size
    batch = initial.x.shape[:-1]
    n = initial.x.shape[-1]
    s_count = len(obs.sensors)
    out = {
        "x_pred": np.empty(batch + (k_count, n)),
        "p_pred": np.empty(batch + (k_count, n, n)),
        "cross": np.empty(batch + (k_count, n, n)),
        "x": np.empty(batch + (k_count, n)),
        "p": np.empty(batch + (k_count, n, n)),
        "innovation": np.empty(batch + (k_count, s_count, 2)),
        "innovation_sigma": np.empty(batch + (k_count, s_count, 2)),
        "nis_sensor": np.empty(batch + (k_count, s_count)),
        "status": np.empty(batch + (k_count, s_count), dtype=np.int8),
        "nis": np.empty(batch + (k_count,)),
        "dof": np.empty(batch + (k_count,), dtype=int),
    }
    radec_b = np.broadcast_to(obs.radec_rad, batch + obs.radec_rad.shape[-3:])
    sigma_b = np.broadcast_to(obs.sigma_rad, batch + obs.sigma_rad.shape[-2:])
    valid_b = np.broadcast_to(obs.valid, batch + obs.valid.shape[-2:])
    state = initial
    for k in range(k_count):
        pr = predict(model, state, float(obs.t_s[k]))
        up = update(model, pr, obs.site_m[k], radec_b[..., k, :, :], sigma_b[..., k, :],
                    valid_b[..., k, :])
        state = up.state
        out["x_pred"][..., k, :] = pr.state.x
        out["p_pred"][..., k, :, :] = pr.state.p
        out["cross"][..., k, :, :] = pr.cross
        out["x"][..., k, :] = state.x
        out["p"][..., k, :, :] = state.p
        out["innovation"][..., k, :, :] = up.innovation
        out["innovation_sigma"][..., k, :, :] = up.innovation_sigma
        out["nis_sensor"][..., k, :] = up.nis_sensor
        out["status"][..., k, :] = up.status
        out["nis"][..., k] = up.nis
        out["dof"][..., k] = up.dof
        if progress is not None:
            progress(k + 1, k_count)
    return FilterResult(t_s=np.asarray(obs.t_s, dtype=float), seconds=time.perf_counter() - t0,
                        **out)
