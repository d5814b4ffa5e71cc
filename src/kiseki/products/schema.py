"""Every field of every summary kiseki writes: its unit, frame and meaning, in one place.

``summary.json`` (``estimate``, ``study``, ``simulate``, and a failed run of any command),
``comparison.json`` (``compare``) and ``landing.json`` (``land``, ``estimate --land``) are
described here, one line per field; ``docs/summary.md`` is generated from these tables
(``python -m kiseki.products.schema > docs/summary.md``; ``tests/test_summary_schema.py``
checks it is current) and the tests check every field of every summary written is here
(:func:`undescribed`) and that no line names a field kiseki no longer writes.

A line is ``(path, unit, frame, meaning)``. ``path`` is the field's keys from the top,
joined by ``.``: ``<name>`` stands for any key (a camera's id, a solution's file name),
``name[]`` for each object of a list. ``unit`` is an SI unit or ``deg``, ``arcsec``, ``au``;
``1`` for a dimensionless number, ``count``, ``text``, ``bool``, ``UTC`` (ISO 8601 text, UTC
scale), or ``as the key says`` for a ``{value, sigma}`` pair under a key that ends in its
unit. ``frame`` is where a vector's or a direction's axes are (GCRS, ITRS, J2000 mean
equator, ecliptic J2000, local ENU, WGS84), ``-`` where none applies. To add a field, add
its line to the table of the summary that writes it and regenerate ``docs/summary.md``.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator

#: (path, unit, frame, meaning)
Line = tuple[str, str, str, str]

#: The first keys of every command's summary (:func:`kiseki.io.summary.run_header`).
HEADER: tuple[Line, ...] = (
    ("kiseki_version", "text", "-", "the kiseki release that wrote the file"),
    ("command", "text", "-", "the command line, as typed"),
    ("status", "text", "-", '"complete", "failed" (only this header and error are written) '
     'or "rejected-majority" (more than half of the points rejected by the gate)'),
    ("error", "text", "-", "status failed: the error that stopped the run"),
)

#: The last key of every summary: the files written beside it (:mod:`kiseki.io.listing`).
LISTING: tuple[Line, ...] = (
    ("products[].file", "text", "-", "a file written beside the summary, relative to its folder"),
    ("products[].bytes", "count", "-", "its size in bytes"),
    ("products[].rows", "count", "-", "CSV only: its data rows after the header line"),
    ("products[].sha256", "text", "-", "its SHA-256, 64 hexadecimal digits"),
)

_PM = ("a {value, sigma} pair: value, and its 1-sigma from states drawn from the first "
       "point's covariance")

def _event_lines(kind: str, name: str, sigma_t: str, size: tuple[str, str, str]
                 ) -> tuple[Line, ...]:
    """The lines of one kind of fragmentation event (``fragmentation.<kind>[]``): what
    jumps and flares share, with their own epoch sigma and size."""
    base = f"fragmentation.{kind}[]"
    unit, what, sigma = size
    # One "key | unit | frame | meaning" a line (the same fields as every table's).
    located = [line.split(" | ") for line in (
        "epoch_utc | UTC | - | its epoch, on the reference clock",
        "t_s | s | - | the same, from initial_epoch_utc",
        f"sigma_t_s | s | - | its 1-sigma ({sigma_t})",
        "height_m | m | WGS84 ellipsoid | the trajectory's height there",
        "sigma_height_m | m | WGS84 ellipsoid | its 1-sigma: the state's and the epoch's",
        "speed_m_s | m/s | ITRS | the Earth-relative speed there",
        "sigma_speed_m_s | m/s | ITRS | its 1-sigma: the state's and the epoch's",
        "dynamic_pressure_pa | Pa | - | rho v^2 with the estimate's atmosphere (the "
        "summary's atmosphere: exponential or its NRLMSIS table, times the density scale "
        "where estimated), Earth-relative speed",
        "sigma_dynamic_pressure_pa | Pa | - | its 1-sigma (the parts below, in ln q, added "
        "in quadrature)",
        "sigma_ln_dynamic_pressure_parts.height | 1 | - | from the state's height sigma",
        "sigma_ln_dynamic_pressure_parts.speed | 1 | - | from the state's speed sigma",
        "sigma_ln_dynamic_pressure_parts.epoch | 1 | - | from the epoch's sigma (d ln q / dt)",
        "sigma_ln_dynamic_pressure_parts.atmosphere | 1 | - | |ln(rho_model / "
        "rho_US76)| there (the model the summary's atmosphere names): the atmosphere "
        "model's",
        f"size | {unit} | - | {what}",
        f"sigma_size | {unit} | - | {sigma}",
        "z | 1 | - | its significance in sigmas (a jump's signed, less its baseline, over "
        "the misfit scale)",
        "cameras | text | - | the cameras that saw a flare (none for a jump)",
        "confirmed | bool | - | a flare seen by two cameras or more (a jump: true)")]
    return ((f"{base}.kind", "text", "-", f'"{name}"'),) + tuple(
        (f"{base}.{key}", u, frame, meaning) for key, u, frame, meaning in located)


#: ``estimate``'s ``fragmentation`` and ``fragments`` blocks (kiseki.products.fragmentation).
_FRAGMENTATION: tuple[Line, ...] = (
    *((f"fragmentation.{key}", unit, "-", meaning) for key, unit, meaning in (
        ("method", "text", "how events are found (kiseki.products.fragmentation; "
                           "docs/fireballs.md)"),
        ("false_alarm", "1", "the nominal probability of a false event per estimate and test"),
        ("window_s", "s", "the GLR's window after a candidate epoch, and the flares' trend's"),
        ("jump_test.candidates", "count", "candidate epochs of the GLR"),
        ("jump_test.misfit_scale", "1", "the RMS of the whitened innovations (at least 1): "
                                        "every z is divided by it"),
        ("jump_test.threshold_sigma", "1", "the one-sided threshold on z less its baseline: "
                                           "the scan's largest drop at false_alarm under the "
                                           "filter's no-jump model (Monte Carlo)"),
        ("ballistic_jumps", "-", "the jumps found, one object each (below); [] for none"),
        ("flares", "-", "the flares found, one object each (below); [] for none"))),
    *_event_lines("ballistic_jumps", "ballistic_jump",
                  "the fitted step's parametric bootstrap: the RMS offset of the largest drop, "
                  "with the candidates' grid",
                  ("1", "the step in ln(beta) (negative: beta drops)",
                   "its 1-sigma (times the misfit scale)")),
    ("fragmentation.ballistic_jumps[].epoch_offset_s", "s", "-", "the bootstrap's mean "
     "offset of the largest drop (positive: the GLR's peak falls late for such a step)"),
    ("fragmentation.ballistic_jumps[].flares_with_it", "count", "-", "indices into flares of "
     "the flares at its epoch (3 sigma plus 0.15 s)"),
    *_event_lines("flares", "flare", "the cameras' spread; at least a 25 Hz frame's",
                  ("mag", "how much brighter than the light curve's local trend (a "
                   "quadratic over window_s)", "the camera's light-curve scatter (robust, "
                   "at least its quoted sigma)")),
    *(tuple(f"fragments.<fragment>.{line}".split(" | ")) for line in (
        "estimated | bool | - | a GFE fragment (frag<k>: columns ra<k>/dec<k>...) estimated "
        "as its own object",
        "sensors | text | - | its series (CAM.frag<k>)",
        "folder | text | - | where its products are, beside this summary (fragment<k>/)",
        "usable | bool | - | its own summary's usable",
        "final_height_m | m | WGS84 ellipsoid | its final state's height",
        "why_not | text | - | estimated false: why not")),
)


_PH = "masses.photometric"
_CAM = f"{_PH}.cameras.<camera>"
_DY = "masses.dynamic"
#: A fireball's masses (:func:`kiseki.products.photometry.mass_summary`; docs/fireballs.md).
MASSES: tuple[Line, ...] = (
    (f"{_PH}.determined", "bool", "-", "whether a photometric mass was found (false: an "
     "event with no light curve in magnitudes; not an error)"),
    (f"{_PH}.why_not", "text", "-", "determined false: why"),
    (f"{_PH}.skipped_cameras.<camera>", "text", "-", "a camera's light curve not used, and why"),
    (f"{_PH}.method", "text", "-", "the integral and its conventions"),
    (f"{_PH}.luminous_efficiency.model", "text", "-", "the efficiency model of mass_kg"),
    (f"{_PH}.luminous_efficiency.source", "text", "-", "its publication"),
    (f"{_PH}.zero_magnitude_power_w", "W", "-", "I0: the power of absolute magnitude 0"),
    (f"{_PH}.zero_magnitude_power_source", "text", "-", "its source and band"),
    (f"{_PH}.bands", "text", "-", "the photometric bands the files state"),
    (f"{_PH}.mass_kg", "kg", "-", "the photometric mass: what ablated between the first and "
     "last point of light, under the model above, the luminous equation whole"),
    (f"{_PH}.saturated_cameras", "text", "-", "cameras whose curve is clipped at its "
     "brightest (saturated)"),
    (f"{_PH}.lower_bound", "bool", "-", "whether mass_kg is a lower bound (a saturated curve)"),
    (f"{_PH}.photometry_p16_kg", "kg", "-", "mass_kg exp(-sigma_ln_photometry): the "
     "magnitudes', calibrations' and speed's 1-sigma"),
    (f"{_PH}.photometry_p84_kg", "kg", "-", "mass_kg exp(+sigma_ln_photometry)"),
    (f"{_PH}.sigma_ln_photometry", "1", "-", "1-sigma of ln mass over the draws of the "
     "magnitudes, calibrations and speed"),
    (f"{_PH}.sigma_ln_models", "1", "-", "standard deviation of ln mass over the "
     "efficiency models (by_model_kg)"),
    (f"{_PH}.total_p16_kg", "kg", "-", "mass_kg exp(-sigma), sigma the two above in "
     "quadrature"),
    (f"{_PH}.total_p84_kg", "kg", "-", "mass_kg exp(+sigma)"),
    (f"{_PH}.by_model_kg.<model>", "kg", "-", "the photometric mass under each published "
     "efficiency model"),
    (f"{_PH}.without_deceleration_term_kg", "kg", "-", "the classical photometric mass, "
     "integral of 2 I / (tau v^2) dt (the drag work's light counted as ablation's)"),
    (f"{_PH}.radiated_energy_j", "J", "-", "integral of the luminous power (band of I0)"),
    (f"{_PH}.peak_absolute_magnitude", "1", "-", "the combined curve's brightest absolute "
     "magnitude (at 100 km)"),
    (f"{_PH}.first_height_m", "m", "WGS84", "height of the first point of light"),
    (f"{_PH}.last_height_m", "m", "WGS84", "height of the last"),
    (f"{_PH}.covered_share_of_track", "1", "-", "the light curve's span over the product "
     "rows' span"),
    (f"{_PH}.camera_differences_mag.<pair>", "1", "-", "two cameras' absolute magnitudes "
     "apart, 'A - B': the median over their common epochs (mag)"),
    (f"{_CAM}.points", "count", "-", "magnitudes used"),
    (f"{_CAM}.band", "text", "-", "the band its file states, or 'not stated'"),
    (f"{_CAM}.mass_kg", "kg", "-", "the photometric mass from this camera alone"),
    (f"{_CAM}.peak_absolute_magnitude", "1", "-", "its brightest absolute magnitude"),
    (f"{_CAM}.point_sigma_mag", "1", "-", "its median per-point magnitude sigma (mag)"),
    (f"{_CAM}.point_sigma_from", "text", "-", "the file's errors or the curve's scatter"),
    (f"{_CAM}.spikes_dropped", "count", "-", "points dropped as spikes (off the running "
     "median by 1 mag and 5 scatters)"),
    (f"{_CAM}.saturated", "bool", "-", "whether it holds its brightest value for 10 points "
     "or more (clipped)"),
    (f"{_CAM}.weight_in_combined", "1", "-", "its share of the combined curve's weights"),
    (f"{_CAM}.calibration_sigma_mag", "1", "-", "its calibration (zero point) 1-sigma in mag, "
     "null where the file states none"),
    (f"{_CAM}.calibration_sigma_from", "text", "-", "where that comes from"),
    (f"{_DY}.determined", "bool", "-", "whether the alpha-beta fit gave an entry mass"),
    (f"{_DY}.why_not", "text", "-", "determined false: why"),
    (f"{_DY}.model", "text", "-", "the dynamic mass's formula"),
    (f"{_DY}.mass_kg", "kg", "-", "alpha-beta entry mass: median over the fit's draws and "
     "the density range"),
    (f"{_DY}.mass_p16_kg", "kg", "-", "its 16th percentile"),
    (f"{_DY}.mass_p84_kg", "kg", "-", "its 84th percentile"),
    (f"{_DY}.terminal_mass_p50_kg", "kg", "-", "the median terminal mass (mu uniform in "
     "0..2/3)"),
    (f"{_DY}.assumed.shape", "text", "-", "the body's assumed shape"),
    (f"{_DY}.assumed.shape_factor", "1", "-", "its shape factor A"),
    (f"{_DY}.assumed.density_range_kg_m3", "kg/m^3", "-", "the bulk density range (uniform)"),
    (f"{_DY}.assumed.drag_coefficient", "1", "-", "c_d"),
    (f"{_DY}.alpha", "1", "-", "the fit's ballistic coefficient"),
    (f"{_DY}.beta", "1", "-", "the fit's mass-loss parameter"),
    ("masses.photometric_over_dynamic", "1", "-", "photometric mass_kg over dynamic mass_kg"),
)

#: ``estimate``'s ``summary.json`` (:func:`kiseki.products.estimate.estimate_summary`).
def prefixed(prefix: str, lines: Iterable[Line]) -> tuple[Line, ...]:
    """``lines`` with ``prefix.`` before each path."""
    return tuple((f"{prefix}.{p}", u, f, m) for p, u, f, m in lines)


#: The fields of an NRLMSIS table (``Atmosphere.summary``), without their prefix: the
#: estimate's ``atmosphere.`` and the air of a landing from it (``air.``).
MSIS_TABLE: tuple[Line, ...] = (
    ("version", "text", "-", "msis: the NRLMSIS release (pymsis's version)"),
    ("table_epoch_utc", "UTC", "-", "msis: the time the table stands for (the first "
     "measurement epoch, to the second)"),
    ("table_latitude_deg", "deg", "WGS84 geodetic", "msis: the latitude it stands for (to "
     "0.01 deg)"),
    ("table_longitude_deg", "deg", "WGS84 geodetic", "msis: its longitude, east (to 0.01 "
     "deg)"),
    ("table_placed", "text", "-", "msis: how that place was chosen (the start from the "
     "data's sub-point, or the sites' mean sub-point for a given initial state)"),
    ("space_weather.f107_sfu", "sfu", "-", "msis: F10.7 of the previous day (1 sfu = 1e-22 "
     "W m^-2 Hz^-1)"),
    ("space_weather.f107a_sfu", "sfu", "-", "msis: its 81-day mean"),
    ("space_weather.ap", "1", "-", "msis: the daily Ap index (every 3-hour slot too)"),
    ("space_weather.from", "text", "-", "msis: given (the option or file) or the documented "
     "default (not the event's; never fetched)"),
)


ESTIMATE: tuple[Line, ...] = HEADER + (
    ("usable", "bool", "-", "whether the estimate can be used (the exit code: 0 usable, 2 "
     "not): at most half of the points rejected and, started from the data, two cameras"),
    ("rejected_cameras.<camera>", "text", "-", "a camera that took no part, and why"),
    ("estimator", "text", "-", "the estimator that made the reported trajectory"),
    ("initial_epoch_utc", "UTC", "-", "the epoch of the initial state (time zero)"),
    ("initial_state_from", "text", "-", "the data (straight-line fit) or the initial-state file"),
    ("first_measurement_utc", "UTC", "-", "the first product row's epoch"),
    ("last_measurement_utc", "UTC", "-", "the last product row's epoch"),
    ("trajectory", "text", "-", '"smoothed" or "filtered": which one the products give'),
    ("smoother_iterations", "count", "-", "Gauss-Newton passes of the iterated smoother"),
    ("smoother_converged", "bool", "-", "whether they converged (null: no smoother ran; "
     "false: the smoothed covariances carry the spread of the last three passes)"),
    ("estimated_parameters", "text", "-", "the parameters estimated beside position and velocity"),
    ("atmosphere.model", "text", "-", '"exponential" (Vallado / CIRA-72 bands, the default) '
     'or "msis" (an NRLMSIS table): the density model of the estimate and of every product '
     "from it (alpha-beta fit, dynamic pressures, --land's descent without a wind file)"),
    ("atmosphere.description", "text", "-", "the same in one line"),
    *prefixed("atmosphere", MSIS_TABLE),
    ("atmosphere.one_table.max_abs_ln_density_difference", "1", "-", "msis: the largest "
     "|ln(rho_NRLMSIS at the row's own time, place and height / rho_table there)| over the "
     "product rows: the error of one profile for the whole flight"),
    ("atmosphere.one_table.rms_ln_density_difference", "1", "-", "msis: its RMS"),
    ("atmosphere.one_table.points", "count", "-", "msis: product rows it was evaluated at "
     "(evenly spread, at most 400)"),
    ("atmosphere.one_table.heights_m", "m", "WGS84 ellipsoid", "msis: the lowest and highest "
     "of them"),
    ("measurements", "count", "-", "measurements used (all sensors)"),
    ("rejected_measurements", "count", "-", "of them rejected by the innovation gate"),
    ("sensors.<camera>.kind", "text", "-", '"radec", "azel" or "bearing": what it measures'),
    ("sensors.<camera>.unit", "text", "-", "the unit of its residual statistics below"),
    ("sensors.<camera>.measurements", "count", "-", "its measurements used"),
    ("sensors.<camera>.rejected", "count", "-", "of them rejected"),
    ("sensors.<camera>.rejected_reason", "text", "-", "why they were"),
    ("sensors.<camera>.excluded_by_flag", "count", "-", "points flagged exclude, left out"),
    ("sensors.<camera>.postfit_rms_arcsec", "arcsec", "on the sky (RA cos Dec, Dec / Az cos "
     "El, El)", "RMS of the post-fit residuals (observed minus the reported trajectory's) "
     "over the accepted points, per value"),
    ("sensors.<camera>.postfit_rms_deg", "deg", "azimuth east of north", "a bearing: the same"),
    ("sensors.<camera>.mean_sigma_arcsec", "arcsec", "on the sky", "the mean quoted or "
     "estimated per-point sigma"),
    ("sensors.<camera>.mean_sigma_deg", "deg", "azimuth", "a bearing: the same"),
    ("sensors.<camera>.postfit_rms_over_sigma", "1", "-", "the two above's ratio (about 1 "
     "when the sigma is right)"),
    ("sensors.<camera>.postfit_rms_along_track_arcsec", "arcsec", "on the sky, along the "
     "camera's track", "RMS of the post-fit residuals along the track (timing errors)"),
    ("sensors.<camera>.postfit_rms_cross_track_arcsec", "arcsec", "on the sky, across the "
     "camera's track", "RMS of the post-fit residuals across it (astrometric errors)"),
    ("sensors.<camera>.postfit_lag1_correlation_cross_track", "1", "-", "lag-one "
     "correlation of the cross-track residuals from point to point (near 1: a systematic "
     "error, not white noise)"),
    ("first_point.epoch_utc", "UTC", "-", "the first product row"),
    ("first_point.latitude_deg", "deg", "WGS84 geodetic", "its latitude"),
    ("first_point.longitude_deg", "deg", "WGS84 geodetic", "its longitude, east"),
    ("first_point.height_m", "m", "WGS84 ellipsoid", "its height above the ellipsoid"),
    ("first_point.position_sigma_rss_m", "m", "any axes", "root-sum-square of the three "
     "position sigmas (square root of the covariance's trace; the same in every frame)"),
    ("first_point.speed_inertial_m_s", "m/s", "GCRS", "|v| in GCRS: the inertial speed, "
     "the Earth-relative speed with the site's rotation (omega x r) removed, as "
     "fireball.speed_inertial_m_s"),
    ("first_point.speed_earth_relative_m_s", "m/s", "ITRS", "speed relative to the "
     "rotating Earth (what the stations see)"),
    ("first_point.velocity_sigma_rss_m_s", "m/s", "any axes", "root-sum-square of the "
     "three GCRS velocity sigmas"),
    ("first_point.radiant_inertial_ra_gcrs_deg", "deg", "GCRS", "RA of the direction the "
     "object comes from, opposite its GCRS (inertial) velocity: DFN's ra_eci. Not "
     "fireball.radiant_apparent_ra_deg, which is opposite the Earth-relative velocity, "
     "in J2000 axes"),
    ("first_point.radiant_inertial_dec_gcrs_deg", "deg", "GCRS", "its declination: DFN's "
     "dec_eci"),
    ("first_point.radiant_earth_fixed_lon_itrs_deg", "deg", "ITRS", "not an RA: the "
     "longitude-like angle (atan2(y, x), east of Greenwich) of the direction opposite the "
     "Earth-relative velocity, in ITRS axes: DFN's ra_ecef"),
    ("first_point.radiant_earth_fixed_lat_itrs_deg", "deg", "ITRS", "that direction's "
     "angle above the ITRS equator plane: DFN's dec_ecef"),
    ("first_point.radiant_local_azimuth_deg", "deg", "local ENU at the first point "
     "(WGS84 normal)", "azimuth east of north of the direction opposite the Earth-relative "
     "velocity"),
    ("first_point.radiant_local_slope_deg", "deg", "local ENU at the first point",
     "that direction's angle above the local horizon (the trajectory's slope)"),
    ("product_rows.rows", "count", "-", "rows of the trajectory products"),
    ("product_rows.of_epochs", "count", "-", "of the estimate's epochs"),
    ("product_rows.span", "text", "-", "which epochs became rows"),
    ("clock_offsets.convention", "text", "-", "the sign convention of every offset_s"),
    ("clock_offsets.reference", "text", "-", "the camera whose clock is the time reference"),
    ("clock_offsets.reference_chosen_by", "text", "-", "how it was chosen"),
    ("clock_offsets.<camera>.offset_s", "s", "-", "camera clock minus the reference camera's, "
     "as every product applies it (0 when none is applied)"),
    ("clock_offsets.<camera>.sigma_s", "s", "-", "offset_s's 1-sigma; null when no offset "
     "was estimated (see offset_from)"),
    ("clock_offsets.<camera>.offset_from", "text", "-", "where offset_s comes from: the "
     "reference camera; the search (applied before the filter); the filter's refinement; "
     "or not estimated (search only: the search's value was not applied)"),
    ("clock_offsets.<camera>.applied_before_filter", "bool", "-", "whether the search's "
     "offset was applied (only beyond 0.25 s)"),
    ("clock_offsets.<camera>.search_offset_s", "s", "-", "what the clock search measured, "
     "applied or not"),
    ("clock_offsets.<camera>.search_sigma_s", "s", "-", "its 1-sigma"),
    ("clock_offsets.<camera>.search_clock_rate", "s/s", "-", "the clock rate the search "
     "measured against the reference (seconds gained per second), for cameras covering "
     "half the longest camera's span"),
    ("clock_offsets.<camera>.search_clock_rate_sigma", "s/s", "-", "its 1-sigma (with the "
     "residuals' correlation and the straight line's uncertainty)"),
    ("clock_offsets.<camera>.clock_rate_applied", "bool", "-", "whether the rate was applied "
     "to the camera's epochs (about its mean tag) in every product: beyond five sigma and "
     "stretching its tags by more than 0.1 s over its track"),
    ("clock_offsets.<camera>.filter_sigma_s", "s", "-", "the filter's own 1-sigma of the "
     "offset (its white-noise model)"),
    ("clock_offsets.<camera>.model_sigma_s", "s", "-", "the model's part of sigma_s: the "
     "search's and the filter's offsets differ by sqrt(2) times it (sigma_s combines both)"),
    ("clock_offsets.<camera>.filter_refinement_s", "s", "-", "what the filter added to the "
     "search's shift (null: not determined)"),
    ("clock_offsets.<camera>.determined", "bool", "-", "whether the data determined the "
     "filter's refinement (absent: the filter estimated no clock)"),
    ("clock_offsets.<camera>.not_determined_because", "text", "-", "why not"),
    ("noise.<camera>.sigma_arcsec", "arcsec", "on the sky", "the per-point sigma used"),
    ("noise.<camera>.from", "text", "-", 'where it came from: "file", "sensors file" or '
     '"residuals"'),
    ("pointing_bias.model", "text", "-", "the model of each camera's calibration error "
     "(kiseki.estimation.systematic)"),
    ("pointing_bias.<camera>.prior_sigma_arcsec", "arcsec", "on the sky", "the bias's prior "
     "1-sigma per component: the camera's median per-point sigma, or (no per-point errors "
     "in its file) its network's calibration accuracy, or the accuracy the camera's own "
     "data say where they contradict the network's, over sqrt(2)"),
    ("pointing_bias.<camera>.prior_from", "text", "-", "where the prior comes from (the "
     "per-point errors; the network's accuracy and its source; or the camera's own data, "
     "with the likelihood ratio against the network's)"),
    ("pointing_bias.<camera>.walk_arcsec_per_sqrt_second", "arcsec/sqrt(s)", "on the sky", "its "
     "random walk (adds the prior's variance again over the camera's span)"),
    ("pointing_bias.<camera>.<end>.x_arcsec", "arcsec", "GCRS (along RA cos Dec)", "the "
     "smoothed bias at the camera's first_point or last_point, east component"),
    ("pointing_bias.<camera>.<end>.y_arcsec", "arcsec", "GCRS (along Dec)", "its north "
     "component"),
    ("pointing_bias.<camera>.<end>.sigma_x_arcsec", "arcsec", "GCRS (along RA cos Dec)",
     "x_arcsec's 1-sigma"),
    ("pointing_bias.<camera>.<end>.sigma_y_arcsec", "arcsec", "GCRS (along Dec)",
     "y_arcsec's 1-sigma"),
    ("uncertainty_parts.what", "text", "-", "what the parts are"),
    ("uncertainty_parts.<quantity>.unit", "text", "-", "the unit of the numbers below (the "
     "quantity's key ends in it; its frame is the key's too: GCRS axes for positions)"),
    ("uncertainty_parts.<quantity>.combined", "as the unit field says", "as the key says",
     "the reported 1-sigma (the products' covariance)"),
    ("uncertainty_parts.<quantity>.formal", "as the unit field says", "as the key says",
     "the 1-sigma of the same data with their errors as white noise alone"),
    ("uncertainty_parts.<quantity>.model_error", "as the unit field says", "as the key says",
     "sqrt(combined^2 - formal^2): the cameras' calibration (pointing biases)"),
    ("uncertainty_parts.<quantity>.growth", "1", "-", "combined / formal"),
    ("cross_validation.done", "bool", "-", "whether cameras were left out (three or more)"),
    ("cross_validation.why", "text", "-", "done false: why not"),
    ("cross_validation.method", "text", "-", "how the check is made (docs/fireballs.md)"),
    ("cross_validation.expected.nis_mean", "text", "-", "what a consistent model gives"),
    ("cross_validation.expected.nis_inside_3sigma_share", "1", "-", "0.9973"),
    ("cross_validation.expected.shift_inside_1sigma_share", "1", "-", "0.6827"),
    ("cross_validation.expected.shift_inside_3sigma_share", "1", "-", "0.9973"),
    ("cross_validation.left_out.<camera>.cameras_used", "text", "-", "the cameras solved "
     "without it"),
    ("cross_validation.left_out.<camera>.solved", "bool", "-", "whether that solve succeeded"),
    ("cross_validation.left_out.<camera>.why_not", "text", "-", "solved false: why not"),
    ("cross_validation.left_out.<camera>.time_reference_without", "text", "-", "the "
     "reference clock of the solution without it"),
    ("cross_validation.left_out.<camera>.time_base_shift_s", "s", "-", "that reference's "
     "clock offset in the estimate (applied to compare on one clock)"),
    ("cross_validation.left_out.<camera>.points", "count", "-", "the camera's points"),
    ("cross_validation.left_out.<camera>.points_predicted", "count", "-", "of them predicted "
     "from the solution without it"),
    ("cross_validation.left_out.<camera>.nis_dof", "count", "-", "values per point"),
    ("cross_validation.left_out.<camera>.nis_mean", "1", "-", "mean NIS of its points against "
     "the solution without it (S = H P H^T + R, R with its pointing bias's prior)"),
    ("cross_validation.left_out.<camera>.nis_inside_3sigma_share", "1", "-", "share of its "
     "points with NIS under nis_3sigma_bound"),
    ("cross_validation.left_out.<camera>.nis_3sigma_bound", "1", "-", "the chi-square "
     "quantile at 0.9973 for nis_dof"),
    ("cross_validation.left_out.<camera>.common_epochs", "count", "-", "product epochs "
     "inside the solution without it"),
    ("cross_validation.left_out.<camera>.epochs_not_nested", "count", "-", "epochs with a "
     "non-positive nested variance on some axis (left out of the shares)"),
    ("cross_validation.left_out.<camera>.shift_inside_1sigma_share", "1", "GCRS", "share of "
     "per-axis position shifts inside 1 nested sigma"),
    ("cross_validation.left_out.<camera>.shift_inside_3sigma_share", "1", "GCRS", "inside 3"),
    ("cross_validation.left_out.<camera>.max_shift_m", "m", "GCRS", "the largest |shift|"),
    ("cross_validation.left_out.<camera>.rms_shift_m", "m", "GCRS", "RMS |shift|"),
    ("cross_validation.left_out.<camera>.first_epoch_utc", "UTC", "-", "the first common "
     "epoch (speed and radiant shifts)"),
    ("cross_validation.left_out.<camera>.speed_shift_m_s", "m/s", "ITRS", "Earth-relative "
     "speed without the camera minus with all"),
    ("cross_validation.left_out.<camera>.speed_nested_sigma_m_s", "m/s", "ITRS", "its nested "
     "sigma"),
    ("cross_validation.left_out.<camera>.radiant_shift_deg", "deg", "GCRS", "angle between "
     "the two Earth-relative velocity directions"),
    ("cross_validation.left_out.<camera>.radiant_nested_sigma_deg", "deg", "GCRS", "its "
     "nested sigma (the larger across-track eigenvalue)"),
    *_FRAGMENTATION,
    ("final_state.epoch_utc", "UTC", "-", "the last product row (where --land starts)"),
    ("final_state.position_gcrs_m", "m", "GCRS", "position [x, y, z]"),
    ("final_state.velocity_gcrs_m_s", "m/s", "GCRS", "inertial velocity [vx, vy, vz]"),
    ("final_state.position_sigma_rss_m", "m", "any axes", "root-sum-square of the three "
     "position sigmas"),
    ("final_state.velocity_sigma_rss_m_s", "m/s", "any axes", "root-sum-square of the "
     "three GCRS velocity sigmas"),
    ("final_state.latitude_deg", "deg", "WGS84 geodetic", "latitude"),
    ("final_state.longitude_deg", "deg", "WGS84 geodetic", "longitude, east"),
    ("final_state.height_m", "m", "WGS84 ellipsoid", "height above the ellipsoid"),
    ("final_state.speed_earth_relative_m_s", "m/s", "ITRS", "speed relative to the rotating "
     "Earth"),
    ("solutions.<solution>.common_epochs", "count", "-", "epochs the estimate and a "
     "published solution share (--solution)"),
    ("solutions.<solution>.common_span_s", "s", "-", "their time span"),
    ("solutions.<solution>.rms_position_difference_m", "m", "ITRS", "RMS of |estimate minus "
     "solution| over them"),
    ("solutions.<solution>.max_position_difference_m", "m", "ITRS", "its largest"),
    ("solutions.<solution>.speed_first_m_s", "m/s", "ITRS", "the estimate's Earth-relative "
     "speed at the first common epoch"),
    ("solutions.<solution>.reference_speed_first_m_s", "m/s", "ITRS", "the solution's"),
    ("solutions.<solution>.speed_last_m_s", "m/s", "ITRS", "the estimate's at the last"),
    ("solutions.<solution>.reference_speed_last_m_s", "m/s", "ITRS", "the solution's"),
    ("solutions.<solution>.speed_difference_first_m_s", "m/s", "ITRS", "estimate minus "
     "solution, first"),
    ("solutions.<solution>.speed_difference_last_m_s", "m/s", "ITRS", "the same, last"),
    ("solutions.<solution>.radiant_difference_deg", "deg", "ITRS", "angle between the two "
     "Earth-relative velocities at the first common epoch"),
    ("fireball.epoch_utc", "UTC", "-", "a fireball: the epoch of the state below"),
    ("fireball.from", "text", "-", "which state, and how the sigmas were found"),
    ("fireball.speed_initial_m_s.value", "m/s", "ITRS", "initial (pre-atmospheric) speed "
     "relative to the rotating Earth, v_inf"),
    ("fireball.speed_inertial_m_s.value", "m/s", "GCRS", "speed with Earth's rotation "
     "removed: |v| in GCRS"),
    ("fireball.speed_geocentric_m_s.value", "m/s", "GCRS", "geocentric speed at infinity "
     "(zenith attraction removed), v_g"),
    ("fireball.radiant_apparent_ra_deg.value", "deg", "J2000 mean equator", "apparent "
     "radiant: RA opposite the Earth-relative velocity (first_point.radiant_inertial_* is "
     "opposite the GCRS velocity instead, in GCRS axes)"),
    ("fireball.radiant_apparent_dec_deg.value", "deg", "J2000 mean equator", "its declination"),
    ("fireball.radiant_geocentric_ra_deg.value", "deg", "J2000 mean equator", "geocentric "
     "radiant (rotation and zenith attraction removed): RA"),
    ("fireball.radiant_geocentric_dec_deg.value", "deg", "J2000 mean equator", "its declination"),
    ("fireball.zenith_attraction_deg.value", "deg", "-", "the zenith attraction applied"),
    ("fireball.a_au.value", "au", "ecliptic J2000", "heliocentric semimajor axis (negative: "
     "hyperbolic)"),
    ("fireball.e.value", "1", "ecliptic J2000", "eccentricity"),
    ("fireball.i_deg.value", "deg", "ecliptic J2000", "inclination"),
    ("fireball.omega_deg.value", "deg", "ecliptic J2000", "argument of perihelion"),
    ("fireball.node_deg.value", "deg", "ecliptic J2000", "longitude of the ascending node"),
    ("fireball.q_au.value", "au", "ecliptic J2000", "perihelion distance"),
    ("fireball.tisserand_jupiter.value", "1", "-", "Tisserand parameter with respect to "
     "Jupiter"),
    ("fireball.<quantity>.sigma", "as the key says", "as its value", "the value's 1-sigma from "
     "1000 states drawn from the first point's covariance"),
) + MASSES

#: What the study writes for each estimator (at ``configurations[]`` for the first one and
#: again under ``estimators.<estimator>``); errors are against the simulated truth.
_ESTIMATOR: tuple[Line, ...] = (
    ("rms_position_m", "m", "GCRS", "per epoch: RMS over the runs of |position error|"),
    ("rms_velocity_m_s", "m/s", "GCRS", "per epoch: RMS over the runs of |velocity error|"),
    ("mean_nees", "1", "-", "per epoch: NEES of position and velocity, mean over the runs"),
    ("nees_dof", "count", "-", "its degrees of freedom"),
    ("nees_band_95", "1", "-", "the 95 % band of that mean [low, high]"),
    ("nees_in_band_fraction", "1", "-", "share of the epochs inside the band"),
    ("nees_per_run", "1", "-", "per run: NEES mean over the epochs"),
    ("final_window.seconds", "s", "-", "the last part of the arc scored below"),
    ("final_window.max_rms_position_m", "m", "GCRS", "largest RMS position error in it"),
    ("final_window.mean_rms_position_m", "m", "GCRS", "mean RMS position error in it"),
    ("final_window.max_rms_velocity_m_s", "m/s", "GCRS", "largest RMS velocity error in it"),
    ("final_window.mean_rms_velocity_m_s", "m/s", "GCRS", "mean RMS velocity error in it"),
    ("final_window.nees_in_band_fraction", "1", "-", "share of its epochs inside the band"),
    ("diverged_runs", "count", "-", "the runs (indices) that diverged"),
    ("final_velocity_beyond_3sigma_runs", "count", "-", "runs (indices) whose final velocity "
     "error is beyond 3 sigma"),
    ("final_epoch_rms_position_m", "m", "GCRS", "at the last epoch: RMS over the runs of "
     "|position error|"),
    ("final_epoch_rms_velocity_m_s", "m/s", "GCRS", "the same for the velocity"),
    ("seconds", "s", "-", "the estimator's compute time (all runs)"),
    ("seconds_per_measurement", "s", "-", "that per measurement"),
    ("ratio_to_bound.against", "text", "-", "the filter or smoothed Cramer-Rao bound"),
    ("ratio_to_bound.position_final_window", "1", "-", "RMS position error over the bound, "
     "in the final window"),
    ("ratio_to_bound.position_max", "1", "-", "its largest per-epoch value there"),
    ("ratio_to_bound.velocity_final_window", "1", "-", "the same for the velocity"),
    ("ratio_to_bound.velocity_max", "1", "-", "its largest per-epoch value there"),
    ("divergence_flagged_runs", "count", "-", "runs (indices) the divergence check flagged"),
    ("mean_nis_per_sensor", "1", "-", "per sensor: mean NIS of the accepted points"),
    ("cd.truth", "1", "-", "the simulated drag coefficient"),
    ("cd.meaning", "text", "-", "what the estimated C_D below is"),
    ("cd.final_mean", "1", "-", "its mean over the runs at the last epoch"),
    ("cd.final_sigma_mean", "1", "-", "its 1-sigma there, mean over the runs"),
    ("cd.rms_error_fraction", "1", "-", "RMS relative error"),
    ("cd.rms_error_fraction_final_window", "1", "-", "the same in the final window"),
    ("cd.max_abs_error_fraction", "1", "-", "largest relative error"),
    ("cd.rms_error_fraction_vs_cd_times_true_density_ratio", "1", "-", "RMS relative error "
     "against C_D times the true over the model density (what angles see)"),
)


#: ``study``'s ``summary.json`` (:meth:`kiseki.simulation.study.StudyResult.summary`).
STUDY: tuple[Line, ...] = HEADER + (
    ("scenario", "text", "-", "the scenario's name"),
    ("description", "text", "-", "its description"),
    ("observation_start_utc", "UTC", "-", "the first observation"),
    ("observation_start_after_entry_s", "s", "-", "the first observation after entry"),
    ("observation_end_after_entry_s", "s", "-", "the last observation after entry"),
    ("estimated_parameters", "text", "-", "the scenario's parameters beside position, velocity"),
    ("atmosphere", "text", "-", "the density model of the truth and the filter (exponential, "
     "or the NRLMSIS table's place, time and space weather)"),
    ("wall_time_s", "s", "-", "the study's compute time (without writing or plots)"),
    ("configurations[].sites", "count", "-", "ground sites in this configuration"),
    ("configurations[].sensor_ids", "text", "-", "their ids"),
    ("configurations[].rate_hz", "Hz", "-", "measurement rate"),
    ("configurations[].runs", "count", "-", "Monte Carlo runs"),
    ("configurations[].since_first_s", "s", "-", "the epochs, after the first observation"),
    ("configurations[].primary_estimator", "text", "-", "the estimator whose scores follow "
     "at this level (the first asked for)"),
    ("configurations[].rejected_measurements.<sensor>", "count", "-", "points the primary "
     "estimator's gate rejected, all runs"),
    ("configurations[].measurements", "count", "-", "measurements per run"),
    ("configurations[].wall_time_s", "s", "-", "this configuration's compute time"),
    ("configurations[].bound.position_m", "m", "GCRS", "per epoch: the filter's posterior "
     "Cramer-Rao bound on |position error| (root of the trace)"),
    ("configurations[].bound.velocity_m_s", "m/s", "GCRS", "the same for the velocity"),
    ("configurations[].bound.smoothed_position_m", "m", "GCRS", "the smoother's bound"),
    ("configurations[].bound.smoothed_velocity_m_s", "m/s", "GCRS", "the same, velocity"),
    ("configurations[].formulation", "text", "-", "the parameters estimated here"),
) + prefixed("configurations[]", _ESTIMATOR) + prefixed(
    "configurations[].estimators.<estimator>", _ESTIMATOR) + LISTING

#: ``simulate``'s ``summary.json`` (:mod:`kiseki.apps.simulate`).
SIMULATE: tuple[Line, ...] = HEADER + (
    ("scenario", "text", "-", "the scenario simulated"),
    ("run", "count", "-", "the Monte Carlo run (its seed)"),
    ("atmosphere", "text", "-", "the truth's density model (as study's)"),
    ("files", "text", "-", "the files written, in order"),
) + LISTING

#: ``compare``'s ``comparison.json`` (:meth:`kiseki.products.compare.Comparison.summary`):
#: estimate minus reference at the estimate's epochs.
COMPARE: tuple[Line, ...] = HEADER + (
    ("epochs", "count", "-", "epochs compared"),
    ("rms_position_m", "m", "GCRS", "RMS of |position difference|"),
    ("rms_velocity_m_s", "m/s", "GCRS", "RMS of |velocity difference|"),
    ("rms_rsw_position_m.radial_m", "m", "RSW of the reference", "RMS of the difference "
     "along the reference's radial (r)"),
    ("rms_rsw_position_m.along_m", "m", "RSW of the reference", "along-track (completing "
     "the triad)"),
    ("rms_rsw_position_m.cross_m", "m", "RSW of the reference", "cross-track (r x v)"),
    ("final_position_difference_m", "m", "GCRS", "|position difference| at the last epoch"),
    ("final_velocity_difference_m_s", "m/s", "GCRS", "|velocity difference| there"),
) + LISTING

#: ``land``'s ``landing.json`` (:func:`kiseki.io.landing_products.landing_summary`).
LAND: tuple[Line, ...] = HEADER + (
    ("object", "text", "-", "the object's name"),
    ("start_from", "text", "-", "the source of the start state"),
    ("start_epoch_utc", "UTC", "-", "the start state's epoch"),
    ("method", "text", "-", '"monte_carlo" or "unscented"'),
    ("samples", "count", "-", "samples (or sigma points) flown"),
    ("atmosphere", "text", "-", "the atmosphere and wind used"),
    ("air.model", "text", "-", '"profile" (the --wind file\'s air and wind), "msis" (the '
     "estimate's NRLMSIS table, still air) or \"us76\" (US Standard Atmosphere 1976, still "
     "air)"),
    ("air.from", "text", "-", '"wind file" (given: it wins), "estimate" (the air of the '
     "estimate's summary atmosphere: its table, or US76 for the exponential model), "
     '"default" (a start with no estimate summary: an OEM, a .cfg) or "fallback" (the estimate '
     "flew msis, pymsis is not installed here: US76, with a warning)"),
    ("air.description", "text", "-", "the same in one line"),
    *prefixed("air", MSIS_TABLE),  # the estimate's table, as its atmosphere block names it
    ("body", "text", "-", "the falling body"),
    ("ground_height_m", "m", "WGS84 ellipsoid", "the ground's height"),
    ("predicted_point.latitude_deg", "deg", "WGS84 geodetic", "predicted landing point"),
    ("predicted_point.longitude_deg", "deg", "WGS84 geodetic", "its longitude, east"),
    ("impact_epoch_utc", "UTC", "-", "predicted epoch of impact"),
    ("descent_time_s", "s", "-", "from the start epoch to impact"),
    ("impact_time_1_99_percentile_s", "s", "-", "the samples' 1st and 99th percentile of it"),
    ("covariance_east_north_m2", "m^2", "local EN at the predicted point", "2x2 covariance "
     "of the landing points"),
    ("ellipses.<k>_sigma.semi_major_m", "m", "local EN", "k-sigma ellipse: semi-major axis"),
    ("ellipses.<k>_sigma.semi_minor_m", "m", "local EN", "semi-minor axis"),
    ("ellipses.<k>_sigma.major_axis_azimuth_deg", "deg", "local EN", "major axis's azimuth, "
     "east of north"),
    ("fall_line[].mass_kg", "kg", "-", "a meteorite's mass along the fall line"),
    ("fall_line[].latitude_deg", "deg", "WGS84 geodetic", "where that mass lands"),
    ("fall_line[].longitude_deg", "deg", "WGS84 geodetic", "its longitude, east"),
    ("fall_line[].descent_time_s", "s", "-", "its descent time"),
) + LISTING

#: Every summary: (file, command, lines).
SUMMARIES: dict[str, tuple[str, tuple[Line, ...]]] = {
    "estimate": ("summary.json", "kiseki estimate", ESTIMATE + LISTING),
    "study": ("summary.json", "kiseki study", STUDY),
    "simulate": ("summary.json", "kiseki simulate", SIMULATE),
    "compare": ("comparison.json", "kiseki compare", COMPARE),
    "land": ("landing.json", "kiseki land, kiseki estimate --land (in landing/)", LAND),
}


#: Fields renamed when the schema was written (kiseki 0.1.0, issue 23), old -> new, for
#: readers of older files: each old name hid a frame or a meaning.
RENAMED: dict[str, tuple[str, str]] = {
    "first_point.sigma_position_m": ("estimate", "first_point.position_sigma_rss_m"),
    "first_point.sigma_velocity_m_s": ("estimate", "first_point.velocity_sigma_rss_m_s"),
    "first_point.radiant_ra_eci_deg": ("estimate", "first_point.radiant_inertial_ra_gcrs_deg"),
    "first_point.radiant_dec_eci_deg": ("estimate",
                                        "first_point.radiant_inertial_dec_gcrs_deg"),
    "first_point.radiant_ra_ecef_deg": ("estimate",
                                        "first_point.radiant_earth_fixed_lon_itrs_deg"),
    "first_point.radiant_dec_ecef_deg": ("estimate",
                                         "first_point.radiant_earth_fixed_lat_itrs_deg"),
    "first_point.radiant_azimuth_deg": ("estimate", "first_point.radiant_local_azimuth_deg"),
    "first_point.radiant_slope_deg": ("estimate", "first_point.radiant_local_slope_deg"),
    "final_state.position_m": ("estimate", "final_state.position_gcrs_m"),
    "final_state.velocity_m_s": ("estimate", "final_state.velocity_gcrs_m_s"),
    "final_state.sigma_position_m": ("estimate", "final_state.position_sigma_rss_m"),
    "final_state.sigma_velocity_m_s": ("estimate", "final_state.velocity_sigma_rss_m_s"),
    "rms_radial_along_cross_m": ("compare", "rms_rsw_position_m.radial_m"),
    "final_position_m": ("compare", "final_position_difference_m"),
    "final_velocity_m_s": ("compare", "final_velocity_difference_m_s"),
    "configurations[].final_position_m": ("study", "configurations[].final_epoch_rms_position_m"),
    "configurations[].final_velocity_m_s": ("study",
                                            "configurations[].final_epoch_rms_velocity_m_s"),
}


def leaves(data, path: tuple[str, ...] = ()) -> Iterator[tuple[str, ...]]:
    """The key path of every leaf of ``data`` (a list of objects adds ``[]`` to its key;
    any other list is a leaf)."""
    if isinstance(data, dict):
        for k, v in data.items():
            yield from leaves(v, (*path, str(k)))
    elif isinstance(data, list) and data and all(isinstance(x, dict) for x in data):
        for x in data:
            yield from leaves(x, (*path[:-1], path[-1] + "[]"))
    else:
        yield path


def _split(pattern: str) -> tuple[str, ...]:
    return tuple(pattern.split("."))


def _matches(pattern: tuple[str, ...], path: tuple[str, ...]) -> bool:
    if len(pattern) != len(path):
        return False
    for p, k in zip(pattern, path, strict=True):
        if p.startswith("<"):  # any key (possibly with a suffix such as "<k>_sigma")
            if p.endswith(">"):
                continue
            if not k.endswith(p[p.index(">") + 1:]):
                return False
        elif p != k:
            return False
    return True


def describe(kind: str, path: tuple[str, ...]) -> Line | None:
    """The line describing a field of summary ``kind`` (a :data:`SUMMARIES` key)."""
    for line in SUMMARIES[kind][2]:
        if _matches(_split(line[0]), path):
            return line
    return None


def matched_by(line: Line, paths: Iterable[tuple[str, ...]]) -> bool:
    """Whether ``line`` describes any of the key paths ``paths`` (:func:`leaves`)."""
    pattern = _split(line[0])
    return any(_matches(pattern, p) for p in paths)


def undescribed(kind: str, summary: dict) -> list[str]:
    """The fields of ``summary`` that no line of ``kind`` describes (``.``-joined)."""
    return sorted({".".join(p) for p in leaves(summary) if describe(kind, p) is None})


def kind_of(path, summary: dict) -> str:
    """Which summary ``summary`` (read from file ``path``) is."""
    name = getattr(path, "name", str(path))
    if name == "comparison.json":
        return "compare"
    if name == "landing.json":
        return "land"
    if "configurations" in summary:
        return "study"
    if "scenario" in summary:
        return "simulate"
    return "estimate"


def markdown() -> str:
    """``docs/summary.md``."""
    out = ["# The summaries kiseki writes: every field's unit, frame and meaning", "",
           "Generated from `src/kiseki/products/schema.py` (`python -m "
           "kiseki.products.schema > docs/summary.md`); the tests check that every field of "
           "every summary written is described here.", "",
           "A path joins keys with `.`; `<name>` stands for any key (a camera's id, a "
           "solution's file name), `name[]` for each object of a list. Units: SI, `deg`, "
           "`arcsec`, `au`; `1` dimensionless; `UTC` an ISO 8601 epoch on the UTC scale. "
           "Frames: GCRS (inertial, Earth-centred), ITRS (Earth-fixed), J2000 (mean "
           "equator and equinox), WGS84 (geodetic latitude, longitude east, height above "
           "the ellipsoid), local ENU (east, north, up at a point). A field missing from a "
           "file does not apply to that run (e.g. `fireball` for a vehicle, `error` unless "
           "the run failed).", ""]
    for file, command, lines in SUMMARIES.values():
        out += [f"## `{file}` of `{command}`", "", "| field | unit | frame | meaning |",
                "|---|---|---|---|"]
        out += [f"| `{p}` | {u} | {f} | {m} |" for p, u, f, m in lines]
        out.append("")
    out += ["## Renamed fields", "", "Files written before the schema (kiseki 0.1.0) use the "
            "old names; `rms_radial_along_cross_m` was the list `[radial, along, cross]`, now "
            "the three keys of `rms_rsw_position_m`; under `configurations[]` the same for "
            "each `estimators.<estimator>`.", "", "| file | old | new |", "|---|---|---|"]
    out += [f"| `{SUMMARIES[kind][0]}` of `{SUMMARIES[kind][1]}` | `{old}` | `{new}` |"
            for old, (kind, new) in RENAMED.items()]
    out.append("")
    return "\n".join(out)


if __name__ == "__main__":
    print(markdown(), end="")
