"""Noise-aware observer design (objective="h2"/"hinf"), the gain bound on Kbar itself, the
noise-to-dhat gain recomputed from the matrices, and the LPV observer's start from the measurements."""

import numpy as np
import pytest

import puio
from puio import examples as ex

NOISE = 1e-3


@pytest.fixture(scope="module")
def designs():
    sys = ex.paper()
    trace = puio.design_observer(sys, decay=0.05, radius=30.0, noise=NOISE)
    h2 = puio.design_observer(sys, decay=0.05, radius=30.0, objective="h2", noise=NOISE, gain_bound=20.0)
    return sys, trace, h2


def _dhat_std(sys, obs, seed=1):
    res = puio.simulate(sys, obs, t_end=300.0, dt=0.01, u=[0.0, 0.0], d=[0.0, 0.0], noise=NOISE, seed=seed)
    return res.dhat[res.t > 100.0].std(axis=0)


def test_h2_design_meets_its_guarantees_and_is_quieter(designs):
    sys, trace, h2 = designs
    for obs in (trace, h2):
        assert obs.decay >= 0.05 and obs.radius <= 30.0
    assert h2.guarantees.gain_norm.max() <= 20.0
    assert trace.guarantees.gain_norm.max() > 50.0  # trace(P) does not weigh the gain
    # the recomputed H2 norm is below the bound the LMIs proved
    assert h2.guarantees.noise_bound is not None
    assert h2.guarantees.noise_gain.max() <= h2.guarantees.noise_bound * (1 + 1e-6)
    # measured by simulation, independent of the Lyapunov computation: at least 1.4x less dhat noise
    s_trace, s_h2 = _dhat_std(sys, trace), _dhat_std(sys, h2)
    print(f"dhat(F) noise std: trace(P) {s_trace[0]:.3g}, h2 {s_h2[0]:.3g}, ratio {s_trace[0] / s_h2[0]:.2f}")
    assert s_trace[0] / s_h2[0] >= 1.4
    assert np.linalg.norm(s_trace) / np.linalg.norm(s_h2) >= 1.4


def test_noise_gain_predicts_the_simulated_noise(designs):
    sys, trace, h2 = designs
    for obs in (trace, h2):
        # at the centre of the box (equal weights) the frozen error system is the vertex mean
        pred = obs.noise_gain(NOISE)  # per vertex; the simulation runs between them
        measured = np.linalg.norm(_dhat_std(sys, obs, seed=4)) / np.sqrt(0.01)
        assert pred.min() * 0.7 <= measured <= pred.max() * 1.4
        np.testing.assert_allclose(obs.guarantees.noise_gain, pred, rtol=1e-9)


def test_hinf_bound_holds():
    obs = puio.design_observer(ex.paper(), decay=0.05, radius=30.0, objective="hinf", noise=NOISE)
    assert obs.guarantees.noise_bound is not None
    assert obs.noise_gain(NOISE, norm="hinf").max() <= obs.guarantees.noise_bound * (1 + 1e-3)
    # a peak gain is at least the H2 norm's white-noise level at no frequency in particular: just finite
    assert np.all(np.isfinite(obs.noise_gain(NOISE)))


def test_gain_bound_is_on_kbar_itself():
    """At decay 0.2, radius 30 the old bound (||W|| <= kappa with P >= I) was infeasible up to kappa = 1e4;
    the bound on Kbar itself is feasible at 120 (measured gain norm 88.6)."""
    obs = puio.design_observer(ex.paper(), decay=0.2, radius=30.0, gain_bound=120.0, find_max_decay=False)
    assert obs.guarantees.gain_norm.max() <= 120.0
    assert obs.decay >= 0.2


def test_noise_arguments_are_checked():
    sys = ex.paper()
    with pytest.raises(puio.ArgumentError, match="objective"):
        puio.design_observer(sys, decay=0.05, objective="h3")
    with pytest.raises(puio.ArgumentError, match="noise"):
        puio.design_observer(sys, decay=0.05, objective="h2", noise=[1e-3, 1e-3, 1e-3])
    with pytest.raises(puio.ArgumentError, match="noise"):
        puio.design_observer(sys, decay=0.05, objective="h2", noise=-1.0)
    with pytest.raises(puio.ArgumentError, match="method='lmi'"):
        puio.design_observer(sys, decay=0.05, objective="h2", method="riccati")
    # a covariance matrix is taken as such: the same as the standard deviations it has
    a = puio.design_observer(sys, decay=0.05, radius=30.0, objective="h2", noise=np.diag([1e-6, 4e-6]))
    b = puio.design_observer(sys, decay=0.05, radius=30.0, objective="h2", noise=[1e-3, 2e-3])
    np.testing.assert_allclose(a.guarantees.noise_gain, b.guarantees.noise_gain, rtol=1e-6)


def test_noise_gain_survives_save_and_load(tmp_path, designs):
    _, _, h2 = designs
    path = str(tmp_path / "h2.npz")
    h2.save(path)
    again = puio.load_observer(path)  # the noise gain is recomputed from the stored matrices
    np.testing.assert_allclose(again.guarantees.noise_gain, h2.guarantees.noise_gain, rtol=1e-12)
    assert again.guarantees.noise_bound == h2.guarantees.noise_bound


def test_nonlinear_observer_takes_the_objective():
    red = ex.paper_column().reduce()
    region = puio.Region(u=[(1.05, 1.2), (1.65, 1.8)], d=[(1.0, 1.0), (0.47, 0.47)], grid=2)
    obs = puio.design_observer(
        red, region=region, method="lmi", decay=0.02, radius=30.0, objective="h2", schedule=None, n_samples=10
    )
    assert obs.requested["objective"] == "h2"
    assert obs.decay >= 0.02
    with pytest.raises(puio.ArgumentError, match="objective"):
        puio.design_observer(red, region=region, objective="h2")  # riccati


def test_lpv_observer_starts_from_the_measurements(designs):
    """Default start: the observer's equilibrium consistent with y(0); no start-up swing on a plant at
    rest, while the paper's start (z0 = 0) swings."""
    sys, trace, _ = designs
    x0 = None  # the plant's default start: the equilibrium of the frozen model at the first inputs
    kw = dict(t_end=60.0, dt=0.01, u=[0.05, -0.05], d=[0.03, 0.0])
    default = puio.simulate(sys, trace, x0=x0, **kw)
    paper = puio.simulate(sys, trace, x0=x0, z0=np.zeros(5), **kw)
    xh0, dh0 = trace.start([0.05, -0.05], default.y[0])
    np.testing.assert_allclose(default.xhat[0], xh0, atol=1e-12)
    np.testing.assert_allclose(default.dhat[0], dh0, atol=1e-12)
    # the plant starts at its equilibrium: the start is exact, no swing at all
    assert np.abs(default.dhat - default.d).max() < 1e-6
    assert np.abs(paper.dhat - paper.d).max() > 1e-3
    # an explicit start still wins
    xh = puio.simulate(sys, trace, x0=x0, xhat0=np.full(5, 0.01), dhat0=[0.0, 0.0], **kw)
    np.testing.assert_allclose(xh.xhat[0][[0, 2, 4]], 0.01)
