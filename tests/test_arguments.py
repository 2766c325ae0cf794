"""Numbers are numbers, and the raw-error paths: every bad argument is a puio
error naming it; numpy scalars and float32 are accepted."""

from __future__ import annotations

import numpy as np
import pytest

import puio
from puio._util import validate as _validate
from puio.observers.gain_matrices import observer_gain_matrices


@pytest.fixture(scope="module")
def paper():
    return puio.examples.paper()


@pytest.fixture(scope="module")
def observer(paper):
    return puio.design_observer(paper, decay=0.3, radius=30.0)


@pytest.fixture(scope="module")
def column():
    return puio.Column(5, 3, 0.5, puio.ConstantVolatility(1.5))


def _run(sys_, obs, **kw):
    args = dict(t_end=1.0, dt=0.1, u=[0.0, 0.0], d=[0.0, 0.0])
    return puio.simulate(sys_, obs, **{**args, **kw})


# --- the converter ---------------------------------------------------------------------------


@pytest.mark.parametrize(
    "bad", [True, False, np.True_, "2", b"2", 1j, np.complex128(1), None, [1.0], object(), np.array([1.0, 2.0])]
)
def test_real_refuses_what_is_not_a_real_number(bad):
    with pytest.raises(puio.ArgumentError, match="`x`"):
        _validate.real("x", bad)


@pytest.mark.parametrize(
    ("good", "value"),
    [
        (2, 2.0),
        (np.int8(3), 3.0),
        (np.uint64(4), 4.0),
        (np.float32(0.1), 0.1),
        (np.float16(0.5), 0.5),
        (np.float64(0.25), 0.25),
        (np.array(1.5), 1.5),
        (np.array(7, dtype=np.int32), 7.0),
    ],
)
def test_real_accepts_numpy_scalars_and_float32(good, value):
    v = _validate.real("x", good)
    assert type(v) is float and v == value


@pytest.mark.parametrize("big", [10**400, -(10**400), [10**400, 1]])
def test_values_too_large_for_a_float_are_puio_errors(big):
    with pytest.raises(puio.ArgumentError, match="too large for a float"):
        _validate.as_array("x", big) if isinstance(big, list) else _validate.real("x", big)


@pytest.mark.parametrize(
    "bad",
    [
        [True, 1.0],
        ["0.0", "0.0"],
        [1j, 0.0],
        np.array([1 + 0j, 0]),
        np.array([True, False]),
        np.array(["1", "2"]),
        np.array([1.0, "x"], dtype=object),
        [[1.0, 2.0], [3.0, None]],
    ],
)
def test_as_array_refuses_bool_strings_complex(bad):
    with pytest.raises(puio.ArgumentError, match="`x`"):
        _validate.as_array("x", bad)


def test_as_array_converts_float32_and_integer_arrays():
    a = _validate.as_array("x", np.array([0.1, 0.2], dtype=np.float32))
    assert a.dtype == np.float64 and np.allclose(a, [0.1, 0.2], rtol=1e-7)
    assert _validate.as_array("x", np.array([1, 2], dtype=np.int16)).tolist() == [1.0, 2.0]
    assert _validate.as_array("x", np.array([1.0, 2], dtype=object)).tolist() == [1.0, 2.0]


@pytest.mark.parametrize("bad", [True, 1.5, "3", np.float64(3.0), 3j, None])
def test_integer_refuses_bool_floats_strings(bad):
    with pytest.raises(puio.ArgumentError, match="`n`"):
        _validate.integer("n", bad)


def test_integer_like_accepts_integral_floats_only():
    assert _validate.integer_like("n", 3.0) == 3 and _validate.integer_like("n", np.int32(4)) == 4
    for bad in (3.5, True, float("nan"), "3"):
        with pytest.raises(puio.ArgumentError):
            _validate.integer_like("n", bad)


def test_huge_integers_are_reported_briefly():
    with pytest.raises(puio.ArgumentError, match="digits") as info:
        _validate.integer("n", 10**400, maximum=10)
    assert len(str(info.value)) < 200


# --- the public entry points -----------------------------------------------------------------


def _cases(paper, observer, column):
    sched = paper.scheduler if paper is not None else None
    ok_u = [2.70629, 3.20629]
    return {
        "dt=True": lambda: _run(paper, observer, dt=True),
        "t_end='1'": lambda: _run(paper, observer, t_end="1"),
        "dt=10**400": lambda: _run(paper, observer, dt=10**400),
        "dt=0": lambda: _run(paper, observer, dt=0),
        "dt=nan": lambda: _run(paper, observer, dt=float("nan")),
        "u strings": lambda: _run(paper, observer, u=["0.0", "0.0"]),
        "u complex": lambda: _run(paper, observer, u=np.array([1j, 0])),
        "u bools": lambda: _run(paper, observer, u=[True, False]),
        "u 10**400": lambda: _run(paper, observer, u=[10**400, 0]),
        "u callable wrong width after t=0": lambda: _run(paper, observer, u=lambda t: [0, 0] if t == 0 else [0, 0, 0]),
        "u callable strings": lambda: _run(paper, observer, u=lambda t: ["0", "0"]),
        "u callable complex after t=0": lambda: _run(paper, observer, u=lambda t: [0, 1j * t]),
        "u callable raising later": lambda: _run(paper, observer, u=lambda t: [0, 0] if t < 0.5 else 1 / 0),
        "d bools": lambda: _run(paper, observer, d=[True, True]),
        "noise string": lambda: _run(paper, observer, noise="0.1"),
        "seed 1.5": lambda: _run(paper, observer, noise=0.1, seed=1.5),
        "seed True": lambda: _run(paper, observer, noise=0.1, seed=True),
        "record_every True": lambda: _run(paper, observer, record_every=True),
        "xhat0 strings": lambda: _run(paper, observer, xhat0=["0"] * 5),
        "decay True": lambda: puio.design_observer(paper, decay=True),
        "decay 10**400": lambda: puio.design_observer(paper, decay=10**400),
        "radius '30'": lambda: puio.design_observer(paper, decay=0.3, radius="30"),
        "margin True": lambda: puio.design_observer(paper, decay=0.3, margin=True),
        "gain_bound 1j": lambda: puio.design_observer(paper, decay=0.3, gain_bound=1j),
        "algebraic_weight nan": lambda: puio.design_observer(paper, decay=0.3, algebraic_weight=float("nan")),
        "algebraic_weight '1'": lambda: puio.design_observer(paper, decay=0.3, algebraic_weight="1"),
        "solver NOPE": lambda: puio.design_observer(paper, decay=0.3, solver="NOPE"),
        "solver 3": lambda: puio.design_observer(paper, decay=0.3, solver=3),
        "solver_options 3": lambda: puio.design_observer(paper, decay=0.3, solver_options=3),
        "solver_options unknown": lambda: puio.design_observer(paper, decay=0.3, radius=30.0, solver_options={"no": 1}),
        "solver_options keys": lambda: puio.design_observer(paper, decay=0.3, solver_options={1: 2}),
        "method x": lambda: puio.design_observer(paper, decay=0.3, method="x"),
        "variant x": lambda: puio.design_observer(paper, decay=0.3, variant="x"),
        "verbose 'yes'": lambda: puio.design_observer(paper, decay=0.3, verbose="yes"),
        "gain matrices E string": lambda: observer_gain_matrices("x", paper.C),
        "gain matrices C None": lambda: observer_gain_matrices(paper.E, None),
        "gain matrices C width": lambda: observer_gain_matrices(paper.E, paper.C[:, :3]),
        "gain matrices weight nan": lambda: observer_gain_matrices(paper.E, paper.C, algebraic_weight=float("nan")),
        "gain matrices variant": lambda: observer_gain_matrices(paper.E, paper.C, variant="x"),
        "gain matrices A shape": lambda: observer_gain_matrices(paper.E, paper.C, A=np.eye(2)),
        "from_vertices ['x']": lambda: puio.PolytopicSystem.from_vertices(["x"]),
        "from_vertices 'x'": lambda: puio.PolytopicSystem.from_vertices("x"),
        "from_vertices None": lambda: puio.PolytopicSystem.from_vertices(None),
        "from_vertices scheduler": lambda: puio.PolytopicSystem.from_vertices([paper.vertex(0)], scheduler="s"),
        "vertex(99)": lambda: paper.vertex(99),
        "vertex(-1)": lambda: paper.vertex(-1),
        "vertex(True)": lambda: paper.vertex(True),
        "vertex(1.0)": lambda: paper.vertex(1.0),
        "weights_at wrong width": lambda: sched.weights_at([1, 2, 3]),
        "weights_at strings": lambda: sched.weights_at(["1", "2"]),
        "weights u too short": lambda: sched.weights(u=[1.0]),
        "weights u strings": lambda: sched.weights(u=["1", "2"]),
        "error_matrix wrong width": lambda: observer.error_matrix([1.0]),
        "scheduler index True": lambda: puio.MultilinearScheduler([[0], [1]], signals=[("u", True)]),
        "scheduler signals None": lambda: puio.MultilinearScheduler([[0], [1]], signals=None),
        "scheduler points strings": lambda: puio.MultilinearScheduler([["0"], ["1"]], signals=[("u", 0)]),
        "Antoine('x', 1, 1)": lambda: puio.Antoine("x", 1.0, 1.0),
        "Antoine units": lambda: puio.Antoine(1.0, 1.0, 1.0, units=3),
        "Antoine psat strings": lambda: puio.Antoine(8.0, 1730.0, 233.0).psat("100"),
        "Antoine boiling_point 0": lambda: puio.Antoine(8.0, 1730.0, 233.0).boiling_point(0.0),
        "VanLaar(True, 1)": lambda: puio.VanLaar(True, 1.0),
        "VanLaar ln_gamma strings": lambda: puio.VanLaar(1.0, 1.0).ln_gamma(["0.5"]),
        "alpha '2'": lambda: puio.ConstantVolatility("2"),
        "alpha True": lambda: puio.ConstantVolatility(True),
        "trays '41'": lambda: puio.Column("41", 21, 0.5, puio.ConstantVolatility(1.5)),
        "trays True": lambda: puio.Column(True, 2, 0.5, puio.ConstantVolatility(1.5)),
        "holdup True": lambda: puio.Column(5, 3, True, puio.ConstantVolatility(1.5)),
        "holdup complex": lambda: puio.Column(5, 3, 0.5 + 0j, puio.ConstantVolatility(1.5)),
        "rhs bools": lambda: column.rhs([True] * 5, ok_u, [1.0, 0.5]),
        "rhs u strings": lambda: column.rhs([0.5] * 5, ["2.7", "3.2"], [1.0, 0.5]),
        "steady_state u complex": lambda: column.steady_state([2.7 + 1j, 3.2], [1.0, 0.5]),
        "reduce dynamic_trays True": lambda: column.reduce(dynamic_trays=[True, 3, 5]),
        "reduce dynamic_trays '3'": lambda: column.reduce(dynamic_trays=[1, "3", 5]),
        "linearize measured 2.5": lambda: column.reduce().linearize(ok_u, [1.0, 0.5], measured=[2.5]),
        "linearize measured True": lambda: column.reduce().linearize(ok_u, [1.0, 0.5], measured=[True]),
        "rk4_max_step strings": lambda: puio.rk4_max_step(["x"]),
        "rk4_max_step bools": lambda: puio.rk4_max_step([True]),
        "rk4_max_step nan": lambda: puio.rk4_max_step([float("nan")]),
        "simulate_many(None)": lambda: puio.simulate_many(None),
        "simulate_many('ab')": lambda: puio.simulate_many("ab"),
        "simulate_many one mapping": lambda: puio.simulate_many({"plant": paper}),
        "simulate_many executor 'x'": lambda: puio.simulate_many([dict(plant=paper)], executor="x"),
        "simulate_many max_workers True": lambda: puio.simulate_many([dict(plant=paper)], max_workers=True),
        "simulate_many max_workers 0": lambda: puio.simulate_many([dict(plant=paper)], max_workers=0),
        "simulate_many progress 'no'": lambda: puio.simulate_many([dict(plant=paper)], progress="no"),
        "estimate y strings": lambda: puio.estimate(observer, t=[0.0, 0.1], y=[["0", "0"], ["0", "0"]], u=[0.0, 0.0]),
        "estimate y complex": lambda: puio.estimate(observer, t=[0.0, 0.1], y=np.zeros((2, 2)) + 1j, u=[0.0, 0.0]),
        "PIObserver(1, ...)": lambda: puio.PIObserver(*([1.0] * 12), scheduler=None, guarantees=observer.guarantees),
        "PIObserver strings": lambda: puio.PIObserver(
            **{**_gains(observer), "N": "x"}, scheduler=observer.scheduler, guarantees=observer.guarantees
        ),
        "PIObserver P not PD": lambda: puio.PIObserver(
            **{**_gains(observer), "P": -observer.P}, scheduler=observer.scheduler, guarantees=observer.guarantees
        ),
        "PIObserver U wrong": lambda: puio.PIObserver(
            **{**_gains(observer), "U": 2 * observer.U}, scheduler=observer.scheduler, guarantees=observer.guarantees
        ),
        "PIObserver shapes": lambda: puio.PIObserver(
            **{**_gains(observer), "L": observer.L[:, :2, :]},
            scheduler=observer.scheduler,
            guarantees=observer.guarantees,
        ),
        "PIObserver guarantees None": lambda: puio.PIObserver(
            **_gains(observer), scheduler=observer.scheduler, guarantees=None
        ),
        "PIObserver scheduler 'x'": lambda: puio.PIObserver(
            **_gains(observer), scheduler="x", guarantees=observer.guarantees
        ),
    }


def _gains(obs):
    return {k: getattr(obs, k) for k in ("U", "M", "N", "G", "L", "H", "Phi", "K", "P", "offset", "E", "C")}


_NAMES = list(_cases(*([None] * 3)).keys())


@pytest.mark.parametrize("case", _NAMES)
def test_every_bad_argument_is_a_puio_error(case, paper, observer, column):
    call = _cases(paper, observer, column)[case]
    with pytest.raises(puio.PuioError) as info:
        call()
    assert isinstance(info.value, (ValueError, RuntimeError, ArithmeticError)), type(info.value)
    assert "`" in str(info.value) or "solver" in str(info.value), f"{case}: the message names no argument"


def test_numpy_scalars_and_float32_are_accepted(paper, observer):
    a = _run(paper, observer, t_end=np.int64(1), dt=np.float32(0.1), u=np.zeros(2, np.float32), d=np.zeros(2))
    b = _run(paper, observer)
    assert a.n_samples == b.n_samples == 11
    np.testing.assert_array_equal(a.xhat, b.xhat)
    obs = puio.design_observer(paper, decay=np.float32(0.3), radius=np.int64(30))
    assert obs.decay >= 0.3 - 1e-7


def test_rk4_max_step_of_tiny_and_huge_eigenvalues():
    assert puio.rk4_max_step([-1e-310]) == float("inf")  # was 0.0 (overflow, then NaN)
    assert puio.rk4_max_step([-1.0]) == pytest.approx(2.785293563405, rel=1e-10)
    assert puio.rk4_max_step([-1e300]) == pytest.approx(2.785293563405e-300, rel=1e-10)
    assert puio.rk4_max_step([-2.0, -1e-310]) == pytest.approx(2.785293563405 / 2, rel=1e-10)
    # scale invariance: h*(c lam) = h*(lam) / c, on complex eigenvalues too
    lam = np.array([-1 + 3j, -0.2 + 0.1j])
    assert puio.rk4_max_step(lam * 1e-200) == pytest.approx(puio.rk4_max_step(lam) * 1e200, rel=1e-10)
