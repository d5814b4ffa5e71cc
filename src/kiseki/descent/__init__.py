"""Descent to the ground: capsule landing prediction and meteorite dark flight (issue 12).

Bottom to top: ``standard_atmosphere`` (US76), ``profile`` (air and wind along the fall),
``drag`` (C_D against Mach per shape, shape factors), ``flight`` (batched ITRS dynamics with a
ground event and a parachute switch), ``start`` (start states and DFN end points),
``bodies`` (meteorite, capsule), ``predict`` (Monte Carlo / unscented ->
:class:`LandingPrediction`), ``options`` (the options of a prediction, their defaults and
ranges), ``landing`` (the one prediction from a filter state or a start, with its checks:
what ``kiseki land``, ``estimate --land`` and the live service call), ``calibration``.
Readers and writers are in ``kiseki.io`` (``wind_profile``, ``darkflight_cfg``,
``landing``). See ``docs/landing.md``.

Names load on first use (PEP 562), so ``kiseki.descent.options`` (the defaults the command
line prints) is read without astropy.
"""

from importlib import import_module

#: Public name -> module.
_EXPORTS = {
    "DRAG_TABLES": "kiseki.descent.drag",
    "DragTable": "kiseki.descent.drag",
    "HAYABUSA_CAPSULE": "kiseki.descent.bodies",
    "HAYABUSA_RECOVERY": "kiseki.descent.bodies",
    "Capsule": "kiseki.descent.bodies",
    "Meteorite": "kiseki.descent.bodies",
    "Recovery": "kiseki.descent.bodies",
    "FlightParameters": "kiseki.descent.flight",
    "Landing": "kiseki.descent.flight",
    "fly": "kiseki.descent.flight",
    "FallLine": "kiseki.descent.predict",
    "LandingPrediction": "kiseki.descent.predict",
    "StrewnField": "kiseki.descent.predict",
    "predict_landing": "kiseki.descent.predict",
    "Profile": "kiseki.descent.profile",
    "CartesianStart": "kiseki.descent.start",
    "EndPoint": "kiseki.descent.start",
    "LandingOptions": "kiseki.descent.options",
    "LandingSetup": "kiseki.descent.landing",
    "predict_from_state": "kiseki.descent.landing",
    "predict_from_start": "kiseki.descent.landing",
}


def __getattr__(name: str):
    if name in _EXPORTS:
        value = getattr(import_module(_EXPORTS[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'kiseki.descent' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_EXPORTS))


__all__ = sorted(_EXPORTS)
