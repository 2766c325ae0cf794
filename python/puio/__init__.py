"""puio: state and unknown-input estimation for singular (descriptor) LPV systems.

Modelling, reduction, LMI synthesis and orchestration are Python; everything done per time
step (column right-hand side with its VLE, descriptor plants, the observer update, RK4) runs in
the compiled core ``puio._core``.
"""

from __future__ import annotations

from . import errors, examples, reference
from ._core import __version__
from ._stability import rk4_max_step
from .batch import ScenarioFailure, simulate_many
from .column import Column
from .compare import ModelComparison, compare_models
from .descriptor import Check, DescriptorSystem, Report
from .design import design_observer
from .errors import (
    ArgumentError,
    ConvergenceError,
    DesignError,
    DimensionError,
    InternalError,
    ModelError,
    PuioError,
    SimulationError,
)
from .io import load, load_observer, save
from .nonlinear import NonlinearGuarantees, NonlinearObserver, Region
from .observer import PIObserver, observer_gain_matrices
from .polytopic import MultilinearScheduler, PolytopicSystem
from .reduction import ReducedColumn
from .result import SimulationResult
from .sensors import SensorLayout, sensor_layout, steady_state_gain
from .simulate import estimate, simulate
from .vle import Antoine, ConstantVolatility, ModifiedRaoult, VanLaar, ethanol_water

__all__ = [
    "__version__",
    "errors",
    "reference",
    "Column",
    "ReducedColumn",
    "compare_models",
    "simulate",
    "simulate_many",
    "save",
    "load",
    "load_observer",
    "ScenarioFailure",
    "estimate",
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
]
