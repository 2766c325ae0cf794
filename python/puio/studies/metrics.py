"""The numbers ``puio reproduce`` writes to ``metrics.json`` about an observer and about a run
(what the design certifies, how well the states and unknown inputs were estimated), and the
closing note that reads them."""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from ..errors import ArgumentError
from ..observers.pi import PIObserver
from ..simulation.result import SimulationResult
from .examples import PaperPulse

__all__ = [
    "relative_to",
    "settling_time",
    "observer_metrics",
    "estimation_metrics",
    "unknown_input_errors",
    "true_errors",
    "closing_note",
]


def relative_to(res: SimulationResult, d0: Any) -> SimulationResult:
    """The run ``res`` with its unknown inputs and their estimates taken relative to ``d0``.

    Parameters
    ----------
    res : SimulationResult
        A run with an observer on an absolute-variable plant.
    d0 : array_like
        The nominal unknown inputs.
    """
    if res.d is None or res.dhat is None:
        raise ArgumentError("`res`: the estimation metrics need a run with an observer")
    return dataclasses.replace(res, d=res.d - np.asarray(d0), dhat=res.dhat - np.asarray(d0))


def settling_time(
    t: np.ndarray, err: np.ndarray, level: float, start: float = 0.0, end: float = np.inf
) -> float | None:
    """First time after ``start`` from which ``err`` stays below ``level`` until ``end``.

    Parameters
    ----------
    t, err : ndarray, shape (T,)
        Times and the error at those times.
    level : float
        The error to stay below.
    start, end : float
        The window looked at (the time is counted from ``start``).

    Returns
    -------
    float or None
        The settling time, 0 if ``err`` is below ``level`` all along, None if it never settles.
    """
    mask = (t >= start) & (t < end)
    tt, ee = t[mask], err[mask]
    above = np.nonzero(ee >= level)[0]
    if above.size == 0:
        return 0.0
    if above[-1] == ee.size - 1:
        return None
    return float(tt[above[-1] + 1] - start)


def observer_metrics(obs: PIObserver) -> dict[str, Any]:
    """What an LPV observer's design asked for and what it certifies, with its H2 noise gain.

    Parameters
    ----------
    obs : PIObserver
        The observer.
    """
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


def estimation_metrics(res: SimulationResult, pulse: PaperPulse, transient: float) -> dict[str, Any]:
    """RMS/peak state errors (after the start-up transient), 2% settling time of the state error,
    and the unknown-input error: RMS after the transient, peak estimate, settling to 5% of the
    pulse after its rise (within the pulse) and after its fall.

    Parameters
    ----------
    res : SimulationResult
        A run with an observer and known unknown inputs, the pulse in its first unknown input.
    pulse : PaperPulse
        The pulse.
    transient : float
        The start-up transient left out (min).
    """
    if res.d is None or res.dhat is None:
        raise ArgumentError("`res`: the estimation metrics need a run with an observer and known unknown inputs")
    e = np.abs(res.error)
    after = res.t >= transient
    de = np.abs(res.d_error[:, 0])
    tol = 0.05 * pulse.magnitude
    return dict(
        state_rms_after_transient=float(np.sqrt(np.mean(e[after] ** 2))),
        state_peak_after_transient=float(e[after].max()),
        state_peak=float(e.max()),
        state_settling_time_2pct=settling_time(res.t, e.max(axis=1), 0.02 * max(e[0].max(), 1e-12), 0.0, pulse.start),
        transient_min=transient,
        unknown_input_rms_after_transient=float(np.sqrt(np.mean(de[after] ** 2))),
        unknown_input_peak_estimate=float(res.dhat[:, 0].max()),
        unknown_input_errors=unknown_input_errors(res, pulse, transient),
        unknown_input_settling_after_rise=settling_time(res.t, de, tol, pulse.start, pulse.end),
        unknown_input_settling_after_fall=settling_time(res.t, de, tol, pulse.end),
        unknown_input_tolerance=tol,
    )


def unknown_input_errors(
    res: SimulationResult, pulse: PaperPulse, transient: float, window: float = 15.0
) -> dict[str, Any]:
    """True errors ``|dhat_j - d_j|`` of every unknown input after the start-up ``transient``: the
    largest outside the ``window`` minutes after each pulse edge, and inside those windows past
    their first 10 minutes (the pulse should be reconstructed by then).

    Parameters
    ----------
    res : SimulationResult
        A run with an observer and known unknown inputs.
    pulse : PaperPulse
        The pulse (its edges).
    transient : float
        The start-up transient left out (min).
    window : float
        The minutes after each edge left out of the first maximum.
    """
    if res.d is None or res.dhat is None:
        raise ArgumentError("`res`: unknown-input errors need a run with known unknown inputs and an observer")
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


def true_errors(res: SimulationResult, d0: Any, pulse: PaperPulse, transient: float) -> dict[str, Any]:
    """The estimation metrics of a run on an absolute-variable plant, with ``d`` and ``dhat`` taken
    relative to the nominal ``d0`` (so the pulse is the unknown input of the metrics), and the
    largest true errors of the states and unknown inputs under ``"true_errors"``.

    Parameters
    ----------
    res : SimulationResult
        A run with an observer.
    d0 : array_like
        The nominal unknown inputs.
    pulse : PaperPulse
        The pulse added to the first one.
    transient : float
        The start-up transient left out (min).
    """
    m = estimation_metrics(relative_to(res, d0), pulse, transient)
    m["true_errors"] = dict(
        max_abs_dhat_minus_d_outside_pulse_edges=m["unknown_input_errors"]["max_outside_edges"],
        max_abs_x_minus_xhat_after_startup=m["state_peak_after_transient"],
        startup_min=transient,
    )
    return m


def closing_note(metrics: dict[str, Any]) -> str:
    """The closing note of ``metrics.json``: what the numbers of the paper column say.

    Parameters
    ----------
    metrics : dict
        The metrics, with the ``paper_column_open_loop`` and ``paper_column_observers`` sections.
    """
    ol, pc = metrics["paper_column_open_loop"], metrics["paper_column_observers"]
    lt = pc["paper_lpv_observer"]["estimation"]["true_errors"]
    nt = pc["nonlinear_observer"]["estimation"]["true_errors"]
    qt = pc["noise_aware_lpv_observer"]["estimation"]["true_errors"]
    return (
        "On the nonlinear column its matrices decode to (paper_column), the paper's LPV model is "
        f"{ol['rms']['paper_lpv']:.3g} RMS off in open loop (peak {ol['peak']['paper_lpv']:.3g}; the reduced model "
        f"{ol['rms']['reduced']:.2g}), and the paper's LPV observer reads that error as feed flow: "
        f"|F - Fhat| up to {lt['max_abs_dhat_minus_d_outside_pulse_edges'][0]:.3g} kmol/min outside the pulse "
        f"edges, |x - xhat| up to {lt['max_abs_x_minus_xhat_after_startup']:.3g} after start-up (the noise-aware "
        f"LPV observer: {qt['max_abs_dhat_minus_d_outside_pulse_edges'][0]:.3g}, "
        f"{qt['max_abs_x_minus_xhat_after_startup']:.3g}). The 0.08 pulse is not recovered: the paper's method "
        "falls short on its own nonlinear plant. The nonlinear observer running the column model meets it: "
        f"|F - Fhat| up to {nt['max_abs_dhat_minus_d_outside_pulse_edges'][0]:.2g}, |x - xhat| up to "
        f"{nt['max_abs_x_minus_xhat_after_startup']:.2g}. On its own printed LPV model (Fig. 9) the paper's "
        "observer works as the paper shows."
    )
