"""Pure-numpy reference implementations: the yardstick for tests and benchmarks.

Written independently of the compiled core (vectorised numpy, its own bubble-point iteration)
so that agreement between the two means something. Slow by design of numpy, not on purpose.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import scipy.optimize
from numpy.typing import NDArray

from ..column.vle import ConstantVolatility, ModifiedRaoult
from ..systems.polytopic import PolytopicSystem

__all__ = [
    "ELIMINATED_GAP",
    "vle",
    "column_balances",
    "column_rhs",
    "rk4",
    "observer_rhs",
    "nonlinear_observer_rhs",
    "simulate_descriptor",
    "simulate_column",
]

Array = NDArray[np.float64]

#: How far a compartment observer's estimates may lie from this reference's: the compiled observer
#: solves its eliminated trays to a residual of 1e-7 kmol/min (one Newton step per stage from the
#: last stage's solution), this reference to ``xtol`` 1e-14; over the balances' flows (a few
#: kmol/min) that residual is a few 1e-8 in mole fraction, and the unknown inputs, which integrate
#: the innovations it shifts, move by up to about 6e-8 over a transient of 150 steps. The compiled
#: plant and the dynamic formulations solve to 1e-13 and are compared at 1e-8 and below.
ELIMINATED_GAP = 1e-7


def vle(
    model: ConstantVolatility | ModifiedRaoult, x: Array, t_guess: Array | None = None
) -> tuple[Array, Array, Array]:
    """``(y, dy/dx, T)`` of ``model`` at ``x``, in numpy.

    Parameters
    ----------
    model : ConstantVolatility or ModifiedRaoult
        The VLE model.
    x : ndarray
        Liquid light-component fractions (clipped to [0, 1]).
    t_guess : ndarray, optional
        Start of the bubble-point iteration (default: between the boiling points).
    """
    x = np.clip(np.asarray(x, dtype=float), 0.0, 1.0)
    if isinstance(model, ConstantVolatility):
        a = model.alpha
        den = 1 + (a - 1) * x
        return a * x / den, a / den**2, np.full_like(x, np.nan)
    lt, hv, act, p = model.light, model.heavy, model.activity, model.pressure
    a12, a21 = act.a12, act.a21
    if a12 == 0 and a21 == 0:
        lg1 = lg2 = dl1 = dl2 = np.zeros_like(x)
    else:
        den = a12 * x + a21 * (1 - x)
        s, t = a21 * (1 - x) / den, a12 * x / den
        q = a12 * a21 / den**2
        lg1, lg2, dl1, dl2 = a12 * s**2, a21 * t**2, -2 * a12 * s * q, 2 * a21 * t * q
    g1, g2 = np.exp(lg1), np.exp(lg2)
    ln10 = np.log(10.0)

    def psat(an, temp):
        return 10.0 ** (an.a - an.b / (an.c + temp)), ln10 * an.b / (an.c + temp) ** 2

    temp = (x * lt.boiling_point(p) + (1 - x) * hv.boiling_point(p)) if t_guess is None else np.array(t_guess, float)
    # Newton on ln S(T) - ln P, vectorised; steps are capped so the iteration stays in the domain.
    for _ in range(100):
        p1, d1 = psat(lt, temp)
        p2, d2 = psat(hv, temp)
        s1, s2 = x * g1 * p1, (1 - x) * g2 * p2
        f = np.log(s1 + s2) - np.log(p)
        step = -f / ((s1 * d1 + s2 * d2) / (s1 + s2))
        step = np.clip(step, -50.0, 50.0)
        temp = temp + step
        if np.max(np.abs(step)) < 1e-11:
            break
    p1, d1 = psat(lt, temp)
    p2, d2 = psat(hv, temp)
    s1, s2 = x * g1 * p1, (1 - x) * g2 * p2
    pp1, pp2 = g1 * p1, g2 * p2
    s_x = pp1 * (1 + x * dl1) - pp2 * (1 - (1 - x) * dl2)
    dtdx = -s_x / (s1 * d1 + s2 * d2)
    y = s1 / (s1 + s2)
    dydx = (pp1 * (1 + x * dl1) + x * pp1 * d1 * dtdx) / p
    return y, dydx, temp


def column_balances(x: Array, y: Array, u: Array, d: Array, feed_tray: int) -> Array:
    """Tray balances ``M x'`` of eq. (27)/(28), vectorised; ``feed_tray`` counted from 1.

    Parameters
    ----------
    x, y : ndarray, shape (N,)
        Liquid and vapour light-component fractions, condenser first.
    u, d : ndarray, shape (2,)
        ``(L, V)`` and ``(F, zF)``.
    feed_tray : int
        Feed tray, from 1.
    """
    L, V = u
    F, zF = d
    n = x.size
    f = feed_tray - 1
    idx = np.arange(n)
    lin = np.where(idx <= f, L, L + F)
    lout = np.where(idx < f, L, L + F)
    g = np.empty(n)
    g[1:-1] = V * (y[2:] - y[1:-1]) + lin[1:-1] * x[:-2] - lout[1:-1] * x[1:-1]
    g[0] = V * (y[1] - x[0])
    g[-1] = (L + F) * x[-2] - (L + F - V) * x[-1] - V * y[-1]
    g[f] += F * zF
    return g


def column_rhs(
    model: ConstantVolatility | ModifiedRaoult, feed_tray: int, holdup: Array, x: Array, u: Array, d: Array
) -> Array:
    """``x' = f(x, u, d)`` of the column, in numpy.

    Parameters
    ----------
    model : ConstantVolatility or ModifiedRaoult
        The VLE model.
    feed_tray : int
        Feed tray, from 1.
    holdup : ndarray, shape (N,)
        Tray holdups (kmol).
    x : ndarray, shape (N,)
        Tray compositions, condenser first.
    u, d : ndarray, shape (2,)
        ``(L, V)`` and ``(F, zF)``.
    """
    y = vle(model, x)[0]
    return column_balances(x, y, u, d, feed_tray) / holdup


def rk4(f: Callable[[float, int, Array], Array], x0: Array, dt: float, n_steps: int, record_every: int = 1) -> Array:
    """Classical RK4 of ``x' = f(t, step, x)`` (inputs held per step); records every k-th step.

    Parameters
    ----------
    f : callable
        ``f(t, step, x)``, the derivative.
    x0 : ndarray
        Initial state.
    dt : float
        Step.
    n_steps : int
        Number of steps.
    record_every : int
        Record every k-th step (the initial state is always recorded).
    """
    x = np.array(x0, dtype=float)
    out = [x.copy()]
    for s in range(n_steps):
        t = s * dt
        k1 = f(t, s, x)
        k2 = f(t + dt / 2, s, x + dt / 2 * k1)
        k3 = f(t + dt / 2, s, x + dt / 2 * k2)
        k4 = f(t + dt, s, x + dt * k3)
        x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        if (s + 1) % record_every == 0:
            out.append(x.copy())
    return np.array(out)


def observer_rhs(obs, w: Array, z: Array, dhat: Array, u: Array, y: Array) -> tuple[Array, Array]:
    """``(z', dhat')`` of the PI observer (paper eq. (4) with affine terms), in numpy.

    Parameters
    ----------
    obs : PIObserver
        The observer.
    w : ndarray, shape (J,)
        Vertex weights.
    z, dhat : ndarray
        Observer state and unknown-input estimate.
    u, y : ndarray
        Known inputs and measurements.
    """
    xhat = z + obs.M @ y
    innov = y - obs.C @ xhat
    dz = np.zeros_like(z)
    dd = np.zeros_like(dhat)
    for i, wi in enumerate(w):
        dz += wi * (obs.N[i] @ z + obs.G[i] @ u + obs.L[i] @ y + obs.H[i] @ dhat + obs.U @ obs.offset[i])
        dd += wi * (obs.Phi[i] @ innov)
    return dz, dd


def _observer_full_state(obs, xs: Array, u: Array, d: Array) -> Array:
    """The full tray state of a nonlinear observer's states ``xs``: ``xs`` itself, or, for a
    compartment model, ``xs`` on its dynamic trays with the other trays solved from their balances
    ``g_a(x) = 0`` (scipy's ``fsolve``, independent of the compiled Newton solve)."""
    if obs.formulation != "compartment":
        return xs
    col = obs.column
    n = col.trays
    dyn = np.asarray(obs.model.dynamic_trays) - 1
    alg = np.setdiff1d(np.arange(n), dyn)

    def full(xa: Array) -> Array:
        x = np.empty(n)
        x[dyn], x[alg] = xs, xa
        return x

    def resid(xa: Array) -> Array:
        x = full(xa)
        return column_balances(x, vle(col.vle, x)[0], u, d, col.feed_tray)[alg]

    start = np.interp(alg, dyn, xs)
    xa, info, _, msg = scipy.optimize.fsolve(
        resid, start, xtol=1e-14, full_output=True
    )  # "no further improvement" is fine
    if np.abs(info["fvec"]).max() > 1e-11:
        raise RuntimeError(f"the algebraic trays were not solved: {msg}")
    return np.clip(full(xa), 0.0, 1.0)


def observer_outputs(obs, x: Array) -> Array:
    """``h(x)`` of a nonlinear observer's sensors at a full tray state: the measured compositions,
    or their bubble-point temperatures."""
    xm = obs.C @ x
    return xm if obs.output == "composition" else vle(obs.column.vle, xm)[2]


def _unknown(obs) -> list[int]:
    """The columns of ``d`` a nonlinear observer estimates (both for one saved before it could measure any)."""
    return list(getattr(obs, "unknown_index", [0, 1]))


def _model_inputs(obs, u: Array, dhat: Array) -> tuple[Array, Array]:
    """``(u_model, d)`` from the observer's inputs ``u`` (``(L, V)`` and, after them, the measured
    disturbances) and its clipped unknown-input estimate ``dhat``: the full ``d = (F, zF)``."""
    unk = _unknown(obs)
    known = [i for i in range(2) if i not in unk]
    d = np.empty(2)
    d[unk] = dhat
    d[known] = u[2:]
    return u[:2], d


def nonlinear_observer_estimate(obs, z: Array, dhat: Array, u: Array, y: Array) -> Array:
    """The full state estimate of a nonlinear observer: ``clip(z + M y)`` on its states, the
    eliminated trays of a compartment model solved; ``u`` the observer's inputs (``(L, V)``, then
    any measured disturbances)."""
    unk = _unknown(obs)
    lo, hi = obs.d_bounds[unk, 0], obs.d_bounds[unk, 1]
    um, d = _model_inputs(obs, np.asarray(u, float), np.clip(dhat, lo, hi))
    return _observer_full_state(obs, np.clip(z + obs.M @ y, 0.0, 1.0), um, d)


def _profile_value(obs, xhat: Array) -> float:
    """The scheduled unknown input that the estimated profile stands for: per segment between
    neighbouring nodes' steady states, the least-squares position of the estimate along it (kept in
    the segment), and the node values at the nearest of those points."""
    order = np.argsort(obs.scheduler.points[:, 0])
    values, states = obs.scheduler.points[order, 0], obs.schedule_states[order]
    x = np.asarray(xhat, float)[obs.form.states]
    best, value = np.inf, values[0]
    for j in range(values.size - 1):
        seg = (states[j + 1] - states[j])[:, None]
        t = float(np.clip(np.linalg.lstsq(seg, x - states[j], rcond=None)[0][0], 0.0, 1.0))
        dist = float(np.linalg.norm(x - states[j] - t * seg[:, 0]))
        if dist < best:
            best, value = dist, values[j] + t * (values[j + 1] - values[j])
    return float(value)


def nonlinear_observer_rhs(obs, z: Array, dhat: Array, u: Array, y: Array) -> tuple[Array, Array]:
    """``(z', dhat')`` of the nonlinear PI observer of a column (``puio.NonlinearObserver``), in numpy:
    ``xhat = clip(z + M y)`` (completed by the eliminated trays of a compartment model),
    ``z' = U g_s(xhat, u, clip(dhat)) + K (y - h(xhat))``, ``dhat' = Phi (y - h(xhat))`` held at the
    bounds of ``obs.d_bounds``; ``g_s`` the balances of the observer's states, ``h`` its sensors.

    Parameters
    ----------
    obs : NonlinearObserver
        The observer (its column's VLE, feed tray and gains are read).
    z, dhat : ndarray
        Observer state.
    u, y : ndarray
        The observer's inputs (``(L, V)``, then the measured disturbances of an observer designed
        with ``unknown_inputs``) and the measurement.
    """
    col = obs.column
    unk = _unknown(obs)
    lo, hi = obs.d_bounds[unk, 0], obs.d_bounds[unk, 1]
    u = np.asarray(u, float)
    # the gains follow the observer's inputs and, scheduled on an unknown input, its clipped estimate
    # (or the value the estimated profile stands for)
    dsched = np.clip(dhat, lo, hi)
    if obs.schedule_states is not None:
        dsched[obs.scheduler.signals[0][1]] = _profile_value(obs, nonlinear_observer_estimate(obs, z, dhat, u, y))
    w = np.ones(1) if obs.scheduler is None else obs.scheduler.weights(u=u, d=dsched)
    K, Phi = np.tensordot(w, obs.K, 1), np.tensordot(w, obs.Phi, 1)
    um, dcl = _model_inputs(obs, u, np.clip(dhat, lo, hi))
    xhat = nonlinear_observer_estimate(obs, z, dhat, u, y)
    g = column_balances(xhat, vle(col.vle, xhat)[0], um, dcl, col.feed_tray)
    if obs.formulation == "compartment":
        g = g[np.asarray(obs.model.dynamic_trays) - 1]
    e = y - observer_outputs(obs, xhat)
    dd = Phi @ e
    dd[((dhat >= hi) & (dd > 0)) | ((dhat <= lo) & (dd < 0))] = 0.0
    return obs.U @ g + K @ e, dd


def _is_nonlinear(observer) -> bool:
    return hasattr(observer, "d_bounds")


def _row(a: Array, step: int) -> Array:
    """The row of a signal held during step ``step`` (the last one past the end)."""
    return a[min(step, len(a) - 1)]


def _closed_loop(
    plant,
    n_plant: int,
    C: Array,
    u_rows: Array,
    x0: Array,
    dt: float,
    n_steps: int,
    record_every: int,
    observer,
    s0: Array | None,
) -> dict[str, Array]:
    """RK4 of ``plant`` and, if given, a PI observer on ``y = C x`` (seen at every stage), stacked.

    ``plant(step, xp) -> (xp', x)`` gives the derivative of the integrated plant state ``xp``
    (``n_plant`` entries) and the full state ``x``. Returns ``{"x"}`` and with an observer started
    at ``s0 = [z; dhat]`` also ``{"xhat", "dhat"}``.
    """
    nonlinear = observer is not None and _is_nonlinear(observer)
    n_obs = 0 if observer is None else (observer.n_observer_states if nonlinear else observer.n_states)

    def measure(x: Array) -> Array:
        return observer_outputs(observer, x) if nonlinear else C @ x

    def f(t, step, state):
        dxp, x = plant(step, state[:n_plant])
        if observer is None:
            return dxp
        u, y = _row(u_rows, step), measure(x)
        z, dhat = state[n_plant : n_plant + n_obs], state[n_plant + n_obs :]
        if _is_nonlinear(observer):
            dz, dd = nonlinear_observer_rhs(observer, z, dhat, u, y)
        else:
            w = np.ones(1) if observer.scheduler is None else observer.scheduler.weights(u=u, y=y)
            dz, dd = observer_rhs(observer, w, z, dhat, u, y)
        return np.concatenate([dxp, dz, dd])

    start = np.asarray(x0, float) if observer is None else np.concatenate([x0, s0])
    rec = rk4(f, start, dt, n_steps, record_every)
    x = np.array([plant(j * record_every, st[:n_plant])[1] for j, st in enumerate(rec)])
    out = {"x": x}
    if observer is not None:
        if nonlinear:
            out["xhat"] = np.array(
                [
                    nonlinear_observer_estimate(
                        observer,
                        st[n_plant : n_plant + n_obs],
                        st[n_plant + n_obs :],
                        _row(u_rows, j * record_every),
                        measure(xj),
                    )
                    for j, (st, xj) in enumerate(zip(rec, x, strict=True))
                ]
            )
        else:
            out["xhat"] = rec[:, n_plant : n_plant + n_obs] + (x @ C.T) @ observer.M.T
        out["dhat"] = rec[:, n_plant + n_obs :]
    return out


def simulate_descriptor(
    poly,
    x0: Array,
    dt: float,
    n_steps: int,
    u_rows: Array,
    d_rows: Array,
    record_every: int = 1,
    observer=None,
    s0: Array | None = None,
) -> dict[str, Array]:
    """RK4 of a polytopic (or single) descriptor plant ``E x' = sum w_i (A_i x + B_i u + R_i d + offset_i)``,
    optionally with a PI observer on ``y = C x`` (seen at every stage).

    Index-1 plants only: with ``E = U S V^T`` (SVD), the differential coordinates ``V_1^T x`` are
    integrated and the algebraic ones solved exactly at every stage. Inputs are held per step;
    the plant's weights come from its scheduler on ``u``. Returns ``{"x"}`` (full states) and, with
    an observer started at ``s0 = [z; dhat]``, ``{"xhat", "dhat"}`` as well.

    Parameters
    ----------
    poly : PolytopicSystem or DescriptorSystem
        The plant.
    x0 : ndarray
        Initial state.
    dt : float
        RK4 step.
    n_steps : int
        Number of steps.
    u_rows, d_rows : ndarray
        Known and unknown inputs, one row per step (held over it; the last row past the end).
    record_every : int
        Record every k-th step.
    observer : PIObserver, optional
        Runs alongside, on ``y = C x``.
    s0 : ndarray, optional
        The observer's start ``[z; dhat]``.
    """
    if not isinstance(poly, PolytopicSystem):
        poly = PolytopicSystem.from_vertices([poly])
    Us, s, Vt = np.linalg.svd(poly.E)
    r = int(np.sum(s > max(poly.E.shape) * np.finfo(float).eps * (s[0] if s.size else 0)))
    V = Vt.T
    At = np.einsum("ij,vjk,kl->vil", Us.T, poly.A, V)
    Bt = np.einsum("ij,vjk->vik", Us.T, poly.B)
    Rt = np.einsum("ij,vjk->vik", Us.T, poly.R)
    offset_t = poly.offset @ Us
    sr = s[:r]

    def full(xi1, step):
        u = _row(u_rows, step)
        w = np.ones(1) if poly.n_vertices == 1 else poly.scheduler.weights(u=u)
        A = np.tensordot(w, At, 1)
        b = np.tensordot(w, Bt, 1) @ u + np.tensordot(w, Rt, 1) @ _row(d_rows, step) + w @ offset_t
        xi2 = np.linalg.solve(A[r:, r:], -(A[r:, :r] @ xi1 + b[r:])) if r < A.shape[0] else np.zeros(0)
        return A, b, np.concatenate([xi1, xi2])

    def plant(step, xi1):
        A, b, xi = full(xi1, step)
        return (A[:r] @ xi + b[:r]) / sr, V @ xi

    xi1 = (Vt @ np.asarray(x0, float))[:r]
    return _closed_loop(plant, r, poly.C, u_rows, xi1, dt, n_steps, record_every, observer, s0)


def simulate_column(
    model: ConstantVolatility | ModifiedRaoult,
    feed_tray: int,
    holdup: Array,
    x0: Array,
    dt: float,
    n_steps: int,
    u_rows: Array,
    d_rows: Array,
    record_every: int = 1,
    observer=None,
    s0: Array | None = None,
) -> dict[str, Array]:
    """RK4 of the full nonlinear column, optionally with a PI observer on ``y = C x`` (the
    observer's ``C``), in numpy. Returns ``{"x"}`` and, with an observer, ``{"xhat", "dhat"}``.

    Parameters
    ----------
    model : ConstantVolatility or ModifiedRaoult
        The VLE model.
    feed_tray : int
        Feed tray, from 1.
    holdup : ndarray, shape (N,)
        Tray holdups (kmol).
    x0 : ndarray
        Initial state.
    dt : float
        RK4 step.
    n_steps : int
        Number of steps.
    u_rows, d_rows : ndarray
        Known and unknown inputs, one row per step (held over it; the last row past the end).
    record_every : int
        Record every k-th step.
    observer : PIObserver or NonlinearObserver, optional
        Runs alongside, on ``y = C x``.
    s0 : ndarray, optional
        The observer's start ``[z; dhat]``.
    """
    n = np.asarray(x0).size

    def plant(step, x):
        return column_rhs(model, feed_tray, holdup, x, _row(u_rows, step)[:2], _row(d_rows, step)), x

    C = np.eye(n) if observer is None else observer.C
    known = [] if observer is None else [i for i in range(2) if i not in _unknown(observer)]
    if known:  # the observer is given the measured disturbances after (L, V), noise-free
        rows = max(len(u_rows), len(d_rows))
        u_rows = np.array([np.r_[_row(u_rows, k), _row(d_rows, k)[known]] for k in range(rows)])
    return _closed_loop(plant, n, C, u_rows, np.asarray(x0, float), dt, n_steps, record_every, observer, s0)
