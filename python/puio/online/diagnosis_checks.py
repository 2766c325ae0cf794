"""Checks of a saved :class:`~.diagnosis_online.Monitor`'s state against its bank (the helpers of
:func:`~.diagnosis_online.monitor_from_arrays` that need no monitor): the stored alarms, run counts
and decisions, a member's stored core against the main core's, and a record against a core's state.
"""

from __future__ import annotations

from dataclasses import fields
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .. import io
from .._util.validate import integer, real
from ..errors import ArgumentError
from . import core as _c
from .diagnosis_logic import ALARM_INPUTS, ALARM_KINDS, ALARM_MODES, Alarm, Decider

__all__ = [
    "stored_alarm",
    "run_key",
    "same_as_main",
    "check_alarms",
    "is_record_of",
    "record_width",
    "stored_readings",
    "restore_decisions",
]

Array = NDArray[np.float64]


def stored_alarm(d: Any, p: int) -> Alarm:
    names = {f.name for f in fields(Alarm)}
    if isinstance(d, dict) and "further" not in d:  # saved before further faults were told
        d = {**d, "further": None}
    if not isinstance(d, dict) or set(d) != names:
        raise ArgumentError(f"a stored alarm must be an object with the fields {sorted(names)}")
    if d["kind"] not in ALARM_KINDS or d["mode"] not in ALARM_MODES or d["input"] not in ALARM_INPUTS:
        raise ArgumentError(
            f"a stored alarm has an unknown kind, mode or input: "
            f"{d['kind']!r:.20}, {d['mode']!r:.20}, {d['input']!r:.20}"
        )
    sensor = None if d["sensor"] is None else integer("alarm sensor", d["sensor"], minimum=0)
    if sensor is not None and sensor >= p:
        raise ArgumentError(f"a stored alarm names sensor {sensor}; the bank has {p}")
    if (d["kind"] == "sensor") != (sensor is not None):
        raise ArgumentError("a stored alarm names a sensor exactly when it is a sensor's")
    times = {
        k: None if d[k] is None else real(f"alarm {k}", d[k]) for k in ("start", "detected", "isolated", "cleared")
    }
    if times["start"] is None or times["detected"] is None:
        raise ArgumentError("a stored alarm must have a start and a detection time")
    size = None if d["size"] is None else real("alarm size", d["size"])
    further = None if d["further"] is None else real("alarm further", d["further"])
    if further is not None and (
        sensor is None or times["isolated"] is None or further < times["isolated"]
        or (times["cleared"] is not None and further > times["cleared"])
    ):  # fmt: skip
        raise ArgumentError(
            "a stored further fault must come while a sensor is isolated (between isolated and cleared)"
        )
    return Alarm(
        d["kind"],
        sensor=sensor,
        input=d["input"],
        mode=d["mode"],
        size=size,
        further=further,
        **times,  # type: ignore[arg-type]
    )


def run_key(k: Any, p: int) -> Any:
    if k == "every":
        return k
    if isinstance(k, list) and len(k) == 2 and k[0] in ("stuck", "sensor", "further"):
        i = integer("run sensor", k[1], minimum=0)
        if i < p:
            return (k[0], i)
    raise ArgumentError(f"a stored run count has the unknown key {k!r:.40}")


def same_as_main(i: int, member: tuple, main: tuple, p: int) -> None:
    """A member's stored core copies the main core's inputs and its readings but sensor ``i``."""
    keep = [k for k in range(p) if k != i]

    def same(a: Any, b: Any) -> bool:
        a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
        return a.shape == b.shape and bool(np.array_equal(a, b, equal_nan=True))

    checks = [("u", 2, main[2])]
    for name, j in (("y", 3), ("y_last", 4), ("masked", 5)):
        value = np.asarray(main[j], dtype=float)
        checks.append((name, j, value[keep] if value.size == p else value))
    for name, j, want in checks:
        if not same(member[j], want):
            raise ArgumentError(
                f"the stored member {i}'s {name!r} is not the estimator's (without sensor {i}): altered or damaged"
            )


def check_alarms(d: Decider, members: list[bool], t: float) -> None:
    """The stored alarms as the decisions make them: times in order and not after ``t``; a sensor's
    alarm isolated, by a member the bank has."""
    for a in d.alarms:
        times = [a.start, a.detected, a.isolated, a.cleared]
        known = [x for x in times if x is not None]
        if any(b < a_ for a_, b in zip(known, known[1:], strict=False)) or known[-1] > t:
            raise ArgumentError(
                f"a stored alarm's times (start, detected, isolated, cleared) = {times} must be in order and not "
                f"after the estimator's last sample {t!r}"
            )
        if a.kind == "sensor" and (a.isolated is None or a.sensor is None or not members[a.sensor]):
            raise ArgumentError("a stored sensor alarm must be isolated, by a member the bank has")
        if a.further is not None and a.further > t:
            raise ArgumentError(
                f"a stored further fault at {a.further!r} comes after the estimator's last sample {t!r}"
            )


def is_record_of(record: Array, state: Array, n: int) -> bool:
    """Whether ``record`` starts with the core's ``state``: its first ``n`` (the compositions) as
    the record holds them, clipped to [0, 1]."""
    head, clipped = record[: state.size], state.copy()
    clipped[:n] = np.clip(clipped[:n], 0.0, 1.0)
    return bool(np.array_equal(head, state) or np.array_equal(head, clipped))


def record_width(lay: _c.Layout) -> int:
    return lay.n + lay.l + lay.j + lay.p


def stored_readings(data: io.Stored, name: str) -> Array:
    a = data[name]
    if a.dtype.kind != "f" or a.ndim != 2 or np.isinf(a).any():
        raise ArgumentError(f"the array {name!r} must be a 2-D array of readings (finite or NaN)")
    return np.asarray(a, dtype=np.float64)


def restore_decisions(d: Decider, dec: Any, p: int) -> None:
    if (
        not isinstance(dec, dict)
        or set(dec) != {"alarms", "active", "run", "quiet"}
        or not isinstance(dec["alarms"], list)
    ):
        raise ArgumentError("the array 'diag.decisions' must hold alarms, active, run and quiet")
    d.alarms = [stored_alarm(a, p) for a in dec["alarms"]]
    if dec["active"] is not None:
        k = integer("active alarm", dec["active"], minimum=0)
        if k >= len(d.alarms) or d.alarms[k].cleared is not None:
            raise ArgumentError("the stored active alarm must be one of the alarms, not cleared")
        d.active = d.alarms[k]
    if any(a.cleared is None and a is not d.active for a in d.alarms):
        raise ArgumentError("every stored alarm but the active one must be cleared")
    if not isinstance(dec["run"], list) or not all(isinstance(r, list) and len(r) == 2 for r in dec["run"]):
        raise ArgumentError("the stored run counts must be a list of [key, count] pairs")
    d.run = {run_key(k, p): integer("run count", v, minimum=0) for k, v in dec["run"]}
    d.quiet = integer("quiet windows", dec["quiet"], minimum=0)
