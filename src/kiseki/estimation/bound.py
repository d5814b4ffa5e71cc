"""Posterior Cramer-Rao lower bound (PCRLB) of a scenario: what the data can tell at best.

Recursive information form (Tichavsky, Muravchik & Nehorai 1998, eq. 21, additive Gaussian
process noise):

    J_k = (Q_k + F_k J_{k-1}^-1 F_k^T)^-1 + H_k^T R_k^-1 H_k,    J_0 = P_0^-1 (+ H_0^T R^-1 H_0)

with ``F`` the transition matrix and ``H`` the measurement Jacobian evaluated on the *true*
trajectory, and ``Q`` the density-scale random walk over the true descent, so the bound
accounts for the density fluctuations the estimators must track. It is computed along every
Monte Carlo truth trajectory and averaged over runs (the bound matrices, so that
``sqrt(mean trace)`` compares with an RMS error). The smoothed bound applies the RTS
recursion to the same matrices. Every valid measurement counts (the bound knows no gate).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np

from kiseki.estimation import compiled
from kiseki.estimation.model import Model
from kiseki.estimation.smoother import rts
from kiseki.observations import ObservationSet
from kiseki.propagate import propagate_stm


@dataclass(frozen=True)
class BoundResult:
    """Bound covariances ``(runs, K, n, n)`` for filtering and smoothing."""

    t_s: np.ndarray
    p_filter: np.ndarray
    p_smooth: np.ndarray
    #: The predicted bound and the cross covariances the smoothed one came from.
    p_pred: np.ndarray | None = field(default=None, repr=False)
    cross: np.ndarray | None = field(default=None, repr=False)

    @staticmethod
    def _rms(p: np.ndarray, sl: slice) -> np.ndarray:
        return np.sqrt(np.mean(np.trace(p[..., sl, sl], axis1=-2, axis2=-1), axis=0))

    def position_m(self, smoothed: bool = False) -> np.ndarray:
        """``sqrt(mean over runs of trace(P_rr))`` against time ``(K,)``."""
        return self._rms(self.p_smooth if smoothed else self.p_filter, slice(0, 3))

    def velocity_m_s(self, smoothed: bool = False) -> np.ndarray:
        return self._rms(self.p_smooth if smoothed else self.p_filter, slice(3, 6))

    def summary(self) -> BoundSummary:
        """Per-run position and velocity traces only: what a study keeps (small)."""
        def traces(p):
            return np.stack([np.trace(p[..., 0:3, 0:3], axis1=-2, axis2=-1),
                             np.trace(p[..., 3:6, 3:6], axis1=-2, axis2=-1)], axis=-1)

        return BoundSummary(self.t_s, traces(self.p_filter), traces(self.p_smooth))


@dataclass(frozen=True)
class BoundSummary:
    """Traces of the bound's position and velocity blocks ``(runs, K, 2)``."""

    t_s: np.ndarray
    trace_filter: np.ndarray
    trace_smooth: np.ndarray

    def position_m(self, smoothed: bool = False) -> np.ndarray:
        """``sqrt(mean over runs of trace(P_rr))`` against time ``(K,)``."""
        t = self.trace_smooth if smoothed else self.trace_filter
        return np.sqrt(np.mean(t[..., 0], axis=0))

    def velocity_m_s(self, smoothed: bool = False) -> np.ndarray:
        t = self.trace_smooth if smoothed else self.trace_filter
        return np.sqrt(np.mean(t[..., 1], axis=0))


def _measurement_information(model: Model, x: np.ndarray, site: np.ndarray,
                             sigma: np.ndarray, valid: np.ndarray,
                             axes: np.ndarray | None = None) -> np.ndarray:
    """``H^T R^-1 H`` ``(..., n, n)`` of all valid sensors at the true states (padded
    entries have zero rows of ``H``)."""
    pred, jac = model.measurement.evaluate(x, site, axes)  # (..., S, M), (..., S, M, n)
    w = np.where(valid[..., None], 1.0 / model.measurement.variance(pred, sigma), 0.0)
    return np.einsum("...sai,...sa,...saj->...ij", jac, w, jac)


def _axes(obs: ObservationSet, k: int) -> np.ndarray | None:
    return None if obs.site_axes is None else obs.site_axes[k]


def posterior_crlb(model: Model, truth: np.ndarray, observations: ObservationSet,
                   p0: np.ndarray, t0_s: float | None = None, groups: int = 1) -> BoundResult:
    """The PCRLB along true augmented states ``truth`` ``(runs, K, n)`` (registry layout:
    ``[r, v, C_D?, ln scale?]``) at ``observations.t_s``, from the prior covariance ``p0``
    ``(n, n)`` or ``(runs, n, n)`` at ``t0_s`` (default: the first epoch).

    ``groups``: the observations hold ``groups`` sensor selections of the same runs, one
    after the other along the run axis (``groups * runs``); the truth is propagated once
    and its transition matrices shared."""
    obs = observations
    model = model.for_observations(obs)
    kern = compiled.kernel_for(model, len(obs.sensors))
    if kern is None:
        return _posterior_crlb(model, truth, obs, p0, t0_s, groups)
    runs, k_count, n = truth.shape[0] * groups, truth.shape[1], truth.shape[2]
    out = [np.empty((runs, k_count, n, n)) for _ in range(3)]

    def keep(r, *arrays):
        for o, a in zip(out, arrays, strict=True):
            o[r] = a

    _compiled_runs(kern, model, truth, obs, p0, t0_s, groups, keep)
    p_f, p_pred, cross = out
    _, p_s = rts(p_f, p_pred, cross)
    return BoundResult(np.asarray(obs.t_s, dtype=float), p_f, p_s, p_pred, cross)


def _posterior_crlb(model: Model, truth: np.ndarray, obs: ObservationSet, p0: np.ndarray,
                    t0_s: float | None, groups: int) -> BoundResult:
    """The pure recursion of :func:`posterior_crlb`, batched over runs."""
    k_count = obs.t_s.size
    unique = truth
    truth = np.concatenate([truth] * groups) if groups > 1 else truth
    runs = truth.shape[0]
    n = truth.shape[-1]
    valid = np.broadcast_to(obs.valid, (runs,) + obs.valid.shape[-2:])
    sigma = np.broadcast_to(obs.sigma_rad, (runs,) + obs.sigma_rad.shape[-2:])
    p_f = np.empty((runs, k_count, n, n))
    p_pred = np.empty_like(p_f)
    cross = np.empty_like(p_f)
    eye = np.eye(n)
    t_prev = float(obs.t_s[0] if t0_s is None else t0_s)
    info = np.broadcast_to(np.linalg.inv(p0), (runs, n, n)).copy()
    x_prev = unique[:, 0]
    for k in range(k_count):
        dt = float(obs.t_s[k] - t_prev)
        if dt != 0.0:
            _, f = propagate_stm(model.dynamics, x_prev, dt, model.config.max_step_s)
            q = np.zeros(f.shape)
            model.add_process_noise(q, x_prev, unique[:, k], dt)
            if groups > 1:
                f, q = np.concatenate([f] * groups), np.concatenate([q] * groups)
            p_prev = np.linalg.inv(info)
            pp = f @ p_prev @ np.swapaxes(f, -1, -2) + q
            cross[:, k] = p_prev @ np.swapaxes(f, -1, -2)
            info = np.linalg.inv(pp)  # (Q + F J^-1 F^T)^-1
        else:
            pp = np.linalg.inv(info)
            cross[:, k] = pp
        p_pred[:, k] = pp
        info = info.copy()
        info += _measurement_information(model, truth[:, k], obs.site_m[k], sigma[:, k],
                                         valid[:, k], _axes(obs, k))
        pk = np.linalg.solve(info, eye)
        p_f[:, k] = 0.5 * (pk + np.swapaxes(pk, -1, -2))
        x_prev, t_prev = unique[:, k], float(obs.t_s[k])
    _, p_s = rts(p_f, p_pred, cross)
    return BoundResult(np.asarray(obs.t_s, dtype=float), p_f, p_s, p_pred, cross)


def _compiled_runs(kern, model: Model, truth: np.ndarray, obs: ObservationSet, p0: np.ndarray,
                   t0_s: float | None, groups: int, keep) -> None:
    """The bound of every run (``groups`` copies of the truth) through the compiled
    recursion, one run at a time on threads: ``keep(r, p_f, p_pred, cross)`` receives each.
    A run the kernel cannot finish is computed by the pure recursion (which raises its own
    error if it fails too)."""
    truth = np.concatenate([truth] * groups) if groups > 1 else truth
    runs, k_count, n = truth.shape
    valid = np.broadcast_to(obs.valid, (runs,) + obs.valid.shape[-2:])
    sigma = np.broadcast_to(obs.sigma_rad, (runs,) + obs.sigma_rad.shape[-2:])
    p0 = np.broadcast_to(p0, (runs, n, n))
    t_s, site = compiled.arg(obs.t_s), compiled.arg(obs.site_m)
    axes = (np.zeros((1, len(obs.sensors), 3, 3)) if obs.site_axes is None else
            compiled.arg(obs.site_axes))
    t0 = float(obs.t_s[0] if t0_s is None else t0_s)

    def one(r: int) -> None:
        p_f, p_pred, cross = (np.empty((k_count, n, n)) for _ in range(3))
        k = compiled._crlb(compiled.arg(truth[r]), t0, t_s, compiled.arg(p0[r]), site,
                           compiled.arg(sigma[r]), compiled.arg(valid[r], bool), axes,
                           kern.dyn_f, kern.dyn_i, kern.atmosphere, kern.walk_per_s,
                           kern.walk_per_km, kern.kind, kern.dims, kern.clock, p_f, p_pred,
                           cross)
        if k < k_count:  # the pure recursion on this run alone
            one_run = dataclasses.replace(obs, valid=valid[r:r + 1], sigma_rad=sigma[r:r + 1])
            with compiled.switched_off():
                pure = _posterior_crlb(model, truth[r:r + 1], one_run, p0[r], t0_s, 1)
            p_f, p_pred, cross = pure.p_filter[0], pure.p_pred[0], pure.cross[0]
        keep(r, p_f, p_pred, cross)

    for _ in compiled.each_run(runs, one):
        pass


def bound_summary(model: Model, truth: np.ndarray, observations: ObservationSet,
                  p0: np.ndarray, t0_s: float | None = None, groups: int = 1) -> BoundSummary:
    """:meth:`BoundResult.summary` of :func:`posterior_crlb` without keeping the bound's
    covariances: with the compiled kernels each run's bound is smoothed and reduced to its
    traces on its own, so memory grows with the traces only (a Monte Carlo study's need)."""
    obs = observations
    model = model.for_observations(obs)
    kern = compiled.kernel_for(model, len(obs.sensors))
    if kern is None:
        return posterior_crlb(model, truth, obs, p0, t0_s, groups).summary()
    runs, k_count = truth.shape[0] * groups, truth.shape[1]
    traces = {"f": np.empty((runs, k_count, 2)), "s": np.empty((runs, k_count, 2))}

    def keep(r, p_f, p_pred, cross):
        _, p_s = rts(p_f, p_pred, cross, threads=False)
        for key, p in (("f", p_f), ("s", p_s)):
            traces[key][r, :, 0] = np.trace(p[:, 0:3, 0:3], axis1=-2, axis2=-1)
            traces[key][r, :, 1] = np.trace(p[:, 3:6, 3:6], axis1=-2, axis2=-1)

    _compiled_runs(kern, model, truth, obs, p0, t0_s, groups, keep)
    return BoundSummary(np.asarray(obs.t_s, dtype=float), traces["f"], traces["s"])


def batch_fisher_bound(model: Model, truth: np.ndarray, observations: ObservationSet,
                       p0: np.ndarray) -> np.ndarray:
    """Without process noise: the bound at every epoch from the batch Fisher information of
    the first epoch's state, ``P_k = Phi_k (P0^-1 + sum Phi_j^T H_j^T R^-1 H_j Phi_j)^-1
    Phi_k^T``. A check of :func:`posterior_crlb` (they must agree)."""
    obs = observations
    model = model.for_observations(obs)
    runs, k_count, n = truth.shape
    valid = np.broadcast_to(obs.valid, (runs,) + obs.valid.shape[-2:])
    sigma = np.broadcast_to(obs.sigma_rad, (runs,) + obs.sigma_rad.shape[-2:])
    phi = np.broadcast_to(np.eye(n), (runs, n, n)).copy()
    phis = np.empty((runs, k_count, n, n))
    info = np.broadcast_to(np.linalg.inv(p0), (runs, n, n)).copy()
    for k in range(k_count):
        if k:
            _, f = propagate_stm(model.dynamics, truth[:, k - 1],
                                 float(obs.t_s[k] - obs.t_s[k - 1]), model.config.max_step_s)
            phi = f @ phi
        phis[:, k] = phi
        m = _measurement_information(model, truth[:, k], obs.site_m[k], sigma[:, k],
                                     valid[:, k], _axes(obs, k))
        info += np.swapaxes(phi, -1, -2) @ m @ phi
    p0_post = np.linalg.inv(info)
    return phis @ p0_post[:, None] @ np.swapaxes(phis, -1, -2)
