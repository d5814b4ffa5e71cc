"""Textbook estimators in a few lines of numpy: the oracles kiseki's kernels are tested against.

kiseki writes every formula once, in numba kernels (``STYLE.md`` #10). What checks them is
written here independently, as the textbooks state it, with numpy's LU solves and inverses
and scipy's chi-square quantiles, none of it shared with the kernels:

* :func:`ekf`: the extended Kalman filter (Simon, *Optimal State Estimation*, 2006, eqs.
  13.47-13.49) with per-sensor chi-square gating and the Joseph-form covariance update
  (eq. 5.19), optionally linearised about a given trajectory (the iterated smoother's pass);
* :func:`rts`: the Rauch-Tung-Striebel smoother in its textbook form (Sarkka 2013, eq. 8.6);
* :func:`pcrlb`: the posterior Cramer-Rao bound recursion (Tichavsky et al. 1998, eq. 21);
* :func:`batch_fisher_bound`: without process noise, the bound from the batch Fisher
  information of the first state, mapped by the transition matrices.

The model (dynamics, transition matrix, measurement values and Jacobian) comes in as
``step(x, dt) -> (x_new, phi)``, ``noise(x_from, x_to, dt) -> Q`` and
``measure(x, k) -> (values (S, M), jacobian (S, M, n))``; the tests check kiseki's own against
finite differences and ``solve_ivp`` elsewhere, and a linear case with closed forms checks
these oracles (``test_estimators_linear.py``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.stats import chi2

from kiseki.propagate import propagate_stm


@dataclass
class Pass:
    """What a filter pass keeps, per epoch (single run)."""

    x_pred: np.ndarray
    p_pred: np.ndarray
    cross: np.ndarray
    x: np.ndarray
    p: np.ndarray
    innovation: np.ndarray
    status: np.ndarray
    nis: np.ndarray


def kiseki_model(model, obs):
    """``step``, ``noise``, ``measure``, ``residual`` and ``variance`` of a kiseki model
    for one run of an ObservationSet, for the oracles."""
    model = model.for_observations(obs)
    meas = model.measurement

    def step(x, dt):
        return propagate_stm(model.dynamics, x, dt, model.config.max_step_s)

    def noise(x_from, x_to, dt):
        return model.add_process_noise(np.zeros((x_from.size,) * 2), x_from, x_to, dt)

    def measure(x, k):
        axes = None if obs.site_axes is None else obs.site_axes[min(k, len(obs.site_axes) - 1)]
        return meas.evaluate(x, obs.site_m[k], axes)

    return model, step, noise, measure, meas.residual, meas.variance


def ekf(step, noise, measure, residual, variance, t0, x0, p0, t_s, values, sigma, valid,
        dims, gate_probability, about=None) -> Pass:
    """The textbook EKF over epochs ``t_s`` from ``x0``, ``p0`` at ``t0``.

    ``values`` ``(K, S, M)``, ``sigma``/``valid`` ``(K, S)``, ``dims`` ``(S,)`` real values
    per sensor (the rest of ``M`` is padding). ``about`` ``(x_before, trajectory (K, n))``:
    linearise the dynamics and the measurements there, ``f(x) ~ f(a) + Phi (x - a)``."""
    n = x0.size
    k_count, s_count, m = values.shape
    x, p, t = np.array(x0, float), np.array(p0, float), t0
    keep = {k: [] for k in ("x_pred", "p_pred", "cross", "x", "p", "innovation", "status",
                            "nis")}
    for k in range(k_count):
        dt = t_s[k] - t
        if dt != 0.0:
            a = x if about is None else (about[0] if k == 0 else about[1][k - 1])
            fa, phi = step(a, dt)
            xp = fa + phi @ (x - a)
            pp = phi @ p @ phi.T + noise(a, fa, dt)
            cross = p @ phi.T
        else:
            xp, pp, cross = x, p, p
        lin = xp if about is None else about[1][k]
        pred, jac = measure(lin, k)
        y = residual(values[k], pred) - jac @ (xp - lin)
        r = variance(pred, sigma[k])
        status = np.ones(s_count, dtype=int)
        rows = []
        for s in range(s_count):
            if not valid[k, s]:
                continue
            d = dims[s]
            hs, ys = jac[s, :d], y[s, :d]
            block = hs @ pp @ hs.T + np.diag(r[s, :d])
            nis_s = ys @ np.linalg.solve(block, ys)
            if nis_s > chi2.ppf(gate_probability, d) and gate_probability < 1.0:
                status[s] = 2
            else:
                status[s] = 0
                rows += [(s, c) for c in range(d)]
        inn = np.where(valid[k][:, None], y, 0.0)
        if rows:
            h = np.array([jac[s, c] for s, c in rows])
            yv = np.array([y[s, c] for s, c in rows])
            rv = np.diag([r[s, c] for s, c in rows])
            s_mat = h @ pp @ h.T + rv
            gain = pp @ h.T @ np.linalg.inv(s_mat)
            x = xp + gain @ yv
            ikh = np.eye(n) - gain @ h
            p = ikh @ pp @ ikh.T + gain @ rv @ gain.T
            nis = yv @ np.linalg.solve(s_mat, yv)
        else:
            x, p, nis = xp, pp, 0.0
        for name, v in (("x_pred", xp), ("p_pred", pp), ("cross", cross), ("x", x), ("p", p),
                        ("innovation", inn), ("status", status), ("nis", nis)):
            keep[name].append(v)
        t = t_s[k]
    return Pass(**{k: np.array(v) for k, v in keep.items()})


def rts(x, p, x_pred, p_pred, cross):
    """The textbook RTS smoother: ``G_k = C_{k+1} P_{k+1|k}^-1``, ``x_k|K = x_k|k + G_k
    (x_{k+1}|K - x_{k+1}|k)``, ``P_k|K = P_k|k + G_k (P_{k+1}|K - P_{k+1|k}) G_k^T``."""
    xs, ps = np.array(x, float), np.array(p, float)
    for k in range(len(x) - 2, -1, -1):
        g = cross[k + 1] @ np.linalg.inv(p_pred[k + 1])
        xs[k] = x[k] + g @ (xs[k + 1] - x_pred[k + 1])
        ps[k] = p[k] + g @ (ps[k + 1] - p_pred[k + 1]) @ g.T
    return xs, ps


def pcrlb(step, noise, measure, variance, t0, truth, p0, t_s, sigma, valid, dims):
    """The PCRLB recursion along one true trajectory ``(K, n)``: ``J_k = (Q + F J^-1
    F^T)^-1 + sum_valid H^T R^-1 H``; returns the filtered bound ``(K, n, n)``."""
    info = np.linalg.inv(p0)
    out = []
    x_prev, t_prev = truth[0], t0
    for k in range(len(t_s)):
        dt = t_s[k] - t_prev
        if dt != 0.0:
            _, f = step(x_prev, dt)
            info = np.linalg.inv(noise(x_prev, truth[k], dt) + f @ np.linalg.inv(info) @ f.T)
        pred, jac = measure(truth[k], k)
        r = variance(pred, sigma[k])
        for s in np.flatnonzero(valid[k]):
            for c in range(dims[s]):
                info = info + np.outer(jac[s, c], jac[s, c]) / r[s, c]
        out.append(np.linalg.inv(info))
        x_prev, t_prev = truth[k], t_s[k]
    return np.array(out)


def batch_fisher_bound(step, measure, variance, truth, p0, t_s, sigma, valid, dims):
    """Without process noise: ``P_k = Phi_k (P0^-1 + sum_j Phi_j^T H_j^T R_j^-1 H_j
    Phi_j)^-1 Phi_k^T`` with ``Phi_k`` from the first epoch; ``(K, n, n)``."""
    n = truth.shape[-1]
    phi = np.eye(n)
    phis = []
    info = np.linalg.inv(p0)
    for k in range(len(t_s)):
        if k:
            _, f = step(truth[k - 1], t_s[k] - t_s[k - 1])
            phi = f @ phi
        phis.append(phi)
        pred, jac = measure(truth[k], k)
        r = variance(pred, sigma[k])
        for s in np.flatnonzero(valid[k]):
            for c in range(dims[s]):
                hj = jac[s, c] @ phi
                info = info + np.outer(hj, hj) / r[s, c]
    p0_post = np.linalg.inv(info)
    return np.array([f @ p0_post @ f.T for f in phis])
