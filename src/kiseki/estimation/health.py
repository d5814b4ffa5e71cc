"""Covariance health: a conditioning floor applied only where needed, and located checks.

Why (``docs/numerics.md``): the filter has no process noise on position and velocity, and
low in the atmosphere drag damps the air-relative velocity within seconds, so the model's
covariance of a few velocity combinations decays like ``exp(-2 t g / v)``, below what
float64 can hold beside the other variances. The covariance becomes singular to working
precision (correlation eigenvalues of 1e-16, some negative by rounding); a solve with it (the
RTS gain) divides by rounding noise.

:func:`hold_to_floor` keeps the smallest eigenvalue of the *correlation* matrix (the
covariance scaled to unit diagonal, so units drop out) at or above :data:`CONDITION_FLOOR`:
no combination of the state is claimed known better than a millionth of its own 1-sigma.
The test is the kernel :func:`below_floor` (Cholesky of ``R - floor I``, one matrix at a
time); only matrices that fail it are changed (:func:`floored`, in their correlation
eigenbasis), so a well-conditioned batch comes back as the same array, bit for bit. The RTS
kernel applies the same two kernels to its gains.

:func:`check_estimate` is the last line before products are written: finite means and
finite, symmetric, positive-definite covariances at every epoch, or a
:class:`~kiseki.errors.NumericalError` naming the first bad epoch (UTC) and its sensors.
"""

from __future__ import annotations

import math

import numpy as np

from kiseki.errors import NumericalError
from kiseki.numerics import arg, cholesky_into, flat, jit, symmetric

#: Smallest eigenvalue kept in a correlation matrix: 1e-6 of a 1-sigma in any direction.
#: 1e4 times float64 rounding (about 1e-16 of the unit diagonal) and far below what any
#: measurement supports on the normal arcs (their smallest correlation eigenvalue: 3.7e-4 on
#: Hayabusa at 1 Hz, 1.1e-4 on DN141125_01); a solve with the floored matrix has a condition
#: number of at most ``n / CONDITION_FLOOR``.
CONDITION_FLOOR = 1e-12
#: A correlation eigenvalue at or below this is rounding noise: not positive definite.
PD_TOLERANCE = 64 * np.finfo(float).eps
#: Largest relative asymmetry ``|P_ij - P_ji| / (sigma_i sigma_j)`` accepted.
SYMMETRY_TOLERANCE = 1e-9


@jit(inner=True)
def correlation_of(p, d, r):
    """1-sigma scales into ``d`` ``(n,)`` (1 where a variance is not positive) and the
    symmetrised correlation matrix into ``r`` ``(n, n)`` of the covariance ``p``; returns
    whether ``p`` is finite."""
    n = p.shape[0]
    ok = True
    for i in range(n):
        v = p[i, i]
        d[i] = math.sqrt(v) if v > 0.0 else 1.0
    for i in range(n):
        for j in range(n):
            a, b = p[i, j], p[j, i]
            if not (math.isfinite(a) and math.isfinite(b)):
                ok = False
            r[i, j] = 0.5 * (a + b) / (d[i] * d[j])
    return ok


@jit
def _correlation_many(p, d, r):
    for c in range(p.shape[0]):
        correlation_of(p[c], d[c], r[c])


@jit(inner=True)
def below_floor(r, floor, work):
    """Whether the correlation matrix ``r`` has an eigenvalue below ``floor``: the Cholesky
    factorisation of ``R - floor I`` (into ``work``, n x n) fails."""
    return not cholesky_into(r, floor, work)


@jit(inner=True)
def floored(r, floor):
    """The correlation matrix ``r`` with its eigenvalues raised to ``floor`` (symmetrised)."""
    w, v = np.linalg.eigh(r)
    n = w.shape[0]
    out = np.zeros((n, n))
    for k in range(n):
        wk = max(w[k], floor)
        for i in range(n):
            for j in range(n):
                out[i, j] += v[i, k] * wk * v[j, k]
    return symmetric(out)


@jit(inner=True)
def _scaled(p, scaled, d, r):
    """:func:`correlation_of` of ``p``, or ``p`` itself symmetrised when ``scaled``;
    whether it is finite with positive variances."""
    if not scaled:
        ok = correlation_of(p, d, r)
        for i in range(p.shape[0]):
            ok = ok and p[i, i] > 0.0
        return ok
    ok = True
    for i in range(p.shape[0]):
        d[i] = 1.0
        for j in range(p.shape[0]):
            r[i, j] = 0.5 * (p[i, j] + p[j, i])
            ok = ok and math.isfinite(p[i, j])
    return ok


@jit
def _below_many(p, floor, scaled, low):
    """Which covariances ``p`` ``(N, n, n)`` (correlation matrices when ``scaled``) are
    finite with positive variances and below the floor, into ``low``; returns how many
    (else healthy, or for :func:`check_estimate` to report)."""
    d, r, work = np.empty(p.shape[1]), np.empty(p.shape[1:]), np.empty(p.shape[1:])
    for c in range(p.shape[0]):
        low[c] = _scaled(p[c], scaled, d, r) and below_floor(r, floor, work)
    return np.count_nonzero(low)


@jit
def _floor_many(p, floor, scaled):
    """The covariances ``p`` ``(N, n, n)``, each below the floor, held to it."""
    out = np.empty_like(p)
    d, r = np.empty(p.shape[1]), np.empty(p.shape[1:])
    for c in range(p.shape[0]):
        _scaled(p[c], scaled, d, r)
        out[c] = floored(r, floor) * np.outer(d, d)
    return out


def correlation(p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """1-sigma scales ``d`` ``(..., n)`` (1 where a variance is not positive) and the
    symmetrised correlation matrix ``(..., n, n)`` of covariances ``p`` ``(..., n, n)``
    (:func:`correlation_of`)."""
    p = np.asarray(p, dtype=float)
    pf = flat(p, 2)
    d, r = np.empty(pf.shape[:-1]), np.empty(pf.shape)
    _correlation_many(pf, d, r)
    return d.reshape(p.shape[:-1]), r.reshape(p.shape)


def hold_to_floor(p: np.ndarray, floor: float = CONDITION_FLOOR, scaled: bool = False
                  ) -> np.ndarray:
    """Covariances ``p`` ``(..., n, n)`` whose correlation eigenvalues are at least ``floor``.

    Only the matrices below the floor change (their small eigenvalues are raised in the
    eigenbasis of the correlation matrix and the variances scaled back); when none is,
    ``p`` itself is returned. A matrix with a non-finite entry or a variance that is not
    positive is left for :func:`check_estimate` to report. ``scaled``: ``p`` is already a
    correlation matrix.
    """
    p = np.asarray(p, dtype=float)
    if p.ndim < 2 or not p.size:
        return p
    pf = flat(p, 2)
    low = np.empty(pf.shape[0], dtype=np.bool_)
    if _below_many(pf, floor, scaled, low) == 0:  # the usual case: nothing to change
        return p
    pf[low] = _floor_many(arg(pf[low]), floor, scaled)
    return pf.reshape(p.shape)


def smallest_correlation_eigenvalue(p: np.ndarray) -> np.ndarray:
    """The smallest eigenvalue of each correlation matrix ``(...)`` (NaN where ``p`` has a
    non-finite entry or a variance that is not positive)."""
    p = np.asarray(p, dtype=float)
    var = np.diagonal(p, axis1=-2, axis2=-1)
    usable = np.all(np.isfinite(p), axis=(-2, -1)) & np.all(var > 0.0, axis=-1)
    out = np.full(p.shape[:-2], np.nan)
    out[usable] = np.linalg.eigvalsh(correlation(p[usable])[1])[..., 0]
    return out


#: Covariances checked at a time (a long arc's temporaries stay a few MB).
DIAGNOSE_CHUNK = 8192


def diagnose(p: np.ndarray) -> np.ndarray:
    """Why each covariance ``(..., n, n)`` is unusable, as a predicate ``(...)`` ("is not
    symmetric"; '' when healthy):
    finite, every variance positive, symmetric to :data:`SYMMETRY_TOLERANCE` and smallest
    correlation eigenvalue above :data:`PD_TOLERANCE`. Checked :data:`DIAGNOSE_CHUNK` at a
    time."""
    p = np.asarray(p, dtype=float)
    flat_p = p.reshape((-1,) + p.shape[-2:])
    reason = np.empty(flat_p.shape[0], dtype=object)
    for a in range(0, flat_p.shape[0], DIAGNOSE_CHUNK):
        reason[a:a + DIAGNOSE_CHUNK] = _diagnose(flat_p[a:a + DIAGNOSE_CHUNK])
    return reason.reshape(p.shape[:-2])


def _diagnose(p: np.ndarray) -> np.ndarray:
    finite = np.all(np.isfinite(p), axis=(-2, -1))
    var = np.diagonal(p, axis1=-2, axis2=-1)
    positive = np.all(var > 0.0, axis=-1)
    d, _ = correlation(np.where(finite[..., None, None], p, 1.0))
    asym = np.abs(p - np.swapaxes(p, -1, -2)) / (d[..., :, None] * d[..., None, :])
    symmetric = np.all(np.where(finite[..., None, None], asym, 0.0) <= SYMMETRY_TOLERANCE,
                       axis=(-2, -1))
    w_min = smallest_correlation_eigenvalue(p)
    reason = np.full(p.shape[:-2], "", dtype=object)
    reason[~(w_min > PD_TOLERANCE)] = ("is not positive definite (smallest correlation "
                                       "eigenvalue at rounding level or below)")
    reason[~symmetric] = "is not symmetric"
    reason[~positive] = "has a variance that is zero or negative"
    reason[~finite] = "is not finite (NaN or infinite)"
    return reason


def utc(time_frame, t_s: float) -> str:
    """ISO 8601 UTC (ms) of ``t_s`` on ``time_frame`` (an ``EarthRotation.time_frame``)."""
    return time_frame.utc_strings(float(t_s), precision=3)[0]


def located(exc: NumericalError, time_frame, sensor_ids) -> NumericalError:
    """``exc`` with its epoch in UTC and its sensor column indices turned into ids."""
    ids = tuple(sensor_ids[i] if isinstance(i, int | np.integer) else i for i in exc.sensors)
    when = exc.epoch_utc
    if when is None and exc.t_s is not None:
        when = utc(time_frame, exc.t_s)
    return exc.at(when, ids)


def _first_bad(bad: np.ndarray) -> tuple[int, tuple[int, ...]]:
    """The first epoch (last axis of ``bad`` ``(..., K)``) bad in any run, and that run."""
    k = int(np.argmax(np.any(bad.reshape((-1,) + bad.shape[-1:]), axis=0)))
    run = tuple(int(i) for i in np.argwhere(bad[..., k])[0]) if bad.ndim > 1 else ()
    return k, run


def check_estimate(observations, passes, advice: str = "") -> None:
    """Check the covariances and means that go into products, before anything is written.

    ``observations`` an :class:`~kiseki.observations.ObservationSet` whose epochs the
    arrays run over; ``passes`` ``[(name, x (..., K, n), p (..., K, n, n))]`` (``"smoothed"``,
    ``"filtered"``; ``p`` None checks the means alone). Raises
    :class:`~kiseki.errors.NumericalError` at the first epoch whose mean is not finite or
    whose covariance is not finite, symmetric and positive definite, naming it in UTC with
    the sensors that measured there.
    """
    hint = advice or ("check the initial state and its covariance, the sensor sigmas and "
                      "positions, the clocks and the gate")
    for name, x, p in passes:
        bad_x = ~np.all(np.isfinite(x), axis=-1)
        reason = np.full(bad_x.shape, "", dtype=object) if p is None else diagnose(p)
        bad = bad_x | (reason != "")
        if not np.any(bad):
            continue
        k, run = _first_bad(bad)
        index = run + (k,)
        what = (f"the {name} state is not finite (the estimate diverged)" if bad_x[index]
                else f"the {name} covariance {reason[index]}")
        valid = np.broadcast_to(observations.valid,
                                bad.shape + (len(observations.sensors),))[index]
        seen = tuple(s.id for s, v in zip(observations.sensors, valid, strict=True) if v)
        in_run = f" (run {run[0] if len(run) == 1 else run})" if run else ""
        t_s = float(observations.t_s[k])
        raise NumericalError(f"{what}{in_run}; {hint}", t_s=t_s,
                             epoch_utc=utc(observations.earth.time_frame, t_s), sensors=seen)
