"""The innovation model blended over the region's d: on the well-separated preset (F metered, zF
unknown) a change of zF of 1e-4 moves the readings by many noise standard deviations, so the
window covariance at the middle of d does not hold at the region's corners. With the model
blended by the estimate of d per window, the fault-free statistic's mean at a corner is the one
at the middle; with the middle's model alone it is about 30 % higher."""

import numpy as np
import pytest
from scipy.interpolate import RegularGridInterpolator

import puio
from puio.online import diagnosis as D
from puio.online.diagnosis_model import innovation_model

SD, H, W, FLOW = 0.05, 0.5, 10, 0.002


@pytest.fixture(scope="module")
def setup():
    s = puio.examples.ethanol_water_column()
    u, d = np.asarray(s.u), np.asarray(s.d)
    region = puio.Region(u=[(u[0], u[0]), (u[1], u[1])], d=[(d[0] - 0.02, d[0] + 0.02), (d[1] - 0.02, d[1] + 0.02)])
    obs = puio.design_observer(
        s.column, region=region, measured=[13, 19, 21, 24, 26], output="temperature", noise=SD, sample_time=H,
        process=(1e-8, 1e-2, 1e-7), unknown_inputs=s.unknown_inputs, n_samples=0,
    )  # fmt: skip
    return s, obs, innovation_model(obs, W, input_noise={"F": FLOW})


def statistics(setup, d, seed):
    """Window statistics of a fault-free 1500-min run at a fixed ``d``: blended and middle-of-d."""
    s, obs, model = setup
    res = puio.simulate(
        s.column, obs, t_end=1500.0, dt=0.05, u=s.u, d=d, noise=SD, seed=seed, measurement="held",
        record_every=10, input_noise={"F": FLOW},
    )  # fmt: skip
    est = puio.estimate(obs, res.t, res.u, res.y, d=res.dhat[:, [0]])
    e = D.innovations(obs, est.xhat, res.y)
    starts = np.arange(120, e.shape[0] - W, W)  # after the start transient
    m = D.window_means(e, starts, W)
    dfull = D.full_d(obs, est.dhat)
    blended = D.window_statistics(model, est.weights, m, starts, W, dfull)
    middle = D.window_statistics(model, est.weights, m, starts, W)
    # the blend, independently: the window covariance interpolated over the d grid by scipy
    idx = starts[:, None] + np.arange(W)[None, :]
    grid = model.grid_V[:, 0].reshape(*(a.size for a in model.d_axes), *model.V.shape[1:])
    V = RegularGridInterpolator(model.d_axes, grid)(dfull[idx].mean(axis=1))
    np.testing.assert_allclose(blended, np.einsum("ka,kab,kb->k", m, np.linalg.inv(V), m), rtol=1e-9)
    return blended.mean(), middle.mean()


def test_the_blended_model_holds_at_a_corner_of_the_region_where_the_middle_one_does_not(setup):
    centre_b, centre_m = statistics(setup, [1.0, 0.2], 3)
    assert abs(centre_b / centre_m - 1) < 0.1  # at the middle both models are (about) the same
    corner_b, corner_m = statistics(setup, [1.015, 0.185], 3)
    assert abs(corner_b / centre_b - 1) < 0.1, (corner_b, centre_b)
    assert corner_m / centre_m - 1 > 0.2, (corner_m, centre_m)  # the middle's model alone: off
