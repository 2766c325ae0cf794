"""What a nonlinear observer's design checks before it solves anything: that its sensors can tell
its unknown inputs apart. At a well-separated operating point the temperature front moves with the
light component fed, ``F zF``, so the steady-state gains of ``F`` and ``zF`` at the sensors are
nearly parallel: both cannot be estimated, while either one alone can. A Riccati equation or an
LMI would then fail on a marginal gain, or return an observer whose ``dhat`` is mostly noise; the
design refuses instead, with the verdict of :func:`puio.observability_report` and the way out
(measure ``F``: ``unknown_inputs=("zF",)``, or add the sensor the report names).
"""

from __future__ import annotations

import numpy as np

from ..column.observability import COLLINEAR_INFLATION, ObservabilityReport, observability_report
from ..errors import DesignError, PuioError
from .formulation import Formulation
from .region import Region

__all__ = ["check_identifiable", "collinear"]


def collinear(report: ObservabilityReport) -> bool:
    """Whether the report's two unknowns cannot be told apart: a gain of rank < 2, or a joint
    steady-state error at least ``COLLINEAR_INFLATION`` times what either alone would have."""
    if len(report.unknown) < 2:
        return False
    if not np.isfinite(report.condition):
        return True
    inflation = max(report.std[n] / report.std_alone[n] for n in report.unknown)
    return bool(inflation >= COLLINEAR_INFLATION)


def check_identifiable(form: Formulation, region: Region, noise: float | None) -> None:
    """Refuses, before any solve, a design with both ``F`` and ``zF`` unknown whose sensors cannot
    tell them apart at the centre of ``region`` (:func:`collinear`); ``noise`` the sensors'
    standard deviation (only the report's numbers depend on it; default 0.05 degC or 1e-3)."""
    if len(form.unknown) < 2:
        return
    u, d = region.centre
    sd = noise if noise is not None else (0.05 if form.output == "temperature" else 1e-3)
    try:
        rep = observability_report(
            form.column, u, d, measured=list(form.measured), output=form.output, noise=sd, unknown=("F", "zF")
        )
    except PuioError:  # no steady state at the centre (an infeasible box): the design says so itself
        return
    if collinear(rep):
        raise DesignError(
            f"refused before solving: at the centre of the region (L, V) = {np.round(u, 4).tolist()}, "
            f"(F, zF) = {np.round(d, 4).tolist()}, with the sensors on trays {list(form.measured)}: {rep.verdict}. "
            "Pass unknown_inputs=('zF',) with F measured (puio.simulate and puio.estimate then take it from `d`), "
            "or change the sensors (puio.observability_report tells how well a layout does)"
        )
