"""Running a sequential estimator over an ObservationSet, and what it keeps.

:func:`run_filter` folds any ``predict``/``update`` pair (the EKF's, the UKF's) over the
epochs and keeps every predicted and filtered moment and the cross covariances a smoother
needs, in a :class:`FilterResult` with arrays ``(..., K, ...)`` (batch first).

A step that fails numerically (an overflow in the dynamics, an innovation covariance that
cannot be inverted) raises :class:`~kiseki.errors.NumericalError` naming the epoch and the
sensors. The kept covariances are held to the conditioning floor of
:mod:`kiseki.estimation.health` after the pass, where (and only where) they are singular to
working precision (``docs/numerics.md``); the steps themselves are not changed.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass

import numpy as np

from kiseki.errors import NumericalError
from kiseki.estimation.health import hold_to_floor, located
from kiseki.estimation.model import GATED, GaussianState, Model
from kiseki.observations import ObservationSet


@dataclass(frozen=True)
class FilterResult:
    """Every epoch of a sequential pass; arrays are ``(..., K, ...)`` (batch first).

    ``x_pred``/``p_pred`` are the predicted moments at each epoch, ``cross`` the covariance
    of the previous posterior with the prediction (the three ``None`` in a pass kept for its
    filtered moments alone: :meth:`filtered_only`), ``x``/``p`` the filtered moments.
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

    def filtered_only(self) -> FilterResult:
        """This pass without its predicted moments and cross covariances: what is kept of a
        pass once a smoother has used it (two thirds of a long arc's memory)."""
        return dataclasses.replace(self, x_pred=None, p_pred=None, cross=None)

    def rejected_counts(self) -> np.ndarray:
        """Gated measurements per sensor, summed over epochs: ``(..., S)``."""
        return np.count_nonzero(self.status == GATED, axis=-2)


def filter_step(predict, update, model: Model, state: GaussianState, t_s: float,
                site_m: np.ndarray, values: np.ndarray, sigma: np.ndarray, valid: np.ndarray,
                axes: np.ndarray | None = None):
    """One epoch of a sequential filter: predict to ``t_s``, update with the sensors'
    values there. Returns ``(prediction, update)``. :func:`run_filter` and the streaming
    :class:`~kiseki.estimation.tracker.Tracker` both step with this.

    Raises :class:`~kiseki.errors.NumericalError` (epoch ``t_s``, the sensor columns with a
    value here) instead of an overflow or a singular matrix; the caller names them."""
    try:
        pr = predict(model, state, float(t_s))
    except _FAILURES as exc:
        raise step_error("the prediction to this epoch failed", exc, t_s, valid, model,
                          state.x) from None
    try:
        return pr, update(model, pr, site_m, values, sigma, valid, axes=axes)
    except _FAILURES as exc:
        raise step_error("the measurement update failed", exc, t_s, valid, model,
                          pr.state.x) from None


#: What a filter step raises when its numbers leave float64's range or a matrix is singular.
_FAILURES = (OverflowError, ZeroDivisionError, FloatingPointError, np.linalg.LinAlgError)


def step_error(what: str, exc: Exception, t_s: float, valid: np.ndarray, model: Model,
                x: np.ndarray) -> NumericalError:
    """The located error of a failed step: the sensor columns with a value here (in any
    run), and the height of the state ``x`` ``(..., n)`` the step started from."""
    seen = np.any(np.reshape(valid, (-1, np.shape(valid)[-1])), axis=0)
    if isinstance(exc, np.linalg.LinAlgError):
        cause = ("a covariance is singular (measurements exactly redundant, or their sigmas "
                 "negligible beside the state's uncertainty)")
    else:
        cause = "the state left the physical range (the filter diverged)"
    with np.errstate(all="ignore"):
        height_m = np.asarray(model.dynamics.height_m(x), dtype=float)
    if np.all(np.isfinite(height_m)):
        low = float(np.min(height_m))
        cause += (f"; the state was {-low / 1e3:.4g} km below the ground" if low < 0.0 else
                  f"; the state was at a height of {low / 1e3:.4g} km")
    else:
        cause += "; the state was not finite"
    return NumericalError(f"{what} ({exc}): {cause}; check the initial state and its "
                          "covariance, the sensor sigmas and positions, and the gate",
                          t_s=float(t_s), sensors=tuple(int(j) for j in np.nonzero(seen)[0]))


def _held(out: dict) -> dict:
    """The kept covariances held to the conditioning floor where they are below it."""
    out["p"] = hold_to_floor(out["p"])
    out["p_pred"] = hold_to_floor(out["p_pred"])
    return out


#: FilterResult arrays kept per epoch, with the Prediction/Update attribute they come from.
_KEPT = (("x_pred", lambda pr, up: pr.state.x), ("p_pred", lambda pr, up: pr.state.p),
         ("cross", lambda pr, up: pr.cross), ("x", lambda pr, up: up.state.x),
         ("p", lambda pr, up: up.state.p), ("innovation", lambda pr, up: up.innovation),
         ("innovation_sigma", lambda pr, up: up.innovation_sigma),
         ("nis_sensor", lambda pr, up: up.nis_sensor), ("status", lambda pr, up: up.status),
         ("nis", lambda pr, up: up.nis), ("dof", lambda pr, up: up.dof))


def result_arrays(batch: tuple, k_count: int, n: int, s_count: int, m: int) -> dict:
    """Empty per-epoch arrays of a :class:`FilterResult`, ``batch + (K,) + ...``, in the
    order of ``_KEPT`` (the compiled arc kernel writes them in this order too)."""
    shapes = {"x_pred": (n,), "p_pred": (n, n), "cross": (n, n), "x": (n,), "p": (n, n),
              "innovation": (s_count, m), "innovation_sigma": (s_count, m),
              "nis_sensor": (s_count,), "status": (s_count,), "nis": (), "dof": ()}
    types = {"status": np.int8, "dof": np.int64}
    return {name: np.empty(batch + (k_count,) + shapes[name], dtype=types.get(name, float))
            for name, _ in _KEPT}


def keep_step(out: dict, index: tuple, prediction, update) -> None:
    """Store one epoch's ``(prediction, update)`` at ``index`` (batch index + epoch)."""
    for name, get in _KEPT:
        out[name][index] = get(prediction, update)


def result_from_steps(t_s, steps, seconds: float = 0.0) -> FilterResult:
    """A :class:`FilterResult` from ``(prediction, update)`` pairs, one per epoch
    (single run: no batch axis)."""
    out = {name: np.stack([np.asarray(get(pr, up)) for pr, up in steps], axis=0)
           for name, get in _KEPT}
    return FilterResult(t_s=np.asarray(t_s, dtype=float), seconds=seconds, **_held(out))


def run_filter(predict, update, model: Model, observations: ObservationSet,
               initial: GaussianState, progress=None) -> FilterResult:
    """Fold ``predict(model, state, t)`` and ``update(model, prediction, site, z, sigma,
    valid[, axes=...])`` over every epoch (:func:`filter_step`). ``progress`` is an
    optional callable ``(k, K)``.

    ``model`` is told the observations' sensor columns (their kinds) first."""
    t0 = time.perf_counter()
    obs = observations
    model = model.for_observations(obs)
    k_count = obs.t_s.size
    batch = initial.x.shape[:-1]
    n = initial.x.shape[-1]
    out = result_arrays(batch, k_count, n, len(obs.sensors), obs.values_rad.shape[-1])
    every = (slice(None),) * len(batch)
    values_b = np.broadcast_to(obs.values_rad, batch + obs.values_rad.shape[-3:])
    sigma_b = np.broadcast_to(obs.sigma_rad, batch + obs.sigma_rad.shape[-2:])
    valid_b = np.broadcast_to(obs.valid, batch + obs.valid.shape[-2:])
    state = initial
    for k in range(k_count):
        try:
            pr, up = filter_step(predict, update, model, state, float(obs.t_s[k]),
                                 obs.site_m[k], values_b[..., k, :, :], sigma_b[..., k, :],
                                 valid_b[..., k, :],
                                 None if obs.site_axes is None else obs.site_axes[k])
        except NumericalError as exc:
            raise located(exc, obs.earth.time_frame, [s.id for s in obs.sensors]) from None
        state = up.state
        keep_step(out, every + (k,), pr, up)
        if progress is not None:
            progress(k + 1, k_count)
    return FilterResult(t_s=np.asarray(obs.t_s, dtype=float), seconds=time.perf_counter() - t0,
                        **_held(out))
