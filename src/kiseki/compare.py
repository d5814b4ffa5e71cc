"""An estimate against a reference trajectory: differences in GCRS and in the reference's
radial / along-track / cross-track axes."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from astropy.time import Time

from kiseki.io.reference import ReferenceTrajectory


def rsw_axes(states: np.ndarray) -> np.ndarray:
    """Rows radial, along-track, cross-track (unit, GCRS) of states ``(K, 6)``: ``(K, 3, 3)``.

    Radial along ``r``, cross-track along ``r x v``, along-track completing the triad.
    """
    r, v = states[:, 0:3], states[:, 3:6]
    radial = r / np.linalg.norm(r, axis=-1, keepdims=True)
    h = np.cross(r, v)
    cross = h / np.linalg.norm(h, axis=-1, keepdims=True)
    along = np.cross(cross, radial)
    return np.stack([radial, along, cross], axis=-2)


@dataclass(frozen=True)
class Comparison:
    """Estimate minus reference at the estimate's epochs."""

    epochs: Time
    dr_gcrs_m: np.ndarray  # (K, 3)
    dv_gcrs_m_s: np.ndarray
    dr_rsw_m: np.ndarray  # (K, 3) radial, along, cross
    dv_rsw_m_s: np.ndarray
    sigma_rsw_m: np.ndarray | None = None  # estimate's 1-sigma in RSW, if known

    def summary(self) -> dict:
        return {
            "epochs": len(self.epochs),
            "rms_position_m": float(np.sqrt(np.mean(np.sum(self.dr_gcrs_m**2, axis=-1)))),
            "rms_velocity_m_s": float(np.sqrt(np.mean(np.sum(self.dv_gcrs_m_s**2, axis=-1)))),
            "rms_radial_along_cross_m": np.sqrt(np.mean(self.dr_rsw_m**2, axis=0)).tolist(),
            "final_position_m": float(np.linalg.norm(self.dr_gcrs_m[-1])),
            "final_velocity_m_s": float(np.linalg.norm(self.dv_gcrs_m_s[-1])),
        }


def compare(epochs: Time, states: np.ndarray, reference: ReferenceTrajectory,
            covariances: np.ndarray | None = None) -> Comparison:
    """Differences of ``states`` ``(K, 6)`` at ``epochs`` from the reference."""
    ref = reference.at(epochs)
    d = states[:, :6] - ref
    axes = rsw_axes(ref)
    dr = np.einsum("kij,kj->ki", axes, d[:, 0:3])
    dv = np.einsum("kij,kj->ki", axes, d[:, 3:6])
    sig = None
    if covariances is not None:
        c = axes @ covariances[:, 0:3, 0:3] @ np.swapaxes(axes, -1, -2)
        sig = np.sqrt(np.diagonal(c, axis1=-2, axis2=-1))
    return Comparison(epochs, d[:, 0:3], d[:, 3:6], dr, dv, sig)
