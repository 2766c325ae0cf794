"""Plant + observer simulation and estimation on recorded data, both run by the compiled core.

:func:`simulate` integrates a plant (the nonlinear column, the reduced descriptor column, a
descriptor system or a polytopic LPV model) together with a PI observer by RK4 on the stacked
state; :func:`estimate` runs a designed observer alone over recorded ``(t, u, y)``. Inputs are
sampled on the step grid before the loop starts and held over each step; no Python runs per
step and the GIL is released.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._util.validate import as_array, integer, positive
from ..column.model import Column
from ..column.reduced import ReducedColumn
from ..errors import ArgumentError, DimensionError
from ..observers.nonlinear import NonlinearObserver
from ..observers.pi import PIObserver
from ..systems.descriptor import DescriptorSystem
from ..systems.polytopic import PolytopicSystem
from . import driver as _run
from .lowering import input_widths, lower_plant
from .result import SimulationResult
from .signals import SignalLike
from .step_size import check_step as _check_dt
from .step_size import rk4_max_step

__all__ = ["simulate", "estimate", "Plant"]

Array = NDArray[np.float64]
Plant = Column | ReducedColumn | DescriptorSystem | PolytopicSystem


def _observer_eigenvalues(obs: PIObserver | NonlinearObserver, x: Any = None, u: Any = None) -> NDArray[Any]:
    """The eigenvalues RK4 must be stable on: the vertex error matrices of an LPV observer; the frozen
    error matrix at the start (the region's centre by default) and the certified radius of a
    nonlinear one."""
    if isinstance(obs, NonlinearObserver):
        ud = obs.region.centre if x is None else (u, obs.region.centre[1])
        xs = obs.column.steady_state(*obs.region.centre) if x is None else x
        eigs = np.linalg.eigvals(obs.error_matrix(xs, ud[0], ud[1]))
        return np.r_[eigs, -obs.guarantees.radius]
    return np.concatenate([np.linalg.eigvals(a) for a in obs.error_matrices()])


def _check_observer_step(dt: float, obs: PIObserver | NonlinearObserver, x: Any = None, u: Any = None) -> None:
    _check_dt(dt, _observer_eigenvalues(obs, x, u), "observer")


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


def _check_start(obs: PIObserver | NonlinearObserver, z0: Any, xhat0: Any, dhat0: Any) -> tuple[Any, Any, Any]:
    """The observer start as arrays of the observer's sizes (``z0`` or ``xhat0``, not both)."""
    if z0 is not None and xhat0 is not None:
        raise ArgumentError("give the observer start as `z0` or as `xhat0`, not both")
    n, l_ = obs.n_states, obs.n_unknown_inputs
    nz = obs.n_observer_states if isinstance(obs, NonlinearObserver) else n
    z, xh, dh = (
        None if z0 is None else as_array("z0", z0, shape=(nz,)),
        None if xhat0 is None else as_array("xhat0", xhat0, shape=(n,)),
        None if dhat0 is None else as_array("dhat0", dhat0, shape=(l_,)),
    )
    if isinstance(obs, NonlinearObserver):
        # its estimate is clipped to [0, 1] and dhat held in its range: a start outside them would be
        # clipped silently, so it is refused
        if xh is not None:
            obs.column._x0(xh, "xhat0")
        lo, hi = obs.d_bounds[:, 0], obs.d_bounds[:, 1]
        if dh is not None and np.any((dh < lo) | (dh > hi)):
            i = int(np.argmax((dh < lo) | (dh > hi)))
            raise ArgumentError(
                f"`dhat0` must lie in the observer's range `d_bounds` ([{lo[i]}, {hi[i]}] for entry {i}), got {dh[i]}"
            )
    return z, xh, dh


def simulate(
    plant: Plant,
    observer: PIObserver | NonlinearObserver | None = None,
    *,
    t_end: float,
    dt: float,
    u: SignalLike,
    d: SignalLike,
    x0: ArrayLike | None = None,
    z0: ArrayLike | None = None,
    xhat0: ArrayLike | None = None,
    dhat0: ArrayLike | None = None,
    record_every: int = 1,
    noise: float | ArrayLike | None = None,
    seed: int | None = None,
    measurement: str = "continuous",
    check_step: bool = True,
    progress: bool | Callable[[int], Any] = False,
) -> SimulationResult:
    """Simulates a plant, and a PI observer on its measurements, in the compiled core.

    Parameters
    ----------
    plant : Column, ReducedColumn, DescriptorSystem or PolytopicSystem
        The nonlinear column, the reduced (DAE) column, or a linear descriptor / polytopic LPV
        model (index 1; its algebraic part is solved exactly at every RK4 stage; a polytopic
        plant needs a scheduler on ``u``).
    observer : PIObserver, optional
        Runs on the plant's measurements ``y = C x`` (``C`` is the observer's for a column, the
        plant's for a linear model) and the known input ``u``.
    t_end, dt : float
        Horizon and fixed RK4 step (min); ``t_end`` must be a whole number of steps.
    u, d : array_like or callable
        Known and unknown inputs: a constant vector, a callable ``f(t)`` (sampled on the step grid
        before the loop), or an array of ``n_steps`` or ``n_steps + 1`` rows; held over each step.
    x0 : array_like, optional
        Plant start (full state). Default: the steady state (column) or the equilibrium of the
        frozen model (linear plant) at the first inputs. For a descriptor plant only its
        differential part counts; the algebraic part is solved.
    z0, xhat0 : array_like, optional
        Observer start as ``z`` or as the estimate ``xhat = z + M y`` (not both). Default: the
        observer's ``start(u(0), y(0))``, the equilibrium consistent with the first measurement
        (:meth:`PIObserver.start`, :meth:`NonlinearObserver.start`); ``z0 = 0`` is the paper's start.
    dhat0 : array_like, optional
        Start of the unknown-input estimate (default: from ``start`` when neither ``z0`` nor
        ``xhat0`` is given, else 0).
    record_every : int
        Record every k-th step (and the start).
    noise : float or array_like, optional
        Standard deviation of white Gaussian measurement noise (one value or one per output, in
        the sensors' unit: mole fraction, or the temperature unit of temperature sensors), drawn
        per step and held over it.
    seed : int, optional
        Seed of the noise; the same seed gives bit-identical results. Recorded in ``info``.
    measurement : {"continuous", "held"}
        ``"continuous"``: the observer sees ``y`` at every RK4 stage (a continuous-time observer);
        ``"held"``: it sees the measurement taken at each step start, held over the step (a
        sampled-data observer; exactly what :func:`estimate` does on recorded data).
    check_step : bool
        Refuse a ``dt`` at which RK4 is unstable for the plant (eigenvalues at the start) or the
        observer (vertex error matrices). The checks during the run stay on either way.
    progress : bool or callable
        ``True``: a tqdm progress bar (when tqdm is installed); a callable is called with the number
        of steps done, about 200 times over the run (raise from it to stop the run). Either way a
        long run can be stopped with Ctrl-C: the loop looks for it every 1 % of the steps.

    Returns
    -------
    SimulationResult

    Raises
    ------
    ArgumentError, DimensionError
        Bad arguments: ``dt <= 0``, wrong lengths of sampled inputs, plant/observer mismatch,
        ``x0`` outside [0, 1] for a column.
    SimulationError
        ``dt`` too large for RK4 (before running); or, during the run (with the time, the step,
        the tray or state and the likely cause): a column's inputs that become infeasible, a
        column tray leaving [0, 1] by more than 1e-3, a linear plant's state or an observer's state
        growing past 1e6 times the run's scale, the nonlinear observer's estimate far outside its
        bounds, or any state non-finite (see the user guide, "What stops a run").
    ModelError
        A descriptor plant of index > 1 or with a non-square E; a column's first inputs infeasible.

    Examples
    --------
    >>> import puio
    >>> sys = puio.examples.paper()
    >>> obs = puio.design_observer(sys, decay=0.3, radius=30.0)
    >>> res = puio.simulate(sys, obs, t_end=20.0, dt=0.01, u=[0.05, 0.0], d=[0.02, 0.0],
    ...                     x0=[0.01, 0, 0.01, 0, 0.01], record_every=100)
    >>> res.xhat.shape, bool(abs(res.error[-1]).max() < 1e-3), bool(abs(res.dhat[-1, 0] - 0.02) < 1e-3)
    ((21, 5), True, True)
    """
    t_start = time.perf_counter()
    if measurement not in ("continuous", "held"):
        raise ArgumentError(f"`measurement` must be 'continuous' or 'held', got {measurement!r}")
    if observer is not None and not isinstance(observer, (PIObserver, NonlinearObserver)):
        raise ArgumentError(
            f"`observer` must be a puio.PIObserver, NonlinearObserver or None, got {type(observer).__name__}"
        )
    g = _run.grid(t_end, dt, u, d, widths=input_widths(plant), record_every=record_every)
    low = lower_plant(plant, observer, g.u[0], g.d[0], x0)
    if check_step:
        _check_dt(g.dt, low.eigenvalues, "plant (eigenvalues at the start)")
    cobs, shape, start = None, (0, 0), (None, None, None)
    p = low.C.shape[0]
    vs, used_seed = _run.noise_samples(noise, p, g.n_steps, seed)
    if observer is not None:
        if observer.n_states != low.x0.size:
            raise DimensionError(f"the observer has {observer.n_states} states, the plant {low.x0.size}")
        if observer.n_inputs != g.u.shape[1]:
            raise DimensionError(f"the observer takes {observer.n_inputs} inputs, `u` has {g.u.shape[1]}")
        if check_step:
            _check_observer_step(g.dt, observer, low.x0, g.u[0])
        if z0 is None and xhat0 is None:
            # default start: the steady state consistent with the first measurement, as the observer
            # sees it (its sensors' outputs of the plant's start, with the noise of the first sample)
            y_true = observer.form.outputs(low.x0) if isinstance(observer, NonlinearObserver) else low.C @ low.x0
            y0 = y_true + (0.0 if vs is None else vs[0])
            xhat0, d_start = observer.start(g.u[0], y0)
            dhat0 = d_start if dhat0 is None else dhat0
        start = _check_start(observer, z0, xhat0, dhat0)
        cobs, shape = observer.compiled(), (observer.n_states, observer.n_unknown_inputs)
    info = dict(
        plant=type(plant).__name__,
        observer=repr(observer) if observer is not None else None,
        measurement=measurement,
        noise=None if noise is None else np.broadcast_to(np.asarray(noise, float), (p,)).tolist(),
        seed=used_seed,
    )
    res = _run.run(
        low.core,
        g,
        low.x0,
        C=low.C,
        observer=cobs,
        shape=shape,
        z0=start[0],
        xhat0=start[1],
        dhat0=start[2],
        noise=vs,
        held=measurement == "held",
        temperature=isinstance(observer, NonlinearObserver) and observer.output == "temperature",
        progress=progress,
        info=info,
    )
    res.info["run_time"] = time.perf_counter() - t_start
    return res


def estimate(
    observer: PIObserver | NonlinearObserver,
    t: ArrayLike,
    u: ArrayLike,
    y: ArrayLike,
    *,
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
        ``missing="hold"``, ``y`` holds the filled data the observer saw).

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
    ts = as_array("t", t, ndim=1)
    if ts.size < 2:
        raise DimensionError(f"`t` must hold at least 2 sample times, got {ts.size}")
    if np.abs(ts).max() > 1e15:
        raise ArgumentError(f"`t` must be times in minutes below 1e15, got {np.abs(ts).max():.3g}")
    dt = _spacing(ts)
    n = ts.size - 1
    ya = as_array("y", y, allow_empty=True, finite=False)  # NaN marks a missing sample
    if ya.shape != (ts.size, observer.n_outputs):
        raise DimensionError(f"`y` must have shape ({ts.size}, {observer.n_outputs}), got {ya.shape}")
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
    if isinstance(observer, NonlinearObserver):
        _check_sensor_range(observer, ya)
    g = _run.grid(n * dt, dt, u, np.zeros(1), widths=(observer.n_inputs, 1), record_every=record_every)
    if substeps is None:
        k = 1
        if check_step:  # as few RK4 steps per sample as make RK4 stable on the observer
            h = rk4_max_step(_observer_eigenvalues(observer))
            k = 1 if dt <= h else int(np.ceil(dt / (0.95 * h)))
    else:
        k = integer("substeps", substeps, minimum=1)
        if check_step:
            _check_observer_step(dt / k, observer)
    if k > 1 and n * k > 100_000_000:
        raise ArgumentError(
            f"the observer needs {k} RK4 steps per sample of `t` (spacing {dt}) to be stable, {n * k} steps in all: "
            "too many; resample the data more finely or design a slower observer (larger noise, smaller process)"
        )
    if z0 is None and xhat0 is None:
        xhat0, d_start = observer.start(g.u[0], ya[0])
        dhat0 = d_start if dhat0 is None else dhat0
    z, xh, dh = _check_start(observer, z0, xhat0, dhat0)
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
    res.info["run_time"] = time.perf_counter() - t_start
    res.info["substeps"] = k
    return res


#: Largest relative deviation of one sample step from the mean step of equally spaced times.
SPACING_RTOL = 1e-6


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
