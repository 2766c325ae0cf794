"""Running beside a plant: :class:`OnlineEstimator` (one sample or a block at a time), its
:class:`Estimate`, the per-sample :class:`~puio.online.flags.Flag` bits and the standard
deviations of the estimates (:mod:`puio.online.uncertainty`)."""

from .estimator import Estimate, OnlineEstimator
from .flags import Flag

__all__ = ["OnlineEstimator", "Estimate", "Flag"]
