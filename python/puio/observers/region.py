"""The region a nonlinear observer is designed for (:class:`Region`: boxes of inputs, unknown inputs
and tray compositions, its grid of operating points and their steady states), the range its
unknown-input estimate is held in, and points drawn across the region."""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .._util.memory import check_fits
from .._util.validate import as_array, positive
from ..column.model import Column
from ..errors import ArgumentError, DesignError, PuioError

__all__ = ["Region", "check_bounds", "estimate_bounds", "region_points"]

Array = NDArray[np.float64]
Bounds = Sequence[tuple[float, float]]


def check_bounds(name: str, value: Any, n: int) -> Array:
    """``value`` as ``n`` pairs ``(lo, hi)`` with ``lo <= hi`` (an ``(n, 2)`` array), or an error naming ``name``."""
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
        u, d = check_bounds("u", self.u, 2), check_bounds("d", self.d, 2)
        for name, row, what in (("u", u[0], "L"), ("u", u[1], "V"), ("d", d[0], "F")):
            if row[0] <= 0:
                raise ArgumentError(
                    f"`{name}`: the range of {what} must be flows > 0 (kmol/min), got {row.tolist()}; no operating "
                    "point of a column has a flow <= 0"
                )
        if d[1, 0] < 0 or d[1, 1] > 1:
            raise ArgumentError(f"`d`: the range of zF must lie within [0, 1] (a mole fraction), got {d[1].tolist()}")
        object.__setattr__(self, "u", u)
        object.__setattr__(self, "d", d)
        if self.x is not None:
            x = as_array("x", self.x)
            if x.ndim != 2 or x.shape[1] != 2 or np.any(x[:, 0] > x[:, 1]):
                raise ArgumentError(f"`x` must be pairs (lo, hi) with lo <= hi, one per tray; got shape {x.shape}")
            if np.any(x < 0) or np.any(x > 1):
                raise ArgumentError(
                    f"`x`: tray compositions are mole fractions within [0, 1], got bounds from {x.min():g} "
                    f"to {x.max():g}"
                )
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
            xs.append(steady_state_near(column, u, d, pts[-1] if pts else None, xs[-1] if xs else None))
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


def steady_state_near(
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


def estimate_bounds(region: Region, given: Any) -> Array:
    """The range the unknown-input estimate is held in: ``given`` (two pairs ``(lo, hi)``), or the
    region's ``d`` widened by its width (at least 25 % of its centre) on each side, ``F >= 0`` and
    ``zF`` within [0, 1]."""
    d = np.asarray(region.d, dtype=float)
    if given is not None:
        b = check_bounds("dhat_bounds", given, 2)
        out = (b[:, 0] > d[:, 0]) | (b[:, 1] < d[:, 1])
        if np.any(out):
            i = int(np.argmax(out))
            raise ArgumentError(
                f"`dhat_bounds` must contain the region's d: its {('F', 'zF')[i]} range {b[i].tolist()} does not "
                f"hold the region's {d[i].tolist()} (the estimate would be held away from the values it is "
                "designed for)"
            )
        return b
    widen = np.maximum(d[:, 1] - d[:, 0], 0.25 * np.abs(d.mean(axis=1)))
    lo, hi = d[:, 0] - widen, d[:, 1] + widen
    lo[0], (lo[1], hi[1]) = max(lo[0], 0.0), (max(lo[1], 0.0), min(hi[1], 1.0))
    return np.column_stack([lo, hi])


def region_points(region: Region, xb: Array, n: int, seed: int) -> list[tuple[Array, Array, Array]]:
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
