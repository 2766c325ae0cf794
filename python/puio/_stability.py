"""The RK4 step check: the largest stable step of classical RK4 for given eigenvalues, and the
refusal of a ``dt`` that would make a run blow up."""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .errors import SimulationError

__all__ = ["rk4_max_step", "check_step"]


def _rk4_amplification(z: NDArray[np.complex128]) -> NDArray[np.float64]:
    return np.abs(1 + z + z**2 / 2 + z**3 / 6 + z**4 / 24)


def rk4_max_step(eigenvalues: ArrayLike) -> float:
    """The largest step for which classical RK4 is stable on every eigenvalue with ``Re < 0``.

    Modes with ``Re >= 0`` are not decaying and set no limit.

    Parameters
    ----------
    eigenvalues : array_like
        Eigenvalues (real or complex) of the linear(ised) system.

    Returns
    -------
    float
        The step bound; ``inf`` if no eigenvalue limits it.

    Examples
    --------
    >>> round(rk4_max_step([-1.0]), 4)  # the real-axis limit of RK4
    2.7853
    """
    lam = np.unique(np.asarray(eigenvalues, dtype=complex).ravel())
    lam = lam[lam.real < 0]
    if lam.size == 0:
        return float("inf")
    # Along the ray h -> h * lam the stable set of RK4 is an interval [0, h*]; bisect for h*
    # (vectorised over the eigenvalues). Rays that stay stable up to 3 / |lam| (close to the
    # imaginary axis, where RK4 reaches about 2.83 / |lam|) are cut there: a conservative limit.
    lo, hi = np.zeros(lam.size), 3.0 / np.abs(lam)
    stable_far = _rk4_amplification(lam * hi) <= 1.0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        ok = _rk4_amplification(lam * mid) <= 1.0
        lo, hi = np.where(ok, mid, lo), np.where(ok, hi, mid)
    lo = np.where(stable_far, 3.0 / np.abs(lam), lo)
    return float(lo.min())


def check_step(dt: float, eigenvalues: NDArray[Any], what: str) -> None:
    """Raises :class:`SimulationError` if RK4 with step ``dt`` is unstable on ``eigenvalues``."""
    h = rk4_max_step(eigenvalues)
    if dt > h:
        fastest = eigenvalues[np.argmax(np.abs(eigenvalues))] if eigenvalues.size else 0
        raise SimulationError(
            f"`dt` = {dt} is too large: RK4 is unstable on the {what} (fastest eigenvalue {fastest:.4g}); "
            f"use dt <= {h:.4g}, or check_step=False to run anyway"
        )
