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
"""

from __future__ import annotations

import dataclasses
import json
import time
from pathlib import Path
from typing import Any

import numpy as np

from .._util.files import atomic_write_text, output_folder, save_figure
from .._util.validate import positive
from ..column.model import Column
from ..column.vle import ethanol_water
from ..errors import ArgumentError
from ..observers.design import design_observer
from ..observers.nonlinear import Region
from ..observers.pi import PIObserver
from ..simulation.loop import simulate
from ..simulation.result import SimulationResult
from . import examples as ex
from . import plots
from .compare import compare_models

__all__ = ["reproduce", "OWN_BOX", "OWN_SCENARIO", "PAPER_BOX", "PAPER_D0"]

#: Grid of operating points (L, V) of puio's own column model (3 x 3, F = 1, zF = 0.5).
OWN_BOX = ((1.10, 1.175, 1.25), (1.62, 1.69, 1.76))
#: The operating-point programme of the own column, inside :data:`OWN_BOX`.
#: (half the box: further out the slow reboiler keeps the state far from the equilibria the
#: u-scheduled local models assume, and the LPV error grows to 0.1).
OWN_SCENARIO = ex.PaperScenario(levels=((1.14, 1.655), (1.21, 1.655), (1.21, 1.725), (1.14, 1.725), (1.175, 1.69)))
#: Operating point of Fig. 7: the centre of the grid (a grid point, where the LPV model is exact).
OWN_CENTRE = (1.175, 1.69)
#: The paper's (L, V) box (the corners of its vertices) and the disturbance of its decoded points.
PAPER_BOX = ((0.9468, 1.3154), (1.5668, 1.9354))
PAPER_D0 = (1.0, 0.47)
PAPER_DESIGN: dict[str, Any] = dict(decay=0.2, radius=30.0)
#: The noise-aware design of the paper's LPV model (issue 15): decay 0.05, H2 noise-to-dhat.
NOISE_DESIGN: dict[str, Any] = dict(decay=0.05, radius=30.0, objective="h2", noise=1e-3, gain_bound=20.0)
OWN_DESIGN: dict[str, Any] = dict(decay=0.04, radius=20.0)
#: The nonlinear observer of Figs. 4-6 and 8 (Kalman gains; ``design_observer`` on the reduced column).
NONLINEAR_DESIGN: dict[str, Any] = dict(method="riccati", noise=1e-3, process=(1e-6, 1e-2, 1e-4))
STATE_NAMES = ["x1 condenser", "x2", "x3 feed tray", "x4", "x5 reboiler"]


def _settling_time(
    t: np.ndarray, err: np.ndarray, level: float, start: float = 0.0, end: float = np.inf
) -> float | None:
    """First time after ``start`` from which ``err`` stays below ``level`` until ``end`` (None if never)."""
    mask = (t >= start) & (t < end)
    tt, ee = t[mask], err[mask]
    above = np.nonzero(ee >= level)[0]
    if above.size == 0:
        return 0.0
    if above[-1] == ee.size - 1:
        return None
    return float(tt[above[-1] + 1] - start)


def _observer_metrics(obs: PIObserver) -> dict[str, Any]:
    g = obs.guarantees
    return dict(
        requested=obs.requested,
        certified_decay=g.decay,
        certified_radius=g.radius,
        max_real_part=float(g.spectral_abscissa.max()),
        max_modulus=float(g.max_modulus.max()),
        max_gain_norm=float(g.gain_norm.max()),
        noise_to_dhat_h2_per_vertex=obs.noise_gain(1e-3),
        noise_to_dhat_note="H2 norm from output noise of std 1e-3 per output to dhat; the std of dhat for per-step "
        "noise of that size at step dt is about this times sqrt(dt)",
        design_time_s=obs.design_time,
    )


def _estimation_metrics(res: SimulationResult, pulse: ex.PaperPulse, transient: float) -> dict[str, Any]:
    """RMS/peak state errors (after the start-up transient), 2% settling time of the state error,
    and the unknown-input error: RMS after the transient, peak estimate, settling to 5% of the
    pulse after its rise (within the pulse) and after its fall."""
    if res.d is None or res.dhat is None:
        raise ArgumentError("the estimation metrics need a run with an observer and known unknown inputs (d and dhat)")
    e = np.abs(res.error)
    after = res.t >= transient
    de = np.abs(res.d_error[:, 0])
    tol = 0.05 * pulse.magnitude
    return dict(
        state_rms_after_transient=float(np.sqrt(np.mean(e[after] ** 2))),
        state_peak_after_transient=float(e[after].max()),
        state_peak=float(e.max()),
        state_settling_time_2pct=_settling_time(res.t, e.max(axis=1), 0.02 * max(e[0].max(), 1e-12), 0.0, pulse.start),
        transient_min=transient,
        unknown_input_rms_after_transient=float(np.sqrt(np.mean(de[after] ** 2))),
        unknown_input_peak_estimate=float(res.dhat[:, 0].max()),
        unknown_input_errors=_unknown_input_errors(res, pulse, transient),
        unknown_input_settling_after_rise=_settling_time(res.t, de, tol, pulse.start, pulse.end),
        unknown_input_settling_after_fall=_settling_time(res.t, de, tol, pulse.end),
        unknown_input_tolerance=tol,
    )


def _unknown_input_errors(
    res: SimulationResult, pulse: ex.PaperPulse, transient: float, window: float = 15.0
) -> dict[str, Any]:
    """True errors ``|dhat_j - d_j|`` of every unknown input after the start-up ``transient``: the
    largest outside the ``window`` minutes after each pulse edge, and inside those windows past
    their first 10 minutes (the pulse should be reconstructed by then)."""
    if res.d is None or res.dhat is None:
        raise ArgumentError("unknown-input errors need a run with known unknown inputs and an observer")
    t, err = res.t, np.abs(res.dhat - res.d)
    win = np.zeros(t.size, bool)
    late = np.zeros(t.size, bool)
    for e in (pulse.start, pulse.end):
        win |= (t >= e) & (t < e + window)
        late |= (t >= e + 10.0) & (t < e + window)
    after = t >= transient
    return dict(
        max_outside_edges=[float(v) for v in err[after & ~win].max(axis=0)],
        max_10_to_15_min_after_edges=[float(v) for v in err[late].max(axis=0)],
        window_min=window,
        transient_min=transient,
    )


def _save(fig: Any, path: Path) -> str:
    fig.tight_layout()
    save_figure(fig, path, name="out")
    import matplotlib.pyplot as plt

    plt.close(fig)
    return path.name


def _true_errors(res: SimulationResult, d0: Any, pulse: ex.PaperPulse, transient: float) -> dict[str, Any]:
    """The estimation metrics of a run on an absolute-variable plant, with ``d`` and ``dhat`` taken
    relative to the nominal ``d0`` (so the pulse is the unknown input of the metrics)."""
    if res.d is None or res.dhat is None:
        raise ArgumentError("the estimation metrics need a run with an observer")
    dev = dataclasses.replace(res, d=res.d - np.asarray(d0), dhat=res.dhat - np.asarray(d0))
    m = _estimation_metrics(dev, pulse, transient)
    m["true_errors"] = dict(
        max_abs_dhat_minus_d_outside_pulse_edges=m["unknown_input_errors"]["max_outside_edges"],
        max_abs_x_minus_xhat_after_startup=m["state_peak_after_transient"],
        startup_min=transient,
    )
    return m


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
    import matplotlib.pyplot as plt

    t_all = time.perf_counter()
    out = output_folder("out", out)  # checked (created, writable) before any work
    dt = positive("dt", dt)
    say = print if verbose else (lambda *a, **k: None)
    pulse = ex.PAPER_PULSE
    sc = ex.PAPER_SCENARIO
    k = max(1, int(round(0.1 / dt)))
    metrics: dict[str, Any] = {"figures": {}, "figure_sources": {}}
    src = metrics["figure_sources"]

    # --- the paper's nonlinear column as the plant: Figs. 2-6 -------------------------------
    pcol = ex.paper_column()
    pred = pcol.reduce()
    pabs = ex.paper_absolute()
    own_poly = pred.polytope(L=PAPER_BOX[0], V=PAPER_BOX[1], d=PAPER_D0)
    cmp_paper = compare_models(pred, pabs, t_end=sc.t_end, dt=dt, u=sc.absolute, d=PAPER_D0, record_every=k)
    cmp_own = compare_models(pred, own_poly, t_end=sc.t_end, dt=dt, u=sc.absolute, d=PAPER_D0, record_every=k)
    printed = ex.paper(corrected=True)
    kform, jac = [], []
    for i, (x, u, d) in enumerate(ex.paper_points()):
        A, B, R = pred.kvalue_form(x, u, d)
        kform.append(
            dict(
                A=float(np.abs(A - printed.A[i]).max()),
                B=float(np.abs(B - printed.B[i]).max()),
                R=float(np.abs(R - printed.R[i]).max()),
            )
        )
        jac.append(float(np.abs(pred.balance_jacobian(x, u, d) - printed.A[i]).max()))
    metrics["paper_column_open_loop"] = dict(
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
    fig, axs = plt.subplots(3, 1, sharex=True, figsize=(7.5, 7.5))
    for a, j in zip(axs, (0, 2, 4), strict=True):
        a.plot(cmp_paper.t, cmp_paper.full[:, j], "k-", lw=1.6, label="nonlinear column (paper_column)")
        a.plot(cmp_paper.t, cmp_paper.lpv[:, j], "r--", lw=1.2, label="paper's LPV model")
        a.plot(cmp_own.t, cmp_own.lpv[:, j], "g-.", lw=1.0, label="puio's LPV model (Jacobians)")
        a.plot(cmp_paper.t, cmp_paper.reduced[:, j], "b:", lw=1.2, label="reduced (DAE) model")
        a.set_ylabel(f"{STATE_NAMES[j]} [mol. fr.]")
        a.grid(alpha=0.3)
    axs[0].legend(fontsize=7)
    axs[-1].set_xlabel("time [min]")
    axs[0].set_title("Fig. 3 - the paper's nonlinear column vs LPV singular models (open loop)", fontsize=10)
    metrics["figures"]["fig3"] = _save(fig, out / "fig3_nonlinear_vs_lpv.png")
    src["fig3"] = dict(plant="paper_column (nonlinear)", models=["paper_lpv", "own_lpv", "reduced"], observer=None)
    say(f"paper column: fig 3 done (LPV RMS: paper's {cmp_paper.rms['lpv']:.3g}, puio's {cmp_own.rms['lpv']:.3g})")

    lpv_obs = design_observer(pabs, **PAPER_DESIGN)
    quiet_obs = design_observer(pabs, **NOISE_DESIGN)
    pregion = Region(u=list(PAPER_BOX), d=[PAPER_D0[:1] * 2, PAPER_D0[1:] * 2])
    pnl_obs = design_observer(pred, region=pregion, **NONLINEAR_DESIGN)
    d_abs = lambda t: [PAPER_D0[0] + pulse(t), PAPER_D0[1]]  # noqa: E731
    prun: dict[str, SimulationResult] = {}
    pm: dict[str, Any] = {}
    for name, o, what in (
        ("paper_lpv_observer", lpv_obs, "the paper's LPV observer (LMI (24), trace(P), decay 0.2, radius 30)"),
        ("noise_aware_lpv_observer", quiet_obs, "the LPV observer of the paper's model, objective='h2' at decay 0.05"),
        ("nonlinear_observer", pnl_obs, "the nonlinear PI observer (reduced paper column, Kalman gains over the box)"),
    ):
        r = simulate(pcol, o, t_end=sc.t_end, dt=dt, u=sc.absolute, d=d_abs, record_every=k)
        prun[name] = r
        pm[name] = dict(
            observer=what,
            design=_observer_metrics(o) if isinstance(o, PIObserver) else dict(NONLINEAR_DESIGN),
            start="the default: the observer's equilibrium consistent with y(0) and u(0)",
            simulation=dict(dt=dt, steps=r.info["n_steps"], run_time_s=r.info["run_time"]),
            estimation=_true_errors(r, PAPER_D0, pulse, transient=30.0),
        )
    g = pnl_obs.guarantees
    pm["nonlinear_observer"]["certified"] = dict(
        what=f"frozen error dynamics at {g.n_design_points} steady-state Jacobians",
        decay=g.decay,
        sampled_stable_fraction=g.sampled_fraction,
        gain_norm=g.gain_norm,
    )
    metrics["paper_column_observers"] = dict(
        plant="the paper's nonlinear column (examples.paper_column), full 5-tray model, F = 1 + 0.08 pulse, zF = 0.47",
        **pm,
    )
    rl, rn, rq = prun["paper_lpv_observer"], prun["nonlinear_observer"], prun["noise_aware_lpv_observer"]
    if rl.dhat is None or rn.dhat is None or rq.dhat is None or rl.d is None or rl.x is None:
        raise ArgumentError("the observer runs recorded no estimates")  # a plant run with an observer does
    if rl.xhat is None or rn.xhat is None:
        raise ArgumentError("the observer runs recorded no state estimates")

    fig, axs = plt.subplots(3, 1, sharex=True, figsize=(7.5, 7.5))
    plots.inputs(rl, ax=axs[:2], names=["L (reflux)", "V (boil-up)"])
    plots.weights(rl, ax=axs[2])
    axs[0].set_title("Fig. 2 - inputs and scheduling weights (paper's LPV observer on the paper column)")
    metrics["figures"]["fig2"] = _save(fig, out / "fig2_inputs_weights.png")
    src["fig2"] = dict(plant="paper_column (nonlinear)", observer="paper_lpv_observer (its weights)")

    fig, axs = plt.subplots(3, 1, sharex=True, figsize=(7.5, 7.5))
    for a, j in zip(axs, (0, 2, 4), strict=True):
        a.plot(rl.t, rl.x[:, j], "k-", lw=1.6, label="nonlinear column")
        a.plot(rl.t, rl.xhat[:, j], "r--", lw=1.1, label="paper's LPV observer")
        a.plot(rn.t, rn.xhat[:, j], "b:", lw=1.4, label="nonlinear observer")
        lo, hi = rl.x[:, j].min(), rl.x[:, j].max()
        a.set_ylim(lo - 0.5 * (hi - lo) - 0.02, hi + 0.5 * (hi - lo) + 0.02)
        a.set_ylabel(f"{STATE_NAMES[j]} [mol. fr.]")
        a.grid(alpha=0.3)
    axs[0].legend(fontsize=7)
    axs[-1].set_xlabel("time [min]")
    axs[0].set_title("Fig. 4 - states of the paper's nonlinear column and their estimates", fontsize=10)
    metrics["figures"]["fig4"] = _save(fig, out / "fig4_states_estimates.png")
    src["fig4"] = dict(plant="paper_column (nonlinear)", observer=["paper_lpv_observer", "nonlinear_observer"])

    fig, axs = plt.subplots(3, 1, sharex=True, figsize=(7.5, 7.5))
    for a, j in zip(axs, (0, 2, 4), strict=True):
        a.semilogy(rl.t, np.maximum(np.abs(rl.error[:, j]), 1e-9), "r-", lw=1.0, label="paper's LPV observer")
        a.semilogy(rn.t, np.maximum(np.abs(rn.error[:, j]), 1e-9), "b-", lw=1.0, label="nonlinear observer")
        a.set_ylabel(f"|e| {STATE_NAMES[j]}")
        a.grid(alpha=0.3)
    axs[0].legend(fontsize=7)
    axs[-1].set_xlabel("time [min]")
    axs[0].set_title("Fig. 5 - estimation error |x - x̂| on the paper's nonlinear column", fontsize=10)
    metrics["figures"]["fig5"] = _save(fig, out / "fig5_errors.png")
    src["fig5"] = src["fig4"]

    fig, axs = plt.subplots(2, 1, figsize=(7.5, 6.0))
    for a in axs:
        a.plot(rl.t, rl.d[:, 0], "k-", lw=1.6, label="F (true)")
        a.plot(rl.t, rl.dhat[:, 0], "r--", lw=1.0, label="F̂ paper's LPV observer (decay 0.2)")
        a.plot(rq.t, rq.dhat[:, 0], "m-.", lw=1.0, label="F̂ LPV observer, objective='h2' (decay 0.05)")
        a.plot(rn.t, rn.dhat[:, 0], "b:", lw=1.6, label="F̂ nonlinear observer")
        a.set_ylabel("F [kmol/min]")
        a.grid(alpha=0.3)
    axs[0].legend(fontsize=7)
    axs[1].set_xlim(pulse.start - 20, pulse.end + 40)
    axs[1].set_ylim(PAPER_D0[0] - 0.1, PAPER_D0[0] + pulse.magnitude + 0.1)
    axs[1].set_title("zoom on the pulse", fontsize=9)
    axs[1].set_xlabel("time [min]")
    axs[0].set_title("Fig. 6 - unknown input (0.08 pulse in F) on the paper's nonlinear column", fontsize=10)
    metrics["figures"]["fig6"] = _save(fig, out / "fig6_unknown_input.png")
    src["fig6"] = dict(
        plant="paper_column (nonlinear)",
        observer=["paper_lpv_observer", "noise_aware_lpv_observer", "nonlinear_observer"],
    )
    say("paper column: figs 2, 4, 5, 6 done")

    # --- the paper's printed LPV model as its own plant: Fig. 9 ------------------------------
    sys = ex.paper()
    obs = design_observer(sys, **PAPER_DESIGN)
    say(f"paper model: designed {obs}")
    res = simulate(
        sys,
        obs,
        t_end=sc.t_end,
        dt=dt,
        u=sc.deviation,
        d=lambda t: [pulse(t), 0.0],
        xhat0=np.zeros(5),
        x0=[0.02, 0.0, 0.02, 0.0, -0.02],
        record_every=k,
    )
    metrics["paper_lpv"] = dict(
        plant="paper's printed LPV model (examples.paper), deviation variables",
        observer=_observer_metrics(obs),
        start="xhat0 = 0 against x0 = (0.02, 0, 0.02, 0, -0.02) (the paper's kind of start)",
        simulation=dict(dt=dt, steps=res.info["n_steps"], run_time_s=res.info["run_time"]),
        estimation=_estimation_metrics(res, pulse, transient=30.0),
    )
    if res.dhat is None or res.d is None:
        raise ArgumentError("the observer run recorded no unknown-input estimate")
    # the start-up swing: the paper's start (xhat0 = 0) against the default start from y(0), u(0)
    res_default = simulate(
        sys, obs, t_end=60.0, dt=dt, u=sc.deviation, d=lambda t: [pulse(t), 0.0], x0=[0.02, 0.0, 0.02, 0.0, -0.02]
    )
    early = res.t <= 60.0
    if res_default.dhat is None or res_default.xhat is None:
        raise ArgumentError("the observer run recorded no unknown-input estimate")
    metrics["paper_lpv"]["startup_swing"] = dict(
        what="dhat (F) over the first 60 min, plant started at x0 = (0.02, 0, 0.02, 0, -0.02), d = 0",
        paper_start_xhat0_zero=dict(min=float(res.dhat[early, 0].min()), max=float(res.dhat[early, 0].max())),
        default_start_from_measurements=dict(
            min=float(res_default.dhat[:, 0].min()),
            max=float(res_default.dhat[:, 0].max()),
            xhat0=res_default.xhat[0],
            dhat0=res_default.dhat[0],
        ),
    )
    fig, axs = plt.subplots(4, 1, sharex=True, figsize=(7.5, 8.5))
    plots.states(res, ax=axs[:3], which=[0, 2, 4], names=STATE_NAMES, unit="Δ mol. fr.")
    axs[3].plot(res.t, res.d[:, 0], "k-", lw=1.4, label="ΔF (true)")
    axs[3].plot(res.t, res.dhat[:, 0], "r--", lw=1.1, label="ΔF̂")
    axs[3].set_ylim(-0.1, 0.2)
    axs[3].set_ylabel("ΔF [kmol/min]")
    axs[3].legend(fontsize=8)
    axs[3].grid(alpha=0.3)
    axs[3].set_xlabel("time [min]")
    axs[0].set_title("Fig. 9 - the paper's LPV model as its own plant (states, pulse in F)", fontsize=10)
    metrics["figures"]["fig9"] = _save(fig, out / "fig9_lpv_plant.png")
    src["fig9"] = dict(plant="paper's printed LPV model (examples.paper)", observer="paper_lpv (decay 0.2, radius 30)")
    say(f"paper model: fig 9 done ({res.info['run_time']:.2f} s simulation)")

    # --- puio's own nonlinear column: Figs. 7 and 8 ------------------------------------------
    col = Column(5, 3, [0.073, 0.1, 0.69, 0.1, 189.4], ethanol_water())
    red = col.reduce()
    d0 = (1.0, 0.5)
    poly = red.polytope(L=OWN_BOX[0], V=OWN_BOX[1], d=d0)
    own_obs = design_observer(poly, **OWN_DESIGN)
    runs = {}
    for name, u_own in (
        ("held_at_grid_centre", lambda t: OWN_CENTRE),
        ("operating_point_changes", OWN_SCENARIO.absolute),
    ):
        x0 = col.steady_state(u_own(0.0), d0)
        r = simulate(
            col,
            own_obs,
            t_end=OWN_SCENARIO.t_end,
            dt=dt,
            u=u_own,
            d=lambda t: [d0[0] + pulse(t), d0[1]],
            x0=x0,
            xhat0=np.clip(x0 + 0.02, 0.0, 1.0),
            dhat0=d0,
            record_every=k,
        )
        assert r.d is not None and r.dhat is not None
        dev = dataclasses.replace(r, d=r.d - np.array(d0), dhat=r.dhat - np.array(d0))
        runs[name] = (
            r,
            dict(
                simulation=dict(dt=dt, steps=r.info["n_steps"], run_time_s=r.info["run_time"]),
                estimation=_estimation_metrics(dev, pulse, transient=30.0),
            ),
        )
    metrics["own_column_observer"] = dict(
        plant="puio 5-tray ethanol-water column (nonlinear), observer designed on its 3x3 LPV model",
        observer=_observer_metrics(own_obs),
        fig7="held_at_grid_centre",
        note="with the operating point moving, the LPV model error enters the "
        "estimates: the PI observer explains it as unknown input",
        **{name: m for name, (_, m) in runs.items()},
    )
    res7 = runs["held_at_grid_centre"][0]
    fig, axs = plt.subplots(4, 1, sharex=True, figsize=(7.5, 8.5))
    plots.states(res7, ax=axs[:3], which=[0, 2, 4], names=STATE_NAMES, unit="mol. fr.")
    plots.unknown_inputs(res7, ax=axs[3:], which=[0], names=["F feed flow"], units=["kmol/min"])
    axs[2].set_xlabel("")
    axs[0].set_title(
        f"Fig. 7 - nonlinear column at (L, V) = {OWN_CENTRE} with the observer of its LPV model", fontsize=10
    )
    metrics["figures"]["fig7"] = _save(fig, out / "fig7_nonlinear_plant_observer.png")
    src["fig7"] = dict(plant="puio's own 5-tray column (nonlinear)", observer="LPV observer of its own 3x3 LPV model")
    say("own column: fig 7 done")

    # --- the nonlinear observer on the nonlinear column, operating point moving: Fig. 8 ------
    region = Region(u=[(OWN_BOX[0][0], OWN_BOX[0][-1]), (OWN_BOX[1][0], OWN_BOX[1][-1])], d=[d0[:1] * 2, d0[1:] * 2])
    nl_obs = design_observer(red, region=region, **NONLINEAR_DESIGN)
    say(f"own column: designed {nl_obs}")
    r8 = simulate(
        col,
        nl_obs,
        t_end=OWN_SCENARIO.t_end,
        dt=dt,
        u=OWN_SCENARIO.absolute,
        d=lambda t: [d0[0] + pulse(t), d0[1]],
        record_every=k,
    )
    if r8.d is None or r8.dhat is None or runs["operating_point_changes"][0].dhat is None:
        raise ArgumentError("the observer runs recorded no unknown inputs")  # a plant run with an observer does
    dev8 = dataclasses.replace(r8, d=r8.d - np.array(d0), dhat=r8.dhat - np.array(d0))
    lpv_run = runs["operating_point_changes"][0]
    lpv_dhat = np.asarray(lpv_run.dhat)
    g = nl_obs.guarantees
    metrics["own_column_nonlinear_observer"] = dict(
        plant="puio 5-tray ethanol-water column (the full nonlinear column)",
        observer="nonlinear PI observer running the reduced column model, Kalman (Riccati) gains at the steady "
        f"states of a {region.grid}x{region.grid} (L, V) grid, scheduled over (L, V)",
        design=dict(NONLINEAR_DESIGN, design_time_s=nl_obs.design_time),
        certified=dict(
            what=f"frozen error dynamics at {g.n_design_points} steady-state Jacobians, each with its own P",
            decay=g.decay,
            radius=g.radius,
            sampled_jacobians=int(g.sampled_decay.size),
            sampled_stable_fraction=g.sampled_fraction,
            gain_norm=g.gain_norm,
        ),
        start="the steady state consistent with y(0) and u(0) (the default)",
        simulation=dict(dt=dt, steps=r8.info["n_steps"], run_time_s=r8.info["run_time"]),
        estimation=_estimation_metrics(dev8, pulse, transient=30.0),
    )
    fig, axs = plt.subplots(4, 1, sharex=True, figsize=(7.5, 9.0))
    plots.inputs(r8, ax=axs[:2], names=["L (reflux)", "V (boil-up)"])
    axs = axs[1:]
    axs[1].plot(r8.t, r8.d[:, 0], "k-", lw=1.4, label="F (true)")
    axs[1].plot(r8.t, r8.dhat[:, 0], "b--", lw=1.2, label="F̂ nonlinear observer")
    axs[1].plot(lpv_run.t, lpv_dhat[:, 0], "r:", lw=1.0, label="F̂ LPV observer (paper's method)")
    axs[1].set_ylim(0.85, 1.25)
    axs[1].set_ylabel("F [kmol/min]")
    axs[1].legend(fontsize=8, loc="upper left")
    axs[2].semilogy(r8.t, np.maximum(np.abs(r8.d_error[:, 0]), 1e-8), "b-", lw=1.0, label="|F - F̂| nonlinear")
    axs[2].semilogy(lpv_run.t, np.maximum(np.abs(lpv_run.d_error[:, 0]), 1e-8), "r:", lw=1.0, label="|F - F̂| LPV")
    axs[2].axhline(0.1 * pulse.magnitude, color="k", lw=0.6, ls="--", label="10 % of the pulse")
    axs[2].set_ylabel("|F - F̂|")
    axs[2].set_xlabel("time [min]")
    axs[2].legend(fontsize=8, loc="lower right")
    for a in axs:
        a.grid(alpha=0.3)
    axs[0].set_xlabel("")
    fig.suptitle("Fig. 8 - nonlinear column, operating point moving: nonlinear vs LPV observer", fontsize=10)
    metrics["figures"]["fig8"] = _save(fig, out / "fig8_nonlinear_observer.png")
    src["fig8"] = dict(
        plant="puio's own 5-tray column (nonlinear)", observer=["nonlinear observer", "LPV observer of its LPV model"]
    )
    say("own column: fig 8 done")

    lt = pm["paper_lpv_observer"]["estimation"]["true_errors"]
    nt = pm["nonlinear_observer"]["estimation"]["true_errors"]
    qt = pm["noise_aware_lpv_observer"]["estimation"]["true_errors"]
    metrics["closing_note"] = (
        "On the nonlinear column its matrices decode to (paper_column), the paper's LPV model is "
        f"{cmp_paper.rms['lpv']:.3g} RMS off in open loop (peak {cmp_paper.peak['lpv']:.3g}; the reduced model "
        f"{cmp_paper.rms['reduced']:.2g}), and the paper's LPV observer reads that error as feed flow: "
        f"|F - Fhat| up to {lt['max_abs_dhat_minus_d_outside_pulse_edges'][0]:.3g} kmol/min outside the pulse "
        f"edges, |x - xhat| up to {lt['max_abs_x_minus_xhat_after_startup']:.3g} after start-up (the noise-aware "
        f"LPV observer: {qt['max_abs_dhat_minus_d_outside_pulse_edges'][0]:.3g}, "
        f"{qt['max_abs_x_minus_xhat_after_startup']:.3g}). The 0.08 pulse is not recovered: the paper's method "
        "falls short on its own nonlinear plant. The nonlinear observer running the column model meets it: "
        f"|F - Fhat| up to {nt['max_abs_dhat_minus_d_outside_pulse_edges'][0]:.2g}, |x - xhat| up to "
        f"{nt['max_abs_x_minus_xhat_after_startup']:.2g}. On its own printed LPV model (Fig. 9) the paper's "
        "observer works as the paper shows."
    )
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
