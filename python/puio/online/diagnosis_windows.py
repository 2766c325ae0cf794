"""The windows of the diagnosis' test (the docs page "When a sensor lies"): an observer's innovations,
their mean over each window, and the statistic ``m^T V^-1 m`` of that mean with its covariance
``V``: tracked along the run (:mod:`.diagnosis_covariance`), or the grid model's
(:mod:`.diagnosis_model`); a member's test computed only for the windows the decisions read
(:class:`MemberTest`); and the part of a statistic a fault's response leaves unexplained."""

from __future__ import annotations

import warnings
from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..observers.nonlinear import NonlinearObserver
from .diagnosis_covariance import CovarianceTrack
from .diagnosis_model import InnovationModel

__all__ = [
    "innovations",
    "window_means",
    "window_covariances",
    "grid_fallback",
    "tracked_statistics",
    "MemberTest",
    "fill_member_tests",
    "window_statistics",
    "unexplained",
    "fault_model",
]

Array = NDArray[np.float64]


def innovations(obs: NonlinearObserver, xhat: Array, y: Array) -> Array:
    """``y - h(xhat)`` of each sample (``xhat`` the full tray estimate before the sample is used)."""
    xm = np.clip(np.asarray(xhat) @ obs.C.T, 0.0, 1.0)
    if obs.output == "temperature":
        xm = obs.column.vle.bubble_point(xm.ravel()).reshape(xm.shape)  # type: ignore[union-attr]
    return np.asarray(y, dtype=float) - xm


def window_means(e: Array, starts: NDArray[np.intp], w: int) -> Array:
    """Mean of ``e`` over each window ``[s, s + w)`` (NaN samples left out)."""
    idx = starts[:, None] + np.arange(w)[None, :]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return np.nanmean(e[idx], axis=1)


def window_covariances(
    model: InnovationModel, weights: Array, starts: NDArray[np.intp], w: int, d: Array | None = None
) -> Array:
    """``(k, p, p)``: the grid model's covariance of each window's mean, blended at the window's mean
    weights and mean ``d`` (per sample, ``(T, 2)``: :meth:`InnovationModel.equivalent_d` of the
    estimated state; None: the model at the middle of the region's ``d``)."""
    idx = starts[:, None] + np.arange(w)[None, :]
    return model.at(weights[idx].mean(axis=1), None if d is None else d[idx].mean(axis=1))[0]


def grid_fallback(
    model: InnovationModel, weights: Array, x: Array, starts: NDArray[np.intp], w: int
) -> Callable[[NDArray[np.intp]], Array]:
    """The grid model's covariances of the windows ``idx`` of ``starts`` (a :class:`.CovarianceTrack`'s
    fallback), blended at :meth:`InnovationModel.equivalent_d` of the estimates ``x`` of their samples."""

    def at(idx: NDArray[np.intp]) -> Array:
        rows = (starts[idx][:, None] + np.arange(w)[None, :]).ravel()
        first = np.arange(idx.size, dtype=np.intp) * w
        return window_covariances(model, weights[rows], first, w, model.equivalent_d(weights[rows], x[rows]))

    return at


def tracked_statistics(
    track: CovarianceTrack, model: InnovationModel, t: Array, x: Array, u: Array, d: Array, weights: Array,
    means: Array, starts: NDArray[np.intp], w: int, present: NDArray[np.bool_] | None = None,
) -> tuple[Array, Array]:  # fmt: skip
    """``(m^T V^-1 m, V)`` per window, ``V`` tracked along the run by ``track`` (the grid model's where
    the gain does not stabilise the linearisation), for the means of the readings ``present`` (``(T,
    p)``; None: all): what :func:`diagnose` and the online monitor test."""
    V = track.windows(t, x, u, d, weights, starts, grid_fallback(model, weights, x, starts, w), present)
    return window_statistics(model, weights, means, starts, w, V=V), V


class MemberTest:
    """A member's test whose windows are computed when asked (:func:`tracked_statistics`'s arguments):
    its covariance track moves on from the last window computed over the periods since, as over a
    gap. ``at(k, ahead)`` computes windows ``k`` to ``k + ahead - 1`` at once (in one tracked pass, the
    numbers of asking them one by one) and keeps them for the asks that follow."""

    def __init__(self, *args: Any) -> None:
        self.args = args
        self._kept: dict[int, float] = {}

    def at(self, k: int, ahead: int = 1) -> float:
        """The statistic of window ``k`` (with the next ``ahead - 1`` windows computed too)."""
        if k in self._kept:
            return self._kept.pop(k)
        self._kept.clear()  # windows computed ahead and not asked: the track has moved past them
        track, model, t, x, u, d, weights, means, starts, w, present = self.args
        span = slice(k, min(k + max(1, ahead), starts.size))
        stat = tracked_statistics(track, model, t, x, u, d, weights, means[span], starts[span], w, present)[0]
        self._kept = {k + i: float(v) for i, v in enumerate(stat[1:], start=1)}
        return float(stat[0])


def fill_member_tests(later: list[MemberTest | None], row: Array, k: int, which: list[int], ahead: int = 1) -> None:
    """Fills one window's statistics ``row`` (``(1 + p,)``: the main observer's, then each member's)
    with the tests ``later`` of the members ``which`` (:meth:`.Decider.members_read`) of window ``k``,
    computing ``ahead`` windows at once (:meth:`MemberTest.at`)."""
    for j in which:
        test = later[j]
        if test is not None:
            row[1 + j] = test.at(k, ahead)


def window_statistics(
    model: InnovationModel,
    weights: Array,
    means: Array,
    starts: NDArray[np.intp],
    w: int,
    d: Array | None = None,
    V: Array | None = None,
) -> Array:
    """``m^T V^-1 m`` per window; ``V`` given (``(k, p, p)``: a :class:`.CovarianceTrack`'s), or the
    grid model's (:func:`window_covariances`)."""
    if V is None:
        V = window_covariances(model, weights, starts, w, d)
    ok = np.all(np.isfinite(means), axis=1)
    out = np.full(means.shape[0], np.nan)
    if ok.any():
        sol = np.linalg.solve(V[ok], means[ok][:, :, None])[:, :, 0]
        out[ok] = np.einsum("ka,ka->k", means[ok], sol)
    return out


def unexplained(G: Array, V: Array, m: Array) -> tuple[float, Array]:
    """What of ``m^T V^-1 m`` the columns of ``G`` (p, r) leave unexplained, and their fit."""
    Vi_m, Vi_G = np.linalg.solve(V, m), np.linalg.solve(V, G)
    A, b = G.T @ Vi_G, G.T @ Vi_m
    c = np.linalg.lstsq(A, b, rcond=None)[0]
    return float(m @ Vi_m - b @ c), c


def fault_model(model: InnovationModel, weights: Array, x: Array) -> tuple[Array, Array]:
    """``(sig, S0)`` of one window for the fit of the faults' responses: the main observer's grid model
    blended at the window's mean schedule ``weights`` and the mean over its samples of the ``d`` whose
    steady state is nearest the estimate ``x`` (:meth:`InnovationModel.equivalent_d`); computed only
    for the windows in alarm."""
    d = model.equivalent_d(weights, x).mean(axis=0)
    wm = weights.mean(axis=0)
    return model.signature(wm, d), model.at(wm[None], d[None])[1][0]
