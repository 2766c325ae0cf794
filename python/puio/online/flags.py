"""The per-sample flags of an estimate (:class:`Flag`, an :class:`enum.IntFlag`): what was wrong
with a sample or with the estimate at it. Bits are combined with ``|``; an estimate's ``flags`` is
their integer, e.g. ``Flag(est.flags)`` names them.

Set by the estimator itself (:func:`puio.estimate` and :class:`puio.OnlineEstimator`):
``Y_MISSING`` (a sensor read NaN at the sample: its correction skipped or its last value held),
``DHAT_AT_BOUND`` (an unknown-input estimate at a bound of the range it is held in),
``OUTSIDE_REGION`` (the estimate outside the region the observer was designed for: its tray
compositions outside the region's composition box, or its unknown inputs outside the region's box)
and ``INPUT_OUTSIDE_REGION`` (the known input outside the region's input box). Set by the
preprocessing of historian data: ``U_HELD`` (a missing input held), ``GAP`` (a gap longer than the
stated limit, predicted through) and ``DUPLICATE`` (a duplicated time stamp merged).
"""

from __future__ import annotations

import enum

__all__ = ["Flag"]


class Flag(enum.IntFlag):
    """Per-sample flag bits of an estimate."""

    U_HELD = 1
    Y_MISSING = 2
    GAP = 4
    DUPLICATE = 8
    DHAT_AT_BOUND = 16
    OUTSIDE_REGION = 32
    INPUT_OUTSIDE_REGION = 64
