"""The columns of a historian record: the inputs, the measured disturbances and the sensor readings
that :func:`puio.online.historian.prepare` takes, as arrays or as named columns of a pandas DataFrame,
put into the observer's order (``u`` as L, V; ``y`` in the order of ``observer.measured``), each
mapping checked and a wrong one refused with the column named."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .._util.validate import as_array
from ..errors import ArgumentError, DimensionError
from ..observers.nonlinear import NonlinearObserver

Array = NDArray[np.float64]

#: The names of the known inputs of a column observer, in the order of ``u``.
COLUMN_INPUTS = ("L", "V")


def is_frame(obj: Any) -> bool:
    """Whether ``obj`` is a pandas DataFrame (without importing pandas)."""
    return type(obj).__name__ == "DataFrame" and hasattr(obj, "columns")


def frame_columns(frame: Any, names: list[str], what: str) -> Array:
    missing = [c for c in names if c not in frame.columns]
    if missing:
        raise ArgumentError(
            f"`{what}` names column {missing[0]!r}, which the DataFrame does not have ({list(frame.columns)})"
        )
    return np.asarray(frame[names].to_numpy(dtype=float), dtype=float)


def measured_names(obs: Any) -> tuple[str, ...]:
    """The disturbances ``(F, zF)`` the observer measures (given as inputs), in the order of ``d``."""
    return tuple(getattr(obs, "measured_inputs", ())) if isinstance(obs, NonlinearObserver) else ()


def read_inputs(
    u: Any, mapping: Mapping[str, Any] | None, obs: Any, k: int, whole: bool, d: Any
) -> tuple[Array, Array | None]:
    """``(u as (k, nu), the measured disturbances as (k, m) or None)`` in the observer's order."""
    measured = measured_names(obs)
    if mapping is not None:
        if not is_frame(u):
            raise ArgumentError("`inputs=` maps DataFrame columns: pass `u` (or `t`) as a pandas DataFrame")
        names = COLUMN_INPUTS + measured if isinstance(obs, NonlinearObserver) else None
        nu = obs.n_inputs if obs is not None else len(mapping)
        width = nu + len(measured)
        order: list[str | None] = [None] * width
        for col, which in mapping.items():
            j = names.index(which) if names is not None and which in names else which
            if isinstance(j, bool) or not isinstance(j, (int, np.integer)) or not 0 <= int(j) < width:
                want = f"one of {list(names)}" if names is not None else f"an index 0..{width - 1}"
                why = (
                    " (this observer measures no disturbance: design it with unknown_inputs=('zF',) to give it F)"
                    if which in ("F", "zF") and names is not None and which not in names
                    else ""
                )
                raise ArgumentError(f"`inputs[{col!r}]` must be {want}, got {which!r}{why}")
            if order[int(j)] is not None:
                raise ArgumentError(f"`inputs` maps both {order[int(j)]!r} and {col!r} to input {which!r}")
            order[int(j)] = col
        if None in order:
            gone = [names[i] if names else i for i, c in enumerate(order) if c is None]
            raise ArgumentError(f"`inputs` maps no column to input {gone[0]!r}")
        if measured and d is not None:
            raise ArgumentError("give the measured disturbances as columns in `inputs=` or as `d=`, not both")
        if d is not None and obs is not None and not measured:
            raise ArgumentError("`d`: this observer measures none of (F, zF); pass d=None")
        arr = frame_columns(u, [str(c) for c in order], "inputs")
        return arr[:, :nu], (arr[:, nu:] if measured else None)
    if whole:
        raise ArgumentError("a DataFrame record needs `inputs=` (column name to 'L'/'V'), e.g. inputs={'FC-L': 'L'}")
    ua = np.asarray(u.to_numpy(dtype=float)) if is_frame(u) else as_array("u", u, finite=False)
    if ua.ndim == 1:
        ua = np.tile(ua, (k, 1))
    if ua.ndim != 2 or ua.shape[0] != k:
        raise DimensionError(f"`u` must have shape ({k}, nu) or (nu,), got {ua.shape}")
    return ua.astype(float), read_disturbances(d, measured, obs, k)


def read_disturbances(d: Any, measured: tuple[str, ...], obs: Any, k: int) -> Array | None:
    """The measured disturbances ``d`` as (k, m), required when the observer measures some."""
    if d is None:
        if measured:
            raise ArgumentError(
                f"`d`: the observer is given the measured inputs {measured}; pass their recorded values (d=, shape "
                f"({k}, {len(measured)})) or map their columns in inputs=, e.g. {{'FI-F': 'F'}}"
            )
        return None
    if obs is not None and not measured:
        raise ArgumentError("`d`: this observer measures none of (F, zF); pass d=None")
    a = np.asarray(d.to_numpy(dtype=float)) if is_frame(d) else as_array("d", d, finite=False)
    m = len(measured) if measured else (a.shape[1] if a.ndim == 2 else 1)
    if a.ndim == 1 and a.size == m and a.size != k:
        a = np.tile(a, (k, 1))
    elif a.ndim == 1 and a.size == k and m == 1:
        a = a[:, None]
    if a.ndim != 2 or a.shape != (k, m):
        raise DimensionError(f"`d` must have shape ({k}, {m}) or ({m},), got {a.shape}")
    return a.astype(float)


def sensor_column_names(mapping: Mapping[str, int] | None, obs: Any) -> list[str] | None:
    """The DataFrame column names in the observer's sensor order (None without a mapping)."""
    if mapping is None or not isinstance(obs, NonlinearObserver):
        return None
    by_tray = {int(tray): str(col) for col, tray in mapping.items()}
    return [by_tray.get(int(tr), "?") for tr in obs.measured]


def read_sensors(y: Any, mapping: Mapping[str, int] | None, obs: Any, k: int, whole: bool) -> Array:
    """``y`` as (k, p) floats in the order of ``observer.measured``."""
    if mapping is not None:
        if not is_frame(y):
            raise ArgumentError("`sensors=` maps DataFrame columns: pass `y` (or `t`) as a pandas DataFrame")
        if not isinstance(obs, NonlinearObserver):
            raise ArgumentError("`sensors=` matches trays against an observer: pass observer= (a column's observer)")
        trays = list(obs.measured)
        by_tray: dict[int, str] = {}
        for col, tray in mapping.items():
            if isinstance(tray, bool) or not isinstance(tray, (int, np.integer)) or int(tray) not in trays:
                raise ArgumentError(
                    f"`sensors[{col!r}]` = {tray!r} is not a tray the observer measures (its trays: {trays})"
                )
            if int(tray) in by_tray:
                raise ArgumentError(f"`sensors` maps both {by_tray[int(tray)]!r} and {col!r} to tray {tray}")
            by_tray[int(tray)] = col
        absent = [tr for tr in trays if tr not in by_tray]
        if absent:
            raise ArgumentError(f"`sensors` maps no column to tray {absent[0]}, which the observer measures ({trays})")
        return frame_columns(y, [str(by_tray[tr]) for tr in trays], "sensors")
    if whole:
        raise ArgumentError("a DataFrame record needs `sensors=` (column name to tray), e.g. sensors={'TI-106': 6}")
    ya = np.asarray(y.to_numpy(dtype=float)) if is_frame(y) else as_array("y", y, allow_empty=True, finite=False)
    if ya.ndim == 1 and obs is not None and obs.n_outputs == 1:
        ya = ya[:, None]
    if ya.ndim != 2 or ya.shape[0] != k:
        raise DimensionError(f"`y` must have shape ({k}, p), got {ya.shape}")
    return ya.astype(float)
