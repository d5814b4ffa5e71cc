"""kiseki: trajectory estimation of entry capsules and fireballs from optical angles.

The public API, bottom to top (see ``docs/architecture.md``)::

    frames, atmosphere, dynamics, propagate, measurements   plain array functions
    Sensor, ObservationSet, Vehicle                         what is observed, by what
    ParameterRegistry, FilterConfig, Model, run_ekf          estimation
    load_scenario, simulate_truth, run_study                 scenarios and studies
"""

from kiseki import _offline  # noqa: F401  (astropy offline before anything else)
from kiseki.atmosphere import DensityPerturbation, exponential_density
from kiseki.dynamics import ReentryDynamics
from kiseki.epochs import TimeFrame, parse_utc
from kiseki.errors import InputError
from kiseki.estimation.consistency import mean_chi2_band, nees
from kiseki.estimation.ekf import predict, run_ekf, update
from kiseki.estimation.model import FilterConfig, GaussianState, Model
from kiseki.estimation.parameters import Parameter, ParameterRegistry
from kiseki.estimation.sequential import FilterResult
from kiseki.frames import EarthRotation
from kiseki.observations import ObservationSet
from kiseki.propagate import descend_to_height
from kiseki.scenario import Scenario, load_scenario
from kiseki.sensors import Sensor
from kiseki.study import run_study
from kiseki.vehicle import Vehicle

__version__ = "0.1.0"

__all__ = [
    "DensityPerturbation",
    "EarthRotation",
    "FilterConfig",
    "FilterResult",
    "GaussianState",
    "InputError",
    "Model",
    "ObservationSet",
    "Parameter",
    "ParameterRegistry",
    "ReentryDynamics",
    "Scenario",
    "Sensor",
    "TimeFrame",
    "Vehicle",
    "descend_to_height",
    "exponential_density",
    "load_scenario",
    "mean_chi2_band",
    "nees",
    "parse_utc",
    "predict",
    "run_ekf",
    "run_study",
    "update",
]
