"""Gains scheduled along an unknown input (module ``puio.observers.schedule``): through the
observer's estimate or through the estimated profile. The compiled observer against the numpy
reference while the estimate crosses the nodes, the gains at the nodes against Riccati gains
computed again there, the weights' analytic facts, the file, and the arguments."""

import numpy as np
import pytest

import puio
from puio import reference
from puio.errors import ArgumentError
from puio.observers.riccati import riccati_gain
from puio.observers.schedule import profile_value

U0, D0 = [2.7, 3.2], [1.0, 0.5]
REGION = puio.Region(u=[(U0[0], U0[0]), (U0[1], U0[1])], d=[(0.95, 1.05), (0.44, 0.56)])


@pytest.fixture(scope="module")
def ew():
    return puio.Column(11, 6, 0.5, puio.ethanol_water())


def design(model, by="estimate", points=5, **kw):
    kw = dict(measured=[3, 8, 10], output="temperature", noise=0.05, **kw) if isinstance(model, puio.Column) else kw
    return puio.design_observer(
        model, region=REGION, unknown_inputs=("zF",), n_samples=10, schedule=("zF",), schedule_points=points,
        schedule_by=by, sample_time=0.5, process=(1e-6, 1e-2, 1e-4), **kw,
    )  # fmt: skip


@pytest.mark.parametrize("by", ["estimate", "profile"])
@pytest.mark.parametrize("formulation", ["dynamic", "compartment"])
def test_the_compiled_schedule_matches_the_numpy_reference(ew, by, formulation):
    model = ew if formulation == "dynamic" else ew.reduce([1, 3, 6, 9, 11], measured=[7, 9], output="temperature")
    obs = design(model, by, noise=0.05) if formulation == "compartment" else design(model, by)
    assert obs.formulation == formulation and obs.K.shape[0] == 5
    assert np.ptp(obs.K, axis=0).max() > 1e-3 * np.abs(obs.K).max()  # the gains differ along zF
    n, dt = 400, 0.02
    d_rows = np.array([D0 if k < 50 else [1.0, 0.53] for k in range(n + 1)])  # zF-hat crosses a node
    x0 = ew.steady_state(U0, D0)
    xhat0, dhat0 = np.clip(x0 + 0.004, 0, 1), np.array([0.49])
    res = puio.simulate(ew, obs, t_end=n * dt, dt=dt, u=U0, d=d_rows, x0=x0, xhat0=xhat0, dhat0=dhat0, check_step=False)
    s0 = np.r_[xhat0[obs.form.states] - obs.M @ reference.observer_outputs(obs, x0), dhat0]
    u_rows = np.tile(U0, (n + 1, 1))
    ref = reference.simulate_column(ew.vle, ew.feed_tray, ew.holdup, x0, dt, n, u_rows, d_rows, observer=obs, s0=s0)
    gap = reference.ELIMINATED_GAP if formulation == "compartment" else 1e-8
    assert np.abs(res.xhat - ref["xhat"]).max() < gap
    assert np.abs(res.dhat[:, 1] - ref["dhat"][:, 0]).max() < gap
    assert res.dhat[:, 1].min() < 0.5 < res.dhat[:, 1].max()  # the weights moved between nodes
    changed = np.abs(np.diff(res.weights, axis=0)).max(axis=1) > 1e-3
    assert changed.sum() > 10


def test_the_gains_at_the_nodes_are_the_riccati_gains_there(ew):
    obs = design(ew)
    Q = np.diag(np.r_[np.full(obs.n_observer_states, 1e-6), 1e-4])
    R = np.diag(np.full(3, 0.05**2 * 0.5))
    zf = np.linspace(0.44, 0.56, 5)
    assert [tuple(d) for _, d in obs.nodes] == [(1.0, z) for z in zf]
    for j, (u, d) in enumerate(obs.nodes):
        x = ew.steady_state(u, d)
        A, C = obs.form.jacobians(x, u, d)
        Kb, _ = riccati_gain(A, C, Q, R, 0.0)
        np.testing.assert_allclose(np.concatenate([obs.K[j], obs.Phi[j]]), Kb, rtol=1e-9, atol=1e-12)
        w = obs.weights(u, d)
        assert w[j] == 1.0 and w.sum() == 1.0
    # between two nodes, linear in the estimate; the measured F does not move the weights
    w = obs.weights(U0, [1.04, 0.5 + 0.25 * 0.03])
    np.testing.assert_allclose(w, [0, 0, 0.75, 0.25, 0], atol=1e-15)


def test_the_profile_value_is_the_nearest_point_of_the_node_polyline():
    values = np.array([0.1, 0.2, 0.4])
    states = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 2.0]])
    assert profile_value(values, states, np.array([0.5, 0.0])) == pytest.approx(0.15)
    assert profile_value(values, states, np.array([0.25, -3.0])) == pytest.approx(0.125)  # off the line
    assert profile_value(values, states, np.array([1.3, 0.5])) == pytest.approx(0.25)  # the second segment
    assert profile_value(values, states, np.array([-5.0, 0.0])) == 0.1  # clipped to the ends
    assert profile_value(values, states, np.array([1.0, 9.0])) == 0.4


def test_a_profile_schedule_follows_the_state_not_the_estimate(ew):
    obs = design(ew, "profile")
    assert obs.schedule_states.shape == (5, ew.trays)
    for j, (u, d) in enumerate(obs.nodes):
        x = ew.steady_state(u, d)
        np.testing.assert_allclose(obs.schedule_states[j], x, atol=1e-12)
        w = obs.weights(u, [1.0, 0.3], x)  # the estimate says 0.3; the profile says node j
        assert w[j] == pytest.approx(1.0, abs=1e-9)
    with pytest.raises(ArgumentError, match="profile"):
        obs.weights(U0, D0)


@pytest.mark.parametrize("by", ["estimate", "profile"])
def test_a_scheduled_observer_saves_loads_and_runs_the_same(ew, tmp_path, by):
    obs = design(ew, by)
    path = tmp_path / "obs.npz"
    obs.save(path)
    back = puio.load(path)
    np.testing.assert_array_equal(back.K, obs.K)
    assert back.scheduler.signals == [("d", 0)] and back.requested["schedule_by"] == by
    assert (back.schedule_states is None) == (by == "estimate")
    kw = dict(t_end=2.0, dt=0.02, u=U0, d=[1.0, 0.53], check_step=False)
    np.testing.assert_array_equal(puio.simulate(ew, back, **kw).dhat, puio.simulate(ew, obs, **kw).dhat)
    if by == "profile":  # the nodes' steady states are derived again on loading
        data = dict(np.load(path))
        data["schedule_states"] = data["schedule_states"] * (1 + 1e-6)
        np.savez(tmp_path / "bad.npz", **data)
        with pytest.raises(ArgumentError, match="schedule_states"):
            puio.load(tmp_path / "bad.npz")


@pytest.mark.parametrize(
    "kw, match",
    [
        (dict(schedule="T"), "'u', None or a sequence"),
        (dict(schedule=("V", "zF")), "which the region fixes"),
        (dict(schedule=("zF", "T")), "distinct inputs among"),
        (dict(schedule=("zF", "zF")), "distinct inputs among"),
        (dict(schedule=()), "at least one"),
        (dict(schedule=("L", "V"), schedule_points=5), "follows none"),
        (dict(schedule=("zF",), schedule_points=1), "schedule_points"),
        (dict(schedule=("zF",), schedule_by="state"), "'estimate' or 'profile'"),
        (dict(schedule=("F", "zF"), schedule_by="profile"), "one unknown input"),
        (dict(schedule=("F",), schedule_by="profile"), "F is measured"),
        (dict(schedule=None, schedule_points=5), "follows none"),
        (dict(schedule={"zF": 3}), "'u', None or a sequence"),
        (dict(schedule=("zF",), schedule_points=500), r"schedule_points.*\[2, 201\]"),
        (
            dict(schedule=("zF",), region=puio.Region(u=[(2.7, 2.7), (3.2, 3.2)], d=[(0.95, 1.05), (0.5, 0.5)])),
            "which the region fixes",
        ),
        (
            dict(
                schedule_by="profile",
                schedule=("zF",),
                region=puio.Region(u=[(2.7, 2.7), (3.2, 3.2)], d=[(0.95, 1.05), (0.5, 0.5)]),
            ),
            "which the region fixes",
        ),
    ],
)
def test_bad_schedules_are_refused_by_name(ew, kw, match):
    kw = {"region": REGION, **kw}
    with pytest.raises(ArgumentError, match=match):
        puio.design_observer(
            ew, measured=[3, 8, 10], output="temperature", noise=0.05, unknown_inputs=("zF",), n_samples=0, **kw,
        )  # fmt: skip


def test_a_schedule_may_be_one_name_or_an_array_of_names(ew):
    one = puio.design_observer(
        ew, region=REGION, measured=[3, 8, 10], output="temperature", noise=0.05, unknown_inputs=("zF",),
        n_samples=0, schedule="zF", schedule_points=3,
    )  # fmt: skip
    assert one.scheduler.signals == [("d", 0)] and one.K.shape[0] == 3
    obs = puio.design_observer(
        ew, region=REGION, measured=[3, 8, 10], output="temperature", noise=0.05, unknown_inputs=("zF",),
        n_samples=0, schedule=np.array(["zF"]), schedule_points=3,
    )  # fmt: skip
    assert obs.requested["schedule"] == ["zF"] and obs.K.shape[0] == 3


def test_the_lv_nodes_are_those_with_a_feasible_point(ew, tmp_path):
    # L = 1.8 has no feasible operating point at V = 3.2 (V >= L + F): the (L, V) nodes are the grid's
    # values that have one, as before schedules along d existed; the file loads
    reg = puio.Region(u=[(1.8, 2.7), (3.2, 3.2)], d=[(0.95, 1.05), (0.44, 0.56)])
    obs = puio.design_observer(
        ew, region=reg, measured=[3, 8, 10], output="temperature", noise=0.05, unknown_inputs=("zF",), n_samples=5
    )
    assert [float(u[0]) for u, _ in obs.nodes] == [2.25, 2.7]
    obs.save(tmp_path / "lv.npz")
    np.testing.assert_array_equal(puio.load(tmp_path / "lv.npz").K, obs.K)


def test_a_certificate_covers_only_the_grid_points_where_one_gain_runs():
    from puio.observers.schedule import assigned_points

    reg = puio.Region(u=[(2.7, 2.7), (3.2, 3.2)], d=[(1.0, 1.0), (0.45, 0.55)])
    pts = [(np.array([2.7, 3.2]), np.array([1.0, z])) for z in (0.45, 0.5, 0.55)]
    nodes = [(np.array([2.7, 3.2]), np.array([1.0, z])) for z in (0.45, 0.55)]
    assert assigned_points(pts, nodes, ("zF",), reg) == [[0], [2]]  # 0.5 runs a blend of both gains
    assert assigned_points(pts, nodes, None, reg) == [[0, 1, 2]]


def test_tuning_keeps_the_schedule_and_designs_its_candidates_on_the_slice(ew):
    from puio.online.tuning import _design_arguments, _slice_options

    obs = design(ew, "profile")
    _, _, opts = _design_arguments(obs, None, None, {})
    assert opts["schedule"] == ["zF"] and opts["schedule_by"] == "profile" and opts["schedule_points"] == 5
    on_slice = _slice_options(opts)  # the slice fixes d: no schedule along it
    assert on_slice["schedule"] is None and "schedule_by" not in on_slice and "schedule_points" not in on_slice
    assert _slice_options({"schedule": ("L", "zF"), "schedule_points": 3})["schedule"] == ("L",)
    assert _slice_options({"schedule": "u"}) == {"schedule": "u"}


def test_diagnosability_uses_the_gains_in_use_at_the_middle(ew):
    from puio.online.diagnosability import _over_nodes

    obs = design(ew)
    V = np.random.default_rng(0).random((5, 3, 3))
    np.testing.assert_allclose(_over_nodes(obs, V), V[2])  # zF = 0.5 is node 2: its gains alone
    plain = puio.design_observer(
        ew, region=REGION, measured=[3, 8, 10], output="temperature", noise=0.05, unknown_inputs=("zF",), n_samples=0
    )
    np.testing.assert_allclose(_over_nodes(plain, V[:1]), V[0])


def test_schedulers_on_an_estimate_are_refused_where_no_estimate_is():
    sched = puio.MultilinearScheduler([[0.4], [0.6]], signals=[("d", 0)])
    E, C = np.eye(2), np.eye(2)
    A, B, R = np.stack([-np.eye(2)] * 2), np.zeros((2, 2, 1)), np.ones((2, 2, 1))
    with pytest.raises(ArgumentError, match="polytopic system schedules on u and y"):
        puio.PolytopicSystem(E, C, A, B, R, scheduler=sched)


def test_a_node_without_an_operating_point_is_refused_by_name(ew):
    # (L, V) = (2.2, 3.2) is feasible on the grid only at F = 1.05; the node's gain is designed at the
    # middle of d (F = 1.0), where V >= L + F
    reg = puio.Region(u=[(2.2, 2.7), (3.0, 3.2)], d=[(0.95, 1.05), (0.44, 0.56)])
    with pytest.raises(puio.DesignError, match=r"no feasible operating point of the region at L = 2.2, V = 3.2"):
        puio.design_observer(
            ew, region=reg, measured=[3, 8, 10], output="temperature", noise=0.05, unknown_inputs=("zF",),
            n_samples=0,
        )  # fmt: skip
