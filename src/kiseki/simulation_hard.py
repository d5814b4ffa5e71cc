"""A harder simulated fireball: what real networks' files do to a solver (issue 20, part 4).

The five-network event (:mod:`kiseki.simulation_fireball`) follows kiseki's own dynamics
with white isotropic noise at the written sigma on regular frames. This one does not:

- **Truth from another model**: a 200 kg stony body enters at 17 km/s, 35 deg below the
  horizon, from 85 km, and is integrated here, not by kiseki's dynamics (RK4, 5 ms steps),
  with point-mass gravity, the US76 atmosphere (the filter's is exponential), ablation
  (``dm/dt = -sigma rho v^3 m / (2 beta)``, ``beta`` as ``m^(1/3)``) and two
  fragmentations (at 48 and 34 km: the main mass drops to 40 % and 45 %, ``beta`` by a
  further 25 % and 30 %, at once); it slows to below a third of its entry speed by the end.
- **Clocks**: every camera off (0.05 to 2 s), the FRIPON-like camera, which saw only the
  last 18 % of the flight, 7.3 s behind; the RMS-like camera's clock runs fast by 0.2 %
  (a rate: 20 ms over 10 s).
- **Timing**: per-frame jitter (Student-t with 4 degrees of freedom, heavy-tailed, 2 to
  25 ms) and a random walk per camera (a time-correlated trend), neither of which the
  filter models; the truth of a camera's clock is its *mean* timing error
  (:meth:`~kiseki.simulation_fireball.FireballEvent.mean_timing_error_s`).
- **Angles**: anisotropic noise (1.4:1) in place of the isotropic written sigma; one camera
  (CAMS-like, no per-point errors) with a constant 0.2 deg pointing error, the only one to
  see the first 8 % of the flight; dropped frames (10 %, and a 0.4 s gap) and irregular
  frame spacing (gamma-distributed intervals) on another.
- **Files**: ``unit: deg2`` on the FRIPON camera's ra/dec columns, one epoch of the RMS
  camera written twice with different angles, placeholder metadata (``TBD``, ``N/A``,
  ``0000-00-00``), and a camera with a wrong station (a degree off in longitude: a typo)
  whose tags run 1.5 s past the end of the flight (the train it kept filming): it must be
  rejected and no product may follow its epochs.

One simulation path: the cameras are :class:`~kiseki.simulation_fireball.SimulatedCamera`
with their faults set, the truth is :meth:`FragmentingEntry.flight`, and
:func:`~kiseki.simulation_fireball.simulate_five_network_event` and
:func:`~kiseki.simulation_fireball.write_five_network_event` film and write it as they do the
five-network event (``truth_clocks.csv`` beside the truth: each camera's mean timing error).
``kiseki estimate --out DIR *.ecsv`` runs the files with no flags. Needs the ``geoid`` extra.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from kiseki import _offline  # noqa: F401  (astropy offline before it is used)
from kiseki.descent.standard_atmosphere import us76
from kiseki.dynamics import MU_EARTH_M3_S2
from kiseki.simulation_fireball import (
    FIVE_NETWORKS,
    FireballEntry,
    FireballEvent,
    SimulatedCamera,
    entry_state_gcrs,
    simulate_five_network_event,
)

#: Shared by the hard event's cameras: seen from 8 % of the flight on (CAMS alone sees the
#: start), anisotropic noise.
_HARD = {"seen": (0.08, 1.0), "anisotropy": 1.4}

#: The hard event's cameras: the five-network stations with faults, and a sixth with a wrong
#: station (:data:`REJECTED`).
HARD_CAMERAS = (
    SimulatedCamera("UKF_MUC01", "UFO", "Muenchen", 48.1372, 11.5756, 519.0, 25.0, 60.0,
                    clock_offset_s=0.05, jitter_s=0.020, walk_s=0.002, **_HARD),
    SimulatedCamera("DE000A", "RMS", "Augsburg", 48.3705, 10.8978, 494.0, 30.0, 120.0,
                    writes_errors=True, clock_offset_s=-0.6, jitter_s=0.002, walk_s=0.0005,
                    rate=2e-3, conflicting_epoch=True, **_HARD),
    SimulatedCamera("FRST01", "FRIPON", "Stuttgart", 48.7758, 9.1829, 245.0, 30.0, 30.0,
                    writes_errors=True, mag_label="FLUX_AUTO", clock_offset_s=-7.3,
                    jitter_s=0.002, walk_s=0.0005, unit_label="deg2",
                    **(_HARD | {"seen": (0.82, 1.0)})),
    SimulatedCamera("AMS77", "ALLSKY7", "Nuernberg", 49.4521, 11.0767, 309.0, 20.0, 300.0,
                    clock_offset_s=2.0, jitter_s=0.025, walk_s=0.003, drop_share=0.10,
                    gap_s=0.4, irregular=True, placeholder_metadata=True, **_HARD),
    SimulatedCamera("CAMS0451", "CAMS", "Regensburg", 49.0134, 12.1016, 343.0, 10.0, 90.0,
                    clock_offset_s=0.3, jitter_s=0.010, walk_s=0.001, pointing_deg=0.2,
                    **(_HARD | {"seen": (0.0, 1.0)})),
    SimulatedCamera("EXP09", "EXPERIMENTAL", "Ingolstadt", 48.7665, 11.4258, 374.0, 15.0,
                    60.0, station_error_deg=1.0, overrun_s=1.5, **_HARD),
)

#: The camera whose station is wrong: to be rejected.
REJECTED = "EXP09"


@dataclass(frozen=True)
class FragmentingEntry(FireballEntry):
    """The hard event's entry: faster, steeper, a stony body that ablates and breaks up.

    ``beta_kg_m2`` is ``m / (C_D S)`` at entry (it follows ``m^(1/3)`` as the body ablates,
    and each fragmentation multiplies it by a further factor: the shape's change);
    ``ablation_s2_m2`` the ablation coefficient ``sigma`` (0.014 s^2/km^2, a stony body);
    ``fragments`` (height m, share of the mass kept, factor on ``beta``). The flight ends at
    ``end_height_m`` or ``end_speed_m_s``, whichever comes first."""

    epoch_utc: str = "2025-09-14T02:41:07.000"
    latitude_deg: float = 49.10
    longitude_deg: float = 10.30
    height_m: float = 85_000.0
    speed_m_s: float = 17_000.0
    azimuth_deg: float = 118.0
    slope_deg: float = 35.0
    mass_kg: float = 200.0
    beta_kg_m2: float = 900.0
    ablation_s2_m2: float = 1.4e-8
    fragments: tuple = ((48_000.0, 0.40, 0.75), (34_000.0, 0.45, 0.70))
    end_speed_m_s: float = 4_000.0
    #: Each break-up's flare: its peak (magnitudes brighter, negative) and its 1-sigma
    #: duration (s), a Gaussian in time (issue 26: what the light-curve test looks for).
    flare_peak_mag: float = -1.5
    flare_sigma_s: float = 0.05
    comment: str = "kiseki simulated hard event (issue 20)"

    def fragmentation_times_s(self, flight_t_s, flight_height_m) -> np.ndarray:
        """When the flight first reaches each fragmentation height (s from entry)."""
        below = [np.flatnonzero(np.asarray(flight_height_m) <= h) for h, _, _ in self.fragments]
        return np.array([float(flight_t_s[b[0]]) for b in below if b.size])

    def flare_magnitude(self, t_s, flight_t_s, flight_height_m) -> np.ndarray:
        """A flare at each break-up: ``flare_peak_mag`` times a Gaussian of
        ``flare_sigma_s`` about the time the flight reaches the fragmentation height."""
        t = np.asarray(t_s, dtype=float)
        out = np.zeros(t.shape)
        for tf in self.fragmentation_times_s(flight_t_s, flight_height_m):
            out += self.flare_peak_mag * np.exp(-0.5 * ((t - tf) / self.flare_sigma_s) ** 2)
        return out

    def flight(self, earth, step_s: float = 0.005) -> tuple[np.ndarray, np.ndarray]:
        """The true flight ``(t_s (K,), GCRS states (K, 6))`` (:func:`fragmenting_flight`)."""
        t, x, _ = fragmenting_flight(self, earth, step_s)
        return t, x


def fragmenting_flight(entry: FragmentingEntry, earth, step_s: float = 0.005):
    """The true flight ``(t_s (K,), GCRS states (K, 6), mass kg (K,))`` from entry to the
    end height or speed: RK4 with point-mass gravity, US76 drag against the rotating air
    (``a = -rho v_r |v_r| / (2 beta)``) and ablation (``dm/dt = -sigma rho v_r^3 m /
    (2 beta)``, Bronshten's single-body equations with ``m / (C_D S) = beta``), the mass and
    ``beta`` jumping at each fragmentation height."""
    omega = earth.omega_gcrs_rad_s

    def rates(t, y, beta):
        r, v, m = y[:3], y[3:6], y[6]
        rho = float(us76(max(float(earth.height_m(r, t)), 0.0))[2])
        vr = v - np.cross(omega, r)
        speed = float(np.linalg.norm(vr))
        drag = -rho * speed * vr / (2.0 * beta)
        grav = -MU_EARTH_M3_S2 * r / np.linalg.norm(r) ** 3
        dm = -entry.ablation_s2_m2 * rho * speed**3 * m / (2.0 * beta)
        return np.concatenate([v, grav + drag, [dm]])

    y = np.concatenate([entry_state_gcrs(entry, earth), [entry.mass_kg]])
    factor, t = 1.0, 0.0
    pending = list(entry.fragments)
    out_t, out_y = [0.0], [y]
    while True:
        beta = entry.beta_kg_m2 * factor * (y[6] / entry.mass_kg) ** (1.0 / 3.0)
        k1 = rates(t, y, beta)
        k2 = rates(t + step_s / 2, y + step_s / 2 * k1, beta)
        k3 = rates(t + step_s / 2, y + step_s / 2 * k2, beta)
        k4 = rates(t + step_s, y + step_s * k3, beta)
        y = y + step_s / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        t += step_s
        h = float(earth.height_m(y[:3], t))
        if pending and h <= pending[0][0]:  # a break-up: the main mass and beta jump
            _, keep, beta_factor = pending.pop(0)
            y = np.concatenate([y[:6], [y[6] * keep]])
            factor *= beta_factor
        out_t.append(t)
        out_y.append(y)
        speed = np.linalg.norm(y[3:6] - np.cross(omega, y[:3]))
        if h <= entry.end_height_m or speed <= entry.end_speed_m_s or t > 60.0:
            break
    y = np.array(out_y)
    return np.array(out_t), y[:, :6], y[:, 6]


def simulate_hard_event(seed: int = 20, cameras=HARD_CAMERAS,
                        entry: FragmentingEntry | None = None) -> FireballEvent:
    """The hard event (seeded: the same numbers on every machine): the one simulation path
    with the hard cameras and the fragmenting entry."""
    return simulate_five_network_event(seed, cameras, entry or FragmentingEntry())


#: The partial-view event's clocks (camera clock minus true UTC, s): none right, and
#: :data:`PARTIAL` far off and seeing only the last :data:`LAST_SHARE` of the flight.
PARTIAL_OFFSETS = {"UKF_MUC01": 0.05, "DE000A": -0.6, "FRST01": -9.5, "AMS77": 2.0,
                   "CAMS0451": 0.3}
PARTIAL = "FRST01"
#: Share of the flight (by true time) the partial camera saw: the last 15 %.
LAST_SHARE = 0.15


def partial_view_event(seed: int = 5) -> FireballEvent:
    """Issue 20's partial-view event: the five-network fireball with no clock right
    (:data:`PARTIAL_OFFSETS`) and :data:`PARTIAL`'s rows cut to the last
    :data:`LAST_SHARE` of the flight (its true epochs and timing errors with them)."""
    cams = tuple(replace(c, clock_offset_s=PARTIAL_OFFSETS[c.camera_id], stale_frames=0,
                         duplicated_rows=0) for c in FIVE_NETWORKS)
    ev = simulate_five_network_event(seed=seed, cameras=cams)
    duration = (ev.epochs[-1] - ev.epochs[0]).to_value("s")
    series, true_epochs, errors = [], [], []
    for c, s, true, err in zip(ev.cameras, ev.series, ev.true_epochs, ev.timing_error_s,
                               strict=True):
        if c.camera_id == PARTIAL:
            keep = (true - ev.epochs[0]).to_value("s") >= (1 - LAST_SHARE) * duration
            s, true, err = s.take(keep), true[keep], err[keep]
        series.append(s)
        true_epochs.append(true)
        errors.append(err)
    return replace(ev, series=tuple(series), true_epochs=tuple(true_epochs),
                   timing_error_s=tuple(errors))
