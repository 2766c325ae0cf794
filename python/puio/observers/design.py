"""``puio.design_observer``: one entry point for both observers. A linear descriptor or polytopic
LPV model gets the paper's polytopic PI observer (:func:`puio.observers.pi.design_observer`); a
nonlinear column model (:class:`Column` or :class:`ReducedColumn`) gets the nonlinear PI observer
that runs the model itself (:func:`puio.observers.nonlinear.design_nonlinear_observer`)."""

from __future__ import annotations

from typing import Any, overload

from ..column.model import Column
from ..column.reduced import ReducedColumn
from ..errors import ArgumentError
from ..systems.descriptor import DescriptorSystem
from ..systems.polytopic import PolytopicSystem
from .nonlinear import NonlinearObserver, design_nonlinear_observer
from .pi import PIObserver
from .pi import design_observer as design_lpv_observer

__all__ = ["design_observer"]


@overload
def design_observer(system: DescriptorSystem | PolytopicSystem, **options: Any) -> PIObserver: ...
@overload
def design_observer(system: Column | ReducedColumn, **options: Any) -> NonlinearObserver: ...
def design_observer(
    system: DescriptorSystem | PolytopicSystem | Column | ReducedColumn, **options: Any
) -> PIObserver | NonlinearObserver:
    """Designs a PI unknown-input observer of ``system`` by LMIs, with a certified decay rate.

    On a nonlinear column, use the nonlinear observer (pass the :class:`Column` or
    :class:`ReducedColumn` with a :class:`Region`): the polytopic observer of an LPV model reads the
    LPV model's error on the nonlinear plant as unknown input, so its ``dhat`` is biased wherever the
    local models are not exact.

    Parameters
    ----------
    system : DescriptorSystem, PolytopicSystem, Column or ReducedColumn
        A linear model (the paper's method; the options of :func:`puio.observers.pi.design_observer`:
        ``decay``, ``radius``, ``gain_bound``, ``variant``, ``method``, ...) or a nonlinear column
        model (the options of :func:`puio.observers.nonlinear.design_nonlinear_observer`: ``decay``,
        ``radius``, ``region``, ``measured``, ``certify``, ``schedule``, ...).
    **options
        Keyword arguments of the design function named above.

    Returns
    -------
    PIObserver or NonlinearObserver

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
