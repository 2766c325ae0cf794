"""The fronts of the observer designs: ``puio.design_observer``, one entry point for both observers,
and the front of each model family, which routes ``method`` (and ``certify``) to the design of
that method, refusing an option the design does not take.

A linear descriptor or polytopic LPV model gets the paper's polytopic PI observer
(:func:`design_lpv_observer`: :func:`~puio.observers.pi_design.design_lpv_lmi` or
:func:`~puio.observers.pi_design.design_lpv_riccati`); a nonlinear column model (:class:`Column` or
:class:`ReducedColumn`) gets the nonlinear PI observer that runs the model itself
(:func:`design_nonlinear_observer`: :func:`~puio.observers.nonlinear_design.design_nonlinear_riccati`,
:func:`~puio.observers.nonlinear_design.design_nonlinear_lmi` or
:func:`~puio.observers.nonlinear_design.design_nonlinear_region`)."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any, overload

from numpy.typing import ArrayLike

from .._util.interrupt import interruptible
from ..column.model import Column
from ..column.reduced import ReducedColumn
from ..errors import ArgumentError
from ..systems.descriptor import DescriptorSystem
from ..systems.polytopic import PolytopicSystem
from .design_cost import check_design_cost
from .nonlinear import NonlinearObserver
from .nonlinear_design import METHODS as NONLINEAR_METHODS
from .nonlinear_design import REGION_METHODS
from .pi import PIObserver
from .pi_design import METHODS as LPV_METHODS
from .region import Region
from .routing import chosen, route

__all__ = ["design_observer", "design_lpv_observer", "design_nonlinear_observer"]


#: What runs on a nonlinear observer after its design, in order, each returning the observer (with
#: what it measured): registered by the modules that need more than this one may import (the
#: nonlinear loop's decay, :mod:`puio.observers.loop_decay`, runs the simulation).
AFTER_DESIGN: list[Callable[[NonlinearObserver], NonlinearObserver]] = []

#: Every design of a column model, by what selects it (as the errors that refuse an option name it).
_NONLINEAR_DESIGNS: dict[str, Callable[..., NonlinearObserver]] = {
    **{f"method={m!r}": f for m, f in NONLINEAR_METHODS.items()},
    **{f"certify='region', method={m!r}": f for m, f in REGION_METHODS.items()},
}

#: Every design of a linear model, likewise.
_LPV_DESIGNS: dict[str, Callable[..., PIObserver]] = {f"method={m!r}": f for m, f in LPV_METHODS.items()}


def design_lpv_observer(
    system: DescriptorSystem | PolytopicSystem, *, method: str = "lmi", **options: Any
) -> PIObserver:
    """Designs the polytopic PI observer of a linear model: routes to the design of ``method`` (the
    table :data:`puio.observers.pi_design.METHODS`).

    Parameters
    ----------
    system : DescriptorSystem or PolytopicSystem
        The design model.
    method : {"lmi", "riccati"}
        :func:`~puio.observers.pi_design.design_lpv_lmi` (the default, the paper's) or
        :func:`~puio.observers.pi_design.design_lpv_riccati`.
    **options
        The keyword arguments of that design (``decay`` always); one it does not take is refused.

    Returns
    -------
    PIObserver

    Raises
    ------
    ArgumentError
        An unknown method, or an option the chosen design does not take (naming the method that
        takes it).

    Examples
    --------
    >>> import puio
    >>> obs = design_lpv_observer(puio.examples.paper(), method="lmi", decay=0.3, radius=30.0)
    >>> obs.requested["method"]
    'lmi'
    """
    chosen(LPV_METHODS, method)
    return route(_LPV_DESIGNS, f"method={method!r}", system, options)


def design_nonlinear_observer(
    model: Column | ReducedColumn, *, method: str = "riccati", certify: str = "points", **options: Any
) -> NonlinearObserver:
    """Designs the nonlinear PI observer of a column over a region: routes to the design of
    ``method`` and ``certify`` (the tables :data:`puio.observers.nonlinear_design.METHODS` and
    ``REGION_METHODS``).

    Parameters
    ----------
    model : Column or ReducedColumn
        The nonlinear model the observer runs.
    method : {"riccati", "lmi"}
        :func:`~puio.observers.nonlinear_design.design_nonlinear_riccati` (Kalman gains, the
        default) or :func:`~puio.observers.nonlinear_design.design_nonlinear_lmi`.
    certify : {"points", "region"}
        ``"points"``: the gains are certified at the steady states of the region's grid (frozen).
        ``"region"`` (with ``method="lmi"``):
        :func:`~puio.observers.nonlinear_design.design_nonlinear_region`, one gain certified for
        every trajectory that stays in the region.
    **options
        The keyword arguments of that design (``region`` always); one it does not take is refused.

    Returns
    -------
    NonlinearObserver

    Raises
    ------
    ArgumentError
        An unknown method or certificate, or an option the chosen design does not take (naming the
        designs that take it).
    DesignError
        Before starting, a design estimated above ``MAX_DESIGN_SECONDS`` (600 s; module
        ``puio.observers.design_cost``), with the ways out. The design runs in a worker thread
        while the caller waits, so Ctrl-C returns at once (the worker finishes its solve in the
        background).

    Examples
    --------
    >>> import puio
    >>> col = puio.Column(5, 3, [0.073, 0.1, 0.69, 0.1, 189.4], puio.ethanol_water())
    >>> region = puio.Region(u=[(1.10, 1.25), (1.62, 1.76)], d=[(1.0, 1.0), (0.5, 0.5)])
    >>> obs = design_nonlinear_observer(col.reduce(), region=region, method="riccati", n_samples=0)
    >>> obs.requested["method"]
    'riccati'
    """
    chosen(NONLINEAR_METHODS, method)
    if certify not in ("points", "region"):
        raise ArgumentError(f"`certify` must be 'points' or 'region', got {certify!r}")
    if certify == "region" and method not in REGION_METHODS:
        raise ArgumentError("certify='region' designs one gain by LMI: pass method='lmi' and schedule=None")
    label = f"certify='region', method={method!r}" if certify == "region" else f"method={method!r}"
    check_design_cost(model, options, method, certify)  # a design of hours is refused before it starts
    obs = interruptible(route, _NONLINEAR_DESIGNS, label, model, options)  # Ctrl-C stops the wait at once
    for check in AFTER_DESIGN:
        obs = interruptible(check, obs)
    return obs


@overload
def design_observer(
    system: DescriptorSystem | PolytopicSystem,
    *,
    decay: float,
    method: str = "lmi",
    radius: float | None = None,
    gain_bound: float | None = None,
    variant: str = "general",
    Z: ArrayLike | None = None,
    algebraic_weight: float = 1.0,
    noise: ArrayLike | None = None,
    margin: float = 1e-6,
    solver: str = "CLARABEL",
    solver_options: dict | None = None,
    find_max_decay: bool | None = None,
    objective: str = "trace",
    verbose: bool = False,
) -> PIObserver: ...
@overload
def design_observer(
    system: Column | ReducedColumn,
    *,
    region: Region,
    method: str = "riccati",
    certify: str = "points",
    decay: float = 0.0,
    noise: float | ArrayLike = 1e-3,
    sample_time: float = 1.0,
    process: tuple[float, float, float] = (1e-6, 1e-2, 1e-4),
    measured: Sequence[int] | None = None,
    output: str | None = None,
    unknown_inputs: Sequence[str] = ("F", "zF"),
    schedule: str | Sequence[str] | None = "u",
    schedule_points: int | None = None,
    schedule_by: str = "estimate",
    dhat_bounds: ArrayLike | None = None,
    search_p: bool = False,
    radius: float | None = None,
    gain_bound: float | None = None,
    objective: str = "trace",
    margin: float = 1e-6,
    solver: str = "CLARABEL",
    solver_options: dict | None = None,
    n_samples: int = 2000,
    seed: int = 0,
) -> NonlinearObserver: ...
def design_observer(
    system: DescriptorSystem | PolytopicSystem | Column | ReducedColumn, **options: Any
) -> PIObserver | NonlinearObserver:
    """Designs a PI unknown-input observer of ``system`` by LMIs, with a certified decay rate.

    On a nonlinear column, use the nonlinear observer (pass the :class:`Column` or
    :class:`ReducedColumn` with a :class:`Region`): the polytopic observer of an LPV model reads the
    LPV model's error on the nonlinear plant as unknown input, so its ``dhat`` is biased wherever the
    local models are not exact.

    The options are those of the design that ``method`` (and, for a column, ``certify``) selects,
    and only those: an option that design does not take is refused with an ``ArgumentError`` that
    names it and the methods that take it.

    Parameters
    ----------
    system : DescriptorSystem, PolytopicSystem, Column or ReducedColumn
        A linear model (the paper's method) or a nonlinear column model.
    **options
        For a linear model: ``method`` (``"lmi"``, the default, or ``"riccati"``) and the keyword
        arguments of :func:`puio.observers.pi_design.design_lpv_lmi` (``decay``, ``radius``,
        ``gain_bound``, ``variant``, ``Z``, ``algebraic_weight``, ``noise``, ``margin``,
        ``solver``, ``solver_options``, ``find_max_decay``, ``objective``, ``verbose``) or of
        :func:`puio.observers.pi_design.design_lpv_riccati` (``decay``, ``radius``,
        ``gain_bound``, ``variant``, ``Z``, ``algebraic_weight``, ``noise``).
        For a column: ``method`` (``"riccati"``, the default, or ``"lmi"``), ``certify``
        (``"points"``, the default, or ``"region"`` with ``method="lmi"``) and the keyword
        arguments of :func:`puio.observers.nonlinear_design.design_nonlinear_riccati`,
        :func:`~puio.observers.nonlinear_design.design_nonlinear_lmi` or
        :func:`~puio.observers.nonlinear_design.design_nonlinear_region` (``region`` always;
        ``unknown_inputs``, default ``("F", "zF")``: the disturbances to estimate, the others
        measured and given to the observer, e.g. ``("zF",)`` with the feed flow metered;
        ``schedule``, default ``"u"``: the inputs the gains follow, ``(L, V)``, any of ``"L"``,
        ``"V"``, ``"F"``, ``"zF"``, or None for one gain; ``schedule_points``: the nodes along a
        scheduled input of ``d``; ``schedule_by``, ``"estimate"`` or ``"profile"``: how a scheduled
        unknown input is followed, through its estimate or through the estimated profile; see
        docs/nonlinear-observer.md, "Gains along an unknown input").

    Returns
    -------
    PIObserver or NonlinearObserver

    Raises
    ------
    ArgumentError
        For a system that is neither, an unknown method, an option the chosen design does not take,
        or a bad value (naming the argument).
    DesignError
        When the design fails (saying why; see each design).

    Examples
    --------
    >>> import puio
    >>> obs = puio.design_observer(puio.examples.paper(), decay=0.3, radius=30.0)
    >>> round(obs.decay, 3)
    0.3
    """
    if isinstance(system, (Column, ReducedColumn)):
        return design_nonlinear_observer(system, **options)
    if isinstance(system, (DescriptorSystem, PolytopicSystem)):
        return design_lpv_observer(system, **options)
    raise ArgumentError(
        "`system` must be a puio.DescriptorSystem, PolytopicSystem, Column or ReducedColumn, "
        f"got {type(system).__name__}"
    )
