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
import hashlib
import logging
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from .. import io
from ..errors import ArgumentError, PuioError
from ..observers.nonlinear import NonlinearObserver
from . import diagnosis_logic
from .diagnosis import ObserverBank
from .diagnosis_online import Monitor
from .estimator import Estimate, OnlineEstimator
from .flags import Flag
from .serve_config import ConfigError, ServeConfig
from .serve_store import Store, StoreError
from .uncertainty import error_variances

__all__ = ["Engine", "Plan", "plan", "output_names", "diagnosis_names", "check_state", "load_monitor", "ALARM_KINDS"]

log = logging.getLogger("puio.serve")


#: ``alarm_kind``: the active alarm's kind as a number (0: no alarm).
ALARM_KINDS = {kind: i + 1 for i, kind in enumerate(diagnosis_logic.ALARM_KINDS)}


def diagnosis_names(observer: NonlinearObserver) -> list[str]:
    """The outputs of the diagnosis: ``status<tray>`` of each sensor (0 ok, 1 an alarm not yet
    isolated, or a further fault while another sensor is isolated, 2 isolated to this sensor), the
    active alarm's ``alarm_kind`` (:data:`ALARM_KINDS`), ``alarm_start`` (minutes, the service's time
    axis) and ``alarm_size``, and ``used`` (the sensors the estimate uses, bit ``i`` for the
    observer's sensor ``i``)."""
    return [*(f"status{k}" for k in observer.measured), "alarm_kind", "alarm_start", "alarm_size", "used"]


def diagnosis_value(name: str, observer: NonlinearObserver, est: Estimate) -> float:
    """The value of the diagnosis output ``name`` (:func:`diagnosis_names`) in ``est``."""
    a = est.alarms[0] if est.alarms else None
    if name.startswith("status"):
        i = observer.measured.index(int(name[len("status") :]))
        if a is None or a.kind in ("actuator", "unexplained"):
            return 0.0
        if a.kind == "detected":
            return 1.0
        return 2.0 if a.sensor == i else 1.0 if a.further is not None else 0.0
    if name == "used":
        used = range(observer.n_outputs) if est.used is None else est.used
        return float(sum(1 << i for i in used))
    if name == "alarm_kind":
        return 0.0 if a is None else float(ALARM_KINDS[a.kind])
    value = None if a is None else a.start if name == "alarm_start" else a.size
    return math.nan if value is None else float(value)


def output_names(observer: NonlinearObserver, diagnosis: bool = False) -> list[str]:
    """The estimates an observer gives, by the names ``[outputs]`` maps to nodes (with
    ``diagnosis``, also :func:`diagnosis_names`)."""
    has_std = error_variances(observer) is not None
    names = ["F", "zF", "flags"]
    if has_std:
        names[2:2] = ["F_std", "zF_std"]
    for k in range(1, observer.column.trays + 1):
        names.append(f"x{k}")
        if has_std:
            names.append(f"x{k}_std")
    return names + (diagnosis_names(observer) if diagnosis else [])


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
    names = output_names(observer, config.diagnosis is not None)
    for name in config.outputs:
        if name not in names:
            hint = " (the observer states no measurement noise: no standard deviations)" if "std" in name else ""
            if name in output_names(observer, True) and name not in names:
                hint = " (an output of the diagnosis: configure [diagnosis])"
            raise ConfigError(
                f"{where}: [outputs] {name!r} is not an estimate of this observer{hint}; known: F, zF, "
                f"F_std, zF_std, flags, x1 .. x{observer.column.trays}, x1_std .. x{observer.column.trays}_std"
                + (", " + ", ".join(diagnosis_names(observer)) if config.diagnosis is not None else "")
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


def sensor_range(observer: NonlinearObserver) -> tuple[float, float]:
    """The plausible range of the observer's sensors: its VLE's bubble points widened by half their
    span on each side (temperatures), or -0.5 to 1.5 (mole fractions)."""
    if observer.output == "temperature":
        pts = [float(v) for v in observer.column.vle.bubble_point([1.0, 0.0])]  # type: ignore[union-attr]
        lo, hi = min(pts), max(pts)
        return lo - 0.5 * (hi - lo), hi + 0.5 * (hi - lo)
    return -0.5, 1.5


def fingerprint(config: ServeConfig) -> str:
    """The sha256 of the observer file's bytes: a store or checkpoint belongs to one observer."""
    return hashlib.sha256(config.observer.read_bytes()).hexdigest()


def agree(config: ServeConfig, store: Store, digest: str, write: bool = True) -> None:
    """Refuses a store of another observer, and a checkpoint without the store it was saved with.

    Raises
    ------
    ConfigError
        With what to delete or which observer to configure.
    """
    where, ck = config.source, config.checkpoint
    stored = store.get_meta("observer_sha256")
    if stored is not None and stored != digest:
        raise ConfigError(
            f"{where}: [estimator] the store {str(config.store)!r} and checkpoint {str(ck)!r} were made with "
            f"another observer than {str(config.observer)!r} (sha256 {stored[:12]} ..., not {digest[:12]} ...): "
            "point [estimator] observer to that observer, or delete the checkpoint and the store to start afresh"
        )
    if ck.exists() and store.origin() is None:
        raise ConfigError(
            f"{where}: [estimator] the checkpoint {str(ck)!r} exists but the store {str(config.store)!r} is "
            "new or empty: the two must agree; restore the store, or delete the checkpoint to start afresh"
        )
    if stored is None and write:
        store.set_meta("observer_sha256", digest)


def check_state(config: ServeConfig, obs: Any) -> None:
    """What the service would refuse at its start, without changing anything: the store's folder, a
    store that is not SQLite or of another observer, a checkpoint that cannot be loaded or is not
    the store's."""
    where = config.source
    if not config.store.parent.is_dir():
        raise ConfigError(f"{where}: [estimator] store: folder {str(config.store.parent)!r} does not exist")
    if config.store.exists():
        try:
            store = Store(config.store, create=False)
        except PuioError as exc:
            raise ConfigError(f"{where}: {exc}") from None
        try:
            agree(config, store, fingerprint(config), write=False)
        finally:
            store.close()
    elif config.checkpoint.exists():
        raise ConfigError(
            f"{where}: [estimator] the checkpoint {str(config.checkpoint)!r} exists but the store "
            f"{str(config.store)!r} does not: the two must agree; restore the store, or delete the checkpoint"
        )
    if config.checkpoint.exists():
        try:
            est = io.load(config.checkpoint)
        except PuioError as exc:
            raise ConfigError(f"{where}: [estimator] checkpoint {str(config.checkpoint)!r}: {exc}") from None
        checkpoint_of(config, est, obs)


def checkpoint_of(config: ServeConfig, est: Any, obs: Any) -> OnlineEstimator:
    """``est``, loaded from the checkpoint, if it is an estimator of ``obs`` with diagnosis exactly
    when the configuration has ``[diagnosis]``."""
    where, path = config.source, str(config.checkpoint)
    if not isinstance(est, OnlineEstimator) or getattr(est.observer, "measured", None) != obs.measured:
        raise ConfigError(
            f"{where}: [estimator] checkpoint {path!r} is not an estimator of the configured observer "
            "(remove it to start afresh)"
        )
    if (est.diagnosis is None) != (config.diagnosis is None):
        with_ = "without" if est.diagnosis is None else "with"
        raise ConfigError(
            f"{where}: [estimator] checkpoint {path!r} was saved {with_} diagnosis, unlike this configuration "
            "(its [diagnosis]); remove it to start afresh"
        )
    return est


def load_monitor(config: ServeConfig, observer: Any) -> Monitor:
    """The diagnosis of ``[diagnosis]``: its bank (whose main observer must be ``observer``) and settings.

    Parameters
    ----------
    config : ServeConfig
        A configuration with ``[diagnosis]``.
    observer : NonlinearObserver
        The observer of ``[estimator] observer``.

    Returns
    -------
    Monitor
        Not started (the estimator starts it at its first sample).

    Raises
    ------
    ConfigError
        The bank file cannot be loaded, is not an ObserverBank, or its main observer is not ``observer``.
    """
    assert config.diagnosis is not None
    where = f"{config.source}: [diagnosis] bank"
    settings = {k: v for k, v in config.diagnosis.items() if k != "bank"}
    try:
        bank = io.load(config.diagnosis["bank"])
        if not isinstance(bank, ObserverBank):
            raise ConfigError(
                f"{where}: {str(config.diagnosis['bank'])!r} holds a {type(bank).__name__}, not an ObserverBank"
            )
        mine, theirs = io.arrays_of(observer)[1], io.arrays_of(bank.main)[1]
        if set(mine) != set(theirs) or any(not np.array_equal(mine[k], theirs[k]) for k in mine):
            raise ConfigError(f"{where}: the bank's main observer is not [estimator] observer {str(config.observer)!r}")
        return Monitor(bank, **settings)
    except ConfigError:
        raise
    except PuioError as exc:
        raise ConfigError(f"{where}: {exc}") from None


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
        self.monitor = None if config.diagnosis is None else load_monitor(config, observer)
        if self.monitor is not None:
            observer = self.monitor.bank.main  # the same observer (checked): the estimator runs the bank's
        self.observer = observer
        self.plan = plan(config, observer)
        self.fingerprint = fingerprint(config)
        try:
            self.store = Store(config.store, retry=config.store_retry)
        except ArgumentError as exc:
            raise ConfigError(f"{config.source}: {exc}") from None
        self.estimator: OnlineEstimator | None = None
        self._since_checkpoint = 0
        self._last_u: np.ndarray | None = None
        self._range = sensor_range(observer)
        self._out_of_range: set[int] = set()
        self.not_numbers: set[str] = set()  # the tags logged for a value that is not a number
        self._anchor: tuple[_dt.datetime, _dt.datetime] | None = None  # (stamp, wall clock) of the last sample
        self._waiting_logged = False
        self.store_failed = False
        try:
            self.replayed = self._resume()
        except BaseException:
            self.store.close()
            raise

    # --- resuming ----------------------------------------------------------------------------
    def _resume(self) -> int:
        """Loads the checkpoint and replays the stored samples after it; returns how many."""
        path = self.config.checkpoint
        agree(self.config, self.store, self.fingerprint)
        if path.exists():
            try:
                est = io.load(path)
            except PuioError as exc:
                raise ConfigError(f"{self.config.source}: [estimator] checkpoint {str(path)!r}: {exc}") from None
            self.estimator = checkpoint_of(self.config, est, self.observer)
        after = -math.inf if self.estimator is None else self.estimator.t
        samples = self.store.samples(after)
        for s in samples:
            self._apply(s.t, s.u, s.y, s.flags)
        if samples:
            log.info("resumed: %d stored samples replayed after the checkpoint", len(samples))
        return len(samples)

    # --- one sample --------------------------------------------------------------------------
    def time_of(self, stamp: _dt.datetime) -> float:
        """Minutes of ``stamp`` from the first sample's (0 when there is none yet: the first sample
        taken becomes the origin)."""
        stamp = _utc(stamp)
        origin = self.store.origin()
        return 0.0 if origin is None else (stamp - _utc(origin)).total_seconds() / 60.0

    @property
    def t(self) -> float:
        """Time of the last sample (minutes; -inf before the first)."""
        return -math.inf if self.estimator is None else self.estimator.t

    def _apply(self, t: float, u: np.ndarray, y: np.ndarray, flags: int) -> Estimate:
        k = self.observer.n_inputs
        d = u[k:] if u.size > k else None
        if self.estimator is None:
            gap = 3 * self.config.sample_time
            self.estimator = OnlineEstimator(self.observer, t, u[:k], y, d0=d, max_gap=gap, diagnosis=self.monitor)
            e = self.estimator.estimate
        else:
            e = self.estimator.update(t, u[:k], y, d=d, flags=flags)
        self._last_u = u
        return e

    def _ahead(self, stamp: _dt.datetime, now: _dt.datetime | None) -> float:
        """Seconds of wall time ``stamp`` lies ahead of where the plant's clock should be now."""
        now = _utc(now or _dt.datetime.now(_dt.timezone.utc))
        speed = self.config.clock_speed
        if speed == 1.0:  # a real plant: its clock is this computer's
            expected = now
        elif self._anchor is not None:  # a faster (simulated) clock: from the last sample taken
            s0, w0 = self._anchor
            expected = s0 + (now - w0) * speed
        else:  # a clock of another speed, no sample yet: nothing to compare with
            return 0.0
        return (stamp - expected).total_seconds() / speed

    def _in_range(self, stamp: _dt.datetime, y: np.ndarray) -> np.ndarray:
        """``y`` with the readings out of the sensors' plausible range missing (logged once per episode)."""
        lo, hi = self._range
        out = (y < lo) | (y > hi)
        new = [i for i in range(y.size) if out[i] and i not in self._out_of_range]
        back = [i for i in self._out_of_range if not out[i] and np.isfinite(y[i])]
        if new:  # one line for all the sensors newly out of range
            log.warning(
                "sample at %s: %s outside the plausible %.4g to %.4g; missing until back in range",
                stamp,
                ", ".join(f"{self.plan.sensor_tags[i]} reads {y[i]:.6g}" for i in new),
                lo,
                hi,
            )
        if back:
            log.info(
                "sample at %s: %s back in the plausible range", stamp, ", ".join(self.plan.sensor_tags[i] for i in back)
            )
        self._out_of_range = (self._out_of_range | set(new)) - set(back)
        return np.where(out, math.nan, y)

    def take(
        self, stamp: _dt.datetime, values: dict[str, float], now: _dt.datetime | None = None
    ) -> tuple[float, Estimate] | None:
        """Runs the estimator on one sample (``values``: tag to reading, NaN or absent = missing).

        Returns ``(t, estimate)``, or None for a sample that is not used: one at or before the last
        sample, one stamped more than ``future_tolerance`` ahead of the clock (``now``: this
        computer's, by default), a first sample with a reading missing, or one the estimator
        refused (each logged).
        """
        stamp = _utc(stamp)
        ahead = self._ahead(stamp, now)
        if ahead > self.config.future_tolerance:
            log.warning(
                "sample at %s is %.0f s of wall time ahead of this computer's clock (more than "
                "future_tolerance = %g s); refused",
                stamp,
                ahead,
                self.config.future_tolerance,
            )
            return None
        t = self.time_of(stamp)
        if t <= self.t:
            if t < self.t:  # (a reading of the last sample again, after a reconnection, is no news)
                log.warning("sample at %s is before the last sample (minute %.2f); dropped", stamp, self.t)
            return None
        u = np.array([values.get(tag, math.nan) for tag in self.plan.input_tags], dtype=float)
        y = self._in_range(stamp, np.array([values.get(tag, math.nan) for tag in self.plan.sensor_tags], dtype=float))
        flags = 0
        if not np.all(np.isfinite(u)):
            if self._last_u is None:
                self._waiting(stamp, "an input is missing and none is known yet")
                return None
            u = np.where(np.isfinite(u), u, self._last_u)
            flags |= int(Flag.U_HELD)
        if self.estimator is None and not np.all(np.isfinite(y)):
            self._waiting(stamp, "a sensor is missing at the first sample")
            return None
        try:
            e = self._apply(t, u, y, flags)
        except PuioError as exc:
            log.error("sample at %s refused by the estimator: %s", stamp, exc)
            return None
        try:
            if self.store.origin() is None:  # the first sample taken (not one refused) is minute 0
                self.store.set_origin(stamp)
            self.store.add(t, stamp, u, y, flags, e)
        except StoreError:
            self.store_failed = True
            raise
        self._anchor = (stamp, _utc(now or _dt.datetime.now(_dt.timezone.utc)))
        self._since_checkpoint += 1
        if self._since_checkpoint >= self.config.checkpoint_every:
            self.checkpoint()
        return t, e

    def _waiting(self, stamp: _dt.datetime, why: str) -> None:
        """Logs (once, not per sample) that the first sample waits for a complete one."""
        if not self._waiting_logged:
            log.warning("sample at %s: %s; waiting for a complete sample (not logged again)", stamp, why)
            self._waiting_logged = True

    def checkpoint(self) -> None:
        """Saves the estimator to ``[estimator] checkpoint`` (atomically; not after the store failed:
        the checkpoint is never ahead of the store)."""
        if self.estimator is not None and not self.store_failed:
            self.estimator.save(self.config.checkpoint)
            self._since_checkpoint = 0

    def values(self, est: Estimate | dict) -> list[tuple[str, float]]:
        """``(node, value)`` of every configured output of ``est`` (the diagnosis outputs of an
        estimate: a stored one, kept while the server was away, leaves them out)."""
        diag = set(diagnosis_names(self.observer)) if self.monitor is not None else set()
        out = []
        for name, node in self.plan.outputs:
            if name not in diag:
                out.append((node, output_value(name, est)))
            elif isinstance(est, Estimate):
                out.append((node, diagnosis_value(name, self.observer, est)))
        return out

    def close(self) -> None:
        self.store.close()
