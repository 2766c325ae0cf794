"""Faults injected into a run of :func:`puio.simulate`, as plain data: a sensor that lies
(:class:`SensorFault`: a bias, a drift, a reading stuck at its last value) and an actuator that does
not do what it is told (:class:`ActuatorFault`: the applied reflux or boilup differs from the
commanded one by a fraction).

Both are applied on the signals sampled on the step grid before the compiled loop starts (no Python
runs per step): a sensor fault is an offset added to the measurement noise of each step (for a stuck
sensor, the offset that holds the reading at its value when the fault starts; the true readings come from
a first run of the plant alone), an actuator fault changes the input the plant is given while the
observer keeps the commanded one. The run's ``info["faults"]`` records them, so a run can be checked.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .._util.validate import integer, real
from ..errors import ArgumentError

__all__ = ["SensorFault", "ActuatorFault", "Fault", "check_faults", "sensor_offsets", "applied_inputs"]

Array = NDArray[np.float64]

SENSOR_KINDS = ("bias", "drift", "stuck")
INPUT_NAMES = ("L", "V")


@dataclass(frozen=True)
class SensorFault:
    """A sensor that lies from ``start`` on.

    Parameters
    ----------
    sensor : int
        The sensor, by its index among the measurements (0 for the first column of ``y``).
    kind : {"bias", "drift", "stuck"}
        ``"bias"``: the reading is off by ``size``; ``"drift"``: off by ``size * (t - start)``
        (``size`` per minute); ``"stuck"``: the reading stays at its value at ``start`` (its last
        reading, noise included; ``size`` unused).
    size : float
        In the sensor's unit (degC for temperatures), per minute for a drift.
    start : float
        When the fault begins (min).

    Examples
    --------
    >>> import puio
    >>> puio.SensorFault(sensor=2, kind="bias", size=0.5, start=100.0)
    SensorFault(sensor=2, kind='bias', size=0.5, start=100.0)
    """

    sensor: int
    kind: str = "bias"
    size: float = 0.0
    start: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "sensor", integer("sensor", self.sensor, minimum=0))
        if self.kind not in SENSOR_KINDS:
            raise ArgumentError(f"`kind` of a SensorFault must be one of {SENSOR_KINDS}, got {self.kind!r}")
        object.__setattr__(self, "size", real("size", self.size))
        object.__setattr__(self, "start", real("start", self.start))
        if self.start < 0:
            raise ArgumentError(f"`start` of a fault must be >= 0 (min), got {self.start!r}")

    def as_dict(self) -> dict[str, Any]:
        """The fault as a plain dict (its class name under ``"fault"``)."""
        return {"fault": "SensorFault", **dataclasses.asdict(self)}


@dataclass(frozen=True)
class ActuatorFault:
    """An actuator that applies ``(1 + size)`` times the commanded input from ``start`` on (a valve
    fault: the plant runs on the applied input, the observer is given the commanded one).

    Parameters
    ----------
    input : {"L", "V"} or int
        The known input: the reflux ``"L"`` or the boilup ``"V"`` of a column, or an index into
        ``u`` (any plant).
    size : float
        The relative error, e.g. ``-0.03``: 3 % below the setpoint (> -1).
    start : float
        When the fault begins (min).

    Examples
    --------
    >>> import puio
    >>> puio.ActuatorFault(input="L", size=-0.03, start=50.0).index
    0
    """

    input: str | int = "L"
    size: float = 0.0
    start: float = 0.0

    def __post_init__(self) -> None:
        if isinstance(self.input, str):
            if self.input not in INPUT_NAMES:
                raise ArgumentError(f"`input` of an ActuatorFault must be 'L', 'V' or an index, got {self.input!r}")
        else:
            object.__setattr__(self, "input", integer("input", self.input, minimum=0))
        object.__setattr__(self, "size", real("size", self.size))
        if not self.size > -1.0:
            raise ArgumentError(
                f"`size` of an ActuatorFault is a fraction of the commanded input > -1, got {self.size}"
            )
        object.__setattr__(self, "start", real("start", self.start))
        if self.start < 0:
            raise ArgumentError(f"`start` of a fault must be >= 0 (min), got {self.start!r}")

    @property
    def index(self) -> int:
        """The column of ``u`` the fault acts on."""
        return INPUT_NAMES.index(self.input) if isinstance(self.input, str) else int(self.input)

    def as_dict(self) -> dict[str, Any]:
        """The fault as a plain dict (its class name under ``"fault"``)."""
        return {"fault": "ActuatorFault", **dataclasses.asdict(self)}


Fault = SensorFault | ActuatorFault


def check_faults(faults: Sequence[Fault] | None, p: int, k: int) -> tuple[list[SensorFault], list[ActuatorFault]]:
    """``faults`` split by kind, each checked against ``p`` measurements and ``k`` inputs."""
    if faults is None:
        return [], []
    if isinstance(faults, (SensorFault, ActuatorFault)):
        faults = [faults]
    sensors: list[SensorFault] = []
    actuators: list[ActuatorFault] = []
    for i, f in enumerate(faults):
        if isinstance(f, SensorFault):
            if f.sensor >= p:
                raise ArgumentError(f"`faults[{i}]`: sensor {f.sensor} does not exist (the run measures {p} outputs)")
            sensors.append(f)
        elif isinstance(f, ActuatorFault):
            if f.index >= k:
                raise ArgumentError(f"`faults[{i}]`: input {f.input!r} does not exist (the plant has {k} inputs)")
            actuators.append(f)
        else:
            raise ArgumentError(
                f"`faults[{i}]` must be a puio.SensorFault or puio.ActuatorFault, got {type(f).__name__}"
            )
    return sensors, actuators


def sensor_offsets(faults: Sequence[SensorFault], t: Array, p: int, y_seen: Array | None = None) -> Array:
    """What the faults add to the readings at the step starts ``t`` (``(len(t), p)``). A stuck
    sensor needs ``y_seen``, the readings without the fault (truth and noise), at the same times:
    its offset holds the reading at its value at the fault's start."""
    out = np.zeros((t.size, p))
    for f in faults:
        on = t >= f.start - 1e-9 * max(1.0, f.start)
        if f.kind == "bias":
            out[on, f.sensor] += f.size
        elif f.kind == "drift":
            out[on, f.sensor] += f.size * (t[on] - f.start)
        else:
            assert y_seen is not None
            if not on.any():
                continue
            first = int(np.argmax(on))
            held = y_seen[first, f.sensor]
            out[on, f.sensor] = held - y_seen[on, f.sensor]  # replaces the others: a stuck sensor reads nothing
    return out


def applied_inputs(faults: Sequence[ActuatorFault], u: Array, t: Array) -> Array:
    """The inputs the plant is given (one row per step start ``t``) from the commanded ``u``
    (one row, or one per step start)."""
    applied = np.array(np.broadcast_to(u, (t.size, u.shape[1])) if u.shape[0] == 1 else u[: t.size], dtype=float)
    if applied.shape[0] < t.size:  # the last row holds
        applied = np.vstack([applied, np.repeat(applied[-1:], t.size - applied.shape[0], axis=0)])
    for f in faults:
        on = t >= f.start - 1e-9 * max(1.0, f.start)
        applied[on, f.index] *= 1.0 + f.size
    return applied
