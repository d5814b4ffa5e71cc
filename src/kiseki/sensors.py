"""Sensors: where each camera is, as a GCRS position at the measurement epochs.

A :class:`Sensor` is a fixed WGS84 site for now; a moving platform (aircraft track) is the
same model with a time-varying position (the Stardust issue), so everything downstream
only asks a sensor for :meth:`Sensor.positions_gcrs`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from kiseki.frames import EarthRotation


@dataclass(frozen=True)
class Sensor:
    """A camera at a fixed site.

    Attributes
    ----------
    id:
        Identifier (CCSDS TDM ``PARTICIPANT_1``).
    latitude_deg, longitude_deg, height_m:
        WGS84 geodetic position (height above the ellipsoid).
    sigma_arcsec:
        1-sigma isotropic angular noise of one measurement.
    """

    id: str
    latitude_deg: float
    longitude_deg: float
    height_m: float
    sigma_arcsec: float

    @property
    def latitude_rad(self) -> float:
        return float(np.radians(self.latitude_deg))

    @property
    def longitude_rad(self) -> float:
        return float(np.radians(self.longitude_deg))

    @property
    def sigma_rad(self) -> float:
        return float(np.radians(self.sigma_arcsec / 3600.0))

    def positions_gcrs(self, earth: EarthRotation, t_s) -> np.ndarray:
        """GCRS positions (m) at times ``t_s`` ``(K,)``: shape ``(K, 3)``."""
        return earth.site_gcrs(self.latitude_rad, self.longitude_rad, self.height_m, t_s)[0]
