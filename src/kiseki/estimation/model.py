"""What every estimator shares: settings, the model, Gaussian states, and the gated update.

:class:`Model` bundles the dynamics (with the state layout of the parameter registry), the
measurement model and the :class:`FilterConfig`. :func:`gated_update` is the one place where
measurements are stacked, gated per sensor and turned into a gain: the EKF and the UKF
differ only in how they obtain the predicted measurement moments.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from functools import cached_property, lru_cache

import numpy as np

from kiseki.dynamics import ReentryDynamics
from kiseki.estimation.consistency import chi2_quantile
from kiseki.estimation.parameters import CLOCK, ParameterRegistry
from kiseki.frames import EarthRotation
from kiseki.measurements import Measurements
from kiseki.propagate import DEFAULT_MAX_STEP_S
from kiseki.vehicle import Vehicle

#: Measurement status codes, per sensor and epoch.
ACCEPTED, ABSENT, GATED = 0, 1, 2
STATUS_NAMES = {ACCEPTED: "accepted", ABSENT: "absent", GATED: "rejected by innovation gate"}

_DIAG = {n: np.arange(n) for n in range(1, 64)}


@dataclass(frozen=True)
class FilterConfig:
    """Settings of a sequential estimator (documented defaults, no per-run tuning).

    Attributes
    ----------
    parameters:
        Parameters estimated beside ``[r, v]``. Default: ``log_density_scale``, the
        density-scale random walk in altitude, which absorbs density fluctuations.
    gate_probability:
        A sensor's measurement is rejected when its NIS exceeds the chi-square quantile of
        its dimension at this probability (0.9999 -> 18.4 for an angle pair, 15.1 for a
        bearing). Set 1.0 to switch the gate off.
    max_step_s:
        Largest RK4 step of the propagation.
    acceleration_noise_m2_s3:
        Power spectral density of white acceleration noise on ``[r, v]`` (default 0: the
        density walk carries the model uncertainty).
    j2:
        Include J2 in the filter's gravity.
    """

    parameters: ParameterRegistry = field(
        default_factory=lambda: ParameterRegistry.of("log_density_scale"))
    gate_probability: float = 0.9999
    max_step_s: float = DEFAULT_MAX_STEP_S
    acceleration_noise_m2_s3: float = 0.0
    j2: bool = True

    def gate_threshold(self, dof: int = 2) -> float:
        """The NIS above which a measurement of ``dof`` values is rejected."""
        return _gate_threshold(self.gate_probability, int(dof))


@lru_cache(maxsize=64)
def _gate_threshold(probability: float, dof: int) -> float:
    return float("inf") if probability >= 1.0 else float(chi2_quantile(probability, dof))


@dataclass(frozen=True)
class GaussianState:
    """Mean ``(..., n)`` and covariance ``(..., n, n)`` at ``t_s``."""

    t_s: float
    x: np.ndarray
    p: np.ndarray


@dataclass(frozen=True)
class Model:
    """What the estimators share: dynamics with the registry's state layout, the measurement
    model, and settings."""

    dynamics: ReentryDynamics
    config: FilterConfig
    measurement: Measurements = field(default_factory=Measurements)

    @classmethod
    def build(cls, earth: EarthRotation, vehicle: Vehicle, config: FilterConfig) -> Model:
        reg = config.parameters
        dyn = ReentryDynamics(
            earth,
            vehicle,
            j2=config.j2,
            cd_index=reg.index("cd"),
            log_density_scale_index=reg.index("log_density_scale"),
            log_beta_index=reg.index("log_beta"),
        )
        return cls(dyn, config)

    @property
    def size(self) -> int:
        return self.config.parameters.size

    def for_sensors(self, sensor_ids, kinds: tuple[str, ...] = ()) -> Model:
        """This model for sensor columns in this order: each column's measurement kind
        (empty: all cameras) and where each sensor's clock offset sits in the state
        (``clock_offset:<id>`` parameters)."""
        if not isinstance(self.measurement, Measurements):
            return self  # a model of the tests' own (linear) kind
        reg = self.config.parameters
        index = tuple(reg.index(CLOCK + sid) for sid in sensor_ids)
        kinds = tuple(kinds) if any(k != "radec" for k in kinds) else ()
        if not any(i is not None for i in index):
            index = ()
        if index == self.measurement.clock_index and kinds == self.measurement.kinds:
            return self
        return dataclasses.replace(self, measurement=dataclasses.replace(
            self.measurement, clock_index=index, kinds=kinds))

    def for_observations(self, observations) -> Model:
        """This model for an :class:`~kiseki.observations.ObservationSet`'s columns."""
        return self.for_sensors([s.id for s in observations.sensors], observations.kinds)

    @cached_property
    def columns(self) -> tuple[np.ndarray | None, np.ndarray | None]:
        """The measurement model's ``(component_mask (S, M), dims (S,))``, or ``(None,
        None)`` when every column is a camera (or the model is not kiseki's)."""
        meas = self.measurement
        return getattr(meas, "component_mask", None), getattr(meas, "dims", None)

    @cached_property
    def gate_thresholds(self) -> np.ndarray | float:
        """Per sensor column ``(S,)`` (or one value for all-camera models): the NIS gate."""
        dims = getattr(self.measurement, "dims", None)
        if dims is None:
            return self.config.gate_threshold(getattr(self.measurement, "dim", 2))
        return np.array([self.config.gate_threshold(d) for d in dims])

    def initial_state(self, t_s: float, x6: np.ndarray, p6: np.ndarray) -> GaussianState:
        """Augment a position-velocity mean ``(..., 6)`` and covariance ``(..., 6, 6)`` with
        the registry's parameter priors."""
        reg = self.config.parameters
        x6 = np.asarray(x6, dtype=float)
        n = reg.size
        x = np.zeros(x6.shape[:-1] + (n,))
        x[..., :6] = x6
        p = np.zeros(x6.shape[:-1] + (n, n))
        p[..., :6, :6] = p6
        if reg.parameters:
            veh = self.dynamics.vehicle
            mean, sigma = reg.prior(veh.cd, self.dynamics.height_m(x6),
                                    veh.ballistic_coefficient_kg_m2)
            x[..., 6:] = mean
            idx = np.arange(6, n)
            p[..., idx, idx] = sigma**2
        return GaussianState(float(t_s), x, p)

    def add_process_noise(self, p: np.ndarray, x_from: np.ndarray, x_to: np.ndarray,
                          dt: float) -> np.ndarray:
        """``p`` plus the random-walk and acceleration noise of a step (changes ``p``)."""
        reg = self.config.parameters
        dyn = self.dynamics
        if reg.parameters:
            idx = _DIAG[reg.size][6:]
            p[..., idx, idx] += reg.process_variance(dt, dyn.height_m(x_from)
                                                     - dyn.height_m(x_to))
        qa = self.config.acceleration_noise_m2_s3
        if qa > 0.0:
            a = abs(dt)
            eye3 = np.eye(3)
            p[..., 0:3, 0:3] += qa * a**3 / 3.0 * eye3
            p[..., 0:3, 3:6] += qa * a**2 / 2.0 * eye3
            p[..., 3:6, 0:3] += qa * a**2 / 2.0 * eye3
            p[..., 3:6, 3:6] += qa * a * eye3
        return p


@dataclass(frozen=True)
class Prediction:
    """A predicted state and ``cross``, the covariance of the previous posterior with it
    ``(..., n, n)`` (for the EKF ``P_prev Phi^T``): what a smoother needs."""

    state: GaussianState
    cross: np.ndarray


@dataclass(frozen=True)
class Update:
    """Result of one measurement update.

    ``innovation`` ``(..., S, M)`` (rad, angles wrapped; ``M`` values per sensor, padded
    for narrower kinds) with its predicted 1-sigma ``innovation_sigma`` (rad, from the
    innovation covariance), ``nis_sensor`` ``(..., S)`` (each sensor's NIS over its own
    values, before gating), ``status`` ``(..., S)`` (:data:`ACCEPTED`, :data:`ABSENT`,
    :data:`GATED`), ``nis`` ``(...)`` over the accepted ones with ``dof``.
    """

    state: GaussianState
    innovation: np.ndarray
    innovation_sigma: np.ndarray
    nis_sensor: np.ndarray
    status: np.ndarray
    nis: np.ndarray
    dof: np.ndarray


@dataclass(frozen=True)
class Gain:
    """What :func:`gated_update` hands back to a filter to finish its covariance update."""

    gain: np.ndarray  # (..., n, S M)
    innovation: np.ndarray  # (..., S M), zero where not used
    mask: np.ndarray  # (..., S M), 1.0 where used
    noise: np.ndarray  # (..., S M) measurement variances
    s_mat: np.ndarray  # (..., S M, S M) innovation covariance of the used rows
    update: Update


def _sensor_nis(y: np.ndarray, pzz: np.ndarray, pd: np.ndarray, d: np.ndarray) -> np.ndarray:
    """Each sensor's NIS ``(..., S)`` over its own ``M x M`` block of the innovation
    covariance (closed form for ``M <= 2``). Padded entries have zero innovation, zero
    cross terms and unit variance, so they add nothing."""
    s_count, m = y.shape[-2:]
    if m == 1:
        return y[..., 0] ** 2 / pd[..., 0]
    if m == 2:
        b00, b11 = pd[..., 0], pd[..., 1]
        b01 = pzz[..., d[0::2], d[1::2]]
        return (b11 * y[..., 0] ** 2 - 2.0 * b01 * y[..., 0] * y[..., 1]
                + b00 * y[..., 1] ** 2) / (b00 * b11 - b01 * b01)
    blocks = np.stack([pzz[..., s * m:(s + 1) * m, s * m:(s + 1) * m]
                       for s in range(s_count)], axis=-3).copy()
    idx = np.arange(m)
    blocks[..., idx, idx] = pd
    return np.sum(y * np.linalg.solve(blocks, y[..., None])[..., 0], axis=-1)


def gated_update(model: Model, t_s: float, x: np.ndarray, y: np.ndarray, pzz: np.ndarray,
                 pxz: np.ndarray, rdiag: np.ndarray, valid: np.ndarray) -> Gain:
    """Gate each sensor on its own NIS, stack the accepted ones, and form the gain.

    ``y`` ``(..., S, M)`` innovations (zero where ``valid`` is False or an entry is
    padding), ``pzz`` ``(..., SM, SM)`` predicted measurement covariance without noise,
    ``pxz`` ``(..., n, SM)`` state-measurement cross covariance, ``rdiag`` ``(..., S, M)``
    noise variances. Each sensor is gated at the chi-square quantile of its own dimension.
    Rejected, absent and padded rows are removed exactly (zero rows and columns).
    The returned :class:`Update` carries the new mean; its covariance is the caller's.
    """
    s_count, m = y.shape[-2:]
    k = m * s_count
    d = _DIAG[k]
    pd = pzz[..., d, d].reshape(pzz.shape[:-2] + (s_count, m)) + rdiag
    if m == 2:  # cameras: the closed form of the 2x2 block, inline (the hot path)
        b00, b11 = pd[..., 0], pd[..., 1]
        b01 = pzz[..., d[0::2], d[1::2]]
        nis_s = (b11 * y[..., 0] ** 2 - 2.0 * b01 * y[..., 0] * y[..., 1]
                 + b00 * y[..., 1] ** 2) / (b00 * b11 - b01 * b01)
    else:
        nis_s = _sensor_nis(y, pzz, pd, d)
    gated = valid & (nis_s > model.gate_thresholds)
    use = valid & ~gated
    status = np.where(valid, np.where(gated, GATED, ACCEPTED), ABSENT).astype(np.int8)
    comp, dims = model.columns
    if comp is None:
        m2 = np.repeat(use, m, axis=-1).astype(float)  # (..., S M)
        dof = m * use.sum(axis=-1)
    else:
        m2 = (use[..., None] & comp).reshape(use.shape[:-1] + (k,)).astype(float)
        dof = (use * dims).sum(axis=-1)
    yv = y.reshape(y.shape[:-2] + (k,)) * m2
    rflat = rdiag.reshape(rdiag.shape[:-2] + (k,))
    s_mat = pzz * (m2[..., :, None] * m2[..., None, :])
    s_mat[..., d, d] += np.where(m2 > 0.0, rflat, 1.0)
    pxz = pxz * m2[..., None, :]
    n = x.shape[-1]
    sol = np.linalg.solve(s_mat, np.concatenate([np.swapaxes(pxz, -1, -2), yv[..., None]],
                                                axis=-1))
    gain = np.swapaxes(sol[..., :n], -1, -2)  # (..., n, S M)
    nis = (yv * sol[..., n]).sum(axis=-1)
    x_new = x + (gain @ yv[..., None])[..., 0]
    up = Update(GaussianState(t_s, x_new, None), y, np.sqrt(pd), nis_s, status, nis, dof)
    return Gain(gain=gain, innovation=yv, mask=m2, noise=rflat * m2, s_mat=s_mat, update=up)
