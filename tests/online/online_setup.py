"""Helpers of the online-estimator tests (imported by their conftest and tests)."""

import numpy as np

import puio

U0, D0 = [2.7, 3.2], [1.0, 0.5]


def region(u=U0, w=0.03):
    return puio.Region(u=[(u[0] - w, u[0] + w), (u[1] - w, u[1] + w)], d=[(0.95, 1.1), (0.45, 0.55)])


def irregular_times(rng, n, mean):
    """``n`` increasing sample times of the given mean spacing, jittered by +-40 %."""
    return np.r_[0.0, np.cumsum(mean * (1 + 0.4 * rng.uniform(-1, 1, n - 1)))]
