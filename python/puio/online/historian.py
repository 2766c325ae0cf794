"""Historian data as it comes: :func:`prepare` turns the times, inputs and sensor readings a plant
historian exports (float times in a stated unit, numpy or pandas datetimes, a pandas DataFrame with
named columns) into :class:`Samples`: float minutes from the first sample, one row per distinct time,
``u`` without gaps, ``y`` with NaN where a reading is missing, and a :class:`Flag` per sample saying
what was done to it. :func:`resample` puts samples on an equally spaced grid.

What is refused, each with the index (and time) named: times that go back, duplicated times (unless a
policy merges them), infinite values, a gap in ``u`` at the start, a column or a tray the mapping
names that is not there, and, given the observer, sensor readings outside what its sensors can read,
sensor columns out of the order of its trays, and a time axis whose unit does not fit its time
constants (seconds read as minutes).
"""

from __future__ import annotations

import datetime
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .._util.validate import as_array, choice, positive
from ..errors import ArgumentError, DimensionError
from ..observers.nonlinear import NonlinearObserver
from ..observers.pi import PIObserver
from . import plausibility
from .core import GAP_FACTOR
from .flags import Flag
from .historian_columns import is_frame, read_inputs, read_sensors, sensor_column_names

__all__ = ["Flag", "Samples", "prepare", "resample", "nominal_step", "GAP_FACTOR", "TIME_UNITS"]

Array = NDArray[np.float64]

#: Minutes per unit of a float time axis.
TIME_UNITS = {"s": 1.0 / 60.0, "min": 1.0, "h": 60.0}


@dataclass(frozen=True)
class Samples:
    """Recorded samples ready for an observer (made by :func:`prepare`).

    Attributes
    ----------
    t : ndarray, shape (K,)
        Sample times in minutes from the first sample (``t[0] == 0``), increasing.
    u : ndarray, shape (K, nu)
        Known inputs, finite (NaN held from the last valid value, flagged ``U_HELD``).
    y : ndarray, shape (K, p)
        Sensor readings in the order of the observer's outputs, NaN where missing.
    flags : ndarray of int, shape (K,)
        :class:`Flag` bits per sample.
    t0 : numpy.datetime64 or None
        The time of the first sample when the times were datetimes (``t0 + t`` minutes gives them back).
    info : dict
        Counts of each defect found (``duplicates``, ``u_held``, ``y_missing``, ``rows_missing``,
        ``gaps``), ``median_step`` and ``max_gap`` (min), ``time_unit``, ``t_start`` (the first float time
        in minutes before the shift, or None for datetimes).
    d : ndarray, shape (K, m), or None
        The recorded measured disturbances of an observer that measures some of ``(F, zF)`` (its
        ``measured_inputs``; ``d=`` of :func:`puio.estimate`), held and flagged as ``u`` is; None when
        there are none.
    """

    t: Array
    u: Array
    y: Array
    flags: NDArray[np.int64]
    t0: np.datetime64 | None = None
    info: dict = field(default_factory=dict)
    d: Array | None = None

    def __len__(self) -> int:
        return int(self.t.size)

    @property
    def times(self) -> NDArray[Any]:
        """The sample times as datetimes (``t0`` plus ``t``) when ``t0`` is known, else ``t`` (min)."""
        if self.t0 is None:
            return self.t
        return self.t0 + np.round(self.t * 6e10).astype("timedelta64[ns]")

    def count(self, flag: Flag) -> int:
        """The number of samples with ``flag`` set.

        Parameters
        ----------
        flag : Flag
            The bit to count.
        """
        return int(np.count_nonzero(self.flags & int(flag)))

    def __repr__(self) -> str:
        defects = ", ".join(f"{k}={self.info[k]}" for k in _DEFECTS if self.info.get(k))
        shapes = f"u={self.u.shape}, y={self.y.shape}"
        return f"Samples(n={len(self)}, t=0..{self.t[-1]:g} min, {shapes}, {defects or 'clean'})"


#: The defect counts of ``Samples.info``.
_DEFECTS = ("duplicates", "u_held", "y_missing", "rows_missing", "gaps")


def prepare(
    t: Any,
    u: Any = None,
    y: Any = None,
    *,
    d: Any = None,
    time_unit: str = "min",
    duplicates: str = "raise",
    sensors: Mapping[str, int] | None = None,
    inputs: Mapping[str, str | int] | None = None,
    max_gap: float | None = None,
    observer: PIObserver | NonlinearObserver | None = None,
    time_column: str | None = None,
    check: bool = True,
) -> Samples:
    """Historian data as it comes, made ready for an observer.

    Parameters
    ----------
    t : array_like, numpy datetime64, pandas DatetimeIndex or pandas DataFrame
        Sample times: floats in ``time_unit``, or datetimes. A DataFrame holds the whole record: its
        times are its index (or the column ``time_column``), ``u`` and ``y`` its columns named by
        ``inputs`` and ``sensors``.
    u : array_like or DataFrame, shape (K, nu) or (nu,)
        Known inputs (``(L, V)`` for a column); a row held constant when 1-D. NaN is held from the last
        valid value (flagged ``U_HELD``); NaN in the first row is refused.
    y : array_like or DataFrame, shape (K, p)
        Sensor readings, NaN where missing (flagged ``Y_MISSING``; a row of NaN counts as a missing
        row).
    d : array_like, shape (K, m) or (m,), optional
        The recorded measured disturbances of an observer designed with some of ``(F, zF)`` measured
        (its ``measured_inputs``, e.g. a flowmeter's ``F``), held and flagged as ``u`` is; or map their
        DataFrame columns in ``inputs`` (``{"FI-F": "F"}``).
    time_unit : {"min", "s", "h"}
        The unit of float times (ignored for datetimes, which carry their own).
    duplicates : {"raise", "last", "mean"}
        Rows with the same time: refused (naming the first), the last row kept, or the rows averaged
        (NaN ignored). Merged samples are flagged ``DUPLICATE``.
    sensors : mapping of str to int, optional
        DataFrame column name to the tray it measures (``{"TI-106": 6}``), matched against
        ``observer.measured``: ``y`` comes out in the observer's order whatever the column order.
    inputs : mapping of str to str or int, optional
        DataFrame column name to the known input it holds: ``"L"``/``"V"`` for a column observer (and
        ``"F"``/``"zF"`` for the inputs it measures), or an index into ``u``.
    max_gap : float, optional
        A step longer than this (min) is a gap: the sample after it is flagged ``GAP``. Default
        :data:`GAP_FACTOR` (3) times the median step.
    observer : PIObserver or NonlinearObserver, optional
        The observer the data is for: sizes checked, ``sensors`` matched, and (with ``check``) the
        plausibility of the time unit, the sensor range and the sensor order checked.
    time_column : str, optional
        The DataFrame's time column (default its index).
    check : bool
        With ``observer``: refuse a time unit that does not fit its time constants and sensor
        columns out of the order of its trays (:mod:`puio.online.plausibility`). The sensor range is
        always checked.

    Returns
    -------
    Samples

    Raises
    ------
    ArgumentError
        Times not increasing, duplicated (``duplicates="raise"``), NaN/NaT or infinite; NaN in ``u`` at
        the start; infinite data; a mapping naming a missing column or a tray the observer does not
        measure; implausible units or sensor order.

    Examples
    --------
    >>> import numpy as np
    >>> s = prepare([0.0, 30.0, 30.0, 90.0], u=[1.0, 2.0], y=[[1.0], [2.0], [4.0], [np.nan]],
    ...             time_unit="s", duplicates="mean")
    >>> s.t.tolist(), s.y[:, 0].tolist(), s.flags.tolist(), s.count(Flag.DUPLICATE)
    ([0.0, 0.5, 1.5], [1.0, 3.0, nan], [0, 8, 2], 1)
    """
    duplicates = choice("duplicates", duplicates, ("raise", "last", "mean"))
    time_unit = choice("time_unit", time_unit, tuple(TIME_UNITS))
    frame = t if is_frame(t) else None
    if frame is not None:
        t = _frame_times(frame, time_column)
        u = frame if u is None else u
        y = frame if y is None else y
    if u is None or y is None:
        raise ArgumentError("`u` and `y` are needed (or pass one DataFrame as `t` with `inputs=` and `sensors=`)")
    minutes, t0, t_start = _times(t, time_unit)
    k = minutes.size
    ua, da = read_inputs(u, inputs, observer, k, whole=frame is not None and u is frame, d=d)
    ya = read_sensors(y, sensors, observer, k, whole=frame is not None and y is frame)
    for name, a in (("u", ua), ("y", ya), ("d", da)):
        if a is not None and np.any(np.isinf(a)):
            i, j = (int(v) for v in np.argwhere(np.isinf(a))[0])
            raise ArgumentError(f"`{name}[{i}, {j}]` is infinite (t = {_when(minutes, t0, i)})")
    nu = ua.shape[1]
    known = ua if da is None else np.hstack([ua, da])  # the inputs and the measured disturbances
    minutes, known, ya, flags, n_dup = _merge_duplicates(minutes, known, ya, t0, duplicates)
    if minutes.size < 2:
        raise DimensionError("`t` must hold at least 2 distinct sample times once duplicates are merged")
    known, held = _hold_inputs(known, minutes, t0, flags, nu)
    ua, da = known[:, :nu], (None if da is None else known[:, nu:])
    missing = np.isnan(ya).any(axis=1)
    flags[missing] |= Flag.Y_MISSING
    steps = np.diff(minutes)
    median = float(np.median(steps))
    gap = GAP_FACTOR * median if max_gap is None else positive("max_gap", max_gap)
    after_gap = np.r_[False, steps > gap]
    flags[after_gap] |= Flag.GAP
    if observer is not None:
        plausibility.check_sizes(observer, ua, ya)
        plausibility.check_range(observer, ya)
        if check:
            plausibility.check_time_unit(observer, median, time_unit)
            plausibility.check_order(observer, ya, sensor_column_names(sensors, observer))
    info = dict(
        duplicates=n_dup,
        u_held=held,
        y_missing=int(np.isnan(ya).sum()),
        rows_missing=int(np.isnan(ya).all(axis=1).sum()),
        gaps=int(after_gap.sum()),
        longest_gap=float(steps[after_gap[1:]].max()) if after_gap.any() else 0.0,
        median_step=median,
        max_gap=gap,
        time_unit=time_unit if t0 is None else "datetime",
        t_start=t_start,
    )
    return Samples(t=minutes, u=ua, y=ya, flags=flags, t0=t0, info=info, d=da)


def resample(samples: Samples, dt: float | None = None) -> Samples:
    """The samples on the equally spaced grid ``0, dt, 2 dt, ...`` (what :func:`puio.estimate` needs
    of its times): each grid time takes the nearest sample within ``dt / 2`` (jitter is absorbed); a
    grid time with none (inside a gap) gets NaN readings and the inputs held, flagged ``Y_MISSING``
    and ``GAP``.

    Parameters
    ----------
    samples : Samples
        From :func:`prepare`.
    dt : float, optional
        The grid step (min); default the median step, rounded to a whole second when it is 10 s or more
        (the nominal period of a historian's jittered stamps).

    Returns
    -------
    Samples
        ``info["resampled"]`` is the grid step; the other counts are those of the input.

    Examples
    --------
    >>> s = prepare([0.0, 0.51, 0.99, 2.02], u=[1.0], y=[[1.0], [2.0], [3.0], [4.0]])
    >>> g = resample(s, 0.5)
    >>> g.t.tolist(), g.y[:, 0].tolist()
    ([0.0, 0.5, 1.0, 1.5, 2.0], [1.0, 2.0, 3.0, nan, 4.0])
    """
    if not isinstance(samples, Samples):
        raise ArgumentError(f"`samples` must be puio.online.Samples (from prepare), got {type(samples).__name__}")
    h = nominal_step(samples.info["median_step"]) if dt is None else positive("dt", dt)
    n = int(np.floor(samples.t[-1] / h + 0.5)) + 1
    grid: Array = np.arange(n, dtype=np.float64) * h
    j = np.clip(np.searchsorted(samples.t, grid), 1, samples.t.size - 1)
    nearest = np.where(grid - samples.t[j - 1] <= samples.t[j] - grid, j - 1, j)
    found = np.abs(samples.t[nearest] - grid) <= 0.5 * h * (1 + 1e-9)
    last = np.maximum(np.searchsorted(samples.t, grid, side="right") - 1, 0)  # the sample in force
    u = np.where(found[:, None], samples.u[nearest], samples.u[last])
    d = None if samples.d is None else np.where(found[:, None], samples.d[nearest], samples.d[last])
    y = np.where(found[:, None], samples.y[nearest], np.nan)
    flags = np.where(found, samples.flags[nearest], int(Flag.Y_MISSING | Flag.GAP)).astype(np.int64)
    info = dict(samples.info, resampled=h, grid_without_sample=int((~found).sum()))
    return replace(samples, t=grid, u=u, y=y, flags=flags, info=info, d=d)


def nominal_step(median: float) -> float:
    """The nominal sampling period (min) behind a median step: rounded to a whole second when it is 10 s
    or more (jitter of a few seconds moves the median off the period), else the median itself.

    Parameters
    ----------
    median : float
        The median step (min).

    Returns
    -------
    float
    """
    seconds = round(median * 60.0)
    return seconds / 60.0 if seconds >= 10 and abs(median * 60.0 - seconds) < 0.5 else median


# --- the time axis -------------------------------------------------------------------------------
def _frame_times(frame: Any, column: str | None) -> Any:
    if column is None:
        return frame.index
    if column not in frame.columns:
        raise ArgumentError(f"`time_column` {column!r} is not a column of the DataFrame ({list(frame.columns)})")
    return frame[column]


def _times(t: Any, unit: str) -> tuple[Array, np.datetime64 | None, float | None]:
    """``(minutes from the first sample, the first datetime or None, the first float time in min)``."""
    raw = _datetimes(t)
    if raw is not None:
        if raw.size and np.isnat(raw).any():
            raise ArgumentError(f"`t[{int(np.argmax(np.isnat(raw)))}]` is not a time (NaT)")
        if raw.size < 2:
            raise DimensionError(f"`t` must hold at least 2 sample times, got {raw.size}")
        t0 = raw[0]
        minutes = (raw - t0).astype("timedelta64[ns]").astype(np.int64) / 6e10
        _increasing(minutes, t0)
        return minutes, t0, None
    ts = as_array("t", np.asarray(t), ndim=1, finite=False)
    if ts.size < 2:
        raise DimensionError(f"`t` must hold at least 2 sample times, got {ts.size}")
    if not np.all(np.isfinite(ts)):
        raise ArgumentError(f"`t[{int(np.argmax(~np.isfinite(ts)))}]` is not a finite time")
    m = ts * TIME_UNITS[unit]
    minutes = m - m[0]
    _increasing(minutes, None)
    return minutes, None, float(m[0])


def _datetimes(t: Any) -> NDArray[Any] | None:
    """``t`` as numpy datetime64[ns] (UTC for time-zone aware pandas times), or None for numbers."""
    if hasattr(t, "dtype") and getattr(t.dtype, "tz", None) is not None:  # pandas, time-zone aware: in UTC
        t = t.dt.tz_convert("UTC").dt.tz_localize(None) if hasattr(t, "dt") else t.tz_convert("UTC").tz_localize(None)
    a = np.asarray(t)
    if a.dtype.kind == "M":
        return a.astype("datetime64[ns]").ravel()
    if a.dtype.kind == "O" and a.size and isinstance(a.flat[0], (np.datetime64,)) or _is_datetime_list(a):
        return a.astype("datetime64[ns]").ravel()
    return None


def _is_datetime_list(a: NDArray[Any]) -> bool:
    return a.dtype.kind == "O" and a.size > 0 and isinstance(a.flat[0], datetime.datetime)


def _when(minutes: Array, t0: np.datetime64 | None, i: int) -> str:
    """Sample ``i``'s time as the caller gave it (a datetime, or minutes)."""
    if t0 is None:
        return f"{minutes[i]:.10g} min after the first sample"
    return str(t0 + np.timedelta64(int(round(minutes[i] * 6e10)), "ns"))


def _increasing(minutes: Array, t0: np.datetime64 | None) -> None:
    """Refuses a step back in time, naming where (equal times are the duplicates' business)."""
    back = np.diff(minutes) < 0
    if back.any():
        i = int(np.argmax(back)) + 1
        raise ArgumentError(
            f"`t` must not go back: t[{i}] ({_when(minutes, t0, i)}) is before t[{i - 1}] "
            f"({_when(minutes, t0, i - 1)}); sort the data by time"
        )


def _merge_duplicates(
    t: Array, u: Array, y: Array, t0: np.datetime64 | None, policy: str
) -> tuple[Array, Array, Array, NDArray[np.int64], int]:
    """One row per distinct time, by ``policy``; the rows merged counted."""
    dup = np.r_[False, np.diff(t) == 0]
    if not dup.any():
        return t, u, y, np.zeros(t.size, np.int64), 0
    if policy == "raise":
        i = int(np.argmax(dup))
        raise ArgumentError(
            f"`t` has a duplicated time stamp: t[{i}] = t[{i - 1}] ({_when(t, t0, i)}); pass duplicates='last' or "
            "'mean' to merge such rows"
        )
    start = ~dup
    group = np.cumsum(start) - 1
    n = int(group[-1]) + 1
    if policy == "last":
        last = np.r_[np.flatnonzero(start)[1:] - 1, t.size - 1]
        uu, yy = u[last], y[last]
    else:
        with np.errstate(invalid="ignore"):
            uu, yy = (_group_nanmean(a, group, n) for a in (u, y))
    flags = np.zeros(n, np.int64)
    flags[np.unique(group[dup])] |= Flag.DUPLICATE
    return t[start], uu, yy, flags, int(dup.sum())


def _group_nanmean(a: Array, group: NDArray[np.intp], n: int) -> Array:
    ok = ~np.isnan(a)
    total = np.zeros((n, a.shape[1]))
    count = np.zeros((n, a.shape[1]))
    np.add.at(total, group, np.where(ok, a, 0.0))
    np.add.at(count, group, ok)
    return np.where(count > 0, total / np.maximum(count, 1), np.nan)


def _hold_inputs(u: Array, t: Array, t0: np.datetime64 | None, flags: NDArray[np.int64], nu: int) -> tuple[Array, int]:
    """``u`` (the inputs, then the measured disturbances from column ``nu``) with NaN held from the
    last valid value of its column (flagged); NaN at the start refused."""
    bad = np.isnan(u)
    if not bad.any():
        return u, 0
    if bad[0].any():
        j = int(np.argmax(bad[0]))
        name = f"u[0, {j}]" if j < nu else f"d[0, {j - nu}]"
        raise ArgumentError(
            f"`{name}` is NaN at the first sample ({_when(t, t0, 0)}): there is no earlier value to hold; "
            "trim the data to start at a valid input"
        )
    idx = np.where(~bad, np.arange(u.shape[0])[:, None], 0)
    np.maximum.accumulate(idx, axis=0, out=idx)
    held = np.take_along_axis(u, idx, axis=0)
    rows = bad.any(axis=1)
    flags[rows] |= Flag.U_HELD
    return held, int(rows.sum())
