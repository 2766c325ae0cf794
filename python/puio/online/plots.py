"""Plots of recorded runs: :func:`plot_estimates` draws estimates against a reference (the truth of a
simulation, or lab values at their own times) with a band of ``band`` standard deviations when they
are given; the title above the axes and the legend in the figure's right margin, off the data.
matplotlib is imported when a plot is drawn.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .._util.validate import as_array, choice, positive
from ..errors import ArgumentError, DimensionError

__all__ = ["plot_estimates"]

Array = NDArray[np.float64]

#: Names of the unknown inputs of a column observer.
_COLUMN_UNKNOWNS = ("F", "zF")


def plot_estimates(
    result: Any,
    reference: Any = None,
    *,
    std: Any = None,
    band: float = 2.0,
    which: str = "dhat",
    columns: Sequence[int] | None = None,
    names: Sequence[str] | None = None,
    title: str | None = None,
    figsize: tuple[float, float] | None = None,
) -> Any:
    """Estimates over time, one panel per estimated quantity, with a reference and a band.

    Parameters
    ----------
    result : SimulationResult, object or tuple
        A result of :func:`puio.simulate` or :func:`puio.estimate` (or any object with ``t`` and the
        array ``which``, and optionally ``<which>_std``), or a tuple ``(t, values)`` or
        ``(t, values, std)``.
    reference : "truth", array_like or tuple, optional
        ``"truth"``: the result's ``d`` (or ``x``); an array at the result's times, shape like the
        estimates; or ``(t_ref, values)``: values at their own times (lab samples, drawn as markers).
    std : array_like, optional
        Standard deviations of the estimates (shape like them); default the result's
        ``<which>_std`` when it has one.
    band : float
        The band drawn is ``estimate ± band * std``.
    which : {"dhat", "xhat"}
        What of a result to draw.
    columns : sequence of int, optional
        Which columns (default all of ``dhat``; required for ``xhat``, e.g. trays minus one).
    names : sequence of str, optional
        Panel labels (default ``F``, ``zF`` for a column's two unknown inputs, else ``which[j]``).
    title : str, optional
        The figure's title.
    figsize : (float, float), optional
        Inches; default 8 wide and 2.4 per panel.

    Returns
    -------
    matplotlib.figure.Figure

    Raises
    ------
    ArgumentError
        A result without the arrays asked for, or shapes that do not match.

    Examples
    --------
    >>> import numpy as np
    >>> t = np.linspace(0, 10, 50)
    >>> fig = plot_estimates((t, np.c_[np.sin(t)], np.full((50, 1), 0.1)), reference=np.c_[np.sin(t)])
    >>> len(fig.axes), len(fig.axes[0].collections)
    (1, 1)
    """
    import matplotlib.pyplot as plt

    which = choice("which", which, ("dhat", "xhat"))
    k = positive("band", band, allow_zero=True)
    t, values, given_std, truth = _arrays(result, which)
    if columns is not None:
        cols = [int(c) for c in columns]
        if any(not 0 <= c < values.shape[1] for c in cols):
            raise ArgumentError(f"`columns` must be indices below {values.shape[1]}, got {list(columns)}")
    elif which == "xhat" and values.shape[1] > 8:
        raise ArgumentError(f"`columns`: pick up to 8 of the {values.shape[1]} states to draw (e.g. the sensor trays)")
    else:
        cols = list(range(values.shape[1]))
    s = given_std if std is None else _same("std", std, values)
    ref_t, ref = _reference(reference, truth, t, values)
    labels = _names(names, which, values.shape[1], cols)
    fig, axes = plt.subplots(len(cols), 1, sharex=True, squeeze=False, figsize=figsize or (8.0, 0.6 + 2.4 * len(cols)))
    for ax, j, label in zip(axes[:, 0], cols, labels, strict=True):
        ax.plot(t, values[:, j], color="C0", lw=1.2, label="estimate")
        if s is not None and k > 0:
            ax.fill_between(
                t, values[:, j] - k * s[:, j], values[:, j] + k * s[:, j], color="C0", alpha=0.2, lw=0, label=f"±{k:g}σ"
            )
        if ref is not None:
            if ref_t is t:
                ax.plot(ref_t, ref[:, j], color="k", lw=1.0, ls="--", label="reference")
            else:
                ax.plot(ref_t, ref[:, j], "o", color="C3", ms=4, label="reference")
        ax.set_ylabel(label)
        ax.margins(x=0)
        ax.grid(alpha=0.3)
    axes[-1, 0].set_xlabel("t (min)")
    handles, texts = axes[0, 0].get_legend_handles_labels()
    fig.subplots_adjust(right=0.8, top=0.9 if title else 0.97)
    fig.legend(handles, texts, loc="upper left", bbox_to_anchor=(0.81, 0.9 if title else 0.97), frameon=False)
    if title:
        fig.suptitle(title, y=0.98)
    return fig


def _arrays(result: Any, which: str) -> tuple[Array, Array, Array | None, Array | None]:
    """``(t, values, std or None, truth or None)`` of a result or a tuple."""
    if isinstance(result, tuple):
        if len(result) not in (2, 3):
            raise ArgumentError("`result` as a tuple must be (t, values) or (t, values, std)")
        t = as_array("result[0] (t)", result[0], ndim=1)
        v = _columns2d("result[1] (values)", result[1], t.size)
        s = _same("result[2] (std)", result[2], v) if len(result) == 3 else None
        return t, v, s, None
    if not hasattr(result, "t") or getattr(result, which, None) is None:
        raise ArgumentError(f"`result` must have `t` and `{which}` (a result with an observer), or be (t, values)")
    t = as_array("result.t", result.t, ndim=1)
    v = _columns2d(f"result.{which}", getattr(result, which), t.size)
    std = getattr(result, f"{which}_std", None)
    s = None if std is None else _same(f"result.{which}_std", std, v)
    truth = getattr(result, "d" if which == "dhat" else "x", None)
    return t, v, s, None if truth is None else _same("the truth", truth, v)


def _columns2d(name: str, a: Any, n: int) -> Array:
    arr = as_array(name, a, finite=False)
    arr = arr[:, None] if arr.ndim == 1 else arr
    if arr.ndim != 2 or arr.shape[0] != n:
        raise DimensionError(f"`{name}` must have {n} rows (one per time), got shape {arr.shape}")
    return arr


def _same(name: str, a: Any, like: Array) -> Array:
    arr = _columns2d(name, a, like.shape[0])
    if arr.shape != like.shape:
        raise DimensionError(f"`{name}` must have shape {like.shape} (like the estimates), got {arr.shape}")
    if np.any(arr[np.isfinite(arr)] < 0) and name.endswith("std"):
        raise ArgumentError(f"`{name}`: standard deviations must be >= 0")
    return arr


def _reference(reference: Any, truth: Array | None, t: Array, values: Array) -> tuple[Any, Array | None]:
    if reference is None:
        return None, None
    if isinstance(reference, str):
        if reference != "truth":
            raise ArgumentError(f"`reference` must be 'truth', an array or (t, values), got {reference!r}")
        if truth is None:
            raise ArgumentError("`reference='truth'` needs a result that knows the truth (from puio.simulate)")
        return t, truth
    if isinstance(reference, tuple):
        if len(reference) != 2:
            raise ArgumentError("`reference` as a tuple must be (t_ref, values)")
        rt = as_array("reference[0] (t_ref)", reference[0], ndim=1)
        rv = _columns2d("reference[1] (values)", reference[1], rt.size)
        if rv.shape[1] != values.shape[1]:
            raise DimensionError(f"`reference` values must have {values.shape[1]} columns, got {rv.shape[1]}")
        return rt, rv
    return t, _same("reference", reference, values)


def _names(names: Sequence[str] | None, which: str, width: int, cols: list[int]) -> list[str]:
    if names is not None:
        out = [str(n) for n in names]
        if len(out) != len(cols):
            raise ArgumentError(f"`names` must have {len(cols)} entries (one per panel), got {len(out)}")
        return out
    if which == "dhat" and width == 2:
        return [_COLUMN_UNKNOWNS[c] for c in cols]
    return [f"{which}[{c}]" for c in cols]
