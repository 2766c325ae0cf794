"""The file format of :class:`~puio.observers.nonlinear.NonlinearObserver`, and what loading one
derives again from the rest of the file and compares (docs: "What a saved file guarantees").

Stored: the gains ``K``, ``Phi``, the Lyapunov matrix ``P``, ``E``, ``C``, ``U``, ``M``, ``d_bounds``,
the sampled decay, and a JSON ``spec`` (the column and its VLE, the reduced column, the region, the
schedule, the guarantees, the design arguments). On loading, in this order, each step bounded:

1. the sizes the spec claims are checked against :data:`LOAD_LIMITS` before any model is built;
2. ``E``, ``C``, ``U``, ``M`` and the formulation are built again from the model, the measured
   trays, the sensors' kind and the unknown inputs, and must equal the stored ones;
3. ``d_bounds`` must contain the region's ``d`` and equal the range the design arguments give;
4. the schedule's points and signals must be what the design's ``schedule`` gives over the region
   (the ``(L, V)`` of its grid by default), the certificate's kind and design-point count what the
   method gives;
5. the guarantees are checked against the gains: the gain norm recomputed, the decay and radius
   against the frozen error matrices at the schedule's nodes (and ``P`` at the middle one), and the
   sampled decay computed again at the same sampled points (a fingerprint of the gains, the model
   with its VLE constants, and the region: any change to one of them changes it).

What cannot be derived (that the gains are the design's) is checked by :func:`verify`, which
re-runs the stored design recipe (``load(..., verify=True)``).
"""

from __future__ import annotations

import itertools
import json
from typing import Any

import numpy as np

from .. import io
from .._util.validate import positive
from ..column.model import Column
from ..column.reduced import ReducedColumn
from ..column.vle import Antoine, ConstantVolatility, ModifiedRaoult, VanLaar
from ..errors import ArgumentError, PuioError
from ..systems.polytopic import MultilinearScheduler
from .certificate import sampled_decay, sampled_lyapunov_decay
from .design import design_observer
from .formulation import DISTURBANCES, formulation
from .guarantees import lyapunov_guarantees
from .nonlinear import NonlinearGuarantees, NonlinearObserver
from .region import Region, check_bounds, estimate_bounds
from .schedule import (
    assigned_points,
    check_profile_schedule,
    node_states,
    schedule_grid,
    schedule_names,
    schedule_signals,
)

__all__ = ["LOAD_LIMITS", "VERIFY_LIMIT", "to_arrays", "from_arrays", "verify"]

#: What loading a file will compute, at most: trays of the column, points per axis of the region's
#: grid, and sampled Jacobians (about 0.1 ms each on 5 trays). The steady states of the grid
#: (``grid**4``) cost about ``trays**2`` each: a file whose ``trays**2 * grid**4`` exceeds
#: ``work`` is refused before any is computed (a 2000-tray spec would keep load busy for hours).
LOAD_LIMITS = {"trays": 400, "grid": 7, "samples": 20_000, "work": 2e7}
#: Largest design :func:`verify` re-runs: ``(states + unknown inputs)**3`` times the gain nodes
#: (about 1e7 is a minute on a 2-core machine).
VERIFY_LIMIT = 2e7
_MATRICES = ("E", "C", "U", "M", "K", "Phi", "P", "d_bounds")
_ALTERED = "the file was altered or damaged after it was written"


def _vle_spec(vle: Any) -> dict:
    if isinstance(vle, ConstantVolatility):
        return {"kind": "constant_volatility", "alpha": vle.alpha}
    return {
        "kind": "modified_raoult",
        "light": [vle.light.a, vle.light.b, vle.light.c, vle.light.units],
        "heavy": [vle.heavy.a, vle.heavy.b, vle.heavy.c, vle.heavy.units],
        "van_laar": [vle.activity.a12, vle.activity.a21],
        "pressure": vle.pressure,
    }


def _vle_from_spec(spec: dict) -> Any:
    if spec["kind"] == "constant_volatility":
        return ConstantVolatility(spec["alpha"])
    return ModifiedRaoult(
        Antoine(float(spec["light"][0]), float(spec["light"][1]), float(spec["light"][2]), str(spec["light"][3])),
        Antoine(float(spec["heavy"][0]), float(spec["heavy"][1]), float(spec["heavy"][2]), str(spec["heavy"][3])),
        VanLaar(*spec["van_laar"]),
        spec["pressure"],
    )


def _column_spec(col: Column) -> dict:
    return dict(trays=col.trays, feed_tray=col.feed_tray, holdup=col.holdup, vle=_vle_spec(col.vle))


def _region_spec(reg: Region) -> dict:
    return dict(u=reg.u, d=reg.d, x=reg.x, margin=reg.margin, grid=reg.grid)


def to_arrays(obs: NonlinearObserver) -> dict[str, np.ndarray]:
    """The arrays of ``obs``'s file."""
    col, g, reg = obs.column, obs.guarantees, obs.region
    spec = dict(
        column=_column_spec(col),
        dynamic_trays=None if isinstance(obs.model, Column) else list(obs.model.dynamic_trays),
        region=_region_spec(reg),
        scheduler=None if obs.scheduler is None else dict(points=obs.scheduler.points, signals=obs.scheduler.signals),
        guarantees=dict(
            certified=g.certified,
            decay=g.decay,
            radius=g.radius,
            n_design_points=g.n_design_points,
            gain_norm=g.gain_norm,
        ),
        requested=obs.requested,
        design_time=obs.design_time,
        output=obs.output,
        formulation=obs.formulation,
        unknown_inputs=list(obs.unknown_inputs),
        reduced=None if isinstance(obs.model, Column) else dict(measured=obs.model.measured, output=obs.model.output),
    )
    return {
        **{name: np.asarray(getattr(obs, name)) for name in _MATRICES},
        **({} if obs.P_nodes is None else {"P_nodes": np.asarray(obs.P_nodes)}),
        **({} if obs.schedule_states is None else {"schedule_states": np.asarray(obs.schedule_states)}),
        "sampled_decay": g.sampled_decay,
        "spec": io.encode_json(spec),
    }


def recipe(obs: NonlinearObserver, leave_out: int | None = None) -> Any:
    """What ``obs`` was designed from, as decoded JSON: its column, region, output, formulation,
    unknown inputs and design arguments, with its sensors and their noise (sensor ``leave_out``
    dropped from them). Two observers of one recipe on sensors that differ by one give equal
    recipes when the other's is taken with that sensor left out."""
    col, reg = obs.column, obs.region
    req = dict(obs.requested)
    for key in ("measured", "noise"):
        value = req.get(key)
        if leave_out is not None and value is not None and np.ndim(value) == 1:
            req[key] = np.delete(np.asarray(value), leave_out)
    return json.loads(  # plain JSON (arrays as lists): compared with ==
        str(
            io.encode_json(
                dict(
                    column=_column_spec(col),
                    region=_region_spec(reg),
                    requested=req,
                    output=obs.output,
                    formulation=obs.formulation,
                    unknown_inputs=list(obs.unknown_inputs),
                )
            )
        )
    )


def _limits(spec: dict, n_sampled: int) -> None:
    """Refuses a spec whose checks would cost more than :data:`LOAD_LIMITS`, before building it."""
    trays, grid = spec["column"]["trays"], spec["region"]["grid"]
    for name, v in (("trays", trays), ("grid", grid)):
        if isinstance(v, bool) or not isinstance(v, int) or v < (1 if name == "trays" else 2):
            raise ArgumentError(f"the stored {name} {v!r:.40} is not an integer of the right size")
        if v > LOAD_LIMITS[name]:
            raise ArgumentError(
                f"the stored column has {name} = {v}, more than load checks ({LOAD_LIMITS[name]}; "
                "puio.observers.nonlinear_file.LOAD_LIMITS)"
            )
    work = float(trays) ** 2 * float(grid) ** 4
    if work > LOAD_LIMITS["work"]:
        raise ArgumentError(
            f"checking this file needs {grid**4} steady states of a {trays}-tray column (work {work:.3g}, limit "
            f"{LOAD_LIMITS['work']:.3g}; puio.observers.nonlinear_file.LOAD_LIMITS): refused rather than computed"
        )
    if n_sampled > LOAD_LIMITS["samples"]:
        raise ArgumentError(f"the stored sampled decay holds {n_sampled} values, more than {LOAD_LIMITS['samples']}")


def from_arrays(data: io.Stored) -> NonlinearObserver:
    """The observer of a file, every derivable part derived again and compared (module docstring)."""
    spec = data.json("spec")
    if not isinstance(spec, dict):
        raise ArgumentError(f"the array 'spec' must hold a JSON object, got {type(spec).__name__}")
    sampled = data.real("sampled_decay", ndim=1, allow_empty=True)
    _limits(spec, sampled.size)
    c = spec["column"]
    col = Column(int(c["trays"]), int(c["feed_tray"]), c["holdup"], _vle_from_spec(c["vle"]))
    red = spec.get("reduced") or {}
    model: Column | ReducedColumn = (
        col
        if spec["dynamic_trays"] is None
        else col.reduce(spec["dynamic_trays"], measured=red.get("measured"), output=red.get("output", "composition"))
    )
    r = spec["region"]
    region = Region(u=r["u"], d=r["d"], x=r["x"], margin=r["margin"], grid=int(r["grid"]))
    s = spec["scheduler"]
    sched = None if s is None else MultilinearScheduler(s["points"], signals=[tuple(v) for v in s["signals"]])
    g = spec["guarantees"]
    guar = NonlinearGuarantees(
        certified=str(g["certified"]),
        decay=float(g["decay"]),
        radius=float(g["radius"]),
        n_design_points=int(g["n_design_points"]),
        sampled_decay=sampled,
        gain_norm=float(g["gain_norm"]),
    )
    if guar.certified not in ("points", "region"):
        raise ArgumentError(f"the stored certificate kind {guar.certified!r:.40} is not 'points' or 'region'")
    arrays = {name: data.real(name, allow_empty=True) for name in _MATRICES}
    unknown = spec.get("unknown_inputs", list(DISTURBANCES))  # files written before measured inputs: both unknown
    if not isinstance(unknown, list) or not unknown or any(n not in DISTURBANCES for n in unknown):
        raise ArgumentError(f"the stored unknown inputs {unknown!r:.60} are not names among 'F' and 'zF'")
    if len(set(unknown)) != len(unknown):
        raise ArgumentError(f"the stored unknown inputs {unknown!r:.60} repeat a name")
    requested = spec["requested"]
    if not isinstance(requested, dict):
        raise ArgumentError(f"the stored design arguments must be a JSON object, got {type(requested).__name__}")
    obs = NonlinearObserver(
        model=model,
        region=region,
        scheduler=sched,
        guarantees=guar,
        requested=requested,
        design_time=positive("design_time", spec["design_time"], allow_zero=True),
        output=str(spec.get("output", "composition")),
        formulation=str(spec.get("formulation", "descriptor")),
        unknown_inputs=tuple(n for n in DISTURBANCES if n in unknown),
        P_nodes=data.real("P_nodes", ndim=3) if "P_nodes" in data else None,
        schedule_states=data.real("schedule_states", ndim=2) if "schedule_states" in data else None,
        **arrays,
    )
    _check_shapes(obs)
    _check_formulation(obs)
    _check_bounds(obs)
    nodes = _check_schedule(obs)
    _check_guarantees(obs, nodes)
    return obs


def _check_shapes(obs: NonlinearObserver) -> None:
    """A loaded observer must be consistent: shapes, U E + M C = I, gains finite."""
    if obs.output not in ("composition", "temperature") or obs.formulation not in (
        "descriptor",
        "dynamic",
        "compartment",
    ):
        raise ArgumentError(f"`path`: unknown output {obs.output!r} or formulation {obs.formulation!r}")
    if obs.formulation == "compartment" and not isinstance(obs.model, ReducedColumn):
        raise ArgumentError("`path`: a compartment observer needs its reduced column (dynamic_trays)")
    n, p, N = obs.n_observer_states, obs.C.shape[0], obs.column.trays
    if obs.formulation == "compartment" and n != len(obs.model.dynamic_trays):  # type: ignore[union-attr]
        raise ArgumentError("`path`: the stored U does not fit the dynamic trays of the stored reduced column")
    l_ = len(obs.unknown_inputs)
    shapes = {"E": (n, n), "U": (n, n), "M": (n, p), "C": (p, N), "P": (n + l_, n + l_), "d_bounds": (2, 2)}
    for name, shape in shapes.items():
        if getattr(obs, name).shape != shape:
            raise ArgumentError(f"the stored {name} has shape {getattr(obs, name).shape}, expected {shape}")
    J = obs.K.shape[0]
    if (
        obs.K.shape != (J, n, p)
        or obs.Phi.shape != (J, l_, p)
        or (obs.scheduler is not None and obs.scheduler.n_vertices != J)
    ):
        raise ArgumentError("the stored gains do not fit the stored schedule and sizes")
    for name in _MATRICES:
        if not np.all(np.isfinite(getattr(obs, name))):
            raise ArgumentError(f"the stored {name} is not finite")
    if not np.allclose(obs.U @ obs.E + obs.M @ obs.C[:, obs.form.states], np.eye(n), atol=1e-8):
        raise ArgumentError("the stored U, M do not satisfy U E + M C = I")
    Ps = [obs.P] if obs.P_nodes is None else [obs.P, *obs.P_nodes]
    if obs.P_nodes is not None and obs.P_nodes.shape != (J, n + l_, n + l_):
        raise ArgumentError(f"the stored P_nodes have shape {obs.P_nodes.shape}, expected {(J, n + l_, n + l_)}")
    if obs.P_nodes is not None and obs.guarantees.certified != "points":
        raise ArgumentError(f"the file holds a Lyapunov matrix per node, which only certify='points' has: {_ALTERED}")
    if obs.P_nodes is not None and not np.array_equal(obs.P, obs.P_nodes[J // 2]):
        raise ArgumentError(f"the stored P is not the middle node's of P_nodes: {_ALTERED}")
    for P in Ps:
        try:
            np.linalg.cholesky(0.5 * (P + P.T))
        except np.linalg.LinAlgError:
            raise ArgumentError("the stored P is not positive definite") from None
    g = obs.guarantees
    if not (np.isfinite(g.decay) and np.isfinite(g.radius) and g.radius >= 0):
        raise ArgumentError(f"the stored guarantees are not finite (decay {g.decay}, radius {g.radius})")


def _same(name: str, stored: Any, derived: Any) -> None:
    a, b = np.asarray(stored, dtype=float), np.asarray(derived, dtype=float)
    if a.shape != b.shape or not np.allclose(a, b, rtol=1e-10, atol=1e-12):
        raise ArgumentError(f"the stored {name} is not what the rest of the file gives: {_ALTERED}")


def _check_formulation(obs: NonlinearObserver) -> None:
    """``E``, ``C``, ``U``, ``M`` and the formulation's kind built again from the model and sensors."""
    req = obs.requested
    measured = req.get("measured", obs.measured)
    if "unknown_inputs" in req and tuple(req["unknown_inputs"]) != obs.unknown_inputs:
        raise ArgumentError(
            f"the stored unknown inputs {obs.unknown_inputs} differ from the design's {req['unknown_inputs']}: "
            + _ALTERED
        )
    try:
        form = formulation(
            obs.model, [int(v) for v in np.ravel(measured)], req.get("output", obs.output), obs.unknown_inputs
        )
    except PuioError as exc:
        raise ArgumentError(f"the stored model and sensors do not make an observer ({exc}): {_ALTERED}") from None
    if form.kind != obs.formulation or form.output != obs.output:
        raise ArgumentError(
            f"the stored formulation {obs.formulation!r} ({obs.output} sensors) is not what the model and sensors "
            f"give ({form.kind!r}, {form.output}): {_ALTERED}"
        )
    for name in ("E", "C", "U", "M"):
        _same(name, getattr(obs, name), getattr(form, name))


def _check_bounds(obs: NonlinearObserver) -> None:
    """``d_bounds`` holds the region's ``d`` and is the range the design arguments give."""
    b, d = obs.d_bounds, np.asarray(obs.region.d, dtype=float)
    unk = obs.unknown_index
    if np.any(b[unk, 0] > d[unk, 0]) or np.any(b[unk, 1] < d[unk, 1]):
        raise ArgumentError(
            f"the stored d_bounds {np.round(b, 6).tolist()} do not contain the region's d {d.tolist()}: {_ALTERED}"
        )
    if "dhat_bounds" in obs.requested:  # files of earlier versions do not say which range was asked
        given = obs.requested["dhat_bounds"]
        _same(
            "d_bounds", b, estimate_bounds(obs.region, None if given is None else check_bounds("dhat_bounds", given, 2))
        )


def _feasible_grid(obs: NonlinearObserver) -> list[tuple[np.ndarray, np.ndarray]]:
    pts = []
    for u, d in obs.region.operating_points():
        try:
            obs.column.check_operating_point(u, d)
        except PuioError:
            continue
        pts.append((u, d))
    if not pts:
        raise ArgumentError(f"the stored region has no feasible operating point: {_ALTERED}")
    return pts


def _check_schedule(obs: NonlinearObserver) -> list[tuple[np.ndarray, np.ndarray]]:
    """The schedule's points and signals are what the design's ``schedule`` gives over the region
    (:mod:`.schedule`); the certificate's kind and design-point count are the method's. Returns the
    ``(u, d)`` of the gain nodes."""
    req, g = obs.requested, obs.guarantees
    kind = "region" if req.get("certify") == "region" else "points"
    if g.certified != kind:
        raise ArgumentError(f"the stored certificate {g.certified!r} is not the design's ({kind!r}): {_ALTERED}")
    pts = _feasible_grid(obs)
    one = req.get("method") == "riccati" and not req.get("search_p", False)
    if kind == "region":
        if obs.scheduler is not None or obs.K.shape[0] != 1:
            raise ArgumentError(f"a certificate over the region has one gain and no schedule: {_ALTERED}")
        count = len(list(itertools.product(*np.asarray(obs.region.u), np.asarray(obs.region.d)[0])))
        return _counted(g.n_design_points, count, obs.nodes)
    try:
        names = schedule_names(req.get("schedule", None))
        points = req.get("schedule_points")
        want = None if names is None else schedule_grid(names, obs.region, points, feasible=pts)
    except PuioError as exc:
        raise ArgumentError(
            f"the stored schedule {req.get('schedule')!r:.60} is not a design's ({exc}): {_ALTERED}"
        ) from None
    if obs.scheduler is None:
        if obs.K.shape[0] != 1 or names is not None:
            raise ArgumentError(f"the stored gains have no schedule but the design had one: {_ALTERED}")
    else:
        if want is None or [tuple(s) for s in obs.scheduler.signals] != schedule_signals(names, obs.unknown_index):  # type: ignore[arg-type]
            raise ArgumentError(f"the stored schedule does not follow the inputs the design names: {_ALTERED}")
        _same("schedule points", obs.scheduler.points, want)
        _same("schedule offset", obs.scheduler.offset, np.zeros(len(names)))  # type: ignore[arg-type]
    nodes = obs.nodes
    _check_profile(obs, names, nodes)
    count = len(nodes) if one else sum(max(1, len(a)) for a in assigned_points(pts, nodes, names, obs.region))
    return _counted(g.n_design_points, count, nodes)


def _check_profile(obs: NonlinearObserver, names: tuple[str, ...] | None, nodes: list) -> None:
    """A schedule that follows the profile stores its nodes' steady states (compared with what the
    nodes give in :func:`_check_guarantees`, which solves for them); any other schedule stores none."""
    by = obs.requested.get("schedule_by", "estimate")
    if by not in ("estimate", "profile") or (by == "profile") != (obs.schedule_states is not None):
        raise ArgumentError(f"the stored schedule_states do not fit the design's schedule_by {by!r:.20}: {_ALTERED}")
    if obs.schedule_states is None:
        return
    try:
        check_profile_schedule(names, obs.unknown_index)
    except PuioError:
        raise ArgumentError(f"the stored schedule cannot follow the profile: {_ALTERED}") from None


def _counted(stored: int, count: int, nodes: list) -> list:
    """``nodes``, once the stored design-point count is the design's ``count``."""
    if stored != count:
        raise ArgumentError(f"the stored certificate counts {stored} design points, the design has {count}: {_ALTERED}")
    return nodes


def _check_guarantees(obs: NonlinearObserver, nodes: list[tuple[np.ndarray, np.ndarray]]) -> None:
    """The gain norm recomputed; the decay and radius recomputed from each node's ``P`` at its
    design Jacobians (files of earlier versions: checked against the frozen error matrices at the
    nodes); the sampled decay computed again at the design's sampled points."""
    g = obs.guarantees
    Kbar = np.concatenate([obs.K, obs.Phi], axis=1)
    true_norm = float(max(np.linalg.norm(k, 2) for k in Kbar))
    if abs(true_norm - g.gain_norm) > 1e-9 * max(1.0, true_norm):
        raise ArgumentError(
            f"the stored gain norm {g.gain_norm:.6g} is not that of the stored gains ({true_norm:.6g}): {_ALTERED}"
        )
    n, seed = obs.requested.get("n_samples", 2000), obs.requested.get("seed", 0)
    if isinstance(n, bool) or not isinstance(n, int) or not 0 <= n <= LOAD_LIMITS["samples"]:
        raise ArgumentError(f"the stored n_samples {n!r:.40} is not an integer in [0, {LOAD_LIMITS['samples']}]")
    if isinstance(seed, bool) or not isinstance(seed, int):
        raise ArgumentError(f"the stored seed {seed!r:.40} is not an integer")
    pts, xs = obs.region.steady_states(obs.column)
    tol = 1e-6 * max(1.0, g.radius)
    form = obs.form
    states = node_states(form, nodes, pts, xs)  # as the design solved for them
    if obs.schedule_states is not None:  # a schedule along the profile: its stored nodes' states
        _same("schedule_states", obs.schedule_states, np.array([x[form.states] for x in states]))
    if obs.P_nodes is not None:  # the certificate itself, recomputed
        one = obs.requested.get("method") == "riccati" and not obs.requested.get("search_p", False)
        names = schedule_names(obs.requested.get("schedule", None))
        sel_of = assigned_points(pts, nodes, names, obs.region)
        decays, radii = [], []
        for i, ((u, d), sel) in enumerate(zip(nodes, sel_of, strict=True)):
            if one or not sel:
                jac = [form.jacobians(states[i], u, d)]
            else:
                jac = [form.jacobians(xs[k], *pts[k]) for k in sel]
            lam = np.array([A - Kbar[i] @ C for A, C in jac])
            pg = lyapunov_guarantees(lam, 0.5 * (obs.P_nodes[i] + obs.P_nodes[i].T), Kbar[i : i + 1])
            decays.append(pg.decay)
            radii.append(pg.radius)
        if abs(min(decays) - g.decay) > tol or abs(max(radii) - g.radius) > tol:
            raise ArgumentError(
                f"the stored decay {g.decay:.6g} and radius {g.radius:.6g} are not what the stored gains and "
                f"Lyapunov matrices give ({min(decays):.6g}, {max(radii):.6g}): {_ALTERED}"
            )
    else:  # a necessary condition: every frozen error matrix at a node has its eigenvalues left of -decay
        for (u, d_mid), x in zip(nodes, states, strict=True):
            eig = np.linalg.eigvals(obs.error_matrix(x, u, d_mid))
            if eig.real.max() > -g.decay + tol or np.abs(eig).max() > g.radius + tol:
                raise ArgumentError(
                    f"the stored decay {g.decay:.6g} and radius {g.radius:.6g} are not what the stored gains give: "
                    f"at the steady state of u = {np.round(u, 6).tolist()}, d = {np.round(d_mid, 6).tolist()} the "
                    f"error matrix has an eigenvalue {complex(eig[np.argmax(eig.real)]):.6g} (largest modulus "
                    f"{np.abs(eig).max():.6g}): {_ALTERED}"
                )
    xb = obs.region.composition_bounds(obs.column, xs)
    if g.certified == "region":
        again = sampled_lyapunov_decay(form, Kbar[0], 0.5 * (obs.P + obs.P.T), obs.region, xb, n, seed)
    else:
        again = sampled_decay(form, Kbar, obs.scheduler, obs.region, xb, n, seed, obs.schedule_states)
    if again.shape != g.sampled_decay.shape or not np.allclose(again, g.sampled_decay, rtol=1e-9, atol=1e-12):
        raise ArgumentError(
            "the stored sampled decay is not what the stored gains, model and region give at the design's sampled "
            f"points: {_ALTERED}"
        )


def verify(obs: NonlinearObserver) -> None:
    """Re-runs the design the file records (its model, region and design arguments) and refuses
    the file unless it gives the stored gains, ``P`` and range of ``dhat``; a design larger than
    :data:`VERIFY_LIMIT` is refused before it starts."""
    req = dict(obs.requested)
    n, l_ = obs.n_observer_states, obs.n_unknown_inputs
    cost = float(n + l_) ** 3 * max(obs.K.shape[0], 1) * max(obs.guarantees.n_design_points // obs.K.shape[0], 1)
    if cost > VERIFY_LIMIT:
        raise ArgumentError(
            f"`verify`: re-running this design would cost about {cost:.3g} (limit {VERIFY_LIMIT:.3g}, "
            "puio.observers.nonlinear_file.VERIFY_LIMIT); sign the file (`key`) instead"
        )
    kw: dict[str, Any] = {
        k: req[k]
        for k in (
            "method",
            "decay",
            "radius",
            "schedule",
            "gain_bound",
            "noise",
            "sample_time",
            "process",
            "objective",
            "certify",
            "dhat_bounds",
            "search_p",
            "n_samples",
            "seed",
            "margin",
            "solver",
        )
        if k in req and req[k] is not None
    }
    if "schedule" in req:
        kw["schedule"] = req["schedule"]
    if kw.get("method") == "riccati":
        kw.pop("radius", None), kw.pop("gain_bound", None)
    if kw.get("certify") == "region":
        kw.pop("schedule", None)
    again = design_observer(
        obs.model,
        region=obs.region,
        measured=[int(v) for v in np.ravel(req.get("measured", obs.measured))],
        output=obs.output,
        unknown_inputs=obs.unknown_inputs,
        **kw,
    )
    io.check_redesign(obs, again, ("K", "Phi", "P", "d_bounds"))


io.register("NonlinearObserver", NonlinearObserver, to_arrays, from_arrays, verify)
