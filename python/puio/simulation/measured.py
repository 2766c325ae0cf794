"""Measured disturbances of a run: a nonlinear observer designed with ``unknown_inputs=("zF",)``
takes the feed flow ``F`` as a known input, after ``(L, V)``. :func:`puio.simulate` gives it the
plant's own ``d`` in those columns, plus the noise of the flowmeter (``input_noise``);
:func:`puio.estimate` takes the recorded values (``d``). Either way the result's ``dhat`` keeps the
full ``(F, zF)`` layout, a measured input equal to what the observer was given
(:func:`full_dhat`)."""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .._util.validate import as_array, integer, real
from ..errors import ArgumentError, DimensionError
from ..observers.nonlinear import NonlinearObserver
from .result import SimulationResult

__all__ = ["measured_columns", "input_noise_std", "observer_inputs", "with_recorded_inputs", "expand_dhat", "full_dhat"]

Array = NDArray[np.float64]


def measured_columns(observer: Any) -> list[int]:
    """The columns of ``d`` the observer is given (none for an LPV observer, or both unknown)."""
    return observer.measured_index if isinstance(observer, NonlinearObserver) else []


def input_noise_std(observer: Any, input_noise: Any) -> Array | None:
    """``input_noise`` as one standard deviation per measured input of ``observer``: a mapping
    ``{"F": 0.002}`` (names among its measured inputs; one left out has no noise) or one value for
    all; None for none."""
    if input_noise is None:
        return None
    names = observer.measured_inputs if isinstance(observer, NonlinearObserver) else ()
    if not names:
        raise ArgumentError(
            "`input_noise` is the noise of measured inputs, and this observer measures none (design it with "
            "unknown_inputs=('zF',) to give it the feed flow)"
        )
    if isinstance(input_noise, Mapping):
        bad = [k for k in input_noise if k not in names]
        if bad:
            raise ArgumentError(f"`input_noise` names {bad}, not among the observer's measured inputs {names}")
        std = np.array([real(f"input_noise[{n!r}]", input_noise.get(n, 0.0)) for n in names])
    else:
        std = np.full(len(names), real("input_noise", input_noise))
    if np.any(std < 0) or not np.all(np.isfinite(std)):
        raise ArgumentError(f"`input_noise` must be standard deviations >= 0, got {std.tolist()}")
    return std


def observer_inputs(
    observer: Any, u: Array, d: Array, n_steps: int, std: Array | None, seed: int | None
) -> tuple[Array | None, int | None]:
    """The observer's own input signal ``[u, d_measured + noise]`` on the step grid (one row per
    step, or one row when nothing varies), or None when it takes ``u`` alone; and the seed of the
    noise (the generator ``(seed, 1)``: a stream apart from the measurement noise's)."""
    cols = measured_columns(observer)
    if not cols:
        return None, seed
    noisy = std is not None and np.any(std > 0)
    rows = max(u.shape[0], d.shape[0], n_steps + 1 if noisy else 1)

    def spread(a: Array) -> Array:
        if a.shape[0] == rows:
            return a
        if a.shape[0] == 1:
            return np.repeat(a, rows, axis=0)
        return np.vstack([a, np.repeat(a[-1:], rows - a.shape[0], axis=0)])  # the last row holds

    dm = spread(d[:, cols]).copy()
    if noisy:
        assert std is not None
        if seed is None:
            seed = int(np.random.default_rng().integers(0, 2**63 - 1))
        seed = integer("seed", seed, minimum=0)
        dm += np.random.default_rng([seed, 1]).standard_normal(dm.shape) * std
    return np.hstack([spread(u), dm]), seed


def with_recorded_inputs(observer: Any, ua: Array, d: Any, name: str = "d") -> Array:
    """The observer's inputs at ``T`` samples: the known inputs ``ua`` (T, nu) with the recorded
    measured inputs ``d`` after them, for :func:`puio.estimate` and the online estimator. ``d`` is
    ``(T, m)``, ``(m,)`` for constant values, or ``(T,)`` when ``m == 1`` (``m`` the observer's
    measured inputs); it must be None for an observer that measures none (then ``ua`` is returned)."""
    names = observer.measured_inputs if isinstance(observer, NonlinearObserver) else ()
    rows = ua.shape[0]
    if not names:
        if d is not None:
            raise ArgumentError(
                f"`{name}`: this observer measures no input (all of (F, zF) are unknown to it); pass {name}=None, or "
                "design it with unknown_inputs=('zF',) to give it the feed flow"
            )
        return ua
    m = len(names)
    if d is None:
        raise ArgumentError(
            f"`{name}` is required: the observer is given the measured inputs {names} (designed with unknown_inputs="
            f"{observer.unknown_inputs!r}); pass their recorded values, shape ({rows}, {m})"
        )
    a = as_array(name, d)
    if a.ndim == 1 and a.size == m:
        a = np.broadcast_to(a, (rows, m))
    elif a.ndim == 1 and m == 1 and a.size == rows:
        a = a.reshape(rows, 1)
    if a.shape != (rows, m):
        raise DimensionError(
            f"`{name}` must hold the observer's measured inputs {names}: shape ({rows}, {m}) (one row per sample "
            f"time) or ({m},) for constant values; got shape {np.shape(d)}"
        )
    return np.ascontiguousarray(np.hstack([ua, a]), dtype=np.float64)


def expand_dhat(observer: Any, dhat: Array, given: Array) -> Array:
    """``dhat`` (the observer's unknown inputs, shape ``(T, l)`` or ``(l,)``) in the full ``(F, zF)``
    layout, the measured columns filled with ``given``; ``dhat`` itself when nothing is measured."""
    cols = measured_columns(observer)
    if not cols:
        return dhat
    full = np.empty(dhat.shape[:-1] + (2,))
    full[..., observer.unknown_index] = dhat
    full[..., cols] = given
    return full


def full_dhat(observer: Any, res: SimulationResult, given: Array | None) -> SimulationResult:
    """``res`` with ``dhat`` in the full ``(F, zF)`` layout: the unknown inputs as estimated, the
    measured ones as given to the observer (``given``: their values at the records)."""
    if not measured_columns(observer) or res.dhat is None or given is None:
        return res
    return dataclasses.replace(res, dhat=expand_dhat(observer, res.dhat, given))
