"""What ``puio serve`` does with each sample, apart from OPC UA (:class:`Engine`): the plan of a
configuration against its observer (which tag is which input or sensor, which estimate goes to
which node), the online estimator resumed from its checkpoint and the samples stored after it, one
sample in and one estimate out, stored and checkpointed.

A sample's time is its OPC UA source timestamp, as minutes from the first sample's (kept in the
store, so a restarted service keeps the same axis). A missing reading (NaN: a Bad or Uncertain
status, or no value at that time stamp) is missing for the estimator: a sensor's correction is
skipped, a known input holds its last value and the sample is flagged ``U_HELD``.
"""

from __future__ import annotations

import datetime as _dt
import logging
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from .. import io
from ..errors import PuioError
from ..observers.nonlinear import NonlinearObserver
from .estimator import Estimate, OnlineEstimator
from .flags import Flag
from .serve_config import ConfigError, ServeConfig
from .serve_store import Store
from .uncertainty import error_variances

__all__ = ["Engine", "Plan", "plan", "output_names"]

log = logging.getLogger("puio.serve")


def output_names(observer: NonlinearObserver) -> list[str]:
    """The estimates an observer gives, by the names ``[outputs]`` maps to nodes."""
    has_std = error_variances(observer) is not None
    names = ["F", "zF", "flags"]
    if has_std:
        names[2:2] = ["F_std", "zF_std"]
    for k in range(1, observer.column.trays + 1):
        names.append(f"x{k}")
        if has_std:
            names.append(f"x{k}_std")
    return names


@dataclass(frozen=True)
class Plan:
    """A configuration checked against its observer.

    Attributes
    ----------
    input_tags : list of str
        The nodes of ``(L, V)`` and then of the measured inputs, in the observer's order.
    sensor_tags : list of str
        The nodes of the sensors, in the observer's order.
    outputs : list of (str, str)
        ``(name, node)`` of each estimate written.
    """

    input_tags: list[str]
    sensor_tags: list[str]
    outputs: list[tuple[str, str]]

    @property
    def tags(self) -> list[str]:
        return self.input_tags + self.sensor_tags


def plan(config: ServeConfig, observer: Any) -> Plan:
    """Checks ``config`` against ``observer`` (a column's :class:`~puio.NonlinearObserver`).

    Raises
    ------
    ConfigError
        The observer is not a column's nonlinear observer, the inputs or the sensors are not the
        observer's, or an output names an estimate the observer does not give.
    """
    where = config.source
    if not isinstance(observer, NonlinearObserver):
        raise ConfigError(
            f"{where}: [estimator] observer: puio serve runs a column's NonlinearObserver, "
            f"got {type(observer).__name__}"
        )
    want = ["L", "V", *observer.measured_inputs]
    if sorted(config.inputs) != sorted(want):
        raise ConfigError(
            f"{where}: [inputs] must name exactly the observer's inputs {want}, got {sorted(config.inputs)}"
        )
    trays = observer.measured
    if sorted(config.sensors) != sorted(trays):
        raise ConfigError(
            f"{where}: [sensors] must name exactly the observer's measured trays {sorted(trays)}, "
            f"got {sorted(config.sensors)}"
        )
    names = output_names(observer)
    for name in config.outputs:
        if name not in names:
            hint = " (the observer states no measurement noise: no standard deviations)" if "std" in name else ""
            raise ConfigError(
                f"{where}: [outputs] {name!r} is not an estimate of this observer{hint}; known: F, zF, "
                f"F_std, zF_std, flags, x1 .. x{observer.column.trays}, x1_std .. x{observer.column.trays}_std"
            )
    return Plan(
        input_tags=[config.inputs[n] for n in want],
        sensor_tags=[config.sensors[k] for k in trays],
        outputs=list(config.outputs.items()),
    )


def output_value(name: str, est: Estimate | dict) -> float:
    """The value of the estimate ``name`` (see :func:`output_names`) in ``est``."""
    get: Any = est.get if isinstance(est, dict) else lambda k: getattr(est, k)
    if name == "flags":
        return float(get("flags"))
    std = name.endswith("_std")
    base = name[: -len("_std")] if std else name
    if base in ("F", "zF"):
        a, i = get("dhat_std" if std else "dhat"), ("F", "zF").index(base)
    else:
        a, i = get("xhat_std" if std else "xhat"), int(base[1:]) - 1
    return math.nan if a is None else float(a[i])


def _utc(stamp: _dt.datetime) -> _dt.datetime:
    return stamp.replace(tzinfo=_dt.timezone.utc) if stamp.tzinfo is None else stamp.astimezone(_dt.timezone.utc)


class Engine:
    """The estimator of a service: resumed at construction, one sample at a time after that.

    Parameters
    ----------
    config : ServeConfig
        The configuration.
    observer : NonlinearObserver, optional
        Default: loaded from ``[estimator] observer`` (:func:`puio.load`).
    """

    def __init__(self, config: ServeConfig, observer: Any | None = None) -> None:
        self.config = config
        if observer is None:
            try:
                observer = io.load(config.observer)
            except PuioError as exc:
                raise ConfigError(f"{config.source}: [estimator] observer: {exc}") from None
        self.observer = observer
        self.plan = plan(config, observer)
        self.store = Store(config.store)
        self.estimator: OnlineEstimator | None = None
        self._since_checkpoint = 0
        self._last_u: np.ndarray | None = None
        self.replayed = self._resume()

    # --- resuming ----------------------------------------------------------------------------
    def _resume(self) -> int:
        """Loads the checkpoint and replays the stored samples after it; returns how many."""
        path = self.config.checkpoint
        if path.exists():
            try:
                est = io.load(path)
            except PuioError as exc:
                raise ConfigError(f"{self.config.source}: [estimator] checkpoint {str(path)!r}: {exc}") from None
            if (
                not isinstance(est, OnlineEstimator)
                or getattr(est.observer, "measured", None) != self.observer.measured
            ):
                raise ConfigError(
                    f"{self.config.source}: [estimator] checkpoint {str(path)!r} is not an estimator of the "
                    "configured observer (remove it to start afresh)"
                )
            self.estimator = est
        after = -math.inf if self.estimator is None else self.estimator.t
        samples = self.store.samples(after)
        for s in samples:
            self._apply(s.t, s.u, s.y, s.flags)
        if samples:
            log.info("resumed: %d stored samples replayed after the checkpoint", len(samples))
        return len(samples)

    # --- one sample --------------------------------------------------------------------------
    def time_of(self, stamp: _dt.datetime) -> float:
        """Minutes of ``stamp`` from the first sample's (which becomes the origin when there is none)."""
        stamp = _utc(stamp)
        origin = self.store.origin()
        if origin is None:
            self.store.set_origin(stamp)
            origin = stamp
        return (stamp - _utc(origin)).total_seconds() / 60.0

    @property
    def t(self) -> float:
        """Time of the last sample (minutes; -inf before the first)."""
        return -math.inf if self.estimator is None else self.estimator.t

    def _apply(self, t: float, u: np.ndarray, y: np.ndarray, flags: int) -> Estimate:
        k = self.observer.n_inputs
        d = u[k:] if u.size > k else None
        if self.estimator is None:
            gap = 3 * self.config.sample_time
            self.estimator = OnlineEstimator(self.observer, t, u[:k], y, d0=d, max_gap=gap)
            e = self.estimator.estimate
        else:
            e = self.estimator.update(t, u[:k], y, d=d, flags=flags)
        self._last_u = u
        return e

    def take(self, stamp: _dt.datetime, values: dict[str, float]) -> tuple[float, Estimate] | None:
        """Runs the estimator on one sample (``values``: tag to reading, NaN or absent = missing).

        Returns ``(t, estimate)``, or None for a sample that is not used: one at or before the last
        sample, a first sample with a reading missing, or one the estimator refused (logged).
        """
        t = self.time_of(stamp)
        if t <= self.t:
            if t < self.t:  # (a reading of the last sample again, after a reconnection, is no news)
                log.warning("sample at %s is before the last sample (minute %.2f); dropped", stamp, self.t)
            return None
        u = np.array([values.get(tag, math.nan) for tag in self.plan.input_tags], dtype=float)
        y = np.array([values.get(tag, math.nan) for tag in self.plan.sensor_tags], dtype=float)
        flags = 0
        if not np.all(np.isfinite(u)):
            if self._last_u is None:
                log.warning("sample at %s: an input is missing and none is known yet; dropped", stamp)
                return None
            u = np.where(np.isfinite(u), u, self._last_u)
            flags |= int(Flag.U_HELD)
        if self.estimator is None and not np.all(np.isfinite(y)):
            log.warning("sample at %s: a sensor is missing at the first sample; waiting for a complete one", stamp)
            return None
        try:
            e = self._apply(t, u, y, flags)
        except PuioError as exc:
            log.error("sample at %s refused by the estimator: %s", stamp, exc)
            return None
        self.store.add(t, _utc(stamp), u, y, flags, e)
        self._since_checkpoint += 1
        if self._since_checkpoint >= self.config.checkpoint_every:
            self.checkpoint()
        return t, e

    def checkpoint(self) -> None:
        """Saves the estimator to ``[estimator] checkpoint`` (atomically)."""
        if self.estimator is not None:
            self.estimator.save(self.config.checkpoint)
            self._since_checkpoint = 0

    def values(self, est: Estimate | dict) -> list[tuple[str, float]]:
        """``(node, value)`` of every configured output of ``est``."""
        return [(node, output_value(name, est)) for name, node in self.plan.outputs]

    def close(self) -> None:
        self.store.close()
