"""Estimation on recorded data: :func:`estimate` runs a designed observer alone over sampled
``(t, u, y)`` (e.g. read from a CSV file or a data historian) in the compiled core.

What the data must be is checked here, each in its own function: the sample times
(``_sample_times``, ``_spacing``: increasing and equally spaced), the measurements
(``_measurements``: the shape, gaps held or refused; ``_check_sensor_range``: in the unit
of the observer's sensors) and the RK4 steps per sample (``_substeps``, ``_refine``).
Each sample is held over its interval (a sampled-data observer).
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._util.validate import as_array, integer, positive
from ..errors import ArgumentError, DimensionError
from ..observers.nonlinear import NonlinearObserver
from ..observers.pi import PIObserver
from . import driver as _run
from .measured import full_dhat, recorded_inputs
from .observer_checks import Observer, check_observer_step, check_start, observer_eigenvalues
from .result import SimulationResult
from .step_size import rk4_max_step

__all__ = ["estimate", "SPACING_RTOL"]

Array = NDArray[np.float64]

#: Largest relative deviation of one sample step from the mean step of equally spaced times.
SPACING_RTOL = 1e-6

#: Most RK4 steps a run on recorded data may take when the observer needs several per sample.
MAX_STEPS = 100_000_000


def estimate(
    observer: PIObserver | NonlinearObserver,
    t: ArrayLike,
    u: ArrayLike,
    y: ArrayLike,
    *,
    d: ArrayLike | None = None,
    z0: ArrayLike | None = None,
    xhat0: ArrayLike | None = None,
    dhat0: ArrayLike | None = None,
    record_every: int = 1,
    missing: str = "raise",
    check_step: bool = True,
    substeps: int | None = None,
    progress: bool | Callable[[int], Any] = False,
) -> SimulationResult:
    """Runs a designed observer alone over recorded data (e.g. loaded from a CSV file).

    The measurement ``y[k]`` taken at ``t[k]`` is held over ``[t[k], t[k+1])`` (a sampled-data
    observer), and so is ``u[k]``. On data recorded by :func:`simulate` with
    ``measurement="held"`` and ``record_every=1`` this gives the same ``xhat`` and ``dhat``.

    Parameters
    ----------
    observer : PIObserver
        A designed observer (:func:`design_observer`).
    t : array_like, shape (T,)
        Equally spaced sample times (min), increasing: every step within 1e-6 of the mean step
        (relative to the step, so an offset such as 1e14 cannot hide a zero-length step).
    u : array_like, shape (T, k) or (k,)
        Known inputs at the sample times (or a constant).
    y : array_like, shape (T, p)
        Measurements at the sample times; must be finite.
    d : array_like, shape (T, m) or (m,), optional
        The recorded measured inputs of a nonlinear observer designed with some of ``(F, zF)``
        measured (its ``measured_inputs``, ``m`` of them, e.g. the feed flow of a flowmeter),
        held as ``u`` is; required for such an observer, refused for any other.
    z0, xhat0, dhat0 : array_like, optional
        Observer start (as in :func:`simulate`); default the observer's ``start(u[0], y[0])``.
    record_every : int
        Keep every k-th estimate.
    missing : {"raise", "hold"}
        What to do with NaN in ``y`` (a gap in the data): ``"raise"`` (default) refuses the data
        and names the first bad sample; ``"hold"`` holds each measurement's last finite value over
        the gap (as a data historian would; a gap at the very start is still refused). ``inf`` is
        always refused.
    check_step : bool
        Check that RK4 is stable on the observer (vertex error matrices, or the nonlinear observer's
        frozen error matrix) at its step; with ``substeps`` given, refuse a step at which it is not.
    substeps : int, optional
        RK4 steps per sample interval, each sample held over them. Default: as few as make RK4
        stable on the observer (1 when the spacing allows it; a fast observer on data sampled every
        minute takes several), or 1 with ``check_step=False``. ``info["substeps"]`` says how many.
    progress : bool or callable
        As in :func:`simulate`.

    Returns
    -------
    SimulationResult
        With ``x = d = None``; ``xhat``, ``dhat``, ``weights`` and the data ``y``, ``u`` (with
        ``missing="hold"``, ``y`` holds the filled data the observer saw). With measured inputs,
        ``dhat`` is in the full ``(F, zF)`` layout, the measured ones equal to ``d``.

    Raises
    ------
    ArgumentError
        Times that are not increasing and equally spaced (within 1e-6 of the mean step), times too
        large to resolve their step, non-finite data.
    SimulationError
        ``dt`` too large for RK4 on the observer (before running), or an observer state that
        diverges during the run (as in :func:`simulate`).

    Examples
    --------
    >>> import numpy as np, puio
    >>> obs = puio.design_observer(puio.examples.paper(), decay=0.3, radius=30.0)
    >>> t = np.arange(0, 10.01, 0.01)
    >>> est = puio.estimate(obs, t, u=[0.0, 0.0], y=np.zeros((t.size, 2)))
    >>> est.xhat.shape, bool(np.abs(est.xhat[-1]).max() < 1e-12)
    ((1001, 5), True)
    """
    t_start = time.perf_counter()
    if not isinstance(observer, (PIObserver, NonlinearObserver)):
        raise ArgumentError(f"`observer` must be a puio.PIObserver or NonlinearObserver, got {type(observer).__name__}")
    ts = _sample_times(t)
    dt = _spacing(ts)
    n = ts.size - 1
    ya = _measurements(observer, y, ts, missing)
    dm = recorded_inputs(observer, d, ts.size)
    nu = observer.n_inputs
    if dm is not None:  # the observer's inputs: u with the measured inputs after it
        ua = _run.grid(n * dt, dt, u, np.zeros(1), widths=(nu, 1), record_every=1).u
        rows = max(ua.shape[0], dm.shape[0])
        u = np.hstack([np.broadcast_to(ua, (rows, nu)), np.broadcast_to(dm, (rows, dm.shape[1]))])
    g = _run.grid(
        n * dt, dt, u, np.zeros(1), widths=(u.shape[1] if dm is not None else nu, 1), record_every=record_every
    )  # type: ignore[union-attr]
    k = _substeps(observer, dt, n, substeps, check_step)
    if z0 is None and xhat0 is None:
        start = observer.start(g.u[0], ya[0]) if dm is None else observer.start(g.u[0, :nu], ya[0], d0=g.u[0, nu:])  # type: ignore[union-attr]
        xhat0, d_start = start
        dhat0 = d_start if dhat0 is None else dhat0
    z, xh, dh = check_start(observer, z0, xhat0, dhat0)
    g, t_run, y_run = _refine(g, ts, ya, k)
    res = _run.run_recorded(
        observer.compiled(),
        g,
        t_run,
        y_run,
        shape=(observer.n_states, observer.n_unknown_inputs),
        z0=z,
        xhat0=xh,
        dhat0=dh,
        progress=progress,
        info=dict(plant="data", observer=repr(observer)),
    )
    if dm is not None:
        res = dataclasses.replace(full_dhat(observer, res, res.u[:, nu:]), u=res.u[:, :nu])
    res.info["run_time"] = time.perf_counter() - t_start
    res.info["substeps"] = k
    return res


# --- the sample times ----------------------------------------------------------------------------
def _sample_times(t: ArrayLike) -> Array:
    """``t`` as at least two finite sample times (min) below 1e15 in magnitude."""
    ts = as_array("t", t, ndim=1)
    if ts.size < 2:
        raise DimensionError(f"`t` must hold at least 2 sample times, got {ts.size}")
    if np.abs(ts).max() > 1e15:
        raise ArgumentError(f"`t` must be times in minutes below 1e15, got {np.abs(ts).max():.3g}")
    return ts


def _spacing(ts: Array) -> float:
    """The step of the equally spaced, increasing times ``ts``. Every step must be positive and
    equal to the mean step within :data:`SPACING_RTOL` of it (plus the rounding of the times
    themselves): a tolerance relative to the step, not to ``|t|``, so times offset by 1e14 cannot
    hide zero-length steps. Times so large that their rounding is not small against the step
    are refused."""
    steps = np.diff(ts)
    mean = (ts[-1] - ts[0]) / steps.size
    rounding = 2 * np.finfo(float).eps * float(np.abs(ts).max())
    if mean > 0 and rounding > 1e-3 * mean:
        raise ArgumentError(
            f"`t`: times up to {np.abs(ts).max():.6g} cannot resolve their step {mean:.6g} (float rounding "
            f"{rounding:.3g}); subtract the start time, e.g. t - t[0]"
        )
    if not np.all(steps > 0):
        i = int(np.argmax(~(steps > 0)))
        raise ArgumentError(
            f"`t` must be increasing; the step from t[{i}] = {float(ts[i])!r} to t[{i + 1}] = {float(ts[i + 1])!r} "
            f"is {float(steps[i])!r}"
        )
    dt = positive("t (its spacing)", mean)
    bad = np.abs(steps - dt) > SPACING_RTOL * dt + rounding
    if bad.any():
        i = int(np.argmax(bad))
        raise ArgumentError(
            f"`t` must be equally spaced; the step from t[{i}] to t[{i + 1}] is {float(steps[i])!r}, not {dt!r} "
            f"(within {SPACING_RTOL:g} of it)"
        )
    return float(steps[0])  # the first step (as recorded by simulate), within the tolerance of the mean


# --- the measurements ----------------------------------------------------------------------------
def _measurements(obs: Observer, y: ArrayLike, ts: Array, missing: str) -> Array:
    """``y`` as one finite row per sample time for the observer's outputs: NaN (a gap) refused or,
    with ``missing="hold"``, filled by :func:`_hold_gaps`; ``inf`` always refused; the values in
    the range of the sensors of a nonlinear observer (:func:`_check_sensor_range`)."""
    ya = as_array("y", y, allow_empty=True, finite=False)  # NaN marks a missing sample
    if ya.shape != (ts.size, obs.n_outputs):
        raise DimensionError(f"`y` must have shape ({ts.size}, {obs.n_outputs}), got {ya.shape}")
    if missing not in ("raise", "hold"):
        raise ArgumentError(f"`missing` must be 'raise' or 'hold', got {missing!r}")
    if np.any(np.isinf(ya)):
        i = int(np.argwhere(np.isinf(ya))[0][0])
        raise ArgumentError(f"`y` must be finite; sample {i} (t = {ts[i]}) is infinite")
    if missing == "hold":
        ya = _hold_gaps(ya, ts)
    if not np.all(np.isfinite(ya)):
        i = int(np.argwhere(~np.isfinite(ya))[0][0])
        raise ArgumentError(
            f"`y` must be finite; sample {i} (t = {ts[i]}) is not (pass missing='hold' to hold the last measurement)"
        )
    if isinstance(obs, NonlinearObserver):
        _check_sensor_range(obs, ya)
    return ya


def _hold_gaps(y: Array, t: Array) -> Array:
    """``y`` with each NaN replaced by the last finite value of its column (leading NaN refused)."""
    y = y.copy()
    for j in range(y.shape[1]):
        col = y[:, j]
        bad = np.isnan(col)
        if not bad.any():
            continue
        if bad[0]:
            raise ArgumentError(
                f"`y[:, {j}]` starts with a gap (NaN at t = {t[0]}): there is no measurement to hold; trim the data"
            )
        idx = np.where(~bad, np.arange(col.size), 0)
        np.maximum.accumulate(idx, out=idx)
        y[:, j] = col[idx]
    return y


def _check_sensor_range(obs: NonlinearObserver, y: Array) -> None:
    """Recorded measurements must be what the observer's sensors can read: mole fractions near
    [0, 1], or temperatures near the bubble points of the column's VLE (a wrong unit is refused)."""
    if obs.output == "temperature":
        t_light, t_heavy = (float(v) for v in obs.column.vle.bubble_point([1.0, 0.0]))  # type: ignore[union-attr]
        lo, hi = min(t_light, t_heavy), max(t_light, t_heavy)
        span = hi - lo
        lo, hi, what = lo - 0.5 * span, hi + 0.5 * span, f"temperatures of this VLE ({lo:.4g} to {hi:.4g}"
    else:
        lo, hi, what = -0.5, 1.5, "mole fractions (0 to 1"
    bad = (y < lo) | (y > hi)
    if np.any(bad):
        i, j = (int(v) for v in np.argwhere(bad)[0])
        unit = " in the unit of its Antoine constants, degC for puio.ethanol_water(); kelvin reads 273.15 higher"
        raise ArgumentError(
            f"`y[{i}, {j}]` = {y[i, j]:.6g} is not one of the observer's {what}"
            + (unit if obs.output == "temperature" else "")
            + "): check the unit and the sensor order"
        )


# --- the RK4 steps per sample --------------------------------------------------------------------
def _substeps(obs: Observer, dt: float, n: int, substeps: int | None, check_step: bool) -> int:
    """RK4 steps per sample interval ``dt`` (of ``n``): ``substeps`` (its step checked with
    ``check_step``), else as few as make RK4 stable on the observer (1 without ``check_step``)."""
    if substeps is None:
        k = 1
        if check_step:  # as few RK4 steps per sample as make RK4 stable on the observer
            h = rk4_max_step(observer_eigenvalues(obs))
            k = 1 if dt <= h else int(np.ceil(dt / (0.95 * h)))
    else:
        k = integer("substeps", substeps, minimum=1)
        if check_step:
            check_observer_step(dt / k, obs)
    if k > 1 and n * k > MAX_STEPS:
        raise ArgumentError(
            f"the observer needs {k} RK4 steps per sample of `t` (spacing {dt}) to be stable, {n * k} steps in all: "
            "too many; resample the data more finely or design a slower observer (larger noise, smaller process)"
        )
    return k


def _refine(g: _run.Grid, t: Array, y: Array, k: int) -> tuple[_run.Grid, Array, Array]:
    """The grid, times and data of ``k`` RK4 steps per sample interval, each sample held over its
    ``k`` steps (the sample times themselves are kept exactly)."""
    if k == 1:
        return g, t, y

    def held(a: Array) -> Array:
        if a.shape[0] == 1:
            return a
        rows = np.repeat(a[: g.n_steps], k, axis=0)
        return np.vstack([rows, a[g.n_steps :]]) if a.shape[0] > g.n_steps else rows

    n = g.n_steps * k
    fine = t[0] + np.arange(n + 1) * (g.dt / k)
    fine[::k] = t
    inner = _run.Grid(dt=g.dt / k, n_steps=n, every=g.every * k, u=held(g.u), d=g.d)
    return inner, fine, held(y)


#: The range check of recorded sensor readings, public for the historian's preparation of data.
check_sensor_range = _check_sensor_range
