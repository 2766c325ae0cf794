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
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ._files import save_figure
from ._signals import step_grid
from ._validate import integer_like, positive
from .column import Column
from .errors import ArgumentError, PuioError
from .nonlinear import Region, design_nonlinear_observer
from .observer import design_observer
from .sensors import sensor_layout
from .simulate import simulate
from .vle import ConstantVolatility, ModifiedRaoult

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
    t_end, dt, _ = step_grid(t_end, dt)
    box, decay = positive("box", box), positive("decay", decay, allow_zero=True)
    if isinstance(trays, (str, bytes)) or not isinstance(trays, Sequence) or len(trays) == 0:
        raise ArgumentError(f"`trays` must be a non-empty sequence of integers >= 5, got {trays!r:.80}")
    trays = [integer_like(f"trays[{i}]", N, minimum=5, maximum=100_000) for i, N in enumerate(trays)]
    if formulation not in ("dynamic", "compartment"):
        raise ArgumentError(f"`formulation` must be 'dynamic' or 'compartment', got {formulation!r}")
    if sensors is not None and (isinstance(sensors, bool) or not isinstance(sensors, int) or sensors < 2):
        raise ArgumentError(f"`sensors` must be an integer >= 2 or None, got {sensors!r}")
    if sensors is not None:
        return _few_sensor_study(list(trays), t_end, dt, box, given_vle, sensors, formulation, verbose)
    rows = []
    say = print if verbose else (lambda *a, **k: None)
    for N in trays:
        t0 = time.perf_counter()
        col = Column(N, N // 2 + 1, 0.5, vle)
        red = col.reduce()
        poly = red.polytope(L=(L0 * (1 - box), L0 * (1 + box)), V=(V0 * (1 - box), V0 * (1 + box)), d=D0)
        x0 = col.steady_state((L0, V0), D0)
        model_time = time.perf_counter() - t0
        meth = method if method != "auto" else ("lmi" if N <= 21 else "riccati")
        n_steps = int(round(t_end / dt))

        t_grid = np.arange(n_steps + 1) * dt
        u = np.column_stack([np.where(t_grid >= 10.0, L0 * (1 + box / 2), L0), np.full(n_steps + 1, V0)])
        plant_only = simulate(col, t_end=t_end, dt=dt, u=u, d=D0, x0=x0, record_every=100)
        plant_step = plant_only.info["core_time"] / n_steps
        t0 = time.perf_counter()
        try:
            obs = design_observer(poly, decay=decay, method=meth)
            design_time = time.perf_counter() - t0
        except PuioError as exc:
            design_time = time.perf_counter() - t0
            rows.append(
                ScaleRow(
                    N,
                    poly.n_outputs,
                    model_time,
                    meth,
                    design_time,
                    None,
                    plant_step * 1e6,
                    None,
                    None,
                    None,
                    f"design failed: {exc}",
                )
            )
            say(rows[-1])
            continue
        res = simulate(
            col,
            obs,
            t_end=t_end,
            dt=dt,
            u=u,
            d=D0,
            x0=x0,
            xhat0=np.clip(x0 + 0.01, 0, 1),
            dhat0=D0,
            record_every=100,
        )
        e = np.abs(res.error)
        after = res.t >= t_end / 2
        rows.append(
            ScaleRow(
                trays=N,
                measurements=poly.n_outputs,
                model_time_s=model_time,
                design_method=meth,
                design_time_s=design_time,
                certified_decay=obs.decay,
                plant_time_per_step_us=plant_step * 1e6,
                loop_time_per_step_us=res.info["core_time"] / n_steps * 1e6,
                error_rms=float(np.sqrt(np.mean(e[after] ** 2))),
                error_final=float(e[-1].max()),
            )
        )
        say(rows[-1])
    n = [r.trays for r in rows]
    exps = {
        "plant": _fit(n, [r.plant_time_per_step_us for r in rows]),
        "plant+observer": _fit(n, [r.loop_time_per_step_us for r in rows]),
        "design": _fit(n, [r.design_time_s for r in rows]),
    }
    settings = dict(
        trays=list(trays), t_end=t_end, dt=dt, box=box, decay=decay, method=method, vle=repr(vle), sensors=None
    )
    return ScaleStudy(rows, {k: v for k, v in exps.items() if v is not None}, settings)


def _few_sensor_study(
    trays: list[int], t_end: float, dt: float, box: float, vle: Any, k: int, formulation: str, verbose: bool
) -> ScaleStudy:
    """The study with ``k`` sensors and the nonlinear observer (see :func:`scale_study`)."""
    rows = []
    say = print if verbose else (lambda *a, **kw: None)
    n_steps = int(round(t_end / dt))
    t_grid = np.arange(n_steps + 1) * dt
    u = np.column_stack([np.where(t_grid >= 10.0, L0 * (1 + box / 2), L0), np.full(n_steps + 1, V0)])
    for N in trays:
        t0 = time.perf_counter()
        # without a given VLE, columns above 41 trays keep its separation: alpha^(N - 1) = 1.5^40 (at
        # alpha 1.5 a 321-tray column is pure to 1e-28, and no sensor sees the feed there)
        vle_n = ConstantVolatility(1.5 ** (40 / max(40, N - 1))) if vle is None else vle
        col = Column(N, N // 2 + 1, 0.5, vle_n)
        x0 = col.steady_state((L0, V0), D0)
        meas = sensor_layout(col, (L0, V0), D0, n_sensors=min(k, N), noise=1e-3).trays
        model = col if formulation == "dynamic" else col.reduce(measured=meas)
        model_time = time.perf_counter() - t0
        plant_only = simulate(col, t_end=t_end, dt=dt, u=u, d=D0, x0=x0, record_every=100)
        plant_step = plant_only.info["core_time"] / n_steps
        region = Region(
            u=[(L0 * (1 - box), L0 * (1 + box)), (V0 * (1 - box), V0 * (1 + box))], d=[D0[:1] * 2, D0[1:] * 2]
        )
        t0 = time.perf_counter()
        try:
            obs = design_nonlinear_observer(model, region=region, measured=meas, n_samples=0)
        except PuioError as exc:
            rows.append(
                ScaleRow(
                    N,
                    k,
                    model_time,
                    "nonlinear",
                    time.perf_counter() - t0,
                    None,
                    plant_step * 1e6,
                    None,
                    None,
                    None,
                    f"design failed: {exc}",
                )
            )
            say(rows[-1])
            continue
        design_time = time.perf_counter() - t0
        res = simulate(
            col,
            obs,
            t_end=t_end,
            dt=dt,
            u=u,
            d=D0,
            x0=x0,
            dhat0=(0.98 * D0[0], D0[1]),
            record_every=100,
            check_step=False,
        )
        e = np.abs(res.error)
        after = res.t >= t_end / 2
        rows.append(
            ScaleRow(
                trays=N,
                measurements=len(meas),
                model_time_s=model_time,
                design_method="nonlinear",
                design_time_s=design_time,
                certified_decay=obs.decay,
                plant_time_per_step_us=plant_step * 1e6,
                loop_time_per_step_us=res.info["core_time"] / n_steps * 1e6,
                error_rms=float(np.sqrt(np.mean(e[after] ** 2))),
                error_final=float(e[-1].max()),
                note=f"{formulation}, sensors {meas}",
            )
        )
        say(rows[-1])
    n = [r.trays for r in rows]
    exps = {
        "plant": _fit(n, [r.plant_time_per_step_us for r in rows]),
        "plant+observer": _fit(n, [r.loop_time_per_step_us for r in rows]),
        "design": _fit(n, [r.design_time_s for r in rows]),
    }
    settings = dict(
        trays=trays,
        t_end=t_end,
        dt=dt,
        box=box,
        vle="alpha = 1.5^(40 / max(40, N - 1))" if vle is None else repr(vle),
        sensors=k,
        formulation=formulation,
    )
    return ScaleStudy(rows, {key: v for key, v in exps.items() if v is not None}, settings)
