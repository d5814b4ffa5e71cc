"""Command-line options shared by several commands, kept free of heavy imports so that
``kiseki --help`` and argument errors answer at once (the apps load when a command runs)."""

from __future__ import annotations

import argparse

#: Default wind 1-sigma per component with a wind file and in still air (m/s).
WIND_SIGMA_WITH_FILE_M_S = 2.0
WIND_SIGMA_STILL_AIR_M_S = 5.0
#: The landing prediction's methods and meteorite shapes (``kiseki.descent``; a test checks
#: they are the same).
LANDING_METHODS = ("monte_carlo", "unscented")
METEORITE_SHAPES = ("sphere", "cube", "cylinder", "brick")
#: The registry's estimators (``kiseki.estimation.registry.ESTIMATORS``; a test checks).
ESTIMATOR_NAMES = ("ekf", "ukf", "smoother", "ukf_smoother", "iterated_smoother", "batch")


class DefaultsHelpFormatter(argparse.HelpFormatter):
    """Help that shows each option's default, ``(default: 1000)``, where it has a value and
    its help does not already say it (argparse's ArgumentDefaultsHelpFormatter also prints
    ``None`` and ``False``)."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        default = action.default
        if ("default" in text.lower() or any(default is v for v in (None, False,
                                                                      argparse.SUPPRESS))
                or isinstance(default, list | tuple) and not default):
            return text
        return f"{text} (default: %(default)s)"


def add_landing_arguments(p: argparse.ArgumentParser) -> None:
    """The wind, body and sampling options shared by ``land`` and ``estimate --land``."""
    p.add_argument("--wind", metavar="FILE",
                   help="wind and atmosphere: a DFN profile CSV, or a NetCDF file of ERA5 "
                        "pressure levels or WRF output (the weather extra); default US76 "
                        "in still air")
    p.add_argument("--wind-sigma-m-s", type=float,
                   help=f"wind 1-sigma per component, m/s (default "
                        f"{WIND_SIGMA_WITH_FILE_M_S:g} with --wind, "
                        f"{WIND_SIGMA_STILL_AIR_M_S:g} in still air)")
    p.add_argument("--samples", type=int, default=1000, help="Monte Carlo samples")
    p.add_argument("--method", choices=LANDING_METHODS, default="monte_carlo",
                   help="monte_carlo (default) or unscented (cheaper)")
    p.add_argument("--seed", type=int, default=0, help="seed of the Monte Carlo draws")
    p.add_argument("--mass-kg", type=float, help="meteorite mass, kg")
    p.add_argument("--density-kg-m3", type=float,
                   help="meteorite bulk density, kg/m^3 (default: the end point's, or 3400)")
    p.add_argument("--shape", choices=METEORITE_SHAPES,
                   default="sphere", help="meteorite shape (drag table, area factor)")
    p.add_argument("--sigma-ln-mass", type=float, default=0.0,
                   help="1-sigma of ln(mass) of the meteorite")
    p.add_argument("--sigma-ln-cd", type=float, default=0.1,
                   help="1-sigma of the log drag scale (default 0.1)")
    p.add_argument("--capsule", metavar="SCENARIO",
                   help="the object is the capsule of this scenario (embedded name or TOML): "
                        "its mass and area, the Hayabusa drag table and recovery sequence")
    p.add_argument("--no-parachute", action="store_true",
                   help="capsule: ballistic to the ground (no recovery sequence)")
    p.add_argument("--ground-m", type=float,
                   help="ellipsoidal height of the ground, m (default: the end point's, or 0)")
