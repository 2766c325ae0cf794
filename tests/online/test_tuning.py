"""Tuning from data: the intensities chosen by the innovations' likelihood give an F estimate close
to the best a grid chosen with knowledge of the truth gives; the pieces (innovations, the Ljung–Box
test, the noise estimate) against independent computations."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy import stats

import puio
from puio.online.historian import prepare
from puio.online.tuning import innovations, ljung_box, noise_from_data, tune

U0 = [2.70629, 3.20629]
NOISE = 1e-3
Q_F = (1e-6, 1e-5, 1e-4, 1e-3, 1e-2)
FIXED = dict(q_x=(1e-8,), q_zF=(1e-8,))


@pytest.fixture(scope="module")
def case():
    """An 11-tray column (the plant and the observer's model), three composition sensors sampled
    every 0.5 min with noise 1e-3, a +5 % step of F at 40 min."""
    col = puio.Column(11, 6, 0.5, puio.ConstantVolatility(1.5))
    sensors = [int(s) for s in puio.sensor_layout(col, U0, [1.0, 0.5], n_sensors=3, noise=NOISE).trays]
    run = puio.simulate(
        col, None, t_end=150.0, dt=0.01, u=U0, d=lambda t: [1.0 if t < 40 else 1.05, 0.5], record_every=50
    )
    y = run.x[:, np.array(sensors) - 1] + NOISE * np.random.default_rng(1).standard_normal((run.t.size, 3))
    region = puio.Region(
        u=[(U0[0] - 0.05, U0[0] + 0.05), (U0[1] - 0.05, U0[1] + 0.05)], d=[(0.95, 1.1), (0.45, 0.55)], grid=2
    )
    return col, sensors, run, y, region


def f_rms(obs, run, y):
    est = puio.estimate(obs, run.t, run.u, y)
    after = run.t >= 15.0
    return float(np.sqrt(np.mean((est.dhat[after, 0] - run.d[after, 0]) ** 2)))


@pytest.fixture(scope="module")
def tuned(case):
    col, sensors, run, y, region = case
    return tune(
        col, run.t, run.u, y, region=region, noise=NOISE, measured=sensors, grid=dict(FIXED, q_F=Q_F), n_samples=0
    )


def test_tuned_q_F_is_within_1_3_of_the_best_known_with_the_truth(case, tuned):
    col, sensors, run, y, region = case
    oracle = {}
    for qF in Q_F:
        obs = puio.design_observer(
            col, region=region, measured=sensors, noise=NOISE, sample_time=0.5, process=(1e-8, qF, 1e-8), n_samples=0
        )
        oracle[qF] = f_rms(obs, run, y)
    assert tuned.process[0] == 1e-8 and tuned.process[1] in Q_F
    assert f_rms(tuned.observer, run, y) <= 1.3 * min(oracle.values()), (tuned.process, oracle)
    assert tuned.sample_time == pytest.approx(0.5)  # taken from the data
    assert tuned.observer.requested["process"].tolist() == list(tuned.process)


def test_the_table_is_the_likelihood_of_the_innovations(case, tuned):
    col, sensors, run, y, region = case
    assert 3 <= len(tuned.table) <= len(Q_F)  # the walk from the middle of the grid stops at the peak
    best = min(tuned.table, key=lambda r: r["nll"])
    assert (best["q_x"], best["q_F"], best["q_zF"]) == tuned.process
    e = innovations(tuned.observer, run.t, run.u, y)[run.t >= 15.0]  # skip: a tenth of 150 min
    S = e.T @ e / e.shape[0]
    nll = 0.5 * (np.log(np.linalg.det(S)) + 3 * (1 + np.log(2 * np.pi)))
    assert best["nll"] == pytest.approx(nll, abs=1e-6)  # designed on the region's slice: the same gains
    np.testing.assert_allclose(best["innovation_std"], e.std(axis=0), rtol=1e-5)
    assert "| q_x | q_F |" in tuned.format_table() and "Tuning(process=" in repr(tuned)


def test_the_stated_noise_is_checked(case, tuned):
    col, sensors, run, y, region = case
    np.testing.assert_allclose(tuned.noise["from_data"], NOISE, rtol=0.25)
    assert tuned.noise["consistent"].all()
    wrong = tune(
        col,
        run.t,
        run.u,
        y,
        region=region,
        noise=10 * NOISE,
        measured=sensors,
        grid=dict(FIXED, q_F=(1e-4,)),
        n_samples=0,
    )
    assert not wrong.noise["consistent"].any()


def test_innovations_are_predictions_before_the_reading(case, tuned):
    """The prediction at t_k is the estimate at t_k with y_k not yet seen (y_{k-1} still held)."""
    col, sensors, run, y, region = case
    obs = tuned.observer
    assert np.abs(obs.M).max() > 0  # a direct term of the reading: the case the correction is for
    t, u = run.t[:41], run.u[:41]
    e = innovations(obs, t, u, y[:41])
    for k in (5, 20, 40):
        yk = y[: k + 1].copy()
        yk[k] = yk[k - 1]
        xk = puio.estimate(obs, t[: k + 1], u[: k + 1], yk).xhat[-1]
        np.testing.assert_allclose(e[k], y[k] - xk[np.array(sensors) - 1], atol=1e-12)
    assert np.isnan(e[0]).all()


def test_samples_with_defects_can_be_tuned_on(case):
    col, sensors, run, y, region = case
    y = y.copy()
    y[30, 1] = np.nan
    t = run.t.copy()
    t[1:] += np.random.default_rng(2).uniform(-1, 1, t.size - 1) / 60.0  # ±1 s jitter
    s = prepare(t, run.u, y)
    res = tune(col, s, region=region, noise=NOISE, measured=sensors, grid=dict(FIXED, q_F=(1e-4,)), n_samples=0)
    assert res.process == (1e-8, 1e-4, 1e-8) and np.isfinite(res.table[0]["nll"])


def test_ljung_box_against_its_formula_and_its_null_distribution():
    rng = np.random.default_rng(3)
    x = rng.standard_normal(200)
    c = x - x.mean()
    r = np.array([np.sum(c[k:] * c[:-k]) for k in range(1, 11)]) / np.sum(c * c)
    q = 200 * 202 * np.sum(r**2 / (200 - np.arange(1, 11)))
    out = ljung_box(x, lags=10)
    assert out["Q"][0] == pytest.approx(q) and out["p_value"][0] == pytest.approx(stats.chi2.sf(q, 10))
    p = np.array([ljung_box(rng.standard_normal(500))["p_value"][0] for _ in range(300)])
    assert 0.02 < np.mean(p < 0.05) < 0.09  # white noise: rejected about 5 % of the time
    ar = np.zeros(500)
    for k in range(1, 500):
        ar[k] = 0.5 * ar[k - 1] + rng.standard_normal()
    assert ljung_box(ar)["p_value"][0] < 1e-6


def test_noise_from_data_on_a_smooth_signal():
    t = np.linspace(0, 100, 2000)
    y = np.c_[np.sin(t / 10), 0.5 * np.cos(t / 7)] + np.random.default_rng(4).standard_normal((2000, 2)) * [0.01, 0.02]
    y[100, 0] = np.nan
    np.testing.assert_allclose(noise_from_data(y), [0.01, 0.02], rtol=0.1)


def test_bad_arguments(case, tuned):
    col, sensors, run, y, region = case
    with pytest.raises(puio.ArgumentError, match="`region` and `noise`"):
        tune(col, run.t, run.u, y, measured=sensors)
    with pytest.raises(puio.ArgumentError, match="`grid` keys"):
        tune(col, run.t, run.u, y, region=region, noise=NOISE, measured=sensors, grid={"q_y": (1.0,)})
    with pytest.raises(puio.ArgumentError, match=r"`grid\['q_F'\]` must hold intensities >= 0"):
        tune(col, run.t, run.u, y, region=region, noise=NOISE, measured=sensors, grid={"q_F": (-1.0,)})
    with pytest.raises(puio.ArgumentError, match="`skip`"):
        tune(col, run.t, run.u, y, region=region, noise=NOISE, measured=sensors, skip=1e4)
    lmi = dataclasses.replace(tuned.observer, requested=dict(tuned.observer.requested, method="lmi"))
    with pytest.raises(puio.ArgumentError, match="method='riccati'"):
        tune(lmi, run.t, run.u, y)


def test_a_designed_observer_is_retuned_with_its_own_options(case, tuned):
    col, sensors, run, y, region = case
    again = tune(tuned.observer, run.t, run.u, y, grid=dict(FIXED, q_F=(1e-3,)), n_samples=0)
    assert again.process == (1e-8, 1e-3, 1e-8)
    assert again.observer.measured == sensors and again.observer.region == region
    np.testing.assert_array_equal(again.observer.d_bounds, tuned.observer.d_bounds)


@pytest.mark.parametrize("search", ["coordinate", "sweep", "grid"])
def test_every_search_finds_the_peak_of_a_one_peaked_likelihood(search):
    from puio.online import tuning

    grid = dict(q_x=(1e-8, 1e-6, 1e-4), q_F=(1e-7, 1e-6, 1e-5, 1e-4, 1e-3, 1e-2, 1e-1), q_zF=(1e-8, 1e-6, 1e-4))
    tried = []

    def score(q):
        tried.append(q)
        lx, lf, lz = np.log10(q)
        return (lx + 8) ** 2 + (lf + 2) ** 2 + 0.5 * (lz + 6) ** 2 + 0.3 * (lf + 2) * (lx + 8)

    assert tuning._search(score, grid, search, None) == (1e-8, 1e-2, 1e-6)
    if search == "coordinate":
        assert len(set(tried)) < 3 * 7 * 3 // 4  # far fewer designs than the full grid


def test_an_observer_given_the_feed_flow_is_tuned_on_its_recorded_flow(case):
    col, sensors, run, y, region = case
    obs = puio.design_observer(
        col, region=region, measured=sensors, noise=NOISE, sample_time=0.5, n_samples=0, unknown_inputs=("zF",)
    )
    res = tune(obs, run.t, run.u, y, d=run.d[:, :1], grid=dict(FIXED, q_F=(1e-4,)), n_samples=0)
    assert res.observer.unknown_inputs == ("zF",) and np.isfinite(res.table[0]["nll"])
    e = innovations(res.observer, run.t, run.u, y, d=run.d[:, :1])
    assert np.nanstd(e, axis=0).max() < 3 * NOISE  # the metered flow was used: the predictions follow the step
