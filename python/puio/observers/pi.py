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

import dataclasses
import functools
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.linalg as sla
from numpy.typing import ArrayLike, NDArray

from .. import io
from .._util.deprecated import renamed_keyword, warn_renamed
from .._util.validate import as_array, choice, positive, real
from ..errors import ArgumentError, DesignError, DimensionError
from ..systems.descriptor import DescriptorSystem, numerical_rank
from ..systems.polytopic import MultilinearScheduler, PolytopicSystem, check_weights
from .lmi import OBJECTIVES, check_solver, noise_covariance, noise_gains, solve_observer_lmi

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
    noise_gain: Array | None = None
    """Per vertex, the H2 norm from measurement noise to ``dhat`` (recomputed from the matrices by a
    Lyapunov equation, see :meth:`PIObserver.noise_gain`), for the design's ``noise`` covariance
    (unit white noise on every output when none was given). With per-sample measurement noise of
    standard deviation ``s`` at step ``dt``, the stationary standard deviation of ``dhat`` is about
    ``noise_gain * s * sqrt(dt)`` (for the unit-noise gain)."""
    noise_bound: float | None = None
    """``objective="h2"``/``"hinf"``: the bound the LMIs proved on that norm at every vertex (and every
    frozen convex combination), for the design's noise; at least ``noise_gain.max()`` for ``"h2"``."""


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

    def __post_init__(self) -> None:
        _check_observer(self)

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

    def start(self, u0: ArrayLike, y0: ArrayLike) -> tuple[Array, Array]:
        """The default start ``(xhat0, dhat0)`` of :func:`puio.simulate` and :func:`puio.estimate`:
        the observer's own equilibrium consistent with the first measurement, like
        :meth:`puio.NonlinearObserver.start`.

        At the weights of ``(u0, y0)`` it solves, in least squares,
        ``U (A x + B u0 + R d + offset) = 0`` and ``C x = y0`` for ``(x, d)`` (``U A = N + K C``,
        ``U B = G``, ``U R = H``): started there, ``z`` and ``dhat`` do not move while ``u`` and ``y``
        stay, so there is no start-up swing from a wrong guess (the error that is left is the
        plant's distance from that equilibrium). Give ``z0`` or ``xhat0`` (and ``dhat0``) to
        override it.

        Parameters
        ----------
        u0 : array_like, shape (k,)
            The first known input.
        y0 : array_like, shape (p,)
            The first measurement.

        Returns
        -------
        (ndarray, ndarray)
            ``xhat0`` (n,) and ``dhat0`` (l,).

        Examples
        --------
        >>> import puio
        >>> sys = puio.examples.paper()
        >>> obs = puio.design_observer(sys, decay=0.3, radius=30.0)
        >>> xhat0, dhat0 = obs.start([0.0, 0.0], [0.0, 0.0])
        >>> bool(np.allclose(xhat0, 0.0) and np.allclose(dhat0, 0.0))
        True
        """
        ua = as_array("u0", u0, shape=(self.n_inputs,))
        ya = as_array("y0", y0, shape=(self.n_outputs,))
        if self.scheduler is not None:
            w = self.scheduler.weights(u=ua, y=ya)
        else:
            w = np.full(self.n_vertices, 1.0 / self.n_vertices)
        n, l_, p = self.n_states, self.n_unknown_inputs, self.n_outputs
        UA = np.tensordot(w, self.N + self.K @ self.C, 1)
        H = np.tensordot(w, self.H, 1)
        rhs0 = np.tensordot(w, self.G, 1) @ ua + self.U @ (w @ self.offset)
        lhs = np.block([[UA, H], [self.C, np.zeros((p, l_))]])
        sol, *_ = np.linalg.lstsq(lhs, np.r_[-rhs0, ya], rcond=None)
        if not np.all(np.isfinite(sol)):
            raise DesignError("the observer's equilibrium at the first measurement is not finite; pass xhat0")
        return sol[:n], sol[n:]

    def noise_gain(self, noise: ArrayLike = 1.0, *, norm: str = "h2") -> Array:
        """Per vertex, the gain from measurement noise to the unknown-input estimate ``dhat``,
        recomputed from the observer's matrices.

        The noise ``v`` of ``y = C x + v`` enters the error through ``L`` and ``M`` (see
        :mod:`puio.observers.lmi`); the H2 norm is ``sqrt(trace(Cz X Cz^T))`` with ``X`` the Gramian of the
        vertex error dynamics (a Lyapunov equation), the Hinf norm the peak over frequency.

        Parameters
        ----------
        noise : float, array_like of shape (p,) or (p, p)
            Noise standard deviation (one value, or one per output) or covariance matrix.
        norm : {"h2", "hinf"}
            Which norm.

        Returns
        -------
        ndarray, shape (J,)
            One value per vertex; for per-sample noise of standard deviation ``s`` at step
            ``dt``, ``dhat`` has a stationary standard deviation of about ``h2 * sqrt(dt)`` with
            ``noise=s``.

        Examples
        --------
        >>> import puio
        >>> obs = puio.design_observer(puio.examples.paper(), decay=0.05, radius=30.0)
        >>> bool(np.all(obs.noise_gain(1e-3) > 0))
        True
        """
        if norm not in ("h2", "hinf"):
            raise ArgumentError(f"`norm` must be 'h2' or 'hinf', got {norm!r}")
        cov = noise_covariance(noise, self.n_outputs)
        return noise_gains(*self._augmented(), self.M, cov, norm=norm)

    def _augmented(self) -> tuple[Array, Array, Array]:
        """``(Abar, Kbar, Cbar)`` of the vertices, rebuilt from the gains (``U A_i = N_i + K_i C``)."""
        J, n, l_ = self.n_vertices, self.n_states, self.n_unknown_inputs
        Abar = np.zeros((J, n + l_, n + l_))
        Abar[:, :n, :n] = self.N + self.K @ self.C
        Abar[:, :n, n:] = self.H
        Kbar = np.concatenate([self.K, self.Phi], axis=1)
        return Abar, Kbar, np.hstack([self.C, np.zeros((self.n_outputs, l_))])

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
    E = as_array("E", E, ndim=2)
    C = as_array("C", C, ndim=2)
    m, n = E.shape
    if C.shape[1] != n:
        raise DimensionError(f"`C` must have {n} columns (as many as `E`), got shape {C.shape}")
    variant = choice("variant", variant, ("general", "paper"))
    w = real("algebraic_weight", algebraic_weight)
    if A is not None:
        A = as_array("A", A, shape=(m, n))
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


def _guarantees(Lam: Array, P: Array, Kbar: Array, noise_gain: Array | None = None) -> Guarantees:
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
        noise_gain=noise_gain,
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
    objective: str = "trace",
    noise: ArrayLike | None = None,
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
        Bound on ``||Kbar_i||_2`` itself (``Kbar_i = P^-1 W_i``, bounded through a Schur complement
        with a free scale, see :mod:`puio.observers.lmi`; not the conservative ``||W_i|| <= kappa, P >= I``).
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
        ``"lmi"``: the LMIs of :mod:`puio.observers.lmi` (per-vertex gains, one common P; the default).
        ``"riccati"``: one gain for all vertices from the observer Riccati equation of the vertex
        mean shifted by ``decay`` (``scipy.linalg.solve_continuous_are``), certified afterwards with
        ``P = X^-1`` at every vertex. It costs O(n^3) instead of an SDP, so it scales to hundreds of
        states, but it certifies only what that one P proves: when the vertices differ a lot the
        certificate can fall short of ``decay`` and a ``DesignError`` says by how much. The disk
        ``radius`` is not imposed, only checked.
    objective : {"trace", "h2", "hinf"}
        ``method="lmi"``: what the LMIs minimise among the observers with the decay and disk.
        ``"trace"``: ``trace(P)`` (the paper's LMI (24); it does not weigh the gains or the noise).
        ``"h2"``: the H2 norm from measurement noise (covariance from ``noise``) to ``dhat`` (the
        variance of ``dhat`` under white noise); ``"hinf"``: its peak gain over frequency. The
        gains are free in directions the noise does not reach: add ``gain_bound`` to keep them small.
    noise : float, array_like of shape (p,) or (p, p), optional
        Measurement noise: a standard deviation (one value or one per output, as :func:`puio.simulate`
        takes it) or a covariance matrix. Weighs the outputs in ``"h2"``/``"hinf"`` (default: the same
        on every output) and sets the covariance of :attr:`Guarantees.noise_gain`.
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
    >>> obs = puio.design_observer(puio.examples.paper(), decay=0.3, radius=30.0)
    >>> obs.decay >= 0.3 and obs.radius <= 30.0
    True

    Noise-aware: the same decay with the least ``dhat`` noise and a bounded gain.

    >>> quiet = puio.design_observer(puio.examples.paper(), decay=0.05, radius=30.0, objective="h2",
    ...                              noise=1e-3, gain_bound=20.0)
    >>> loud = puio.design_observer(puio.examples.paper(), decay=0.05, radius=30.0, noise=1e-3)
    >>> bool(quiet.guarantees.noise_gain.max() < loud.guarantees.noise_gain.max())
    True
    >>> bool(quiet.guarantees.gain_norm.max() <= 20.0)
    True
    """
    t0 = time.perf_counter()
    poly = _as_polytope(system)
    method = choice("method", method, ("lmi", "riccati"))
    variant = choice("variant", variant, ("general", "paper"))
    real("algebraic_weight", algebraic_weight)
    solver_options = check_solver(solver, solver_options) if method == "lmi" else solver_options
    for flag, value in (("verbose", verbose), ("find_max_decay", find_max_decay)):
        if value is not None and not isinstance(value, (bool, np.bool_)):
            raise ArgumentError(f"`{flag}` must be True or False, got {value!r:.80}")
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
    if objective not in OBJECTIVES:
        raise ArgumentError(f"`objective` must be one of {', '.join(map(repr, OBJECTIVES))}, got {objective!r}")
    if objective != "trace" and method != "lmi":
        raise ArgumentError(f"`objective={objective!r}` is an LMI objective: use method='lmi'")
    cov = noise_covariance(1.0 if noise is None else noise, poly.n_outputs)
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
        return _design_riccati(poly, U, M, Abar, Cbar, sigma, r, kappa, variant, t0, cov)
    if method != "lmi":
        raise ArgumentError(f"`method` must be 'lmi' or 'riccati', got {method!r}")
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
        if find_max_decay if find_max_decay is not None else na <= 30:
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
        guarantees=_guarantees(
            Abar - Kbar @ Cbar, P, Kbar, noise_gains(Abar, Kbar, Cbar, M, np.eye(Cbar.shape[0]) if cov is None else cov)
        ),
        requested=requested,
        design_time=time.perf_counter() - t0,
    )


def _design_riccati(poly, U, M, Abar, Cbar, sigma, r, kappa, variant, t0, cov=None) -> PIObserver:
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
                poly, U, M, Abar, Cbar, np.repeat((X @ Cbar.T)[None], J, axis=0), 0.5 * (P + P.T), req, t0, cov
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


def _check_observer(obs: PIObserver) -> None:
    """The constructor's checks: every matrix a finite float array of a shape consistent with the
    others, ``U E + M C = I``, ``P`` symmetric positive definite (converted to float64 in place)."""
    for name in _GAINS:
        object.__setattr__(obs, name, as_array(name, getattr(obs, name), allow_empty=True))
    N, E, C = obs.N, obs.E, obs.C
    if N.ndim != 3 or N.shape[1] != N.shape[2] or N.shape[0] < 1 or N.shape[1] < 1:
        raise DimensionError(f"`N` must have shape (J, n, n) with J, n >= 1, got {N.shape}")
    J, n = N.shape[:2]
    if E.ndim != 2 or E.shape[1] != n:
        raise DimensionError(f"`E` must have shape (m, {n}), got {E.shape}")
    if C.ndim != 2 or C.shape[1] != n or C.shape[0] < 1:
        raise DimensionError(f"`C` must have shape (p, {n}) with p >= 1, got {C.shape}")
    m, p = E.shape[0], C.shape[0]
    H = obs.H
    if H.ndim != 3 or H.shape[:2] != (J, n):
        raise DimensionError(f"`H` must have shape ({J}, {n}, l), got {H.shape}")
    l_ = H.shape[2]
    G = obs.G
    if G.ndim != 3 or G.shape[:2] != (J, n):
        raise DimensionError(f"`G` must have shape ({J}, {n}, k), got {G.shape}")
    want = {
        "U": (n, m),
        "M": (n, p),
        "L": (J, n, p),
        "K": (J, n, p),
        "Phi": (J, l_, p),
        "P": (n + l_, n + l_),
        "offset": (J, m),
    }
    for name, shape in want.items():
        if getattr(obs, name).shape != shape:
            raise DimensionError(f"`{name}` must have shape {shape}, got {getattr(obs, name).shape}")
    scale = 1.0 + max(float(np.abs(obs.U).max(initial=0)) * float(np.abs(E).max(initial=0)), 1.0)
    if not np.allclose(obs.U @ E + obs.M @ C, np.eye(n), atol=1e-8 * scale):
        raise ArgumentError("`U`, `M` must satisfy U E + M C = I")
    P = obs.P
    if not np.allclose(P, P.T, rtol=1e-10, atol=1e-12 * max(1.0, float(np.abs(P).max()))):
        raise ArgumentError("`P` must be symmetric")
    try:
        np.linalg.cholesky(0.5 * (P + P.T))
    except np.linalg.LinAlgError:
        raise ArgumentError("`P` must be positive definite (it is the Lyapunov certificate)") from None
    if obs.scheduler is not None and not isinstance(obs.scheduler, MultilinearScheduler):
        raise ArgumentError(f"`scheduler` must be a MultilinearScheduler or None, got {type(obs.scheduler).__name__}")
    if obs.scheduler is not None and obs.scheduler.n_vertices != J:
        raise DimensionError(f"`scheduler` has {obs.scheduler.n_vertices} vertices, the gains {J}")
    if not isinstance(obs.guarantees, Guarantees):
        raise ArgumentError(f"`guarantees` must be a Guarantees, got {type(obs.guarantees).__name__}")
    if not isinstance(obs.requested, dict):
        raise ArgumentError(f"`requested` must be a dict, got {type(obs.requested).__name__}")
    object.__setattr__(obs, "design_time", positive("design_time", obs.design_time, allow_zero=True))


def _recomputed(obs: PIObserver) -> Guarantees:
    """The guarantees of ``obs`` computed from its matrices (error matrices, P, gains)."""
    Kbar = np.concatenate([obs.K, obs.Phi], axis=1)
    return _guarantees(obs.error_matrices(), 0.5 * (obs.P + obs.P.T), Kbar)


def _to_arrays(obs: PIObserver) -> dict[str, np.ndarray]:
    g = obs.guarantees
    return {
        **{name: getattr(obs, name) for name in _GAINS},
        "g_decay": np.array(g.decay),
        "g_radius": np.array(g.radius),
        "g_spectral_abscissa": g.spectral_abscissa,
        "g_max_modulus": g.max_modulus,
        "g_gain_norm": g.gain_norm,
        **({} if g.noise_gain is None else {"g_noise_gain": g.noise_gain}),
        **({} if g.noise_bound is None else {"g_noise_bound": np.array(g.noise_bound)}),
        "requested": io.encode_json(obs.requested),
        "design_time": np.array(obs.design_time),
        **(obs.scheduler._to_arrays("sched_") if obs.scheduler is not None else {}),
    }


def _from_arrays(data: io.Stored) -> PIObserver:
    provisional = Guarantees(0.0, 0.0, np.zeros(0), np.zeros(0), np.zeros(0))
    requested = data.json("requested")
    obs = PIObserver(
        **{name: data.real(name, allow_empty=True) for name in _GAINS},
        scheduler=MultilinearScheduler._from_arrays(data, "sched_"),
        guarantees=provisional,
        requested=requested if isinstance(requested, dict) else {},
        design_time=data.number("design_time"),
    )
    if not isinstance(requested, dict):
        raise ArgumentError(f"the array 'requested' must hold a JSON object, got {type(requested).__name__}")
    # The guarantees are recomputed from the matrices, never taken from the file; stored ones that
    # differ mean the file was altered (or damaged) after it was written.
    g = _recomputed(obs)
    stored = {"decay": data.number("g_decay"), "radius": data.number("g_radius")}
    tol = 1e-6 * max(1.0, g.radius)
    for name, value in stored.items():
        true = getattr(g, name)
        if abs(value - true) > tol:
            raise ArgumentError(
                f"the stored guarantee {name} = {value:.6g} is not what the stored matrices give ({true:.6g}): "
                "the file was altered or damaged after it was written"
            )
    if "g_noise_gain" in data:  # a design that reported its noise gain: recomputed as well
        cov = requested.get("noise")
        noise = 1.0 if cov is None else data_matrix("requested noise", cov, (obs.n_outputs, obs.n_outputs))
        gain = obs.noise_gain(noise)
        g = dataclasses.replace(g, noise_gain=gain)
        if "g_noise_bound" in data:
            bound = data.number("g_noise_bound")
            if not bound >= float(gain.max()) * (1 - 1e-6):
                raise ArgumentError(
                    f"the stored noise bound {bound:.6g} is below the noise gain the stored matrices give "
                    f"({float(gain.max()):.6g}): the file was altered or damaged after it was written"
                )
            g = dataclasses.replace(g, noise_bound=bound)
    object.__setattr__(obs, "guarantees", g)
    return obs


def data_matrix(name: str, value: Any, shape: tuple[int, int]) -> Array:
    """A stored matrix of a given shape (a puio error otherwise)."""
    a = as_array(name, value)
    if a.shape != shape:
        raise ArgumentError(f"the {name} must have shape {shape}, got {a.shape}")
    return a


io.register("PIObserver", PIObserver, _to_arrays, _from_arrays)
