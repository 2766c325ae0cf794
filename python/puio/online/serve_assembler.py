"""Readings of several OPC UA tags into samples (:class:`Assembler`), by source timestamp and never
by count.

Readings whose source timestamps lie within ``tolerance`` seconds of a sample's first stamp are
that sample (one reading per tag; a tag read again in it keeps its latest value). A sample is given
out, in time order, once every tag expected at it has a reading and the samples before it are given
out, or once it has waited ``wait`` seconds of wall time (:meth:`Assembler.expire`). A tag is expected
when it was read at the last sample taken (a report-by-exception tag that was not rewritten is
not waited for). An input that has no reading at a sample keeps its last Good value for ``hold``
seconds of plant time (a report-by-exception tag); past that, and for a sensor, it is missing (NaN).

The time of the last sample is committed by the caller (:meth:`Assembler.commit`) once the
estimator has taken it: a sample the estimator refused does not make later ones "late". A reading
at or before the last committed sample is dropped with a warning (rate-limited, with counts).
"""

from __future__ import annotations

import bisect
import datetime as _dt
import logging
import math
import time
from dataclasses import dataclass, field
from typing import Any

__all__ = ["Assembler"]

log = logging.getLogger("puio.serve")

#: Seconds of wall time between two warnings about dropped readings.
WARN_EVERY = 60.0


def _seconds(a: Any, b: Any) -> float:
    """``a - b`` in seconds (datetimes, or plain numbers read as seconds)."""
    d = a - b
    return d.total_seconds() if isinstance(d, _dt.timedelta) else float(d)


@dataclass(eq=False)
class _Group:
    stamp: Any
    opened: float
    values: dict[str, float] = field(default_factory=dict)


class Assembler:
    """Readings of several tags into samples (see the module's documentation).

    Parameters
    ----------
    tags : list of str
        Every tag of a sample.
    tolerance : float
        Seconds: readings stamped this close to a sample's first stamp belong to it.
    wait : float
        Seconds of wall time a sample waits for its missing tags.
    held : list of str, optional
        The tags (inputs) whose last Good value is held for ``hold`` seconds when not rewritten.
    hold : float
        Seconds of plant time a held tag keeps its last Good value.
    clock : callable, optional
        The wall clock (default :func:`time.monotonic`).
    """

    def __init__(
        self,
        tags: list[str],
        tolerance: float = 0.0,
        wait: float = 2.0,
        held: list[str] | None = None,
        hold: float = 0.0,
        clock: Any = time.monotonic,
    ) -> None:
        self.tags = list(tags)
        self.tolerance = float(tolerance)
        self.wait = float(wait)
        self.held = set(held or ())
        self.hold = float(hold)
        self.clock = clock
        self._groups: list[_Group] = []
        self._stamps: list[Any] = []  # the groups' stamps, sorted (for bisect)
        self._expected = set(self.tags)  # the tags read at the last sample taken
        self._fresh: dict[Any, set[str]] = {}  # stamp of a sample given out -> the tags read at it
        self._good: dict[str, tuple[Any, float]] = {}  # tag -> (stamp, value) of its last Good reading
        self.last: Any = None
        self._last_values: dict[str, float] = {}
        self.dropped = 0
        self._unwarned = 0
        self._warned_at = -math.inf
        self.grouped = 0  # readings put in a sample with a stamp other than its first

    def commit(self, stamp: Any, values: dict[str, float]) -> None:
        """Records that the sample at ``stamp`` was taken by the estimator."""
        if self.last is None or stamp > self.last:
            self.last = stamp
            self._last_values = dict(values)
            self._expected = self._fresh.get(stamp) or set(self.tags)
        self._fresh = {s: f for s, f in self._fresh.items() if s > stamp}

    def _late(self, tag: str, stamp: Any, value: float) -> None:
        if stamp == self.last and (
            self._last_values.get(tag) == value or (math.isnan(value) and math.isnan(self._last_values.get(tag, 0.0)))
        ):
            return  # the last sample's reading again (a new subscription sends it): no news
        self.dropped += 1
        self._unwarned += 1
        now = self.clock()
        if now - self._warned_at < WARN_EVERY:
            return
        back = _seconds(self.last, stamp)
        why = (
            f"the plant's clock stepped back by {back:.3g} s"
            if back > self.tolerance
            else "a reading out of order or re-sent with another value"
        )
        log.warning(
            "%d reading(s) dropped (%d in all) at or before the last sample (%s), e.g. %s at %s: %s",
            self._unwarned,
            self.dropped,
            self.last,
            tag,
            stamp,
            why,
        )
        self._unwarned, self._warned_at = 0, now

    def add(self, tag: str, stamp: Any, value: float) -> list[tuple[Any, dict[str, float]]]:
        """Adds one reading; returns the samples now ready, oldest first."""
        if self.last is not None and stamp <= self.last:
            self._late(tag, stamp, value)
            return []
        i = bisect.bisect_left(self._stamps, stamp)
        group, at = None, i
        for j in (i - 1, i):  # the nearest samples before and after
            if 0 <= j < len(self._groups) and abs(_seconds(stamp, self._stamps[j])) <= self.tolerance:
                group, at = self._groups[j], j
                break
        if group is None:
            group = _Group(stamp, self.clock())
            self._groups.insert(i, group)
            self._stamps.insert(i, stamp)
        elif stamp != group.stamp:
            self.grouped += 1
        group.values[tag] = value
        if at != 0 or not self._complete(group):
            return []
        return self._ready(expire=False)

    def expire(self) -> list[tuple[Any, dict[str, float]]]:
        """The samples that have waited ``wait`` seconds (and those before them), oldest first: to
        call when no reading is waiting to be added (a burst being read is not waited out)."""
        return self._ready(expire=True)

    def flush(self) -> list[tuple[Any, dict[str, float]]]:
        """Every waiting sample, oldest first (complete or not)."""
        out = [self._give(g) for g in self._groups]
        self._groups, self._stamps = [], []
        return out

    def _complete(self, g: _Group) -> bool:
        return self._expected <= set(g.values)

    def _ready(self, expire: bool) -> list[tuple[Any, dict[str, float]]]:
        """The first samples, in order, that are complete or (``expire``) have waited long enough;
        a later sample complete waits for an earlier one (a batch may hold the readings tag by tag)."""
        now = self.clock()
        upto = -1
        for i, g in enumerate(self._groups):
            if not (self._complete(g) or (expire and now - g.opened >= self.wait)):
                break
            upto = i
        return self._release(upto)

    def _release(self, upto: int) -> list[tuple[Any, dict[str, float]]]:
        out = [self._give(g) for g in self._groups[: upto + 1]]
        del self._groups[: upto + 1]
        del self._stamps[: upto + 1]
        return out

    def _give(self, g: _Group) -> tuple[Any, dict[str, float]]:
        values: dict[str, float] = {}
        for tag in self.tags:
            v = g.values.get(tag)
            if v is None and tag in self.held and tag in self._good:
                s, last = self._good[tag]
                v = last if _seconds(g.stamp, s) <= self.hold else None
            values[tag] = math.nan if v is None else v
        for tag, v in g.values.items():
            if not math.isnan(v):
                self._good[tag] = (g.stamp, v)
        self._fresh[g.stamp] = set(g.values)
        return g.stamp, values
