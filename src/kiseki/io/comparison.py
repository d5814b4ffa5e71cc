"""Reading an estimate's trajectory for ``kiseki compare`` and writing the comparison:
``comparison.csv``, ``comparison.json`` and the plot."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from kiseki.errors import InputError
from kiseki.io.formats import recognise
from kiseki.io.listing import KEY as LISTING_KEY
from kiseki.io.listing import check_listed, listing
from kiseki.io.oem import read_oem
from kiseki.io.reference import read_reference
from kiseki.io.summary import write_json
from kiseki.io.trajectory_csv import read_trajectory_csv
from kiseki.plots import plotting_available, reference_comparison
from kiseki.products.compare import Comparison


def read_estimate_trajectory(path: Path):
    """``(epochs, states (K, 6), covariances (K, 6, 6) or None)`` of a kiseki OEM, trajectory
    CSV or trajectory ECSV (its GCRS ``*_eci`` columns, as the reference reader takes them);
    only the OEM carries covariances. Refused when the listing beside it disagrees
    (:mod:`kiseki.io.listing`)."""
    kind = recognise(path)
    if kind == "oem":
        check_listed(path)
        seg = read_oem(path)[0]
        cov = None
        if seg.covariances is not None and len(seg.covariances) == len(seg.epochs):
            cov = seg.covariances
        return seg.epochs, seg.states, cov
    if kind == "ecsv":
        check_listed(path)
        ref = read_reference(path)
        return ref.epochs, ref.states, None
    if kind != "csv":
        raise InputError(f"expected kiseki's trajectory.oem, trajectory.csv or trajectory.ecsv, "
                         f"found {kind}", source=path)
    epochs, states, _ = read_trajectory_csv(path)
    return epochs, states, None


def write_comparison(cmp: Comparison, out: str | Path, plots: bool = True,
                     header: dict | None = None) -> dict:
    """Write the comparison files into ``out``; returns the summary written (``header``,
    version, command and status, first)."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    utc = cmp.epochs.utc
    utc.precision = 6
    with open(out / "comparison.csv", "w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(["epoch_utc", "dx_m", "dy_m", "dz_m", "dvx_m_s", "dvy_m_s", "dvz_m_s",
                    "radial_m", "along_m", "cross_m", "radial_m_s", "along_m_s", "cross_m_s"])
        for k in range(len(cmp.epochs)):
            w.writerow([utc.isot[k]] + [f"{v:.4f}" for v in np.concatenate([
                cmp.dr_gcrs_m[k], cmp.dv_gcrs_m_s[k], cmp.dr_rsw_m[k], cmp.dv_rsw_m_s[k]])])
    written = [out / "comparison.csv"]
    if plots and plotting_available():
        written.append(reference_comparison(cmp, out))
    # Last, so that it lists the other files (rows and SHA-256: a copy cut short is found).
    summary = {**(header or {}), **cmp.summary(), LISTING_KEY: listing(out, written)}
    write_json(out / "comparison.json", summary)
    return summary
