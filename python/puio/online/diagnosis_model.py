"""The statistics of an observer's innovations, from its model (the docs page "When a sensor lies").

At each node of the observer's gain schedule (as :mod:`puio.online.uncertainty` takes them), the
error ``xi`` of the sampled-data observer (each reading held over the sampling period ``h``) obeys,
to first order, the discrete-time model

    xi_{k+1} = Ad xi_k + Bd v_k + w_k,        e_k = y_k - h(xhat_k) = Cbar xi_k + v_k,

``Ad = exp(A_e h)``, ``Bd = int_0^h exp(A_e s) ds B`` (``A_e = Abar - Kbar Cbar``, ``B`` the noise input
of the uncertainty page), ``v_k`` the measurement noise (covariance ``Sigma``) and ``w_k`` the process
noise over one period (covariance ``X - Ad X Ad^T``, ``X`` the stationary covariance under ``Q``).
``xi_k`` does not depend on ``v_k`` (the innovation of a sample is taken before the sample is used),
so with ``P`` the stationary covariance of ``xi`` the innovations have the autocovariances

    gamma_0 = Cbar P Cbar^T + Sigma,    gamma_j = Cbar Ad^j P Cbar^T + Cbar Ad^(j-1) Bd Sigma  (j >= 1):

they are coloured (a fixed-gain observer is not the Kalman filter of the sampled plant). The mean of
``W`` consecutive innovations has the covariance

    V_W = (W gamma_0 + sum_{j=1}^{W-1} (W - j) (gamma_j + gamma_j^T)) / W^2,

the exact covariance the windowed test of :mod:`puio.online.diagnosis` whitens with. A constant
offset ``b`` of the readings (a sensor bias, or the steady-state effect ``G_u du`` of an actuator
that does not apply its command) leaves the stationary innovation

    e_ss = (I + Cbar (I - Ad)^-1 Bd) b = S0 b

(``S0``, the signature matrix: the part of the offset the observer cannot explain by its states and
unknown inputs; an offset it can explain, like a change of ``F``, gives ``S0 b = 0``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.linalg as sla
from numpy.typing import NDArray

from ..errors import ArgumentError
from ..observers.lmi import noise_input
from ..observers.nonlinear import NonlinearObserver
from .uncertainty import process_matrix, schedule_nodes, stated_noise

__all__ = ["InnovationModel", "innovation_model", "input_gain"]

Array = NDArray[np.float64]


@dataclass(frozen=True)
class InnovationModel:
    """Per node of the schedule: ``V`` (J, p, p), the covariance of the mean of ``window``
    innovations; ``S0`` (J, p, p), the stationary innovation per constant offset of the readings;
    ``gamma0`` (J, p, p), the innovations' covariance."""

    V: Array
    S0: Array
    gamma0: Array
    window: int
    sample_time: float

    def at(self, weights: Array) -> tuple[Array, Array]:
        """``(V, S0)`` blended with scheduling ``weights`` (``(T, J)`` -> ``(T, p, p)``)."""
        w = np.atleast_2d(weights)
        return np.einsum("tj,jab->tab", w, self.V), np.einsum("tj,jab->tab", w, self.S0)


def _discrete(A: Array, B: Array, Q: Array, h: float) -> tuple[Array, Array, Array]:
    """``(Ad, Bd, Qd)`` of ``xi' = A xi + B v + w`` with ``v`` held over ``h``; ``Qd`` from the
    stationary covariance ``X`` of the process noise alone (``A X + X A^T + Q = 0``,
    ``Qd = X - Ad X Ad^T``: no exponential of ``-A``, which overflows for fast modes)."""
    n, p = B.shape
    M = np.zeros((n + p, n + p))
    M[:n, :n], M[:n, n:] = A, B
    E = sla.expm(M * h)
    Ad, Bd = E[:n, :n], E[:n, n:]
    X = sla.solve_continuous_lyapunov(A, -Q) if np.any(Q) else np.zeros((n, n))
    Qd = X - Ad @ X @ Ad.T
    return Ad, Bd, 0.5 * (Qd + Qd.T)


def _node_model(A: Array, B: Array, C: Array, Q: Array, cov: Array, h: float, window: int) -> tuple:
    p = C.shape[0]
    if np.linalg.eigvals(A).real.max() >= 0:
        raise ArgumentError(
            "the observer's frozen error matrix is not Hurwitz at a node: its innovations have no model"
        )
    Ad, Bd, Qd = _discrete(A, B, Q, h)
    P = sla.solve_discrete_lyapunov(Ad, Bd @ cov @ Bd.T + Qd)
    P = 0.5 * (P + P.T)
    g0 = C @ P @ C.T + cov
    V = window * g0
    Aj = np.eye(A.shape[0])  # Ad^(j-1)
    for j in range(1, window):
        gj = C @ (Aj @ Ad) @ P @ C.T + C @ Aj @ Bd @ cov
        V += (window - j) * (gj + gj.T)
        Aj = Aj @ Ad
    V /= window**2
    S0 = np.eye(p) + C @ np.linalg.solve(np.eye(A.shape[0]) - Ad, Bd)
    return 0.5 * (V + V.T), S0, g0


def innovation_model(
    obs: NonlinearObserver,
    window: int,
    *,
    noise: Any = None,
    sample_time: float | None = None,
    process: Any = None,
) -> InnovationModel:
    """The :class:`InnovationModel` of a nonlinear observer (``M = 0``, the innovation ``y - h(xhat)``)
    for windows of ``window`` samples, under the noise the design stated (or the arguments)."""
    if not isinstance(obs, NonlinearObserver) or np.any(obs.M):
        raise ArgumentError("diagnosis needs a puio.NonlinearObserver with M = 0 (every temperature observer)")
    cov, h, q = stated_noise(obs, noise, sample_time, process)
    if cov is None or h is None:
        raise ArgumentError(
            "diagnosis needs the sensors' noise and sampling period: design the observer with `noise=` and "
            "`sample_time=`, or pass them"
        )
    Vs, Ss, Gs = [], [], []
    for i, (Abar, Cbar, _x, _u) in enumerate(schedule_nodes(obs)):
        k = min(i, obs.K.shape[0] - 1)
        Kbar = np.concatenate([obs.K[k], obs.Phi[k]], axis=0)
        B = noise_input(Abar[None], Kbar[None], Cbar, obs.M)[0]
        Q = process_matrix(obs, q, Abar.shape[0])
        V, S0, g0 = _node_model(Abar - Kbar @ Cbar, B, Cbar, Q * 1.0, cov, float(h), window)
        Vs.append(V)
        Ss.append(S0)
        Gs.append(g0)
    return InnovationModel(np.array(Vs), np.array(Ss), np.array(Gs), int(window), float(h))


def input_gain(obs: NonlinearObserver, u: Any, d: Any) -> Array:
    """``dy/du`` (p, 2): the steady-state change of the observer's readings per unit of ``(L, V)`` at
    the steady state of ``(u, d)`` (the plant's response an observer given the commanded input
    cannot explain)."""
    col = obs.column
    ua, da = col.check_operating_point(u, d)
    x = col.steady_state(ua, da)
    Jx, Ju, _ = col.balance_jacobians(x, ua, da)
    G = -np.linalg.solve(Jx, Ju)
    C = obs.C
    Gy = C @ G
    if obs.output == "temperature":
        slope = col.vle.bubble_point_slope(np.clip(C @ x, 0.0, 1.0))  # type: ignore[union-attr]
        Gy = slope[:, None] * Gy
    return np.asarray(Gy, dtype=float)
