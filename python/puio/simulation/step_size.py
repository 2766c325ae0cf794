"""The RK4 step check: the largest stable step of classical RK4 for given eigenvalues, and the
refusal of a ``dt`` that would make a run blow up."""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import ArgumentError, SimulationError

__all__ = ["rk4_max_step", "check_step"]


#: The stability limit of classical RK4 on the negative real axis: the real root of
#: ``|1 + z + z^2/2 + z^3/6 + z^4/24| = 1`` other than 0 is ``z = -2.785293563405...``.
_RK4_REAL = 2.785293563405282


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
    lam = np.unique(_eigenvalues(eigenvalues))
    lam = lam[lam.real < 0]
    if lam.size == 0:
        return float("inf")
    # Along the ray h -> h * lam the stable set of RK4 is an interval [0, h*]; h* = c / |lam| with c
    # depending on the direction only, so bisect for c on the unit directions (vectorised; no
    # overflow for tiny |lam|, whose bound is then inf). Rays that stay stable up to c = 3 (close
    # to the imaginary axis, where RK4 reaches about 2.83) are cut there: a conservative limit.
    mod = np.abs(lam)
    c = np.full(lam.size, _RK4_REAL)  # the real axis: a known constant (a column's modes are real)
    cx = lam.imag != 0
    if cx.any():
        unit = lam.real[cx] / mod[cx] + 1j * (lam.imag[cx] / mod[cx])  # real divisions: exact for subnormal |lam|
        lo, hi = np.zeros(unit.size), np.full(unit.size, 3.0)
        stable_far = _rk4_amplification(unit * hi) <= 1.0
        for _ in range(55):
            mid = 0.5 * (lo + hi)
            ok = _rk4_amplification(unit * mid) <= 1.0
            lo, hi = np.where(ok, mid, lo), np.where(ok, hi, mid)
        c[cx] = np.where(stable_far, 3.0, lo)
    with np.errstate(over="ignore", divide="ignore"):
        return float((c / mod).min())


def _eigenvalues(value: ArrayLike) -> NDArray[np.complex128]:
    """``value`` as finite complex eigenvalues (real and complex numbers; bool and strings refused)."""
    a = np.asarray(value) if not isinstance(value, np.ndarray) else value
    if a.dtype.kind not in "iufc" or (a.dtype.kind == "O" and a.size):
        if a.dtype.kind == "O":
            try:
                a = np.array(value, dtype=complex)
            except (TypeError, ValueError, OverflowError):
                raise ArgumentError("`eigenvalues` must be real or complex numbers") from None
        else:
            raise ArgumentError(f"`eigenvalues` must be real or complex numbers, got dtype {a.dtype}")
    out = np.asarray(a, dtype=complex).ravel()
    if not np.all(np.isfinite(out)):
        raise ArgumentError("`eigenvalues` must be finite")
    return out


def check_step(dt: float, eigenvalues: NDArray[Any], what: str) -> None:
    """Raises :class:`SimulationError` if RK4 with step ``dt`` is unstable on ``eigenvalues``."""
    h = rk4_max_step(eigenvalues)
    if dt > h:
        fastest = eigenvalues[np.argmax(np.abs(eigenvalues))] if eigenvalues.size else 0
        raise SimulationError(
            f"`dt` = {dt} is too large: RK4 is unstable on the {what} (fastest eigenvalue {fastest:.4g}); "
            f"use dt <= {h:.4g}, or check_step=False to run anyway"
        )
