"""Angle corrections against outside authorities, each checked for its direction.

The existing tests checked the size of the EME2000 frame bias, refraction only through
kiseki's own writer and reader, and the clock offset by its magnitude: a correction applied
backwards passed them all. Here:

* the frame bias against astropy (``PrecessedGeocentric(equinox="J2000")``, ERFA) and the
  published offsets of the IERS Conventions (2010), eq. 5.21;
* refraction against astropy's refracted ``AltAz`` (ERFA ``refco``) in Bennett's standard
  atmosphere;
* a camera whose clock runs a known amount behind (or ahead), simulated from the truth
  independently of the measurement model: the filter must recover the offset with its sign.
"""

import csv
import dataclasses
from pathlib import Path

import numpy as np
import pytest
from astropy.time import Time

from kiseki.estimation.ekf import run_ekf
from kiseki.estimation.model import Model
from kiseki.estimation.parameters import CLOCK, ParameterRegistry
from kiseki.ingest import eme2000_to_gcrs as _eme2000_to_gcrs
from kiseki.ingest import geometric_angle_2_deg
from kiseki.measurements import radec
from kiseki.observations import AngleSeries
from kiseki.simulation.simulate import simulate_case, simulate_truth

AUTHORITIES = Path(__file__).parent / "authorities"
MAS = np.radians(1.0 / 3.6e6)


def _rows(name: str) -> list[dict]:
    with open(AUTHORITIES / name, newline="") as fh:
        return list(csv.DictReader(fh))


def _separation_rad(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Angle between ``[ra, dec]`` directions ``(..., 2)`` (rad)."""
    def unit(x):
        return np.stack([np.cos(x[..., 1]) * np.cos(x[..., 0]),
                         np.cos(x[..., 1]) * np.sin(x[..., 0]), np.sin(x[..., 1])], axis=-1)
    ua, ub = unit(a), unit(b)
    return np.arctan2(np.linalg.norm(np.cross(ua, ub), axis=-1), np.sum(ua * ub, axis=-1))


def test_eme2000_frame_bias_matches_astropy():
    rows = _rows("frame_bias_reference.csv")
    epoch = Time([r["epoch_utc"] for r in rows], scale="utc")
    eme = np.radians([[float(r["eme2000_ra_deg"]), float(r["eme2000_dec_deg"])] for r in rows])
    gcrs = np.radians([[float(r["gcrs_ra_deg"]), float(r["gcrs_dec_deg"])] for r in rows])
    got = _eme2000_to_gcrs(eme, epoch.tt)
    sep = _separation_rad(got, gcrs)
    # Measured: 2e-7 mas (the same IAU 2006 bias, applied by astropy); the 12-digit CSV
    # rounds to 4e-9 deg = 0.014 mas. Backwards, the error is twice the bias, ~46 mas.
    assert np.max(sep) < 0.05 * MAS
    # The bias is really there: it moves these directions by 11.5 to 22.8 mas.
    assert np.max(_separation_rad(eme, gcrs)) > 20 * MAS


def test_eme2000_frame_bias_has_the_published_direction():
    """IERS Conventions (2010) eq. 5.21: ICRS RA of the J2000 mean equinox
    ``d_alpha0 = -14.6 mas``; celestial pole offsets ``xi0 = -16.617 mas``,
    ``eta0 = -6.819 mas``. So the GCRS direction RA = Dec = 0 has, in EME2000,
    RA ~ +14.6 mas and Dec ~ xi0; the EME2000 pole lies in GCRS at ``x = xi0``,
    ``y = eta0``."""
    epoch = Time(["2014-11-25T10:00:00"], scale="utc")
    origin_eme = np.array([[14.6 * MAS, -16.617 * MAS]])
    got = _eme2000_to_gcrs(origin_eme, epoch.tt)
    # Bound: the published rounding (0.1 mas on d_alpha0). Measured 2e-4 mas here and 1e-4
    # mas for the pole (second-order terms); a backwards bias gives 44 mas.
    assert _separation_rad(got, np.zeros((1, 2)))[0] < 0.1 * MAS
    x, y = -16.617 * MAS, -6.819 * MAS
    pole_gcrs = np.array([[np.arctan2(y, x), np.pi / 2 - np.hypot(x, y)]])
    got = _eme2000_to_gcrs(np.array([[0.0, np.pi / 2]]), epoch.tt)
    assert _separation_rad(got, pole_gcrs)[0] < 0.1 * MAS


def _azel_series(elevation_deg: np.ndarray, azimuth_deg: np.ndarray) -> AngleSeries:
    n = elevation_deg.size
    return AngleSeries("CAM", "AZEL", Time(["2014-11-25T10:00:00"] * n, scale="utc"),
                       azimuth_deg, elevation_deg, None, np.arange(1, n + 1), "test.ecsv",
                       refracted=True)


def test_refraction_is_removed_as_astropy_refracts():
    rows = [r for r in _rows("refraction_reference.csv")
            if float(r["geometric_elevation_deg"]) >= 10.0]
    apparent = np.array([float(r["apparent_elevation_deg"]) for r in rows])
    geometric = np.array([float(r["geometric_elevation_deg"]) for r in rows])
    azimuth = np.array([float(r["azimuth_deg"]) for r in rows])
    got = geometric_angle_2_deg(_azel_series(apparent, azimuth))
    err_arcsec = (got - geometric) * 3600.0
    # Bennett (1982) states 0.07 arcmin (4.2 arcsec); ERFA's refco model differs from it
    # by the same order at low elevation. Measured from 10 to 89 deg: -6.0 arcsec at 10 deg
    # falling to +0.05 at 89 deg. Refraction added instead of removed errs by twice the
    # refraction: 630 arcsec at 10 deg, 100 arcsec at 40 deg.
    assert np.max(np.abs(err_arcsec)) < 8.0
    # And the correction moves every point down, by about the refraction itself.
    refraction_arcsec = (apparent - geometric) * 3600.0
    np.testing.assert_allclose((apparent - got) * 3600.0, refraction_arcsec, atol=8.0)


def test_refraction_is_not_applied_to_unmarked_files():
    ser = dataclasses.replace(_azel_series(np.array([20.0]), np.array([10.0])),
                              refracted=False)
    assert geometric_angle_2_deg(ser)[0] == 20.0


@pytest.fixture(scope="module")
def clock_case(hayabusa):
    return simulate_case(hayabusa, 1.0, [0], single=True)


@pytest.mark.parametrize("offset_s", [0.2, -0.15])
def test_clock_offset_is_recovered_with_its_sign(hayabusa, clock_case, offset_s):
    """One camera's clock runs ``offset_s`` behind (true time = time tag + offset): its
    picture tagged ``t`` shows the capsule where it was at ``t + offset_s``, seen from where
    the camera was then. The angles are made from the truth trajectory, not from the
    measurement model."""
    obs = clock_case.observations
    earth, j = obs.earth, 1
    taken_s = obs.t_s + offset_s
    truth = simulate_truth(hayabusa, earth, taken_s, np.array([0]))  # run 0's atmosphere
    site = hayabusa.true_site_positions(earth, taken_s)[:, j]
    angles = radec(truth.x[0, :, :3] - site)
    rng = np.random.default_rng(7)
    sigma = obs.sigma_rad[:, j]
    angles[:, 1] += sigma * rng.standard_normal(sigma.size)
    angles[:, 0] = np.mod(angles[:, 0] + sigma * rng.standard_normal(sigma.size)
                          / np.cos(angles[:, 1]), 2.0 * np.pi)
    measured = obs.values_rad.copy()
    measured[:, j] = angles
    name = CLOCK + obs.sensors[j].id
    clock = ParameterRegistry.of(name, **{name: dict(prior_sigma=1.0)})
    config = dataclasses.replace(hayabusa.filter, parameters=ParameterRegistry(
        hayabusa.filter.parameters.parameters + clock.parameters))
    model = Model.build(earth, hayabusa.vehicle, config).for_sensors(
        [s.id for s in obs.sensors])
    init = clock_case.initial
    start = model.initial_state(init.t_s, init.x[:6], init.p[:6, :6])
    res = run_ekf(model, dataclasses.replace(obs, values_rad=measured), start)
    i = config.parameters.index(name)
    est, sig = res.x[-1, i], np.sqrt(res.p[-1, i, i])
    assert np.all(res.status[:, j] == 0)  # every point of the late camera accepted
    assert sig < 0.02 * abs(offset_s)  # 1.8 ms
    # Measured: 0.1942 +- 0.0018 s for 0.2 s, -0.1458 for -0.15 s: 3 % short, because the
    # model moves the capsule by v dt but leaves the camera where it was at the time tag
    # (the site moves ~0.4 km/s in GCRS, the capsule ~10 km/s). With the site also at the
    # tag time the same test gives 0.2007 +- 0.0018 s. A reversed sign gives -offset_s.
    assert est == pytest.approx(offset_s, rel=0.05)
