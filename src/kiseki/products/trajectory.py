"""A trajectory as the rows a file holds: UTC epoch strings, GCRS states, the 1-sigma of each
state element, WGS84 latitude, longitude and height, and any per-epoch parameters. Derived
once here; :mod:`kiseki.io.trajectory_csv` only formats it."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from kiseki.frames import EarthRotation

STATE_COLUMNS = ("x_m", "y_m", "z_m", "vx_m_s", "vy_m_s", "vz_m_s")


@dataclass(frozen=True)
class TrajectoryTable:
    """``epoch_utc`` ``(K,)`` ISO strings (microseconds), ``states`` ``(K, 6)`` GCRS (m, m/s)
    and the further ``columns`` in file order, each ``(K,)``: ``sigma_<state>`` when a
    covariance is known, ``latitude_deg``, ``longitude_deg``, ``height_m``, then extras."""

    epoch_utc: list[str]
    states: np.ndarray
    columns: dict[str, np.ndarray]


def trajectory_table(earth: EarthRotation, t_s, states: np.ndarray,
                     covariances: np.ndarray | None = None,
                     extra: dict[str, np.ndarray] | None = None,
                     geodetic_deg_m: tuple | None = None) -> TrajectoryTable:
    """The rows of states ``(K, >=6)`` at ``t_s`` (seconds from ``earth``'s reference).

    With ``covariances`` ``(K, n, n)`` the 1-sigma of each state element is added;
    ``geodetic_deg_m`` (latitude, longitude in degrees, height in m) when the caller has
    them already, else they are computed from the states."""
    t_s = np.asarray(t_s, dtype=float)
    states = np.asarray(states, dtype=float)
    if geodetic_deg_m is None:
        lat, lon, h = earth.geodetic(states[:, 0:3], t_s)
        geodetic_deg_m = (np.degrees(lat), np.degrees(lon), h)
    cols: dict[str, np.ndarray] = {}
    if covariances is not None:
        sig = np.sqrt(np.diagonal(covariances, axis1=-2, axis2=-1))[:, :6]
        for i, name in enumerate(STATE_COLUMNS):
            cols[f"sigma_{name}"] = sig[:, i]
    cols["latitude_deg"], cols["longitude_deg"], cols["height_m"] = geodetic_deg_m
    cols.update(extra or {})
    return TrajectoryTable(earth.time_frame.utc_strings(t_s, precision=6), states[:, :6], cols)
