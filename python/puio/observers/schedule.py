"""The gain schedule of a nonlinear observer: which signals its gains follow, the nodes they are
designed at, and the weights at an operating point.

A schedule names the inputs the gains follow, among ``(L, V, F, zF)``. A manipulated input and a
measured input of ``d`` are known: the compiled observer reads them from its inputs (``("u", i)``,
the measured disturbances after ``(L, V)``). An unknown input is followed through the observer's
own estimate of it (``("d", i)``, ``dhat`` clipped to its range): where a column's profile moves
far with ``zF`` (a front crossing the sensors), the gains designed where the estimate says the
plant is correct the front where it is, as an extended Kalman filter's gain follows its estimate.
The nodes are the tensor grid of the scheduled inputs over the region (``points`` per axis, default
the region's ``grid``); the inputs the schedule does not follow stay at the region's centre.

An unknown input may instead be followed through the estimated profile (``schedule_by="profile"``,
one scheduled input): the value that the nearest point of the polyline through the nodes' steady
states stands for (:func:`profile_value`). A column whose front lags its feed by hundreds of
minutes is rarely at the steady state of its current ``zF``: its Jacobians are those of the steady
state its profile looks like, and so are the gains it needs.
"""

from __future__ import annotations

import itertools
from collections.abc import Mapping, Sequence
from collections.abc import Set as AbstractSet
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .._util.validate import integer
from ..errors import ArgumentError, DesignError, PuioError
from ..systems.polytopic import MultilinearScheduler
from .formulation import DISTURBANCES, Formulation
from .region import Region, steady_state_near

__all__ = [
    "INPUT_NAMES",
    "schedule_names",
    "schedule_signals",
    "schedule_grid",
    "node_inputs",
    "node_states",
    "observer_weights",
    "profile_value",
    "assigned_points",
    "name_of",
    "design_schedule",
    "node_text",
    "MAX_POINTS",
]

Array = NDArray[np.float64]

#: The inputs a gain schedule may follow: ``(L, V)``, then ``d = (F, zF)``.
INPUT_NAMES = ("L", "V", *DISTURBANCES)


def schedule_names(schedule: Any) -> tuple[str, ...] | None:
    """The inputs ``schedule`` follows, in the order of :data:`INPUT_NAMES` (None: one gain);
    ``"u"`` is ``("L", "V")``, a single name that input alone."""
    if schedule is None:
        return None
    if isinstance(schedule, str):
        if schedule == "u":
            return ("L", "V")
        if schedule in INPUT_NAMES:  # one input, named alone
            return (schedule,)
        raise ArgumentError(
            f"`schedule` must be 'u', None or a sequence of names among {list(INPUT_NAMES)}, got {schedule!r}"
        )
    try:
        if isinstance(schedule, (Mapping, AbstractSet)):
            raise TypeError
        names = [str(n) if isinstance(n, np.str_) else n for n in schedule]
    except TypeError:
        raise ArgumentError(
            f"`schedule` must be 'u', None or a sequence of names among {list(INPUT_NAMES)}, got {schedule!r:.60}"
        ) from None
    if not names or any(n not in INPUT_NAMES for n in names) or len(set(names)) != len(names):
        raise ArgumentError(
            f"`schedule` must name distinct inputs among {list(INPUT_NAMES)} (at least one), got {names!r:.80}"
        )
    return tuple(n for n in INPUT_NAMES if n in names)


def schedule_signals(names: Sequence[str], unknown: Sequence[int]) -> list[tuple[str, int]]:
    """The compiled observer's signal of each scheduled input: ``("u", i)`` in its inputs ``[L, V,
    d[measured]]``, ``("d", i)`` in its estimate ``dhat`` (``unknown``: the columns of ``d`` it
    estimates, in order)."""
    measured = [i for i in range(len(DISTURBANCES)) if i not in unknown]
    out = []
    for n in names:
        j = INPUT_NAMES.index(n)
        if j < 2:
            out.append(("u", j))
        elif j - 2 in unknown:
            out.append(("d", list(unknown).index(j - 2)))
        else:
            out.append(("u", 2 + measured.index(j - 2)))
    return out


def name_of(signal: tuple[str, int], unknown: Sequence[int]) -> str:
    """The input a compiled signal stands for (the inverse of :func:`schedule_signals`)."""
    kind, i = signal
    measured = [k for k in range(len(DISTURBANCES)) if k not in unknown]
    if kind == "d":
        return DISTURBANCES[list(unknown)[i]]
    return INPUT_NAMES[i] if i < 2 else DISTURBANCES[measured[i - 2]]


#: Most nodes along one input of ``d`` (each node is a steady state and a gain design).
MAX_POINTS = 201


def schedule_grid(
    names: Sequence[str],
    region: Region,
    points: int | None = None,
    feasible: Sequence[tuple[Array, Array]] | None = None,
) -> Array:
    """``(J, q)``: the nodes of the schedule, the tensor grid of the scheduled inputs over the
    region, in ``itertools.product`` order: ``(L, V)`` at the values of the region's grid that have
    a ``feasible`` operating point (all of the grid's when not given), an input of ``d`` on
    ``points`` values (default the region's ``grid``; one node on an axis the region fixes)."""
    k = region.grid if points is None else integer("schedule_points", points, minimum=2, maximum=MAX_POINTS)
    bounds = np.vstack([np.asarray(region.u, dtype=float), np.asarray(region.d, dtype=float)])
    axes = []
    for n in names:
        j = INPUT_NAMES.index(n)
        lo, hi = bounds[j]
        if j < 2 and feasible is not None:
            axes.append(np.unique([float(u[j]) for u, _ in feasible]))
        else:
            axes.append(np.array([lo]) if hi <= lo else np.linspace(lo, hi, region.grid if j < 2 else k))
    return np.array(list(itertools.product(*axes)), dtype=float)


def node_inputs(
    scheduler: MultilinearScheduler | None, region: Region, unknown: Sequence[int]
) -> list[tuple[Array, Array]]:
    """``(u, d)`` of each vertex of a nonlinear observer's schedule: its scheduled inputs from the
    vertex's point, the others at the region's centre (one pair, the centre, for no schedule)."""
    u_mid, d_mid = (np.asarray(v, dtype=float) for v in region.centre)
    if scheduler is None:
        return [(u_mid.copy(), d_mid.copy())]
    out = []
    for p in scheduler.points:
        v = np.r_[u_mid, d_mid]
        for value, sig, off in zip(p, scheduler.signals, scheduler.offset, strict=True):
            v[INPUT_NAMES.index(name_of(sig, unknown))] = value - off  # rho = offset + signal
        out.append((v[:2].copy(), v[2:].copy()))
    return out


def profile_value(values: Array, states: Array, x: Array) -> float:
    """The value along a schedule's one axis that the profile ``x`` (the observer's states) stands
    for: the point of the polyline through the nodes' steady states ``states`` (``(J, n)``, at the
    increasing ``values``) nearest ``x``, mapped linearly onto ``values`` (what the compiled
    observer computes at every evaluation; a column whose profile lags its feed is linearised where
    its profile is)."""
    a, b = states[:-1], states[1:]
    seg = b - a
    ab = np.einsum("jn,jn->j", seg, seg)
    t = np.clip(np.einsum("jn,jn->j", seg, x[None, :] - a) / np.where(ab > 0, ab, 1.0), 0.0, 1.0)
    t = np.where(ab > 0, t, 0.0)
    dist = np.einsum("jn,jn->j", x[None, :] - a - t[:, None] * seg, x[None, :] - a - t[:, None] * seg)
    j = int(np.argmin(dist))
    return float(values[j] + t[j] * (values[j + 1] - values[j]))


def observer_weights(
    scheduler: MultilinearScheduler | None,
    u: Array,
    d: Array,
    unknown: Sequence[int],
    x: Array | None = None,
    profile: Array | None = None,
) -> Array:
    """The schedule's weights at ``(L, V) = u`` and ``(F, zF) = d`` (each ``(..., 2)``): the measured
    inputs of ``d`` as the compiled observer's inputs, the unknown ones as its estimate; with
    ``profile`` (the nodes' steady states in the observer's states, a schedule that follows the
    profile), the scheduled unknown input is the one the observer's states ``x`` stand for
    (:func:`profile_value`; one point only)."""
    if scheduler is None:
        return np.ones(np.shape(u)[:-1] + (1,))
    ua, da = np.asarray(u, dtype=float), np.array(d, dtype=float)
    if profile is not None:
        if x is None or da.ndim != 1:
            raise ArgumentError("this schedule follows the estimated profile: give one point's observer states `x`")
        order = np.argsort(scheduler.points[:, 0])
        entry = scheduler.signals[0][1]
        da[list(unknown)[entry]] = profile_value(scheduler.points[order, 0], profile[order], np.asarray(x, float))
    measured = [i for i in range(len(DISTURBANCES)) if i not in unknown]
    inputs = np.concatenate([ua, da[..., measured]], axis=-1)
    return np.asarray(scheduler.weights(u=inputs, d=da[..., list(unknown)]), dtype=float)


def node_states(form: Formulation, nodes: Sequence[tuple[Array, Array]], pts: Sequence, xs: Array) -> list[Array]:
    """The steady state at each node (the region grid's own, ``pts`` and ``xs``, where the node is a
    grid point; else from the previous node's, by continuation when that fails)."""
    out: list[Array] = []
    for i, (u, d) in enumerate(nodes):
        known = [k for k, (uk, dk) in enumerate(pts) if np.allclose(uk, u) and np.allclose(dk, d)]
        if known:
            out.append(xs[known[0]])
        else:
            prev = nodes[i - 1] if i else None
            out.append(steady_state_near(form.column, u, d, prev, out[-1] if out else None))
    return out


def check_profile_schedule(names: Sequence[str] | None, unknown: Sequence[int]) -> None:
    """A schedule that follows the profile follows one unknown input alone."""
    if names is not None and len(names) == 1 and INPUT_NAMES.index(names[0]) >= 2:
        if INPUT_NAMES.index(names[0]) - 2 not in unknown:
            raise ArgumentError(
                f"`schedule_by='profile'` follows an unknown input through the estimated profile; {names[0]} is "
                "measured here (`unknown_inputs`): schedule on it with schedule_by='estimate' (it is then read "
                "from the observer's inputs)"
            )
        return
    raise ArgumentError(
        "`schedule_by='profile'` follows one unknown input through the estimated profile: pass "
        f"`schedule` naming it alone (e.g. ('zF',)), got {None if names is None else list(names)}"
    )


def assigned_points(
    pts: Sequence[tuple[Array, Array]],
    nodes: Sequence[tuple[Array, Array]],
    names: Sequence[str] | None,
    region: Region,
) -> list[list[int]]:
    """Per node, the operating points of the region's grid where that node's gain alone is in use:
    those whose scheduled inputs are the node's (every point for the one node of no schedule). A
    point between nodes runs a blend of their gains, which no node's certificate covers; it is
    left out. On a schedule over ``(L, V)`` these are the points at the node's ``(L, V)``."""
    if names is None:
        return [list(range(len(pts)))]
    cols = [INPUT_NAMES.index(n) for n in names]
    bounds = np.vstack([np.asarray(region.u, dtype=float), np.asarray(region.d, dtype=float)])[cols]
    scale = 1e-9 * np.maximum(np.maximum(bounds[:, 1] - bounds[:, 0], np.abs(bounds).max(axis=1)), 1.0)
    at = np.array([np.r_[u, d][cols] for u, d in nodes])
    out: list[list[int]] = [[] for _ in nodes]
    for i, (u, d) in enumerate(pts):
        same = np.flatnonzero(np.all(np.abs(at - np.r_[u, d][cols]) <= scale, axis=1))
        if same.size:
            out[int(same[0])].append(i)
    return out


def design_schedule(form: Formulation, region: Region, schedule: Any, points: int | None, by: str, pts: list) -> tuple:
    """``(scheduler, nodes)``: the gain schedule ``schedule`` names (None: one gain) and the ``(u, d)``
    of each of its nodes (:mod:`.schedule`; ``(L, V)`` where the region's grid has feasible
    points ``pts``); ``by``: how it follows an unknown input."""
    names = schedule_names(schedule)
    explicit = not (isinstance(schedule, str) and schedule == "u")  # "u" takes (L, V) as they come
    if by not in ("estimate", "profile"):
        raise ArgumentError(f"`schedule_by` must be 'estimate' or 'profile', got {by!r}")
    if points is not None and (names is None or not any(INPUT_NAMES.index(n) >= 2 for n in names)):
        raise ArgumentError(
            f"`schedule_points` sets the nodes along inputs of d, but the schedule ({names}) follows none: drop "
            "`schedule_points`, or name F or zF in `schedule`"
        )
    if by == "profile":
        check_profile_schedule(names, form.unknown)
    if names is None:
        return None, node_inputs(None, region, form.unknown)
    box = np.vstack([np.asarray(region.u, dtype=float), np.asarray(region.d, dtype=float)])
    # named inputs the region fixes (the default "u" takes (L, V) as they come: one node on a fixed axis)
    fixed = [n for n in names if box[INPUT_NAMES.index(n), 1] <= box[INPUT_NAMES.index(n), 0]]
    if fixed and (explicit or any(INPUT_NAMES.index(n) >= 2 for n in fixed)):
        raise ArgumentError(
            f"`schedule` names {fixed}, which the region fixes (u = {box[:2].tolist()}, d = {box[2:].tolist()}): "
            "a schedule along an input needs the region to span it"
        )
    grid = schedule_grid(names, region, points, feasible=pts)
    sched = MultilinearScheduler(grid, signals=schedule_signals(names, form.unknown))
    nodes = node_inputs(sched, region, form.unknown)
    for node in nodes:
        try:
            form.column.check_operating_point(*node)
        except PuioError as exc:
            raise DesignError(
                f"no feasible operating point of the region {node_text(node, names)} (a node of the schedule): {exc}"
            ) from None
    return sched, nodes


def node_text(node: tuple[Array, Array], names: tuple[str, ...] | None) -> str:
    """``at (L, V) = ...`` for the error messages (every scheduled input)."""
    if names is None:
        return "over the region"
    v = np.r_[node[0], node[1]]
    return "at " + ", ".join(f"{n} = {float(v[INPUT_NAMES.index(n)]):.6g}" for n in names)
