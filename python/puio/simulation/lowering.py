"""Lowering the Python model and observer objects to the compiled objects of ``puio._core``
(the plant, its start, its output matrix and its eigenvalues for the step check)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .. import _core
from .._util.validate import as_array
from ..column.model import Column
from ..column.profile import check_profile
from ..column.reduced import ReducedColumn
from ..errors import ArgumentError, DimensionError, ModelError
from ..observers.nonlinear import NonlinearObserver
from ..observers.pi import PIObserver
from ..systems.descriptor import DescriptorSystem, numerical_rank
from ..systems.polytopic import PolytopicSystem, compiled_scheduler

__all__ = ["Lowered", "input_widths", "lower_plant"]

Array = NDArray[np.float64]


@dataclass(frozen=True)
class Lowered:
    """A plant ready for the compiled loop."""

    core: Any
    C: Array
    x0: Array
    eigenvalues: NDArray[Any]


def _as_polytope(plant: DescriptorSystem | PolytopicSystem) -> PolytopicSystem:
    return plant if isinstance(plant, PolytopicSystem) else PolytopicSystem.from_vertices([plant])


def input_widths(plant: Any) -> tuple[int, int]:
    """``(known, unknown)`` input widths of a plant; refuses what is not a plant."""
    if isinstance(plant, (Column, ReducedColumn)):
        return 2, 2
    if isinstance(plant, DescriptorSystem):
        return plant.n_inputs, plant.n_unknown_inputs
    if isinstance(plant, PolytopicSystem):
        return plant.n_inputs, plant.n_unknown_inputs
    raise ArgumentError(
        f"`plant` must be a puio.Column, ReducedColumn, DescriptorSystem or PolytopicSystem, got {type(plant).__name__}"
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
    kt = poly.offset @ Us
    sched = compiled_scheduler(poly.scheduler, poly.n_vertices, "plant")
    return _core.DescriptorPlant(At, Bt, Rt, kt, s[:r].copy(), V, sched)


def lower_plant(
    plant: Any, observer: PIObserver | NonlinearObserver | None, u0: Array, d0: Array, x0: ArrayLike | None
) -> Lowered:
    """The compiled ``plant``, its full start (default: the steady state of a column, the
    equilibrium of the frozen linear model, at the first inputs ``u0``, ``d0``), the output matrix
    (the observer's for a column, all trays without one; the plant's for a linear model) and the
    eigenvalues at the start."""
    x: NDArray[Any]
    eigs: NDArray[Any]
    if isinstance(plant, (Column, ReducedColumn)):
        col = plant if isinstance(plant, Column) else plant.column
        u0, d0 = col.check_operating_point(u0, d0)
        x = col.steady_state(u0, d0) if x0 is None else check_profile("x0", x0, col.trays, physical=True)
        if isinstance(plant, ReducedColumn):
            x = plant.solve_algebraic(x, u0, d0)
            eigs = plant.step_eigenvalues(x, u0, d0)
        else:
            eigs = col.step_eigenvalues(x, u0, d0)
        C = observer.C if observer is not None else np.eye(col.trays)
        if C.shape[1] != col.trays:
            raise DimensionError(f"the observer has {C.shape[1]} states, the column {col.trays} trays")
        return Lowered(plant.core, C, x, eigs)
    poly = _as_polytope(plant)
    core = _compiled_descriptor(poly)
    n = poly.n_states
    if x0 is None:
        w0 = poly.weights(u=u0) if poly.n_vertices > 1 else np.ones(1)
        frozen = poly.at(w0)
        try:
            x = np.linalg.solve(frozen.A, -(frozen.B @ u0 + frozen.R @ d0 + frozen.offset))
        except np.linalg.LinAlgError:
            x = np.zeros(n)
    else:
        x = as_array("x0", x0, shape=(n,))  # its algebraic part is solved by the compiled plant
    eigs = np.concatenate([v.finite_poles() for v in poly.vertices])
    if isinstance(observer, NonlinearObserver):
        raise ArgumentError("a NonlinearObserver runs on a column plant (Column or ReducedColumn), not a linear model")
    if observer is not None and observer.C.shape != poly.C.shape:
        raise DimensionError(f"the observer expects C of shape {observer.C.shape}, the plant has {poly.C.shape}")
    return Lowered(core, poly.C, np.asarray(x, dtype=np.float64), eigs)
