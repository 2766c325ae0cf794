"""What the nonlinear observer's gains are certified for. At the points (``certify="points"``): the
observer of per-node gains with the frozen guarantees at the Jacobians they were designed at, and
the frozen decay at Jacobians sampled across the region. Over the region (``certify="region"``): the
polytope that holds every Jacobian of the region (the per-tray VLE slopes and the composition terms
as bounded uncertainty), the one-gain design over it, and the Lyapunov decay at sampled Jacobians.

The S-procedure over that polytope is in :func:`puio.observers.lmi.solve_region_lmi`; what it
certifies, and when it is refused, is in the nonlinear observer's page of the docs
(docs/nonlinear-observer.md).
"""

from __future__ import annotations

import itertools
import time

import numpy as np
from numpy.typing import NDArray

from ..column.model import Column
from ..errors import DesignError
from ..systems.polytopic import MultilinearScheduler
from .formulation import DISTURBANCES, Formulation
from .guarantees import lyapunov_guarantees
from .lmi import solve_region_lmi
from .nonlinear import NonlinearGuarantees, NonlinearObserver
from .region import Region, region_points
from .schedule import observer_weights

__all__ = [
    "MAX_REGION_STATES",
    "design_over_region",
    "points_observer",
    "region_polytope",
    "sampled_decay",
    "sampled_lyapunov_decay",
    "slope_bounds",
]

Array = NDArray[np.float64]
#: Largest model for which ``certify="region"`` builds its SDP (measured: 11 states 11 s and 0.3 GB,
#: 21 states over 300 s and 5 GB; 41 states made the solver abort on a 32 GB allocation).
MAX_REGION_STATES = 15


def points_observer(
    form: Formulation,
    region: Region,
    xb: Array,
    designs: list[tuple[Array, Array, Array, Array]],
    *,
    scheduler: MultilinearScheduler | None,
    profile: Array | None = None,
    asked: tuple[float, float | None] | None,
    d_bounds: Array,
    n_samples: int,
    seed: int,
    requested: dict,
    t0: float,
) -> NonlinearObserver:
    """The observer of ``certify="points"``: per-node gains ``designs`` (each ``(Kbar, P, Abar,
    Cbar)``: the gain at a node of the schedule, its Lyapunov matrix and the Jacobians it is
    certified at), its guarantees recomputed (the frozen decay and radius at those Jacobians, and
    the frozen decay at ``n_samples`` Jacobians drawn across the region); ``asked`` ``(decay,
    radius)`` of an LMI design must be met by them. ``xb`` are the region's composition bounds,
    ``scheduler`` the gain schedule (:mod:`.schedule`; None: one gain) and ``profile`` its nodes'
    steady states when it follows the estimated profile, ``t0`` the design's start."""
    Kbar = np.array([Kb for Kb, *_ in designs])
    Ps = [P for _, P, _, _ in designs]
    frozen = [lyapunov_guarantees(A - Kb[None] @ C, P, Kbar[i : i + 1]) for i, (Kb, P, A, C) in enumerate(designs)]
    decay_c, radius_c = min(g.decay for g in frozen), max(g.radius for g in frozen)
    if decay_c <= 0.0:
        raise DesignError(
            f"the designed gains do not make the error dynamics decay at every design point (certified decay "
            f"{decay_c:.3g} <= 0): the sensors {list(form.measured)} cannot "
            + ("tell F from zF" if len(form.unknown) == 2 else f"see {DISTURBANCES[form.unknown[0]]}")
            + " there, or the noise and process intensities are out of scale; puio.sensor_layout ranks trays that can"
        )
    if asked is not None:
        sigma, r = asked
        if decay_c < sigma - 1e-9 or (r is not None and radius_c > r + 1e-9):
            raise DesignError(
                f"the solver succeeded, but the recomputed guarantees fail: decay {decay_c:.6g} "
                f"(asked {sigma}), radius {radius_c:.6g} (asked {r}); try a larger `margin`"
            )
    sched = scheduler
    guar = NonlinearGuarantees(
        certified="points",
        decay=float(decay_c),
        radius=float(radius_c),
        n_design_points=sum(A.shape[0] for *_, A, _ in designs),
        sampled_decay=sampled_decay(form, Kbar, sched, region, xb, n_samples, seed, profile),
        gain_norm=float(max(np.linalg.norm(k, 2) for k in Kbar)),
    )
    n = form.U.shape[0]
    return NonlinearObserver(
        model=form.model,
        E=form.E,
        C=form.C,
        U=form.U,
        M=form.M,
        K=Kbar[:, :n],
        Phi=Kbar[:, n:],
        P=Ps[len(Ps) // 2],
        P_nodes=np.array(Ps),
        schedule_states=profile,
        scheduler=sched,
        region=region,
        d_bounds=d_bounds,
        guarantees=guar,
        requested=requested,
        design_time=time.perf_counter() - t0,
        output=form.output,
        formulation=form.kind,
        unknown_inputs=tuple(DISTURBANCES[i] for i in form.unknown),
    )


def sampled_decay(
    form: Formulation,
    Kbar: Array,
    sched: MultilinearScheduler | None,
    region: Region,
    xb: Array,
    n: int,
    seed: int,
    profile: Array | None = None,
) -> Array:
    """``-max Re eig`` of the frozen error matrix at ``n`` points of the region (with the gain
    scheduled there; a compartment model's eliminated trays solved at each point)."""
    out = []
    for x, u, d in region_points(region, xb, n, seed):
        xf = form.sample_state(x, u, d)
        if xf is None:
            continue
        w = observer_weights(sched, u, d, form.unknown, xf[form.states], profile)
        K = np.tensordot(w, Kbar, axes=1)
        Abar, Cbar = form.jacobians(xf, u, d)
        out.append(float(-np.linalg.eigvals(Abar - K @ Cbar).real.max()))
    return np.array(out)


def slope_bounds(col: Column, xb: Array) -> Array:
    """``(N, 2)`` bounds of the VLE slope ``dy/dx`` of each tray over its composition bounds
    (sampled densely, widened by 1 %: the slope of an azeotropic mixture is not monotone)."""
    out = np.empty((xb.shape[0], 2))
    for p, (lo, hi) in enumerate(xb):
        k = col.vle.equilibrium(np.linspace(lo, hi, 401))[1]
        span = max(k.max() - k.min(), 1e-12)
        out[p] = k.min() - 0.01 * span, k.max() + 0.01 * span
    return out


def region_polytope(
    col: Column, U: Array, region: Region, xb: Array, dhat_b: Array, unknown: tuple[int, ...] = (0, 1)
) -> tuple[Array, Array, Array]:
    """``(A0 (V, na, na), B (V, na, m), Cd (m, na))`` such that every augmented matrix of the region
    is ``A0_v + B_v diag(delta) Cd`` at one of the ``V`` flow vertices with ``|delta_i| <= 1``;
    ``unknown`` the columns of ``d = (F, zF)`` the observer estimates (``na = n + len(unknown)``).

    The balances' Jacobian is ``J0(L, V, F) + sum_p q_p (e_{p-1} - e_p) e_p^T`` with the slope
    terms ``q_p = V dy/dx`` (mean value theorem: the slope somewhere between ``x_p`` and
    ``xhat_p``), and ``g(xhat, d) - g(xhat, dhat) = (F - Fhat) w + Fhat (zF - zFhat) e_f`` exactly,
    with ``w_p = xhat_{p-1} - xhat_p`` below the feed and ``w_f = zF - xhat_f``. A measured input
    has no error: with ``F`` measured, ``Fhat = F`` (over the region's ``F``) and only the ``zF``
    term is left; with ``zF`` measured, only the ``F`` term, ``w_f`` over the region's ``zF``.
    """
    n, f = col.trays, col.feed_tray - 1
    l_ = len(unknown)
    na = n + l_
    sb = slope_bounds(col, xb)
    d_reg = np.asarray(region.d, dtype=float)
    zb = d_reg[1]
    w_lo, w_hi = np.zeros(n), np.zeros(n)
    for p in range(f + 1, n):
        w_lo[p], w_hi[p] = xb[p - 1, 0] - xb[p, 1], xb[p - 1, 1] - xb[p, 0]
    w_lo[f], w_hi[f] = zb[0] - xb[f, 1], zb[1] - xb[f, 0]
    rows_w = list(range(f, n)) if 0 in unknown else []
    Fh = dhat_b[0] if 0 in unknown else d_reg[0]  # the F the zF term is multiplied by
    Cd_rows = [np.eye(na)[p] for p in range(1, n)]
    if 0 in unknown:
        Cd_rows += [np.eye(na)[n]] * len(rows_w)
    if 1 in unknown:
        Cd_rows += [np.eye(na)[n + l_ - 1]]
    Cd = np.array(Cd_rows)
    A0s, Bs = [], []
    for Lf, Vf, Ff in itertools.product(*np.asarray(region.u), d_reg[0]):
        J0 = np.zeros((n, n))
        J0[0, 0] = -Vf
        for p in range(1, n - 1):
            lin = Lf if p <= f else Lf + Ff
            lout = Lf if p < f else Lf + Ff
            J0[p, p - 1], J0[p, p] = lin, -lout
        J0[n - 1, n - 2], J0[n - 1, n - 1] = Lf + Ff, -(Lf + Ff - Vf)
        A0 = np.zeros((na, na))
        cols, radii = [], []
        for p in range(1, n):  # slope terms
            qc, qr = Vf * sb[p].mean(), Vf * (sb[p, 1] - sb[p, 0]) / 2
            b = np.zeros(n)
            b[p - 1], b[p] = 1.0, -1.0
            J0[:, p] += qc * b
            cols.append(U @ b)
            radii.append(qr)
        Jd = np.zeros((n, l_))
        for p in rows_w:  # the F column
            Jd[p, 0] = 0.5 * (w_lo[p] + w_hi[p])
            cols.append(U @ np.eye(n)[p])
            radii.append(0.5 * (w_hi[p] - w_lo[p]))
        if 1 in unknown:  # the zF column: Fhat (or the measured F)
            Jd[f, l_ - 1] = Fh.mean()
            cols.append(U @ np.eye(n)[f])
            radii.append(0.5 * (Fh[1] - Fh[0]))
        A0[:n, :n], A0[:n, n:] = U @ J0, U @ Jd
        B = np.zeros((na, len(cols)))
        B[:n] = np.array(cols).T * np.array(radii)
        A0s.append(A0)
        Bs.append(B)
    return np.array(A0s), np.array(Bs), Cd


def design_over_region(
    form: Formulation,
    region: Region,
    xb: Array,
    dhat_b: Array,
    sigma: float,
    r: float | None,
    margin: float,
    solver: str,
    solver_options: dict | None,
    n_samples: int,
    seed: int,
    t0: float,
) -> NonlinearObserver:
    """One gain and one Lyapunov matrix over :func:`region_polytope` (decay ``sigma``, disk of radius
    ``r``), checked at ``n_samples`` Jacobians drawn across the region: the observer of
    ``certify="region"``, its unknown-input estimate held in ``dhat_b``, ``xb`` the region's
    composition bounds and ``t0`` the start time of the design."""
    model, col, E, C, U, M = form.model, form.column, form.E, form.C, form.U, form.M
    n = U.shape[0]
    unknown = tuple(form.unknown)
    Cbar = np.hstack([C, np.zeros((C.shape[0], len(unknown)))])
    A0, B, Cd = region_polytope(col, U, region, xb, dhat_b, unknown)
    res = solve_region_lmi(
        A0, B, Cd, Cbar, decay=sigma, radius=r, margin=margin, solver=solver, solver_options=solver_options
    )
    if res.P is None or res.Kbar is None:
        hint = "a smaller region (narrower flows, compositions or dhat bounds), a lower decay"
        raise DesignError(
            f"no common Lyapunov matrix over the region ({A0.shape[0]} flow vertices, {Cd.shape[0]} uncertain "
            f"slopes and compositions per vertex) for decay {sigma}"
            + ("" if r is None else f" and radius {r}")
            + f" (solver: {res.status}); try {hint}"
            + ("" if r is None else ", a larger radius")
            + ", or certify='points'"
        )
    Kbar = res.Kbar[0]
    # recomputed: the decay and radius that this P certifies at the polytope's centre points, and the
    # Lyapunov decay at Jacobians sampled in the region (all >= the certified decay if the region holds)
    lam = A0 - Kbar[None] @ Cbar[None]
    g = lyapunov_guarantees(lam, res.P, Kbar[None])
    sampled = sampled_lyapunov_decay(form, Kbar, res.P, region, xb, n_samples, seed)
    guar = NonlinearGuarantees(
        certified="region",
        decay=float(sigma),
        radius=float(r) if r is not None else float(g.radius),
        n_design_points=int(A0.shape[0]),
        sampled_decay=sampled,
        gain_norm=float(np.linalg.norm(Kbar, 2)),
    )
    if sampled.size and sampled.min() < sigma - 1e-6:
        raise DesignError(
            f"the region LMI was solved ({res.status}), but a sampled Jacobian of the region has Lyapunov decay "
            f"{sampled.min():.4g} < {sigma}: the certificate does not hold; try a larger `margin`"
        )
    return NonlinearObserver(
        model=model,
        E=E,
        C=C,
        U=U,
        M=M,
        K=Kbar[None, :n],
        Phi=Kbar[None, n:],
        P=res.P,
        scheduler=None,
        region=region,
        d_bounds=dhat_b,
        guarantees=guar,
        requested=dict(
            method="lmi",
            decay=sigma,
            radius=r,
            certify="region",
            measured=C.argmax(1) + 1,
            unknown_inputs=tuple(DISTURBANCES[i] for i in unknown),
        ),
        design_time=time.perf_counter() - t0,
        unknown_inputs=tuple(DISTURBANCES[i] for i in unknown),
    )


def sampled_lyapunov_decay(
    form: Formulation,
    Kbar: Array,
    P: Array,
    region: Region,
    xb: Array,
    n: int,
    seed: int,
    profile: Array | None = None,
) -> Array:
    """The Lyapunov decay ``-max eig(L^-1 (Lam^T P + P Lam) L^-T) / 2`` (``P = L L^T``) of the frozen
    error matrix at ``n`` points of the region."""
    Li = np.linalg.inv(np.linalg.cholesky(P))
    out = []
    for x, u, d in region_points(region, xb, n, seed):
        Abar, Cbar = form.jacobians(x, u, d)
        lam = Abar - Kbar @ Cbar
        X = Li @ (lam.T @ P + P @ lam) @ Li.T
        out.append(float(-np.linalg.eigvalsh(0.5 * (X + X.T)).max() / 2))
    return np.array(out)
