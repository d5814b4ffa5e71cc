"""``kiseki estimate``: the study's filter on measurements a user brings in files.

Files -> :class:`~kiseki.observations.ObservationSet` -> EKF -> products. The reference
epoch (``t_s = 0``) is the initial state's epoch; every measurement must be at or after it.
"""

from __future__ import annotations

import csv
import dataclasses
import json
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import erfa
import numpy as np

from kiseki.epochs import check_iers_coverage
from kiseki.errors import InputError
from kiseki.estimation.ekf import run_ekf
from kiseki.estimation.model import GATED, STATUS_NAMES, FilterConfig, Model
from kiseki.estimation.parameters import CLOCK, ParameterRegistry
from kiseki.estimation.sequential import FilterResult
from kiseki.estimation.smoother import SmootherResult, iterated_smooth
from kiseki.frames import EarthRotation
from kiseki.io.inputs import InitialState, require_known_sensor
from kiseki.io.oem import OemSegment, write_oem
from kiseki.io.tdm import read_tdm
from kiseki.io.trajectory_csv import write_trajectory_csv
from kiseki.measurements import azel_to_radec, radec, radec_to_azel
from kiseki.observations import AngleSeries, ObservationSet
from kiseki.sensors import Sensor
from kiseki.vehicle import Vehicle

#: Epochs closer than this are one epoch (s).
EPOCH_TOLERANCE_S = 1e-6


def _eme2000_to_gcrs(radec_rad: np.ndarray, epoch_tt) -> np.ndarray:
    """Apply the 23 mas frame bias: EME2000 (J2000 mean) directions to GCRS axes."""
    # The bias matrix is constant; bp06 returns one per epoch, take the first.
    rb = np.reshape(erfa.bp06(np.ravel(epoch_tt.jd1)[0], np.ravel(epoch_tt.jd2)[0])[0], (3, 3))
    ra, dec = radec_rad[..., 0], radec_rad[..., 1]
    u = np.stack([np.cos(dec) * np.cos(ra), np.cos(dec) * np.sin(ra), np.sin(dec)], axis=-1)
    return radec(u @ rb)  # u_gcrs = rb^T u_j2000 (rows as vectors)


def bennett_refraction_deg(apparent_elevation_deg) -> np.ndarray:
    """Atmospheric refraction (deg) at an apparent elevation, Bennett (1982), standard
    atmosphere (1010 hPa, 10 C): ``R = cot(h + 7.31 / (h + 4.4))`` arcmin."""
    h = np.asarray(apparent_elevation_deg, dtype=float)
    return 1.0 / np.tan(np.radians(h + 7.31 / (h + 4.4))) / 60.0


def geometric_angle_2_deg(ser: AngleSeries) -> np.ndarray:
    """Dec, or the elevation with refraction removed when the file's are apparent."""
    if ser.kind == "AZEL" and ser.refracted:
        return ser.angle_2_deg - bennett_refraction_deg(ser.angle_2_deg)
    return np.asarray(ser.angle_2_deg, dtype=float)


def write_measurements_tdm(path: str | Path, series: list[AngleSeries],
                           object_name: str = "UNKNOWN") -> None:
    """The measurements an estimate used as one CCSDS TDM, a segment per file and camera,
    in their own convention (Az/El refraction-free, RA/Dec in their frame)."""
    from kiseki.io.tdm import TdmSegment, write_tdm

    segs = [TdmSegment.create(
        s.sensor_id, s.kind, s.epochs, s.angle_1_deg, geometric_angle_2_deg(s),
        reference_frame=None if s.kind == "AZEL" else
        ("EME2000" if s.frame == "EME2000" else "GCRF"),
        metadata={"PARTICIPANT_2": object_name}) for s in series]
    write_tdm(path, segs, comments=(
        "kiseki estimate: the measurements used (points flagged exclude left out)",
        "AZEL: topocentric, azimuth east of north, refraction-free; RADEC: topocentric",
        "per-point sigmas are not carried by TDM: see sensors_used.toml or the source files"))


def tdm_series(path) -> list[AngleSeries]:
    """A TDM file's segments as :class:`AngleSeries` (one per segment)."""
    return [AngleSeries(seg.participant, seg.angle_type, seg.epochs, seg.angle_1_deg,
                        seg.angle_2_deg, None, np.asarray(seg.lines), seg.source,
                        frame="EME2000" if seg.reference_frame == "EME2000" else "GCRS")
            for seg in read_tdm(path)]


def read_measurement_files(paths, refracted=()) -> list[AngleSeries]:
    """Any mix of CCSDS TDM, fireball-network ECSV and JSON-lines files, by content.

    ``refracted`` is a per-file setting: the files named in it hold Az/El whose elevations
    are apparent (refraction included), which is removed (Bennett 1982) before use;
    ``True`` marks every file. Default: every Az/El is refraction-free, as the positions of
    an all-sky camera calibrated against catalogue stars are (DFN's files are).
    """
    from kiseki.io.ecsv import read_fireball_ecsv
    from kiseki.io.jsonl import read_jsonl

    paths = [Path(p) for p in paths]
    if refracted is True or refracted is False:
        marked = {p.resolve() for p in paths} if refracted else set()
    else:
        marked = {Path(p).resolve() for p in refracted}
        unknown = [str(p) for p in refracted
                   if Path(p).resolve() not in {q.resolve() for q in paths}]
        if unknown:
            raise InputError(f"--refracted names {', '.join(sorted(unknown))}, which is not "
                             "among the measurement files")
    series = []
    for p in paths:
        try:
            head = p.read_text(encoding="utf-8-sig", errors="replace")[:400]
        except OSError as exc:
            raise InputError(f"cannot read file ({exc})", source=p) from exc
        if head.lstrip().startswith("# %ECSV"):
            got = [read_fireball_ecsv(p)]
        elif "CCSDS_TDM_VERS" in head:
            got = tdm_series(p)
        elif head.lstrip().startswith("{"):
            got = read_jsonl(p)
        else:
            raise InputError("not a recognised measurement file (expected CCSDS TDM in KVN, "
                             "astropy ECSV, or one JSON object per line)", source=p)
        if p.resolve() in marked:
            if refracted is not True and not any(s.kind == "AZEL" for s in got):
                raise InputError("marked refracted, but its angles are not Az/El (refraction "
                                 "applies to elevations)", source=p)
            got = [dataclasses.replace(s, refracted=True) if s.kind == "AZEL" else s
                   for s in got]
        series.extend(got)
    if not series:
        raise InputError("no measurements in the given files")
    return series


def drop_excluded(series: list[AngleSeries]) -> tuple[list[AngleSeries], dict[str, int]]:
    """Leave out the points their files flag ``exclude``, with a warning naming the rows;
    returns the kept series and the count left out per sensor."""
    kept, counts = [], {}
    for s in series:
        ex = s.excluded()
        if ex.any():
            rows = ", ".join(str(r) for r in s.rows[ex][:5]) + (" ..." if ex.sum() > 5 else "")
            warnings.warn(f"{s.source}: {int(ex.sum())} point(s) of sensor '{s.sensor_id}' "
                          f"flagged exclude (rows {rows}); left out", stacklevel=2)
            counts[s.sensor_id] = counts.get(s.sensor_id, 0) + int(ex.sum())
            s = s.take(~ex)
        if len(s.rows):
            kept.append(s)
    if not kept:
        raise InputError("every measurement is flagged exclude: nothing to estimate")
    return kept, counts


#: Two positions given for one station further apart than this are a conflict (m).
STATION_TOLERANCE_M = 10.0


def _station_gap_m(a: Sensor, b: Sensor) -> float:
    if a.moving or b.moving:
        return 0.0
    from kiseki.frames import geodetic_to_itrs

    ra, rb = (geodetic_to_itrs(s.latitude_rad, s.longitude_rad, s.height_m) for s in (a, b))
    return float(np.linalg.norm(ra - rb))


def merge_sensors(sensors, series: list[AngleSeries]) -> tuple[Sensor, ...]:
    """The sensors of a sensors file plus the stations that files carry (ECSV meta).

    A sensors-file entry wins over a file's own station (with a warning when they differ by
    more than 10 m); two files that place one camera at different stations are an error."""
    given = {s.id: s for s in sensors or ()}
    carried: dict[str, tuple[Sensor, str]] = {}
    for s in series:
        if s.sensor is None:
            continue
        sid = s.sensor.id
        if sid in given:
            gap = _station_gap_m(given[sid], s.sensor)
            if gap > STATION_TOLERANCE_M:
                warnings.warn(f"{s.source}: its station for '{sid}' is {gap:.0f} m from the "
                              "sensors file's; using the sensors file", stacklevel=2)
        elif sid in carried:
            gap = _station_gap_m(carried[sid][0], s.sensor)
            if gap > STATION_TOLERANCE_M:
                raise InputError(f"camera '{sid}' is at a station {gap:.0f} m from the one "
                                 f"{carried[sid][1]} gives it; one camera id, one station "
                                 "(rename one, or fix its obs_latitude / obs_longitude / "
                                 "obs_elevation)", source=s.source, field=s.id_field)
        else:
            carried[sid] = (s.sensor, s.source)
    return tuple(given.values()) + tuple(c[0] for c in carried.values())


def load_measurements(series: list[AngleSeries], sensors: tuple[Sensor, ...],
                      earth: EarthRotation, minimum_elevation_deg: float = 0.0
                      ) -> ObservationSet:
    """Put angle series on the union of their epochs as one :class:`ObservationSet`."""
    records = []  # (t_s, sensor index, ra, dec, sigma_rad, source, line)
    tf = earth.time_frame
    for ser in series:
        j = require_known_sensor(ser.sensor_id, sensors, ser.source,
                                 int(ser.rows[0]) if len(ser.rows) else None, ser.id_field)
        check_iers_coverage(ser.epochs, source=ser.source)
        t = tf.from_time(ser.epochs)
        if t[0] < -EPOCH_TOLERANCE_S:
            raise InputError(
                f"measurement at {ser.epochs[0].utc.isot} UTC precedes the initial state "
                "epoch; give an initial state at or before the first measurement",
                source=ser.source, line=int(ser.rows[0]))
        a1 = np.radians(ser.angle_1_deg)
        a2 = np.radians(geometric_angle_2_deg(ser))
        s = sensors[j]
        lat, lon = s.geodetic_at(earth, t)
        if ser.kind == "AZEL":
            rd = azel_to_radec(a1, a2, lat, lon, earth, t)
        else:
            rd = np.stack([a1, a2], axis=-1)
            if ser.frame == "EME2000":
                rd = _eme2000_to_gcrs(rd, ser.epochs.tt)
        el = radec_to_azel(rd, lat, lon, earth, t)[:, 1]
        below = el < np.radians(minimum_elevation_deg)
        if np.all(below):
            raise InputError(
                f"every measurement of sensor '{s.id}' points below "
                f"{minimum_elevation_deg} deg elevation: the site never sees the track "
                "(wrong site coordinates or wrong sensor id?)",
                source=ser.source, line=int(ser.rows[0]), field=ser.id_field)
        if np.any(below):
            warnings.warn(f"{ser.source}: {np.count_nonzero(below)} point(s) of sensor "
                          f"'{s.id}' below the horizon (rows "
                          f"{', '.join(str(r) for r in ser.rows[below][:5])}); kept",
                          stacklevel=2)
        sig = (np.full(t.size, s.sigma_rad) if ser.sigma_arcsec is None
               else np.radians(np.asarray(ser.sigma_arcsec) / 3600.0))
        for k in range(t.size):
            records.append((t[k], j, rd[k, 0], rd[k, 1], sig[k], ser.source,
                            int(ser.rows[k])))
    records.sort(key=lambda r: (r[0], r[1]))
    times = np.array([r[0] for r in records])
    new_epoch = np.concatenate([[True], np.diff(times) > EPOCH_TOLERANCE_S])
    epoch_index = np.cumsum(new_epoch) - 1
    t_s = times[new_epoch]
    s_count = len(sensors)
    angles = np.full((t_s.size, s_count, 2), np.nan)
    sigma = np.broadcast_to(np.array([s.sigma_rad for s in sensors]),
                            (t_s.size, s_count)).copy()
    valid = np.zeros((t_s.size, s_count), dtype=bool)
    first: dict[tuple[int, int], tuple[str, int]] = {}
    for (_, j, ra, dec, sg, source, line), k in zip(records, epoch_index, strict=True):
        if valid[k, j]:
            other = first[(k, j)]
            when = tf.to_time(t_s[k]).utc
            when.precision = 6
            raise InputError(f"sensor '{sensors[j].id}' has two measurements at {when.isot} "
                             f"UTC (the other: {other[0]}:{other[1]}); the same data given "
                             "twice?", source=source, line=line)
        first[(k, j)] = (source, line)
        angles[k, j] = (ra, dec)
        sigma[k, j] = sg
        valid[k, j] = True
    used = valid.any(axis=0)
    states = [s.states_gcrs(earth, t_s) for s in sensors]
    site = np.stack([st[0] for st in states], axis=1)
    site_v = np.stack([st[1] for st in states], axis=1)
    obs = ObservationSet(earth, sensors, t_s, site, angles, sigma, valid, site_v)
    return obs.take_sensors(np.flatnonzero(used)) if not used.all() else obs


@dataclass(frozen=True)
class Estimate:
    """The products of one estimation pass (filter, and smoother unless switched off)."""

    model: Model
    observations: ObservationSet
    result: FilterResult
    vehicle: Vehicle
    smoothed: SmootherResult | None = None
    initial_from_data: bool = False
    excluded: dict = field(default_factory=dict)  # sensor id -> points flagged exclude
    series: tuple = ()  # the AngleSeries used, as read
    smoother_iterations: int = 0  # passes of the iterated smoother (0: filtered only)
    smoother_converged: bool | None = None

    @property
    def x(self) -> np.ndarray:
        """The product trajectory ``(K, n)``: smoothed when there is a smoother pass."""
        return self.result.x if self.smoothed is None else self.smoothed.x

    @property
    def p(self) -> np.ndarray:
        return self.result.p if self.smoothed is None else self.smoothed.p


#: The default object for files without a vehicle: a meteoroid of beta = 100 kg/m^2.
FIREBALL = Vehicle(100.0, 1.0, 1.0, 0.0, "FIREBALL")


def estimate(sensors, initial: InitialState | None, vehicle: Vehicle | None, paths,
             config: FilterConfig | None = None, progress=None, smooth: bool = True,
             refracted=(), clock_offsets: bool = False) -> Estimate:
    """Run the EKF (then the iterated smoother) on measurement files.

    With the smoother, ``result`` is its last pass (the EKF relinearised about the smoothed
    trajectory): its innovations and gate decisions go with the written trajectory.

    Without ``initial``, the initial state comes from the data alone (straight-line fit of
    the lines of sight, two stations or more). Without ``vehicle``, the object is a
    fireball of unknown make: ``ln(beta)`` is estimated (unless ``config`` says otherwise).
    ``clock_offsets`` estimates a constant clock offset for every sensor but the first (the
    time reference). ``refracted`` names the files whose Az/El elevations are apparent
    (see :func:`read_measurement_files`).
    """
    series = read_measurement_files(paths, refracted=refracted)
    sensors = merge_sensors(sensors, series)
    series, excluded = drop_excluded(series)
    firsts = [s.epochs.utc[0] for s in series]
    first = firsts[int(np.argmin([(f - firsts[0]).to_value("s") for f in firsts]))]
    reference = initial.epoch if initial is not None else first
    check_iers_coverage(reference)
    earth = EarthRotation.at(reference)
    obs = load_measurements(series, tuple(sensors), earth)
    from_data = initial is None
    if from_data:
        from kiseki.estimation.initial import initial_state_from_lines

        x0, p0 = initial_state_from_lines(obs)
        initial = InitialState(earth.time_frame.to_time(obs.t_s[0]), x0, p0)
    if vehicle is None:
        vehicle = FIREBALL
        if config is None:
            config = FilterConfig(parameters=ParameterRegistry.of("log_beta"))
    config = FilterConfig() if config is None else config
    if clock_offsets:
        extra = ParameterRegistry.of(*(CLOCK + s.id for s in obs.sensors[1:]))
        config = dataclasses.replace(config, parameters=ParameterRegistry(
            config.parameters.parameters + extra.parameters))
    model = Model.build(earth, vehicle, config).for_sensors([s.id for s in obs.sensors])
    t0 = float(earth.time_frame.from_time(initial.epoch))
    start = model.initial_state(t0, initial.x, initial.covariance)
    lead = float(obs.t_s[0] - t0)
    if lead > MAX_LEAD_S:
        raise InputError(f"the initial state is {lead / 3600:.1f} h before the first "
                         f"measurement; give one within {MAX_LEAD_S / 3600:g} h of the data "
                         "(kiseki propagates it through the atmosphere)", field="epoch_utc")
    result = run_ekf(model, obs, start, progress)
    _require_finite(result, obs, earth)
    smoothed, iterations, smoother_converged = None, 0, None
    if smooth:
        it = iterated_smooth(model, obs, start, first=result)
        result, smoothed, iterations = it.result, it.smoothed, it.iterations
        smoother_converged = bool(np.all(it.converged))
        if not np.all(it.converged):
            warnings.warn(f"the iterated smoother stopped after {it.iterations} passes before "
                          f"converging (last change {float(np.max(it.last_change_sigma)):.2g} "
                          "sigma); the trajectory is the last pass", stacklevel=2)
    _warn_rejected_cameras(obs, result, series)
    return Estimate(model, obs, result, vehicle, smoothed, from_data, excluded,
                    tuple(series), iterations, smoother_converged)


#: A camera with more than this share of its points rejected gets a warning.
REJECTED_SHARE_WARNING = 0.1
#: The latest an initial state may precede the first measurement (s).
MAX_LEAD_S = 6 * 3600.0


def _require_finite(result, obs: ObservationSet, earth) -> None:
    bad = ~np.all(np.isfinite(result.x), axis=-1)
    if bad.any():
        k = int(np.argmax(bad))
        when = earth.time_frame.utc_strings(obs.t_s[k], precision=3)[0]
        raise InputError(f"the filter diverged (no finite state from {when} UTC): check the "
                         "initial state (epoch, position, velocity), the stations and the "
                         "clocks")


def _warn_rejected_cameras(obs: ObservationSet, result, series) -> None:
    for j, s in enumerate(obs.sensors):
        n = int(np.count_nonzero(obs.valid[:, j]))
        r = int(np.count_nonzero(result.status[:, j] == GATED))
        if n and r > REJECTED_SHARE_WARNING * n:
            files = ", ".join(sorted({str(a.source) for a in series if a.sensor_id == s.id}))
            warnings.warn(f"sensor '{s.id}' ({files}): {r} of {n} points rejected by the "
                          "innovation gate; check its station position, its clock, the angle "
                          "convention, and the initial state", stacklevel=2)


def write_kml(path: str | Path, name: str, latitude_deg, longitude_deg, height_m,
              stations=()) -> None:
    """The track as a KML LineString (absolute altitude) with the stations as placemarks."""
    from xml.sax.saxutils import escape

    coords = " ".join(f"{lo:.7f},{la:.7f},{h:.1f}" for la, lo, h in
                      zip(latitude_deg, longitude_deg, height_m, strict=True))
    marks = "".join(
        f"<Placemark><name>{escape(s.id)}</name><Point><coordinates>{s.longitude_deg:.7f},"
        f"{s.latitude_deg:.7f},{s.height_m:.1f}</coordinates></Point></Placemark>"
        for s in stations)
    Path(path).write_text(
        '<?xml version="1.0" encoding="UTF-8"?>\n'
        '<kml xmlns="http://www.opengis.net/kml/2.2"><Document>'
        f"<name>{escape(name)}</name>"
        '<Style id="track"><LineStyle><color>ff00a5ff</color><width>3</width></LineStyle>'
        "</Style>"
        f"<Placemark><name>{escape(name)} trajectory (kiseki)</name>"
        "<description>Heights above the WGS84 ellipsoid; Google Earth reads absolute "
        "altitudes as above sea level, which differs by the geoid height (up to about "
        "100 m).</description>"
        "<styleUrl>#track</styleUrl><LineString><extrude>1</extrude>"
        "<altitudeMode>absolute</altitudeMode>"
        f"<coordinates>{coords}</coordinates></LineString></Placemark>{marks}"
        "</Document></kml>\n", encoding="utf-8")


def write_estimate(est: Estimate, out: str | Path, plots: bool = True) -> list[Path]:
    """Write the products: trajectory.csv, .oem and .ecsv (fireball-network columns),
    trajectory.kml, residuals.csv, summary.json, the measurements used as CCSDS TDM
    (``measurements_used.tdm``, with ``sensors_used.toml`` when every sensor is fixed) and
    plots. The trajectory is the smoothed one when the smoother ran, the filtered one
    otherwise (``summary.json`` says which)."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    obs, res, model = est.observations, est.result, est.model
    earth = obs.earth
    x, p = est.x, est.p
    written = []
    extra = {}
    reg = model.config.parameters
    for name in reg.names:
        i = reg.index(name)
        extra[name] = x[:, i]
        extra[f"sigma_{name}"] = np.sqrt(p[:, i, i])
    path = out / "trajectory.csv"
    write_trajectory_csv(path, earth, res.t_s, x[:, :6], p, extra)
    written.append(path)
    path = out / "trajectory.oem"
    epochs = earth.time_frame.to_time(res.t_s)
    kind = "smoothed" if est.smoothed is not None else "filtered"
    write_oem(path, [OemSegment(
        object_name=est.vehicle.name, object_id=est.vehicle.name, center_name="EARTH",
        ref_frame="GCRF", time_system="UTC", epochs=epochs, states=x[:, :6],
        covariances=p[:, :6, :6], covariance_epochs=epochs, source=str(path))],
        comments=(f"kiseki EKF estimate ({kind}), GCRS position and velocity",))
    written.append(path)
    # Earth-fixed products.
    m = earth.gcrs_to_itrs(res.t_s)
    r_itrs = np.einsum("kij,kj->ki", m, x[:, 0:3])
    v_er = x[:, 3:6] - np.cross(earth.omega_gcrs_rad_s, x[:, 0:3])
    v_itrs = np.einsum("kij,kj->ki", m, v_er)
    lat, lon, h = earth.geodetic(x[:, 0:3], res.t_s)
    lat_d, lon_d = np.degrees(lat), np.degrees(lon)
    speed_err = np.sqrt(np.einsum("ki,kij,kj->k", v_er / np.linalg.norm(v_er, axis=1)[:, None],
                                  p[:, 3:6, 3:6], v_er / np.linalg.norm(v_er, axis=1)[:, None]))
    ib = reg.index("log_beta")
    beta = None if ib is None else np.exp(x[:, ib])
    from kiseki.io.ecsv import write_fireball_ecsv

    path = out / "trajectory.ecsv"
    write_fireball_ecsv(path, epochs, r_itrs, v_itrs, x[:, 0:3], x[:, 3:6], lat_d, lon_d, h,
                        np.sqrt(np.trace(p[:, 0:3, 0:3], axis1=1, axis2=2)), speed_err, beta,
                        beta_err=None if ib is None else beta * np.sqrt(p[:, ib, ib]),
                        no_cams=obs.valid.sum(axis=1),
                        meta={"creator": "kiseki", "estimate": kind,
                              "frames": "geo: ITRS (WGS84); eci: GCRS"})
    written.append(path)
    path = out / "trajectory.kml"
    write_kml(path, est.vehicle.name, lat_d, lon_d, h, obs.sensors)
    written.append(path)
    # Per measurement, arcsec on the sky: the filter's innovation (before its update) and
    # the post-fit residual against the written trajectory.
    strings = earth.time_frame.utc_strings(res.t_s, precision=6)
    cos_dec = np.cos(obs.radec_rad[..., 1])
    post = np.degrees(postfit_residuals(est)) * 3600.0
    path = out / "residuals.csv"
    with open(path, "w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(["epoch_utc", "sensor", "ra_cos_dec_innovation_arcsec",
                    "dec_innovation_arcsec", "ra_cos_dec_postfit_arcsec", "dec_postfit_arcsec",
                    "sigma_arcsec", "nis", "status"])
        for k in range(res.t_s.size):
            for j, s in enumerate(obs.sensors):
                if not obs.valid[k, j]:
                    continue
                dy = np.degrees(res.innovation[k, j]) * 3600.0
                w.writerow([strings[k], s.id, f"{dy[0] * cos_dec[k, j]:.3f}", f"{dy[1]:.3f}",
                            f"{post[k, j, 0]:.3f}", f"{post[k, j, 1]:.3f}",
                            f"{np.degrees(obs.sigma_rad[k, j]) * 3600.0:.3f}",
                            f"{res.nis_sensor[k, j]:.3f}",
                            STATUS_NAMES[int(res.status[k, j])]])
    written.append(path)
    if est.series:
        # The inputs as CCSDS TDM (+ the stations, when all are fixed): re-runnable anywhere.
        path = out / "measurements_used.tdm"
        write_measurements_tdm(path, list(est.series), est.vehicle.name)
        written.append(path)
        if all(s.track is None for s in obs.sensors):
            from kiseki.io.inputs import write_sensors

            # TDM carries no per-point sigma: each camera gets its mean quoted one.
            mean_sigma = [float(np.degrees(np.mean(obs.sigma_rad[obs.valid[:, j], j])) * 3600.0)
                          for j in range(len(obs.sensors))]
            path = out / "sensors_used.toml"
            write_sensors(path, [dataclasses.replace(s, sigma_arcsec=g) for s, g in
                                 zip(obs.sensors, mean_sigma, strict=True)])
            written.append(path)
    stats = residual_statistics(est)
    flat, fln, fh = earth.geodetic(x[-1, 0:3], res.t_s[-1])
    clocks = {name[len(CLOCK):]: {"offset_s": float(x[-1, reg.index(name)]),
                                  "sigma_s": float(np.sqrt(p[-1, reg.index(name),
                                                             reg.index(name)]))}
              for name in reg.names if name.startswith(CLOCK)}
    summary = {
        "initial_epoch_utc": earth.time_frame.utc_strings(0.0, precision=6)[0],
        "initial_state_from": "the data (straight-line fit)" if est.initial_from_data
        else "the initial-state file",
        "first_measurement_utc": strings[0],
        "last_measurement_utc": strings[-1],
        "trajectory": kind,
        "smoother_iterations": est.smoother_iterations,
        "smoother_converged": est.smoother_converged,
        "estimated_parameters": list(reg.names),
        "sensors": stats,
        "first_point": _first_point(earth, res.t_s[0], x[0], p[0], v_itrs[0], strings[0]),
        **({"clock_offsets": {
            "convention": "a camera whose clock runs offset_s behind: true time = time tag "
                          "+ offset_s (the first camera is the reference)",
            **clocks}} if clocks else {}),
        "final_state": {
            "epoch_utc": strings[-1],
            "position_m": x[-1, 0:3].tolist(),
            "velocity_m_s": x[-1, 3:6].tolist(),
            "sigma_position_m": float(np.sqrt(np.trace(p[-1, 0:3, 0:3]))),
            "sigma_velocity_m_s": float(np.sqrt(np.trace(p[-1, 3:6, 3:6]))),
            "latitude_deg": float(np.degrees(flat)),
            "longitude_deg": float(np.degrees(fln)),
            "height_m": float(fh),
            "speed_earth_relative_m_s": float(np.linalg.norm(v_er[-1])),
        },
    }
    path = out / "summary.json"
    path.write_text(json.dumps(summary, indent=1) + "\n", encoding="utf-8")
    written.append(path)
    from kiseki.report import plotting_available

    if plots and plotting_available():
        from kiseki.plots import estimate_plots, fireball_plots

        to_arcsec = np.degrees(1.0) * 3600.0
        on_sky = np.stack([np.where(obs.valid, cos_dec, np.nan),
                           np.where(obs.valid, 1.0, np.nan)], axis=-1)
        sig = np.degrees(obs.sigma_rad) * 3600.0
        written += estimate_plots(
            res.t_s - res.t_s[0], np.sqrt(np.trace(p[:, 0:3, 0:3], axis1=1, axis2=2)),
            np.sqrt(np.trace(p[:, 3:6, 3:6], axis1=1, axis2=2)),
            res.innovation * on_sky * to_arcsec, res.innovation_sigma * on_sky * to_arcsec,
            sig, res.status == GATED, [s.id for s in obs.sensors], h, out,
            postfit_arcsec=np.degrees(postfit_residuals(est)) * 3600.0)
        beta_sig = None if ib is None else beta * np.sqrt(p[:, ib, ib])
        written += fireball_plots(res.t_s - res.t_s[0], lat_d, lon_d, h,
                                  np.linalg.norm(v_er, axis=1), speed_err, beta, beta_sig,
                                  obs.sensors, out)
    return written


def _radec_deg(u) -> tuple[float, float]:
    u = np.asarray(u, dtype=float) / np.linalg.norm(u)
    return float(np.degrees(np.arctan2(u[1], u[0])) % 360.0), float(
        np.degrees(np.arcsin(np.clip(u[2], -1.0, 1.0))))


def _first_point(earth, t_s, x, p, v_itrs, epoch_utc) -> dict:
    """Where the estimate starts: position, speeds and the radiant (the direction the object
    comes from) in DFN's three conventions: inertial (GCRS, ``ra_eci``), Earth-fixed (ITRS
    axes, Earth-relative velocity, ``ra_ecef``), and local (azimuth east of north and slope
    above the horizon at the point, Earth-relative)."""
    from kiseki.frames import enu_basis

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


def postfit_residuals(est: Estimate) -> np.ndarray:
    """Observed minus predicted from the written (smoothed) trajectory, ``(K, S, 2)`` rad on
    the sky (RA scaled by cos Dec), NaN where a sensor has no measurement."""
    obs = est.observations
    meas = est.model.measurement
    pred = meas.predict(est.x, obs.site_m)  # (K, S, 2)
    post = meas.residual(np.where(obs.valid[..., None], obs.radec_rad, pred), pred)
    post[..., 0] *= np.cos(obs.radec_rad[..., 1])
    return np.where(obs.valid[..., None], post, np.nan)


def residual_statistics(est: Estimate) -> dict:
    """Per sensor: measurements, rejected (and why), and the RMS of the accepted prefit
    innovations and of the post-fit residuals against the (smoothed) trajectory, in arcsec,
    beside the mean quoted per-point sigma."""
    obs, res = est.observations, est.result
    post = postfit_residuals(est)
    out = {}
    for j, s in enumerate(obs.sensors):
        ok = obs.valid[:, j] & (res.status[:, j] != GATED)
        on_sky = np.degrees(post[ok, j]) * 3600.0
        out[s.id] = {
            "measurements": int(np.count_nonzero(obs.valid[:, j])),
            "rejected": int(np.count_nonzero(res.status[:, j] == GATED)),
            "rejected_reason": STATUS_NAMES[GATED],
            "excluded_by_flag": int(est.excluded.get(s.id, 0)),
            "postfit_rms_arcsec": float(np.sqrt(np.mean(on_sky**2))) if ok.any() else None,
            "mean_sigma_arcsec": float(np.mean(np.degrees(obs.sigma_rad[obs.valid[:, j], j])
                                               * 3600.0)),
        }
        rms = out[s.id]["postfit_rms_arcsec"]
        out[s.id]["postfit_rms_over_sigma"] = (None if rms is None else
                                               rms / out[s.id]["mean_sigma_arcsec"])
    return out
