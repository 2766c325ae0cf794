"""The nonlinear PI unknown-input observer of a column, and its design over a region.

The observer runs the column model itself (design.md section 5)::

    xhat  = clip(z + M y)
    z'    = U g(xhat, u, dhat) + K (y - C xhat)
    dhat' = Phi (y - C xhat)        (held at the bounds of the region of d: no wind-up)

with ``E x' = g(x, u, d)`` the tray balances (``E`` the holdups of the full column, or the
aggregated holdups of a reduced one, zero on its algebraic trays) and ``U E + M C = I``. Its error
``(e, eps) = (x - xhat, d - dhat)`` obeys, by the mean value theorem row by row,
``(e, eps)' = (Abar(zeta) - Kbar Cbar) (e, eps)`` with ``Abar = [[U J_x, U J_d], [0, 0]]`` at points
``zeta`` between the state and its estimate: a linear system whose matrices are Jacobians of the
model. Two designs, saying what each certifies:

* ``certify="points"`` (default): gains computed at the Jacobians of the steady states of a grid
  over the region (by the Kalman-filter Riccati equation, or by LMI (24) with the disk), scheduled
  over the known inputs ``(L, V)``; a Lyapunov matrix per grid point certifies the frozen error
  dynamics there, and the guarantees also report the frozen decay at Jacobians sampled across the
  region's box of states and inputs.
* ``certify="region"``: one gain and one Lyapunov matrix over a polytope that contains every
  Jacobian of the region (vertices in the flows, the S-procedure with a diagonal multiplier over
  the per-tray VLE slopes and composition terms): certified for every trajectory that stays in the
  region. Feasible for small regions and low decay rates; on the reproduce box it is not (the VLE
  slopes swing too much), and the error says so.

Unlike the polytopic LPV observer (the paper's method), the nonlinear observer has no model error
on the nonlinear plant: the PI observer reads any model error as unknown input, so on a nonlinear
column the LPV observer's ``dhat`` is biased wherever the LPV model is not exact.
"""

from __future__ import annotations

import itertools
import time
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.linalg as sla
from numpy.typing import ArrayLike, NDArray

from .. import _core, io
from .._util.memory import check_fits
from .._util.validate import as_array, integer, positive
from ..column.model import Column
from ..column.reduced import ReducedColumn
from ..column.vle import Antoine, ConstantVolatility, ModifiedRaoult, VanLaar
from ..errors import ArgumentError, ConvergenceError, DesignError, PuioError
from ..systems.polytopic import MultilinearScheduler, compiled_scheduler
from .formulation import Formulation, formulation
from .lmi import certify_decay, check_solver, noise_covariance, solve_observer_lmi, solve_region_lmi
from .pi import _guarantees

__all__ = ["Region", "NonlinearObserver", "NonlinearGuarantees", "design_nonlinear_observer"]

Array = NDArray[np.float64]
#: Largest model for which ``certify="region"`` builds its SDP (measured: 11 states 11 s and 0.3 GB,
#: 21 states over 300 s and 5 GB; 41 states made the solver abort on a 32 GB allocation).
MAX_REGION_STATES = 15
Bounds = Sequence[tuple[float, float]]


def _bounds(name: str, value: Any, n: int) -> Array:
    b = as_array(name, value)
    if b.shape != (n, 2):
        raise ArgumentError(f"`{name}` must be {n} pairs (lo, hi), got shape {b.shape}")
    if np.any(b[:, 0] > b[:, 1]):
        raise ArgumentError(f"`{name}`: every pair must have lo <= hi, got {b.tolist()}")
    return b


@dataclass(frozen=True)
class Region:
    """The region an observer is designed for: a box of inputs ``u = (L, V)``, of unknown inputs
    ``d = (F, zF)`` and of tray compositions.

    Parameters
    ----------
    u : sequence of (lo, hi)
        Bounds of ``L`` and ``V`` (kmol/min).
    d : sequence of (lo, hi)
        Bounds of ``F`` (kmol/min) and ``zF``. The unknown-input estimate is held inside them.
    x : sequence of (lo, hi), optional
        Bounds of the tray compositions; default: the steady states over the grid of the input box,
        widened by ``margin`` (and kept in [0, 1]).
    margin : float
        Widening of the default composition bounds (mole fraction).
    grid : int
        Points per axis of the grid of operating points (2: the corners).

    Examples
    --------
    >>> import puio
    >>> reg = puio.Region(u=[(1.1, 1.25), (1.62, 1.76)], d=[(0.9, 1.2), (0.45, 0.55)])
    >>> len(reg.operating_points())
    81
    """

    u: Bounds
    d: Bounds
    x: Bounds | None = None
    margin: float = 0.02
    grid: int = 3

    def __post_init__(self) -> None:
        object.__setattr__(self, "u", _bounds("u", self.u, 2))
        object.__setattr__(self, "d", _bounds("d", self.d, 2))
        if self.x is not None:
            x = as_array("x", self.x)
            if x.ndim != 2 or x.shape[1] != 2 or np.any(x[:, 0] > x[:, 1]):
                raise ArgumentError(f"`x` must be pairs (lo, hi) with lo <= hi, one per tray; got shape {x.shape}")
            object.__setattr__(self, "x", x)
        positive("margin", self.margin, allow_zero=True)
        if not isinstance(self.grid, int) or self.grid < 2:
            raise ArgumentError(f"`grid` must be an integer >= 2, got {self.grid!r}")

    @property
    def centre(self) -> tuple[Array, Array]:
        """``(u, d)`` at the centre of the box."""
        u, d = np.asarray(self.u), np.asarray(self.d)
        return u.mean(axis=1), d.mean(axis=1)

    def operating_points(self) -> list[tuple[Array, Array]]:
        """``(u, d)`` on the ``grid``-point tensor grid of the box."""
        count = self.grid**4
        # each point a tuple of two small arrays (about 300 bytes), then a steady state and a Jacobian
        check_fits(
            f"a Region grid of {self.grid} points per axis ({count} operating points)",
            300.0 * count,
            "use a smaller `grid`",
        )
        axes = [np.linspace(lo, hi, self.grid) for lo, hi in (*np.asarray(self.u), *np.asarray(self.d))]
        return [(np.array(p[:2]), np.array(p[2:])) for p in itertools.product(*axes)]

    def steady_states(self, column: Column) -> tuple[list[tuple[Array, Array]], Array]:
        """The feasible operating points and their steady states (one row each).

        Parameters
        ----------
        column : Column
            The column whose steady states are computed.
        """
        pts: list[tuple[Array, Array]] = []
        xs: list[Array] = []
        for u, d in self.operating_points():
            try:
                column.check_operating_point(u, d)
            except Exception:  # an infeasible corner of the box (e.g. V >= L + F): not a point
                continue
            # warm-started from the previous grid point (fewer iterations); cold, then by continuation
            # from the previous point in four steps of (u, d), when that fails (long azeotropic columns)
            xs.append(_steady_state_near(column, u, d, pts[-1] if pts else None, xs[-1] if xs else None))
            pts.append((u, d))
        if not pts:
            raise DesignError("no point of the region is a feasible operating point (need L < V < L + F)")
        return pts, np.array(xs)

    def composition_bounds(self, column: Column, steady: Array | None = None) -> Array:
        """``(N, 2)`` bounds of the tray compositions: ``x`` if given, else the steady states of
        the grid widened by ``margin``, within [0, 1].

        Parameters
        ----------
        column : Column
            The column.
        steady : ndarray, optional
            Its steady states on the grid (computed if not given).
        """
        if self.x is not None:
            x = np.asarray(self.x)
            if x.shape != (column.trays, 2):
                raise ArgumentError(f"`x` must hold {column.trays} pairs (one per tray), got shape {x.shape}")
            return x
        xs = self.steady_states(column)[1] if steady is None else steady
        lo = np.clip(xs.min(axis=0) - self.margin, 0.0, 1.0)
        hi = np.clip(xs.max(axis=0) + self.margin, 0.0, 1.0)
        return np.column_stack([lo, hi])


def _steady_state_near(
    column: Column, u: Array, d: Array, prev: tuple[Array, Array] | None, x_prev: Array | None
) -> Array:
    """The steady state at ``(u, d)``: from the neighbour's ``x_prev`` (``steady_state`` also tries a
    cold start), or by continuation from the neighbour's ``(u, d)`` (the last failure is raised)."""
    if prev is None or x_prev is None:
        return column.steady_state(u, d)
    try:
        return column.steady_state(u, d, x0=x_prev)
    except PuioError:
        x = x_prev
        for s in (0.25, 0.5, 0.75, 1.0):
            x = column.steady_state(prev[0] + s * (u - prev[0]), prev[1] + s * (d - prev[1]), x0=x)
        return x


@dataclass(frozen=True)
class NonlinearGuarantees:
    """What the nonlinear observer is certified for, recomputed from its matrices.

    Attributes
    ----------
    certified : str
        ``"points"``: the decay and radius hold for the frozen error dynamics at the design
        Jacobians (the steady states of the region's grid), each grid point with its own Lyapunov
        matrix; not for the nonlinear error dynamics between them.
    decay, radius : float
        Certified decay rate and pole-disk radius there (Lyapunov, recomputed from the gains).
    n_design_points : int
        Jacobians the certificate was computed at.
    sampled_decay : ndarray
        The frozen decay ``-max Re eig(Abar - Kbar Cbar)`` at Jacobians sampled across the region's
        box of states, inputs and unknown inputs (not steady states), with the gain scheduled there.
    gain_norm : float
        ``||Kbar||_2`` (largest over the gain schedule).
    """

    certified: str
    decay: float
    radius: float
    n_design_points: int
    sampled_decay: Array
    gain_norm: float

    @property
    def sampled_fraction(self) -> float:
        """Fraction of the sampled Jacobians whose frozen error matrix is stable (decay > 0)."""
        return float(np.mean(self.sampled_decay > 0)) if self.sampled_decay.size else float("nan")


@dataclass(frozen=True)
class NonlinearObserver:
    """A nonlinear PI unknown-input observer of a column; built by :func:`puio.design_observer`
    with a :class:`Column` or :class:`ReducedColumn`.

    Attributes
    ----------
    model : Column or ReducedColumn
        The model the observer runs (its balances ``g``; ``E`` its holdups).
    E, C : ndarray
        ``E`` of ``E x' = g`` on the observer's states, and the output matrix (the measured trays
        of the full state, shape ``(p, N)``).
    U, M : ndarray
        ``U E + M C = I`` on the observer's states (``M = 0`` unless ``formulation`` is
        ``"descriptor"``).
    K, Phi : ndarray, shapes (J, n, p), (J, l, p)
        The gains, one per node of the schedule (``J = 1``: constant gains).
    P : ndarray
        A Lyapunov certificate of the augmented error (the middle node's when scheduled).
    scheduler : MultilinearScheduler or None
        Blends the gains over ``(L, V)`` (None: constant gains).
    region : Region
        The region the gains were designed for.
    d_bounds : ndarray, shape (l, 2)
        The range the unknown-input estimate is held in (the region's ``d``).
    guarantees : NonlinearGuarantees
        What is certified, recomputed from the matrices.
    requested : dict
        The design arguments.
    design_time : float
        Seconds.
    output : {"composition", "temperature"}
        What the sensors read (temperatures in the unit of the VLE's Antoine constants).
    formulation : {"descriptor", "dynamic", "compartment"}
        How the states follow from the sensors (module ``puio.observers.formulation``): every tray a state
        with ``xhat = z + M y`` (``"descriptor"``, every algebraic tray measured) or ``M = 0``
        (``"dynamic"``), or the dynamic trays of a compartment model with its other trays
        eliminated (``"compartment"``).
    """

    model: Column | ReducedColumn
    E: Array
    C: Array
    U: Array
    M: Array
    K: Array
    Phi: Array
    P: Array
    scheduler: MultilinearScheduler | None
    region: Region
    d_bounds: Array
    guarantees: NonlinearGuarantees
    requested: dict = field(default_factory=dict)
    design_time: float = 0.0
    output: str = "composition"
    formulation: str = "descriptor"

    @property
    def column(self) -> Column:
        return self.model if isinstance(self.model, Column) else self.model.column

    @property
    def n_states(self) -> int:
        """Trays estimated (the width of ``xhat``: every tray of the column)."""
        return self.column.trays

    @property
    def n_observer_states(self) -> int:
        """The observer's own states (the width of ``z``): the dynamic trays of a compartment
        model, every tray otherwise."""
        return self.U.shape[0]

    @property
    def _form(self) -> Formulation:
        states: NDArray[np.intp] = (
            np.asarray(self.model.dynamic_trays, dtype=np.intp) - 1
            if self.formulation == "compartment" and isinstance(self.model, ReducedColumn)
            else np.arange(self.column.trays, dtype=np.intp)
        )
        return Formulation(
            model=self.model,
            kind=self.formulation,
            output=self.output,
            measured=tuple(self.measured),
            states=states,
            E=self.E,
            U=self.U,
            M=self.M,
            C=self.C,
        )

    @property
    def n_inputs(self) -> int:
        return 2

    @property
    def n_unknown_inputs(self) -> int:
        return self.Phi.shape[1]

    @property
    def n_outputs(self) -> int:
        return self.C.shape[0]

    @property
    def measured(self) -> list[int]:
        """Measured trays (from 1)."""
        return [int(np.argmax(row)) + 1 for row in self.C]

    @property
    def decay(self) -> float:
        return self.guarantees.decay

    @property
    def radius(self) -> float:
        return self.guarantees.radius

    def error_matrix(self, x: ArrayLike, u: ArrayLike, d: ArrayLike) -> Array:
        """The frozen augmented error matrix ``Abar - Kbar Cbar`` at the Jacobians of ``(x, u, d)``.

        Parameters
        ----------
        x : array_like, shape (N,)
            Tray compositions (a compartment model solves its eliminated trays from them).
        u, d : array_like, shape (2,)
            ``(L, V)`` and ``(F, zF)``.
        """
        form = self._form
        ua, da = self.column._u(u), self.column._d(d)
        Abar, Cbar = form.jacobians(form.full_state(self.column._x(x), ua, da), ua, da)
        w = self.scheduler.weights(u=ua) if self.scheduler is not None else np.ones(1)
        Kbar = np.tensordot(w, np.concatenate([self.K, self.Phi], axis=1), axes=1)
        return Abar - Kbar @ Cbar

    def start(self, u0: ArrayLike, y0: ArrayLike) -> tuple[Array, Array]:
        """The default start ``(xhat0, dhat0)``: the steady state at ``u0`` whose measurements are
        closest to ``y0`` (least squares over ``d`` in the region), and that ``d``.

        Parameters
        ----------
        u0 : array_like, shape (2,)
            The first input.
        y0 : array_like, shape (p,)
            The first measurement (compositions or temperatures, as the sensors read).
        """
        col = self.column
        ua, ya = col._u(u0), as_array("y0", y0, shape=(self.n_outputs,))
        lo, hi = self.d_bounds[:, 0], self.d_bounds[:, 1]
        d = 0.5 * (lo + hi)

        form = self._form

        def residual(dd: Array) -> Array:
            return form.outputs(col.steady_state(ua, dd)) - ya

        r = residual(d)
        for _ in range(20):  # Gauss-Newton on d, kept in the region (a finite-difference Jacobian)
            h = 1e-6 * np.maximum(1.0, np.abs(d))
            try:
                Jd = np.column_stack([(residual(d + h[j] * np.eye(d.size)[j]) - r) / h[j] for j in range(d.size)])
                new = np.clip(d + np.linalg.lstsq(Jd, -r, rcond=None)[0], lo, hi)
                rn = residual(new)
            except ConvergenceError:  # a steady state out of reach: keep the best d so far
                break
            if np.linalg.norm(rn) >= np.linalg.norm(r):
                break
            d, r = new, rn
            if np.linalg.norm(r) < 1e-12:
                break
        return col.steady_state(ua, d), d

    def save(self, path: str) -> None:
        """Saves the observer to ``path`` (``.npz``, atomic); load it with :func:`puio.load`.

        Parameters
        ----------
        path : str
            File to write (must end in ``.npz``).
        """
        io.save(self, path)

    def _compiled(self) -> Any:
        reduced = (
            self.model._core if isinstance(self.model, ReducedColumn) and self.formulation == "compartment" else None
        )
        return _core.NonlinearObserver(
            self.column._core,
            self.U,
            self.M,
            self.K,
            self.Phi,
            self.C,
            compiled_scheduler(self.scheduler, self.K.shape[0], "observer"),
            self.d_bounds[:, 0].copy(),
            self.d_bounds[:, 1].copy(),
            reduced=reduced,
            temperature=self.output == "temperature",
        )

    def __repr__(self) -> str:
        g = self.guarantees
        return (
            f"NonlinearObserver(n_states={self.n_states}, n_observer_states={self.n_observer_states}, "
            f"formulation={self.formulation!r}, output={self.output!r}, n_outputs={self.n_outputs}, "
            f"n_unknown_inputs={self.n_unknown_inputs}, n_gains={self.K.shape[0]}, certified={g.certified!r}, "
            f"decay={g.decay:.4g}, radius={g.radius:.4g}, sampled_stable={g.sampled_fraction:.2f})"
        )


def _dhat_bounds(region: Region, given: Any) -> Array:
    if given is not None:
        return _bounds("dhat_bounds", given, 2)
    d = np.asarray(region.d, dtype=float)
    widen = np.maximum(d[:, 1] - d[:, 0], 0.25 * np.abs(d.mean(axis=1)))
    lo, hi = d[:, 0] - widen, d[:, 1] + widen
    lo[0], (lo[1], hi[1]) = max(lo[0], 0.0), (max(lo[1], 0.0), min(hi[1], 1.0))
    return np.column_stack([lo, hi])


def _riccati_gain(Abar: Array, Cbar: Array, Q: Array, R: Array, sigma: float) -> tuple[Array, Array]:
    """The steady-state Kalman gain of the augmented model (states and random-walk ``d``) with the
    degree of stability ``sigma`` (the Riccati equation of ``Abar + sigma I``), and a Lyapunov
    matrix of its error dynamics: ``S^-1``, or, where ``S`` is too ill-conditioned to invert (weakly
    observed modes of a long column), the solution of ``Lam^T P + P Lam = -I``."""
    na = Abar.shape[0]
    try:
        S = sla.solve_continuous_are((Abar + sigma * np.eye(na)).T, Cbar.T, Q, R)
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise DesignError(
            f"the Riccati equation of the observer has no stabilising solution ({exc}): the sensors may not tell "
            "F from zF (one sensor never can; puio.sensor_layout ranks trays that do), or `noise` and `process` are "
            "out of scale with each other"
        ) from None
    S = 0.5 * (S + S.T)
    K = S @ Cbar.T @ np.linalg.inv(R)
    w = np.linalg.eigvalsh(S)
    if w.min() > 1e-12 * w.max():
        return K, np.linalg.inv(S)
    lam = Abar - K @ Cbar
    ev = np.linalg.eigvals(lam)
    if ev.real.max() >= -1e-9 * max(1.0, float(np.abs(ev).max())):
        raise DesignError(
            "the Riccati gain does not stabilise the observer's error dynamics at a design point (spectral "
            f"abscissa {ev.real.max():.3g}): the sensors may not tell F from zF (one sensor never can; "
            "puio.sensor_layout ranks trays that do)"
        )
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)  # a near-singular Lyapunov equation: no certificate
        try:
            P = sla.solve_continuous_lyapunov(lam.T, -np.eye(na))
        except (RuntimeWarning, np.linalg.LinAlgError, ValueError) as exc:
            raise DesignError(f"no Lyapunov certificate of the Riccati gain at a design point ({exc})") from None
    return K, 0.5 * (P + P.T)


def design_nonlinear_observer(
    model: Column | ReducedColumn,
    *,
    region: Region,
    method: str = "riccati",
    decay: float = 0.0,
    radius: float | None = None,
    noise: float | ArrayLike = 1e-3,
    sample_time: float = 1.0,
    process: tuple[float, float, float] = (1e-6, 1e-2, 1e-4),
    measured: Sequence[int] | None = None,
    output: str | None = None,
    schedule: str | None = "u",
    dhat_bounds: ArrayLike | None = None,
    gain_bound: float | None = None,
    n_samples: int = 2000,
    seed: int = 0,
    certify: str = "points",
    search_p: bool = False,
    margin: float = 1e-6,
    solver: str = "CLARABEL",
    solver_options: dict | None = None,
    objective: str = "trace",
) -> NonlinearObserver:
    """Designs the nonlinear PI observer of a column over ``region`` (see the module docstring).

    The gains are computed at the Jacobians of the steady states of the region's grid: one gain per
    ``(L, V)`` point of the grid (``schedule="u"``, blended multilinearly in ``(L, V)`` while running,
    as an extended Kalman filter's gain follows the operating point), or one gain for all
    (``schedule=None``). Either way the certificate holds at those points (frozen error dynamics),
    not for the nonlinear error dynamics between them: :attr:`NonlinearObserver.guarantees` says so
    and reports the frozen decay at Jacobians sampled across the region's box of states and inputs.

    Parameters
    ----------
    model : Column or ReducedColumn
        The nonlinear model the observer runs.
    region : Region
        Inputs, unknown inputs and compositions the gains are designed for.
    method : {"riccati", "lmi"}
        ``"riccati"`` (default): the steady-state Kalman gain of the augmented Jacobian (states plus
        random-walk unknown inputs) at each point, with the measurement ``noise`` and the
        ``process`` intensities: well damped, and it weighs noise. ``"lmi"``: LMI (24) with the
        disk of ``radius``: a certified ``decay`` with one Lyapunov matrix over every ``d`` of the
        grid at each point (trace(P) minimised; large gains at large decays).
    decay : float
        ``"lmi"``: the decay rate to certify (1/min). ``"riccati"``: a prescribed degree of
        stability (the Riccati equation of ``Abar + decay I``; 0 by default: large values give
        large gains).
    radius : float, optional
        ``"lmi"``: pole-disk radius (bounds the observer's speed, so RK4 steps stay large).
    noise : float or array_like
        ``"riccati"``: standard deviation of the measurement noise of one sample, one value or one
        per output (mole fraction, or the temperature unit for temperature sensors). ``"lmi"`` with
        ``objective="h2"``/``"hinf"``: the noise weighting (a standard deviation, one per output, or a
        covariance matrix).
    sample_time : float
        ``"riccati"``: the sampling period of the measurements (min); the continuous-time
        measurement-noise intensity is ``noise**2 * sample_time`` (what a discrete Kalman filter
        sampling at that period assumes).
    process : (float, float, float)
        ``"riccati"``: intensities of the process noise on the states, of the random walk of
        ``F`` and of that of ``zF`` (per minute).
    measured : sequence of int, optional
        Measured trays (from 1); default the reduced column's ``measured`` trays (else its
        algebraic trays). Any few trays work: a full ``Column`` is observed with every tray a state,
        a reduced column whose unmeasured trays are algebraic as a compartment model (those trays
        eliminated inside the observer's model).
    output : {"composition", "temperature"}, optional
        What the sensors read; default the reduced column's ``output`` (else ``"composition"``).
        Temperatures are bubble points in the unit of the VLE's Antoine constants (degC for
        :func:`puio.ethanol_water`), and ``noise`` is then in that unit too.
    schedule : {"u", None}
        Gains per ``(L, V)`` point, or one gain.
    dhat_bounds : array_like, shape (2, 2), optional
        The range the unknown-input estimate is held in (no wind-up past it); default the region's
        ``d`` widened by its width (at least 25 % of its centre) on each side, ``zF`` within [0, 1].
    gain_bound : float, optional
        ``"lmi"``: bound on ``||W||_2`` with ``P >= I`` (so on the gain norm).
    n_samples : int
        Jacobians sampled across the region to report the frozen decay there.
    seed : int
        Seed of those samples.
    certify : {"points", "region"}
        ``"points"``: the gains are certified at the steady states of the region's grid (frozen).
        ``"region"``: one gain by LMI (``method="lmi"``, ``schedule=None``) with one Lyapunov matrix
        over a polytope that contains every Jacobian of the region (vertices in the flows ``L``,
        ``V``, ``F``; the S-procedure with a diagonal multiplier over the VLE slopes of the trays
        and the composition-dependent column of ``J_d``): certified for every trajectory that stays
        in the region; a ``DesignError`` when no such ``P`` exists (wide regions, fast decays).
    search_p : bool
        ``"riccati"``: certify each gain at every Jacobian of its ``(L, V)`` point over the grid of
        ``d``, with the Lyapunov matrix of largest decay found by an LMI in ``P`` (bisection; a few
        seconds on 5 trays). By default each gain is certified at the Jacobian it was computed at,
        by its Riccati solution ``S^-1``.
    margin : float
        ``"lmi"``: margin of the strict LMIs.
    solver : str
        ``"lmi"``: cvxpy SDP solver.
    solver_options : dict, optional
        ``"lmi"``: passed to the solver.
    objective : {"trace", "h2", "hinf"}
        ``"lmi"`` with ``certify="points"``: what the LMI minimises (as in
        :func:`puio.observers.pi.design_observer`; ``"h2"``/``"hinf"`` weigh the measurement ``noise``
        to ``dhat``).

    Returns
    -------
    NonlinearObserver

    Raises
    ------
    DesignError
        The LMIs are infeasible or the Riccati equation has no stabilising solution (saying where),
        or the recomputed guarantees of the LMI design fail.

    Examples
    --------
    >>> import puio
    >>> col = puio.Column(5, 3, [0.073, 0.1, 0.69, 0.1, 189.4], puio.ethanol_water())
    >>> region = puio.Region(u=[(1.10, 1.25), (1.62, 1.76)], d=[(1.0, 1.0), (0.5, 0.5)])
    >>> obs = puio.design_observer(col.reduce(), region=region, n_samples=100)
    >>> obs.guarantees.certified, obs.K.shape, obs.decay > 0
    ('points', (9, 5, 2), True)
    """
    t0 = time.perf_counter()
    if not isinstance(model, (Column, ReducedColumn)):
        raise ArgumentError(f"`model` must be a puio.Column or ReducedColumn, got {type(model).__name__}")
    if not isinstance(region, Region):
        raise ArgumentError(f"`region` must be a puio.Region, got {type(region).__name__}")
    if method not in ("riccati", "lmi"):
        raise ArgumentError(f"`method` must be 'riccati' or 'lmi', got {method!r}")
    if schedule not in ("u", None):
        raise ArgumentError(f"`schedule` must be 'u' or None, got {schedule!r}")
    if method == "lmi" or certify == "region":
        solver_options = check_solver(solver, solver_options)
    sigma = positive("decay", decay, allow_zero=True)
    r = None if radius is None else positive("radius", radius)
    n_samples = integer("n_samples", n_samples, minimum=0)
    form = formulation(model, measured, output)
    col, E, C, U, M = form.column, form.E, form.C, form.U, form.M
    n, p = U.shape[0], C.shape[0]
    pts, xs = region.steady_states(col)
    xb = region.composition_bounds(col, xs)
    if method == "riccati":
        std = as_array("noise", noise)
        std = np.full(p, float(std)) if std.ndim == 0 else std
        if std.shape != (p,) or np.any(std <= 0):
            raise ArgumentError(f"`noise` must be one standard deviation > 0 or {p} of them (one per output)")
        q = as_array("process", process, shape=(3,))
        if np.any(q < 0):
            raise ArgumentError(f"`process` intensities must be >= 0, got {q.tolist()}")
        h = positive("sample_time", sample_time)
        Q, R = np.diag(np.r_[np.full(n, q[0]), q[1:]]), np.diag(std**2 * h)
    if certify not in ("points", "region"):
        raise ArgumentError(f"`certify` must be 'points' or 'region', got {certify!r}")
    if objective not in ("trace", "h2", "hinf"):
        raise ArgumentError(f"`objective` must be 'trace', 'h2' or 'hinf', got {objective!r}")
    if objective != "trace" and (method != "lmi" or certify != "points"):
        raise ArgumentError(f"`objective={objective!r}` needs method='lmi' and certify='points'")
    if certify == "region":
        if method != "lmi" or schedule is not None:
            raise ArgumentError("certify='region' designs one gain by LMI: pass method='lmi' and schedule=None")
        if form.kind != "descriptor":
            raise ArgumentError(
                "certify='region' covers composition sensors with every algebraic tray measured (the descriptor "
                f"formulation); this layout is the {form.kind!r} formulation ({form.output} sensors): use "
                "certify='points'"
            )
        if n > MAX_REGION_STATES:
            raise DesignError(
                f"certify='region' is offered up to {MAX_REGION_STATES} states, the model has {n}: its LMI has "
                "one multiplier per tray at each of 8 flow vertices, and the SDP outgrows memory (11 trays: "
                "11 s and 0.3 GB; 21 trays: over 5 GB); use certify='points'"
            )
        return _design_over_region(
            form,
            region,
            xb,
            _dhat_bounds(region, dhat_bounds),
            sigma,
            r,
            margin,
            solver,
            solver_options,
            n_samples,
            seed,
            t0,
        )
    lv = [np.unique([u[0] for u, _ in pts]), np.unique([u[1] for u, _ in pts])]
    nodes = [np.array(v) for v in itertools.product(*lv)] if schedule == "u" else [None]
    d_mid = np.asarray(region.d, dtype=float).mean(axis=1)
    Ks, Ps, Lams, n_design = [], [], [], 0
    for node in nodes:
        sel = [i for i, (u, _) in enumerate(pts) if node is None or np.allclose(u, node)]
        if not sel:
            raise DesignError(f"no feasible operating point of the region at (L, V) = {node}")
        where = "over the region" if node is None else f"at (L, V) = {tuple(float(v) for v in node)}"
        if method == "riccati":
            # the gain at the Jacobian of the point's steady state at the middle of d (a grid point
            # when the grid has a middle: its steady state is already known)
            uc = region.centre[0] if node is None else node
            known = [i for i, (u, d) in enumerate(pts) if np.allclose(u, uc) and np.allclose(d, d_mid)]
            xc = xs[known[0]] if known else col.steady_state(uc, d_mid)
            Ac, Cc = form.jacobians(xc, uc, d_mid)
            Kb, P = _riccati_gain(Ac, Cc, Q, R, sigma)
            if search_p:  # one Lyapunov matrix for this gain at every Jacobian of this point (over d)
                Abar, Cbar = _stack([form.jacobians(xs[i], *pts[i]) for i in sel])
                _, Pc = certify_decay(Abar - Kb[None] @ Cbar, solver=solver, iters=6)
                P = P if Pc is None else Pc
            else:  # the Riccati solution certifies the gain at the Jacobian it was computed at
                Abar, Cbar = Ac[None], Cc[None]
        else:
            Abar, Cbar = _stack([form.jacobians(xs[i], *pts[i]) for i in sel])
            res = solve_observer_lmi(
                Abar,
                Cbar,
                decay=sigma,
                radius=r,
                gain_bound=gain_bound,
                margin=margin,
                solver=solver,
                solver_options=solver_options,
                common_gain=True,
                objective=objective,
                M=M,
                noise=None if objective == "trace" else noise_covariance(noise, p) / np.max(noise_covariance(noise, p)),
            )
            if res.P is None or res.Kbar is None:
                raise DesignError(
                    f"no Lyapunov matrix {where} ({len(sel)} Jacobians at steady states) for decay {sigma}"
                    + ("" if r is None else f" and radius {r}")
                    + f" (solver: {res.status}); try a lower decay, a larger radius, a smaller region of d"
                    + (", or schedule='u' (a gain per operating point)" if node is None else "")
                    + ", or method='riccati'"
                )
            Kb, P = res.Kbar[0], res.P
        Ks.append(Kb)
        Ps.append(P)
        Lams.append(Abar - Kb[None] @ Cbar)
        n_design += Abar.shape[0]
    Kbar = np.array(Ks)
    frozen = [_guarantees(L_, P_, Kbar[i : i + 1]) for i, (L_, P_) in enumerate(zip(Lams, Ps, strict=True))]
    decay_c, radius_c = min(g.decay for g in frozen), max(g.radius for g in frozen)
    if decay_c <= 0.0:
        raise DesignError(
            f"the designed gains do not make the error dynamics decay at every design point (certified decay "
            f"{decay_c:.3g} <= 0): the sensors {list(form.measured)} cannot tell F from zF there, or the noise and "
            "process intensities are out of scale; puio.sensor_layout ranks trays that can"
        )
    if method == "lmi" and (decay_c < sigma - 1e-9 or (r is not None and radius_c > r + 1e-9)):
        raise DesignError(
            f"the solver succeeded, but the recomputed guarantees fail: decay {decay_c:.6g} "
            f"(asked {sigma}), radius {radius_c:.6g} (asked {r}); try a larger `margin`"
        )
    sched = MultilinearScheduler(np.array(nodes), signals=[("u", 0), ("u", 1)]) if schedule == "u" else None
    sampled = _sampled_decay(form, Kbar, sched, region, xb, n_samples, seed)
    guar = NonlinearGuarantees(
        certified="points",
        decay=float(decay_c),
        radius=float(radius_c),
        n_design_points=n_design,
        sampled_decay=sampled,
        gain_norm=float(max(np.linalg.norm(k, 2) for k in Kbar)),
    )
    requested = dict(
        method=method,
        decay=sigma,
        radius=r,
        schedule=schedule,
        gain_bound=gain_bound,
        measured=C.argmax(1) + 1,
        output=form.output,
    )
    if objective != "trace":
        requested.update(objective=objective, noise=noise_covariance(noise, p))
    if method == "riccati":
        requested.update(noise=std, sample_time=h, process=q)
    return NonlinearObserver(
        model=model,
        E=E,
        C=C,
        U=U,
        M=M,
        K=Kbar[:, :n],
        Phi=Kbar[:, n:],
        P=Ps[len(Ps) // 2],
        scheduler=sched,
        region=region,
        d_bounds=_dhat_bounds(region, dhat_bounds),
        guarantees=guar,
        requested=requested,
        design_time=time.perf_counter() - t0,
        output=form.output,
        formulation=form.kind,
    )


def _stack(pairs: list[tuple[Array, Array]]) -> tuple[Array, Array]:
    """``(Abar (J, na, na), Cbar (J, p, na))`` from per-point pairs."""
    return np.array([a for a, _ in pairs]), np.array([c for _, c in pairs])


def _region_points(region: Region, xb: Array, n: int, seed: int) -> list[tuple[Array, Array, Array]]:
    """``n`` points ``(x, u, d)`` drawn uniformly in the region's box of compositions, inputs and
    unknown inputs (feasible flows only)."""
    rng = np.random.default_rng(seed)
    ub, db = np.asarray(region.u), np.asarray(region.d)
    out: list[tuple[Array, Array, Array]] = []
    tries = 0
    while len(out) < n and tries < 100 * max(n, 1):
        tries += 1
        u, d = rng.uniform(ub[:, 0], ub[:, 1]), rng.uniform(db[:, 0], db[:, 1])
        if u[0] < u[1] < u[0] + d[0]:
            out.append((rng.uniform(xb[:, 0], xb[:, 1]), u, d))
    return out


def _sampled_decay(
    form: Formulation,
    Kbar: Array,
    sched: MultilinearScheduler | None,
    region: Region,
    xb: Array,
    n: int,
    seed: int,
) -> Array:
    """``-max Re eig`` of the frozen error matrix at ``n`` points of the region (with the gain
    scheduled there; a compartment model's eliminated trays solved at each point)."""
    out = []
    for x, u, d in _region_points(region, xb, n, seed):
        xf = form.sample_state(x, u, d)
        if xf is None:
            continue
        w = sched.weights(u=u) if sched is not None else np.ones(1)
        K = np.tensordot(w, Kbar, axes=1)
        Abar, Cbar = form.jacobians(xf, u, d)
        out.append(float(-np.linalg.eigvals(Abar - K @ Cbar).real.max()))
    return np.array(out)


def _slope_bounds(col: Column, xb: Array) -> Array:
    """``(N, 2)`` bounds of the VLE slope ``dy/dx`` of each tray over its composition bounds
    (sampled densely, widened by 1 %: the slope of an azeotropic mixture is not monotone)."""
    out = np.empty((xb.shape[0], 2))
    for p, (lo, hi) in enumerate(xb):
        k = col.vle.equilibrium(np.linspace(lo, hi, 401))[1]
        span = max(k.max() - k.min(), 1e-12)
        out[p] = k.min() - 0.01 * span, k.max() + 0.01 * span
    return out


def _region_polytope(col: Column, U: Array, region: Region, xb: Array, dhat_b: Array) -> tuple[Array, Array, Array]:
    """``(A0 (V, na, na), B (V, na, m), Cd (m, na))`` such that every augmented matrix of the region
    is ``A0_v + B_v diag(delta) Cd`` at one of the ``V`` flow vertices with ``|delta_i| <= 1``.

    The balances' Jacobian is ``J0(L, V, F) + sum_p q_p (e_{p-1} - e_p) e_p^T`` with the slope
    terms ``q_p = V dy/dx`` (mean value theorem: the slope somewhere between ``x_p`` and
    ``xhat_p``), and ``g(xhat, d) - g(xhat, dhat) = (F - Fhat) w + Fhat (zF - zFhat) e_f`` exactly,
    with ``w_p = xhat_{p-1} - xhat_p`` below the feed and ``w_f = zF - xhat_f``.
    """
    n, f = col.trays, col.feed_tray - 1
    na = n + 2
    sb = _slope_bounds(col, xb)
    zb = np.asarray(region.d, dtype=float)[1]
    w_lo, w_hi = np.zeros(n), np.zeros(n)
    for p in range(f + 1, n):
        w_lo[p], w_hi[p] = xb[p - 1, 0] - xb[p, 1], xb[p - 1, 1] - xb[p, 0]
    w_lo[f], w_hi[f] = zb[0] - xb[f, 1], zb[1] - xb[f, 0]
    rows_w = list(range(f, n))
    A0s, Bs = [], []
    Cd_rows = [np.eye(na)[p] for p in range(1, n)] + [np.eye(na)[n]] * len(rows_w) + [np.eye(na)[n + 1]]
    Cd = np.array(Cd_rows)
    for Lf, Vf, Ff in itertools.product(*np.asarray(region.u), np.asarray(region.d)[0]):
        J0 = np.zeros((n, n))
        J0[0, 0] = -Vf
        for p in range(1, n - 1):
            lin = Lf if p <= f else Lf + Ff
            lout = Lf if p < f else Lf + Ff
            J0[p, p - 1], J0[p, p] = lin, -lout
        J0[n - 1, n - 2], J0[n - 1, n - 1] = Lf + Ff, -(Lf + Ff - Vf)
        A0 = np.zeros((na, na))
        cols, radii = [], []
        for p in range(1, n):  # slope terms
            qc, qr = Vf * sb[p].mean(), Vf * (sb[p, 1] - sb[p, 0]) / 2
            b = np.zeros(n)
            b[p - 1], b[p] = 1.0, -1.0
            J0[:, p] += qc * b
            cols.append(U @ b)
            radii.append(qr)
        Jd = np.zeros((n, 2))
        for p in rows_w:  # the F column
            Jd[p, 0] = 0.5 * (w_lo[p] + w_hi[p])
            cols.append(U @ np.eye(n)[p])
            radii.append(0.5 * (w_hi[p] - w_lo[p]))
        Jd[f, 1] = dhat_b[0].mean()  # the zF column: Fhat
        cols.append(U @ np.eye(n)[f])
        radii.append(0.5 * (dhat_b[0, 1] - dhat_b[0, 0]))
        A0[:n, :n], A0[:n, n:] = U @ J0, U @ Jd
        B = np.zeros((na, len(cols)))
        B[:n] = np.array(cols).T * np.array(radii)
        A0s.append(A0)
        Bs.append(B)
    return np.array(A0s), np.array(Bs), Cd


def _design_over_region(
    form: Formulation,
    region: Region,
    xb: Array,
    dhat_b: Array,
    sigma: float,
    r: float | None,
    margin: float,
    solver: str,
    solver_options: dict | None,
    n_samples: int,
    seed: int,
    t0: float,
) -> NonlinearObserver:
    model, col, E, C, U, M = form.model, form.column, form.E, form.C, form.U, form.M
    n = U.shape[0]
    Cbar = np.hstack([C, np.zeros((C.shape[0], 2))])
    A0, B, Cd = _region_polytope(col, U, region, xb, dhat_b)
    res = solve_region_lmi(
        A0, B, Cd, Cbar, decay=sigma, radius=r, margin=margin, solver=solver, solver_options=solver_options
    )
    if res.P is None or res.Kbar is None:
        hint = "a smaller region (narrower flows, compositions or dhat bounds), a lower decay"
        raise DesignError(
            f"no common Lyapunov matrix over the region ({A0.shape[0]} flow vertices, {Cd.shape[0]} uncertain "
            f"slopes and compositions per vertex) for decay {sigma}"
            + ("" if r is None else f" and radius {r}")
            + f" (solver: {res.status}); try {hint}"
            + ("" if r is None else ", a larger radius")
            + ", or certify='points'"
        )
    Kbar = res.Kbar[0]
    # recomputed: the decay and radius that this P certifies at the polytope's centre points, and the
    # Lyapunov decay at Jacobians sampled in the region (all >= the certified decay if the region holds)
    lam = A0 - Kbar[None] @ Cbar[None]
    g = _guarantees(lam, res.P, Kbar[None])
    sampled = _sampled_lyapunov_decay(form, Kbar, res.P, region, xb, n_samples, seed)
    guar = NonlinearGuarantees(
        certified="region",
        decay=float(sigma),
        radius=float(r) if r is not None else float(g.radius),
        n_design_points=int(A0.shape[0]),
        sampled_decay=sampled,
        gain_norm=float(np.linalg.norm(Kbar, 2)),
    )
    if sampled.size and sampled.min() < sigma - 1e-6:
        raise DesignError(
            f"the region LMI was solved ({res.status}), but a sampled Jacobian of the region has Lyapunov decay "
            f"{sampled.min():.4g} < {sigma}: the certificate does not hold; try a larger `margin`"
        )
    return NonlinearObserver(
        model=model,
        E=E,
        C=C,
        U=U,
        M=M,
        K=Kbar[None, :n],
        Phi=Kbar[None, n:],
        P=res.P,
        scheduler=None,
        region=region,
        d_bounds=dhat_b,
        guarantees=guar,
        requested=dict(method="lmi", decay=sigma, radius=r, certify="region", measured=C.argmax(1) + 1),
        design_time=time.perf_counter() - t0,
    )


def _sampled_lyapunov_decay(
    form: Formulation,
    Kbar: Array,
    P: Array,
    region: Region,
    xb: Array,
    n: int,
    seed: int,
) -> Array:
    """The Lyapunov decay ``-max eig(L^-1 (Lam^T P + P Lam) L^-T) / 2`` (``P = L L^T``) of the frozen
    error matrix at ``n`` points of the region."""
    Li = np.linalg.inv(np.linalg.cholesky(P))
    out = []
    for x, u, d in _region_points(region, xb, n, seed):
        Abar, Cbar = form.jacobians(x, u, d)
        lam = Abar - Kbar @ Cbar
        X = Li @ (lam.T @ P + P @ lam) @ Li.T
        out.append(float(-np.linalg.eigvalsh(0.5 * (X + X.T)).max() / 2))
    return np.array(out)


def _vle_spec(vle: Any) -> dict:
    if isinstance(vle, ConstantVolatility):
        return {"kind": "constant_volatility", "alpha": vle.alpha}
    return {
        "kind": "modified_raoult",
        "light": [vle.light.a, vle.light.b, vle.light.c, vle.light.units],
        "heavy": [vle.heavy.a, vle.heavy.b, vle.heavy.c, vle.heavy.units],
        "van_laar": [vle.activity.a12, vle.activity.a21],
        "pressure": vle.pressure,
    }


def _vle_from_spec(spec: dict) -> Any:
    if spec["kind"] == "constant_volatility":
        return ConstantVolatility(spec["alpha"])
    return ModifiedRaoult(
        Antoine(float(spec["light"][0]), float(spec["light"][1]), float(spec["light"][2]), str(spec["light"][3])),
        Antoine(float(spec["heavy"][0]), float(spec["heavy"][1]), float(spec["heavy"][2]), str(spec["heavy"][3])),
        VanLaar(*spec["van_laar"]),
        spec["pressure"],
    )


_MATRICES = ("E", "C", "U", "M", "K", "Phi", "P", "d_bounds")


def _to_arrays(obs: NonlinearObserver) -> dict[str, np.ndarray]:
    col, g, reg = obs.column, obs.guarantees, obs.region
    spec = dict(
        column=dict(trays=col.trays, feed_tray=col.feed_tray, holdup=col.holdup, vle=_vle_spec(col.vle)),
        dynamic_trays=None if isinstance(obs.model, Column) else list(obs.model.dynamic_trays),
        region=dict(u=reg.u, d=reg.d, x=reg.x, margin=reg.margin, grid=reg.grid),
        scheduler=None if obs.scheduler is None else dict(points=obs.scheduler.points, signals=obs.scheduler.signals),
        guarantees=dict(
            certified=g.certified,
            decay=g.decay,
            radius=g.radius,
            n_design_points=g.n_design_points,
            gain_norm=g.gain_norm,
        ),
        requested=obs.requested,
        design_time=obs.design_time,
        output=obs.output,
        formulation=obs.formulation,
        reduced=None if isinstance(obs.model, Column) else dict(measured=obs.model.measured, output=obs.model.output),
    )
    return {
        **{name: np.asarray(getattr(obs, name)) for name in _MATRICES},
        "sampled_decay": g.sampled_decay,
        "spec": io.encode_json(spec),
    }


def _from_arrays(data: io.Stored) -> NonlinearObserver:
    spec = data.json("spec")
    if not isinstance(spec, dict):
        raise ArgumentError(f"the array 'spec' must hold a JSON object, got {type(spec).__name__}")
    c = spec["column"]
    col = Column(int(c["trays"]), int(c["feed_tray"]), c["holdup"], _vle_from_spec(c["vle"]))
    red = spec.get("reduced") or {}
    model: Column | ReducedColumn = (
        col
        if spec["dynamic_trays"] is None
        else col.reduce(spec["dynamic_trays"], measured=red.get("measured"), output=red.get("output", "composition"))
    )
    r = spec["region"]
    region = Region(u=r["u"], d=r["d"], x=r["x"], margin=r["margin"], grid=int(r["grid"]))
    s = spec["scheduler"]
    sched = None if s is None else MultilinearScheduler(s["points"], signals=[tuple(v) for v in s["signals"]])
    g = spec["guarantees"]
    guar = NonlinearGuarantees(
        certified=str(g["certified"]),
        decay=float(g["decay"]),
        radius=float(g["radius"]),
        n_design_points=int(g["n_design_points"]),
        sampled_decay=data.real("sampled_decay", ndim=1, allow_empty=True),
        gain_norm=float(g["gain_norm"]),
    )
    if guar.certified not in ("points", "region"):
        raise ArgumentError(f"the stored certificate kind {guar.certified!r:.40} is not 'points' or 'region'")
    arrays = {name: data.real(name, allow_empty=True) for name in _MATRICES}
    obs = NonlinearObserver(
        model=model,
        region=region,
        scheduler=sched,
        guarantees=guar,
        requested=spec["requested"],
        design_time=float(spec["design_time"]),
        output=str(spec.get("output", "composition")),
        formulation=str(spec.get("formulation", "descriptor")),
        **arrays,
    )
    _check_loaded(obs)
    return obs


def _check_loaded(obs: NonlinearObserver) -> None:
    """A loaded observer must be consistent: shapes, U E + M C = I, gains finite."""
    if obs.output not in ("composition", "temperature") or obs.formulation not in (
        "descriptor",
        "dynamic",
        "compartment",
    ):
        raise ArgumentError(f"`path`: unknown output {obs.output!r} or formulation {obs.formulation!r}")
    if obs.formulation == "compartment" and not isinstance(obs.model, ReducedColumn):
        raise ArgumentError("`path`: a compartment observer needs its reduced column (dynamic_trays)")
    n, p, N = obs.n_observer_states, obs.C.shape[0], obs.column.trays
    if obs.formulation == "compartment" and n != len(obs.model.dynamic_trays):  # type: ignore[union-attr]
        raise ArgumentError("`path`: the stored U does not fit the dynamic trays of the stored reduced column")
    shapes = {"E": (n, n), "U": (n, n), "M": (n, p), "C": (p, N), "P": (n + 2, n + 2), "d_bounds": (2, 2)}
    for name, shape in shapes.items():
        if getattr(obs, name).shape != shape:
            raise ArgumentError(f"the stored {name} has shape {getattr(obs, name).shape}, expected {shape}")
    J = obs.K.shape[0]
    if (
        obs.K.shape != (J, n, p)
        or obs.Phi.shape != (J, 2, p)
        or (obs.scheduler is not None and obs.scheduler.n_vertices != J)
    ):
        raise ArgumentError("the stored gains do not fit the stored schedule and sizes")
    for name in _MATRICES:
        if not np.all(np.isfinite(getattr(obs, name))):
            raise ArgumentError(f"the stored {name} is not finite")
    if not np.allclose(obs.U @ obs.E + obs.M @ obs.C[:, obs._form.states], np.eye(n), atol=1e-8):
        raise ArgumentError("the stored U, M do not satisfy U E + M C = I")
    try:
        np.linalg.cholesky(0.5 * (obs.P + obs.P.T))
    except np.linalg.LinAlgError:
        raise ArgumentError("the stored P is not positive definite") from None
    g = obs.guarantees
    if not (np.isfinite(g.decay) and np.isfinite(g.radius) and g.radius >= 0):
        raise ArgumentError(f"the stored guarantees are not finite (decay {g.decay}, radius {g.radius})")
    # the gain norm is recomputed from the stored gains, and the stored decay is checked against the
    # stored gains at the design points every method certifies (each gain node at the middle of the
    # region's d): a necessary condition of the certificate, every frozen error matrix there has its
    # eigenvalues left of -decay
    Kbar = np.concatenate([obs.K, obs.Phi], axis=1)
    true_norm = float(max(np.linalg.norm(k, 2) for k in Kbar))
    if abs(true_norm - g.gain_norm) > 1e-6 * max(1.0, true_norm):
        raise ArgumentError(
            f"the stored gain norm {g.gain_norm:.6g} is not that of the stored gains ({true_norm:.6g}): "
            "the file was altered or damaged after it was written"
        )
    u_mid, d_mid = obs.region.centre
    nodes = [u_mid] if obs.scheduler is None else [np.asarray(v, float) for v in obs.scheduler.points]
    for u in nodes:
        x = obs.column.steady_state(u, d_mid)
        abscissa = float(np.linalg.eigvals(obs.error_matrix(x, u, d_mid)).real.max())
        if abscissa > -g.decay + 1e-6 * max(1.0, abs(abscissa), g.radius):
            raise ArgumentError(
                f"the stored decay {g.decay:.6g} is not what the stored gains give: at the steady state of "
                f"u = {np.round(u, 6).tolist()}, d = {np.round(d_mid, 6).tolist()} the error matrix has an "
                f"eigenvalue with real part {abscissa:.6g} > -{g.decay:.6g}; the file was altered or damaged after "
                "it was written"
            )


io.register("NonlinearObserver", NonlinearObserver, _to_arrays, _from_arrays)
