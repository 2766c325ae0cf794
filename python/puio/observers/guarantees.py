"""What a Lyapunov matrix certifies of a stack of error matrices: the decay rate, the pole-disk radius
and the pole locations, recomputed from the matrices (shared by the polytopic and the nonlinear
observer)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla
from numpy.typing import NDArray

from ..errors import DesignError

__all__ = ["Guarantees", "lyapunov_guarantees"]

Array = NDArray[np.float64]


@dataclass(frozen=True)
class Guarantees:
    """What the returned observer really achieves, recomputed from its matrices."""

    decay: float
    """Certified decay rate: the largest ``s`` with ``Lam_i^T P + P Lam_i + 2 s P <= 0`` at every
    vertex (so for every convex combination and any scheduling speed)."""
    radius: float
    """Certified radius: ``max_i ||P^(1/2) Lam_i P^(-1/2)||_2``; every eigenvalue of every convex
    combination lies in the disk of this radius."""
    spectral_abscissa: Array
    """Largest real part of the eigenvalues of each vertex error matrix."""
    max_modulus: Array
    """Largest eigenvalue modulus of each vertex error matrix."""
    gain_norm: Array
    """``||Kbar_i||_2`` per vertex."""
    noise_gain: Array | None = None
    """Per vertex, the H2 norm from measurement noise to ``dhat`` (recomputed from the matrices by a
    Lyapunov equation, see :meth:`puio.PIObserver.noise_gain`), for the design's ``noise`` covariance
    (unit white noise on every output when none was given). With per-sample measurement noise of
    standard deviation ``s`` at step ``dt``, the stationary standard deviation of ``dhat`` is about
    ``noise_gain * s * sqrt(dt)`` (for the unit-noise gain)."""
    noise_bound: float | None = None
    """``objective="h2"``/``"hinf"``: the bound the LMIs proved on that norm at every vertex (and every
    frozen convex combination), for the design's noise; at least ``noise_gain.max()`` for ``"h2"``."""


def lyapunov_guarantees(Lam: Array, P: Array, Kbar: Array, noise_gain: Array | None = None) -> Guarantees:
    """What ``P`` certifies of every error matrix of the stack ``Lam``.

    Parameters
    ----------
    Lam : ndarray, shape (J, na, na)
        The error matrices ``Abar_i - Kbar_i Cbar``.
    P : ndarray, shape (na, na)
        A symmetric positive definite Lyapunov matrix.
    Kbar : ndarray, shape (J', na, p)
        The gains (their norms are reported).
    noise_gain : ndarray, optional
        The noise gains to report along (see :attr:`Guarantees.noise_gain`).

    Returns
    -------
    Guarantees
        The decay rate (the smallest over the stack) and radius (the largest) that ``P`` proves,
        the eigenvalues' real parts and moduli, and the gain norms.
    """
    try:
        Lc = np.linalg.cholesky(P)  # P = Lc Lc^T
    except np.linalg.LinAlgError:
        w = np.linalg.eigvalsh(0.5 * (P + P.T))
        raise DesignError(
            f"the Lyapunov matrix P is not positive definite to working precision (eigenvalues from {w[0]:.3g} "
            f"to {w[-1]:.3g}): the design is too ill-conditioned to certify; for a column, larger process "
            "intensities (`process=`, q_x above 1e-10) or fewer states (the compartment formulation) give a "
            "better-conditioned one"
        ) from None
    decays, radii = [], []
    for A in Lam:
        X = sla.solve_triangular(Lc, (A.T @ P + P @ A), lower=True)
        X = sla.solve_triangular(Lc, X.T, lower=True)
        decays.append(-np.max(np.linalg.eigvalsh(0.5 * (X + X.T))) / 2)
        Y = Lc.T @ A @ np.linalg.inv(Lc.T)
        radii.append(np.linalg.norm(Y, 2))
    eig = [np.linalg.eigvals(A) for A in Lam]
    return Guarantees(
        decay=float(min(decays)),
        radius=float(max(radii)),
        spectral_abscissa=np.array([e.real.max() for e in eig]),
        max_modulus=np.array([np.abs(e).max() for e in eig]),
        gain_norm=np.array([np.linalg.norm(k, 2) for k in Kbar]),
        noise_gain=noise_gain,
    )
