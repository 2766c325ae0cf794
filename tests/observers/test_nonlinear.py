"""The nonlinear PI observer: the compiled loop against the numpy reference, exactness on its own
model, the certificate on the nonlinear plant, estimation of a feed pulse while the operating point
moves, bounds, recorded data and refusals."""

import dataclasses

import numpy as np
import pytest

import puio
from puio import reference
from puio.studies.reproduce import OWN_SCENARIO
from puio.testing.ekf import augmented_ekf, column_jacobians

HOLDUPS = [0.073, 0.1, 0.69, 0.1, 189.4]
BOX = dict(u=[(1.10, 1.25), (1.62, 1.76)], d=[(1.0, 1.0), (0.5, 0.5)])


@pytest.fixture(scope="module")
def column():
    return puio.Column(5, 3, HOLDUPS, puio.ethanol_water())


@pytest.fixture(scope="module")
def observer(column):
    return puio.design_observer(column.reduce(), region=puio.Region(**BOX), n_samples=200)


def pulse(t):
    return [1.0 + (0.08 if 120 <= t < 140 else 0.0), 0.5]


def test_design_reports_what_it_certifies(observer):
    g = observer.guarantees
    assert g.certified == "points" and g.n_design_points == 9
    assert observer.K.shape == (9, 5, 2) and observer.Phi.shape == (9, 2, 2)
    assert observer.scheduler is not None and observer.scheduler.n_vertices == 9
    # U E + M C = I, and the decay recomputed from the gains at each point is positive
    assert np.allclose(observer.U @ observer.E + observer.M @ observer.C, np.eye(5))
    assert g.decay > 0 and g.radius > 0 and g.sampled_decay.size == 200
    # recompute the frozen error matrix at a design point: its eigenvalues have Re <= -decay
    col = observer.column
    u, d = np.array([1.10, 1.62]), np.array([1.0, 0.5])
    lam = np.linalg.eigvals(observer.error_matrix(col.steady_state(u, d), u, d))
    assert lam.real.max() <= -g.decay + 1e-9
    assert "certified='points'" in repr(observer)


def test_compiled_loop_matches_the_numpy_reference(column, observer):
    """Column plant + nonlinear observer: Rust RK4 against the numpy RK4, input and pulse steps."""
    dt, n = 0.02, 400
    u_rows = np.array([[1.14, 1.655] if k < 200 else [1.21, 1.70] for k in range(n + 1)])
    d_rows = np.array([[1.0, 0.5] if k < 100 else [1.05, 0.5] for k in range(n + 1)])
    x0 = column.steady_state(u_rows[0], d_rows[0])
    xhat0, dhat0 = np.clip(x0 + 0.01, 0, 1), np.array([0.98, 0.51])
    res = puio.simulate(column, observer, t_end=n * dt, dt=dt, u=u_rows, d=d_rows, x0=x0, xhat0=xhat0, dhat0=dhat0)
    z0 = xhat0 - observer.M @ (observer.C @ x0)
    ref = reference.simulate_column(
        column.vle, column.feed_tray, column.holdup, x0, dt, n, u_rows, d_rows, observer=observer, s0=np.r_[z0, dhat0]
    )
    assert np.abs(res.x - ref["x"]).max() < 1e-11
    assert np.abs(res.xhat - ref["xhat"]).max() < 1e-10
    assert np.abs(res.dhat - ref["dhat"]).max() < 1e-9


def test_exact_on_its_own_model_while_the_operating_point_moves(column, observer):
    """No model error: from the default start (the steady state consistent with y(0)) the error
    stays at round-off while u moves over the box, for an observer of the reduced column on the
    reduced plant and one of the full column on the full plant."""
    full = puio.design_observer(column, region=puio.Region(**BOX), measured=[2, 4], n_samples=0)
    for plant, obs in ((column.reduce(), observer), (column, full)):
        res = puio.simulate(plant, obs, t_end=110.0, dt=0.01, u=OWN_SCENARIO.absolute, d=[1.0, 0.5], record_every=100)
        assert np.abs(res.error).max() < 1e-10
        assert np.abs(res.d_error).max() < 1e-9


def test_feed_pulse_estimated_while_the_operating_point_moves(column, observer):
    """The issue's target scenario: |F - Fhat| <= 0.008 after 30 min except 15 min after each edge,
    and within 10 % of the pulse inside those 15 minutes past their first minutes."""
    res = puio.simulate(
        column.reduce(), observer, t_end=300.0, dt=0.01, u=OWN_SCENARIO.absolute, d=pulse, record_every=10
    )
    t, eF = res.t, np.abs(res.d_error[:, 0])
    edges = ((t >= 120) & (t < 135)) | ((t >= 140) & (t < 155))
    assert eF[(t >= 30) & ~edges].max() <= 0.008
    assert eF[((t >= 130) & (t < 135)) | ((t >= 150) & (t < 155))].max() <= 0.008  # 10 % of the pulse
    assert np.abs(res.d_error[:, 1]).max() < 0.005  # zF does not absorb the feed pulse
    assert np.all((res.xhat >= 0) & (res.xhat <= 1))


def test_lmi_gain_certificate_holds_on_the_nonlinear_plant(column):
    """An LMI design at one operating point (decay 0.05): near that point the Lyapunov function
    sqrt(xi^T P xi) of the augmented error decays at nearly the certified rate on the nonlinear
    plant, from several starts (the certificate is local: second-order terms are small here)."""
    u0, d0 = np.array([1.175, 1.69]), np.array([1.0, 0.5])
    region = puio.Region(u=[(u0[0], u0[0]), (u0[1], u0[1])], d=[(1.0, 1.0), (0.5, 0.5)], grid=2)
    obs = puio.design_observer(column.reduce(), region=region, method="lmi", decay=0.05, radius=20.0, n_samples=0)
    assert obs.decay >= 0.05 - 1e-9
    x0 = column.steady_state(u0, d0)
    rng = np.random.default_rng(3)
    for _ in range(3):
        e0 = 2e-4 * rng.standard_normal(5)
        res = puio.simulate(
            column.reduce(),
            obs,
            t_end=60.0,
            dt=0.01,
            u=u0,
            d=d0,
            x0=x0,
            xhat0=x0 - e0,
            dhat0=d0 + [2e-4, -1e-4],
            record_every=50,
        )
        xi = np.hstack([res.error, res.d_error])
        v = np.sqrt(np.einsum("ti,ij,tj->t", xi, obs.P, xi))
        assert np.all(v <= v[0] * np.exp(-0.045 * res.t) * (1 + 1e-3) + 1e-12)


def test_estimates_stay_in_their_ranges_and_recorded_data_give_the_same_estimates(column, observer):
    obs = dataclasses.replace(observer, d_bounds=np.array([[0.95, 1.05], [0.45, 0.55]]))
    res = puio.simulate(
        column, obs, t_end=50.0, dt=0.01, u=[1.175, 1.69], d=[1.2, 0.5], measurement="held", record_every=1
    )
    assert res.dhat[:, 0].max() <= 1.05 + 1e-6  # held at the bound (F is really 1.2)
    assert np.all((res.xhat >= 0) & (res.xhat <= 1))
    est = puio.estimate(obs, res.t, res.u, res.y)
    # the same sampled-data observer over the recorded intervals (simulate steps by dt): round-off
    assert np.abs(est.xhat - res.xhat).max() < 1e-11 and np.abs(est.dhat - res.dhat).max() < 1e-11
    assert est.info["flags"][-1] & puio.online.Flag.DHAT_AT_BOUND


def test_bad_designs_and_runs_are_refused(column, observer):
    red = column.reduce()
    with pytest.raises(puio.ArgumentError, match="region"):
        puio.design_observer(red, region=[(1, 2)])
    with pytest.raises(puio.ArgumentError, match="method"):
        puio.design_observer(red, region=puio.Region(**BOX), method="magic")
    with pytest.raises(puio.ArgumentError, match="measured"):
        puio.design_observer(column, region=puio.Region(**BOX))
    with pytest.raises(puio.ArgumentError, match="`u`"):
        puio.Region(u=[(1.2, 1.1), (1.6, 1.7)], d=BOX["d"])
    with pytest.raises(puio.DesignError, match="decay"):
        puio.design_observer(red, region=puio.Region(**BOX), method="lmi", decay=5.0, radius=2.0, n_samples=0)
    with pytest.raises(puio.ArgumentError, match="column plant"):
        puio.simulate(puio.examples.paper(), observer, t_end=1.0, dt=0.01, u=[0, 0], d=[0, 0])


def test_the_numpy_ekf_peer_tracks_a_feed_step(column):
    """The augmented EKF of the benchmark (puio.testing.ekf) is a working peer: on the full column it
    follows a +5 % feed step from the measurements of trays 2 and 4, as the nonlinear observer does."""
    u0 = [1.175, 1.69]
    step = lambda t: [1.0 if t < 5 else 1.05, 0.5]  # noqa: E731
    obs = puio.design_observer(column, region=puio.Region(**BOX), measured=[2, 4], sample_time=0.05, n_samples=0)
    res = puio.simulate(column, obs, t_end=60.0, dt=0.05, u=u0, d=step, measurement="held")
    ekf = augmented_ekf(
        column.vle,
        column.feed_tray,
        column.holdup,
        obs.C,
        res.t,
        res.u,
        res.y,
        res.x[0],
        np.array([1.0, 0.5]),
        P0=np.diag([1e-4] * 5 + [1e-2, 1e-4]),
        Q=np.diag([1e-6] * 5 + [1e-2, 1e-4]),
        R=1e-6 * np.eye(2),
    )
    assert abs(ekf["dhat"][-1, 0] - 1.05) < 5e-3 and abs(res.dhat[-1, 0] - 1.05) < 5e-3
    assert abs(ekf["dhat"][0, 0] - 1.0) < 1e-6  # it starts where it was told to
    # the analytic Jacobian of the reference agrees with finite differences of its right-hand side
    x, d = res.x[-1], np.array([1.05, 0.5])
    Jx, Jd = column_jacobians(column.vle, column.feed_tray, column.holdup, x, np.array(u0), d)
    h = 1e-7
    f0 = reference.column_rhs(column.vle, column.feed_tray, column.holdup, x, np.array(u0), d)
    fd = np.column_stack(
        [
            (reference.column_rhs(column.vle, column.feed_tray, column.holdup, x + h * e, np.array(u0), d) - f0) / h
            for e in np.eye(5)
        ]
    )
    assert np.abs(fd - Jx).max() < 1e-4 * max(1.0, np.abs(Jx).max())
    fdd = np.column_stack(
        [
            (reference.column_rhs(column.vle, column.feed_tray, column.holdup, x, np.array(u0), d + h * e) - f0) / h
            for e in np.eye(2)
        ]
    )
    assert np.abs(fdd - Jd).max() < 1e-4 * max(1.0, np.abs(Jd).max())


def test_region_certificate_holds_along_nonlinear_trajectories(column):
    """certify='region': one P over a polytope that holds every Jacobian of a small region. Then the
    Lyapunov decay holds at every sampled Jacobian of the region, and sqrt(xi^T P xi) of the
    augmented error decays at the certified rate on the nonlinear plant, from errors far larger than
    the linearisation of the points design allows, while the inputs move inside the region."""
    w = 0.005
    region = puio.Region(u=[(1.175 - w, 1.175 + w), (1.69 - w, 1.69 + w)], d=[(1.0, 1.0), (0.5, 0.5)], margin=0.005)
    dhat_bounds = [(0.95, 1.05), (0.45, 0.55)]
    obs = puio.design_observer(
        column.reduce(),
        region=region,
        method="lmi",
        certify="region",
        schedule=None,
        decay=0.01,
        radius=30.0,
        n_samples=500,
        dhat_bounds=dhat_bounds,
    )
    g = obs.guarantees
    assert g.certified == "region" and g.decay == 0.01
    assert g.sampled_decay.min() >= 0.01 - 1e-6
    u = lambda t: [1.175 + w * np.sin(t / 7), 1.69 - w * np.cos(t / 11)]  # noqa: E731
    x0 = column.steady_state(u(0.0), [1.0, 0.5])
    res = puio.simulate(
        column.reduce(),
        obs,
        t_end=120.0,
        dt=0.01,
        u=u,
        d=[1.0, 0.5],
        x0=x0,
        xhat0=x0 + 0.003 * np.r_[1, -1, 1, -1, 1],
        dhat0=[1.03, 0.52],
        record_every=20,
    )
    lo, hi = obs.region.composition_bounds(column)[:, 0], obs.region.composition_bounds(column)[:, 1]
    assert np.all((res.x >= lo) & (res.x <= hi)) and np.all((res.xhat >= lo) & (res.xhat <= hi))  # stays in it
    xi = np.hstack([res.error, res.d_error])
    v = np.sqrt(np.einsum("ti,ij,tj->t", xi, obs.P, xi))
    assert np.all(v <= v[0] * np.exp(-0.01 * res.t) * (1 + 1e-6))
    assert v[-1] < 0.5 * v[0]


def test_region_certificate_is_refused_for_the_wide_box(column):
    with pytest.raises(puio.DesignError, match="smaller region"):
        puio.design_observer(
            column.reduce(),
            region=puio.Region(**BOX),
            method="lmi",
            certify="region",
            schedule=None,
            decay=0.005,
            radius=30.0,
            n_samples=0,
        )
    with pytest.raises(puio.ArgumentError, match="method='lmi'"):
        puio.design_observer(column.reduce(), region=puio.Region(**BOX), certify="region")


def test_save_and_load_round_trip(tmp_path, column, observer):
    path = tmp_path / "nl.npz"
    observer.save(str(path))
    back = puio.load(path)
    assert isinstance(back, puio.NonlinearObserver)
    for name in ("E", "C", "U", "M", "K", "Phi", "P", "d_bounds"):
        assert np.array_equal(getattr(back, name), getattr(observer, name)), name
    assert back.guarantees.decay == observer.guarantees.decay
    assert np.array_equal(back.guarantees.sampled_decay, observer.guarantees.sampled_decay)
    u = [1.175, 1.69]
    a = puio.simulate(column, observer, t_end=5.0, dt=0.01, u=u, d=[1.02, 0.5], record_every=100)
    b = puio.simulate(column, back, t_end=5.0, dt=0.01, u=u, d=[1.02, 0.5], record_every=100)
    assert np.array_equal(a.dhat, b.dhat)
    # a tampered file is refused
    data = dict(np.load(path))
    data["U"] = -data["U"]
    np.savez(tmp_path / "bad.npz", **data)
    with pytest.raises(puio.ArgumentError, match="U E"):
        puio.load(tmp_path / "bad.npz")
    # gains negated, or a decay written in that the gains do not have: refused (recomputed on loading)
    data = dict(np.load(path))
    data["K"], data["Phi"] = -data["K"], -data["Phi"]
    np.savez(tmp_path / "bad.npz", **data)
    with pytest.raises(puio.ArgumentError, match="gain norm|stored decay"):
        puio.load(tmp_path / "bad.npz")
    data = dict(np.load(path))
    spec = puio.io.decode_json(data["spec"])
    spec["guarantees"]["decay"] = 1e9
    data["spec"] = puio.io.encode_json(spec)
    np.savez(tmp_path / "bad.npz", **data)
    with pytest.raises(puio.ArgumentError, match="stored decay 1e"):
        puio.load(tmp_path / "bad.npz")


def test_region_certificate_refuses_models_too_large_for_its_sdp():
    """41 trays made the SDP solver abort on a 32 GB allocation: it is refused before any LMI is built."""
    big = puio.Column(41, 21, 0.5, puio.ConstantVolatility(1.5))
    region = puio.Region(u=[(2.70, 2.71), (3.20, 3.21)], d=[(1.0, 1.0), (0.5, 0.5)])
    with pytest.raises(puio.DesignError, match="certify='points'"):
        puio.design_observer(big.reduce(), region=region, method="lmi", certify="region", schedule=None, n_samples=0)


def test_the_front_routes_method_and_certify_and_refuses_foreign_options(column, observer):
    """Each method is its own function with its own options; the front refuses one that the chosen
    design does not take, naming the option and the methods that take it."""
    from puio.observers.nonlinear_design import (
        METHODS,
        REGION_METHODS,
        design_nonlinear_lmi,
        design_nonlinear_region,
        design_nonlinear_riccati,
    )

    assert METHODS == {"riccati": design_nonlinear_riccati, "lmi": design_nonlinear_lmi}
    assert REGION_METHODS == {"lmi": design_nonlinear_region}
    direct = design_nonlinear_riccati(column.reduce(), region=puio.Region(**BOX), n_samples=200)
    assert np.array_equal(direct.K, observer.K) and np.array_equal(direct.P, observer.P)
    red, region = column.reduce(), puio.Region(**BOX)
    with pytest.raises(puio.ArgumentError, match=r"`radius` is not an option of method='riccati'.*method='lmi'"):
        puio.design_observer(red, region=region, radius=20.0)
    with pytest.raises(puio.ArgumentError, match=r"`process` is not an option of method='lmi'.*method='riccati'"):
        puio.design_observer(red, region=region, method="lmi", process=(0.0, 0.0, 0.0))
    with pytest.raises(puio.ArgumentError, match=r"`gain_bound` is not an option of certify='region'"):
        puio.design_observer(red, region=region, method="lmi", certify="region", schedule=None, gain_bound=5.0)
    with pytest.raises(puio.ArgumentError, match="certify"):
        puio.design_observer(red, region=region, certify="everywhere")


def test_the_observer_lowers_itself_and_shows_its_formulation(observer):
    assert type(observer.compiled()).__name__ == "NonlinearObserver"
    form = observer.form
    assert form.kind == observer.formulation and form.output == observer.output
    x = observer.column.steady_state([1.175, 1.69], [1.0, 0.5])
    assert np.array_equal(form.outputs(x), x[np.asarray(observer.measured) - 1])
