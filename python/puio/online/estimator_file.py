"""The file format of :class:`~.estimator.OnlineEstimator`: its observer (as the observer files
store it), the compiled core's state, the settings, the standard deviations' variances and the last
estimate; with diagnosis, the bank's members and the monitor's state (:mod:`.diagnosis_file`).
Loading builds the core again from the state (warm starts reset, as ``save`` resets them) and
checks every array against what the observer needs."""

from __future__ import annotations

import numpy as np

from .. import io
from .._util.validate import as_array, positive
from ..errors import ArgumentError
from . import core as _c
from .diagnosis_file import bank_arrays, bank_from_arrays, monitor_arrays, monitor_from_arrays
from .estimator import Estimate, OnlineEstimator, _diagnosed
from .plausibility import StepWatch
from .uncertainty import ErrorVariances

__all__: list[str] = []


def _to_arrays(est: OnlineEstimator) -> dict[str, np.ndarray]:
    obs = est._observer
    kind, arrays = io.arrays_of(obs)
    t, s, u, y, y_last, masked, scale, steps = est._state()
    out: dict[str, np.ndarray] = {f"observer.{k}": v for k, v in arrays.items()}
    var = est._var
    last = est._last
    out.update(
        observer_kind=np.array(kind),
        state=np.r_[t, scale, steps],
        s=np.asarray(s),
        u=np.asarray(u),
        y=np.asarray(y),
        y_last=np.asarray(y_last),
        masked=np.asarray(masked),
        settings=io.encode_json(
            dict(
                check_step=est._check_step,
                substeps=est._fixed_substeps,
                has_var=var is not None,
                max_gap=est._max_gap,
                recent=est._watch.recent,
            )
        ),
        last_t=np.array(last.t),
        last_xhat=last.xhat,
        last_dhat=last.dhat,
        last_flags=np.array(last.flags),
    )
    if var is not None and last.xhat_std is not None and last.dhat_std is not None:
        out.update(last_xhat_std=last.xhat_std, last_dhat_std=last.dhat_std)
    if var is not None:
        out.update(var_x=var.x, var_d=var.d, var_noise=var.noise, var_h=np.array(var.sample_time), var_q=var.process)
    mon = est._monitor
    if mon is not None:
        out.update({f"bank.{k}": v for k, v in bank_arrays(mon.bank, main=False).items()})
        out.update(monitor_arrays(mon))
    return out


def _from_arrays(data: io.Stored) -> OnlineEstimator:
    kind = data.text("observer_kind")
    if kind not in ("PIObserver", "NonlinearObserver"):
        raise ArgumentError(f"the stored observer kind {kind!r:.40} is not an observer")
    inner = io.Stored({k[len("observer.") :]: v for k, v in data.items() if k.startswith("observer.")})
    obs = io.from_arrays(kind, inner)
    settings = data.json("settings")
    if not isinstance(settings, dict):
        raise ArgumentError("the array 'settings' must hold a JSON object")
    var = None
    if settings.get("has_var"):
        var = ErrorVariances(
            x=data.real("var_x", ndim=2),
            d=data.real("var_d", ndim=2),
            noise=data.real("var_noise", ndim=1),
            sample_time=data.number("var_h"),
            process=data.real("var_q", ndim=1, allow_empty=True),
        )
    est = OnlineEstimator.__new__(OnlineEstimator)
    est._monitor = None
    sub = settings.get("substeps")
    est._setup(obs, bool(settings.get("check_step", True)), None if sub is None else int(sub), var)
    gap = settings.get("max_gap")
    est._max_gap = _c.max_gap_arg(gap)
    recent = settings.get("recent", [])
    if not isinstance(recent, list) or len(recent) > StepWatch.WINDOW:
        raise ArgumentError(f"the stored 'recent' intervals must be a list of at most {StepWatch.WINDOW} numbers")
    est._watch.add(np.array([positive("recent", v) for v in recent], dtype=float))
    st = data.real("state", shape=(3,))
    state = (
        float(st[0]),
        data.real("s", ndim=1).tolist(),
        data.real("u", ndim=1).tolist(),
        data.real("y", ndim=1).tolist(),
        as_array("y_last", data["y_last"], ndim=1, finite=False, allow_empty=True).tolist(),
        data.real("masked", ndim=1, allow_empty=True).tolist(),
        float(st[1]),
        int(st[2]),
    )
    est._fresh_core(state)
    has_std = var is not None and "last_xhat_std" in data
    est._last = Estimate(
        t=data.number("last_t"),
        xhat=data.real("last_xhat", ndim=1),
        dhat=data.real("last_dhat", ndim=1, allow_empty=True),
        xhat_std=data.real("last_xhat_std", ndim=1) if has_std else None,
        dhat_std=data.real("last_dhat_std", ndim=1, allow_empty=True) if has_std else None,
        flags=int(data.number("last_flags")),
    )
    if "bank.bank" in data:
        if kind != "NonlinearObserver":
            raise ArgumentError("the file stores a diagnosis bank for an observer that is not a NonlinearObserver")
        bank = bank_from_arrays(
            io.Stored({k[len("bank.") :]: v for k, v in data.items() if k.startswith("bank.")}), obs
        )
        mon = monitor_from_arrays(data, bank, est._h, est._fixed_substeps, state[0], len(state[2]))
        est._monitor = mon
        est._last = _diagnosed(mon, est._last, np.asarray(state[2])[obs.n_inputs :])
    elif any(k.startswith("diag.") for k in data):
        raise ArgumentError("the file stores a diagnosis state without its bank ('bank.bank')")
    return est


io.register("OnlineEstimator", OnlineEstimator, _to_arrays, _from_arrays)
