"""The innovations' covariance tracked along a run (``CovarianceTrack``): at a fixed estimate it is
the grid model's stationary covariance (an independent implementation of the same first-order
model), its recursion is the analytic sum of the error's driving terms, and a
gain that does not stabilise the linearisation leaves the grid model's covariance."""

import numpy as np
import pytest
import scipy.linalg as sla

import puio
from puio.online.diagnosis_covariance import CovarianceTrack
from puio.online.diagnosis_model import innovation_model

SD, H, W, FLOW = 0.05, 0.5, 10, 0.002


@pytest.fixture(scope="module")
def setup():
    col = puio.Column(11, 6, 0.5, puio.ethanol_water())
    region = puio.Region(u=[(2.7, 2.7), (3.2, 3.2)], d=[(0.95, 1.05), (0.45, 0.55)])
    obs = puio.design_observer(
        col, region=region, measured=[8, 9, 10, 11], output="temperature", noise=SD, sample_time=H,
        process=(1e-8, 1e-5, 1e-7), unknown_inputs=("zF",), n_samples=0,
    )  # fmt: skip
    u, d = np.array([2.7, 3.2]), np.array([1.0, 0.5])
    x = col.steady_state(u, d)
    return obs, u, d, np.asarray(x, dtype=float)


def _run(track, x, u, d, k, fallback=None):
    T = k * W
    starts = np.arange(k) * W
    fb = np.zeros((k, 4, 4)) if fallback is None else fallback
    return track.windows(np.tile(x, (T, 1)), np.tile(u, (T, 1)), np.tile(d, (T, 1)), np.ones((T, 1)), starts, fb)


def test_at_a_fixed_estimate_it_is_the_grid_models_stationary_covariance(setup):
    obs, u, d, x = setup
    model = innovation_model(obs, W, input_noise={"F": FLOW})  # the middle of d is the steady state's
    for motion in (None, np.array([2e-4])):
        track = CovarianceTrack(obs, W, {"F": FLOW}, motion)
        V = _run(track, x, u, d, 3)
        ref = model.V[0]
        if motion is not None:
            ref = innovation_model(obs, W, input_noise={"F": FLOW}, motion=motion).V[0]
            assert not np.allclose(ref, model.V[0], rtol=1e-3)  # the motion's mean counts
        for Vk in V:  # P starts stationary and stays so; the trapezoid's Qd, against the exact one
            np.testing.assert_allclose(Vk, ref, rtol=2e-3, atol=1e-4 * np.abs(ref).max())


def test_the_recursion_is_the_sum_of_the_driving_terms(setup):
    obs, u, d, x = setup
    track = CovarianceTrack(obs, W, {"F": FLOW})
    lin = track._linearised(x, u, d, np.ones(1))
    Ad, D = lin[0], lin[5]
    track.P = np.zeros_like(Ad)  # an error known exactly at the start
    k = 4
    V = _run(track, x, u, d, k)
    # after n samples P = sum_{j<n} Ad^j D Ad^jT = X - Ad^n X Ad^nT, X the stationary covariance
    X = sla.solve_discrete_lyapunov(Ad, D)
    An = np.linalg.matrix_power(Ad, k * W)  # P was given, so the first window propagates it too
    expect = X - An @ X @ An.T
    np.testing.assert_allclose(track.P, expect, rtol=1e-6, atol=1e-14 * np.abs(X).max())
    assert np.all(np.diff([np.trace(v) for v in V]) > 0)  # the covariance grows towards the stationary one


def test_where_the_gain_does_not_stabilise_the_linearisation_the_grid_model_serves(setup):
    obs, u, d, x = setup
    track = CovarianceTrack(obs, W)
    # every gain zero: the augmented error's unknown-input integrator is not corrected (A_e not Hurwitz)
    track._gains = np.zeros_like(track._gains)
    fallback = np.tile(np.eye(4), (2, 1, 1)) * 7.0
    np.testing.assert_array_equal(_run(track, x, u, d, 2, fallback), fallback)
    assert track.P is None  # held: never started
