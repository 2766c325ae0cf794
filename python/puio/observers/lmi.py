"""The LMIs of the PI unknown-input observer, in cvxpy.

For the augmented error ``(e, delta)`` with vertex matrices ``Abar_i`` and output ``Cbar``, find
``P = P^T >= I`` and ``W_i`` (``Kbar_i = P^-1 W_i``) such that for every vertex

* decay rate ``sigma`` (paper's eq. (24)):
  ``Abar_i^T P + P Abar_i - Cbar^T W_i^T - W_i Cbar + 2 sigma P <= -margin I``;
* optional disk of radius ``r`` centred at 0 (Chilali–Gahinet):
  ``[[-r P, P Abar_i - W_i Cbar], [*, -r P]] <= -margin I``;
* optional gain bound on ``Kbar_i = P^-1 W_i`` itself, with a free scale ``alpha > 0``:
  ``P >= alpha I`` and ``[[kappa^2 alpha I, W_i^T], [W_i, P]] >= 0``; then
  ``Kbar^T Kbar = W^T P^-2 W <= W^T P^-1 W / alpha <= kappa^2 I`` (exact when ``P = alpha I``; the
  old ``||W_i|| <= kappa`` with ``P >= I`` is the special case ``alpha = 1``, ``P^-1 <= I``).

Objectives (``objective``):

* ``"trace"`` (the paper's): minimise ``trace(P)`` with ``P >= I`` (which fixes the scale of the
  homogeneous problem); it does not weigh the gain or the noise.
* ``"h2"``: minimise the H2 norm of the measurement-noise-to-``dhat`` channel. With measurement
  noise ``v`` (``y = C x + v``, covariance ``S S^T``) the error ``(U E x - z, d - dhat)`` obeys
  ``xi' = (Abar_i - Kbar_i Cbar) xi + B_i v`` with ``B_i = -(Kbar_i (I - C M) + [U A_i M; 0])``
  (``xhat = z + M y`` lets ``v`` in twice), and ``d - dhat = [0 I] xi``. The LMIs
  ``Lam_i^T P + P Lam_i + Cz^T Cz <= 0`` and ``[[Y, (P B_i S)^T], [P B_i S, P]] >= 0`` (linear in
  ``P``, ``W_i``, ``Y``) give ``||T_i||_2^2 <= trace(Y)``, minimised, with the same ``P`` as the
  decay and disk constraints.
* ``"hinf"``: minimise ``gamma^2``, the bounded-real lemma
  ``[[Lam_i^T P + P Lam_i + Cz^T Cz, P B_i S], [*, -gamma^2 I]] <= 0`` (the peak gain over frequency).

A common ``P`` over all vertices makes the guarantees hold for every convex combination and for
arbitrarily fast scheduling.

cvxpy is imported when the LMIs are built (it takes over a second to import), not by ``import puio``.
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import scipy.linalg as sla
from numpy.typing import NDArray

from .._util.validate import as_array
from ..errors import ArgumentError

if TYPE_CHECKING:
    import cvxpy as cp

__all__ = ["LmiResult", "solve_observer_lmi", "solve_region_lmi", "certify_decay", "noise_covariance", "noise_gains"]

OBJECTIVES = ("trace", "h2", "hinf")

Array = NDArray[np.float64]


@dataclass
class LmiResult:
    status: str
    P: Array | None
    Kbar: Array | None
    solve_time: float
    bound: float | None = None
    """The objective's bound (the H2 or Hinf norm bound, or trace(P)/n), when solved."""


def noise_covariance(noise: object, p: int) -> Array:
    """The measurement-noise covariance from ``noise``: a standard deviation (one for every output,
    or one per output, as :func:`puio.simulate` takes it) or a ``(p, p)`` covariance matrix
    (symmetric, positive semi-definite)."""
    a = as_array("noise", noise)
    if a.ndim == 0 or a.shape == (p,):
        std = np.broadcast_to(a, (p,)).astype(float)
        if np.any(std <= 0):
            raise ArgumentError(f"`noise` standard deviations must be > 0, got {std.tolist()}")
        return np.diag(std**2)
    if a.shape == (p, p):
        if not np.allclose(a, a.T) or np.linalg.eigvalsh(0.5 * (a + a.T)).min() < -1e-12 * max(1.0, np.abs(a).max()):
            raise ArgumentError("`noise` as a (p, p) covariance must be symmetric positive semi-definite")
        return 0.5 * (a + a.T)
    raise ArgumentError(
        f"`noise` must be a standard deviation, {p} of them (one per output) or a ({p}, {p}) covariance, got shape "
        f"{a.shape}"
    )


def _noise_factor(cov: Array) -> Array:
    """``S`` with ``S S^T = cov`` (eigen-factor: semi-definite covariances allowed)."""
    w, V = np.linalg.eigh(cov)
    return V * np.sqrt(np.clip(w, 0.0, None))


def noise_input(Abar: Array, Kbar: Array, Cbar: Array, M: Array) -> Array:
    """Per vertex, the matrix ``B_i = -(Kbar_i (I - C M) + [U A_i M; 0])`` through which the
    measurement noise enters the error ``(U E x - z, d - dhat)``; ``Abar_i[:n, :n] = U A_i``."""
    n, p = M.shape
    C = Cbar[..., :n]  # one Cbar, or one per vertex
    B0 = np.zeros((*Abar.shape[:-1], p))
    B0[..., :n, :] = Abar[..., :n, :n] @ M
    return -(Kbar @ (np.eye(p) - C @ M) + B0)


def noise_gains(Abar: Array, Kbar: Array, Cbar: Array, M: Array, cov: Array, norm: str = "h2") -> Array:
    """Per vertex, the gain from measurement noise (covariance ``cov``) to the unknown-input
    estimate ``dhat``, recomputed from the matrices: the H2 norm (``norm="h2"``, from the
    controllability Gramian of a Lyapunov equation: the stationary standard deviation of ``dhat``
    is this norm times ``sqrt(dt)`` for white noise sampled at step ``dt``) or the peak singular
    value over frequency (``"hinf"``, on a frequency grid refined around the peak). ``inf`` at a
    vertex whose error matrix is not Hurwitz."""
    l_ = Abar.shape[1] - M.shape[0]
    Lam = Abar - Kbar @ Cbar
    Bv = noise_input(Abar, Kbar, Cbar, M) @ _noise_factor(cov)
    Cz = np.hstack([np.zeros((l_, M.shape[0])), np.eye(l_)])
    out = []
    for A, B in zip(Lam, Bv, strict=True):
        ev = np.linalg.eigvals(A)
        if ev.real.max() >= 0:
            out.append(np.inf)
            continue
        if norm == "h2":
            X = sla.solve_continuous_lyapunov(A, -B @ B.T)
            out.append(float(np.sqrt(max(np.trace(Cz @ X @ Cz.T), 0.0))))
        else:
            w = np.r_[0.0, np.logspace(-4, np.log10(10 * np.abs(ev).max() + 1.0), 400)]
            eye = np.eye(A.shape[0])

            def peak(w_: float, A: Array = A, B: Array = B, eye: Array = eye) -> float:
                return float(np.linalg.norm(Cz @ np.linalg.solve(1j * w_ * eye - A, B), 2))

            vals = [peak(x) for x in w]
            k = int(np.argmax(vals))
            lo, hi = w[max(k - 1, 0)], w[min(k + 1, w.size - 1)]
            out.append(max(max(vals), *(peak(x) for x in np.linspace(lo, hi, 60))))
    return np.array(out)


def _sym(M: cp.Expression) -> cp.Expression:
    """The symmetric part of ``M`` (cvxpy needs it spelled out to accept a matrix inequality)."""
    return 0.5 * (M + M.T)


def check_solver(solver: Any, solver_options: Any) -> dict[str, Any]:
    """``solver`` must be an installed cvxpy solver and ``solver_options`` a dict of keyword
    arguments (names as strings); returns the options (an empty dict for None)."""
    import cvxpy as cp

    if not isinstance(solver, str):
        raise ArgumentError(f"`solver` must be the name of a cvxpy solver (a string), got {solver!r:.80}")
    installed = cp.installed_solvers()
    if solver.upper() not in installed:
        raise ArgumentError(
            f"`solver`: {solver!r:.40} is not an installed cvxpy solver (installed: {', '.join(installed)})"
        )
    if solver_options is None:
        return {}
    if not isinstance(solver_options, Mapping) or not all(isinstance(k, str) for k in solver_options):
        raise ArgumentError(
            f"`solver_options` must be a dict of keyword arguments for the solver, got {solver_options!r:.80}"
        )
    return dict(solver_options)


def solve_observer_lmi(
    Abar: Array,
    Cbar: Array,
    *,
    decay: float,
    radius: float | None = None,
    gain_bound: float | None = None,
    margin: float = 1e-6,
    solver: str = "CLARABEL",
    solver_options: dict | None = None,
    verbose: bool = False,
    common_gain: bool = False,
    objective: str = "trace",
    M: Array | None = None,
    noise: Array | None = None,
) -> LmiResult:
    """Solves the observer LMIs; returns the status and, when solved, ``P`` and ``Kbar_i``
    (with ``common_gain``, one ``W`` and so one gain for every matrix of ``Abar``: then
    ``Kbar`` has one entry). ``Cbar`` is one output matrix, or one per matrix of ``Abar``
    (shape ``(J, p, na)``: outputs that depend on the operating point). ``objective``
    ``"h2"``/``"hinf"`` need ``M`` (of ``U E + M C = I``) and take the noise covariance ``noise``
    (identity when omitted); see the module docstring."""
    import cvxpy as cp  # here, not at the top: importing cvxpy takes over a second

    if objective not in OBJECTIVES:
        raise ValueError(f"objective must be one of {OBJECTIVES}, got {objective!r}")
    J, na, _ = Abar.shape
    p = Cbar.shape[-2]
    Cs = Cbar if Cbar.ndim == 3 else np.broadcast_to(Cbar, (J, *Cbar.shape))  # one output matrix per matrix of Abar
    P = cp.Variable((na, na), symmetric=True)
    W = [cp.Variable((na, p))] * J if common_gain else [cp.Variable((na, p)) for _ in range(J)]
    eye = np.eye(na)
    # trace(P): the homogeneous problem needs a scale (P >= I); the noise objectives set their own.
    cons = [P >> eye] if objective == "trace" else [P >> margin * eye]
    alpha = cp.Variable(nonneg=True) if gain_bound is not None else None
    if alpha is not None:
        cons.append(P >> alpha * eye)
        if objective == "trace":
            cons.append(alpha >= 1.0)  # scale-free for the homogeneous problem
    if objective != "trace":
        if M is None:
            raise ValueError("objective 'h2'/'hinf' needs M")
        n = M.shape[0]
        l_ = na - n
        Sn = _noise_factor(np.eye(p) if noise is None else noise)
        Cz = np.hstack([np.zeros((l_, n)), np.eye(l_)])
        Y = cp.Variable((p, p), symmetric=True)
        g2 = cp.Variable(nonneg=True)
    for i in range(J):
        S = P @ Abar[i] - W[i] @ Cs[i]
        cons.append(_sym(S + S.T + 2 * decay * P) << -margin * eye)
        if radius is not None:
            D = cp.bmat([[-radius * P, S], [S.T, -radius * P]])
            cons.append(_sym(D) << -margin * np.eye(2 * na))
        if alpha is not None:
            G = cp.bmat([[float(gain_bound or 0.0) ** 2 * alpha * np.eye(p), W[i].T], [W[i], P]])
            cons.append(_sym(G) >> 0)
        if objective != "trace":
            B0 = np.zeros((na, p))
            B0[:n] = Abar[i][:n, :n] @ M
            IcM = np.eye(p) - Cs[i][:, :n] @ M
            PB = -(W[i] @ IcM + P @ B0) @ Sn  # P B_i S, linear in (P, W_i)
            Lyap = S + S.T + Cz.T @ Cz
            if objective == "h2":
                cons.append(_sym(Lyap) << -margin * eye)
                cons.append(_sym(cp.bmat([[Y, PB.T], [PB, P]])) >> 0)
            else:
                cons.append(_sym(cp.bmat([[Lyap, PB], [PB.T, -g2 * np.eye(p)]])) << -margin * np.eye(na + p))
    if objective == "trace":
        # Among the feasible certificates prefer a well-conditioned one (small P keeps Kbar = P^-1 W tame).
        cost = cp.trace(P) / na
    elif objective == "h2":
        cost = cp.trace(Y)
    else:
        cost = g2
    prob = cp.Problem(cp.Minimize(cost), cons)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)  # "inaccurate" is judged from the recomputed guarantees
            prob.solve(solver=solver, verbose=verbose, **(solver_options or {}))
    except TypeError as exc:  # the solver refuses an option: the caller's mistake, not infeasibility
        raise ArgumentError(f"`solver_options`: {solver} refuses them ({exc})") from None
    except (cp.error.SolverError, ValueError) as exc:  # ValueError: cvxpy refuses non-finite data
        return LmiResult(f"solver error: {exc}", None, None, 0.0)
    t = float(prob.solver_stats.solve_time or 0.0) if prob.solver_stats else 0.0
    if prob.status not in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE) or P.value is None:
        return LmiResult(str(prob.status), None, None, t)
    Pv = 0.5 * (P.value + P.value.T)
    Kbar = np.stack([np.linalg.solve(Pv, np.asarray(w.value)) for w in (W[:1] if common_gain else W)])
    val = float(prob.value) if prob.value is not None else None
    bound = None if val is None else (val if objective == "trace" else float(np.sqrt(max(val, 0.0))))
    return LmiResult(str(prob.status), Pv, Kbar, t, bound)


def certify_decay(
    Lam: Array,
    *,
    radius: float | None = None,
    margin: float = 1e-7,
    solver: str = "CLARABEL",
    iters: int = 12,
) -> tuple[float, Array | None]:
    """The largest decay rate ``sigma`` (found by bisection) for which one ``P >= I`` certifies
    every matrix of the stack ``Lam`` (``Lam_i^T P + P Lam_i + 2 sigma P <= -margin I``, and the
    disk of ``radius`` if given); ``(sigma, P)``, or ``(-inf, None)`` if not even ``sigma = 0`` is
    certified. For fixed gains: the error matrices ``Lam_i = Abar_i - Kbar Cbar`` are data."""
    import cvxpy as cp  # here, not at the top: importing cvxpy takes over a second

    na = Lam.shape[1]
    eye = np.eye(na)

    def feasible(sigma: float) -> Array | None:
        P = cp.Variable((na, na), symmetric=True)
        cons = [P >> eye]
        for A in Lam:
            S = P @ A
            cons.append(_sym(S + S.T + 2 * sigma * P) << -margin * eye)
            if radius is not None:
                cons.append(_sym(cp.bmat([[-radius * P, S], [S.T, -radius * P]])) << -margin * np.eye(2 * na))
        prob = cp.Problem(cp.Minimize(cp.trace(P) / na), cons)
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", UserWarning)
                prob.solve(solver=solver)
        except (cp.error.SolverError, ValueError):
            return None
        if prob.status not in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE) or P.value is None:
            return None
        return 0.5 * (P.value + P.value.T)

    best = feasible(0.0)
    if best is None:
        return float("-inf"), None
    hi = float(max(1e-6, -np.max([np.linalg.eigvals(A).real.max() for A in Lam])))
    lo = 0.0
    for _ in range(iters):
        mid = 0.5 * (lo + hi)
        P = feasible(mid)
        if P is None:
            hi = mid
        else:
            lo, best = mid, P
    return lo, best


def solve_region_lmi(
    A0: Array,
    B: Array,
    Cd: Array,
    Cbar: Array,
    *,
    decay: float,
    radius: float | None = None,
    margin: float = 1e-6,
    solver: str = "CLARABEL",
    solver_options: dict | None = None,
) -> LmiResult:
    """One gain ``Kbar = P^-1 W`` and one ``P >= I`` for every matrix ``A0_v + B_v D Cd`` with
    ``D = diag(delta)``, ``|delta_i| <= 1`` (the S-procedure with a diagonal multiplier per vertex):

    * decay: ``[[Psi_v + Cd^T S_v Cd, P B_v], [B_v^T P, -S_v]] <= -margin I`` with
      ``Psi_v = A0_v^T P + P A0_v - Cbar^T W^T - W Cbar + 2 sigma P``, ``S_v`` diagonal ``>= 0``;
    * disk of ``radius``: ``[[M_v + Y^T T_v Y, X_v], [X_v^T, -T_v]] <= -margin I`` with
      ``M_v = [[-r P, P A0_v - W Cbar], [*, -r P]]``, ``X_v = [P B_v; 0]``, ``Y = [0, Cd]``.

    Both bound the uncertain term through ``D S D <= S`` (diagonal ``S``, ``|delta_i| <= 1``), so the
    certificate holds at every point of the box of ``delta``, at every vertex ``v``.
    """
    import cvxpy as cp  # here, not at the top: importing cvxpy takes over a second

    nv, na, _ = A0.shape
    m = Cd.shape[0]
    p = Cbar.shape[0]
    P = cp.Variable((na, na), symmetric=True)
    W = cp.Variable((na, p))
    eye = np.eye(na)
    cons = [P >> eye]
    for v in range(nv):
        S = cp.Variable(m, nonneg=True)
        PA = P @ A0[v] - W @ Cbar
        Psi = PA + PA.T + 2 * decay * P + Cd.T @ cp.diag(S) @ Cd
        PB = P @ B[v]
        cons.append(_sym(cp.bmat([[Psi, PB], [PB.T, -cp.diag(S)]])) << -margin * np.eye(na + m))
        if radius is not None:
            T = cp.Variable(m, nonneg=True)
            Y = np.hstack([np.zeros((m, na)), Cd])
            M0 = cp.bmat([[-radius * P, PA], [PA.T, -radius * P]]) + Y.T @ cp.diag(T) @ Y
            X = cp.vstack([PB, np.zeros((na, m))])
            cons.append(_sym(cp.bmat([[M0, X], [X.T, -cp.diag(T)]])) << -margin * np.eye(2 * na + m))
    prob = cp.Problem(cp.Minimize(cp.trace(P) / na), cons)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)
            prob.solve(solver=solver, **(solver_options or {}))
    except TypeError as exc:  # the solver refuses an option: the caller's mistake, not infeasibility
        raise ArgumentError(f"`solver_options`: {solver} refuses them ({exc})") from None
    except (cp.error.SolverError, ValueError) as exc:
        return LmiResult(f"solver error: {exc}", None, None, 0.0)
    t = float(prob.solver_stats.solve_time or 0.0) if prob.solver_stats else 0.0
    if prob.status not in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE) or P.value is None or W.value is None:
        return LmiResult(str(prob.status), None, None, t)
    Pv = 0.5 * (P.value + P.value.T)
    return LmiResult(str(prob.status), Pv, np.linalg.solve(Pv, np.asarray(W.value))[None], t)
