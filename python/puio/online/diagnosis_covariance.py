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

The windows' matrices are computed together, as stacks of up to :data:`CHUNK` windows (fewer for long
windows: :data:`CHUNK_BYTES`; a few numpy calls for them all, each window's numbers as alone); only
``P`` goes from one window to the next.

``P`` moves on by the window, and over the periods of a gap between two windows (with the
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
from typing import Any, NamedTuple

import numpy as np
import scipy.linalg as sla
from numpy.typing import NDArray

from ..errors import ArgumentError
from ..observers.lmi import noise_input
from ..observers.nonlinear import NonlinearObserver
from ..simulation.measured import input_noise_std
from .diagnosis_model import motion_covariance, moving, split_jacobians
from .uncertainty import process_matrix, stated_noise

__all__ = ["CovarianceTrack"]

Array = NDArray[np.float64]

#: Windows whose dynamics are computed together (stacks of this many matrices), at most.
CHUNK = 64
#: Bytes the stacks of one chunk may take (a window's: some ``4 (w + 1) p na`` numbers, and ``64 na^2``
#: with the swings' complex solves): long windows and many sensors make the chunk smaller.
CHUNK_BYTES = 64 * 2**20


class _Linearisation(NamedTuple):
    """One window's dynamics: the error's ``xi_{i+1} = Ad xi_i + Bd v_i + Bdi n_i + w_i`` and
    innovation ``e_i = C xi_i + v_i + Di n_i`` (``v`` the readings' noise, ``n`` the measured inputs'
    readings', ``w`` the process noise, of covariance ``Qd``), ``D`` the driving covariance of one
    period, ``extra`` the motion's ``mu mu^T``; ``S`` (``(p, na)``: the window mean's response to the
    error at its first sample), ``Ad^w`` and ``L_w`` (``P``'s move over a window: ``P <- Ad^w P Ad^wT +
    L_w``), and ``V0``, the mean's covariance from the noise within the window (with ``extra``)."""

    Ad: Array
    Bd: Array
    Bdi: Array
    Di: Array
    C: Array
    Qd: Array
    D: Array
    extra: Array
    S: Array
    Aw: Array
    Lw: Array
    V0: Array


def _t(A: Array) -> Array:
    """The transposes of a stack of matrices (the last two axes)."""
    return np.swapaxes(A, -1, -2)


def _contracts(Ad: Array, squarings: int = 16) -> NDArray[np.bool_]:
    """Per matrix of the stack ``Ad`` (``(k, n, n)``), whether ``||Ad^(2^j)||_F < 1`` for some ``j <=
    squarings``: then the spectral radius of ``Ad = exp(A_e h)`` is below one, so ``A_e`` is Hurwitz (a
    proof for a few squarings, where an eigenvalue computation costs some forty products). False leaves
    it undecided: the eigenvalues decide."""
    E = np.array(Ad)
    proven, growing = np.zeros(Ad.shape[0], dtype=bool), np.zeros(Ad.shape[0], dtype=bool)
    for _ in range(squarings + 1):
        norm = np.sqrt(np.einsum("kij,kij->k", E, E))
        proven |= (norm < 1.0) & ~growing
        growing |= ~(norm < 1e30)  # left to the eigenvalues (and kept from overflowing)
        E[growing] = 0.0
        if (proven | growing).all():
            break
        E = E @ E
    return proven


def _power(A: Array, D: Array, n: int) -> tuple[Array, Array]:
    """``(A^n, sum_{k<n} A^k D A^kT)``: ``n`` steps of ``P <- A P A^T + D`` as ``P <- A^n P A^nT + L_n``,
    by binary powers (the steps of one map commute); ``A``, ``D`` one matrix each or stacks of them."""
    An, Ln = np.broadcast_to(np.eye(A.shape[-1]), A.shape), np.zeros_like(D)
    Ak, Lk = A, D
    while n:
        if n & 1:
            Ln, An = Ak @ Ln @ _t(Ak) + Lk, Ak @ An
        n >>= 1
        if n:
            Lk, Ak = Ak @ Lk @ _t(Ak) + Lk, Ak @ Ak
    return np.array(An), 0.5 * (Ln + _t(Ln))


def discretised(A: Array, B: Array, Q: Array, h: float) -> tuple[Array, Array, Array]:
    """``(Ad, Bd, Qd)``: ``exp(A h)``, ``int_0^h exp(A s) ds B`` and ``int_0^h exp(A s) Q exp(A^T s) ds``
    (the process noise over a period), by scaling and squaring: over ``tau = h / 2^m`` (``|A| tau <=
    1/64``) by Simpson's rule, ``exp(A tau / 2)`` by its Taylor series, then ``m`` doublings
    ``W <- W + E W E^T``, ``G <- G + E G``, ``E <- E E``. One pass for all three, where an exponential of
    the augmented matrix and a Lyapunov equation (:func:`.diagnosis_model.node_model`'s way) cost twice
    as much; a test checks it against that way. ``A`` and ``B`` may be stacks (``(k, n, n)``,
    ``(k, n, q)``; ``Q`` one ``(n, n)``): each matrix takes its own ``m``, as alone."""
    if A.ndim == 3:
        norms = np.abs(A).sum(axis=2).max(axis=1) * h
        ms = np.array([_doublings(float(v)) for v in norms])
        out = [np.empty(A.shape), np.empty(B.shape), np.empty(A.shape)]
        for m in np.unique(ms):
            sel = ms == m
            for o, part in zip(out, _discretised(A[sel], B[sel], Q, h, int(m)), strict=True):
                o[sel] = part
        return out[0], out[1], out[2]
    norm = float(np.abs(A).sum(axis=1).max()) * h
    return _discretised(A, B, Q, h, _doublings(norm))


def _doublings(norm: float) -> int:
    """``m`` with ``norm / 2^m <= 1/64``."""
    return int(np.ceil(np.log2(norm * 64.0))) if norm > 1.0 / 64.0 else 0


def _discretised(A: Array, B: Array, Q: Array, h: float, m: int) -> tuple[Array, Array, Array]:
    """:func:`discretised` with ``m`` doublings (of one matrix or a stack)."""
    n = A.shape[-1]
    tau = h / 2.0**m
    half = A * (tau / 2.0)
    Eh, term = np.broadcast_to(np.eye(n), A.shape), np.broadcast_to(np.eye(n), A.shape)
    for k in range(1, 7):  # |A tau / 2| <= 1/128: the series' remainder is below 1e-17
        term = term @ half / k
        Eh = Eh + term
    E = Eh @ Eh
    G = tau / 6.0 * (B + 4.0 * (Eh @ B) + E @ B)
    W = tau / 6.0 * (Q + 4.0 * (Eh @ Q @ _t(Eh)) + E @ Q @ _t(E))
    for _ in range(m):
        W = W + E @ W @ _t(E)
        G = G + E @ G
        E = E @ E
    return E, G, 0.5 * (W + _t(W))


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
        The stated rates of the observer's unknown inputs (per minute; ``(l, 2)``: with their shortest
        periods), whose error's means join every window's covariance
        (:func:`.diagnosis_model.motion_covariance`).
    """

    def __init__(
        self,
        observer: NonlinearObserver,
        window: int,
        input_noise: Any = None,
        motion: Any = None,
    ) -> None:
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
        self.motion = np.asarray(motion, dtype=float) if moving(motion) else None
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

    def _linearised(self, x: Array, u: Array, d: Array, weights: Array) -> _Linearisation | None:
        """The window's dynamics at the estimate (:class:`_Linearisation`); None where ``A_e`` is not
        Hurwitz."""
        return self._linearised_many(x[None], u[None], d[None], weights[None])[0]

    def _linearised_many(self, x: Array, u: Array, d: Array, weights: Array) -> list[_Linearisation | None]:
        """:meth:`_linearised` at each row of ``x``, ``u``, ``d``, ``weights`` (one per window; the
        matrices computed as stacks: a few numpy calls for them all)."""
        obs, p, w = self.observer, self.cov.shape[0], self.window
        k_all = x.shape[0]
        out: list[_Linearisation | None] = [None] * k_all
        jac = [self.jacobians(x[k], u[k], d[k]) for k in range(k_all)]
        Abar, Cbar, Bi, Di = (np.stack([j[i] for j in jac]) for i in range(4))
        if self.input_cov is None:  # measured inputs taken as exact
            Bi, Di = Bi[..., :0], Di[..., :0]
        Kbar = np.einsum("kj,jab->kab", weights, self._gains)
        Ae = Abar - Kbar @ Cbar
        ok = np.flatnonzero(np.all(np.isfinite(Ae), axis=(1, 2)))
        if not ok.size:
            return out
        Abar, Cbar, Bi, Di, Kbar, Ae = Abar[ok], Cbar[ok], Bi[ok], Di[ok], Kbar[ok], Ae[ok]
        B = noise_input(Abar, Kbar, Cbar, obs.M)  # -Kbar (M = 0)
        # an input reading's error moves the model (Bi) and, through the eliminated trays' outputs,
        # the correction (B Di = -Kbar Di)
        Ball = np.concatenate([B, Bi + B @ Di], axis=2)
        Ad, Bd_all, Qd = discretised(Ae, Ball, self.Q, self.h)
        stable = _contracts(Ad)
        if not stable.all():
            rest = np.flatnonzero(~stable)
            stable[rest] = np.linalg.eigvals(Ae[rest]).real.max(axis=1) < 0
            ok, keep = ok[stable], np.flatnonzero(stable)
            if not ok.size:
                return out
            Cbar, Di, Ae, Ad, Bd_all, Qd = Cbar[keep], Di[keep], Ae[keep], Ad[keep], Bd_all[keep], Qd[keep]
        Bd, Bdi = Bd_all[..., :p], Bd_all[..., p:]
        D = Bd @ self.cov @ _t(Bd) + Qd
        Si = self.input_cov if Bdi.shape[2] else None  # the input readings' covariance, when they count
        if Si is not None:
            D = D + Bdi @ Si @ _t(Bdi)
        D = 0.5 * (D + _t(D))
        # S[m] = sum_{k<m} Cbar Ad^k, m = 0..w: what the error at a window's sample adds to the mean of
        # the next m innovations
        CA = [Cbar]
        for _ in range(w - 1):
            CA.append(CA[-1] @ Ad)
        S = np.concatenate([np.zeros((ok.size, 1, *Cbar.shape[1:])), np.cumsum(np.stack(CA, axis=1), axis=1)], axis=1)
        # the noise of sample j (its reading's, its input reading's, the process's over the period
        # after it) reaches the window's sum directly and through the next m = w - 1 - j errors
        Sm = S[:, :w]
        G = Sm @ Bd[:, None] + np.eye(p)
        V0 = G @ self.cov @ _t(G) + Sm @ Qd[:, None] @ _t(Sm)
        if Si is not None:
            H = Sm @ Bdi[:, None] + Di[:, None]
            V0 = V0 + H @ Si @ _t(H)
        V0 = V0.sum(axis=1) / w**2
        extra = np.zeros((ok.size, p, p)) if self.motion is None else motion_covariance(Ae, Cbar, self.motion)
        Aw, Lw = _power(Ad, D, w)
        V0 = 0.5 * (V0 + _t(V0)) + extra
        for j, k in enumerate(ok):
            out[k] = _Linearisation(
                Ad[j], Bd[j], Bdi[j], Di[j], Cbar[j], Qd[j], D[j], extra[j], S[j, w] / w, Aw[j], Lw[j], V0[j]
            )
        return out

    def _window(self, lin: _Linearisation, present: NDArray[np.bool_] | None = None) -> Array:
        """``V_W`` of the window starting at the current ``P``, whose dynamics are ``lin``; ``P`` moved on
        to the next window's first sample: ``V_W = V0 + S P S^T`` (``S`` the mean's response to the
        error at the window's first sample), ``P <- Ad^w P Ad^wT + L_w``. With ``present`` (``(w, p)``)
        missing some readings, each sensor's mean is that of its ``n_j`` readings present: the mean
        weighs sample ``i`` by ``M_i = diag(present_i / n)``, its response to the error at sample ``i``
        is ``T_i = M_i Cbar + T_{i+1} Ad`` (``T_w = 0``), and sample ``i``'s noises reach it through
        ``M_i`` and ``T_{i+1}`` (the observer's correction taken as made: a skipped one is not modelled)."""
        P = self.P
        assert P is not None
        if present is None or present.all():
            V = lin.V0 + lin.S @ P @ lin.S.T
        else:
            M = present / np.maximum(present.sum(axis=0), 1)  # (w, p); a sensor without any: no mean
            T = np.zeros_like(lin.C)
            V = np.zeros((lin.C.shape[0],) * 2)
            for i in range(self.window - 1, -1, -1):  # a loop over the samples of a window with gaps only
                G = np.diag(M[i]) + T @ lin.Bd
                V += G @ self.cov @ G.T + T @ lin.Qd @ T.T
                if lin.Bdi.shape[1] and self.input_cov is not None:
                    H = M[i][:, None] * lin.Di + T @ lin.Bdi
                    V += H @ self.input_cov @ H.T
                T = M[i][:, None] * lin.C + T @ lin.Ad
            V += T @ P @ T.T + lin.extra
        P = lin.Aw @ P @ lin.Aw.T + lin.Lw
        self.P = 0.5 * (P + P.T)
        return np.asarray(0.5 * (V + V.T), dtype=float)

    def windows(
        self,
        t: Array,
        x: Array,
        u: Array,
        d: Array,
        weights: Array,
        starts: NDArray[np.intp],
        fallback: Callable[[NDArray[np.intp]], Array],
        present: NDArray[np.bool_] | None = None,
    ) -> Array:
        """``(k, p, p)``: the covariance of each window's mean, the windows ``[s, s + window)`` of
        ``starts`` in order (the first continuing where the last call's last ended), each linearised at
        its middle sample: ``t`` (min), ``x`` (the full tray estimates), ``u`` (``(L, V)``), ``d``
        (``(F, zF)``), ``weights`` (the schedule's) per sample. Where more time passed between one
        window's last sample and the next one's first than a sampling period (a gap in the record),
        ``P`` is run on over the periods missed, with the next window's linearisation.
        ``fallback(idx)``: the grid model's covariances (``(len(idx), p, p)``) of the windows ``idx``
        whose linearisation the gain does not stabilise (called only when there are some).
        ``present`` (``(T, p)``, optional): which readings the record has; a window's mean of a sensor
        is then that of its readings present (:meth:`_window` weighs them so).
        """
        starts = np.asarray(starts, dtype=np.intp)
        p = self.cov.shape[0]
        out = np.empty((starts.size, p, p))
        unstable: list[int] = []
        lins: list[_Linearisation | None] = []
        na = self._gains.shape[1]
        chunk = int(max(1, min(CHUNK, CHUNK_BYTES // (32 * (self.window + 1) * p * na + 512 * na * na))))
        for k, s in enumerate(starts):
            if k % chunk == 0:  # the dynamics of the next windows (their middle samples'), as stacks
                c = starts[k : k + chunk] + self.window // 2
                lins = self._linearised_many(x[c], u[c, :2], d[c], weights[c])
            lin = lins[k % chunk]
            if lin is None:
                unstable.append(k)  # P runs on over it as over a gap, at the next window
                continue
            if self.P is None:
                self.P = sla.solve_discrete_lyapunov(lin.Ad, lin.D)
            elif self.t is not None:
                n = max(0, int(round((float(t[s]) - self.t) / self.h)))  # a gap
                if n:
                    An, Ln = _power(lin.Ad, lin.D, n)
                    P = An @ self.P @ An.T + Ln
                    self.P = 0.5 * (P + P.T)
            out[k] = self._window(lin, None if present is None else present[s : s + self.window])
            self.t = float(t[s + self.window - 1]) + self.h
        if unstable:
            idx = np.array(unstable, dtype=np.intp)
            out[idx] = fallback(idx)
        return out
