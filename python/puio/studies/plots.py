"""Plots of simulation results (matplotlib, imported only when a plot is asked for).

Each function takes a :class:`puio.SimulationResult` and returns the matplotlib figure; pass
``ax`` (one axes, or a sequence of them) to draw into an existing figure.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from ..errors import ArgumentError

__all__ = ["states", "errors", "unknown_inputs", "inputs", "weights"]


def _axes(ax: Any, n: int, *, height: float = 2.0) -> tuple[Any, list[Any]]:
    import matplotlib.pyplot as plt

    if ax is None:
        fig, grid = plt.subplots(n, 1, sharex=True, figsize=(7.0, 1.0 + height * n), squeeze=False)
        return fig, list(grid[:, 0])
    axs: list[Any] = list(ax) if isinstance(ax, (Sequence, np.ndarray)) else [ax]
    if len(axs) < n:
        raise ArgumentError(f"`ax` must hold {n} axes for this plot, got {len(axs)}")
    return axs[0].figure, axs


def _labels(names: Sequence[str] | None, prefix: str, n: int) -> list[str]:
    return list(names) if names is not None else [f"{prefix}{j + 1}" for j in range(n)]


def _true_vs_estimate(
    res: Any,
    truth: Any,
    est: Any,
    true_label: str,
    which: Sequence[int] | None,
    labels: list[str],
    units: Sequence[str],
    ax: Any,
) -> Any:
    """One panel per column ``j`` in ``which``: ``truth`` and ``est`` (each if not None) against time."""
    idx = list(range(len(labels))) if which is None else list(which)
    fig, axs = _axes(ax, len(idx))
    for a, j in zip(axs, idx, strict=False):
        if truth is not None:
            a.plot(res.t, truth[:, j], "k-", lw=1.4, label=true_label)
        if est is not None:
            a.plot(res.t, est[:, j], "r--", lw=1.2, label="estimate")
        a.set_ylabel(f"{labels[j]} [{units[j]}]" if units[j] else labels[j])
        a.grid(alpha=0.3)
    axs[0].legend(loc="best", fontsize=8)
    axs[len(idx) - 1].set_xlabel("time [min]")
    return fig


def states(
    res: Any,
    *,
    ax: Any = None,
    which: Sequence[int] | None = None,
    names: Sequence[str] | None = None,
    unit: str = "mole fraction",
) -> Any:
    """Plant states and their estimates, one panel per state (``which``: 0-based indices)."""
    n = (res.x if res.x is not None else res.xhat).shape[1]
    return _true_vs_estimate(res, res.x, res.xhat, "plant", which, _labels(names, "x", n), [unit] * n, ax)


def errors(res: Any, *, ax: Any = None, names: Sequence[str] | None = None, log: bool = True) -> Any:
    """``|x - xhat|`` per state, on one axis (log scale by default)."""
    e = np.abs(res.error)
    fig, axs = _axes(ax, 1, height=3.5)
    a = axs[0]
    labels = _labels(names, "x", e.shape[1])
    for j in range(e.shape[1]):
        a.plot(res.t, np.maximum(e[:, j], 1e-16) if log else e[:, j], lw=1.1, label=f"|e| {labels[j]}")
    if log:
        a.set_yscale("log")
    a.set_xlabel("time [min]")
    a.set_ylabel("|x - x̂| [mole fraction]")
    a.grid(alpha=0.3, which="both")
    a.legend(loc="best", fontsize=8, ncol=2)
    return fig


def unknown_inputs(
    res: Any,
    *,
    ax: Any = None,
    which: Sequence[int] | None = None,
    names: Sequence[str] | None = None,
    units: Sequence[str] | None = None,
) -> Any:
    """Unknown inputs and their estimates, one panel each."""
    n = res.dhat.shape[1]
    unit_list = list(units) if units is not None else [""] * n
    return _true_vs_estimate(res, res.d, res.dhat, "unknown input", which, _labels(names, "d", n), unit_list, ax)


def inputs(
    res: Any,
    *,
    ax: Any = None,
    names: Sequence[str] | None = None,
    unit: str = "kmol/min",
    offset: Sequence[float] | None = None,
) -> Any:
    """Known inputs ``u`` (plus ``offset``, e.g. the operating point of a deviation model)."""
    u = res.u + (0 if offset is None else np.asarray(offset, float))
    labels = _labels(names, "u", u.shape[1])
    fig, axs = _axes(ax, u.shape[1])
    for j, a in enumerate(axs[: u.shape[1]]):
        a.plot(res.t, u[:, j], "b-", lw=1.4)
        a.set_ylabel(f"{labels[j]} [{unit}]")
        a.grid(alpha=0.3)
    axs[u.shape[1] - 1].set_xlabel("time [min]")
    return fig


def weights(res: Any, *, ax: Any = None) -> Any:
    """Scheduling weights ``eps_i`` over time."""
    fig, axs = _axes(ax, 1, height=3.0)
    a = axs[0]
    for j in range(res.weights.shape[1]):
        a.plot(res.t, res.weights[:, j], lw=1.3, label=f"ε{j + 1}")
    a.set_ylim(-0.05, 1.05)
    a.set_xlabel("time [min]")
    a.set_ylabel("weight [-]")
    a.grid(alpha=0.3)
    a.legend(loc="best", fontsize=8, ncol=4)
    return fig
