"""``solve``: observations in, an :class:`Estimate` out. No files.

The real-time filter pass is the EKF's arc kernel over the whole ObservationSet
(:func:`~kiseki.estimation.ekf.run_ekf`): the same predict and update kernels the streaming
:class:`~kiseki.estimation.tracker.Tracker` runs one epoch at a time, so a file and a live
stream get the same numbers; the chosen estimator from the registry (default: the iterated
smoother) then runs on that pass.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field, replace

import numpy as np

from kiseki.atmosphere import EXPONENTIAL, Atmosphere
from kiseki.errors import InputError, NumericalError
from kiseki.estimation.clocks import synchronise
from kiseki.estimation.ekf import run_ekf
from kiseki.estimation.health import check_estimate
from kiseki.estimation.initial import InitialState, initial_state_from_lines
from kiseki.estimation.model import FilterConfig, GaussianState, Model
from kiseki.estimation.noise import (
    NoiseEstimate,
    contradicted_columns,
    solve_with_unknown_noise,
    unknown_noise_columns,
)
from kiseki.estimation.parameters import POINTING, ParameterRegistry, default_parameter_name
from kiseki.estimation.registry import EstimatorRun, get_estimators, run_estimators
from kiseki.estimation.sequential import FilterResult
from kiseki.estimation.smoother import SmootherResult, without_prior
from kiseki.estimation.systematic import (
    CONTRADICTED_LR,
    data_accuracy,
    network_accuracy,
    pointing_columns,
    pointing_priors,
    uncalibrated,
)
from kiseki.frames import itrs_to_geodetic
from kiseki.ingest import ingest
from kiseki.measurements import ARCSEC_PER_RAD
from kiseki.observations import ObservationSet
from kiseki.vehicle import Vehicle

#: The latest an initial state may precede the first measurement (s).
MAX_LEAD_S = 6 * 3600.0
#: The lowest start accepted (m, WGS84): below the deepest land (-0.43 km) by a margin for
#: geoid and ellipsoid (about 0.1 km); a start further down is a wrong position or frame.
MIN_START_HEIGHT_M = -1000.0
#: The estimator ``kiseki estimate`` and :func:`solve` use by default.
DEFAULT_ESTIMATOR = "iterated_smoother"
#: Prior 1-sigma of each clock offset the filter refines after the search (s): ten times
#: the search's own scatter on the simulated five-network event (2 ms), so the filter
#: judges, not the prior (``--clock-sigma``).
DEFAULT_CLOCK_SIGMA_S = 0.02
#: A start from the data takes ``ln(beta)``'s prior from a first pass over the data, this
#: many times the data's own 1-sigma wide (:func:`ballistic_from_the_data`): the data
#: counted again through that prior add 1/16 of their information to the real-time pass;
#: the smoothed arc has it taken back out (:func:`data_once`).
LOG_BETA_DATA_WIDENING = 4.0
#: At most this many first passes, each linearised at the last one's ``ln(beta)`` (one pass
#: linearised at the nominal 100 kg/m^2 took the simulated 2,546 kg/m^2 body only half way).
LOG_BETA_PASSES = 5


@dataclass(frozen=True)
class Estimate:
    """The products of one estimation: the model, the observations, the filter pass whose
    innovations and gate decisions go with the reported trajectory (for the iterated
    smoother its last pass), and the smoothed result when a smoother ran."""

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
    estimator: str = DEFAULT_ESTIMATOR
    initial: InitialState | None = None
    realtime: FilterResult | None = None  # the EKF pass (the real-time estimate)
    clock_search: object = None  # estimation.clocks.ClockSearch: offsets found before
    noise: object = None  # estimation.noise.NoiseEstimate: each camera's sigma and source
    #: The same observations solved with their errors as white noise alone (no pointing
    #: biases): the formal part of the uncertainty, beside this estimate's combined one.
    formal: Estimate | None = None
    #: Where each camera's pointing-bias prior comes from (sensor id -> text): its file's
    #: per-point errors, or its network's accuracy and that figure's source.
    pointing_from: dict = field(default_factory=dict)

    @property
    def x(self) -> np.ndarray:
        """The product trajectory ``(K, n)``: smoothed when there is a smoother pass."""
        return self.result.x if self.smoothed is None else self.smoothed.x

    @property
    def p(self) -> np.ndarray:
        return self.result.p if self.smoothed is None else self.smoothed.p

    @property
    def atmosphere(self) -> Atmosphere:
        """The density model the estimate flew (an NRLMSIS table placed at the event), the
        one every product downstream reads."""
        return self.model.config.atmosphere

    @property
    def kind(self) -> str:
        """``"smoothed"`` or ``"filtered"``."""
        return "filtered" if self.smoothed is None else "smoothed"


def _require_finite(result: FilterResult, obs: ObservationSet) -> None:
    """The real-time pass must stay finite: else a located error (first bad epoch, sensors)."""
    check_estimate(obs, [("filtered", result.x, None)],
                   "check the initial state (epoch, position, velocity), the stations and "
                   "the clocks")


def data_alone(mean: float, var: float, prior_mean: float, prior_var: float
               ) -> tuple[float, float]:
    """The data's own mean and variance in a posterior ``N(mean, var)`` of one quantity
    whose prior was ``N(prior_mean, prior_var)``: the informations (inverse variances) of
    independent Gaussians add, and so do their information-weighted means, so the data's
    are the posterior's less the prior's. ``(nan, inf)`` where the data carry none."""
    info = 1.0 / var - 1.0 / prior_var
    if not (np.isfinite(info) and info > 0.0):
        return float("nan"), float("inf")
    return float((mean / var - prior_mean / prior_var) / info), float(1.0 / info)


def ballistic_from_the_data(model: Model, obs: ObservationSet, start: GaussianState,
                            vehicle: Vehicle) -> tuple[Model, GaussianState]:
    """The model and start with ``ln(beta)``'s prior from the data (issue 22), when the
    object's ``ln(beta)`` is estimated from the nominal prior (a fireball of unknown make:
    100 kg/m^2, 1-sigma a factor e) and the data fix it better than that prior.

    A start from the data knows position and velocity from the angles but not the ballistic
    parameter; the nominal prior put the simulated 2 t, 1 m body (2,546 kg/m^2) 3.2 sigma
    off in every twin draw, and where the cameras see the track from nearly one direction
    its pull on the deceleration moved the trajectory along the lines of sight (smoothed
    NEES 7.62 up-track, band 5.08-7.00), while the EKF linearised the drag at a
    ``ln(beta)`` three sigma off (the filtered pass's NEES up to 39-94 late in the arc). A first
    pass (the EKF and one RTS smoother) gives ``ln(beta)`` at the first epoch; the prior is
    taken back out of it (one dimension, information form), and where the rest, the
    data's own, has a 1-sigma ``s`` under the nominal prior's, the prior becomes that
    value with ``LOG_BETA_DATA_WIDENING`` (4) times ``s`` (never narrower than the
    nominal): the filter linearises the drag where the data put it, and the data counted
    again through the prior add at most 1/16 of their information. The pass is repeated
    from there (up to ``LOG_BETA_PASSES``) until the value moves by less than a tenth of
    ``s``. Otherwise (an arc too short or high to see the deceleration) nothing changes.
    Twin experiments (50 draws, ``benchmarks/bench_initial_geometry.py``): smoothed NEES
    6.57 / 5.74 / 7.27 (normal, 1 km, up-track; before 6.61 / 5.89 / 7.62), the filtered
    pass's worst epoch 7.3 / 8.8 / 8.1 (before 39 / 94 / 73); with this prior and the
    start's information taken back out of the smoothed arc (:func:`data_once`), 100 draws:
    6.01 / 5.62 / 6.27, band 5.34-6.70."""
    reg = model.config.parameters
    i = reg.index("log_beta")
    if i is None or reg.get("log_beta").prior_mean is not None:
        return model, start
    nominal_sigma = float(np.sqrt(start.p[i, i]))
    for _ in range(LOG_BETA_PASSES):
        try:
            first = run_estimators(["smoother"], model, obs, start)["smoother"]
        except (np.linalg.LinAlgError, NumericalError):
            break
        prior_mean = float(start.x[i])
        value, var = data_alone(float(first.x[0, i]), float(first.p[0, i, i]), prior_mean,
                                float(start.p[i, i]))
        if not (np.isfinite(value) and var < nominal_sigma**2):
            break
        info = 1.0 / var
        sigma = float(max(nominal_sigma, LOG_BETA_DATA_WIDENING / np.sqrt(info)))
        params = tuple(replace(p, prior_mean=value, prior_sigma=sigma)
                       if p.name == "log_beta" else p for p in reg.parameters)
        model = Model.build(obs.earth, vehicle, replace(model.config, parameters=replace(
            reg, parameters=params))).for_observations(obs)
        start = model.initial_state(start.t_s, start.x[:6], start.p[:6, :6])
        if abs(value - prior_mean) * np.sqrt(info) < 0.1:  # a tenth of the data's sigma
            break
    return model, start


#: How :func:`event_atmosphere` places the table.
PLACED_FROM_DATA = ("the sub-point of the start from the data (the lines of sight's "
                    "straight-line fit at the first measurement epoch), at that epoch")
PLACED_AT_SITES = ("the mean sub-point of the observing sites (a given initial state may "
                   "stand far from the event), at the first measurement epoch")


def event_atmosphere(atmosphere: Atmosphere, obs: ObservationSet, start_x=None
                     ) -> Atmosphere:
    """An NRLMSIS table still to be placed (:attr:`Atmosphere.needs_place`) at the event:
    its time the first measurement epoch (where the filter starts); its place the sub-point
    of ``start_x`` (GCRS position at that epoch: the start from the data) or, without it,
    the mean sub-point of the still sites (their unit vectors averaged). Anything else is
    returned as it is. Along the flight the real atmosphere drifts from the table: the
    summary's ``atmosphere.one_table`` measures that difference along the estimate."""
    if not atmosphere.needs_place:
        return atmosphere
    t = float(obs.t_s[0])
    epoch = obs.earth.time_frame.to_time(t).utc.isot
    if start_x is not None:
        r = obs.earth.gcrs_to_itrs(t) @ np.asarray(start_x, dtype=float)[:3]
        lat, lon, _ = itrs_to_geodetic(r)
        return atmosphere.at(epoch, np.degrees(lat), np.degrees(lon), PLACED_FROM_DATA)
    sites = [s for s in obs.sensors if s.track is None] or list(obs.sensors)
    lat = np.radians([s.latitude_deg for s in sites])
    lon = np.radians([s.longitude_deg for s in sites])
    u = np.mean(np.stack([np.cos(lat) * np.cos(lon), np.cos(lat) * np.sin(lon),
                          np.sin(lat)]), axis=1)
    return atmosphere.at(epoch, np.degrees(np.arctan2(u[2], np.hypot(u[0], u[1]))),
                         np.degrees(np.arctan2(u[1], u[0])), PLACED_AT_SITES)


def data_once(result: FilterResult, smoothed: SmootherResult, model: Model,
              start: GaussianState, beta_from_data: bool) -> SmootherResult:
    """The smoothed arc of a start from the data with what that start took from the data
    taken back out (issue 22), so that no point is counted twice: the start's position and
    velocity (made from the first points, which the filter reads again) and, when
    :func:`ballistic_from_the_data` set it, ``ln(beta)``'s prior (made from a first pass over
    all of them). :func:`~kiseki.estimation.smoother.without_prior` removes their
    information from the smoothed arc exactly for a linear model; the other parameters'
    priors (clocks, pointing biases) stay. The filter still starts from them: they are
    where it linearises, and the real-time pass keeps them.

    Before (the start's covariance four times its fit's and ``ln(beta)``'s prior four times
    the data's sigma, the data's information counted again by 1/4 and 1/16), the twin
    experiments' smoothed NEES up-track was 7.02 over 100 draws against a band of
    5.34-6.70. A rest that is not positive definite (the data do not carry what the start
    said: gated first points) keeps the arc as smoothed, said."""
    n = start.x.shape[-1]
    removed = np.zeros(start.p.shape)
    removed[..., :6, :6] = np.linalg.inv(start.p[..., :6, :6])
    i = model.config.parameters.index("log_beta")
    if beta_from_data and i is not None:
        removed[..., i, i] = 1.0 / start.p[..., i, i]
    out = without_prior(result, smoothed, np.broadcast_to(start.x, smoothed.x.shape[:-2] + (n,)),
                        removed)
    if out is None:
        warnings.warn("the start from the data could not be taken back out of the smoothed "
                      "arc (the data do not carry its information); the smoothed arc counts "
                      "its first points twice", stacklevel=3)
        return smoothed
    return out


def solve(observations: ObservationSet, initial: InitialState | None = None,
          vehicle: Vehicle | None = None, config: FilterConfig | None = None,
          estimator: str = DEFAULT_ESTIMATOR, clock_offsets: bool = False,
          progress=None, start_without=()) -> Estimate:
    """Estimate the trajectory behind ``observations`` (a single run).

    Without ``initial`` the start comes from the data alone (straight-line fit of the lines
    of sight, two stations or more). Without ``vehicle`` the object is a fireball of unknown
    make whose ``ln(beta)`` is estimated (unless ``config`` says otherwise).
    ``clock_offsets`` estimates a constant clock offset for every sensor but the first (the
    time reference). ``start_without``: camera ids the start from the data leaves out (the
    clock search's off-line cameras). ``estimator`` is a name from
    :data:`~kiseki.estimation.registry.ESTIMATORS` built on the EKF (``ekf``, ``smoother``,
    ``iterated_smoother``) or not (``ukf``, ``ukf_smoother``, ``batch``).
    """
    obs = observations
    est = get_estimators([estimator], field="estimator")[0]
    earth = obs.earth
    from_data = initial is None
    placing = config is not None and config.atmosphere.needs_place
    model, vehicle = Model.for_object(
        earth, vehicle, replace(config, atmosphere=EXPONENTIAL) if placing else config,
        [s.id for s in obs.sensors], clock_offsets)
    if from_data:
        reg = model.config.parameters
        x0, p0 = initial_state_from_lines(obs, reg.clock_sigmas(), reg.pointing_sigmas(),
                                          leave_out=start_without)
        initial = InitialState(earth.time_frame.to_time(obs.t_s[0]), x0, p0)
    if placing:  # the NRLMSIS table at the event's place and time (the data's)
        model = Model.build(earth, vehicle, replace(model.config, atmosphere=event_atmosphere(
            config.atmosphere, obs, None if not from_data else initial.x)))
    t0 = float(earth.time_frame.from_time(initial.epoch))
    lead = float(obs.t_s[0] - t0)
    if lead > MAX_LEAD_S:
        raise InputError(f"the initial state is {lead / 3600:.1f} h before the first "
                         f"measurement; give one within {MAX_LEAD_S / 3600:g} h of the data "
                         "(kiseki propagates it through the atmosphere)", field="epoch_utc")
    height_m = float(earth.height_m(np.asarray(initial.x, dtype=float)[:3], t0))
    if height_m < MIN_START_HEIGHT_M:
        raise InputError(f"the initial state is {-height_m / 1e3:.1f} km below the WGS84 "
                         "ellipsoid; check its position, frame (GCRS) and epoch",
                         field="position_m")
    model = model.for_observations(obs)
    start = model.initial_state(t0, initial.x, initial.covariance)
    beta_from_data = False
    if from_data:
        nominal = model
        model, start = ballistic_from_the_data(model, obs, start, vehicle)
        beta_from_data = model is not nominal
    passes = {}
    realtime = None
    if est.base == "ekf" or est.base is None:  # the batch fit reports the EKF's pass
        realtime = run_ekf(model, obs, start, progress)
        _require_finite(realtime, obs)
        passes["ekf"] = realtime
    try:
        runs: dict[str, EstimatorRun] = run_estimators([estimator], model, obs, start,
                                                       progress, passes)
    except np.linalg.LinAlgError as exc:  # outside a filter step (the batch fit's normal eqs)
        raise NumericalError(f"the {estimator} estimate failed ({exc}): check the initial "
                             "covariance, the sensor sigmas and the stations") from None
    run = runs[estimator]
    result = run.filtered if run.filtered is not None else realtime
    smoothed = run.smoothed
    if smoothed is None and est.smoothed:
        smoothed = SmootherResult(obs.t_s, run.x, run.p, run.seconds)
    if from_data and run.smoothed is not None and run.filtered is not None:
        smoothed = data_once(run.filtered, smoothed, model, start, beta_from_data)
    if run.smoothed is not None:
        # The passes have served the smoother: their filtered moments are what is kept
        # (the predicted moments and cross covariances are two thirds of a long arc's).
        kept = result.filtered_only()
        if realtime is not None:
            realtime = kept if realtime is result else realtime.filtered_only()
        result = kept
    passes.clear()  # the full passes go now, not after the product check below
    runs.clear()
    converged = None if run.converged is None else bool(np.all(run.converged))
    if converged is False:
        warnings.warn(f"the iterated smoother stopped after {run.iterations} passes before "
                      f"converging (last change {float(np.max(run.last_change_sigma)):.2g} "
                      "sigma); the trajectory is the last pass, its covariance widened by "
                      "the spread of the last passes", stacklevel=2)
        if smoothed is not None and run.spread is not None:
            smoothed = replace(smoothed, p=smoothed.p + run.spread)
    product = ("filtered", result.x, result.p) if smoothed is None else \
        ("smoothed", smoothed.x, smoothed.p)
    check_estimate(obs, [product])  # never a product with a NaN or non-PD covariance
    return Estimate(model, obs, result, vehicle, smoothed, from_data,
                    estimator=estimator, smoother_iterations=run.iterations,
                    smoother_converged=converged, initial=initial, realtime=realtime)


def estimate(measurements, sensors=(), initial: InitialState | None = None,
             vehicle: Vehicle | None = None, config: FilterConfig | None = None,
             estimator: str = DEFAULT_ESTIMATOR, clock_offsets: bool = False,
             reference_clock: str | None = None, clock_sigma_s: float | None = None,
             pointing_bias: bool | str = "auto") -> Estimate:
    """The trajectory behind measurements in memory: a list of
    :class:`~kiseki.observations.AngleSeries` (as :func:`kiseki.read_measurements` gives
    them, or made by hand) or a ready :class:`~kiseki.observations.ObservationSet`.

    Series go the way ``kiseki estimate`` takes them (:func:`solve_series`: the clock search
    without an initial state, sigmas from the residuals for cameras that give none); a ready
    ObservationSet goes straight to :func:`solve`. ``sensors`` are those the series do not
    carry themselves (ECSV files carry their station). Touches no files."""
    if isinstance(measurements, ObservationSet):
        return solve(measurements, initial, vehicle, config, estimator, clock_offsets)
    return solve_series(list(measurements), sensors, initial, vehicle, config, estimator,
                        clock_offsets, reference_clock, clock_sigma_s, pointing_bias)


def clock_priors(search, clock_sigma_s: float | None = None) -> dict[str, float]:
    """Each camera's prior 1-sigma for the filter's clock offset (s): ``clock_sigma_s``
    (default 20 ms) about the shift applied, and for a camera the search measured but did
    not shift (under 0.25 s) at least what it measured, so that the prior covers it (issue
    20: a camera 0.25 s off, left unshifted, was held 12 sigma from its clock by a 20 ms
    prior and ended 140 sigma off the truth)."""
    sigma = DEFAULT_CLOCK_SIGMA_S if clock_sigma_s is None else clock_sigma_s
    out = {}
    for sid, off in zip(search.sensors, search.offset_s, strict=True):
        left = 0.0 if sid in search.applied_s or not np.isfinite(off) else abs(float(off))
        out[sid] = max(sigma, left)
    return out


def solve_series(series, sensors=(), initial=None, vehicle=None,
                 config: FilterConfig | None = None, estimator: str = DEFAULT_ESTIMATOR,
                 clock_offsets: bool = False, reference_clock: str | None = None,
                 clock_sigma_s: float | None = None, pointing_bias: bool | str = "auto",
                 formal: bool = True) -> Estimate:
    """Series as read -> an :class:`Estimate`, as ``kiseki estimate`` makes it (no files).

    Without an initial state (or with ``reference_clock``) the cameras' clocks are searched
    first (:func:`~kiseki.estimation.clocks.synchronise`); offsets beyond 0.25 s are applied,
    and then (or with ``clock_offsets`` / ``clock_sigma_s``) the filter refines every
    camera's offset but the reference's with a prior of ``clock_sigma_s`` (default 20 ms;
    for a camera the search measured but did not shift, at least what it measured).
    Cameras without per-point errors (and no sigma in ``sensors``) get their sigma from
    their residuals (:mod:`kiseki.estimation.noise`), and so does a camera whose sensors-file
    sigma its residuals contradict (by more than a factor of two either way: warned).
    Cameras carry a walking pointing bias (:mod:`kiseki.estimation.systematic`) of their
    per-point errors' size, or without errors in their file of their network's calibration
    accuracy, as ``pointing_bias`` says: ``"auto"`` those whose network file gives its
    station and its per-point errors (DFN / GFE ECSV: a network's calibrated cameras) and
    those whose sigma comes from their residuals, ``True`` every camera (a sensors file's
    too), ``False`` none. With biases,
    ``formal`` also solves the same data with white errors alone (:attr:`Estimate.formal`,
    the formal part the products report; a cross-validation's re-solves need none)."""
    search = None
    if initial is None or reference_clock is not None:
        obs, excluded, used, search = synchronise(series, sensors, initial, reference_clock)
    else:
        obs, excluded, used = ingest(series, sensors, initial)
    if config is None:
        config = FilterConfig(parameters=ParameterRegistry.of(
            default_parameter_name(vehicle is not None)))
    refine = search is not None and bool(search.applied_s or clock_offsets
                                         or clock_sigma_s is not None)
    if refine:
        config = replace(config, parameters=config.parameters.with_clocks(
            search.sensors, search.reference, clock_priors(search, clock_sigma_s)))
    given_ids = [s.id for s in sensors or ()]
    columns = unknown_noise_columns(obs, used, given_ids)
    base = config
    raised: dict[str, tuple[float, float]] = {}  # the data's accuracy (rad), its LR
    stated: dict[str, str] = {}  # cameras whose prior is their network's: its figure, said

    def configure(columns):
        """The config with each biased camera's pointing prior, and where it came from."""
        biased = pointing_columns(obs, used, columns, pointing_bias)
        if biased and estimator == "batch":
            warnings.warn("the batch fit carries no pointing biases: the cameras' errors are "
                          "taken as white noise (the iterated smoother carries them)",
                          stacklevel=2)
            biased = []
        if not biased or base.parameters.pointings():
            return base, {}
        accuracy, origin = {}, {}
        for j in biased:
            sid = obs.sensors[j].id
            mine = [a for a in used if a.sensor_id == sid]
            # No per-point errors in its files (its sigma from its residuals, or a sensors
            # file's for a network's camera): the network's accuracy, not the fit's.
            if j in columns or (pointing_bias == "auto" and uncalibrated(mine)):
                name, acc = network_accuracy(mine)
                stated[sid] = f"{name or 'unnamed'} network's {acc.arcsec:g}\""
                accuracy[sid] = acc.arcsec / ARCSEC_PER_RAD
                origin[sid] = f"{name or 'unnamed'} network accuracy {acc.arcsec:g}\" " \
                              f"({acc.source})"
                if sid in raised:
                    accuracy[sid], lr = raised[sid]
                    origin[sid] = (f"the camera's own data: {accuracy[sid] * ARCSEC_PER_RAD:.0f}"
                                   f"\" (likelihood ratio {lr:.1f} against the "
                                   f"{origin[sid]})")
            else:
                origin[sid] = "the camera's median per-point error"
        sigma, walk = pointing_priors(obs, biased, accuracy)
        return replace(base, parameters=base.parameters.with_pointing(sigma, walk)), origin

    def solve_noise(columns):
        cfg, origin = configure(columns)

        def run(o, cfg=cfg):
            return solve(o, initial, vehicle, cfg, estimator=estimator,
                         clock_offsets=clock_offsets and not refine,
                         start_without=search.off_line if search else ())

        return (*solve_with_unknown_noise(obs, columns, run), run, cfg, origin)

    est, noise, run, config, origin = solve_noise(columns)
    # A sensors file's sigma the camera's own residuals contradict (by more than a factor
    # CONTRADICTED_FACTOR either way) is not its noise: its sigma comes from its residuals.
    given = [j for j, s in enumerate(obs.sensors) if s.id in given_ids and j not in columns
             and not any(a.sensor_id == s.id and a.sigma_arcsec is not None for a in used)]
    bad, found = contradicted_columns(est, given)
    if bad:
        warnings.warn("; ".join(
            f"{obs.sensors[j].id}: its residuals scatter by {found[j]:.0f}\" against the "
            f"sensors file's {obs.sensors[j].sigma_arcsec:g}\"" for j in bad)
            + ": the sensors file's sigma is not these cameras' noise, so their sigmas "
              "come from their residuals", stacklevel=2)
        columns = sorted(columns + bad)
        est, noise, run, config, origin = solve_noise(columns)
    # A camera whose calibration nothing states takes its network's accuracy, unless its own
    # data contradict it (systematic.data_accuracy): then it is solved again with the
    # accuracy they say (issue 20's hard event: CAMS's 0.2 deg against the 60" assumed).
    found = {sid: (acc, lr) for sid, (acc, lr) in data_accuracy(est, list(stated)).items()
             if lr > CONTRADICTED_LR}
    if found:
        warnings.warn("; ".join(
            f"camera '{sid}': its own data put its calibration error at "
            f"{acc * ARCSEC_PER_RAD:.0f}\" against the {stated[sid]} "
            f"(likelihood ratio {lr:.1f})" for sid, (acc, lr) in found.items())
            + ": its pointing bias is carried at that size", stacklevel=2)
        raised.update(found)
        est, noise, run, config, origin = solve_noise(columns)
    white_est = None
    if formal and config.parameters.pointings():
        # The formal part: the same sigmas, no pointing biases (reported beside).
        white = ParameterRegistry(tuple(p for p in config.parameters.parameters
                                        if not p.name.startswith(POINTING)))
        try:
            white_est = replace(run(est.observations, replace(config, parameters=white)),
                                realtime=None)
        except NumericalError as exc:  # the estimate stands; only the split is lost
            warnings.warn(f"the formal part of the uncertainty (white errors alone) could "
                          f"not be computed: {exc}", stacklevel=2)
    noise = NoiseEstimate(
        {s.id: float(np.degrees(np.median(obs.sigma_rad[obs.valid[:, j], j])) * 3600.0)
         for j, s in enumerate(obs.sensors)} | noise.sigma_arcsec,
        {s.id: ("file" if any(a.sensor_id == s.id and a.sigma_arcsec is not None
                              for a in used) else "sensors file") for s in obs.sensors}
        | noise.source, noise.solves)
    return replace(est, excluded=excluded, series=used, clock_search=search, noise=noise,
                   formal=white_est, pointing_from=origin)
