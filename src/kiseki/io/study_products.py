"""Writing a study's products: ``summary.json``, per-epoch CSV per configuration, PNG plots."""

from __future__ import annotations

import csv
import warnings
from pathlib import Path

import numpy as np

from kiseki import plots as kp
from kiseki.io.listing import KEY as LISTING_KEY
from kiseki.io.listing import listing
from kiseki.io.summary import write_json
from kiseki.plots import plotting_available
from kiseki.simulation.study import StudyResult


def _tag(c, with_formulation: bool = False) -> str:
    tag = f"{c.sites}sites_{c.rate_hz:g}hz".replace(".", "p")
    if with_formulation:
        tag += "_" + ("+".join(c.formulation) or "rv")
    return tag


def study_event(result: StudyResult) -> str:
    """What the plots' titles name first: the scenario, simulated, and its entry date."""
    return (f"{result.scenario.name} (simulated), entry "
            f"{result.scenario.entry.epoch.utc.isot[:16]} UTC")


def write_study(result: StudyResult, out: str | Path, plots: bool = True,
                header: dict | None = None) -> list[Path]:
    """Write everything a study produced into ``out``; returns the paths written.
    ``header`` (version, command, status) leads ``summary.json``, which is written last and
    lists every other file with its rows and SHA-256 (:mod:`kiseki.io.listing`)."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    written = []
    many = len({c.formulation for c in result.configurations}) > 1
    for c in result.configurations:
        p = out / f"errors_{_tag(c, many)}.csv"
        b = c.bound
        cols = {
            "since_first_s": (c.since_first_s, 3),
            "bound_position_m": (b.position_m(), 4),
            "bound_velocity_m_s": (b.velocity_m_s(), 5),
            "smoothed_bound_position_m": (b.position_m(True), 4),
            "smoothed_bound_velocity_m_s": (b.velocity_m_s(True), 5),
            "nees_band_low": (np.full(c.since_first_s.size, c.primary.nees_band[0]), 4),
            "nees_band_high": (np.full(c.since_first_s.size, c.primary.nees_band[1]), 4),
        }
        for e in c.estimators.values():
            sp = np.sqrt(np.mean(np.sum(e.sigma_position_m**2, axis=-1), axis=0))
            sv = np.sqrt(np.mean(np.sum(e.sigma_velocity_m_s**2, axis=-1), axis=0))
            cols[f"{e.name}_rms_position_m"] = (e.rms_position_m, 4)
            cols[f"{e.name}_rms_velocity_m_s"] = (e.rms_velocity_m_s, 5)
            cols[f"{e.name}_rms_sigma_position_m"] = (sp, 4)
            cols[f"{e.name}_rms_sigma_velocity_m_s"] = (sv, 5)
            cols[f"{e.name}_mean_nees"] = (e.mean_nees, 4)
        with open(p, "w", newline="", encoding="utf-8") as fh:
            w = csv.writer(fh)
            w.writerow(list(cols))
            for k in range(c.since_first_s.size):
                w.writerow([f"{v[k]:.{d}f}" for v, d in cols.values()])
        written.append(p)
    if plots and not plotting_available():
        warnings.warn("matplotlib is not installed: plots skipped (pip install 'kiseki[plot]')",
                      stacklevel=2)
    elif plots:
        configs = result.configurations
        rates = sorted({c.rate_hz for c in configs})
        default = tuple(result.scenario.filter.parameters.names)
        best = max((c for c in configs if c.rate_hz == rates[0]),
                   key=lambda c: (c.sites, c.formulation == default))
        event = study_event(result)
        written.append(kp.single_run(best.primary, out, event=event))
        for rate in rates:
            group = [c for c in configs if c.rate_hz == rate]
            labels = [c.label.replace(f", {rate:g} Hz", "") if many else f"{c.sites} site(s)"
                      for c in group]
            written.append(kp.rms_errors([c.primary for c in group], out, rate, labels,
                                         event=event))
            written.append(kp.nees_plot([c.primary for c in group], out, rate, labels,
                                        event=event))
        if best.scale_index is not None:
            written.append(kp.density_scale(best.primary, best.scale_index, out, event=event))
        if best.primary.innovation is not None:
            written.append(kp.study_residuals(best, out, _tag(best, many), event=event))
        for c in configs:
            tag = _tag(c, many)
            written.append(kp.comparison(c, out, tag, event=event))
            if c.cd_index is not None or (many and c.scale_index is not None):
                written.append(kp.cd_plot(c, out, tag, table=result.scenario.predicted_cd,
                                          event=event))
    # Last, so that it lists every other file (rows and SHA-256: a copy cut short is found).
    written.append(write_json(out / "summary.json", {
        **(header or {}), **result.summary(), LISTING_KEY: listing(out, written)}))
    return written
