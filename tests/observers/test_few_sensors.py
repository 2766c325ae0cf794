"""A few sensors on a long column: the three formulations of the nonlinear observer
against the numpy reference, temperature outputs, the compartment model's Jacobians against finite
differences, the sensor-layout helper against exhaustive search, and the errors of layouts that
cannot work."""

import itertools

import numpy as np
import pytest

import puio
from puio import reference
from puio.errors import ArgumentError, DesignError
from puio.observers.formulation import formulation
from puio.testing.ekf import augmented_ekf

U0, D0 = [2.7, 3.2], [1.0, 0.5]


@pytest.fixture(scope="module")
def ew():
    return puio.Column(11, 6, 0.5, puio.ethanol_water())


@pytest.fixture(scope="module")
def cv():
    return puio.Column(11, 6, 0.5, puio.ConstantVolatility(1.5))


def region(u=U0, w=0.03):
    return puio.Region(u=[(u[0] - w, u[0] + w), (u[1] - w, u[1] + w)], d=[(0.95, 1.1), (0.45, 0.55)])


def run_both(col, obs, n=150, dt=0.01, noise=None):
    """The compiled loop and the numpy reference on the full column, a feed step at step 50."""
    u_rows = np.array([U0 if k < 100 else [U0[0] + 0.01, U0[1]] for k in range(n + 1)])
    d_rows = np.array([D0 if k < 50 else [1.04, 0.5] for k in range(n + 1)])
    x0 = col.steady_state(U0, D0)
    xhat0 = np.clip(x0 + 0.005, 0, 1)
    dhat0 = np.array([0.98, 0.51])
    res = puio.simulate(
        col, obs, t_end=n * dt, dt=dt, u=u_rows, d=d_rows, x0=x0, xhat0=xhat0, dhat0=dhat0, check_step=False
    )
    z0 = obs.form.states  # the observer's states: xhat0 on them (M = 0 here)
    s0 = np.r_[xhat0[z0] - obs.M @ reference.observer_outputs(obs, x0), dhat0]
    ref = reference.simulate_column(col.vle, col.feed_tray, col.holdup, x0, dt, n, u_rows, d_rows, observer=obs, s0=s0)
    return res, ref


@pytest.mark.parametrize(
    "case",
    ["dynamic-temperature", "compartment-composition", "compartment-temperature-eliminated-sensor"],
)
def test_each_formulation_matches_the_numpy_reference(ew, cv, case):
    if case == "dynamic-temperature":
        col, model, meas = ew, ew, [3, 8, 10]
        obs = puio.design_observer(model, region=region(), measured=meas, output="temperature", noise=0.05, n_samples=0)
        assert obs.formulation == "dynamic" and obs.n_observer_states == 11
    elif case == "compartment-composition":
        col = cv
        model = cv.reduce(measured=[3, 9])
        obs = puio.design_observer(model, region=region(), n_samples=0)
        assert obs.formulation == "compartment" and obs.n_observer_states == len(model.dynamic_trays) == 5
    else:
        col = ew
        # tray 7 carries a sensor but is algebraic (below the feed: its liquid holds F): a direct term in d
        model = ew.reduce([1, 3, 6, 9, 11], measured=[7, 9], output="temperature")
        obs = puio.design_observer(model, region=region(), noise=0.05, n_samples=0)
        assert obs.formulation == "compartment" and 7 in model.algebraic_trays
    res, ref = run_both(col, obs)
    assert np.abs(res.x - ref["x"]).max() < 1e-11
    gap = reference.ELIMINATED_GAP if obs.formulation == "compartment" else 1e-8
    assert np.abs(res.xhat - ref["xhat"]).max() < gap
    assert np.abs(res.dhat - ref["dhat"]).max() < gap
    if obs.output == "temperature":  # the plant measured bubble points, in degC
        np.testing.assert_allclose(res.y, reference.vle(col.vle, res.x[:, obs.C.argmax(1)])[2], atol=1e-9)
        assert 78 < res.y.min() and res.y.max() < 100


def test_compartment_jacobians_match_finite_differences_of_the_eliminated_model(ew):
    """``Abar`` and ``Cbar`` of the compartment model (Schur complement) against central differences
    of ``x_s' = E_s^-1 g_s(x_s, x_a(x_s, d), d)`` and of ``h``, with the algebraic trays solved by fsolve."""
    model = ew.reduce([1, 3, 6, 9, 11], measured=[7, 9], output="temperature")
    form = formulation(model, None, None)
    x = ew.steady_state(U0, D0)
    u, d = np.array(U0), np.array(D0)
    Abar, Cbar = form.jacobians(x, u, d)
    obs_like = type("O", (), dict(formulation="compartment", column=ew, model=model, C=form.C, output="temperature"))
    s, n = form.states, form.n

    def f(v):
        xs, dd = v[:n], v[n:]
        full = reference._observer_full_state(obs_like, xs, u, dd)
        g = reference.column_balances(full, reference.vle(ew.vle, full)[0], u, dd, ew.feed_tray)
        return np.r_[form.U @ g[s], np.zeros(2)], reference.observer_outputs(obs_like, full)

    v0, h = np.r_[x[s], d], 1e-6
    J = np.empty((n + 2, n + 2))
    Jc = np.empty((2, n + 2))
    for j in range(n + 2):
        e = np.zeros(n + 2)
        e[j] = h
        (fp, hp), (fm, hm) = f(v0 + e), f(v0 - e)
        J[:, j], Jc[:, j] = (fp - fm) / (2 * h), (hp - hm) / (2 * h)
    np.testing.assert_allclose(Abar, J, atol=1e-5 * np.abs(J).max())
    np.testing.assert_allclose(Cbar, Jc, atol=1e-5 * np.abs(Jc).max())
    assert np.abs(Cbar[0, n:]).max() > 1e-3  # the eliminated sensor tray reads d directly


@pytest.mark.parametrize("form_kind", ["dynamic", "compartment"])
def test_four_temperature_sensors_estimate_a_feed_step_on_the_nonlinear_column(form_kind):
    """41 trays, ethanol-water, 4 temperature sensors (noise 0.05 degC) placed by sensor_layout: the
    feed-flow estimate settles on a +5 % step (the bench gives the figures for the README)."""
    col = puio.Column(41, 21, 0.5, puio.ethanol_water())
    lay = puio.sensor_layout(col, U0, D0, n_sensors=4, output="temperature", noise=0.05)
    model = col if form_kind == "dynamic" else col.reduce(measured=lay.trays, output="temperature")
    obs = puio.design_observer(
        model,
        region=region(w=0.05),
        measured=lay.trays if form_kind == "dynamic" else None,
        output="temperature",
        noise=0.05,
        process=(1e-6, 1e-4, 1e-6),
        n_samples=0,
    )
    res = puio.simulate(
        col,
        obs,
        t_end=130.0,
        dt=0.01,
        u=U0,
        d=lambda t: [1.0 if t < 10 else 1.05, 0.5],
        noise=0.05,
        seed=3,
        record_every=10,
        check_step=False,
    )
    after = res.t >= 70.0
    assert np.abs(res.dhat[after, 0] - 1.05).max() < 0.15 * 0.05
    assert np.abs(res.dhat[res.t >= 100, 0].mean() - 1.05) < 0.005 * 1.05


def test_recorded_temperatures_give_the_estimates_of_the_simulation(ew):
    obs = puio.design_observer(ew, region=region(), measured=[3, 8, 10], output="temperature", noise=0.05, n_samples=0)
    sim = puio.simulate(ew, obs, t_end=5.0, dt=0.01, u=U0, d=[1.03, 0.5], measurement="held", check_step=False)
    est = puio.estimate(obs, sim.t, u=U0, y=sim.y, xhat0=sim.xhat[0], dhat0=sim.dhat[0], check_step=False)
    np.testing.assert_allclose(est.dhat, sim.dhat, atol=1e-12)
    np.testing.assert_allclose(est.xhat, sim.xhat, atol=1e-12)


def test_sensor_layout_finds_the_best_pair_of_a_short_column(cv):
    lay = puio.sensor_layout(cv, U0, D0, n_sensors=2, noise=1e-3)
    G = puio.steady_state_gain(cv, U0, D0) / 1e-3
    best = max(itertools.combinations(range(11), 2), key=lambda c: np.linalg.svd(G[list(c)], compute_uv=False)[-1])
    assert lay.trays == [b + 1 for b in best]
    assert lay.sigma_min == pytest.approx(np.linalg.svd(G[list(best)], compute_uv=False)[-1])
    assert lay.feed_error == pytest.approx(1 / lay.sigma_min)
    four = puio.sensor_layout(cv, U0, D0, n_sensors=4, noise=1e-3)
    assert four.sigma_min >= lay.sigma_min  # more sensors never see less


def test_steady_state_gain_is_the_derivative_of_the_steady_states(ew):
    G = puio.steady_state_gain(ew, U0, D0, output="temperature")
    h = 1e-6
    for j in range(2):
        dp, dm = np.array(D0, float), np.array(D0, float)
        dp[j] += h
        dm[j] -= h
        Tp = ew.vle.bubble_point(ew.steady_state(U0, dp))
        Tm = ew.vle.bubble_point(ew.steady_state(U0, dm))
        np.testing.assert_allclose(G[:, j], (Tp - Tm) / (2 * h), rtol=1e-4, atol=1e-6)


def test_layouts_that_cannot_work_say_what_would(cv, ew):
    with pytest.raises(ArgumentError, match="bubble-point temperature"):
        cv.reduce(measured=[3], output="temperature")
    with pytest.raises(ArgumentError, match="'composition' or 'temperature'"):
        ew.reduce(measured=[3], output="pressure")
    with pytest.raises(ArgumentError, match="distinct trays in 1..11"):
        ew.reduce(measured=[3, 3])
    with pytest.raises(ArgumentError, match="tray numbers or 'all'"):
        ew.reduce("some")
    # the paper's LPV observer needs every algebraic tray measured; the message names the ways out
    poly = cv.reduce(measured=[3, 9]).polytope(L=(2.69, 2.71), V=(3.19, 3.21), d=D0)
    with pytest.raises(DesignError, match=r"rank \[E; C\].*nonlinear observer.*measured="):
        puio.design_observer(poly, decay=0.01)
    with pytest.raises(ArgumentError, match="certify='points'"):
        puio.design_observer(cv.reduce(measured=[3, 9]), region=region(), method="lmi", schedule=None, certify="region")
    with pytest.raises(ArgumentError, match="n_sensors"):
        puio.sensor_layout(cv, U0, D0, n_sensors=1)
    with pytest.raises(DesignError, match="refused before solving.*cannot be told apart"):  # one sensor, two unknowns
        puio.design_observer(ew.reduce(measured=[3]), region=region(), n_samples=0)
    with pytest.raises(ArgumentError, match="nonlinear observer"):  # the LPV model measures compositions
        ew.reduce(measured=[3, 8], output="temperature").linearize(U0, D0)


def test_few_sensor_observers_round_trip_through_save_and_load(tmp_path, ew):
    model = ew.reduce(measured=[7, 9], output="temperature")
    obs = puio.design_observer(model, region=region(), noise=0.05, n_samples=20)
    path = str(tmp_path / "obs.npz")
    obs.save(path)
    back = puio.load(path)
    assert (back.formulation, back.output, back.measured) == ("compartment", "temperature", [7, 9])
    assert back.model.measured == [7, 9] and back.model.dynamic_trays == model.dynamic_trays
    a = puio.simulate(ew, obs, t_end=1.0, dt=0.01, u=U0, d=[1.02, 0.5], check_step=False)
    b = puio.simulate(ew, back, t_end=1.0, dt=0.01, u=U0, d=[1.02, 0.5], check_step=False)
    np.testing.assert_array_equal(a.dhat, b.dhat)


def test_estimate_substeps_a_fast_observer_on_coarse_samples(ew):
    """Data sampled more coarsely than RK4 is stable at on the observer: estimate takes several RK4
    steps per sample (the sample held), and agrees with the same sampled-data observer run on the data
    repeated at the fine step."""
    from puio.simulation.observer_checks import observer_eigenvalues

    obs = puio.design_observer(ew, region=region(), measured=[3, 8, 10], output="temperature", noise=0.05, n_samples=0)
    h = puio.rk4_max_step(observer_eigenvalues(obs))
    spacing = round(3 * h, 3)
    sim = puio.simulate(
        ew, obs, t_end=40 * spacing, dt=spacing / 8, u=U0, d=[1.03, 0.5], measurement="held", check_step=False
    )
    t, y = sim.t[::8], sim.y[::8]  # the data a historian keeps
    est = puio.estimate(obs, t, u=U0, y=y, xhat0=sim.xhat[0], dhat0=sim.dhat[0])
    k = est.info["substeps"]
    assert k == int(np.ceil(spacing / (0.95 * h))) and k > 1
    assert np.all(np.isfinite(est.dhat)) and np.abs(est.dhat[-1] - [1.03, 0.5]).max() < 0.05
    with pytest.raises(puio.SimulationError, match="too large"):
        puio.estimate(obs, t, u=U0, y=y, substeps=1)
    fine = puio.estimate(
        obs, sim.t, u=U0, y=np.repeat(y, 8, axis=0)[: sim.t.size], xhat0=sim.xhat[0], dhat0=sim.dhat[0]
    )
    eight = puio.estimate(obs, t, u=U0, y=y, xhat0=sim.xhat[0], dhat0=sim.dhat[0], substeps=8)
    np.testing.assert_allclose(eight.dhat, fine.dhat[::8], atol=1e-12)
    np.testing.assert_allclose(eight.t, t)


def test_the_numpy_ekf_peer_reads_temperatures_too(ew):
    """The EKF peer of the benchmark with temperature sensors follows a +4 % feed step, as puio's
    observer does on the same samples."""
    obs = puio.design_observer(
        ew, region=region(), measured=[3, 8, 10], output="temperature", noise=0.05, sample_time=0.05, n_samples=0
    )
    sim = puio.simulate(
        ew,
        obs,
        t_end=60.0,
        dt=0.05,
        u=U0,
        d=lambda t: [1.0 if t < 5 else 1.04, 0.5],
        measurement="held",
    )
    ekf = augmented_ekf(
        ew.vle,
        ew.feed_tray,
        ew.holdup,
        obs.C,
        sim.t,
        sim.u,
        sim.y,
        sim.x[0],
        np.array(D0),
        P0=np.diag([1e-4] * 11 + [1e-2, 1e-4]),
        Q=np.diag([1e-6] * 11 + [1e-3, 1e-5]),
        R=1e-4 * np.eye(3),
        output="temperature",
    )
    assert abs(ekf["dhat"][-1, 0] - 1.04) < 5e-3 and abs(sim.dhat[-1, 0] - 1.04) < 5e-3
    assert np.abs(ekf["xhat"][-1] - sim.x[-1]).max() < 5e-3


def test_what_a_new_user_gets_wrong_is_refused_with_the_reason():
    """Cases of the hostile review of the few-sensor API: wrong units, sensors that cannot see the
    feed, conflicting arguments, starts out of range, a hard steady state."""
    col = puio.Column(41, 21, 0.5, puio.ethanol_water())
    reg = puio.Region(u=[(2.65, 2.75), (3.15, 3.25)], d=[(0.95, 1.1), (0.45, 0.55)])
    # the steady state at the edge of the observer's range of d is found (it used to fail, blaming a dt)
    x = col.steady_state([2.7, 3.2], [1.35625, 0.325])
    assert np.abs(col.rhs(x, [2.7, 3.2], [1.35625, 0.325])).max() < 1e-9
    red = col.reduce(measured=[21, 22, 23, 41], output="temperature")
    obs = puio.design_observer(red, region=reg, noise=0.05, process=(1e-6, 1e-4, 1e-6), n_samples=0)
    sim = puio.simulate(col, obs, t_end=2.0, dt=0.01, u=U0, d=[1.02, 0.5], measurement="held")
    with pytest.raises(ArgumentError, match="kelvin"):  # temperatures in K instead of degC
        puio.estimate(obs, sim.t, u=U0, y=sim.y + 273.15)
    with pytest.raises(ArgumentError, match="mole fractions"):  # a composition observer fed temperatures
        comp = puio.design_observer(col.reduce(measured=[21, 22, 23, 41]), region=reg, n_samples=0)
        puio.estimate(comp, sim.t, u=U0, y=sim.y)
    with pytest.raises(ArgumentError, match="built for"):  # other sensors than the reduced column's
        puio.design_observer(red, region=reg, measured=[10, 30], noise=0.05, n_samples=0)
    with pytest.raises(ArgumentError, match="built for"):
        puio.design_observer(red, region=reg, output="composition", n_samples=0)
    # two sensors in the flat top section: F and zF nearly collinear there, refused before solving
    with pytest.raises(DesignError, match="refused before solving.*nearly collinear.*measure F"):
        puio.design_observer(
            col.reduce([1, 21, 41], measured=[10, 30], output="temperature"),
            region=reg,
            noise=0.05,
            process=(1e-6, 1e-4, 1e-6),
            n_samples=0,
        )
    with pytest.raises(ArgumentError, match="x0"):
        puio.simulate(col, obs, t_end=1.0, dt=0.01, u=U0, d=D0, x0=np.full(41, 1.2))
    with pytest.raises(DesignError, match="can tell F from zF at this operating point"):
        puio.sensor_layout(col, U0, [1.0, 0.0], output="temperature", noise=0.05)


def test_the_bubble_point_slope_is_the_derivative_of_the_bubble_point():
    vle = puio.ethanol_water()
    x = np.linspace(0.0, 1.0, 21)[1:-1]
    h = 1e-6
    fd = (vle.bubble_point(x + h) - vle.bubble_point(x - h)) / (2 * h)
    np.testing.assert_allclose(vle.bubble_point_slope(x), fd, rtol=1e-6, atol=1e-6)
    with pytest.raises(ArgumentError, match=r"\[0, 1\]"):
        vle.bubble_point_slope([1.2])
