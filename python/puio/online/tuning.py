"""Tuning from data: :func:`tune` chooses the process intensities ``process=(q_x, q_F, q_zF)`` of the
nonlinear observer's Kalman design from a recorded run, by the likelihood of its innovations over a
grid (the prediction-error method), checks the stated sensor noise against the data, and tests the
innovations of the chosen design for whiteness (Ljung–Box).

The innovation of sample ``k`` is ``e_k = y_k - h(xhat_k^-)``, the reading against the prediction of
the observer before it sees ``y_k`` (``xhat_k^- = xhat_k - M (y_k - y_{k-1})``: the estimate at
``t_k`` with the previous reading still held). With Gaussian innovations of unknown covariance, the
likelihood concentrated over that covariance is ``-(K/2) (log det S_hat + p)`` with ``S_hat`` the
sample covariance of the innovations: the design whose innovations have the smallest generalised
variance is the most likely. The gains differ between candidates only through ``process``; the
region's steady states at the middle of ``d`` are all they need, so candidates are designed on that
slice of the region (the same gains) and only the chosen one over the whole region.
"""

from __future__ import annotations

import itertools
import time
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import stats

from .._util.validate import as_array, choice, integer, positive
from ..column.model import Column
from ..column.reduced import ReducedColumn
from ..errors import ArgumentError, PlausibilityWarning
from ..observers.design import design_observer
from ..observers.nonlinear import NonlinearObserver
from ..observers.region import Region, estimate_bounds
from ..observers.schedule import INPUT_NAMES, schedule_names
from ..simulation import recorded  # as a module: recorded imports this package's core
from .historian import Samples, prepare, resample

__all__ = ["tune", "Tuning", "innovations", "ljung_box", "noise_from_data", "DEFAULT_GRID"]

Array = NDArray[np.float64]

#: The default grid of each intensity (per minute).
DEFAULT_GRID = {
    "q_x": (1e-8, 1e-6, 1e-4),
    "q_F": (1e-7, 1e-6, 1e-5, 1e-4, 1e-3, 1e-2, 1e-1),
    "q_zF": (1e-8, 1e-6, 1e-4),
}

#: The design options of the observer a tuning passes on (taken from a designed observer).
_PASSED = ("noise", "measured", "output", "schedule", "schedule_points", "schedule_by", "unknown_inputs")


@dataclass(frozen=True)
class Tuning:
    """What :func:`tune` chose, and why.

    Attributes
    ----------
    observer : NonlinearObserver
        The observer designed over the whole region with the chosen intensities.
    process : tuple of float
        The chosen ``(q_x, q_F, q_zF)``.
    sample_time : float
        The sampling period the design used (min; the data's sampling period unless given).
    table : list of dict
        One row per design tried: ``q_x``, ``q_F``, ``q_zF``, ``nll`` (the negative log-likelihood per
        sample, concentrated) and ``innovation_std`` (per sensor).
    whiteness : dict
        The Ljung–Box test of the chosen design's normalised innovations per sensor: ``lags``,
        ``Q``, ``p_value`` (a small p-value: the innovations are correlated, the model or the tuning
        leaves structure in the data).
    noise : dict
        ``stated`` (the design's noise), ``from_data`` (estimated from second differences of the
        readings), ``innovation_std`` and ``consistent`` (per sensor: the stated noise within a factor
        2 of the data's, and not above the innovations' spread).
    tuning_time, design_time : float
        Seconds of the search and of the final design.
    """

    observer: NonlinearObserver
    process: tuple[float, float, float]
    sample_time: float
    table: list[dict] = field(default_factory=list)
    whiteness: dict = field(default_factory=dict)
    noise: dict = field(default_factory=dict)
    tuning_time: float = 0.0
    design_time: float = 0.0

    def format_table(self) -> str:
        """The likelihood table as markdown, best first."""
        rows = sorted(self.table, key=lambda r: r["nll"])
        out = ["| q_x | q_F | q_zF | -log L / sample | innovation std |", "|---:|---:|---:|---:|---|"]
        for r in rows:
            std = ", ".join(f"{s:.3g}" for s in r["innovation_std"])
            out.append(f"| {r['q_x']:.0e} | {r['q_F']:.0e} | {r['q_zF']:.0e} | {r['nll']:.4f} | {std} |")
        return "\n".join(out)

    def __repr__(self) -> str:
        q = ", ".join(f"{v:.0e}" for v in self.process)
        return (
            f"Tuning(process=({q}), sample_time={self.sample_time:g}, tried={len(self.table)}, "
            f"white={bool(np.all(np.asarray(self.whiteness.get('p_value', [1.0])) > 0.01))}, "
            f"noise_consistent={bool(np.all(self.noise.get('consistent', [True])))}, "
            f"tuning_time={self.tuning_time:.2f} s)"
        )


def tune(
    model: Column | ReducedColumn | NonlinearObserver,
    t: ArrayLike | Samples,
    u: ArrayLike | None = None,
    y: ArrayLike | None = None,
    *,
    d: ArrayLike | None = None,
    region: Region | None = None,
    noise: float | ArrayLike | None = None,
    sample_time: float | None = None,
    grid: dict[str, Sequence[float]] | None = None,
    search: str = "coordinate",
    skip: float | None = None,
    n_samples: int = 2000,
    **design: Any,
) -> Tuning:
    """Chooses ``process=(q_x, q_F, q_zF)`` of the nonlinear observer's Kalman design
    (``method="riccati"``) from a recorded run, by the likelihood of its innovations.

    Parameters
    ----------
    model : Column, ReducedColumn or NonlinearObserver
        The model to design for, or a designed (Riccati) observer whose model, region, noise,
        sensors and schedule are kept.
    t : array_like or Samples
        Sample times (min), or :class:`~puio.online.historian.Samples` from
        :func:`~puio.online.historian.prepare` (then no ``u``, ``y``). Unequally spaced samples are
        put on the grid of their nominal step (:func:`~puio.online.historian.resample`).
    u, y : array_like, optional
        Known inputs and readings (NaN where missing).
    d : array_like, optional
        The recorded measured disturbances, for an observer designed with some of ``(F, zF)``
        measured (``unknown_inputs=("zF",)``), as for :func:`puio.estimate`.
    region : Region, optional
        The design region (required with a model).
    noise : float or array_like, optional
        The sensors' noise standard deviation (required with a model): checked against the data.
    sample_time : float, optional
        The design's sampling period (min); default the data's step (the grid's, when resampled).
    grid : dict, optional
        Values to try for ``"q_x"``, ``"q_F"``, ``"q_zF"`` (default :data:`DEFAULT_GRID`).
    search : {"coordinate", "sweep", "grid"}
        ``"coordinate"`` (the default): ``q_F``, then ``q_zF``, then ``q_x``, repeated until none moves,
        each walking from its current value (``process`` of the observer, or the middle of its grid) to
        the better neighbour on the grid while the likelihood improves (it assumes the likelihood has
        one peak along each intensity, as it has on the records tried); ``"sweep"``: the same passes,
        each over the whole grid of its intensity; ``"grid"``: every combination.
    skip : float, optional
        Minutes of start-up left out of the likelihood (default a tenth of the record).
    n_samples : int
        The final design's sampled Jacobians (as for :func:`puio.design_observer`).
    **design
        Other options of :func:`~puio.observers.nonlinear_design.design_nonlinear_riccati`
        (``measured``, ``output``, ``schedule``, ``dhat_bounds``, ``decay``).

    Returns
    -------
    Tuning

    Raises
    ------
    ArgumentError
        A model without ``region`` or ``noise``, an observer not designed by ``method="riccati"``, a
        grid with a negative or unknown intensity, too few samples after ``skip``.
    """
    start = time.perf_counter()
    base, region, opts = _design_arguments(model, region, noise, design)
    samples = t if isinstance(t, Samples) else prepare(t, u, y, d=d)
    if isinstance(t, Samples) and (u is not None or y is not None or d is not None):
        raise ArgumentError("pass `u`, `y` and `d` inside the Samples, not beside them")
    steps = np.diff(samples.t)
    step = samples.info["median_step"]
    if np.abs(steps - step).max() > 1e-6 * step:
        samples = resample(samples)
        step = samples.info["resampled"]
    h = step if sample_time is None else positive("sample_time", sample_time)
    search = choice("search", search, ("coordinate", "sweep", "grid"))
    values = _grid(grid)
    span = samples.t[-1] - samples.t[0]
    begin = samples.t[0] + (0.1 * span if skip is None else positive("skip", skip, allow_zero=True))
    use = samples.t >= begin
    if use.sum() < 10:
        raise ArgumentError(f"`skip`: only {int(use.sum())} samples remain after it, at least 10 are needed")
    d_mid = np.asarray(region.d, dtype=float).mean(axis=1)
    slice_ = replace(region, d=[(v, v) for v in d_mid])
    bounds = estimate_bounds(region, opts.pop("dhat_bounds", None))
    cache: dict[tuple[float, float, float], dict] = {}

    on_slice = _slice_options(opts)

    def score(q: tuple[float, float, float]) -> float:
        if q not in cache:
            obs = design_observer(
                base, region=slice_, sample_time=h, process=q, dhat_bounds=bounds, n_samples=0, **on_slice
            )
            e = innovations(obs, samples.t, samples.u, samples.y, d=samples.d)[use]
            e = e[~np.isnan(e).any(axis=1)]
            cache[q] = dict(q_x=q[0], q_F=q[1], q_zF=q[2], nll=_nll(e), innovation_std=e.std(axis=0), e=e)
        return float(cache[q]["nll"])

    best = _search(score, values, search, tuple(opts.pop("process", ())) or None)
    score(best)  # designed even when the grid left nothing to compare it with
    tuning_time = time.perf_counter() - start
    t_design = time.perf_counter()
    final = design_observer(
        base, region=region, sample_time=h, process=best, dhat_bounds=bounds, n_samples=n_samples, **opts
    )
    e = cache[best]["e"]
    stated = np.broadcast_to(np.asarray(opts["noise"], dtype=float), (e.shape[1],))
    data_noise = noise_from_data(samples.y[use])
    istd = cache[best]["innovation_std"]
    consistent = (stated <= 2 * data_noise) & (stated >= 0.5 * data_noise) & (stated <= 1.2 * istd)
    return Tuning(
        observer=final,
        process=best,
        sample_time=h,
        table=[{k: v for k, v in r.items() if k != "e"} for r in cache.values()],
        whiteness=ljung_box(e / e.std(axis=0)),
        noise=dict(stated=stated.copy(), from_data=data_noise, innovation_std=istd, consistent=consistent),
        tuning_time=tuning_time,
        design_time=time.perf_counter() - t_design,
    )


def _slice_options(opts: dict) -> dict:
    """The options of a candidate's design on the slice at the middle of ``d``: a schedule without
    the inputs of ``d`` (the slice fixes them; the final design has the whole schedule)."""
    names = schedule_names(opts.get("schedule", "u"))
    if names is None or all(INPUT_NAMES.index(n) < 2 for n in names):
        return opts
    kept = tuple(n for n in names if INPUT_NAMES.index(n) < 2)
    out = {k: v for k, v in opts.items() if k not in ("schedule_points", "schedule_by")}
    out["schedule"] = kept or None
    return out


def innovations(
    observer: NonlinearObserver, t: ArrayLike, u: ArrayLike, y: ArrayLike, d: ArrayLike | None = None
) -> Array:
    """The innovations ``y_k - h(xhat_k^-)`` of an observer on equally spaced data (NaN where a
    reading is missing; the first row NaN: there is no prediction before the first sample).

    Parameters
    ----------
    observer : NonlinearObserver
        The observer.
    t, u, y : array_like
        Equally spaced data, as for :func:`puio.estimate` (NaN in ``y`` held over the gap).
    d : array_like, optional
        The recorded measured disturbances of an observer that measures some of ``(F, zF)``.

    Returns
    -------
    ndarray, shape (K, p)
    """
    ya = as_array("y", y, ndim=2, finite=False)
    with warnings.catch_warnings():  # candidates designed on a slice of the region sit outside it by design
        warnings.simplefilter("ignore", PlausibilityWarning)
        est = recorded.estimate(observer, t, u, ya, d=d, missing="hold")
    held = est.y
    if est.xhat is None:  # an observer's run always has estimates
        raise ArgumentError("`observer` gave no estimates")
    x_prior = est.xhat.copy()
    if np.any(observer.M):  # the feedthrough of the reading: before y_k, y_{k-1} is the one held
        dy = np.vstack([np.zeros((1, held.shape[1])), np.diff(held, axis=0)])
        x_prior[:, observer.form.states] -= dy @ observer.M.T
    form = observer.form
    pred = np.array([form.outputs(x) for x in x_prior])
    e = ya - pred
    e[0] = np.nan
    return e


def ljung_box(e: ArrayLike, lags: int | None = None) -> dict:
    """The Ljung–Box portmanteau test of each column of ``e`` for whiteness.

    ``Q = n (n + 2) sum_{k=1}^{h} r_k^2 / (n - k)``, chi-squared with ``h`` degrees of freedom under
    white noise (``r_k`` the autocorrelation at lag ``k``).

    Parameters
    ----------
    e : array_like, shape (n, p) or (n,)
        The series (finite).
    lags : int, optional
        ``h``; default ``min(20, n // 5)``.

    Returns
    -------
    dict
        ``lags``, ``Q`` and ``p_value`` (arrays of one value per column).

    Examples
    --------
    >>> import numpy as np
    >>> w = np.random.default_rng(0).standard_normal(2000)
    >>> bool(ljung_box(w)["p_value"][0] > 0.01), bool(ljung_box(np.cumsum(w))["p_value"][0] < 1e-6)
    (True, True)
    """
    a = as_array("e", e)
    a = a[:, None] if a.ndim == 1 else a
    n = a.shape[0]
    h = min(20, n // 5) if lags is None else integer("lags", lags, minimum=1, maximum=n - 2)
    if h < 1:
        raise ArgumentError(f"`e` must hold at least 5 samples for the Ljung–Box test, got {n}")
    c = a - a.mean(axis=0)
    var = (c**2).sum(axis=0)
    r = np.array([(c[k:] * c[:-k]).sum(axis=0) / var for k in range(1, h + 1)])
    q = n * (n + 2) * ((r**2) / (n - np.arange(1, h + 1))[:, None]).sum(axis=0)
    return dict(lags=h, Q=q, p_value=stats.chi2.sf(q, h))


def noise_from_data(y: ArrayLike) -> Array:
    """The noise standard deviation of each sensor estimated from its readings alone: the robust
    spread of second differences (``1.4826 MAD(Δ²y) / sqrt(6)``), which white noise dominates when the
    process is smooth over three samples.

    Parameters
    ----------
    y : array_like, shape (K, p)
        Readings, NaN where missing (differences across a missing reading are left out).

    Returns
    -------
    ndarray, shape (p,)
    """
    a = as_array("y", y, ndim=2, finite=False)
    d2 = a[2:] - 2 * a[1:-1] + a[:-2]
    out = np.empty(a.shape[1])
    for j in range(a.shape[1]):
        v = d2[:, j][~np.isnan(d2[:, j])]
        out[j] = 1.4826 * np.median(np.abs(v - np.median(v))) / np.sqrt(6.0) if v.size else np.nan
    return out


def _nll(e: Array) -> float:
    """The concentrated Gaussian negative log-likelihood per sample of innovations ``e``."""
    if e.shape[0] <= e.shape[1]:
        raise ArgumentError(f"too few complete innovations ({e.shape[0]}) for {e.shape[1]} sensors")
    sign, logdet = np.linalg.slogdet(e.T @ e / e.shape[0])
    if sign <= 0:
        return np.inf
    return 0.5 * (logdet + e.shape[1] * (1.0 + np.log(2 * np.pi)))


def _design_arguments(model: Any, region: Any, noise: Any, design: dict) -> tuple[Column | ReducedColumn, Region, dict]:
    """``(model, region, design options)`` from a model and options, or from a designed observer."""
    if isinstance(model, NonlinearObserver):
        req = model.requested
        if req.get("method") != "riccati":
            raise ArgumentError(
                f"`model`: tuning chooses the intensities of method='riccati', this observer's is {req.get('method')!r}"
            )
        opts = {k: req[k] for k in _PASSED if k in req}
        opts["measured"] = list(opts.get("measured", model.measured))
        opts.setdefault("dhat_bounds", model.d_bounds)
        opts.setdefault("decay", req.get("decay", 0.0))
        opts["process"] = tuple(float(v) for v in req.get("process", ()))
        if noise is not None:
            opts["noise"] = noise
        opts.update(design)
        return model.model, model.region if region is None else region, opts
    if not isinstance(model, (Column, ReducedColumn)):
        raise ArgumentError(
            f"`model` must be a puio.Column, ReducedColumn or NonlinearObserver, got {type(model).__name__}"
        )
    if region is None or noise is None:
        raise ArgumentError("`region` and `noise` are needed to design the observer of a model")
    if not isinstance(region, Region):
        raise ArgumentError(f"`region` must be a puio.Region, got {type(region).__name__}")
    for bad in ("method", "certify", "sample_time", "n_samples", "region"):
        if bad in design:
            raise ArgumentError(f"`{bad}` is not a design option of tune (it designs method='riccati')")
    return model, region, dict(design, noise=noise)


def _grid(grid: dict[str, Sequence[float]] | None) -> dict[str, tuple[float, ...]]:
    values = dict(DEFAULT_GRID)
    for key, vals in (grid or {}).items():
        if key not in DEFAULT_GRID:
            raise ArgumentError(f"`grid` keys must be among {list(DEFAULT_GRID)}, got {key!r}")
        a = as_array(f"grid[{key!r}]", vals, ndim=1)
        if a.size == 0 or np.any(a < 0):
            raise ArgumentError(f"`grid[{key!r}]` must hold intensities >= 0, got {a.tolist()}")
        values[key] = tuple(float(v) for v in np.unique(a))
    return values


def _search(
    score: Any, values: dict[str, tuple[float, ...]], search: str, start: tuple | None
) -> tuple[float, float, float]:
    """The best ``(q_x, q_F, q_zF)`` by ``score`` over the grid: every combination (``"grid"``), or
    coordinate by coordinate (``q_F``, ``q_zF``, ``q_x``, repeated until none moves), each over its whole
    grid (``"sweep"``) or walking from the current value to the better neighbour while it improves
    (``"coordinate"``)."""
    keys = ("q_x", "q_F", "q_zF")
    if search == "grid":
        q_x, q_F, q_zF = min(itertools.product(*(values[k] for k in keys)), key=score)
        return (q_x, q_F, q_zF)

    def nearest(vals: tuple[float, ...], v: float) -> int:
        return min(range(len(vals)), key=lambda a: abs(np.log10(max(vals[a], 1e-300)) - np.log10(max(v, 1e-300))))

    idx = (
        [len(values[k]) // 2 for k in keys]
        if start is None
        else [nearest(values[k], v) for k, v in zip(keys, start, strict=True)]
    )

    def at(i: int, j: int) -> tuple[float, float, float]:
        q = [values[k][m] for k, m in zip(keys, idx, strict=True)]
        q[i] = values[keys[i]][j]
        return (q[0], q[1], q[2])

    def walk(i: int) -> int:
        n, j = len(values[keys[i]]), idx[i]
        if search == "sweep":
            return min(range(n), key=lambda m: score(at(i, m)))
        near = [m for m in (j - 1, j + 1) if 0 <= m < n]
        if not near:
            return j
        step = min(near, key=lambda m: score(at(i, m))) - j
        while 0 <= j + step < n and score(at(i, j + step)) < score(at(i, j)):
            j += step
        return j

    for _ in range(4):
        moved = False
        for i in (1, 2, 0):
            j = walk(i)
            moved |= j != idx[i]
            idx[i] = j
        if not moved:
            break
    return at(1, idx[1])
