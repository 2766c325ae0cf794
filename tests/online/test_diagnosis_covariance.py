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


def test_one_jacobian_gives_the_observers_and_the_measured_inputs_columns():
    """With F measured, the track's Jacobians (one evaluation in every input of d) equal the
    observer's own and :func:`input_noise_columns`'s."""
    from puio.online.diagnosis_model import input_noise_columns

    col = puio.Column(11, 6, 0.5, puio.ethanol_water())
    region = puio.Region(u=[(2.7, 2.7), (3.2, 3.2)], d=[(0.95, 1.05), (0.45, 0.55)])
    for model in (col, col.reduce([1, 3, 6, 9, 11], measured=[3, 9], output="temperature")):  # dynamic, compartment
        obs = puio.design_observer(
            model, region=region, measured=[3, 9], output="temperature", noise=SD, sample_time=H,
            process=(1e-8, 1e-5, 1e-7), unknown_inputs=("zF",), n_samples=0,
        )  # fmt: skip
        u, d = np.array([2.71, 3.19]), np.array([1.02, 0.48])
        x = obs.form.full_state(col.steady_state(u, d), u, d) + 1e-3
        Abar, Cbar, Bi, Di = CovarianceTrack(obs, W, {"F": FLOW}).jacobians(x, u, d)
        A_ref, C_ref = obs.form.jacobians(x, u, d)
        Bi_ref, Di_ref = input_noise_columns(obs, x, u, d, A_ref.shape[0])
        for got, ref in ((Abar, A_ref), (Cbar, C_ref), (Bi, Bi_ref), (Di, Di_ref)):
            np.testing.assert_allclose(got, ref, rtol=1e-12, atol=1e-14 * max(1.0, np.abs(ref).max()))


def test_a_growing_covariance_gives_the_window_mean_of_the_stacked_linear_model(setup):
    """From ``P = 0`` (an error known exactly), the window's ``V`` equals the covariance of the mean of
    ``e_i = Cbar xi_i + v_i + Di n_i``, ``xi_{i+1} = Ad xi_i + Bd v_i + Bdi n_i + w_i``, built as one
    linear map of every noise of the window (an independent computation of the same model)."""
    obs, u, d, x = setup
    track = CovarianceTrack(obs, W, {"F": FLOW}, np.array([1e-4]))
    lin = track._linearised(x, u, d, np.ones(1))
    Ad, Bd, Bdi, Di, C, D, extra = lin
    na, p, m = Ad.shape[0], C.shape[0], Bdi.shape[1]
    Qd = D - Bd @ track.cov @ Bd.T - Bdi @ track.input_cov @ Bdi.T  # the process noise's part of D
    # the noises of the window, stacked: v_0..v_{W-1} (p each), n_0.. (m each), w_0.. (na each)
    sizes = [p] * W + [m] * W + [na] * W
    off = np.cumsum([0, *sizes])
    cov = sla.block_diag(*([track.cov] * W + [track.input_cov] * W + [Qd] * W))
    mean_map = np.zeros((p, off[-1]))
    xi = np.zeros((na, off[-1]))  # xi_i as a map of the noises (xi_0 = 0)
    for i in range(W):
        e = C @ xi
        e[:, off[i] : off[i + 1]] += np.eye(p)
        e[:, off[W + i] : off[W + i + 1]] += Di
        mean_map += e / W
        xi = Ad @ xi
        xi[:, off[i] : off[i + 1]] += Bd
        xi[:, off[W + i] : off[W + i + 1]] += Bdi
        xi[:, off[2 * W + i] : off[2 * W + i + 1]] += np.eye(na)
    track.P = np.zeros((na, na))
    V = track._window(lin)
    np.testing.assert_allclose(V, mean_map @ cov @ mean_map.T + extra, rtol=1e-9, atol=1e-15)
    np.testing.assert_allclose(track.P, xi @ cov @ xi.T, rtol=1e-9, atol=1e-15 * np.abs(D).max())
