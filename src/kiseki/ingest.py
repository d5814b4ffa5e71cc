"""Ingest: angle series as read -> observations an estimator takes. No files.

Every reader gives :class:`~kiseki.observations.AngleSeries` (one sensor's points from one
file or stream). This layer turns them into one
:class:`~kiseki.observations.ObservationSet`:

1. points flagged ``exclude`` are left out (:func:`drop_excluded`);
2. stations a file carries are merged with the sensors given (:func:`merge_sensors`);
3. each point becomes the measurement its sensor's model predicts (:func:`measurement_values`):
   refraction removed from apparent elevations, Az/El turned into GCRS RA/Dec, EME2000
   directions given the 23 mas frame bias, a bearing kept as an azimuth;
4. points go on the union of their epochs, a column per sensor (:func:`to_observations`).

The streaming :class:`~kiseki.estimation.tracker.Tracker` uses step 3 point by point, so a
measurement means the same thing whether it came in a file or a message.
"""

from __future__ import annotations

import warnings

import numpy as np

from kiseki.epochs import check_iers_coverage
from kiseki.errors import InputError
from kiseki.frames import EarthRotation, geodetic_to_itrs, j2000_to_gcrs, unit_vector
from kiseki.measurements import (
    MIN_SIGMA_ARCSEC,
    SIGMA_FLOOR_MESSAGE,
    azel_to_radec,
    model_for_kind,
    radec,
    radec_to_azel,
)
from kiseki.observations import AngleSeries, ObservationSet
from kiseki.sensors import Sensor, require_known_sensor
from kiseki.time_sanity import check_workload, drop_isolated

#: Epochs closer than this are one epoch (s).
EPOCH_TOLERANCE_S = 1e-6
#: Two positions given for one station further apart than this are a conflict (m).
STATION_TOLERANCE_M = 10.0


def eme2000_to_gcrs(radec_rad: np.ndarray, epoch_tt) -> np.ndarray:
    """Apply the 23 mas frame bias: EME2000 (J2000 mean) directions to GCRS axes.

    ``u_gcrs = rb^T u_j2000`` with ``rb`` ERFA's frame-bias matrix (``bp06``)."""
    return radec(j2000_to_gcrs(unit_vector(radec_rad[..., 0], radec_rad[..., 1]), epoch_tt))


def bennett_refraction_deg(apparent_elevation_deg) -> np.ndarray:
    """Atmospheric refraction (deg) at an apparent elevation, Bennett (1982), standard
    atmosphere (1010 hPa, 10 C): ``R = cot(h + 7.31 / (h + 4.4))`` arcmin."""
    h = np.asarray(apparent_elevation_deg, dtype=float)
    return 1.0 / np.tan(np.radians(h + 7.31 / (h + 4.4))) / 60.0


def geometric_angle_2_deg(ser: AngleSeries) -> np.ndarray | None:
    """Dec, or the elevation with refraction removed when the file's are apparent
    (``None`` for a bearing, which has no second angle)."""
    if ser.angle_2_deg is None:
        return None
    if ser.kind == "AZEL" and ser.refracted:
        return ser.angle_2_deg - bennett_refraction_deg(ser.angle_2_deg)
    return np.asarray(ser.angle_2_deg, dtype=float)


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


def _station_gap_m(a: Sensor, b: Sensor) -> float:
    if a.moving or b.moving:
        return 0.0
    ra, rb = (geodetic_to_itrs(s.latitude_rad, s.longitude_rad, s.height_m) for s in (a, b))
    return float(np.linalg.norm(ra - rb))


def merge_sensors(sensors, series: list[AngleSeries]) -> tuple[Sensor, ...]:
    """The sensors given (a sensors file) plus the stations that files carry (ECSV meta).

    A given entry wins over a file's own station (with a warning when they differ by more
    than 10 m); two files that place one camera at different stations are an error."""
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


def reference_epoch(series: list[AngleSeries], initial=None):
    """The epoch ``t_s = 0`` of an estimate: the initial state's, else the first point's."""
    if initial is not None:
        return initial.epoch
    firsts = [s.epochs.utc[0] for s in series]
    return firsts[int(np.argmin([(f - firsts[0]).to_value("s") for f in firsts]))]


def measurement_values(ser: AngleSeries, sensor: Sensor, earth: EarthRotation, t_s: np.ndarray
                       ) -> tuple[str, np.ndarray]:
    """A series' points as its sensor's measurement: ``(kind, values (N, dim) rad)``.

    Cameras give topocentric ``[alpha, delta]`` in GCRS axes (from RA/Dec in their frame, or
    from Az/El through the site's WGS84 frame, refraction removed where marked); a
    direction-finding station gives ``[azimuth]`` east of north."""
    a1 = np.radians(np.asarray(ser.angle_1_deg, dtype=float))
    if ser.kind == "AZ":
        return "bearing", np.mod(a1, 2.0 * np.pi)[:, None]
    a2 = np.radians(geometric_angle_2_deg(ser))
    if ser.kind == "AZEL":
        lat, lon = sensor.geodetic_at(earth, t_s)
        return "radec", azel_to_radec(a1, a2, lat, lon, earth, t_s)
    rd = np.stack([a1, a2], axis=-1)
    if ser.frame == "EME2000":
        rd = eme2000_to_gcrs(rd, ser.epochs.tt)
    return "radec", rd


def _check_above_horizon(ser: AngleSeries, sensor: Sensor, kind: str, values: np.ndarray,
                         earth: EarthRotation, t_s: np.ndarray, minimum_elevation_deg: float
                         ) -> None:
    if kind != "radec":
        return
    lat, lon = sensor.geodetic_at(earth, t_s)
    el = radec_to_azel(values, lat, lon, earth, t_s)[:, 1]
    below = el < np.radians(minimum_elevation_deg)
    if np.all(below):
        raise InputError(
            f"every measurement of sensor '{sensor.id}' points below "
            f"{minimum_elevation_deg} deg elevation: the site never sees the track "
            "(wrong site coordinates or wrong sensor id?)",
            source=ser.source, line=int(ser.rows[0]), field=ser.id_field)
    if np.any(below):
        warnings.warn(f"{ser.source}: {np.count_nonzero(below)} point(s) of sensor "
                      f"'{sensor.id}' below the horizon (rows "
                      f"{', '.join(str(r) for r in ser.rows[below][:5])}); kept",
                      stacklevel=3)


def to_observations(series: list[AngleSeries], sensors: tuple[Sensor, ...],
                    earth: EarthRotation, minimum_elevation_deg: float = 0.0
                    ) -> ObservationSet:
    """Put angle series on the union of their epochs as one :class:`ObservationSet`.

    Each sensor's column holds its model's measurement (``kinds``); sensors that no series
    uses are dropped. Two points of one sensor at one epoch are an error naming both."""
    parts = []  # per series: (t_s, sensor index, values, sigma_rad)
    kinds: dict[int, str] = {}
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
        s = sensors[j]
        kind, values = measurement_values(ser, s, earth, t)
        if kinds.setdefault(j, kind) != kind:
            raise InputError(f"sensor '{s.id}' gives both {kinds[j]} and {kind} measurements; "
                             "one sensor, one kind of measurement (name them apart)",
                             source=ser.source, field=ser.id_field)
        _check_above_horizon(ser, s, kind, values, earth, t, minimum_elevation_deg)
        sig = (np.full(t.size, s.sigma_rad) if ser.sigma_arcsec is None
               else np.radians(np.asarray(ser.sigma_arcsec) / 3600.0))
        fine = sig < np.radians(MIN_SIGMA_ARCSEC / 3600.0)
        if fine.any():
            k = int(np.argmax(fine))
            raise InputError(SIGMA_FLOOR_MESSAGE.format(np.degrees(sig[k]) * 3600.0),
                             source=ser.source, line=int(ser.rows[k]), field="sigma")
        parts.append((np.asarray(t, dtype=float), j, values, sig))
    # Every point at once: sorted by (epoch, sensor), points within EPOCH_TOLERANCE_S of the
    # one before share its epoch.
    t_all = np.concatenate([q[0] for q in parts])
    j_all = np.concatenate([np.full(q[0].size, q[1]) for q in parts])
    order = np.lexsort((j_all, t_all))
    times = t_all[order]
    new_epoch = np.concatenate([[True], np.diff(times) > EPOCH_TOLERANCE_S])
    epoch_of = np.empty(order.size, dtype=np.int64)
    epoch_of[order] = np.cumsum(new_epoch) - 1
    t_s = times[new_epoch]
    _refuse_twice(series, sensors, tf, t_s, epoch_of, j_all, order)
    s_count = len(sensors)
    column_kinds = tuple(kinds.get(j, "radec") for j in range(s_count))
    dim = max(model_for_kind(k).dim for k in column_kinds)
    values = np.full((t_s.size, s_count, dim), np.nan)
    sigma = np.broadcast_to(np.array([s.sigma_rad for s in sensors]),
                            (t_s.size, s_count)).copy()
    valid = np.zeros((t_s.size, s_count), dtype=bool)
    start = 0
    for t, j, val, sg in parts:
        k = epoch_of[start:start + t.size]
        start += t.size
        values[k, j, :val.shape[-1]] = val
        sigma[k, j] = sg
        valid[k, j] = True
    used = valid.any(axis=0)
    obs = ObservationSet.at_sites(earth, sensors, t_s, values, sigma, valid, column_kinds)
    return obs.take_sensors(np.flatnonzero(used)) if not used.all() else obs


def _refuse_twice(series, sensors, tf, t_s, epoch_of, j_all, order) -> None:
    """Two points of one sensor at one epoch: an error naming both (the second in epoch
    order, and the first)."""
    key = epoch_of * len(sensors) + j_all
    if np.unique(key).size == key.size:
        return
    rank = np.empty(order.size, dtype=np.int64)
    rank[order] = np.arange(order.size)  # a point's place in epoch order
    by_key = np.lexsort((rank, key))
    repeat = by_key[1:][key[by_key[1:]] == key[by_key[:-1]]]
    second = repeat[np.argmin(rank[repeat])]
    same = np.flatnonzero(key == key[second])
    first = same[np.argmin(rank[same])]
    where = np.cumsum([0] + [len(s.rows) for s in series])

    def located(i: int) -> tuple[str, int]:
        s = int(np.searchsorted(where, i, side="right")) - 1
        return series[s].source, int(series[s].rows[i - where[s]])

    (source, line), other = located(int(second)), located(int(first))
    when = tf.to_time(t_s[epoch_of[second]]).utc
    when.precision = 6
    raise InputError(f"sensor '{sensors[j_all[second]].id}' has two measurements at "
                     f"{when.isot} UTC (the other: {other[0]}:{other[1]}); the same data "
                     "given twice?", source=source, line=line)


def ingest(series: list[AngleSeries], sensors=(), initial=None
           ) -> tuple[ObservationSet, dict[str, int], tuple[AngleSeries, ...]]:
    """Series as read -> ``(observations, points excluded per sensor, series used)``.

    The reference epoch is the initial state's when given, else the first point's. Points
    far from the rest of their series (mistyped epochs) are left out with a warning, and
    epochs spanning far more time than the data justify are refused (:mod:`time_sanity`)."""
    sensors = merge_sensors(sensors, series)
    series, excluded = drop_excluded(series)
    series = drop_isolated(series)
    reference = reference_epoch(series, initial)
    check_workload(series, reference)
    check_iers_coverage(reference)
    earth = EarthRotation.at(reference)
    return to_observations(series, tuple(sensors), earth), excluded, tuple(series)
