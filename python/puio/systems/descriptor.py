"""Descriptor (singular) linear systems ``E x' = A x + B u + R d, y = C x`` and their analysis.

Every check returns a :class:`Check` that reads as a sentence (what was tested, with the numbers)
and is truthy when the property holds.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import scipy.linalg as sla
from numpy.typing import ArrayLike, NDArray

from .. import io
from .._util.validate import as_array, integer_like
from ..errors import ArgumentError, DimensionError, ModelError
from .checks import Check, Report, balanced_pencil, numerical_rank, smallest_values

__all__ = ["Check", "Report", "DescriptorSystem", "numerical_rank"]

Array = NDArray[np.float64]

#: Largest magnitude of a matrix entry (larger ones overflow the rank and pole computations).
MAX_ENTRY = 1e100


class DescriptorSystem(io.Saveable):
    """A linear descriptor system ``E x' = A x + B u + R d + offset``, ``y = C x``.

    Parameters
    ----------
    E, A : array_like, shape (m, n)
        Descriptor and state matrices (square, ``m = n``, for the regularity and pole analyses).
    B : array_like, shape (m, k)
        Known-input matrix (``u``).
    R : array_like, shape (m, l)
        Unknown-input matrix (``d``: disturbances, faults).
    C : array_like, shape (p, n)
        Output matrix.
    offset : array_like, shape (m,), optional
        Constant affine term (``E x' = A x + B u + R d + offset``), from linearising away from the
        origin; zero by default.

    Raises
    ------
    DimensionError
        If the shapes do not fit together.
    ArgumentError
        If any entry is NaN or infinite.

    Examples
    --------
    >>> sys = DescriptorSystem(E=[[1, 0], [0, 0]], A=[[-1, 1], [1, -2]], B=[[1], [0]], R=[[0], [1]], C=[[1, 0]])
    >>> sys.is_regular(), sys.n_states, sys.rank_E
    (True, 2, 1)
    """

    def __init__(
        self,
        E: ArrayLike,
        A: ArrayLike,
        B: ArrayLike,
        R: ArrayLike,
        C: ArrayLike,
        offset: ArrayLike | None = None,
    ) -> None:
        self.E = as_array("E", E, ndim=2)
        m, n = self.E.shape
        self.A = as_array("A", A, shape=(m, n))
        self.B = as_array("B", B, ndim=2, allow_empty=True) if np.size(B) else np.zeros((m, 0))
        self.R = as_array("R", R, ndim=2, allow_empty=True) if np.size(R) else np.zeros((m, 0))
        if self.B.shape[0] != m:
            raise DimensionError(f"`B` must have {m} rows like E, got shape {self.B.shape}")
        if self.R.shape[0] != m:
            raise DimensionError(f"`R` must have {m} rows like E, got shape {self.R.shape}")
        self.C = as_array("C", C, ndim=2)
        if self.C.shape[1] != n:
            raise DimensionError(f"`C` must have {n} columns like E, got shape {self.C.shape}")
        self.offset = np.zeros(m) if offset is None else as_array("offset", offset, shape=(m,))
        named = (("E", self.E), ("A", self.A), ("B", self.B), ("R", self.R), ("C", self.C), ("offset", self.offset))
        for name, a in named:
            if a.size and np.abs(a).max() > MAX_ENTRY:
                raise ArgumentError(
                    f"`{name}` has an entry of magnitude {np.abs(a).max():.3g} > {MAX_ENTRY:g}: the analyses would "
                    "overflow; rescale the model (units of states, inputs or time)"
                )
        self.metadata: dict = {}
        for a in (self.E, self.A, self.B, self.R, self.C, self.offset):
            a.setflags(write=False)

    # --- interop ----------------------------------------------------------------------------
    @classmethod
    def from_statespace(cls, sys: Any, unknown_inputs: Sequence[int] = ()) -> DescriptorSystem:
        """A descriptor system with ``E = I`` from a state-space model of python-control or scipy.

        Parameters
        ----------
        sys : control.StateSpace, scipy.signal.StateSpace or scipy.signal.lti
            Continuous time, with ``D = 0`` (puio's outputs are ``y = C x``).
        unknown_inputs : sequence of int
            The input columns that are unknown inputs ``d`` (they go to ``R``); the others are the
            known inputs ``u`` (they go to ``B``), in their order.

        Raises
        ------
        ModelError
            For a discrete-time model or a nonzero ``D``.

        Examples
        --------
        >>> import scipy.signal as sig
        >>> ss = sig.StateSpace([[-1.0, 0.0], [1.0, -2.0]], [[1.0, 0.0], [0.0, 1.0]], [[0.0, 1.0]], [[0.0, 0.0]])
        >>> sys = DescriptorSystem.from_statespace(ss, unknown_inputs=[1])
        >>> sys.B.ravel().tolist(), sys.R.ravel().tolist()
        ([1.0, 0.0], [0.0, 1.0])
        """
        if hasattr(sys, "to_ss") and not hasattr(sys, "A"):  # scipy.signal.lti in another form
            sys = sys.to_ss()
        try:
            A, B, C, D = (np.asarray(getattr(sys, k), dtype=float) for k in ("A", "B", "C", "D"))
        except AttributeError:
            raise ArgumentError(
                f"`sys` must be a state-space model with A, B, C, D (python-control or scipy), got {type(sys).__name__}"
            ) from None
        dt = getattr(sys, "dt", None)
        if dt not in (None, 0) and dt is not False:
            raise ModelError(f"`sys` is discrete-time (dt = {dt}); puio's systems are continuous-time")
        if D.size and np.any(D != 0):
            raise ModelError("`sys` has a nonzero D (direct feedthrough); puio's outputs are y = C x")
        n_in = B.shape[1]
        unk = [integer_like("unknown_inputs", i, minimum=0, maximum=n_in - 1) for i in unknown_inputs]
        if len(set(unk)) != len(unk):
            raise ArgumentError(f"`unknown_inputs` must be distinct input indices, got {list(unknown_inputs)}")
        known = [i for i in range(n_in) if i not in unk]
        return cls(np.eye(A.shape[0]), A, B[:, known], B[:, unk], C)

    def to_statespace(self, library: str = "scipy") -> Any:
        """The equivalent state-space model, algebraic states eliminated (index-1, regular systems).

        With ``E = U S V^T``, ``xi = V^T x`` splits into ``r = rank E`` differential and ``n - r``
        algebraic coordinates; solving ``0 = A21 xi1 + A22 xi2 + [B2 R2] [u; d]`` for ``xi2`` gives
        a state-space model in ``xi1`` with inputs ``[u; d]`` and, in general, a direct term ``D``.

        Parameters
        ----------
        library : {"scipy", "control"}
            Return a ``scipy.signal.StateSpace`` or a ``control.StateSpace`` (python-control).

        Raises
        ------
        ModelError
            For a non-square or non-regular system, index > 1, or a nonzero affine term ``offset``.

        Examples
        --------
        >>> sys = DescriptorSystem([[1, 0], [0, 0]], [[-1, 1], [1, -2]], [[0], [1]], np.zeros((2, 0)), [[1, 0]])
        >>> ss = sys.to_statespace()
        >>> ss.A.round(6).tolist(), ss.B.round(6).tolist()
        ([[-0.5]], [[0.5]])
        """
        self._square()
        if np.any(self.offset != 0):
            raise ModelError(
                "the system has an affine term `offset`; to_statespace needs offset = 0 (use deviation variables)"
            )
        if not self.is_regular():
            raise ModelError("the system is not regular (det(sE - A) = 0 for all s): it has no transfer function")
        Us, sv, Vt = np.linalg.svd(self.E)
        r, _ = numerical_rank(self.E)
        V = Vt.T
        At = Us.T @ self.A @ V
        Bt = Us.T @ np.hstack([self.B, self.R])
        Cv = self.C @ V
        A11, A12, A21, A22 = At[:r, :r], At[:r, r:], At[r:, :r], At[r:, r:]
        if r < self.n_states and numerical_rank(A22)[0] < self.n_states - r:
            raise ModelError("the system is not of index 1 (its algebraic block is singular): no state-space form")
        S = np.diag(1.0 / sv[:r])
        if r < self.n_states:
            X = np.linalg.solve(A22, np.hstack([A21, Bt[r:]]))
            XA, XB = X[:, :r], X[:, r:]
        else:
            XA, XB = np.zeros((0, r)), np.zeros((0, Bt.shape[1]))
        Ar = S @ (A11 - A12 @ XA)
        Br = S @ (Bt[:r] - A12 @ XB)
        Cr = Cv[:, :r] - Cv[:, r:] @ XA
        Dr = -Cv[:, r:] @ XB
        if library == "scipy":
            import scipy.signal as sig

            return sig.StateSpace(Ar, Br, Cr, Dr)
        if library == "control":
            try:
                import control
            except ImportError as exc:
                raise ImportError("to_statespace(library='control') needs python-control: pip install control") from exc
            return control.ss(Ar, Br, Cr, Dr)
        raise ArgumentError(f"`library` must be 'scipy' or 'control', got {library!r}")

    def frequency_response(self, omega: ArrayLike) -> NDArray[np.complex128]:
        """``G(j w) = C (j w E - A)^-1 [B R]`` at the angular frequencies ``omega``, shape (len, p, k + l).

        Parameters
        ----------
        omega : array_like
            Angular frequencies (rad per time unit), one-dimensional.
        """
        w = as_array("omega", np.atleast_1d(omega), ndim=1)
        self._square()
        BR = np.hstack([self.B, self.R])
        return np.array([self.C @ np.linalg.solve(1j * wi * self.E - self.A, BR) for wi in w])

    # --- sizes ------------------------------------------------------------------------------
    @property
    def n_states(self) -> int:
        return self.E.shape[1]

    @property
    def n_equations(self) -> int:
        return self.E.shape[0]

    @property
    def n_inputs(self) -> int:
        return self.B.shape[1]

    @property
    def n_unknown_inputs(self) -> int:
        return self.R.shape[1]

    @property
    def n_outputs(self) -> int:
        return self.C.shape[0]

    @property
    def rank_E(self) -> int:
        return numerical_rank(self.E)[0]

    def __repr__(self) -> str:
        return (
            f"DescriptorSystem(n_states={self.n_states}, n_inputs={self.n_inputs}, "
            f"n_unknown_inputs={self.n_unknown_inputs}, n_outputs={self.n_outputs}, "
            f"n_equations={self.n_equations}, rank_E={self.rank_E})"
        )

    # --- analysis -----------------------------------------------------------------------------
    def _square(self) -> None:
        if self.n_equations != self.n_states:
            raise DimensionError(f"this analysis needs a square pencil (m = n), got E of shape {self.E.shape}")

    def check_regular(self) -> Check:
        """Regularity, ``det(sE - A)`` not identically zero (paper's Definition 2).

        Tested as full rank of ``sE - A`` at random complex ``s`` (a singular pencil is rank
        deficient for every ``s``), after balancing: rows and columns of the pencil are scaled by
        powers of 2 (which changes neither regularity nor any digit) so that the largest entry of
        each is about 1, and ``|s|`` is taken at the ratio of the balanced norms of ``A`` and ``E``.
        Entries of very different magnitudes (1e16 next to 1) are then judged by the relative
        tolerance of the rank test, not lost in it.

        Examples
        --------
        >>> sys = DescriptorSystem([[0, 0], [0, 0]], [[1, 0], [0, 0]], [[0], [0]], [[0], [0]], [[1, 1]])
        >>> sys.check_regular().passed
        False
        >>> DescriptorSystem([[1, 0], [0, 1e16]], [[-1, 0], [0, -1]], [[0], [0]], [[0], [0]], [[1, 1]]).is_regular()
        True
        """
        self._square()
        n = self.n_states
        E, A = balanced_pencil(self.E, self.A)
        rng = np.random.default_rng(0)
        worst = n
        smin = np.inf
        ne, na = float(np.linalg.norm(E, 2)), float(np.linalg.norm(A, 2))
        scale = na / ne if ne > 0 and na > 0 else 1.0
        for _ in range(3):
            re, im = (float(v) for v in rng.normal(size=2))
            s = complex(re, im) * scale
            r, sv = numerical_rank(s * E - A)
            worst = min(worst, r) if r < n else worst
            if r == n:
                return Check(
                    "regular",
                    True,
                    f"rank(sE - A) = {n} at s = {s:.3g} (balanced pencil); smallest singular value {sv[-1]:.3g} "
                    f"of {sv[0]:.3g}",
                )
            smin = min(smin, sv[-1])
        return Check(
            "regular",
            False,
            f"sE - A has rank {worst} < n = {n} at random s (balanced pencil; smallest singular value {smin:.3g}): "
            "det(sE - A) = 0 for every s",
        )

    def is_regular(self) -> bool:
        """Whether the pencil is regular (see :meth:`check_regular`)."""
        return self.check_regular().passed

    def finite_poles(self) -> NDArray[np.complex128]:
        """Finite generalized eigenvalues of ``(A, E)``, sorted by real part.

        Examples
        --------
        >>> DescriptorSystem([[1, 0], [0, 0]], [[-1, 1], [1, -2]], [[1], [0]], [[0], [1]], [[1, 0]]).finite_poles()
        array([-0.5+0.j])
        """
        self._square()
        w = sla.eigvals(self.A, self.E, homogeneous_eigvals=True)
        alpha, beta = w
        scale = max(1.0, float(np.linalg.norm(self.A, 2))) / max(1e-300, float(np.linalg.norm(self.E, 2)) or 1.0)
        with np.errstate(over="ignore", divide="ignore", invalid="ignore"):
            finite = np.abs(beta) * scale * 1e10 > np.abs(alpha)
            poles = alpha[finite] / beta[finite]
        poles = poles[np.isfinite(poles)]  # beyond the float range a pole is numerically infinite
        return poles[np.argsort(poles.real)]

    def check_impulse_observable(self) -> Check:
        """``rank [E; C] = n``: needed for ``U E + M C = I`` to have a solution.

        Examples
        --------
        >>> sys = DescriptorSystem([[1, 0], [0, 0]], [[-1, 1], [1, -2]], [[1], [0]], [[0], [1]], [[1, 0]])
        >>> sys.check_impulse_observable().passed
        False
        """
        n = self.n_states
        r, s = numerical_rank(np.vstack([self.E, self.C]))
        return Check(
            "impulse observable (rank [E; C] = n)",
            r == n,
            f"rank [E; C] = {r}, n = {n}; smallest singular values {smallest_values(s)}",
        )

    def check_observable(self) -> Report:
        """The paper's Definition 1: (i) ``rank [sE - A; C] = n`` for every finite ``s``, (ii)
        ``rank [[E, A], [0, E], [0, C]] = n + rank E``.

        (i) can only fail at a finite pole, so it is tested there.

        Examples
        --------
        >>> sys = DescriptorSystem([[1, 0], [0, 0]], [[-1, 1], [1, -2]], [[1], [0]], [[0], [1]], [[1, 0]])
        >>> bool(sys.check_observable())
        True
        """
        n = self.n_states
        worst = (n, None, np.inf)
        for s in self.finite_poles():
            r, sv = numerical_rank(np.vstack([s * self.E - self.A, self.C]))
            if r < worst[0] or (r == worst[0] and sv[-1] < worst[2]):
                worst = (r, s, sv[-1])
        r, s, sm = worst
        c1 = Check(
            "Definition 1 (i): rank [sE - A; C] = n at every finite pole",
            r == n,
            "no finite poles" if s is None else f"lowest rank {r} of n = {n} at s = {s:.4g} (s_min {sm:.3g})",
        )
        m, _ = self.E.shape
        big = np.block([[self.E, self.A], [np.zeros((m, n)), self.E], [np.zeros((self.n_outputs, n)), self.C]])
        r2, _ = numerical_rank(big)
        want = n + self.rank_E
        c2 = Check(
            "Definition 1 (ii): rank [[E, A], [0, E], [0, C]] = n + rank E",
            r2 == want,
            f"rank {r2}, n + rank E = {want}",
        )
        return Report((c1, c2))

    def check_pi_observer(self, decay: float = 0.0) -> Report:
        """Whether a PI unknown-input observer can exist for this system.

        Three conditions, for the system augmented with constant unknown inputs ``d' = 0``:
        impulse observability ``rank [E; C] = n``; detectability of the finite modes with
        ``Re s >= -decay`` (``rank [sE - A; C] = n`` there); and the Rosenbrock condition at
        ``s = 0``, ``rank [[A, R], [C, 0]] = n + l`` (a constant unknown input must show in ``y``).

        Parameters
        ----------
        decay : float
            Decay rate asked of the observer: modes with ``Re s >= -decay`` must be detectable.

        Examples
        --------
        >>> sys = DescriptorSystem([[1, 0], [0, 0]], [[-1, 1], [1, -2]], [[1], [0]], [[0], [1]], [[1, 0]])
        >>> print(sys.check_pi_observer().failed()[0].name)
        impulse observable (rank [E; C] = n)
        """
        n, lu = self.n_states, self.n_unknown_inputs
        checks = [self.check_impulse_observable()]
        bad = []
        for s in self.finite_poles():
            if s.real >= -decay:
                r, _ = numerical_rank(np.vstack([s * self.E - self.A, self.C]))
                if r < n:
                    bad.append(s)
        checks.append(
            Check(
                f"detectable (modes with Re s >= {-decay if decay else 0.0:g} seen in y)",
                not bad,
                "all such modes observable" if not bad else "unobservable poles " + ", ".join(f"{s:.4g}" for s in bad),
            )
        )
        ros = np.block([[self.A, self.R], [self.C, np.zeros((self.n_outputs, lu))]])
        r, sv = numerical_rank(ros)
        checks.append(
            Check(
                "Rosenbrock at s = 0: rank [[A, R], [C, 0]] = n + l",
                r == n + lu,
                f"rank {r}, n + l = {n + lu}; smallest singular values {smallest_values(sv)}",
            )
        )
        return Report(checks)

    def analyze(self) -> Report:
        """All checks: regular, impulse observable, Definition 1 (i)-(ii), PI-observer existence."""
        return Report((self.check_regular(), *self.check_observable(), *self.check_pi_observer()))


def _to_arrays(sys: DescriptorSystem) -> dict[str, np.ndarray]:
    return {
        **{name: getattr(sys, name) for name in ("E", "A", "B", "R", "C", "offset")},
        "metadata": io.encode_json(getattr(sys, "metadata", None)),
    }


def _from_arrays(data: io.Stored) -> DescriptorSystem:
    sys = DescriptorSystem(*[data.real(k, allow_empty=True) for k in ("E", "A", "B", "R", "C", "offset")])
    meta = data.json("metadata")
    if meta is not None:
        sys.metadata = meta
    return sys


io.register("DescriptorSystem", DescriptorSystem, _to_arrays, _from_arrays)
