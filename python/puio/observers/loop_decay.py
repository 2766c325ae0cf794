"""The decay of the nonlinear loop, measured along trajectories (:func:`loop_decay`), beside the
frozen decay a design certifies.

A nonlinear observer's certified ``decay`` is that of its frozen error dynamics at the design
Jacobians: how fast a small error dies out while the operating point stands still. The nonlinear
error dynamics between those points can be slower, and a larger requested decay (larger gains)
can make them slower still: the high-gain loop amplifies the model's nonlinearity between grid
points. :func:`loop_decay` measures what the user gets: from several starts across the region (the
corners of its ``(L, V)`` box), the observer runs on its own nonlinear model after a step of the
first unknown input across the region's range, and the rate at which ``|d - dhat|`` falls from
half the step to a twentieth of it is the measured decay (the smallest over the starts).
"""

from __future__ import annotations

import dataclasses
import itertools
import warnings
from typing import Any

import numpy as np

from ..errors import GuaranteeWarning, PuioError
from ..simulation.loop import simulate
from .design import AFTER_DESIGN

__all__ = ["loop_decay", "warn_if_slower"]

#: The error, as a fraction of the step, at which the measured decay starts and ends.
LEVELS = (0.5, 0.05)


def loop_decay(obs: Any, *, dt: float = 0.01, t_end: float | None = None) -> float:
    """The decay rate (1/min) of the nonlinear observer's loop measured after unknown-input steps
    from the corners of its region (module docstring); ``inf`` if the error is below the lower
    level from the first sample, 0 if it never gets there, NaN if no corner could be run (each
    infeasible, or ``dt`` too large for RK4 there).

    Parameters
    ----------
    obs : NonlinearObserver
        The observer (run on its own model: no model error).
    dt : float
        RK4 step (min).
    t_end : float, optional
        Length of each run; default ``15 / decay`` (at least 20 min, at most 600).
    """
    g = obs.guarantees
    horizon = t_end if t_end is not None else float(np.ceil(np.clip(15.0 / max(g.decay, 1e-9), 20.0, 600.0)))
    j = obs.unknown_index[0]
    d_reg = np.asarray(obs.region.d, dtype=float)
    lo, hi = d_reg[:, 0].copy(), d_reg[:, 1].copy()
    if hi[j] - lo[j] < 1e-9:  # a region with one value of it: a step of 5 % around it, within the range
        lo[j], hi[j] = max(lo[j] * 0.975, obs.d_bounds[j, 0]), min(hi[j] * 1.025, obs.d_bounds[j, 1])
    step = hi[j] - lo[j]
    d_mid = d_reg.mean(axis=1)
    rates = []
    for corner in itertools.product(*np.asarray(obs.region.u, dtype=float)):
        u = np.array(corner)
        d0, d1 = d_mid.copy(), d_mid.copy()
        d0[j], d1[j] = lo[j], hi[j]
        try:
            x0 = obs.column.steady_state(u, d0)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                res = simulate(
                    obs.column,
                    obs,
                    t_end=horizon,
                    dt=dt,
                    u=u,
                    d=d1,
                    x0=x0,
                    xhat0=x0,
                    dhat0=d0[obs.unknown_index],
                    check_step=False,
                    record_every=max(1, int(round(0.1 / dt))),
                )
        except PuioError:  # an infeasible corner of the box, or a step RK4 cannot take: not a measurement
            continue
        assert res.dhat is not None
        err = np.abs(res.dhat[:, j] - d1[j]) / step
        rates.append(_rate(res.t, err))
    return float(min(rates)) if rates else float("nan")


def _rate(t: np.ndarray, err: np.ndarray) -> float:
    """``ln(hi / lo) / (t_lo - t_hi)`` between the first times the error is below each level."""
    a, b = LEVELS
    below_a, below_b = np.flatnonzero(err <= a), np.flatnonzero(err <= b)
    if below_b.size and below_b[0] == 0:
        return float("inf")
    if not below_a.size or not below_b.size:
        return 0.0
    ta, tb = t[below_a[0]], t[below_b[0]]
    return float(np.log(a / b) / max(tb - ta, 1e-12))


def warn_if_slower(obs: Any, requested: float) -> float:
    """The measured :func:`loop_decay` of ``obs``; a :class:`~puio.errors.GuaranteeWarning` when it
    is below the ``requested`` decay (the certified frozen decay does not reach the loop)."""
    measured = loop_decay(obs)
    if np.isfinite(measured) and measured < requested:
        warnings.warn(
            f"the requested decay {requested:g} is certified for the frozen error dynamics at the design points "
            f"(certified {obs.guarantees.decay:.3g}), but the nonlinear loop decays at {measured:.3g} 1/min after "
            "unknown-input steps from the corners of the region (puio.observers.loop_decay): a larger decay buys "
            "larger gains, not a faster estimate here; a lower decay may estimate better",
            GuaranteeWarning,
            stacklevel=4,
        )
    return measured


def _after_design(obs: Any) -> Any:
    """A design that asked for a decay: its loop measured (:func:`warn_if_slower`) and reported
    in ``guarantees.loop_decay``."""
    asked = float(obs.requested.get("decay") or 0.0)
    if asked <= 0:
        return obs
    measured = warn_if_slower(obs, asked)
    return dataclasses.replace(obs, guarantees=dataclasses.replace(obs.guarantees, loop_decay=measured))


AFTER_DESIGN.append(_after_design)
