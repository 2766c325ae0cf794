"""The standard deviations of the estimates: the Lyapunov covariance is the design's Riccati
solution for a Kalman gain, and a Monte Carlo over noise seeds covers the truth as a 2-sigma band
should (a cheaper version of the benchmark's 200 seeds)."""

import numpy as np
from online_setup import D0, U0, region

import puio
from puio.observers.riccati import riccati_gain
from puio.online.uncertainty import error_variances

Q = (1e-8, 1e-5, 1e-7)  # the process intensities of the design and of the simulated truth
H, SD = 0.5, 0.05


def test_the_covariance_of_a_kalman_gain_is_its_riccati_solution(ew):
    obs = puio.design_observer(
        ew,
        region=region(),
        measured=[3, 8, 10],
        output="temperature",
        noise=SD,
        sample_time=H,
        process=Q,
        decay=0.0,
        schedule=None,
        n_samples=0,
    )
    var = error_variances(obs)
    u, d = obs.region.centre
    x = ew.steady_state(u, d)
    A, C = obs.form.jacobians(x, u, d)
    n = obs.n_observer_states
    _, S = riccati_gain(A, C, np.diag(np.r_[np.full(n, Q[0]), Q[1:]]), np.diag(np.full(3, SD**2 * H)), 0.0)
    np.testing.assert_allclose(var.d[0], np.diag(S)[n:], rtol=1e-6)
    np.testing.assert_allclose(var.x[0], np.diag(S)[:n], rtol=1e-6)


def test_a_two_sigma_band_covers_the_truth(ew):
    obs = puio.design_observer(
        ew,
        region=region(w=0.05),
        measured=[3, 8, 10],
        output="temperature",
        noise=SD,
        sample_time=H,
        process=Q,
        n_samples=0,
    )
    dt, t_end = 0.05, 90.0
    n, every = int(round(t_end / dt)), int(round(H / dt))
    inside2, inside1 = [], []
    for seed in range(6):
        rng = np.random.default_rng(seed)
        ns = n // every  # F and zF random walks of the design's intensities, held over each sample
        F = D0[0] + np.r_[0, np.cumsum(rng.standard_normal(ns) * np.sqrt(Q[1] * H))]
        z = D0[1] + np.r_[0, np.cumsum(rng.standard_normal(ns) * np.sqrt(Q[2] * H))]
        d = np.column_stack([np.repeat(F, every)[: n + 1], np.repeat(z, every)[: n + 1]])
        plant = puio.simulate(ew, t_end=t_end, dt=dt, u=U0, d=d, record_every=every)
        T = ew.vle.bubble_point(plant.x[:, [2, 7, 9]].ravel()).reshape(-1, 3)
        y = T + SD * rng.standard_normal(T.shape)
        est = puio.OnlineEstimator(obs, plant.t[0], U0, y[0], xhat0=plant.x[0], dhat0=D0)
        late = plant.t[1:] >= 30.0
        errs, stds = [], []
        for k in range(1, plant.t.size):
            e = est.update(plant.t[k], U0, y[k])
            errs.append(abs(e.dhat[0] - plant.d[k, 0]))
            stds.append(e.dhat_std[0])
        errs, stds = np.array(errs)[late], np.array(stds)[late]
        inside2.append(np.mean(errs <= 2 * stds))
        inside1.append(np.mean(errs <= stds))
    # 95 % and 68 % for Gaussian errors of the stated variance; 6 seeds of 120 correlated samples each
    assert 0.85 <= np.mean(inside2) <= 0.995, np.mean(inside2)
    assert 0.50 <= np.mean(inside1) <= 0.85, np.mean(inside1)


def test_the_variances_are_computed_once_per_observer_and_noise(ew, monkeypatch):
    import puio.online.uncertainty as unc

    obs = puio.design_observer(
        ew, region=region(), measured=[3, 8, 10], output="temperature", noise=SD, sample_time=H, process=Q, n_samples=0
    )
    calls = []
    compute = unc._compute
    monkeypatch.setattr(unc, "_compute", lambda *a: calls.append(1) or compute(*a))
    first = error_variances(obs)
    assert error_variances(obs) is first and len(calls) == 1
    # a fresh computation (the module's cache emptied) gives the same variances, so the same stds
    unc._CACHE.clear()
    fresh = error_variances(obs)
    assert len(calls) == 2 and fresh is not first
    for a, b in ((first.x, fresh.x), (first.d, fresh.d)):
        np.testing.assert_array_equal(a, b)
    w = np.full(first.x.shape[0], 1.0 / first.x.shape[0])
    np.testing.assert_array_equal(first.std(w)[1], fresh.std(w)[1])
    # another stated noise is another entry, and the cached arrays cannot be changed by a caller
    other = error_variances(obs, noise=2 * SD)
    assert len(calls) == 3 and np.all(other.d > first.d)
    assert not first.x.flags.writeable
