"""The proportional-integral unknown-input observer (PI-UIO) and its LMI design.

Observer (paper eq. (4), with the affine terms of linearised models):

    z'    = sum_i eps_i (N_i z + G_i u + L_i y + H_i dhat + U offset_i)
    xhat  = z + M y
    dhat' = sum_i eps_i Phi_i (y - C xhat)

with ``U E + M C = I``, ``G_i = U B_i``, ``H_i = U R_i``, ``N_i = U A_i - K_i C``,
``L_i = K_i + N_i M``. The error ``(e, delta) = (x - xhat, d - dhat)`` obeys, for constant ``d``,
``(e, delta)' = sum_i eps_i (Abar_i - Kbar_i Cbar) (e, delta)`` with
``Abar_i = [[U A_i, U R_i], [0, 0]]``, ``Cbar = [C, 0]``, ``Kbar_i = [K_i; Phi_i]``.

Choice of ``U``, ``M``: the general solution of ``U E + M C = I`` is
``[U M] = pinv([E; C]) + Z (I - [E; C] pinv([E; C]))``. The paper takes ``Z = 0``; then ``U``
ignores the algebraic equations (the zero rows of ``E``), ``U A_i`` has zero rows there and the
augmented pair is not detectable (the paper's own example fails). puio's default puts weight on
the algebraic equations: with ``W`` an orthonormal basis of the left null space of ``E`` (the
algebraic equations ``W^T (A x + B u + R d + offset) = 0``), ``U = pinv-part + w * W W^T`` (square ``E``),
which keeps ``U E + M C = I`` and makes the algebraic residuals act on the error.
"""

from __future__ import annotations

import functools
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.linalg as sla
from numpy.typing import ArrayLike, NDArray

from . import io
from ._deprecated import renamed_keyword, warn_renamed
from ._validate import as_array, positive
from .descriptor import DescriptorSystem, numerical_rank
from .errors import ArgumentError, DesignError
from .lmi import solve_observer_lmi
from .polytopic import MultilinearScheduler, PolytopicSystem, check_weights

__all__ = ["PIObserver", "design_observer", "observer_gain_matrices"]

Array = NDArray[np.float64]


@dataclass(frozen=True)
class Guarantees:
    """What the returned observer really achieves, recomputed from its matrices."""

    decay: float
    """Certified decay rate: the largest ``s`` with ``Lam_i^T P + P Lam_i + 2 s P <= 0`` at every
    vertex (so for every convex combination and any scheduling speed)."""
    radius: float
    """Certified radius: ``max_i ||P^(1/2) Lam_i P^(-1/2)||_2``; every eigenvalue of every convex
    combination lies in the disk of this radius."""
    spectral_abscissa: Array
    """Largest real part of the eigenvalues of each vertex error matrix."""
    max_modulus: Array
    """Largest eigenvalue modulus of each vertex error matrix."""
    gain_norm: Array
    """``||Kbar_i||_2`` per vertex."""


@dataclass(frozen=True)
class PIObserver:
    """A designed PI unknown-input observer; built by :func:`design_observer`.

    Attributes
    ----------
    U, M : ndarray
        ``U E + M C = I``.
    N, G, L, H, Phi, K : ndarray
        Per-vertex gain stacks (leading axis = vertex).
    P : ndarray
        The common Lyapunov certificate of the augmented error.
    offset : ndarray, shape (J, m)
        Affine terms of the plant model (enter the observer as ``U offset_i``). (``k`` is its
        deprecated name, as attribute and as constructor keyword.)
    E, C : ndarray
        Of the model the observer was designed on.
    scheduler : MultilinearScheduler or None
        Gives the weights from ``(u, y)`` (the design model's scheduler).
    guarantees : Guarantees
        Decay rate, disk radius and pole locations recomputed from the matrices.
    requested : dict
        The design arguments (decay, radius, gain bound, method, ...).
    design_time : float
        Wall time of the design (s).
    """

    U: Array
    M: Array
    N: Array
    G: Array
    L: Array
    H: Array
    Phi: Array
    K: Array
    P: Array
    offset: Array
    E: Array
    C: Array
    scheduler: MultilinearScheduler | None
    guarantees: Guarantees
    requested: dict = field(default_factory=dict)
    design_time: float = 0.0

    @property
    def k(self) -> Array:
        """Deprecated name of :attr:`offset`."""
        warn_renamed("PIObserver.k", "PIObserver.offset")
        return self.offset

    @property
    def n_vertices(self) -> int:
        return self.N.shape[0]

    @property
    def n_states(self) -> int:
        return self.N.shape[1]

    @property
    def n_unknown_inputs(self) -> int:
        return self.H.shape[2]

    @property
    def n_inputs(self) -> int:
        return self.G.shape[2]

    @property
    def n_outputs(self) -> int:
        return self.C.shape[0]

    @property
    def decay(self) -> float:
        """Certified decay rate (recomputed)."""
        return self.guarantees.decay

    @property
    def radius(self) -> float:
        """Certified pole-disk radius (recomputed)."""
        return self.guarantees.radius

    def save(self, path: str) -> None:
        """Saves the observer to ``path`` (``.npz``, atomic); load it with :func:`puio.load_observer`.

        Parameters
        ----------
        path : str
            File to write (must end in ``.npz``).
        """
        io.save(self, path)

    def error_matrices(self) -> Array:
        """Vertex error matrices ``[[N_i, H_i], [-Phi_i C, 0]]``, shape (J, n + l, n + l)."""
        J, n, l_ = self.n_vertices, self.n_states, self.n_unknown_inputs
        out = np.zeros((J, n + l_, n + l_))
        out[:, :n, :n] = self.N
        out[:, :n, n:] = self.H
        out[:, n:, :n] = -self.Phi @ self.C
        return out

    def error_matrix(self, weights: ArrayLike) -> Array:
        """The error matrix at a convex combination of the vertices.

        Parameters
        ----------
        weights : array_like, shape (J,)
            Convex weights of the vertices (each >= 0, summing to 1).
        """
        w = check_weights(weights, self.n_vertices)
        return np.tensordot(w, self.error_matrices(), 1)

    def __repr__(self) -> str:
        g = self.guarantees
        return (
            f"PIObserver(n_states={self.n_states}, n_inputs={self.n_inputs}, "
            f"n_unknown_inputs={self.n_unknown_inputs}, n_outputs={self.n_outputs}, n_vertices={self.n_vertices}, "
            f"decay={g.decay:.4g}, radius={g.radius:.4g})"
        )


_dataclass_init = PIObserver.__init__


@functools.wraps(_dataclass_init)
def _init_accepting_k(self: PIObserver, *args: Any, k: Array | None = None, **kwargs: Any) -> None:
    """The dataclass constructor, also accepting the deprecated keyword ``k`` for ``offset``."""
    if k is not None and len(args) > 9:  # offset is the 10th positional argument
        args = (*args[:9], renamed_keyword("PIObserver", "k", "offset", k, args[9]), *args[10:])
    elif k is not None:
        kwargs["offset"] = renamed_keyword("PIObserver", "k", "offset", k, kwargs.get("offset"))
    _dataclass_init(self, *args, **kwargs)


PIObserver.__init__ = _init_accepting_k  # type: ignore[method-assign]  # type checkers see no `k`


def _as_polytope(system: DescriptorSystem | PolytopicSystem) -> PolytopicSystem:
    if isinstance(system, PolytopicSystem):
        return system
    if isinstance(system, DescriptorSystem):
        return PolytopicSystem.from_vertices([system])
    raise ArgumentError(
        f"`system` must be a puio.DescriptorSystem or puio.PolytopicSystem, got {type(system).__name__}"
    )


def observer_gain_matrices(
    E: Array,
    C: Array,
    *,
    variant: str = "general",
    Z: ArrayLike | None = None,
    algebraic_weight: float = 1.0,
    A: Array | None = None,
) -> tuple[Array, Array]:
    """``(U, M)`` solving ``U E + M C = I``.

    Parameters
    ----------
    E, C : ndarray
        Descriptor and output matrices of the design model, shapes (m, n) and (p, n).
    variant : {"general", "paper"}
        ``"paper"``: ``[U M] = pinv([E; C])`` (the paper's eq. (6)); ``"general"``: that plus the
        algebraic equations with weight ``algebraic_weight`` (see the module docstring).
    algebraic_weight : float
        Weight of the algebraic equations for ``variant="general"``.
    Z : array_like, shape (n, m + p), optional
        An explicit free parameter ``Z`` of ``[U M] = pinv(T) + Z (I - T pinv(T))``; overrides
        ``variant``.
    A : ndarray, shape (m, n), optional
        A state matrix (e.g. the vertex mean); needed by ``"general"`` only for non-square ``E``,
        where the algebraic residuals ``W^T A e`` enter as ``-(W^T A)^T W^T`` (a descent direction).

    Examples
    --------
    >>> import puio
    >>> sys = puio.examples.paper()
    >>> U, M = observer_gain_matrices(sys.E, sys.C)
    >>> bool(np.allclose(U @ sys.E + M @ sys.C, np.eye(5)))
    True
    """
    m, n = E.shape
    T = np.vstack([E, C])
    r, _ = numerical_rank(T)
    if r < n:
        raise DesignError(
            f"impulse unobservable: rank [E; C] = {r} < n = {n}, so U E + M C = I has no solution; measure every "
            "algebraic state, make the unmeasured ones dynamic (for a column: Column.reduce(dynamic_trays=...)), or, "
            "for a column with a few sensors, use the nonlinear observer, which eliminates the unmeasured trays: "
            "puio.design_observer(column.reduce(measured=[...]), region=puio.Region(...))"
        )
    Tp: NDArray[Any] = np.linalg.pinv(T)
    Pi = np.eye(T.shape[0]) - T @ Tp
    if Z is not None:
        Zm = as_array("Z", Z, shape=(n, T.shape[0]))
        UM = Tp + Zm @ Pi
    elif variant == "paper":
        UM = Tp
    elif variant == "general":
        w = float(algebraic_weight)
        null_E = sla.null_space(E.T)  # columns w with w^T E = 0: the algebraic equations
        if null_E.shape[1] == 0:
            UM = Tp
        else:
            if m == n:
                Y = null_E
            elif A is not None:
                Y = -(null_E.T @ A).T
            else:
                raise ArgumentError("`A` is needed for variant='general' with a non-square E")
            Zm = np.zeros((n, T.shape[0]))
            Zm[:, :m] = w * Y @ null_E.T
            UM = Tp + Zm @ Pi
    else:
        raise ArgumentError(f"`variant` must be 'general' or 'paper', got {variant!r}")
    return UM[:, :m], UM[:, m:]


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


def _guarantees(Lam: Array, P: Array, Kbar: Array) -> Guarantees:
    Lc = np.linalg.cholesky(P)  # P = Lc Lc^T
    decays, radii = [], []
    for A in Lam:
        X = sla.solve_triangular(Lc, (A.T @ P + P @ A), lower=True)
        X = sla.solve_triangular(Lc, X.T, lower=True)
        decays.append(-np.max(np.linalg.eigvalsh(0.5 * (X + X.T))) / 2)
        Y = Lc.T @ A @ np.linalg.inv(Lc.T)
        radii.append(np.linalg.norm(Y, 2))
    eig = [np.linalg.eigvals(A) for A in Lam]
    return Guarantees(
        decay=float(min(decays)),
        radius=float(max(radii)),
        spectral_abscissa=np.array([e.real.max() for e in eig]),
        max_modulus=np.array([np.abs(e).max() for e in eig]),
        gain_norm=np.array([np.linalg.norm(k, 2) for k in Kbar]),
    )


def design_observer(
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
    method: str = "lmi",
    verbose: bool = False,
) -> PIObserver:
    """Designs a PI unknown-input observer by LMIs, with a guaranteed decay rate and pole disk.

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
        Bound on ``||Kbar_i||_2``.
    variant : {"general", "paper"}
        How ``U``, ``M`` are chosen; ``"paper"`` is the paper's literal ``pinv([E; C])``, which is
        not detectable on the paper's own example (kept to show why).
    Z : array_like, optional
        Explicit free parameter of ``[U M]`` (see :func:`observer_gain_matrices`).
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
    method : {"lmi", "riccati"}
        ``"lmi"``: the LMIs of :mod:`puio.lmi` (per-vertex gains, one common P; the default).
        ``"riccati"``: one gain for all vertices from the observer Riccati equation of the vertex
        mean shifted by ``decay`` (``scipy.linalg.solve_continuous_are``), certified afterwards with
        ``P = X^-1`` at every vertex. It costs O(n^3) instead of an SDP, so it scales to hundreds of
        states, but it certifies only what that one P proves: when the vertices differ a lot the
        certificate can fall short of ``decay`` and a ``DesignError`` says by how much. The disk
        ``radius`` is not imposed, only checked.
    verbose : bool
        Print the solver's log.

    Returns
    -------
    PIObserver
        With its guarantees recomputed from the returned matrices.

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
    >>> obs = puio.design_observer(puio.examples.paper(), decay=0.3, radius=30.0)
    >>> obs.decay >= 0.3 and obs.radius <= 30.0
    True
    """
    t0 = time.perf_counter()
    poly = _as_polytope(system)
    sigma = positive("decay", decay, allow_zero=True)
    r = None if radius is None else positive("radius", radius)
    kappa = None if gain_bound is None else positive("gain_bound", gain_bound)
    positive("margin", margin)
    if r is not None and r > 1e12:
        raise ArgumentError(f"`radius` ({r:g}) above 1e12 bounds nothing and overflows the LMI; omit it for no disk")
    if sigma > 1e12:
        raise ArgumentError(f"`decay` ({sigma:g}) above 1e12 per minute is not a decay rate an observer can have")
    if r is not None and r <= sigma:
        raise ArgumentError(f"`radius` ({r}) must exceed `decay` ({sigma}): the disk must reach left of -decay")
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
    if method == "riccati":
        return _design_riccati(poly, U, M, Abar, Cbar, sigma, r, kappa, variant, t0)
    if method != "lmi":
        raise ArgumentError(f"`method` must be 'lmi' or 'riccati', got {method!r}")
    kw: dict[str, Any] = dict(margin=margin, solver=solver, solver_options=solver_options, verbose=verbose)
    # Solve a hair inside the requested region so that the recomputed guarantees meet it exactly.
    s_in, r_in = sigma * (1 + 1e-4) + 1e-7, None if r is None else r * (1 - 1e-4)
    res = solve_observer_lmi(Abar, Cbar, decay=s_in, radius=r_in, gain_bound=kappa, **kw)
    if res.P is None:
        msg = f"LMI (24) with decay {sigma}"
        if r is not None:
            msg += f" and disk radius {r}"
        if kappa is not None:
            msg += f" and gain bound {kappa}"
        msg += f" is infeasible (solver status: {res.status})"
        if r is not None or kappa is not None:
            alone = solve_observer_lmi(Abar, Cbar, decay=sigma, **kw)
            if alone.P is not None:
                msg += f"; the decay LMI alone is feasible, so the disk/gain bound is too tight for decay {sigma}"
        if find_max_decay if find_max_decay is not None else na <= 30:
            best = _max_feasible_decay(Abar, Cbar, sigma, r, kappa, kw)
            msg += (
                f"; the largest feasible decay with these bounds is about {best:.4g}"
                if best is not None
                else "; not even decay 0 is feasible with these bounds"
            )
        raise DesignError(msg)
    req = dict(decay=sigma, radius=r, gain_bound=kappa, variant=variant, solver=solver, method="lmi")
    obs = _observer_from_gains(poly, U, M, Abar, Cbar, res.Kbar, res.P, req, t0)
    g = obs.guarantees
    if g.decay < sigma or (r is not None and g.radius > r):
        raise DesignError(
            f"the solver returned {res.status}, but the recomputed guarantees fail: certified decay {g.decay:.6g} "
            f"(asked {sigma}), radius {g.radius:.6g} (asked {r}); try a larger `margin` or another solver"
        )
    return obs


def _observer_from_gains(poly, U, M, Abar, Cbar, Kbar, P, requested, t0) -> PIObserver:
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
        guarantees=_guarantees(Abar - Kbar @ Cbar, P, Kbar),
        requested=requested,
        design_time=time.perf_counter() - t0,
    )


def _design_riccati(poly, U, M, Abar, Cbar, sigma, r, kappa, variant, t0) -> PIObserver:
    """One gain from the Riccati equation of the vertex mean shifted by ``s >= sigma``; the shift is
    raised until the common certificate ``P = X^-1`` proves ``sigma`` at every vertex (a larger
    shift buys robustness to the spread of the vertices with larger gains)."""
    J, na, _ = Abar.shape
    p = Cbar.shape[0]
    mean = Abar.mean(axis=0)
    req = dict(decay=sigma, radius=r, gain_bound=kappa, variant=variant, method="riccati")
    best: PIObserver | None = None
    last_exc: Exception | None = None
    for shift in sorted({sigma, 2 * sigma + 1e-3, 0.01, 0.03, 0.1, 0.3, 1.0, 3.0}):
        if shift < sigma:
            continue
        try:
            X = sla.solve_continuous_are((mean + shift * np.eye(na)).T, Cbar.T, np.eye(na), np.eye(p))
            X = 0.5 * (X + X.T)
            P = np.linalg.inv(X)
            obs = _observer_from_gains(
                poly, U, M, Abar, Cbar, np.repeat((X @ Cbar.T)[None], J, axis=0), 0.5 * (P + P.T), req, t0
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


def _max_feasible_decay(Abar, Cbar, sigma, r, kappa, kw, iters: int = 8) -> float | None:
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


_GAINS = ("U", "M", "N", "G", "L", "H", "Phi", "K", "P", "offset", "E", "C")


def _to_arrays(obs: PIObserver) -> dict[str, np.ndarray]:
    g = obs.guarantees
    return {
        **{name: getattr(obs, name) for name in _GAINS},
        "g_decay": np.array(g.decay),
        "g_radius": np.array(g.radius),
        "g_spectral_abscissa": g.spectral_abscissa,
        "g_max_modulus": g.max_modulus,
        "g_gain_norm": g.gain_norm,
        "requested": io.encode_json(obs.requested),
        "design_time": np.array(obs.design_time),
        **(obs.scheduler._to_arrays("sched_") if obs.scheduler is not None else {}),
    }


def _from_arrays(data: Mapping[str, np.ndarray]) -> PIObserver:
    g = Guarantees(
        decay=float(data["g_decay"]),
        radius=float(data["g_radius"]),
        spectral_abscissa=data["g_spectral_abscissa"],
        max_modulus=data["g_max_modulus"],
        gain_norm=data["g_gain_norm"],
    )
    return PIObserver(
        **{name: data[name] for name in _GAINS},
        scheduler=MultilinearScheduler._from_arrays(data, "sched_"),
        guarantees=g,
        requested=io.decode_json(data["requested"]),
        design_time=float(data["design_time"]),
    )


io.register("PIObserver", PIObserver, _to_arrays, _from_arrays)
