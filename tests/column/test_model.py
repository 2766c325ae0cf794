"""Steady states (Theorem 1), Jacobians, the singular-perturbation reduction and the LPV polytope."""

import numpy as np
import pytest
from column_setup import feasible_inputs

import puio


@pytest.mark.parametrize("n", [5, 11, 41])
def test_theorem1_steady_state_monotone_unique_with_real_negative_eigenvalues(rng, n):
    for _ in range(6):
        col = puio.Column(
            n, int(rng.integers(2, n)), rng.uniform(0.2, 2.0, n), puio.ConstantVolatility(1.5 + 2 * rng.random())
        )
        u, d = feasible_inputs(rng)
        x = col.steady_state(u, d)
        assert np.max(np.abs(col.balances(x, u, d))) < 1e-11
        assert np.all((x > 0) & (x < 1))
        assert np.all(np.diff(x) < 0), x  # x_1 > x_2 > ... > x_N
        ev = np.linalg.eigvals(col.jacobian(x, u, d))
        assert np.max(np.abs(ev.imag)) < 1e-9 * np.max(np.abs(ev))
        ev = np.sort(ev.real)
        assert ev.max() < 0
        assert np.min(np.diff(ev)) > 0, ev  # distinct


@pytest.mark.parametrize("vle", [puio.ConstantVolatility(2.0), puio.ethanol_water()], ids=["cv", "ethanol-water"])
def test_long_integration_reaches_the_same_steady_state(rng, vle):
    for n in (5, 11):
        col = puio.Column(n, n // 2 + 1, 0.3, vle)
        u, d = np.array([1.5, 2.0]), np.array([1.0, 0.5])
        xs = col.steady_state(u, d)
        for x0 in (np.zeros(n), np.ones(n), rng.uniform(0, 1, n)):
            x = col.integrate(x0, t_end=600.0, dt=0.02, u=u, d=d, record_every=30000).x
            np.testing.assert_allclose(x[-1], xs, atol=1e-8)


def test_jacobian_matches_finite_differences(rng):
    for vle in (puio.ConstantVolatility(1.5), puio.ethanol_water()):
        col = puio.Column(9, 4, rng.uniform(0.3, 2, 9), vle)
        x = np.sort(rng.uniform(0.05, 0.95, 9))[::-1]
        u, d = feasible_inputs(rng)
        J = col.jacobian(x, u, d)
        h = 1e-7
        fd = np.column_stack([(col.rhs(x + h * e, u, d) - col.rhs(x - h * e, u, d)) / (2 * h) for e in np.eye(9)])
        np.testing.assert_allclose(J, fd, atol=1e-6 * np.abs(J).max())
        _, Bu, Rd = col.balance_jacobians(x, u, d)
        fdu = np.column_stack(
            [(col.balances(x, u + h * e, d) - col.balances(x, u - h * e, d)) / (2 * h) for e in np.eye(2)]
        )
        fdd = np.column_stack(
            [(col.balances(x, u, d + h * e) - col.balances(x, u, d - h * e)) / (2 * h) for e in np.eye(2)]
        )
        np.testing.assert_allclose(Bu, fdu, atol=1e-7)
        np.testing.assert_allclose(Rd, fdd, atol=1e-7)


@pytest.mark.parametrize(
    ("u", "d", "what"),
    [
        ([2.0, 1.9], [1.0, 0.5], "V > L"),
        ([2.0, 3.1], [1.0, 0.5], "V < L \\+ F"),
        ([2.0, 2.5], [1.0, 1.2], "zF"),
        ([2.0, 2.5], [-1.0, 0.5], "F > 0"),
    ],
)
def test_infeasible_operating_points_are_refused(u, d, what):
    col = puio.Column(5, 3, 0.5, puio.ConstantVolatility(1.5))
    with pytest.raises(puio.ModelError, match=what) as exc:
        col.steady_state(u, d)
    assert isinstance(exc.value, ValueError)


def test_reduction_structure_and_steady_state(rng):
    for n, dyn in [(5, None), (11, [1, 4, 6, 11]), (41, None)]:
        col = puio.Column(n, n // 2 + 1, rng.uniform(0.2, 1.0, n), puio.ConstantVolatility(1.5))
        red = col.reduce(dynamic_trays=dyn)
        ndyn = len(red.dynamic_trays)
        assert np.linalg.matrix_rank(red.E) == ndyn
        assert np.trace(red.E) == pytest.approx(col.holdup.sum())  # aggregation keeps the inventory
        u, d = np.array([2.0, 2.5]), np.array([1.0, 0.5])
        xs = col.steady_state(u, d)
        # The algebraic solve at the full steady state's dynamic trays gives the full steady state...
        guess = xs.copy()
        guess[np.array(red.algebraic_trays) - 1] = 0.5
        np.testing.assert_allclose(red.solve_algebraic(guess, u, d), xs, atol=1e-10)
        # ... and the reduced DAE integrated from elsewhere settles there too.
        x = red.integrate(np.full(n, 0.5), t_end=400.0, dt=0.05, u=u, d=d, record_every=8000).x
        np.testing.assert_allclose(x[-1], xs, atol=1e-7)
        alg = np.array(red.algebraic_trays) - 1
        assert np.max(np.abs(col.balances(x[-1], u, d)[alg])) < 1e-10
        # Linearisation: A is the Jacobian of the tray balances (RHS times holdups).
        sys = red.linearize(u, d)
        np.testing.assert_allclose(sys.A, col.jacobian(xs, u, d) * col.holdup[:, None], atol=1e-12)
        np.testing.assert_allclose(sys.E, red.E)
        # Absolute-variable model: zero right-hand side at the operating point.
        np.testing.assert_allclose(sys.A @ xs + sys.B @ u + sys.R @ d + sys.offset, 0, atol=1e-12)


def test_five_tray_structure_matches_the_papers_matrices():
    col = puio.Column(5, 3, [0.073, 0.1, 0.69, 0.1, 189.4], puio.ethanol_water())
    red = col.reduce()
    assert red.dynamic_trays == [1, 3, 5]
    sys = red.linearize([0.9468, 1.9354], [1.0, 0.5])
    A, B, R = sys.A, sys.B, sys.R
    assert np.all(np.triu(A, 2) == 0) and np.all(np.tril(A, -2) == 0)  # tridiagonal
    np.testing.assert_allclose(B[0], 0, atol=1e-12)  # first row of B is zero (y2 = x1 at steady state)
    np.testing.assert_array_equal(R[:, 1], [0, 0, 1.0, 0, 0])  # zF enters the feed tray only, with F = 1
    assert np.all(R[:2, 0] == 0)
    # The same entries as the paper's vertex 1 where they depend on the flows only.
    paper = puio.examples.paper()
    assert A[0, 0] == pytest.approx(paper.A[0, 0, 0])
    assert A[1, 0] == pytest.approx(paper.A[0, 1, 0])
    assert A[3, 2] == pytest.approx(paper.A[0, 3, 2])
    assert A[4, 3] == pytest.approx(paper.A[0, 4, 3])
    np.testing.assert_array_equal(sys.C, paper.C)


def test_polytope_vertices_scheduler_and_design():
    col = puio.Column(5, 3, [0.073, 0.1, 0.69, 0.1, 189.4], puio.ethanol_water())
    poly = col.reduce().polytope(L=(0.9468, 1.3154), V=(1.5668, 1.9354), d=(1.0, 0.5))
    assert poly.n_vertices == 4
    pts = poly.metadata["points"]
    for i, p in enumerate(pts):
        np.testing.assert_allclose(poly.weights(u=p), np.eye(4)[i], atol=1e-15)
        xs = poly.metadata["steady_states"][i]
        np.testing.assert_allclose(
            poly.A[i] @ xs + poly.B[i] @ p + poly.R[i] @ [1.0, 0.5] + poly.offset[i], 0, atol=1e-12
        )
    # The 189-kmol reboiler makes this model's slowest error mode slow (max feasible decay ~0.019).
    obs = puio.design_observer(poly, decay=0.01, radius=50.0)
    assert obs.decay >= 0.01 and obs.radius <= 50.0
    with pytest.raises(puio.ModelError, match="infeasible"):
        col.reduce().polytope(L=(0.9, 2.5), V=(1.5, 1.9), d=(1.0, 0.5))


def test_benchmark_column_a():
    """A 41-tray column at alpha = 1.5 (the long column of the user guide): x_top = 0.99,
    x_bottom = 0.01, slowest mode ~ 194 min."""
    col = puio.Column(41, 21, 0.5, puio.ConstantVolatility(1.5))
    u, d = [2.70629, 3.20629], [1.0, 0.5]
    x = col.steady_state(u, d)
    assert x[0] == pytest.approx(0.99, abs=1e-4) and x[-1] == pytest.approx(0.01, abs=1e-4)
    slow = np.max(np.linalg.eigvals(col.jacobian(x, u, d)).real)
    assert -1 / 150 < slow < -1 / 250


def test_open_loop_comparison_full_reduced_lpv():
    col = puio.Column(5, 3, 0.5, puio.ConstantVolatility(2.0))
    red = col.reduce()
    poly = red.polytope(L=(1.4, 1.6), V=(1.9, 2.1), d=(1.0, 0.5))
    # At a vertex, with its inputs held, the affine LPV model sits exactly at that steady state.
    xs = col.steady_state([1.4, 1.9], [1.0, 0.5])
    c = puio.compare_models(red, poly, t_end=5.0, dt=0.01, u=[1.4, 1.9], d=[1.0, 0.5], x0=xs, record_every=100)
    assert c.peak["lpv"] < 1e-12 and c.peak["reduced"] < 1e-10
    # A reflux step inside the box: both reduced and LPV stay close to the full model.
    c = puio.compare_models(
        red, poly, t_end=15.0, dt=0.01, u=lambda t: [1.45 if t < 2 else 1.55, 2.0], d=[1.0, 0.5], record_every=50
    )
    # Measured: RMS 1.2e-3 (reduced) and 5.4e-3 (LPV) in mole fraction.
    assert 0 < c.rms["reduced"] < 3e-3 and 0 < c.rms["lpv"] < 1e-2, c.rms
    assert c.rms["reduced"] < c.rms["lpv"]
    assert c.full.shape == c.reduced.shape == c.lpv.shape == (31, 5)


def test_numpy_descriptor_reference_on_a_linear_ode_with_algebraic_part():
    """E = diag(1, 0): x1' = -x1 + x2, 0 = x1 - 2 x2  =>  x1' = -x1 / 2 (exact exponential)."""
    from puio import reference

    sys = puio.DescriptorSystem(np.diag([1.0, 0.0]), [[-1, 1], [1, -2]], np.zeros((2, 1)), np.zeros((2, 1)), [[1, 0]])
    x = reference.simulate_descriptor(sys, [1.0, 0.5], 0.01, 200, np.zeros((1, 1)), np.zeros((1, 1)), 200)["x"]
    assert x[-1, 0] == pytest.approx(np.exp(-1.0), rel=1e-9)
    assert x[-1, 1] == pytest.approx(x[-1, 0] / 2, rel=1e-12)


def test_steady_states_of_a_long_pure_column_at_perturbed_flows():
    """161 trays of the benchmark column at the corners of a +-0.5 % box: bottoms purities near 1e-9,
    where Newton's method has a round-off floor (accepted below 1e-8 F; measured 2.6e-10)."""
    col = puio.Column(161, 81, 0.5, puio.ConstantVolatility(1.5))
    for L in (2.70629 * 0.995, 2.70629 * 1.005):
        for V in (3.20629 * 0.995, 3.20629 * 1.005):
            x = col.steady_state([L, V], [1.0, 0.5])
            assert np.all((x > 0) & (x < 1)) and np.all(np.diff(x) < 0)  # Theorem 1: a monotone profile
            assert np.abs(col.balances(x, [L, V], [1.0, 0.5])).max() < 1e-8


def test_a_1000_tray_steady_state_warns_nothing():
    # the fraction-to-the-boundary of a very long column divides by steps of 1e-300 and below: the
    # overflow there is expected (the room is then infinite) and must not surface as a RuntimeWarning,
    # which a user running with -W error (as pytest here does) would get as an exception
    col = puio.Column(1000, 500, holdup=0.5, vle=puio.ConstantVolatility(1.5))
    x = col.steady_state([2.7, 3.2], [1.0, 0.5])
    assert np.all((x > 0) & (x < 1)) and np.abs(col.rhs(x, [2.7, 3.2], [1.0, 0.5])).max() < 1e-8
