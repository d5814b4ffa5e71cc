"""What an :class:`~kiseki.estimation.solve.Estimate` gives a user, as data (no files):
the Earth-fixed track, residuals before and after the fit, per-sensor statistics, the first
point's radiant in DFN's conventions, clock offsets, comparisons with published solutions and
the summary. :mod:`kiseki.io.estimate_products` writes them.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from kiseki._version import __version__
from kiseki.estimation.model import GATED, STATUS_NAMES
from kiseki.estimation.parameters import CLOCK
from kiseki.estimation.solve import Estimate
from kiseki.frames import enu_basis
from kiseki.products.compare import compare_with_solution


@dataclass(frozen=True)
class EstimateProducts:
    """Everything written for one estimate, computed once.

    Arrays are per epoch ``(K, ...)``; residuals ``(K, S, M)`` are in each measurement
    kind's display unit (arcsec on the sky for cameras, degrees for bearings), NaN where a
    sensor has no measurement."""

    estimate: Estimate
    epochs: object  # astropy Time (K,)
    epoch_strings: list[str]
    r_itrs_m: np.ndarray
    v_itrs_m_s: np.ndarray  # Earth-relative velocity in ITRS axes
    v_earth_relative_gcrs_m_s: np.ndarray
    latitude_deg: np.ndarray
    longitude_deg: np.ndarray
    height_m: np.ndarray
    speed_sigma_m_s: np.ndarray
    beta_kg_m2: np.ndarray | None
    beta_sigma_kg_m2: np.ndarray | None
    parameters: dict[str, np.ndarray]  # name and sigma_name -> (K,)
    display_scale: np.ndarray  # rad -> display unit (K, S, M)
    innovation_display: np.ndarray
    innovation_sigma_display: np.ndarray
    postfit_display: np.ndarray
    noise_sigma_display: np.ndarray  # (K, S)
    sensor_statistics: dict
    summary: dict
    solutions: dict = field(default_factory=dict)


#: More than this share of all points rejected by the gate: the estimate is not usable.
REJECTED_MAJORITY = 0.5


def status_of(rejected: int, measurements: int) -> str:
    """``"complete"``, or ``"rejected-majority"`` when most points were rejected."""
    return "rejected-majority" if rejected > REJECTED_MAJORITY * measurements else "complete"


def postfit_residuals(est: Estimate) -> np.ndarray:
    """Observed minus predicted from the reported (smoothed) trajectory ``(K, S, M)`` rad,
    NaN where a sensor has no measurement."""
    obs = est.observations
    meas = est.model.for_observations(obs).measurement
    pred = meas.predict(est.x, obs.site_m, obs.site_axes)
    post = meas.residual(np.where(obs.valid[..., None], obs.values_rad, pred), pred)
    return np.where(obs.valid[..., None], post, np.nan)


def residual_statistics(est: Estimate, postfit_display: np.ndarray | None = None) -> dict:
    """Per sensor: measurements, rejected (and why), points excluded by flag, the RMS of
    the post-fit residuals against the reported trajectory over the accepted points (in the
    kind's display unit, per value on the sky), beside the mean quoted per-point sigma."""
    obs, res = est.observations, est.result
    if postfit_display is None:
        postfit_display = postfit_residuals(est) * _display_scale(est)
    out = {}
    kinds = obs.sensor_kinds
    meas = est.model.for_observations(obs).measurement
    models = meas.models or (None,) * len(obs.sensors)
    for j, s in enumerate(obs.sensors):
        ok = obs.valid[:, j] & (res.status[:, j] != GATED)
        dim = 2 if models[j] is None else models[j].dim
        unit = "arcsec" if models[j] is None else models[j].unit
        vals = postfit_display[ok, j, :dim]
        sig = _sigma_display(obs.sigma_rad[obs.valid[:, j], j], unit)
        rms = float(np.sqrt(np.mean(vals**2))) if ok.any() else None
        mean_sigma = float(np.mean(sig))
        out[s.id] = {
            "kind": kinds[j],
            "unit": unit,
            "measurements": int(np.count_nonzero(obs.valid[:, j])),
            "rejected": int(np.count_nonzero(res.status[:, j] == GATED)),
            "rejected_reason": STATUS_NAMES[GATED],
            "excluded_by_flag": int(est.excluded.get(s.id, 0)),
            f"postfit_rms_{unit}": rms,
            f"mean_sigma_{unit}": mean_sigma,
            "postfit_rms_over_sigma": None if rms is None else rms / mean_sigma,
        }
    return out


def _sigma_display(sigma_rad, unit: str) -> np.ndarray:
    return np.degrees(sigma_rad) * (3600.0 if unit == "arcsec" else 1.0)


def _display_scale(est: Estimate) -> np.ndarray:
    obs = est.observations
    meas = est.model.for_observations(obs).measurement
    pred = meas.predict(est.x, obs.site_m, obs.site_axes)
    return meas.display_scale(np.where(obs.valid[..., None], obs.values_rad, pred))


def _radec_deg(u) -> tuple[float, float]:
    u = np.asarray(u, dtype=float) / np.linalg.norm(u)
    return float(np.degrees(np.arctan2(u[1], u[0])) % 360.0), float(
        np.degrees(np.arcsin(np.clip(u[2], -1.0, 1.0))))


def first_point(earth, t_s, x, p, v_itrs, epoch_utc) -> dict:
    """Where the estimate starts: position, speeds and the radiant (the direction the object
    comes from) in DFN's three conventions: inertial (GCRS, ``ra_eci``), Earth-fixed (ITRS
    axes, Earth-relative velocity, ``ra_ecef``), and local (azimuth east of north and slope
    above the horizon at the point, Earth-relative)."""
    lat, lon, h = earth.geodetic(x[0:3], t_s)
    ra_i, dec_i = _radec_deg(-x[3:6])
    ra_e, dec_e = _radec_deg(-v_itrs)
    e, n, u = enu_basis(lat, lon) @ (-v_itrs / np.linalg.norm(v_itrs))
    return {
        "epoch_utc": epoch_utc,
        "latitude_deg": float(np.degrees(lat)), "longitude_deg": float(np.degrees(lon)),
        "height_m": float(h),
        "sigma_position_m": float(np.sqrt(np.trace(p[0:3, 0:3]))),
        "speed_inertial_m_s": float(np.linalg.norm(x[3:6])),
        "speed_earth_relative_m_s": float(np.linalg.norm(v_itrs)),
        "sigma_velocity_m_s": float(np.sqrt(np.trace(p[3:6, 3:6]))),
        "radiant_ra_eci_deg": ra_i, "radiant_dec_eci_deg": dec_i,
        "radiant_ra_ecef_deg": ra_e, "radiant_dec_ecef_deg": dec_e,
        "radiant_azimuth_deg": float(np.degrees(np.arctan2(e, n)) % 360.0),
        "radiant_slope_deg": float(np.degrees(np.arcsin(np.clip(u, -1.0, 1.0)))),
    }


def rejected_cameras(est: Estimate) -> dict[str, str]:
    """The cameras that took no part in the estimate, each with why: every point rejected
    by the gate, or (from the clock search) lines of sight off the common line."""
    obs, res = est.observations, est.result
    out = {}
    off_line = set(getattr(est.clock_search, "off_line", ()) or ())
    for j, s in enumerate(obs.sensors):
        n = int(np.count_nonzero(obs.valid[:, j]))
        if n and not np.any(obs.valid[:, j] & (res.status[:, j] != GATED)):
            why = f"{n} of {n} points rejected by the innovation gate"
            if s.id in off_line:
                why += "; its lines of sight miss the line the other cameras' meet"
            out[s.id] = why + " (check its station position, clock and angle convention)"
    return out


def usable(est: Estimate, rejected: int | None = None) -> bool:
    """Whether the estimate can be used: at most half of the points rejected, and (for a
    start from the data) two cameras or more with accepted points."""
    obs, res = est.observations, est.result
    if rejected is None:
        rejected = int(np.count_nonzero(res.status == GATED))
    cameras = int(np.count_nonzero(np.any(obs.valid & (res.status != GATED), axis=0)))
    return (status_of(rejected, obs.count) == "complete"
            and cameras >= (2 if est.initial_from_data else 1))


def clock_offsets(est: Estimate) -> dict:
    """Each camera's clock offset with its sigma (s): what the search found before the
    filter plus what the filter refined (``clock_offset:<id>``, its smoothed sigma), or the
    search's alone. Convention: camera clock minus the reference camera's (a camera's time
    tags are the true epochs plus ``offset_s``)."""
    x, p = est.x, est.p
    reg = est.model.config.parameters
    search = est.clock_search
    out = {}
    if search is not None:
        out["reference"] = search.reference
        out["reference_chosen_by"] = search.reference_chosen_by
        applied = search.applied_s
        for i, sid in enumerate(search.sensors):
            if not np.isfinite(search.offset_s[i]):
                continue
            out[sid] = {"offset_s": float(applied.get(sid, 0.0)),
                        "sigma_s": float(search.sigma_s[i]),
                        "search_offset_s": float(search.offset_s[i]),
                        "search_sigma_s": float(search.sigma_s[i]),
                        "applied_before_filter_s": float(applied.get(sid, 0.0))}
            if sid not in applied:  # not applied: the search's figure stands
                out[sid]["offset_s"] = float(search.offset_s[i])
    for name in reg.names:
        if not name.startswith(CLOCK):
            continue
        sid, i = name[len(CLOCK):], reg.index(name)
        # The filter's parameter is "true time = tag + dt": the clock is dt behind.
        refined = -float(x[-1, i])
        base = out.get(sid, {}).get("applied_before_filter_s", 0.0)
        out.setdefault(sid, {})
        out[sid].update({"offset_s": base + refined, "sigma_s": float(np.sqrt(p[-1, i, i])),
                         "filter_refinement_s": refined})
    return out


def derive(est: Estimate, solutions: dict | None = None, command: str | None = None
           ) -> EstimateProducts:
    """Every product of an estimate as data; ``solutions`` maps names to reference
    trajectories (published solutions) to compare with."""
    obs, res, model = est.observations, est.result, est.model
    earth = obs.earth
    x, p = est.x, est.p
    reg = model.config.parameters
    params = {}
    for name in reg.names:
        i = reg.index(name)
        params[name] = x[:, i]
        params[f"sigma_{name}"] = np.sqrt(p[:, i, i])
    epochs = earth.time_frame.to_time(res.t_s)
    strings = earth.time_frame.utc_strings(res.t_s, precision=6)
    m = earth.gcrs_to_itrs(res.t_s)
    r_itrs = np.einsum("kij,kj->ki", m, x[:, 0:3])
    v_er = x[:, 3:6] - np.cross(earth.omega_gcrs_rad_s, x[:, 0:3])
    v_itrs = np.einsum("kij,kj->ki", m, v_er)
    lat, lon, h = earth.geodetic(x[:, 0:3], res.t_s)
    along = v_er / np.linalg.norm(v_er, axis=1)[:, None]
    speed_err = np.sqrt(np.einsum("ki,kij,kj->k", along, p[:, 3:6, 3:6], along))
    ib = reg.index("log_beta")
    beta = None if ib is None else np.exp(x[:, ib])
    beta_sig = None if ib is None else beta * np.sqrt(p[:, ib, ib])
    scale = _display_scale(est)
    post = postfit_residuals(est) * scale
    present = np.where(obs.valid[..., None], scale, np.nan)
    meas = model.for_observations(obs).measurement
    unit_scale = np.array([3600.0 if (mm is None or mm.unit == "arcsec") else 1.0
                           for mm in (meas.models or (None,) * len(obs.sensors))])
    noise = np.degrees(obs.sigma_rad) * unit_scale
    stats = residual_statistics(est, post)
    comparisons = {name: compare_with_solution(est, ref)
                   for name, ref in (solutions or {}).items()}
    products = EstimateProducts(
        est, epochs, strings, r_itrs, v_itrs, v_er, np.degrees(lat), np.degrees(lon), h,
        speed_err, beta, beta_sig, params, scale, res.innovation * present,
        res.innovation_sigma * present, post, noise, stats, {}, comparisons)
    summary = estimate_summary(products, command)
    return EstimateProducts(**{**products.__dict__, "summary": summary})


def estimate_summary(prod: EstimateProducts, command: str | None = None) -> dict:
    """The ``summary.json`` of an estimate."""
    est = prod.estimate
    obs, res = est.observations, est.result
    earth = obs.earth
    x, p = est.x, est.p
    reg = est.model.config.parameters
    flat, fln, fh = earth.geodetic(x[-1, 0:3], res.t_s[-1])
    clocks = clock_offsets(est)
    rejected = int(np.count_nonzero(res.status == GATED))
    out = {
        "kiseki_version": __version__,
        **({"command": command} if command else {}),
        "status": status_of(rejected, obs.count),
        "usable": usable(est, rejected),
        "rejected_cameras": rejected_cameras(est),
        "estimator": est.estimator,
        "initial_epoch_utc": earth.time_frame.utc_strings(0.0, precision=6)[0],
        "initial_state_from": "the data (straight-line fit)" if est.initial_from_data
        else "the initial-state file",
        "first_measurement_utc": prod.epoch_strings[0],
        "last_measurement_utc": prod.epoch_strings[-1],
        "trajectory": est.kind,
        "smoother_iterations": est.smoother_iterations,
        "smoother_converged": est.smoother_converged,
        "estimated_parameters": list(reg.names),
        "measurements": obs.count,
        "rejected_measurements": rejected,
        "sensors": prod.sensor_statistics,
        "first_point": first_point(earth, res.t_s[0], x[0], p[0], prod.v_itrs_m_s[0],
                                   prod.epoch_strings[0]),
        **({"clock_offsets": {
            "convention": "offset_s = camera clock minus the reference camera's clock: "
                          "true time = time tag - offset_s",
            **clocks}} if clocks else {}),
        **({"noise": est.noise.as_dict()} if est.noise is not None else {}),
        "final_state": {
            "epoch_utc": prod.epoch_strings[-1],
            "position_m": x[-1, 0:3].tolist(),
            "velocity_m_s": x[-1, 3:6].tolist(),
            "sigma_position_m": float(np.sqrt(np.trace(p[-1, 0:3, 0:3]))),
            "sigma_velocity_m_s": float(np.sqrt(np.trace(p[-1, 3:6, 3:6]))),
            "latitude_deg": float(np.degrees(flat)),
            "longitude_deg": float(np.degrees(fln)),
            "height_m": float(fh),
            "speed_earth_relative_m_s": float(np.linalg.norm(prod.v_earth_relative_gcrs_m_s[-1])),
        },
    }
    if prod.solutions:
        out["solutions"] = prod.solutions
    return out
