"""The result of :func:`puio.simulate` and :func:`puio.estimate`: named arrays with time on axis 0,
plus plotting, saving and conversion to pandas / xarray."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .. import io
from ..errors import ArgumentError, DimensionError

__all__ = ["SimulationResult"]

Array = NDArray[np.float64]


@dataclass(frozen=True)
class SimulationResult(io.Saveable):
    """What :func:`simulate` (or :func:`estimate`) recorded; time on axis 0 of every array.

    Attributes
    ----------
    t : ndarray, shape (T,)
        Recording times (min).
    x : ndarray, shape (T, n) or None
        Plant state (all trays for a column; algebraic parts solved). None for :func:`estimate`.
    y : ndarray, shape (T, p)
        Measurements as the observer saw them (noise included).
    u, d : ndarray, shape (T, k), (T, l)
        Known and unknown inputs held at the recording times (``d`` is None for :func:`estimate`).
    xhat, dhat : ndarray or None
        State and unknown-input estimates (None without an observer).
    weights : ndarray, shape (T, J)
        Scheduling weights (the observer's; the plant's without an observer; empty for a
        nonlinear plant without an observer).
    info : dict
        Plant, observer, step, number of steps, noise and seed; ``run_time`` (the whole call, s)
        and ``core_time`` (the compiled loop alone, s).
    """

    t: Array
    x: Array | None
    y: Array
    u: Array
    d: Array | None
    xhat: Array | None
    dhat: Array | None
    weights: Array
    info: dict = field(default_factory=dict)

    @property
    def n_samples(self) -> int:
        """Number of recorded samples (the length of ``t``)."""
        return int(self.t.shape[0])

    def __repr__(self) -> str:  # the arrays by their shapes (the default repr would print them all)
        span = f", t={self.t[0]:g}..{self.t[-1]:g}" if self.n_samples else ""
        shapes = ", ".join(
            f"{name}={None if a is None else tuple(a.shape)}" for name in _ARRAYS[1:] for a in [getattr(self, name)]
        )
        return f"SimulationResult(n_samples={self.n_samples}{span}, {shapes})"

    @property
    def error(self) -> Array:
        """State estimation error ``x - xhat``."""
        if self.x is None or self.xhat is None:
            raise ArgumentError("the estimation error needs both the plant state and an observer")
        return self.x - self.xhat

    @property
    def d_error(self) -> Array:
        """Unknown-input estimation error ``d - dhat``."""
        if self.d is None or self.dhat is None:
            raise ArgumentError("the unknown-input error needs both d and an observer")
        return self.d - self.dhat

    def plot(self, kind: str = "states", *, ax: Any = None, **kwargs: Any) -> Any:
        """Plots the result with matplotlib and returns the figure.

        ``kind`` is one of ``"states"`` (x and xhat), ``"errors"`` (|x - xhat|),
        ``"unknown_inputs"`` (d and dhat), ``"inputs"`` (u) or ``"weights"``. Extra keyword
        arguments go to the plotting function in :mod:`puio.studies.plots`.

        Parameters
        ----------
        kind : {"states", "errors", "unknown_inputs", "inputs", "weights"}
            What to plot.
        ax : matplotlib Axes or sequence of Axes, optional
            Where to draw (default: a new figure).
        **kwargs
            Passed to the plotting function (e.g. ``names``).
        """
        from ..studies import plots

        funcs: dict[str, Any] = {
            "states": plots.states,
            "errors": plots.errors,
            "unknown_inputs": plots.unknown_inputs,
            "inputs": plots.inputs,
            "weights": plots.weights,
        }
        if kind not in funcs:
            raise ArgumentError(f"`kind` must be one of {sorted(funcs)}, got {kind!r}")
        return funcs[kind](self, ax=ax, **kwargs)

    def to_xarray(self) -> Any:
        """The recorded arrays as an ``xarray.Dataset`` on the ``t`` coordinate (needs xarray)."""
        try:
            import xarray as xr
        except ImportError as exc:  # optional dependency
            raise ImportError("SimulationResult.to_xarray needs xarray: pip install xarray") from exc
        dims = {
            "x": "state",
            "xhat": "state",
            "y": "output",
            "u": "input",
            "d": "unknown_input",
            "dhat": "unknown_input",
            "weights": "vertex",
        }
        data = {}
        for name, dim in dims.items():
            a = getattr(self, name)
            if a is not None and a.size:
                data[name] = (("t", dim), a)
        return xr.Dataset(data, coords={"t": self.t}, attrs={k: str(v) for k, v in self.info.items()})

    def to_dataframe(self) -> Any:
        """The recorded arrays as a pandas DataFrame indexed by ``t`` (needs pandas).

        Columns: ``x1..``, ``y1..``, ``u1..``, ``d1..``, ``xhat1..``, ``dhat1..``, ``w1..``.
        """
        try:
            import pandas as pd
        except ImportError as exc:  # optional dependency
            raise ImportError("SimulationResult.to_dataframe needs pandas: pip install pandas") from exc
        cols: dict[str, Array] = {}
        for name in ("x", "y", "u", "d", "xhat", "dhat", "weights"):
            a = getattr(self, name)
            if a is None or a.size == 0:
                continue
            label = "w" if name == "weights" else name
            for j in range(a.shape[1]):
                cols[f"{label}{j + 1}"] = a[:, j]
        return pd.DataFrame(cols, index=pd.Index(self.t, name="t"))


_ARRAYS = ("t", "x", "y", "u", "d", "xhat", "dhat", "weights")


def _to_arrays(res: SimulationResult) -> dict[str, np.ndarray]:
    arrays = {"info": io.encode_json(res.info)}
    for name in _ARRAYS:
        a = getattr(res, name)
        if a is not None:
            arrays[name] = a
    return arrays


def _from_arrays(data: io.Stored) -> SimulationResult:
    fields: dict[str, Any] = {
        name: (data.real(name, ndim=1 if name == "t" else 2, allow_empty=True) if name in data else None)
        for name in _ARRAYS
    }
    for name in ("t", "y", "u", "weights"):
        if fields[name] is None:
            raise ArgumentError(f"the array {name!r} is missing")
    n = fields["t"].shape[0]
    for name, a in fields.items():
        if a is not None and a.shape[0] != n:
            raise DimensionError(f"the array {name!r} has {a.shape[0]} rows, the time array {n}")
    if (fields["xhat"] is None) != (fields["dhat"] is None):
        raise ArgumentError("the arrays 'xhat' and 'dhat' must be both present or both absent")
    if n > 1 and not np.all(np.diff(fields["t"]) > 0):
        raise ArgumentError("the array 't' must be increasing")
    info = data.json("info")
    if not isinstance(info, dict):
        raise ArgumentError(f"the array 'info' must hold a JSON object, got {type(info).__name__}")
    return SimulationResult(**fields, info=info)


io.register("SimulationResult", SimulationResult, _to_arrays, _from_arrays)
