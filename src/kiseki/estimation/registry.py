"""The estimators, by name: the one registry ``kiseki study``, ``kiseki estimate`` and the
API read.

Each :class:`Estimator` runs on a model, observations (any leading run axes) and an
initial state, and returns an :class:`EstimatorRun`: the trajectory and covariance it
reports, and the filter pass whose innovations and gate decisions go with it. Smoothers
build on a filter pass of the same family; :func:`run_estimators` runs each filter pass
once for every estimator that needs it (a pass may also be handed in, e.g. the streaming
tracker's).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from kiseki.errors import InputError
from kiseki.estimation.batch import run_batch
from kiseki.estimation.ekf import run_ekf
from kiseki.estimation.model import GaussianState, Model
from kiseki.estimation.sequential import FilterResult
from kiseki.estimation.smoother import SmootherResult, iterated_smooth, rts_smooth
from kiseki.estimation.ukf import run_ukf
from kiseki.observations import ObservationSet


@dataclass(frozen=True)
class EstimatorRun:
    """What an estimator reports: ``x`` ``(..., K, n)``, ``p`` ``(..., K, n, n)``.

    ``filtered`` is the filter pass that goes with it (for the iterated smoother its last
    pass, relinearised about the smoothed trajectory), ``None`` for the batch fit.
    ``smoothed`` is the smoother's result where there is one; ``iterations`` and
    ``converged`` ``(...,)`` say how an iterated smoother went."""

    name: str
    x: np.ndarray
    p: np.ndarray
    seconds: float
    filtered: FilterResult | None = None
    smoothed: SmootherResult | None = None
    iterations: int = 0
    converged: np.ndarray | None = None
    last_change_sigma: np.ndarray | None = None
    spread: np.ndarray | None = None  # an unconverged iteration's (smoother.pass_spread)


@dataclass(frozen=True)
class Estimator:
    """A registered estimator.

    ``smoothed``: judged against the smoothed bound (it uses every measurement);
    ``base``: the filter pass it builds on (``"ekf"``, ``"ukf"``) or ``None``;
    ``run(model, observations, initial, base_pass, progress) -> EstimatorRun``."""

    name: str
    smoothed: bool
    base: str | None
    run: Callable[..., EstimatorRun]
    description: str = ""


def _filter_only(name):
    def run(model, obs, initial, base, progress=None) -> EstimatorRun:
        return EstimatorRun(name, base.x, base.p, base.seconds, base)
    return run


def _rts(name):
    def run(model, obs, initial, base, progress=None) -> EstimatorRun:
        sm = rts_smooth(base)
        return EstimatorRun(name, sm.x, sm.p, base.seconds + sm.seconds, base, sm)
    return run


def _iterated(model, obs, initial, base, progress=None) -> EstimatorRun:
    t0 = time.perf_counter()
    it = iterated_smooth(model, obs, initial, first=base)
    sm = it.smoothed
    return EstimatorRun("iterated_smoother", sm.x, sm.p,
                        base.seconds + time.perf_counter() - t0, it.result, sm, it.iterations,
                        it.converged, it.last_change_sigma, it.spread)


def _batch(model, obs, initial, base, progress=None) -> EstimatorRun:
    b = run_batch(model, obs, initial)
    return EstimatorRun("batch", b.x, b.p, b.seconds)


#: Filter passes the estimators build on.
FILTERS: dict[str, Callable[..., FilterResult]] = {"ekf": run_ekf, "ukf": run_ukf}

ESTIMATORS: dict[str, Estimator] = {e.name: e for e in (
    Estimator("ekf", False, "ekf", _filter_only("ekf"),
              "extended Kalman filter: the real-time estimate"),
    Estimator("ukf", False, "ukf", _filter_only("ukf"), "unscented (cubature) filter"),
    Estimator("smoother", True, "ekf", _rts("smoother"), "RTS smoother over the EKF"),
    Estimator("ukf_smoother", True, "ukf", _rts("ukf_smoother"), "RTS smoother over the UKF"),
    Estimator("iterated_smoother", True, "ekf", _iterated,
              "iterated extended Kalman smoother (Gauss-Newton RTS passes)"),
    Estimator("batch", True, None, _batch, "Levenberg-Marquardt over the whole arc"),
)}


def get_estimators(names, field: str = "--estimators") -> tuple[Estimator, ...]:
    """The registered estimators of these names (an error names the unknown one)."""
    names = tuple(names)
    if not names:
        raise InputError("name at least one estimator", field=field)
    for n in names:
        if n not in ESTIMATORS:
            raise InputError(f"unknown estimator '{n}' (known: {', '.join(ESTIMATORS)})",
                             field=field)
    return tuple(ESTIMATORS[n] for n in names)


def run_estimators(names, model: Model, observations: ObservationSet, initial: GaussianState,
                   progress=None, passes: dict[str, FilterResult] | None = None
                   ) -> dict[str, EstimatorRun]:
    """Run the named estimators, each filter pass once (``passes`` may hold ones already
    made). ``progress`` goes to the first filter pass run here."""
    passes = dict(passes or {})
    out = {}
    for est in get_estimators(names):
        if est.base is not None and est.base not in passes:
            passes[est.base] = FILTERS[est.base](model, observations, initial, progress)
            progress = None
        out[est.name] = est.run(model, observations, initial,
                                None if est.base is None else passes[est.base])
    return out
