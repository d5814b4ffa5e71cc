"""Monte Carlo studies: the paper's Hayabusa experiment (Figs. 4 to 6) and any scenario.

For each measurement rate the truth runs are simulated once; for each site count the
filter runs as one batch over all Monte Carlo runs (a leading array axis). Results are
summarised per configuration: RMS errors against time, NEES against its chi-square band,
rejected measurements, wall time.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from kiseki.estimation.consistency import mean_chi2_band, nees
from kiseki.estimation.ekf import run_ekf
from kiseki.estimation.model import Model
from kiseki.estimation.sequential import FilterResult
from kiseki.scenario import Scenario
from kiseki.simulate import (
    Truth,
    epoch_grid,
    initial_estimates,
    observation_window,
    simulate_observations,
    simulate_truth,
)

#: The window of the last seconds of the arc over which headline figures are taken.
FINAL_WINDOW_S = 30.0


@dataclass(frozen=True)
class ConfigurationResult:
    """One (sites, rate) configuration over all runs."""

    sites: int
    sensor_ids: tuple[str, ...]
    rate_hz: float
    runs: int
    t_s: np.ndarray  # seconds from the first observation
    position_error_m: np.ndarray  # (runs, K, 3)
    velocity_error_m_s: np.ndarray  # (runs, K, 3)
    sigma_position_m: np.ndarray  # (runs, K, 3) reported 1-sigma per axis
    sigma_velocity_m_s: np.ndarray  # (runs, K, 3)
    nees: np.ndarray  # (runs, K), position and velocity (6 dof)
    nees_band: tuple[float, float]
    rejected: np.ndarray  # (S,) summed over runs
    measurements: int  # valid measurements over all runs
    wall_time_s: float
    filter: FilterResult = field(repr=False)
    truth_log_density_scale: np.ndarray = field(repr=False, default=None)

    @cached_property
    def rms_position_m(self) -> np.ndarray:
        return np.sqrt(np.mean(np.sum(self.position_error_m**2, axis=-1), axis=0))

    @cached_property
    def rms_velocity_m_s(self) -> np.ndarray:
        return np.sqrt(np.mean(np.sum(self.velocity_error_m_s**2, axis=-1), axis=0))

    @cached_property
    def mean_nees(self) -> np.ndarray:
        return self.nees.mean(axis=0)

    @cached_property
    def nees_in_band(self) -> np.ndarray:
        lo, hi = self.nees_band
        m = self.mean_nees
        return (m >= lo) & (m <= hi)

    def final_window(self) -> np.ndarray:
        return self.t_s >= self.t_s[-1] - FINAL_WINDOW_S

    def summary(self) -> dict:
        w = self.final_window()
        return {
            "sites": self.sites,
            "sensor_ids": list(self.sensor_ids),
            "rate_hz": self.rate_hz,
            "runs": self.runs,
            "t_s": self.t_s.tolist(),
            "rms_position_m": self.rms_position_m.tolist(),
            "rms_velocity_m_s": self.rms_velocity_m_s.tolist(),
            "mean_nees": self.mean_nees.tolist(),
            "nees_dof": 6,
            "nees_band_95": list(self.nees_band),
            "nees_in_band_fraction": float(np.mean(self.nees_in_band)),
            "rejected_measurements": {s: int(c) for s, c in zip(self.sensor_ids, self.rejected,
                                                                  strict=True)},
            "measurements": self.measurements,
            "wall_time_s": self.wall_time_s,
            "final_window": {
                "seconds": FINAL_WINDOW_S,
                "max_rms_position_m": float(self.rms_position_m[w].max()),
                "mean_rms_position_m": float(self.rms_position_m[w].mean()),
                "max_rms_velocity_m_s": float(self.rms_velocity_m_s[w].max()),
                "mean_rms_velocity_m_s": float(self.rms_velocity_m_s[w].mean()),
                "nees_in_band_fraction": float(np.mean(self.nees_in_band[w])),
            },
        }


@dataclass(frozen=True)
class StudyResult:
    scenario: Scenario
    observation_start_s: float
    observation_end_s: float
    configurations: list[ConfigurationResult]
    wall_time_s: float

    def summary(self) -> dict:
        t_start = self.scenario.earth().time_frame.utc_strings(self.observation_start_s)[0]
        return {
            "scenario": self.scenario.name,
            "description": self.scenario.description,
            "observation_start_utc": t_start,
            "observation_start_after_entry_s": self.observation_start_s,
            "observation_end_after_entry_s": self.observation_end_s,
            "estimated_parameters": list(self.scenario.filter.parameters.names),
            "wall_time_s": self.wall_time_s,
            "configurations": [c.summary() for c in self.configurations],
        }


def run_configuration(scenario: Scenario, truth: Truth, epochs: np.ndarray, rate_index: int,
                      rate_hz: float, sites: int, progress=None) -> ConfigurationResult:
    """Filter every run of one configuration as a batch and score it against the truth."""
    t0 = time.perf_counter()
    earth = truth.earth
    obs = simulate_observations(scenario, truth, epochs, rate_index).take_sensors(range(sites))
    k = np.searchsorted(truth.t_s, epochs)
    x_true = truth.x[:, k]
    x0, p0 = initial_estimates(scenario, x_true[:, 0], truth.runs)
    model = Model.build(earth, scenario.vehicle, scenario.filter)
    result = run_ekf(model, obs, model.initial_state(float(epochs[0]), x0, p0), progress)
    err = result.x[..., :6] - x_true
    sig = np.sqrt(np.diagonal(result.p, axis1=-2, axis2=-1))[..., :6]
    runs = truth.runs.size
    return ConfigurationResult(
        sites=sites,
        sensor_ids=tuple(s.id for s in obs.sensors),
        rate_hz=rate_hz,
        runs=runs,
        t_s=epochs - epochs[0],
        position_error_m=err[..., 0:3],
        velocity_error_m_s=err[..., 3:6],
        sigma_position_m=sig[..., 0:3],
        sigma_velocity_m_s=sig[..., 3:6],
        nees=nees(err, result.p[..., :6, :6]),
        nees_band=mean_chi2_band(6, runs),
        rejected=result.rejected_counts().sum(axis=0),
        measurements=int(np.count_nonzero(obs.valid)),
        wall_time_s=time.perf_counter() - t0,
        filter=result,
        truth_log_density_scale=truth.log_density_scale[:, k],
    )


def run_study(scenario: Scenario, runs: int | None = None, rates_hz=None, site_counts=None,
              progress_factory=None) -> StudyResult:
    """Run every configuration of a scenario.

    ``progress_factory(description, total)`` may return a callable ``(k, K)`` to show
    progress (the CLI passes a tqdm bar).
    """
    t0 = time.perf_counter()
    runs = scenario.runs if runs is None else runs
    rates = tuple(scenario.rates_hz if rates_hz is None else rates_hz)
    counts = tuple(scenario.site_counts if site_counts is None else site_counts)
    earth = scenario.earth()
    t_start, t_end = observation_window(scenario, earth)
    grids = [epoch_grid(t_start, t_end, r) for r in rates]
    union = np.unique(np.concatenate(grids))
    truth = simulate_truth(scenario, earth, union, np.arange(runs))
    configs = []
    for i, (rate, grid) in enumerate(zip(rates, grids, strict=True)):
        for sites in counts:
            bar = None
            if progress_factory is not None:
                bar = progress_factory(f"{sites} site(s), {rate:g} Hz, {runs} runs", grid.size)
            configs.append(run_configuration(scenario, truth, grid, i, rate, sites, bar))
    return StudyResult(scenario, t_start, t_end, configs, time.perf_counter() - t0)
