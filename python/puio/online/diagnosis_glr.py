"""Which fault explains an alarm: a generalised likelihood ratio on the innovations' fault
signatures (the docs page "When a sensor lies", "Which fault").

To first order, a fault that starts at the sample ``theta`` adds to the main observer's innovations
a known response times its size ``s``: ``e_k = s g_H(k - theta) + noise``. The responses come from the
observer's own linearised error dynamics (:mod:`.diagnosis_model`),

    xi_{k+1} = Ad xi_k + b_H(k),        e_k = Cbar xi_k + c_H(k),

with, per unit of the fault,

* an actuator that does not apply its command (the plant runs on ``u + du``): ``b = int_0^h exp(A_e s)
  ds [U J_u; 0]``, ``c = C_u`` (``J_u`` the balances' Jacobian in ``(L, V)``, ``C_u`` the eliminated
  trays' dependence on it);
* a bias of sensor ``i``: the reading enters as its noise does, ``b = Bd e_i``, ``c = e_i``;
* a drift of sensor ``i`` (unit per minute): the same with the input ``(k - theta) h``.

Over the last windows of the test (their means ``m_n``, covariances ``V_n``), the fit of hypothesis
``H`` with onset ``theta`` leaves ``J = sum_n m_n^T V_n^-1 m_n - (sum_n g^T V_n^-1 m_n)^2 /
sum_n g^T V_n^-1 g`` (``g`` the window means of the response), minimised over ``theta``: the generalised
likelihood ratio of Willsky and Jones (IEEE Trans. Automatic Control 21(1), 1976). The best
hypothesis is the one with the least ``J``; it explains the record when ``J`` is within the
chi-square quantile of ``N p - 2`` degrees of freedom (the windows' values less the size and the
onset fitted). The windows are taken as independent (the test's own covariance per window).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import scipy.linalg as sla
from numpy.typing import NDArray
from scipy import stats

__all__ = [
    "HISTORY",
    "TOLERANCE",
    "FIT_LEVEL",
    "input_columns",
    "node_signatures",
    "window_signatures",
    "glr_fit",
    "explain",
    "since",
]

Array = NDArray[np.float64]

#: Windows of the test the fit looks back over (40 min with 5-min windows).
HISTORY = 8
#: The responses are the linearisation's: taken as known within this fraction over a fault.
TOLERANCE = 0.3
#: The probability with which the fit test rejects a hypothesis that holds (small: the responses are
#: approximate, and a fault of the right kind should not be left unexplained for their error).
FIT_LEVEL = 1e-5


def input_columns(form: Any, x: Array, u: Array, d: Array) -> tuple[Array, Array]:
    """``(Bu, Cu)``: how an error ``du`` of the applied ``(L, V)`` enters the augmented error of an
    observer of formulation ``form`` (``(n + l, 2)``, the unknowns' rows zero) and its innovation
    directly (``(p, 2)``: through eliminated measured trays; zero for a dynamic model)."""
    Bs, Cu = form.input_jacobians(x, u, d)
    Bu = np.zeros((form.n + len(form.unknown), 2))
    Bu[: form.n] = Bs
    return Bu, Cu


def node_signatures(A: Array, B: Array, C: Array, Bu: Array, Cu: Array, h: float, horizon: int) -> Array:
    """``(horizon, 2 + 2p, p)``: the innovation ``k`` samples after a unit step of each fault (the
    reflux, the boilup, a bias of each sensor, a drift of each sensor of one unit per minute) at a
    node: ``A`` the frozen error matrix ``Abar - Kbar Cbar``, ``B = -Kbar`` the readings' input
    (``M = 0``), ``(Bu, Cu)`` the actuators' (:func:`input_columns`).

    A sensor's fault enters as its noise does (held over the period). An actuator's moves the plant,
    and the observer is corrected over each period by the reading held from its start: its error obeys
    ``xi' = A xi + Bu du - B Cbar (z - z_k)`` (``z`` the plant's own response ``z' = Abar z + Bu du``),
    so the plant's motion within the period enters too; the three (``z``, ``xi``, ``z_k``) are
    stepped exactly over each period."""
    p, na = C.shape[0], A.shape[0]
    eye = np.eye(p)
    Abar = A - B @ C
    M = np.zeros((3 * na + 2, 3 * na + 2))
    M[:na, :na], M[:na, 3 * na :] = Abar, Bu
    M[na : 2 * na, :na], M[na : 2 * na, na : 2 * na], M[na : 2 * na, 2 * na : 3 * na] = -B @ C, A, B @ C
    M[na : 2 * na, 3 * na :] = Bu
    Phi = sla.expm(M * h)
    Ad_act, Bd_act = Phi[: 3 * na, : 3 * na], Phi[: 3 * na, 3 * na :]
    E = sla.expm(np.block([[A, B], [np.zeros((p, na + p))]]) * h)
    Ad, Bd = E[:na, :na], E[:na, na:]
    out = np.empty((horizon, 2 + 2 * p, p))
    s = np.zeros((3 * na, 2))
    xi = np.zeros((na, 2 * p))
    for k in range(horizon):
        t = k * h
        out[k, :2] = (C @ s[na : 2 * na] + Cu).T
        out[k, 2 : 2 + p] = (C @ xi[:, :p] + eye).T
        out[k, 2 + p :] = (C @ xi[:, p:] + t * eye).T
        s = Ad_act @ s + Bd_act
        s[2 * na :] = s[:na]  # the reading held from the next sample on
        xi[:, :p] = Ad @ xi[:, :p] + Bd
        xi[:, p:] = Ad @ xi[:, p:] + t * Bd
    return out


def window_signatures(sig: Array, n_win: int, w: int) -> Array:
    """``(Theta, N, H, p)``: the mean of each response over each of ``n_win`` consecutive windows of
    ``w`` samples, for every onset ``theta`` from the first window's first sample to the last's last
    (responses past their horizon held at their last value)."""
    K, H, p = sig.shape
    cum = np.concatenate([np.zeros((1, H, p)), np.cumsum(sig, axis=0)])  # cum[l]: sum of the first l

    def c(lag: NDArray[np.intp]) -> Array:
        lag = np.maximum(lag, 0)
        past = np.maximum(lag - K, 0)
        return cum[np.minimum(lag, K)] + past[..., None, None] * sig[-1]

    theta = np.arange(n_win * w)
    starts = np.arange(n_win) * w
    lo = starts[None, :] - theta[:, None]
    return (c(lo + w) - c(lo)) / w


def glr_fit(sig: Array, scale: Array, means: Array, V: Array, w: int) -> tuple[Array, Array, int] | None:
    """The fit of every hypothesis over the windows ``means`` (``(N, p)``, oldest first, NaN rows
    left out) with covariances ``V`` (``(N, p, p)``), the responses ``sig`` (``(K, H, p)``) each
    scaled by ``scale`` (``(H,)``): ``(J, size, windows)``, per hypothesis the least ``J`` over the
    onsets and its fitted size, and the complete windows. Each window's covariance takes in the
    response's own uncertainty, ``TOLERANCE`` of it (Sherman-Morrison on ``V + (e s g)(e s g)^T``).
    None when no window is complete."""
    ok = np.all(np.isfinite(means), axis=1)
    if not ok.any():
        return None
    g = window_signatures(sig * scale[None, :, None], means.shape[0], w)[:, ok]  # (Theta, N, H, p)
    m, Vi = means[ok], np.linalg.inv(V[ok])
    Vm = np.einsum("nab,nb->na", Vi, m)
    b = np.einsum("tnha,na->th", g, Vm)
    a = np.einsum("tnha,nab,tnhb->th", g, Vi, g)
    s = np.where(a > 1e-300, b / np.where(a > 1e-300, a, 1.0), 0.0)
    r = m[None, :, None, :] - s[:, None, :, None] * g  # what is left, (Theta, N, H, p)
    e = TOLERANCE * s[:, None, :, None] * g
    rr = np.einsum("tnha,nab,tnhb->tnh", r, Vi, r)
    re = np.einsum("tnha,nab,tnhb->tnh", r, Vi, e)
    ee = np.einsum("tnha,nab,tnhb->tnh", e, Vi, e)
    J = (rr - re**2 / (1.0 + ee)).sum(axis=1)  # (Theta, H)
    best = np.argmin(J, axis=0)
    H = np.arange(J.shape[1])
    return J[best, H], s[best, H], int(ok.sum())


def explain(
    sig: Array,
    u: Array,
    means: Array,
    V: Array,
    w: int,
    false_alarm: float,
    steady: Array,
    power: float = 0.5,
) -> tuple[str, float, bool, bool] | None:
    """The actuator fit the decisions take (:class:`~.diagnosis_logic.Decider`): ``(input, size,
    consistent, better than any sensor's)`` over the windows ``means`` (oldest first, the current
    last) with covariances ``V``, the responses ``sig`` (``(K, H, p)``, per unit of ``(L, V)``; sized
    relative to the commanded ``u``).

    ``consistent``: the better actuator's ``J`` is within the chi-square quantile ``1 - FIT_LEVEL`` of
    ``N p - 2`` degrees of freedom, it fits better than the other actuator by the likelihood-ratio
    test of one degree of freedom at ``false_alarm``, and the fitted error is one the test detects
    once the observer has settled (its stationary signature ``steady[:, j]`` times the size, ``(p,
    2)``, detected by one window with probability above ``power``, as :func:`puio.diagnosability`
    counts it): an error the unknown inputs would absorb is not named."""
    p = means.shape[1]
    scale = np.r_[np.asarray(u, dtype=float)[:2], np.ones(sig.shape[1] - 2)]
    fit = glr_fit(sig, scale, means, V, w)
    if fit is None:
        return None
    J, size, n = fit
    j = int(np.argmin(J[:2]))
    g = steady[:, j] * u[j] * size[j]
    lam = float(g @ np.linalg.solve(V[-1], g))
    seen = lam > 0 and float(stats.ncx2.sf(stats.chi2.ppf(1.0 - false_alarm, p), p, lam)) > power
    fits = J[j] < stats.chi2.ppf(1.0 - FIT_LEVEL, max(n * p - 2, 1))
    apart = J[1 - j] - J[j] > stats.chi2.ppf(1.0 - false_alarm, 1)
    return ("L", "V")[j], float(size[j]), bool(fits and apart and seen), bool(J[j] < J[2:].min())


def since(starts: Array, k: int, active_start: float | None) -> int:
    """The first of the windows (start times ``starts``, the current one ``k``) the fit uses: the
    one before the active fault's first window (the current one's without a fault), at most
    ``HISTORY`` back."""
    first = k if active_start is None else int(np.searchsorted(starts, active_start - 1e-9))
    return max(0, k - HISTORY + 1, first - 1)
