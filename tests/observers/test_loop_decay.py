"""The decay of the nonlinear loop measured along trajectories, reported beside the certified frozen
decay, and the warning of a design whose requested decay the loop does not reach."""

import warnings

import numpy as np
import pytest

import puio
from puio.errors import GuaranteeWarning
from puio.observers.loop_decay import _rate, loop_decay, warn_if_slower

HOLDUPS = [0.073, 0.1, 0.69, 0.1, 189.4]
REGION = dict(u=[(1.10, 1.25), (1.62, 1.76)], d=[(1.0, 1.0), (0.5, 0.5)])


@pytest.fixture(scope="module")
def column():
    return puio.Column(5, 3, HOLDUPS, puio.ethanol_water())


def test_the_rate_of_an_exponential_is_its_exponent():
    t = np.linspace(0.0, 200.0, 200_001)
    for rate in (0.05, 0.3, 2.0):
        assert _rate(t, np.exp(-rate * t)) == pytest.approx(rate, rel=1e-2)
    assert _rate(t, np.full(t.size, 0.9)) == 0.0  # never decays


@pytest.fixture(scope="module")
def default(column):
    obs = puio.design_observer(column.reduce(), region=puio.Region(**REGION), n_samples=0)
    return obs, loop_decay(obs)


def test_a_design_that_asks_for_a_decay_reports_the_loop_beside_the_frozen_one(column, default):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", GuaranteeWarning)
        obs = puio.design_observer(column.reduce(), region=puio.Region(**REGION), decay=0.04, n_samples=0)
    g = obs.guarantees
    assert g.decay >= 0.04 and g.loop_decay is not None and np.isfinite(g.loop_decay)
    assert default[0].guarantees.loop_decay is None  # measured only when a decay is asked for
    # the stronger frozen guarantee gives a much slower loop (the review's 40x worse estimate)
    assert default[1] > 5 * g.loop_decay


def test_a_requested_decay_the_loop_does_not_reach_is_said(default):
    obs, measured = default
    with pytest.warns(GuaranteeWarning, match="nonlinear loop decays at"):
        assert warn_if_slower(obs, 2 * measured) == pytest.approx(measured, rel=1e-12)  # the same runs again
    with warnings.catch_warnings():
        warnings.simplefilter("error", GuaranteeWarning)
        warn_if_slower(obs, 0.5 * measured)
