"""kiseki: trajectory estimation of entry capsules and fireballs from optical angles.

The public API, bottom to top (see ``docs/architecture.md``)::

    frames, atmosphere, dynamics, propagate, measurements   plain array functions
    Sensor, ObservationSet, Vehicle                         what is observed, by what
    ParameterRegistry, FilterConfig, Model, run_ekf          estimation
    read_measurements, estimate, Tracker                     files in; solve; stream
    load_scenario, simulate_truth, run_study                 scenarios and studies
"""

from kiseki import _offline  # noqa: F401  (astropy offline before anything else)
from kiseki._version import __version__  # noqa: E402
from kiseki.atmosphere import DensityPerturbation, exponential_density
from kiseki.dynamics import ReentryDynamics
from kiseki.epochs import TimeFrame, parse_utc
from kiseki.errors import InputError
from kiseki.estimation.consistency import mean_chi2_band, nees
from kiseki.estimation.ekf import predict, run_ekf, update
from kiseki.estimation.model import FilterConfig, GaussianState, Model
from kiseki.estimation.parameters import Parameter, ParameterRegistry
from kiseki.estimation.registry import ESTIMATORS
from kiseki.estimation.sequential import FilterResult
from kiseki.estimation.solve import Estimate, estimate, solve
from kiseki.estimation.tracker import Tracker, TrackerUpdate
from kiseki.frames import EarthRotation
from kiseki.ingest import ingest
from kiseki.io.formats import read_measurement_files as read_measurements
from kiseki.io.inputs import InitialState, read_initial, read_sensors, read_vehicle
from kiseki.observations import AngleSeries, ObservationSet
from kiseki.propagate import descend_to_height
from kiseki.sensors import Sensor
from kiseki.simulation.scenario import Scenario, load_scenario
from kiseki.simulation.study import run_study
from kiseki.vehicle import Vehicle

__all__ = [
    "ESTIMATORS",
    "AngleSeries",
    "Estimate",
    "InitialState",
    "Tracker",
    "TrackerUpdate",
    "__version__",
    "estimate",
    "ingest",
    "read_initial",
    "read_measurements",
    "read_sensors",
    "read_vehicle",
    "solve",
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
