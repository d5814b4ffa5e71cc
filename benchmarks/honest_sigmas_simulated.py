"""Honest sigmas on simulated events (issue 21): the simulated five-network fireball, many
noise realisations, each camera's calibration wrong by a pointing error of the size kiseki
assumes (``kiseki.estimation.systematic``: 1-sigma over sqrt(2) of the camera's per-point
sigma where its file writes errors, of its network's calibration accuracy where it does
not, per component), by default a rigid turn of the camera about an axis across its mean
line of sight (``--pointing rotation``: with roll and a walk over the track), written as
GFE files and run
through ``kiseki estimate``'s path with its default settings (the same as on real events).
Draws of the model's size make this a check that the estimator carries its error model
consistently, not that the model is right (the real events check that); the rigid turn's
shape is not the model's (one offset along each point's RA and Dec axes, walking), which is
what issue 21 found carries the excess NEES (docs/fireballs.md). ``--event hard`` and
``--event partial`` run issue 20's two events instead, as they are made for its clocks (the
events issue 21's figure names), judged on the reference camera's clock.

Printed: per realisation and summarised, the normalised errors against the truth at the
first point (Earth-relative speed; the radiant as a Mahalanobis distance on its 2 dof; the
semi-major axis from 1000 draws of the covariance) and the position NEES over the arc.
Consistent sigmas give an RMS normalised error in [0.86, 1.14] (the issue's band for 100
realisations) and a mean NEES inside its chi-square band.

    python benchmarks/honest_sigmas_simulated.py --runs 100          # about 20 min, 2 cores
    python benchmarks/honest_sigmas_simulated.py --runs 10 --pointing none
    python benchmarks/honest_sigmas_simulated.py --event hard --runs 100     # issue 20's events
    python benchmarks/honest_sigmas_simulated.py --event partial --runs 100
"""

from __future__ import annotations

import argparse
import tempfile
import time
import warnings
from dataclasses import replace

import numpy as np
from astropy import units as u
from scipy.spatial.transform import Rotation

from kiseki.apps.estimate import estimate_files
from kiseki.estimation.consistency import chi2_quantile
from kiseki.estimation.systematic import DEFAULT_ACCURACY, MIN_SPAN_S, NETWORK_ACCURACY
from kiseki.orbit import meteor_orbit, sample_meteor_orbit
from kiseki.simulation_fireball import (
    FIVE_NETWORKS,
    simulate_five_network_event,
    write_five_network_event,
)
from kiseki.simulation_hard import partial_view_event, simulate_hard_event

SECONDS_PER_ARCSEC = 1.0 / 3600.0


def calibration_arcsec(camera) -> float:
    """The camera's calibration accuracy on the sky as kiseki assumes it: its per-point
    sigma if its file writes errors, else its network's accuracy."""
    if camera.writes_errors:
        return camera.sigma_arcsec
    return NETWORK_ACCURACY.get(camera.software.upper(), DEFAULT_ACCURACY).arcsec


def rotation_pointing(cams, seed: int, rng):
    """Each camera turned by a rotation with roll, walking: its rotation vector normal with
    1-sigma over sqrt(2) of its calibration accuracy per GCRS component, walking so that
    over the camera's span it adds that variance again (the span from the same event drawn
    without errors: the frames do not depend on them). The error model of issue 21's
    rotation experiment (commit 22100c6, reverted: see docs/fireballs.md), not main's."""
    plain = simulate_five_network_event(seed=seed, cameras=cams)
    out = []
    for c, epochs in zip(cams, plain.true_epochs, strict=True):
        s = calibration_arcsec(c) / np.sqrt(2.0) * SECONDS_PER_ARCSEC  # deg per component
        w = rng.normal(0.0, s, 3)
        span = max(float(np.ptp((epochs - epochs[0]).sec)), MIN_SPAN_S)
        out.append(replace(c, pointing_deg=float(np.linalg.norm(w)),
                           pointing_axis=tuple(w / np.linalg.norm(w)),
                           pointing_walk_deg=s / np.sqrt(span)))
    return tuple(out)


def five_network(seed: int, pointing: str):
    """The five-network event with each camera's calibration wrong as ``pointing`` says."""
    rng = np.random.default_rng(10_000 + seed)
    cams = FIVE_NETWORKS
    if pointing == "rigid":  # |b| of a 2-D normal with sigma / sqrt(2) per component
        cams = tuple(replace(c, pointing_deg=float(
            rng.rayleigh(calibration_arcsec(c) / np.sqrt(2.0)) * SECONDS_PER_ARCSEC))
            for c in cams)
    elif pointing == "rotation":
        cams = rotation_pointing(cams, seed, rng)
    return simulate_five_network_event(seed=seed, cameras=cams)


#: The simulated events by name: ``five`` (this study's, pointing errors as ``--pointing``
#: says) and issue 20's two, as they are made for its clocks (``--pointing`` does not
#: apply: ``hard`` has CAMS's 0.2 deg, ``partial`` none).
EVENTS = {"five": five_network,
          "hard": lambda seed, pointing: simulate_hard_event(seed),
          "partial": lambda seed, pointing: partial_view_event(seed)}


def reference_clock(event, reference: str | None, t0) -> tuple[float, float]:
    """The reference camera's clock error (its tags minus true UTC) as ``(offset at t0 (s),
    rate (s/s))``, a straight line fitted to its rows; ``(0, 0)`` where the event has no
    timing errors or no reference was chosen."""
    if not event.timing_error_s or reference is None:
        return 0.0, 0.0
    j = [c.camera_id for c in event.cameras].index(reference)
    err = event.timing_error_s[j]
    tags = (event.true_epochs[j] - t0).to_value("s") + err
    rate, lag = np.polyfit(tags, err, 1)
    return float(lag), float(rate)


def one_run(seed: int, pointing: str, event_name: str = "five") -> dict:
    event = EVENTS[event_name](seed, pointing)
    with tempfile.TemporaryDirectory() as tmp:
        files = [f for f in write_five_network_event(event, tmp) if f.suffix == ".ecsv"]
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            est = estimate_files(None, None, None, files)
    earth = est.observations.earth
    # The estimate's epochs are its reference camera's tags (its clock is the time base, by
    # convention): the truth is compared at the true epochs they stand for, through the
    # reference's clock error fitted as an offset and a rate over its rows (the hard event's
    # RMS camera runs 2 ms/s fast; jitter and the trend's wander left out), the velocity in
    # its seconds.
    t = est.observations.t_s
    labels = earth.time_frame.to_time(t)
    lag, rate = reference_clock(event, est.clock_search.reference
                                if est.clock_search is not None else None, labels[0])
    since = (labels - labels[0]).to_value("s")
    clock_error = lag + rate * since
    epochs = labels - clock_error * u.s
    true_s = (epochs - event.epochs[0]).to_value("s")
    inside = (true_s >= 0.0) & (true_s <= (event.epochs[-1] - event.epochs[0]).to_value("s"))
    rows = np.flatnonzero(inside)
    truth = event.truth_at(epochs[rows])
    truth[:, 3:6] *= 1.0 - rate
    # And on the Earth as it stood at those tags: every station and the Earth-fixed
    # geometry are where the Earth had turned to by then (the reference 0.6 s off turns
    # GCRS by 9 arcsec about the pole, 200-300 m at the track), so the truth is turned with
    # it: the same Earth-fixed trajectory, which is what the estimate can know.
    turn = Rotation.from_rotvec(np.outer(clock_error[rows], earth.omega_gcrs_rad_s))
    truth = np.concatenate([turn.apply(truth[:, :3]), turn.apply(truth[:, 3:6])], axis=1)
    dx = est.x[rows, :3] - truth[:, :3]
    p = est.p[rows, :3, :3]
    nees = np.einsum("ki,ki->k", dx, np.linalg.solve(p, dx[..., None])[..., 0])
    k = int(rows[0])
    om = earth.omega_gcrs_rad_s
    r_t, v_t = truth[0, :3], truth[0, 3:6]
    x = est.x[k]
    v_e, v_te = x[3:6] - np.cross(om, x[:3]), v_t - np.cross(om, r_t)
    s_e, s_t = np.linalg.norm(v_e), np.linalg.norm(v_te)
    uv = v_e / s_e
    pv = est.p[k, 3:6, 3:6]
    z_speed = (s_e - s_t) / np.sqrt(uv @ pv @ uv)
    across = np.eye(3) - np.outer(uv, uv)
    d = across @ (uv - v_te / s_t)
    w, vec = np.linalg.eigh(across @ pv @ across / s_e**2)
    m2 = float(np.sum((vec[:, 1:].T @ d) ** 2 / w[1:]))
    epoch = epochs[k]  # both orbits at the true epoch
    got = sample_meteor_orbit(epoch, x, est.p[k], samples=1000, seed=seed)
    a_true = meteor_orbit(epoch, r_t, v_t).as_dict()["a_au"]
    z_a = (got.nominal.as_dict()["a_au"] - a_true) / got.sigma["a_au"]
    return {"nees": nees, "z_speed": float(z_speed), "m2_radiant": m2, "z_a": float(z_a)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=20)
    ap.add_argument("--first", type=int, default=0, help="the first realisation's number "
                    "(runs are independent: split a long study into parts)")
    ap.add_argument("--event", choices=sorted(EVENTS), default="five",
                    help="five: the five-network event with calibration errors as "
                    "--pointing says (the default); hard, partial: issue 20's events")
    ap.add_argument("--pointing", choices=("rigid", "rotation", "none"), default="rigid",
                    help="each camera's pointing error: a rigid turn about an axis across "
                    "its mean line of sight, Rayleigh angle with 1-sigma over sqrt(2) of its "
                    "calibration accuracy per component (the default, as before); a "
                    "rotation with roll, walking over the track; or none")
    args = ap.parse_args()
    t0 = time.perf_counter()
    rows = []
    for seed in range(args.first, args.first + args.runs):
        r = one_run(seed, args.pointing, args.event)
        rows.append(r)
        print(f"run {seed:3d}: NEES/3 {np.mean(r['nees']) / 3:6.2f}  "
              f"speed {r['z_speed']:+6.2f} sigma  "
              f"radiant M^2 {r['m2_radiant']:6.2f}  a {r['z_a']:+6.2f} sigma  "
              f"({time.perf_counter() - t0:.0f} s)", flush=True)
    nees = np.concatenate([r["nees"] for r in rows])
    lo, hi = chi2_quantile(0.025, 3), chi2_quantile(0.975, 3)
    rms = {name: float(np.sqrt(np.mean([r[name] ** 2 for r in rows])))
           for name in ("z_speed", "z_a")}
    rad = float(np.sqrt(np.mean([r["m2_radiant"] for r in rows]) / 2.0))
    print(f"\n{len(rows)} realisations of the {args.event} event"
          + (f", pointing errors {args.pointing}" if args.event == "five" else "") + "; "
          f"{time.perf_counter() - t0:.0f} s")
    print(f"RMS normalised error: speed {rms['z_speed']:.2f}, radiant {rad:.2f} "
          f"(sqrt(mean M^2 / 2)), semi-major axis {rms['z_a']:.2f}  (band [0.86, 1.14])")
    print(f"position NEES over every epoch of every run: mean {nees.mean():.2f} (3 for a "
          f"consistent estimator), {np.mean((nees >= lo) & (nees <= hi)):.1%} inside the "
          f"two-sided 95 % chi-square(3) interval [{lo:.2f}, {hi:.2f}]")


if __name__ == "__main__":
    main()
