"""The compiled column core (VLE, RHS, RK4) against the numpy reference and analytic facts."""

import threading

import numpy as np
import pytest
from column_setup import VLES, feasible_inputs, monotone_profile

import puio
from puio import reference


@pytest.mark.parametrize("vle_name", list(VLES))
@pytest.mark.parametrize("n", [3, 5, 41, 161])
def test_rhs_matches_numpy_reference(rng, vle_name, n):
    vle = VLES[vle_name]()
    for _ in range(10):
        feed = int(rng.integers(2, n))  # 2..n-1
        holdup = rng.uniform(0.2, 3.0, n)
        col = puio.Column(n, feed, holdup, vle)
        x = monotone_profile(rng, n)
        u, d = feasible_inputs(rng)
        got = col.rhs(x, u, d)
        want = reference.column_rhs(vle, feed, holdup, x, u, d)
        scale = np.max(np.abs(want))
        assert np.max(np.abs(got - want)) <= 1e-12 * scale, (got - want) / scale


@pytest.mark.parametrize("vle_name", list(VLES))
def test_vle_matches_numpy_reference_on_all_of_0_1(vle_name):
    vle = VLES[vle_name]()
    x = np.linspace(0.0, 1.0, 2001)
    y, k, t = vle.equilibrium(x)
    yr, kr, tr = reference.vle(vle, x)
    np.testing.assert_allclose(y, yr, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(k, kr, rtol=1e-9, atol=1e-12)
    if vle_name == "ethanol-water":
        np.testing.assert_allclose(t, tr, rtol=1e-12)
        assert y[0] == 0.0 and y[-1] == 1.0
        assert np.all((y >= 0) & (y <= 1))


def test_ethanol_water_has_its_azeotrope_near_089():
    vle = puio.ethanol_water()
    x = np.linspace(0.5, 0.99, 4901)
    y = vle.y(x)
    crossing = x[np.argmin(np.abs(y - x))]
    assert 0.85 < crossing < 0.92  # literature: x_az = 0.894 at 1 atm


def _column_solution(col, x0, u, d, dt, t_end=2.0):
    x = col.integrate(x0, t_end=t_end, dt=dt, u=u, d=d, record_every=int(round(t_end / dt))).x
    return x[-1]


@pytest.mark.parametrize("vle_name", list(VLES))
def test_rk4_is_fourth_order_on_the_column(rng, vle_name):
    col = puio.Column(11, 6, 0.5, VLES[vle_name]())
    x0 = monotone_profile(rng, 11)
    u, d = np.array([2.0, 2.5]), np.array([1.0, 0.5])
    fine = _column_solution(col, x0, u, d, 0.000625)
    errs = [np.linalg.norm(_column_solution(col, x0, u, d, h) - fine) for h in (0.01, 0.005, 0.0025)]
    ratios = [errs[0] / errs[1], errs[1] / errs[2]]
    # Error ratio -> 2^4 = 16 when dt halves (from above: the largest steps are pre-asymptotic).
    assert all(14.5 < r < 18.0 for r in ratios), ratios
    assert ratios[1] < ratios[0]


@pytest.mark.parametrize("vle_name", list(VLES))
def test_compiled_rk4_matches_numpy_rk4(rng, vle_name):
    vle = VLES[vle_name]()
    n, feed, holdup = 8, 4, rng.uniform(0.3, 1.0, 8)
    col = puio.Column(n, feed, holdup, vle)
    x0 = monotone_profile(rng, n)
    steps, dt = 200, 0.01
    u = np.column_stack([np.linspace(2.0, 2.2, steps), np.full(steps, 2.6)])
    d = np.array([1.0, 0.5])
    got = col.integrate(x0, t_end=steps * dt, dt=dt, u=u, d=d, record_every=10).x
    want = reference.rk4(lambda t, s, x: reference.column_rhs(vle, feed, holdup, x, u[s], d), x0, dt, steps, 10)
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)


@pytest.mark.parametrize("vle_name", list(VLES))
def test_theorem1_i_state_stays_in_unit_box(rng, vle_name):
    """Paper's Theorem 1 (i): from anywhere in [0, 1]^N the solution stays in [0, 1]^N."""
    vle = VLES[vle_name]()
    for n in (5, 21):
        col = puio.Column(n, n // 2 + 1, 0.5, vle)
        starts = [rng.uniform(0, 1, n), np.zeros(n), np.ones(n), rng.integers(0, 2, n).astype(float)]
        for x0 in starts:
            u, d = feasible_inputs(rng)
            x = col.integrate(x0, t_end=50.0, dt=0.01, u=u, d=d, record_every=10).x
            assert x.min() >= -1e-9 and x.max() <= 1 + 1e-9, (x.min(), x.max())


def test_integrate_releases_the_gil():
    col = puio.Column(161, 80, 0.5, puio.ethanol_water())
    x0 = np.linspace(0.8, 0.01, 161)
    counter = 0
    started = threading.Event()

    def work():
        started.set()
        col.integrate(x0, t_end=40.0, dt=0.01, u=[2.0, 2.5], d=[1.0, 0.5], record_every=4000)

    th = threading.Thread(target=work)
    th.start()
    started.wait()
    while th.is_alive():
        counter += 1
    th.join()
    # With the GIL held during the whole integration this loop could only run in the few
    # switch intervals before the call enters Rust.
    assert counter > 100_000, counter


def test_sampled_callable_and_constant_inputs_agree():
    col = puio.Column(5, 3, 0.5, puio.ConstantVolatility(1.5))
    x0 = np.linspace(0.9, 0.1, 5)
    kw = dict(t_end=1.0, dt=0.01, d=[1.0, 0.5])
    a = col.integrate(x0, u=[2.0, 2.5], **kw).x
    b = col.integrate(x0, u=lambda t: [2.0, 2.5], **kw).x
    c = col.integrate(x0, u=np.tile([2.0, 2.5], (100, 1)), **kw).x
    assert np.array_equal(a, b) and np.array_equal(a, c)
