"""Singular-perturbation reduction of the column to a descriptor model, and its linearisation
into descriptor systems and polytopic LPV models."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import _core
from ._signals import SignalLike, record_every_arg, sample, step_grid
from ._validate import as_array, integer
from .column import Column
from .descriptor import DescriptorSystem
from .errors import ArgumentError, ModelError
from .polytopic import MultilinearScheduler, PolytopicSystem

__all__ = ["ReducedColumn", "aggregate_holdups", "ModelComparison", "compare_models"]

Array = NDArray[np.float64]


def aggregate_holdups(holdup: Array, dynamic: Sequence[int]) -> Array:
    """Aggregated holdups ``diag(E)``: every tray gives its holdup to the nearest dynamic tray
    (a tray midway between two gives half to each); algebraic trays get 0. The total is kept.

    ``dynamic`` holds 0-based tray indices.

    Examples
    --------
    >>> aggregate_holdups(np.ones(5), [0, 2, 4]).tolist()
    [1.5, 0.0, 2.0, 0.0, 1.5]
    """
    n = holdup.size
    dyn = np.asarray(sorted(dynamic))
    e = np.zeros(n)
    for p in range(n):
        dist = np.abs(dyn - p)
        near = dyn[dist == dist.min()]
        e[near] += holdup[p] / near.size
    return e


class ReducedColumn:
    """The column with quasi-static trays made algebraic: ``E x' = g(x, u, d)``.

    ``g`` are the tray balances of the full column (``M_p x_p'`` of eq. (27)); the trays kept
    dynamic carry, in ``E``, the holdup of the trays they stand for: each tray's holdup goes to
    the nearest dynamic tray (split evenly on a tie), so ``trace(E)`` is the column's total holdup
    and the slow (total-inventory) dynamics are kept. On the paper's 5 trays with the default
    choice this is eq. (29) (with its slip ``- V x5`` read as ``- V y5``).

    Build it with :meth:`Column.reduce`.

    Parameters
    ----------
    column : Column
        The full column.
    dynamic_trays : array_like of int, optional
        Trays (from 1) that stay dynamic; default: condenser, feed tray, reboiler.

    Examples
    --------
    >>> import puio
    >>> red = puio.Column(5, 3, 0.5, puio.ConstantVolatility(1.5)).reduce()
    >>> sys = red.linearize([2.0, 2.5], [1.0, 0.5])
    >>> sys.rank_E, sys.C.tolist()
    (3, [[0.0, 1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0, 0.0]])
    """

    def __init__(self, column: Column, dynamic_trays: ArrayLike | None = None) -> None:
        if not isinstance(column, Column):
            raise ArgumentError("`column` must be a puio.Column")
        n = column.trays
        if dynamic_trays is None:
            dyn = [1, column.feed_tray, n]
        else:
            raw = np.atleast_1d(np.asarray(dynamic_trays))
            dyn = [integer("dynamic_trays", int(v) if float(v).is_integer() else v, minimum=1, maximum=n) for v in raw]
            if len(set(dyn)) != len(dyn) or not dyn:
                raise ArgumentError(f"`dynamic_trays` must be distinct tray numbers in 1..{n}, got {list(raw)}")
        self.column = column
        self.dynamic_trays = sorted(dyn)
        self._dyn0 = [p - 1 for p in self.dynamic_trays]
        self.E = np.diag(aggregate_holdups(column.holdup, self._dyn0))
        self.E.setflags(write=False)
        self._core = _core.ReducedColumn(column._core, np.diag(self.E).copy())

    @property
    def trays(self) -> int:
        return self.column.trays

    @property
    def algebraic_trays(self) -> list[int]:
        return [p for p in range(1, self.trays + 1) if p not in self.dynamic_trays]

    def default_measured(self) -> list[int]:
        """The algebraic trays (on 5 trays: 2 and 4, the paper's choice).

        A PI observer needs impulse observability, ``rank [E; C] = n``: every algebraic tray must
        be measured (tray temperatures give that in practice) or made dynamic.
        """
        return self.algebraic_trays

    def balances(self, x: ArrayLike, u: ArrayLike, d: ArrayLike) -> Array:
        """``g(x, u, d)``: the right side of ``E x' = g``.

        Parameters
        ----------
        x : array_like, shape (N,)
            Tray compositions, condenser first.
        u, d : array_like, shape (2,)
            ``(L, V)`` and ``(F, zF)``, as in :meth:`Column.rhs`.
        """
        return self.column.balances(x, u, d)

    def residual(self, x: ArrayLike, xdot: ArrayLike, u: ArrayLike, d: ArrayLike) -> Array:
        """``E x' - g(x, u, d)`` (zero along solutions).

        Parameters
        ----------
        x, xdot : array_like, shape (N,)
            Tray compositions and their time derivatives.
        u, d : array_like, shape (2,)
            ``(L, V)`` and ``(F, zF)``, as in :meth:`Column.rhs`.
        """
        return self.E @ as_array("xdot", xdot, shape=(self.trays,)) - self.balances(x, u, d)

    def jacobian(self, x: ArrayLike, u: ArrayLike, d: ArrayLike) -> Array:
        """``dg/dx`` (tridiagonal, dense).

        Parameters
        ----------
        x : array_like, shape (N,)
            Tray compositions, condenser first.
        u, d : array_like, shape (2,)
            ``(L, V)`` and ``(F, zF)``, as in :meth:`Column.rhs`.
        """
        return self.column.balance_jacobians(x, u, d)[0]

    def steady_state(self, u: ArrayLike, d: ArrayLike) -> Array:
        """The steady state (the same equations ``g = 0`` as the full column).

        Parameters
        ----------
        u, d : array_like, shape (2,)
            ``(L, V)`` and ``(F, zF)``, as in :meth:`Column.rhs`.
        """
        return self.column.steady_state(u, d)

    def solve_algebraic(self, x: ArrayLike, u: ArrayLike, d: ArrayLike) -> Array:
        """``x`` with the algebraic trays solved (``g_p = 0``) for its dynamic trays.

        Parameters
        ----------
        x : array_like, shape (N,)
            Tray compositions; the dynamic trays are kept, the algebraic ones are the first guess.
        u, d : array_like, shape (2,)
            ``(L, V)`` and ``(F, zF)``, as in :meth:`Column.rhs`.
        """
        return self._core.solve_algebraic(self.column._x(x), self.column._u(u), self.column._d(d))

    def integrate(
        self, x0: ArrayLike, *, t_end: float, dt: float, u: SignalLike, d: SignalLike, record_every: int = 1
    ) -> tuple[Array, Array]:
        """RK4 of the dynamic trays, the algebraic trays solved at every stage (compiled).

        ``x0`` gives the dynamic trays' start (its algebraic entries are only the first guess).
        Returns ``(t, x)`` with the full tray states.

        Parameters
        ----------
        x0 : array_like, shape (N,)
            Initial compositions, each in [0, 1].
        t_end, dt : float
            Horizon and step in minutes; ``t_end`` must be a whole number of steps.
        u, d : array_like or callable
            Inputs ``(L, V)`` and disturbances ``(F, zF)``, as in :meth:`Column.integrate`.
        record_every : int
            Record every k-th step (the initial state is always recorded).
        """
        x0a = self.column._x(x0, "x0")
        if np.any((x0a < 0) | (x0a > 1)):
            raise ArgumentError("`x0` must hold mole fractions in [0, 1]")
        _, dt, n = step_grid(t_end, dt)
        k = record_every_arg(record_every, n)
        us = sample("u", u, width=2, n_steps=n, dt=dt)
        ds = sample("d", d, width=2, n_steps=n, dt=dt)
        x = self._core.integrate(x0a, 0.0, dt, n, k, us, ds)
        return np.arange(x.shape[0], dtype=np.float64) * (k * dt), x

    def _output_matrix(self, measured: Sequence[int] | None) -> Array:
        meas = (
            self.default_measured()
            if measured is None
            else [integer("measured", int(m), minimum=1, maximum=self.trays) for m in measured]
        )
        if not meas:
            raise ArgumentError("`measured` must name at least one tray")
        C = np.zeros((len(meas), self.trays))
        C[np.arange(len(meas)), np.asarray(meas) - 1] = 1.0
        return C

    def linearize(self, u: ArrayLike, d: ArrayLike, *, measured: Sequence[int] | None = None) -> DescriptorSystem:
        """The descriptor system ``E x' = A x + B u + R d + k`` at the steady state of ``(u, d)``.

        ``A = dg/dx``, ``B = dg/du``, ``R = dg/dd`` there, and ``k = -(A x + B u + R d)`` so that
        the model is right in absolute variables. ``measured`` lists the measured trays
        (from 1; default :meth:`default_measured`). The steady state is in ``.metadata``.

        Parameters
        ----------
        u, d : array_like, shape (2,)
            The operating point ``(L, V)``, ``(F, zF)``.
        measured : sequence of int, optional
            Measured trays, from 1.
        """
        ua, da = self.column.check_operating_point(u, d)
        xs = self.steady_state(ua, da)
        A, B, R = self.column.balance_jacobians(xs, ua, da)
        k = -(A @ xs + B @ ua + R @ da)
        sys = DescriptorSystem(self.E, A, B, R, self._output_matrix(measured), k)
        sys.metadata = {"x": xs, "u": ua, "d": da}
        return sys

    def polytope(
        self,
        L: tuple[float, float] | ArrayLike,
        V: tuple[float, float] | ArrayLike,
        d: ArrayLike,
        *,
        measured: Sequence[int] | None = None,
    ) -> PolytopicSystem:
        """Polytopic LPV model over a grid of operating points in ``(L, V)`` at fixed ``d = (F, zF)``.

        ``L`` and ``V`` are the grid values of each axis (two values: the box corners). Each vertex
        is :meth:`linearize` at one grid point (with its affine term); the scheduler is the
        multilinear interpolation over the grid on ``rho = u`` (absolute ``(L, V)``).

        Parameters
        ----------
        L, V : array_like
            Grid values of reflux and boilup (kmol/min); two values each give the box corners.
        d : array_like, shape (2,)
            ``(F, zF)``, fixed.
        measured : sequence of int, optional
            Measured trays, from 1 (default :meth:`default_measured`).

        Raises
        ------
        ModelError
            If a grid point is infeasible (needs ``L < V < L + F``).
        """
        Ls = np.unique(as_array("L", np.atleast_1d(L), ndim=1))
        Vs = np.unique(as_array("V", np.atleast_1d(V), ndim=1))
        da = as_array("d", d, shape=(2,))
        points = [(a, b) for a in Ls for b in Vs]
        for a, b in points:
            if not a < b < a + da[0]:
                raise ModelError(f"grid point (L, V) = ({a}, {b}) is infeasible: need L < V < L + F = {a + da[0]}")
        vs = [self.linearize((a, b), da, measured=measured) for a, b in points]
        sched = MultilinearScheduler(np.array(points), signals=[("u", 0), ("u", 1)])
        poly = PolytopicSystem.from_vertices(vs, scheduler=sched)
        poly.metadata = {"points": np.array(points), "steady_states": np.array([v.metadata["x"] for v in vs]), "d": da}
        return poly

    def __reduce__(self) -> tuple:  # pickled as its parameters (the compiled core is rebuilt)
        return (ReducedColumn, (self.column, list(self.dynamic_trays)))

    def __repr__(self) -> str:
        return f"ReducedColumn(trays={self.trays}, dynamic_trays={self.dynamic_trays})"


@dataclass(frozen=True)
class ModelComparison:
    """Open-loop trajectories of the full, reduced and LPV models on the same inputs (paper's Fig. 3).

    Attributes
    ----------
    t : ndarray, shape (T,)
        Recording times (min).
    full, reduced, lpv : ndarray, shape (T, N)
        Tray compositions of each model.
    rms, peak : dict
        RMS and peak deviation of the ``"reduced"`` and ``"lpv"`` models from the full one.
    """

    t: Array
    full: Array
    reduced: Array
    lpv: Array
    rms: dict
    peak: dict


def compare_models(
    reduced: ReducedColumn,
    polytope: PolytopicSystem,
    *,
    t_end: float,
    dt: float,
    u: SignalLike,
    d: SignalLike,
    x0: ArrayLike | None = None,
    record_every: int = 1,
) -> ModelComparison:
    """Simulates the full nonlinear column, the reduced nonlinear (DAE) column and the LPV model
    (with its affine terms, in absolute variables) on the same inputs from the same start, and
    measures the reduced and LPV models against the full one (RMS and peak over all trays and
    samples). ``x0`` defaults to the steady state at the first input sample.

    Parameters
    ----------
    reduced : ReducedColumn
        The reduced column (its ``.column`` is the full one).
    polytope : PolytopicSystem
        The LPV model, in absolute variables (e.g. :meth:`ReducedColumn.polytope`).
    t_end, dt : float
        Horizon and RK4 step (min).
    u, d : array_like or callable
        Inputs ``(L, V)`` and disturbances ``(F, zF)``, as in :meth:`Column.integrate`.
    x0 : array_like, optional
        Common initial state.
    record_every : int
        Record every k-th step.

    Examples
    --------
    >>> import puio
    >>> col = puio.Column(5, 3, 0.5, puio.ConstantVolatility(2.0))
    >>> red = col.reduce()
    >>> poly = red.polytope(L=(1.4, 1.6), V=(1.9, 2.1), d=(1.0, 0.5))
    >>> step = lambda t: [1.5 if t < 5 else 1.55, 2.0]
    >>> cmp = puio.compare_models(red, poly, t_end=20.0, dt=0.01, u=step, d=[1.0, 0.5], record_every=100)
    >>> cmp.full.shape, bool(0 < cmp.rms["lpv"] < 1e-2), bool(0 < cmp.rms["reduced"] < 1e-2)
    ((21, 5), True, True)
    """
    from .simulate import simulate

    col = reduced.column
    _, dt, n = step_grid(t_end, dt)
    k = record_every_arg(record_every, n)
    us = sample("u", u, width=2, n_steps=n, dt=dt)
    ds = sample("d", d, width=2, n_steps=n, dt=dt)
    x0a = col.steady_state(us[0], ds[0]) if x0 is None else col._x(x0, "x0")
    t, xf = col.integrate(x0a, t_end=t_end, dt=dt, u=us, d=ds, record_every=k)
    _, xr = reduced.integrate(x0a, t_end=t_end, dt=dt, u=us, d=ds, record_every=k)
    xl = simulate(polytope, t_end=t_end, dt=dt, u=us, d=ds, x0=x0a, record_every=k).x
    assert xl is not None
    rms = {name: float(np.sqrt(np.mean((x - xf) ** 2))) for name, x in (("reduced", xr), ("lpv", xl))}
    peak = {name: float(np.max(np.abs(x - xf))) for name, x in (("reduced", xr), ("lpv", xl))}
    return ModelComparison(t, xf, xr, xl, rms, peak)
