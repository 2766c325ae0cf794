"""The exceptions puio raises.

Every class subclasses :class:`PuioError` *and* the builtin a caller would already catch, so
``except ValueError`` keeps working for bad arguments and ``except puio.PuioError`` catches
everything puio raises on purpose.
"""

from __future__ import annotations

__all__ = [
    "PlausibilityWarning",
    "PuioError",
    "ArgumentError",
    "DimensionError",
    "ModelError",
    "DesignError",
    "ConvergenceError",
    "SimulationError",
    "InternalError",
]


class PuioError(Exception):
    """Base class of every error puio raises on purpose."""


class ArgumentError(PuioError, ValueError):
    """An argument has a wrong value; the message names it and says what was expected."""


class DimensionError(ArgumentError):
    """An array argument has the wrong shape."""


class ModelError(PuioError, ValueError):
    """The model cannot be used as asked (infeasible operating point, not regular, index > 1...)."""


class DesignError(PuioError, ValueError):
    """No observer with the requested guarantees: the message says which condition failed."""


class ConvergenceError(PuioError, ArithmeticError):
    """An iterative solve (bubble point, steady state, algebraic trays) did not converge."""


class SimulationError(PuioError, RuntimeError):
    """A simulation cannot run or went non-finite; the message gives the time and step."""


class PlausibilityWarning(UserWarning):
    """A run on recorded data had implausible samples (an estimate on a bound of its range, outside
    the design region, an input outside it): warned once per run, with the counts; the samples are
    flagged in ``info["flags"]`` (:class:`puio.online.Flag`)."""


class GuaranteeWarning(UserWarning):
    """A design's requested decay holds for the frozen error dynamics at its design points but is
    not reached by the nonlinear loop measured along trajectories (:mod:`puio.observers.loop_decay`)."""


class InternalError(PuioError, RuntimeError):
    """A bug inside puio (a caught Rust panic); please report it."""
