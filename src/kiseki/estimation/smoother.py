"""Rauch-Tung-Striebel smoother over a finished EKF or UKF pass (post-flight reconstruction).

Backward recursion on the kept moments (Sarkka, *Bayesian Filtering and Smoothing*, 2013,
eqs. 8.6 and 9.1): with ``C_{k+1}`` the covariance of ``x_k|k`` with ``x_{k+1}|k``,

    G_k = C_{k+1} P_{k+1|k}^-1
    x_k|K = x_k|k + G_k (x_{k+1}|K - x_{k+1}|k)
    P_k|K = P_k|k + G_k (P_{k+1}|K - P_{k+1|k}) G_k^T

For the EKF ``C = P_k|k Phi^T``; for the UKF it comes from the sigma points, so one recursion
serves both (and the Cramer-Rao bound's smoothed form). Batched over leading axes.

Computed so that a nearly singular ``P_{k+1|k}`` (a long, low arc, ``docs/numerics.md``)
cannot break it. The gains do not depend on the smoothed values, so they are solved for the
whole arc at once (:func:`smoother_gains`), on the correlation matrix of ``P_{k+1|k}`` held to
:data:`~kiseki.estimation.health.CONDITION_FLOOR` where it is below it. The covariance is
taken in the Joseph form of the backward step,

    P_k|K = [I, -G_k] J_k [I, -G_k]^T + G_k P_{k+1}|K G_k^T,
    J_k = [[P_k|k, C_{k+1}], [C_{k+1}^T, P_{k+1|k}]],

the covariance of ``x_k - G_k x_{k+1}`` given the data to ``k`` plus the smoothed part: a sum
of positive semi-definite terms for any ``G_k``, in which an error of ``G_k`` enters in second
order (the textbook form takes it in first order, and with a gain solved against rounding
noise compounds it backwards into variances of -1e47 m^2).

The recursion is the kernel :func:`rts_kernel`, one run at a time (runs of a batch on
threads).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from kiseki.errors import NumericalError
from kiseki.estimation.ekf import run_ekf
from kiseki.estimation.health import (
    CONDITION_FLOOR,
    below_floor,
    correlation_of,
    floored,
    hold_to_floor,
)
from kiseki.estimation.sequential import FilterResult
from kiseki.numerics import (
    arg,
    cholesky_solve,
    each_run,
    flat,
    jit,
    mm,
    mt,
    mv,
    symmetric,
)


@dataclass(frozen=True)
class SmootherResult:
    """Smoothed means ``(..., K, n)`` and covariances ``(..., K, n, n)``."""

    t_s: np.ndarray
    x: np.ndarray
    p: np.ndarray
    seconds: float = 0.0


@jit(inner=True)
def _solve_gain(r, d, c):
    """``G`` from ``G^T = D^-1 R^-1 D^-1 C^T``; status 0, or 2 when ``R`` does not factor."""
    n = r.shape[0]
    rhs = np.empty((n, n))
    for i in range(n):
        for j in range(n):
            rhs[i, j] = c[j, i] / d[i]
    gt, ok = cholesky_solve(r, rhs)
    g = np.empty((n, n))
    for i in range(n):
        for j in range(n):
            g[j, i] = gt[i, j] / d[i]
    return g, 0 if ok else 2


@jit(inner=True)
def gain(pp, c, floor):
    """The RTS gain ``G = C P_pred^-1`` ``(n, n)``, solved on the correlation matrix:
    ``P_pred = D R D`` with ``D`` the 1-sigma diagonal, so ``G^T = D^-1 R^-1 D^-1 C^T`` (the
    solve never divides by the variances' scale). NaN where ``P_pred`` is not finite (a
    diverged pass: the checks report it). Returns the gain and a status: 0 solved, 1 ``R``
    is below the floor (:func:`floored_gain` then solves it: its eigen-decomposition is
    compiled only when a run needs it), 2 not solvable."""
    n = pp.shape[0]
    d = np.empty(n)
    r = np.empty((n, n))
    if not correlation_of(pp, d, r):
        return np.full((n, n), np.nan), 0
    if below_floor(r, floor, np.empty((n, n))):
        return np.full((n, n), np.nan), 1
    return _solve_gain(r, d, c)


@jit
def floored_gain(pp, c, floor):
    """:func:`gain` with ``R`` held to ``floor`` (its eigenvalues raised to it)."""
    n = pp.shape[0]
    d = np.empty(n)
    r = np.empty((n, n))
    correlation_of(pp, d, r)
    return _solve_gain(floored(r, floor), d, c)


@jit
def rts_kernel(p, p_pred, cross, x, x_pred, has_mean, floor, start, fixed, has_fixed,
               o_x, o_p):
    """The RTS backward recursion of one run ``(K, n[, n])`` from epoch ``start`` down into
    ``o_x``/``o_p`` (which must hold ``x``/``p`` on entry, and the smoothed epochs after
    ``start``): ``x_k|K = x_k|k + G_k (x_{k+1}|K - x_{k+1}|k)`` and the Joseph form
    ``P_k|K = [I, -G] J_k [I, -G]^T + G P_{k+1}|K G^T``; ``fixed`` is the gain of epoch
    ``start`` when ``has_fixed``. Returns ``(-1, 0)`` when done, or the epoch whose gain needs
    the floor (status 1) or could not be solved (2)."""
    for k in range(start, -1, -1):
        pp, c = p_pred[k + 1], cross[k + 1]
        if has_fixed and k == start:
            g = fixed
        else:
            g, status = gain(pp, c, floor)
            if status != 0:
                return k, status
        gc = mt(g, c)
        ggt = mt(mm(g, pp), g)
        gsg = mt(mm(g, o_p[k + 1]), g)
        n = g.shape[0]
        ps = np.empty((n, n))
        for i in range(n):
            for j in range(n):
                ps[i, j] = (p[k, i, j] - gc[i, j] - gc[j, i] + ggt[i, j]) + gsg[i, j]
        if has_mean:
            o_x[k] = x[k] + mv(g, o_x[k + 1] - x_pred[k + 1])
        o_p[k] = symmetric(ps)
    return -1, 0


@jit
def _gains_many(p_pred, cross, floor, out, status):
    for b in range(p_pred.shape[0]):
        out[b], status[b] = gain(p_pred[b], cross[b], floor)


def smoother_gains(p_pred: np.ndarray, cross: np.ndarray) -> np.ndarray:
    """RTS gains ``G = C P_pred^-1`` ``(..., n, n)`` for any leading axes (:func:`gain`)."""
    pf, cf = flat(p_pred, 2), flat(cross, 2)
    out = np.empty(pf.shape)
    status = np.empty(pf.shape[0], dtype=np.int64)
    _gains_many(pf, cf, CONDITION_FLOOR, out, status)
    for b in np.flatnonzero(status == 1):
        out[b] = floored_gain(pf[b], cf[b], CONDITION_FLOOR)[0]
    return out.reshape(np.shape(p_pred))


def rts(p: np.ndarray, p_pred: np.ndarray, cross: np.ndarray, x: np.ndarray | None = None,
        x_pred: np.ndarray | None = None, threads: bool = True
        ) -> tuple[np.ndarray | None, np.ndarray]:
    """The backward recursion on arrays ``(..., K, n[, n])``; means are optional.

    Gains and the Joseph form of the module docstring; the smoothed covariances are held to
    the conditioning floor where they fall below it (none do on a well-conditioned arc).
    ``threads`` False when the caller already runs on threads.
    """
    k_count = p.shape[-3]
    p_s = np.array(p, copy=True)
    x_s = None if x is None else np.array(x, copy=True)
    if k_count < 2:
        return x_s, p_s
    n = p.shape[-1]
    has = x is not None
    dummy = np.zeros((k_count, n))
    runs = list(np.ndindex(p.shape[:-3]))

    def one(i: int) -> None:
        r = runs[i]
        o_x = arg(x_s[r]) if has else dummy
        o_p = arg(p_s[r])
        args = (arg(p[r]), arg(p_pred[r]), arg(cross[r]), arg(x[r]) if has else dummy,
                arg(x_pred[r]) if has else dummy, has, CONDITION_FLOOR)
        k, status = rts_kernel(*args, k_count - 2, np.zeros((n, n)), False, o_x, o_p)
        while status == 1:  # a gain below the floor: floored here, then on from there
            g, status = floored_gain(args[1][k + 1], args[2][k + 1], CONDITION_FLOOR)
            if status == 0:
                k, status = rts_kernel(*args, k, g, True, o_x, o_p)
        if status != 0:
            raise NumericalError("the smoother's gain could not be solved (a predicted "
                                 "covariance that is not positive definite even at the "
                                 "conditioning floor)", t_s=None)
        p_s[r] = o_p
        if has:
            x_s[r] = o_x

    if threads:
        for _ in each_run(len(runs), one):
            pass
    else:
        for i in range(len(runs)):
            one(i)
    return x_s, hold_to_floor(p_s)


def rts_smooth(result: FilterResult) -> SmootherResult:
    """Smooth a :class:`FilterResult`; the last epoch equals the filter's."""
    t0 = time.perf_counter()
    x_s, p_s = rts(result.p, result.p_pred, result.cross, result.x, result.x_pred)
    return SmootherResult(result.t_s, x_s, p_s, time.perf_counter() - t0)


def without_prior(result: FilterResult, smoothed: SmootherResult, prior_mean: np.ndarray,
                  prior_info: np.ndarray) -> SmootherResult | None:
    """The smoothed arc with a Gaussian factor of the first epoch's prior taken back out:
    what the data (and the rest of the prior) alone say, for a prior made from those data.

    ``prior_info`` ``(..., n, n)`` is the information (inverse covariance) of the part of the
    first epoch's prior to remove, ``prior_mean`` ``(..., n)`` its mean; zero rows and
    columns leave the other components' prior in. At the first epoch, in information form
    (Gaussian factors multiply, so informations and information-weighted means add):

        P0'^-1 = P0|K^-1 - L,    x0' = P0' (P0|K^-1 x0|K - L m)

    The prior enters only through the first state, so every later state's distribution
    given the first is unchanged; with ``C_k = Cov(x_k, x_0 | K) = P_k|K (G_0 ... G_{k-1})^T``
    (the RTS gains of ``result``; Sarkka 2013, sec. 8.2) and ``B_k = C_k P0|K^-1``:

        x_k' = x_k|K + B_k (x0' - x0|K),    P_k' = P_k|K + B_k (P0' - P0|K) B_k^T

    Exact for a linear-Gaussian model (``tests/test_smoother_prior.py`` against the batch
    least squares without that prior). ``None`` where the rest is not positive definite
    (the data do not carry what is removed) or the arc has no cross covariances."""
    if result.cross is None or result.p_pred is None:
        return None
    x_s, p_s = smoothed.x, smoothed.p
    p0, x0 = p_s[..., 0, :, :], x_s[..., 0, :]
    scale = np.sqrt(np.diagonal(p0, axis1=-2, axis2=-1))  # in correlation units
    if not np.all(np.isfinite(scale) & (scale > 0.0)):
        return None
    corr = p0 / (scale[..., :, None] * scale[..., None, :])
    info0 = np.linalg.inv(corr) / (scale[..., :, None] * scale[..., None, :])
    rest = info0 - prior_info
    rest_c = rest * scale[..., :, None] * scale[..., None, :]
    if not np.all(np.linalg.eigvalsh(_sym(rest_c))[..., 0] > 1e-9):
        return None
    p0_new = np.linalg.inv(_sym(rest_c)) * scale[..., :, None] * scale[..., None, :]
    x0_new = (p0_new @ (info0 @ x0[..., None] - prior_info @ prior_mean[..., None]))[..., 0]
    gains = smoother_gains(result.p_pred[..., 1:, :, :], result.cross[..., 1:, :, :])
    chain = np.empty(p_s.shape)  # (G_0 ... G_{k-1}) for every k
    chain[..., 0, :, :] = np.eye(p_s.shape[-1])
    for k in range(1, p_s.shape[-3]):
        chain[..., k, :, :] = chain[..., k - 1, :, :] @ gains[..., k - 1, :, :]
    b = p_s @ np.swapaxes(chain, -1, -2) @ info0[..., None, :, :]
    dx, dp = x0_new - x0, p0_new - p0
    x_new = x_s + (b @ dx[..., None, :, None])[..., 0]
    p_new = p_s + b @ dp[..., None, :, :] @ np.swapaxes(b, -1, -2)
    return SmootherResult(smoothed.t_s, x_new, _sym(p_new), smoothed.seconds)


def _sym(a: np.ndarray) -> np.ndarray:
    """``(a + a^T) / 2`` over the last two axes."""
    return 0.5 * (a + np.swapaxes(a, -1, -2))


@dataclass(frozen=True)
class IteratedSmoothing:
    """The last filter pass and its smoothed trajectory, and how the iteration went.

    ``initial`` is the smoothed state at the initial epoch (which may precede the first
    measurement); ``converged`` ``(...,)`` per run; ``last_change_sigma`` the largest
    position change of the last pass over its 1-sigma (per run)."""

    result: FilterResult
    smoothed: SmootherResult
    initial: np.ndarray
    iterations: int
    converged: np.ndarray
    last_change_sigma: np.ndarray
    #: ``(..., K, n, n)``: the covariance of the last :data:`SPREAD_PASSES` passes' smoothed
    #: states about their mean, for runs that did not converge (zero for those that did);
    #: ``None`` when every run converged.
    spread: np.ndarray | None = None


#: How many of the last passes an unconverged iteration's spread is taken over.
SPREAD_PASSES = 3


def pass_spread(states, converged: np.ndarray) -> np.ndarray | None:
    """The sample covariance ``(..., K, n, n)`` of the smoothed states of the last passes
    (``states``: a list of ``(..., K, n)``) for the runs not ``converged`` (zero for the
    rest); ``None`` when every run converged or fewer than two passes are given. Where the
    passes stop without settling (a cycle of gate decisions: the CMN event's speed at the
    first point 12117, 11348, 12117, 11348 m/s over passes 8-11 against a sigma of 206),
    the answer is only known to within their wandering: the spread says how far."""
    if np.all(converged) or len(states) < 2:
        return None
    stack = np.stack(states[-SPREAD_PASSES:])  # (P, ..., K, n)
    dev = stack - stack.mean(axis=0)
    cov = np.einsum("p...i,p...j->...ij", dev, dev) / (stack.shape[0] - 1)
    return np.where(np.asarray(converged)[..., None, None, None], 0.0, cov)


def _smoothed_initial(result: FilterResult, smoothed: SmootherResult, x0: np.ndarray,
                      same_epoch: bool) -> np.ndarray:
    """One more RTS step, back to the initial epoch (the first step's linearisation point)."""
    if same_epoch:
        return smoothed.x[..., 0, :]
    g = smoother_gains(result.p_pred[..., 0, :, :], result.cross[..., 0, :, :])
    dx = smoothed.x[..., 0, :] - result.x_pred[..., 0, :]
    return x0 + (g @ dx[..., None])[..., 0]


def iterated_smooth(model, observations, initial, first: FilterResult | None = None,
                    tolerance_sigma: float = 1e-3, tolerance_m: float = 0.5,
                    max_iterations: int = 10) -> IteratedSmoothing:
    """Iterated extended Kalman smoother (Bell 1994): Gauss-Newton on the whole arc.

    Each pass reruns the EKF with the dynamics and the measurement model linearised about
    the previous smoothed trajectory (and the smoothed initial state, for the step from
    the initial epoch) instead of the running estimate, then smooths. One RTS pass
    linearises about filtered states that may sit far from the final answer early in the
    arc (a fireball's ``ln(beta)`` is unknown until drag bites), so its trajectory can break
    the dynamics by metres per second per step; at convergence the smoothed trajectory
    obeys the dynamics up to the process noise and is a maximum a posteriori estimate.

    A run has converged when no smoothed position moved by more than ``tolerance_m`` or
    ``tolerance_sigma`` of its 1-sigma, and no measurement changed its gate decision, in
    the last pass. Passes stop when every run has converged, after ``max_iterations``, or
    when a pass goes non-finite or fails numerically (the previous pass is kept).
    """
    result = _first_pass(model, observations, initial, first)
    smoothed = rts_smooth(result)
    t_first = float(result.t_s[0])
    same = float(initial.t_s) == t_first
    x_init = _smoothed_initial(result, smoothed, initial.x, same)
    batch = result.x.shape[:-2]
    converged = np.zeros(batch, dtype=bool)
    change = np.full(batch, np.inf)
    done = 0
    # The pass behind ``smoothed`` is let go while the next one runs (two passes of a long
    # arc are hundreds of MB); it is run again, about the same trajectory, only when the
    # next pass fails and it is the answer.
    about_before = None  # what ``result`` was linearised about (None: the first pass)
    recent = [smoothed.x]  # the last passes' smoothed states (pass_spread)
    while done < max_iterations and not np.all(converged):
        done += 1
        status_before = result.status
        about = (x_init, smoothed.x)
        result = None
        try:
            new_result = run_ekf(model, observations, initial, about=about)
            new = rts_smooth(new_result)
        except NumericalError:
            new = None  # a pass that fails numerically: keep the last one, "not converged"
        if new is None or not np.all(np.isfinite(new.x)):
            # keep the last finite pass; its runs stay "not converged"
            result = (_first_pass(model, observations, initial, first) if about_before
                      is None else run_ekf(model, observations, initial, about=about_before))
            break
        moved = np.linalg.norm(new.x[..., 0:3] - smoothed.x[..., 0:3], axis=-1)
        sigma = np.sqrt(np.trace(new.p[..., 0:3, 0:3], axis1=-2, axis2=-1))
        small = (moved <= tolerance_m) | (moved <= tolerance_sigma * sigma)
        same_gate = np.all(new_result.status == status_before, axis=(-2, -1))
        converged = np.all(small, axis=-1) & same_gate
        change = np.max(moved / sigma, axis=-1)
        result, smoothed, about_before = new_result, new, about
        recent = (recent + [new.x])[-SPREAD_PASSES:]
        del new_result
        x_init = _smoothed_initial(result, smoothed, initial.x, same)
    return IteratedSmoothing(result, smoothed, x_init, done, converged, change,
                             pass_spread(recent, converged))


def _first_pass(model, observations, initial, first: FilterResult | None) -> FilterResult:
    """The iteration's first pass: the one given, else the EKF's own."""
    return run_ekf(model, observations, initial) if first is None else first
