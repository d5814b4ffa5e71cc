"""``residuals.csv`` read by pandas against what the simulation was given.

Three cameras with known, different 1-sigma noise (30, 60 and 90 arcsec) are simulated; the
estimate's residuals file, read by an outside CSV reader, gives each camera's sigma in the
unit its header says (``sigma_arcsec``), and the post-fit residuals scatter at that sigma.
"""

from dataclasses import replace

import numpy as np
import pandas as pd
import pytest

import kiseki
from kiseki.apps.simulate import simulate_files
from kiseki.cli import main

SIGMAS_ARCSEC = {"COOBER_PEDY": 30.0, "TARCOOLA": 60.0, "WOOMERA": 90.0}


@pytest.fixture(scope="module")
def estimate(tmp_path_factory):
    root = tmp_path_factory.mktemp("sigmas")
    scen = kiseki.load_scenario("hayabusa")
    scen = replace(scen, sensors=tuple(replace(s, sigma_arcsec=SIGMAS_ARCSEC[s.id])
                                       for s in scen.sensors))
    sim, out = root / "sim", root / "est"
    simulate_files(scen, sim, run=1, rate_hz=1.0)
    assert main(["estimate", "--sensors", str(sim / "sensors.toml"), "--initial",
                 str(sim / "initial.toml"), "--vehicle", str(sim / "vehicle.toml"),
                 "--out", str(out), "--no-smoother", "--no-plots",
                 str(sim / "measurements.jsonl")]) == 0
    return out


def test_residual_csv_sigma_is_each_cameras_in_arcsec(estimate):
    table = pd.read_csv(estimate / "residuals.csv")
    assert "sigma_arcsec" in table.columns
    assert set(table["sensor"]) == set(SIGMAS_ARCSEC)
    for sensor, rows in table.groupby("sensor"):
        # Written with 3 decimals.
        np.testing.assert_allclose(rows["sigma_arcsec"], SIGMAS_ARCSEC[sensor], atol=5e-4)
        used = rows[rows["status"] == "accepted"]
        spread = np.sqrt(np.mean(used[["ra_cos_dec_postfit_arcsec",
                                       "dec_postfit_arcsec"]].to_numpy() ** 2))
        # Post-fit residuals of a filter sit a little under the noise (the fit absorbs
        # some); over ~110 values the RMS is known to 7 %: within 0.6 and 1.2 sigma.
        assert 0.6 * SIGMAS_ARCSEC[sensor] < spread < 1.2 * SIGMAS_ARCSEC[sensor], sensor
