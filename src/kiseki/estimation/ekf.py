"""Extended Kalman filter on [r, v (, parameters)] with angle measurements.

Functional core: :func:`predict` and :func:`update` take immutable states and return new
ones (batched over leading axes: Monte Carlo runs). :func:`run_ekf` folds them over an
:class:`~kiseki.observations.ObservationSet` (see :mod:`kiseki.estimation.sequential`).

Prediction: RK4 of the mean with its transition matrix ``Phi``, ``P = Phi P Phi^T + Q``.
Update: the gated, stacked update of :func:`~kiseki.estimation.model.gated_update` with
``H`` from the measurement model; the covariance in Joseph form, symmetrised.
"""

from __future__ import annotations

import numpy as np

from kiseki.estimation.model import GaussianState, Model, Prediction, Update, gated_update
from kiseki.estimation.sequential import run_filter
from kiseki.observations import ObservationSet
from kiseki.propagate import propagate_stm


def predict(model: Model, state: GaussianState, t_s: float,
            about: np.ndarray | None = None) -> Prediction:
    """Propagate mean and covariance to ``t_s``; add the random-walk process noise.

    ``about`` is the point the dynamics are linearised at (default: the mean itself); the
    iterated smoother passes its previous trajectory: ``x = f(about) + Phi (x - about)``.
    """
    dt = float(t_s - state.t_s)
    if dt == 0.0:
        return Prediction(GaussianState(float(t_s), state.x, state.p), state.p)
    at = state.x if about is None else about
    f, phi = propagate_stm(model.dynamics, at, dt, model.config.max_step_s)
    x = f if about is None else f + (phi @ (state.x - at)[..., None])[..., 0]
    cross = state.p @ np.swapaxes(phi, -1, -2)
    p = model.add_process_noise(phi @ cross, at, f, dt)
    return Prediction(GaussianState(float(t_s), x, p), cross)


def update(model: Model, prediction: Prediction, site_m: np.ndarray, observed: np.ndarray,
           sigma_rad: np.ndarray, valid: np.ndarray, about: np.ndarray | None = None,
           axes: np.ndarray | None = None) -> Update:
    """Measurement update with the sensors' observations at the predicted epoch.

    ``site_m`` ``(S, 3)``, ``observed`` ``(..., S, M)``, ``sigma_rad`` ``(..., S)`` and
    ``valid`` ``(..., S)``; ``axes`` ``(S, 3, 3)`` the sites' local axes where a kind needs
    them. ``about`` is the point the measurement model is linearised at (default: the
    predicted mean): ``h(x) ~ h(about) + H (x - about)``.
    """
    st = prediction.state
    x, p = st.x, st.p
    meas = model.measurement
    pred, jac = meas.evaluate(x if about is None else about, site_m, axes)  # (..., S, M, [n])
    y = np.where(valid[..., None], meas.residual(np.where(valid[..., None], observed, pred),
                                                 pred), 0.0)
    rdiag = meas.variance(pred, sigma_rad)
    s_count, m = pred.shape[-2:]
    n = x.shape[-1]
    h = jac.reshape(jac.shape[:-3] + (m * s_count, n))
    if about is not None:  # the innovation of the mean, through the linearised model
        y = y - np.where(valid[..., None], (jac @ (x - about)[..., None, :, None])[..., 0],
                         0.0)
    if meas.position_only:  # H is zero past the position: a third of the work
        hp = h[..., 0:3] @ p[..., 0:3, :]
        pzz = hp[..., 0:3] @ np.swapaxes(h[..., 0:3], -1, -2)
    else:
        hp = h @ p  # H P, (..., 2S, n)
        pzz = hp @ np.swapaxes(h, -1, -2)
    g = gated_update(model, st.t_s, x, y, pzz, np.swapaxes(hp, -1, -2), rdiag, valid)
    ikh = _eye(n) - g.gain @ (h * g.mask[..., None])
    p_new = ikh @ p @ np.swapaxes(ikh, -1, -2) + (g.gain * g.noise[..., None, :]) @ \
        np.swapaxes(g.gain, -1, -2)
    p_new = 0.5 * (p_new + np.swapaxes(p_new, -1, -2))
    return _with_covariance(g.update, p_new)


def _with_covariance(up: Update, p: np.ndarray) -> Update:
    st = up.state
    return Update(GaussianState(st.t_s, st.x, p), up.innovation, up.innovation_sigma,
                  up.nis_sensor, up.status, up.nis, up.dof)


_EYES: dict[int, np.ndarray] = {}


def _eye(n: int) -> np.ndarray:
    if n not in _EYES:
        _EYES[n] = np.eye(n)
    return _EYES[n]


def run_ekf(model: Model, observations: ObservationSet, initial: GaussianState,
            progress=None):
    """Filter a whole :class:`ObservationSet` from ``initial`` (at or before the first epoch).

    Returns a :class:`~kiseki.estimation.sequential.FilterResult`.
    """
    return run_filter(predict, update, model, observations, initial, progress)
