"""Diagnosis of sensor and actuator faults from an observer's innovations (the docs page "When a
sensor lies"): :class:`ObserverBank` (the main observer with every sensor, and one member without
each sensor: the generalised observer scheme), :func:`diagnose` on a recorded run, and its
:class:`Diagnosis` (the alarms, the isolated sensor, and the estimates reconfigured after isolation,
with the sensors each sample used).

Each observer of the bank runs over the whole record in the compiled sampled-data core of
:func:`puio.estimate` (no Python per sample), the members only once the decisions need them and side
by side in threads (:mod:`.diagnosis_members`); the innovations ``y - h(xhat)`` and the windowed test
are a few numpy operations per window (:mod:`.diagnosis_windows`, :mod:`.diagnosis_logic`,
:mod:`.diagnosis_model`).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._util.validate import as_array, integer, real
from ..column.isolability import MAX_WINDOW
from ..errors import ArgumentError, DesignError, DimensionError, PlausibilityWarning
from ..observers import nonlinear_file
from ..observers.design import design_observer
from ..observers.formulation import DISTURBANCES
from ..observers.nonlinear import NonlinearObserver
from ..simulation.measured import input_noise_std
from .diagnosis_covariance import CHUNK, CovarianceTrack
from .diagnosis_glr import explain, since
from .diagnosis_logic import Alarm, Decider
from .diagnosis_members import default_workers, member_runs
from .diagnosis_model import InnovationModel, innovation_model, input_gain
from .diagnosis_windows import (
    MemberTest,
    fault_model,
    fill_member_tests,
    grid_fallback,
    innovations,
    tracked_statistics,
    unexplained,
    window_covariances,
    window_means,
    window_statistics,
)
from .motion_check import rates

__all__ = [
    "ObserverBank",
    "Diagnosis",
    "diagnose",
    "innovations",
    "window_means",
    "grid_fallback",
    "tracked_statistics",
    "window_covariances",
    "window_statistics",
    "unexplained",
]

Array = NDArray[np.float64]


@dataclass(frozen=True)
class ObserverBank:
    """A main observer and, for each of its sensors ``i``, a member observer designed without it
    (None where the unknown inputs are not estimable without sensor ``i``: a fault there can be
    detected but not isolated by the bank; ``reasons[i]`` says why).

    Build it with :meth:`design` (the same design arguments for every observer).

    Parameters
    ----------
    main : NonlinearObserver
        The observer with every sensor (``M = 0``, designed with ``noise`` and ``sample_time``).
    members : tuple of NonlinearObserver or None
        Member ``i``: an observer of the same unknown inputs on every sensor of ``main`` but ``i``.
    reasons : tuple of str or None
        Why a member is None (its design's refusal).
    input_noise : float or dict, optional
        The noise of the measured inputs the observers are given (a flowmeter's ``{"F": 0.002}``, as
        :func:`puio.simulate` takes it): part of the innovations' covariance the test whitens with.
    model_points : int, optional
        Grid points along each unknown input's range at which the innovations' model is computed
        (default the region's ``grid``): more where a small change of an unknown input moves a
        profile's front across the sensors.
    motion : float or dict, optional
        The largest rate (per minute) at which the unknown inputs are expected to move, as
        :func:`puio.online.motion_check` takes it: the innovations' mean that motion leaves
        (large only where the error decays slowly) joins the test's covariance of every observer.
        A dict's entry may be a pair ``(rate, shortest period)`` (min), e.g. ``{"zF": (8e-5, 600)}``
        for a feed composition that swings over at least 600 min: the means of swings at that rate,
        of periods from the shortest to 64 times it, join too
        (:func:`.diagnosis_model.motion_covariance`).
    """

    main: NonlinearObserver
    members: tuple[NonlinearObserver | None, ...]
    reasons: tuple[str | None, ...]
    input_noise: Any = None
    model_points: int | None = None
    motion: Any = None

    def __post_init__(self) -> None:
        if not isinstance(self.main, NonlinearObserver):
            raise ArgumentError(f"`main` must be a puio.NonlinearObserver, got {type(self.main).__name__}")
        p = self.main.n_outputs
        if len(self.members) != p or len(self.reasons) != p:
            raise DimensionError(f"the bank needs one member (or None) per sensor of the main observer ({p})")
        for i, m in enumerate(self.members):
            if m is None:
                continue
            want = [s for k, s in enumerate(self.main.measured) if k != i]
            if not isinstance(m, NonlinearObserver) or m.measured != want:
                raise ArgumentError(f"`members[{i}]` must be an observer of the trays {want} (all but sensor {i})")
            if m.unknown_inputs != self.main.unknown_inputs or m.output != self.main.output:
                raise ArgumentError(f"`members[{i}]` must estimate the main observer's unknown inputs from its output")
            mine, theirs = nonlinear_file.recipe(m), nonlinear_file.recipe(self.main, leave_out=i)
            differ = [k for k in theirs if k != "requested" and mine.get(k) != theirs[k]]
            differ += [
                f"design argument {k!r}"
                for k in theirs["requested"]
                if mine["requested"].get(k) != theirs["requested"][k]
            ]
            if differ:
                raise ArgumentError(
                    f"`members[{i}]` must be designed as the main observer is, on its sensors but sensor {i}: its "
                    f"{', '.join(differ)} not the main observer's"
                )
        if any(m is not None and r is not None for m, r in zip(self.members, self.reasons, strict=True)):
            raise ArgumentError(
                "`reasons[i]` must be None where member i is present (a reason says why one is missing)"
            )
        input_noise_std(self.main, self.input_noise)  # refuses a noise of inputs the observers do not measure
        if self.motion is not None:
            rates(self.motion, [DISTURBANCES[i] for i in self.main.unknown_index], "motion", periods=True)
            if isinstance(self.motion, dict):  # a pair as a tuple of floats, as it comes back from a file
                pairs = {k: tuple(float(x) for x in v) if np.ndim(v) == 1 else v for k, v in self.motion.items()}
                object.__setattr__(self, "motion", pairs)
        if self.model_points is not None:
            integer("model_points", self.model_points, minimum=2)

    @classmethod
    def design(
        cls,
        model: Any,
        *,
        measured: list[int],
        input_noise: Any = None,
        model_points: int | None = None,
        motion: Any = None,
        **design: Any,
    ) -> ObserverBank:
        """The main observer on ``measured`` and one member per sensor on the others, each by
        :func:`puio.design_observer` with the same arguments. A member whose design is refused (its
        sensors cannot estimate the unknown inputs) is None, with the refusal as its reason.

        Parameters
        ----------
        model : Column or ReducedColumn
            The column model, as :func:`puio.design_observer` takes it.
        measured : list of int
            The sensor trays (from 1) of the main observer.
        input_noise : float or dict, optional
            The noise of the measured inputs (see the class).
        model_points : int, optional
            Grid points of the innovations' model along each unknown input (see the class).
        motion : float or dict, optional
            The unknown inputs' largest expected rates (see the class).
        **design
            The other arguments of :func:`puio.design_observer` (``region``, ``output``, ``noise``,
            ``sample_time``, ``process``, ``unknown_inputs``, ...), the same for every observer.

        Examples
        --------
        >>> import puio
        >>> col = puio.Column(11, 6, 0.5, puio.ethanol_water())
        >>> region = puio.Region(u=[(2.7, 2.7), (3.2, 3.2)], d=[(0.95, 1.1), (0.45, 0.55)])
        >>> bank = puio.ObserverBank.design(col, region=region, measured=[3, 8, 10], output="temperature",
        ...                                 noise=0.05, sample_time=0.5, process=(1e-8, 1e-5, 1e-7), n_samples=0)
        >>> [m.measured if m is not None else None for m in bank.members]
        [[8, 10], [3, 10], [3, 8]]
        """
        trays = [int(s) for s in measured]
        main = design_observer(model, measured=trays, **design)
        members: list[NonlinearObserver | None] = []
        reasons: list[str | None] = []
        for i in range(len(trays)):
            try:
                members.append(design_observer(model, measured=trays[:i] + trays[i + 1 :], **design))
                reasons.append(None)
            except DesignError as exc:
                members.append(None)
                reasons.append(str(exc))
        return cls(main, tuple(members), tuple(reasons), input_noise, model_points, motion)

    @property
    def observers(self) -> list[NonlinearObserver | None]:
        """The main observer, then the members."""
        return [self.main, *self.members]

    def models(self, window: int) -> list[InnovationModel | None]:
        """The innovation model of each observer (:meth:`observers`) for ``window``-sample means
        (computed once per window length).

        Parameters
        ----------
        window : int
            Samples per window.
        """
        cache = self.__dict__.setdefault("_models", {})
        if window not in cache:
            cache[window] = [
                None
                if o is None
                else innovation_model(
                    o,
                    window,
                    input_noise=self.input_noise,
                    points=self.model_points,
                    responses=o is self.main,
                    motion=self._rates_of(o),
                )
                for o in self.observers
            ]
        return list(cache[window])

    def _rates_of(self, obs: NonlinearObserver) -> Array | None:
        """The stated ``motion`` rates of ``obs``'s unknown inputs (None: none stated).

        Parameters
        ----------
        obs : NonlinearObserver
            The main observer or a member.
        """
        unknown = [DISTURBANCES[i] for i in obs.unknown_index]
        return None if self.motion is None else rates(self.motion, unknown, "motion", periods=True)

    def tracks(self, window: int) -> list[CovarianceTrack | None]:
        """A fresh :class:`.CovarianceTrack` of each observer (:meth:`observers`) for one run.

        Parameters
        ----------
        window : int
            Samples per window.
        """
        return [
            None if o is None else CovarianceTrack(o, window, self.input_noise, self._rates_of(o))
            for o in self.observers
        ]


@dataclass(frozen=True)
class Diagnosis:
    """What :func:`diagnose` found on a record.

    Attributes
    ----------
    t : ndarray, shape (T,)
        Sample times.
    alarms : list of Alarm
        Every fault raised, in order (see :class:`~puio.online.diagnosis_logic.Alarm`).
    isolated : int or None
        The sensor isolated last (None: no sensor fault isolated).
    xhat, dhat : ndarray
        The estimates, reconfigured: from the main observer, and from the member without the
        isolated sensor while a sensor fault is isolated (``dhat`` in the full ``(F, zF)`` layout).
    dhat_std : ndarray or None
        Their standard deviations (of the observer each sample's estimate came from).
    used : ndarray of bool, shape (T, p)
        The sensors each sample's estimate used.
    statistics : ndarray, shape (W, 1 + p)
        Per window, the test statistic of the main observer and of each member (NaN: no member, or a
        window whose members the decisions did not read, with ``members="on alarm"``).
    thresholds : ndarray, shape (1 + p,)
        Their chi-square thresholds.
    windows : ndarray, shape (W, 2)
        Start and end time of each window.
    false_alarm : float
        The design false-alarm probability of one window's test of the main observer.
    """

    t: Array
    alarms: list[Alarm]
    isolated: int | None
    xhat: Array
    dhat: Array
    dhat_std: Array | None
    used: NDArray[np.bool_]
    statistics: Array
    thresholds: Array
    windows: Array
    false_alarm: float

    def __repr__(self) -> str:
        body = ", ".join(repr(a) for a in self.alarms) or "none"
        return f"Diagnosis({self.t.size} samples, {self.windows.shape[0]} windows, alarms: {body})"


def full_d(obs: NonlinearObserver, dhat: Array) -> Array:
    """``(T, 2)`` ``(F, zF)``: ``dhat`` as is when it has both, else its columns at the observer's
    unknown inputs and the middle of the region's ``d`` for the others."""
    dh = np.asarray(dhat, dtype=float)
    if dh.shape[1] == 2:
        return dh
    out = np.tile(np.asarray(obs.region.centre[1], dtype=float), (dh.shape[0], 1))
    out[:, obs.unknown_index] = dh
    return out


def diagnose(
    bank: ObserverBank,
    t: ArrayLike,
    u: ArrayLike,
    y: ArrayLike,
    *,
    d: ArrayLike | None = None,
    window: int = 10,
    false_alarm: float = 1e-3,
    confirm: int = 2,
    clear: int = 3,
    startup: float = 30.0,
    members: str = "on alarm",
    workers: int | None = None,
) -> Diagnosis:
    """Detects, isolates and reconfigures around sensor and actuator faults in a recorded run.

    Parameters
    ----------
    bank : ObserverBank
        The main observer and its members (:meth:`ObserverBank.design`).
    t, u, y, d : array_like
        The record, as :func:`puio.estimate` takes it (``d``: the measured inputs of an observer
        given them). NaN readings are left out of the window means.
    window : int
        Samples per window of the test (10: 5 min at 0.5-min samples).
    false_alarm : float
        Probability that one window's test of a fault-free observer alarms (the threshold is the
        chi-square quantile ``1 - false_alarm``); about ``false_alarm * T / window`` false alarms
        are expected over ``T`` fault-free samples.
    confirm, clear : int
        Windows in a row that isolate a fault, and quiet windows that clear it.
    startup : float
        Minutes after the first sample in which no window is tested (the observers' start
        transient: they start at the steady state closest to the first readings).
    members : {"on alarm", "always"}
        When the members' tests are computed: only on the windows the decisions read them (every
        member's from the window the main observer's test raises a fault until a sensor is isolated,
        then the member's without it until the fault clears; the online monitor's way), or
        on every window (``Diagnosis.statistics`` then has them all; the members run first). With
        "on alarm" the members themselves run only once the decisions first read them (a record
        the main observer's test never raises a fault on costs the main observer and its test, and
        the bank's innovation models on its first call), over
        the whole record: the same estimates as with "always", which runs them first. The members'
        statistics differ by their covariances' history (a member first tested at a fault starts
        from the stationary one), so the alarms are, as a rule, the same.
    workers : int, optional
        Threads running the members side by side (the compiled runs release the GIL; default: the
        processors this process may run on). The results do not depend on it.

    Returns
    -------
    Diagnosis

    Examples
    --------
    See the docs page "When a sensor lies".
    """
    from ..simulation.recorded import estimate  # recorded imports puio.online, whose estimator imports this

    if not isinstance(bank, ObserverBank):
        raise ArgumentError(f"`bank` must be a puio.ObserverBank, got {type(bank).__name__}")
    w = integer("window", window, minimum=2, maximum=MAX_WINDOW)
    t_skip = real("startup", startup)
    if t_skip < 0:
        raise ArgumentError(f"`startup` must be >= 0 (min), got {startup!r}")
    if members not in ("on alarm", "always"):
        raise ArgumentError(f"`members` must be 'on alarm' or 'always', got {members!r}")
    alpha = real("false_alarm", false_alarm)
    if not 0 < alpha < 1:
        raise ArgumentError(f"`false_alarm` must be a probability in (0, 1), got {false_alarm!r}")
    ya = as_array("y", y, ndim=2, finite=False)
    p = bank.main.n_outputs
    if ya.shape[1] != p:
        raise DimensionError(f"`y` must have one column per sensor of the main observer ({p}), got {ya.shape[1]}")
    n_workers = default_workers(workers)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", PlausibilityWarning)  # a faulty sensor makes implausible estimates
        main = estimate(bank.main, t, u, ya, d=d, missing="skip")
    assert main.xhat is not None and main.dhat is not None
    # every member starts where the main observer started (one steady-state solve, not p + 1)
    start = dict(xhat0=main.xhat[0], dhat0=main.dhat[0, bank.main.unknown_index])
    runs: list[Any] = [main] + [None] * p
    tt = main.t
    T = tt.size
    ua = np.broadcast_to(np.asarray(main.u, float), (T, main.u.shape[1]))
    first = max(1, int(np.searchsorted(tt, tt[0] + t_skip - 1e-9)))  # the start transient is not tested
    n_win = max(0, (T - first) // w)
    starts = first + np.arange(n_win) * w
    models = bank.models(w)
    tracks = bank.tracks(w)
    dec = Decider(p, [m is not None for m in bank.members], alpha, confirm=confirm, clear=clear)
    thresholds = np.array([np.nan if o is None else dec.threshold(o.n_outputs) for o in bank.observers])
    statistics = np.full((n_win, 1 + p), np.nan)
    later: list[MemberTest | None] = [None] * p  # the members' tests, when the decisions ask
    offsets = np.full((n_win, p), np.nan)  # each sensor's offset as the member without it predicts it
    ran = False  # whether the members have run

    def test(i: int) -> tuple[Array, Any]:
        """Observer ``i``'s window means and its test's arguments (:func:`tracked_statistics`'s)."""
        obs, res, model, track = bank.observers[i], runs[i], models[i], tracks[i]
        assert obs is not None and res is not None and model is not None and track is not None
        # the readings as given: a missing one is left out of its window's mean (res.y holds the
        # observer's prediction there)
        e = innovations(obs, res.xhat, ya if i == 0 else np.delete(ya, i - 1, axis=1))
        m = window_means(e, starts, w)
        return m, (track, model, tt, res.xhat, ua, full_d(obs, res.dhat), res.weights, m, starts, w, np.isfinite(e))

    def run_members() -> None:
        """The members' runs, their tests (computed on every window with "always", else as asked)
        and the offsets they predict."""
        nonlocal ran
        ran = True
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", PlausibilityWarning)
            runs[1:] = member_runs(bank, t, u, ya, d, start, n_workers)
        for i, res in enumerate(runs[1:], start=1):
            if res is None or models[i] is None:
                continue
            if members == "always":
                statistics[:, i] = tracked_statistics(*test(i)[1])[0]
            else:
                later[i - 1] = MemberTest(*test(i)[1])
            full = innovations(bank.main, res.xhat, ya)
            offsets[:, i - 1] = window_means(full[:, [i - 1]], starts, w)[:, 0]

    m0 = models[0]
    assert m0 is not None
    mean0, args0 = test(0)
    statistics[:, 0], Vm = tracked_statistics(*args0)  # Vm: the fit of the faults' responses weighs by it
    if members == "always":
        run_members()
    idx = starts[:, None] + np.arange(w)[None, :]
    yw = ya[idx]  # (W, w, p)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        flat = (np.nanmax(yw, axis=1) == np.nanmin(yw, axis=1)) & (np.isfinite(yw).sum(axis=1) >= max(2, w // 2))
    d_mid = np.asarray(bank.main.region.centre[1], float)
    Gu = input_gain(bank.main, ua[0, :2], d_mid)
    for k in range(n_win):
        t0, t1 = float(tt[starts[k]]), float(tt[starts[k] + w - 1])
        main_alarm = bool(statistics[k, 0] > thresholds[0])
        which = dec.members_read(main_alarm, flat[k])
        if which:
            if not ran:
                run_members()
            # an isolated sensor's member is read on every window until the fault clears: its windows
            # ahead computed at once (the same numbers); every member's only for a few windows
            fill_member_tests(later, statistics[k], k, which, CHUNK if dec.isolated is not None else 1)
        member = [None if bank.members[j] is None else bool(statistics[k, 1 + j] > thresholds[1 + j]) for j in range(p)]
        fit = None
        if dec.reads_fit(main_alarm, flat[k]):
            back = slice(since(tt[starts], k, None if dec.active is None else dec.active.start), k + 1)
            sig, S0 = fault_model(m0, main.weights[idx[k]], main.xhat[idx[k]])
            fit = explain(sig, ua[starts[k], :2], mean0[back], Vm[back], w, alpha, S0 @ Gu)
        size = [None if not np.isfinite(v) else float(v) for v in offsets[k]]
        dec.window(t0, t1, main_alarm, member, flat[k], fit, size)
    xhat, dhat = np.array(main.xhat), np.array(main.dhat)
    std = main.info.get("dhat_std")
    dstd = None if std is None else np.array(std, dtype=float)
    used = np.ones((T, p), dtype=bool)
    isolated = None
    for a in dec.alarms:
        if a.kind != "sensor" or a.isolated is None or a.sensor is None:
            continue
        isolated = a.sensor
        member_run = runs[1 + a.sensor]
        if member_run is None:
            continue
        on = (tt >= a.isolated) & (tt < (np.inf if a.cleared is None else a.cleared))
        xhat[on], dhat[on] = member_run.xhat[on], member_run.dhat[on]
        mstd = member_run.info.get("dhat_std")
        if dstd is not None and mstd is not None:
            dstd[on] = np.asarray(mstd, dtype=float)[on]
        used[on, a.sensor] = False
    windows = np.column_stack([tt[starts], tt[starts + w - 1]]) if n_win else np.zeros((0, 2))
    return Diagnosis(tt, dec.alarms, isolated, xhat, dhat, dstd, used, statistics, thresholds, windows, alpha)
