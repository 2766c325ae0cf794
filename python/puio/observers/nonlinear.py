"""The nonlinear PI unknown-input observer of a column (:class:`NonlinearObserver`), what it is
certified for (:class:`NonlinearGuarantees`), and its file format.

The observer runs the column model itself (the nonlinear observer's page of the docs,
docs/nonlinear-observer.md)::

    xhat  = clip(z + M y)
    z'    = U g(xhat, u, dhat) + K (y - C xhat)
    dhat' = Phi (y - C xhat)        (held at the bounds of the region of d: no wind-up)

with ``E x' = g(x, u, d)`` the tray balances (``E`` the holdups of the full column, or the
aggregated holdups of a reduced one, zero on its algebraic trays) and ``U E + M C = I``. Its error
``(e, eps) = (x - xhat, d - dhat)`` obeys, by the mean value theorem row by row,
``(e, eps)' = (Abar(zeta) - Kbar Cbar) (e, eps)`` with ``Abar = [[U J_x, U J_d], [0, 0]]`` at points
``zeta`` between the state and its estimate: a linear system whose matrices are Jacobians of the
model. The designs, and what each certifies, are in :mod:`puio.observers.nonlinear_design`.

A measured disturbance (the feed flow ``F``, read by a flowmeter) is a known input of the observer:
``unknown_inputs=("zF",)`` at the design makes the observer's inputs ``(L, V, F)`` and its ``dhat``
the estimate of ``zF`` alone (``Phi`` has one row), the model evaluated at the measured ``F``.

Unlike the polytopic LPV observer (the paper's method), the nonlinear observer has no model error
on the nonlinear plant: the PI observer reads any model error as unknown input, so on a nonlinear
column the LPV observer's ``dhat`` is biased wherever the LPV model is not exact.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .. import _core, io
from .._util.validate import as_array
from ..column.model import Column
from ..column.profile import check_disturbances, check_inputs, check_profile
from ..column.reduced import ReducedColumn
from ..errors import ArgumentError, ConvergenceError
from ..systems.polytopic import MultilinearScheduler, compiled_scheduler
from .formulation import DISTURBANCES, Formulation
from .region import Region
from .schedule import name_of, node_inputs, observer_weights

__all__ = ["NonlinearObserver", "NonlinearGuarantees"]

Array = NDArray[np.float64]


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
    loop_decay : float or None
        The decay of the nonlinear loop measured along trajectories at the design when a decay was
        requested (:func:`puio.observers.loop_decay.loop_decay`); None otherwise and on loading.
    """

    certified: str
    decay: float
    radius: float
    n_design_points: int
    sampled_decay: Array
    gain_norm: float
    loop_decay: float | None = None
    """The decay of the nonlinear loop measured along trajectories at the design when a decay was
    requested (:func:`puio.observers.loop_decay.loop_decay`; None otherwise and on loading: call it)."""

    @property
    def sampled_fraction(self) -> float:
        """Fraction of the sampled Jacobians whose frozen error matrix is stable (decay > 0)."""
        return float(np.mean(self.sampled_decay > 0)) if self.sampled_decay.size else float("nan")


@dataclass(frozen=True)
class NonlinearObserver(io.Saveable):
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
        The gains, one per node of the schedule (``J = 1``: constant gains); ``l`` the unknown
        inputs.
    P : ndarray
        A Lyapunov certificate of the augmented error (the middle node's when scheduled).
    scheduler : MultilinearScheduler or None
        Blends the gains over the inputs the design's ``schedule`` names (``(L, V)`` by default;
        an unknown input through the observer's estimate or its profile; None: constant gains).
    region : Region
        The region the gains were designed for.
    d_bounds : ndarray, shape (2, 2)
        The range the unknown-input estimate is held in, one row per input of ``(F, zF)`` (the
        rows of measured inputs are not used).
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
    unknown_inputs : tuple of str
        The inputs of ``d = (F, zF)`` the observer estimates; the others are measured, and are
        inputs of the observer after ``(L, V)`` (:attr:`measured_inputs`). ``dhat`` in the
        observer's state (``dhat0`` of :func:`puio.simulate`) holds the unknown ones only; the
        results of :func:`puio.simulate` and :func:`puio.estimate` give ``dhat`` in the full
        ``(F, zF)`` layout, a measured input equal to what the observer was given.
    P_nodes : ndarray or None
        ``certify="points"``: the Lyapunov matrix of every node of the schedule (``P`` the middle
        one), from which loading recomputes the certified decay and radius.
    schedule_states : ndarray or None
        A schedule that follows its unknown input through the estimated profile
        (``schedule_by="profile"``): the steady state of each node in the observer's states,
        shape ``(J, n)``; None: it follows ``dhat``.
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
    unknown_inputs: tuple[str, ...] = DISTURBANCES
    P_nodes: Array | None = field(default=None, repr=False, compare=False)
    """``certify="points"``: the Lyapunov matrix of every node of the schedule, shape ``(J, n + l,
    n + l)`` (``P`` is the middle one), from which loading recomputes the certified decay and radius
    (None for files of earlier versions)."""
    schedule_states: Array | None = field(default=None, repr=False, compare=False)
    """A schedule that follows its unknown input through the estimated profile
    (``schedule_by="profile"``): the steady state of each node in the observer's states, shape
    ``(J, n)``; None: the schedule follows ``dhat``."""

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
    def form(self) -> Formulation:
        """How the observer's states follow from the sensors: its
        :class:`~puio.observers.formulation.Formulation` (the observer's states among the trays, the
        output map ``form.outputs(x)`` of what its sensors read of a full tray state, and the
        Jacobians ``form.jacobians(x, u, d)`` its gains are designed at); :attr:`formulation` names
        its kind."""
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
            unknown=tuple(self.unknown_index),
        )

    @property
    def n_inputs(self) -> int:
        """The manipulated inputs ``(L, V)`` (the measured disturbances come on top of them)."""
        return 2

    @property
    def measured_inputs(self) -> tuple[str, ...]:
        """The inputs of ``d = (F, zF)`` the observer is given (measured), in the order of ``d``."""
        return tuple(n for n in DISTURBANCES if n not in self.unknown_inputs)

    @property
    def unknown_index(self) -> list[int]:
        """The columns of ``d`` that are unknown (``dhat`` estimates them, in this order)."""
        return [DISTURBANCES.index(n) for n in self.unknown_inputs]

    @property
    def measured_index(self) -> list[int]:
        """The columns of ``d`` that are measured (the observer's inputs after ``(L, V)``)."""
        return [DISTURBANCES.index(n) for n in self.measured_inputs]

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
        form = self.form
        ua, da = check_inputs(u), check_disturbances(d)
        xf = form.full_state(check_profile("x", x, self.column.trays), ua, da)
        Abar, Cbar = form.jacobians(xf, ua, da)
        Kbar = np.tensordot(self.weights(ua, da, xf), np.concatenate([self.K, self.Phi], axis=1), axes=1)
        return Abar - Kbar @ Cbar

    def weights(self, u: ArrayLike, d: ArrayLike, x: ArrayLike | None = None) -> Array:
        """The gain schedule's weights (``J`` of them) at ``(L, V) = u`` and ``(F, zF) = d``, as the
        compiled observer blends its gains there (an unknown input scheduled through its estimate:
        ``d`` is then the estimate; through the profile: from the tray state ``x``).

        Parameters
        ----------
        u, d : array_like, shape (..., 2)
            ``(L, V)`` and ``(F, zF)``.
        x : array_like, shape (N,), optional
            The estimated tray compositions (needed when :attr:`schedule_states` is set).
        """
        ua, da = np.asarray(u, dtype=float), np.asarray(d, dtype=float)
        if ua.shape[-1:] != (2,) or da.shape[-1:] != (2,):
            raise ArgumentError(f"`u` and `d` must end in 2 entries ((L, V), (F, zF)), got {ua.shape}, {da.shape}")
        xs = None if x is None else check_profile("x", x, self.column.trays)[self.form.states]
        return observer_weights(self.scheduler, ua, da, self.unknown_index, xs, self.schedule_states)

    @property
    def nodes(self) -> list[tuple[Array, Array]]:
        """``(u, d)`` of each node of the gain schedule (its inputs the schedule does not follow at
        the region's centre; one node, the centre, for constant gains)."""
        return node_inputs(self.scheduler, self.region, self.unknown_index)

    def start(self, u0: ArrayLike, y0: ArrayLike, d0: ArrayLike | None = None) -> tuple[Array, Array]:
        """The default start ``(xhat0, dhat0)``: the steady state at ``u0`` whose measurements are
        closest to ``y0`` (least squares over the unknown inputs in the region, the measured ones
        held at ``d0``, or at the region's centre when no steady state is found there), and those
        unknown inputs.

        Parameters
        ----------
        u0 : array_like, shape (2,)
            The first input.
        y0 : array_like, shape (p,)
            The first measurement (compositions or temperatures, as the sensors read).
        d0 : array_like, shape (len(measured_inputs),), optional
            The first values of the measured inputs (:attr:`measured_inputs`); required when there
            are any.

        Returns
        -------
        xhat0 : ndarray, shape (N,)
        dhat0 : ndarray, shape (n_unknown_inputs,)
            The unknown inputs only (the observer's ``dhat``).
        """
        col = self.column
        ua, ya = check_inputs(u0), as_array("y0", y0, shape=(self.n_outputs,))
        known, unk = self.measured_index, self.unknown_index
        if known and d0 is None:
            raise ArgumentError(
                f"`d0`: the observer is given the measured inputs {self.measured_inputs}; pass their first values"
            )
        dm = np.zeros(0) if not known else as_array("d0", d0, shape=(len(known),))
        lo, hi = self.d_bounds[unk, 0], self.d_bounds[unk, 1]
        d = 0.5 * (lo + hi)

        form = self.form

        def full(du: Array) -> Array:
            out = np.empty(2)
            out[unk], out[known] = du, dm
            return out

        def residual(du: Array) -> Array:
            return form.outputs(col.steady_state(ua, full(du))) - ya

        try:
            r = residual(d)
        except ConvergenceError:
            # no steady state found at the measured values (the solver can stall near a regime change of
            # the products): start from the region's centre for them instead
            dm = self.region.centre[1][known]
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
        return col.steady_state(ua, full(d)), d

    def compiled(self) -> Any:
        """The observer as the compiled core runs it (a ``puio._core.NonlinearObserver``: the column
        model, the gains and their schedule, the range of ``dhat``), for :func:`puio.simulate` and
        :func:`puio.estimate`.

        Returns
        -------
        puio._core.NonlinearObserver
        """
        reduced = (
            self.model.core if isinstance(self.model, ReducedColumn) and self.formulation == "compartment" else None
        )
        return _core.NonlinearObserver(
            self.column.core,
            self.U,
            self.M,
            self.K,
            self.Phi,
            self.C,
            compiled_scheduler(self.scheduler, self.K.shape[0], "observer", estimate=True),
            self.d_bounds[self.unknown_index, 0].copy(),
            self.d_bounds[self.unknown_index, 1].copy(),
            reduced=reduced,
            temperature=self.output == "temperature",
            measured_inputs=self.measured_index,
            profile=self._compiled_profile(),
        )

    def _compiled_profile(self) -> tuple[int, Array] | None:
        """``(entry, states)`` of a schedule that follows the profile, in the order of its axis."""
        if self.schedule_states is None or self.scheduler is None:
            return None
        order = np.argsort(self.scheduler.points[:, 0])
        return int(self.scheduler.signals[0][1]), np.ascontiguousarray(self.schedule_states[order], dtype=float)

    def _schedule_text(self) -> str:
        """``, schedule=(...)`` naming the inputs the gains follow (and how an unknown one), or ''."""
        if self.scheduler is None:
            return ""
        names = [name_of(sig, self.unknown_index) for sig in self.scheduler.signals]
        by = ", schedule_by='profile'" if self.schedule_states is not None else ""
        return f", schedule={tuple(names)!r}{by}"

    def __repr__(self) -> str:
        g = self.guarantees
        return (
            f"NonlinearObserver(n_states={self.n_states}, n_observer_states={self.n_observer_states}, "
            f"formulation={self.formulation!r}, output={self.output!r}, n_outputs={self.n_outputs}, "
            f"unknown_inputs={self.unknown_inputs!r}, n_gains={self.K.shape[0]}{self._schedule_text()}, "
            f"certified={g.certified!r}, "
            f"decay={g.decay:.4g}, radius={g.radius:.4g}, sampled_stable={g.sampled_fraction:.2f})"
        )


# the file format (what is stored, and what is derived again and checked on loading) is registered
# by puio.observers.nonlinear_file
