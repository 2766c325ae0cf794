"""Simulation: :func:`simulate` integrates a plant (the nonlinear column, the reduced descriptor
column, a descriptor system or a polytopic LPV model), and a PI observer on its measurements, by
RK4 on the stacked state in the compiled core. Inputs are sampled on the step grid before the loop
starts and held over each step; no Python runs per step and the GIL is released.

Running an observer on recorded data instead is :func:`puio.estimate` (:mod:`.recorded`).
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from ..column.model import Column
from ..column.reduced import ReducedColumn
from ..errors import ArgumentError, DimensionError
from ..observers.nonlinear import NonlinearObserver
from ..observers.pi import PIObserver
from ..online import core as _online
from ..online.flags import Flag
from ..systems.descriptor import DescriptorSystem
from ..systems.polytopic import PolytopicSystem
from . import driver as _run
from .faults import Fault, applied_inputs, check_faults, sensor_offsets
from .lowering import input_widths, lower_plant
from .measured import full_dhat, input_noise_std, observer_inputs
from .observer_checks import check_observer_step, check_start
from .recorded import warn_once
from .result import SimulationResult
from .signals import SignalLike
from .step_size import check_step as _check_dt

__all__ = ["simulate", "Plant"]

Plant = Column | ReducedColumn | DescriptorSystem | PolytopicSystem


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
    input_noise: float | dict[str, float] | None = None,
    seed: int | None = None,
    measurement: str = "continuous",
    check_step: bool = True,
    progress: bool | Callable[[int], Any] = False,
    faults: Sequence[Fault] | None = None,
) -> SimulationResult:
    """Simulates a plant, and a PI observer on its measurements, in the compiled core.

    Parameters
    ----------
    plant : Column, ReducedColumn, DescriptorSystem or PolytopicSystem
        The nonlinear column, the reduced (DAE) column, or a linear descriptor / polytopic LPV
        model (index 1; its algebraic part is solved exactly at every RK4 stage; a polytopic
        plant needs a scheduler on ``u``).
    observer : PIObserver or NonlinearObserver, optional
        Runs on the plant's measurements ``y = C x`` (``C`` is the observer's for a column, the
        plant's for a linear model) and the known input ``u``. A nonlinear observer designed with
        some of ``(F, zF)`` measured (``unknown_inputs=("zF",)``) is given those columns of the
        plant's ``d`` as well (with ``input_noise``).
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
        ``xhat0`` is given, else 0 for a PI observer and the middle of the region's ``d`` for a
        nonlinear one, always inside its ``d_bounds``): the observer's unknown inputs only (``zF``
        alone for an observer given ``F``).
    record_every : int
        Record every k-th step (and the start).
    noise : float or array_like, optional
        Standard deviation of white Gaussian measurement noise (one value or one per output, in
        the sensors' unit: mole fraction, or the temperature unit of temperature sensors), drawn
        per step and held over it.
    input_noise : float or dict, optional
        Standard deviation of the noise on the measured inputs the observer is given (its
        :attr:`~NonlinearObserver.measured_inputs`, e.g. ``{"F": 0.002}`` kmol/min for a flowmeter;
        one value for all), drawn per step and held over it, from its own stream of ``seed``. The
        plant runs on the true ``d``.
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
    faults : sequence of SensorFault or ActuatorFault, optional
        Faults injected into the run (:mod:`puio.simulation.faults`): a sensor's bias, drift or
        stuck reading is added to the measurements the observer sees (and ``y`` records); an
        actuator fault makes the plant run on ``(1 + size)`` times the commanded input while the
        observer (and ``u``) keep the commanded one. Applied on the step grid before the loop;
        ``info["faults"]`` lists them. A stuck sensor runs the plant twice (once alone, for its
        true readings).

    Returns
    -------
    SimulationResult
        With a nonlinear observer given measured inputs, ``dhat`` is in the full ``(F, zF)``
        layout: the unknown ones as estimated, the measured ones as the observer was given them
        (noise included). A nonlinear observer's ``dhat`` is recorded within its range
        ``d_bounds``, and ``info["flags"]`` holds the per-sample flags :func:`estimate` sets
        (:class:`puio.online.flags.Flag`: ``DHAT_AT_BOUND``, ``OUTSIDE_REGION``, ...), with
        ``info["flag_counts"]``.

    Warns
    -----
    PlausibilityWarning
        Once per run, as :func:`estimate` does, when a nonlinear observer's estimate sits on a
        bound of its range or outside its design region, or its input is outside the region.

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
    sensor_faults, actuator_faults = check_faults(faults, p, g.u.shape[1])
    commanded = g
    if actuator_faults:
        steps_t = np.arange(g.n_steps + 1, dtype=np.float64) * g.dt
        g = dataclasses.replace(g, u=applied_inputs(actuator_faults, g.u, steps_t))
    if sensor_faults:
        vs = _with_sensor_faults(sensor_faults, vs, g, low, p, observer)
    in_std = input_noise_std(observer, input_noise)
    obs_u, in_seed = observer_inputs(
        observer, commanded.u, g.d, g.n_steps, in_std, used_seed if used_seed is not None else seed
    )
    if obs_u is None and actuator_faults and observer is not None:
        obs_u = commanded.u  # the observer is given the commanded input, the plant the applied one
    used_seed = used_seed if used_seed is not None else (in_seed if in_std is not None else None)
    if observer is not None:
        if observer.n_states != low.x0.size:
            raise DimensionError(f"the observer has {observer.n_states} states, the plant {low.x0.size}")
        if observer.n_inputs != g.u.shape[1]:
            raise DimensionError(f"the observer takes {observer.n_inputs} inputs, `u` has {g.u.shape[1]}")
        if check_step:
            check_observer_step(g.dt, observer, low.x0, g.u[0])
        if z0 is None and xhat0 is None:
            # default start: the steady state consistent with the first measurement, as the observer
            # sees it (its sensors' outputs of the plant's start, with the noise of the first sample)
            y_true = observer.form.outputs(low.x0) if isinstance(observer, NonlinearObserver) else low.C @ low.x0
            y0 = y_true + (0.0 if vs is None else vs[0])
            if obs_u is None:
                xhat0, d_start = observer.start(g.u[0], y0)
            else:  # the measured inputs at the start, as the observer is given them
                assert isinstance(observer, NonlinearObserver)
                xhat0, d_start = observer.start(g.u[0], y0, d0=obs_u[0, g.u.shape[1] :])
            dhat0 = d_start if dhat0 is None else dhat0
        start = check_start(observer, z0, xhat0, dhat0)
        cobs, shape = observer.compiled(), (observer.n_states, observer.n_unknown_inputs)
    info = dict(
        plant=type(plant).__name__,
        observer=repr(observer) if observer is not None else None,
        measurement=measurement,
        noise=None if noise is None else np.broadcast_to(np.asarray(noise, float), (p,)).tolist(),
        input_noise=None if in_std is None else dict(zip(observer.measured_inputs, in_std.tolist(), strict=True)),  # type: ignore[union-attr]
        seed=used_seed,
    )
    if sensor_faults or actuator_faults:
        info["faults"] = [f.as_dict() for f in sensor_faults] + [f.as_dict() for f in actuator_faults]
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
        observer_u=obs_u,
    )
    if actuator_faults:  # the record keeps the commanded input (what a historian records)
        res = dataclasses.replace(res, u=commanded.at_records(commanded.u, res.n_samples))
    if isinstance(observer, NonlinearObserver):
        res = _flagged(observer, res, g.at_records(g.u if obs_u is None else obs_u, res.n_samples))
    if obs_u is not None:
        res = full_dhat(observer, res, g.at_records(obs_u, res.n_samples)[:, g.u.shape[1] :])
    res.info["run_time"] = time.perf_counter() - t_start
    return res


def _flagged(observer: NonlinearObserver, res: SimulationResult, u_obs: Any) -> SimulationResult:
    """``res`` with ``dhat`` as the observer uses it (within its range), the per-sample flags of
    :func:`puio.estimate` in ``info["flags"]`` (and their counts) and, as there, one
    :class:`~puio.errors.PlausibilityWarning` for the run when any is implausible."""
    lay = _online.Layout.of(observer)
    assert res.xhat is not None and res.dhat is not None
    dhat = np.clip(res.dhat, lay.d_lo, lay.d_hi)
    flags = lay.flags(u_obs, res.y, res.xhat, dhat)
    res.info["flags"] = flags
    res.info["flag_counts"] = {f.name: int(np.count_nonzero(flags & int(f))) for f in Flag if f.name}
    warn_once(flags)
    return dataclasses.replace(res, dhat=dhat)


def _with_sensor_faults(faults: Sequence[Any], vs: Any, g: Any, low: Any, p: int, observer: Any) -> Any:
    """The noise of each step with the sensor faults added (``vs`` None: no noise). A stuck sensor
    needs the true readings at the step starts: a first run of the plant alone gives them."""
    steps_t = np.arange(g.n_steps + 1, dtype=np.float64) * g.dt
    noise = np.zeros((g.n_steps + 1, p)) if vs is None else vs
    seen = None
    if any(f.kind == "stuck" for f in faults):
        temperature = isinstance(observer, NonlinearObserver) and observer.output == "temperature"
        alone = _run.run(low.core, dataclasses.replace(g, every=1), low.x0, C=low.C, temperature=temperature)
        seen = alone.y[: g.n_steps + 1] + noise
    return noise + sensor_offsets(faults, steps_t, p, seen)
