"""The live landing is ``kiseki land``'s: the same state, options and seed give the same
ellipse and impact epoch; the live default flies the capsule under its parachute in an
uncertain wind (issue 19: the dashboard showed a 36 m wide ellipse twenty minutes early)."""

import json
import time

import pytest

pytest.importorskip("starlette", reason="the serve extra is not installed")
pytest.importorskip("httpx2", reason="Starlette's TestClient needs httpx2 (live-test extra)")

from astropy.time import Time, TimeDelta
from live_helpers import direct_tracker, headers, make_sim, messages, write_campaign
from starlette.testclient import TestClient

from kiseki.cli import main
from kiseki.descent.options import (
    WIND_SIGMA_STILL_AIR_M_S,
    WIND_SIGMA_WITH_FILE_M_S,
    LandingOptions,
)
from kiseki.errors import InputError
from kiseki.io.campaign import read_campaign
from kiseki.io.oem import OemSegment, write_oem
from kiseki.service.app import create_app, predict_summary


@pytest.fixture(scope="module")
def sim(tmp_path_factory):
    return make_sim(tmp_path_factory.mktemp("sim"))


@pytest.fixture(scope="module")
def final(sim):
    """The tracker's last update of the replayed Hayabusa simulation and its Earth."""
    trk = direct_tracker(sim, messages(sim))
    return trk.earth, trk.updates[-1]


@pytest.fixture(scope="module")
def live_default(tmp_path_factory, sim, final):
    """The campaign's landing with nothing but its interval given, on the final state."""
    folder = tmp_path_factory.mktemp("campaign")
    settings = read_campaign(write_campaign(folder, sim, landing="interval_s = 5.0")).landing
    earth, u = final
    return settings, predict_summary(settings, earth, u.t_s, u.x, u.p)


def _land_on(tmp_path, earth, u, *extra) -> dict:
    """``kiseki land`` on the state ``u`` written as an OEM (GCRF, 16 digits)."""
    epoch = earth.time_frame.reference + TimeDelta(u.t_s, format="sec")
    oem = tmp_path / "final.oem"
    write_oem(oem, [OemSegment("HAYABUSA", "HAYABUSA", "EARTH", "GCRF", "UTC", Time([epoch]),
                               u.x[None, :6], u.p[None, :6, :6], Time([epoch]))])
    out = tmp_path / "land"
    assert main(["land", str(oem), "--capsule", "hayabusa", "--out", str(out),
                 "--no-plots", *extra]) == 0
    return json.loads((out / "landing.json").read_text())


def test_the_live_default_is_land_default(live_default):
    settings, _ = live_default
    assert settings.options == LandingOptions()  # every default is kiseki land's


def test_the_live_default_flies_the_parachute_in_an_uncertain_wind(live_default, final):
    _, s = live_default
    earth, u = final
    start_km = earth.height_m(u.x[:3], u.t_s) / 1e3
    descent_min = (Time(s["impact_epoch_utc"]) - Time(s["from_epoch_utc"])).to_value("min")
    # From ~30-40 km: ~5 min ballistic to the ground, 20-25 min under a canopy opened at
    # 10 km sinking at 6 m/s (bodies.HAYABUSA_RECOVERY).
    assert 25.0 < start_km < 50.0
    assert descent_min > 15.0, descent_min
    assert s["method"] == "monte_carlo" and s["samples"] == 1000
    # A 5 m/s wind over 20 minutes under the canopy: kilometres, not the 36 m of still air.
    assert s["semi_minor_3sigma_m"] > 2e3
    assert WIND_SIGMA_STILL_AIR_M_S > 0.0


def test_the_live_landing_is_kiseki_land_on_the_same_state(tmp_path, live_default, final):
    _, live = live_default
    earth, u = final
    land = _land_on(tmp_path, earth, u)
    e3 = land["ellipses"]["3_sigma"]
    # The same draws (seed 0) flown from the same state: the OEM's 16 digits and the one
    # Earth rotation over the arc against the one at the epoch differ by millimetres, far
    # below the ellipse's kilometres (Monte Carlo noise of 1,000 samples: ~2 % of an axis).
    assert live["semi_major_3sigma_m"] == pytest.approx(e3["semi_major_m"], rel=1e-4)
    assert live["semi_minor_3sigma_m"] == pytest.approx(e3["semi_minor_m"], rel=1e-4)
    dt = (Time(live["impact_epoch_utc"]) - Time(land["impact_epoch_utc"])).to_value("s")
    assert abs(dt) < 0.01
    assert land["samples"] == live["samples"] == 1000


def test_the_live_unscented_landing_is_land_unscented(tmp_path, sim, final):
    """Unscented, the same points as land's: 2 D with the wind modes, not 14."""
    earth, u = final
    settings = read_campaign(write_campaign(tmp_path, sim, landing='method = "unscented"')
                             ).landing
    live = predict_summary(settings, earth, u.t_s, u.x, u.p)
    land = _land_on(tmp_path, earth, u, "--method", "unscented")
    assert live["samples"] == land["samples"] > 14
    assert live["semi_major_3sigma_m"] == pytest.approx(
        land["ellipses"]["3_sigma"]["semi_major_m"], rel=1e-4)


def test_the_service_worker_predicts_from_the_final_state(tmp_path, sim, final, live_default):
    """The running service's worker process (t_s and the tracker's Earth rotation passed)
    shows what predict_summary gives on the final state."""
    _, want = live_default
    app = create_app(read_campaign(write_campaign(tmp_path, sim, landing="interval_s = 0.5")))
    msgs = messages(sim)
    final_epoch = final[1].epoch_utc
    with TestClient(app) as client:
        for m in msgs:
            assert client.post("/api/v1/measurements", content=json.dumps(m),
                               headers=headers(m["sensor"])).status_code == 200
        deadline = time.monotonic() + 180.0  # a spawned worker imports kiseki first
        got = None
        while time.monotonic() < deadline:
            got = client.get("/api/v1/state").json().get("landing")
            if got and got["from_epoch_utc"][:23] == final_epoch[:23]:
                break
            time.sleep(0.5)
    assert got and got["from_epoch_utc"][:23] == final_epoch[:23], got
    for key in ("semi_major_3sigma_m", "semi_minor_3sigma_m", "lat_deg", "lon_deg"):
        assert got[key] == pytest.approx(want[key], rel=1e-9), key
    assert got["impact_epoch_utc"] == want["impact_epoch_utc"]


@pytest.mark.parametrize(("landing", "field", "message"), [
    ("samples = 1", "landing.samples", "must be at least 20"),
    ("seed = -1", "landing.seed", "must be at least 0"),
    ("wind_sigma_m_s = 80.0", "landing.wind_sigma_m_s", "must be within 0..50 m/s"),
    ("ground_height_m = 1e5", "landing.ground_height_m", "within -500..9000 m"),
    ('method = "exact"', "landing.method", "unknown method"),
    ('wind = "no-such.csv"', "landing.wind", "file not found"),
    ("mass_kg = 1.0\nno_parachute = 3", "landing.no_parachute", "true or false"),
    ("drag_table = 'hayabusa'", "landing.drag_table", "unknown key"),
])
def test_campaign_landing_faults_are_kiseki_lands(tmp_path, sim, landing, field, message):
    """The [landing] table is checked by the ranges kiseki land uses, located by key."""
    with pytest.raises(InputError) as err:
        read_campaign(write_campaign(tmp_path, sim, landing=landing))
    assert err.value.field == field and message in str(err.value), str(err.value)


def test_campaign_wind_file_is_beside_the_campaign(tmp_path, sim):
    (tmp_path / "wind.csv").write_text("# Height, TempK, Press, RHum, Wind, WDir\n"
                                       "0, 288, 101325, 10, 5, 90\n"
                                       "1000, 281, 89876, 10, 5, 90\n")
    opts = read_campaign(write_campaign(tmp_path, sim, landing='wind = "wind.csv"')
                         ).landing.options
    assert opts.wind == tmp_path / "wind.csv"
    assert opts.wind_sigma == WIND_SIGMA_WITH_FILE_M_S  # kiseki land's default with a file
