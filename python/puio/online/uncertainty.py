"""Standard deviations of the estimates: the stationary error covariance of the observer's frozen
error dynamics under the stated noise (the docs page "Uncertainty of the estimates").

For each node of the observer's gain schedule (a polytopic observer: each vertex; a nonlinear one:
each node of its schedule, or its one design point), with ``A_e = Abar - Kbar Cbar`` the frozen
error matrix there and ``B`` the matrix through which the measurement noise enters the error,

    A_e X + X A_e^T + B R B^T + Q = 0,

``R = diag(noise**2) * sample_time`` the continuous-time intensity of per-sample noise of standard
deviation ``noise`` held over ``sample_time``, and ``Q`` the process-noise intensity (a nonlinear
observer's ``process``: on its states, the random walk of ``F`` and of ``zF``). For a Kalman
design (``method="riccati"``) at its design point, ``X`` is the design's Riccati solution (the
Riccati equation is this Lyapunov equation at the Kalman gain); for any other gain, and between the
design points, it is the covariance of that gain. On every sample the variances are blended with
the scheduling weights of the sample, as the gains are, and their square roots reported.
"""

from __future__ import annotations

import weakref
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.linalg as sla
from numpy.typing import ArrayLike, NDArray

from .._util.validate import as_array, positive
from ..errors import ArgumentError
from ..observers.lmi import noise_covariance, noise_input
from ..observers.nonlinear import NonlinearObserver

__all__ = ["ErrorVariances", "error_variances", "stated_noise"]

Array = NDArray[np.float64]


@dataclass(frozen=True)
class ErrorVariances:
    """Per node of the schedule, the stationary variances of the state estimate (``x``, one per
    estimated state) and of the unknown-input estimate (``d``), and what they assume."""

    x: Array
    d: Array
    noise: Array
    sample_time: float
    process: Array

    def std(self, weights: Array) -> tuple[Array, Array]:
        """``(xhat_std, dhat_std)`` at the scheduling ``weights`` (``(T, J)``)."""
        w = np.atleast_2d(weights)
        return np.sqrt(w @ self.x), np.sqrt(w @ self.d)


def stated_noise(obs: Any, noise: ArrayLike | None, sample_time: float | None, process: ArrayLike | None) -> tuple:
    """The noise the variances assume: the arguments, else what the design stated
    (``obs.requested``); ``(None, ...)`` when no measurement noise is known."""
    req = getattr(obs, "requested", {}) or {}
    p = obs.n_outputs
    if noise is None:
        noise = req.get("noise")
    cov = None if noise is None else noise_covariance(noise, p)
    h = sample_time if sample_time is not None else req.get("sample_time")
    h = None if h is None else positive("sample_time", float(h))
    if process is None:
        process = req.get("process")
    return cov, h, process


def process_matrix(obs: Any, process: ArrayLike | None, na: int) -> Array:
    """The process intensity ``Q`` (na x na) of the augmented error."""
    if process is None:
        return np.zeros((na, na))
    q = as_array("process", process)
    l_ = obs.n_unknown_inputs
    if isinstance(obs, NonlinearObserver) and q.shape == (3,):  # (q_x, q_F, q_zF): those of the unknown inputs
        q = np.r_[np.full(na - l_, q[0]), q[1:][obs.unknown_index]]
    elif q.ndim == 0:
        q = np.full(na, float(q))
    if q.shape != (na,) or np.any(q < 0):
        raise ArgumentError(f"`process` must be {na} intensities >= 0 (or one), got shape {q.shape}")
    return np.diag(q)


def _lyapunov(A: Array, W: Array) -> Array:
    """``X`` of ``A X + X A^T + W = 0`` (inf on the diagonal when ``A`` is not Hurwitz)."""
    if np.linalg.eigvals(A).real.max() >= 0:
        return np.diag(np.full(A.shape[0], np.inf))
    X = sla.solve_continuous_lyapunov(A, -W)
    return 0.5 * (X + X.T)


def schedule_nodes(obs: NonlinearObserver, d: Array | None = None) -> list[tuple[Array, Array, Array, Array]]:
    """Per node of the schedule: the Jacobians ``(Abar, Cbar)`` at the steady state of the node's
    inputs (:attr:`NonlinearObserver.nodes`; with ``d`` given, at that ``d`` instead of the node's:
    the node's gain where the plant is at ``d``), the full state there and the node's inputs."""
    form, out = obs.form, []
    for u, dn in obs.nodes:
        dj = np.asarray(dn if d is None else d, dtype=float)
        x = form.full_state(obs.column.steady_state(u, dj), u, dj)
        Abar, Cbar = form.jacobians(x, u, dj)
        out.append((Abar, Cbar, x, u))
    return out


def _full_map(obs: NonlinearObserver, x: Array, u: Array, d: Array) -> Array:
    """``G`` (N x (n + l)): the full tray state's sensitivity to the observer's states and ``d``
    (unit rows on the observer's own trays; finite differences for the eliminated ones)."""
    form = obs.form
    n, l_, N = obs.n_observer_states, obs.n_unknown_inputs, obs.column.trays
    G = np.zeros((N, n + l_))
    G[form.states, np.arange(n)] = 1.0
    if n == N:
        return G
    base = form.full_state(x, u, d)
    h = 1e-7
    for j, tray in enumerate(form.states):
        xp = x.copy()
        xp[tray] += h
        G[:, j] = (form.full_state(xp, u, d) - base) / h
    for j in range(l_):
        dp = d.copy()
        dp[j] += h
        G[:, n + j] = (form.full_state(x, u, dp) - base) / h
    G[form.states] = 0.0
    G[form.states, np.arange(n)] = 1.0
    return G


# The variances of each observer, by its stated noise (computed once per observer: a Lyapunov
# equation and the full state's map at every node of the schedule, the steady states of the
# region among them). The observers are immutable; an entry goes with its observer.
_CACHE: dict[int, dict[tuple, ErrorVariances]] = {}


def error_variances(
    obs: Any, noise: ArrayLike | None = None, sample_time: float | None = None, process: ArrayLike | None = None
) -> ErrorVariances | None:
    """The per-node variances of the estimates (see the module docstring), or None when no
    measurement noise or sample time is stated (by the arguments or by the design).

    Computed once per observer and stated noise, then reused (by ``estimate``, the
    ``OnlineEstimator`` and the service alike); the arrays returned are read-only."""
    cov, h, q = stated_noise(obs, noise, sample_time, process)
    if cov is None or h is None:
        return None
    try:
        qa = None if q is None else np.asarray(q, float)
        key = (cov.shape, cov.tobytes(), float(h), None if qa is None else (qa.shape, qa.tobytes()))
        entry = _CACHE.get(id(obs))
        if entry is None:
            weakref.finalize(obs, _CACHE.pop, id(obs), None)
            entry = _CACHE[id(obs)] = {}
    except (TypeError, ValueError):  # intensities checked (and refused) where they are used; no weak reference
        return _compute(obs, cov, h, q)
    var = entry.get(key)
    if var is None:
        var = entry[key] = _compute(obs, cov, h, q)
    return var


def _compute(obs: Any, cov: Array, h: float, q: Any) -> ErrorVariances:
    """:func:`error_variances` for the stated noise ``cov``, sample time ``h``, intensities ``q``."""
    R = cov * h
    xs, ds = [], []
    if isinstance(obs, NonlinearObserver):
        n = obs.n_observer_states
        for i, ((Abar, Cbar, x, u), (_, dn)) in enumerate(zip(schedule_nodes(obs), obs.nodes, strict=True)):
            k = min(i, obs.K.shape[0] - 1)
            Kbar = np.concatenate([obs.K[k], obs.Phi[k]], axis=0)
            B = noise_input(Abar[None], Kbar[None], Cbar, obs.M)[0]
            Q = process_matrix(obs, q, Abar.shape[0])
            X = _lyapunov(Abar - Kbar @ Cbar, B @ R @ B.T + Q)
            G = _full_map(obs, x, u, dn)
            Mfull = np.zeros((obs.column.trays, obs.n_outputs))
            Mfull[obs.form.states] = obs.M
            xs.append(np.einsum("ij,jk,ik->i", G, X, G) + np.einsum("ij,jk,ik->i", Mfull, cov, Mfull))
            ds.append(np.diag(X)[n:])
        qa = np.zeros(0) if q is None else np.asarray(q, float)
    else:
        n, l_ = obs.n_states, obs.n_unknown_inputs
        Abar = np.zeros((obs.n_vertices, n + l_, n + l_))  # U A_i = N_i + K_i C, as the design built them
        Abar[:, :n, :n] = obs.N + obs.K @ obs.C
        Abar[:, :n, n:] = obs.H
        Kbar = np.concatenate([obs.K, obs.Phi], axis=1)
        Cbar = np.hstack([obs.C, np.zeros((obs.n_outputs, l_))])
        B = noise_input(Abar, Kbar, Cbar, obs.M)
        Q = process_matrix(obs, q, Abar.shape[1])
        for i in range(Abar.shape[0]):
            X = _lyapunov(Abar[i] - Kbar[i] @ Cbar, B[i] @ R @ B[i].T + Q)
            xs.append(np.diag(X)[:n] + np.einsum("ij,jk,ik->i", obs.M, cov, obs.M))
            ds.append(np.diag(X)[n:])
        qa = np.diag(Q).copy()
    var = ErrorVariances(
        x=np.maximum(np.array(xs), 0.0),
        d=np.maximum(np.array(ds), 0.0),
        noise=np.sqrt(np.diag(cov)),
        sample_time=float(h),
        process=qa,
    )
    for a in (var.x, var.d, var.noise, var.process):
        a.flags.writeable = False
    return var
