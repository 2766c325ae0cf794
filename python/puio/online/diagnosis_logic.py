"""The windowed chi-square test and the decisions of the generalised observer scheme, shared by
:func:`puio.diagnose` (a whole record) and the online estimator (samples as they come).

Every ``window`` complete samples, each observer of the bank (the main one, with every sensor, and
member ``i``, without sensor ``i``) gives the mean ``m`` of its innovations over the window and the
statistic ``m^T V^-1 m`` (``V``: the model covariance of that mean, :mod:`.diagnosis_model`), which
is chi-square with ``p`` degrees of freedom (``p`` the observer's sensors) when nothing is wrong;
it alarms above the ``1 - false_alarm`` quantile (``scipy.stats.chi2``). The main observer's alarm
raises a fault; the members then say which sensor it is: the one member that stays quiet while
every other member alarms (it is the only one that does not read the faulty sensor), for
``confirm`` windows in a row. Every member alarming means no single sensor explains it: an actuator
or process fault, named as an actuator's by the fit of the faults' responses
(:mod:`.diagnosis_glr`). A sensor that reads
exactly the same value over a whole window (with noise stated) is stuck. The fault clears after
``clear`` quiet windows of the main observer (for a stuck sensor: windows in which its readings
move again). While a sensor is
isolated, the member without it (whose estimates are then used) alarming for ``confirm`` windows in
a row is a further fault (:attr:`Alarm.further`), which the bank cannot isolate.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy import stats

__all__ = ["Alarm", "Decider", "ALARM_KINDS", "ALARM_MODES", "ALARM_INPUTS"]

#: What an :class:`Alarm` can be, in the order the service numbers them (1, 2, ...).
ALARM_KINDS = ("detected", "sensor", "actuator", "unexplained")
#: A sensor alarm's mode (None until isolated) and an actuator alarm's input (None for the others).
ALARM_MODES = (None, "offset", "stuck")
ALARM_INPUTS = (None, "L", "V")

Array = NDArray[np.float64]


@dataclass
class Alarm:
    """A fault the diagnosis found.

    Attributes
    ----------
    kind : str
        ``"sensor"`` (isolated to ``sensor``), ``"actuator"`` (``input``: ``"L"`` or ``"V"``),
        ``"unexplained"`` (every bank member alarms and no actuator signature fits: a process or
        model fault), or ``"detected"`` (raised, not yet isolated).
    start : float
        Estimated start of the fault (min): the start of the first window in alarm.
    detected : float
        When the main observer's test first alarmed (the end of that window).
    isolated : float or None
        When the fault was isolated (to a sensor or an actuator).
    cleared : float or None
        When the fault cleared (None: still active at the end).
    sensor : int or None
        The faulty sensor (index into ``y``).
    input : str or None
        The faulty actuator.
    mode : str or None
        For a sensor: ``"stuck"`` when its readings stopped moving, else ``"offset"`` (a bias or a
        drift).
    size : float or None
        Estimated size: a sensor's offset (its unit) over the last window, from the member that does
        not read it; an actuator's relative error (the fit of its response).
    further : float or None
        For an isolated sensor: when the member without it (whose estimates are used) alarmed in its
        turn for ``confirm`` windows in a row, the end of the last of them: a further fault (another
        sensor, an actuator, the process) the bank cannot isolate, since it has no observer without
        two sensors. The estimates are not to be trusted from then on.
    """

    kind: str
    start: float
    detected: float
    isolated: float | None = None
    cleared: float | None = None
    sensor: int | None = None
    input: str | None = None
    mode: str | None = None
    size: float | None = None
    further: float | None = None

    def __repr__(self) -> str:
        what = {"sensor": f"sensor {self.sensor}", "actuator": f"actuator {self.input}"}.get(self.kind, self.kind)
        parts = [f"{what}", f"start={self.start:g}", f"detected={self.detected:g}"]
        if self.isolated is not None:
            parts.append(f"isolated={self.isolated:g}")
        if self.kind == "unexplained" and self.input is not None:
            parts.append(f"closer to actuator {self.input}")
        if self.mode is not None:
            parts.append(f"mode={self.mode!r}")
        if self.size is not None:
            parts.append(f"size={self.size:.4g}")
        if self.further is not None:
            parts.append(f"further fault at {self.further:g}")
        if self.cleared is not None:
            parts.append(f"cleared={self.cleared:g}")
        return f"Alarm({', '.join(parts)})"


@dataclass
class Decider:
    """The state of the decisions, one window at a time (:meth:`window`)."""

    p: int
    members: list[bool]  # which sensors have a bank member (an observer without them)
    false_alarm: float
    confirm: int = 2
    clear: int = 3
    actuators: Array | None = None  # (2, p) whitening-ready signatures of L and V in the main observer
    alarms: list[Alarm] = field(default_factory=list)
    active: Alarm | None = None
    run: dict[Any, int] = field(default_factory=dict)
    quiet: int = 0

    def snapshot(self) -> tuple:
        """The decisions' state, for :meth:`restore` (each alarm's fields: a restore puts them back
        into the same :class:`Alarm` objects, which callers may hold)."""
        return list(self.alarms), [dict(vars(a)) for a in self.alarms], self.active, dict(self.run), self.quiet

    def restore(self, snap: tuple) -> None:
        """Back to a :meth:`snapshot`."""
        alarms, fields, self.active, run, self.quiet = snap
        for a, f in zip(alarms, fields, strict=True):
            vars(a).update(f)
        self.alarms, self.run = list(alarms), dict(run)

    def threshold(self, dof: int) -> float:
        """The chi-square threshold of one window's test with ``dof`` degrees of freedom."""
        return float(stats.chi2.ppf(1.0 - self.false_alarm, dof))

    def _count(self, key: Any, hit: bool) -> int:
        self.run[key] = self.run.get(key, 0) + 1 if hit else 0
        return self.run[key]

    def steps(self, main: bool, stuck: NDArray[np.bool_]) -> bool:
        """Whether :meth:`window` decides anything for a window with the main test's alarm ``main``
        and the ``stuck`` sensors: while a fault is raised, and in the window that raises one."""
        return self.active is not None or main or bool(stuck.any())

    @property
    def isolated(self) -> Alarm | None:
        """The active alarm when it is a sensor's, isolated (its estimates come from the member
        without that sensor); else None."""
        a = self.active
        return a if a is not None and a.kind == "sensor" and a.sensor is not None else None

    def members_read(self, main: bool, stuck: NDArray[np.bool_]) -> list[int]:
        """The members whose alarms :meth:`window` reads for such a window (their tests need not be
        computed elsewhere): every member where it :meth:`steps`, until a sensor is isolated; then the
        member without that sensor alone (a further fault), until the fault clears."""
        if not self.steps(main, stuck):
            return []
        a = self.isolated
        if a is not None:
            assert a.sensor is not None
            return [a.sensor] if self.members[a.sensor] else []
        return [j for j, has in enumerate(self.members) if has]

    def reads_fit(self, main: bool, stuck: NDArray[np.bool_]) -> bool:
        """Whether :meth:`window` reads the actuators' fit for such a window: where it :meth:`steps`
        with the main test in alarm, until a sensor is isolated."""
        return main and self.isolated is None

    def window(
        self,
        t0: float,
        t1: float,
        main: bool,
        member: list[bool | None],
        stuck: NDArray[np.bool_],
        fit: tuple[str, float, bool, bool] | None,
        size: list[float | None],
    ) -> None:
        """One window ``[t0, t1]``: the main test's alarm, each member's (None: no member), the
        stuck sensors, the best actuator fit ``(input, size, consistent, better than any sensor's)``,
        and each sensor's offset over the window as its member (the observer without it) predicts it.
        ``member`` and ``fit`` are read only where :meth:`members_read` and :meth:`reads_fit` say so."""
        if not self.steps(main, stuck):
            return
        a = self.active
        if a is None:
            self.active = a = Alarm(kind="detected", start=t0, detected=t1)
            self.alarms.append(a)
            self.run.clear()
            self.quiet = 0
        if a.kind == "sensor":
            assert a.sensor is not None
            if a.mode == "offset" and size[a.sensor] is not None:
                a.size = size[a.sensor]
            alone = member[a.sensor]  # the observer without the sensor, whose estimates are used
            if alone is not None and a.further is None and self._count(("further", a.sensor), alone) >= self.confirm:
                a.further = t1
            quiet = not main
            if a.mode == "stuck":
                quiet = not stuck[a.sensor]
            self.quiet = self.quiet + 1 if quiet else 0
            if self.quiet >= self.clear:
                a.cleared = t1
                self.active = None
            return
        for i in [int(v) for v in np.flatnonzero(stuck)]:
            if self._count(("stuck", i), True) >= 1:
                a.kind, a.sensor, a.mode, a.isolated, a.size = "sensor", i, "stuck", t1, None
                self.quiet = 0
                return
        avail = [j for j in range(self.p) if member[j] is not None]
        cands = [i for i in avail if not member[i] and all(member[j] for j in avail if j != i)]
        if (fit is not None and fit[3]) or a.kind != "detected":
            # an actuator explains the main observer's innovations better, or every member has alarmed
            # already (a single sensor's fault leaves its member quiet): no sensor to isolate
            cands = []
        for i in range(self.p):
            if self._count(("sensor", i), cands == [i]) >= self.confirm:
                a.kind, a.sensor, a.mode, a.isolated = "sensor", i, "offset", t1
                a.size = size[i]
                self.quiet = 0
                return
        every = bool(avail) and all(member[j] for j in avail)
        every = every or bool(fit is not None and fit[3] and main)
        if self._count("every", every and main) >= self.confirm and a.kind in ("detected", "unexplained"):
            if fit is not None and fit[2]:  # an unexplained fault becomes an actuator's once its signature fits
                a.kind, a.input, a.size, a.isolated = "actuator", fit[0], fit[1], t1
            elif a.kind == "detected":
                a.kind, a.isolated = "unexplained", t1
                a.input = None if fit is None else fit[0]  # the closer of the two actuators' signatures
        self.quiet = self.quiet + 1 if not main and not any(member[j] for j in avail) else 0
        if self.quiet >= self.clear:
            a.cleared = t1
            self.active = None
