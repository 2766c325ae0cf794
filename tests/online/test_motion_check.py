"""The unknown inputs' steady motion and the window test: the innovations' mean that
``motion_check`` predicts from the observer's frozen error dynamics is the one a noise-free
simulation of the nonlinear column shows under a ramp of zF; and on the well-separated preset
(F metered, zF unknown), where a front crosses a sensor within a change of zF of 0.004, the state
intensity the observer is designed with decides whether zF moving slowly through the region
raises alarms (the innovations' model blended where the estimated profile is)."""

import numpy as np
import pytest

import puio
from puio.errors import ArgumentError
from puio.online import diagnosis as D
from puio.online.motion_check import motion_check

SD, H, FLOW = 0.05, 0.5, 0.002


def test_the_innovations_mean_under_a_ramp_is_the_one_the_frozen_error_dynamics_predict():
    col = puio.Column(11, 6, 0.5, puio.ethanol_water())
    u0 = [2.7, 3.2]
    region = puio.Region(u=[(2.7, 2.7), (3.2, 3.2)], d=[(0.95, 1.05), (0.45, 0.55)])
    obs = puio.design_observer(
        col, region=region, measured=[3, 8, 10], output="temperature", noise=SD, sample_time=H,
        process=(1e-8, 1e-5, 1e-7), unknown_inputs=("zF",), n_samples=0,
    )  # fmt: skip
    r = 2e-4
    check = motion_check(obs, {"zF": r}, points=11)
    dt = 0.05
    t = np.arange(0.0, 200.0 + dt / 2, dt)
    d = np.column_stack([np.full(t.size, 1.0), 0.48 + r * t])  # to zF = 0.52, a node of the grid
    res = puio.simulate(col, obs, t_end=200.0, dt=dt, u=u0, d=d, noise=0.0, measurement="held", record_every=10)
    est = puio.estimate(obs, res.t, res.u, res.y, d=res.d[:, [0]])
    e = D.innovations(obs, est.xhat, res.y)[res.t >= 190.0].mean(axis=0)
    g = int(np.argmin(np.abs(check.d - [1.0, 0.52]).sum(axis=1)))
    np.testing.assert_allclose(check.mean[g, 0], e, rtol=0.1, atol=1e-4)
    assert np.abs(e).max() > 5e-3  # a mean the test could miss only if the prediction were wrong
    # twice the rate: twice the mean, four times the noncentrality
    twice = motion_check(obs, {"zF": 2 * r}, points=11)
    np.testing.assert_allclose(twice.noncentrality, 4 * check.noncentrality, rtol=1e-9)
    with pytest.raises(ArgumentError, match="rate"):
        motion_check(obs, {"F": 1e-4})  # F is measured: its motion is no lag
    with pytest.raises(ArgumentError, match="rate"):
        motion_check(obs, -1.0)


@pytest.fixture(scope="module")
def separated():
    s = puio.examples.ethanol_water_column()
    u, d = np.asarray(s.u), np.asarray(s.d)
    region = puio.Region(u=[(u[0], u[0]), (u[1], u[1])], d=[(d[0] - 0.02, d[0] + 0.02), (d[1] - 0.02, d[1] + 0.02)])
    return s, region


def _alarms(separated, q_x):
    """Alarms of the main observer (no members) on 1000 fault-free min with F and zF moving slowly
    (zF across the front at tray 13, +-0.008 at a period of 610 min: at most 8.2e-5 per min)."""
    s, region = separated
    obs = puio.design_observer(
        s.column, region=region, measured=[13, 19, 21, 24, 26], output="temperature", noise=SD, sample_time=H,
        process=(q_x, 1e-2, 1e-7), unknown_inputs=s.unknown_inputs, n_samples=0,
    )  # fmt: skip
    bank = puio.ObserverBank(obs, (None,) * 5, ("main only",) * 5, {"F": FLOW}, model_points=21)
    dt, t_end = 0.025, 1000.0
    t = np.arange(0.0, t_end + dt / 2, dt)
    d0 = np.asarray(s.d)
    d = np.column_stack([d0[0] + 0.008 * np.sin(2 * np.pi * t / 470), d0[1] - 0.008 * np.sin(2 * np.pi * t / 610)])
    res = puio.simulate(
        s.column, obs, t_end=t_end, dt=dt, u=s.u, d=d, noise=SD, seed=1, measurement="held", record_every=20,
        input_noise={"F": FLOW},
    )  # fmt: skip
    dg = puio.diagnose(bank, res.t, res.u, res.y, d=res.dhat[:, [0]])
    return obs, dg


@pytest.mark.filterwarnings("ignore::puio.errors.PlausibilityWarning")
def test_slow_motion_of_the_unknown_input_raises_no_alarm_when_the_states_are_corrected_directly(separated):
    rate = {"zF": 0.008 * 2 * np.pi / 610}
    obs, dg = _alarms(separated, 1e-4)
    assert len(dg.alarms) <= 1, dg
    assert motion_check(obs, rate, input_noise={"F": FLOW}).worst[1] < 1.0
    # the same run with the states' intensity 1e-8: the front's position is corrected only through
    # zF-hat, its error decays with a time constant of hundreds of minutes where the front crosses
    # tray 13, and the stationary first-order model says the windows there would alarm; the test's
    # covariance, tracked along the run at the estimate (it grew while the front sat between the
    # sensors), expects those innovations: the grid model's stationary covariance gave 3 alarms here
    obs, dg = _alarms(separated, 1e-8)
    assert len(dg.alarms) <= 1, dg
    worst = motion_check(obs, rate, input_noise={"F": FLOW}).worst
    assert worst[1] > 5.0 and abs(worst[0][1] - 0.196) < 0.003, worst


def test_a_bank_told_the_motion_takes_its_mean_into_the_test_covariance(tmp_path):
    """``ObserverBank(motion=rate)``: every node's window covariance is the one without motion plus
    ``mu mu^T``, ``mu`` the mean ``motion_check`` predicts at that rate there; so a window whose
    mean is ``mu`` has a statistic ``lambda / (1 + lambda)`` below one instead of ``lambda``."""
    col = puio.Column(11, 6, 0.5, puio.ethanol_water())
    region = puio.Region(u=[(2.7, 2.7), (3.2, 3.2)], d=[(0.95, 1.05), (0.45, 0.55)])
    kw = dict(
        region=region, measured=[8, 9, 10, 11], output="temperature", noise=SD, sample_time=H,
        process=(1e-8, 1e-5, 1e-7), unknown_inputs=("zF",), n_samples=0,
    )  # fmt: skip
    plain = puio.ObserverBank.design(col, **kw)
    told = puio.ObserverBank(plain.main, plain.members, plain.reasons, motion={"zF": 2e-4})
    check = motion_check(plain.main, {"zF": 2e-4}, points=3)
    mid = int(np.argmin(np.abs(check.d - [1.0, 0.5]).sum(axis=1)))
    V0, V1 = plain.models(10)[0].V[0], told.models(10)[0].V[0]
    mu = check.mean[mid, 0]
    np.testing.assert_allclose(V1 - V0, np.outer(mu, mu), rtol=1e-6, atol=1e-12 * np.abs(V0).max())
    lam = float(mu @ np.linalg.solve(V0, mu))
    assert lam > 0.1
    assert float(mu @ np.linalg.solve(V1, mu)) == pytest.approx(lam / (1 + lam), rel=1e-6)
    with pytest.raises(ArgumentError, match="motion"):
        puio.ObserverBank(plain.main, plain.members, plain.reasons, motion={"F": 1e-3})
    # a saved bank keeps what its test's model is made of
    told = puio.ObserverBank(plain.main, plain.members, plain.reasons, model_points=5, motion={"zF": 2e-4})
    puio.save(told, tmp_path / "bank.npz")
    back = puio.load(tmp_path / "bank.npz")
    assert (back.model_points, back.motion) == (5, {"zF": 2e-4})
