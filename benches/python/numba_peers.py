"""Compiled peers of puio's estimators, written in numba as a practitioner who cares about speed
would write them: the augmented extended Kalman filter of a constant-volatility column (analytic
Jacobian, dense covariance, continuous-discrete) and a naive loop of the polytopic descriptor plant
with its PI observer (the same algorithm as puio's fused closed loop).

Only the benchmarks import this module. numba is in the ``bench`` extra::

    pip install -e '.[bench]'

:func:`available` says whether numba is installed; every other function needs it.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

try:
    from numba import njit
except ImportError:  # the benches print the row as skipped
    njit = None


def available() -> bool:
    """Whether numba is installed (the peers' rows are skipped without it)."""
    return njit is not None


_CACHE: dict[str, Callable[..., Any]] = {}


def _ekf_kernel() -> Callable[..., Any]:
    if "ekf" in _CACHE:
        return _CACHE["ekf"]
    assert njit is not None

    @njit(cache=False)
    def rhs_jac(x, L, V, F, zF, alpha, f, hold, y, k, g, A):
        """g = x' of the column (clipped compositions) and A = d[x'; F'; zF']/d[x; F; zF] (dense)."""
        n = x.size
        for p in range(n):
            xp = min(max(x[p], 0.0), 1.0)
            den = 1.0 + (alpha - 1.0) * xp
            y[p] = alpha * xp / den
            k[p] = alpha / (den * den)
        A[:, :] = 0.0
        g[0] = V * (y[1] - x[0]) / hold[0]
        A[0, 0] = -V / hold[0]
        A[0, 1] = V * k[1] / hold[0]
        for p in range(1, n - 1):
            lin = L if p <= f else L + F
            lout = L if p < f else L + F
            gp = V * (y[p + 1] - y[p]) + lin * x[p - 1] - lout * x[p]
            A[p, p - 1] = lin / hold[p]
            A[p, p] = (-V * k[p] - lout) / hold[p]
            A[p, p + 1] = V * k[p + 1] / hold[p]
            dF = 0.0
            if p > f:
                dF += x[p - 1]
            if p >= f:
                dF -= x[p]
            if p == f:
                gp += F * zF
                dF += zF
                A[p, n + 1] = F / hold[p]
            A[p, n] = dF / hold[p]
            g[p] = gp / hold[p]
        q = n - 1
        g[q] = ((L + F) * x[q - 1] - (L + F - V) * x[q] - V * y[q]) / hold[q]
        A[q, q - 1] = (L + F) / hold[q]
        A[q, q] = (-(L + F - V) - V * k[q]) / hold[q]
        A[q, n] = (x[q - 1] - x[q]) / hold[q]
        g[n] = 0.0
        g[n + 1] = 0.0

    @njit(cache=False)
    def ekf(u_rows, y_rows, sensors, s0, P0, Q, R, dt, alpha, f, hold):
        n = hold.size
        m = n + 2
        p = sensors.size
        T = y_rows.shape[0]
        s = s0.copy()
        P = P0.copy()
        y = np.empty(n)
        k = np.empty(n)
        A = np.zeros((m, m))
        ks = np.empty((4, m))
        kp = np.empty((4, m, m))
        st = np.empty(m)
        Pt = np.empty((m, m))
        out = np.empty((T, 2))
        for step in range(T):
            if step > 0:
                L, V = u_rows[step - 1, 0], u_rows[step - 1, 1]
                for stage in range(4):
                    if stage == 0:
                        st[:] = s
                        Pt[:, :] = P
                    else:
                        h = dt if stage == 3 else 0.5 * dt
                        for i in range(m):
                            st[i] = s[i] + h * ks[stage - 1, i]
                        for i in range(m):
                            for j in range(m):
                                Pt[i, j] = P[i, j] + h * kp[stage - 1, i, j]
                    rhs_jac(st[:n], L, V, st[n], st[n + 1], alpha, f, hold, y, k, ks[stage, :n], A)
                    ks[stage, n] = 0.0
                    ks[stage, n + 1] = 0.0
                    AP = A @ Pt
                    for i in range(m):
                        for j in range(m):
                            kp[stage, i, j] = AP[i, j] + AP[j, i] + Q[i, j]
                for i in range(m):
                    s[i] += dt / 6.0 * (ks[0, i] + 2.0 * (ks[1, i] + ks[2, i]) + ks[3, i])
                    for j in range(m):
                        P[i, j] += dt / 6.0 * (kp[0, i, j] + 2.0 * (kp[1, i, j] + kp[2, i, j]) + kp[3, i, j])
            # measurement update on y = x[sensors]
            S = np.empty((p, p))
            PHt = np.empty((m, p))
            innov = np.empty(p)
            for a in range(p):
                innov[a] = y_rows[step, a] - min(max(s[sensors[a]], 0.0), 1.0)
                for i in range(m):
                    PHt[i, a] = P[i, sensors[a]]
                for b in range(p):
                    S[a, b] = P[sensors[a], sensors[b]] + R[a, b]
            K = np.linalg.solve(S, PHt.T).T
            s += K @ innov
            P -= K @ PHt.T
            for i in range(m):
                for j in range(i + 1, m):
                    v = 0.5 * (P[i, j] + P[j, i])
                    P[i, j] = v
                    P[j, i] = v
            out[step, 0] = s[n]
            out[step, 1] = s[n + 1]
        return out

    _CACHE["ekf"] = ekf
    return ekf


def augmented_ekf(
    alpha: float,
    feed_tray: int,
    holdup: np.ndarray,
    sensors: np.ndarray,
    u_rows: np.ndarray,
    y_rows: np.ndarray,
    x0: np.ndarray,
    d0: np.ndarray,
    *,
    dt: float,
    P0: np.ndarray,
    Q: np.ndarray,
    R: np.ndarray,
) -> np.ndarray:
    """The augmented EKF (random-walk ``F``, ``zF``) of a constant-volatility column in numba, on
    composition samples ``y = x[sensors]`` every ``dt`` (RK4 of the state and of the Riccati
    equation over each interval, then the measurement update): the filtered ``(F, zF)`` per sample.
    Same algorithm as ``puio.testing.ekf.augmented_ekf``; compiled on the first call."""
    ekf = _ekf_kernel()
    return ekf(
        np.ascontiguousarray(u_rows, float),
        np.ascontiguousarray(y_rows, float),
        np.asarray(sensors, np.int64),
        np.r_[x0, d0].astype(float),
        np.array(P0, float),
        np.array(Q, float),
        np.array(R, float),
        float(dt),
        float(alpha),
        int(feed_tray) - 1,
        np.asarray(holdup, float),
    )


def _pi_kernel() -> Callable[..., Any]:
    if "pi" in _CACHE:
        return _CACHE["pi"]
    assert njit is not None

    @njit(cache=False)
    def stage(xs, r, wp, wo, u, d, At, Bt, Rt, Ot, sr, V, C, N, G, Lm, H, UO, Phi, M, A, b, xi, y, xhat, out):
        """One RK4 stage in explicit loops over preallocated buffers (the algebraic block solved
        by numpy's LU): blend the plant, solve, derivative, measure, observer."""
        J, n = At.shape[0], At.shape[1]
        nz, lo, p = N.shape[1], Phi.shape[1], C.shape[0]
        nu, nd = Bt.shape[2], Rt.shape[2]
        for i in range(n):
            b[i] = 0.0
            for j in range(n):
                A[i, j] = 0.0
        for v in range(J):
            w = wp[v]
            for i in range(n):
                acc = Ot[v, i]
                for j in range(nu):
                    acc += Bt[v, i, j] * u[j]
                for j in range(nd):
                    acc += Rt[v, i, j] * d[j]
                b[i] += w * acc
                for j in range(n):
                    A[i, j] += w * At[v, i, j]
        for i in range(r):
            xi[i] = xs[i]
        if r < n:
            rhs = np.empty(n - r)
            for i in range(r, n):
                acc = b[i]
                for j in range(r):
                    acc += A[i, j] * xi[j]
                rhs[i - r] = -acc
            xi[r:] = np.linalg.solve(A[r:, r:], rhs)
        for i in range(r):
            acc = b[i]
            for j in range(n):
                acc += A[i, j] * xi[j]
            out[i] = acc / sr[i]
        for k in range(p):
            acc = 0.0
            for i in range(n):
                xv = 0.0
                for j in range(n):
                    xv += V[i, j] * xi[j]
                acc += C[k, i] * xv
            y[k] = acc
        for i in range(nz):
            acc = xs[r + i]
            for k in range(p):
                acc += M[i, k] * y[k]
            xhat[i] = acc
        for i in range(nz + lo):
            out[r + i] = 0.0
        for v in range(J):
            w = wo[v]
            for i in range(nz):
                acc = UO[v, i]
                for j in range(nz):
                    acc += N[v, i, j] * xs[r + j]
                for j in range(nu):
                    acc += G[v, i, j] * u[j]
                for k in range(p):
                    acc += Lm[v, i, k] * y[k]
                for j in range(lo):
                    acc += H[v, i, j] * xs[r + nz + j]
                out[r + i] += w * acc
            for a in range(lo):
                acc = 0.0
                for k in range(p):
                    e = y[k]
                    for j in range(nz):
                        e -= C[k, j] * xhat[j]
                    acc += Phi[v, a, k] * e
                out[r + nz + a] += w * acc

    @njit(cache=False)
    def loop(s0, r, dt, u_rows, d_rows, wp_rows, wo_rows, every, At, Bt, Rt, Ot, sr, V, C, N, G, Lm, H, UO, Phi, M):
        m = s0.size
        n = At.shape[1]
        n_steps = u_rows.shape[0]
        s = s0.copy()
        k1, k2, k3, k4, tmp = np.empty(m), np.empty(m), np.empty(m), np.empty(m), np.empty(m)
        A, b, xi = np.empty((n, n)), np.empty(n), np.empty(n)
        y, xhat = np.empty(C.shape[0]), np.empty(N.shape[1])
        rec = np.empty((n_steps // every + 1, m))
        rec[0] = s
        j = 1
        for step in range(n_steps):
            u, d, wp, wo = u_rows[step], d_rows[step], wp_rows[step], wo_rows[step]
            stage(s, r, wp, wo, u, d, At, Bt, Rt, Ot, sr, V, C, N, G, Lm, H, UO, Phi, M, A, b, xi, y, xhat, k1)
            for i in range(m):
                tmp[i] = s[i] + 0.5 * dt * k1[i]
            stage(tmp, r, wp, wo, u, d, At, Bt, Rt, Ot, sr, V, C, N, G, Lm, H, UO, Phi, M, A, b, xi, y, xhat, k2)
            for i in range(m):
                tmp[i] = s[i] + 0.5 * dt * k2[i]
            stage(tmp, r, wp, wo, u, d, At, Bt, Rt, Ot, sr, V, C, N, G, Lm, H, UO, Phi, M, A, b, xi, y, xhat, k3)
            for i in range(m):
                tmp[i] = s[i] + dt * k3[i]
            stage(tmp, r, wp, wo, u, d, At, Bt, Rt, Ot, sr, V, C, N, G, Lm, H, UO, Phi, M, A, b, xi, y, xhat, k4)
            for i in range(m):
                s[i] += dt / 6.0 * (k1[i] + 2.0 * (k2[i] + k3[i]) + k4[i])
            if (step + 1) % every == 0:
                rec[j] = s
                j += 1
        return rec

    _CACHE["pi"] = loop
    return loop


def plant_observer_loop(
    poly: Any, obs: Any, x0: np.ndarray, s0: np.ndarray, dt: float, u_rows: np.ndarray, d_rows: np.ndarray, every: int
) -> tuple[Callable[[], np.ndarray], Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]]:
    """A naive numba loop of a polytopic descriptor plant (index 1, integrated in SVD coordinates,
    algebraic part solved at every stage) with a PI observer on ``y = C x`` (seen at every stage):
    the algorithm of puio's fused loop, in explicit loops over buffers allocated once (numpy's LU for
    the algebraic block, its result allocated per stage), blending at every stage. The scheduling
    weights of each step are computed beforehand (inputs held per step; schedulers on ``u`` only).

    Returns ``run()`` (the recorded stacked states ``[V^T x (r); z; dhat]``) and
    ``split(rec) -> (x, dhat)``.
    """
    if obs.scheduler is not None and any(sig[0] != "u" for sig in obs.scheduler.signals):
        raise ValueError("the numba peer takes observers scheduled on u only")
    Us, sv, Vt = np.linalg.svd(poly.E)
    r = int(np.sum(sv > max(poly.E.shape) * np.finfo(float).eps * sv[0]))
    V = np.ascontiguousarray(Vt.T)
    At = np.ascontiguousarray(np.einsum("ij,vjk,kl->vil", Us.T, poly.A, V))
    Bt = np.ascontiguousarray(np.einsum("ij,vjk->vik", Us.T, poly.B))
    Rt = np.ascontiguousarray(np.einsum("ij,vjk->vik", Us.T, poly.R))
    Ot = np.ascontiguousarray(poly.offset @ Us)
    wp = np.array([poly.scheduler.weights(u=u) for u in u_rows])
    wo = wp if obs.scheduler is None else np.array([obs.scheduler.weights(u=u) for u in u_rows])
    UO = np.ascontiguousarray(np.einsum("ij,vj->vi", obs.U, obs.offset))
    args = (
        np.r_[(Vt @ x0)[:r], s0].astype(float),
        r,
        float(dt),
        np.ascontiguousarray(u_rows, float),
        np.ascontiguousarray(d_rows, float),
        wp,
        wo,
        int(every),
        At,
        Bt,
        Rt,
        Ot,
        sv[:r].copy(),
        V,
        np.ascontiguousarray(poly.C, float),
        *(np.ascontiguousarray(a, float) for a in (obs.N, obs.G, obs.L, obs.H)),
        UO,
        np.ascontiguousarray(obs.Phi, float),
        np.ascontiguousarray(obs.M, float),
    )
    loop = _pi_kernel()
    n_obs = obs.N.shape[1]

    def run() -> np.ndarray:
        return loop(*args)

    def split(rec: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return rec[:, r : r + n_obs], rec[:, r + n_obs :]

    return run, split
