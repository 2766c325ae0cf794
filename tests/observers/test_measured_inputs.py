"""Measured disturbances: a nonlinear observer designed with ``unknown_inputs=("zF",)`` is given the
feed flow. Its Jacobians are those of the both-unknown design without the F row and column, its run
matches the numpy reference in each formulation, a noise-free run with the true F converges to the
true zF, simulate and estimate feed it the measured F (``dhat`` in the full layout), it saves and
loads, and bad arguments are refused by name."""

import json

import numpy as np
import pytest

import puio
from puio import reference
from puio.errors import ArgumentError, DesignError, DimensionError
from puio.observers.formulation import formulation

U0, D0 = [2.7, 3.2], [1.0, 0.5]


@pytest.fixture(scope="module")
def ew():
    return puio.Column(11, 6, 0.5, puio.ethanol_water())


@pytest.fixture(scope="module")
def cv():
    return puio.Column(11, 6, 0.5, puio.ConstantVolatility(1.5))


def region(w=0.03):
    return puio.Region(u=[(U0[0] - w, U0[0] + w), (U0[1] - w, U0[1] + w)], d=[(0.95, 1.1), (0.45, 0.55)])


def test_the_jacobians_drop_the_measured_input(ew):
    red = ew.reduce([1, 3, 6, 9, 11], measured=[7, 9], output="temperature")
    x = ew.steady_state(U0, D0)
    for model, meas in ((ew, [3, 8, 10]), (red, None)):
        both = formulation(model, meas, "temperature")
        for keep, name in ((1, "zF"), (0, "F")):
            one = formulation(model, meas, "temperature", (name,))
            xf = both.full_state(x, np.array(U0), np.array(D0))
            A2, C2 = both.jacobians(xf, np.array(U0), np.array(D0))
            A1, C1 = one.jacobians(xf, np.array(U0), np.array(D0))
            n = both.n
            rows = list(range(n)) + [n + keep]
            np.testing.assert_array_equal(A1, A2[np.ix_(rows, rows)])
            np.testing.assert_array_equal(C1, C2[:, rows])


def run_both(col, obs, n=150, dt=0.01):
    """The compiled loop and the numpy reference with F given to the observer, a feed step at step 50."""
    u_rows = np.array([U0 if k < 100 else [U0[0] + 0.01, U0[1]] for k in range(n + 1)])
    d_rows = np.array([D0 if k < 50 else [1.04, 0.52] for k in range(n + 1)])
    x0 = col.steady_state(U0, D0)
    xhat0 = np.clip(x0 + 0.005, 0, 1)
    dhat0 = np.array([0.51])
    res = puio.simulate(
        col, obs, t_end=n * dt, dt=dt, u=u_rows, d=d_rows, x0=x0, xhat0=xhat0, dhat0=dhat0, check_step=False
    )
    s0 = np.r_[xhat0[obs.form.states] - obs.M @ reference.observer_outputs(obs, x0), dhat0]
    ref = reference.simulate_column(col.vle, col.feed_tray, col.holdup, x0, dt, n, u_rows, d_rows, observer=obs, s0=s0)
    return res, ref


@pytest.mark.parametrize("case", ["descriptor-composition", "dynamic-temperature", "compartment-temperature"])
def test_each_formulation_with_f_measured_matches_the_numpy_reference(ew, cv, case):
    if case == "descriptor-composition":
        col, model, kw = cv, cv, dict(measured=[3, 9])
    elif case == "dynamic-temperature":
        col, model, kw = ew, ew, dict(measured=[3, 8, 10], output="temperature", noise=0.05)
    else:
        col, model, kw = ew, ew.reduce([1, 3, 6, 9, 11], measured=[7, 9], output="temperature"), dict(noise=0.05)
    obs = puio.design_observer(model, region=region(), unknown_inputs=("zF",), n_samples=0, **kw)
    assert obs.unknown_inputs == ("zF",) and obs.measured_inputs == ("F",)
    assert obs.Phi.shape[1] == 1 and obs.P.shape == (obs.n_observer_states + 1,) * 2
    assert obs.formulation == case.split("-")[0]
    res, ref = run_both(col, obs)
    assert np.abs(res.x - ref["x"]).max() < 1e-11
    gap = reference.ELIMINATED_GAP if obs.formulation == "compartment" else 1e-8
    assert np.abs(res.xhat - ref["xhat"]).max() < gap
    assert np.abs(res.dhat[:, 1] - ref["dhat"][:, 0]).max() < gap
    # dhat in the full (F, zF) layout: the measured F as the observer was given it (no input noise: d's)
    assert res.dhat.shape == (151, 2)
    np.testing.assert_array_equal(res.dhat[:, 0], res.d[:, 0])


def test_with_the_true_f_the_zf_observer_converges_to_the_true_zf_and_estimate_agrees():
    plant = puio.examples.ethanol_water_column(trays=21, V=1.2)
    col, u, d = plant.column, plant.u, plant.d
    trays = puio.sensor_layout(
        col, u, d, n_sensors=3, output="temperature", noise=0.05, criterion="information", unknown=("zF",)
    ).trays
    reg = puio.Region(u=[(u[0], u[0]), (u[1], u[1])], d=[(d[0] - 0.02, d[0] + 0.02), (d[1] - 0.02, d[1] + 0.02)])
    obs = puio.design_observer(
        col, region=reg, measured=trays, output="temperature", noise=0.05, sample_time=0.5,
        unknown_inputs=("zF",), process=(1e-8, 1e-2, 1e-6), n_samples=0,
    )  # fmt: skip
    with pytest.raises(DesignError, match="refused before solving.*measure F"):  # both unknown: ill-posed here
        puio.design_observer(col, region=reg, measured=trays, output="temperature", noise=0.05, n_samples=0)
    zf_new = d[1] + 0.01
    step = np.array([d[0], zf_new])
    res = puio.simulate(col, obs, t_end=120.0, dt=0.05, u=u, d=lambda t: step if t >= 20 else d, record_every=10)
    assert abs(res.dhat[-1, 1] - zf_new) < 1e-5  # the zF of the plant, read from the temperatures alone
    assert np.abs(res.dhat[res.t <= 19.5, 1] - d[1]).max() < 1e-8  # no bias before the step
    np.testing.assert_array_equal(res.dhat[:, 0], res.d[:, 0])
    # the same record, sampled, through estimate with the recorded F
    y = res.y
    est = puio.estimate(obs, res.t, res.u, y, d=res.d[:, :1])
    assert est.u.shape == (res.t.size, 2) and est.dhat.shape == (res.t.size, 2)
    np.testing.assert_array_equal(est.dhat[:, 0], res.d[:, 0])
    assert abs(est.dhat[-1, 1] - zf_new) < 1e-4
    # a flowmeter's noise reaches the observer, not the plant
    noisy = puio.simulate(col, obs, t_end=10.0, dt=0.05, u=u, d=d, input_noise={"F": 0.002}, seed=3, record_every=10)
    np.testing.assert_array_equal(noisy.d[:, 0], d[0])
    assert 0.0 < np.abs(noisy.dhat[:, 0] - d[0]).max() < 0.01 and noisy.info["input_noise"] == {"F": 0.002}
    again = puio.simulate(col, obs, t_end=10.0, dt=0.05, u=u, d=d, input_noise={"F": 0.002}, seed=3, record_every=10)
    np.testing.assert_array_equal(noisy.dhat, again.dhat)


def test_save_and_load_keep_the_unknown_inputs(cv, tmp_path):
    obs = puio.design_observer(cv, region=region(), measured=[3, 9], unknown_inputs=("F",), n_samples=20)
    assert obs.measured_inputs == ("zF",) and "unknown_inputs=('F',)" in repr(obs)
    path = tmp_path / "obs.npz"
    obs.save(path)
    back = puio.load(path)
    assert back.unknown_inputs == ("F",) and back.requested["unknown_inputs"] == ["F"]
    for name in ("K", "Phi", "P", "U", "C", "d_bounds"):
        np.testing.assert_array_equal(getattr(back, name), getattr(obs, name))
    kw = dict(t_end=0.5, dt=0.01, u=U0, d=[1.02, 0.5], check_step=False)
    np.testing.assert_array_equal(puio.simulate(cv, back, **kw).dhat, puio.simulate(cv, obs, **kw).dhat)


def test_the_region_certificate_with_f_measured(cv):
    small = puio.Column(5, 3, [0.5] * 5, puio.ConstantVolatility(1.5))
    reg = puio.Region(u=[(2.7, 2.75), (3.2, 3.25)], d=[(0.99, 1.01), (0.49, 0.51)], x=None, grid=2)
    obs = puio.design_observer(
        small.reduce(measured=[2, 4]), region=reg, method="lmi", certify="region", schedule=None, decay=0.01,
        unknown_inputs=("zF",), n_samples=50,
    )  # fmt: skip
    assert obs.guarantees.certified == "region" and obs.Phi.shape == (1, 1, 2)
    assert obs.guarantees.sampled_decay.min() >= 0.01 - 1e-6


@pytest.mark.parametrize("bad", ["T", (), ("zF", "zF"), ("F", "x"), 3])
def test_bad_unknown_inputs_are_refused_by_name(cv, bad):
    with pytest.raises(ArgumentError, match="unknown_inputs"):
        puio.design_observer(cv, region=region(), measured=[3, 9], unknown_inputs=bad, n_samples=0)


def test_the_measured_inputs_must_be_given(cv):
    obs = puio.design_observer(cv, region=region(), measured=[3, 9], unknown_inputs=("zF",), n_samples=0)
    both = puio.design_observer(cv, region=region(), measured=[3, 9], n_samples=0)
    t = np.arange(11) * 0.01
    y = np.tile(cv.steady_state(U0, D0)[[2, 8]], (11, 1))
    with pytest.raises(ArgumentError, match="`d` is required.*'F'"):
        puio.estimate(obs, t, U0, y)
    with pytest.raises(DimensionError, match="`d` must hold"):
        puio.estimate(obs, t, U0, y, d=np.ones((11, 2)))
    with pytest.raises(ArgumentError, match="`d`: this observer measures no input"):
        puio.estimate(both, t, U0, y, d=np.ones((11, 1)))
    with pytest.raises(ArgumentError, match="`input_noise`"):
        puio.simulate(cv, both, t_end=0.1, dt=0.01, u=U0, d=D0, input_noise=0.01)
    with pytest.raises(ArgumentError, match="input_noise"):
        puio.simulate(cv, obs, t_end=0.1, dt=0.01, u=U0, d=D0, input_noise={"zF": 0.01})
    with pytest.raises(ArgumentError, match="`d0`"):
        obs.start(U0, y[0])
    est = puio.estimate(obs, t, U0, y, d=[1.0])  # a constant measured F
    np.testing.assert_array_equal(est.dhat[:, 0], 1.0)


def test_the_plant_targets_on_a_shorter_column():
    """The benchmark's claim (benches/python/bench_plant.py) at a smaller cost: 21 trays, four sensors
    from sensor_layout, 0.05 degC of noise sampled every 0.5 min, a flowmeter with 0.002 kmol/min of
    noise: no bias before a +0.01 step of zF, within 0.002 of it 60 min after."""
    plant = puio.examples.ethanol_water_column(trays=21, V=1.2)
    col, u, d = plant.column, plant.u, plant.d
    trays = puio.sensor_layout(
        col, u, d, n_sensors=4, output="temperature", noise=0.05, criterion="information", unknown=("zF",),
        tolerate_loss=True,
    ).trays  # fmt: skip
    reg = puio.Region(u=[(u[0], u[0]), (u[1], u[1])], d=[(d[0] - 0.02, d[0] + 0.02), (d[1] - 0.02, d[1] + 0.02)])
    obs = puio.design_observer(
        col, region=reg, measured=trays, output="temperature", noise=0.05, sample_time=0.5,
        unknown_inputs=("zF",), process=(1e-8, 1e-2, 1e-7), n_samples=0,
    )  # fmt: skip
    step = np.array([d[0], d[1] + 0.01])
    sim = puio.simulate(col, t_end=160.0, dt=0.05, u=u, d=lambda t: step if t >= 80 else d, record_every=10)
    rng = np.random.default_rng(7)
    xs = sim.x[:, np.asarray(trays) - 1]
    y = col.vle.bubble_point(xs.ravel()).reshape(xs.shape) + 0.05 * rng.standard_normal(xs.shape)
    f = sim.d[:, :1] + 0.002 * rng.standard_normal((sim.t.size, 1))
    est = puio.estimate(obs, sim.t, sim.u, y, d=f)
    e = est.dhat[:, 1] - sim.d[:, 1]
    assert abs(e[(est.t >= 50) & (est.t < 80)].mean()) < 1e-3
    assert abs(e[np.searchsorted(est.t, 140.0)]) < 2e-3


def test_a_file_written_before_measured_inputs_loads_as_both_unknown(cv, tmp_path):
    obs = puio.design_observer(cv, region=region(), measured=[3, 9], n_samples=0)
    path, old = tmp_path / "new.npz", tmp_path / "old.npz"
    obs.save(path)
    arrays = dict(np.load(path, allow_pickle=False))
    spec = json.loads(str(arrays["spec"]))
    del spec["unknown_inputs"], spec["requested"]["unknown_inputs"]  # as written before the key existed
    arrays["spec"] = np.array(json.dumps(spec))
    np.savez(old, **arrays)
    back = puio.load(old)
    assert back.unknown_inputs == ("F", "zF") and back.measured_inputs == ()
    np.testing.assert_array_equal(back.Phi, obs.Phi)
    spec["unknown_inputs"] = ["zF", "zF"]
    arrays["spec"] = np.array(json.dumps(spec))
    np.savez(old, **arrays)
    with pytest.raises(ArgumentError, match="repeat"):
        puio.load(old)
