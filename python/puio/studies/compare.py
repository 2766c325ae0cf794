"""Open-loop comparison of the full, the reduced and the LPV column models (the paper's Fig. 3)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..column.profile import check_profile
from ..column.reduced import ReducedColumn
from ..errors import InternalError
from ..simulation import driver as _run
from ..simulation.loop import simulate
from ..simulation.signals import SignalLike
from ..systems.polytopic import PolytopicSystem

__all__ = ["ModelComparison", "compare_models"]

Array = NDArray[np.float64]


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

    def __repr__(self) -> str:
        rms = ", ".join(f"{k}={v:.3g}" for k, v in self.rms.items())
        return f"ModelComparison(n_samples={self.t.size}, n_states={self.full.shape[1]}, rms({rms}))"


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
    col = reduced.column
    g = _run.grid(t_end, dt, u, d, widths=(2, 2), record_every=record_every)
    x0a = col.steady_state(g.u[0], g.d[0]) if x0 is None else check_profile("x0", x0, col.trays)

    def states(plant: Any) -> Array | None:
        return simulate(plant, t_end=t_end, dt=g.dt, u=g.u, d=g.d, x0=x0a, record_every=g.every).x

    full = simulate(col, t_end=t_end, dt=g.dt, u=g.u, d=g.d, x0=x0a, record_every=g.every)
    t, xf = full.t, full.x
    xr, xl = states(reduced), states(polytope)
    if xf is None or xr is None or xl is None:  # a plant run always records x
        raise InternalError("compare_models: a plant run recorded no state")
    rms = {name: float(np.sqrt(np.mean((x - xf) ** 2))) for name, x in (("reduced", xr), ("lpv", xl))}
    peak = {name: float(np.max(np.abs(x - xf))) for name, x in (("reduced", xr), ("lpv", xl))}
    return ModelComparison(t, xf, xr, xl, rms, peak)
