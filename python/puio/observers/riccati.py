"""The observer Riccati equation, shared by both designs: the gain of the polytopic observer's
``method="riccati"`` (at the vertex mean) and the Kalman gains of the nonlinear observer (at each
design point), with the Lyapunov certificate a Riccati solution gives.

For an augmented pair ``(A, C)`` with weights ``Q`` (process) and ``R`` (measurement), the filter
Riccati equation of ``A + shift I``,

    (A + shift I) S + S (A + shift I)^T - S C^T R^-1 C S + Q = 0,

has a stabilising solution ``S`` when the pair is detectable; the gain ``K = S C^T R^-1`` puts every
eigenvalue of ``A - K C`` left of ``-shift`` (a prescribed degree of stability), and ``P = S^-1``
proves it: ``Lam^T P + P Lam <= -2 shift P`` for ``Lam = A - K C``.
"""

from __future__ import annotations

import warnings

import numpy as np
import scipy.linalg as sla
from numpy.typing import NDArray

from ..errors import DesignError

__all__ = ["riccati_gain", "riccati_certificate"]

Array = NDArray[np.float64]


def riccati_gain(
    A: Array, C: Array, Q: Array | None = None, R: Array | None = None, shift: float = 0.0
) -> tuple[Array, Array]:
    """The steady-state gain of the observer Riccati equation of ``A + shift I`` (see the module
    docstring).

    Parameters
    ----------
    A : ndarray, shape (na, na)
        The augmented state matrix.
    C : ndarray, shape (p, na)
        The augmented output matrix.
    Q : ndarray, shape (na, na), optional
        Process-noise intensity (default the identity).
    R : ndarray, shape (p, p), optional
        Measurement-noise intensity (default the identity).
    shift : float
        The degree of stability the gain prescribes.

    Returns
    -------
    (ndarray, ndarray)
        The gain ``K = S C^T R^-1`` (na, p) and the symmetric solution ``S`` (na, na).

    Raises
    ------
    numpy.linalg.LinAlgError, ValueError
        From :func:`scipy.linalg.solve_continuous_are` when no stabilising solution exists (each
        caller says what that means for its model).
    """
    na, p = A.shape[0], C.shape[0]
    S = sla.solve_continuous_are(
        (A + shift * np.eye(na)).T, C.T, np.eye(na) if Q is None else Q, np.eye(p) if R is None else R
    )
    S = 0.5 * (S + S.T)
    K = S @ C.T if R is None else S @ C.T @ np.linalg.inv(R)
    return K, S


def riccati_certificate(A: Array, C: Array, K: Array, S: Array, *, hint: str = "") -> Array:
    """A Lyapunov matrix of the error dynamics ``A - K C`` of a Riccati gain: ``S^-1``, or, where
    ``S`` is too ill-conditioned to invert (weakly observed modes, as of a long column), the
    solution of ``Lam^T P + P Lam = -I``.

    Parameters
    ----------
    A, C : ndarray
        The augmented pair the gain was computed for.
    K : ndarray
        The gain, from :func:`riccati_gain`.
    S : ndarray
        The Riccati solution, from :func:`riccati_gain`.
    hint : str
        Appended to the error when the gain does not stabilise ``A - K C`` (what to do about it).

    Returns
    -------
    ndarray, shape (na, na)
        ``P``.

    Raises
    ------
    DesignError
        The gain does not stabilise the error dynamics, or their Lyapunov equation is singular.
    """
    na = A.shape[0]
    w = np.linalg.eigvalsh(S)
    if w.min() > 1e-12 * w.max():
        return np.asarray(np.linalg.inv(S), dtype=np.float64)
    lam = A - K @ C
    ev = np.linalg.eigvals(lam)
    if ev.real.max() >= -1e-9 * max(1.0, float(np.abs(ev).max())):
        raise DesignError(
            "the Riccati gain does not stabilise the observer's error dynamics at a design point (spectral "
            f"abscissa {ev.real.max():.3g})" + hint
        )
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)  # a near-singular Lyapunov equation: no certificate
        try:
            P = sla.solve_continuous_lyapunov(lam.T, -np.eye(na))
        except (RuntimeWarning, np.linalg.LinAlgError, ValueError) as exc:
            raise DesignError(f"no Lyapunov certificate of the Riccati gain at a design point ({exc})") from None
    return 0.5 * (P + P.T)
