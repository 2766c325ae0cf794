"""The proportional-integral unknown-input observer (PI-UIO) of a polytopic LPV model
(:class:`PIObserver`) and its file format; its design is in :mod:`puio.observers.pi_design`.

Observer (paper eq. (4), with the affine terms of linearised models):

    z'    = sum_i eps_i (N_i z + G_i u + L_i y + H_i dhat + U offset_i)
    xhat  = z + M y
    dhat' = sum_i eps_i Phi_i (y - C xhat)

with ``U E + M C = I``, ``G_i = U B_i``, ``H_i = U R_i``, ``N_i = U A_i - K_i C``,
``L_i = K_i + N_i M``. The error ``(e, delta) = (x - xhat, d - dhat)`` obeys, for constant ``d``,
``(e, delta)' = sum_i eps_i (Abar_i - Kbar_i Cbar) (e, delta)`` with
``Abar_i = [[U A_i, U R_i], [0, 0]]``, ``Cbar = [C, 0]``, ``Kbar_i = [K_i; Phi_i]``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .. import _core, io
from .._util.validate import as_array, positive
from ..errors import ArgumentError, DesignError, DimensionError
from ..systems.polytopic import MultilinearScheduler, PolytopicSystem, check_weights, compiled_scheduler
from .guarantees import Guarantees
from .lmi import noise_covariance, noise_gains

__all__ = ["PIObserver", "Guarantees"]

Array = NDArray[np.float64]


@dataclass(frozen=True)
class PIObserver(io.Saveable):
    """A designed PI unknown-input observer; built by :func:`puio.design_observer`.

    Attributes
    ----------
    U, M : ndarray
        ``U E + M C = I``.
    N, G, L, H, Phi, K : ndarray
        Per-vertex gain stacks (leading axis = vertex).
    P : ndarray
        The common Lyapunov certificate of the augmented error.
    offset : ndarray, shape (J, m)
        Affine terms of the plant model (enter the observer as ``U offset_i``).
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
    design_model : PolytopicSystem or None
        The model the observer was designed on (stored in its file: loading derives ``G``, ``H``,
        ``N``, ``L`` and checks ``offset``, ``E``, ``C`` against it; None for older files).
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
    design_model: PolytopicSystem | None = field(default=None, repr=False, compare=False)
    """The polytopic model the observer was designed on (stored in its file, so that loading derives
    ``G``, ``H``, ``N``, ``L``, ``offset``, ``E`` and ``C`` from it; None for files of earlier versions)."""

    def __post_init__(self) -> None:
        _check_observer(self)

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
    def formulation(self) -> str:
        """How the states follow from the sensors: always ``"descriptor"`` (every state an observer
        state, ``xhat = z + M y`` with ``U E + M C = I``), as the kind of a
        :class:`puio.NonlinearObserver` is named in its ``formulation``."""
        return "descriptor"

    @property
    def decay(self) -> float:
        """Certified decay rate (recomputed)."""
        return self.guarantees.decay

    @property
    def radius(self) -> float:
        """Certified pole-disk radius (recomputed)."""
        return self.guarantees.radius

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

    def compiled(self) -> Any:
        """The observer as the compiled core runs it (a ``puio._core.Observer``: the vertex gains,
        the affine terms ``U offset_i`` and the scheduler), for :func:`puio.simulate` and
        :func:`puio.estimate`.

        Returns
        -------
        puio._core.Observer
        """
        uk = self.offset @ self.U.T
        sched = compiled_scheduler(self.scheduler, self.n_vertices, "observer")
        return _core.Observer(self.N, self.G, self.L, self.H, self.Phi, uk, self.C, self.M, sched)

    def __repr__(self) -> str:
        g = self.guarantees
        return (
            f"PIObserver(n_states={self.n_states}, n_inputs={self.n_inputs}, "
            f"n_unknown_inputs={self.n_unknown_inputs}, n_outputs={self.n_outputs}, n_vertices={self.n_vertices}, "
            f"decay={g.decay:.4g}, radius={g.radius:.4g})"
        )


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
    if obs.scheduler is not None and obs.scheduler.follows_estimate:
        raise ArgumentError(
            "`scheduler` follows an unknown-input estimate ('d', i): a PI observer schedules on u and y (only a "
            "puio.NonlinearObserver's gains follow their estimate)"
        )
    if obs.scheduler is not None and obs.scheduler.n_vertices != J:
        raise DimensionError(f"`scheduler` has {obs.scheduler.n_vertices} vertices, the gains {J}")
    if not isinstance(obs.guarantees, Guarantees):
        raise ArgumentError(f"`guarantees` must be a Guarantees, got {type(obs.guarantees).__name__}")
    if obs.design_model is not None and not isinstance(obs.design_model, PolytopicSystem):
        raise ArgumentError(f"`design_model` must be a PolytopicSystem or None, got {type(obs.design_model).__name__}")
    if not isinstance(obs.requested, dict):
        raise ArgumentError(f"`requested` must be a dict, got {type(obs.requested).__name__}")
    object.__setattr__(obs, "design_time", positive("design_time", obs.design_time, allow_zero=True))


# the file format (what is stored, and what is derived again and checked on loading) is registered
# by puio.observers.pi_file
