"""Diagnosis beside a plant: :class:`Monitor` runs the members of an :class:`~.diagnosis.ObserverBank`
next to an :class:`~puio.OnlineEstimator` (``OnlineEstimator(..., diagnosis=bank)``), each on the same
samples in its own compiled sampled-data core (one compiled call per member and update, no Python
per sample), and raises and clears alarms window by window as the samples come, by the test and the
decisions :func:`puio.diagnose` applies to a whole record (:mod:`.diagnosis_logic`). While a sensor
fault is isolated, the estimator's estimates come from the member without that sensor.
"""

from __future__ import annotations

import copy
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy import stats

from .._util.validate import integer, real
from ..errors import ArgumentError
from ..simulation.measured import expand_dhat
from . import core as _c
from .diagnosis import ObserverBank, explain_by_actuator, innovations, window_means, window_statistics
from .diagnosis_logic import Alarm, Decider
from .diagnosis_model import input_gain
from .uncertainty import error_variances

__all__ = ["Monitor"]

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
        self.window = integer("window", window, minimum=2)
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
        self._decider: Any = None
        self._thresholds: Array = np.zeros(0)
        self._fit_limit = 0.0
        self._gain: Array = np.zeros((0, 2))
        self._buf: list[list[Array]] = []
        self._member_last: list[Any] = []

    def start(self, t0: float, u0: Array, y0: Array, rec0: Array, h: float, substeps: int | None) -> Monitor:
        """A started copy: every member at the main observer's start (its record ``rec0``)."""
        m = copy.copy(self)
        bank, p = self.bank, self.bank.main.n_outputs
        lay = _c.Layout.of(bank.main)
        xhat0, dhat0, _, _ = lay.split(rec0[None, :])
        m._cores = []
        m._layouts = []
        m._vars = []
        for i, obs in enumerate(bank.members):
            if obs is None:
                m._cores.append(None)
                m._layouts.append(None)
                m._vars.append(None)
                continue
            keep = [k for k in range(p) if k != i]
            m._cores.append(
                _c.compiled_core(obs, t0, u0, y0[keep], xhat0=xhat0[0], dhat0=dhat0[0], h=h, substeps=substeps)
            )
            m._layouts.append(_c.Layout.of(obs))
            m._vars.append(error_variances(obs))
        m._models = bank.models(self.window)
        m._decider = Decider(p, [o is not None for o in bank.members], self.false_alarm, self.confirm, self.clear)
        m._thresholds = np.array([np.nan if o is None else m._decider.threshold(o.n_outputs) for o in bank.observers])
        m._fit_limit = float(stats.chi2.ppf(1.0 - self.false_alarm, max(p - 1, 1)))
        m._gain = input_gain(bank.main, u0[:2], np.asarray(bank.main.region.centre[1], float))
        m._buf = [[] for _ in range(4 + p)]  # t, u, y, main records, member records
        m._member_last = [None] * p
        m._skip = float(t0) + self.startup
        return m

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
        for j, obs in enumerate(bank.observers):
            rec = main_rec if j == 0 else cat[3 + j]
            model = self._models[j]
            if obs is None or rec is None or model is None:
                means.append(None)
                continue
            L = lay if j == 0 else self._layouts[j - 1]
            xhat, dh, weights, _ = L.split(rec)
            dfull = model.equivalent_d(weights, xhat)
            ycols = yy if j == 0 else np.delete(yy, j - 1, axis=1)
            m = window_means(innovations(obs, xhat, ycols), starts, w)
            means.append(m)
            stat[:, j] = window_statistics(model, weights, m, starts, w, dfull)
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
        d0 = self._models[0].equivalent_d(wts0, x0)
        Vm, S0 = self._models[0].at(wts0[idx].mean(axis=1), d0[idx].mean(axis=1))
        for q in range(k):
            s, e = int(starts[q]), int(starts[q] + w - 1)
            main_alarm = bool(stat[q, 0] > self._thresholds[0])
            member = [
                None if bank.members[j] is None else bool(stat[q, 1 + j] > self._thresholds[1 + j]) for j in range(p)
            ]
            fit = None
            if main_alarm:
                fit = explain_by_actuator(S0[q], self._gain * uu[s, :2], Vm[q], means[0][q], self._fit_limit)
            size = [None if not np.isfinite(v) else float(v) for v in offsets[q]]
            self._decider.window(float(tt[s]), float(tt[e]), main_alarm, member, flat[q], fit, size)

    def reconfigured(self, given: Array) -> tuple[Array, Array, Array | None, Array | None, int] | None:
        """``(xhat, dhat, xhat_std, dhat_std, sensor)`` of the member without the isolated sensor at
        the last sample (None when no sensor fault is isolated)."""
        a = self._decider.active
        if a is None or a.kind != "sensor" or a.sensor is None or self._member_last[a.sensor] is None:
            return None
        i = a.sensor
        obs = self.bank.members[i]
        xhat, dhat, weights, _ = self._layouts[i].split(self._member_last[i][None, :])
        xs, ds = _c.stds(self._vars[i], weights)
        dh = expand_dhat(obs, dhat[0], given)
        dstd = None if ds is None else expand_dhat(obs, ds[0], np.zeros(given.size))
        return xhat[0], dh, None if xs is None else xs[0], dstd, i
