"""The dashboard in a real browser (Debian's Chromium through chromium-driver and Selenium):
the page loads, the Hayabusa simulation is replayed to the service with ``kiseki replay``,
and the track and the landing ellipses appear; a screenshot is kept in ``.ci/artifacts/``."""

import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest
from live_helpers import free_port, make_sim, start_service, stop_service, write_campaign

pytest.importorskip("uvicorn", reason="the serve extra is not installed")
webdriver = pytest.importorskip("selenium.webdriver",
                                reason="selenium is not installed (live-test extra)")

CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"
DRIVER = shutil.which("chromedriver") or "/usr/bin/chromedriver"
FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
         "--disable-component-update", "--disable-sync", "--no-first-run",
         "--window-size=1400,900")
ARTIFACTS = Path(__file__).resolve().parents[1] / ".ci" / "artifacts"

pytestmark = pytest.mark.skipif(
    not (Path(CHROMIUM).exists() and Path(DRIVER).exists()),
    reason="no browser: install Debian's chromium and chromium-driver "
           "(apt-get install -y chromium chromium-driver) to run the dashboard test")


def _wait(driver, script: str, timeout_s: float):
    """Poll a JavaScript condition (bounded in time); the last value."""
    deadline = time.monotonic() + timeout_s
    value = None
    while time.monotonic() < deadline:
        value = driver.execute_script(script)
        if value:
            return value
        time.sleep(0.2)
    return value


def test_dashboard_shows_track_and_landing_ellipse(tmp_path):
    from selenium.webdriver.chrome.options import Options
    from selenium.webdriver.chrome.service import Service

    sim = make_sim(tmp_path / "sim")
    port = free_port()
    campaign = write_campaign(tmp_path, sim, service=f"port = {port}",
                              landing="interval_s = 1.0")
    campaign.write_text(campaign.read_text().replace("idle_flush_s = 0", "idle_flush_s = 1"))
    proc = start_service(campaign, port, tmp_path / "serve.out")
    opts = Options()
    opts.binary_location = CHROMIUM
    for f in FLAGS:
        opts.add_argument(f)
    driver = webdriver.Chrome(service=Service(executable_path=DRIVER), options=opts)
    try:
        driver.set_page_load_timeout(30)
        driver.get(f"http://127.0.0.1:{port}/")
        assert _wait(driver, "return document.body.dataset.state === 'stale' && "
                             "document.querySelectorAll('path.leaflet-interactive, "
                             "svg path').length > 0", 20), "the page did not load its map"
        replay = subprocess.run(
            [sys.executable, "-m", "kiseki", "replay", str(sim / "measurements.jsonl"),
             "--to", f"http://127.0.0.1:{port}", "--token-file", str(campaign),
             "--speed", "20x"], capture_output=True, text=True, timeout=120,
            env={**os.environ,
                 "PYTHONPATH": str(Path(__file__).resolve().parents[1] / "src")})
        assert replay.returncode == 0, replay.stderr
        points = _wait(driver, "return Number(document.body.dataset.trackPoints || 0) > 40 "
                               "&& document.body.dataset.landing === 'yes' "
                               "&& document.body.dataset.trackPoints", 60)
        assert points, "no track and landing on the page"
        track_d = driver.execute_script(
            "const p = document.querySelector('path.kiseki-track'); "
            "return p ? p.getAttribute('d') : null;")
        assert track_d and "L" in track_d  # drawn (Leaflet simplifies a straight track)
        ellipses = driver.execute_script(
            "return Array.from(document.querySelectorAll('path.kiseki-ellipse'))"
            ".map(p => p.getAttribute('d') || '').filter(d => d.length > 20).length;")
        assert ellipses == 3
        landing = driver.find_element("id", "landing").text
        assert "°" in landing
        ARTIFACTS.mkdir(parents=True, exist_ok=True)
        driver.save_screenshot(str(ARTIFACTS / "live-dashboard.png"))
        # no data for a while: the stale indicator comes on (bounded wait)
        assert _wait(driver, "return document.body.dataset.state === 'stale'", 15)
        assert "STALE" in driver.find_element("id", "banner").text
    finally:
        driver.quit()
        stop_service(proc)
