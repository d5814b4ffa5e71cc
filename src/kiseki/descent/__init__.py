"""Descent to the ground: capsule landing prediction and meteorite dark flight (issue 12).

Bottom to top: ``standard_atmosphere`` (US76), ``profile`` (air and wind along the fall),
``drag`` (C_D against Mach per shape, shape factors), ``flight`` (batched ITRS dynamics with a
ground event and a parachute switch), ``start`` (start states and DFN end points),
``bodies`` (meteorite, capsule), ``predict`` (Monte Carlo / unscented ->
:class:`LandingPrediction`), ``calibration``. Readers and writers are in ``kiseki.io``
(``wind_profile``, ``darkflight_cfg``, ``landing``). See ``docs/landing.md``.
"""

from kiseki.descent.bodies import (
    HAYABUSA_CAPSULE,
    HAYABUSA_RECOVERY,
    Capsule,
    Meteorite,
    Recovery,
)
from kiseki.descent.drag import DRAG_TABLES, DragTable
from kiseki.descent.flight import FlightParameters, Landing, fly
from kiseki.descent.predict import FallLine, LandingPrediction, StrewnField, predict_landing
from kiseki.descent.profile import Profile
from kiseki.descent.start import CartesianStart, EndPoint

__all__ = [
    "DRAG_TABLES",
    "HAYABUSA_CAPSULE",
    "HAYABUSA_RECOVERY",
    "Capsule",
    "CartesianStart",
    "DragTable",
    "EndPoint",
    "FallLine",
    "FlightParameters",
    "Landing",
    "LandingPrediction",
    "Meteorite",
    "Profile",
    "Recovery",
    "StrewnField",
    "fly",
    "predict_landing",
]
