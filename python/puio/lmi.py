"""The LMIs of the PI unknown-input observer, in cvxpy.

For the augmented error ``(e, delta)`` with vertex matrices ``Abar_i`` and output ``Cbar``, find
``P = P^T >= I`` and ``W_i`` (``Kbar_i = P^-1 W_i``) such that for every vertex

* decay rate ``sigma`` (paper's eq. (24)):
  ``Abar_i^T P + P Abar_i - Cbar^T W_i^T - W_i Cbar + 2 sigma P <= -margin I``;
* optional disk of radius ``r`` centred at 0 (Chilali–Gahinet):
  ``[[-r P, P Abar_i - W_i Cbar], [*, -r P]] <= -margin I``;
* optional gain bound ``||W_i||_2 <= kappa`` (with ``P >= I`` this bounds ``||Kbar_i||_2 <= kappa``).

A common ``P`` over all vertices makes the guarantees hold for every convex combination and for
arbitrarily fast scheduling. ``P >= I`` fixes the scale of the homogeneous problem.

cvxpy is imported when the LMIs are built (it takes over a second to import), not by ``import puio``.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

if TYPE_CHECKING:
    import cvxpy as cp

__all__ = ["LmiResult", "solve_observer_lmi", "solve_region_lmi", "certify_decay"]

Array = NDArray[np.float64]


@dataclass
class LmiResult:
    status: str
    P: Array | None
    Kbar: Array | None
    solve_time: float


def _sym(M: cp.Expression) -> cp.Expression:
    """The symmetric part of ``M`` (cvxpy needs it spelled out to accept a matrix inequality)."""
    return 0.5 * (M + M.T)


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
) -> LmiResult:
    """Solves the observer LMIs; returns the status and, when solved, ``P`` and ``Kbar_i``
    (with ``common_gain``, one ``W`` and so one gain for every matrix of ``Abar``: then
    ``Kbar`` has one entry). ``Cbar`` is one output matrix, or one per matrix of ``Abar``
    (shape ``(J, p, na)``: outputs that depend on the operating point)."""
    import cvxpy as cp  # here, not at the top: importing cvxpy takes over a second

    J, na, _ = Abar.shape
    p = Cbar.shape[-2]
    Cs = Cbar if Cbar.ndim == 3 else np.broadcast_to(Cbar, (J, *Cbar.shape))  # one output matrix per matrix of Abar
    P = cp.Variable((na, na), symmetric=True)
    W = [cp.Variable((na, p))] * J if common_gain else [cp.Variable((na, p)) for _ in range(J)]
    eye = np.eye(na)
    cons = [P >> eye]
    for i in range(J):
        S = P @ Abar[i] - W[i] @ Cs[i]
        cons.append(_sym(S + S.T + 2 * decay * P) << -margin * eye)
        if radius is not None:
            D = cp.bmat([[-radius * P, S], [S.T, -radius * P]])
            cons.append(_sym(D) << -margin * np.eye(2 * na))
        if gain_bound is not None:
            cons.append(cp.sigma_max(W[i]) <= gain_bound)
    # Among the feasible certificates prefer a well-conditioned one (small P keeps Kbar = P^-1 W tame).
    prob = cp.Problem(cp.Minimize(cp.trace(P) / na), cons)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)  # "inaccurate" is judged from the recomputed guarantees
            prob.solve(solver=solver, verbose=verbose, **(solver_options or {}))
    except (cp.error.SolverError, ValueError) as exc:  # ValueError: cvxpy refuses non-finite data
        return LmiResult(f"solver error: {exc}", None, None, 0.0)
    t = float(prob.solver_stats.solve_time or 0.0) if prob.solver_stats else 0.0
    if prob.status not in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE) or P.value is None:
        return LmiResult(str(prob.status), None, None, t)
    Pv = 0.5 * (P.value + P.value.T)
    Kbar = np.stack([np.linalg.solve(Pv, np.asarray(w.value)) for w in (W[:1] if common_gain else W)])
    return LmiResult(str(prob.status), Pv, Kbar, t)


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
    except (cp.error.SolverError, ValueError) as exc:
        return LmiResult(f"solver error: {exc}", None, None, 0.0)
    t = float(prob.solver_stats.solve_time or 0.0) if prob.solver_stats else 0.0
    if prob.status not in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE) or P.value is None or W.value is None:
        return LmiResult(str(prob.status), None, None, t)
    Pv = 0.5 * (P.value + P.value.T)
    return LmiResult(str(prob.status), Pv, np.linalg.solve(Pv, np.asarray(W.value))[None], t)
