"""Running beside a plant: :class:`OnlineEstimator` (one sample or a block at a time) and its
:class:`Estimate`, the per-sample :class:`Flag` bits, historian data as it comes (:func:`prepare`,
:func:`resample`), process intensities tuned from a recorded run (:func:`tune`), plots of estimates
with a reference and their band (:func:`plot_estimates`), the standard deviations of the
estimates (:mod:`puio.online.uncertainty`), and whether the unknown inputs' expected motion is within
an observer's intensities for the diagnosis test (:func:`motion_check`)."""

from .estimator import BusyError, Estimate, OnlineEstimator
from .flags import Flag
from .historian import Samples, prepare, resample
from .motion_check import MotionCheck, motion_check
from .plots import plot_estimates
from .tuning import Tuning, tune

__all__ = [
    "OnlineEstimator",
    "Estimate",
    "BusyError",
    "Flag",
    "Samples",
    "prepare",
    "resample",
    "plot_estimates",
    "Tuning",
    "tune",
    "MotionCheck",
    "motion_check",
]
