"""What :class:`~.estimator.OnlineEstimator` checks of its arguments: rows of inputs and
measurements of the right shape (finite inputs, finite or NaN readings), the caller's flag bits,
and the range a nonlinear observer's sensors can read (as :func:`puio.estimate` checks it)."""

from __future__ import annotations

import functools
import operator
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._util.validate import as_array
from ..errors import ArgumentError, DimensionError
from ..observers.nonlinear import NonlinearObserver
from . import core as _c
from .flags import Flag

__all__ = ["row", "flag_bits", "sensor_range", "check_range"]

Array = NDArray[np.float64]


def row(name: str, value: ArrayLike, width: int, rows: int, finite: bool) -> Array:
    try:
        a = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        a = as_array(name, value, finite=False)  # its error names the argument
    if a.ndim == 1 and a.size == width:
        a = a.reshape(1, width) if rows == 1 else np.broadcast_to(a, (rows, width))
    if a.shape != (rows, width):
        raise DimensionError(f"`{name}` must be {width} values or {rows} rows of {width}, got shape {a.shape}")
    if finite and not np.all(np.isfinite(a)):
        i = int(np.argwhere(~np.isfinite(a))[0][0])
        raise ArgumentError(f"`{name}` must be finite; row {i} is {a[i].tolist()}")
    if np.any(np.isinf(a)):
        i = int(np.argwhere(np.isinf(a))[0][0])
        raise ArgumentError(f"`{name}` must be finite or NaN (a missing sensor); row {i} is {a[i].tolist()}")
    return np.ascontiguousarray(a, dtype=np.float64)


def flag_bits(flags: Any, rows: int) -> int:
    """The caller's flags of a block as one int of known :class:`Flag` bits."""
    if flags is None:
        return 0
    a = np.ravel(np.asarray(flags, dtype=object))
    known = int(functools.reduce(operator.or_, Flag))
    ok = a.size in (1, rows) and all(isinstance(v, (int, np.integer)) and 0 <= int(v) <= known for v in a)
    if not ok:
        raise ArgumentError(
            f"`flags` must be puio.online.Flag bits (integers from 0 to {known}), one or one per sample ({rows}), "
            f"got {flags!r}"
        )
    return int(functools.reduce(operator.or_, (int(v) for v in a), 0))


def sensor_range(obs: Any) -> tuple[float, float] | None:
    """The range of values a nonlinear observer's sensors can read (as ``estimate`` checks it)."""
    if not isinstance(obs, NonlinearObserver):
        return None
    if obs.output == "temperature":
        a, b = (float(v) for v in obs.column.vle.bubble_point([1.0, 0.0]))  # type: ignore[union-attr]
        lo, hi = min(a, b), max(a, b)
        return lo - 0.5 * (hi - lo), hi + 0.5 * (hi - lo)
    return -0.5, 1.5


def check_range(obs: Any, y: Array, bounds: tuple[float, float] | None) -> None:
    """Refuses measurements a nonlinear observer's sensors cannot read (NaN, a missing sensor,
    compares False: never out of range), with the message of ``estimate``."""
    if bounds is not None and ((y < bounds[0]) | (y > bounds[1])).any():
        _c.check_sensor_range(obs, y)
