"""Estimates pinned at a bound said out loud: simulate, estimate and the online estimator flag
DHAT_AT_BOUND on the same samples, warn once per run, and record dhat within its range; and starts
that keep the observer's own rule (the default dhat0 inside d_bounds)."""

import warnings

import numpy as np
import pytest

import puio
from puio.errors import ArgumentError, PlausibilityWarning
from puio.online.flags import Flag

HOLDUPS = [0.073, 0.1, 0.69, 0.1, 189.4]
BOX = dict(u=[(1.10, 1.25), (1.62, 1.76)], d=[(1.0, 1.1), (0.5, 0.5)])
U0 = [1.17, 1.69]


@pytest.fixture(scope="module")
def column():
    return puio.Column(5, 3, HOLDUPS, puio.ethanol_water())


@pytest.fixture(scope="module")
def obs(column):
    return puio.design_observer(column.reduce(), region=puio.Region(**BOX), n_samples=0)


@pytest.fixture(scope="module")
def pinned(column, obs):
    """A run whose true F (1.6) lies above the range dhat is held in."""
    assert obs.d_bounds[0, 1] < 1.6
    with warnings.catch_warnings(record=True) as seen:
        warnings.simplefilter("always")
        res = puio.simulate(
            column, obs, t_end=30.0, dt=0.01, u=U0, d=[1.6, 0.5], measurement="held", record_every=10, check_step=False
        )
    return res, [w for w in seen if issubclass(w.category, PlausibilityWarning)]


def test_simulate_flags_a_pinned_estimate_and_warns_once(obs, pinned):
    res, warned = pinned
    at = (res.info["flags"] & int(Flag.DHAT_AT_BOUND)) != 0
    # independently: the samples whose recorded F-hat or zF-hat equals a bound of its range
    lo, hi = obs.d_bounds[:, 0], obs.d_bounds[:, 1]
    on_bound = np.any(np.isclose(res.dhat, lo, rtol=1e-8, atol=0) | np.isclose(res.dhat, hi, rtol=1e-8, atol=0), axis=1)
    assert on_bound[-1] and on_bound.sum() > 0.5 * on_bound.size
    np.testing.assert_array_equal(at, on_bound)
    assert len(warned) == 1 and "DHAT_AT_BOUND" in str(warned[0].message)
    assert res.info["flag_counts"]["DHAT_AT_BOUND"] == int(at.sum())


def test_the_recorded_dhat_never_leaves_its_range(obs, pinned):
    res, _ = pinned
    assert np.all(res.dhat >= obs.d_bounds[:, 0]) and np.all(res.dhat <= obs.d_bounds[:, 1])


def test_estimate_and_the_online_estimator_agree_with_simulate(obs, pinned):
    res, _ = pinned
    with warnings.catch_warnings(record=True) as seen:
        warnings.simplefilter("always")
        est = puio.estimate(obs, res.t, res.u, res.y, xhat0=res.xhat[0], dhat0=res.dhat[0], check_step=False)
    assert sum(issubclass(w.category, PlausibilityWarning) for w in seen) == 1
    tail = slice(res.t.size // 2, None)  # after the start: both pinned the same way
    np.testing.assert_array_equal(
        est.info["flags"][tail] & int(Flag.DHAT_AT_BOUND), res.info["flags"][tail] & int(Flag.DHAT_AT_BOUND)
    )
    assert np.all(est.dhat <= obs.d_bounds[:, 1]) and np.all(est.dhat >= obs.d_bounds[:, 0])
    online = puio.OnlineEstimator(obs, res.t[0], res.u[0], res.y[0], xhat0=res.xhat[0], dhat0=res.dhat[0])
    last = None
    for k in range(1, res.t.size):
        last = online.update(res.t[k], res.u[k], res.y[k])
    assert last is not None and last.flags & int(Flag.DHAT_AT_BOUND)
    assert obs.d_bounds[0, 0] <= last.dhat[0] <= obs.d_bounds[0, 1]
    np.testing.assert_allclose(last.dhat, est.dhat[-1], rtol=1e-9)


def test_a_run_inside_the_range_is_not_flagged_and_does_not_warn(column, obs):
    with warnings.catch_warnings():
        warnings.simplefilter("error", PlausibilityWarning)
        res = puio.simulate(column, obs, t_end=5.0, dt=0.01, u=U0, d=[1.05, 0.5], check_step=False)
    assert not np.any(res.info["flags"] & int(Flag.DHAT_AT_BOUND))


@pytest.mark.parametrize("given", ["xhat0", "z0"])
def test_the_default_dhat0_is_inside_d_bounds_when_the_state_start_is_given(column, obs, given):
    x0 = column.steady_state(U0, [1.05, 0.5])
    start = {"xhat0": x0} if given == "xhat0" else {"z0": x0[obs.form.states] - obs.M @ obs.form.outputs(x0)}
    res = puio.simulate(column, obs, t_end=0.5, dt=0.01, u=U0, d=[1.05, 0.5], check_step=False, **start)
    lo, hi = obs.d_bounds[obs.unknown_index, 0], obs.d_bounds[obs.unknown_index, 1]
    assert np.all(res.dhat[0] >= lo) and np.all(res.dhat[0] <= hi)
    np.testing.assert_allclose(res.dhat[0], obs.region.centre[1][obs.unknown_index])


def test_custom_bounds_with_a_state_start_run(column):
    obs = puio.design_observer(
        column.reduce(), region=puio.Region(**BOX), n_samples=0, dhat_bounds=[(0.9, 1.2), (0.45, 0.55)]
    )
    x0 = column.steady_state(U0, [1.05, 0.5])
    res = puio.simulate(column, obs, t_end=0.5, dt=0.01, u=U0, d=[1.05, 0.5], xhat0=x0, check_step=False)
    assert np.all(np.isfinite(res.dhat))


def test_dhat_bounds_that_exclude_the_region_are_refused(column):
    with pytest.raises(ArgumentError, match="dhat_bounds.*region's d"):
        puio.design_observer(
            column.reduce(), region=puio.Region(**BOX), n_samples=0, dhat_bounds=[(1.2, 1.3), (0.45, 0.55)]
        )
