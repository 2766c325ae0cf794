"""Operating points from product specifications: the reflux and boil-up ``(L, V)`` at which a column
gives two of the distillate purity ``xD``, the bottoms purity ``xB`` and the distillate rate ``D``.

At a steady state the column's balances add up to the overall material balance
``F zF = D xD + B xB`` (``D = V - L``, ``B = F - D``), so two specifications fix ``D`` (given, or
``F (zF - xB) / (xD - xB)`` from both purities) and leave one unknown: the reflux ``L`` at that ``D``.
More reflux separates more (``xD`` rises, ``xB`` falls), so :func:`operating_point` solves one
purity equation for ``ln L`` by a safeguarded Newton iteration (a bracket and bisection behind each
step) on the column's own steady states (:meth:`Column.steady_state`, each warm-started from the
last: a continuation in ``L`` from a reflux ratio of 2), with the analytic sensitivity
``dx/dL = -J_x^-1 (dg/dL + dg/dV)`` of the steady state at fixed ``D``.

A specification no reflux reaches is refused with the reason: a distillate richer than an
azeotrope of the mixture (ethanol-water near 0.894 at 1 atm), a separation the trays cannot make at
any finite reflux (the purity levels off as ``L`` grows: the sensitivity vanishes), a ``D``
outside ``(0, F)``, or purities the material balance cannot close.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import brentq

from .._util.validate import as_array, real
from ..errors import ArgumentError, ConvergenceError

if TYPE_CHECKING:  # annotations only: the column imports this module
    from .model import Column

__all__ = ["OperatingPoint", "azeotropes", "operating_point", "operating_point_at"]

Array = NDArray[np.float64]

#: Reflux ratio ``L / D`` the iteration starts from.
_START_REFLUX = 2.0
#: Largest factor by which ``L`` changes in one step before the solution is bracketed.
_MAX_STEP = np.log(4.0)


@dataclass(frozen=True)
class OperatingPoint:
    """A steady state of a column with its inputs and products.

    Attributes
    ----------
    u : ndarray, shape (2,)
        ``(L, V)``, reflux and boil-up (kmol/min).
    d : ndarray, shape (2,)
        ``(F, zF)``, feed flow (kmol/min) and its light fraction.
    x : ndarray, shape (N,)
        The steady state: tray compositions, condenser first.
    xD, xB : float
        Light fractions of the distillate (tray 1) and of the bottoms (tray N).
    D, B : float
        Distillate ``V - L`` and bottoms ``L + F - V`` (kmol/min).
    reflux_ratio : float
        ``L / D``.
    iterations : int
        Steady states solved on the way.
    """

    u: Array
    d: Array
    x: Array
    xD: float
    xB: float
    D: float
    B: float
    reflux_ratio: float
    iterations: int

    def __repr__(self) -> str:
        (L, V), (F, zF) = self.u, self.d
        return (
            f"OperatingPoint(L={L:.6g}, V={V:.6g}, F={F:.6g}, zF={zF:.6g}, xD={self.xD:.6g}, xB={self.xB:.4g}, "
            f"D={self.D:.6g}, reflux_ratio={self.reflux_ratio:.4g})"
        )


def azeotropes(vle: Any) -> list[float]:
    """Liquid compositions in (0, 1) at which a VLE's vapour equals its liquid (``y(x) = x``).

    Parameters
    ----------
    vle : ConstantVolatility or ModifiedRaoult
        The mixture.

    Returns
    -------
    list of float
        The azeotropes, ascending (none for a constant relative volatility).

    Examples
    --------
    >>> import puio
    >>> [round(a, 3) for a in azeotropes(puio.ethanol_water())]
    [0.915]
    >>> azeotropes(puio.ConstantVolatility(1.5))
    []
    """
    x = np.linspace(0.0, 1.0, 4001)[1:-1]
    r = vle.y(x) - x
    out = []
    for i in np.nonzero(np.sign(r[:-1]) * np.sign(r[1:]) < 0)[0]:
        out.append(float(brentq(lambda s: float(vle.y([s])[0]) - s, x[i], x[i + 1], xtol=1e-14)))
    return out


def _fraction(name: str, value: Any) -> float:
    v = real(name, value)
    if not 0.0 < v < 1.0:
        raise ArgumentError(f"`{name}` must be a mole fraction strictly between 0 and 1, got {v}")
    return v


def _products(F: float, zF: float, xD: float | None, xB: float | None, D: float | None) -> tuple[float, float, float]:
    """``(D, xD, xB)`` from two specifications, checked against the material balance."""
    given = {k: v for k, v in (("xD", xD), ("xB", xB), ("D", D)) if v is not None}
    if len(given) != 2:
        raise ArgumentError(
            "give exactly two of `xD`, `xB`, `D` (the third follows from F zF = D xD + B xB); "
            f"got {sorted(given) or 'none'}"
        )
    if D is not None and not 0.0 < D < F:
        raise ArgumentError(f"`D` = {D} must be inside (0, F) = (0, {F}): the distillate is part of the feed")
    if xD is not None and xB is not None:
        if not xB < zF < xD:
            raise ArgumentError(
                f"`xD` = {xD} and `xB` = {xB} with zF = {zF}: the material balance F zF = D xD + B xB with D, B > 0 "
                "needs xB < zF < xD"
            )
        return F * (zF - xB) / (xD - xB), xD, xB
    assert D is not None
    B = F - D
    if xD is not None:
        xb = (F * zF - D * xD) / B
        if xD <= zF:
            raise ArgumentError(f"`xD` = {xD} must be above the feed's zF = {zF} (the distillate is the light product)")
        if xb <= 0.0:
            raise ArgumentError(
                f"`D` = {D} at `xD` = {xD} takes {D * xD:.6g} kmol/min of the light component, more than the feed "
                f"brings (F zF = {F * zF:.6g}): the material balance needs D <= F zF / xD = {F * zF / xD:.6g}"
            )
        return D, xD, xb
    assert xB is not None
    xd = (F * zF - B * xB) / D
    if xB >= zF:
        raise ArgumentError(f"`xB` = {xB} must be below the feed's zF = {zF} (the bottoms is the heavy product)")
    if xd >= 1.0:
        raise ArgumentError(
            f"`D` = {D} at `xB` = {xB} would need a distillate of xD = {xd:.6g} > 1 (material balance F zF = D xD + "
            f"B xB): the distillate must be at least F zF - B xB = {F * zF - B * xB:.6g} kmol/min"
        )
    return D, xd, xB


def _check_azeotropes(vle: Any, zF: float, xD: float, xB: float, given: dict[str, float]) -> None:
    names = ", ".join(f"`{k}` = {v:g}" for k, v in given.items())
    for a in azeotropes(vle):
        if zF < a < xD:
            raise ArgumentError(
                f"{names}: a distillate of xD = {xD:.6g} is above the mixture's azeotrope at x = {a:.4f}, where vapour "
                f"and liquid are equal: from a feed at zF = {zF:g} no tray enriches beyond it, at any reflux"
            )
        if xB < a < zF:
            raise ArgumentError(
                f"{names}: a bottoms of xB = {xB:.6g} is below the mixture's azeotrope at x = {a:.4f}, where vapour "
                f"and liquid are equal: from a feed at zF = {zF:g} no tray strips beyond it, at any reflux"
            )


def operating_point(
    column: Column,
    *,
    d: ArrayLike,
    xD: float | None = None,
    xB: float | None = None,
    D: float | None = None,
    L0: float | None = None,
    rtol: float = 1e-8,
    max_reflux: float = 1e4,
    max_iter: int = 100,
) -> OperatingPoint:
    """The ``(L, V)`` and steady state at which ``column`` meets two of ``xD``, ``xB``, ``D``.

    Parameters
    ----------
    column : Column
        The column.
    d : array_like, shape (2,)
        The feed ``(F, zF)``.
    xD, xB : float, optional
        Light fractions of the distillate and of the bottoms, in (0, 1).
    D : float, optional
        Distillate rate ``V - L`` (kmol/min), in (0, F).
    L0 : float, optional
        Reflux to start from (default: a reflux ratio ``L / D`` of 2).
    rtol : float
        Relative accuracy of the impurity solved for (``xB``, or ``1 - xD``).
    max_reflux : float
        Largest reflux ratio ``L / D`` tried before a specification is called unreachable.
    max_iter : int
        Steady states solved at most.

    Returns
    -------
    OperatingPoint

    Raises
    ------
    ArgumentError
        Not exactly two specifications; ``D`` outside ``(0, F)``; purities that the material balance
        cannot close; a distillate above an azeotrope (or bottoms below one) of the mixture.
    ConvergenceError
        The separation is not reached at any finite reflux on these trays (the purity levels off
        below the specification as ``L`` grows), or is purer than the column gives at the smallest
        reflux, or the iteration did not converge in ``max_iter`` steady states.

    Examples
    --------
    >>> import puio
    >>> col = puio.Column(41, 21, 0.5, puio.ConstantVolatility(1.5))
    >>> op = operating_point(col, d=[1.0, 0.5], xD=0.99, xB=0.01)
    >>> op.u.round(4).tolist(), round(op.D, 4)
    ([2.7063, 3.2063], 0.5)
    """
    da = as_array("d", d, shape=(2,))
    F, zF = float(da[0]), float(da[1])
    if not F > 0:
        raise ArgumentError(f"`d`: the feed flow F must be > 0, got {F}")
    if not 0.0 < zF < 1.0:
        raise ArgumentError(f"`d`: the feed composition zF must be strictly between 0 and 1, got {zF}")
    specs = {
        "xD": None if xD is None else _fraction("xD", xD),
        "xB": None if xB is None else _fraction("xB", xB),
        "D": None if D is None else real("D", D),
    }
    given = {k: v for k, v in specs.items() if v is not None}
    Dv, xd, xb = _products(F, zF, specs["xD"], specs["xB"], specs["D"])
    _check_azeotropes(column.vle, zF, xd, xb, given)
    tol = real("rtol", rtol)
    rmax = real("max_reflux", max_reflux)
    if not (0 < tol < 1 and rmax > _START_REFLUX):
        raise ArgumentError(f"need 0 < `rtol` < 1 and `max_reflux` > {_START_REFLUX}, got {tol}, {rmax}")
    # the impurity solved for: a purity given by the user, the smaller impurity when both are
    bottoms = specs["xD"] is None or (specs["xB"] is not None and xb <= 1.0 - xd)
    target = np.log(xb) if bottoms else np.log1p(-xd)
    what = f"xB = {xb:.6g}" if bottoms else f"xD = {xd:.6g}"

    flow = F - Dv if bottoms else Dv

    def solve(t: float, x0: Array | None) -> tuple[float, float, float, Array]:
        """Residual ``ln(impurity) - ln(target)`` (falls as L grows), its slope in ``ln L``, the residual's
        round-off floor (the steady state's balance residual over the product's impurity flow), the state."""
        L = float(np.exp(t))
        u = np.array([L, L + Dv])
        x = column.steady_state(u, da, x0=x0)
        Jx, Ju, _ = column.balance_jacobians(x, u, da)
        s = -np.linalg.solve(Jx, Ju.sum(axis=1)) * L  # dx/d(ln L) at fixed D
        imp = max(float(x[-1]) if bottoms else 1.0 - float(x[0]), 1e-300)
        floor = 10.0 * float(np.abs(column.balances(x, u, da)).max()) / (flow * float(np.exp(target)))
        slope = float(s[-1] / imp) if bottoms else float(-s[0] / imp)
        return float(np.log(imp) - target), slope, floor, x

    t = float(np.log(L0 if L0 is not None else _START_REFLUX * Dv))
    if L0 is not None and not real("L0", L0) > 0:
        raise ArgumentError(f"`L0` must be > 0, got {L0}")
    t_max, t_min = float(np.log(rmax * Dv)), float(np.log(1e-6 * F))
    lo, hi = -np.inf, np.inf  # ln L with the residual > 0 (not pure enough) / < 0 (too pure)
    x: Array | None = None
    for it in range(1, int(max_iter) + 1):
        r, slope, floor, x = solve(t, x)
        if floor > 1e-2:
            raise ConvergenceError(
                f"{', '.join(f'`{k}` = {v:g}' for k, v in given.items())}: {what} is finer than the column's steady "
                f"states resolve at L = {np.exp(t):.6g} (their balance residual is {floor / 10:.2g} of the product's "
                "impurity flow); ask for a less pure product"
            )
        if abs(r) <= max(tol, floor):
            return _result(x, np.exp(t), Dv, da, it)
        if r > 0:
            lo = t
        else:
            hi = t
        step = -r / slope if slope < 0 else (_MAX_STEP if r > 0 else -_MAX_STEP)
        if r > 0 and np.isinf(hi):
            # the tangent under-estimates a purity that levels off with L: if even it stays short of the
            # specification at the largest reflux, no reflux reaches it
            if t >= t_max or (np.exp(t) > 10 * Dv and r + min(slope, 0.0) * (t_max - t) > 0):
                raise ConvergenceError(
                    f"{', '.join(f'`{k}` = {v:g}' for k, v in given.items())}: {what} is not reached at any finite "
                    f"reflux on these {column.trays} trays (below the minimum reflux: at L = {np.exp(t):.4g}, reflux "
                    f"ratio {np.exp(t) / Dv:.3g}, xD = {x[0]:.6g} and xB = {x[-1]:.4g}, and the purity levels off, "
                    f"d ln(impurity)/d ln L = {slope:.3g}); use more trays, or a less pure product"
                )
        if r < 0 and np.isinf(lo) and t <= t_min:
            raise ConvergenceError(
                f"{', '.join(f'`{k}` = {v:g}' for k, v in given.items())}: {what} is less pure than this column gives "
                f"at any reflux with D = {Dv:.6g} (at L = {np.exp(t):.3g}: xD = {x[0]:.6g}, xB = {x[-1]:.4g})"
            )
        if np.isinf(lo) or np.isinf(hi):  # continuation: bounded steps until the solution is bracketed
            t_new = t + float(np.clip(step, -_MAX_STEP, _MAX_STEP))
            t_new = min(max(t_new, t_min), t_max)
        else:  # Newton inside the bracket, bisection when it would leave it
            t_new = t + step
            if not lo < t_new < hi or not np.isfinite(t_new):
                t_new = 0.5 * (lo + hi)
            if hi - lo < 1e-15 * max(1.0, abs(t)):
                break
        t = t_new
    raise ConvergenceError(
        f"{', '.join(f'`{k}` = {v:g}' for k, v in given.items())}: the reflux for {what} was not found in {max_iter} "
        f"steady states (last L = {np.exp(t):.6g}, residual ln(impurity / target) = {r:.3g})"
    )


def _result(x: Array, L: float, D: float, d: Array, iterations: int) -> OperatingPoint:
    F = float(d[0])
    return OperatingPoint(
        u=np.array([L, L + D]),
        d=np.array(d, dtype=float),
        x=x,
        xD=float(x[0]),
        xB=float(x[-1]),
        D=D,
        B=F - D,
        reflux_ratio=L / D,
        iterations=iterations,
    )


def operating_point_at(column: Column, u: ArrayLike, d: ArrayLike) -> OperatingPoint:
    """The steady state of ``column`` at given ``(L, V)``, ``(F, zF)`` with its products.

    Parameters
    ----------
    column : Column
        The column.
    u, d : array_like, shape (2,)
        ``(L, V)`` and ``(F, zF)``.

    Returns
    -------
    OperatingPoint

    Examples
    --------
    >>> import puio
    >>> op = operating_point_at(puio.Column(41, 21, 0.5, puio.ConstantVolatility(1.5)), [2.70629, 3.20629], [1, 0.5])
    >>> round(op.xD, 4), round(op.xB, 4), round(op.reflux_ratio, 3)
    (0.99, 0.01, 5.413)
    """
    ua, da = column.check_operating_point(u, d)
    x = column.steady_state(ua, da)
    return _result(x, float(ua[0]), float(ua[1] - ua[0]), da, 1)
