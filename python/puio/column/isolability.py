"""Whether a sensor layout lets a bank of observers isolate every single sensor fault, before any
observer is designed: the test of :func:`puio.diagnosability` on the steady-state signatures.

A bank (the generalised observer scheme) isolates a fault of sensor ``i`` when the observer with every
sensor detects it and so does every member without a sensor ``j != i`` (the member without ``i`` alone
stays quiet). At steady state an observer with integral action on the unknown inputs explains every
offset of its readings that a change of the unknowns could cause (the span of the columns of the
steady-state gain ``G`` over the unknowns, :func:`~puio.column.sensors.steady_state_gain`): what is
left of a bias ``b e_i`` is its part off that span, ``r = (I - G (G^T G)^+ G^T) b e_i`` in units of the
noise. Over a window of ``W`` samples of white noise the test statistic is then noncentral chi-square
with ``q`` degrees of freedom (the member's sensors) and noncentrality ``lambda = W ||r||^2``, and one
window detects the fault with the probability ``ncx2.sf(chi2.ppf(1 - false_alarm, q), q, lambda)``
(``scipy.stats``), the computation :func:`puio.diagnosability` makes with the designed observers'
signatures and innovation covariances.

The members must exist as well: with both ``F`` and ``zF`` unknown, a design refuses sensors whose
gains of the two are nearly collinear (a joint error ``COLLINEAR_INFLATION`` times either alone's, as
:func:`puio.observability_report` and the designs judge it); :func:`members_estimable` applies the
same rule to every layout without one sensor.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray
from scipy import stats

#: The longest window of the diagnosis' test, in samples (a window no run could fill would test nothing).
MAX_WINDOW = 10_000

__all__ = ["COLLINEAR_INFLATION", "isolation_table", "isolation_margin", "members_estimable"]

Array = NDArray[np.float64]

#: ``1 / sqrt(1 - cos^2)`` above which two unknowns are called nearly collinear: their joint error is
#: this many times the error of each alone (cosine 0.99995).
COLLINEAR_INFLATION = 100.0


def _detect(Gs: Array, bias: Array, window: int, false_alarm: float) -> Array:
    """Detection probability of each bias (columns of ``bias``, noise units) by one window of an
    observer on the rows of ``Gs`` (its noise-scaled gain over the unknowns)."""
    q = Gs.shape[0]
    P = np.eye(q) - Gs @ np.linalg.pinv(Gs)
    lam = window * np.sum((P @ bias) ** 2, axis=0)
    thr = stats.chi2.ppf(1.0 - false_alarm, q)
    return np.asarray(stats.ncx2.sf(thr, q, np.maximum(lam, 1e-300)), dtype=float)


def isolation_table(
    G: Array,
    trays: Sequence[int],
    cols: Sequence[int],
    *,
    noise: float,
    bias: float = 0.5,
    window: int = 10,
    false_alarm: float = 1e-3,
) -> Array:
    """``(p, 1 + p)``: the probability that one window detects a bias ``bias`` of sensor ``i`` (row) in
    the observer with every sensor (column 0) and in the member without sensor ``j`` (column ``1 + j``;
    NaN on the diagonal), at steady state (see the module docstring).

    Parameters
    ----------
    G : ndarray, shape (N, 2)
        ``dy/dd`` of a sensor on each tray.
    trays : sequence of int
        The sensors' trays (from 1).
    cols : sequence of int
        The columns of ``d = (F, zF)`` that are unknown.
    noise : float
        Standard deviation of a sensor's noise.
    bias, window, false_alarm
        The bias (the sensors' unit), samples per window, and the false-alarm probability of a window.
    """
    t = np.asarray(trays, dtype=int)
    p = t.size
    Gs = G[t - 1][:, list(cols)] / noise
    out = np.full((p, 1 + p), np.nan)
    out[:, 0] = _detect(Gs, np.eye(p) * (bias / noise), window, false_alarm)
    for j in range(p):
        keep = [i for i in range(p) if i != j]
        out[keep, 1 + j] = _detect(Gs[keep], np.eye(p - 1) * (bias / noise), window, false_alarm)
    return out


def isolation_margin(G: Array, trays: Sequence[int], cols: Sequence[int], **kwargs: float) -> float:
    """The smallest detection probability over the table of :func:`isolation_table` (every sensor's
    bias in the full observer and in every member that keeps the sensor): every single sensor fault is
    isolable when it exceeds the ``power`` of :func:`puio.diagnosability` (0.5). 0 with fewer sensors
    than the unknowns plus two (a member then has no reading left over to test)."""
    if len(trays) < len(cols) + 2:
        return 0.0
    table = isolation_table(G, trays, cols, **kwargs)  # type: ignore[arg-type]
    return float(np.nanmin(table))


def members_estimable(
    G: Array, trays: Sequence[int], cols: Sequence[int], *, collinear: bool = True, floor: float = 0.0
) -> bool:
    """Whether the unknowns stay estimable without any one of the sensors on ``trays``: a gain of full
    rank (else the observer's integrators of the unknowns are undetectable and no gain stabilises
    them), and with two unknowns (``collinear``) a joint steady-state error below
    ``COLLINEAR_INFLATION`` times what either alone would have (``sqrt((G^T G)^-1_nn) ||G_n||``), the
    rule by which a design refuses nearly collinear gains at its region's centre.

    ``floor``: the smallest singular value each member's gain (``G``'s unit) must reach as well. The
    rank test alone is relative to the gain's own size; at an operating point where the sensors'
    trays hold a pure component (a stripped section) the gain is tiny but of full rank, the
    augmented pair's integrators fail the PBH test at 0 to rounding and the design's Riccati
    equation has no stabilising solution."""
    t = list(trays)
    for j in range(len(t)):
        g = G[[s - 1 for i, s in enumerate(t) if i != j]][:, list(cols)]
        if g.shape[0] < g.shape[1] or not np.all(np.isfinite(g)):
            return False
        if floor > 0 and float(np.linalg.svd(g, compute_uv=False)[-1]) < floor:
            return False
        g = g / max(float(np.abs(g).max()), 1e-300)
        _, sv, vt = np.linalg.svd(g, full_matrices=False)
        if sv[-1] <= 1e-8 * max(sv[0], 1e-300):
            return False
        if collinear and g.shape[1] == 2:  # sqrt(diag((G^T G)^-1)) from the singular values
            inflation = np.sqrt(np.sum((vt / sv[:, None]) ** 2, axis=0)) * np.linalg.norm(g, axis=0)
            if float(inflation.max()) >= COLLINEAR_INFLATION:
                return False
    return True
