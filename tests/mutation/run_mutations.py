"""Mutation check: plant realistic bugs one at a time and see that the tests catch each.

Not collected by pytest (the name does not start with ``test_``) and not run in CI: run it
by hand before resolving a change to the models or estimators::

    python tests/mutation/run_mutations.py            # each mutation against its subset
    python tests/mutation/run_mutations.py --full     # each against the whole suite
    python tests/mutation/run_mutations.py --only j2_sign clock_sign
    python tests/mutation/run_mutations.py --list
    python tests/mutation/run_mutations.py --python   # the kernels as plain Python

Every mutation changes a kernel's package, so with numba each run recompiles the kernels
(about 20 s); ``--python`` runs them with ``NUMBA_DISABLE_JIT=1`` instead (no compiling, the
same formulas; slower tests).

The repository (without ``.git``) is copied once to a temporary folder. For each mutation
the named file under ``src/kiseki`` is restored, the exact old text (which must occur
exactly once, or the script stops) is replaced, and pytest runs on the copy with
``PYTHONPATH=<copy>/src`` and ``-x -q -p no:cacheprovider``. A mutation is *caught* when
pytest fails (the first failing test is reported), *missed* when every test passes. The
unmutated copy runs first: if it fails, nothing else is meaningful and the script stops.
Exit status: 0 when every mutation is caught, 1 otherwise.
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
#: One mutation's pytest run may take at most this long (s); longer counts as a hang.
TIMEOUT_S = 600.0


@dataclass(frozen=True)
class Mutation:
    """One planted bug: in ``src/kiseki/<path>``, each ``old`` text replaced by its ``new``
    (several pairs for a bug that touches more than one line, as a sign slip in a model and
    its Jacobian); ``tests`` is the subset run without ``--full``; ``why`` is what the bug
    stands for."""

    name: str
    path: str
    old: tuple[str, ...]
    new: tuple[str, ...]
    tests: tuple[str, ...]
    why: str


def _m(name, path, old, new, tests, why) -> Mutation:
    old = (old,) if isinstance(old, str) else tuple(old)
    new = (new,) if isinstance(new, str) else tuple(new)
    tests = (tests,) if isinstance(tests, str) else tuple(tests)
    return Mutation(name, path, old, new, tests, why)


MUTATIONS: tuple[Mutation, ...] = (
    # The six that passed every test before the authority tests (issue 10, item 7).
    _m("j2_sign", "dynamics.py",
       "J2_K = -1.5 * J2_EARTH", "J2_K = 1.5 * J2_EARTH",
       "tests/test_authority_gravity.py", "J2 term with its sign flipped (model and Jacobian)"),
    _m("ukf_ra_mean_arithmetic", "measurements.py",
       "return np.where(wrapped, circ, lin)", "return lin",
       "tests/test_authority_ukf.py", "UKF RA mean taken arithmetically, not on the circle"),
    _m("ukf_centre_weight", "estimation/ukf.py",
       "wc[0] += 1.0 - self.alpha**2 + self.beta", "wc[0] += 1.0 - self.alpha + self.beta",
       "tests/test_authority_ukf.py", "UKF centre covariance weight with 1 - alpha"),
    _m("early_fit_pointing_east_dropped", "estimation/initial.py",
       "        cols[rows, :, k] = east[on]", "        cols[rows, :, k] = 0.0 * east[on]",
       "tests/test_initial_geometry.py",
       "the start from the data not marginal over a camera's east pointing bias"),
    _m("early_fit_pointing_turn_dropped", "estimation/initial.py",
       "        proj[on] = turn @ proj[on]", "        proj[on] = proj[on]",
       "tests/test_initial_geometry.py",
       "the early fit's Jacobian without the east/north basis turning with the direction "
       "(the fit stops short of its minimum, unconverged)"),
    _m("pointing_tilt_dropped", "measurements.py",
       "                    jr[0, j] += tilt * jr[1, j]",
       "                    jr[0, j] += 0.0 * tilt * jr[1, j]",
       "tests/test_measurements.py",
       "the RA row's sec(Dec) tan(Dec) term of a pointing bias left out of the Jacobian"),
    _m("pointing_east_sign", "measurements.py",
       ("pred[s, 0] += lin[bi] * sec", "hmat[row, bi + c] = sec if c == 0 else 1.0"),
       ("pred[s, 0] -= lin[bi] * sec", "hmat[row, bi + c] = -sec if c == 0 else 1.0"),
       "tests/test_measurements.py",
       "a pointing bias applied westward (model and Jacobian consistent, convention wrong)"),
    _m("simulated_turn_sense", "simulation_fireball.py",
       "    kxu = np.cross(k, u)", "    kxu = np.cross(u, k)",
       "tests/test_simulated_event.py",
       "a simulated camera's pointing error turned the wrong way about its axis (issue 21's "
       "rotation draw against scipy's rotations)"),
    _m("pointing_walk_over_span", "estimation/systematic.py",
       "walk[sid] = s / np.sqrt(span)", "walk[sid] = s / span",
       "tests/test_honest_sigmas.py",
       "the bias's walk divided by the span instead of its square root (too stiff a bias)"),
    _m("network_prior_from_the_fit", "estimation/systematic.py",
       "on_sky = accuracy_rad.get(sid, float(np.median(obs.sigma_rad[ok, j])))",
       "on_sky = float(np.median(obs.sigma_rad[ok, j]))",
       "tests/test_network_calibration.py",
       "a camera without per-point errors given a bias prior from its residual sigma (a "
       "fit-dependent prior) instead of its network's accuracy"),
    _m("contradicted_one_sided", "estimation/noise.py",
       "if ratio > CONTRADICTED_FACTOR or ratio < 1.0 / CONTRADICTED_FACTOR:",
       "if ratio > CONTRADICTED_FACTOR:",
       "tests/test_network_calibration.py",
       "a sensors file's sigma far wider than the camera's residuals kept (an inflated "
       "sigma never questioned)"),
    _m("clock_sign", "measurements.py",
       ("rho0 = lin[0] + lin[3] * dtc", "rho1 = lin[1] + lin[4] * dtc",
        "rho2 = lin[2] + lin[5] * dtc", "hmat[row, 3 + j] = jr[c, j] * dtc",
        "hmat[row, ci] = jr[c, 0] * lin[3] + jr[c, 1] * lin[4] + jr[c, 2] * lin[5]"),
       ("rho0 = lin[0] - lin[3] * dtc", "rho1 = lin[1] - lin[4] * dtc",
        "rho2 = lin[2] - lin[5] * dtc", "hmat[row, 3 + j] = -jr[c, j] * dtc",
        "hmat[row, ci] = -(jr[c, 0] * lin[3] + jr[c, 1] * lin[4] + jr[c, 2] * lin[5])"),
       "tests/test_authority_angles.py",
       "clock offset sign reversed in the seen position and its Jacobian"),
    _m("eme2000_bias_backwards", "frames.py",
       "return np.asarray(vectors, dtype=float) @ frame_bias_matrix(epoch_tt)\n",
       "return np.asarray(vectors, dtype=float) @ frame_bias_matrix(epoch_tt).T\n",
       "tests/test_authority_angles.py", "EME2000 frame bias applied backwards"),
    # Issue 19: layers that only point down; writers that only format.
    _m("domain_imports_io", "sensors.py",
       '    """WGS84 latitude, longitude (deg) and height (m) of a track\'s first point."""',
       '    """WGS84 latitude, longitude (deg) and height (m) of a track\'s first point."""\n'
       "    from kiseki.io.inputs import read_sensors  # noqa: F401",
       "tests/test_layers.py", "a domain module importing a reader (an import up a layer)"),
    _m("refraction_kept_for_writers", "products/estimate.py",
       "    if not ser.refracted:\n        return ser\n",
       "    if ser.refracted:\n        return ser\n",
       "tests/test_fireball.py",
       "the series handed to the writers keep apparent elevations"),
    _m("refraction_added", "ingest.py",
       "return ser.angle_2_deg - bennett_refraction_deg(ser.angle_2_deg)",
       "return ser.angle_2_deg + bennett_refraction_deg(ser.angle_2_deg)",
       "tests/test_authority_angles.py", "refraction added instead of removed"),
    # Issue 18: the kernels are the one implementation; bugs in what they share.
    _m("cholesky_pivot", "numerics.py",
       "s = a[j, j] - shift", "s = a[j, j] + shift",
       "tests/test_kernels.py", "the floor test's shift added instead of subtracted"),
    _m("transition_series_term", "propagate.py",
       "inner[i, j] = ah2[i, j] * (1.0 / 24.0) + ah[i, j] * (1.0 / 6.0) + (",
       "inner[i, j] = ah2[i, j] * (1.0 / 12.0) + ah[i, j] * (1.0 / 6.0) + (",
       "tests/test_propagate.py", "exp(A h) series with 1/12 for 1/24"),
    _m("joseph_sign", "estimation/ekf.py",
       "            ikh[i, j] -= t", "            ikh[i, j] += t",
       "tests/test_kernels.py", "I + K H for I - K H in the Joseph form"),
    _m("bound_skips_noise", "estimation/bound.py",
       "pp = mm(phi, cross) + q", "pp = mm(phi, cross)",
       "tests/test_kernels.py", "the bound's prediction without its process noise"),
    _m("descent_gravity_pole", "descent/flight.py",
       "gravity(r[i, 0], r[i, 1], r[i, 2], 0.0, 0.0, 1.0,",
       "gravity(r[i, 0], r[i, 1], r[i, 2], 1.0, 0.0, 0.0,",
       "tests/test_descent_flight.py", "the descent's J2 about the wrong axis"),
    # Others of the kind we would make.
    _m("drag_sign", "dynamics.py",
       "a_drag = (-ks * u0, -ks * u1, -ks * u2)",
       "a_drag = (ks * u0, ks * u1, ks * u2)",
       "tests/test_dynamics.py", "drag along the Earth-relative velocity"),
    _m("lift_jacobian_factor_2", "dynamics.py",
       "kq = 2.0 * q_lift / speed2", "kq = q_lift / speed2",
       "tests/test_dynamics.py", "missing factor 2 in d|v|^2/dv of the lift Jacobian"),
    _m("bowring_e2_for_ep2", "frames.py",
       "num = z + _EP2 * WGS84_B_M * sb * sb * sb",
       "num = z + WGS84_E2 * WGS84_B_M * sb * sb * sb",
       "tests/test_dynamics.py tests/test_authority_height.py",
       "e^2 for e'^2 in Bowring's latitude (height and its normal)"),
    _m("density_gradient_sign", "atmosphere.py",
       "drho = -rho / atm[2, i]", "drho = rho / atm[2, i]",
       "tests/test_dynamics.py", "density derivative with the wrong sign"),
    _m("msis_latitude_for_longitude", "atmosphere.py",
       "out = pymsis.calculate(dates, lon, lat, h / 1e3,",
       "out = pymsis.calculate(dates, lat, lon, h / 1e3,",
       "tests/test_atmosphere_msis.py", "latitude and longitude swapped in the NRLMSIS call"),
    _m("msis_f107_for_its_mean", "atmosphere.py",
       ("h / 1e3, np.full(n, float(sw.f107_sfu)),",
        "np.full(n, float(sw.f107a_sfu)), np.full((n, 7)"),
       ("h / 1e3, np.full(n, float(sw.f107a_sfu)),",
        "np.full(n, float(sw.f107_sfu)), np.full((n, 7)"),
       "tests/test_atmosphere_msis.py", "F10.7 and its 81-day mean swapped for NRLMSIS"),
    _m("land_ignores_the_folders_atmosphere", "io/landing_inputs.py",
       "        return LandingSource(start, name, str(p), tuple(stations), atmosphere)",
       "        return LandingSource(start, name, str(p), tuple(stations))",
       "tests/test_estimate_msis.py",
       "kiseki land on an msis estimate folder flying US76, not the estimate's table"),
    _m("land_table_over_the_wind_file", "apps/land.py",
       "    if air is not None:\n        return air, {",
       "    if air is not None and atmosphere is None:\n        return air, {",
       "tests/test_estimate_msis.py",
       "the estimate's table flown though a wind file was given"),
    _m("atmosphere_block_space_weather_swapped", "atmosphere.py",
       ("        sw = SpaceWeather(float(value(\"space_weather.f107_sfu\", float)),\n"
        "                          float(value(\"space_weather.f107a_sfu\", float)),"),
       ("        sw = SpaceWeather(float(value(\"space_weather.f107a_sfu\", float)),\n"
        "                          float(value(\"space_weather.f107_sfu\", float)),"),
       "tests/test_landing_commands.py",
       "a summary's space weather read back with F10.7 and its mean swapped"),
    _m("column_density_own_band_twice", "atmosphere.py",
       "    above = np.append(np.cumsum(whole[::-1])[::-1][1:], 0.0)  # the bands over band i",
       "    above = np.cumsum(whole[::-1])[::-1]  # the bands over band i",
       "tests/test_atmosphere.py",
       "the air column above a height counting its own band twice (the alpha-beta heights)"),
    _m("estimate_table_latitude_for_longitude", "estimation/solve.py",
       "        return atmosphere.at(epoch, np.degrees(lat), np.degrees(lon), PLACED_FROM_DATA)",
       "        return atmosphere.at(epoch, np.degrees(lon), np.degrees(lat), PLACED_FROM_DATA)",
       "tests/test_estimate_msis.py",
       "an estimate's NRLMSIS table placed with latitude and longitude swapped"),
    _m("fragmentation_pressure_exponential_always", "products/fragmentation.py",
       ("    where = (t_s, height_m, speed_m_s, sigma_h_m, sigma_v_m_s, log_density_scale,\n"
        "             est.atmosphere.bands())",),
       ("    where = (t_s, height_m, speed_m_s, sigma_h_m, sigma_v_m_s, log_density_scale)",),
       "tests/test_estimate_msis.py",
       "fragmentation's rho v^2 in the exponential bands whatever the estimate flew"),
    _m("band_search_strict", "atmosphere.py",
       "        if atm[0, mid] <= h:", "        if atm[0, mid] < h:",
       "tests/test_atmosphere.py tests/test_atmosphere_msis.py",
       "a height at a band's base read from the band below"),
    _m("earth_rotation_sign", "frames.py",
       "return ERA_RATE_RAD_S * self.q[2]", "return -ERA_RATE_RAD_S * self.q[2]",
       "tests/test_frames.py tests/test_dynamics.py",
       "Earth rotation vector reversed (site velocity, v_er)"),
    _m("rk4_weights", "propagate.py",
       "out[i] = x[i] + (dt / 6.0) * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])",
       "out[i] = x[i] + (dt / 6.0) * (k1[i] + 2.0 * k2[i] + k3[i] + 2.0 * k4[i])",
       "tests/test_propagate.py", "RK4 stage weights swapped"),
    _m("azimuth_from_east", "frames.py",
       "return np.stack(np.broadcast_arrays(ce * np.sin(az), ce * np.cos(az), np.sin(el)),",
       "return np.stack(np.broadcast_arrays(ce * np.cos(az), ce * np.sin(az), np.sin(el)),",
       "tests/test_measurements.py", "azimuth counted from east instead of north"),
    _m("wrap_to_0_2pi", "numerics.py",
       "return math.pi - (math.pi - a) % (2.0 * math.pi)",
       "return a % (2.0 * math.pi)",
       "tests/test_measurements.py", "RA residual wrapped to [0, 2 pi) instead of (-pi, pi]"),
    _m("ra_variance_without_cos_dec", "measurements.py",
       "rdiag[s, 0] = s2 / (cd * cd)", "rdiag[s, 0] = s2",
       "tests/test_measurements.py tests/test_authority_estimation.py",
       "RA variance without the 1 / cos^2(dec) of isotropic noise"),
    _m("gate_dof", "estimation/model.py",
       "return _gate_threshold(self.gate_probability, int(dof))",
       "return _gate_threshold(self.gate_probability, int(dof) - 1)",
       "tests/test_authority_estimation.py", "gate threshold taken with one dof too few"),
    _m("nis_cross_term_sign", "estimation/model.py",
       "nis_s[s] = (b11 * y[s, 0] ** 2 - 2.0 * b01 * y[s, 0] * y[s, 1]",
       "nis_s[s] = (b11 * y[s, 0] ** 2 + 2.0 * b01 * y[s, 0] * y[s, 1]",
       "tests/test_authority_estimation.py", "sign of the cross term of the 2x2 NIS"),
    _m("joseph_noise_term_dropped", "estimation/ekf.py",
       "p_new = symmetric(mt(mm(ikh, pp), ikh) + mt(gn, gain))",
       "p_new = symmetric(mt(mm(ikh, pp), ikh))",
       "tests/test_kernels.py", "Joseph-form update without its K R K^T term"),
    _m("rts_skips_first_epoch", "estimation/smoother.py",
       "for k in range(start, -1, -1):", "for k in range(start, 0, -1):",
       "tests/test_kernels.py", "off-by-one in the RTS loop: epoch 0 not smoothed"),
    _m("density_walk_per_metre", "estimation/model.py",
       "descent_km = abs(h_from - h_to) / 1e3", "descent_km = abs(h_from - h_to)",
       "tests/test_authority_estimation.py",
       "density random walk per metre instead of per km of descent"),
    _m("tai_read_as_utc", "io/kvn.py",
       '"TAI": "tai",', '"TAI": "utc",',
       "tests/test_tdm.py", "TAI epochs taken as UTC (34 s in 2010)"),
    _m("ecsv_lat_lon_swapped", "io/gfe.py",
       'STATION_KEYS = ("obs_latitude", "obs_longitude", "obs_elevation")',
       'STATION_KEYS = ("obs_longitude", "obs_latitude", "obs_elevation")',
       "tests/test_fireball_inputs.py", "station latitude and longitude swapped in the reader"),
    _m("sigma_arcsec_as_arcmin", "ingest.py",
       "else np.radians(np.asarray(ser.sigma_arcsec) / 3600.0))",
       "else np.radians(np.asarray(ser.sigma_arcsec) / 60.0))",
       "tests/test_authority_estimation.py", "per-point sigma converted from arcmin, not arcsec"),
    # Issue 24: the survivors, each held by an outside authority, and bugs of the same
    # modules' kind.
    _m("accel_noise_dt_power", "estimation/model.py",
       "p[i, i] += qa * a ** 3 / 3.0", "p[i, i] += qa * a ** 2 / 3.0",
       "tests/test_authority_filtering.py",
       "white acceleration noise's position variance with T^2 for T^3"),
    _m("accel_noise_cross_term", "estimation/model.py",
       ("p[i, 3 + i] += qa * a ** 2 / 2.0", "p[3 + i, i] += qa * a ** 2 / 2.0"),
       ("p[i, 3 + i] += qa * a ** 2", "p[3 + i, i] += qa * a ** 2"),
       "tests/test_authority_filtering.py",
       "acceleration noise's position-velocity covariance without its 1/2"),
    _m("chi2_band_one_sided", "estimation/consistency.py",
       "a = 0.5 * (1.0 - probability)", "a = 1.0 - probability",
       "tests/test_authority_filtering.py", "a one-sided chi-square band (5 % and 95 %)"),
    _m("divergence_counts_absent_nis", "estimation/consistency.py",
       "nis = np.where(result.dof > 0, result.nis, 0.0)", "nis = result.nis",
       "tests/test_authority_filtering.py",
       "the divergence monitor sums the NIS field of epochs without measurements"),
    _m("divergence_quantile_complement", "estimation/consistency.py",
       "limit = chi2_quantile(probability, np.maximum(s_dof, 1))",
       "limit = chi2_quantile(1.0 - probability, np.maximum(s_dof, 1))",
       "tests/test_authority_filtering.py",
       "the divergence limit at the lower tail (ppf for isf)"),
    _m("tisserand_ratio_inverted", "orbit.py",
       ("A_JUPITER_AU / a_au + 2.0", "a_au / A_JUPITER_AU * (1.0"),
       ("a_au / A_JUPITER_AU + 2.0", "A_JUPITER_AU / a_au * (1.0"),
       "tests/test_authority_orbit.py", "Tisserand parameter with a_J / a inverted"),
    _m("perihelion_one_minus_e", "orbit.py",
       "q = hn**2 / mu_m3_s2 / (1.0 + e)", "q = hn**2 / mu_m3_s2 / (1.0 - e)",
       "tests/test_authority_orbit.py", "perihelion distance p / (1 - e), the aphelion's"),
    _m("ecliptic_rotation_backwards", "orbit.py",
       "v_h = vel_e + (-(v_g[..., None]) * u_g) @ m.T",
       "v_h = vel_e + (-(v_g[..., None]) * u_g) @ m",
       "tests/test_authority_orbit.py",
       "the geocentric velocity rotated ecliptic -> equator instead of equator -> ecliptic"),
    _m("mach_from_ground_speed", "descent/flight.py",
       "cd = drag(speed / air.speed_of_sound_m_s) * p.cd_scale",
       "cd = drag(np.linalg.norm(v, axis=-1) / air.speed_of_sound_m_s) * p.cd_scale",
       "tests/test_authority_descent.py", "Mach number from the ground speed, not the air's"),
    _m("descent_wind_added", "descent/flight.py",
       "    v_rel = v - wind\n", "    v_rel = v + wind\n",
       "tests/test_authority_descent.py", "air-relative velocity with the wind added"),
    _m("descent_coriolis_sign", "descent/flight.py",
       ("a[..., 0] += 2.0 * w * v[..., 1]", "a[..., 1] += -2.0 * w * v[..., 0]"),
       ("a[..., 0] += -2.0 * w * v[..., 1]", "a[..., 1] += 2.0 * w * v[..., 0]"),
       "tests/test_authority_descent.py", "Coriolis acceleration with its sign flipped"),
    _m("geojson_ring_lat_lon", "io/landing.py",
       "return [[round(float(lo), 7), round(float(la), 7)]",
       "return [[round(float(la), 7), round(float(lo), 7)]",
       "tests/test_authority_descent.py", "GeoJSON ellipse rings written [lat, lon]"),
    _m("kml_ellipse_lat_lon", "io/landing.py",
       "coords(poly[:, 0], poly[:, 1])", "coords(poly[:, 1], poly[:, 0])",
       "tests/test_authority_descent.py", "KML ellipses with latitude and longitude swapped"),
    _m("gpx_ellipse_lat_lon", "io/landing.py",
       '%)", poly[:, 0], poly[:, 1])', '%)", poly[:, 1], poly[:, 0])',
       "tests/test_authority_descent.py", "GPX ellipse routes with lat and lon swapped"),
    _m("tracker_late_strict", "estimation/tracker.py",
       "late = t <= self._done_t + EPOCH_TOLERANCE_S", "late = t < self._done_t",
       "tests/test_authority_tracker.py",
       "a point of another sensor at the epoch just processed not counted late"),
    _m("tracker_late_without_tolerance", "estimation/tracker.py",
       "late = t <= self._done_t + EPOCH_TOLERANCE_S", "late = t <= self._done_t",
       "tests/test_authority_tracker.py",
       "a point within the epoch tolerance of the processed epoch taken as a new epoch"),
    _m("tracker_initial_epoch_late", "estimation/tracker.py",
       "self._done_t = t0 - 2.0 * EPOCH_TOLERANCE_S", "self._done_t = t0",
       "tests/test_authority_tracker.py", "points at the initial state's epoch counted late"),
    _m("tracker_rewind_from_the_late_epoch", "estimation/tracker.py",
       "else steps[first - 1][1].state", "else steps[first][1].state",
       "tests/test_tracker_rewind.py",
       "a rewind starts from the posterior of the first epoch it filters again (that epoch's "
       "old measurements counted twice) instead of the one before"),
    _m("tracker_late_merged_only_at_the_exact_epoch", "estimation/tracker.py",
       "if k < len(t_l) and abs(t_l[k] - q.t_s) <= tol:",
       "if k < len(t_l) and t_l[k] == q.t_s:",
       "tests/test_authority_tracker.py",
       "a late point within the epoch tolerance of a processed epoch made an epoch of its own"),
    _m("tracker_message_epoch_not_exact", "estimation/tracker.py",
       "            _exact(group[:1] + [q for q in self._pending if q.epoch is not None],\n"
       "                   self.earth.time_frame)\n",
       "            pass\n", "tests/test_tracker_rewind.py",
       "a message's epoch filtered at TimeFrame.from_utc's seconds, not astropy's (1e-11 s "
       "apart: the live estimate some 1e-9 sigma from the batch filter's)"),
    _m("tracker_window_exact_without_its_head", "estimation/tracker.py",
       "_exact(group[:1] + [q for q in self._pending if q.epoch is not None],",
       "_exact([q for q in self._pending if q.epoch is not None],",
       "tests/test_tracker_rewind.py",
       "the window's epochs given astropy's seconds at once, but not the epoch being "
       "filtered now (it keeps from_utc's)"),
    _m("tracker_warm_up_keeps_its_scratch_epoch", "estimation/tracker.py",
       "filter_step(predict, update, self.model, st, t, site, values, sigma, valid, axes)\n"
       "            out = ",
       "filter_step(predict, update, self.model, st, t, site, values, sigma, valid, axes)\n"
       "            self.state = self._initial_state = st = GaussianState(t, st.x, st.p)\n"
       "            out = ",
       "tests/test_tracker_rewind.py",
       "the service's warm-up before traffic moves the tracker to its scratch epoch"),
    _m("tracker_site_rotated_backwards", "estimation/tracker.py",
       "site = r_itrs @ self.earth.gcrs_to_itrs(ts)[0]",
       "site = r_itrs @ self.earth.itrs_to_gcrs(ts)[0]",
       "tests/test_authority_tracker.py", "the tracker rotates its sites GCRS -> ITRS"),
    _m("ack_before_fsync_http", "service/app.py",
       "failed = await s.commit.until(last)", "failed = None",
       "tests/test_authority_service.py", "an HTTP acknowledgement sent before its fsync"),
    _m("ack_before_fsync_ws", "service/app.py",
       "failed = await s.commit.until(ack.n)", "failed = None",
       "tests/test_authority_service.py", "a WebSocket acknowledgement sent before its fsync"),
    _m("group_commit_off_by_one", "service/app.py",
       "while n is not None and self.durable <= n:", "while n is not None and self.durable < n:",
       "tests/test_authority_service.py",
       "the group commit takes record n as durable once n records are"),
    _m("durable_counted_after_fsync", "service/log.py",
       ("        count = self.count\n        if self.broken", "        return count\n"),
       ("        if self.broken", "        return self.count\n"),
       "tests/test_authority_service.py",
       "records written during an fsync counted as made durable by it"),
    _m("residual_sigma_in_degrees", "measurements.py",
       "sigma_scale: float = ARCSEC_PER_RAD", "sigma_scale: float = float(np.degrees(1.0))",
       "tests/test_authority_products.py", "residual CSV sigma in degrees under arcsec"),
    _m("residual_sigma_in_degrees_products", "products/estimate.py",
       "noise = obs.sigma_rad * meas.sigma_scales(len(obs.sensors))",
       "noise = np.degrees(obs.sigma_rad)",
       "tests/test_authority_products.py",
       "the products' noise sigma converted to degrees, whatever the kind"),
    _m("robust_mad_factor", "estimation/noise.py",
       "s = 1.4826 * float(np.median(np.abs(x)))", "s = float(np.median(np.abs(x)))",
       "tests/test_authority_filtering.py", "the robust sigma's MAD without its 1.4826"),
    _m("robust_truncation_uncorrected", "estimation/noise.py",
       "np.sqrt(np.mean(inner**2) / TRUNCATED_VARIANCE_3)", "np.sqrt(np.mean(inner**2))",
       "tests/test_authority_filtering.py",
       "the clipped RMS not corrected for the truncation at 3 sigma"),
    _m("dedupe_ignores_sigma", "service/core.py",
       "msg.sigma_arcsec, msg.frame, msg.exclude", "msg.frame, msg.exclude",
       "tests/test_authority_service.py",
       "a message with another sigma under an accepted seq taken as its duplicate"),
    _m("kml_track_lat_lon", "io/kml.py",
       'f"{lo:.7f},{la:.7f},{h:.1f}" for la, lo, h in',
       'f"{lo:.7f},{la:.7f},{h:.1f}" for lo, la, h in',
       "tests/test_authority_descent.py", "a trajectory KML written lat,lon"),
    _m("kml_station_lat_lon", "io/kml.py",
       ("<coordinates>{s.longitude_deg:.7f},", 'f"{s.latitude_deg:.7f},0</coordinates>'),
       ("<coordinates>{s.latitude_deg:.7f},", 'f"{s.longitude_deg:.7f},0</coordinates>'),
       "tests/test_authority_descent.py", "KML station placemarks written lat,lon"),
    _m("kml_geoid_added", "io/kml.py",
       "return h - n, MSL_NOTE", "return h + n, MSL_NOTE",
       "tests/test_authority_descent.py", "KML altitudes with the geoid height added"),
    _m("tdm_block_lines_shifted", "io/tdm.py",
       "block.number + step * np.arange(len(epochs))",
       "block.number + 1 + step * np.arange(len(epochs))",
       "tests/test_tdm.py", "a TDM data block read at once names each point's line one off"),
    _m("tdm_correction_subtracted", "io/tdm.py",
       'a1 = np.mod(a1 + self._number(meta, where, "CORRECTION_ANGLE_1"), 360.0)',
       'a1 = np.mod(a1 - self._number(meta, where, "CORRECTION_ANGLE_1"), 360.0)',
       "tests/test_tdm.py", "a TDM angle correction subtracted instead of added"),
    _m("tdm_integration_ref_swapped", "io/tdm.py",
       '{"START": 0.5, "MIDDLE": 0.0, "END": -0.5}', '{"START": -0.5, "MIDDLE": 0.0, "END": 0.5}',
       "tests/test_tdm.py", "epochs tagged at the start of an integration moved back"),
    _m("iso_strings_truncated", "epochs.py",
       "(SECONDS_PER_DAY * scale) + 0.5).astype", "(SECONDS_PER_DAY * scale)).astype",
       "tests/test_epochs.py", "epoch text truncated to the last decimal, not rounded"),
    _m("feed_period_test_inverted", "service/app.py",
       "        if not self._sending and time.perf_counter() - self._last_publish >= "
       "self._period_s:\n",
       "        if not self._sending and time.perf_counter() - self._last_publish < "
       "self._period_s:\n",
       "tests/test_live_service.py", "a message publishes inside the feed's period and not "
       "after it: the feed beyond publish_rate_hz, and the release that is due waits for "
       "the loop's late timer"),
    _m("feed_loop_publishes_unchanged", "service/app.py",
       "            if self._pending and not self._sending:",
       "            if not self._sending:",
       "tests/test_live_service.py", "the publish loop sends a snapshot at the period's end "
       "though a message published everything: an empty one that holds back the next "
       "release to the slot after it"),
    _m("pushed_track_kept_after_rewind", "service/publish.py",
       "            del self._track_text[self._done:]\n", "",
       "tests/test_live_rewind.py", "the dashboard's encoded track not cut back when late "
       "data refilter epochs: the pushed track holds the superseded points"),
    _m("utc_day_leap_ignored", "epochs.py",
       "        entry = (lo, hi, None if leap else int(start.astype(np.int64)))\n",
       "        entry = (lo, hi, int(start.astype(np.int64)))\n",
       "tests/test_epochs.py", "a UTC day counted in SI seconds from its start though a leap "
       "second ends it (23:59:60 written as the next day's midnight)"),
    _m("ecsv_floats_15_digits", "io/ecsv.py",
       'cells.append("%r")', 'cells.append("%.15g")',
       "tests/test_epochs.py", "ECSV rows with 15 significant digits, not the shortest exact"),
    _m("epoch_grid_unpermuted", "ingest.py",
       "epoch_of[order] = np.cumsum(new_epoch) - 1", "epoch_of[:] = np.cumsum(new_epoch) - 1",
       "tests/test_pipeline.py", "points put on the epoch grid in file order, not epoch order"),
    _m("smoother_failure_reruns_the_failed_pass", "estimation/smoother.py",
       "is None else run_ekf(model, observations, initial, about=about_before))",
       "is None else run_ekf(model, observations, initial, about=about))",
       "tests/test_kernels.py", "after a failed pass, the kept one rerun about the failed one"),
    _m("profile_extended_down_off_level", "descent/profile.py",
       "\"density_kg_m3\": rho * (self.density_kg_m3[k] / rho0)}",
       "\"density_kg_m3\": rho * (self.density_kg_m3[k + 1] / rho0)}",
       "tests/test_descent_atmosphere.py", "US76 below a profile matched at the wrong level"),
    _m("weather_pressure_unchecked", "io/weather_model.py",
       "MAX_PRESSURE_RATIO = 2.0", "MAX_PRESSURE_RATIO = 200.0",
       "tests/test_weather_model.py", "hPa labelled Pa read as Pa (the hydrostatic check off)"),
    _m("plan_sets_share_first_sites", "estimation/bound.py",
       "site if site.ndim == 3 else arg(site[r])", "site if site.ndim == 3 else arg(site[0])",
       "tests/test_plan.py", "every site set of a plan's pass bounded with the first set's sites"),
    _m("plan_frame_vertical_as_horizontal", "planning/cameras.py",
       "<= math.radians(camera.vertical_fov_deg) / 2",
       "<= math.radians(camera.horizontal_fov_deg) / 2",
       "tests/test_plan.py", "a frame's vertical field taken as its horizontal one"),
    _m("plan_cloudy_camera_sees", "planning/choose.py",
       "c.valid[rows] & clear[:, None, :]", "c.valid[rows]",
       "tests/test_plan.py", "a cloudy camera's measurements kept in the weather expectation"),
    _m("plan_landing_gain_one_step", "planning/landing.py",
       "/ (2.0 * steps[:, None])", "/ steps[:, None]",
       "tests/test_plan.py", "the landing's central difference divided by one step, not two"),
    _m("crossval_frames_taken_as_one", "products/crossval.py",
       "    if src.reference == dst.reference:", "    if True:",
       "tests/test_crossval.py", "leave one out: the two solutions' t_s compared as if from "
       "one reference epoch (leaving out the first camera moves it)"),
    _m("report_value_one_place_short", "products/estimate.py",
       "place = digits - 1 - int(np.floor(np.log10(sigma)))",
       "place = digits - 2 - int(np.floor(np.log10(sigma)))",
       "tests/test_summary_schema.py", "a value and its sigma printed a place short (q +- 0.0000)"),
    _m("clock_search_sigma_beside_no_offset", "products/estimate.py",
       '"sigma_s": float(search.sigma_s[i]) if used else None,',
       '"sigma_s": float(search.sigma_s[i]),',
       "tests/test_clocks_noise.py", "an unapplied search's sigma beside an offset of 0"),
    _m("ekf_bearing_padding_innovated", "estimation/ekf.py",
       "for c in range(dims[s]):\n                d = observed[s, c] - pred[s, c]",
       "for c in range(m):\n                d = observed[s, c] - pred[s, c]",
       "tests/test_tracker_bearing.py", "a bearing's NaN padding taken as a second value"),
    _m("strewn_region_ascending", "products/fates.py",
       "    d = np.sort(field.pdf.ravel())[::-1]", "    d = np.sort(field.pdf.ravel())",
       "tests/test_fates.py", "the 95 % region filled from the least likely cells up"),
    _m("fall_line_normal_flipped", "products/fates.py",
       "    normal = np.array([u[1], -u[0]])", "    normal = np.array([-u[1], u[0]])",
       "tests/test_fates.py", "a find's side of the fall line reversed (left for right)"),
    # Issue 25: the terminal mass's speed is the model's at the profile's lowest point.
    _m("alpha_beta_final_speed_first_point", "descent/alpha_beta.py",
       "    v_last = float(ve * normalised_speed(y[-1], a, b))",
       "    v_last = float(ve * normalised_speed(y[0], a, b))",
       "tests/test_authority_alpha_beta.py",
       "the terminal mass taken at the first point's speed (no mass lost: Dingle Dell's "
       "1.15 kg outside the interval, its end speed 15 km/s)"),
    # Issue 25: the criterion's abscissa is ln(alpha sin gamma), not ln(alpha); only the
    # published falls at shallow slopes (Peekskill 4 deg, Chelyabinsk 18 deg) see it.
    _m("alpha_beta_criterion_without_slope", "descent/alpha_beta.py",
       "    return np.asarray(beta) < a - b * np.log(np.asarray(alpha) * sin_gamma)",
       "    return np.asarray(beta) < a - b * np.log(np.asarray(alpha))",
       "tests/test_authority_alpha_beta.py",
       "the dropping criterion read at ln(alpha), the slope left out (Peekskill and "
       "Chelyabinsk, recovered falls, called non-droppers)"),
    # Issue 22: a start from the data that says what its geometry carries.
    _m("start_covariance_unwidened", "estimation/initial.py",
       "    cov = START_COVARIANCE_FACTOR * cov", "    cov = cov",
       "tests/test_initial_geometry.py",
       "the start from the data given the early fit's covariance though the filter reuses "
       "its points"),
    _m("prior_removal_gains_reversed", "estimation/smoother.py",
       "        chain[..., k, :, :] = chain[..., k - 1, :, :] @ gains[..., k - 1, :, :]",
       "        chain[..., k, :, :] = gains[..., k - 1, :, :] @ chain[..., k - 1, :, :]",
       "tests/test_smoother_prior.py",
       "the start's information taken out of the smoothed arc through the RTS gains "
       "multiplied in the wrong order (G_k ... G_0 for G_0 ... G_k: the later epochs "
       "corrected by the wrong cross covariance)"),
    _m("ballistic_prior_taken_as_data", "estimation/solve.py",
       "    info = 1.0 / var - 1.0 / prior_var", "    info = 1.0 / var",
       "tests/test_initial_geometry.py",
       "the start's ln(beta) from a first pass with the nominal prior left in it (counted "
       "twice, pulled toward 100 kg/m^2)"),
    _m("early_fit_clock_sign", "estimation/initial.py",
       "    tau = dt + np.where", "    tau = dt - np.where",
       "tests/test_initial_geometry.py",
       "the early fit's clock offset seen the wrong way (its Jacobian the right way)"),
    _m("clock_degree_never_rises", "estimation/clocks.py",
       "< 0.9 * _own_scale(t[m], ell[m], centre, degree))",
       "< 0.0 * _own_scale(t[m], ell[m], centre, degree))",
       "tests/test_hard_event.py", "the clock search's cubic kept for a body slowing to a third"),
    _m("clock_off_line_only_against_all", "estimation/clocks.py",
       "            worst, alone = _worst_alone(sub, cams)",
       "            worst, alone = None, (0.0, 1.0)",
       "tests/test_hard_event.py", "a wrong station that drags the line to itself kept on it"),
    _m("clock_pointing_allowance_dropped", "estimation/clocks.py",
       "    free = set(uncalibrated)", "    free = set()",
       "tests/test_hard_event.py", "an uncalibrated camera's clock sigma blind to its "
       "pointing error along the track (CAMS 45.6 ms off at 7.6 sigma)"),
    _m("flare_trend_fits_its_own_point", "products/fragmentation.py",
       "        sel = sel[sel != i]\n", "",
       "tests/test_fragmentation.py", "a light curve's trend fitted with the point it is "
       "tested against: edge points and the fit's leverage read as flares (10 % false alarms)"),
    _m("jump_baseline_ignored", "products/fragmentation.py",
       "    zs = less_baseline(tau, z, window_s, BASELINE_S) / scale\n",
       "    zs = z / scale\n",
       "tests/test_fragmentation.py", "the GLR's z taken at face value under the filter's "
       "slow one-sided misfit (the hard event's -2.5 below 35 km on every draw)"),
    _m("dynamic_pressure_half", "products/fragmentation.py",
       "    q = rho * speed_m_s ** 2\n", "    q = rho * speed_m_s ** 2 / 2.0\n",
       "tests/test_fragmentation.py", "the aerodynamic pressure 1/2 rho v^2 where the "
       "fragmentation literature's dynamic pressure is rho v^2"),
    # Issue 26, part 2: the photometric mass.
    _m("photometric_step_explicit", "products/photometry.py",
       "            guess = y[..., i + 1] + 0.5 * dt * (rate(i, guess) + rate_next)",
       "            guess = y[..., i + 1] + dt * rate_next",
       "tests/test_photometry.py",
       "the backward mass integral stepped explicitly (Euler), not by the implicit trapezoid"),
    _m("borovicka2020_fast_constant_transposed", "products/photometry.py",
       "speed_m_s, mass_kg, 0.567, -1.4286, 0.347)", "speed_m_s, mass_kg, 0.567, -1.4826, 0.347)",
       "tests/test_photometry.py",
       "Borovicka et al. 2020's constant above 25.4 km/s with two digits swapped (a 5 % jump "
       "in tau at the branch, unseen below it)"),
    _m("borovicka2020_mass_term_transposed", "products/photometry.py",
       "speed_m_s, mass_kg, 0.567, -1.4286, 0.347)", "speed_m_s, mass_kg, 0.567, -1.4286, 0.374)",
       "tests/test_photometry.py",
       "Borovicka et al. 2020's mass coefficient 0.347 typed 0.374 (tau 3 % off at 1 g and "
       "100 kg, exact at 1 kg)"),
    _m("absolute_magnitude_range_sign", "products/photometry.py",
       "np.asarray(magnitude, dtype=float) + 5.0 * np.log10(",
       "np.asarray(magnitude, dtype=float) - 5.0 * np.log10(",
       "tests/test_photometry.py",
       "the 100 km normalisation turned round (a far meteor made fainter, not brighter)"),
    _m("clock_rate_sigma_without_line", "estimation/clocks.py",
       "    rate_sig = np.hypot(rate_sig, line_sig[1])", "    rate_sig = rate_sig",
       "tests/test_clock_rates.py",
       "a clock rate judged against its fit's sigma alone (a GPS-timed camera called drifting "
       "when the line comes from two cameras)"),
    _m("shutdown_waits_once", "service/app.py",
       "            _, pending = await asyncio.wait(pending, timeout=1.0)\n",
       "            _, pending = await asyncio.wait(pending)\n",
       "tests/test_live_service.py", "the shutdown cancels its loops once and waits: a loop "
       "whose cancellation was swallowed (Python 3.11's wait_for) holds it for ever"),
    _m("data_scale_prior_information_kept", "estimation/systematic.py",
       "    info = p_inv - np.eye(b.size) / prior_var\n", "    info = p_inv\n",
       "tests/test_network_calibration.py",
       "the data's information on a bias taken as the posterior's, the prior's counted as data"),
    _m("calibration_information_floor_back_to_half", "estimation/systematic.py",
       "MIN_INFORMATION = 0.2", "MIN_INFORMATION = 0.5",
       "tests/test_network_calibration.py",
       "a bias direction the data fix to a quarter of the prior's information left out: the "
       "hard event's CAMS, 0.2 deg off, kept at its network's 60\""),
    _m("contradicted_accuracy_test_inverted", "estimation/solve.py",
       "             if lr > CONTRADICTED_LR}", "             if lr <= CONTRADICTED_LR}",
       "tests/test_hard_event.py",
       "every uncalibrated camera whose data agree with its network's accuracy given the "
       "data's scale instead, and the one they contradict kept at the network's"),
    _m("uninformative_bias_direction_counted", "estimation/systematic.py",
       "    j = np.where(j * prior_var >= MIN_INFORMATION, j, 0.0)\n",
       "    j = np.where(j > 0.0, j, 0.0)\n",
       "tests/test_network_calibration.py",
       "a direction of a bias the data hardly fix (the CMN event's) read as evidence of its "
       "scale"),
    _m("sensors_file_sigma_drops_network_calibration", "estimation/systematic.py",
       "a.sensor is not None and a.sigma_arcsec is not None for a in mine) and not (",
       "a.sensor is not None and a.sigma_arcsec is not None for a in mine) and (",
       "tests/test_cmn.py",
       "a network's camera whose white sigma a sensors file gives loses its calibration "
       "(the CMN event given 60\": 12 combined sigma off the run without)"),
    _m("unconverged_spread_not_applied", "estimation/solve.py",
       "            smoothed = replace(smoothed, p=smoothed.p + run.spread)",
       "            smoothed = replace(smoothed, p=smoothed.p)",
       "tests/test_cmn.py",
       "an iterated smoother that stopped unconverged reports its last pass's sigma, not "
       "the passes' wandering (the CMN event given 60\": +- 0.19 km/s where its passes span "
       "8.3 to 14.4)"),
    _m("pass_spread_population", "estimation/smoother.py",
       "    cov = np.einsum(\"p...i,p...j->...ij\", dev, dev) / (stack.shape[0] - 1)",
       "    cov = np.einsum(\"p...i,p...j->...ij\", dev, dev) / stack.shape[0]",
       "tests/test_numerics.py", "the passes' spread divided by their number, not one less"),
)


def apply(text: str, mutation: Mutation) -> str:
    """``text`` with the mutation's replacements; each old text must occur exactly once."""
    for old, new in zip(mutation.old, mutation.new, strict=True):
        count = text.count(old)
        if count != 1:
            raise SystemExit(f"mutation '{mutation.name}': the old text occurs {count} times "
                             f"in src/kiseki/{mutation.path} (expected exactly once):\n{old}")
        text = text.replace(old, new)
    return text


def _copy_tree(dest: Path) -> None:
    shutil.copytree(ROOT, dest, ignore=shutil.ignore_patterns(
        ".git", "__pycache__", "*.pyc", ".pytest_cache", ".ruff_cache", "*.egg-info",
        ".hypothesis", "build", "dist"))


#: Extra environment of every pytest run (``--python`` sets NUMBA_DISABLE_JIT).
ENV: dict[str, str] = {}


def _pytest(copy: Path, tests: list[str]) -> tuple[str, str, float, str]:
    """Run pytest on the copy: ``(outcome, detail, seconds, output)`` with outcome
    ``pass``, ``fail`` or ``timeout``."""
    env = dict(os.environ, PYTHONPATH=str(copy / "src"), PYTHONDONTWRITEBYTECODE="1", **ENV)
    # One process (-n 0): a few test files per mutation, where workers cost more than they
    # save, and -x then stops at the first failure exactly.
    cmd = [sys.executable, "-m", "pytest", "-x", "-q", "-n", "0", "-p", "no:cacheprovider",
           *tests]
    t0 = time.perf_counter()
    try:
        done = subprocess.run(cmd, cwd=copy, env=env, capture_output=True, text=True,
                              timeout=TIMEOUT_S)
    except subprocess.TimeoutExpired:
        return "timeout", f"no result within {TIMEOUT_S:.0f} s", time.perf_counter() - t0, ""
    seconds = time.perf_counter() - t0
    out = done.stdout + done.stderr
    if done.returncode == 0:
        return "pass", "", seconds, out
    found = re.search(r"^(FAILED|ERROR) (\S+)", out, flags=re.MULTILINE)
    if found:
        return "fail", found.group(2), seconds, out
    last = [line for line in out.splitlines() if line.strip()]
    return "fail", f"pytest exit {done.returncode}: {last[-1] if last else ''}", seconds, out


def _check_import(copy: Path) -> None:
    env = dict(os.environ, PYTHONPATH=str(copy / "src"))
    where = subprocess.run([sys.executable, "-c", "import kiseki; print(kiseki.__file__)"],
                           cwd=copy, env=env, capture_output=True, text=True, check=True)
    if not Path(where.stdout.strip()).resolve().is_relative_to(copy.resolve()):
        raise SystemExit(f"the copy does not import its own kiseki ({where.stdout.strip()})")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--full", action="store_true", help="run the whole suite each time")
    parser.add_argument("--only", nargs="+", metavar="NAME", help="run these mutations")
    parser.add_argument("--list", action="store_true", help="list the mutations and exit")
    parser.add_argument("--python", action="store_true",
                        help="the kernels as plain Python (NUMBA_DISABLE_JIT=1): no compiling")
    args = parser.parse_args(argv)
    if args.python:
        ENV["NUMBA_DISABLE_JIT"] = "1"
    chosen = list(MUTATIONS)
    if args.only:
        known = {m.name for m in MUTATIONS}
        unknown = sorted(set(args.only) - known)
        if unknown:
            raise SystemExit(f"unknown mutation(s): {', '.join(unknown)}")
        chosen = [m for m in MUTATIONS if m.name in args.only]
    if args.list:
        for m in chosen:
            print(f"{m.name:30s} src/kiseki/{m.path:24s} {m.why}")
        return 0
    for m in chosen:  # fail loudly before any run when a mutation no longer applies
        apply((ROOT / "src" / "kiseki" / m.path).read_text(), m)
        absent = [t for s in m.tests for t in s.split() if not (ROOT / t).exists()]
        if absent and not args.full:  # pytest would fail on it and count the mutation caught
            raise SystemExit(f"mutation '{m.name}': no test file {', '.join(absent)}")

    with tempfile.TemporaryDirectory(prefix="kiseki-mutants-") as tmp:
        copy = Path(tmp) / "repo"
        _copy_tree(copy)
        _check_import(copy)

        def subset(ms):
            return ["tests"] if args.full else sorted({t for m in ms for s in m.tests
                                                       for t in s.split()})

        outcome, detail, seconds, output = _pytest(copy, subset(chosen))
        print(f"unmutated copy: {outcome} ({seconds:.0f} s)", flush=True)
        if outcome != "pass":
            print("\n".join(output.splitlines()[-40:]), file=sys.stderr)
            print(f"the unmutated tests do not pass ({detail}); stopping", file=sys.stderr)
            return 2
        rows = []
        for m in chosen:
            target = copy / "src" / "kiseki" / m.path
            original = (ROOT / "src" / "kiseki" / m.path).read_text()
            target.write_text(apply(original, m))
            try:
                outcome, detail, seconds, _ = _pytest(copy, subset([m]))
            finally:
                target.write_text(original)
            status = {"pass": "MISSED", "fail": "caught", "timeout": "caught (hang)"}[outcome]
            rows.append((m.name, status, seconds, detail or "-"))
            print(f"{m.name:30s} {status:14s} {seconds:6.1f} s  {detail or '-'}", flush=True)

    print()
    print("| mutation | result | seconds | caught by |\n|---|---|---|---|")
    for name, status, seconds, detail in rows:
        print(f"| {name} | {status} | {seconds:.1f} | {detail} |")
    missed = [r[0] for r in rows if r[1] == "MISSED"]
    print(f"\n{len(rows) - len(missed)} of {len(rows)} caught"
          + (f"; missed: {', '.join(missed)}" if missed else ""))
    return 1 if missed else 0


if __name__ == "__main__":
    raise SystemExit(main())
