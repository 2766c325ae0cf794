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


def _run(track, x, u, d, k):
    T = k * W
    starts = np.arange(k) * W

    def no_fallback(idx):
        raise AssertionError(f"windows {idx} fell back to the grid model")

    tile = [np.tile(a, (T, 1)) for a in (x, u, d)]
    return track.windows(np.arange(T) * H, *tile, np.ones((T, 1)), starts, no_fallback)


@pytest.mark.parametrize("q_x", [1e-8, 1e-4])  # 1e-4: fast modes, |lambda| h >> 1
def test_at_a_fixed_estimate_it_is_the_grid_models_stationary_covariance(setup, q_x):
    obs, u, d, x = setup
    if q_x != 1e-8:
        obs = puio.design_observer(
            obs.column, region=obs.region, measured=[8, 9, 10, 11], output="temperature", noise=SD,
            sample_time=H, process=(q_x, 1e-5, 1e-7), unknown_inputs=("zF",), n_samples=0,
        )  # fmt: skip
    model = innovation_model(obs, W, input_noise={"F": FLOW})  # the middle of d is the steady state's
    for motion in (None, np.array([2e-4])):
        track = CovarianceTrack(obs, W, {"F": FLOW}, motion)
        V = _run(track, x, u, d, 3)
        ref = model.V[0]
        if motion is not None:
            ref = innovation_model(obs, W, input_noise={"F": FLOW}, motion=motion).V[0]
            assert not np.allclose(ref, model.V[0], rtol=1e-3)  # the motion's mean counts
        for Vk in V:  # P starts stationary and stays so
            np.testing.assert_allclose(Vk, ref, rtol=1e-7, atol=1e-9 * np.abs(ref).max())


def test_the_recursion_is_the_sum_of_the_driving_terms(setup):
    obs, u, d, x = setup
    track = CovarianceTrack(obs, W, {"F": FLOW})
    lin = track._linearised(x, u, d, np.ones(1))
    Ad, D = lin.Ad, lin.D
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
    # two nodes: the observer's gain, and no gain (the unknown input's integrator then uncorrected:
    # A_e not Hurwitz); the windows run on the first, the second, a blend, the first
    track._gains = np.concatenate([track._gains, np.zeros_like(track._gains)])
    weights = np.repeat([[1.0, 0.0], [0.0, 1.0], [0.5, 0.5], [1.0, 0.0]], W, axis=0)
    T = weights.shape[0]
    asked: list = []

    def grid(idx):
        asked.append(idx.tolist())
        return np.full((idx.size, 4, 4), 7.0)

    V = track.windows(
        np.arange(T) * H, np.tile(x, (T, 1)), np.tile(u, (T, 1)), np.tile(d, (T, 1)), weights, np.arange(4) * W, grid
    )
    assert asked == [[1]]  # only the window without a gain takes the grid's covariance
    np.testing.assert_array_equal(V[1], np.full((4, 4), 7.0))
    # the others are the tracked ones; over the second window P runs on as over a gap, with the next
    # window's linearisation (the blend's)
    ref = CovarianceTrack(obs, W)
    full, half = (ref._linearised(x, u, d, np.array([g])) for g in (1.0, 0.5))
    ref.P = sla.solve_discrete_lyapunov(full.Ad, full.D)
    V_ref = [ref._window(full)]
    P = ref.P
    for _ in range(W):
        P = half.Ad @ P @ half.Ad.T + half.D
    ref.P = P
    V_ref += [ref._window(half), ref._window(full)]
    np.testing.assert_allclose(V[[0, 2, 3]], np.array(V_ref), rtol=1e-10)
    np.testing.assert_allclose(track.P, ref.P, rtol=1e-10)


def test_a_reading_of_a_measured_input_moves_the_error_as_the_compiled_observer_does():
    """A flowmeter's error over one period, against the compiled observer stepped by ``estimate``: on a
    compartment model whose sensor trays are eliminated, the reading enters the correction too
    (``Bi - Kbar Di``), not only the model."""
    col = puio.Column(11, 6, 0.5, puio.ethanol_water())
    region = puio.Region(u=[(2.7, 2.7), (3.2, 3.2)], d=[(0.95, 1.05), (0.45, 0.55)])
    model = col.reduce([1, 6, 11], measured=[3, 9], output="temperature")
    obs = puio.design_observer(
        model, region=region, measured=[3, 9], output="temperature", noise=SD, sample_time=H,
        process=(1e-8, 1e-5, 1e-7), unknown_inputs=("zF",), n_samples=0,
    )  # fmt: skip
    u, d = np.array([2.7, 3.2]), np.array([1.0, 0.5])
    x = obs.form.full_state(col.steady_state(u, d), u, d)
    y = obs.form.outputs(x)
    delta = 1e-4  # the reading's error, held over the period
    res = puio.estimate(
        obs, np.arange(3) * H, np.tile(u, (3, 1)), np.tile(y, (3, 1)), d=np.full((3, 1), d[0] + delta),
        xhat0=x, dhat0=[d[1]], missing="skip",
    )  # fmt: skip
    s = obs.form.states
    xi = np.r_[x[s] - res.xhat[1][s], d[1] - res.dhat[1, 1]] / delta
    Bdi = CovarianceTrack(obs, W, {"F": FLOW})._linearised(x, u, d, np.ones(1)).Bdi[:, 0]
    assert np.abs(Bdi[-1]) > 5e-4  # the unknown input's error: through the correction (1.4e-4 without it)
    np.testing.assert_allclose(Bdi, xi, rtol=0.02, atol=0.02 * np.abs(xi).max())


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


@pytest.mark.parametrize("missing", [False, True])
def test_a_growing_covariance_gives_the_window_mean_of_the_stacked_linear_model(setup, missing):
    """From ``P = 0`` (an error known exactly), the window's ``V`` equals the covariance of the mean of
    ``e_i = Cbar xi_i + v_i + Di n_i``, ``xi_{i+1} = Ad xi_i + Bd v_i + Bdi n_i + w_i``, built as one
    linear map of every noise of the window (an independent computation of the same model); with
    readings missing, each sensor's mean over those present."""
    obs, u, d, x = setup
    present = np.ones((W, 4), dtype=bool)
    if missing:
        present[[0, 3, 4], 1] = present[[2, 9], 3] = present[5] = False
    n = present.sum(axis=0)
    track = CovarianceTrack(obs, W, {"F": FLOW}, np.array([1e-4]))
    lin = track._linearised(x, u, d, np.ones(1))
    Ad, Bd, Bdi, Di, C, D, extra = lin.Ad, lin.Bd, lin.Bdi, lin.Di, lin.C, lin.D, lin.extra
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
        mean_map += (present[i] / n)[:, None] * e
        xi = Ad @ xi
        xi[:, off[i] : off[i + 1]] += Bd
        xi[:, off[W + i] : off[W + i + 1]] += Bdi
        xi[:, off[2 * W + i] : off[2 * W + i + 1]] += np.eye(na)
    track.P = np.zeros((na, na))
    V = track._window(lin, present if missing else None)
    np.testing.assert_allclose(V, mean_map @ cov @ mean_map.T + extra, rtol=1e-9, atol=1e-15)
    np.testing.assert_allclose(track.P, xi @ cov @ xi.T, rtol=1e-9, atol=1e-15 * np.abs(D).max())


def test_over_a_gap_between_windows_p_runs_on_over_the_periods_missed(setup):
    obs, u, d, x = setup
    track = CovarianceTrack(obs, W)
    lin = track._linearised(x, u, d, np.ones(1))
    Ad, D = lin.Ad, lin.D
    T, gap = 2 * W, 7  # two windows, 7 periods missing between them
    t = np.arange(T) * H
    t[W:] += gap * H
    track.P = np.zeros_like(Ad)
    tile = [np.tile(a, (T, 1)) for a in (x, u, d)]
    track.windows(t, *tile, np.ones((T, 1)), np.arange(2) * W, lambda idx: None)
    X = sla.solve_discrete_lyapunov(Ad, D)  # from P = 0: X - Ad^n X Ad^nT after n periods
    An = np.linalg.matrix_power(Ad, 2 * W + gap)
    np.testing.assert_allclose(track.P, X - An @ X @ An.T, rtol=1e-6, atol=1e-14 * np.abs(X).max())
    assert track.t == t[-1] + H


@pytest.mark.parametrize("scale", [1e-3, 1.0, 80.0])  # |A| h from below 1/64 (no doubling) to stiff
def test_the_discretisation_is_the_exponential_and_the_lyapunov_ways(scale):
    from puio.online.diagnosis_covariance import discretised

    rng = np.random.default_rng(3)
    n, p, h = 12, 3, 0.5
    A = scale * (-np.diag(rng.uniform(0.5, 2.0, n)) + 0.3 * rng.standard_normal((n, n)))
    A -= (np.linalg.eigvals(A).real.max() + 0.1 * scale) * np.eye(n)  # Hurwitz
    B = rng.standard_normal((n, p))
    L = rng.standard_normal((n, n))
    Q = L @ L.T * 1e-3
    Ad, Bd, Qd = discretised(A, B, Q, h)
    M = np.zeros((n + p, n + p))
    M[:n, :n], M[:n, n:] = A * h, B * h
    Em = sla.expm(M)
    X = sla.solve_continuous_lyapunov(A, -Q)
    np.testing.assert_allclose(Ad, Em[:n, :n], rtol=1e-9, atol=1e-12 * max(1.0, np.abs(Em[:n, :n]).max()))
    np.testing.assert_allclose(Bd, Em[:n, n:], rtol=1e-9, atol=1e-12 * np.abs(Em[:n, n:]).max())
    np.testing.assert_allclose(Qd, X - Ad @ X @ Ad.T, rtol=1e-8, atol=1e-11 * np.abs(X).max())


def test_readings_missing_at_random_keep_the_test_at_its_rate_online_and_offline(plant_bank):
    """Records with 30 % of their readings missing (NaN): each window's mean is over the readings
    present and its covariance says so, so every observer's statistics keep their size (within 10 % of
    the complete record's mean), the alarms do not multiply, and the online monitor finds what
    ``diagnose`` finds, a sensor's offset included."""
    import warnings

    from diagnosis_setup import SETTINGS, record

    from puio.online.diagnosis_online import Monitor

    def missing(y, seed):
        gone = np.random.default_rng(seed).random(y.shape) < 0.3
        gone[0] = False  # the start needs a complete sample
        return np.where(gone, np.nan, y)

    def online(t, u, f, y):
        est = puio.OnlineEstimator(
            plant_bank.main, t[0], u[0], y[0], d0=f[0], diagnosis=Monitor(plant_bank, **SETTINGS)
        )
        est.update(t[1:], u[1:], y[1:], d=f[1:])
        return est.alarms

    t, u, f, y = record(2400, sensor=0, offset=0.0, start=0.0)
    clean = puio.diagnose(plant_bank, t, u, y, d=f, members="always", **SETTINGS)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", puio.errors.PlausibilityWarning)
        yn = missing(y, 1)
        dg = puio.diagnose(plant_bank, t, u, yn, d=f, members="always", **SETTINGS)
        ref, got = np.nanmean(clean.statistics, axis=0), np.nanmean(dg.statistics, axis=0)
        np.testing.assert_allclose(got, ref, rtol=0.1)
        assert len(dg.alarms) <= max(1, len(clean.alarms))
        lazy = puio.diagnose(plant_bank, t, u, yn, d=f, **SETTINGS)
        key = [(a.kind, a.sensor, a.start, a.detected, a.isolated) for a in lazy.alarms]
        assert [(a.kind, a.sensor, a.start, a.detected, a.isolated) for a in online(t, u, f, yn)] == key
        # a sensor's offset on a record with readings missing: found, online as offline
        t, u, f, y = record(400, sensor=2, offset=0.5, start=60.0)
        yn = missing(y, 2)
        lazy = puio.diagnose(plant_bank, t, u, yn, d=f, **SETTINGS)
        key = [(a.kind, a.sensor, a.start, a.detected, a.isolated) for a in lazy.alarms]
        assert key and key[0][:2] == ("sensor", 2) and key[0][4] is not None, lazy.alarms
        assert [(a.kind, a.sensor, a.start, a.detected, a.isolated) for a in online(t, u, f, yn)] == key


def test_a_swing_of_the_stated_rate_and_period_is_covered_at_every_phase(setup):
    """With a shortest period, the motion's covariance bounds the innovations' mean of a swing
    ``zF' = r cos(w t)`` at every phase (``e^T V^-1 e <= 1``) at the covered periods (the shortest
    times 1, 2, ..., 64), and nearly so between and beyond them; the mean from integrating the linear
    error model over many periods (an independent computation). The ramp's alone does not cover it."""
    from scipy.integrate import solve_ivp

    from puio.online.diagnosis_model import SWING_PERIODS, motion_covariance

    obs, u, d, x = setup
    track = CovarianceTrack(obs, W)
    Abar, Cbar, _, _ = track.jacobians(x, u, d)
    Ae = Abar - track._gains[0] @ Cbar
    na, r, T = Ae.shape[0], 2e-4, 300.0
    E = np.zeros(na)
    E[-1] = r
    V = motion_covariance(Ae, Cbar, np.array([[r, T]]))
    ramp = motion_covariance(Ae, Cbar, np.array([r]))
    reg = 1e-9 * np.trace(V) * np.eye(V.shape[0])
    slowest = -np.linalg.eigvals(Ae).real.max()
    tightest = 0.0
    for factor in (*SWING_PERIODS[[0, 1, 3, 6]], 1.5, 6.0, 30.0, 200.0):
        period = T * factor
        w = 2 * np.pi / period
        t_end = 12.0 / slowest + 3 * period  # the start transient gone
        sol = solve_ivp(lambda t, z, w=w: Ae @ z + E * np.cos(w * t), (0.0, t_end), np.zeros(na), method="LSODA",
                        rtol=1e-10, atol=1e-14, t_eval=np.linspace(t_end - period, t_end, 200))  # fmt: skip
        e = Cbar @ sol.y  # (p, 200): the innovations' mean over the last period
        inside = np.einsum("it,ij,jt->t", e, np.linalg.inv(V + reg), e).max()
        on_grid = factor in SWING_PERIODS
        assert inside <= (1.0 + 1e-3 if on_grid else 1.2), (factor, inside)
        tightest = max(tightest, inside)
        if factor <= 6.0:
            assert np.einsum("it,ij,jt->t", e, np.linalg.inv(ramp + reg), e).max() > 2.0  # the ramp misses it
    assert tightest > 0.1  # a bound, not a loose one


def test_the_windows_dynamics_as_stacks_are_each_windows_own(setup):
    """``_linearised_many`` computes the windows' dynamics as stacks of matrices: each row is what that
    window alone gives (the discretisation's doublings taken per window: a row of smaller flows takes
    fewer), a row without a gain (the unknown input's integrator undamped: not Hurwitz) is None, and
    the rows keep their order."""
    from puio.online.diagnosis_covariance import _doublings

    obs, u, d, x = setup
    col = obs.column
    slow = np.array([1.3, 1.6])  # smaller flows: a smaller Jacobian, one doubling fewer
    X = np.array([x, np.asarray(col.steady_state(u, [1.04, 0.46])), x, np.asarray(col.steady_state(slow, d))])
    U, D = np.array([u, u, u, slow]), np.tile(d, (4, 1))
    weights = np.array([[1.0], [1.0], [0.0], [1.0]])
    for track in (CovarianceTrack(obs, W, {"F": FLOW}, np.array([[2e-4, 300.0]])), CovarianceTrack(obs, W)):
        many = track._linearised_many(X, U, D, weights)
        assert many[2] is None and all(many[k] is not None for k in (0, 1, 3))
        alone = [track._linearised_many(X[k : k + 1], U[k : k + 1], D[:1], weights[k : k + 1])[0] for k in range(4)]
        for a, b in zip(many, alone, strict=True):
            if a is None:
                assert b is None
                continue
            for name, va, vb in zip(a._fields, a, b, strict=True):
                scale = max(1.0, np.abs(vb).max(initial=0.0))
                np.testing.assert_allclose(va, vb, rtol=1e-12, atol=1e-14 * scale, err_msg=name)
        assert not np.allclose(many[0].V0, many[1].V0)  # different windows, different rows
    jac = [track.jacobians(X[k], U[k], d) for k in (0, 3)]
    norms = [float(np.abs(A - track._gains[0] @ C).sum(axis=1).max()) * H for A, C, _, _ in jac]
    assert len({_doublings(n) for n in norms}) == 2


def test_the_windows_in_chunks_of_any_size_give_the_same_covariances(setup, monkeypatch):
    """The stacks' size (at most ``CHUNK`` windows, fewer where ``CHUNK_BYTES`` says so) does not move
    the numbers: one window at a time and all at once give the same covariances and the same ``P``,
    along a run whose estimate moves from window to window."""
    import puio.online.diagnosis_covariance as C

    obs, u, d, x = setup
    x2 = np.asarray(obs.column.steady_state(u, [1.04, 0.46]))
    T = 9 * W
    xs = np.array([x + (x2 - x) * k / T for k in range(T)])  # the estimate moving along the run
    args = (np.arange(T) * H, xs, np.tile(u, (T, 1)), np.tile(d, (T, 1)), np.ones((T, 1)), np.arange(9) * W)
    out = []
    for budget in (C.CHUNK_BYTES, 1):
        monkeypatch.setattr(C, "CHUNK_BYTES", budget)
        track = CovarianceTrack(obs, W, {"F": FLOW}, np.array([[2e-4, 300.0]]))
        out.append((track.windows(*args, lambda idx: None), track.P))
    np.testing.assert_allclose(out[0][0], out[1][0], rtol=1e-12, atol=0)
    np.testing.assert_allclose(out[0][1], out[1][1], rtol=1e-12, atol=0)
    assert not np.allclose(out[0][0][0], out[0][0][-1], rtol=1e-3)  # the windows differ
