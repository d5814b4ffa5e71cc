"""Time sanity of measurement epochs: points far from their neighbours, points outside the
span a file declares, and runs whose integration work the data cannot justify.

A mistyped epoch (a year typed 2011 for 2010, an hour off by one) is a point alone, far
from the rest of its series. Left in, it drags the trajectory to the ground (the filter
propagates for an hour with nothing to correct it) or hangs the run (a year of 0.25 s
integration steps). Such points are found here, named by file and line, and dropped with a
warning; a gap the data cannot justify is refused before any computing, with an estimate
of the time it would take.
"""

from __future__ import annotations

import warnings

import numpy as np
from astropy.time import Time

from kiseki import _offline  # noqa: F401  (astropy offline before it is used)
from kiseki.epochs import SECONDS_PER_DAY
from kiseki.errors import InputError
from kiseki.observations import AngleSeries
from kiseki.propagate import DEFAULT_MAX_STEP_S

#: A point is isolated when both its neighbours are more than this many cadences away...
ISOLATION_CADENCES = 20.0
#: ... and more than this many seconds (an entry or a fireball is seen for minutes at most,
#: so a minute alone is never a pause in one camera's record).
ISOLATION_MIN_S = 60.0
#: Epochs within this of a declared START_TIME / STOP_TIME count as inside (s).
SPAN_TOLERANCE_S = 1e-6
#: The RK4 step with its transition matrix takes about this long on one state (s; measured
#: 71 to 117 us on the 2-core VM as its load varied, ``benchmarks/bench_safety.py``), so a
#: count of integration steps gives the order of the run's time.
RK4_STM_STEP_S = 1e-4
#: Integration steps the data can justify: this many per measurement epoch...
STEPS_PER_EPOCH = 1000
#: ... plus this many in all (a long arc at a low rate).
STEPS_FREE = 100_000


def _rows_text(rows: np.ndarray) -> str:
    shown = ", ".join(str(int(r)) for r in rows[:5])
    return shown + (" ..." if rows.size > 5 else "")


def isolated_points(t_s: np.ndarray) -> np.ndarray:
    """Mask ``(N,)`` of the points far from both neighbours in a sorted epoch list ``t_s``
    (s): the gap to each side exceeds ``ISOLATION_CADENCES`` times the median spacing and
    ``ISOLATION_MIN_S``. Series of fewer than four points have no cadence: none flagged."""
    t = np.asarray(t_s, dtype=float)
    if t.size < 4:
        return np.zeros(t.size, dtype=bool)
    d = np.diff(t)
    cadence = float(np.median(d[d > 0])) if np.any(d > 0) else 0.0
    limit = max(ISOLATION_CADENCES * cadence, ISOLATION_MIN_S)
    before = np.concatenate([[np.inf], d])
    after = np.concatenate([d, [np.inf]])
    return (before > limit) & (after > limit)  # an end point has one neighbour


def drop_isolated(series: list[AngleSeries]) -> list[AngleSeries]:
    """Each series without its isolated points (a warning names file, lines and epochs)."""
    out = []
    for s in series:
        t = (s.epochs - s.epochs[0]).to_value("s") if len(s.rows) else np.zeros(0)
        order = np.argsort(t, kind="stable")
        mask = np.zeros(t.size, dtype=bool)
        mask[order] = isolated_points(t[order])
        if mask.any():
            when = ", ".join(s.epochs[mask][:3].utc.isot)
            warnings.warn(f"{s.source}: {int(mask.sum())} point(s) of sensor '{s.sensor_id}' "
                          f"far from all others (rows {_rows_text(s.rows[mask])}: {when} "
                          "UTC); a mistyped epoch? left out", stacklevel=2)
            s = s.take(~mask)
        if len(s.rows):
            out.append(s)
    if not out:
        raise InputError("no measurements left after leaving out isolated epochs")
    return out


def within_declared_span(s: AngleSeries, start: Time | None, stop: Time | None
                         ) -> AngleSeries:
    """A series without the points outside ``[start, stop]`` (a file's declared span, e.g.
    a TDM segment's START_TIME / STOP_TIME), with a warning naming them; refused when most
    points are outside (then the declaration, not the points, is likely wrong)."""
    if start is None and stop is None:
        return s
    outside = np.zeros(len(s.rows), dtype=bool)
    if start is not None:
        outside |= (s.epochs - start).to_value("s") < -SPAN_TOLERANCE_S
    if stop is not None:
        outside |= (s.epochs - stop).to_value("s") > SPAN_TOLERANCE_S
    if not outside.any():
        return s
    span = (f"{start.utc.isot if start is not None else '...'} to "
            f"{stop.utc.isot if stop is not None else '...'} UTC")
    if 2 * int(outside.sum()) > outside.size:
        raise InputError(f"{int(outside.sum())} of {outside.size} points of sensor "
                         f"'{s.sensor_id}' lie outside the declared span {span} (rows "
                         f"{_rows_text(s.rows[outside])}); fix START_TIME / STOP_TIME or "
                         "the epochs", source=s.source, line=int(s.rows[outside][0]))
    warnings.warn(f"{s.source}: {int(outside.sum())} point(s) of sensor '{s.sensor_id}' "
                  f"outside the declared span {span} (rows {_rows_text(s.rows[outside])}); "
                  "left out", stacklevel=2)
    return s.take(~outside)


def integration_steps(t_s: np.ndarray, max_step_s: float = DEFAULT_MAX_STEP_S) -> int:
    """RK4 steps a filter takes from ``t_s[0]`` through the sorted epochs ``t_s`` (s)."""
    gaps = np.diff(np.asarray(t_s, dtype=float))
    return int(np.sum(np.maximum(1.0, np.ceil(gaps / max_step_s - 1e-9))))


def check_workload(series: list[AngleSeries], reference: Time,
                   max_step_s: float = DEFAULT_MAX_STEP_S) -> None:
    """Refuse, before any computing, data whose epochs span far more time than its points
    justify (``STEPS_PER_EPOCH`` integration steps per epoch plus ``STEPS_FREE``); the
    message names the largest gap (file, line) and the time the run would at least take.
    ``reference`` is the epoch the filter starts from (the initial state's)."""
    t_parts, where = [np.zeros(1)], [("the initial state", 0)]
    for s in series:
        t_parts.append((s.epochs - reference).to_value("s"))
        where += [(s.source, int(r)) for r in s.rows]
    t = np.concatenate(t_parts)
    order = np.argsort(t, kind="stable")
    t = t[order]
    epochs = int(np.unique(np.round(t, 6)).size)
    steps = integration_steps(t, max_step_s)
    if steps <= STEPS_PER_EPOCH * epochs + STEPS_FREE:
        return
    k = int(np.argmax(np.diff(t)))
    (src_a, line_a), (src_b, line_b) = where[order[k]], where[order[k + 1]]
    at_a = f"{src_a}:{line_a}" if line_a else src_a
    at_b = f"line {line_b}" if src_b == src_a else (f"{src_b}:{line_b}" if line_b else src_b)
    hours = steps * RK4_STM_STEP_S / 3600.0
    raise InputError(
        f"the epochs span {(t[-1] - t[0]) / SECONDS_PER_DAY:.3g} days for {epochs} measurement "
        f"epochs: {steps:.3g} integration steps of {max_step_s:g} s, at least "
        f"{hours:.3g} h of computing; the largest gap is {np.diff(t)[k]:.6g} s, between "
        f"{at_a} and {at_b} (a mistyped epoch, or an initial state far from the "
        "data?)", source=src_b, line=line_b or None)
