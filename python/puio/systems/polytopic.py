"""Polytopic LPV descriptor systems and the schedulers that give their weights.

``E x' = sum_i eps_i(rho) (A_i x + B_i u + R_i d + offset_i)``, ``y = C x``, with ``eps_i >= 0``,
``sum eps_i = 1``, shared ``E`` and ``C``. The scheduler is data (operating points of the
vertices and which known signals make up ``rho``), so that the compiled loop can evaluate it.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .. import _core, io
from .._util.validate import as_array, integer
from ..errors import ArgumentError, DimensionError
from .descriptor import Check, DescriptorSystem, Report

__all__ = ["MultilinearScheduler", "PolytopicSystem", "check_weights"]

Array = NDArray[np.float64]


def check_weights(weights: ArrayLike, n_vertices: int, *, name: str = "weights", tol: float = 1e-9) -> Array:
    """``weights`` as a convex combination of ``n_vertices`` (each >= 0, summing to 1)."""
    w = as_array(name, weights)
    if w.shape[-1] != n_vertices:
        raise DimensionError(f"`{name}` must have {n_vertices} entries (one per vertex), got shape {w.shape}")
    if np.any(w < -tol):
        raise ArgumentError(f"`{name}` must be >= 0 (a convex combination), got min {w.min():.3g}")
    sums = w.sum(axis=-1)
    if np.any(np.abs(sums - 1) > tol * max(1, n_vertices)):
        raise ArgumentError(f"`{name}` must sum to 1 (a convex combination), got sum {np.ravel(sums)[0]:.12g}")
    return w


class MultilinearScheduler:
    """Multilinear interpolation over a grid of operating points.

    The scheduling variables are ``rho_j = offset_j + s_j`` with ``s_j`` a signal the loop has: the
    input ``("u", i)``, the output ``("y", i)``, or (for the gains of a
    :class:`~puio.NonlinearObserver` only) the observer's own estimate of its ``i``-th unknown input
    ``("d", i)``. The vertex operating points must form a full
    tensor grid (any order, e.g. the four corners of a box); inside a grid cell the weights are
    the multilinear (bilinear for two variables) interpolation weights of its corners, outside
    the grid ``rho`` is first clipped to it. The weights are >= 0 and sum to 1.

    Parameters
    ----------
    points : array_like, shape (J, q)
        Operating point of each vertex in the scheduling variables.
    signals : sequence of (str, int)
        For each scheduling variable, the signal it follows: ``("u", i)``, ``("y", i)`` or ``("d", i)``.
    offset : array_like, shape (q,), optional
        Added to the signals (e.g. the centre of the box for a model in deviation variables).

    Examples
    --------
    >>> s = MultilinearScheduler([[0, 0], [1, 0], [1, 1], [0, 1]], signals=[("u", 0), ("u", 1)])
    >>> s.weights(u=[0.25, 0.5]).round(3).tolist()
    [0.375, 0.125, 0.125, 0.375]
    """

    def __init__(self, points: ArrayLike, signals: Sequence[tuple[str, int]], offset: ArrayLike | None = None) -> None:
        pts = as_array("points", points, ndim=2)
        J, q = pts.shape
        try:
            sig = list(signals)
        except TypeError:
            raise ArgumentError(
                f"`signals` must be a sequence of ('u', i), ('y', i) or ('d', i), got {signals!r:.80}"
            ) from None
        if len(sig) != q:
            raise DimensionError(f"`signals` must name one signal per scheduling variable ({q}), got {len(sig)}")
        for s in sig:
            if not (
                isinstance(s, tuple)
                and len(s) == 2
                and s[0] in ("u", "y", "d")
                and isinstance(s[1], (int, np.integer))
                and not isinstance(s[1], (bool, np.bool_))
                and s[1] >= 0
            ):
                raise ArgumentError(f"`signals` entries must be ('u', i), ('y', i) or ('d', i) with i >= 0, got {s!r}")
        self.signals = [(str(a), int(b)) for a, b in sig]
        self.offset = np.zeros(q) if offset is None else as_array("offset", offset, shape=(q,))
        axes = [np.unique(pts[:, j]) for j in range(q)]
        if np.prod([a.size for a in axes]) != J:
            raise ArgumentError(
                f"`points` must form a full grid: {J} vertices, but the axes have {[a.size for a in axes]} values"
            )
        grid_index = np.empty(J, dtype=np.int64)
        sizes = [a.size for a in axes]
        for i, p in enumerate(pts):
            idx = [int(np.searchsorted(a, v)) for a, v in zip(axes, p, strict=True)]
            grid_index[i] = np.ravel_multi_index(idx, sizes)
        if np.unique(grid_index).size != J:
            raise ArgumentError("`points` must be distinct and form a full grid (a point repeats)")
        self.points = pts
        self.axes = axes
        # vertex_of_grid[g] = the vertex at flat grid index g (C order, last axis fastest)
        self.vertex_of_grid = np.empty(J, dtype=np.int64)
        self.vertex_of_grid[grid_index] = np.arange(J)
        self.n_vertices = J

    @property
    def n_variables(self) -> int:
        return len(self.signals)

    def rho(self, u: ArrayLike | None = None, y: ArrayLike | None = None, d: ArrayLike | None = None) -> Array:
        """The scheduling variables from ``u``, ``y`` and ``d`` (each of shape (..., width)).

        Parameters
        ----------
        u, y, d : array_like, optional
            Known inputs, measured outputs and unknown-input estimates, shape (..., width); only those
            the scheduler follows are needed.
        """
        cols = []
        for kind, i in self.signals:
            src = {"u": u, "y": y, "d": d}[kind]
            if src is None:
                raise ArgumentError(f"the scheduler needs `{kind}` (it follows {kind}[{i}])")
            a = np.atleast_1d(as_array(kind, src))
            if a.shape[-1] <= i:
                raise DimensionError(f"`{kind}` must have at least {i + 1} entries for the scheduler, got {a.shape}")
            cols.append(a[..., i])
        return np.stack(cols, axis=-1) + self.offset

    def weights_at(self, rho: ArrayLike) -> Array:
        """Weights (..., J) at scheduling variables ``rho`` (..., q).

        Parameters
        ----------
        rho : array_like, shape (..., q)
            Scheduling variables; clipped to the grid.
        """
        r = np.atleast_1d(as_array("rho", rho, allow_empty=True))
        if r.shape[-1] != self.n_variables:
            raise DimensionError(
                f"`rho` must have {self.n_variables} scheduling variable(s) on its last axis, got shape {r.shape}"
            )
        lead = r.shape[:-1]
        r = r.reshape(-1, self.n_variables)
        sizes = [a.size for a in self.axes]
        out = np.zeros((r.shape[0], self.n_vertices))
        cell_lo, frac = [], []
        for j, a in enumerate(self.axes):
            if a.size == 1:
                cell_lo.append(np.zeros(r.shape[0], dtype=np.int64))
                frac.append(np.zeros(r.shape[0]))
                continue
            v = np.clip(r[:, j], a[0], a[-1])
            lo = np.clip(np.searchsorted(a, v, side="right") - 1, 0, a.size - 2)
            cell_lo.append(lo)
            frac.append((v - a[lo]) / (a[lo + 1] - a[lo]))
        q = self.n_variables
        for corner in range(2**q):
            bits = [(corner >> j) & 1 for j in range(q)]
            if any(b and self.axes[j].size == 1 for j, b in enumerate(bits)):
                continue
            w = np.ones(r.shape[0])
            idx = []
            for j, b in enumerate(bits):
                w = w * (frac[j] if b else 1 - frac[j])
                idx.append(cell_lo[j] + b)
            g = np.ravel_multi_index(idx, sizes)
            np.add.at(out, (np.arange(r.shape[0]), self.vertex_of_grid[g]), w)
        return out.reshape(*lead, self.n_vertices)

    def weights(self, u: ArrayLike | None = None, y: ArrayLike | None = None, d: ArrayLike | None = None) -> Array:
        """Weights (..., J) from the signals ``u``, ``y`` and ``d``.

        Parameters
        ----------
        u, y, d : array_like, optional
            Known inputs, measured outputs and unknown-input estimates, shape (..., width); only those
            the scheduler follows are needed.
        """
        return self.weights_at(self.rho(u, y, d))

    @property
    def follows_estimate(self) -> bool:
        """Whether a variable follows an observer's unknown-input estimate (``("d", i)``)."""
        return any(kind == "d" for kind, _ in self.signals)

    def __repr__(self) -> str:
        axes = [a.tolist() for a in self.axes]
        return (
            f"MultilinearScheduler(n_vertices={self.n_vertices}, n_variables={self.n_variables}, "
            f"signals={self.signals}, axes={axes}, offset={self.offset.tolist()})"
        )


class PolytopicSystem(io.Saveable):
    """A polytopic LPV descriptor system with shared ``E`` and ``C``.

    Parameters
    ----------
    E : array_like, shape (m, n)
    C : array_like, shape (p, n)
    A : array_like, shape (J, m, n)
        Stacked vertex state matrices (leading axis = vertex).
    B : array_like, shape (J, m, k)
    R : array_like, shape (J, m, l)
    offset : array_like, shape (J, m), optional
        Affine terms of the local models (zero by default).
    scheduler : MultilinearScheduler, optional
        Maps the known signals to the weights; needed to simulate, not to design.

    Raises
    ------
    DimensionError
        If the stacks do not fit ``E`` and ``C`` or each other, or there are no vertices.

    Examples
    --------
    >>> import puio
    >>> sys = puio.examples.paper()
    >>> sys.n_vertices, sys.vertex(0).n_states
    (4, 5)
    """

    def __init__(
        self,
        E: ArrayLike,
        C: ArrayLike,
        A: ArrayLike,
        B: ArrayLike,
        R: ArrayLike,
        offset: ArrayLike | None = None,
        scheduler: MultilinearScheduler | None = None,
    ) -> None:
        A = as_array("A", A, allow_empty=True)
        if A.ndim != 3 or A.shape[0] == 0:
            raise DimensionError(f"`A` must be a non-empty stack of vertex matrices (J, m, n), got shape {A.shape}")
        J = A.shape[0]
        B = as_array("B", B, allow_empty=True)
        R = as_array("R", R, allow_empty=True)
        for name, arr in (("B", B), ("R", R)):
            if arr.ndim != 3 or arr.shape[0] != J:
                raise DimensionError(f"`{name}` must be a stack of {J} vertex matrices, got shape {arr.shape}")
        off = np.zeros((J, A.shape[1])) if offset is None else as_array("offset", offset, shape=(J, A.shape[1]))
        self._vertices = [DescriptorSystem(E, A[i], B[i], R[i], C, off[i]) for i in range(J)]
        v0 = self._vertices[0]
        self.E, self.C = v0.E, v0.C
        self.A = np.stack([v.A for v in self._vertices])
        self.B = np.stack([v.B for v in self._vertices])
        self.R = np.stack([v.R for v in self._vertices])
        self.offset = off
        for a in (self.A, self.B, self.R, self.offset):
            a.setflags(write=False)
        if scheduler is not None:
            if not isinstance(scheduler, MultilinearScheduler):
                raise ArgumentError("`scheduler` must be a puio.MultilinearScheduler")
            if scheduler.n_vertices != J:
                raise DimensionError(f"`scheduler` has {scheduler.n_vertices} vertices, the system {J}")
            if scheduler.follows_estimate:
                raise ArgumentError(
                    "`scheduler` follows an unknown-input estimate ('d', i): a polytopic system schedules on u and "
                    "y (only a puio.NonlinearObserver's gains follow their estimate)"
                )
            for kind, i in scheduler.signals:
                width = v0.n_inputs if kind == "u" else v0.n_outputs
                if i >= width:
                    raise DimensionError(f"`scheduler` follows {kind}[{i}] but {kind} has {width} entries")
        self.scheduler = scheduler
        self.metadata: dict = {}

    @classmethod
    def from_vertices(
        cls, vertices: Sequence[DescriptorSystem], scheduler: MultilinearScheduler | None = None
    ) -> PolytopicSystem:
        """Builds the polytope from per-vertex systems that share ``E`` and ``C``.

        Parameters
        ----------
        vertices : sequence of DescriptorSystem
            The local models, one per vertex.
        scheduler : MultilinearScheduler, optional
            How the weights follow the known signals.
        """
        if isinstance(vertices, (str, bytes, DescriptorSystem)) or not isinstance(vertices, Iterable):
            raise ArgumentError(f"`vertices` must be a sequence of DescriptorSystem, got {type(vertices).__name__}")
        vs = list(vertices)
        if not vs:
            raise DimensionError("`vertices` must hold at least one DescriptorSystem")
        for i, v in enumerate(vs):
            if not isinstance(v, DescriptorSystem):
                raise ArgumentError(f"`vertices[{i}]` must be a DescriptorSystem, got {type(v).__name__}")
        if scheduler is not None and not isinstance(scheduler, MultilinearScheduler):
            raise ArgumentError(f"`scheduler` must be a MultilinearScheduler or None, got {type(scheduler).__name__}")
        for i, v in enumerate(vs):
            if not (np.array_equal(v.E, vs[0].E) and np.array_equal(v.C, vs[0].C)):
                raise ArgumentError(f"`vertices`: vertex {i} has another E or C than vertex 0 (they must be shared)")
        return cls(
            vs[0].E, vs[0].C, [v.A for v in vs], [v.B for v in vs], [v.R for v in vs], [v.offset for v in vs], scheduler
        )

    @property
    def n_vertices(self) -> int:
        return len(self._vertices)

    @property
    def n_states(self) -> int:
        return self.E.shape[1]

    @property
    def n_inputs(self) -> int:
        return self.B.shape[2]

    @property
    def n_unknown_inputs(self) -> int:
        return self.R.shape[2]

    @property
    def n_outputs(self) -> int:
        return self.C.shape[0]

    def vertex(self, i: int) -> DescriptorSystem:
        """The local model at vertex ``i``.

        Parameters
        ----------
        i : int
            Vertex index, from 0.
        """
        return self._vertices[integer("i", i, minimum=0, maximum=self.n_vertices - 1)]

    @property
    def vertices(self) -> list[DescriptorSystem]:
        return list(self._vertices)

    def weights(self, u: ArrayLike | None = None, y: ArrayLike | None = None) -> Array:
        """Scheduling weights from the known signals (needs a scheduler).

        Parameters
        ----------
        u, y : array_like, optional
            Known inputs and measured outputs, shape (..., width); only those the scheduler follows are needed.
        """
        if self.scheduler is None:
            raise ArgumentError("this PolytopicSystem has no scheduler; pass `scheduler=` to build one")
        return self.scheduler.weights(u, y)

    def at(self, weights: ArrayLike) -> DescriptorSystem:
        """The frozen system ``sum_i w_i (A_i, B_i, R_i, offset_i)`` at a convex combination ``weights``.
        Parameters
        ----------
        weights : array_like, shape (J,)
            Convex weights of the vertices (each >= 0, summing to 1).
        """
        w = check_weights(weights, self.n_vertices)
        return DescriptorSystem(
            self.E,
            np.tensordot(w, self.A, 1),
            np.tensordot(w, self.B, 1),
            np.tensordot(w, self.R, 1),
            self.C,
            w @ self.offset,
        )

    def analyze(self) -> Report:
        """The checks of :meth:`DescriptorSystem.analyze` at every vertex (names carry the vertex)."""
        out = []
        for i, v in enumerate(self._vertices):
            out += [Check(f"vertex {i}: {c.name}", c.passed, c.detail) for c in v.analyze()]
        return Report(out)

    def __repr__(self) -> str:
        return (
            f"PolytopicSystem(n_states={self.n_states}, n_inputs={self.n_inputs}, "
            f"n_unknown_inputs={self.n_unknown_inputs}, n_outputs={self.n_outputs}, n_vertices={self.n_vertices})"
        )


def scheduler_to_arrays(s: MultilinearScheduler, prefix: str) -> dict[str, np.ndarray]:
    """The scheduler ``s`` as named arrays for :mod:`puio.io` (names start with ``prefix``): how the
    files of polytopic systems and observers store it."""
    return {
        f"{prefix}points": s.points,
        f"{prefix}signals": np.array([f"{kind}:{i}" for kind, i in s.signals]),
        f"{prefix}offset": s.offset,
    }


def scheduler_from_arrays(data: Mapping[str, np.ndarray], prefix: str) -> MultilinearScheduler | None:
    """The scheduler stored by :func:`scheduler_to_arrays` under ``prefix``, or None if there is none."""
    if f"{prefix}points" not in data:
        return None
    raw = data[f"{prefix}signals"]
    if raw.dtype.kind != "U" or raw.ndim != 1:
        raise ArgumentError(f"the array '{prefix}signals' must be strings 'u:i' or 'y:i', got dtype {raw.dtype}")
    signals = []
    for v in raw.tolist():
        kind, _, index = v.partition(":")
        if kind not in ("u", "y") or not index.isdigit() or len(index) > 9:
            raise ArgumentError(f"the array '{prefix}signals' holds {v!r:.40}, not 'u:i' or 'y:i'")
        signals.append((kind, int(index)))
    getter = getattr(data, "real", None)
    points, offset = data[f"{prefix}points"], data[f"{prefix}offset"]
    if getter is not None:  # a puio.io.Stored: dtype-checked, errors name the array
        points, offset = getter(f"{prefix}points", ndim=2), getter(f"{prefix}offset", ndim=1)
    return MultilinearScheduler(points, signals, offset)


def _to_arrays(sys: PolytopicSystem) -> dict[str, np.ndarray]:
    return {
        **{name: getattr(sys, name) for name in ("E", "C", "A", "B", "R", "offset")},
        **(scheduler_to_arrays(sys.scheduler, "sched_") if sys.scheduler is not None else {}),
        "metadata": io.encode_json(getattr(sys, "metadata", None)),
    }


def _from_arrays(data: io.Stored) -> PolytopicSystem:
    sched = scheduler_from_arrays(data, "sched_")
    E, C, A, B, R, off = (data.real(k, allow_empty=True) for k in ("E", "C", "A", "B", "R", "offset"))
    sys = PolytopicSystem(E, C, A, B, R, off, sched)
    meta = data.json("metadata")
    if meta is not None:
        sys.metadata = meta
    return sys


io.register("PolytopicSystem", PolytopicSystem, _to_arrays, _from_arrays)


def compiled_scheduler(s: MultilinearScheduler | None, J: int, what: str, estimate: bool = False) -> Any:
    """The compiled scheduler of ``s`` for ``J`` vertices (the single-model one if ``s`` is None);
    ``estimate``: whether its user has an unknown-input estimate to follow (``("d", i)`` signals)."""
    if s is not None and s.follows_estimate and not estimate:
        raise ArgumentError(
            f"the {what}'s scheduler follows an unknown-input estimate ('d', i): only the gains of a "
            "puio.NonlinearObserver may (a plant or a PI observer schedules on u and y)"
        )
    if s is None:
        if J != 1:
            raise ArgumentError(f"the {what} has {J} vertices but no scheduler: give it a MultilinearScheduler")
        return _core.Scheduler.single()
    if s.n_vertices != J:
        raise DimensionError(f"the {what}'s scheduler has {s.n_vertices} vertices, the {what} {J}")
    return _core.Scheduler([a.tolist() for a in s.axes], s.vertex_of_grid.tolist(), s.signals, s.offset.tolist())
