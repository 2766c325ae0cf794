"""``puio reproduce``: the paper's section IV scenario as figures and a metrics file.

Three plants are used, and ``metrics.json`` says which plant and which observer made each figure:

* **The paper's nonlinear column** (:func:`puio.examples.paper_column`: the 5-tray ethanol–water
  column whose K-value form at the decoded points is the printed matrices) is the plant of
  Figs. 2–6, as the paper says of its figures: Fig. 3 compares it in open loop with the paper's
  LPV model (:func:`puio.examples.paper_absolute`), puio's own LPV model (steady-state Jacobians
  at the corners of the same (L, V) box) and the reduced (DAE) model; Figs. 4–6 run the paper's
  LPV observer (decay 0.2, radius 30, trace(P)) and, beside it, the nonlinear observer
  (``design_observer(reduced_column, region=...)``) on it. Inputs: :data:`puio.examples.PAPER_SCENARIO`
  (absolute (L, V)), F = 1 with the 0.08 pulse on 120 <= t <= 140 min, zF = 0.47.
* **The paper's printed LPV model** (:func:`puio.examples.paper`, deviation variables) as the
  plant of its own observer: Fig. 9 (the method on its own model, exact to rounding).
* **puio's own 5-tray column** (F = 1, zF = 0.5, a box where its linearisations behave): Fig. 7
  (the observer of its own 3x3 LPV model) and Fig. 8 (nonlinear vs LPV observer, operating point moving).

Each study is one function below: it builds its plant, observers and runs, writes its figures (drawn by
:mod:`.figures`) and returns its section of ``metrics.json`` (the numbers of :mod:`.metrics`);
:func:`reproduce` runs them in turn and writes the file.
"""

from __future__ import annotations

import json
import time
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from .._util.files import atomic_write_text, output_folder
from .._util.validate import positive
from ..column.model import Column
from ..column.vle import ethanol_water
from ..errors import InternalError, PlausibilityWarning
from ..observers.design import design_observer
from ..observers.nonlinear import Region
from ..observers.pi import PIObserver
from ..simulation.loop import simulate
from ..simulation.result import SimulationResult
from . import examples as ex
from . import figures
from .compare import compare_models
from .figures import FigureRecord
from .metrics import closing_note, estimation_metrics, observer_metrics, relative_to, true_errors

__all__ = [
    "reproduce",
    "paper_column_open_loop",
    "paper_column_observers",
    "paper_lpv_as_plant",
    "own_column_lpv_observer",
    "own_column_nonlinear_observer",
    "own_column",
    "OWN_BOX",
    "OWN_SCENARIO",
    "PAPER_BOX",
    "PAPER_D0",
]

#: Grid of operating points (L, V) of puio's own column model (3 x 3, F = 1, zF = 0.5).
OWN_BOX = ((1.10, 1.175, 1.25), (1.62, 1.69, 1.76))
#: The operating-point programme of the own column, inside :data:`OWN_BOX`.
#: (half the box: further out the slow reboiler keeps the state far from the equilibria the
#: u-scheduled local models assume, and the LPV error grows to 0.1).
OWN_SCENARIO = ex.PaperScenario(levels=((1.14, 1.655), (1.21, 1.655), (1.21, 1.725), (1.14, 1.725), (1.175, 1.69)))
#: Operating point of Fig. 7: the centre of the grid (a grid point, where the LPV model is exact).
OWN_CENTRE = (1.175, 1.69)
#: The unknown inputs (F, zF) of the own column without the pulse.
OWN_D0 = (1.0, 0.5)
#: The paper's (L, V) box (the corners of its vertices) and the disturbance of its decoded points.
PAPER_BOX = ((0.9468, 1.3154), (1.5668, 1.9354))
PAPER_D0 = (1.0, 0.47)
PAPER_DESIGN: dict[str, Any] = dict(decay=0.2, radius=30.0)
#: The noise-aware design of the paper's LPV model: a slower decay (0.05) with the H2 norm from
#: output noise to dhat as the objective and the gains bounded, so that dhat is less noisy.
NOISE_DESIGN: dict[str, Any] = dict(decay=0.05, radius=30.0, objective="h2", noise=1e-3, gain_bound=20.0)
OWN_DESIGN: dict[str, Any] = dict(decay=0.04, radius=20.0)
#: The nonlinear observer of Figs. 4-6 and 8 (Kalman gains; ``design_observer`` on the reduced column).
NONLINEAR_DESIGN: dict[str, Any] = dict(method="riccati", noise=1e-3, process=(1e-6, 1e-2, 1e-4))

#: Progress messages: ``print``, or a function that drops them.
Say = Callable[..., Any]


def _record_every(dt: float) -> int:
    """Steps between recorded samples: one sample per 0.1 min."""
    return max(1, int(round(0.1 / dt)))


def _run_info(res: SimulationResult, dt: float) -> dict[str, Any]:
    info = dict(dt=dt, steps=res.info["n_steps"], run_time_s=res.info["run_time"])
    counts = {k: v for k, v in res.info.get("flag_counts", {}).items() if v}
    if counts:  # recorded samples carrying each plausibility flag (puio.online.flags.Flag)
        info["flag_counts"] = counts
    return info


def _simulate(say: Say, name: str, *args: Any, **kwargs: Any) -> SimulationResult:
    """:func:`puio.simulate`, its plausibility warning said as a note: the scenarios take F outside
    the observers' design point on purpose (the unknown-input pulse; the regions hold d at its
    nominal value), so the estimates there are flagged ``OUTSIDE_REGION`` (counted in
    metrics.json) without being wrong."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", PlausibilityWarning)
        res = simulate(*args, **kwargs)
    for w in caught:
        if not issubclass(w.category, PlausibilityWarning):
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    outside = res.info.get("flag_counts", {}).get("OUTSIDE_REGION", 0)
    if outside:
        say(
            f"{name}: F-hat is off the design region's d on {outside} of {res.t.size} samples (the region holds d "
            "at its nominal value, so any F-hat off it counts, the pulse's among them: expected; in metrics.json)"
        )
    return res


def paper_column_open_loop(dt: float, figs: FigureRecord, say: Say) -> dict[str, Any]:
    """Fig. 3: the paper's nonlinear column in open loop against the paper's LPV model, puio's own
    LPV model (steady-state Jacobians at the corners of the paper's box) and the reduced model;
    and how the column's K-value form and Jacobians compare with the printed vertices.

    Parameters
    ----------
    dt : float
        RK4 step (min).
    figs : FigureRecord
        Where Fig. 3 is written.
    say : callable
        Progress messages.

    Returns
    -------
    dict
        The ``paper_column_open_loop`` section of ``metrics.json``.
    """
    sc, k = ex.PAPER_SCENARIO, _record_every(dt)
    reduced = ex.paper_column().reduce()
    paper_lpv = ex.paper_absolute()
    own_lpv = reduced.polytope(L=PAPER_BOX[0], V=PAPER_BOX[1], d=PAPER_D0)
    cmp_paper = compare_models(reduced, paper_lpv, t_end=sc.t_end, dt=dt, u=sc.absolute, d=PAPER_D0, record_every=k)
    cmp_own = compare_models(reduced, own_lpv, t_end=sc.t_end, dt=dt, u=sc.absolute, d=PAPER_D0, record_every=k)
    printed = ex.paper(corrected=True)
    kform, jac = [], []
    for i, (x, u, d) in enumerate(ex.paper_points()):
        A, B, R = reduced.kvalue_form(x, u, d)
        kform.append(
            dict(
                A=float(np.abs(A - printed.A[i]).max()),
                B=float(np.abs(B - printed.B[i]).max()),
                R=float(np.abs(R - printed.R[i]).max()),
            )
        )
        jac.append(float(np.abs(reduced.balance_jacobian(x, u, d) - printed.A[i]).max()))
    section = dict(
        plant="the paper's nonlinear column (examples.paper_column: 5 trays, ethanol-water, pressure "
        f"{ex.PAPER_PRESSURE} mmHg fitted), F = 1, zF = 0.47, (L, V) of PAPER_SCENARIO",
        models=dict(
            paper_lpv="the printed matrices (B4[4,2] corrected) with affine terms from the decoded points "
            "(examples.paper_absolute)",
            own_lpv="puio's steady-state Jacobians at the 4 corners of the paper's (L, V) box (ReducedColumn.polytope)",
            reduced="the reduced DAE column (condenser, feed tray, reboiler dynamic)",
        ),
        rms=dict(paper_lpv=cmp_paper.rms["lpv"], own_lpv=cmp_own.rms["lpv"], reduced=cmp_paper.rms["reduced"]),
        peak=dict(paper_lpv=cmp_paper.peak["lpv"], own_lpv=cmp_own.peak["lpv"], reduced=cmp_paper.peak["reduced"]),
        kvalue_form_vs_printed_vertices=kform,
        jacobian_vs_printed_A=jac,
    )
    figs.save(
        "fig3",
        figures.fig3_nonlinear_vs_lpv(cmp_paper, cmp_own),
        "fig3_nonlinear_vs_lpv.png",
        dict(plant="paper_column (nonlinear)", models=["paper_lpv", "own_lpv", "reduced"], observer=None),
    )
    say(f"paper column: fig 3 done (LPV RMS: paper's {cmp_paper.rms['lpv']:.3g}, puio's {cmp_own.rms['lpv']:.3g})")
    return section


def paper_column_observers(dt: float, figs: FigureRecord, say: Say) -> dict[str, Any]:
    """Figs. 2 and 4-6: three observers on the paper's nonlinear column with the pulse in F: the
    paper's LPV observer, a noise-aware LPV observer of the same model and the nonlinear observer
    running the reduced column.

    Parameters
    ----------
    dt : float
        RK4 step (min).
    figs : FigureRecord
        Where Figs. 2, 4, 5 and 6 are written.
    say : callable
        Progress messages.

    Returns
    -------
    dict
        The ``paper_column_observers`` section of ``metrics.json``.
    """
    sc, k, pulse = ex.PAPER_SCENARIO, _record_every(dt), ex.PAPER_PULSE
    column = ex.paper_column()
    reduced = column.reduce()
    paper_lpv = ex.paper_absolute()
    lpv_obs = design_observer(paper_lpv, **PAPER_DESIGN)
    quiet_obs = design_observer(paper_lpv, **NOISE_DESIGN)
    region = Region(u=list(PAPER_BOX), d=[PAPER_D0[:1] * 2, PAPER_D0[1:] * 2])
    nl_obs = design_observer(reduced, region=region, **NONLINEAR_DESIGN)
    d_abs = lambda t: [PAPER_D0[0] + pulse(t), PAPER_D0[1]]  # noqa: E731
    runs: dict[str, SimulationResult] = {}
    section: dict[str, Any] = {}
    for name, o, what in (
        ("paper_lpv_observer", lpv_obs, "the paper's LPV observer (LMI (24), trace(P), decay 0.2, radius 30)"),
        ("noise_aware_lpv_observer", quiet_obs, "the LPV observer of the paper's model, objective='h2' at decay 0.05"),
        ("nonlinear_observer", nl_obs, "the nonlinear PI observer (reduced paper column, Kalman gains over the box)"),
    ):
        r = _simulate(say, name, column, o, t_end=sc.t_end, dt=dt, u=sc.absolute, d=d_abs, record_every=k)
        runs[name] = r
        section[name] = dict(
            observer=what,
            design=observer_metrics(o) if isinstance(o, PIObserver) else dict(NONLINEAR_DESIGN),
            start="the default: the observer's equilibrium consistent with y(0) and u(0)",
            simulation=_run_info(r, dt),
            estimation=true_errors(r, PAPER_D0, pulse, transient=30.0),
        )
    g = nl_obs.guarantees
    section["nonlinear_observer"]["certified"] = dict(
        what=f"frozen error dynamics at {g.n_design_points} steady-state Jacobians",
        decay=g.decay,
        sampled_stable_fraction=g.sampled_fraction,
        gain_norm=g.gain_norm,
    )
    rl, rn, rq = runs["paper_lpv_observer"], runs["nonlinear_observer"], runs["noise_aware_lpv_observer"]
    figs.save(
        "fig2",
        figures.fig2_inputs_weights(rl),
        "fig2_inputs_weights.png",
        dict(plant="paper_column (nonlinear)", observer="paper_lpv_observer (its weights)"),
    )
    both = dict(plant="paper_column (nonlinear)", observer=["paper_lpv_observer", "nonlinear_observer"])
    figs.save("fig4", figures.fig4_states_estimates(rl, rn), "fig4_states_estimates.png", both)
    figs.save("fig5", figures.fig5_errors(rl, rn), "fig5_errors.png", both)
    figs.save(
        "fig6",
        figures.fig6_unknown_input(rl, rq, rn, pulse, PAPER_D0[0]),
        "fig6_unknown_input.png",
        dict(
            plant="paper_column (nonlinear)",
            observer=["paper_lpv_observer", "noise_aware_lpv_observer", "nonlinear_observer"],
        ),
    )
    say("paper column: figs 2, 4, 5, 6 done")
    return dict(
        plant="the paper's nonlinear column (examples.paper_column), full 5-tray model, F = 1 + 0.08 pulse, zF = 0.47",
        **section,
    )


def paper_lpv_as_plant(dt: float, figs: FigureRecord, say: Say) -> dict[str, Any]:
    """Fig. 9: the paper's LPV observer on the paper's printed LPV model as the plant (deviation
    variables), started the paper's way (``xhat0 = 0``); and the start-up swing of ``dhat`` from
    that start against the default start from the measurements.

    Parameters
    ----------
    dt : float
        RK4 step (min).
    figs : FigureRecord
        Where Fig. 9 is written.
    say : callable
        Progress messages.

    Returns
    -------
    dict
        The ``paper_lpv`` section of ``metrics.json``.
    """
    sc, k, pulse = ex.PAPER_SCENARIO, _record_every(dt), ex.PAPER_PULSE
    x0 = [0.02, 0.0, 0.02, 0.0, -0.02]
    sys = ex.paper()
    obs = design_observer(sys, **PAPER_DESIGN)
    say(f"paper model: designed {obs}")
    d_dev = lambda t: [pulse(t), 0.0]  # noqa: E731
    res = simulate(sys, obs, t_end=sc.t_end, dt=dt, u=sc.deviation, d=d_dev, xhat0=np.zeros(5), x0=x0, record_every=k)
    section = dict(
        plant="paper's printed LPV model (examples.paper), deviation variables",
        observer=observer_metrics(obs),
        start="xhat0 = 0 against x0 = (0.02, 0, 0.02, 0, -0.02) (the paper's kind of start)",
        simulation=_run_info(res, dt),
        estimation=estimation_metrics(res, pulse, transient=30.0),
    )
    # the start-up swing: the paper's start (xhat0 = 0) against the default start from y(0), u(0)
    res_default = simulate(sys, obs, t_end=60.0, dt=dt, u=sc.deviation, d=d_dev, x0=x0)
    if res.dhat is None or res_default.dhat is None or res_default.xhat is None:
        raise InternalError("the observer runs recorded no estimates")  # a plant run with an observer does
    early = res.t <= 60.0
    section["startup_swing"] = dict(
        what="dhat (F) over the first 60 min, plant started at x0 = (0.02, 0, 0.02, 0, -0.02), d = 0",
        paper_start_xhat0_zero=dict(min=float(res.dhat[early, 0].min()), max=float(res.dhat[early, 0].max())),
        default_start_from_measurements=dict(
            min=float(res_default.dhat[:, 0].min()),
            max=float(res_default.dhat[:, 0].max()),
            xhat0=res_default.xhat[0],
            dhat0=res_default.dhat[0],
        ),
    )
    figs.save(
        "fig9",
        figures.fig9_lpv_plant(res),
        "fig9_lpv_plant.png",
        dict(plant="paper's printed LPV model (examples.paper)", observer="paper_lpv (decay 0.2, radius 30)"),
    )
    say(f"paper model: fig 9 done ({res.info['run_time']:.2f} s simulation)")
    return section


def own_column() -> Column:
    """puio's own 5-tray ethanol-water column of Figs. 7 and 8 (feed on tray 3)."""
    return Column(5, 3, [0.073, 0.1, 0.69, 0.1, 189.4], ethanol_water())


def own_column_lpv_observer(dt: float, figs: FigureRecord, say: Say) -> tuple[dict[str, Any], SimulationResult]:
    """Fig. 7: the observer of the own column's 3x3 LPV model (:data:`OWN_BOX`) on the nonlinear
    column, held at the grid centre (Fig. 7) and with the operating point moving (:data:`OWN_SCENARIO`).

    Parameters
    ----------
    dt : float
        RK4 step (min).
    figs : FigureRecord
        Where Fig. 7 is written.
    say : callable
        Progress messages.

    Returns
    -------
    section : dict
        The ``own_column_observer`` section of ``metrics.json``.
    moving : SimulationResult
        The run with the operating point moving (drawn again in Fig. 8).
    """
    k, pulse, d0 = _record_every(dt), ex.PAPER_PULSE, OWN_D0
    col = own_column()
    poly = col.reduce().polytope(L=OWN_BOX[0], V=OWN_BOX[1], d=d0)
    obs = design_observer(poly, **OWN_DESIGN)
    runs: dict[str, SimulationResult] = {}
    found: dict[str, Any] = {}
    for name, u_own in (
        ("held_at_grid_centre", lambda t: OWN_CENTRE),
        ("operating_point_changes", OWN_SCENARIO.absolute),
    ):
        x0 = col.steady_state(u_own(0.0), d0)
        r = simulate(
            col,
            obs,
            t_end=OWN_SCENARIO.t_end,
            dt=dt,
            u=u_own,
            d=lambda t: [d0[0] + pulse(t), d0[1]],
            x0=x0,
            xhat0=np.clip(x0 + 0.02, 0.0, 1.0),
            dhat0=d0,
            record_every=k,
        )
        runs[name] = r
        found[name] = dict(
            simulation=_run_info(r, dt), estimation=estimation_metrics(relative_to(r, d0), pulse, transient=30.0)
        )
    section = dict(
        plant="puio 5-tray ethanol-water column (nonlinear), observer designed on its 3x3 LPV model",
        observer=observer_metrics(obs),
        fig7="held_at_grid_centre",
        note="with the operating point moving, the LPV model error enters the "
        "estimates: the PI observer explains it as unknown input",
        **found,
    )
    figs.save(
        "fig7",
        figures.fig7_nonlinear_plant_observer(runs["held_at_grid_centre"], OWN_CENTRE),
        "fig7_nonlinear_plant_observer.png",
        dict(plant="puio's own 5-tray column (nonlinear)", observer="LPV observer of its own 3x3 LPV model"),
    )
    say("own column: fig 7 done")
    return section, runs["operating_point_changes"]


def own_column_nonlinear_observer(dt: float, figs: FigureRecord, say: Say, lpv_run: SimulationResult) -> dict[str, Any]:
    """Fig. 8: the nonlinear observer (the reduced column, Kalman gains over the (L, V) box) on the
    own nonlinear column with the operating point moving, against the LPV observer's run.

    Parameters
    ----------
    dt : float
        RK4 step (min).
    figs : FigureRecord
        Where Fig. 8 is written.
    say : callable
        Progress messages.
    lpv_run : SimulationResult
        The LPV observer on the same plant and scenario (from :func:`own_column_lpv_observer`).

    Returns
    -------
    dict
        The ``own_column_nonlinear_observer`` section of ``metrics.json``.
    """
    k, pulse, d0 = _record_every(dt), ex.PAPER_PULSE, OWN_D0
    col = own_column()
    region = Region(u=[(OWN_BOX[0][0], OWN_BOX[0][-1]), (OWN_BOX[1][0], OWN_BOX[1][-1])], d=[d0[:1] * 2, d0[1:] * 2])
    obs = design_observer(col.reduce(), region=region, **NONLINEAR_DESIGN)
    say(f"own column: designed {obs}")
    res = _simulate(
        say,
        "own column",
        col,
        obs,
        t_end=OWN_SCENARIO.t_end,
        dt=dt,
        u=OWN_SCENARIO.absolute,
        d=lambda t: [d0[0] + pulse(t), d0[1]],
        record_every=k,
    )
    g = obs.guarantees
    section = dict(
        plant="puio 5-tray ethanol-water column (the full nonlinear column)",
        observer="nonlinear PI observer running the reduced column model, Kalman (Riccati) gains at the steady "
        f"states of a {region.grid}x{region.grid} (L, V) grid, scheduled over (L, V)",
        design=dict(NONLINEAR_DESIGN, design_time_s=obs.design_time),
        certified=dict(
            what=f"frozen error dynamics at {g.n_design_points} steady-state Jacobians, each with its own P",
            decay=g.decay,
            radius=g.radius,
            sampled_jacobians=int(g.sampled_decay.size),
            sampled_stable_fraction=g.sampled_fraction,
            gain_norm=g.gain_norm,
        ),
        start="the steady state consistent with y(0) and u(0) (the default)",
        simulation=_run_info(res, dt),
        estimation=estimation_metrics(relative_to(res, d0), pulse, transient=30.0),
    )
    figs.save(
        "fig8",
        figures.fig8_nonlinear_observer(res, lpv_run, pulse),
        "fig8_nonlinear_observer.png",
        dict(
            plant="puio's own 5-tray column (nonlinear)",
            observer=["nonlinear observer", "LPV observer of its LPV model"],
        ),
    )
    say("own column: fig 8 done")
    return section


def reproduce(out: str | Path = "puio-reproduce", *, dt: float = 0.01, verbose: bool = True) -> dict[str, Any]:
    """Runs the reproduction and writes ``fig2..fig9`` PNG files and ``metrics.json`` to ``out``.

    Parameters
    ----------
    out : str or Path
        Output folder (created if missing).
    dt : float
        RK4 step (min).
    verbose : bool
        Print progress.

    Returns
    -------
    dict
        The metrics (also written to ``metrics.json``).
    """
    import matplotlib

    matplotlib.use("Agg")

    t_all = time.perf_counter()
    out = output_folder("out", out)  # checked (created, writable) before any work
    dt = positive("dt", dt)
    say: Say = print if verbose else (lambda *a, **k: None)
    figs = FigureRecord(out)
    metrics: dict[str, Any] = {"figures": figs.files, "figure_sources": figs.sources}
    metrics["paper_column_open_loop"] = paper_column_open_loop(dt, figs, say)
    metrics["paper_column_observers"] = paper_column_observers(dt, figs, say)
    metrics["paper_lpv"] = paper_lpv_as_plant(dt, figs, say)
    metrics["own_column_observer"], lpv_run = own_column_lpv_observer(dt, figs, say)
    metrics["own_column_nonlinear_observer"] = own_column_nonlinear_observer(dt, figs, say, lpv_run)
    metrics["closing_note"] = closing_note(metrics)
    metrics["total_run_time_s"] = time.perf_counter() - t_all
    atomic_write_text(out / "metrics.json", json.dumps(metrics, indent=2, default=_json_default), name="out")
    say(f"wrote {len(metrics['figures'])} figures and metrics.json to {out} in {metrics['total_run_time_s']:.1f} s")
    return metrics


def _json_default(o: Any) -> Any:
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    return str(o)
