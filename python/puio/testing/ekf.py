"""The extended Kalman filter a practitioner would write for a column, in numpy: the peer the
nonlinear observer is measured against in the tests and benchmarks (not puio's method).

The full column model (:func:`puio.testing.reference.column_rhs`) is augmented with random-walk
unknown inputs ``(F, zF)``; its Jacobians are analytic (:func:`column_jacobians`).
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..column.vle import ConstantVolatility, ModifiedRaoult
from .reference import column_rhs, vle

__all__ = ["column_jacobians", "augmented_ekf"]

Array = NDArray[np.float64]


def column_jacobians(
    model: ConstantVolatility | ModifiedRaoult, feed_tray: int, holdup: Array, x: Array, u: Array, d: Array
) -> tuple[Array, Array]:
    """``(df/dx, df/dd)`` of the column's ``x' = f(x, u, d)``, analytic, in numpy.

    Parameters
    ----------
    model : ConstantVolatility or ModifiedRaoult
        The VLE model.
    feed_tray : int
        Feed tray, from 1.
    holdup : ndarray, shape (N,)
        Tray holdups (kmol).
    x : ndarray, shape (N,)
        Tray compositions, condenser first.
    u, d : ndarray, shape (2,)
        ``(L, V)`` and ``(F, zF)``.
    """
    L, V = u
    F, zF = d
    n, f = x.size, feed_tray - 1
    k = vle(model, x)[1]
    idx = np.arange(n)
    lin = np.where(idx <= f, L, L + F)
    lout = np.where(idx < f, L, L + F)
    J = np.zeros((n, n))
    J[0, 0], J[0, 1] = -V, V * k[1]
    r = np.arange(1, n - 1)
    J[r, r - 1], J[r, r], J[r, r + 1] = lin[r], -V * k[r] - lout[r], V * k[r + 1]
    J[-1, -2], J[-1, -1] = L + F, -(L + F - V) - V * k[-1]
    Jd = np.zeros((n, 2))
    Jd[r, 0] = (idx[r] > f) * x[r - 1] - (idx[r] >= f) * x[r]
    Jd[f, 0] += zF
    Jd[f, 1] = F
    Jd[-1, 0] = x[-2] - x[-1]
    return J / holdup[:, None], Jd / holdup[:, None]


def augmented_ekf(
    model: ConstantVolatility | ModifiedRaoult,
    feed_tray: int,
    holdup: Array,
    C: Array,
    t: Array,
    u_rows: Array,
    y_rows: Array,
    x0: Array,
    d0: Array,
    *,
    P0: Array,
    Q: Array,
    R: Array,
    output: str = "composition",
) -> dict[str, Any]:
    """The extended Kalman filter a practitioner writes for this job, in numpy: the full column
    model augmented with random-walk unknown inputs ``(F, zF)``, continuous-discrete (RK4 of the
    state and the Riccati differential equation of the covariance over each sample interval,
    then the measurement update), on measurements ``y = C x`` (or their bubble-point temperatures)
    sampled at the times ``t``.

    Parameters
    ----------
    model : ConstantVolatility or ModifiedRaoult
        The VLE model.
    feed_tray : int
        Feed tray, from 1.
    holdup : ndarray, shape (N,)
        Tray holdups (kmol).
    C : ndarray, shape (p, N)
        Output matrix.
    t : ndarray, shape (T,)
        Equally spaced sample times.
    u_rows, y_rows : ndarray, shapes (T, 2), (T, p)
        Inputs held over each interval, and the measurements at the sample times.
    x0, d0 : ndarray
        Initial estimates of the states and of ``d``.
    P0, Q, R : ndarray
        Initial covariance, process-noise intensity (per minute) of ``[x; d]`` and measurement
        covariance.
    output : {"composition", "temperature"}
        What the sensors read: ``C x``, or the bubble points of the trays ``C`` selects (linearised
        with the slope of the bubble point, by central differences).

    Returns
    -------
    dict
        ``"xhat"``, ``"dhat"`` (filtered, one row per sample) and ``"time_per_step"`` (seconds).
    """
    n = x0.size
    Cb = np.hstack([C, np.zeros((C.shape[0], 2))])
    dt = float(t[1] - t[0])
    s = np.r_[x0, d0].astype(float)
    P = np.array(P0, dtype=float)

    def rhs(st: Array, Pm: Array, u: Array) -> tuple[Array, Array]:
        x, d = np.clip(st[:n], 0.0, 1.0), st[n:]
        Jx, Jd = column_jacobians(model, feed_tray, holdup, x, u, d)
        A = np.zeros((n + 2, n + 2))
        A[:n, :n], A[:n, n:] = Jx, Jd
        ds = np.r_[column_rhs(model, feed_tray, holdup, x, u, d), 0.0, 0.0]
        return ds, A @ Pm + Pm @ A.T + Q

    xs, ds_out = np.empty((t.size, n)), np.empty((t.size, 2))
    t0 = time.perf_counter()
    for k in range(t.size):
        if k > 0:  # predict over [t_{k-1}, t_k] with the input held there
            u = u_rows[k - 1]
            k1 = rhs(s, P, u)
            k2 = rhs(s + dt / 2 * k1[0], P + dt / 2 * k1[1], u)
            k3 = rhs(s + dt / 2 * k2[0], P + dt / 2 * k2[1], u)
            k4 = rhs(s + dt * k3[0], P + dt * k3[1], u)
            s = s + dt / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
            P = P + dt / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
        x = np.clip(s[:n], 0.0, 1.0)
        if output == "temperature":
            xm, h = C @ x, 1e-6
            lo, hi = np.clip(xm - h, 0, 1), np.clip(xm + h, 0, 1)
            H = ((vle(model, hi)[2] - vle(model, lo)[2]) / (hi - lo))[:, None] * Cb
            pred = vle(model, xm)[2]
        else:
            H, pred = Cb, C @ x
        S = H @ P @ H.T + R
        K = np.linalg.solve(S, H @ P).T
        s = s + K @ (y_rows[k] - pred)
        P = (np.eye(n + 2) - K @ H) @ P
        P = 0.5 * (P + P.T)
        xs[k], ds_out[k] = np.clip(s[:n], 0.0, 1.0), s[n:]
    return {"xhat": xs, "dhat": ds_out, "time_per_step": (time.perf_counter() - t0) / max(1, t.size - 1)}
