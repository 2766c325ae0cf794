"""The N-tray binary distillation column (paper eq. (27)/(28)).

Trays are numbered 1..N from the top in the API (1 = total condenser, N = reboiler, a
theoretical tray) and indexed 0..N-1 in arrays. Inputs ``u = (L, V)`` (reflux, boil-up),
disturbances ``d = (F, zF)`` (feed flow, light fraction of the saturated-liquid feed), constant
molar overflow: ``L`` above the feed tray, ``L + F`` from it down, ``D = V - L``,
``B = L + F - V``. Units: minutes, kmol, kmol/min, mole fractions of the light component.

The arguments are checked by the checks every column model shares (:mod:`puio.column.profile`),
the steady state is solved by :mod:`puio.column.steady_state`, and :meth:`Column.reduce` builds
the descriptor model of :mod:`puio.column.reduced`.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import scipy.linalg as sla
from numpy.typing import ArrayLike, NDArray

from .. import _core
from .._util.memory import check_fits
from .._util.validate import as_array, integer
from ..errors import ArgumentError, ConvergenceError, DimensionError, ModelError, PuioError
from ..simulation import driver as _run
from ..simulation.result import SimulationResult
from ..simulation.signals import SignalLike
from ..simulation.step_size import check_step as _check_dt
from .feasibility import first_infeasible
from .operating_point import OperatingPoint, operating_point
from .profile import MAX_FLOW, check_disturbances, check_inputs, check_profile
from .reduced import ReducedColumn
from .steady_state import pseudo_transient
from .vle import ConstantVolatility, ModifiedRaoult

__all__ = ["Column"]

Vle = ConstantVolatility | ModifiedRaoult


class Column:
    """An N-tray binary distillation column with constant molar overflow.

    Parameters
    ----------
    trays : int
        Number of trays N >= 3, condenser and reboiler included.
    feed_tray : int
        Feed tray, counted from 1 at the condenser: ``2 <= feed_tray <= N - 1``.
    holdup : float or array_like
        Liquid holdup in kmol, one value for all trays or one per tray (each > 0).
    vle : ConstantVolatility or ModifiedRaoult
        Vapour–liquid equilibrium of the mixture.

    Raises
    ------
    ArgumentError
        If any argument is out of range (the message names it).

    Examples
    --------
    >>> col = Column(5, 3, 0.5, ConstantVolatility(1.5))
    >>> col.rhs([0.9, 0.7, 0.5, 0.3, 0.1], u=[2.0, 2.5], d=[1.0, 0.5]).shape
    (5,)
    """

    def __init__(self, trays: int, feed_tray: int, holdup: ArrayLike, vle: Vle) -> None:
        self.trays = integer("trays", trays, minimum=3, maximum=100_000)
        self.feed_tray = integer("feed_tray", feed_tray, minimum=2, maximum=self.trays - 1)
        h = as_array("holdup", np.atleast_1d(holdup), ndim=1)
        if h.size not in (1, self.trays):
            raise DimensionError(f"`holdup` must be a scalar or {self.trays} values, got {h.size}")
        if np.any(h <= 0):
            raise ArgumentError(f"`holdup` must be > 0 on every tray, got min {h.min()}")
        self.holdup = np.broadcast_to(h, (self.trays,)).copy()
        self.holdup.setflags(write=False)
        if not isinstance(vle, (ConstantVolatility, ModifiedRaoult)):
            raise ArgumentError(f"`vle` must be a puio VLE model (ConstantVolatility or ModifiedRaoult), got {vle!r}")
        self.vle = vle
        self._core = _core.Column(self.trays, self.feed_tray - 1, self.holdup, vle.core)

    def __reduce__(self) -> tuple:  # pickled as its parameters (the compiled core is rebuilt)
        return (Column, (self.trays, self.feed_tray, np.array(self.holdup), self.vle))

    def __repr__(self) -> str:
        h = self.holdup
        if np.all(h == h[0]):
            hs = repr(float(h[0]))
        elif h.size <= 6:
            hs = repr(h.tolist())
        else:
            hs = f"[{', '.join(repr(float(v)) for v in h[:3])}, ..., {', '.join(repr(float(v)) for v in h[-2:])}]"
        return f"Column(trays={self.trays}, feed_tray={self.feed_tray}, holdup={hs}, vle={self.vle!r})"

    @property
    def core(self) -> _core.Column:
        """The compiled column of ``puio._core`` (read-only): what :class:`ReducedColumn`, the
        observers and :func:`puio.simulate` hand to the compiled loop."""
        return self._core

    def _point(
        self, x: ArrayLike, u: ArrayLike, d: ArrayLike
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """``(x, u, d)`` checked (by the shared checks of :mod:`puio.column.profile`)."""
        return check_profile("x", x, self.trays), check_inputs(u), check_disturbances(d)

    # --- the model -------------------------------------------------------------------------
    def rhs(self, x: ArrayLike, u: ArrayLike, d: ArrayLike) -> NDArray[np.float64]:
        """Time derivative ``x' = f(x, u, d)`` of the tray compositions (1/min).

        Parameters
        ----------
        x : array_like, shape (N,)
            Liquid light-component fractions, condenser first.
        u : array_like, shape (2,)
            ``(L, V)`` in kmol/min.
        d : array_like, shape (2,)
            ``(F, zF)``: feed in kmol/min and its light fraction.

        Returns
        -------
        ndarray, shape (N,)

        Examples
        --------
        >>> col = Column(3, 2, 1.0, ConstantVolatility(2.0))
        >>> col.rhs([0.5, 0.5, 0.5], [1.0, 1.5], [1.0, 0.5]).round(4).tolist()
        [0.25, 0.0, -0.25]
        """
        return self._core.rhs(*self._point(x, u, d))

    def balances(self, x: ArrayLike, u: ArrayLike, d: ArrayLike) -> NDArray[np.float64]:
        """Tray balances ``g = M x'`` (kmol/min): the right-hand sides before division by the holdups.

        Parameters
        ----------
        x : array_like, shape (N,)
            Liquid light-component fractions, condenser first.
        u, d : array_like, shape (2,)
            ``(L, V)`` and ``(F, zF)``, as in :meth:`rhs`.

        Examples
        --------
        >>> col = Column(3, 2, 2.0, ConstantVolatility(2.0))
        >>> col.balances([0.5, 0.5, 0.5], [1.0, 1.5], [1.0, 0.5]).round(4).tolist()  # holdups do not enter
        [0.25, 0.0, -0.25]
        """
        return self._core.balances(*self._point(x, u, d))[0]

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
        """Integrates the column by fixed-step RK4 in the compiled core (GIL released), through the
        same compiled loop as :func:`puio.simulate` (without an observer).

        Parameters
        ----------
        x0 : array_like, shape (N,)
            Initial compositions, each in [0, 1].
        t_end, dt : float
            Horizon and step in minutes; ``t_end`` must be a whole number of steps.
        u, d : array_like or callable
            Inputs ``(L, V)`` and disturbances ``(F, zF)``: constants, callables of ``t``
            (sampled on the step grid before the loop), or arrays of ``n_steps`` (or
            ``n_steps + 1``) rows. Held constant over each step.
        record_every : int
            Record every k-th step (the initial state is always recorded).
        check_step : bool
            Refuse a ``dt`` at which RK4 is unstable for the column's eigenvalues at the start
            (as :func:`puio.simulate` does).
        progress : bool or callable
            As in :func:`puio.simulate`.

        Returns
        -------
        SimulationResult
            ``t`` of shape ``(n_steps // record_every + 1,)`` and ``x`` of shape ``(len(t), N)``;
            ``y`` has no columns, ``xhat`` and ``dhat`` are None.

        Raises
        ------
        ModelError
            If the first inputs are infeasible (see :meth:`check_operating_point`).
        SimulationError
            ``dt`` too large for RK4 at the start; or, during the run, inputs that become
            infeasible, or a tray leaving [0, 1] by more than 1e-3 (with the time, step, tray and
            likely cause).

        Examples
        --------
        >>> col = Column(5, 3, 0.5, ConstantVolatility(1.5))
        >>> res = col.integrate([0.5] * 5, t_end=1.0, dt=0.01, u=[2.0, 2.5], d=[1.0, 0.5], record_every=50)
        >>> res.t.tolist(), res.x.shape
        ([0.0, 0.5, 1.0], (3, 5))
        """
        g = _run.grid(t_end, dt, u, d, widths=(2, 2), record_every=record_every)
        x = check_profile("x0", x0, self.trays, physical=True)
        ua, da = self.check_operating_point(g.u[0], g.d[0])
        if check_step:
            _check_dt(g.dt, self.step_eigenvalues(np.clip(x, 0, 1), ua, da), "column (eigenvalues at the start)")
        C = np.zeros((0, self.trays))
        return _run.run(self._core, g, x, C=C, progress=progress, info=dict(plant="Column", observer=None))

    def check_operating_point(self, u: ArrayLike, d: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """``(u, d)`` checked for feasibility: ``L > 0``, ``F > 0``, ``L < V < L + F``, ``zF`` in [0, 1].

        Parameters
        ----------
        u, d : array_like, shape (2,)
            ``(L, V)`` and ``(F, zF)``, as in :meth:`rhs`.

        Raises
        ------
        ModelError
            Naming the violated condition (``D = V - L <= 0`` or ``B = L + F - V <= 0``, ...).
        """
        ua, da = check_inputs(u), check_disturbances(d)
        (L, V), (F, zF) = ua, da
        if max(L, V, F) > MAX_FLOW:
            raise ModelError(
                f"flows above {MAX_FLOW:g} kmol/min are outside any column (and overflow the arithmetic): "
                f"got L = {L}, V = {V}, F = {F}; rescale the units"
            )
        bad = first_infeasible(L, V, F, zF)
        if bad is not None:
            raise ModelError(f"infeasible operating point: {bad[1]}, got L = {L}, V = {V}, F = {F}, zF = {zF}")
        return ua, da

    def jacobian(self, x: ArrayLike, u: ArrayLike, d: ArrayLike) -> NDArray[np.float64]:
        """Analytic Jacobian ``df/dx`` (tridiagonal, returned dense), shape (N, N).

        Parameters
        ----------
        x : array_like, shape (N,)
            Liquid light-component fractions, condenser first.
        u, d : array_like, shape (2,)
            ``(L, V)`` and ``(F, zF)``, as in :meth:`rhs`.

        Raises
        ------
        ArgumentError
            If the dense matrix would not fit in the available memory (checked before
            allocating; e.g. 100000 trays need 80 GB).

        Examples
        --------
        >>> col = Column(5, 3, 0.5, ConstantVolatility(1.5))
        >>> J = col.jacobian([0.9, 0.7, 0.5, 0.3, 0.1], [2.0, 2.5], [1.0, 0.5])
        >>> bool(np.all(np.triu(J, 2) == 0) and np.all(np.tril(J, -2) == 0))
        True
        """
        bands, _, _ = self._core.balance_jacobians(*self._point(x, u, d))
        return self._dense(bands / self.holdup, "`Column.jacobian`")

    def balance_jacobians(self, x: ArrayLike, u: ArrayLike, d: ArrayLike):
        """``(dg/dx, dg/du, dg/dd)`` of the tray balances ``g = M x'``: shapes (N, N), (N, 2), (N, 2).

        Parameters
        ----------
        x : array_like, shape (N,)
            Liquid light-component fractions, condenser first.
        u, d : array_like, shape (2,)
            ``(L, V)`` and ``(F, zF)``, as in :meth:`rhs`.

        Raises
        ------
        ArgumentError
            If the dense ``dg/dx`` would not fit in the available memory (checked before allocating).
        """
        bands, du, dd = self._core.balance_jacobians(*self._point(x, u, d))
        return self._dense(bands, "`Column.balance_jacobians`"), du, dd

    def _dense(self, bands: NDArray[np.float64], what: str) -> NDArray[np.float64]:
        """The dense ``N x N`` tridiagonal matrix of ``bands`` (rows lower, diag, upper), once it is
        known to fit in memory."""
        n = self.trays
        check_fits(
            f"{what} of {n} trays (a dense {n} x {n} matrix)",
            8.0 * n * n,
            "use fewer trays (the compiled simulation itself needs only O(N) memory)",
        )
        J = np.zeros((n, n))
        i = np.arange(n)
        J[i, i] = bands[1]
        J[i[1:], i[:-1]] = bands[0, 1:]
        J[i[:-1], i[1:]] = bands[2, :-1]
        return J

    def step_eigenvalues(self, x: ArrayLike, u: ArrayLike, d: ArrayLike) -> NDArray[Any]:
        """The extreme eigenvalues of ``df/dx`` at ``(x, u, d)``: what the RK4 step check of
        :meth:`integrate` and :func:`puio.simulate` gives :func:`puio.rk4_max_step`.

        Computed in O(N) memory: the Jacobian is tridiagonal with off-diagonal products >= 0 (the
        paper's Theorem 1), so it is similar to a symmetric tridiagonal matrix
        (``e_p = sqrt(upper_p lower_{p+1})``); should a product be negative, all the eigenvalues of
        the dense Jacobian are returned instead.

        Parameters
        ----------
        x : array_like, shape (N,)
            Liquid light-component fractions, condenser first.
        u, d : array_like, shape (2,)
            ``(L, V)`` and ``(F, zF)``, as in :meth:`rhs`.

        Returns
        -------
        ndarray
            The smallest and the largest eigenvalue (real), or every eigenvalue (complex).

        Examples
        --------
        >>> col = Column(5, 3, 0.5, ConstantVolatility(1.5))
        >>> lo, hi = col.step_eigenvalues([0.9, 0.7, 0.5, 0.3, 0.1], [2.0, 2.5], [1.0, 0.5])
        >>> bool(lo < hi < 0)
        True
        """
        bands, _, _ = self._core.balance_jacobians(*self._point(x, u, d))
        f = bands / self.holdup
        prod = f[2, :-1] * f[0, 1:]
        if np.any(prod < 0):  # not symmetrisable: the dense eigenvalues (memory checked)
            return np.asarray(np.linalg.eigvals(self._dense(f, "the RK4 step check")), dtype=np.complex128)
        lo, hi = (
            sla.eigvalsh_tridiagonal(f[1], np.sqrt(prod), select="i", select_range=(k, k))[0]
            for k in (0, self.trays - 1)
        )
        return np.array([lo, hi])

    def steady_state(
        self, u: ArrayLike, d: ArrayLike, *, x0: ArrayLike | None = None, tol: float = 1e-12, max_iter: int = 500
    ) -> NDArray[np.float64]:
        """The unique steady state ``f(x, u, d) = 0`` (paper's Theorem 1 (ii)).

        Pseudo-transient continuation: implicit-Euler steps ``(I/tau - J) dx = f`` on the analytic
        Jacobian, with ``tau`` growing as the residual falls (so it ends as Newton's method). The
        column is globally stable (Theorem 1 (iii)), so small ``tau`` always makes progress and the
        iteration cannot fail inside the feasible region.

        Parameters
        ----------
        u, d : array_like, shape (2,)
            ``(L, V)`` and ``(F, zF)``; must satisfy ``L < V < L + F``, ``zF`` in [0, 1].
        x0 : array_like, optional
            Starting profile (default: ``zF`` on every tray; tried too when the given start fails).
        tol : float
            Bound on ``max |g_p|`` (kmol/min), relative to ``F``. On long, very pure columns the
            Newton iteration can stall at a round-off floor above ``tol``; a floor below
            ``1e-8 F`` is accepted (e.g. 2.6e-10 for 161 trays of the benchmark column).
        max_iter : int
            Iterations of the continuation (and again after the integration fallback).

        Raises
        ------
        ModelError
            If the operating point is infeasible.
        ConvergenceError
            If the residual does not reach ``tol`` in ``max_iter`` iterations.
        ArgumentError
            If its dense Newton matrices would not fit in the available memory (checked first).

        Examples
        --------
        >>> col = Column(41, 21, 0.5, ConstantVolatility(1.5))
        >>> x = col.steady_state([2.70629, 3.20629], [1.0, 0.5])
        >>> round(float(x[0]), 4), round(float(x[-1]), 4)
        (0.99, 0.01)
        """
        ua, da = self.check_operating_point(u, d)
        n = self.trays
        check_fits(
            f"`Column.steady_state` of {n} trays (its Newton iteration on dense {n} x {n} matrices)",
            4 * 8.0 * n * n,
            "use fewer trays",
        )
        cold = np.full(self.trays, da[1])
        x = cold if x0 is None else np.clip(check_profile("x0", x0, self.trays), 0, 1)
        # from the given start, then (if it was given and failed) from the feed composition on every tray
        for start in (x,) if x0 is None else (x, cold):
            try:
                return pseudo_transient(self._core, self.holdup, start, ua, da, tol, max_iter)
            except ConvergenceError:
                pass
        # Fallback: the column is globally attracting (Theorem 1 (iii)); integrate towards the
        # steady state with the compiled RK4 for many residence times, then polish.
        # The step: RK4's real-axis limit (2.78) over a Gershgorin bound of the Jacobian that holds at
        # every profile on the way (the VLE's largest slope over [0, 1]), with a margin.
        slope = float(np.max(self.vle.equilibrium(np.linspace(0.0, 1.0, 201))[1]))
        rate = float(np.max(2.0 * (ua[0] + da[0] + ua[1] * slope) / self.holdup))
        dt = 2.0 / rate
        flows = min(ua[1] - ua[0], ua[0] + da[0] - ua[1])
        steps = int(min(2e6, max(1e3, 30 * self.holdup.sum() / flows / dt)))
        try:
            xs = np.asarray(self.integrate(x, t_end=steps * dt, dt=dt, u=ua, d=da, record_every=steps).x)
        except PuioError as exc:
            raise ConvergenceError(
                f"steady state of (L, V) = {ua.tolist()}, (F, zF) = {da.tolist()} not found: the continuation did not "
                f"converge, and integrating towards it failed ({exc})"
            ) from None
        return pseudo_transient(self._core, self.holdup, np.clip(xs[-1], 0.0, 1.0), ua, da, tol, max_iter)

    def reduce(
        self,
        dynamic_trays: ArrayLike | str | None = None,
        *,
        measured: Sequence[int] | None = None,
        output: str = "composition",
    ) -> ReducedColumn:
        """The singular-perturbation (descriptor) model with the given trays kept dynamic.

        See :class:`puio.ReducedColumn` for how the holdups are aggregated. With ``measured``
        (a few sensors) the default is the compartment model: the sensor trays, the feed tray and
        both ends dynamic, each carrying the holdup of its section; the nonlinear observer
        eliminates the other trays inside its model (docs: "A real column with four temperature
        sensors").

        Parameters
        ----------
        dynamic_trays : array_like of int or "all", optional
            Trays (counted from 1 at the top) that stay dynamic (``"all"``: every tray); default:
            condenser, feed tray, reboiler, as in the paper's eq. (29), and the ``measured`` trays.
        measured : sequence of int, optional
            Trays with a sensor (from 1); default: the algebraic trays.
        output : {"composition", "temperature"}
            What the sensors read: mole fractions, or bubble-point temperatures (the unit of the
            VLE's Antoine constants, degC for :func:`puio.ethanol_water`).

        Examples
        --------
        >>> red = Column(5, 3, 0.5, ConstantVolatility(1.5)).reduce()
        >>> red.dynamic_trays, np.diag(red.E).tolist()
        ([1, 3, 5], [0.75, 0.0, 1.0, 0.0, 0.75])
        """
        return ReducedColumn(self, dynamic_trays, measured=measured, output=output)

    # --- operating points from specifications (puio.column.operating_point) -------------------
    def operating_point(
        self, *, d: ArrayLike, xD: float | None = None, xB: float | None = None, D: float | None = None, **options: Any
    ) -> OperatingPoint:
        """The ``(L, V)`` and steady state meeting two of ``xD``, ``xB``, ``D``; see
        :func:`puio.column.operating_point.operating_point` (the errors of unreachable specifications).

        Parameters
        ----------
        d : array_like, shape (2,)
            The feed ``(F, zF)``.
        xD, xB : float, optional
            Light fractions of the distillate and of the bottoms.
        D : float, optional
            Distillate rate ``V - L``, in (0, F).
        **options
            ``L0``, ``rtol``, ``max_reflux``, ``max_iter`` of the solver.

        Examples
        --------
        >>> col = Column(41, 21, 0.5, ConstantVolatility(1.5))
        >>> col.operating_point(d=[1.0, 0.5], xD=0.99, D=0.5).u.round(4).tolist()
        [2.7063, 3.2063]
        """
        return operating_point(self, d=d, xD=xD, xB=xB, D=D, **options)
