"""Diagnosis beside a plant: :class:`Monitor` runs the members of an :class:`~.diagnosis.ObserverBank`
next to an :class:`~puio.OnlineEstimator` (``OnlineEstimator(..., diagnosis=bank)``), each on the same
samples in its own compiled sampled-data core (one compiled call per member and update, no Python
per sample), and raises and clears alarms window by window as the samples come, by the test and the
decisions :func:`puio.diagnose` applies to a whole record (:mod:`.diagnosis_logic`). While a sensor
fault is isolated, the estimator's estimates come from the member without that sensor.

A saved estimator stores its monitor's state (:func:`monitor_arrays`): the settings, the start's time
and ``(L, V)``, each member's compiled state and last record, the samples of the window not yet
complete and the decisions (the alarms, the active one, the run counts, the quiet windows). What
follows from the bank and the settings (the innovation models, the thresholds, the actuator gains,
the end of the start-up) is derived again on loading (:func:`monitor_from_arrays`), after the stored
state is checked against the bank (shapes, sensors, kinds, times).
"""

from __future__ import annotations

import copy
import warnings
from dataclasses import asdict
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .. import io
from .._util.validate import as_array, integer, real
from ..column.isolability import MAX_WINDOW
from ..errors import ArgumentError, DimensionError
from ..simulation.measured import expand_dhat
from . import core as _c
from .diagnosis import ObserverBank
from .diagnosis_checks import (
    check_alarms,
    is_record_of,
    record_width,
    restore_decisions,
    same_as_main,
    stored_readings,
)
from .diagnosis_glr import HISTORY, explain, since
from .diagnosis_logic import Alarm, Decider
from .diagnosis_model import input_gain
from .diagnosis_windows import (
    MemberTest,
    fault_model,
    fill_member_tests,
    innovations,
    tracked_statistics,
    window_means,
)
from .uncertainty import error_variances

__all__ = ["Monitor", "monitor_arrays", "monitor_from_arrays"]

Array = NDArray[np.float64]


class Monitor:
    """The diagnosis settings of an online estimator, and its state once started.

    Parameters
    ----------
    bank : ObserverBank
        The bank whose main observer the estimator runs (``bank.main``).
    window, false_alarm, confirm, clear, startup
        As in :func:`puio.diagnose`.
    """

    def __init__(
        self,
        bank: ObserverBank,
        *,
        window: int = 10,
        false_alarm: float = 1e-3,
        confirm: int = 2,
        clear: int = 3,
        startup: float = 30.0,
    ) -> None:
        if not isinstance(bank, ObserverBank):
            raise ArgumentError(f"`diagnosis` must be a puio.ObserverBank or a Monitor, got {type(bank).__name__}")
        self.bank = bank
        self.window = integer("window", window, minimum=2, maximum=MAX_WINDOW)
        self.false_alarm = real("false_alarm", false_alarm)
        if not 0 < self.false_alarm < 1:
            raise ArgumentError(f"`false_alarm` must be a probability in (0, 1), got {false_alarm!r}")
        self.confirm, self.clear = integer("confirm", confirm, minimum=1), integer("clear", clear, minimum=1)
        self.startup = real("startup", startup)
        if self.startup < 0:
            raise ArgumentError(f"`startup` must be >= 0 (min), got {startup!r}")
        self._skip = 0.0
        self._cores: list[Any] = []
        self._layouts: list[Any] = []
        self._vars: list[Any] = []
        self._models: list[Any] = []
        self._tracks: list[Any] = []
        self._decider: Any = None
        self._thresholds: Array = np.zeros(0)
        self._history: list[Array] = []  # per tested window: its start, the main observer's mean and V
        self._gain: Array = np.zeros((0, 2))
        self._buf: list[list[Array]] = []
        self._member_last: list[Any] = []
        self.origin: tuple[float, Array] = (0.0, np.zeros(2))  # the start's time and (L, V), once started

    def start(self, t0: float, u0: Array, y0: Array, rec0: Array, h: float, substeps: int | None) -> Monitor:
        """A started copy: every member at the main observer's start (its record ``rec0``)."""
        m = self.derived(t0, u0)
        bank, p = self.bank, self.bank.main.n_outputs
        xhat0, dhat0, _, _ = _c.Layout.of(bank.main).split(rec0[None, :])
        for i, obs in enumerate(bank.members):
            keep = [k for k in range(p) if k != i]
            m._cores.append(
                None
                if obs is None
                else _c.compiled_core(obs, t0, u0, y0[keep], xhat0=xhat0[0], dhat0=dhat0[0], h=h, substeps=substeps)
            )
        return m

    def derived(self, t0: float, u0: Array) -> Monitor:
        """A copy with what the bank and the settings give for a start at ``t0`` with the inputs
        ``u0`` (the decisions' state empty, no member cores yet: :meth:`start` adds them, and so
        does loading a saved estimator)."""
        m = copy.copy(self)
        bank, p = self.bank, self.bank.main.n_outputs
        m._cores = []
        m._layouts = [None if o is None else _c.Layout.of(o) for o in bank.members]
        m._vars = [None if o is None else error_variances(o) for o in bank.members]
        m._models = bank.models(self.window)
        m._tracks = bank.tracks(self.window)
        m._decider = Decider(p, [o is not None for o in bank.members], self.false_alarm, self.confirm, self.clear)
        m._thresholds = np.array([np.nan if o is None else m._decider.threshold(o.n_outputs) for o in bank.observers])
        m.origin = (float(t0), np.array(u0[:2], dtype=float))
        m._gain = input_gain(bank.main, m.origin[1], np.asarray(bank.main.region.centre[1], float))
        m._history = []
        m._buf = [[] for _ in range(4 + p)]  # t, u, y, main records, member records
        m._member_last = [None] * p
        m._skip = float(t0) + self.startup
        return m

    def refresh(self, h: float, substeps: int | None) -> None:
        """Every member's compiled core afresh at its state (its solvers' warm starts reset, as
        after loading: saving does this)."""
        banked = zip(self.bank.members, self._cores, strict=True)
        self._cores = [None if c is None else _c.fresh_core(o, c.state(), h, substeps) for o, c in banked]

    def snapshot(self) -> tuple:
        """What an update changes (the members' cores' states, the buffers, the members' last
        records, the tested windows' history, the decisions, the tracked covariances), for
        :meth:`restore`: an update that fails leaves the monitor where it was."""
        cores = [None if c is None else c.state() for c in self._cores]
        tracks = [None if tr is None else (tr.P, tr.t) for tr in self._tracks]
        buf = [list(b) for b in self._buf]
        return cores, buf, list(self._member_last), list(self._history), self._decider.snapshot(), tracks

    def restore(self, snap: tuple) -> None:
        """Back to a :meth:`snapshot`."""
        cores, buf, last, history, decider, tracks = snap
        for core, state in zip(self._cores, cores, strict=True):
            if core is not None:
                core.restore(*state)
        for tr, kept in zip(self._tracks, tracks, strict=True):
            if tr is not None:
                tr.P, tr.t = kept
        self._buf, self._member_last, self._history = buf, last, history
        self._decider.restore(decider)

    @property
    def alarms(self) -> list[Alarm]:
        """Every alarm raised so far (cleared ones included)."""
        return list(self._decider.alarms)

    @property
    def active(self) -> Alarm | None:
        """The alarm now raised (None: none)."""
        return self._decider.active

    def feed(self, t: Array, u: Array, y: Array, real_: NDArray[np.bool_], rec: Array) -> None:
        """The samples of one update (gaps bridged as the main core ran them; ``real_`` marks the
        given ones) and the main core's records of them: the members run on the same samples,
        and every completed window is tested."""
        p = self.bank.main.n_outputs
        member_recs: list[Array | None] = []
        for i, core in enumerate(self._cores):
            if core is None:
                member_recs.append(None)
                continue
            keep = [k for k in range(p) if k != i]
            r = core.run(t, u, np.ascontiguousarray(y[:, keep]))[real_]
            member_recs.append(r)
            self._member_last[i] = r[-1]
        keep_t = t[real_] >= self._skip - 1e-9  # the start transient is not tested
        if not keep_t.any():
            return
        if not keep_t.all():
            first = int(np.argmax(keep_t))
            # the first tested window starts at a whole number of windows after the first sample
            rec, member_recs = rec[first:], [None if r is None else r[first:] for r in member_recs]
            t, u, y, real_ = t[real_][first:], u[real_][first:], y[real_][first:], np.ones(keep_t.size - first, bool)
        parts = [t[real_], u[real_], y[real_], rec, *member_recs]
        for buf, part in zip(self._buf, parts, strict=True):
            if part is not None:
                buf.append(part)
        n = sum(a.shape[0] for a in self._buf[0])
        w = self.window
        if n < w:
            return
        cat = [np.concatenate(b) if b else None for b in self._buf]
        k = n // w
        self._test(cat, k)
        for j, a in enumerate(cat):  # keep the samples of the window not yet complete
            self._buf[j] = [] if a is None else [a[k * w :]]

    def _test(self, cat: list[Any], k: int) -> None:
        bank, w, p = self.bank, self.window, self.bank.main.n_outputs
        tt, uu, yy, main_rec = cat[0], cat[1], cat[2], cat[3]
        starts = np.arange(k) * w
        lay = _c.Layout.of(bank.main)
        stat = np.full((k, 1 + p), np.nan)
        means: list[Any] = []
        Vm: Array = np.empty((0, p, p))
        later: list[MemberTest | None] = [None] * p
        for j, obs in enumerate(bank.observers):
            rec = main_rec if j == 0 else cat[3 + j]
            model = self._models[j]
            if obs is None or rec is None or model is None:
                means.append(None)
                continue
            L = lay if j == 0 else self._layouts[j - 1]
            xhat, dh, weights, _ = L.split(rec)
            ycols = yy if j == 0 else np.delete(yy, j - 1, axis=1)
            inn = innovations(obs, xhat, ycols)
            m = window_means(inn, starts, w)
            means.append(m)
            dfull = expand_dhat(obs, dh, uu[:, obs.n_inputs :])
            args = (self._tracks[j], model, tt, xhat, uu, dfull, weights, m, starts, w, np.isfinite(inn))
            if j > 0:  # a member is tested where the decisions read it (diagnose's members="on alarm")
                later[j - 1] = MemberTest(*args)
                continue
            stat[:, 0], Vm = tracked_statistics(*args)  # Vm: the fit of the faults' responses weighs by it
        offsets = np.full((k, p), np.nan)
        for i in range(p):
            rec = cat[4 + i]
            if rec is not None:
                xhat = self._layouts[i].split(rec)[0]
                offsets[:, i] = window_means(innovations(bank.main, xhat, yy)[:, [i]], starts, w)[:, 0]
        idx = starts[:, None] + np.arange(w)[None, :]
        yw = yy[idx]
        with np.errstate(invalid="ignore"):
            flat = (np.nanmax(yw, axis=1) == np.nanmin(yw, axis=1)) & (np.isfinite(yw).sum(axis=1) >= max(2, w // 2))
        x0, _, wts0, _ = lay.split(main_rec)
        for q in range(k):
            s, e = int(starts[q]), int(starts[q] + w - 1)
            main_alarm = bool(stat[q, 0] > self._thresholds[0])
            which = self._decider.members_read(main_alarm, flat[q])
            fill_member_tests(later, stat[q], q, which)
            member = [
                None if bank.members[j] is None else bool(stat[q, 1 + j] > self._thresholds[1 + j]) for j in range(p)
            ]
            self._history = [*self._history, np.r_[tt[s], means[0][q], Vm[q].ravel()]][-HISTORY:]
            fit = None
            if self._decider.reads_fit(main_alarm, flat[q]):
                hist = np.array(self._history)
                a = self._decider.active
                back = since(hist[:, 0], hist.shape[0] - 1, None if a is None else a.start)
                sig, S0 = fault_model(self._models[0], wts0[idx[q]], x0[idx[q]])
                ms, Vs = hist[back:, 1 : 1 + p], hist[back:, 1 + p :].reshape(-1, p, p)
                fit = explain(sig, uu[s, :2], ms, Vs, w, self.false_alarm, S0 @ self._gain)
            size = [None if not np.isfinite(v) else float(v) for v in offsets[q]]
            self._decider.window(float(tt[s]), float(tt[e]), main_alarm, member, flat[q], fit, size)

    def reconfigured(self, given: Array) -> tuple[Array, Array, Array | None, Array | None, int] | None:
        """``(xhat, dhat, xhat_std, dhat_std, sensor)`` of the member without the isolated sensor at
        the last sample (None when no sensor fault is isolated)."""
        a = self._decider.isolated
        if a is None or a.sensor is None or self._member_last[a.sensor] is None:
            return None
        i = a.sensor
        obs = self.bank.members[i]
        xhat, dhat, weights, _ = self._layouts[i].split(self._member_last[i][None, :])
        xs, ds = _c.stds(self._vars[i], weights)
        dh = expand_dhat(obs, dhat[0], given)
        dstd = None if ds is None else expand_dhat(obs, ds[0], np.zeros(given.size))
        return xhat[0], dh, None if xs is None else xs[0], dstd, i


# --- the state of a started monitor, in a saved estimator ----------------------------------------------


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
    if mon._history:
        out["diag.history"] = np.array(mon._history)
    for j, track in enumerate(mon._tracks):
        if track is not None and track.P is not None:
            out[f"diag.P{j}"] = track.P
            out[f"diag.Pt{j}"] = np.array([track.t])
    return out


def monitor_from_arrays(data: io.Stored, bank: ObserverBank, h: float, substeps: int | None, main: tuple) -> Monitor:
    """The started monitor of :func:`monitor_arrays`, on ``bank``, its members' cores stepped as the
    estimator's (``h``, ``substeps``), beside the estimator's main core at its stored ``main`` state
    (``(t, s, u, y, y_last, masked, scale, steps)``). What a member or a window copies from the main
    core or from another array (its inputs, its readings but one, the last samples) must equal it."""
    t, nu = float(main[0]), len(main[2])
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
    restore_decisions(decider, data.json("diag.decisions"), p)
    check_alarms(decider, members, t)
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
        same_as_main(i, state, main, p)
        try:
            mon._cores.append(_c.fresh_core(obs, state, h, substeps))
        except (ArgumentError, DimensionError) as exc:
            raise ArgumentError(f"the stored state of member {i} ('diag.core{i}.*') does not fit it: {exc}") from None
        fed = t > float(origin[0])
        if (f"diag.last{i}" in data) != fed:
            raise ArgumentError(
                f"the file must store member {i}'s last record ('diag.last{i}') exactly when samples came after "
                "the start"
            )
        if fed:
            last = data.real(f"diag.last{i}", shape=(record_width(mon._layouts[i]),))
            if not is_record_of(last, np.asarray(state[1], dtype=float), mon._layouts[i].n):
                raise ArgumentError(f"the stored last record of member {i} is not its stored state: altered or damaged")
            mon._member_last[i] = last
    _restore_buffers(mon, data, nu)
    _check_buffers(mon, main)
    if "diag.history" in data:
        hist = data.real("diag.history", ndim=2, finite=False)
        if hist.ndim != 2 or hist.shape[1] != 1 + p + p * p or not 0 < hist.shape[0] <= HISTORY:
            raise ArgumentError(
                f"the array 'diag.history' must hold at most {HISTORY} rows of a window's start, mean ({p}) and "
                f"covariance ({p}x{p}), got shape {hist.shape}"
            )
        if np.any(np.diff(hist[:, 0]) <= 0) or hist[-1, 0] > t:
            raise ArgumentError("the windows of 'diag.history' must be in order, before the estimator's last sample")
        mon._history = list(hist)
    tracked = {f"diag.P{j}": tr for j, tr in enumerate(mon._tracks) if tr is not None}
    known = set(tracked) | {f"diag.Pt{k[6:]}" for k in tracked}
    for key in (k for k in data if k.startswith("diag.P") and k not in known):
        raise ArgumentError(f"the file stores a covariance '{key}' for an observer the bank does not have")
    for key, track in tracked.items():
        key_t = f"diag.Pt{key[6:]}"
        if (key in data) != (key_t in data):
            raise ArgumentError(f"the file must store '{key}' and its time '{key_t}' together")
        if key not in data:
            if mon._history and key == "diag.P0":  # the main observer is tested on every window: an old file
                warnings.warn(
                    f"the file stores tested windows but no tracked covariance '{key}' (saved by an earlier "
                    "puio): that observer's test starts again from the stationary covariance",
                    UserWarning,
                    stacklevel=4,
                )
            continue
        if not mon._history:  # a covariance is tracked from the first tested window on
            raise ArgumentError(f"the file stores a covariance '{key}' but no tested window ('diag.history')")
        t_p = float(data.real(key_t, shape=(1,))[0])
        # after the start transient (a member's is that of the last window it was tested in, only
        # where the decisions read it; a window whose linearisation the gain does not stabilise leaves
        # it where it was): not before the first window could end, nor after the last sample's period
        if not mon._skip < t_p <= t + track.h + 1e-9:
            raise ArgumentError(
                f"the time '{key_t}' of a tracked covariance must be after the start transient and follow "
                f"the estimator's last sample by at most a period, got {t_p!r}"
            )
        track.t = t_p
        P = data.real(key, ndim=2)
        na = track.Q.shape[0]
        psd = (  # saved exactly symmetric
            P.shape == (na, na) and np.array_equal(P, P.T) and np.linalg.eigvalsh(P).min() >= -1e-9 * np.abs(P).max()
        )
        if not psd:
            raise ArgumentError(f"the array '{key}' must be a symmetric positive semidefinite {na}x{na} covariance")
        track.P = P
    return mon


def _check_buffers(mon: Monitor, main: tuple) -> None:
    """The window's stored samples: times increasing up to the last sample's, whose inputs,
    readings and records are the main core's and the members' stored ones."""
    if not mon._buf[0]:
        return
    tt = mon._buf[0][0]
    if not (np.all(np.diff(tt) > 0) and tt[-1] == main[0] and tt[0] >= mon.origin[0]):
        raise ArgumentError("the stored window times must increase to the estimator's last sample: altered or damaged")
    u_last, y_last = mon._buf[1][0][-1], mon._buf[2][0][-1]
    s_main = np.asarray(main[1], dtype=float)
    ok = np.array_equal(u_last, np.asarray(main[2], dtype=float)) and np.array_equal(
        y_last, np.asarray(main[3], dtype=float), equal_nan=True
    )
    ok = ok and is_record_of(mon._buf[3][0][-1], s_main, _c.Layout.of(mon.bank.main).n)
    for i, last in enumerate(mon._member_last):
        if last is not None and mon._buf[4 + i]:
            ok = ok and np.array_equal(mon._buf[4 + i][0][-1], last)
    if not ok:
        raise ArgumentError("the stored window's last sample is not the estimator's last sample: altered or damaged")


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
            a = stored_readings(data, name)
        else:
            width = None if j == 0 else nu if j == 1 else record_width(lays[j - 3])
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
