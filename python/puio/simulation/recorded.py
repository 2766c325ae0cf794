"""Estimation on recorded data: :func:`estimate` runs a designed observer alone over sampled
``(t, u, y)`` (e.g. read from a CSV file or a data historian) in the compiled core.

What the data must be is checked here, each in its own function: the sample times
(``_sample_times``, ``_spacing``: increasing, any spacing), the measurements (``_measurements``:
the shape, gaps held, skipped or refused; ``puio.online.core.check_sensor_range``: in the unit of the observer's
sensors), the inputs (``_inputs``) and the RK4 steps per interval (``_substeps``). Each sample is
held over its interval (a sampled-data observer) by the compiled core that
:class:`puio.OnlineEstimator` runs too (``puio.online.core``), so both give the same numbers.
"""

from __future__ import annotations

import time
import warnings
from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._util.progress import step_progress
from .._util.validate import as_array, integer
from ..errors import ArgumentError, DimensionError, PlausibilityWarning
from ..observers.nonlinear import NonlinearObserver
from ..observers.pi import PIObserver
from ..online import core as _online
from ..online.flags import Flag
from ..online.historian import Samples
from ..online.plausibility import MINUTES_ONLY, check_time_unit
from ..online.uncertainty import error_variances
from .measured import expand_dhat, with_recorded_inputs
from .observer_checks import Observer
from .result import SimulationResult
from .signals import record_every_arg

__all__ = ["estimate"]

Array = NDArray[np.float64]

#: Most RK4 steps a run on recorded data may take when the observer needs several per sample.
MAX_STEPS = 100_000_000


def estimate(
    observer: PIObserver | NonlinearObserver,
    t: ArrayLike | Samples,
    u: ArrayLike | None = None,
    y: ArrayLike | None = None,
    *,
    d: ArrayLike | None = None,
    z0: ArrayLike | None = None,
    xhat0: ArrayLike | None = None,
    dhat0: ArrayLike | None = None,
    record_every: int = 1,
    missing: str | None = None,
    check_step: bool = True,
    substeps: int | None = None,
    noise: ArrayLike | None = None,
    sample_time: float | None = None,
    max_gap: float | None = None,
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
    t : array_like, shape (T,), or Samples
        Sample times (min), strictly increasing, any spacing: the observer integrates over each
        actual interval (a repeated or decreasing time is refused, its index named). Or historian
        data prepared by :func:`puio.online.prepare` (datetimes, units, duplicates, held inputs,
        missing readings, gaps, columns by name), with ``u``, ``y`` and ``d`` inside it; its flags
        are added to the run's.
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
    missing : {"raise", "hold", "skip"}, optional
        What to do with NaN in ``y`` (a gap in the data): ``"raise"`` (the default for arrays;
        ``"skip"`` for :class:`~puio.online.Samples`) refuses the data
        and names the first bad sample; ``"hold"`` holds each measurement's last finite value over
        the gap (as a data historian would; a gap at the very start is still refused); ``"skip"``
        skips the missing sensor's correction over the interval where the observer allows it (a
        nonlinear observer with ``M = 0``: its innovation masked, the model predicts the sensor)
        and holds its last value otherwise (a PI observer, a nonlinear one with ``M != 0``); such
        samples are flagged ``Y_MISSING``. ``inf`` is always refused.
    check_step : bool
        Check that RK4 is stable on the observer (vertex error matrices, or the nonlinear observer's
        frozen error matrix) at its step; with ``substeps`` given, refuse a step at which it is not.
        Also refuse a median sample step implausible for the observer (a time axis in seconds
        given as minutes; :func:`puio.online.plausibility.check_time_unit`).
    substeps : int, optional
        RK4 steps per sample interval, each sample held over them. Default: as few as make RK4
        stable on the observer, interval by interval (1 when the interval is within the observer's
        stable RK4 step, else ``ceil(dt / (0.95 h))``), or 1 with ``check_step=False``.
        ``info["substeps"]`` says the most one interval took, ``info["rk4_steps"]`` the total.
    noise, sample_time : optional
        The measurement noise (standard deviation per sample, one or one per sensor, or a
        covariance) and the sampling period the standard deviations of the estimates assume
        (default: what the design stated, else the median interval of ``t``); see
        :mod:`puio.online.uncertainty`.
    max_gap : float, optional
        An interval longer than this (min) is a gap: the observer corrects with the last reading for
        one sampling period, then predicts through the rest from its model (a nonlinear observer
        with ``M = 0``; other observers hold their last readings), and the sample after it is
        flagged ``GAP``. Default: ``GAP_FACTOR`` (3) times the design's ``sample_time``, or the
        median spacing; ``numpy.inf`` turns it off.
    progress : bool or callable
        As in :func:`simulate`.

    Returns
    -------
    SimulationResult
        With ``x = d = None``; ``xhat``, ``dhat``, ``weights`` and the data ``y``, ``u`` (``y`` as
        the observer saw it: held values with ``missing="hold"``, and for a masked sensor the
        observer's own prediction). ``info["flags"]``: per-sample :class:`puio.online.flags.Flag`
        bits, ``info["flag_counts"]`` how many samples carry each over the whole record;
        ``info["xhat_std"]``, ``info["dhat_std"]``: standard deviations of the estimates
        (None when no measurement noise is stated).
        With measured inputs, ``dhat`` (and ``info["dhat_std"]``) are in the full ``(F, zF)``
        layout, the measured ones equal to ``d`` (standard deviation 0).

    Warns
    -----
    PlausibilityWarning
        Once per run, with the counts, when any sample's estimate is on a bound of its range or
        outside the design region, or its input is outside the region (``info["flags"]``).

    Raises
    ------
    ArgumentError
        Times that are not increasing, times too large to resolve their step, non-finite data.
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
    extra_flags = None
    if isinstance(t, Samples):  # historian data prepared by puio.online.prepare
        if u is not None or y is not None or d is not None:
            raise ArgumentError("`t` is a Samples: pass `u`, `y` and `d` inside it, not beside it")
        s = t
        t, u, y, d, extra_flags = s.t, s.u, s.y, s.d, s.flags
        missing = "skip" if missing is None else missing
    if u is None or y is None:
        raise ArgumentError("`u` and `y` are required (or pass a puio.online.Samples as `t`)")
    missing = "raise" if missing is None else missing
    ts = _sample_times(t)
    steps = _spacing(ts)
    ya = _measurements(observer, y, ts, missing)
    ua = _inputs(observer, u, ts)
    nu = ua.shape[1]
    ua = with_recorded_inputs(observer, ua, d)  # the observer's inputs: u with the measured inputs after it
    _online.check_feasible_inputs(observer, ua, ts)
    if check_step:  # a time axis in the wrong unit (seconds given as minutes) is refused, not integrated
        check_time_unit(observer, float(np.median(steps)), "min", fix=MINUTES_ONLY)
    every = record_every_arg(record_every, ts.size - 1)
    h = _online.step_bound(observer, check_step)
    counts = _substeps(steps, substeps, check_step, h)
    core = _online.compiled_core(
        observer,
        ts[0],
        ua[0],
        ya[0],
        z0=z0,
        xhat0=xhat0,
        dhat0=dhat0,
        h=h,
        substeps=substeps,
    )
    t_core = time.perf_counter()
    first = core.record()[None, :]
    gap = _online.max_gap_arg(max_gap)
    tb, ub, yb, real = _online.bridge_gaps(ts[0], ts[1:], ua[1:], ya[1:], _online.gap_step(observer, steps), gap)
    with step_progress(progress, tb.size) as (p_every, callback):
        rest = core.run(tb, ub, yb, p_every, callback)
    rec = np.vstack([first, rest[real]])
    core_time = time.perf_counter() - t_core
    lay = _online.Layout.of(observer)
    xhat, dhat, weights, y_seen = lay.split(rec)
    flags = lay.flags(ua, ya, xhat, dhat)
    flags[1:][_after_bridge(real)] |= int(Flag.GAP)
    if extra_flags is not None:
        flags = flags | np.asarray(extra_flags, dtype=np.int64)
    warn_once(flags)
    stated = sample_time if sample_time is not None else observer.requested.get("sample_time")
    var = error_variances(observer, noise=noise, sample_time=float(np.median(steps)) if stated is None else stated)
    xstd, dstd = _online.stds(var, weights)
    idx = np.arange(0, ts.size, every)
    info: dict[str, Any] = dict(
        plant="data",
        observer=repr(observer),
        dt=float(steps[0]),
        n_steps=int(steps.size),
        record_every=every,
        core_time=core_time,
        substeps=int(counts.max()),
        rk4_steps=int(counts.sum()),
        flags=flags[idx],
        flag_counts={f.name: int(np.count_nonzero(flags & int(f))) for f in Flag if flags.size and f.name},
        xhat_std=None if xstd is None else xstd[idx],
        dhat_std=None if dstd is None else expand_dhat(observer, dstd[idx], np.zeros((idx.size, ua.shape[1] - nu))),
    )
    res = SimulationResult(
        t=ts[idx],
        x=None,
        y=y_seen[idx],
        u=ua[idx, :nu],
        d=None,
        xhat=xhat[idx],
        dhat=expand_dhat(observer, dhat[idx], ua[idx, nu:]),
        weights=weights[idx],
        info=info,
    )
    res.info["run_time"] = time.perf_counter() - t_start
    return res


#: The flags that make a run on recorded data warn (once per run).
IMPLAUSIBLE = Flag.DHAT_AT_BOUND | Flag.OUTSIDE_REGION | Flag.INPUT_OUTSIDE_REGION


def warn_once(flags: NDArray[np.int64]) -> None:
    """One :class:`~puio.errors.PlausibilityWarning` for the run when any sample is implausible,
    with the count of each flag (the samples themselves are in ``info["flags"]``)."""
    if not np.any(flags & int(IMPLAUSIBLE)):
        return
    counts = {f.name: int(np.count_nonzero(flags & int(f))) for f in Flag if f & IMPLAUSIBLE}
    said = ", ".join(f"{name} on {n} of {flags.size} samples" for name, n in counts.items() if n)
    warnings.warn(
        f"implausible estimates: {said}; see info['flags'] (an estimate pinned at a bound of its range or outside "
        "the design region is not to be trusted: check the sensors, their order and unit, and the region)",
        PlausibilityWarning,
        stacklevel=3,
    )


def _after_bridge(real: NDArray[np.bool_]) -> NDArray[np.bool_]:
    """Which given samples follow a gap (a bridging sample just before them)."""
    after = np.zeros(int(real.sum()), dtype=bool)
    idx = np.flatnonzero(~real)  # a bridge at position i precedes the given sample at i + 1
    after[idx - np.arange(idx.size)] = True
    return after


def _inputs(obs: Observer, u: Any, ts: Array) -> Array:
    """``u`` as one row per sample time: a constant, one row per sample (or per interval: the last
    row held), or a callable ``u(t)`` evaluated at the sample times."""
    k = obs.n_inputs
    if callable(u):
        rows = [as_array("u(t)", u(float(tk))) for tk in ts]
        ua = np.vstack([np.reshape(r, (1, -1)) for r in rows])
    else:
        ua = as_array("u", u)
        if ua.ndim == 1 and ua.size == k:
            ua = np.broadcast_to(ua, (ts.size, k))
        elif ua.ndim == 2 and ua.shape == (1, k):
            ua = np.broadcast_to(ua, (ts.size, k))
        elif ua.ndim == 2 and ua.shape == (ts.size - 1, k):
            ua = np.vstack([ua, ua[-1:]])
    if ua.shape != (ts.size, k):
        raise DimensionError(f"`u` must be {k} values or one row of {k} per sample time ({ts.size}), got {ua.shape}")
    if not np.all(np.isfinite(ua)):
        i = int(np.argwhere(~np.isfinite(ua))[0][0])
        raise ArgumentError(f"`u` must be finite; sample {i} (t = {ts[i]}) is not")
    return np.ascontiguousarray(ua, dtype=np.float64)


# --- the sample times ----------------------------------------------------------------------------
def _sample_times(t: ArrayLike) -> Array:
    """``t`` as at least two finite sample times (min) below 1e15 in magnitude."""
    ts = as_array("t", t, ndim=1)
    if ts.size < 2:
        raise DimensionError(f"`t` must hold at least 2 sample times, got {ts.size}")
    if np.abs(ts).max() > 1e15:
        raise ArgumentError(f"`t` must be times in minutes below 1e15, got {np.abs(ts).max():.3g}")
    return ts


def _spacing(ts: Array) -> Array:
    """The sample intervals of the increasing times ``ts`` (any spacing). Every interval must be
    positive; the first that is not (a repeated or decreasing time) is named. Times so large that
    their rounding is not small against the mean interval are refused first."""
    steps = np.diff(ts)
    rounding = 2 * np.finfo(float).eps * float(np.abs(ts).max())
    mean = (ts[-1] - ts[0]) / (ts.size - 1)
    if mean > 0 and rounding > 1e-3 * mean:
        raise ArgumentError(
            f"`t`: times up to {np.abs(ts).max():.6g} cannot resolve their step {mean:.6g} (float rounding "
            f"{rounding:.3g}); subtract the start time, e.g. t - t[0]"
        )
    if not np.all(steps > 0):
        i = int(np.argmax(~(steps > 0)))
        what = "repeated" if steps[i] == 0 else "decreasing"
        raise ArgumentError(
            f"`t` must be increasing; the time t[{i + 1}] = {float(ts[i + 1])!r} is {what} after t[{i}] = "
            f"{float(ts[i])!r} (step {float(steps[i])!r})"
        )
    return steps


# --- the measurements ----------------------------------------------------------------------------
def _measurements(obs: Observer, y: ArrayLike, ts: Array, missing: str) -> Array:
    """``y`` as one finite row per sample time for the observer's outputs: NaN (a gap) refused or,
    with ``missing="hold"``, filled by :func:`_hold_gaps`; ``inf`` always refused; the values in
    the range of the sensors of a nonlinear observer (``puio.online.core.check_sensor_range``)."""
    ya = as_array("y", y, allow_empty=True, finite=False)  # NaN marks a missing sample
    if ya.shape != (ts.size, obs.n_outputs):
        raise DimensionError(f"`y` must have shape ({ts.size}, {obs.n_outputs}), got {ya.shape}")
    if missing not in ("raise", "hold", "skip"):
        raise ArgumentError(f"`missing` must be 'raise', 'hold' or 'skip', got {missing!r}")
    if np.any(np.isinf(ya)):
        i = int(np.argwhere(np.isinf(ya))[0][0])
        raise ArgumentError(f"`y` must be finite; sample {i} (t = {ts[i]}) is infinite")
    if missing == "hold":
        ya = _hold_gaps(ya, ts)
    if missing == "skip":
        if isinstance(obs, NonlinearObserver):
            _online.check_sensor_range(obs, ya)  # NaN compares False: a missing sensor is never out of range
        return np.ascontiguousarray(ya)
    if not np.all(np.isfinite(ya)):
        i = int(np.argwhere(~np.isfinite(ya))[0][0])
        raise ArgumentError(
            f"`y` must be finite; sample {i} (t = {ts[i]}) is not "
            "(pass missing='hold' to hold the last measurement, or 'skip')"
        )
    if isinstance(obs, NonlinearObserver):
        _online.check_sensor_range(obs, ya)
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


# --- the RK4 steps per sample --------------------------------------------------------------------
def _substeps(steps: Array, substeps: int | None, check_step: bool, h: float) -> Array:
    """RK4 steps per sample interval (``steps``): ``substeps`` each (their step checked with
    ``check_step``), else as few as make RK4 stable on the observer (stable step ``h``): one when
    the interval is within ``h``, else ``ceil(dt / (0.95 h))``. The compiled core counts them the
    same way; the total is checked here, before the run."""
    if substeps is None:
        counts = np.where(steps <= h, 1.0, np.ceil(steps / (0.95 * h)) if np.isfinite(h) else 1.0)
    else:
        k = integer("substeps", substeps, minimum=1)
        if check_step:
            _online.check_substeps(steps, k, h)
        counts = np.full(steps.size, float(k))
    total = float(counts.sum())
    if total > MAX_STEPS:
        i = int(np.argmax(counts))
        raise ArgumentError(
            f"the observer needs {total:.0f} RK4 steps over the samples of `t` ({counts[i]:.0f} over the interval "
            f"after t[{i}], {float(steps[i])!r} long) to be stable: too many; check the unit of `t` (minutes), "
            "resample the data more finely or design a slower observer (larger noise, smaller process)"
        )
    return counts.astype(np.int64)
