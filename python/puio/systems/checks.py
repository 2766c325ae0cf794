"""What the structural checks of descriptor systems share: the numerical rank, an exactly balanced
pencil for the regularity test, and the outcome types, :class:`Check` (one test, read as a sentence:
what was tested, with the numbers) and :class:`Report` (a tuple of them)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["Check", "Report", "numerical_rank", "balanced_pencil", "smallest_values"]

Array = NDArray[np.float64]


def numerical_rank(M: ArrayLike, rtol: float | None = None) -> tuple[int, NDArray[np.float64]]:
    """``(rank, singular values)`` of ``M`` with numpy's default tolerance (or ``rtol * s_max``)."""
    M = np.atleast_2d(np.asarray(M))
    if M.size == 0:
        return 0, np.zeros(0)
    s = np.linalg.svd(M, compute_uv=False)
    tol = (rtol if rtol is not None else max(M.shape) * np.finfo(float).eps) * (s[0] if s.size else 0.0)
    return int(np.sum(s > tol)), s


def balanced_pencil(E: Array, A: Array) -> tuple[Array, Array]:
    """``(D1 E D2, D1 A D2)`` with diagonal ``D1``, ``D2`` of powers of 2 chosen so that the largest
    entry of ``|E| + |A|`` in each row and column is about 1 (rows, then columns, repeated until
    nothing changes). Exact in floating point; zero rows and columns are left alone."""
    M = np.abs(E) + np.abs(A)
    lr, lc = np.zeros(M.shape[0], dtype=np.int64), np.zeros(M.shape[1], dtype=np.int64)

    def scaled(X: Array) -> Array:  # X * 2^(lr_i + lc_j), exact; zeros stay zero (ldexp, not a product)
        with np.errstate(over="ignore"):
            return np.ldexp(X, lr[:, None] + lc[None, :])

    with np.errstate(divide="ignore"):
        for _ in range(8):
            S = scaled(M)
            rmax = S.max(axis=1) if S.size else np.zeros(0)
            dr = np.where(rmax > 0, -np.round(np.log2(np.where(rmax > 0, rmax, 1.0))), 0.0).astype(np.int64)
            lr += dr
            S = scaled(M)
            cmax = S.max(axis=0) if S.size else np.zeros(0)
            dc = np.where(cmax > 0, -np.round(np.log2(np.where(cmax > 0, cmax, 1.0))), 0.0).astype(np.int64)
            lc += dc
            if not dr.any() and not dc.any():
                break
    return scaled(E), scaled(A)


@dataclass(frozen=True)
class Check:
    """The outcome of one structural test: ``bool(check)`` says whether it passed.

    Attributes
    ----------
    name : str
        What was tested.
    passed : bool
        Whether it passed.
    detail : str
        The numbers behind the verdict.
    """

    name: str
    passed: bool
    detail: str

    def __bool__(self) -> bool:
        return self.passed

    def __str__(self) -> str:
        return f"[{'ok' if self.passed else 'FAILED'}] {self.name}: {self.detail}"


class Report(tuple):
    """A tuple of :class:`Check` that prints one line per check; truthy when all passed."""

    def __bool__(self) -> bool:
        return all(self)

    def __str__(self) -> str:
        return "\n".join(str(c) for c in self)

    def failed(self) -> list[Check]:
        return [c for c in self if not c]


def smallest_values(s: NDArray[np.float64], k: int = 3) -> str:
    """The ``k`` smallest of ``s``, sorted, as a short list for a message."""
    return ", ".join(f"{v:.3g}" for v in np.sort(s)[:k])
