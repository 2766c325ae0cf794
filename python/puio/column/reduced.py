"""Singular-perturbation reduction of the column to a descriptor model, and its linearisation
into descriptor systems and polytopic LPV models.

A :class:`ReducedColumn` uses only the public side of its :class:`~puio.Column` (``core``, the
balances and their Jacobians, steady states, :meth:`~puio.Column.check_operating_point`) and the
shared argument checks of :mod:`puio.column.profile`. So the import goes one way:
:mod:`puio.column.model` imports this module (:meth:`Column.reduce` builds a ReducedColumn), and
this module imports it for annotations only.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .. import _core
from .._util.memory import check_fits
from .._util.validate import as_array, integer_like
from ..errors import ArgumentError, ModelError
from ..simulation import driver as _run
from ..simulation.result import SimulationResult
from ..simulation.signals import SignalLike
from ..simulation.step_size import check_step as _check_dt
from ..systems.descriptor import DescriptorSystem
from ..systems.polytopic import MultilinearScheduler, PolytopicSystem
from .measurements import check_output, tray_list
from .profile import check_disturbances, check_inputs, check_profile

if TYPE_CHECKING:  # annotations only: nothing of model.py is used at run time (model.py imports this module)
    from .model import Column

__all__ = ["ReducedColumn", "aggregate_holdups"]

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
    dynamic_trays : array_like of int or "all", optional
        Trays (from 1) that stay dynamic; ``"all"``: every tray. Default: condenser, feed tray,
        reboiler, and the ``measured`` trays when given (the compartment model of a few sensors).
    measured : sequence of int, optional
        The trays with a sensor (from 1): the default output of :meth:`linearize` and of the
        observer designs. Default: the algebraic trays (the paper's choice).
    output : {"composition", "temperature"}
        What the sensors read: the light-component mole fraction, or the bubble-point temperature
        of the tray (in the temperature unit of the VLE's Antoine constants: degC for
        :func:`puio.ethanol_water`). Temperatures need a :class:`puio.ModifiedRaoult` VLE and the
        nonlinear observer (:func:`puio.design_observer` with ``region=``).

    Examples
    --------
    >>> import puio
    >>> red = puio.Column(5, 3, 0.5, puio.ConstantVolatility(1.5)).reduce()
    >>> sys = red.linearize([2.0, 2.5], [1.0, 0.5])
    >>> sys.rank_E, sys.C.tolist()
    (3, [[0.0, 1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0, 0.0]])
    """

    def __init__(
        self,
        column: Column,
        dynamic_trays: ArrayLike | str | None = None,
        *,
        measured: Sequence[int] | None = None,
        output: str = "composition",
    ) -> None:
        if not isinstance(getattr(column, "core", None), _core.Column):
            raise ArgumentError("`column` must be a puio.Column")
        n = column.trays
        self.output = check_output(output, column.vle)
        self.measured = None if measured is None else tray_list("measured", measured, n)
        if isinstance(dynamic_trays, str):
            if dynamic_trays != "all":
                raise ArgumentError(f"`dynamic_trays` must be tray numbers or 'all', got {dynamic_trays!r}")
            dyn = list(range(1, n + 1))
        elif dynamic_trays is None:
            dyn = sorted({1, column.feed_tray, n, *(self.measured or [])})
        else:
            raw = np.atleast_1d(np.asarray(dynamic_trays, dtype=object)).ravel()
            dyn = [integer_like("dynamic_trays", v, minimum=1, maximum=n) for v in raw]
            if len(set(dyn)) != len(dyn) or not dyn:
                raise ArgumentError(f"`dynamic_trays` must be distinct tray numbers in 1..{n}, got {list(raw)}")
        self.column = column
        self.dynamic_trays = sorted(dyn)
        check_fits(f"a ReducedColumn of {n} trays (its dense {n} x {n} E)", 8.0 * n * n, "use fewer trays")
        self.E = np.diag(aggregate_holdups(column.holdup, [p - 1 for p in self.dynamic_trays]))
        self.E.setflags(write=False)
        self._core = _core.ReducedColumn(column.core, np.diag(self.E).copy())

    @property
    def core(self) -> _core.ReducedColumn:
        """The compiled reduced column of ``puio._core`` (read-only): what the observers and
        :func:`puio.simulate` hand to the compiled loop."""
        return self._core

    @property
    def trays(self) -> int:
        return self.column.trays

    @property
    def algebraic_trays(self) -> list[int]:
        return [p for p in range(1, self.trays + 1) if p not in self.dynamic_trays]

    def default_measured(self) -> list[int]:
        """The ``measured`` trays given to :meth:`Column.reduce`, else the algebraic trays (on 5
        trays: 2 and 4, the paper's choice).

        The paper's PI observer of the descriptor model needs impulse observability,
        ``rank [E; C] = n``: every algebraic tray measured or made dynamic. The nonlinear observer
        also takes fewer sensors: it eliminates the unmeasured algebraic trays inside its model.
        """
        return list(self.measured) if self.measured is not None else self.algebraic_trays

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

    def balance_jacobian(self, x: ArrayLike, u: ArrayLike, d: ArrayLike) -> Array:
        """``dg/dx`` of the tray balances ``g`` of ``E x' = g`` (tridiagonal, dense; the ``A`` of
        :meth:`linearize`), not the ``df/dx`` of the state derivative that :meth:`Column.jacobian` returns.

        Parameters
        ----------
        x : array_like, shape (N,)
            Tray compositions, condenser first.
        u, d : array_like, shape (2,)
            ``(L, V)`` and ``(F, zF)``, as in :meth:`Column.rhs`.

        Examples
        --------
        >>> import puio
        >>> col = puio.Column(5, 3, 0.5, puio.ConstantVolatility(1.5))
        >>> x, u, d = [0.9, 0.7, 0.5, 0.3, 0.1], [2.0, 2.5], [1.0, 0.5]
        >>> dg_dx = col.reduce().balance_jacobian(x, u, d)
        >>> bool(np.allclose(dg_dx, col.holdup[:, None] * col.jacobian(x, u, d)))  # g = M f
        True
        """
        return self.column.balance_jacobians(x, u, d)[0]

    def kvalue_form(self, x: ArrayLike, u: ArrayLike, d: ArrayLike) -> tuple[Array, Array, Array]:
        """The paper's "K-value form" ``(A, B, R)`` of the balances at ``(x, u, d)``.

        Each vapour fraction is written ``y_p = K_p x_p`` with the equilibrium ratio
        ``K_p = y_p / x_p`` of the point (``dy/dx`` where ``x_p = 0``), so that
        ``A x + F zF e_f = g(x, u, d)`` holds exactly at ``x`` (``e_f`` the feed tray): ``A`` is
        not the Jacobian ``dg/dx`` (:meth:`balance_jacobian`) but the state matrix the paper prints
        for its vertices. ``B = dg/du`` and ``R = dg/dd`` at the point (as in :meth:`linearize`).
        See :func:`puio.examples.paper_points` for the points of the paper's matrices.

        Parameters
        ----------
        x : array_like, shape (N,)
            Tray compositions, condenser first, in [0, 1]; any point, not only a steady state.
        u, d : array_like, shape (2,)
            ``(L, V)`` and ``(F, zF)``, as in :meth:`Column.rhs`.

        Returns
        -------
        (ndarray, ndarray, ndarray)
            ``A`` (N, N), tridiagonal; ``B`` (N, 2); ``R`` (N, 2).

        Raises
        ------
        ArgumentError
            If ``x`` is not in [0, 1] or ``u``, ``d`` have the wrong shape.

        Examples
        --------
        >>> import puio
        >>> red = puio.Column(5, 3, 0.5, puio.ConstantVolatility(1.5)).reduce()
        >>> x, u, d = np.array([0.9, 0.7, 0.5, 0.3, 0.1]), [2.0, 2.5], [1.0, 0.5]
        >>> A, B, R = red.kvalue_form(x, u, d)
        >>> g = A @ x
        >>> g[2] += 1.0 * 0.5  # F zF on the feed tray
        >>> bool(np.allclose(g, red.balances(x, u, d)))
        True
        """
        col = self.column
        xa = check_profile("x", x, self.trays, physical=True)
        ua, da = check_inputs(u), check_disturbances(d)
        y, slope, _ = col.vle.equilibrium(xa)
        K = np.where(xa > 1e-12, y / np.maximum(xa, 1e-300), slope)
        L, V = float(ua[0]), float(ua[1])
        F = float(da[0])
        n, f = self.trays, col.feed_tray - 1
        A = np.zeros((n, n))
        for p in range(n):
            if p < n - 1:
                A[p, p + 1] += V * K[p + 1]  # vapour from below
            if p > 0:
                A[p, p] -= V * K[p]  # vapour leaving (the condenser's x1 leaves as L + D = V instead)
                A[p, p - 1] += L if p <= f else L + F  # liquid from above
            if p == 0:
                A[p, p] -= V
            elif p == n - 1:
                A[p, p] -= L + F - V  # bottoms
            else:
                A[p, p] -= L if p < f else L + F  # liquid leaving
        _, B, R = col.balance_jacobians(xa, ua, da)
        return A, B, R

    def step_eigenvalues(self, x: ArrayLike, u: ArrayLike, d: ArrayLike) -> NDArray[Any]:
        """The finite poles of the linearisation at the full state ``x`` (its algebraic trays
        solved, see :meth:`solve_algebraic`): what the RK4 step check of :meth:`integrate` and
        :func:`puio.simulate` gives :func:`puio.rk4_max_step`.

        Parameters
        ----------
        x : array_like, shape (N,)
            Tray compositions, condenser first, algebraic trays solved.
        u, d : array_like, shape (2,)
            ``(L, V)`` and ``(F, zF)``, as in :meth:`Column.rhs`.

        Returns
        -------
        ndarray of complex
            The finite generalized eigenvalues of ``(dg/dx, E)``, sorted by real part.
        """
        zeros = np.zeros((self.trays, 1))
        jac = self.balance_jacobian(x, u, d)
        return DescriptorSystem(self.E, jac, zeros, zeros, np.eye(self.trays)).finite_poles()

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
        return self._core.solve_algebraic(check_profile("x", x, self.trays), check_inputs(u), check_disturbances(d))

    def integrate(
        self,
        x0: ArrayLike,
        *,
        t_end: float,
        dt: float,
        u: SignalLike,
        d: SignalLike,
        record_every: int = 1,
        check_step: bool = True,
        progress: bool | Callable[[int], Any] = False,
    ) -> SimulationResult:
        """RK4 of the dynamic trays, the algebraic trays solved at every stage, through the same
        compiled loop as :func:`puio.simulate` (without an observer).

        Parameters
        ----------
        x0 : array_like, shape (N,)
            Start of the dynamic trays (its algebraic entries are only the first guess), in [0, 1].
        t_end, dt : float
            Horizon and step in minutes; ``t_end`` must be a whole number of steps.
        u, d : array_like or callable
            As in :meth:`puio.Column.integrate`.
        record_every : int
            Record every k-th step (the initial state is always recorded).
        check_step : bool
            Refuse a ``dt`` at which RK4 is unstable for the model's finite poles at the start
            (as :func:`puio.simulate` does).
        progress : bool or callable
            As in :func:`puio.simulate`.

        Returns
        -------
        SimulationResult
            With ``x`` the full tray states (algebraic trays solved).

        Raises
        ------
        ModelError
            If the first inputs are infeasible (see :meth:`puio.Column.check_operating_point`).
        SimulationError
            As :meth:`puio.Column.integrate`.
        """
        g = _run.grid(t_end, dt, u, d, widths=(2, 2), record_every=record_every)
        x = check_profile("x0", x0, self.trays, physical=True)
        ua, da = self.column.check_operating_point(g.u[0], g.d[0])
        if check_step:
            xs = self.solve_algebraic(np.clip(x, 0, 1), ua, da)
            _check_dt(g.dt, self.step_eigenvalues(xs, ua, da), "reduced column (finite poles at the start)")
        C = np.zeros((0, self.trays))
        return _run.run(self._core, g, x, C=C, progress=progress, info=dict(plant="ReducedColumn", observer=None))

    def _output_matrix(self, measured: Sequence[int] | None) -> Array:
        meas = (
            self.default_measured()
            if measured is None
            else [integer_like("measured", m, minimum=1, maximum=self.trays) for m in measured]
        )
        if not meas:
            raise ArgumentError("`measured` must name at least one tray")
        C = np.zeros((len(meas), self.trays))
        C[np.arange(len(meas)), np.asarray(meas) - 1] = 1.0
        return C

    def linearize(self, u: ArrayLike, d: ArrayLike, *, measured: Sequence[int] | None = None) -> DescriptorSystem:
        """The descriptor system ``E x' = A x + B u + R d + offset`` at the steady state of ``(u, d)``.

        ``A = dg/dx``, ``B = dg/du``, ``R = dg/dd`` there, and ``offset = -(A x + B u + R d)`` so that
        the model is right in absolute variables. ``measured`` lists the measured trays
        (from 1; default :meth:`default_measured`). The steady state is in ``.metadata``.

        Parameters
        ----------
        u, d : array_like, shape (2,)
            The operating point ``(L, V)``, ``(F, zF)``.
        measured : sequence of int, optional
            Measured trays, from 1.
        """
        if self.output != "composition":
            raise ArgumentError(
                "the linearised (LPV) model measures compositions; this reduced column's sensors read "
                f"{self.output}s: design the nonlinear observer instead, puio.design_observer(reduced, region=...)"
            )
        ua, da = self.column.check_operating_point(u, d)
        xs = self.steady_state(ua, da)
        A, B, R = self.column.balance_jacobians(xs, ua, da)
        offset = -(A @ xs + B @ ua + R @ da)
        sys = DescriptorSystem(self.E, A, B, R, self._output_matrix(measured), offset)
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
        n = self.trays
        check_fits(
            f"`polytope` over {len(points)} grid points of {n} trays ({len(points)} dense {n} x {n} matrices, twice)",
            16.0 * len(points) * n * n,
            "use fewer grid points or trays",
        )
        vs = [self.linearize((a, b), da, measured=measured) for a, b in points]
        sched = MultilinearScheduler(np.array(points), signals=[("u", 0), ("u", 1)])
        poly = PolytopicSystem.from_vertices(vs, scheduler=sched)
        poly.metadata = {"points": np.array(points), "steady_states": np.array([v.metadata["x"] for v in vs]), "d": da}
        return poly

    def __reduce__(self) -> tuple:  # pickled as its parameters (the compiled core is rebuilt)
        return (_rebuild, (self.column, list(self.dynamic_trays), self.measured, self.output))

    def __repr__(self) -> str:
        extra = "" if self.measured is None else f", measured={self.measured}, output={self.output!r}"
        return f"ReducedColumn(trays={self.trays}, dynamic_trays={self.dynamic_trays}{extra})"


def _rebuild(column: Column, dynamic_trays: list[int], measured: list[int] | None, output: str) -> ReducedColumn:
    return ReducedColumn(column, dynamic_trays, measured=measured, output=output)
