"""What a nonlinear observer of a column estimates from what it measures: its states, its output map
and the Jacobians its gains are designed at (the docs' pages on the nonlinear observer and on
sensors, docs/nonlinear-observer.md and docs/sensors.md).

Three formulations, chosen from the model and the sensors:

* ``"descriptor"``: ``E x' = g(x, u, d)`` on every tray with ``U E + M C = I`` and
  ``xhat = z + M y`` (``E`` the holdups, zero on algebraic trays): every algebraic tray must be
  measured (composition outputs). The paper's form; a full :class:`Column` with composition
  sensors uses it too (``E`` nonsingular).
* ``"dynamic"``: every tray a state (``E`` nonsingular), ``U = E^-1``, ``M = 0``: the observer is
  ``x' = E^-1 g(xhat, u, dhat) + K (y - h(xhat))``, any sensors, any output map ``h`` (composition
  or bubble-point temperature).
* ``"compartment"``: a reduced column whose unmeasured algebraic trays are eliminated inside the
  model (solved for the dynamic trays, ``u`` and ``dhat`` at every evaluation): the observer's
  states are the dynamic trays (each carrying the holdup of its section), ``U = E_d^-1``,
  ``M = 0``; a sensor on an eliminated tray reads the solved state, so its output has a direct term
  in ``d`` (``Cbar = [C_x, C_d]`` in the design).

Some of the disturbances ``d = (F, zF)`` may be measured (:func:`unknown_inputs`): the observer then
takes them as known inputs, and its augmented error holds only the unknown ones, so the columns of
``J_d`` (and of ``C_d``) are those of the unknown inputs.

The linearisation of the compartment model is the Schur complement of the balance Jacobian on the
algebraic trays: ``x_a = x_a(x_d, u, d)`` with ``dx_a/dx_d = -J_aa^-1 J_ad`` and
``dx_a/dd = -J_aa^-1 J_a,d``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..column.measurements import check_output, tray_list
from ..column.model import Column
from ..column.reduced import ReducedColumn
from ..errors import ArgumentError, ConvergenceError, DesignError
from .gain_matrices import observer_gain_matrices

__all__ = ["DISTURBANCES", "Formulation", "formulation", "measured_trays", "unknown_inputs"]

#: The names of a column's disturbances, in the order of ``d``.
DISTURBANCES = ("F", "zF")


def unknown_inputs(value: object) -> tuple[str, ...]:
    """``value`` as the names of the unknown inputs among ``DISTURBANCES`` (distinct, at least one), in
    the order of ``d``; the others are measured. An error names ``unknown_inputs``."""
    names = [value] if isinstance(value, str) else value
    try:
        names = list(names)  # type: ignore[call-overload]
    except TypeError:
        names = None
    if (
        not names
        or any(not isinstance(n, str) or n not in DISTURBANCES for n in names)
        or len(set(names)) != len(names)
    ):
        raise ArgumentError(
            "`unknown_inputs` must name one or both of the distinct inputs 'F' and 'zF' (the others are measured), "
            f"e.g. ('zF',) when the feed flow is measured; got {value!r}"
        )
    return tuple(n for n in DISTURBANCES if n in names)


Array = NDArray[np.float64]


def measured_trays(model: Column | ReducedColumn, measured: Sequence[int] | None) -> list[int]:
    """The measured trays (from 1): ``measured``, or the reduced column's own."""
    if measured is None:
        if isinstance(model, ReducedColumn):
            trays = model.default_measured()
            if not trays:
                raise ArgumentError(
                    f"`measured`: this reduced column has no measured tray and no algebraic tray to measure by default "
                    f"(every tray of {model.trays} is dynamic): name the measured trays, e.g. measured=[2]"
                )
            return trays
        raise ArgumentError("`measured` must name the measured trays (from 1) for a full Column")
    return tray_list("measured", measured, model.trays)


@dataclass(frozen=True)
class Formulation:
    """The states, output map and Jacobians of a nonlinear observer of ``model`` (see the module
    docstring)."""

    model: Column | ReducedColumn
    kind: str
    output: str
    measured: tuple[int, ...]
    states: NDArray[np.intp]  # 0-based trays that are observer states
    E: Array
    U: Array
    M: Array
    C: Array  # (p, N): the measured trays of the full state
    unknown: tuple[int, ...] = (0, 1)  # the columns of d = (F, zF) that are unknown (the others measured)

    @property
    def column(self) -> Column:
        return self.model if isinstance(self.model, Column) else self.model.column

    @property
    def n(self) -> int:
        """Observer states."""
        return int(self.states.size)

    @property
    def eliminated(self) -> bool:
        return self.kind == "compartment"

    def full_state(self, x: Array, u: Array, d: Array) -> Array:
        """The full tray state from ``x`` (a full state whose observer states count; the eliminated
        trays are solved for them, ``u`` and ``d``, starting from ``x``)."""
        if not self.eliminated:
            return np.asarray(x, dtype=float)
        assert isinstance(self.model, ReducedColumn)
        return self.model.solve_algebraic(x, u, d)

    def outputs(self, x: Array) -> Array:
        """``h(x)`` of a full state: the measured compositions or their bubble points."""
        xm = self.C @ x
        if self.output == "composition":
            return xm
        return self.column.vle.bubble_point(np.clip(xm, 0.0, 1.0))  # type: ignore[union-attr]

    def _output_slopes(self, x: Array) -> Array:
        """``dh_k/dx_m`` of each sensor at its tray's composition (1 for compositions; the slope of
        the bubble point for temperatures)."""
        xm = self.C @ x
        if self.output == "composition":
            return np.ones_like(xm)
        return self.column.vle.bubble_point_slope(np.clip(xm, 0.0, 1.0))  # type: ignore[union-attr]

    def jacobians(self, x: Array, u: Array, d: Array) -> tuple[Array, Array]:
        """``(Abar, Cbar)`` of the augmented error at the full state ``x`` (consistent for a
        compartment model): ``Abar = [[U J_x, U J_d], [0, 0]]`` and ``Cbar = [C_x, C_d]``, ``J_d`` and
        ``C_d`` over the unknown inputs."""
        col = self.column
        Jx, _, Jd = col.balance_jacobians(x, u, d)
        Jd = Jd[:, list(self.unknown)]  # a measured input is known: no error of the observer in it
        n, l_ = self.n, Jd.shape[1]
        meas = np.asarray(self.measured) - 1
        if self.eliminated:
            s = self.states
            A, Xs = self._through_eliminated(Jx, Jx[:, s])
            B, Xd = self._through_eliminated(Jx, Jd)
            # d x_full / d (x_s, d): identity on the states, the Schur rows on the eliminated trays
            dX = np.hstack([Xs, Xd])
            dX[s, np.arange(n)] = 1.0
            Cbar = dX[meas]
        else:
            A, B = Jx, Jd
            Cbar = np.hstack([self.C, np.zeros((self.C.shape[0], l_))])
        Cbar = self._output_slopes(x)[:, None] * Cbar
        Abar = np.zeros((n + l_, n + l_))
        Abar[:n, :n], Abar[:n, n:] = self.U @ A, self.U @ B
        return Abar, Cbar

    def input_jacobians(self, x: Array, u: Array, d: Array) -> tuple[Array, Array]:
        """``(Bu, Cu)`` at the full state ``x``: how a change of the applied ``(L, V)`` enters the
        model's states (``U`` times the balances' Jacobian in ``u``, through the eliminated trays for
        a compartment model; ``(n, 2)``) and the outputs directly (through eliminated measured trays;
        ``(p, 2)``, zero for a dynamic model)."""
        Jx, Ju, _ = self.column.balance_jacobians(x, u, d)
        B, dX = self._through_eliminated(Jx, Ju)
        meas = np.asarray(self.measured) - 1
        return self.U @ B, self._output_slopes(x)[:, None] * dX[meas]

    def _through_eliminated(self, Jx: Array, Jin: Array) -> tuple[Array, Array]:
        """The balances' Jacobian ``Jin`` (``(N, k)``, in some inputs) as the model's states see it,
        ``(n, k)``: ``Jin_s + Jx_sa X`` with ``X = -Jx_aa^-1 Jin_a`` the eliminated trays' response (the
        Schur complement); and ``d x_full`` (``(N, k)``: ``X`` on the eliminated trays, zero on the
        states). A dynamic model: ``Jin`` itself and zeros."""
        dX = np.zeros_like(Jin)
        if not self.eliminated:
            return Jin, dX
        s = self.states
        a = np.setdiff1d(np.arange(self.column.trays), s)
        try:
            X = -np.linalg.solve(Jx[np.ix_(a, a)], Jin[a])
        except np.linalg.LinAlgError:
            raise DesignError("the algebraic trays' Jacobian is singular at a design point") from None
        dX[a] = X
        return Jin[s] + Jx[np.ix_(s, a)] @ X, dX

    def sample_state(self, x: Array, u: Array, d: Array) -> Array | None:
        """A full state of the model at a sampled ``x`` (its eliminated trays solved), or None when
        the solve fails there."""
        if not self.eliminated:
            return x
        try:
            return self.full_state(x, u, d)
        except ConvergenceError:
            return None


def _selection(trays: Sequence[int], n: int) -> Array:
    C = np.zeros((len(trays), n))
    C[np.arange(len(trays)), np.asarray(trays) - 1] = 1.0
    return C


def formulation(
    model: Column | ReducedColumn,
    measured: Sequence[int] | None,
    output: str | None,
    unknown: Sequence[str] = DISTURBANCES,
) -> Formulation:
    """The formulation for ``model``, its sensors and their kind (see the module docstring), with the
    disturbances ``unknown`` (names, :func:`unknown_inputs`) estimated and the others measured; a
    sensor layout that no formulation can use gets an error that says what would work."""
    if not isinstance(model, (Column, ReducedColumn)):
        raise ArgumentError(f"`model` must be a puio.Column or ReducedColumn, got {type(model).__name__}")
    col = model if isinstance(model, Column) else model.column
    if isinstance(model, ReducedColumn) and model.measured is not None:
        # a reduced column built for its sensors (its dynamic trays were chosen for them) keeps them
        if measured is not None and tray_list("measured", measured, model.trays) != list(model.measured):
            raise ArgumentError(
                f"`measured` = {list(measured)} differs from the sensors {model.measured} this reduced column was "
                "built for (its dynamic trays follow them): reduce the column again with measured=..."
            )
        if output is not None and output != model.output:
            raise ArgumentError(
                f"`output` = {output!r} differs from the {model.output!r} sensors this reduced column was built for: "
                "reduce the column again with output=..."
            )
    if output is None:
        output = model.output if isinstance(model, ReducedColumn) else "composition"
    output = check_output(output, col.vle)
    meas = measured_trays(model, measured)
    N = col.trays
    C = _selection(meas, N)
    if isinstance(model, Column):
        E = np.diag(col.holdup)
        states = np.arange(N, dtype=np.intp)
        kind = "descriptor" if output == "composition" else "dynamic"
    else:
        E = model.E
        alg = [p for p in model.algebraic_trays]
        if not alg:
            states, kind = np.arange(N, dtype=np.intp), "descriptor" if output == "composition" else "dynamic"
        elif output == "composition" and set(alg) <= set(meas):
            states, kind = np.arange(N, dtype=np.intp), "descriptor"
        else:
            states, kind = np.asarray(model.dynamic_trays, dtype=np.intp) - 1, "compartment"
            E = np.diag(np.diag(model.E)[states])
    if kind == "descriptor":
        U, M = observer_gain_matrices(E, C)
    else:
        U, M = np.diag(1.0 / np.diag(E)), np.zeros((states.size, len(meas)))
    cols = tuple(DISTURBANCES.index(n) for n in unknown_inputs(unknown))
    return Formulation(
        model=model, kind=kind, output=output, measured=tuple(meas), states=states, E=E, U=U, M=M, C=C, unknown=cols
    )
