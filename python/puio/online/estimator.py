"""The online estimator: :class:`OnlineEstimator` runs a designed observer beside a plant, one
sample (or a block of samples) at a time, on the compiled sampled-data core that
:func:`puio.estimate` runs on a whole record (``puio.online.core``): one sample at a time gives the
numbers of the batch run. Its state is saved and restored with ``save`` / :func:`puio.load`.
"""

from __future__ import annotations

import copy
import threading
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .. import io
from .._util.validate import as_array, positive
from ..errors import ArgumentError, DimensionError, PuioError
from ..observers.nonlinear import NonlinearObserver
from ..observers.pi import PIObserver
from ..simulation.measured import expand_dhat, with_recorded_inputs
from . import core as _c
from .diagnosis import ObserverBank
from .diagnosis_file import bank_arrays, bank_from_arrays
from .diagnosis_online import Monitor, monitor_arrays, monitor_from_arrays
from .estimator_input import check_range, flag_bits, row, sensor_range
from .flags import Flag
from .plausibility import StepWatch
from .uncertainty import ErrorVariances, error_variances

__all__ = ["OnlineEstimator", "Estimate", "BusyError"]

Array = NDArray[np.float64]


class BusyError(PuioError, RuntimeError):
    """Another thread is updating the same :class:`OnlineEstimator` (use one per thread)."""


@dataclass(frozen=True)
class Estimate:
    """The estimate at one sample time.

    Attributes
    ----------
    t : float
        The sample time (min).
    xhat, dhat : ndarray
        The state and unknown-input estimates.
    xhat_std, dhat_std : ndarray or None
        Their standard deviations (:mod:`puio.online.uncertainty`); None when no measurement noise
        is stated.
    flags : int
        :class:`~puio.online.flags.Flag` bits of the sample (for a block, of any of its samples).
    alarms : tuple of Alarm
        With diagnosis: the fault raised at this sample, if any (see ``OnlineEstimator.alarms``).
    used : tuple of int or None
        With diagnosis: the sensors the estimate used (all but an isolated faulty one).
    """

    t: float
    xhat: Array
    dhat: Array
    xhat_std: Array | None
    dhat_std: Array | None
    flags: int
    alarms: tuple[Any, ...] = ()
    used: tuple[int, ...] | None = None

    @property
    def flag(self) -> Flag:
        """``flags`` as a :class:`~puio.online.flags.Flag`."""
        return Flag(self.flags)


class OnlineEstimator(io.Saveable):
    """A designed observer running beside a plant, from its first sample on.

    ``update(t, u, y)`` integrates the observer from the last sample to each new one (the last
    sample held over the interval, any spacing, RK4 substeps as :func:`puio.estimate` takes them)
    and returns the :class:`Estimate` there. A NaN in a sensor skips its correction where the
    observer allows it and holds its last value otherwise (``missing="skip"`` of
    :func:`puio.estimate`). The compiled update releases the GIL; one estimator per thread is safe,
    and a second thread calling ``update`` on an estimator that is updating gets :class:`BusyError`.

    Parameters
    ----------
    observer : PIObserver or NonlinearObserver
        A designed observer.
    t0 : float
        Time of the first sample (min).
    u0 : array_like, shape (k,)
        The known inputs at ``t0``.
    y0 : array_like, shape (p,)
        The measurements at ``t0`` (finite, unless the start is given).
    d0 : array_like, shape (m,), optional
        The measured inputs at ``t0`` (an observer designed with ``unknown_inputs=("zF",)`` is
        given the feed flow); required for such an observer, refused for any other. ``dhat`` and
        ``dhat_std`` of the estimates are then in the full ``(F, zF)`` layout, the measured ones
        as given (standard deviation 0).
    xhat0, dhat0 : array_like, optional
        The start; default the observer's ``start(u0, y0)``, as :func:`puio.estimate` starts.
    noise, sample_time, process : optional
        What the standard deviations assume (default: what the design stated; see
        :mod:`puio.online.uncertainty`).
    check_step : bool
        As in :func:`puio.estimate`.
    substeps : int, optional
        RK4 steps per interval (default: as few as make RK4 stable on the observer).
    max_gap : float, optional
        As in :func:`puio.estimate`: a longer interval is predicted through after one sampling
        period and flagged ``GAP`` (default 3 times the design's ``sample_time``, or the recent
        median spacing).
    diagnosis : ObserverBank or Monitor, optional
        Diagnose sensor and actuator faults as the samples come (:mod:`puio.online.diagnosis_online`):
        the bank's members run beside the observer (which must be ``bank.main``), alarms are raised
        and cleared window by window (``alarms``), and while a sensor fault is isolated the
        estimates come from the member without that sensor. ``save`` stores the bank and its state.

    Examples
    --------
    >>> import numpy as np, puio
    >>> obs = puio.design_observer(puio.examples.paper(), decay=0.3, radius=30.0)
    >>> est = puio.OnlineEstimator(obs, 0.0, [0.0, 0.0], [0.0, 0.0])
    >>> e = est.update(0.01, [0.0, 0.0], [0.0, 0.0])
    >>> e.t, bool(np.abs(e.xhat).max() < 1e-12)
    (0.01, True)
    """

    def __init__(
        self,
        observer: PIObserver | NonlinearObserver,
        t0: float,
        u0: ArrayLike,
        y0: ArrayLike,
        *,
        d0: ArrayLike | None = None,
        xhat0: ArrayLike | None = None,
        dhat0: ArrayLike | None = None,
        noise: ArrayLike | None = None,
        sample_time: float | None = None,
        process: ArrayLike | None = None,
        check_step: bool = True,
        substeps: int | None = None,
        max_gap: float | None = None,
        diagnosis: ObserverBank | Monitor | None = None,
    ) -> None:
        if not isinstance(observer, (PIObserver, NonlinearObserver)):
            raise ArgumentError(
                f"`observer` must be a puio.PIObserver or NonlinearObserver, got {type(observer).__name__}"
            )
        ts = as_array("t0", t0, ndim=0)
        ua = with_recorded_inputs(observer, row("u0", u0, observer.n_inputs, 1, True), d0, "d0")
        ya = row("y0", y0, observer.n_outputs, 1, False)
        _c.check_feasible_inputs(observer, ua, np.array([float(ts)]), "u0")
        self._setup(observer, check_step, substeps, error_variances(observer, noise, sample_time, process))
        self._max_gap = _c.max_gap_arg(max_gap)
        check_range(observer, ya, self._range)
        self._core = _c.compiled_core(
            observer, float(ts), ua[0], ya[0], xhat0=xhat0, dhat0=dhat0, h=self._h, substeps=self._fixed_substeps
        )
        self._last = self._estimate(np.array([float(ts)]), ua, ya, self._core.record()[None, :])
        self._monitor = None
        if diagnosis is not None:
            mon = diagnosis if isinstance(diagnosis, Monitor) else Monitor(diagnosis)
            if mon.bank.main is not observer:
                raise ArgumentError("`diagnosis`: the bank's main observer must be the estimator's `observer`")
            rec0 = self._core.record()
            self._monitor = mon.start(float(ts), ua[0], ya[0], rec0, self._h, self._fixed_substeps)

    def _setup(self, observer: Any, check_step: bool, substeps: int | None, var: ErrorVariances | None) -> None:
        self._observer = observer
        self._check_step = bool(check_step)
        self._fixed_substeps = substeps
        self._h = _c.step_bound(observer, check_step)
        self._layout = _c.Layout.of(observer)
        self._var = var
        self._lock = threading.Lock()
        self._range = sensor_range(observer)
        self._watch = StepWatch(observer, check_step)

    @property
    def observer(self) -> PIObserver | NonlinearObserver:
        return self._observer

    @property
    def t(self) -> float:
        """Time of the last sample (min)."""
        return float(self._core.time)

    @property
    def diagnosis(self) -> Monitor | None:
        """The diagnosis (its bank, settings and state), or None."""
        return self._monitor

    @property
    def alarms(self) -> list[Any]:
        """With diagnosis: every alarm raised so far, cleared ones included (else empty)."""
        return [] if self._monitor is None else self._monitor.alarms

    @property
    def estimate(self) -> Estimate:
        """The estimate at the last sample."""
        return self._last

    def _estimate(self, t: Array, u: Array, y: Array, rec: Array, extra: int = 0) -> Estimate:
        xhat, dhat, weights, _ = self._layout.split(rec)
        flags = self._layout.flags(u, y, xhat, dhat)
        xs, ds = _c.stds(self._var, weights[-1:])
        given = u[-1, self._observer.n_inputs :]
        return Estimate(
            t=float(t[-1]),
            xhat=xhat[-1].copy(),
            dhat=expand_dhat(self._observer, dhat[-1].copy(), given),
            xhat_std=None if xs is None else xs[0],
            dhat_std=None if ds is None else expand_dhat(self._observer, ds[0], np.zeros(given.size)),
            flags=int(np.bitwise_or.reduce(flags)) | extra,
        )

    def update(
        self,
        t: float | ArrayLike,
        u: ArrayLike,
        y: ArrayLike,
        *,
        d: ArrayLike | None = None,
        flags: ArrayLike | None = None,
    ) -> Estimate:
        """Takes one sample (``t`` a number, ``u`` of shape (k,), ``y`` of shape (p,)) or a block
        (``t`` of shape (T,), ``u`` of shape (T, k) or (k,), ``y`` of shape (T, p)) and returns the
        estimate at the last one.

        Parameters
        ----------
        t : float or array_like
            Sample times (min), after the last sample and increasing.
        u : array_like
            Known inputs (finite).
        y : array_like
            Measurements (NaN: that sensor is missing at that sample).
        d : array_like, optional
            The measured inputs, shape (m,) or (T, m), for an observer that is given them (see
            ``d0``).
        flags : int or array_like of int, optional
            :class:`~puio.online.flags.Flag` bits the caller's preprocessing set on the samples
            (``U_HELD``, ``GAP``, ``DUPLICATE``), added to the estimate's.

        Returns
        -------
        Estimate
            At the last sample; its ``flags`` are those of any sample of the block.

        Raises
        ------
        ArgumentError
            Times not after the last sample or not increasing, bad shapes, non-finite inputs, caller
            flags that are not :class:`Flag` bits, a time axis whose recent median step is implausible
            for the observer (seconds given as minutes).
        ModelError
            Inputs that are not a feasible operating point of the column (``0 < L < V < L + F``).
        SimulationError
            The compiled run stopped at a sample (the observer diverged); the estimator stays at the
            sample before the call (its solvers' warm starts aside), so it can go on from there. So
            does any other error raised while the samples were taken in (the diagnosis' too).
        BusyError
            Another thread is updating this estimator.
        """
        ta = as_array("t", t)
        ts = ta.reshape(1) if ta.ndim == 0 else ta
        if ts.ndim != 1 or ts.size == 0:
            raise DimensionError(f"`t` must be a time or a 1-D array of times, got shape {ta.shape}")
        ua = with_recorded_inputs(self._observer, row("u", u, self._observer.n_inputs, ts.size, True), d, "d")
        ya = row("y", y, self._observer.n_outputs, ts.size, False)
        check_range(self._observer, ya, self._range)
        _c.check_feasible_inputs(self._observer, ua, ts)
        extra = flag_bits(flags, ts.size)
        if not self._lock.acquire(blocking=False):
            raise BusyError("another thread is updating this OnlineEstimator; use one estimator per thread")
        try:
            last = self._core.time
            steps = np.array([ts[0] - last]) if ts.size == 1 else np.diff(ts, prepend=last)
            if not (steps > 0).all():
                i = int(np.argmax(~(steps > 0)))
                before = self._core.time if i == 0 else ts[i - 1]
                raise ArgumentError(
                    f"`t` must be increasing and after the last sample: t[{i}] = {float(ts[i])!r} follows "
                    f"{float(before)!r}"
                )
            if self._check_step:
                _c.check_substeps(steps, self._fixed_substeps, self._h)
            recent = list(self._watch.recent)
            self._watch.add(steps)
            step = _c.gap_step(self._observer, np.asarray(self._watch.recent))
            tb, ub, yb, real = _c.bridge_gaps(float(last), ts, ua, ya, step, self._max_gap)
            before = self._core.state()
            kept = None if self._monitor is None else self._monitor.snapshot()
            try:
                rec = self._core.run(tb, ub, yb)[real]
                if not real.all():
                    extra |= int(Flag.GAP)
                last = self._estimate(ts, ua, ya, rec, extra)
                if self._monitor is not None:
                    self._monitor.feed(tb, ub, yb, real, rec)
                    last = _diagnosed(self._monitor, last, ua[-1, self._observer.n_inputs :])
            except Exception:
                # a failed update leaves the estimator (and its diagnosis) at its last sample
                self._core.restore(*before)
                self._watch.restore(recent)
                if kept is not None:
                    self._monitor.restore(kept)  # type: ignore[union-attr]
                raise
            self._last = last
            return self._last
        finally:
            self._lock.release()

    # --- saving ----------------------------------------------------------------------------------
    def _state(self) -> tuple:
        return self._core.state()

    def _fresh_core(self, state: tuple) -> None:
        """A fresh compiled core at ``state`` (its solvers' warm starts reset, as after loading)."""
        self._core = _c.fresh_core(self._observer, state, self._h, self._fixed_substeps)

    def save(self, path: Any, *, key: bytes | str | None = None) -> None:
        """Saves the estimator (its observer, state and settings; with diagnosis, the bank, every
        member's state and the alarms) to ``path`` (``.npz``, atomic);
        :func:`puio.load` gives it back, and both continue with the same numbers bit for bit (the
        warm starts of the compiled solvers are reset here and on loading).

        Parameters
        ----------
        path : str or Path
            File to write (must end in ``.npz``; written to a temporary file first, then renamed).
        key : bytes or str, optional
            Sign the file with HMAC-SHA256 under this key (not stored), as :func:`puio.save` does.
        """
        with self._lock:
            self._fresh_core(self._state())
            if self._monitor is not None:
                self._monitor.refresh(self._h, self._fixed_substeps)
        io.save(self, path, key=key)


def _diagnosed(mon: Monitor, est: Estimate, given: Array) -> Estimate:
    """``est`` with the monitor's alarm, reconfigured while a sensor fault is isolated."""
    p = mon.bank.main.n_outputs
    active = () if mon.active is None else (copy.copy(mon.active),)
    out = mon.reconfigured(given)
    if out is None:
        return replace(est, alarms=active, used=tuple(range(p)))
    xhat, dhat, xs, ds, i = out
    used = tuple(k for k in range(p) if k != i)
    return replace(est, xhat=xhat, dhat=dhat, xhat_std=xs, dhat_std=ds, alarms=active, used=used)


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
        mon = monitor_from_arrays(data, bank, est._h, est._fixed_substeps, state)
        est._monitor = mon
        est._last = _diagnosed(mon, est._last, np.asarray(state[2])[obs.n_inputs :])
    elif any(k.startswith("diag.") for k in data):
        raise ArgumentError("the file stores a diagnosis state without its bank ('bank.bank')")
    return est


io.register("OnlineEstimator", OnlineEstimator, _to_arrays, _from_arrays)
