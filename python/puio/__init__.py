"""puio: state and unknown-input estimation for singular (descriptor) LPV systems.

Modelling, reduction, LMI synthesis and orchestration are Python; everything done per time
step (column right-hand side with its VLE, descriptor plants, the observer update, RK4) runs in
the compiled core ``puio._core``.
"""

from __future__ import annotations

from . import errors
from ._core import __version__
from .column.model import Column
from .column.observability import FrequencyGain, ObservabilityReport, observability_report
from .column.operating_point import OperatingPoint
from .column.reduced import ReducedColumn
from .column.sensors import SensorLayout, sensor_layout, steady_state_gain
from .column.vle import Antoine, ConstantVolatility, ModifiedRaoult, VanLaar, ethanol_water
from .errors import (
    ArgumentError,
    ConvergenceError,
    DesignError,
    DimensionError,
    GuaranteeWarning,
    InternalError,
    ModelError,
    PlausibilityWarning,
    PuioError,
    SimulationError,
)
from .io import load, load_observer, save
from .observers import loop_decay as _loop_decay  # noqa: F401  (registers the loop's measurement)
from .observers import nonlinear_file as _nonlinear_file  # noqa: F401  (registers the file format)
from .observers import pi_file as _pi_file  # noqa: F401  (registers the file format)
from .observers.design import design_observer
from .observers.gain_matrices import observer_gain_matrices
from .observers.nonlinear import NonlinearGuarantees, NonlinearObserver
from .observers.pi import PIObserver
from .observers.region import Region
from .online import Estimate, OnlineEstimator, Samples
from .online.diagnosability import Diagnosability, diagnosability
from .online.diagnosis import Diagnosis, ObserverBank, diagnose
from .simulation.batch import ScenarioFailure, simulate_many
from .simulation.faults import ActuatorFault, SensorFault
from .simulation.loop import simulate
from .simulation.recorded import estimate
from .simulation.result import SimulationResult
from .simulation.step_size import rk4_max_step
from .studies import examples
from .studies.compare import ModelComparison, compare_models
from .systems.descriptor import Check, DescriptorSystem, Report
from .systems.polytopic import MultilinearScheduler, PolytopicSystem
from .testing import reference

__all__ = [
    "__version__",
    "errors",
    "reference",
    "Column",
    "ReducedColumn",
    "compare_models",
    "simulate",
    "SensorFault",
    "ObserverBank",
    "Diagnosis",
    "diagnose",
    "diagnosability",
    "Diagnosability",
    "ActuatorFault",
    "simulate_many",
    "save",
    "load",
    "load_observer",
    "ScenarioFailure",
    "estimate",
    "OnlineEstimator",
    "Estimate",
    "Samples",
    "SimulationResult",
    "rk4_max_step",
    "ModelComparison",
    "examples",
    "Check",
    "Report",
    "DescriptorSystem",
    "PolytopicSystem",
    "MultilinearScheduler",
    "PIObserver",
    "design_observer",
    "NonlinearObserver",
    "NonlinearGuarantees",
    "Region",
    "sensor_layout",
    "SensorLayout",
    "steady_state_gain",
    "observer_gain_matrices",
    "Antoine",
    "VanLaar",
    "ConstantVolatility",
    "ModifiedRaoult",
    "ethanol_water",
    "PuioError",
    "ArgumentError",
    "DimensionError",
    "ModelError",
    "DesignError",
    "ConvergenceError",
    "SimulationError",
    "InternalError",
    "GuaranteeWarning",
    "PlausibilityWarning",
    "OperatingPoint",
    "observability_report",
    "ObservabilityReport",
    "FrequencyGain",
]
