"""What a nonlinear observer's design will cost, estimated before it starts, and the refusal of one
beyond :data:`MAX_DESIGN_SECONDS` with the ways out.

The estimate counts the work of :mod:`puio.observers.nonlinear_design`: the steady states of the
region's grid (``grid**4``), one Riccati equation or one LMI per gain node (``grid**2`` with
``schedule="u"``, else 1) of the observer's size ``n + l`` (its states and unknown inputs), and the
``n_samples`` eigenvalue problems of the sampled decay, each scaled from a measurement on a 2-core
machine (a 1002-state Riccati equation took 108 s; a 41-tray LMI about 13 s; a 1000 x 1000
eigenvalue problem about 1 s). It is meant to tell minutes from hours, not to predict seconds.
"""

from __future__ import annotations

from typing import Any

from ..column.model import Column
from ..column.reduced import ReducedColumn
from ..errors import DesignError, PuioError
from .formulation import DISTURBANCES, measured_trays, unknown_inputs
from .region import Region
from .schedule import schedule_grid, schedule_names

__all__ = ["MAX_DESIGN_SECONDS", "estimated_seconds", "check_design_cost"]

#: Largest estimated design time (seconds) a nonlinear design starts; raise it to run larger ones.
MAX_DESIGN_SECONDS = 600.0


def estimated_seconds(n: int, trays: int, grid: int, nodes: int, per_node: int, n_samples: int, lmi: bool) -> float:
    """The estimated seconds of a design of an ``n``-state observer (states plus unknown inputs) of
    a ``trays``-tray column over a ``grid``-point region, ``nodes`` gains of ``per_node`` Jacobians each."""
    steady = grid**4 * 2e-6 * trays**2
    solve = 13.0 * (n / 43) ** 5 * max(per_node / 9, 1.0) if lmi else 108.0 * (n / 1002) ** 3
    samples = n_samples * 1.0 * (n / 1000) ** 3
    return steady + nodes * solve + samples


def _states(model: Any, options: dict[str, Any]) -> tuple[int, int]:
    """``(observer states, trays)`` of the design, as :func:`~puio.observers.formulation.formulation`
    counts them, without building its matrices (an SVD of the model's size)."""
    if isinstance(model, Column):
        return model.trays, model.trays
    if not isinstance(model, ReducedColumn):
        raise TypeError
    alg = list(model.algebraic_trays)
    meas = measured_trays(model, options.get("measured"))
    output = options.get("output") or model.output
    if not alg or (output == "composition" and set(alg) <= set(meas)):
        return model.trays, model.trays
    return len(model.dynamic_trays), model.trays


def check_design_cost(model: Any, options: dict[str, Any], method: str, certify: str) -> None:
    """Refuses, before any work, a design estimated above :data:`MAX_DESIGN_SECONDS` (the design
    itself reports bad arguments: they are left to it here)."""
    region = options.get("region")
    if not isinstance(region, Region) or certify == "region":  # the region LMI has its own size limit
        return
    try:
        states, trays = _states(model, options)
        n = states + len(unknown_inputs(options.get("unknown_inputs", DISTURBANCES)))
    except (PuioError, TypeError, ValueError):
        return
    try:
        names = schedule_names(options.get("schedule", "u"))
        nodes = 1 if names is None else len(schedule_grid(names, region, options.get("schedule_points")))  # at most
    except (PuioError, TypeError, ValueError):
        return
    per_node = max(1, region.grid**4 // nodes)
    n_samples = options.get("n_samples", 2000)
    n_samples = n_samples if isinstance(n_samples, int) else 2000
    lmi = method == "lmi" or bool(options.get("search_p", False))
    est = estimated_seconds(n, trays, region.grid, nodes, per_node, n_samples, lmi)
    if est > MAX_DESIGN_SECONDS:
        what = "LMI" if lmi else "Riccati equation"
        raise DesignError(
            f"refused before starting: this design is estimated at about {est:.0f} s ({nodes} {what} solves of "
            f"{n} states, {region.grid**4} steady states of {trays} trays, {n_samples} sampled "
            f"Jacobians), more than puio.observers.design_cost.MAX_DESIGN_SECONDS ({MAX_DESIGN_SECONDS:.0f} s); "
            "use the compartment formulation (column.reduce(...) with the sensors' trays dynamic: fewer states), "
            "fewer grid points (Region(grid=2)), schedule=None, fewer n_samples, method='riccati', or raise the limit"
        )
