"""puio.simulate and puio.estimate: the compiled plant + observer loop against theory (decay
certificate, RK4 order, exact algebraic solve) and against the numpy reference loop."""

from __future__ import annotations

import numpy as np
import pytest

import puio
from puio import examples as ex
from puio import reference


@pytest.fixture(scope="module")
def paper():
    sys = ex.paper()
    return sys, puio.design_observer(sys, decay=0.3, radius=30.0)


def pulse_d(t: float) -> list[float]:
    return [ex.PAPER_PULSE(t), 0.0]


XHAT0 = np.array([0.02, 0.0, 0.02, 0.0, -0.02])


def test_error_decays_at_least_at_the_certified_rate(paper):
    """Constant d, varying scheduling: sqrt(xi^T P xi) of the augmented error (e, delta) must fall at
    least like exp(-decay t) (the LMI certificate holds for any scheduling speed)."""
    sys, obs = paper
    d = np.array([0.03, -0.01])
    res = puio.simulate(
        sys, obs, t_end=40.0, dt=0.01, u=ex.PAPER_SCENARIO.deviation, d=d, x0=np.zeros(5), xhat0=XHAT0, dhat0=[0, 0]
    )
    xi = np.hstack([res.error, d - res.dhat])
    v = np.sqrt(np.einsum("ti,ij,tj->t", xi, obs.P, xi))
    bound = v[0] * np.exp(-obs.decay * res.t)
    mask = v > 1e-10  # below that the error is at round-off
    assert mask.sum() > 1000
    assert np.all(v[mask] <= bound[mask] * (1 + 1e-6)), np.max(v[mask] / bound[mask])
    # and the decay is real: the error is tiny after 40 min
    assert np.abs(res.error[-1]).max() < 1e-6


def test_pulse_in_F_is_reconstructed(paper):
    """The paper's Fig. 6 scenario: dhat tracks the 0.08 pulse on 120..140 min. Measured: 10 min
    after each edge |dhat - d| is 4.2e-3; 19 min after, 1.1e-4; away from the edges it is at round-off."""
    sys, obs = paper
    res = puio.simulate(
        sys,
        obs,
        t_end=300.0,
        dt=0.01,
        u=ex.PAPER_SCENARIO.deviation,
        d=pulse_d,
        x0=np.zeros(5),
        xhat0=XHAT0,
        record_every=10,
    )
    err = np.abs(res.d_error[:, 0])
    at = lambda t: err[int(round(t / 0.1))]  # noqa: E731
    assert at(130.0) < 1e-2 and at(139.0) < 5e-4
    assert at(150.0) < 1e-2 and at(159.0) < 5e-4
    assert at(119.0) < 1e-9 and at(300.0) < 1e-9
    assert np.abs(res.dhat[int(139.0 / 0.1), 0] - 0.08) < 5e-4
    assert np.abs(res.d_error[:, 1]).max() < 0.5 * np.abs(res.d_error[:, 0]).max()


def test_rust_loop_equals_numpy_reference(paper):
    """Same scenario (LPV plant with scheduled inputs and the pulse, plus observer), 600 steps."""
    sys, obs = paper
    n, dt = 600, 0.01
    t = np.arange(n + 1) * dt + 115.0  # around the pulse onset at 120 min
    us = np.array([ex.PAPER_SCENARIO.deviation(tt) for tt in t])
    ds = np.array([pulse_d(tt) for tt in t])
    x0 = np.array([0.01, 0.0, -0.01, 0.0, 0.005])
    res = puio.simulate(sys, obs, t_end=n * dt, dt=dt, u=us, d=ds, x0=x0, xhat0=XHAT0, dhat0=[0.01, 0.0])
    x0 = res.x[0]  # x0 with its algebraic part solved (as simulate does)
    s0 = np.concatenate([XHAT0 - obs.M @ (sys.C @ x0), [0.01, 0.0]])
    ref = reference.simulate_descriptor(sys, x0, dt, n, us, ds, 1, observer=obs, s0=s0)
    scale = np.abs(ref["x"]).max()
    assert np.abs(res.x - ref["x"]).max() < 1e-12 * scale
    assert np.abs(res.xhat - ref["xhat"]).max() < 1e-12 * max(scale, 1)
    assert np.abs(res.dhat - ref["dhat"]).max() < 1e-11
    w_ref = obs.scheduler.weights(u=us)
    assert np.abs(res.weights - w_ref).max() < 1e-14


def test_estimate_on_recorded_data_gives_the_simulated_estimates(paper):
    sys, obs = paper
    kw = dict(t_end=60.0, dt=0.01, u=ex.PAPER_SCENARIO.deviation, d=pulse_d, x0=np.zeros(5), xhat0=XHAT0)
    held = puio.simulate(sys, obs, measurement="held", **kw)
    est = puio.estimate(obs, held.t, held.u, held.y, xhat0=XHAT0)
    # the same sampled-data observer; estimate integrates over the intervals t[k+1] - t[k] of the
    # recorded times, simulate over its step dt: the same to round-off
    assert np.abs(est.xhat - held.xhat).max() < 1e-12 and np.abs(est.dhat - held.dhat).max() < 1e-12
    assert np.abs(est.weights - held.weights).max() < 1e-12
    # The continuous-time observer differs from the sampled one by O(dt): measured 2.0e-4 max.
    cont = puio.simulate(sys, obs, **kw)
    assert 0 < np.abs(cont.xhat - held.xhat).max() < 1e-3


def test_estimate_from_a_csv_round_trip(tmp_path, paper):
    sys, obs = paper
    res = puio.simulate(sys, obs, t_end=10.0, dt=0.01, u=[0.02, -0.01], d=[0.01, 0.0], measurement="held", xhat0=XHAT0)
    path = tmp_path / "plant.csv"
    np.savetxt(path, np.column_stack([res.t, res.u, res.y]), delimiter=",", header="t,L,V,y1,y2")
    data = np.loadtxt(path, delimiter=",")
    est = puio.estimate(obs, data[:, 0], data[:, 1:3], data[:, 3:5], xhat0=XHAT0)
    assert np.abs(est.xhat - res.xhat).max() < 1e-12


def test_descriptor_plant_is_fourth_order_and_solves_its_algebraic_part():
    """E = diag(1, 0): x1' = -x1 + x2, 0 = x1 - 2 x2  =>  x1 = exp(-t / 2), x2 = x1 / 2."""
    sys = puio.DescriptorSystem(np.diag([1.0, 0.0]), [[-1, 1], [1, -2]], np.zeros((2, 1)), np.zeros((2, 1)), [[1, 0]])

    def err(dt):
        r = puio.simulate(sys, t_end=4.0, dt=dt, u=[0.0], d=[0.0], x0=[1.0, 0.0], record_every=int(round(4 / dt)))
        assert r.x[-1, 1] == pytest.approx(r.x[-1, 0] / 2, rel=1e-13)
        return abs(r.x[-1, 0] - np.exp(-2.0))

    ratio = err(0.4) / err(0.2)
    assert 14.5 < ratio < 17.5, ratio


def test_nonlinear_column_with_an_observer_on_its_own_lpv_model(cv_column_observer):
    """Full nonlinear column as plant, observer designed on its reduced LPV model (2x2 grid).
    Measured: from 0.02 the error falls to 1.5e-3 in 10 min; the input steps at 50 and 100 min
    lift it to 6.1e-3 at most; it settles at 1.28e-3 (the model-mismatch floor). |F - Fhat| <= 0.043."""
    col, obs, u = cv_column_observer
    x0 = col.steady_state(u(0.0), [1.0, 0.5])
    res = puio.simulate(
        col,
        obs,
        t_end=200.0,
        dt=0.01,
        u=u,
        d=[1.0, 0.5],
        x0=x0,
        xhat0=np.clip(x0 + 0.02, 0, 1),
        dhat0=[1.0, 0.5],
        record_every=100,
    )
    e = np.abs(res.error).max(axis=1)
    assert e[0] == pytest.approx(0.02)
    assert np.all(e < 0.03)  # bounded by its start
    assert e[10:].max() < 1e-2
    assert e[-1] < 2e-3
    assert np.abs(res.d_error[10:]).max() < 0.05
    assert np.all((res.x >= 0) & (res.x <= 1))


@pytest.fixture(scope="module")
def cv_column_observer():
    col = puio.Column(5, 3, 0.5, puio.ConstantVolatility(2.0))
    poly = col.reduce().polytope(L=(1.4, 1.6), V=(1.9, 2.1), d=(1.0, 0.5))
    obs = puio.design_observer(poly, decay=0.1, radius=20.0)

    def u(t: float) -> list[float]:
        return [1.42 if t < 50 else 1.58, 1.92 if t < 100 else 2.08]

    return col, obs, u


def test_reduced_column_plant_agrees_with_the_full_column(cv_column_observer):
    col, obs, u = cv_column_observer
    x0 = col.steady_state(u(0.0), [1.0, 0.5])
    kw = dict(t_end=100.0, dt=0.01, u=u, d=[1.0, 0.5], x0=x0, record_every=100)
    full = puio.simulate(col, **kw)
    red = puio.simulate(col.reduce(), **kw)
    assert np.abs(full.x - red.x).max() < 1e-2  # singular perturbation: small (measured 7.8e-3), not zero
    assert np.abs(full.x - red.x).max() > 0
    # without an observer the column is measured on every tray
    assert np.array_equal(full.y, full.x) and full.xhat is None and full.weights.shape == (101, 0)


def test_noise_is_seeded_and_bit_identical(paper):
    sys, obs = paper
    kw = dict(t_end=20.0, dt=0.01, u=[0.0, 0.0], d=[0.0, 0.0], noise=1e-3, record_every=10)
    a = puio.simulate(sys, obs, seed=7, **kw)
    b = puio.simulate(sys, obs, seed=7, **kw)
    c = puio.simulate(sys, obs, seed=8, **kw)
    assert np.array_equal(a.xhat, b.xhat) and np.array_equal(a.y, b.y)
    assert not np.array_equal(a.y, c.y)
    assert a.info["seed"] == 7
    noise = a.y - a.x @ sys.C.T
    assert 5e-4 < noise.std() < 2e-3
    d = puio.simulate(sys, obs, **kw)  # no seed: one is drawn and recorded, so the run can be repeated
    again = puio.simulate(sys, obs, seed=d.info["seed"], **kw)
    assert np.array_equal(d.y, again.y)


def test_compiled_scheduler_matches_the_python_one(rng):
    pts = np.array([[a, b, c, e] for e in (0.1, 0.3) for c in (0.0, 2.0) for a in (1.0, 1.5, 3.0) for b in (-1.0, 1.0)])
    rng.shuffle(pts)
    s = puio.MultilinearScheduler(pts, signals=[("u", 1), ("y", 0), ("u", 0), ("d", 1)], offset=[0.1, 0.0, -0.2, 0.0])
    from puio import _core
    from puio.systems.polytopic import compiled_scheduler as _scheduler

    with pytest.raises(puio.ArgumentError, match="only the gains of a puio.NonlinearObserver"):
        _scheduler(s, s.n_vertices, "plant")
    cs = _scheduler(s, s.n_vertices, "test", estimate=True)
    for _ in range(200):
        u = rng.uniform(-1, 4, size=2)
        y = rng.uniform(-2, 2, size=1)
        d = rng.uniform(0.0, 0.4, size=2)
        assert np.abs(cs.weights(u, y, d) - s.weights(u=u, y=y, d=d)).max() < 1e-14
    with pytest.raises(puio.ArgumentError, match="dhat"):
        cs.weights(u, y, d[:1])
    assert isinstance(cs, _core.Scheduler)


def test_compiled_observer_rhs_matches_numpy(paper, rng):
    sys, obs = paper
    c = obs.compiled()
    for _ in range(20):
        w = rng.dirichlet(np.ones(4))
        s = rng.normal(size=7)
        u, y = rng.normal(size=2), rng.normal(size=2)
        dz, dd = reference.observer_rhs(obs, w, s[:5], s[5:], u, y)
        assert np.abs(c.rhs(w, s, u, y) - np.concatenate([dz, dd])).max() < 1e-12


# --- bad input -------------------------------------------------------------------------------


def test_bad_arguments_are_named(paper):
    sys, obs = paper
    base = dict(t_end=1.0, dt=0.01, u=[0.0, 0.0], d=[0.0, 0.0])
    with pytest.raises(puio.ArgumentError, match="dt"):
        puio.simulate(sys, obs, **{**base, "dt": 0.0})
    with pytest.raises(puio.ArgumentError, match="dt"):
        puio.simulate(sys, obs, **{**base, "dt": -0.1})
    with pytest.raises(puio.DimensionError, match="`u`"):
        puio.simulate(sys, obs, **{**base, "u": np.zeros((57, 2))})
    with pytest.raises(puio.DimensionError, match="`d`"):
        puio.simulate(sys, obs, **{**base, "d": np.zeros((101, 3))})
    with pytest.raises(puio.DimensionError, match="`d`"):
        puio.simulate(sys, obs, **{**base, "d": lambda t: [0.0]})
    with pytest.raises(puio.ArgumentError, match="measurement"):
        puio.simulate(sys, obs, measurement="sometimes", **base)
    with pytest.raises(puio.ArgumentError, match="observer"):
        puio.simulate(sys, "not an observer", **base)
    with pytest.raises(puio.ArgumentError, match="z0"):
        puio.simulate(sys, obs, z0=np.zeros(5), xhat0=np.zeros(5), **base)
    with pytest.raises(puio.DimensionError, match="noise"):
        puio.simulate(sys, obs, noise=[1e-3, 1e-3, 1e-3], **base)
    with pytest.raises(puio.ArgumentError, match="plant"):
        puio.simulate(np.eye(3), obs, **base)


def test_plant_observer_mismatch(paper, cv_column_observer):
    sys, obs = paper
    col, cobs, _ = cv_column_observer
    big = puio.Column(7, 4, 0.5, puio.ConstantVolatility(2.0))
    with pytest.raises(puio.DimensionError, match="observer"):
        puio.simulate(big, cobs, t_end=1.0, dt=0.01, u=[1.5, 2.0], d=[1.0, 0.5])
    one = puio.DescriptorSystem(np.diag([1.0, 0.0]), [[-1, 1], [1, -2]], np.zeros((2, 2)), np.zeros((2, 2)), [[1, 0]])
    with pytest.raises(puio.DimensionError):
        puio.simulate(one, obs, t_end=1.0, dt=0.01, u=[0.0, 0.0], d=[0.0, 0.0])


def test_dt_too_large_is_refused_before_running(paper, cv_column_observer):
    sys, obs = paper
    # The observer's fastest error eigenvalue is about -20: RK4 needs dt < ~0.139 (the plant's
    # fastest, -18.1, allows 0.154).
    with pytest.raises(puio.SimulationError, match="observer") as info:
        puio.simulate(sys, obs, t_end=15.0, dt=0.15, u=[0.0, 0.0], d=[0.0, 0.0])
    assert "dt <=" in str(info.value)
    col, _, u = cv_column_observer
    # The 5-tray column with holdup 0.5 has an eigenvalue near -12: RK4 needs dt < ~0.23.
    with pytest.raises(puio.SimulationError, match="plant"):
        puio.simulate(col, t_end=10.0, dt=0.5, u=u, d=[1.0, 0.5])
    # forced anyway, the observer's state grows and the run stops long before it overflows, naming
    # the state, the time and the step
    with pytest.raises(puio.SimulationError, match=r"z\[\d\] = .* grew past 1e6 times .* at t = .* \(step \d+\)"):
        puio.simulate(sys, obs, t_end=500.0, dt=0.5, u=[0.0, 0.0], d=[0.0, 0.0], xhat0=XHAT0, check_step=False)


def test_column_x0_outside_unit_interval(cv_column_observer):
    col, obs, u = cv_column_observer
    with pytest.raises(puio.ArgumentError, match="x0"):
        puio.simulate(col, obs, t_end=1.0, dt=0.01, u=u, d=[1.0, 0.5], x0=[0.9, 0.7, 1.2, 0.3, 0.1])
    with pytest.raises(puio.ModelError):
        puio.simulate(col, t_end=1.0, dt=0.01, u=[2.0, 1.5], d=[1.0, 0.5])  # V < L: infeasible


def test_index_two_descriptor_plant_is_refused():
    # x1' = x2, 0 = x1 - u: the algebraic block (d/dx2 of the algebraic row) is zero: index 2
    sys = puio.DescriptorSystem(np.diag([1.0, 0.0]), [[0, 1], [1, 0]], [[0], [-1]], np.zeros((2, 1)), [[1, 0]])
    with pytest.raises(puio.ModelError, match="index 1"):
        puio.simulate(sys, t_end=1.0, dt=0.01, u=[1.0], d=[0.0], x0=[0.0, 0.0])


def test_estimate_rejects_bad_data(paper):
    sys, obs = paper
    t = np.arange(0, 1.01, 0.01)
    y = np.zeros((t.size, 2))
    uneven = puio.estimate(obs, np.r_[t[:50], t[50:] + 0.005], [0, 0], y)  # any spacing is accepted
    assert uneven.t[50] == t[50] + 0.005
    with pytest.raises(puio.ArgumentError, match="repeated"):
        puio.estimate(obs, np.r_[t[:50], t[49:-1]], [0, 0], y)
    bad = y.copy()
    bad[17, 1] = np.nan
    with pytest.raises(puio.ArgumentError, match="sample 17"):
        puio.estimate(obs, t, [0, 0], bad)
    with pytest.raises(puio.DimensionError, match="`y`"):
        puio.estimate(obs, t, [0, 0], y[:, :1])
    with pytest.raises(puio.DimensionError, match="`u`"):
        puio.estimate(obs, t, np.zeros((t.size, 3)), y)


def test_rk4_max_step_is_the_stability_boundary():
    for lam in (-1.0, -3 + 4j, -0.2 + 10j):
        h = puio.rk4_max_step([lam])
        z = lam * h
        amp = abs(1 + z + z**2 / 2 + z**3 / 6 + z**4 / 24)
        assert amp == pytest.approx(1.0, abs=1e-9) or h == pytest.approx(3 / abs(lam))
    assert puio.rk4_max_step([0.5, 1j]) == np.inf


def test_result_exports(paper):
    pd = pytest.importorskip("pandas")
    sys, obs = paper
    res = puio.simulate(sys, obs, t_end=1.0, dt=0.01, u=[0.0, 0.0], d=[0.0, 0.0], record_every=10)
    df = res.to_dataframe()
    assert isinstance(df, pd.DataFrame) and df.shape == (11, 5 + 2 + 2 + 2 + 5 + 2 + 4)
    assert np.array_equal(df["xhat3"].to_numpy(), res.xhat[:, 2])


def test_estimate_holds_the_last_measurement_over_gaps(paper):
    sys, obs = paper
    res = puio.simulate(sys, obs, t_end=20.0, dt=0.01, u=[0.02, -0.01], d=[0.01, 0.0], measurement="held")
    y = res.y.copy()
    y[500:520, 0] = np.nan  # a 0.2-min gap in the first measurement
    y[700, 1] = np.nan
    with pytest.raises(puio.ArgumentError, match="sample 500"):
        puio.estimate(obs, res.t, res.u, y)
    est = puio.estimate(obs, res.t, res.u, y, missing="hold")
    assert np.all(est.y[500:520, 0] == res.y[499, 0]) and est.y[700, 1] == res.y[699, 1]
    filled = res.y.copy()
    filled[500:520, 0] = res.y[499, 0]
    filled[700, 1] = res.y[699, 1]
    assert np.array_equal(est.xhat, puio.estimate(obs, res.t, res.u, filled).xhat)
    assert np.abs(est.xhat - res.xhat).max() < 1e-3  # a short gap barely moves the estimate
    lead = res.y.copy()
    lead[0, 1] = np.nan
    with pytest.raises(puio.ArgumentError, match="starts with a gap"):
        puio.estimate(obs, res.t, res.u, lead, missing="hold")
    with pytest.raises(puio.ArgumentError, match="missing"):
        puio.estimate(obs, res.t, res.u, res.y, missing="interpolate")


def test_progress_callback_and_stopping_a_run(paper):
    sys, obs = paper
    kw = dict(t_end=50.0, dt=0.01, u=[0.02, 0.0], d=[0.01, 0.0], record_every=50)
    seen = []
    with_cb = puio.simulate(sys, obs, progress=seen.append, **kw)
    plain = puio.simulate(sys, obs, **kw)
    assert np.array_equal(with_cb.xhat, plain.xhat)  # reporting progress does not change the run
    assert seen == sorted(seen) and seen[-1] == 5000 and len(seen) == 200

    class Stop(Exception):
        pass

    def stop_halfway(step):
        if step >= 2500:
            raise Stop("enough")

    with pytest.raises(Stop, match="enough"):  # the callback's own exception comes out, the run stops
        puio.simulate(sys, obs, progress=stop_halfway, **kw)
    steps = []
    data = puio.simulate(sys, obs, **{**kw, "record_every": 1})
    puio.estimate(obs, data.t, data.u, data.y, progress=steps.append)
    assert steps[-1] == data.t.size - 1
    bar = puio.simulate(sys, obs, progress=True, **kw)  # tqdm if installed; silently nothing otherwise
    assert np.array_equal(bar.xhat, plain.xhat)
