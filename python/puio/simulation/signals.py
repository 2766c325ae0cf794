"""Turning user inputs (constants, callables of t, sampled arrays) into arrays on the step grid."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, TypeAlias

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._util.validate import as_array, integer, positive
from ..errors import ArgumentError, DimensionError

SignalLike: TypeAlias = "ArrayLike | Callable[[float], ArrayLike]"

#: Largest number of steps for which a callable input is sampled (one Python call per step).
MAX_CALLABLE_STEPS = 50_000_000
#: Largest number of steps of one integration (a year of simulated minutes at dt = 1e-6 is 5e11).
MAX_STEPS = 1e12


def step_grid(t_end: Any, dt: Any) -> tuple[float, float, int]:
    """``(t_end, dt, n_steps)`` with ``n_steps * dt == t_end`` to round-off."""
    dt = positive("dt", dt)
    t_end = positive("t_end", t_end)
    ratio = t_end / dt
    if not ratio <= MAX_STEPS:
        raise ArgumentError(f"`t_end` / `dt` = {ratio:.3g} steps is more than puio runs in one call ({MAX_STEPS:.0e})")
    n = int(round(ratio))
    if n < 1 or abs(n * dt - t_end) > 1e-9 * max(1.0, t_end):
        raise ArgumentError(f"`t_end` must be a whole number of steps `dt`; t_end / dt = {t_end / dt}")
    return t_end, dt, n


def sample(name: str, value: SignalLike, *, width: int, n_steps: int, dt: float) -> NDArray[np.float64]:
    """``value`` held over each step: an array of shape ``(1, width)`` (constant), or of
    ``n_steps`` or ``n_steps + 1`` rows (row k holds during step k; past the last row, the last
    row holds: the compiled signal does that, so no padding row is copied in).

    ``value`` may be a constant of length ``width``, a callable ``f(t)`` returning such a vector
    (sampled at ``t = k dt`` before any integration starts), or an array of ``n_steps`` or
    ``n_steps + 1`` rows.
    """
    if callable(value):
        if n_steps > MAX_CALLABLE_STEPS:
            raise ArgumentError(
                f"`{name}`: a callable is sampled once per step in Python, and {n_steps} steps is too many "
                f"(> {MAX_CALLABLE_STEPS}); pass a constant or an array sampled on the step grid"
            )
        times = np.arange(n_steps + 1) * dt
        rows = [_row(name, value, 0.0, width)]
        out = np.empty((n_steps + 1, width))
        out[0] = rows[0]
        for k in range(1, n_steps + 1):
            out[k] = _row(name, value, float(times[k]), width)
        if not np.all(np.isfinite(out)):
            k = int(np.argwhere(~np.isfinite(out))[0][0])
            raise ArgumentError(f"`{name}`(t) must be finite; at t = {times[k]} it returned {out[k].tolist()}")
        return out
    arr = as_array(name, value)
    if arr.ndim == 1 and arr.size == width:
        return arr.reshape(1, width)
    if arr.ndim == 2 and arr.shape[1] == width and arr.shape[0] in (1, n_steps, n_steps + 1):
        return arr
    raise DimensionError(
        f"`{name}` must be {width} values, a callable of t, or an array of shape ({n_steps}, {width}) or "
        f"({n_steps + 1}, {width}) on the step grid; got shape {arr.shape}"
    )


def _row(name: str, f: Callable[[float], Any], t: float, width: int) -> NDArray[np.float64]:
    """``f(t)`` as ``width`` real numbers (bool, strings and complex refused), naming ``t``."""
    try:
        raw = f(t)
    except Exception as exc:  # the user's function failed: say so with its own error
        raise ArgumentError(f"`{name}`: calling it at t = {t} failed: {exc!r}") from exc
    try:  # fast path (one call per step): numpy's conversion, then its dtype; finiteness is checked after
        a = np.asarray(raw)
        ok = a.dtype.kind in "iuf"
    except (TypeError, ValueError, OverflowError):
        ok = False
    if not ok:
        a = as_array(f"{name}(t = {t})", raw)  # names what is wrong (bool, string, complex, ...)
    if a.size != width:
        raise DimensionError(f"`{name}`(t) must return {width} values; at t = {t} it returned {a.size}")
    return a.reshape(width)


def record_every_arg(value: Any, n_steps: int) -> int:
    return integer("record_every", value, minimum=1, maximum=max(1, n_steps))
