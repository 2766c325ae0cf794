"""When the inputs ``(L, V)`` and the feed ``(F, zF)`` make an operating point a column can run at:
``L > 0``, ``F > 0``, ``L < V < L + F`` (a distillate ``D = V - L`` and a bottoms ``B = L + F - V``
that are both positive) and ``zF`` in [0, 1]. One test, sample by sample, for the column's own check
of one point and for the online estimator's check of a record of inputs."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

__all__ = ["first_infeasible"]


def first_infeasible(
    L: ArrayLike, V: ArrayLike, F: ArrayLike, zF: ArrayLike, f_estimated: bool = False
) -> tuple[int, str] | None:
    """The first sample that is not a feasible operating point, and the condition it breaks.

    Parameters
    ----------
    L, V, F, zF : array_like
        Reflux, boil-up, feed rate and feed composition, scalars or arrays of one length.
    f_estimated : bool
        ``F`` is the largest value an observer can estimate rather than a measured one (said in the
        bottoms condition).

    Returns
    -------
    tuple of (int, str) or None
        ``(sample index, "need ...")``, or None when every sample is feasible.

    Examples
    --------
    >>> first_infeasible([1.0, 2.0], [1.5, 1.5], 1.0, 0.5)
    (1, 'need V > L (distillate D = V - L > 0)')
    >>> first_infeasible(1.0, 1.5, 1.0, 0.5) is None
    True
    """
    L, V, F, zF = np.broadcast_arrays(*(np.atleast_1d(np.asarray(a, dtype=float)) for a in (L, V, F, zF)))
    tests = [
        (L > 0, "need L > 0"),
        (F > 0, "need F > 0"),
        (V > L, "need V > L (distillate D = V - L > 0)"),
        (
            V < L + F,
            "need V < L + F (bottoms B = L + F - V > 0" + (", F at most its largest estimate)" if f_estimated else ")"),
        ),
        ((zF >= 0) & (zF <= 1), "need zF in [0, 1]"),
    ]
    for ok, need in tests:
        if not ok.all():
            return int(np.argmin(ok)), need
    return None
