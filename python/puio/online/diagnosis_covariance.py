"""The innovations' covariance tracked along a run (the docs page "When a sensor lies").

:mod:`.diagnosis_model` gives each window the stationary covariance of the first-order error model at
nodes of a grid, blended at the steady state nearest the estimate. Where a column's front crosses
its sensors that is not the covariance the innovations have: the error's covariance ``P`` is not
stationary (it grew while the front sat between sensors, where its position is barely observed, and
is still large when the front reaches one), and the linearisation at the estimate, which lies on no
steady state, is not a blend of the grid's. :class:`CovarianceTrack` follows the extended Kalman
filter's covariance recursion for the fixed-gain observer instead. For each window it linearises the
augmented error once, at the estimate of the window's middle sample (``Abar``, ``Cbar`` from
:meth:`~puio.observers.formulation.Formulation.jacobians`, the gain the schedule has there,
``A_e = Abar - Kbar Cbar``), discretises it over the sampling period (:func:`discretised`: the
exponential, the held noise's input and the process noise over a period in one scaling-and-squaring
pass), and runs the error's covariance through the window's samples,
``P <- Ad P Ad^T + Bd Sigma Bd^T + Bdi Sigma_i Bdi^T + Qd``; the covariance ``V_W`` of the window's
mean sums the innovations' covariances and cross-covariances at those ``P`` (at a stationary ``P``,
the formula of :mod:`.diagnosis_model`). ``P`` starts at the stationary covariance of the first
window's linearisation and is carried from each window to the next. With ``motion``, the mean
``mu mu^T`` of :func:`.diagnosis_model.motion_covariance` at the estimate joins ``V_W``.

``P`` moves on by the window's samples, and over the periods of a gap between two windows (with the
later window's linearisation); a gap within a window, and a reading the observer skipped (its
correction then missing), are not modelled.

Where ``A_e`` is not Hurwitz at the estimate (the gain does not stabilise the linearisation there)
the window takes the grid model's covariance, and ``P`` runs on over it as over a gap, with the next
window's linearisation. The state ``P`` goes with the run:
an online monitor keeps one track per observer and saves ``P`` with its other state.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

import numpy as np
import scipy.linalg as sla
from numpy.typing import NDArray

from ..errors import ArgumentError
from ..observers.lmi import noise_input
from ..observers.nonlinear import NonlinearObserver
from ..simulation.measured import input_noise_std
from .diagnosis_model import motion_covariance, split_jacobians
from .uncertainty import process_matrix, stated_noise

__all__ = ["CovarianceTrack"]

Array = NDArray[np.float64]


def discretised(A: Array, B: Array, Q: Array, h: float) -> tuple[Array, Array, Array]:
    """``(Ad, Bd, Qd)``: ``exp(A h)``, ``int_0^h exp(A s) ds B`` and ``int_0^h exp(A s) Q exp(A^T s) ds``
    (the process noise over a period), by scaling and squaring: over ``tau = h / 2^m`` (``|A| tau <=
    1/64``) by Simpson's rule, ``exp(A tau / 2)`` by its Taylor series, then ``m`` doublings
    ``W <- W + E W E^T``, ``G <- G + E G``, ``E <- E E``. One pass for all three, where an exponential of
    the augmented matrix and a Lyapunov equation (:func:`.diagnosis_model.node_model`'s way) cost twice
    as much; a test checks it against that way."""
    n = A.shape[0]
    norm = float(np.abs(A).sum(axis=1).max()) * h
    m = int(np.ceil(np.log2(norm * 64.0))) if norm > 1.0 / 64.0 else 0
    tau = h / 2.0**m
    half = A * (tau / 2.0)
    Eh, term = np.eye(n), np.eye(n)
    for k in range(1, 9):  # |A tau / 2| <= 1/128: the series' remainder is below 1e-20
        term = term @ half / k
        Eh = Eh + term
    E = Eh @ Eh
    G = tau / 6.0 * (B + 4.0 * (Eh @ B) + E @ B)
    W = tau / 6.0 * (Q + 4.0 * (Eh @ Q @ Eh.T) + E @ Q @ E.T)
    for _ in range(m):
        W = W + E @ W @ E.T
        G = G + E @ G
        E = E @ E
    return E, G, 0.5 * (W + W.T)


class CovarianceTrack:
    """The covariance of each window's mean innovation for one observer along one run.

    Parameters
    ----------
    observer : NonlinearObserver
        Designed with ``noise`` and ``sample_time`` (the stated noise and process intensities are used).
    window : int
        Samples per window.
    input_noise : float or dict, optional
        The noise of the measured inputs the observer is given, as :func:`puio.simulate` takes it.
    motion : ndarray, optional
        The stated rates of the observer's unknown inputs (per minute), whose steady error's mean joins
        every window's covariance.
    """

    def __init__(self, observer: NonlinearObserver, window: int, input_noise: Any = None, motion: Any = None) -> None:
        cov, h, q = stated_noise(observer, None, None, None)
        if cov is None or h is None:
            raise ArgumentError("tracking the innovations' covariance needs the observer's noise and sample_time")
        self.observer = observer
        self.window = int(window)
        self.cov, self.h = np.asarray(cov, dtype=float), float(h)
        na = observer.n_observer_states + observer.n_unknown_inputs
        self.Q = process_matrix(observer, q, na)
        std = input_noise_std(observer, input_noise)
        self.input_cov = None if std is None else np.diag(std**2)
        self.motion = None if motion is None or not np.any(motion) else np.asarray(motion, dtype=float)
        self._gains = np.concatenate([observer.K, observer.Phi], axis=1)  # (J, na, p)
        # with measured inputs: one Jacobian in every input of d gives the observer's and the inputs'
        self._full = dataclasses.replace(observer.form, unknown=(0, 1)) if observer.measured_index else None
        self.P: Array | None = None
        #: The time ``P`` is at: the sample after the last tested window's last one (min).
        self.t: float | None = None

    def jacobians(self, x: Array, u: Array, d: Array) -> tuple[Array, Array, Array, Array]:
        """``(Abar, Cbar, Bi, Di)`` at the full state ``x``: the augmented error's Jacobians and how an
        error of the measured inputs enters it and the innovation (:func:`.diagnosis_model.split_jacobians`;
        no columns when none is measured), from one evaluation of the balances' Jacobians."""
        obs, p = self.observer, self.cov.shape[0]
        if self._full is None:
            Abar, Cbar = obs.form.jacobians(x, u, d)
            return Abar, Cbar, np.zeros((Abar.shape[0], 0)), np.zeros((p, 0))
        return split_jacobians(obs, *self._full.jacobians(x, u, d))

    def _linearised(self, x: Array, u: Array, d: Array, weights: Array) -> tuple | None:
        """``(Ad, Bd, Bdi, Di, Cbar, D, extra)`` at the estimate (``D`` the driving covariance of one
        period, ``extra`` the motion's ``mu mu^T``); None where ``A_e`` is not Hurwitz."""
        obs, p = self.observer, self.cov.shape[0]
        Abar, Cbar, Bi, Di = self.jacobians(x, u, d)
        if self.input_cov is None:  # measured inputs taken as exact
            Bi, Di = Bi[:, :0], Di[:, :0]
        Kbar = np.einsum("j,jab->ab", weights, self._gains)
        Ae = Abar - Kbar @ Cbar
        if not np.all(np.isfinite(Ae)) or np.linalg.eigvals(Ae).real.max() >= 0:
            return None
        B = noise_input(Abar[None], Kbar[None], Cbar, obs.M)[0]  # -Kbar (M = 0)
        # an input reading's error moves the model (Bi) and, through the eliminated trays' outputs,
        # the correction (B Di = -Kbar Di)
        Ball = np.hstack([B, Bi + B @ Di])
        Ad, Bd_all, Qd = discretised(Ae, Ball, self.Q, self.h)
        Bd, Bdi = Bd_all[:, :p], Bd_all[:, p:]
        D = Bd @ self.cov @ Bd.T + Qd
        if Bdi.shape[1] and self.input_cov is not None:
            D = D + Bdi @ self.input_cov @ Bdi.T
        extra = np.zeros((p, p)) if self.motion is None else motion_covariance(Ae, Cbar, self.motion)
        return Ad, Bd, Bdi, Di, Cbar, 0.5 * (D + D.T), extra

    def _window(self, lin: tuple) -> Array:
        """``V_W`` of the window starting at the current ``P``, whose dynamics are ``lin``; ``P`` moved on
        to the next window's first sample. Within the window ``P_i`` grows (``P_{i+1} = Ad P_i Ad^T + D``)
        and ``cov(e_j, e_i) = Cbar Ad^(j-i-1) (Ad P_i Cbar^T + Bd Sigma + Bdi Sigma_i Di^T)`` for ``j > i``:
        at a stationary ``P`` this is the formula of :func:`.diagnosis_model.node_model`."""
        Ad, Bd, Bdi, Di, C, D, extra = lin
        P, w, cov = self.P, self.window, self.cov
        assert P is not None
        has_i = Bdi.shape[1] > 0
        cross = Bd @ cov + (Bdi @ self.input_cov @ Di.T if has_i else 0.0)  # (na, p)
        direct = cov + (Di @ self.input_cov @ Di.T if has_i else 0.0)
        # S[m] = sum_{k<m} Cbar Ad^k: the sum over j > i of the cross-covariances is S[w - 1 - i] X_i
        CA = [C]
        for _ in range(w - 2):
            CA.append(CA[-1] @ Ad)
        S = np.concatenate([np.zeros((1, *C.shape)), np.cumsum(np.array(CA), axis=0)])
        V = np.zeros_like(cov)
        for i in range(w):
            V += C @ P @ C.T + direct
            if i < w - 1:
                g = S[w - 1 - i] @ (Ad @ P @ C.T + cross)  # X_i = cov(xi_{i+1}, e_i)
                V += g + g.T
            P = Ad @ P @ Ad.T + D
        self.P = 0.5 * (P + P.T)
        V /= w**2
        return np.asarray(0.5 * (V + V.T) + extra, dtype=float)

    def windows(
        self,
        t: Array,
        x: Array,
        u: Array,
        d: Array,
        weights: Array,
        starts: NDArray[np.intp],
        fallback: Callable[[NDArray[np.intp]], Array],
    ) -> Array:
        """``(k, p, p)``: the covariance of each window's mean, the windows ``[s, s + window)`` of
        ``starts`` in order (the first continuing where the last call's last ended), each linearised at
        its middle sample: ``t`` (min), ``x`` (the full tray estimates), ``u`` (``(L, V)``), ``d``
        (``(F, zF)``), ``weights`` (the schedule's) per sample. Where more time passed between one
        window's last sample and the next one's first than a sampling period (a gap in the record),
        ``P`` is run on over the periods missed, with the next window's linearisation.
        ``fallback(idx)``: the grid model's covariances (``(len(idx), p, p)``) of the windows ``idx``
        whose linearisation the gain does not stabilise (called only when there are some).
        """
        starts = np.asarray(starts, dtype=np.intp)
        p = self.cov.shape[0]
        out = np.empty((starts.size, p, p))
        unstable: list[int] = []
        for k, s in enumerate(starts):
            c = s + self.window // 2  # the window's middle sample
            lin = self._linearised(x[c], u[c, :2], d[c], weights[c])
            if lin is None:
                unstable.append(k)  # P runs on over it as over a gap, at the next window
                continue
            Ad, D = lin[0], lin[5]
            if self.P is None:
                self.P = sla.solve_discrete_lyapunov(Ad, D)
            elif self.t is not None:
                P = self.P
                for _ in range(max(0, int(round((float(t[s]) - self.t) / self.h)))):  # a gap
                    P = Ad @ P @ Ad.T + D
                self.P = 0.5 * (P + P.T)
            out[k] = self._window(lin)
            self.t = float(t[s + self.window - 1]) + self.h
        if unstable:
            idx = np.array(unstable, dtype=np.intp)
            out[idx] = fallback(idx)
        return out
