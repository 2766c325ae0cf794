"""Running beside a plant: historian data as it comes (:func:`prepare`, :func:`resample`), process
intensities tuned from a recorded run (:func:`tune`) and plots of estimates with a reference and
their band (:func:`plot_estimates`)."""

from __future__ import annotations

from .historian import Flag, Samples, prepare, resample
from .plots import plot_estimates
from .tuning import Tuning, tune

__all__ = ["Flag", "Samples", "prepare", "resample", "plot_estimates", "Tuning", "tune"]
