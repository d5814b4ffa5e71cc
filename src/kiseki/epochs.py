"""Epochs: one reference instant with an explicit time scale, and SI seconds from it.

Inside kiseki a time is ``t_s``: SI seconds elapsed since a reference epoch (an
:class:`astropy.time.Time`). Elapsed SI seconds are uniform (they are TT/TAI seconds), so
they are safe for integration; UTC only appears at the edges (files, plots), where
:func:`to_time` and :func:`from_time` convert. Nothing inside uses naive datetimes.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import erfa
import numpy as np
from astropy.time import Time, TimeDelta

from kiseki import _offline  # astropy offline before it is used; its EOP table
from kiseki.errors import InputError


def parse_utc(text: str, *, source: str | None = None, field: str | None = None) -> Time:
    """Parse an ISO 8601 UTC string (``2010-06-13T13:51:00`` or with a trailing ``Z``)."""
    cleaned = str(text).strip()
    if cleaned.endswith("Z"):
        cleaned = cleaned[:-1]
    with warnings.catch_warnings():
        # Far-future epochs: "dubious year"; check_iers_coverage gives the real message.
        warnings.simplefilter("ignore", erfa.ErfaWarning)
        try:
            t = Time(cleaned, format="isot", scale="utc")
        except ValueError:
            try:
                t = Time(cleaned, scale="utc")
            except ValueError as exc:
                raise InputError(
                    f"'{text}' is not an ISO 8601 UTC epoch (expected e.g. "
                    "2010-06-13T13:51:00.000)",
                    source=source,
                    field=field,
                ) from exc
    return t


@dataclass(frozen=True)
class TimeFrame:
    """A reference epoch; times inside kiseki are SI seconds from it.

    Attributes
    ----------
    reference:
        The reference instant (any astropy scale; kept as given).
    """

    reference: Time

    def to_time(self, t_s: np.ndarray | float) -> Time:
        """Absolute epochs for ``t_s`` seconds after the reference."""
        return self.reference + TimeDelta(np.asarray(t_s, dtype=float), format="sec")

    def from_time(self, t: Time) -> np.ndarray:
        """SI seconds from the reference to ``t`` (array of the shape of ``t``)."""
        return np.asarray((t - self.reference).to_value("s"), dtype=float)

    def utc_strings(self, t_s: np.ndarray | float, precision: int = 3) -> list[str]:
        """ISO 8601 UTC strings for ``t_s``."""
        return iso_strings(self.to_time(np.atleast_1d(t_s)).utc, precision)


#: The Unix epoch as a Julian date (the origin of numpy's datetime64).
_JD_1970 = 2440587.5
#: Seconds per day and the units of numpy's datetime64 for each number of decimals.
_DAY_S = 86400.0
_UNITS = {0: "s", 3: "ms", 6: "us", 9: "ns"}


def iso_strings(t: Time, precision: int = 6) -> list[str]:
    """``YYYY-MM-DDThh:mm:ss[.f]`` of ``t`` in its own scale, ``precision`` decimals, as
    astropy's ``isot`` gives them (rounded to the last decimal).

    astropy formats about 4 us an epoch; here whole arrays go through numpy's datetime64
    (a fifth of a microsecond) wherever that is exact: a scale without leap seconds, or UTC
    on days without one. A UTC span that holds a leap second, and any other number of
    decimals, are astropy's.
    """
    t = t if t.ndim else t.reshape((1,))
    unit = _UNITS.get(precision)
    if unit is None or t.size == 0 or (t.scale == "utc" and _holds_leap_second(t)):
        shown = t.copy()
        shown.precision = precision
        return [str(s) for s in shown.isot]
    scale = 10.0 ** precision
    day = np.floor(t.jd1 - _JD_1970)
    frac = (t.jd1 - _JD_1970 - day) + t.jd2  # exact parts first: jd1 is whole or half
    extra = np.floor(frac)
    ticks = np.floor((frac - extra) * (_DAY_S * scale) + 0.5).astype(np.int64)  # half up
    per_day = int(_DAY_S * scale)
    total = (day + extra).astype(np.int64) * per_day + ticks
    return np.datetime_as_string(total.astype(f"datetime64[{unit}]"), unit=unit).tolist()


def _holds_leap_second(t: Time) -> bool:
    """True when a UTC leap second falls between the first and last day of ``t``."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", erfa.ErfaWarning)
        mjd = np.asarray(t.mjd)
        lo, hi = np.floor(np.min(mjd)), np.floor(np.max(mjd)) + 1.0
        before = erfa.dat(*erfa.jd2cal(2400000.5, lo)[:3], 0.0)
        after = erfa.dat(*erfa.jd2cal(2400000.5, hi)[:3], 0.0)
    return bool(before != after)


def check_iers_coverage(t: Time, *, source: str | None = None) -> None:
    """Raise :class:`InputError` when ``t`` lies outside the bundled Earth orientation tables.

    kiseki never downloads tables; ``astropy-iers-data`` ships them. Update that package to
    process epochs after its release date.
    """
    table = _offline.earth_orientation_table()
    lo, hi = float(table["MJD"][0].value), float(table["MJD"][-1].value)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", erfa.ErfaWarning)
        mjd = np.atleast_1d(t.utc.mjd)
        bad = (mjd < lo) | (mjd > hi)
        if not np.any(bad):
            return
        first = Time(mjd[bad][0], format="mjd", scale="utc").isot
    raise InputError(
        f"epoch {first} UTC is outside the bundled Earth orientation tables "
        f"(MJD {lo:.0f} to {hi:.0f}); update the astropy-iers-data package",
        source=source,
    )
