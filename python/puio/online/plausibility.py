"""Is recorded data plausible for the observer it is meant for? Checks that catch the silent wrong
answers of historian data before a run: the sizes, sensor readings outside what the observer's
sensors can read (the check of :func:`puio.estimate`), a time axis in the wrong unit (seconds read
as minutes: far too many RK4 steps per sample, or a step far beyond the observer's slowest time
constant) and sensor columns out of the order of the observer's trays (the profile of a binary
column is monotone: the light component's mole fraction falls, the temperature rises, from the top
tray down, whatever the operating point).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import ArgumentError, DimensionError
from ..observers.nonlinear import NonlinearObserver
from ..simulation.observer_checks import observer_eigenvalues
from ..simulation.step_size import rk4_max_step
from .core import check_sensor_range

__all__ = [
    "check_sizes",
    "check_range",
    "check_time_unit",
    "check_order",
    "MAX_SUBSTEPS",
    "MINUTES_ONLY",
    "StepWatch",
    "max_plausible_step",
    "MAX_SLOW_STEPS",
    "MAX_SAMPLE_TIMES",
]

Array = NDArray[np.float64]

#: Most RK4 steps per sample a plausible time axis needs for the observer (seconds read as minutes
#: give thousands).
MAX_SUBSTEPS = 1000

#: Largest plausible median step, in the observer's slowest time constants.
MAX_SLOW_STEPS = 2.0

#: Largest plausible median step, in the sampling period a Kalman design states (``sample_time``).
MAX_SAMPLE_TIMES = 10.0

#: The next smaller unit, suggested when a time axis looks too coarse.
_SMALLER = {"h": "min", "min": "s"}


def check_sizes(obs: Any, u: Array, y: Array) -> None:
    """``u`` and ``y`` have the observer's widths.

    Parameters
    ----------
    obs : PIObserver or NonlinearObserver
        The observer.
    u, y : ndarray, shapes (K, nu), (K, p)
        Known inputs and readings.
    """
    if u.shape[1] != obs.n_inputs:
        raise DimensionError(f"`u` must have {obs.n_inputs} columns (the observer's known inputs), got {u.shape[1]}")
    if y.shape[1] != obs.n_outputs:
        raise DimensionError(f"`y` must have {obs.n_outputs} columns (the observer's outputs), got {y.shape[1]}")


def check_range(obs: Any, y: Array) -> None:
    """Readings a nonlinear observer's sensors can give (NaN, a missing reading, passes): the check
    of :func:`puio.estimate`.

    Parameters
    ----------
    obs : PIObserver or NonlinearObserver
        The observer (only a nonlinear one's sensors are checked).
    y : ndarray, shape (K, p)
        Readings.
    """
    if isinstance(obs, NonlinearObserver):
        check_sensor_range(obs, y)


def max_plausible_step(obs: Any) -> float:
    """The largest median sample step (min) :func:`check_time_unit` accepts for ``obs``."""
    eigs = np.asarray(observer_eigenvalues(obs))
    decaying = -eigs.real[eigs.real < 0]
    slowest = 1.0 / float(decaying.min()) if decaying.size else np.inf
    designed = getattr(obs, "requested", {}).get("sample_time")
    limits = [MAX_SUBSTEPS * rk4_max_step(eigs), MAX_SLOW_STEPS * slowest]
    if designed is not None:
        limits.append(MAX_SAMPLE_TIMES * float(designed))
    return float(min(limits))


def check_time_unit(obs: Any, step: float, unit: str, *, fix: str | None = None) -> None:
    """Refuses a median ``step`` (min) that is implausible for the observer: more than
    :data:`MAX_SUBSTEPS` RK4 steps per sample on it, more than :data:`MAX_SLOW_STEPS` times its
    slowest time constant (the frozen error dynamics at the region's centre), or more than
    :data:`MAX_SAMPLE_TIMES` times the sampling period its design states.

    Parameters
    ----------
    obs : PIObserver or NonlinearObserver
        The observer.
    step : float
        The median sample step (min).
    unit : str
        The unit the times were given in (for the suggestion).
    fix : str, optional
        What the message suggests instead of ``time_unit`` and ``check=False`` (for callers that
        take minutes only).
    """
    eigs = np.asarray(observer_eigenvalues(obs))
    h = rk4_max_step(eigs)
    decaying = -eigs.real[eigs.real < 0]
    slowest = 1.0 / float(decaying.min()) if decaying.size else np.inf
    designed = getattr(obs, "requested", {}).get("sample_time")
    why = []
    if step / h > MAX_SUBSTEPS:
        why.append(f"needs {step / h:.0f} RK4 steps per sample on this observer (its fastest mode allows {h:.3g} min)")
    if step > MAX_SLOW_STEPS * slowest:
        why.append(f"is {step / slowest:.3g} times the observer's slowest time constant ({slowest:.3g} min)")
    if designed is not None and step > MAX_SAMPLE_TIMES * float(designed):
        why.append(
            f"is {step / float(designed):.3g} times the sampling period the observer was designed for "
            f"({float(designed):g} min)"
        )
    if not why:
        return
    hint = f"; if the times are in {_SMALLER[unit]!r}, pass time_unit={_SMALLER[unit]!r}" if unit in _SMALLER else ""
    advice = f"{hint} (pass check=False to accept the times as they are)" if fix is None else f"; {fix}"
    raise ArgumentError(
        f"`t`: the median sample step, {step:.4g} min, " + " and ".join(why) + f": the time unit looks wrong{advice}"
    )


def check_order(obs: Any, y: Array, names: Sequence[str] | None = None) -> None:
    """Refuses sensor columns whose median readings are out of the order of the observer's trays.

    Along a binary column the light component's mole fraction falls and the temperature rises from
    tray to tray (towards the reboiler), at every operating point: two sensors whose median readings
    are the wrong way round, by more than three noise standard deviations (and 1 % of the expected
    spread), are columns swapped or misnamed.

    Parameters
    ----------
    obs : NonlinearObserver
        The observer (other observers are not checked).
    y : ndarray, shape (K, p)
        The readings in the observer's order (NaN where missing).
    names : sequence of str, optional
        The data's names of those columns (a DataFrame's, mapped by ``sensors=``), for the message.
    """
    if not isinstance(obs, NonlinearObserver) or obs.n_outputs < 2:
        return
    u_c, d_c = obs.region.centre
    expected = obs.form.outputs(obs.column.steady_state(u_c, d_c))
    seen = ~np.all(np.isnan(y), axis=0)
    if seen.sum() < 2:
        return
    med = np.full(y.shape[1], np.nan)
    med[seen] = np.nanmedian(y[:, seen], axis=0)
    noise = np.broadcast_to(np.asarray(obs.requested.get("noise", 0.0), dtype=float), (y.shape[1],))
    spread = float(np.ptp(expected))
    trays = obs.measured
    for i in range(y.shape[1]):
        for j in range(i + 1, y.shape[1]):
            if not (seen[i] and seen[j]) or trays[i] == trays[j]:
                continue
            tol = max(3.0 * float(np.hypot(noise[i], noise[j])), 0.01 * spread)
            sign = np.sign(expected[j] - expected[i])
            if abs(expected[j] - expected[i]) > 2 * tol and sign * (med[j] - med[i]) < -tol:
                if names is not None:
                    raise ArgumentError(
                        f"`sensors`: the columns mapped to trays {trays[i]} and {trays[j]}, {names[i]!r} and "
                        f"{names[j]!r}, read {med[i]:.6g} and {med[j]:.6g} (medians), the wrong way round for a column "
                        f"(its steady state reads {expected[i]:.6g} and {expected[j]:.6g}): check which tray each tag "
                        "measures (pass check=False to accept it)"
                    )
                raise ArgumentError(
                    f"`y`: the sensors are out of the order of the observer's trays {trays}: column {i} (tray "
                    f"{trays[i]}) reads {med[i]:.6g} and column {j} (tray {trays[j]}) {med[j]:.6g} (medians), the "
                    f"wrong way round for a column (its steady state reads {expected[i]:.6g} and {expected[j]:.6g}); "
                    "check the column order, or map DataFrame columns by name with sensors={'name': tray} "
                    "(pass check=False to accept it)"
                )


#: What a refused time axis of :func:`puio.estimate` or the online estimator should become.
MINUTES_ONLY = (
    "times are in minutes: convert seconds (t / 60), or prepare the data with puio.online.prepare(..., "
    "time_unit='s'); check_step=False accepts them as they are"
)


class StepWatch:
    """Catches a time axis in the wrong unit on an observer running sample by sample: the median of
    the last :data:`WINDOW` intervals (a single long gap does not count) must stay below the most
    that :func:`puio.online.plausibility.check_time_unit` finds plausible (computed once)."""

    WINDOW = 9

    def __init__(self, obs: Any, check: bool) -> None:
        self._obs = obs
        self._limit = max_plausible_step(obs) if check else float("inf")
        self._recent: list[float] = []

    @property
    def recent(self) -> list[float]:
        """The last intervals seen (min)."""
        return self._recent

    def restore(self, recent: list[float]) -> None:
        """Back to the intervals :attr:`recent` gave (an update that failed after :meth:`add`)."""
        self._recent = list(recent)

    def add(self, steps: Array) -> None:
        """Takes the intervals of one update; refuses when their recent median is implausible. A
        refused update's intervals are kept with the others: the next wrong-unit sample is judged
        with them (and refused), while right ones after a few long gaps soon outnumber the gaps."""
        self._recent = (self._recent + [float(s) for s in steps[-self.WINDOW :]])[-self.WINDOW :]
        if np.isfinite(self._limit) and len(self._recent) >= 3:
            median = float(np.median(self._recent))
            if median > self._limit:
                check_time_unit(self._obs, median, "min", fix=MINUTES_ONLY)
