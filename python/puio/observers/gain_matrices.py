"""``(U, M)`` of ``U E + M C = I``: how a PI observer of a descriptor model reads its states from
``z`` and the measurements (``xhat = z + M y``), shared by the polytopic observer and the
descriptor formulation of the nonlinear one.

Choice of ``U``, ``M``: the general solution of ``U E + M C = I`` is
``[U M] = pinv([E; C]) + Z (I - [E; C] pinv([E; C]))``. The paper takes ``Z = 0``; then ``U``
ignores the algebraic equations (the zero rows of ``E``), ``U A_i`` has zero rows there and the
augmented pair is not detectable (the paper's own example fails). puio's default puts weight on
the algebraic equations: with ``W`` an orthonormal basis of the left null space of ``E`` (the
algebraic equations ``W^T (A x + B u + R d + offset) = 0``), ``U = pinv-part + w * W W^T`` (square ``E``),
which keeps ``U E + M C = I`` and makes the algebraic residuals act on the error.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import scipy.linalg as sla
from numpy.typing import ArrayLike, NDArray

from .._util.validate import as_array, choice, real
from ..errors import ArgumentError, DesignError, DimensionError
from ..systems.descriptor import numerical_rank

__all__ = ["observer_gain_matrices"]

Array = NDArray[np.float64]


def observer_gain_matrices(
    E: Array,
    C: Array,
    *,
    variant: str = "general",
    Z: ArrayLike | None = None,
    algebraic_weight: float = 1.0,
    A: Array | None = None,
) -> tuple[Array, Array]:
    """``(U, M)`` solving ``U E + M C = I``.

    Parameters
    ----------
    E, C : ndarray
        Descriptor and output matrices of the design model, shapes (m, n) and (p, n).
    variant : {"general", "paper"}
        ``"paper"``: ``[U M] = pinv([E; C])`` (the paper's eq. (6)); ``"general"``: that plus the
        algebraic equations with weight ``algebraic_weight`` (see the module docstring).
    algebraic_weight : float
        Weight of the algebraic equations for ``variant="general"``.
    Z : array_like, shape (n, m + p), optional
        An explicit free parameter ``Z`` of ``[U M] = pinv(T) + Z (I - T pinv(T))``; overrides
        ``variant``.
    A : ndarray, shape (m, n), optional
        A state matrix (e.g. the vertex mean); needed by ``"general"`` only for non-square ``E``,
        where the algebraic residuals ``W^T A e`` enter as ``-(W^T A)^T W^T`` (a descent direction).

    Examples
    --------
    >>> import puio
    >>> sys = puio.examples.paper()
    >>> U, M = observer_gain_matrices(sys.E, sys.C)
    >>> bool(np.allclose(U @ sys.E + M @ sys.C, np.eye(5)))
    True
    """
    E = as_array("E", E, ndim=2)
    C = as_array("C", C, ndim=2)
    m, n = E.shape
    if C.shape[1] != n:
        raise DimensionError(f"`C` must have {n} columns (as many as `E`), got shape {C.shape}")
    variant = choice("variant", variant, ("general", "paper"))
    w = real("algebraic_weight", algebraic_weight)
    if A is not None:
        A = as_array("A", A, shape=(m, n))
    T = np.vstack([E, C])
    r, _ = numerical_rank(T)
    if r < n:
        raise DesignError(
            f"impulse unobservable: rank [E; C] = {r} < n = {n}, so U E + M C = I has no solution; measure every "
            "algebraic state, make the unmeasured ones dynamic (for a column: Column.reduce(dynamic_trays=...)), or, "
            "for a column with a few sensors, use the nonlinear observer, which eliminates the unmeasured trays: "
            "puio.design_observer(column.reduce(measured=[...]), region=puio.Region(...))"
        )
    Tp: NDArray[Any] = np.linalg.pinv(T)
    Pi = np.eye(T.shape[0]) - T @ Tp
    if Z is not None:
        Zm = as_array("Z", Z, shape=(n, T.shape[0]))
        UM = Tp + Zm @ Pi
    elif variant == "paper":
        UM = Tp
    elif variant == "general":
        null_E = sla.null_space(E.T)  # columns w with w^T E = 0: the algebraic equations
        if null_E.shape[1] == 0:
            UM = Tp
        else:
            if m == n:
                Y = null_E
            elif A is not None:
                Y = -(null_E.T @ A).T
            else:
                raise ArgumentError("`A` is needed for variant='general' with a non-square E")
            Zm = np.zeros((n, T.shape[0]))
            Zm[:, :m] = w * Y @ null_E.T
            UM = Tp + Zm @ Pi
    else:
        raise ArgumentError(f"`variant` must be 'general' or 'paper', got {variant!r}")
    return UM[:, :m], UM[:, m:]
