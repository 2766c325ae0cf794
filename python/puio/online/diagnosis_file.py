"""The file format of an :class:`~.diagnosis.ObserverBank` (``puio.save(bank, path)``), and the
state of a started :class:`~.diagnosis_online.Monitor` inside a saved
:class:`~puio.OnlineEstimator`.

A bank stores its main observer and every member as the observer files store them (each loaded and
checked as :func:`puio.load` checks an observer), the members' design refusals and the noise of the
measured inputs; loading builds the bank again (its checks: each member on the main observer's
sensors but one, the same unknown inputs). ``load(..., verify=True)`` re-runs every observer's design.

A monitor stores only what its samples made: the settings (window, false-alarm probability,
confirm, clear, startup), the start's time and ``(L, V)``, each member's compiled state and last
record, the samples of the window not yet complete, and the decisions (the alarms, the active one,
the run counts, the quiet windows). What follows from the bank and the settings (the innovation
models, the thresholds, the actuator gains, the end of the start-up) is derived again on loading;
the stored state is checked against the bank (shapes, sensors, kinds, times) before it is used.
"""

from __future__ import annotations

from dataclasses import asdict, fields
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .. import io
from .._util.validate import as_array, integer, real
from ..errors import ArgumentError
from ..observers import nonlinear_file
from . import core as _c
from .diagnosis import ObserverBank
from .diagnosis_logic import Alarm, Decider
from .diagnosis_online import Monitor

__all__ = ["bank_arrays", "bank_from_arrays", "monitor_arrays", "monitor_from_arrays"]

Array = NDArray[np.float64]

_KINDS = ("detected", "sensor", "actuator", "unexplained")
_MODES = (None, "offset", "stuck")
_INPUTS = (None, "L", "V")


def _sub(data: io.Stored, prefix: str) -> io.Stored:
    return io.Stored({k[len(prefix) :]: v for k, v in data.items() if k.startswith(prefix)})


def bank_arrays(bank: ObserverBank, *, main: bool = True) -> dict[str, np.ndarray]:
    """The arrays of ``bank`` (without ``main.*`` when ``main`` is False: a file that stores the
    main observer already)."""
    out: dict[str, np.ndarray] = {}
    if main:
        out.update({f"main.{k}": v for k, v in nonlinear_file.to_arrays(bank.main).items()})
    for i, m in enumerate(bank.members):
        if m is not None:
            out.update({f"member{i}.{k}": v for k, v in nonlinear_file.to_arrays(m).items()})
    out["bank"] = io.encode_json(
        {
            "members": [m is not None for m in bank.members],
            "reasons": list(bank.reasons),
            "input_noise": bank.input_noise,
        }
    )
    return out


def bank_from_arrays(data: io.Stored, main: Any = None) -> ObserverBank:
    """The bank of :func:`bank_arrays` (``main``: the main observer, when the file stores it elsewhere)."""
    spec = data.json("bank")
    if (
        not isinstance(spec, dict)
        or not isinstance(spec.get("members"), list)
        or not isinstance(spec.get("reasons"), list)
    ):
        raise ArgumentError("the array 'bank' must hold a JSON object with the lists 'members' and 'reasons'")
    obs = nonlinear_file.from_arrays(_sub(data, "main.")) if main is None else main
    p = obs.n_outputs
    have, reasons = spec["members"], spec["reasons"]
    if len(have) != p or len(reasons) != p or not all(isinstance(h, bool) for h in have):
        raise ArgumentError(
            f"the stored bank must say, for each of the main observer's {p} sensors, whether it has a member"
        )
    if not all(r is None or isinstance(r, str) for r in reasons) or any(
        h and r is not None for h, r in zip(have, reasons, strict=True)
    ):
        raise ArgumentError("the stored bank's reasons must be a refusal (text) where a member is missing, else null")
    members = tuple(nonlinear_file.from_arrays(_sub(data, f"member{i}.")) if h else None for i, h in enumerate(have))
    noise = spec.get("input_noise")
    if noise is not None and not isinstance(noise, (int, float, dict)):
        raise ArgumentError(f"the stored bank's input_noise must be a number or an object, got {type(noise).__name__}")
    return ObserverBank(obs, members, tuple(reasons), noise)


def _verify_bank(bank: ObserverBank) -> None:
    for o in bank.observers:
        if o is not None:
            nonlinear_file.verify(o)


io.register("ObserverBank", ObserverBank, bank_arrays, bank_from_arrays, _verify_bank)


# --- the monitor of a saved estimator --------------------------------------------------------------
def monitor_arrays(mon: Monitor) -> dict[str, np.ndarray]:
    """The state of a started monitor, under names starting with ``diag.``."""
    dec = mon._decider
    alarms = [asdict(a) for a in dec.alarms]
    active = None if dec.active is None else next(i for i, a in enumerate(dec.alarms) if a is dec.active)
    runs = [[list(k) if isinstance(k, tuple) else k, v] for k, v in dec.run.items()]
    settings = dict(
        window=mon.window, false_alarm=mon.false_alarm, confirm=mon.confirm, clear=mon.clear, startup=mon.startup
    )
    out: dict[str, np.ndarray] = {
        "diag.settings": io.encode_json(settings),
        "diag.origin": np.r_[mon.origin[0], mon.origin[1]],
        "diag.decisions": io.encode_json(dict(alarms=alarms, active=active, run=runs, quiet=dec.quiet)),
    }
    for i, core in enumerate(mon._cores):
        if core is None:
            continue
        t, s, u, y, y_last, masked, scale, steps = core.state()
        out.update(
            {
                f"diag.core{i}.state": np.r_[t, scale, steps],
                f"diag.core{i}.s": np.asarray(s),
                f"diag.core{i}.u": np.asarray(u),
                f"diag.core{i}.y": np.asarray(y),
                f"diag.core{i}.y_last": np.asarray(y_last),
                f"diag.core{i}.masked": np.asarray(masked),
            }
        )
        if mon._member_last[i] is not None:
            out[f"diag.last{i}"] = np.asarray(mon._member_last[i])
    for j, buf in enumerate(mon._buf):
        if buf:
            out[f"diag.buf{j}"] = np.concatenate(buf)
    return out


def _alarm(d: Any, p: int) -> Alarm:
    names = {f.name for f in fields(Alarm)}
    if not isinstance(d, dict) or set(d) != names:
        raise ArgumentError(f"a stored alarm must be an object with the fields {sorted(names)}")
    if d["kind"] not in _KINDS or d["mode"] not in _MODES or d["input"] not in _INPUTS:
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
    return Alarm(d["kind"], sensor=sensor, input=d["input"], mode=d["mode"], size=size, **times)  # type: ignore[arg-type]


def _run_key(k: Any, p: int) -> Any:
    if k == "every":
        return k
    if isinstance(k, list) and len(k) == 2 and k[0] in ("stuck", "sensor"):
        i = integer("run sensor", k[1], minimum=0)
        if i < p:
            return (k[0], i)
    raise ArgumentError(f"a stored run count has the unknown key {k!r:.40}")


def monitor_from_arrays(
    data: io.Stored, bank: ObserverBank, h: float, substeps: int | None, t: float, nu: int
) -> Monitor:
    """The started monitor of :func:`monitor_arrays`, on ``bank``, its members' cores stepped as the
    estimator's (``h``, ``substeps``), at its time ``t`` and with its ``nu`` inputs per sample."""
    settings = data.json("diag.settings")
    if not isinstance(settings, dict) or set(settings) != {"window", "false_alarm", "confirm", "clear", "startup"}:
        raise ArgumentError("the array 'diag.settings' must hold window, false_alarm, confirm, clear and startup")
    origin = data.real("diag.origin", shape=(3,))
    if origin[0] > t:
        raise ArgumentError(f"the stored diagnosis started at {origin[0]!r}, after the estimator's last sample {t!r}")
    p = bank.main.n_outputs
    unstarted = Monitor(bank, **settings)
    for i, obs in enumerate(bank.members):  # the cheap checks first: deriving the models takes seconds
        if obs is not None and data.real(f"diag.core{i}.state", shape=(3,))[0] != t:
            raise ArgumentError(f"the stored member {i} is at time {data[f'diag.core{i}.state'][0]!r}, not at {t!r}")
    members = [o is not None for o in bank.members]
    decider = Decider(p, members, unstarted.false_alarm, unstarted.confirm, unstarted.clear)
    _restore_decisions(decider, data.json("diag.decisions"), p)
    mon = unstarted.derived(float(origin[0]), origin[1:])
    mon._decider = decider
    for i, obs in enumerate(bank.members):
        if obs is None:
            if any(k.startswith((f"diag.core{i}.", f"diag.last{i}")) for k in data):
                raise ArgumentError(f"the file stores a state for member {i}, which the bank does not have")
            mon._cores.append(None)
            continue
        st = data.real(f"diag.core{i}.state", shape=(3,))
        steps = st[2]
        if steps < 0 or steps != int(steps):
            raise ArgumentError(f"the stored member {i}'s step count must be a whole number, got {steps!r}")
        state = (
            float(st[0]),
            data.real(f"diag.core{i}.s", ndim=1).tolist(),
            data.real(f"diag.core{i}.u", ndim=1).tolist(),
            data.real(f"diag.core{i}.y", shape=(p - 1,)).tolist(),
            as_array(
                f"diag.core{i}.y_last", data[f"diag.core{i}.y_last"], ndim=1, finite=False, allow_empty=True
            ).tolist(),
            data.real(f"diag.core{i}.masked", ndim=1, allow_empty=True).tolist(),
            float(st[1]),
            int(steps),
        )
        mon._cores.append(_c.fresh_core(obs, state, h, substeps))
        if f"diag.last{i}" in data:
            mon._member_last[i] = data.real(f"diag.last{i}", shape=(_width(mon._layouts[i]),))
    _restore_buffers(mon, data, nu)
    return mon


def _width(lay: _c.Layout) -> int:
    return lay.n + lay.l + lay.j + lay.p


def _restore_buffers(mon: Monitor, data: io.Stored, nu: int) -> None:
    """The samples of the window not yet complete: times, inputs (``nu`` columns), readings, the
    main observer's records, each member's records; as many rows of each, fewer than a window."""
    bank, p = mon.bank, mon.bank.main.n_outputs
    lays = [_c.Layout.of(bank.main), *mon._layouts]
    if "diag.buf0" not in data:  # no sample of a window kept
        if any(k.startswith("diag.buf") for k in data):
            raise ArgumentError("the file stores samples of a window without their times ('diag.buf0')")
        return
    rows = None
    for j in range(4 + p):
        name = f"diag.buf{j}"
        if j >= 4 and bank.members[j - 4] is None:
            if name in data:
                raise ArgumentError(f"the file stores samples of member {j - 4}, which the bank does not have")
            continue
        if j == 2:
            a = _readings(data, name)
        else:
            width = None if j == 0 else nu if j == 1 else _width(lays[j - 3])
            a = (
                data.real(name, ndim=1, allow_empty=True)
                if j == 0
                else data.real(name, shape=(None, width), allow_empty=True)
            )
        if rows is None:
            rows = a.shape[0]
        if a.shape[0] != rows or rows >= mon.window:
            raise ArgumentError(
                f"the stored samples of the window not yet complete must be fewer than the window ({mon.window}), "
                "as many of each"
            )
        if j == 2 and a.shape[1] != p:
            raise ArgumentError(f"the stored window readings must have {p} columns, got {a.shape[1]}")
        mon._buf[j] = [a] if rows else []


def _readings(data: io.Stored, name: str) -> Array:
    a = data[name]
    if a.dtype.kind != "f" or a.ndim != 2 or np.isinf(a).any():
        raise ArgumentError(f"the array {name!r} must be a 2-D array of readings (finite or NaN)")
    return np.asarray(a, dtype=np.float64)


def _restore_decisions(d: Decider, dec: Any, p: int) -> None:
    if (
        not isinstance(dec, dict)
        or set(dec) != {"alarms", "active", "run", "quiet"}
        or not isinstance(dec["alarms"], list)
    ):
        raise ArgumentError("the array 'diag.decisions' must hold alarms, active, run and quiet")
    d.alarms = [_alarm(a, p) for a in dec["alarms"]]
    if dec["active"] is not None:
        k = integer("active alarm", dec["active"], minimum=0)
        if k >= len(d.alarms) or d.alarms[k].cleared is not None:
            raise ArgumentError("the stored active alarm must be one of the alarms, not cleared")
        d.active = d.alarms[k]
    if any(a.cleared is None and a is not d.active for a in d.alarms):
        raise ArgumentError("every stored alarm but the active one must be cleared")
    if not isinstance(dec["run"], list) or not all(isinstance(r, list) and len(r) == 2 for r in dec["run"]):
        raise ArgumentError("the stored run counts must be a list of [key, count] pairs")
    d.run = {_run_key(k, p): integer("run count", v, minimum=0) for k, v in dec["run"]}
    d.quiet = integer("quiet windows", dec["quiet"], minimum=0)
