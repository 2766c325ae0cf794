"""The designs of the nonlinear observer over a :class:`~puio.observers.region.Region`, one function
per method (:data:`METHODS`, :data:`REGION_METHODS`), each with only its own parameters; the front
:func:`puio.observers.design.design_nonlinear_observer` routes ``method`` and ``certify`` to them,
as :func:`puio.design_observer` does for a column model.

What each certifies (the nonlinear observer's page of the docs, docs/nonlinear-observer.md):

* :func:`design_nonlinear_riccati` (``method="riccati"``, the default) and
  :func:`design_nonlinear_lmi` (``method="lmi"``), both ``certify="points"``: gains computed at the
  Jacobians of the steady states of a grid over the region (by the Kalman-filter Riccati equation,
  or by LMI (24) with the disk), scheduled over the known inputs ``(L, V)``; a Lyapunov matrix per
  grid point certifies the frozen error dynamics there, and the guarantees also report the frozen
  decay at Jacobians sampled across the region's box of states and inputs.
* :func:`design_nonlinear_region` (``method="lmi", certify="region"``): one gain and one Lyapunov
  matrix over a polytope that contains every Jacobian of the region (vertices in the flows, the
  S-procedure with a diagonal multiplier over the per-tray VLE slopes and composition terms):
  certified for every trajectory that stays in the region. Feasible for small regions and low
  decay rates; on the reproduce box it is not (the VLE slopes swing too much), and the error says
  so.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._util.validate import as_array, integer, positive
from ..column.model import Column
from ..column.reduced import ReducedColumn
from ..errors import ArgumentError, DesignError
from .certificate import MAX_REGION_STATES, design_over_region, points_observer
from .formulation import DISTURBANCES, Formulation, formulation, unknown_inputs
from .identifiable import check_identifiable
from .lmi import certify_decay, check_solver, noise_covariance, solve_observer_lmi
from .nonlinear import NonlinearObserver
from .region import Region, estimate_bounds
from .riccati import riccati_certificate, riccati_gain
from .schedule import assigned_points, design_schedule, node_states, node_text, schedule_names

__all__ = ["METHODS", "REGION_METHODS", "design_nonlinear_riccati", "design_nonlinear_lmi", "design_nonlinear_region"]

Array = NDArray[np.float64]


def _sensor_hint(form: Formulation) -> str:
    """What to try when the sensors do not see the unknown inputs (or cannot tell them apart)."""
    if len(form.unknown) == 1:
        return f": the sensors may not see {DISTURBANCES[form.unknown[0]]} (puio.sensor_layout ranks trays that do)"
    return ": the sensors may not tell F from zF (one sensor never can; puio.sensor_layout ranks trays that do)"


def _common(
    model: Any, region: Any, schedule: Any, decay: Any, n_samples: Any, measured: Any, output: Any, unknown: Any
) -> tuple[float, int, Formulation, tuple[str, ...] | None]:
    """The checks every design makes; ``(decay, n_samples, formulation, scheduled inputs)``."""
    if not isinstance(model, (Column, ReducedColumn)):
        raise ArgumentError(f"`model` must be a puio.Column or ReducedColumn, got {type(model).__name__}")
    if not isinstance(region, Region):
        raise ArgumentError(f"`region` must be a puio.Region, got {type(region).__name__}")
    names = schedule_names(schedule)
    sigma = positive("decay", decay, allow_zero=True)
    n_samples = integer("n_samples", n_samples, minimum=0)
    return sigma, n_samples, formulation(model, measured, output, unknown_inputs(unknown)), names


def form_unknown(form: Formulation) -> tuple[str, ...]:
    """The names of the unknown inputs of ``form``."""
    return tuple(DISTURBANCES[i] for i in form.unknown)


def _stack(pairs: list[tuple[Array, Array]]) -> tuple[Array, Array]:
    """``(Abar (J, na, na), Cbar (J, p, na))`` from per-point pairs."""
    return np.array([a for a, _ in pairs]), np.array([c for _, c in pairs])


def design_nonlinear_riccati(
    model: Column | ReducedColumn,
    *,
    region: Region,
    decay: float = 0.0,
    noise: float | ArrayLike = 1e-3,
    sample_time: float = 1.0,
    process: tuple[float, float, float] = (1e-6, 1e-2, 1e-4),
    measured: Sequence[int] | None = None,
    output: str | None = None,
    unknown_inputs: Sequence[str] = DISTURBANCES,
    schedule: str | Sequence[str] | None = "u",
    schedule_points: int | None = None,
    schedule_by: str = "estimate",
    dhat_bounds: ArrayLike | None = None,
    search_p: bool = False,
    solver: str = "CLARABEL",
    n_samples: int = 2000,
    seed: int = 0,
) -> NonlinearObserver:
    """The nonlinear observer with Kalman gains (``method="riccati"``): at each point, the
    steady-state Kalman gain of the augmented Jacobian (states plus random-walk unknown inputs),
    with the measurement ``noise`` and the ``process`` intensities; well damped, and it weighs
    noise.

    The gains are computed at the Jacobians of the steady states of the region's grid: one gain per
    ``(L, V)`` point of the grid (``schedule="u"``, blended multilinearly in ``(L, V)`` while running,
    as an extended Kalman filter's gain follows the operating point), one per node along the inputs
    ``schedule`` names (an unknown input followed through its estimate or the estimated profile,
    ``schedule_by``), or one gain for all (``schedule=None``). Either way the certificate holds at
    those points (frozen error dynamics), not for the nonlinear error dynamics between them:
    :attr:`NonlinearObserver.guarantees` says so and reports the frozen decay at Jacobians sampled
    across the region's box of states and inputs.

    Parameters
    ----------
    model : Column or ReducedColumn
        The nonlinear model the observer runs.
    region : Region
        Inputs, unknown inputs and compositions the gains are designed for.
    decay : float
        A prescribed degree of stability (the Riccati equation of ``Abar + decay I``; 0 by default:
        large values give large gains).
    noise : float or array_like
        Standard deviation of the measurement noise of one sample, one value or one per output
        (mole fraction, or the temperature unit for temperature sensors).
    sample_time : float
        The sampling period of the measurements (min); the continuous-time measurement-noise
        intensity is ``noise**2 * sample_time`` (what a discrete Kalman filter sampling at that
        period assumes).
    process : (float, float, float)
        Intensities of the process noise on the states, of the random walk of ``F`` and of that of
        ``zF`` (per minute; that of a measured input is not used).
    measured : sequence of int, optional
        Measured trays (from 1); default the reduced column's ``measured`` trays (else its
        algebraic trays). Any few trays work: a full ``Column`` is observed with every tray a state,
        a reduced column whose unmeasured trays are algebraic as a compartment model (those trays
        eliminated inside the observer's model).
    output : {"composition", "temperature"}, optional
        What the sensors read; default the reduced column's ``output`` (else ``"composition"``).
        Temperatures are bubble points in the unit of the VLE's Antoine constants (degC for
        :func:`puio.ethanol_water`), and ``noise`` is then in that unit too.
    unknown_inputs : sequence of {"F", "zF"}
        The inputs of ``d = (F, zF)`` the observer estimates (default both); the others are
        measured and given to the observer as inputs (:attr:`NonlinearObserver.unknown_inputs`):
        ``("zF",)`` for a column whose feed flow is metered.
    schedule : "u", sequence of {"L", "V", "F", "zF"}, or None
        The inputs the gains follow (:mod:`puio.observers.schedule`): ``"u"`` (``(L, V)``), any of
        ``L``, ``V``, ``F``, ``zF`` (an unknown one through the observer's own estimate of it: where
        the profile moves far with it, e.g. ``("zF",)`` on a column whose front crosses the sensors),
        or one gain for the region (None).
    schedule_points : int, optional
        Nodes along each scheduled input of ``d`` (default the region's ``grid``; ``(L, V)`` always
        on the region's grid).
    schedule_by : {"estimate", "profile"}
        How a scheduled unknown input is followed: through the observer's estimate of it, or
        through the estimated profile (the value whose steady state is nearest the estimated tray
        compositions, between two nodes; one scheduled input only). A column whose front lags its
        feed by hundreds of minutes needs ``"profile"``: the gains of the steady state its profile
        looks like.
    dhat_bounds : array_like, shape (2, 2), optional
        The range the unknown-input estimate is held in (no wind-up past it); default the region's
        ``d`` widened by its width (at least 25 % of its centre) on each side, ``zF`` within [0, 1].
    search_p : bool
        Certify each gain at every Jacobian of its ``(L, V)`` point over the grid of ``d``, with
        the Lyapunov matrix of largest decay found by an LMI in ``P`` (bisection; a few seconds on 5
        trays). By default each gain is certified at the Jacobian it was computed at, by its
        Riccati solution ``S^-1``.
    solver : str
        ``search_p``: the cvxpy SDP solver.
    n_samples : int
        Jacobians sampled across the region to report the frozen decay there.
    seed : int
        Seed of those samples.

    Returns
    -------
    NonlinearObserver

    Raises
    ------
    DesignError
        Before solving: both ``F`` and ``zF`` unknown where the sensors cannot tell them apart
        (:func:`puio.observability_report` at the region's centre finds them nearly collinear; the
        error gives its verdict and the way out). After: the Riccati equation has no stabilising
        solution, or the gains do not make the error dynamics decay at a design point (saying
        where).

    Examples
    --------
    >>> import puio
    >>> col = puio.Column(5, 3, [0.073, 0.1, 0.69, 0.1, 189.4], puio.ethanol_water())
    >>> region = puio.Region(u=[(1.10, 1.25), (1.62, 1.76)], d=[(1.0, 1.0), (0.5, 0.5)])
    >>> obs = design_nonlinear_riccati(col.reduce(), region=region, n_samples=100)
    >>> obs.guarantees.certified, obs.K.shape, obs.decay > 0
    ('points', (9, 5, 2), True)
    """
    t0 = time.perf_counter()
    sigma, n_samples, form, names = _common(model, region, schedule, decay, n_samples, measured, output, unknown_inputs)
    n, p = form.U.shape[0], form.C.shape[0]
    std = as_array("noise", noise)
    std = np.full(p, float(std)) if std.ndim == 0 else std
    if std.shape != (p,) or np.any(std <= 0):
        raise ArgumentError(f"`noise` must be one standard deviation > 0 or {p} of them (one per output)")
    check_identifiable(form, region, float(np.mean(std)))
    q = as_array("process", process, shape=(3,))
    if np.any(q < 0):
        raise ArgumentError(f"`process` intensities must be >= 0, got {q.tolist()}")
    h = positive("sample_time", sample_time)
    Q, R = np.diag(np.r_[np.full(n, q[0]), q[1:][list(form.unknown)]]), np.diag(std**2 * h)
    d_bounds = estimate_bounds(region, dhat_bounds)
    pts, xs = region.steady_states(form.column)
    xb = region.composition_bounds(form.column, xs)
    sched, nodes = design_schedule(form, region, schedule, schedule_points, schedule_by, pts)
    sel_of = assigned_points(pts, nodes, names, region)
    states = node_states(form, nodes, pts, xs)
    designs = []
    for (un, dn), xn, sel in zip(nodes, states, sel_of, strict=True):
        # the gain at the Jacobian of the node's steady state (its unscheduled inputs at the region's centre)
        Ac, Cc = form.jacobians(xn, un, dn)
        try:
            Kb, S = riccati_gain(Ac, Cc, Q, R, sigma)
        except (np.linalg.LinAlgError, ValueError) as exc:
            raise DesignError(
                f"the Riccati equation of the observer has no stabilising solution {node_text((un, dn), names)} "
                f"({exc}){_sensor_hint(form)}, or `noise` and `process` are out of scale with each other"
            ) from None
        P = riccati_certificate(Ac, Cc, Kb, S, hint=_sensor_hint(form))
        if search_p and sel:  # one Lyapunov matrix for this gain at every Jacobian where it is in use
            Abar, Cbar = _stack([form.jacobians(xs[i], *pts[i]) for i in sel])
            _, Pc = certify_decay(Abar - Kb[None] @ Cbar, solver=solver, iters=6)
            P = P if Pc is None else Pc
        else:  # the Riccati solution certifies the gain at the Jacobian it was computed at
            Abar, Cbar = Ac[None], Cc[None]
        designs.append((Kb, P, Abar, Cbar))
    requested = dict(
        method="riccati",
        decay=sigma,
        radius=None,
        schedule=schedule if names is None or isinstance(schedule, str) else list(names),
        schedule_points=schedule_points,
        schedule_by=schedule_by,
        gain_bound=None,
        measured=form.C.argmax(1) + 1,
        output=form.output,
        noise=std,
        sample_time=h,
        process=q,
        unknown_inputs=form_unknown(form),
        dhat_bounds=None if dhat_bounds is None else d_bounds.tolist(),
        search_p=bool(search_p),
        solver=solver,
        n_samples=n_samples,
        seed=int(seed),
    )
    return points_observer(
        form,
        region,
        xb,
        designs,
        scheduler=sched,
        profile=None if schedule_by == "estimate" else np.array([x[form.states] for x in states]),
        asked=None,
        d_bounds=d_bounds,
        n_samples=n_samples,
        seed=seed,
        requested=requested,
        t0=t0,
    )


def design_nonlinear_lmi(
    model: Column | ReducedColumn,
    *,
    region: Region,
    decay: float = 0.0,
    radius: float | None = None,
    gain_bound: float | None = None,
    objective: str = "trace",
    noise: float | ArrayLike = 1e-3,
    measured: Sequence[int] | None = None,
    output: str | None = None,
    unknown_inputs: Sequence[str] = DISTURBANCES,
    schedule: str | Sequence[str] | None = "u",
    schedule_points: int | None = None,
    schedule_by: str = "estimate",
    dhat_bounds: ArrayLike | None = None,
    margin: float = 1e-6,
    solver: str = "CLARABEL",
    solver_options: dict | None = None,
    n_samples: int = 2000,
    seed: int = 0,
) -> NonlinearObserver:
    """The nonlinear observer with LMI gains (``method="lmi"``, ``certify="points"``): LMI (24) with
    the disk of ``radius``, a certified ``decay`` with one Lyapunov matrix over every ``d`` of the
    grid at each ``(L, V)`` point (trace(P) minimised; large gains at large decays).

    The gains are scheduled over ``(L, V)`` and certified at the steady states of the region's grid,
    as those of :func:`design_nonlinear_riccati`.

    Parameters
    ----------
    model : Column or ReducedColumn
        The nonlinear model the observer runs.
    region : Region
        Inputs, unknown inputs and compositions the gains are designed for.
    decay : float
        The decay rate to certify (1/min).
    radius : float, optional
        Pole-disk radius (bounds the observer's speed, so RK4 steps stay large).
    gain_bound : float, optional
        Bound on the gain norm (see :mod:`puio.observers.lmi`).
    objective : {"trace", "h2", "hinf"}
        What the LMI minimises (as in :func:`puio.observers.pi_design.design_lpv_lmi`;
        ``"h2"``/``"hinf"`` weigh the measurement ``noise`` to ``dhat``).
    noise : float or array_like
        ``objective="h2"``/``"hinf"``: the noise weighting (a standard deviation, one per output,
        or a covariance matrix).
    measured : sequence of int, optional
        Measured trays (from 1), as for :func:`design_nonlinear_riccati`.
    output : {"composition", "temperature"}, optional
        What the sensors read, as for :func:`design_nonlinear_riccati`.
    unknown_inputs : sequence of {"F", "zF"}
        The inputs estimated, the others measured, as for :func:`design_nonlinear_riccati`.
    schedule : "u", sequence of {"L", "V", "F", "zF"}, or None
        The inputs the gains follow, as for :func:`design_nonlinear_riccati`.
    schedule_points : int, optional
        Nodes along each scheduled input of ``d``, as for :func:`design_nonlinear_riccati`.
    schedule_by : {"estimate", "profile"}
        How a scheduled unknown input is followed, as for :func:`design_nonlinear_riccati`.
    dhat_bounds : array_like, shape (2, 2), optional
        The range the unknown-input estimate is held in, as for :func:`design_nonlinear_riccati`.
    margin : float
        Margin of the strict LMIs.
    solver : str
        cvxpy SDP solver.
    solver_options : dict, optional
        Passed to the solver.
    n_samples : int
        Jacobians sampled across the region to report the frozen decay there.
    seed : int
        Seed of those samples.

    Returns
    -------
    NonlinearObserver

    Raises
    ------
    DesignError
        Before solving: both unknown inputs indistinguishable at the region's centre (as for
        :func:`design_nonlinear_riccati`). After: the LMIs are infeasible (saying where), or the
        recomputed guarantees fail.
    """
    t0 = time.perf_counter()
    sigma, n_samples, form, names = _common(model, region, schedule, decay, n_samples, measured, output, unknown_inputs)
    solver_options = check_solver(solver, solver_options)
    r = None if radius is None else positive("radius", radius)
    if objective not in ("trace", "h2", "hinf"):
        raise ArgumentError(f"`objective` must be 'trace', 'h2' or 'hinf', got {objective!r}")
    cov = None if objective == "trace" else noise_covariance(noise, form.C.shape[0])
    check_identifiable(form, region, None)
    d_bounds = estimate_bounds(region, dhat_bounds)
    pts, xs = region.steady_states(form.column)
    xb = region.composition_bounds(form.column, xs)
    sched, nodes = design_schedule(form, region, schedule, schedule_points, schedule_by, pts)
    sel_of = assigned_points(pts, nodes, names, region)
    states = node_states(form, nodes, pts, xs) if not all(sel_of) or schedule_by == "profile" else None
    designs = []
    for k, (node, sel) in enumerate(zip(nodes, sel_of, strict=True)):
        where = node_text(node, names)
        # the Jacobians where the node's gain is in use (its own, when no grid point is nearest it)
        jac = [form.jacobians(xs[i], *pts[i]) for i in sel] if sel else [form.jacobians(states[k], *node)]  # type: ignore[index]
        Abar, Cbar = _stack(jac)
        res = solve_observer_lmi(
            Abar,
            Cbar,
            decay=sigma,
            radius=r,
            gain_bound=gain_bound,
            margin=margin,
            solver=solver,
            solver_options=solver_options,
            common_gain=True,
            objective=objective,
            M=form.M,
            noise=None if cov is None else cov / np.max(cov),
        )
        if res.P is None or res.Kbar is None:
            raise DesignError(
                f"no Lyapunov matrix {where} ({len(jac)} Jacobians at steady states) for decay {sigma}"
                + ("" if r is None else f" and radius {r}")
                + f" (solver: {res.status}); try a lower decay, a larger radius, a smaller region of d"
                + (", or schedule='u' (a gain per operating point)" if names is None else "")
                + ", or method='riccati'"
            )
        designs.append((res.Kbar[0], res.P, Abar, Cbar))
    requested = dict(
        method="lmi",
        decay=sigma,
        radius=r,
        schedule=schedule if names is None or isinstance(schedule, str) else list(names),
        schedule_points=schedule_points,
        schedule_by=schedule_by,
        gain_bound=gain_bound,
        measured=form.C.argmax(1) + 1,
        output=form.output,
        unknown_inputs=form_unknown(form),
        dhat_bounds=None if dhat_bounds is None else d_bounds.tolist(),
        margin=margin,
        solver=solver,
        n_samples=n_samples,
        seed=int(seed),
    )
    if cov is not None:
        requested.update(objective=objective, noise=cov)
    return points_observer(
        form,
        region,
        xb,
        designs,
        scheduler=sched,
        profile=None if schedule_by == "estimate" else np.array([x[form.states] for x in states]),  # type: ignore[union-attr]
        asked=(sigma, r),
        d_bounds=d_bounds,
        n_samples=n_samples,
        seed=seed,
        requested=requested,
        t0=t0,
    )


def design_nonlinear_region(
    model: Column | ReducedColumn,
    *,
    region: Region,
    decay: float = 0.0,
    radius: float | None = None,
    measured: Sequence[int] | None = None,
    output: str | None = None,
    unknown_inputs: Sequence[str] = DISTURBANCES,
    schedule: None = None,
    dhat_bounds: ArrayLike | None = None,
    margin: float = 1e-6,
    solver: str = "CLARABEL",
    solver_options: dict | None = None,
    n_samples: int = 2000,
    seed: int = 0,
) -> NonlinearObserver:
    """The nonlinear observer certified over its whole region (``method="lmi", certify="region"``):
    one gain by LMI with one Lyapunov matrix over a polytope that contains every Jacobian of the
    region (vertices in the flows ``L``, ``V``, ``F``; the S-procedure with a diagonal multiplier
    over the VLE slopes of the trays and the composition-dependent column of ``J_d``): certified for
    every trajectory that stays in the region.

    Composition sensors with every algebraic tray measured (the descriptor formulation) only, up to
    ``MAX_REGION_STATES`` (15) states.

    Parameters
    ----------
    model : Column or ReducedColumn
        The nonlinear model the observer runs.
    region : Region
        Inputs, unknown inputs and compositions the certificate covers.
    decay : float
        The decay rate to certify (1/min).
    radius : float, optional
        Pole-disk radius.
    measured : sequence of int, optional
        Measured trays (from 1), as for :func:`design_nonlinear_riccati`.
    output : {"composition", "temperature"}, optional
        What the sensors read (compositions only here).
    unknown_inputs : sequence of {"F", "zF"}
        The inputs estimated, the others measured, as for :func:`design_nonlinear_riccati`.
    schedule : None
        One gain over the region (the only choice; taken so that a call can spell it out).
    dhat_bounds : array_like, shape (2, 2), optional
        The range the unknown-input estimate is held in; the polytope covers it.
    margin : float
        Margin of the strict LMIs.
    solver : str
        cvxpy SDP solver.
    solver_options : dict, optional
        Passed to the solver.
    n_samples : int
        Jacobians sampled across the region at which the Lyapunov decay is checked and reported.
    seed : int
        Seed of those samples.

    Returns
    -------
    NonlinearObserver

    Raises
    ------
    DesignError
        No such Lyapunov matrix exists (wide regions, fast decays; saying what to relax), the model
        is too large for the SDP, or a sampled Jacobian breaks the certificate.
    """
    t0 = time.perf_counter()
    sigma, n_samples, form, names = _common(model, region, schedule, decay, n_samples, measured, output, unknown_inputs)
    solver_options = check_solver(solver, solver_options)
    r = None if radius is None else positive("radius", radius)
    if schedule is not None:
        raise ArgumentError("certify='region' designs one gain by LMI: pass method='lmi' and schedule=None")
    if form.kind != "descriptor":
        raise ArgumentError(
            "certify='region' covers composition sensors with every algebraic tray measured (the descriptor "
            f"formulation); this layout is the {form.kind!r} formulation ({form.output} sensors): use "
            "certify='points'"
        )
    n = form.U.shape[0]
    if n > MAX_REGION_STATES:
        raise DesignError(
            f"certify='region' is offered up to {MAX_REGION_STATES} states, the model has {n}: its LMI has "
            "one multiplier per tray at each of 8 flow vertices, and the SDP outgrows memory (11 trays: "
            "11 s and 0.3 GB; 21 trays: over 5 GB); use certify='points'"
        )
    check_identifiable(form, region, None)
    d_bounds = estimate_bounds(region, dhat_bounds)
    pts, xs = region.steady_states(form.column)
    xb = region.composition_bounds(form.column, xs)
    obs = design_over_region(form, region, xb, d_bounds, sigma, r, margin, solver, solver_options, n_samples, seed, t0)
    obs.requested.update(
        dhat_bounds=None if dhat_bounds is None else d_bounds.tolist(),
        schedule=None,
        margin=margin,
        solver=solver,
        n_samples=n_samples,
        seed=int(seed),
    )
    return obs


#: The design of each ``method`` with ``certify="points"`` (the default).
METHODS: dict[str, Callable[..., NonlinearObserver]] = {
    "riccati": design_nonlinear_riccati,
    "lmi": design_nonlinear_lmi,
}

#: The design of each ``method`` with ``certify="region"``.
REGION_METHODS: dict[str, Callable[..., NonlinearObserver]] = {"lmi": design_nonlinear_region}
