"""Extended Kalman filter on [r, v (, parameters)] with angle measurements.

Functional core: :func:`predict` and :func:`update` take immutable states and return new
ones (batched over leading axes: Monte Carlo runs). :func:`run_ekf` folds them over an
:class:`~kiseki.observations.ObservationSet` (see :mod:`kiseki.estimation.sequential`).

Prediction: RK4 of the mean with its transition matrix ``Phi``, ``P = Phi P Phi^T + Q``.
Update: the gated, stacked update of :func:`~kiseki.estimation.model.gated_update` with
``H`` from the measurement model; the covariance in Joseph form, symmetrised.

A single run's steps and whole passes go through the compiled kernels of
:mod:`kiseki.estimation.compiled` where they apply (same numbers to rounding); the code
here is the reference path, used for batches of states and wherever the kernels do not.
"""

from __future__ import annotations

import time

import numpy as np

from kiseki.errors import NumericalError
from kiseki.estimation import compiled
from kiseki.estimation.health import located
from kiseki.estimation.model import GaussianState, Model, Prediction, Update, gated_update
from kiseki.estimation.sequential import (
    FilterResult,
    _held,
    filter_step,
    keep_step,
    result_arrays,
    run_filter,
)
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
    kern = compiled.kernel_for(model, None) if np.ndim(state.x) == 1 else None
    if kern is not None:
        x0 = compiled.arg(state.x)
        has = about is not None
        x, p, cross, ok = compiled._predict(
            x0, compiled.arg(state.p), dt, compiled.arg(about) if has else x0, has, kern.dyn_f,
            kern.dyn_i, kern.atmosphere, kern.walk_per_s, kern.walk_per_km)
        if ok:
            return Prediction(GaussianState(float(t_s), x, p), cross)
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
    kern = compiled.kernel_for(model, np.shape(site_m)[0]) if np.ndim(x) == 1 else None
    if kern is not None:
        up = _update_compiled(kern, st, site_m, observed, sigma_rad, valid, about, axes)
        if up is not None:
            return up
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


def _update_compiled(kern, st: GaussianState, site_m, observed, sigma_rad, valid, about,
                     axes) -> Update | None:
    """The compiled update of one state, or ``None`` where the pure path must run it."""
    x = compiled.arg(st.x)
    s_count = np.shape(site_m)[0]
    has = about is not None
    ax = np.zeros((s_count, 3, 3)) if axes is None else compiled.arg(axes)
    arg = compiled.arg
    xn, pn, inn, sig, nis_s, status, nis, dof, ok = compiled._update(
        x, arg(st.p), arg(site_m), arg(observed), arg(sigma_rad), arg(valid, bool), ax,
        arg(about) if has else x, has, kern.kind, kern.dims, kern.clock, kern.gate)
    if not ok:
        return None
    return Update(GaussianState(st.t_s, xn, pn), inn, sig, nis_s, status, np.float64(nis),
                  np.int64(dof))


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
            progress=None, about: tuple[np.ndarray, np.ndarray] | None = None
            ) -> FilterResult:
    """Filter a whole :class:`ObservationSet` from ``initial`` (at or before the first epoch).

    ``about`` ``(x_before, trajectory)``: linearise the dynamics and the measurements about
    this trajectory ``(..., K, n)`` (and ``x_before`` ``(..., n)`` for the step from the
    initial epoch) instead of the running estimate: the iterated smoother's passes.

    Returns a :class:`~kiseki.estimation.sequential.FilterResult`. Each run goes through the
    compiled arc kernel where it applies, else through
    :func:`~kiseki.estimation.sequential.run_filter` with :func:`predict` and :func:`update`.
    """
    obs = observations
    model = model.for_observations(obs)
    kern = compiled.kernel_for(model, len(obs.sensors))
    if kern is not None:
        return _run_compiled(kern, model, obs, initial, progress, about)
    if about is None:
        return run_filter(predict, update, model, obs, initial, progress)
    pred, upd = _linearised_about(initial, obs, about)
    return run_filter(pred, upd, model, obs, initial, progress)


def _linearised_about(initial: GaussianState, obs: ObservationSet, about):
    """``predict``/``update`` linearised about a trajectory, looked up by epoch."""
    before, trajectory = about
    ref = {float(t): trajectory[..., k, :] for k, t in enumerate(obs.t_s)}
    ref.setdefault(float(initial.t_s), before)

    def pred(m, state, t_s):
        return predict(m, state, t_s, about=ref.get(float(state.t_s)))

    def upd(m, pr, site, z, sigma, valid, axes=None):
        return update(m, pr, site, z, sigma, valid, about=ref[float(pr.state.t_s)], axes=axes)

    return pred, upd


def _run_compiled(kern, model: Model, obs: ObservationSet, initial: GaussianState, progress,
                  about) -> FilterResult:
    """Every run of the batch through the compiled arc kernel (see
    :mod:`kiseki.estimation.compiled`); an epoch the kernel stops at runs through the pure
    step, which raises its located error or computes it."""
    t0 = time.perf_counter()
    k_count = obs.t_s.size
    batch = initial.x.shape[:-1]
    n = initial.x.shape[-1]
    s_count = len(obs.sensors)
    out = result_arrays(batch, k_count, n, s_count, obs.values_rad.shape[-1])
    values_b = np.broadcast_to(obs.values_rad, batch + obs.values_rad.shape[-3:])
    sigma_b = np.broadcast_to(obs.sigma_rad, batch + obs.sigma_rad.shape[-2:])
    valid_b = np.broadcast_to(obs.valid, batch + obs.valid.shape[-2:])
    x_b = np.broadcast_to(initial.x, batch + (n,))
    p_b = np.broadcast_to(initial.p, batch + (n, n))
    t_s = compiled.arg(obs.t_s)
    site = compiled.arg(obs.site_m)
    axes = np.zeros((1, s_count, 3, 3)) if obs.site_axes is None else compiled.arg(obs.site_axes)
    has = about is not None
    if has:
        before_b = np.broadcast_to(about[0], batch + (n,))
        traj_b = np.broadcast_to(about[1], batch + (k_count, n))
    runs = list(np.ndindex(batch))

    def one(i: int) -> None:
        r = runs[i]
        views = [a[r] for a in out.values()]  # the kernel's output order
        x0, p0, t_start = compiled.arg(x_b[r]), compiled.arg(p_b[r]), float(initial.t_s)
        ab0 = compiled.arg(before_b[r]) if has else x0
        ab = compiled.arg(traj_b[r]) if has else np.zeros((1, n))
        values, sigma = compiled.arg(values_b[r]), compiled.arg(sigma_b[r])
        valid = compiled.arg(valid_b[r], bool)
        k = 0
        while k < k_count:
            k = compiled._arc(k, t_start, x0, p0, t_s, site, values, sigma, valid, axes, ab0,
                              ab, has, kern.dyn_f, kern.dyn_i, kern.atmosphere,
                              kern.walk_per_s, kern.walk_per_km, kern.kind, kern.dims,
                              kern.clock, kern.gate, *views)
            if k == k_count:
                break
            # The kernel stopped at epoch k: the pure step runs it (and raises if it fails).
            state = (GaussianState(t_start, x0, p0) if k == 0 else
                     GaussianState(float(t_s[k - 1]), views[3][k - 1], views[4][k - 1]))
            pred, upd = ((predict, update) if not has else
                         _linearised_about(initial, obs, (ab0, ab)))
            try:
                pr, up = filter_step(pred, upd, model, state, float(t_s[k]), site[k],
                                     values[k], sigma[k], valid[k],
                                     None if obs.site_axes is None else axes[k])
            except NumericalError as exc:
                raise located(exc, obs.earth.time_frame, [s.id for s in obs.sensors]) from None
            keep_step(out, r + (k,), pr, up)
            x0, p0, t_start = compiled.arg(up.state.x), compiled.arg(up.state.p), float(t_s[k])
            k += 1

    for done, _ in enumerate(compiled.each_run(len(runs), one)):
        if progress is not None:
            progress(int((done + 1) * k_count / len(runs)), k_count)
    return FilterResult(t_s=np.asarray(obs.t_s, dtype=float), seconds=time.perf_counter() - t0,
                        **_held(out))

