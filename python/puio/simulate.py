"""Plant + observer simulation and estimation on recorded data, both run by the compiled core.

:func:`simulate` integrates a plant (the nonlinear column, the reduced descriptor column, a
descriptor system or a polytopic LPV model) together with a PI observer by RK4 on the stacked
state; :func:`estimate` runs a designed observer alone over recorded ``(t, u, y)``. Inputs are
sampled on the step grid before the loop starts and held over each step; no Python runs per
step and the GIL is released.
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Callable, Iterator
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import _core
from ._signals import SignalLike, record_every_arg, sample, step_grid
from ._validate import as_array, integer, positive
from .column import Column
from .descriptor import DescriptorSystem, numerical_rank
from .errors import ArgumentError, DimensionError, ModelError, SimulationError
from .observer import PIObserver
from .polytopic import MultilinearScheduler, PolytopicSystem
from .reduction import ReducedColumn
from .result import SimulationResult

__all__ = ["SimulationResult", "simulate", "estimate", "rk4_max_step", "Plant"]

Array = NDArray[np.float64]
Plant = Column | ReducedColumn | DescriptorSystem | PolytopicSystem


def _rk4_amplification(z: NDArray[np.complex128]) -> Array:
    return np.abs(1 + z + z**2 / 2 + z**3 / 6 + z**4 / 24)


def rk4_max_step(eigenvalues: ArrayLike) -> float:
    """The largest step for which classical RK4 is stable on every eigenvalue with ``Re < 0``.

    Modes with ``Re >= 0`` are not decaying and set no limit. Returns ``inf`` if none limits.

    Parameters
    ----------
    eigenvalues : array_like of complex
        The eigenvalues of the linear (or linearised) system.

    Examples
    --------
    >>> round(rk4_max_step([-1.0]), 4)  # the real-axis limit of RK4
    2.7853
    """
    lam = np.unique(np.asarray(eigenvalues, dtype=complex).ravel())
    lam = lam[lam.real < 0]
    if lam.size == 0:
        return float("inf")
    # Along the ray h -> h * lam the stable set of RK4 is an interval [0, h*]; bisect for h*
    # (vectorised over the eigenvalues). Rays that stay stable up to 3 / |lam| (close to the
    # imaginary axis, where RK4 reaches about 2.83 / |lam|) are cut there: a conservative limit.
    lo, hi = np.zeros(lam.size), 3.0 / np.abs(lam)
    stable_far = _rk4_amplification(lam * hi) <= 1.0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        ok = _rk4_amplification(lam * mid) <= 1.0
        lo, hi = np.where(ok, mid, lo), np.where(ok, hi, mid)
    lo = np.where(stable_far, 3.0 / np.abs(lam), lo)
    return float(lo.min())


def _check_step(dt: float, eigenvalues: NDArray[Any], what: str) -> None:
    h = rk4_max_step(eigenvalues)
    if dt > h:
        fastest = eigenvalues[np.argmax(np.abs(eigenvalues))] if eigenvalues.size else 0
        raise SimulationError(
            f"`dt` = {dt} is too large: RK4 is unstable on the {what} (fastest eigenvalue {fastest:.4g}); "
            f"use dt <= {h:.4g}, or check_step=False to run anyway"
        )


def _scheduler(s: MultilinearScheduler | None, J: int, what: str) -> Any:
    if s is None:
        if J != 1:
            raise ArgumentError(f"the {what} has {J} vertices but no scheduler: give it a MultilinearScheduler")
        return _core.Scheduler.single()
    if s.n_vertices != J:
        raise DimensionError(f"the {what}'s scheduler has {s.n_vertices} vertices, the {what} {J}")
    return _core.Scheduler([a.tolist() for a in s.axes], s.vertex_of_grid.tolist(), s.signals, s.offset.tolist())


def _compiled_observer(obs: PIObserver) -> Any:
    uk = obs.k @ obs.U.T
    return _core.Observer(
        obs.N, obs.G, obs.L, obs.H, obs.Phi, uk, obs.C, obs.M, _scheduler(obs.scheduler, obs.n_vertices, "observer")
    )


def _compiled_descriptor(poly: PolytopicSystem) -> Any:
    """The plant in SVD coordinates (see ``descriptor.rs``); refuses non-square E and index > 1."""
    E = poly.E
    m, n = E.shape
    if m != n:
        raise ModelError(f"a descriptor plant needs a square E to be simulated, got {m} x {n}")
    if poly.scheduler is not None and any(kind == "y" for kind, _ in poly.scheduler.signals):
        raise ModelError("a plant's scheduler must follow u only (y depends on the state being integrated)")
    Us, s, Vt = np.linalg.svd(E)
    r, _ = numerical_rank(E)
    V = Vt.T
    At = np.einsum("ij,vjk,kl->vil", Us.T, poly.A, V)
    for i in range(poly.n_vertices):
        A22 = At[i, r:, r:]
        if A22.size and (numerical_rank(A22)[0] < n - r):
            raise ModelError(
                f"the plant is not of index 1 at vertex {i}: its algebraic block is singular "
                f"(rank {numerical_rank(A22)[0]} < {n - r}); puio simulates index-1 descriptor plants only"
            )
    Bt = np.einsum("ij,vjk->vik", Us.T, poly.B)
    Rt = np.einsum("ij,vjk->vik", Us.T, poly.R)
    kt = poly.k @ Us
    sched = _scheduler(poly.scheduler, poly.n_vertices, "plant")
    return _core.DescriptorPlant(At, Bt, Rt, kt, s[:r].copy(), V, sched)


def _column_check_x0(x0: Array) -> None:
    if np.any((x0 < 0) | (x0 > 1)):
        i = int(np.argmax((x0 < 0) | (x0 > 1)))
        raise ArgumentError(f"`x0` must hold mole fractions in [0, 1]; entry {i} is {x0[i]}")


def _noise(noise: Any, p: int, n_steps: int, seed: Any) -> tuple[Array | None, Any]:
    if noise is None:
        return None, None
    std = as_array("noise", noise)
    if std.ndim == 0:
        std = np.full(p, float(std))
    if std.shape != (p,) or np.any(std < 0):
        raise DimensionError(f"`noise` must be one standard deviation >= 0 or {p} of them (one per output)")
    if (n_steps + 1) * p * 8 > 2**33:
        raise ArgumentError(f"`noise` for {n_steps} steps would need more than 8 GiB; simulate shorter horizons")
    if seed is None:
        seed = int(np.random.default_rng().integers(0, 2**63 - 1))
    seed = integer("seed", seed, minimum=0)
    rng = np.random.default_rng(seed)
    return rng.standard_normal((n_steps + 1, p)) * std, seed


def simulate(
    plant: Plant,
    observer: PIObserver | None = None,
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
        Observer start as ``z`` or as the estimate ``xhat = z + M y`` (not both). Default ``z0 = 0``.
    dhat0 : array_like, optional
        Start of the unknown-input estimate (default 0).
    record_every : int
        Record every k-th step (and the start).
    noise : float or array_like, optional
        Standard deviation of white Gaussian measurement noise (one value or one per output),
        drawn per step and held over it.
    seed : int, optional
        Seed of the noise; the same seed gives bit-identical results. Recorded in ``info``.
    measurement : {"continuous", "held"}
        ``"continuous"``: the observer sees ``y`` at every RK4 stage (a continuous-time observer);
        ``"held"``: it sees the measurement taken at each step start, held over the step (a
        sampled-data observer; exactly what :func:`estimate` does on recorded data).
    check_step : bool
        Refuse a ``dt`` at which RK4 is unstable for the plant (eigenvalues at the start) or the
        observer (vertex error matrices).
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
        ``dt`` too large for RK4 (before running), or the state became non-finite (with the time
        and step where it happened).
    ModelError
        A descriptor plant of index > 1 or with a non-square E.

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
    _, dt, n = step_grid(t_end, dt)
    k = record_every_arg(record_every, n)
    if measurement not in ("continuous", "held"):
        raise ArgumentError(f"`measurement` must be 'continuous' or 'held', got {measurement!r}")
    if observer is not None and not isinstance(observer, PIObserver):
        raise ArgumentError(f"`observer` must be a puio.PIObserver or None, got {type(observer).__name__}")
    eigs: NDArray[Any]
    compiled: Any
    if isinstance(plant, (Column, ReducedColumn)):
        col = plant if isinstance(plant, Column) else plant.column
        us = sample("u", u, width=2, n_steps=n, dt=dt)
        ds = sample("d", d, width=2, n_steps=n, dt=dt)
        u0, d0 = col.check_operating_point(us[0], ds[0])
        x0a = col.steady_state(u0, d0) if x0 is None else col._x(x0, "x0")
        _column_check_x0(x0a)
        if isinstance(plant, ReducedColumn):
            x0a = plant.solve_algebraic(x0a, u0, d0)
            eigs = DescriptorSystem(
                plant.E,
                plant.jacobian(x0a, u0, d0),
                np.zeros((col.trays, 1)),
                np.zeros((col.trays, 1)),
                np.eye(col.trays),
            ).finite_poles()
        else:
            eigs = np.linalg.eigvals(col.jacobian(x0a, u0, d0))
        C = observer.C if observer is not None else np.eye(col.trays)
        if C.shape[1] != col.trays:
            raise DimensionError(f"the observer has {C.shape[1]} states, the column {col.trays} trays")
        compiled, nx = plant._core, col.trays
    elif isinstance(plant, (DescriptorSystem, PolytopicSystem)):
        poly = plant if isinstance(plant, PolytopicSystem) else PolytopicSystem.from_vertices([plant])
        us = sample("u", u, width=poly.n_inputs, n_steps=n, dt=dt)
        ds = sample("d", d, width=poly.n_unknown_inputs, n_steps=n, dt=dt)
        compiled = _compiled_descriptor(poly)
        nx, C = poly.n_states, poly.C
        if x0 is None:
            w0 = poly.weights(u=us[0]) if poly.n_vertices > 1 else np.ones(1)
            frozen = poly.at(w0)
            try:
                x0a = np.linalg.solve(frozen.A, -(frozen.B @ us[0] + frozen.R @ ds[0] + frozen.k))
            except np.linalg.LinAlgError:
                x0a = np.zeros(nx)
        else:
            x0a = as_array("x0", x0, shape=(nx,))  # its algebraic part is solved by the compiled plant
        eigs = np.concatenate([v.finite_poles() for v in poly.vertices])
        if observer is not None and observer.C.shape != C.shape:
            raise DimensionError(f"the observer expects C of shape {observer.C.shape}, the plant has {C.shape}")
    else:
        raise ArgumentError(
            "`plant` must be a puio.Column, ReducedColumn, DescriptorSystem or PolytopicSystem, "
            f"got {type(plant).__name__}"
        )
    p = C.shape[0]
    if check_step:
        _check_step(dt, eigs, "plant (eigenvalues at the start)")
    s0 = np.zeros(0)
    cobs = None
    if observer is not None:
        if observer.n_states != nx:
            raise DimensionError(f"the observer has {observer.n_states} states, the plant {nx}")
        if observer.n_inputs != us.shape[1]:
            raise DimensionError(f"the observer takes {observer.n_inputs} inputs, `u` has {us.shape[1]}")
        if check_step:
            _check_observer_step(dt, observer)
        cobs = _compiled_observer(observer)
    vs, used_seed = _noise(noise, p, n, seed)
    if observer is not None:
        # y0 exactly as the compiled loop measures it, algebraic part solved (so that estimate()
        # on the record matches): a run of zero steps on the first input samples
        first = None if vs is None else vs[:1]
        y0 = _core.simulate(compiled, C, None, x0a, np.zeros(0), us[:1], ds[:1], first, dt, 0, 1, False)[0, nx : nx + p]
        s0 = _observer_start(observer, z0, xhat0, dhat0, y0)
    t_core = time.perf_counter()
    with _progress(progress, n) as (every, callback):
        rec = _core.simulate(compiled, C, cobs, x0a, s0, us, ds, vs, dt, n, k, measurement == "held", every, callback)
    t_core = time.perf_counter() - t_core
    n_obs = 0 if observer is None else observer.n_states
    l_obs = 0 if observer is None else observer.n_unknown_inputs
    x, rest = rec[:, :nx], rec[:, nx:]
    y, rest = rest[:, :p], rest[:, p:]
    xhat, dhat, w = rest[:, :n_obs], rest[:, n_obs : n_obs + l_obs], rest[:, n_obs + l_obs :]
    idx = np.arange(rec.shape[0]) * k
    elapsed = time.perf_counter() - t_start
    info = dict(
        plant=type(plant).__name__,
        observer=repr(observer) if observer is not None else None,
        dt=dt,
        n_steps=n,
        record_every=k,
        measurement=measurement,
        noise=None if noise is None else np.broadcast_to(np.asarray(noise, float), (p,)).tolist(),
        seed=used_seed,
        run_time=elapsed,
        core_time=t_core,
    )
    return SimulationResult(
        t=np.asarray(idx * dt, dtype=np.float64),
        x=x,
        y=y,
        u=us[np.minimum(idx, us.shape[0] - 1)],
        d=ds[np.minimum(idx, ds.shape[0] - 1)],
        xhat=xhat if observer is not None else None,
        dhat=dhat if observer is not None else None,
        weights=w,
        info=info,
    )


@contextlib.contextmanager
def _progress(progress: Any, n_steps: int) -> Iterator[tuple[int, Any]]:
    """``(every, callback)`` for the compiled loop: Ctrl-C is looked for every 1 % of the steps
    (at least every 1000); ``progress`` adds a tqdm bar or the user's callback."""
    every = max(1000, n_steps // 100)
    if progress is False or progress is None:
        yield every, None
        return
    if callable(progress):
        yield max(1, n_steps // 200), progress
        return
    try:
        from tqdm.auto import tqdm
    except ImportError:
        yield every, None
        return
    bar = tqdm(total=n_steps, desc="puio.simulate", unit="step", unit_scale=True)
    done = [0]

    def update(step: int) -> None:
        bar.update(step - done[0])
        done[0] = step

    try:
        yield max(1, n_steps // 200), update
    finally:
        bar.close()


def _observer_start(obs: PIObserver, z0: Any, xhat0: Any, dhat0: Any, y0: Array) -> Array:
    """The observer's initial state ``[z; dhat]`` from ``z0`` or ``xhat0`` (not both; default
    ``z0 = 0``) and ``dhat0`` (default 0), with ``y0`` the first measurement."""
    if z0 is not None and xhat0 is not None:
        raise ArgumentError("give the observer start as `z0` or as `xhat0`, not both")
    if xhat0 is not None:
        z = as_array("xhat0", xhat0, shape=(obs.n_states,)) - obs.M @ y0
    else:
        z = np.zeros(obs.n_states) if z0 is None else as_array("z0", z0, shape=(obs.n_states,))
    l_ = obs.n_unknown_inputs
    dh = np.zeros(l_) if dhat0 is None else as_array("dhat0", dhat0, shape=(l_,))
    return np.concatenate([z, dh])


def _check_observer_step(dt: float, obs: PIObserver) -> None:
    _check_step(dt, np.concatenate([np.linalg.eigvals(a) for a in obs.error_matrices()]), "observer")


def estimate(
    observer: PIObserver,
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
        Equally spaced sample times (min), increasing.
    u : array_like, shape (T, k) or (k,)
        Known inputs at the sample times (or a constant).
    y : array_like, shape (T, p)
        Measurements at the sample times; must be finite.
    z0, xhat0, dhat0 : array_like, optional
        Observer start (as in :func:`simulate`); default ``z0 = 0``, ``dhat0 = 0``.
    record_every : int
        Keep every k-th estimate.
    missing : {"raise", "hold"}
        What to do with NaN in ``y`` (a gap in the data): ``"raise"`` (default) refuses the data
        and names the first bad sample; ``"hold"`` holds each measurement's last finite value over
        the gap (as a data historian would; a gap at the very start is still refused). ``inf`` is
        always refused.
    check_step : bool
        Refuse a sample spacing at which RK4 is unstable for the observer (vertex error matrices).
    progress : bool or callable
        As in :func:`simulate`.

    Returns
    -------
    SimulationResult
        With ``x = d = None``; ``xhat``, ``dhat``, ``weights`` and the data ``y``, ``u`` (with
        ``missing="hold"``, ``y`` holds the filled data the observer saw).

    Examples
    --------
    >>> import numpy as np, puio
    >>> obs = puio.design_observer(puio.examples.paper(), decay=0.3, radius=30.0)
    >>> t = np.arange(0, 10.01, 0.01)
    >>> est = puio.estimate(obs, t, u=[0.0, 0.0], y=np.zeros((t.size, 2)))
    >>> est.xhat.shape, bool(np.abs(est.xhat[-1]).max() < 1e-12)
    ((1001, 5), True)
    """
    if not isinstance(observer, PIObserver):
        raise ArgumentError(f"`observer` must be a puio.PIObserver, got {type(observer).__name__}")
    ts = as_array("t", t, ndim=1)
    if ts.size < 2:
        raise DimensionError(f"`t` must hold at least 2 sample times, got {ts.size}")
    if np.abs(ts).max() > 1e15:
        raise ArgumentError(f"`t` must be times in minutes below 1e15, got {np.abs(ts).max():.3g}")
    steps = np.diff(ts)
    dt = positive("t (its spacing)", steps[0])
    if np.any(np.abs(steps - dt) > 1e-9 * max(1.0, abs(ts[-1]))):
        i = int(np.argmax(np.abs(steps - dt) > 1e-9 * max(1.0, abs(ts[-1]))))
        raise ArgumentError(f"`t` must be equally spaced; the step from t[{i}] to t[{i + 1}] is {steps[i]}, not {dt}")
    n = ts.size - 1
    ya = np.asarray(y, dtype=float)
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
    us = sample("u", u, width=observer.n_inputs, n_steps=n, dt=dt)
    k = record_every_arg(record_every, n)
    if check_step:
        _check_observer_step(dt, observer)
    s0 = _observer_start(observer, z0, xhat0, dhat0, ya[0])
    t_start = time.perf_counter()
    cobs = _compiled_observer(observer)
    t_core = time.perf_counter()
    with _progress(progress, n) as (every, callback):
        rec = _core.estimate(cobs, s0, us, ya, dt, n, k, every, callback)
    t_core = time.perf_counter() - t_core
    p, nn, l_ = observer.n_outputs, observer.n_states, observer.n_unknown_inputs
    idx = np.arange(rec.shape[0]) * k
    return SimulationResult(
        t=ts[idx],
        x=None,
        y=rec[:, :p],
        u=us[np.minimum(idx, us.shape[0] - 1)],
        d=None,
        xhat=rec[:, p : p + nn],
        dhat=rec[:, p + nn : p + nn + l_],
        weights=rec[:, p + nn + l_ :],
        info=dict(
            plant="data",
            observer=repr(observer),
            dt=dt,
            n_steps=n,
            record_every=k,
            run_time=time.perf_counter() - t_start,
        ),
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
