"""Landing prediction from a filter state: what the live service calls after each update.

:func:`predict_from_state` takes the filter's current :class:`GaussianState` (or a
:class:`~kiseki.estimation.tracker.TrackerUpdate`: anything with ``t_s``, ``x (n,)`` and
``p (n, n)``, GCRS position and velocity first) and the :class:`EarthRotation` whose
reference epoch is its ``t_s = 0``, and returns a
:class:`~kiseki.descent.predict.LandingPrediction`. The estimated parameters beyond the
six state components (``ln beta``, a density scale, clock offsets) are not carried over:
the descent model has its own body parameters and their sigmas.

The default is Monte Carlo with 200 samples and a fixed seed (common random numbers: two
successive predictions differ by the state, not by the draws), about half a second from
35 km on a loaded 2-core machine, so it can follow a 1 Hz tracker. The unscented mode is
slower here: its points sit ``sqrt(D)`` (about 7) sigma out, and the one whose parachute
sinks at a third of its speed takes three times as long to land, while the batch waits for
it (``benchmarks/bench_landing_filter.py``).

Example
-------
>>> import numpy as np
>>> from kiseki.descent import HAYABUSA_CAPSULE
>>> from kiseki.descent.live import predict_from_state
>>> from kiseki.estimation.model import GaussianState
>>> from kiseki.frames import EarthRotation, enu_basis, geodetic_to_itrs
>>> from astropy.time import Time
>>> earth = EarthRotation.at(Time("2010-06-13T13:52:00", scale="utc"))
>>> lat, lon = np.radians(-30.0), np.radians(136.0)
>>> r = geodetic_to_itrs(lat, lon, 35e3)
>>> e, n, u = enu_basis(lat, lon)
>>> v = 1500.0 * (0.8 * e - 0.6 * u)                 # 1.5 km/s, 37 deg below horizontal
>>> m = earth.itrs_to_gcrs(0.0)
>>> x = np.concatenate([m @ r, m @ v + np.cross(earth.omega_gcrs_rad_s, m @ r)])
>>> state = GaussianState(0.0, x, np.diag([100.0] * 3 + [5.0] * 3) ** 2)
>>> p = predict_from_state(state, earth, HAYABUSA_CAPSULE)
>>> bool(p.ellipse_axes_m(3)[0] > 0.0), p.method, p.samples
(True, 'monte_carlo', 200)
"""

from __future__ import annotations

import numpy as np

from kiseki.descent.bodies import HAYABUSA_RECOVERY, Capsule, Meteorite, Recovery
from kiseki.descent.predict import LandingPrediction, predict_landing
from kiseki.descent.profile import Profile
from kiseki.descent.start import CartesianStart, check_covariance
from kiseki.errors import InputError
from kiseki.frames import EarthRotation, itrs_to_geodetic
from kiseki.vehicle import Vehicle

#: Heights (m, ellipsoidal) a start must lie between to be an atmospheric descent.
START_HEIGHT_LIMITS_M = (-500.0, 200e3)


def capsule_from_vehicle(vehicle: Vehicle, recovery: Recovery | None = HAYABUSA_RECOVERY,
                         drag_table: str = "hayabusa", sigma_ln_cd: float = 0.05) -> Capsule:
    """The descent body of a filter's :class:`~kiseki.vehicle.Vehicle` (its mass and
    reference area; the drag table and recovery sequence are the descent model's)."""
    return Capsule(vehicle.mass_kg, vehicle.reference_area_m2, drag_table, sigma_ln_cd,
                   recovery, vehicle.name)


def start_from_state(state, earth: EarthRotation, description: str = "filter state"
                     ) -> CartesianStart:
    """The ITRS start of a filter state (GCRS ``x[:6]``, ``p[:6, :6]`` at ``t_s``).

    Raises :class:`InputError` for a non-finite state, a covariance that is not symmetric
    positive semi-definite, or a height outside :data:`START_HEIGHT_LIMITS_M`.
    """
    x = np.asarray(state.x, dtype=float)
    p = np.asarray(state.p, dtype=float)
    if x.ndim != 1 or x.size < 6 or p.shape != (x.size, x.size):
        raise InputError(f"expected a state (n,) with n >= 6 and a covariance (n, n), got "
                         f"{x.shape} and {p.shape}", field="state")
    if not np.all(np.isfinite(x[:6])):
        raise InputError("the state is not finite", field="state")
    cov = check_covariance(p[:6, :6], 6, name="covariance")
    start = CartesianStart.from_state(earth, float(state.t_s), x[:6], cov, description)
    check_start_height(start)
    return start


def check_start_height(start: CartesianStart, source: str | None = None) -> float:
    """The start's ellipsoidal height (m), or :class:`InputError` if it is not inside the
    atmosphere (:data:`START_HEIGHT_LIMITS_M`)."""
    h = float(itrs_to_geodetic(np.asarray(start.mean[:3]))[2])
    lo, hi = START_HEIGHT_LIMITS_M
    if not lo <= h <= hi:
        raise InputError(f"the start state is at {h / 1e3:.1f} km, outside {lo / 1e3:g}.."
                         f"{hi / 1e3:g} km: not a state in the atmosphere", source=source,
                         field="state")
    return h


def predict_from_state(state, earth: EarthRotation, body: Capsule | Meteorite,
                       profile: Profile | None = None, *, method: str = "monte_carlo",
                       samples: int = 200, seed=0, ground_height_m: float = 0.0,
                       description: str = "filter state", **options) -> LandingPrediction:
    """Where the tracked object lands, from the filter's current state.

    Parameters
    ----------
    state:
        A ``GaussianState`` or ``TrackerUpdate``: ``t_s`` (s after ``earth``'s reference
        epoch), ``x (n,)`` with GCRS position and velocity (m, m/s) first, ``p (n, n)``.
    earth:
        The filter's Earth rotation (``Tracker.earth``, ``Model.dynamics.earth``).
    body, profile, method, samples, seed, ground_height_m:
        As :func:`~kiseki.descent.predict.predict_landing` (default: 200 Monte Carlo
        samples, seed 0).
    options:
        Passed on to :func:`~kiseki.descent.predict.predict_landing`.
    """
    start = start_from_state(state, earth, description)
    return predict_landing(start, body, profile, samples=samples, method=method, seed=seed,
                           ground_height_m=ground_height_m, **options)
