"""The argument checks of every column model: a composition profile ``x`` of N trays (any, or a
physical one in [0, 1]), the inputs ``u = (L, V)`` and the disturbances ``d = (F, zF)``.

:class:`~puio.Column`, :class:`~puio.ReducedColumn`, the observers and the simulation all check
their column arguments here, so a bad argument gets the same message whichever took it.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._util.validate import as_array
from ..errors import ArgumentError

__all__ = ["MAX_FLOW", "MAX_FRACTION", "check_profile", "check_inputs", "check_disturbances"]

Array = NDArray[np.float64]

#: Largest flow (kmol/min) an operating point may have: far above any column, far below overflow.
MAX_FLOW = 1e12
#: Largest magnitude of a (not necessarily physical) mole fraction, e.g. an iterate or an estimate.
MAX_FRACTION = 1e6


def _bounded(name: str, a: Array, bound: float, what: str) -> Array:
    if a.size and np.abs(a).max() > bound:
        raise ArgumentError(
            f"`{name}`: {what} of magnitude {np.abs(a).max():.3g} > {bound:g} are outside any column and overflow "
            "the arithmetic; rescale the units"
        )
    return a


def check_profile(name: str, x: ArrayLike, trays: int, *, physical: bool = False) -> Array:
    """``x`` as the finite composition profile of a column of ``trays`` trays, condenser first.

    Parameters
    ----------
    name : str
        The argument's name, for the messages.
    x : array_like, shape (trays,)
        Light-component mole fractions.
    trays : int
        Number of trays of the column.
    physical : bool
        Also require every fraction in [0, 1] (the start of a run or of an estimate); otherwise any
        magnitude up to :data:`MAX_FRACTION` is accepted (a point of a Jacobian, an iterate).

    Returns
    -------
    ndarray, shape (trays,)

    Raises
    ------
    ArgumentError, DimensionError
        Naming ``name`` (and, for ``physical``, the first tray outside [0, 1]).

    Examples
    --------
    >>> check_profile("x0", [0.9, 0.5, 0.1], 3, physical=True).tolist()
    [0.9, 0.5, 0.1]
    """
    xa = _bounded(name, as_array(name, x, shape=(trays,)), MAX_FRACTION, "mole fractions (states)")
    if physical and np.any((xa < 0) | (xa > 1)):
        i = int(np.argmax((xa < 0) | (xa > 1)))
        raise ArgumentError(f"`{name}` must hold mole fractions in [0, 1]; tray {i + 1} holds {xa[i]}")
    return xa


def check_inputs(u: ArrayLike, name: str = "u") -> Array:
    """``u = (L, V)``, reflux and boil-up in kmol/min, as two finite values below :data:`MAX_FLOW`
    (their feasibility is :meth:`puio.Column.check_operating_point`'s).

    Parameters
    ----------
    u : array_like, shape (2,)
        ``(L, V)``.
    name : str
        The argument's name, for the messages.
    """
    return _bounded(name, as_array(name, u, shape=(2,)), MAX_FLOW, "flows (kmol/min)")


def check_disturbances(d: ArrayLike, name: str = "d") -> Array:
    """``d = (F, zF)``, feed flow in kmol/min and its light fraction, as two finite values below
    :data:`MAX_FLOW`.

    Parameters
    ----------
    d : array_like, shape (2,)
        ``(F, zF)``.
    name : str
        The argument's name, for the messages.
    """
    return _bounded(name, as_array(name, d, shape=(2,)), MAX_FLOW, "feed flow and composition")
