"""``kiseki estimate``: the study's filter on measurements a user brings in files.

Files -> :class:`~kiseki.observations.ObservationSet` -> EKF -> products. The reference
epoch (``t_s = 0``) is the initial state's epoch; every measurement must be at or after it.
"""

from __future__ import annotations

import csv
import json
from dataclasses import dataclass
from pathlib import Path

import erfa
import numpy as np

from kiseki.epochs import check_iers_coverage
from kiseki.errors import InputError
from kiseki.estimation.ekf import run_ekf
from kiseki.estimation.model import GATED, STATUS_NAMES, FilterConfig, Model
from kiseki.estimation.sequential import FilterResult
from kiseki.frames import EarthRotation
from kiseki.io.inputs import InitialState, require_known_sensor
from kiseki.io.oem import OemSegment, write_oem
from kiseki.io.tdm import read_tdm
from kiseki.io.trajectory_csv import write_trajectory_csv
from kiseki.measurements import azel_to_radec, radec, radec_to_azel
from kiseki.observations import ObservationSet
from kiseki.sensors import Sensor
from kiseki.vehicle import Vehicle

#: Epochs closer than this are one epoch (s).
EPOCH_TOLERANCE_S = 1e-6


def _eme2000_to_gcrs(radec_rad: np.ndarray, epoch_tt) -> np.ndarray:
    """Apply the 23 mas frame bias: EME2000 (J2000 mean) directions to GCRS axes."""
    rb, _, _ = erfa.bp06(epoch_tt.jd1, epoch_tt.jd2)
    ra, dec = radec_rad[..., 0], radec_rad[..., 1]
    u = np.stack([np.cos(dec) * np.cos(ra), np.cos(dec) * np.sin(ra), np.sin(dec)], axis=-1)
    return radec(u @ rb)  # u_gcrs = rb^T u_j2000 (rows as vectors)


def load_measurements(paths, sensors: tuple[Sensor, ...], earth: EarthRotation,
                      minimum_elevation_deg: float = 0.0) -> ObservationSet:
    """Read TDM files into one :class:`ObservationSet` on the union of their epochs."""
    records = []  # (t_s, sensor index, ra, dec, source, line)
    tf = earth.time_frame
    for path in paths:
        for seg in read_tdm(path):
            j = require_known_sensor(seg.participant, sensors, seg.source,
                                     int(seg.lines[0]) if len(seg.lines) else None)
            check_iers_coverage(seg.epochs, source=seg.source)
            t = tf.from_time(seg.epochs)
            if t[0] < -EPOCH_TOLERANCE_S:
                raise InputError(
                    f"measurement at {seg.epochs[0].isot} UTC precedes the initial state "
                    "epoch; give an initial state at or before the first measurement",
                    source=seg.source, line=int(seg.lines[0]), field="ANGLE_1")
            a1 = np.radians(seg.angle_1_deg)
            a2 = np.radians(seg.angle_2_deg)
            s = sensors[j]
            lat, lon = s.geodetic_at(earth, t)
            if seg.angle_type == "AZEL":
                rd = azel_to_radec(a1, a2, lat, lon, earth, t)
            else:
                rd = np.stack([a1, a2], axis=-1)
                if seg.reference_frame == "EME2000":
                    rd = _eme2000_to_gcrs(rd, seg.epochs.tt)
            el = radec_to_azel(rd, lat, lon, earth, t)[:, 1]
            if np.all(el < np.radians(minimum_elevation_deg)):
                raise InputError(
                    f"every measurement of sensor '{s.id}' points below "
                    f"{minimum_elevation_deg} deg elevation: the site never sees the track "
                    "(wrong site coordinates or wrong sensor id?)",
                    source=seg.source, line=int(seg.lines[0]), field="PARTICIPANT_1")
            for k in range(t.size):
                records.append((t[k], j, rd[k, 0], rd[k, 1], seg.source, int(seg.lines[k])))
    if not records:
        raise InputError("no measurements in the given files")
    records.sort(key=lambda r: (r[0], r[1]))
    times = np.array([r[0] for r in records])
    # Merge epochs within the tolerance.
    new_epoch = np.concatenate([[True], np.diff(times) > EPOCH_TOLERANCE_S])
    epoch_index = np.cumsum(new_epoch) - 1
    t_s = times[new_epoch]
    s_count = len(sensors)
    angles = np.full((t_s.size, s_count, 2), np.nan)
    valid = np.zeros((t_s.size, s_count), dtype=bool)
    for (_, j, ra, dec, source, line), k in zip(records, epoch_index, strict=True):
        if valid[k, j]:
            raise InputError(f"sensor '{sensors[j].id}' has two measurements at one epoch",
                             source=source, line=line, field="ANGLE_1")
        angles[k, j] = (ra, dec)
        valid[k, j] = True
    states = [s.states_gcrs(earth, t_s) for s in sensors]
    site = np.stack([st[0] for st in states], axis=1)
    site_v = np.stack([st[1] for st in states], axis=1)
    sigma = np.broadcast_to(np.array([s.sigma_rad for s in sensors]), valid.shape).copy()
    return ObservationSet(earth, sensors, t_s, site, angles, sigma, valid, site_v)


@dataclass(frozen=True)
class Estimate:
    """The products of one estimation pass."""

    model: Model
    observations: ObservationSet
    result: FilterResult
    vehicle: Vehicle


def estimate(sensors, initial: InitialState, vehicle: Vehicle, tdm_paths,
             config: FilterConfig | None = None, progress=None) -> Estimate:
    """Run the EKF on TDM files (the study's best configuration unless ``config`` says)."""
    check_iers_coverage(initial.epoch)
    earth = EarthRotation.at(initial.epoch)
    obs = load_measurements(tdm_paths, tuple(sensors), earth)
    config = FilterConfig() if config is None else config
    model = Model.build(earth, vehicle, config)
    start = model.initial_state(0.0, initial.x, initial.covariance)
    return Estimate(model, obs, run_ekf(model, obs, start, progress), vehicle)


def write_estimate(est: Estimate, out: str | Path, plots: bool = True) -> list[Path]:
    """Write trajectory.csv, trajectory.oem, residuals.csv, summary.json and plots."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    obs, res, model = est.observations, est.result, est.model
    earth = obs.earth
    written = []
    extra = {}
    reg = model.config.parameters
    for name in reg.names:
        i = reg.index(name)
        extra[name] = res.x[:, i]
        extra[f"sigma_{name}"] = np.sqrt(res.p[:, i, i])
    p = out / "trajectory.csv"
    write_trajectory_csv(p, earth, res.t_s, res.x[:, :6], res.p, extra)
    written.append(p)
    p = out / "trajectory.oem"
    epochs = earth.time_frame.to_time(res.t_s)
    write_oem(p, [OemSegment(
        object_name=est.vehicle.name, object_id=est.vehicle.name, center_name="EARTH",
        ref_frame="GCRF", time_system="UTC", epochs=epochs, states=res.x[:, :6],
        covariances=res.p[:, :6, :6], covariance_epochs=epochs, source=str(p))],
        comments=("kiseki EKF estimate (filtered), GCRS position and velocity",))
    written.append(p)
    # Residuals per measurement (prefit innovations), arcsec on the sky.
    strings = earth.time_frame.utc_strings(res.t_s, precision=6)
    cos_dec = np.cos(obs.radec_rad[..., 1])
    p = out / "residuals.csv"
    with open(p, "w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(["epoch_utc", "sensor", "ra_cos_dec_residual_arcsec", "dec_residual_arcsec",
                    "sigma_arcsec", "nis", "status"])
        for k in range(res.t_s.size):
            for j, s in enumerate(obs.sensors):
                if not obs.valid[k, j]:
                    continue
                dy = np.degrees(res.innovation[k, j]) * 3600.0
                w.writerow([strings[k], s.id, f"{dy[0] * cos_dec[k, j]:.3f}", f"{dy[1]:.3f}",
                            f"{s.sigma_arcsec:.3f}", f"{res.nis_sensor[k, j]:.3f}",
                            STATUS_NAMES[int(res.status[k, j])]])
    written.append(p)
    lat, lon, h = earth.geodetic(res.x[-1, 0:3], res.t_s[-1])
    summary = {
        "initial_epoch_utc": earth.time_frame.utc_strings(0.0, precision=6)[0],
        "first_measurement_utc": strings[0],
        "last_measurement_utc": strings[-1],
        "estimated_parameters": list(reg.names),
        "sensors": {
            s.id: {
                "measurements": int(np.count_nonzero(obs.valid[:, j])),
                "rejected": int(np.count_nonzero(res.status[:, j] == GATED)),
                "rejected_reason": STATUS_NAMES[GATED],
            } for j, s in enumerate(obs.sensors)
        },
        "final_state": {
            "epoch_utc": strings[-1],
            "position_m": res.x[-1, 0:3].tolist(),
            "velocity_m_s": res.x[-1, 3:6].tolist(),
            "sigma_position_m": float(np.sqrt(np.trace(res.p[-1, 0:3, 0:3]))),
            "sigma_velocity_m_s": float(np.sqrt(np.trace(res.p[-1, 3:6, 3:6]))),
            "latitude_deg": float(np.degrees(lat)),
            "longitude_deg": float(np.degrees(lon)),
            "height_m": float(h),
        },
    }
    p = out / "summary.json"
    p.write_text(json.dumps(summary, indent=1) + "\n", encoding="utf-8")
    written.append(p)
    from kiseki.report import plotting_available

    if plots and plotting_available():
        from kiseki.plots import estimate_plots

        to_arcsec = np.degrees(1.0) * 3600.0
        on_sky = np.stack([np.where(obs.valid, cos_dec, np.nan),
                           np.where(obs.valid, 1.0, np.nan)], axis=-1)
        sig = np.array([[s.sigma_arcsec for s in obs.sensors]] * res.t_s.size)
        heights = earth.geodetic(res.x[:, 0:3], res.t_s)[2]
        written += estimate_plots(
            res.t_s - res.t_s[0], np.sqrt(np.trace(res.p[:, 0:3, 0:3], axis1=1, axis2=2)),
            np.sqrt(np.trace(res.p[:, 3:6, 3:6], axis1=1, axis2=2)),
            res.innovation * on_sky * to_arcsec, res.innovation_sigma * on_sky * to_arcsec,
            sig, res.status == GATED, [s.id for s in obs.sensors], heights, out)
    return written
