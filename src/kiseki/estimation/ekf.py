"""Extended Kalman filter on [r, v (, parameters)] with RA/Dec measurements.

Functional core: :func:`predict` and :func:`update` take immutable states and return new
ones; :func:`run_ekf` folds them over an :class:`~kiseki.observations.ObservationSet` and
keeps every predicted and filtered moment and transition matrix (what a smoother needs).
Everything is batched: leading axes of the state are independent filters (Monte Carlo runs).

Update: all sensors at one epoch are stacked into one measurement; each sensor is first
gated on its own 2-dof NIS (rejected ones are reported, and enter exactly as absent
measurements: zero rows of H); the covariance is updated in Joseph form and symmetrised.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
from scipy.stats import chi2

from kiseki.dynamics import ReentryDynamics
from kiseki.estimation.parameters import ParameterRegistry
from kiseki.frames import EarthRotation
from kiseki.measurements import radec_and_jacobian, radec_covariance, wrap_angle
from kiseki.observations import ObservationSet
from kiseki.propagate import DEFAULT_MAX_STEP_S, propagate_stm
from kiseki.vehicle import Vehicle

#: Measurement status codes, per sensor and epoch.
ACCEPTED, ABSENT, GATED = 0, 1, 2
STATUS_NAMES = {ACCEPTED: "accepted", ABSENT: "absent", GATED: "rejected by innovation gate"}


@dataclass(frozen=True)
class FilterConfig:
    """Settings of a sequential estimator (documented defaults, no per-run tuning).

    Attributes
    ----------
    parameters:
        Parameters estimated beside ``[r, v]``. Default: ``log_density_scale``, the
        density-scale random walk in altitude, which absorbs density fluctuations.
    gate_probability:
        A sensor's measurement is rejected when its NIS exceeds the chi-square(2) quantile
        at this probability (0.9999 -> 18.4). Set 1.0 to switch the gate off.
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

    @cached_property
    def gate_threshold(self) -> float:
        return float("inf") if self.gate_probability >= 1.0 else float(
            chi2.ppf(self.gate_probability, 2))


@dataclass(frozen=True)
class Model:
    """What the estimators share: dynamics with the registry's state layout, and settings."""

    dynamics: ReentryDynamics
    config: FilterConfig

    @classmethod
    def build(cls, earth: EarthRotation, vehicle: Vehicle, config: FilterConfig) -> Model:
        reg = config.parameters
        dyn = ReentryDynamics(
            earth,
            vehicle,
            j2=config.j2,
            cd_index=reg.index("cd"),
            log_density_scale_index=reg.index("log_density_scale"),
        )
        return cls(dyn, config)

    @property
    def size(self) -> int:
        return self.config.parameters.size

    def initial_state(self, t_s: float, x6: np.ndarray, p6: np.ndarray) -> GaussianState:
        """Augment a position-velocity mean ``(..., 6)`` and covariance ``(..., 6, 6)`` with
        the registry's parameter priors."""
        reg = self.config.parameters
        x6 = np.asarray(x6, dtype=float)
        h0 = float(np.mean(self.dynamics.height_m(x6)))
        mean, sigma = reg.prior(self.dynamics.vehicle.cd, h0)
        n = reg.size
        x = np.zeros(x6.shape[:-1] + (n,))
        x[..., :6] = x6
        x[..., 6:] = mean
        p = np.zeros(x6.shape[:-1] + (n, n))
        p[..., :6, :6] = p6
        idx = np.arange(6, n)
        p[..., idx, idx] = sigma**2
        return GaussianState(float(t_s), x, p)


@dataclass(frozen=True)
class GaussianState:
    """Mean ``(..., n)`` and covariance ``(..., n, n)`` at ``t_s``."""

    t_s: float
    x: np.ndarray
    p: np.ndarray


@dataclass(frozen=True)
class Prediction:
    """A predicted state and the transition matrix ``(..., n, n)`` from the previous one."""

    state: GaussianState
    phi: np.ndarray


@dataclass(frozen=True)
class Update:
    """Result of one measurement update.

    ``innovation`` ``(..., S, 2)`` (rad, RA wrapped) with its predicted 1-sigma
    ``innovation_sigma`` (rad, from ``H P H^T + R``), ``nis_sensor`` ``(..., S)`` (each
    sensor's 2-dof NIS before gating), ``status`` ``(..., S)`` (:data:`ACCEPTED`,
    :data:`ABSENT`, :data:`GATED`), ``nis`` ``(...)`` over the accepted ones with ``dof``.
    """

    state: GaussianState
    innovation: np.ndarray
    innovation_sigma: np.ndarray
    nis_sensor: np.ndarray
    status: np.ndarray
    nis: np.ndarray
    dof: np.ndarray


def predict(model: Model, state: GaussianState, t_s: float) -> Prediction:
    """Propagate mean and covariance to ``t_s``; add the random-walk process noise."""
    dt = float(t_s - state.t_s)
    if dt == 0.0:
        eye = np.broadcast_to(np.eye(model.size), state.p.shape)
        return Prediction(GaussianState(float(t_s), state.x, state.p), eye)
    dyn = model.dynamics
    x, phi = propagate_stm(dyn, state.x, dt, model.config.max_step_s)
    p = phi @ state.p @ np.swapaxes(phi, -1, -2)
    reg = model.config.parameters
    if reg.parameters:
        idx = _DIAG[reg.size][6:]
        p[..., idx, idx] += reg.process_variance(dt, dyn.height_m(state.x) - dyn.height_m(x))
    qa = model.config.acceleration_noise_m2_s3
    if qa > 0.0:
        a = abs(dt)
        eye3 = np.eye(3)
        p[..., 0:3, 0:3] += qa * a**3 / 3.0 * eye3
        p[..., 0:3, 3:6] += qa * a**2 / 2.0 * eye3
        p[..., 3:6, 0:3] += qa * a**2 / 2.0 * eye3
        p[..., 3:6, 3:6] += qa * a * eye3
    return Prediction(GaussianState(float(t_s), x, p), phi)


def update(model: Model, prediction: Prediction, site_m: np.ndarray, observed: np.ndarray,
           sigma_rad: np.ndarray, valid: np.ndarray) -> Update:
    """Measurement update with the sensors' observations at the predicted epoch.

    ``site_m`` ``(S, 3)``, ``observed`` ``(..., S, 2)`` RA/Dec, ``sigma_rad`` ``(..., S)``
    and ``valid`` ``(..., S)``.
    """
    st = prediction.state
    x, p = st.x, st.p
    n = x.shape[-1]
    rho = x[..., None, 0:3] - site_m  # (..., S, 3)
    pred, jac = radec_and_jacobian(rho)  # (..., S, 2), (..., S, 2, 3)
    # Innovations, RA wrapped to (-pi, pi]; absent entries are zero (and NaN-free).
    y = np.where(valid[..., None], observed - pred, 0.0)  # (..., S, 2)
    y[..., 0] = wrap_angle(y[..., 0])
    rdiag = radec_covariance(pred[..., 1], sigma_rad)  # (..., S, 2)
    # Per-sensor gate on the 2x2 innovation covariance of each sensor alone.
    b = (jac @ p[..., None, 0:3, 0:3]) @ np.swapaxes(jac, -1, -2)
    bd = np.diagonal(b, axis1=-2, axis2=-1) + rdiag  # (..., S, 2)
    b00, b11, b01 = bd[..., 0], bd[..., 1], b[..., 0, 1]
    nis_s = (b11 * y[..., 0] ** 2 - 2.0 * b01 * y[..., 0] * y[..., 1]
             + b00 * y[..., 1] ** 2) / (b00 * b11 - b01 * b01)
    gated = valid & (nis_s > model.config.gate_threshold)
    use = valid & ~gated
    status = np.where(valid, np.where(gated, GATED, ACCEPTED), ABSENT).astype(np.int8)
    # Stack the accepted sensors; rejected and absent ones get zero rows of H.
    s_count = rho.shape[-2]
    m2 = np.repeat(use, 2, axis=-1).astype(float)  # (..., 2S)
    hj = jac.reshape(jac.shape[:-3] + (2 * s_count, 3)) * m2[..., None]
    yv = y.reshape(y.shape[:-2] + (2 * s_count,)) * m2
    rflat = rdiag.reshape(rdiag.shape[:-2] + (2 * s_count,))
    hp = hj @ p[..., 0:3, :]  # H P, (..., 2S, n)
    s_mat = hp[..., 0:3] @ np.swapaxes(hj, -1, -2)
    diag = _DIAG[2 * s_count]
    s_mat[..., diag, diag] += np.where(m2 > 0.0, rflat, 1.0)
    sol = np.linalg.solve(s_mat, np.concatenate([hp, yv[..., None]], axis=-1))
    gain = np.swapaxes(sol[..., :n], -1, -2)  # (..., n, 2S)
    nis = (yv * sol[..., n]).sum(axis=-1)
    x_new = x + (gain @ yv[..., None])[..., 0]
    ikh = np.zeros(p.shape)
    ikh[..., 0:3] = -(gain @ hj)
    ikh[..., _DIAG[n], _DIAG[n]] += 1.0
    p_new = ikh @ p @ np.swapaxes(ikh, -1, -2) + (gain * (rflat * m2)[..., None, :]) @ \
        np.swapaxes(gain, -1, -2)
    p_new = 0.5 * (p_new + np.swapaxes(p_new, -1, -2))
    dof = 2 * use.sum(axis=-1)
    return Update(GaussianState(st.t_s, x_new, p_new), y, np.sqrt(bd), nis_s, status, nis,
                  dof)


_DIAG = {n: np.arange(n) for n in range(1, 64)}


@dataclass(frozen=True)
class FilterResult:
    """Every epoch of a sequential pass; arrays are ``(..., K, ...)`` (batch first).

    ``x_pred``/``p_pred`` are the predicted moments at each epoch, ``phi`` the transition
    from the previous epoch, ``x``/``p`` the filtered ones. ``status``, ``innovation``,
    ``innovation_sigma`` and ``nis_sensor`` are per sensor; ``nis`` and ``dof`` per epoch.
    """

    t_s: np.ndarray
    x_pred: np.ndarray
    p_pred: np.ndarray
    phi: np.ndarray
    x: np.ndarray
    p: np.ndarray
    innovation: np.ndarray
    innovation_sigma: np.ndarray
    nis_sensor: np.ndarray
    status: np.ndarray
    nis: np.ndarray
    dof: np.ndarray

    def rejected_counts(self) -> np.ndarray:
        """Gated measurements per sensor, summed over epochs: ``(..., S)``."""
        return np.count_nonzero(self.status == GATED, axis=-2)


def run_ekf(model: Model, observations: ObservationSet, initial: GaussianState,
            progress=None) -> FilterResult:
    """Filter a whole :class:`ObservationSet`, starting from ``initial`` (at or before the
    first epoch). ``progress`` is an optional callable ``(k, K)``."""
    obs = observations
    k_count = obs.t_s.size
    batch = initial.x.shape[:-1]
    n = initial.x.shape[-1]
    s_count = len(obs.sensors)
    out = {
        "x_pred": np.empty(batch + (k_count, n)),
        "p_pred": np.empty(batch + (k_count, n, n)),
        "phi": np.empty(batch + (k_count, n, n)),
        "x": np.empty(batch + (k_count, n)),
        "p": np.empty(batch + (k_count, n, n)),
        "innovation": np.empty(batch + (k_count, s_count, 2)),
        "innovation_sigma": np.empty(batch + (k_count, s_count, 2)),
        "nis_sensor": np.empty(batch + (k_count, s_count)),
        "status": np.empty(batch + (k_count, s_count), dtype=np.int8),
        "nis": np.empty(batch + (k_count,)),
        "dof": np.empty(batch + (k_count,), dtype=int),
    }
    radec_b = np.broadcast_to(obs.radec_rad, batch + obs.radec_rad.shape[-3:])
    sigma_b = np.broadcast_to(obs.sigma_rad, batch + obs.sigma_rad.shape[-2:])
    valid_b = np.broadcast_to(obs.valid, batch + obs.valid.shape[-2:])
    state = initial
    for k in range(k_count):
        pr = predict(model, state, float(obs.t_s[k]))
        up = update(model, pr, obs.site_m[k], radec_b[..., k, :, :], sigma_b[..., k, :],
                    valid_b[..., k, :])
        state = up.state
        out["x_pred"][..., k, :] = pr.state.x
        out["p_pred"][..., k, :, :] = pr.state.p
        out["phi"][..., k, :, :] = pr.phi
        out["x"][..., k, :] = state.x
        out["p"][..., k, :, :] = state.p
        out["innovation"][..., k, :, :] = up.innovation
        out["innovation_sigma"][..., k, :, :] = up.innovation_sigma
        out["nis_sensor"][..., k, :] = up.nis_sensor
        out["status"][..., k, :] = up.status
        out["nis"][..., k] = up.nis
        out["dof"][..., k] = up.dof
        if progress is not None:
            progress(k + 1, k_count)
    return FilterResult(t_s=np.asarray(obs.t_s, dtype=float), **out)
