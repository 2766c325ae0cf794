"""``puio reproduce``: the paper's section IV scenario as figures and a metrics file.

Two plants are used, and the metrics say which produced which figure:

* **The paper's printed LPV model** (:func:`puio.examples.paper`, deviation variables around the
  centre of its (L, V) box) is the plant and the design model for Figs. 2, 4, 5 and 6: operating
  point changes through (L, V) (:data:`puio.examples.PAPER_SCENARIO`), the unknown input a 0.08
  pulse in the feed flow F on 120 <= t <= 140 min.
* **puio's own 5-tray ethanol–water column** (the paper's holdups, F = 1, zF = 0.5) is the
  nonlinear plant of Fig. 3 (nonlinear column vs its LPV model, open loop) and of Fig. 7 (the
  nonlinear column with a PI observer designed on its own reduced LPV model). Its operating box
  is chosen inside the region where its linearisations behave (bottoms not nearly pure water);
  how far its linearisations are from the paper's printed vertices is reported too.
"""

from __future__ import annotations

import dataclasses
import json
import time
from pathlib import Path
from typing import Any

import numpy as np

from . import examples as ex
from . import plots
from ._files import atomic_write_text, output_folder, save_figure
from ._validate import positive
from .column import Column
from .compare import compare_models
from .design import design_observer
from .errors import ArgumentError
from .nonlinear import Region
from .observer import PIObserver
from .result import SimulationResult
from .simulate import simulate
from .vle import ethanol_water

__all__ = ["reproduce", "OWN_BOX", "OWN_SCENARIO"]

#: Grid of operating points (L, V) of puio's own column model (3 x 3, F = 1, zF = 0.5).
OWN_BOX = ((1.10, 1.175, 1.25), (1.62, 1.69, 1.76))
#: The operating-point programme of the own column, inside :data:`OWN_BOX`.
#: (half the box: further out the slow reboiler keeps the state far from the equilibria the
#: u-scheduled local models assume, and the LPV error grows to 0.1).
OWN_SCENARIO = ex.PaperScenario(levels=((1.14, 1.655), (1.21, 1.655), (1.21, 1.725), (1.14, 1.725), (1.175, 1.69)))
#: Operating point of Fig. 7: the centre of the grid (a grid point, where the LPV model is exact).
OWN_CENTRE = (1.175, 1.69)
PAPER_DESIGN: dict[str, Any] = dict(decay=0.2, radius=30.0)
OWN_DESIGN: dict[str, Any] = dict(decay=0.04, radius=20.0)
#: The nonlinear observer of Fig. 8 (Kalman gains; ``design_observer`` on the reduced column).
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


def reproduce(out: str | Path = "puio-reproduce", *, dt: float = 0.01, verbose: bool = True) -> dict[str, Any]:
    """Runs the reproduction and writes ``fig2..fig7`` PNG files and ``metrics.json`` to ``out``.

    Returns the metrics dictionary.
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
    metrics: dict[str, Any] = {"figures": {}}

    # --- the paper's printed LPV model: Figs. 2, 4, 5, 6 -----------------------------------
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
        record_every=max(1, int(round(0.1 / dt))),
    )
    metrics["paper_lpv"] = dict(
        plant="paper's printed LPV model (examples.paper), deviation variables",
        observer=_observer_metrics(obs),
        simulation=dict(dt=dt, steps=res.info["n_steps"], run_time_s=res.info["run_time"]),
        estimation=_estimation_metrics(res, pulse, transient=30.0),
    )

    fig, axs = plt.subplots(3, 1, sharex=True, figsize=(7.5, 7.5))
    plots.inputs(res, ax=axs[:2], names=["L (reflux)", "V (boil-up)"], offset=ex.PAPER_CENTRE_LV)
    plots.weights(res, ax=axs[2])
    axs[0].set_title("Fig. 2 - inputs and scheduling weights (paper's LPV model)")
    metrics["figures"]["fig2"] = _save(fig, out / "fig2_inputs_weights.png")

    fig = plots.states(res, names=STATE_NAMES, unit="Δ mol. fr.")
    fig.axes[0].set_title("Fig. 4 - states and estimates (paper's LPV model as plant)")
    metrics["figures"]["fig4"] = _save(fig, out / "fig4_states_estimates.png")

    fig = plots.errors(res, names=STATE_NAMES)
    fig.axes[0].set_title("Fig. 5 - estimation error |x - x̂|")
    metrics["figures"]["fig5"] = _save(fig, out / "fig5_errors.png")

    fig, axs = plt.subplots(2, 1, figsize=(7.5, 5.5))
    for a in axs:
        plots.unknown_inputs(res, ax=[a], which=[0], names=["ΔF feed flow"], units=["kmol/min"])
    axs[1].set_xlim(pulse.start - 20, pulse.end + 40)
    assert res.dhat is not None
    win = (res.t >= pulse.start - 20) & (res.t <= pulse.end + 40)
    lo, hi = min(res.dhat[win, 0].min(), 0.0), max(res.dhat[win, 0].max(), pulse.magnitude)
    axs[1].set_ylim(lo - 0.1 * (hi - lo), hi + 0.1 * (hi - lo))
    axs[1].set_title("zoom on the pulse", fontsize=9)
    axs[0].set_title("Fig. 6 - unknown input (0.08 pulse in F) and its estimate")
    metrics["figures"]["fig6"] = _save(fig, out / "fig6_unknown_input.png")
    say(f"paper model: figs 2, 4, 5, 6 done ({res.info['run_time']:.2f} s simulation)")

    # --- puio's own nonlinear column: Figs. 3 and 7 ------------------------------------------
    col = Column(5, 3, [0.073, 0.1, 0.69, 0.1, 189.4], ethanol_water())
    red = col.reduce()
    d0 = (1.0, 0.5)
    t0 = time.perf_counter()
    poly = red.polytope(L=OWN_BOX[0], V=OWN_BOX[1], d=d0)
    build_time = time.perf_counter() - t0
    k = max(1, int(round(0.1 / dt)))
    cmp = compare_models(red, poly, t_end=OWN_SCENARIO.t_end, dt=dt, u=OWN_SCENARIO.absolute, d=d0, record_every=k)
    mismatch: list[float | str] = []
    for i, (L, V) in enumerate(ex.PAPER_VERTICES_LV):
        try:
            lin = red.linearize((L, V), d0)
            mismatch.append(float(np.abs(lin.A - sys.A[i]).max()))
        except Exception as exc:  # an infeasible vertex for our model: say so
            mismatch.append(f"not computable: {exc}")
    metrics["own_column_open_loop"] = dict(
        plant="puio 5-tray ethanol-water column (holdups 0.073, 0.1, 0.69, 0.1, 189.4 kmol; F = 1, zF = 0.5)",
        lpv_grid=dict(L=OWN_BOX[0], V=OWN_BOX[1], vertices=poly.n_vertices, build_time_s=build_time),
        rms=cmp.rms,
        peak=cmp.peak,
        max_abs_A_difference_to_paper_vertices=mismatch,
        note="the LPV model interpolates affine linearisations; its frozen equilibria differ from the "
        "nonlinear steady states between grid points, which is most of the LPV error",
    )
    fig, axs = plt.subplots(3, 1, sharex=True, figsize=(7.5, 7.0))
    for a, j in zip(axs, (0, 2, 4), strict=True):
        a.plot(cmp.t, cmp.full[:, j], "k-", lw=1.4, label="nonlinear column")
        a.plot(cmp.t, cmp.lpv[:, j], "r--", lw=1.2, label="LPV descriptor model")
        a.set_ylabel(f"{STATE_NAMES[j]} [mol. fr.]")
        a.grid(alpha=0.3)
    axs[0].legend(fontsize=8)
    axs[-1].set_xlabel("time [min]")
    axs[0].set_title("Fig. 3 - nonlinear column vs LPV singular model (open loop)")
    metrics["figures"]["fig3"] = _save(fig, out / "fig3_nonlinear_vs_lpv.png")
    say(f"own column: fig 3 done (LPV RMS {cmp.rms['lpv']:.3g}, peak {cmp.peak['lpv']:.3g})")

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
        note="with the operating point moving, the LPV model error (see own_column_open_loop) enters the "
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
    say("own column: fig 8 done")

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
