"""A camera's systematic error: its calibration, carried as a walking pointing bias.

What real cameras show (issue 21, DN141125_01, three DFN cameras): the post-fit residuals
across the track are smaller than the per-point errors the files give (46", 56", 26" RMS
against 99", 88", 155") but strongly correlated from point to point (lag-one correlation
0.98, 0.77, 0.61), and the second differences of a camera's own directions, which cancel
anything smooth, scatter by only 3-20" across the track. The error is therefore mostly
not white: it is the camera's astrometric calibration (one plate solution serves the whole
track), the same for neighbouring points and changing slowly across the image. Treated as
white, it averages down over hundreds of points and the trajectory's sigma is several times
too small: leaving one camera out moved the trajectory outside 3 sigma of the nested
difference at most epochs.

The model chosen (after WMPL's and DFN's practice of taking the per-point errors a network
writes as its astrometric accuracy): a camera whose per-point errors are known (from its
file or a sensors file) keeps them as white noise and also carries a pointing bias
``(b_x, b_y)`` on the sky (:mod:`kiseki.measurements`), each component with a prior
1-sigma of the camera's median per-point sigma over sqrt(2) (so that the bias alone is as
large as the quoted error on the sky), walking so that over the camera's span of
measurements it adds the same variance again (the calibration at one end of the track is
partly independent of the other). Both numbers come from the camera's own file, not from
a fit with the other cameras, so that a solution without one camera carries exactly the
same error model for the rest: cross-validation is not circular and the nested difference
of covariances is a variance.

A camera whose file gives no per-point errors (its sigma estimated from its residuals,
:mod:`kiseki.estimation.noise`) has a calibration too, and its residual sigma cannot hold
it: the residuals are what the fit leaves, and a smooth calibration error is what a fit
absorbs (a two-station solution puts each camera's plane through its own lines of sight).
Its bias's prior is therefore not taken from the fit either: it is the astrometric accuracy
of its network (:data:`NETWORK_ACCURACY`, by the network the file names: a GFE ``origin``,
a CMN INF file), or :data:`DEFAULT_ACCURACY_ARCSEC` for a network without a published
figure here, on the sky (1/sqrt(2) of it per component), walking as above. The residual
sigma is then the white part alone (the bias takes the smooth part out of the residuals).
A network's figure is a typical camera's, and a camera may be far worse (issue 20: one
without per-point errors 0.1-0.5 deg off; its clock offset then takes the part of the
error along the track, which a clock cannot tell from a pointing error, and is 5 of its
sigmas wrong). So the data may contradict it (:func:`data_accuracy`): after the solve, the
camera's smoothed bias and its covariance give the maximum-likelihood scale of its prior
(type-II, on the directions the data fix: across the track), and where the likelihood
ratio over the network's figure passes chi-square(1)'s 99 % (:data:`CONTRADICTED_LR`) the
camera is solved again with the scale its data say, and warned about. The along-track
part, which its clock takes, then has the same prior as the part across the track that
was measured: the calibration error is isotropic on the sky. It is the camera's own data
and the others' of the same solve: a cross-validation's solve without a camera finds it
again without that camera.

Which cameras carry one (``pointing_bias``): by default (``"auto"``) those whose network
file gives both its station and its per-point errors (DFN / GFE ECSV: a fireball network's
calibrated cameras), those whose sigma comes from their residuals, and those whose file
names a network and gives no per-point errors whatever gives their sigma (the network's
accuracy as the prior: a sensors file that states a network camera's white sigma does not
calibrate it). A sensors file's sigma for a camera whose file names no network is the
user's own statement of its whole error (a campaign's instruments, a simulation, the live
service's stations): a bias there only on request (``True``). Bearings (an aircraft's
tracker) carry none.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from kiseki.errors import InputError
from kiseki.estimation.model import GATED
from kiseki.observations import ObservationSet

#: The command line's words for ``pointing_bias``.
POINTING_CHOICES = {"auto": "auto", "on": True, "off": False}
#: The bias's prior 1-sigma per sky component as a fraction of the camera's per-point
#: sigma: 1/sqrt(2), so that both components together are the quoted error on the sky.
PRIOR_FRACTION = 1.0 / np.sqrt(2.0)
#: A camera seen for less than this (s) gets its walk over this span (a single frame
#: would otherwise divide by zero).
MIN_SPAN_S = 1.0
#: The calibration accuracy (arcsec on the sky, 1-sigma) taken for a camera whose file gives
#: no per-point errors and whose network has no published figure in :data:`NETWORK_ACCURACY`:
#: one arcminute, FRIPON's published all-sky figure (below), a stated default and not a
#: measurement of any other network.
DEFAULT_ACCURACY_ARCSEC = 60.0


@dataclass(frozen=True)
class NetworkAccuracy:
    """A network's astrometric (calibration) accuracy on the sky and where it comes from."""

    arcsec: float
    source: str


#: Networks whose files carry no per-point errors, by the word that names them in a file
#: (GFE ``origin``, the CMN reader's ``network``): the accuracy of their plate calibration.
#: Only FRIPON's is a published figure; the rest take the stated default until a figure
#: with a source is put here (the table is the one place to do it).
NETWORK_ACCURACY = {
    "FRIPON": NetworkAccuracy(60.0, "Jeanne et al. 2019, A&A 627, A78: 1 arcmin (0.1 pixel) "
                                    "down to 5 deg elevation"),
    **{name: NetworkAccuracy(DEFAULT_ACCURACY_ARCSEC, "kiseki's stated default (no published "
                                                      "figure checked)")
       for name in ("CMN", "RMS", "GMN", "CAMS", "UFO", "UKMON", "ALLSKY7")},
}
DEFAULT_ACCURACY = NetworkAccuracy(DEFAULT_ACCURACY_ARCSEC,
                                   "kiseki's stated default (network not named in its file)")


def network_accuracy(series) -> tuple[str | None, NetworkAccuracy]:
    """The network a camera's ``series`` (as read) name and its accuracy: the first word of
    a ``network`` or ``origin`` meta item found in :data:`NETWORK_ACCURACY` (any case), else
    ``(None, DEFAULT_ACCURACY)``."""
    for a in series:
        meta = a.metadata or {}
        for key in ("network", "origin"):
            words = str(meta.get(key, "")).replace("/", " ").split()
            if words and words[0].upper() in NETWORK_ACCURACY:
                name = words[0].upper()
                return name, NETWORK_ACCURACY[name]
    return None, DEFAULT_ACCURACY


def pointing_columns(obs: ObservationSet, series, unknown_noise, choice) -> list[int]:
    """The camera columns of ``obs`` that carry a pointing bias for ``choice`` (``"auto"``,
    ``True`` or ``False``): never bearings; the ``unknown_noise`` columns (sigmas from
    residuals) unless ``False``; for ``"auto"`` else only cameras whose file (``series``, as
    read) gives its station and its per-point errors, and cameras whose file names a
    network (:func:`network_accuracy`) and gives no per-point errors, whatever gives their
    sigma (a network's camera keeps its calibration when a sensors file states its white
    sigma; the CMN event given 60": -11.8 combined sigma without it, +2.1 with); ``True``:
    every camera, a sensors file's too."""
    if choice not in ("auto", True, False):
        raise InputError(f"must be auto, on or off, got {choice!r}", field="--pointing-bias")
    if choice is False:
        return []
    kinds = obs.sensor_kinds
    out = []
    for j, sensor in enumerate(obs.sensors):
        if kinds[j] != "radec":
            continue
        mine = [a for a in series if a.sensor_id == sensor.id]
        if choice == "auto" and j not in unknown_noise and not any(
                a.sensor is not None and a.sigma_arcsec is not None for a in mine) and not (
                uncalibrated(mine) and network_accuracy(mine)[0] is not None):
            continue
        out.append(j)
    return out


def uncalibrated(series) -> bool:
    """Whether a camera's ``series`` (as read) give no per-point errors: its calibration is
    then its network's accuracy (or what its own data say), not its files'."""
    return not any(a.sigma_arcsec is not None for a in series)


def pointing_priors(obs: ObservationSet, columns, accuracy_rad=None
                    ) -> tuple[dict[str, float], dict[str, float]]:
    """The pointing-bias prior 1-sigma (rad) and walk (rad per sqrt(s)) of each camera
    column in ``columns`` (indices into ``obs.sensors``; cameras only) from its own
    per-point sigmas, or from its network's accuracy on the sky (rad) where
    ``accuracy_rad`` (by sensor id) gives one, and its span of measurements."""
    sigma, walk = {}, {}
    kinds = obs.sensor_kinds
    accuracy_rad = accuracy_rad or {}
    for j in columns:
        ok = obs.valid[:, j]
        if kinds[j] != "radec" or np.count_nonzero(ok) < 2:
            continue
        sid = obs.sensors[j].id
        on_sky = accuracy_rad.get(sid, float(np.median(obs.sigma_rad[ok, j])))
        s = float(on_sky) * PRIOR_FRACTION
        span = max(float(np.ptp(obs.t_s[ok])), MIN_SPAN_S)
        sigma[sid] = s
        walk[sid] = s / np.sqrt(span)
    return sigma, walk


#: The likelihood ratio (chi-square with 1 degree of freedom, 99 %) beyond which a camera's
#: own data contradict the calibration accuracy its network is taken to have.
CONTRADICTED_LR = 6.635
#: The least information the data must carry on a direction of the bias (as a share of the
#: prior's, ``1 / prior variance``) for its estimate there to count: one the prior holds
#: nearly alone is the linearisation's more than the data's (the CMN event's two cameras,
#: whose smoothed biases sit at 5-6 prior sigma with the prior's variance unreduced,
#: 0.08 of it, the smoother not converging). At 0.5 it also left out issue 20's hard event's
#: CAMS camera, 0.2 deg off and alone on the first points, in draws where the direction its
#: error shows in carried 0.26-0.29 of it (seeds 1 and 4: its data said 368" and 669",
#: likelihood ratios 12.7 and 49; with its 60" prior its speed at the first point was 9 and
#: 8 sigma off).
MIN_INFORMATION = 0.2
#: The largest calibration error (rad on the sky per component) a scale is fitted up to:
#: beyond a degree the camera is not measuring this object.
MAX_SCALE_RAD = np.radians(1.0)


def _scale_loglik(q: float, j: np.ndarray, y: np.ndarray, g: float) -> float:
    """The marginal log-likelihood (constants dropped) of a bias prior variance ``q`` per
    component from the data's information ``j`` (eigenvalues) and its projections ``y``
    (of ``P^-1 b``) on the eigenvectors; ``g`` scales ``q`` to the prior variance at the
    point (its walk since the start)."""
    keep = j > 0.0
    jk, yk = j[keep], y[keep]
    a = 1.0 + q * g * jk
    return float(-0.5 * np.sum(np.log(a) + yk**2 / (jk * a)))


def data_accuracy(est, sensor_ids) -> dict[str, tuple[float, float]]:
    """For each camera in ``sensor_ids`` that carries a pointing bias in ``est`` and kept a
    point: the calibration accuracy its own data say (rad on the sky: the maximum-likelihood
    prior scale, never below the prior used) and the likelihood ratio of that scale over
    the prior's (2 ln; chi-square with 1 degree of freedom where the prior is right).

    The smoothed bias ``b`` at the camera's first kept point, with its covariance ``P``,
    is the prior (variance ``s0^2`` per component, walked since the start) updated by the
    data; the data's own information is ``J = P^-1 - I / prior`` and their estimate
    ``J^-1 P^-1 b``, which has the covariance ``s^2 I + J^-1`` for a prior of ``s``: the
    marginal likelihood of ``s`` (type-II maximum likelihood, a Gaussian in the linearised
    fit). A direction the data do not fix (``J`` near zero: a bias along the track, which a
    clock offset can take) says nothing of ``s``; one they fix does."""
    obs = est.observations
    reg = est.model.config.parameters
    ids = [s.id for s in obs.sensors]
    pointings = reg.pointings()
    out = {}
    for sid in sensor_ids:
        par = pointings.get(sid)
        if par is None or sid not in ids:
            continue
        col = ids.index(sid)
        kept = np.flatnonzero(obs.valid[:, col] & (est.result.status[:, col] != GATED))
        if kept.size == 0:
            continue
        k = int(kept[0])
        i = reg.index(par.name)
        s0 = float(par.prior_sigma)
        prior_k = s0**2 + float(par.walk) ** 2 * float(obs.t_s[k] - obs.t_s[0])
        try:
            q, lr = prior_scale(est.x[k, i:i + 2], est.p[k, i:i + 2, i:i + 2], s0**2, prior_k)
        except np.linalg.LinAlgError:
            continue
        out[sid] = (float(np.sqrt(q) / PRIOR_FRACTION), lr)
    return out


def prior_scale(b: np.ndarray, p: np.ndarray, q0: float, prior_var: float,
                q_max: float = MAX_SCALE_RAD**2) -> tuple[float, float]:
    """The maximum-likelihood prior variance per component ``q >= q0`` of a bias whose
    posterior is ``b`` ``(n,)`` with covariance ``p`` ``(n, n)`` under a prior ``N(0,
    prior_var I)`` (``prior_var`` being ``q0`` walked to the point: ``q`` scales it), and
    the likelihood ratio ``2 (ln L(q) - ln L(q0))``. Raises ``LinAlgError`` for a singular
    ``p``. ``q`` is sought up to ``q_max``. Directions where the data's information is
    under :data:`MIN_INFORMATION` of the prior's are left out; with none left, ``(q0, 0)``."""
    from scipy.optimize import minimize_scalar

    p_inv = np.linalg.inv(p)
    info = p_inv - np.eye(b.size) / prior_var
    j, v = np.linalg.eigh(0.5 * (info + info.T))
    j = np.where(j * prior_var >= MIN_INFORMATION, j, 0.0)
    if not np.any(j > 0.0):
        return q0, 0.0
    y = v.T @ (p_inv @ b)
    g = prior_var / q0
    at_prior = _scale_loglik(q0, j, y, g)
    best = minimize_scalar(lambda u: -_scale_loglik(np.exp(u), j, y, g),
                           bounds=(np.log(q0), np.log(max(q_max, q0))),
                           method="bounded")
    q = float(np.exp(best.x))
    return q, max(2.0 * (-float(best.fun) - at_prior), 0.0)
