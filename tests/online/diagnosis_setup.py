"""Helpers of the tests of diagnosis beside a plant (saved estimators, ``puio serve`` with a bank):
the 11-tray simulated plant with four temperature sensors (trays 8 to 11: the unknown zF estimable
without any one of them) and its feed flow metered, the observer bank of its sensors, and a record
of the plant with a sensor offset."""

from __future__ import annotations

import numpy as np

import puio
from puio.online.plant_server import Plant, PlantSpec

#: The plant: 11 trays, a sensor on trays 8 to 11, a sample every 0.5 min.
SPEC = PlantSpec(trays=11, feed_tray=6, sensors=(8, 9, 10, 11), sample_time=0.5)
#: The diagnosis settings of these tests (5-min windows, the default false-alarm probability).
SETTINGS = dict(window=10, false_alarm=1e-3, confirm=2, clear=3, startup=30.0)


def design_bank() -> puio.ObserverBank:
    """The bank of SPEC's sensors, zF unknown and F given, on a region around the plant's inputs
    (2 grid points per axis: a few seconds)."""
    u0 = SPEC.u0
    region = puio.Region(
        u=[(u0[0] - 0.03, u0[0] + 0.03), (u0[1] - 0.03, u0[1] + 0.03)], d=[(0.95, 1.05), (0.45, 0.55)], grid=2
    )
    return puio.ObserverBank.design(
        SPEC.column(), region=region, measured=list(SPEC.sensors), output="temperature", noise=SPEC.noise,
        sample_time=SPEC.sample_time, process=(1e-8, 1e-5, 1e-7), n_samples=0, unknown_inputs=("zF",),
    )  # fmt: skip


def record(n: int, *, sensor: int, offset: float, start: float) -> tuple[np.ndarray, ...]:
    """``n`` samples of the plant, ``offset`` added to sensor ``sensor`` from ``start`` (min) on:
    times, ``(L, V)``, the feed flow ``F`` (one column) and the readings."""
    samples = Plant(SPEC).advance(n)
    t = np.array([s.t for s in samples])
    y = np.array([s.y for s in samples])
    y[t >= start, sensor] += offset
    return t, np.array([s.u for s in samples]), np.array([s.d[:1] for s in samples]), y
