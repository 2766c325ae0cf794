"""The one run driver behind :func:`puio.simulate`, :func:`puio.estimate`, ``Column.integrate``
and ``ReducedColumn.integrate``: the prologue (step grid, recording interval, inputs sampled on
the grid), the call of the compiled loop, and the record split into a :class:`SimulationResult`.
It knows compiled objects only, not the model classes that lower themselves to them."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .. import _core
from .._util.memory import check_fits
from .._util.progress import step_progress
from .._util.validate import as_array, integer
from ..errors import DimensionError
from .result import SimulationResult
from .signals import SignalLike, record_every_arg, sample, step_grid

__all__ = ["Grid", "grid", "noise_samples", "run"]

Array = NDArray[np.float64]
Progress = bool | Callable[[int], Any]


@dataclass(frozen=True)
class Grid:
    """The step grid of a run with its inputs sampled on it (one row: constant)."""

    dt: float
    n_steps: int
    every: int
    u: Array
    d: Array

    def at_records(self, a: Array, n_records: int) -> Array:
        """The rows of the sampled input ``a`` held at the recording times."""
        idx = np.arange(n_records) * self.every
        return a[np.minimum(idx, a.shape[0] - 1)]


def grid(t_end: float, dt: float, u: SignalLike, d: SignalLike, *, widths: tuple[int, int], record_every: int) -> Grid:
    """The prologue of every run: ``t_end`` a whole number of steps ``dt``, the recording interval,
    ``u`` and ``d`` sampled on the step grid with ``widths`` columns."""
    _, dt, n = step_grid(t_end, dt)
    every = record_every_arg(record_every, n)
    us = sample("u", u, width=widths[0], n_steps=n, dt=dt)
    ds = sample("d", d, width=widths[1], n_steps=n, dt=dt)
    return Grid(dt, n, every, us, ds)


def noise_samples(noise: Any, p: int, n_steps: int, seed: Any) -> tuple[Array | None, int | None]:
    """White Gaussian measurement noise, one row per step (held over it), and the seed used."""
    if noise is None:
        return None, None
    std = as_array("noise", noise)
    if std.ndim == 0:
        std = np.full(p, float(std))
    if std.shape != (p,) or np.any(std < 0):
        raise DimensionError(f"`noise` must be one standard deviation >= 0 or {p} of them (one per output)")
    if (n_steps + 1) * p * 8 > 2**33:
        raise DimensionError(f"`noise` for {n_steps} steps would need more than 8 GiB; simulate shorter horizons")
    check_fits(f"`noise` for {n_steps} steps of {p} outputs", 16.0 * (n_steps + 1) * p, "simulate shorter horizons")
    if seed is None:
        seed = int(np.random.default_rng().integers(0, 2**63 - 1))
    seed = integer("seed", seed, minimum=0)
    rng = np.random.default_rng(seed)
    return rng.standard_normal((n_steps + 1, p)) * std, seed


def _optional(name: str, a: ArrayLike | None) -> Array | None:
    return None if a is None else as_array(name, a, ndim=1)


def _result(rec: Array, g: Grid, nx: int, p: int, n: int, l_: int, *, t: Array | None, info: dict) -> SimulationResult:
    has_obs = n > 0
    x, y = rec[:, :nx], rec[:, nx : nx + p]
    rest = rec[:, nx + p :]
    times = np.arange(rec.shape[0], dtype=np.float64) * (g.every * g.dt) if t is None else t
    return SimulationResult(
        t=times,
        x=x if nx else None,
        y=y,
        u=g.at_records(g.u, rec.shape[0]),
        d=g.at_records(g.d, rec.shape[0]) if nx else None,
        xhat=rest[:, :n] if has_obs else None,
        dhat=rest[:, n : n + l_] if has_obs else None,
        weights=rest[:, n + l_ :],
        info=info,
    )


def run(
    plant: Any,
    g: Grid,
    x0: Array,
    *,
    C: Array,
    observer: Any = None,
    shape: tuple[int, int] = (0, 0),
    z0: ArrayLike | None = None,
    xhat0: ArrayLike | None = None,
    dhat0: ArrayLike | None = None,
    noise: Array | None = None,
    held: bool = False,
    temperature: bool = False,
    progress: Progress = False,
    info: dict | None = None,
    observer_u: Array | None = None,
) -> SimulationResult:
    """Runs the compiled ``plant`` (and the compiled ``observer`` with ``shape = (n, l)``, its
    estimated states and unknown inputs) on the grid ``g`` from the full state ``x0``; measures
    ``y = C x``, or the bubble points of the trays that ``C`` selects with ``temperature``; the
    observer takes ``observer_u`` as its inputs when given (``u`` with measured disturbances)."""
    starts = (_optional("z0", z0), _optional("xhat0", xhat0), _optional("dhat0", dhat0))
    _check_record(g, x0.size + C.shape[0] + sum(shape))
    rec, timing = _call_core(
        g,
        progress,
        lambda every, callback: _core.simulate(
            plant,
            C,
            observer,
            x0,
            g.u,
            g.d,
            noise,
            g.dt,
            g.n_steps,
            g.every,
            held,
            *starts,
            every,
            callback,
            temperature,
            observer_u,
        ),
    )
    return _result(rec, g, x0.size, C.shape[0], *shape, t=None, info=dict(info or {}, **timing))


def _check_record(g: Grid, width: int) -> None:
    """Refuses a run whose record (``n_records`` rows of at least ``width`` values, plus the inputs
    at the records) would not fit in memory, before the compiled loop allocates it."""
    n_rec = g.n_steps // g.every + 1
    row = width + 1 + g.u.shape[1] + g.d.shape[1]  # + at least one weight, + u and d at the records
    check_fits(
        f"the record of a run of {g.n_steps} steps ({n_rec} samples of about {row} values)",
        8.0 * n_rec * row,
        "record less often (`record_every`) or run a shorter horizon",
    )


def _call_core(g: Grid, progress: Progress, call: Callable[[int, Any], Array]) -> tuple[Array, dict]:
    """``call(every, callback)`` with the progress reporting of the compiled loop, timed."""
    t_start = time.perf_counter()
    with step_progress(progress, g.n_steps) as (every, callback):
        rec = call(every, callback)
    timing = dict(dt=g.dt, n_steps=g.n_steps, record_every=g.every, core_time=time.perf_counter() - t_start)
    return rec, timing
