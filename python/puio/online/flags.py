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

    U_HELD = 1  #: a known input was NaN and holds its last valid value
    Y_MISSING = 2  #: at least one sensor reading is NaN (its correction skipped or its last value held)
    GAP = 4  #: the sample follows a gap longer than ``max_gap``
    DUPLICATE = 8  #: several rows had this time stamp and were merged
    DHAT_AT_BOUND = 16  #: an unknown-input estimate is on a bound of its range
    OUTSIDE_REGION = 32  #: the estimate is outside the observer's design region
    INPUT_OUTSIDE_REGION = 64  #: the known input is outside the design region
