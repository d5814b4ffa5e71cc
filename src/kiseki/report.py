"""Products of a study: ``summary.json``, per-epoch CSV per configuration, PNG plots."""

from __future__ import annotations

import csv
import json
import warnings
from pathlib import Path

import numpy as np

from kiseki.study import StudyResult


def plotting_available() -> bool:
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        return False
    return True


def _tag(c) -> str:
    return f"{c.sites}sites_{c.rate_hz:g}hz".replace(".", "p")


def write_study(result: StudyResult, out: str | Path, plots: bool = True) -> list[Path]:
    """Write everything a study produced into ``out``; returns the paths written."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    written = []
    summary = result.summary()
    p = out / "summary.json"
    p.write_text(json.dumps(summary, indent=1) + "\n", encoding="utf-8")
    written.append(p)
    for c in result.configurations:
        p = out / f"errors_{_tag(c)}.csv"
        sp = np.sqrt(np.mean(np.sum(c.sigma_position_m**2, axis=-1), axis=0))
        sv = np.sqrt(np.mean(np.sum(c.sigma_velocity_m_s**2, axis=-1), axis=0))
        lo, hi = c.nees_band
        with open(p, "w", newline="", encoding="utf-8") as fh:
            w = csv.writer(fh)
            w.writerow(["t_s", "rms_position_m", "rms_velocity_m_s", "rms_sigma_position_m",
                        "rms_sigma_velocity_m_s", "mean_nees", "nees_band_low",
                        "nees_band_high"])
            for k in range(c.t_s.size):
                w.writerow([f"{c.t_s[k]:.3f}", f"{c.rms_position_m[k]:.4f}",
                            f"{c.rms_velocity_m_s[k]:.5f}", f"{sp[k]:.4f}", f"{sv[k]:.5f}",
                            f"{c.mean_nees[k]:.4f}", f"{lo:.4f}", f"{hi:.4f}"])
        written.append(p)
    if plots and not plotting_available():
        warnings.warn("matplotlib is not installed: plots skipped (pip install 'kiseki[plot]')",
                      stacklevel=2)
        return written
    if plots:
        from kiseki import plots as kp

        configs = result.configurations
        rates = sorted({c.rate_hz for c in configs})
        best = max((c for c in configs if c.rate_hz == rates[0]), key=lambda c: c.sites)
        written.append(kp.single_run(best, out))
        for rate in rates:
            group = [c for c in configs if c.rate_hz == rate]
            written.append(kp.rms_errors(group, out, rate))
            written.append(kp.nees_plot(group, out, rate))
        idx = result.scenario.filter.parameters.index("log_density_scale")
        if idx is not None:
            written.append(kp.density_scale(best, idx, out))
    return written
