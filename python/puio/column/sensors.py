"""Where to put a column's few sensors: trays ranked for estimating the unknown feed ``(F, zF)``.

A PI observer reads the unknown input through the steady-state gain ``G = dy/dd`` from ``d`` to the
measurements: an output error ``e`` (noise, model error) becomes an unknown-input error of up to
``|e| / sigma_min(G)`` (on the paper's column ``sigma_min(G)`` is 0.05, so one mole fraction of
output error is about 18 kmol/min of feed; the user guide's "A real column with four temperature
sensors" places the sensors of a 41-tray column). :func:`sensor_layout` picks the trays that make
``sigma_min(G / noise)`` largest: greedily, one tray at a time, then improved by single swaps.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._util.validate import integer, positive
from ..errors import ArgumentError, DesignError
from .measurements import check_output, tray_list
from .model import Column

__all__ = ["SensorLayout", "sensor_layout", "steady_state_gain"]

Array = NDArray[np.float64]


def steady_state_gain(column: Column, u: ArrayLike, d: ArrayLike, *, output: str = "composition") -> Array:
    """``dy_p/dd`` at the steady state of ``(u, d)`` for a sensor on every tray ``p``: shape (N, 2).

    ``dx/dd = -J_x^-1 J_d`` from the balance Jacobians; a temperature sensor multiplies its row by
    the slope of the bubble point ``dT/dx`` at the tray's composition (``bubble_point_slope``).

    Parameters
    ----------
    column : Column
        The column.
    u, d : array_like, shape (2,)
        The operating point ``(L, V)``, ``(F, zF)``.
    output : {"composition", "temperature"}
        What a sensor reads.

    Examples
    --------
    >>> import puio
    >>> col = puio.Column(5, 3, 0.5, puio.ConstantVolatility(1.5))
    >>> steady_state_gain(col, [2.0, 2.5], [1.0, 0.5]).shape
    (5, 2)
    """
    if not isinstance(column, Column):
        raise ArgumentError(f"`column` must be a puio.Column, got {type(column).__name__}")
    output = check_output(output, column.vle)
    ua, da = column.check_operating_point(u, d)
    x = column.steady_state(ua, da)
    Jx, _, Jd = column.balance_jacobians(x, ua, da)
    G = -np.linalg.solve(Jx, Jd)
    if output == "temperature":
        G = column.vle.bubble_point_slope(np.clip(x, 0.0, 1.0))[:, None] * G  # type: ignore[union-attr]
    return G


def _sigma_min(rows: Array) -> float:
    """The smallest singular value of the ``(p, 2)`` gain of a layout (its norm for one sensor)."""
    s = np.linalg.svd(rows, compute_uv=False)
    return float(s[-1]) if rows.shape[0] >= rows.shape[1] else 0.0


@dataclass(frozen=True)
class SensorLayout:
    """Trays chosen for estimating ``(F, zF)``, with the figures that ranked them.

    Attributes
    ----------
    trays : list of int
        The chosen trays (from 1), sorted.
    sigma_min : float
        ``sigma_min`` of the noise-scaled steady-state gain from ``(F, zF)`` to the chosen sensors:
        the larger, the smaller the unknown-input error per unit of output error.
    feed_error : float
        ``1 / sigma_min``: the worst unknown-input error (in units of ``d``) that one standard
        deviation of output noise can cause at steady state.
    gain : ndarray, shape (N, 2)
        ``dy/dd`` of a sensor on each tray (in the sensors' unit per unit of ``d``).
    ranking : list of int
        Every candidate tray, best first by its own sensitivity ``||dy_p/dd||``.
    output : str
        What the sensors read.
    """

    trays: list[int]
    sigma_min: float
    feed_error: float
    gain: Array
    ranking: list[int]
    output: str

    def __repr__(self) -> str:
        return (
            f"SensorLayout(trays={self.trays}, output={self.output!r}, sigma_min={self.sigma_min:.4g}, "
            f"feed_error={self.feed_error:.4g})"
        )


def sensor_layout(
    column: Column,
    u: ArrayLike,
    d: ArrayLike,
    *,
    n_sensors: int = 4,
    output: str = "composition",
    noise: float = 1.0,
    candidates: Sequence[int] | None = None,
) -> SensorLayout:
    """Chooses ``n_sensors`` trays that make the unknown feed ``(F, zF)`` best distinguishable at the
    steady state of ``(u, d)``: the largest ``sigma_min`` of the steady-state gain from ``d`` to the
    sensors (see :func:`steady_state_gain`), found greedily and improved by single swaps until no swap
    helps.

    Parameters
    ----------
    column : Column
        The column.
    u, d : array_like, shape (2,)
        The operating point ``(L, V)``, ``(F, zF)``.
    n_sensors : int
        Sensors to place (at least 2: one sensor cannot tell ``F`` from ``zF``).
    output : {"composition", "temperature"}
        What a sensor reads.
    noise : float
        Standard deviation of a sensor's noise (its unit): scales ``sigma_min`` and ``feed_error``.
    candidates : sequence of int, optional
        Trays that may carry a sensor (from 1); default every tray.

    Returns
    -------
    SensorLayout

    Raises
    ------
    DesignError
        No ``n_sensors`` of the candidates can tell ``F`` from ``zF`` there (a gain of rank < 2).

    Examples
    --------
    >>> import puio
    >>> col = puio.Column(41, 21, 0.5, puio.ConstantVolatility(1.5))
    >>> lay = sensor_layout(col, [2.70629, 3.20629], [1.0, 0.5], n_sensors=4)
    >>> len(lay.trays), lay.sigma_min > 0
    (4, True)
    """
    k = integer("n_sensors", n_sensors, minimum=2, maximum=column.trays if isinstance(column, Column) else None)
    sd = positive("noise", noise)
    G = steady_state_gain(column, u, d, output=output)
    cand = list(range(1, column.trays + 1)) if candidates is None else tray_list("candidates", candidates, column.trays)
    if len(cand) < k:
        raise ArgumentError(f"`candidates` holds {len(cand)} trays, fewer than `n_sensors` = {k}")
    Gs = G / sd

    def score(trays: Sequence[int]) -> float:
        rows = Gs[np.asarray(trays) - 1]
        return _sigma_min(rows) if len(trays) >= 2 else float(np.linalg.norm(rows))

    chosen: list[int] = []
    for _ in range(k):  # greedy
        best = max((c for c in cand if c not in chosen), key=lambda c: score([*chosen, c]))
        chosen.append(best)
    improved = True
    while improved:  # single swaps
        improved = False
        base = score(chosen)
        for i in range(k):
            for c in cand:
                if c in chosen:
                    continue
                trial = [*chosen[:i], c, *chosen[i + 1 :]]
                if score(trial) > base * (1 + 1e-9):
                    chosen, base, improved = trial, score(trial), True
    s_min = score(chosen)
    if not (np.isfinite(s_min) and s_min > 1e-12 * max(1.0, float(np.abs(Gs).max()))):
        raise DesignError(
            f"no {k} of the candidate trays can tell F from zF at this operating point (smallest singular value "
            f"{s_min:.3g} of their steady-state gain): e.g. zF = 0 or 1, or trays in a pinch; try other candidates "
            "or another operating point"
        )
    ranking = sorted(cand, key=lambda c: -float(np.linalg.norm(Gs[c - 1])))
    return SensorLayout(
        trays=sorted(chosen),
        sigma_min=s_min,
        feed_error=float(1.0 / s_min) if s_min > 0 else float("inf"),
        gain=G,
        ranking=ranking,
        output=output,
    )
