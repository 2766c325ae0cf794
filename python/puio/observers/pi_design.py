"""The designs of the polytopic PI observer (:class:`~puio.observers.pi.PIObserver`), one function
per method (:data:`METHODS`), each with only its own parameters; the front
:func:`puio.observers.design.design_lpv_observer` routes ``method`` to them, as
:func:`puio.design_observer` does for a linear model:

* :func:`design_lpv_lmi` (``method="lmi"``, the paper's): per-vertex gains and one common Lyapunov
  matrix from the LMIs of :mod:`puio.observers.lmi`, with a decay rate, a pole disk, a gain bound
  and a noise objective;
* :func:`design_lpv_riccati` (``method="riccati"``): one gain from the observer Riccati equation of
  the vertex mean (:mod:`puio.observers.riccati`), certified at every vertex afterwards; O(n^3), so
  it scales to hundreds of states.

Both take ``(U, M)`` from :func:`~puio.observers.gain_matrices.observer_gain_matrices` and refuse a
model whose augmented pair is not detectable at some vertex (the PBH test), saying where.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._util.validate import choice, positive, real
from ..errors import ArgumentError, DesignError
from ..systems.descriptor import DescriptorSystem
from ..systems.polytopic import PolytopicSystem
from .gain_matrices import observer_gain_matrices
from .guarantees import lyapunov_guarantees
from .lmi import OBJECTIVES, check_solver, noise_covariance, noise_gains, solve_observer_lmi
from .pi import PIObserver
from .riccati import riccati_gain

__all__ = ["METHODS", "design_lpv_lmi", "design_lpv_riccati"]

Array = NDArray[np.float64]


def _as_polytope(system: DescriptorSystem | PolytopicSystem) -> PolytopicSystem:
    if isinstance(system, PolytopicSystem):
        return system
    if isinstance(system, DescriptorSystem):
        return PolytopicSystem.from_vertices([system])
    raise ArgumentError(
        f"`system` must be a puio.DescriptorSystem or puio.PolytopicSystem, got {type(system).__name__}"
    )


def _pbh_failures(Abar: Array, Cbar: Array, decay: float) -> list[tuple[complex, int]]:
    """Eigenvalues of ``Abar`` with ``Re >= -decay`` at which ``[s I - Abar; Cbar]`` loses rank."""
    na = Abar.shape[0]
    scale = max(1.0, float(np.linalg.norm(Abar, 2)), float(np.linalg.norm(Cbar, 2)))
    bad = []
    for s in np.unique(np.round(np.linalg.eigvals(Abar), 10)):
        if s.real >= -decay - 1e-12:
            sv = np.linalg.svd(np.vstack([complex(s) * np.eye(na) - Abar, Cbar]), compute_uv=False)
            rank = int(np.sum(sv > 1e-9 * scale))
            if rank < na:
                bad.append((complex(s), rank))
    return bad


def _rates(decay: Any, radius: Any, gain_bound: Any) -> tuple[float, float | None, float | None]:
    """``(decay, radius, gain_bound)`` checked: a decay an observer can have, a disk that reaches
    left of ``-decay``."""
    sigma = positive("decay", decay, allow_zero=True)
    r = None if radius is None else positive("radius", radius)
    kappa = None if gain_bound is None else positive("gain_bound", gain_bound)
    return sigma, r, kappa


def _check_rates(sigma: float, r: float | None) -> None:
    if r is not None and r > 1e12:
        raise ArgumentError(f"`radius` ({r:g}) above 1e12 bounds nothing and overflows the LMI; omit it for no disk")
    if sigma > 1e12:
        raise ArgumentError(f"`decay` ({sigma:g}) above 1e12 per minute is not a decay rate an observer can have")
    if r is not None and r <= sigma:
        raise ArgumentError(f"`radius` ({r}) must exceed `decay` ({sigma}): the disk must reach left of -decay")


def _augmented(
    poly: PolytopicSystem, variant: str, Z: ArrayLike | None, algebraic_weight: float, sigma: float
) -> tuple[Array, Array, Array, Array]:
    """``(U, M, Abar, Cbar)`` of the design model; refuses a vertex whose augmented pair is not
    detectable, or has an unobservable eigenvalue right of ``-sigma``."""
    E, C = poly.E, poly.C
    n, l_, p = poly.n_states, poly.n_unknown_inputs, poly.n_outputs
    U, M = observer_gain_matrices(E, C, variant=variant, Z=Z, algebraic_weight=algebraic_weight, A=poly.A.mean(axis=0))
    J = poly.n_vertices
    na = n + l_
    Abar = np.zeros((J, na, na))
    Abar[:, :n, :n] = U @ poly.A
    Abar[:, :n, n:] = U @ poly.R
    Cbar = np.hstack([C, np.zeros((p, l_))])
    for i in range(J):
        bad = _pbh_failures(Abar[i], Cbar, 0.0)
        if bad:
            s, rank = bad[0]
            raise DesignError(
                f"the augmented pair (Abar_{i}, Cbar) is not detectable at vertex {i} (variant={variant!r}): "
                f"eigenvalue {s:.4g} has PBH rank {rank} < n + l = {na}"
                + (
                    " — the paper's U = pinv([E; C]) ignores the algebraic equations; use variant='general'"
                    if variant == "paper"
                    else ""
                )
            )
        bad = _pbh_failures(Abar[i], Cbar, sigma)
        if bad:
            s, rank = bad[0]
            raise DesignError(
                f"decay {sigma} is impossible at vertex {i}: the unobservable eigenvalue {s:.4g} of "
                f"the augmented pair has real part > -{sigma}"
            )
    return U, M, Abar, Cbar


def design_lpv_lmi(
    system: DescriptorSystem | PolytopicSystem,
    *,
    decay: float,
    radius: float | None = None,
    gain_bound: float | None = None,
    variant: str = "general",
    Z: ArrayLike | None = None,
    algebraic_weight: float = 1.0,
    margin: float = 1e-6,
    solver: str = "CLARABEL",
    solver_options: dict | None = None,
    find_max_decay: bool | None = None,
    objective: str = "trace",
    noise: ArrayLike | None = None,
    verbose: bool = False,
) -> PIObserver:
    """Designs a PI unknown-input observer by LMIs (``method="lmi"``), with a guaranteed decay rate
    and pole disk: per-vertex gains and one common Lyapunov matrix (the LMIs of
    :mod:`puio.observers.lmi`).

    Parameters
    ----------
    system : DescriptorSystem or PolytopicSystem
        The design model (shared ``E`` and ``C`` over the vertices).
    decay : float
        Guaranteed decay rate ``sigma >= 0`` of the estimation error (1/min): every error
        trajectory decays at least like ``exp(-sigma t)`` for any scheduling.
    radius : float, optional
        Confine the error poles to the disk ``|s| <= radius`` (bounds the observer's speed, so a
        sensible fixed step can integrate it). No bound when omitted.
    gain_bound : float, optional
        Bound on ``||Kbar_i||_2`` itself (``Kbar_i = P^-1 W_i``, bounded through a Schur complement
        with a free scale, see :mod:`puio.observers.lmi`; not the conservative ``||W_i|| <= kappa, P >= I``).
    variant : {"general", "paper"}
        How ``U``, ``M`` are chosen; ``"paper"`` is the paper's literal ``pinv([E; C])``, which is
        not detectable on the paper's own example (kept to show why).
    Z : array_like, optional
        Explicit free parameter of ``[U M]`` (see :func:`puio.observer_gain_matrices`).
    algebraic_weight : float
        Weight of the algebraic equations in ``U`` for ``variant="general"``.
    margin : float
        Explicit margin that makes the strict LMIs ``< 0`` into ``<= -margin I``.
    solver : str
        Any cvxpy SDP solver installed; Clarabel by default.
    solver_options : dict, optional
        Keyword arguments for the solver (cvxpy's ``Problem.solve``).
    find_max_decay : bool, optional
        On infeasibility, bisect for the largest feasible decay rate (default: when the
        augmented state has at most 30 entries).
    objective : {"trace", "h2", "hinf"}
        What the LMIs minimise among the observers with the decay and disk.
        ``"trace"``: ``trace(P)`` (the paper's LMI (24); it does not weigh the gains or the noise).
        ``"h2"``: the H2 norm from measurement noise (covariance from ``noise``) to ``dhat`` (the
        variance of ``dhat`` under white noise); ``"hinf"``: its peak gain over frequency. The
        gains are free in directions the noise does not reach: add ``gain_bound`` to keep them small.
    noise : float, array_like of shape (p,) or (p, p), optional
        Measurement noise: a standard deviation (one value or one per output, as :func:`puio.simulate`
        takes it) or a covariance matrix. Weighs the outputs in ``"h2"``/``"hinf"`` (default: the same
        on every output) and sets the covariance of the guarantees' ``noise_gain``.
    verbose : bool
        Print the solver's log.

    Returns
    -------
    PIObserver
        With its guarantees recomputed from the returned matrices (decay, radius, gains, and the
        noise-to-``dhat`` H2 norm).

    Raises
    ------
    DesignError
        Naming the failed condition: impulse unobservable, augmented pair not detectable at a
        vertex, LMI infeasible at this decay (with the largest feasible one when found), disk
        incompatible with the decay, or guarantees not met after the solve.
    ArgumentError
        For a negative decay, a non-positive radius, or a bad system.

    Examples
    --------
    >>> import puio
    >>> obs = design_lpv_lmi(puio.examples.paper(), decay=0.3, radius=30.0)
    >>> obs.decay >= 0.3 and obs.radius <= 30.0
    True

    Noise-aware: the same decay with the least ``dhat`` noise and a bounded gain.

    >>> quiet = design_lpv_lmi(puio.examples.paper(), decay=0.05, radius=30.0, objective="h2",
    ...                        noise=1e-3, gain_bound=20.0)
    >>> loud = design_lpv_lmi(puio.examples.paper(), decay=0.05, radius=30.0, noise=1e-3)
    >>> bool(quiet.guarantees.noise_gain.max() < loud.guarantees.noise_gain.max())
    True
    >>> bool(quiet.guarantees.gain_norm.max() <= 20.0)
    True
    """
    t0 = time.perf_counter()
    poly = _as_polytope(system)
    variant = choice("variant", variant, ("general", "paper"))
    real("algebraic_weight", algebraic_weight)
    solver_options = check_solver(solver, solver_options)
    for flag, value in (("verbose", verbose), ("find_max_decay", find_max_decay)):
        if value is not None and not isinstance(value, (bool, np.bool_)):
            raise ArgumentError(f"`{flag}` must be True or False, got {value!r:.80}")
    sigma, r, kappa = _rates(decay, radius, gain_bound)
    positive("margin", margin)
    _check_rates(sigma, r)
    if objective not in OBJECTIVES:
        raise ArgumentError(f"`objective` must be one of {', '.join(map(repr, OBJECTIVES))}, got {objective!r}")
    cov = noise_covariance(1.0 if noise is None else noise, poly.n_outputs)
    U, M, Abar, Cbar = _augmented(poly, variant, Z, algebraic_weight, sigma)
    # the noise objectives are scale-free in the covariance: solve with it normalised (solver accuracy)
    kw: dict[str, Any] = dict(
        margin=margin,
        solver=solver,
        solver_options=solver_options,
        verbose=verbose,
        objective=objective,
        M=M,
        noise=cov / max(float(np.abs(cov).max()), 1e-300),
    )
    # Solve a hair inside the requested region so that the recomputed guarantees meet it exactly.
    s_in, r_in = sigma * (1 + 1e-4) + 1e-7, None if r is None else r * (1 - 1e-4)
    res = solve_observer_lmi(Abar, Cbar, decay=s_in, radius=r_in, gain_bound=kappa, **kw)
    if res.P is None:
        msg = f"LMI (24) with decay {sigma}" + ("" if objective == "trace" else f" (objective {objective!r})")
        if r is not None:
            msg += f" and disk radius {r}"
        if kappa is not None:
            msg += f" and gain bound {kappa}"
        msg += f" is infeasible (solver status: {res.status})"
        if r is not None or kappa is not None:
            alone = solve_observer_lmi(Abar, Cbar, decay=sigma, **{**kw, "objective": "trace"})
            if alone.P is not None:
                msg += f"; the decay LMI alone is feasible, so the disk/gain bound is too tight for decay {sigma}"
        if find_max_decay if find_max_decay is not None else Abar.shape[1] <= 30:
            best = _max_feasible_decay(Abar, Cbar, sigma, r, kappa, kw)
            msg += (
                f"; the largest feasible decay with these bounds is about {best:.4g}"
                if best is not None
                else "; not even decay 0 is feasible with these bounds"
            )
        raise DesignError(msg)
    req = dict(
        decay=sigma,
        radius=r,
        gain_bound=kappa,
        variant=variant,
        solver=solver,
        method="lmi",
        objective=objective,
        noise=None if noise is None else cov,
        Z=None if Z is None else np.asarray(Z, dtype=float),
        algebraic_weight=float(algebraic_weight),
        margin=float(margin),
    )
    obs = _observer_from_gains(poly, U, M, Abar, Cbar, res.Kbar, res.P, req, t0, cov)
    if objective != "trace" and res.bound is not None:
        bound = res.bound * float(np.sqrt(np.abs(cov).max()))
        obs = dataclasses.replace(obs, guarantees=dataclasses.replace(obs.guarantees, noise_bound=bound))
    g = obs.guarantees
    if kappa is not None and g.gain_norm.max() > kappa * (1 + 1e-6):
        raise DesignError(
            f"the solver returned {res.status}, but the recomputed gain norm {g.gain_norm.max():.6g} exceeds "
            f"gain_bound {kappa}; try a larger `margin` or another solver"
        )
    if g.decay < sigma or (r is not None and g.radius > r):
        raise DesignError(
            f"the solver returned {res.status}, but the recomputed guarantees fail: certified decay {g.decay:.6g} "
            f"(asked {sigma}), radius {g.radius:.6g} (asked {r}); try a larger `margin` or another solver"
        )
    return obs


def design_lpv_riccati(
    system: DescriptorSystem | PolytopicSystem,
    *,
    decay: float,
    radius: float | None = None,
    gain_bound: float | None = None,
    variant: str = "general",
    Z: ArrayLike | None = None,
    algebraic_weight: float = 1.0,
    noise: ArrayLike | None = None,
) -> PIObserver:
    """Designs a PI unknown-input observer with one gain from the observer Riccati equation
    (``method="riccati"``), certified afterwards at every vertex.

    The gain is that of the Riccati equation of the vertex mean shifted by ``s >= decay``
    (:func:`puio.observers.riccati.riccati_gain`); the shift is raised until the common certificate
    ``P = X^-1`` proves ``decay`` at every vertex (a larger shift buys robustness to the spread of
    the vertices with larger gains). It costs O(n^3) instead of an SDP, so it scales to hundreds of
    states, but it certifies only what that one P proves: when the vertices differ a lot the
    certificate can fall short of ``decay`` and a ``DesignError`` says by how much.

    Parameters
    ----------
    system : DescriptorSystem or PolytopicSystem
        The design model (shared ``E`` and ``C`` over the vertices).
    decay : float
        Decay rate ``sigma >= 0`` of the estimation error to certify (1/min).
    radius : float, optional
        Pole-disk radius: not imposed, only checked (a ``DesignError`` when the certified radius
        exceeds it).
    gain_bound : float, optional
        Bound on ``||Kbar||_2``: not imposed, only checked.
    variant : {"general", "paper"}
        How ``U``, ``M`` are chosen (see :func:`design_lpv_lmi`).
    Z : array_like, optional
        Explicit free parameter of ``[U M]`` (see :func:`puio.observer_gain_matrices`).
    algebraic_weight : float
        Weight of the algebraic equations in ``U`` for ``variant="general"``.
    noise : float, array_like of shape (p,) or (p, p), optional
        Measurement noise (as for :func:`design_lpv_lmi`): sets the covariance of the guarantees'
        ``noise_gain``.

    Returns
    -------
    PIObserver
        With its guarantees recomputed from the returned matrices.

    Raises
    ------
    DesignError
        The Riccati equation has no solution, or the best certificate falls short of ``decay``,
        ``radius`` or ``gain_bound`` (saying by how much).

    Examples
    --------
    >>> import puio
    >>> col = puio.Column(11, 6, 0.5, puio.ConstantVolatility(1.5))
    >>> poly = col.reduce().polytope(L=(2.68, 2.73), V=(3.17, 3.24), d=(1.0, 0.5))
    >>> obs = design_lpv_riccati(poly, decay=0.01)
    >>> bool(obs.decay >= 0.01 and obs.n_vertices == 4)
    True
    """
    t0 = time.perf_counter()
    poly = _as_polytope(system)
    variant = choice("variant", variant, ("general", "paper"))
    real("algebraic_weight", algebraic_weight)
    sigma, r, kappa = _rates(decay, radius, gain_bound)
    _check_rates(sigma, r)
    cov = noise_covariance(1.0 if noise is None else noise, poly.n_outputs)
    U, M, Abar, Cbar = _augmented(poly, variant, Z, algebraic_weight, sigma)
    J = Abar.shape[0]
    mean = Abar.mean(axis=0)
    req = dict(
        decay=sigma,
        radius=r,
        gain_bound=kappa,
        variant=variant,
        method="riccati",
        Z=None if Z is None else np.asarray(Z, dtype=float),
        algebraic_weight=float(algebraic_weight),
        noise=None if noise is None else cov,
    )
    best: PIObserver | None = None
    last_exc: Exception | None = None
    for shift in sorted({sigma, 2 * sigma + 1e-3, 0.01, 0.03, 0.1, 0.3, 1.0, 3.0}):
        if shift < sigma:
            continue
        try:
            K, X = riccati_gain(mean, Cbar, shift=shift)
            P = np.linalg.inv(X)
            obs = _observer_from_gains(
                poly, U, M, Abar, Cbar, np.repeat(K[None], J, axis=0), 0.5 * (P + P.T), req, t0, cov
            )
        except (np.linalg.LinAlgError, ValueError) as exc:
            last_exc = exc
            continue
        if best is None or obs.guarantees.decay > best.guarantees.decay:
            best = obs
        if obs.guarantees.decay >= sigma:
            break
    if best is None:
        raise DesignError(f"the observer Riccati equation (method='riccati') has no solution: {last_exc}")
    g = best.guarantees
    if g.decay < sigma:
        raise DesignError(
            f"method='riccati': the best common certificate P = X^-1 proves decay {g.decay:.4g} over the vertices, "
            f"less than the requested {sigma} (the vertices differ too much for one gain; try method='lmi' or a "
            "smaller decay)"
        )
    if r is not None and g.radius > r:
        raise DesignError(f"method='riccati': the certified pole radius is {g.radius:.4g} > radius {r}")
    if kappa is not None and g.gain_norm.max() > kappa:
        raise DesignError(f"method='riccati': the gain norm is {g.gain_norm.max():.4g} > gain_bound {kappa}")
    return best


def _observer_from_gains(poly, U, M, Abar, Cbar, Kbar, P, requested, t0, cov=None) -> PIObserver:
    n, C = poly.n_states, poly.C
    K, Phi = Kbar[:, :n, :], Kbar[:, n:, :]
    N = U @ poly.A - K @ C
    return PIObserver(
        U=U,
        M=M,
        N=N,
        G=U @ poly.B,
        L=K + N @ M,
        H=U @ poly.R,
        Phi=Phi,
        K=K,
        P=P,
        offset=np.array(poly.offset),
        E=poly.E,
        C=C,
        scheduler=poly.scheduler,
        guarantees=lyapunov_guarantees(
            Abar - Kbar @ Cbar, P, Kbar, noise_gains(Abar, Kbar, Cbar, M, np.eye(Cbar.shape[0]) if cov is None else cov)
        ),
        requested=requested,
        design_time=time.perf_counter() - t0,
        design_model=poly,
    )


def _max_feasible_decay(Abar, Cbar, sigma, r, kappa, kw, iters: int = 8) -> float | None:
    """The largest decay (bisection, ``iters`` steps) at which the LMIs are feasible with the same
    disk and gain bound; None when not even decay 0 is."""
    lo, hi = 0.0, sigma
    if solve_observer_lmi(Abar, Cbar, decay=0.0, radius=r, gain_bound=kappa, **kw).P is None:
        return None
    for _ in range(iters):
        mid = 0.5 * (lo + hi)
        if solve_observer_lmi(Abar, Cbar, decay=mid, radius=r, gain_bound=kappa, **kw).P is not None:
            lo = mid
        else:
            hi = mid
    return lo


#: The design of each ``method``.
METHODS: dict[str, Callable[..., PIObserver]] = {"lmi": design_lpv_lmi, "riccati": design_lpv_riccati}
