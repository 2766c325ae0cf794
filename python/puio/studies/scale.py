"""Scaling study: how model building, observer design and simulation grow with the number of trays.

For each N: build the column (alpha = 1.5, holdup 0.5, feed in the middle, the 41-tray benchmark's
flows L = 2.70629, V = 3.20629, F = 1, zF = 0.5) and find its steady state. Then, with a fixed
number of sensors (``sensors=4``, the default): place them with :func:`puio.sensor_layout`, design
the nonlinear observer over (L, V) +- ``box`` (every tray a state, or the compartment model), and
simulate the nonlinear column with it after a reflux step: the observer's cost grows linearly with
the trays. With ``sensors=None`` (the paper's layout): reduce the column (condenser, feed tray,
reboiler dynamic; every algebraic tray measured, N - 3 sensors, as the paper's PI observer needs),
build the four-vertex polytope and design the LPV observer. Behind ``puio scale``.
"""

from __future__ import annotations

import time
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .._util.files import save_figure
from .._util.validate import integer_like, positive
from ..column.model import Column
from ..column.sensors import sensor_layout
from ..column.vle import ConstantVolatility, ModifiedRaoult
from ..errors import ArgumentError, PlausibilityWarning, PuioError
from ..observers.design import design_lpv_observer, design_nonlinear_observer
from ..observers.region import Region
from ..simulation.loop import simulate
from ..simulation.signals import step_grid

__all__ = ["ScaleRow", "ScaleStudy", "scale_study"]

L0, V0, D0 = 2.70629, 3.20629, (1.0, 0.5)


@dataclass(frozen=True)
class ScaleRow:
    """One column size of a :func:`scale_study`."""

    trays: int
    measurements: int
    model_time_s: float
    design_method: str
    design_time_s: float
    certified_decay: float | None
    plant_time_per_step_us: float
    loop_time_per_step_us: float | None
    error_rms: float | None
    error_final: float | None
    note: str = ""


@dataclass(frozen=True)
class ScaleStudy:
    """Rows per N, and the fitted log-log exponents ``cost ~ N^k`` (from the largest sizes)."""

    rows: list[ScaleRow]
    exponents: dict[str, float]
    settings: dict

    def table(self) -> str:
        """The rows as a plain-text table."""
        head = (
            f"{'N':>5} {'meas':>5} {'model s':>8} {'design':>8} {'design s':>9} {'decay':>8} "
            f"{'plant us/step':>14} {'loop us/step':>13} {'RMS |e|':>9} {'final |e|':>10}"
        )
        lines = [head]
        for r in self.rows:

            def f(v: float | None, fmt: str) -> str:
                return "-" if v is None else format(v, fmt)

            lines.append(
                f"{r.trays:5d} {r.measurements:5d} {r.model_time_s:8.2f} {r.design_method:>8} {r.design_time_s:9.2f} "
                f"{f(r.certified_decay, '8.4f')} {r.plant_time_per_step_us:14.2f} "
                f"{f(r.loop_time_per_step_us, '13.2f')} {f(r.error_rms, '9.2e')} {f(r.error_final, '10.2e')}"
                + (f"  {r.note}" if r.note else "")
            )
        if self.exponents:
            lines.append(
                "fitted exponents (cost ~ N^k over the sizes >= 41): "
                + ", ".join(f"{k} {v:.2f}" for k, v in self.exponents.items())
            )
        else:
            lines.append("no fitted exponents: a fit of cost ~ N^k needs at least two sizes >= 41 trays")
        return "\n".join(lines)

    def plot(self, path: str | Path | None = None) -> Any:
        """Log-log plot of the costs per N with the fitted lines; saved to ``path`` if given."""
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(7, 4.5))
        n = np.array([r.trays for r in self.rows], float)
        series: dict[str, list[float | None]] = {
            "plant us/step": [r.plant_time_per_step_us for r in self.rows],
            "plant + observer us/step": [r.loop_time_per_step_us for r in self.rows],
            "design s": [r.design_time_s for r in self.rows],
        }
        for (label, vals), mark in zip(series.items(), "osd", strict=True):
            v = np.array([np.nan if x is None else x for x in vals], float)
            ax.loglog(n, v, mark + "-", label=label)
        ax.set_xlabel("number of trays N")
        ax.set_ylabel("cost")
        ax.grid(alpha=0.3, which="both")
        ax.legend(title=", ".join(f"{k}: N^{v:.2f}" for k, v in self.exponents.items()), fontsize=8, title_fontsize=8)
        ax.set_title("puio scaling study")
        fig.tight_layout()
        if path is not None:
            save_figure(fig, path)
        return fig


def _fit(n: Sequence[float], v: Sequence[float | None], n_min: int = 41) -> float | None:
    pts = [(a, b) for a, b in zip(n, v, strict=True) if b is not None and b > 0 and a >= n_min]
    if len(pts) < 2:
        return None
    x, y = np.log([p[0] for p in pts]), np.log([p[1] for p in pts])
    return float(np.polyfit(x, y, 1)[0])


def scale_study(
    trays: Sequence[int] = (5, 11, 21, 41, 81, 161),
    *,
    t_end: float = 100.0,
    dt: float = 0.01,
    box: float = 0.005,
    decay: float = 0.002,
    method: str = "auto",
    vle: ConstantVolatility | ModifiedRaoult | None = None,
    sensors: int | None = 4,
    formulation: str = "dynamic",
    verbose: bool = False,
) -> ScaleStudy:
    """Runs the study for each N in ``trays`` (see the module docstring).

    Parameters
    ----------
    trays : sequence of int
        Column sizes (>= 5).
    t_end, dt : float
        Simulated horizon and RK4 step (min); the reflux steps by ``box / 2`` at t = 10 min.
    box : float
        Half-width of the (L, V) box of the polytope, relative.
    decay : float
        Requested decay rate of the LPV observer (``sensors=None``).
    method : {"auto", "lmi", "riccati"}
        LPV observer design (``sensors=None``); ``"auto"`` uses the LMIs up to 21 trays and the
        Riccati design above (the LMI's cost grows like a power of the number of states).
    vle : VLE model, optional
        Constant volatility 1.5 by default; with ``sensors``, ``alpha = 1.5^(40 / (N - 1))`` above 41
        trays by default, which keeps the separation of the 41-tray column (a 321-tray column at alpha 1.5 is pure to
        1e-28 at the benchmark's flows, and four sensors cannot tell F from zF there).
    sensors : int or None
        Composition sensors per column (placed by :func:`puio.sensor_layout`), observed by the
        nonlinear observer; None: the paper's layout (every algebraic tray measured) and the LPV
        observer.
    formulation : {"dynamic", "compartment"}
        With ``sensors``: every tray a state of the observer, or the compartment model (sensor
        trays, feed tray and both ends; the other trays eliminated).
    verbose : bool
        Print each row as it is done.

    Returns
    -------
    ScaleStudy
        Use ``.table()`` and ``.plot(path)``.
    """
    given_vle, vle = vle, ConstantVolatility(1.5) if vle is None else vle
    if method not in ("auto", "lmi", "riccati"):
        raise ArgumentError(f"`method` must be 'auto', 'lmi' or 'riccati', got {method!r}")
    # every argument checked before the first (long) size runs
    t_end, dt, n_steps = step_grid(t_end, dt)
    box, decay = positive("box", box), positive("decay", decay, allow_zero=True)
    if isinstance(trays, (str, bytes)) or not isinstance(trays, Sequence) or len(trays) == 0:
        raise ArgumentError(f"`trays` must be a non-empty sequence of integers >= 5, got {trays!r:.80}")
    trays = [integer_like(f"trays[{i}]", N, minimum=5, maximum=100_000) for i, N in enumerate(trays)]
    if formulation not in ("dynamic", "compartment"):
        raise ArgumentError(f"`formulation` must be 'dynamic' or 'compartment', got {formulation!r}")
    if sensors is not None and (isinstance(sensors, bool) or not isinstance(sensors, int) or sensors < 2):
        raise ArgumentError(f"`sensors` must be an integer >= 2 or None, got {sensors!r}")
    t_grid = np.arange(n_steps + 1) * dt
    u = np.column_stack([np.where(t_grid >= 10.0, L0 * (1 + box / 2), L0), np.full(n_steps + 1, V0)])
    say = print if verbose else (lambda *a, **k: None)
    rows = []
    for N in trays:
        if sensors is None:
            row = _paper_layout_size(N, vle, box, decay, method, t_end, dt, u)
        else:
            row = _few_sensor_size(N, given_vle, box, sensors, formulation, t_end, dt, u)
        rows.append(row)
        say(row)
    n = [r.trays for r in rows]
    exps = {
        "plant": _fit(n, [r.plant_time_per_step_us for r in rows]),
        "plant+observer": _fit(n, [r.loop_time_per_step_us for r in rows]),
        "design": _fit(n, [r.design_time_s for r in rows]),
    }
    settings: dict[str, Any] = dict(trays=list(trays), t_end=t_end, dt=dt, box=box, sensors=sensors)
    if sensors is None:
        settings.update(decay=decay, method=method, vle=repr(vle))
    else:
        vle_name = "alpha = 1.5^(40 / max(40, N - 1))" if given_vle is None else repr(given_vle)
        settings.update(formulation=formulation, vle=vle_name)
    return ScaleStudy(rows, {k: v for k, v in exps.items() if v is not None}, settings)


def _paper_layout_size(
    N: int, vle: Any, box: float, decay: float, method: str, t_end: float, dt: float, u: np.ndarray
) -> ScaleRow:
    """One size of the paper's layout: the reduced column, every algebraic tray measured, the LPV
    observer of the four-vertex polytope, started 0.01 off on every tray."""
    t0 = time.perf_counter()
    col = Column(N, N // 2 + 1, 0.5, vle)
    poly = col.reduce().polytope(L=(L0 * (1 - box), L0 * (1 + box)), V=(V0 * (1 - box), V0 * (1 + box)), d=D0)
    x0 = col.steady_state((L0, V0), D0)
    meth = method if method != "auto" else ("lmi" if N <= 21 else "riccati")
    return _measure(
        N,
        poly.n_outputs,
        meth,
        col,
        x0,
        time.perf_counter() - t0,
        lambda: design_lpv_observer(poly, decay=decay, method=meth),
        dict(xhat0=np.clip(x0 + 0.01, 0, 1), dhat0=D0),
        t_end,
        dt,
        u,
    )


def _few_sensor_size(
    N: int, vle: Any, box: float, k: int, formulation: str, t_end: float, dt: float, u: np.ndarray
) -> ScaleRow:
    """One size with ``k`` sensors (placed by :func:`sensor_layout`) and the nonlinear observer,
    F-hat started 2 % off."""
    t0 = time.perf_counter()
    # without a given VLE, columns above 41 trays keep its separation: alpha^(N - 1) = 1.5^40 (at
    # alpha 1.5 a 321-tray column is pure to 1e-28, and no sensor sees the feed there)
    col = Column(N, N // 2 + 1, 0.5, ConstantVolatility(1.5 ** (40 / max(40, N - 1))) if vle is None else vle)
    x0 = col.steady_state((L0, V0), D0)
    meas = sensor_layout(col, (L0, V0), D0, n_sensors=min(k, N), noise=1e-3).trays
    model = col if formulation == "dynamic" else col.reduce(measured=meas)
    region = Region(u=[(L0 * (1 - box), L0 * (1 + box)), (V0 * (1 - box), V0 * (1 + box))], d=[D0[:1] * 2, D0[1:] * 2])
    return _measure(
        N,
        len(meas),
        "nonlinear",
        col,
        x0,
        time.perf_counter() - t0,
        lambda: design_nonlinear_observer(model, region=region, measured=meas, n_samples=0),
        dict(dhat0=(0.98 * D0[0], D0[1]), check_step=False),
        t_end,
        dt,
        u,
        note=f"{formulation}, sensors {meas}",
    )


def _measure(
    N: int,
    p: int,
    method: str,
    col: Column,
    x0: np.ndarray,
    model_time: float,
    design: Any,
    start: dict,
    t_end: float,
    dt: float,
    u: np.ndarray,
    note: str = "",
) -> ScaleRow:
    """The row of one size: the plant alone and the plant with the observer that ``design()`` gives,
    after the reflux step ``u``; the RMS error over the second half of the run."""
    n_steps = u.shape[0] - 1
    plant_step = simulate(col, t_end=t_end, dt=dt, u=u, d=D0, x0=x0, record_every=100).info["core_time"] / n_steps
    t0 = time.perf_counter()
    try:
        obs = design()
    except PuioError as exc:
        fail = f"design failed: {exc}"
        return ScaleRow(
            N, p, model_time, method, time.perf_counter() - t0, None, plant_step * 1e6, None, None, None, fail
        )
    design_time = time.perf_counter() - t0
    with warnings.catch_warnings():  # the region holds d at D0: any d-hat off it is flagged OUTSIDE_REGION,
        warnings.simplefilter("ignore", PlausibilityWarning)  # which this study measures as the error instead
        res = simulate(col, obs, t_end=t_end, dt=dt, u=u, d=D0, x0=x0, record_every=100, **start)
    e = np.abs(res.error)
    after = res.t >= t_end / 2
    return ScaleRow(
        trays=N,
        measurements=p,
        model_time_s=model_time,
        design_method=method,
        design_time_s=design_time,
        certified_decay=obs.decay,
        plant_time_per_step_us=plant_step * 1e6,
        loop_time_per_step_us=res.info["core_time"] / n_steps * 1e6,
        error_rms=float(np.sqrt(np.mean(e[after] ** 2))),
        error_final=float(e[-1].max()),
        note=note,
    )
