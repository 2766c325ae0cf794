"""What :func:`puio.estimate` and :class:`puio.OnlineEstimator` share: the compiled sampled-data
observer (``puio._core.SampledObserver``: RK4 over each sample interval with the sample held, the
GIL released) built the same way for both, and its records turned into estimates, their standard
deviations and their flags. Both run one code path, so they agree to round-off by construction.

A NaN in one sensor of a sample: for a nonlinear observer with ``M = 0`` (its measurements enter
only through the innovation ``y - h(xhat)``), that sensor's innovation is masked over the interval
(the model predicts it); for a polytopic PI observer (``y`` also enters through ``L y`` and
``M y``) and a nonlinear one with ``M != 0``, the sensor's last value is held.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .. import _core
from .._util.validate import integer, real
from ..column.feasibility import first_infeasible
from ..errors import ArgumentError, ModelError, SimulationError
from ..observers.nonlinear import NonlinearObserver
from ..simulation.observer_checks import check_start, observer_eigenvalues
from ..simulation.step_size import rk4_max_step
from .flags import Flag
from .uncertainty import ErrorVariances

__all__ = [
    "Layout",
    "masks_missing",
    "step_bound",
    "compiled_core",
    "fresh_core",
    "check_substeps",
    "check_sensor_range",
    "check_feasible_inputs",
    "bridge_gaps",
    "GAP_FACTOR",
]

#: A gap: an interval longer than this many sampling periods (the design's ``sample_time``, or the
#: median spacing of the data). The observer corrects with the last reading for one period, then
#: predicts through the rest of the gap (:func:`bridge_gaps`).
GAP_FACTOR = 3.0

Array = NDArray[np.float64]


def masks_missing(obs: Any) -> bool:
    """Whether a missing sensor's innovation is masked (a nonlinear observer with ``M = 0``) rather
    than its last value held."""
    return isinstance(obs, NonlinearObserver) and not np.any(obs.M)


def step_bound(obs: Any, check_step: bool) -> float:
    """The largest stable RK4 step on the observer (``inf`` without ``check_step``)."""
    return float(rk4_max_step(observer_eigenvalues(obs))) if check_step else float("inf")


def fresh_core(obs: Any, state: tuple, h: float, substeps: int | None) -> Any:
    """A fresh compiled core of ``obs`` at ``state`` (a ``SampledObserver.state()``: its solvers'
    warm starts reset, as after loading); a state that does not fit the observer is refused."""
    t, s, u, y, _y_last, _masked, _scale, _steps = state
    s = np.asarray(s, dtype=float)
    l_ = obs.n_unknown_inputs
    if s.size < l_:
        raise ArgumentError(f"the stored observer state has {s.size} values, fewer than the {l_} unknown inputs")
    yfin = np.where(np.isfinite(y), y, 0.0)
    core = _core.SampledObserver(
        obs.compiled(),
        float(t),
        np.asarray(u, float),
        yfin,
        s[s.size - l_ :].copy(),
        h,
        z0=s[: s.size - l_].copy(),
        substeps=substeps,
        mask=(obs.C, obs.output == "temperature", obs.column.core) if masks_missing(obs) else None,
    )
    core.restore(*state)
    return core


def check_substeps(intervals: Array, substeps: int | None, h: float) -> None:
    """With a fixed number of ``substeps``, every interval's substep must be stable (``h``)."""
    if substeps is None or intervals.size == 0 or not np.isfinite(h):
        return
    bad = intervals / substeps > h
    if bad.any():
        i = int(np.argmax(bad))
        raise SimulationError(
            f"the RK4 step is too large: `substeps` = {substeps} over the interval {float(intervals[i])!r} after "
            f"sample {i} gives RK4 steps of {float(intervals[i]) / substeps:.4g}, above the stable step {h:.4g} "
            "of the observer; give more substeps "
            "or leave `substeps` to choose them"
        )


def compiled_core(
    obs: Any,
    t0: float,
    u0: Array,
    y0: Array,
    *,
    z0: ArrayLike | None = None,
    xhat0: ArrayLike | None = None,
    dhat0: ArrayLike | None = None,
    h: float,
    substeps: int | None = None,
) -> Any:
    """The compiled sampled-data observer at its first sample, started as :func:`puio.simulate`
    starts (default: the observer's ``start(u0, y0)``)."""
    if z0 is None and xhat0 is None:
        if not np.all(np.isfinite(y0)):
            j = int(np.argmax(~np.isfinite(y0)))
            raise ArgumentError(
                f"the first measurement y0 must be finite to start the observer from it (sensor {j} is {y0[j]}); "
                "pass xhat0 and dhat0, or start at a complete sample"
            )
        nu = obs.n_inputs
        xhat0, d_start = obs.start(u0, y0) if u0.size == nu else obs.start(u0[:nu], y0, d0=u0[nu:])
        dhat0 = d_start if dhat0 is None else dhat0
    z, xh, dh = check_start(obs, z0, xhat0, dhat0)
    dh = np.zeros(obs.n_unknown_inputs) if dh is None else dh
    k = None if substeps is None else integer("substeps", substeps, minimum=1)
    mask = (obs.C, obs.output == "temperature", obs.column.core) if masks_missing(obs) else None
    return _core.SampledObserver(
        obs.compiled(),
        float(t0),
        np.ascontiguousarray(u0, dtype=float),
        np.ascontiguousarray(y0, dtype=float),
        np.ascontiguousarray(dh, dtype=float),
        h,
        z0=z,
        xhat0=xh,
        substeps=k,
        mask=mask,
    )


def check_feasible_inputs(obs: Any, u: Array, t: Array, name: str = "u") -> None:
    """The known inputs of a column observer, sample by sample, must be a feasible operating point:
    ``0 < L < V`` and ``V < L + F`` (``F`` measured, or the largest the observer can estimate),
    a measured ``F > 0`` and ``zF`` in [0, 1]. ``u`` holds the observer's inputs (``(L, V)`` with
    its measured disturbances after them); a PI observer's inputs are deviations and not checked."""
    if not isinstance(obs, NonlinearObserver) or u.size == 0:
        return
    L, V = u[:, 0], u[:, 1]
    d = np.broadcast_to(obs.d_bounds[:, 1], (u.shape[0], 2)).copy()
    d[:, obs.measured_index] = u[:, obs.n_inputs :]
    F, zF = d[:, 0], d[:, 1]
    bad = first_infeasible(L, V, F, zF, f_estimated=0 not in obs.measured_index)
    if bad is not None:
        i, need = bad
        raise ModelError(
            f"`{name}`: infeasible operating point at sample {i} (t = {float(t[i])!r}): {need}, got L = "
            f"{float(L[i])!r}, V = {float(V[i])!r}, F = {float(F[i])!r}, zF = {float(zF[i])!r}"
        )


def max_gap_arg(value: Any) -> float | None:
    """``max_gap`` as None (the default rule) or a number > 0 (``inf``: no gap is bridged)."""
    if value is None:
        return None
    v = real("max_gap", value, finite=False)
    if not v > 0:
        raise ArgumentError(f"`max_gap` must be a number > 0 (inf: never bridge a gap), got {value!r}")
    return v


def gap_step(obs: Any, steps: Array) -> float | None:
    """The sampling period gaps are measured in: the design's ``sample_time``, else the median of
    ``steps`` (None when there are none)."""
    stated = getattr(obs, "requested", {}).get("sample_time")
    if stated is not None:
        return float(stated)
    return float(np.median(steps)) if steps.size else None


def bridge_gaps(
    t_prev: float, t: Array, u: Array, y: Array, step: float | None, max_gap: float | None
) -> tuple[Array, Array, Array, NDArray[np.bool_]]:
    """Samples with each gap predicted through: an interval longer than ``max_gap`` (default
    :data:`GAP_FACTOR` ``* step``) gets a sample with no readings (NaN) one ``step`` after its
    start, carrying the input of the sample after the gap. The observer then corrects with the last
    reading for one period only and predicts the rest of the gap from its model (a nonlinear
    observer with ``M = 0``; others hold their last readings over it, as before).

    Returns ``(t, u, y, real)``, ``real`` marking the given samples among them.
    """
    limit = max_gap if max_gap is not None else (None if step is None else GAP_FACTOR * step)
    real = np.ones(t.size, dtype=bool)
    if limit is None or step is None or t.size == 0:
        return t, u, y, real
    prev = np.r_[t_prev, t[:-1]]
    long = np.flatnonzero(t - prev > limit)
    if long.size == 0:
        return t, u, y, real
    at = np.repeat(np.arange(t.size), np.where(t - prev > limit, 2, 1))  # each long interval's sample twice
    first = np.r_[True, at[1:] != at[:-1]]
    bridge = np.zeros(at.size, dtype=bool)
    bridge[np.flatnonzero(first)[long]] = True  # the first copy of a sample after a gap is the bridge
    t2, u2, y2 = t[at].copy(), np.ascontiguousarray(u[at]), np.ascontiguousarray(y[at], dtype=float)
    t2[bridge] = prev[long] + step
    y2[bridge] = np.nan
    return t2, u2, y2, ~bridge


def check_sensor_range(obs: NonlinearObserver, y: Array) -> None:
    """Recorded measurements must be what the observer's sensors can read: mole fractions near
    [0, 1], or temperatures near the bubble points of the column's VLE (a wrong unit is refused)."""
    if obs.output == "temperature":
        t_light, t_heavy = (float(v) for v in obs.column.vle.bubble_point([1.0, 0.0]))  # type: ignore[union-attr]
        lo, hi = min(t_light, t_heavy), max(t_light, t_heavy)
        span = hi - lo
        lo, hi, what = lo - 0.5 * span, hi + 0.5 * span, f"temperatures of this VLE ({lo:.4g} to {hi:.4g}"
    else:
        lo, hi, what = -0.5, 1.5, "mole fractions (0 to 1"
    bad = (y < lo) | (y > hi)
    if np.any(bad):
        i, j = (int(v) for v in np.argwhere(bad)[0])
        unit = " in the unit of its Antoine constants, degC for puio.ethanol_water(); kelvin reads 273.15 higher"
        raise ArgumentError(
            f"`y[{i}, {j}]` = {y[i, j]:.6g} is not one of the observer's {what}"
            + (unit if obs.output == "temperature" else "")
            + "): check the unit and the sensor order"
        )


@dataclass(frozen=True)
class Layout:
    """How a record ``[xhat; dhat; weights; y as seen]`` splits, and what its flags test."""

    n: int
    l: int  # noqa: E741 (the unknown inputs, as in the docs)
    j: int
    p: int
    d_lo: Array | None
    d_hi: Array | None
    region_d: Array | None
    region_u: Array | None
    region_x: Array | None
    lo: Array = field(init=False, repr=False)
    hi: Array = field(init=False, repr=False)
    bits: NDArray[np.int64] = field(init=False, repr=False)

    @classmethod
    def of(cls, obs: Any) -> Layout:
        n, l_, p = obs.n_states, obs.n_unknown_inputs, obs.n_outputs
        if isinstance(obs, NonlinearObserver):
            reg = obs.region
            j = obs.K.shape[0]
            rx = None if reg.x is None else np.asarray(reg.x, float)
            unk, known = obs.unknown_index, obs.measured_index
            rd = np.asarray(reg.d, float)
            # the observer's inputs are u with its measured disturbances after it: both checked against the region
            ru = np.vstack([np.asarray(reg.u, float), rd[known]])
            return cls(n, l_, j, p, obs.d_bounds[unk, 0], obs.d_bounds[unk, 1], rd[unk], ru, rx)
        return cls(n, l_, obs.n_vertices, p, None, None, None, None, None)

    def split(self, rec: Array) -> tuple[Array, Array, Array, Array]:
        """``(xhat, dhat, weights, y_seen)`` of records ``(T, width)``; ``dhat`` as the observer uses
        it, within its range (the integrated state may overshoot a bound within a step; the model
        is always evaluated at the clipped value)."""
        n, l_, j = self.n, self.l, self.j
        dhat = rec[:, n : n + l_]
        if self.d_lo is not None and self.d_hi is not None:
            dhat = np.clip(dhat, self.d_lo, self.d_hi)
        return rec[:, :n], dhat, rec[:, n + l_ : n + l_ + j], rec[:, n + l_ + j :]

    def __post_init__(self) -> None:
        # every plausibility test is one comparison of [dhat; dhat; u; xhat] with a lower and an upper
        # bound vector, each entry carrying its flag bit: a handful of numpy calls per block
        lo: list[Array] = []
        hi: list[Array] = []
        bits: list[Array] = []

        def add(low: Array, high: Array, flag: Flag) -> None:
            lo.append(np.asarray(low, float))
            hi.append(np.asarray(high, float))
            bits.append(np.full(np.size(low), int(flag), dtype=np.int64))

        if self.d_lo is not None and self.d_hi is not None:
            tol = 2e-9 * np.maximum(self.d_hi - self.d_lo, 1e-12)
            add(self.d_lo + tol, self.d_hi - tol, Flag.DHAT_AT_BOUND)
        if self.region_d is not None:
            add(self.region_d[:, 0], self.region_d[:, 1], Flag.OUTSIDE_REGION)
        if self.region_u is not None:
            add(self.region_u[:, 0], self.region_u[:, 1], Flag.INPUT_OUTSIDE_REGION)
        if self.region_x is not None and self.region_x.shape[0] == self.n:
            add(self.region_x[:, 0], self.region_x[:, 1], Flag.OUTSIDE_REGION)
        object.__setattr__(self, "lo", np.concatenate(lo) if lo else np.zeros(0))
        object.__setattr__(self, "hi", np.concatenate(hi) if hi else np.zeros(0))
        object.__setattr__(self, "bits", np.concatenate(bits) if bits else np.zeros(0, np.int64))

    def flags(self, u: Array, y: Array, xhat: Array, dhat: Array) -> NDArray[np.int64]:
        """The per-sample flags the estimator sets (:class:`~puio.online.flags.Flag`)."""
        f = np.isnan(y).any(axis=1).astype(np.int64) * int(Flag.Y_MISSING)
        if self.bits.size:
            parts = []
            if self.d_lo is not None:
                parts.append(dhat)
            if self.region_d is not None:
                parts.append(dhat)
            if self.region_u is not None:
                parts.append(u)
            if self.region_x is not None and self.region_x.shape[0] == self.n:
                parts.append(xhat)
            v = np.hstack(parts)
            hit = (v < self.lo) | (v > self.hi)
            f |= np.bitwise_or.reduce(np.where(hit, self.bits, 0), axis=1)
        return f


def stds(var: ErrorVariances | None, weights: Array) -> tuple[Array | None, Array | None]:
    """``(xhat_std, dhat_std)`` per sample, or ``(None, None)`` without stated noise."""
    if var is None:
        return None, None
    return var.std(weights)
