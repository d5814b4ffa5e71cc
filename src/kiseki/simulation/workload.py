"""What a study or a simulation will cost, estimated before it starts, and the refusal of
work this machine cannot do (with the estimate in the message).

The estimates are simple models fitted to measurements on the Hayabusa study (EKF only,
three site counts at 1 and 20 Hz, 3516 epoch-configurations per run):

- memory: 1000 runs take 4.5 GB in one batch and 2.3 GB in chunks of 100
  (:func:`kiseki.simulation.study.run_study`), i.e. about ``754 * chunk + 526 * runs`` bytes
  per epoch, configuration and estimator;
- time: an RK4 step on a batch costs at least 3 us per run (measured 3.1 to 4.9 us per run
  for 100 runs on the 2-core VM, ``benchmarks/bench_safety.py``), so the step count bounds
  the time from below.
"""

from __future__ import annotations

import math

from kiseki.errors import InputError
from kiseki.resources import available_memory_bytes, gigabytes
from kiseki.simulation.scenario import Scenario
from kiseki.simulation.simulate import TRUTH_STEP_S, observation_window
from kiseki.simulation.study import DEFAULT_CHUNK_RUNS

#: Bytes per epoch, configuration and estimator for each run in a batch (see above).
BATCH_BYTES_PER_RUN_EPOCH = 754.0
#: Bytes per epoch, configuration and estimator each run's results keep.
KEPT_BYTES_PER_RUN_EPOCH = 526.0
#: Lower bound of the cost of one RK4 step per run in a batch (s).
STEP_SECONDS_PER_RUN = 3e-6
#: Work refused when it would take longer than this at the very least (s).
MAX_SECONDS = 24 * 3600.0


def _hours(seconds: float) -> str:
    return f"{seconds / 3600.0:.3g} h" if seconds >= 3600.0 else f"{seconds:.3g} s"


def study_cost(scenario: Scenario, runs: int, rates_hz, site_counts, estimators: int,
               chunk_runs: int | None = None) -> tuple[float, float]:
    """``(peak memory in bytes, lower bound of the time in s)`` of a study."""
    t0, t1 = observation_window(scenario, scenario.earth())
    chunk = min(runs, DEFAULT_CHUNK_RUNS if chunk_runs is None else chunk_runs)
    forms = max(1, len(scenario.formulations))
    epoch_configs = 0.0
    steps = 0.0
    for rate in rates_hz:
        k = math.floor((t1 - t0) * rate + 1e-9) + 1
        sub = max(1, math.ceil(1.0 / (rate * scenario.filter.max_step_s) - 1e-9))
        epoch_configs += k * len(site_counts) * forms * estimators
        steps += k * sub * len(site_counts) * forms * estimators
    steps += t1 / TRUTH_STEP_S * len(rates_hz)  # the truths
    memory = epoch_configs * (BATCH_BYTES_PER_RUN_EPOCH * chunk
                              + KEPT_BYTES_PER_RUN_EPOCH * runs)
    return memory, steps * STEP_SECONDS_PER_RUN * runs


def check_study(scenario: Scenario, runs: int, rates_hz, site_counts, estimators: int,
                chunk_runs: int | None = None, what: str = "the study") -> None:
    """Refuse a study (or one simulated run: ``runs = 1``) this machine cannot hold in
    memory or finish within :data:`MAX_SECONDS`; the message gives the estimate."""
    memory, seconds = study_cost(scenario, runs, rates_hz, site_counts, estimators,
                                 chunk_runs)
    room = available_memory_bytes()
    rates = ", ".join(f"{r:g}" for r in rates_hz)
    if memory > room:
        hint = "fewer runs, lower rates or --chunk-runs" if runs > 1 else "a lower rate"
        raise InputError(f"{what} ({runs} run(s) at {rates} Hz) would need about "
                         f"{gigabytes(memory)} of memory and {gigabytes(room)} is available; "
                         f"choose {hint}", source=scenario.source)
    if seconds > MAX_SECONDS:
        raise InputError(f"{what} ({runs} run(s) at {rates} Hz, integration steps of at most "
                         f"{scenario.filter.max_step_s:g} s) would take at least "
                         f"{_hours(seconds)} (the limit is {_hours(MAX_SECONDS)}); choose "
                         "fewer runs, lower rates or a longer filter.max_step_s",
                         source=scenario.source)
