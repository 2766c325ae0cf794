"""Descriptor / polytopic systems and the LMI design of the PI unknown-input observer."""

import json
from pathlib import Path

import numpy as np
import pytest

import puio
from puio.studies.examples import PAPER_CENTRE_LV, PAPER_VERTICES_LV

SHARED = Path(__file__).resolve().parents[2].parent / "shared" / "data" / "paper_example.json"
if not SHARED.exists():  # a fresh clone outside the workspace: the committed copy of the same file
    SHARED = Path(__file__).resolve().parents[1] / "data" / "paper_example.json"


@pytest.fixture(scope="module")
def paper():
    return puio.examples.paper()


@pytest.fixture(scope="module")
def obs(paper):
    return puio.design_observer(paper, decay=0.3, radius=30.0)


def test_paper_transcription_matches_shared_json(paper):
    d = json.loads(SHARED.read_text())
    np.testing.assert_array_equal(paper.E, d["E"])
    np.testing.assert_array_equal(paper.C, d["C"])
    np.testing.assert_array_equal(paper.A, d["A"])
    np.testing.assert_array_equal(paper.B, d["B"])
    np.testing.assert_array_equal(paper.R, d["R"])
    np.testing.assert_array_equal(PAPER_VERTICES_LV, d["vertex_operating_points_LV"])


def test_paper_vertices_are_the_jacobians_at_the_box_corners(paper):
    """The paper's vertices (docs/mathematics.md#the-column-model): A_i[0,0] = -V, A_i[1,0] = L,
    A_i[2,2] = -(L+F) - V K3 with L + F = L + 1."""
    for i, (L, V) in enumerate(PAPER_VERTICES_LV):
        assert paper.A[i, 0, 0] == pytest.approx(-V)
        assert paper.A[i, 1, 0] == pytest.approx(L)
        assert paper.A[i, 3, 2] == pytest.approx(L + 1.0)


def test_gain_identities(paper, obs):
    n = paper.n_states
    np.testing.assert_allclose(obs.U @ paper.E + obs.M @ paper.C, np.eye(n), atol=1e-12)
    np.testing.assert_allclose(obs.G, obs.U @ paper.B, atol=1e-12)
    np.testing.assert_allclose(obs.H, obs.U @ paper.R, atol=1e-12)
    np.testing.assert_allclose(obs.N, obs.U @ paper.A - obs.K @ paper.C, atol=1e-10)
    np.testing.assert_allclose(obs.L, obs.K + obs.N @ obs.M, atol=1e-10)


def _check_region(mats, decay, radius):
    for A in mats:
        ev = np.linalg.eigvals(A)
        assert ev.real.max() <= -decay + 1e-9, ev
        assert np.abs(ev).max() <= radius + 1e-9, ev


def test_error_dynamics_in_region_at_vertices_and_mixtures(obs, rng):
    assert obs.decay >= 0.3 and obs.radius <= 30.0
    _check_region(obs.error_matrices(), 0.3, 30.0)
    mixes = rng.dirichlet(np.ones(4), size=200)
    _check_region([obs.error_matrix(w) for w in mixes], 0.3, 30.0)
    # The recomputed guarantees agree with an independent eigenvalue computation.
    assert obs.guarantees.spectral_abscissa.max() == pytest.approx(
        max(np.linalg.eigvals(A).real.max() for A in obs.error_matrices())
    )


def test_certified_decay_bounds_a_time_varying_error(obs, rng):
    """With a common P, ||(e, delta)||_P decays at least like exp(-sigma t) under fast switching."""
    Lam = obs.error_matrices()
    P = obs.P
    x = rng.normal(size=Lam.shape[1])
    v0 = np.sqrt(x @ P @ x)
    dt, t = 1e-3, 0.0
    for k in range(3000):
        A = Lam[k % 4] if (k // 7) % 2 else np.tensordot(rng.dirichlet(np.ones(4)), Lam, 1)
        f = lambda z, A=A: A @ z  # noqa: E731
        k1 = f(x)
        k2 = f(x + dt / 2 * k1)
        k3 = f(x + dt / 2 * k2)
        k4 = f(x + dt * k3)
        x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        t += dt
    assert np.sqrt(x @ P @ x) <= v0 * np.exp(-obs.decay * t) * (1 + 1e-6)


def test_paper_variant_is_not_detectable(paper):
    with pytest.raises(puio.DesignError, match="not detectable") as exc:
        puio.design_observer(paper, decay=0.1, variant="paper")
    assert "PBH rank 5 < n + l = 7" in str(exc.value)


def test_infeasible_decay_reports_the_largest_feasible(paper):
    with pytest.raises(puio.DesignError, match="infeasible") as exc:
        puio.design_observer(paper, decay=0.3, radius=0.5)
    assert "too tight" in str(exc.value)


def _random_descriptor(rng, n=6, r=3, l_=1, k=1):
    """A random descriptor system with E = diag(I_r, 0) and C = [random, I] (impulse observable),
    redrawn until every structural check passes."""
    p = n - r
    while True:
        E = np.diag([1.0] * r + [0.0] * (n - r))
        A = rng.normal(size=(n, n)) - 3 * np.eye(n)
        C = np.hstack([0.3 * rng.normal(size=(p, r)), np.eye(p)])
        sys = puio.DescriptorSystem(E, A, rng.normal(size=(n, k)), rng.normal(size=(n, l_)), C)
        if bool(sys.analyze()):
            return sys


def test_random_well_posed_systems_design(rng):
    ok = 0
    for _ in range(8):
        sys = _random_descriptor(rng)
        obs = puio.design_observer(sys, decay=0.2, radius=50.0)
        _check_region(obs.error_matrices(), 0.2, 50.0)
        np.testing.assert_allclose(obs.U @ sys.E + obs.M @ sys.C, np.eye(sys.n_states), atol=1e-10)
        ok += 1
    assert ok == 8


def test_ill_posed_systems_fail_with_the_right_reason(rng):
    # Impulse unobservable: an algebraic state that no output sees.
    E = np.diag([1.0, 0.0, 0.0])
    A = -np.eye(3) + 0.1 * rng.normal(size=(3, 3))
    sys = puio.DescriptorSystem(E, A, np.ones((3, 1)), np.ones((3, 1)), [[0, 1, 0]])
    assert not sys.check_impulse_observable()
    with pytest.raises(puio.DesignError, match="impulse unobservable"):
        puio.design_observer(sys, decay=0.1)
    # A constant unknown input that does not show in y: R enters a state that C does not see and
    # that feeds nothing (Rosenbrock rank deficient at s = 0).
    E = np.eye(2)
    A = np.array([[-1.0, 0.0], [0.0, -2.0]])
    sys = puio.DescriptorSystem(E, A, [[1.0], [0.0]], [[0.0], [1.0]], [[1.0, 0.0]])
    assert not sys.check_pi_observer()[2]
    with pytest.raises(puio.DesignError, match="not detectable"):
        puio.design_observer(sys, decay=0.1)


def test_structural_checks_read_with_numbers(paper):
    rep = paper.analyze()
    assert bool(rep) and len(rep) == 4 * 6
    text = str(rep)
    assert "rank [E; C] = 5" in text and "Rosenbrock" in text
    singular = puio.DescriptorSystem(np.zeros((2, 2)), [[1, 0], [0, 0]], np.zeros((2, 1)), np.zeros((2, 1)), [[1, 1]])
    c = singular.check_regular()
    assert not c and "det(sE - A) = 0" in c.detail


def test_scheduler_weights_are_convex_and_interpolate(paper, rng):
    u = rng.uniform(-0.5, 0.5, size=(500, 2))
    w = paper.weights(u=u)
    assert np.all(w >= 0) and np.allclose(w.sum(axis=1), 1)
    for i, lv in enumerate(PAPER_VERTICES_LV):
        e = np.zeros(4)
        e[i] = 1
        np.testing.assert_allclose(paper.weights(u=lv - PAPER_CENTRE_LV), e, atol=1e-15)
    # Bilinear: the mixture of operating points reproduces rho inside the box.
    inside = rng.uniform(PAPER_VERTICES_LV.min(0), PAPER_VERTICES_LV.max(0), size=(50, 2))
    w = paper.scheduler.weights_at(inside)
    np.testing.assert_allclose(w @ PAPER_VERTICES_LV, inside, atol=1e-12)


def test_grid_scheduler_three_by_two():
    pts = [[a, b] for b in (0.0, 1.0) for a in (0.0, 1.0, 3.0)]
    s = puio.MultilinearScheduler(pts, signals=[("u", 0), ("y", 0)])
    w = s.weights(u=[2.0], y=[0.5])
    np.testing.assert_allclose(w @ np.array(pts), [2.0, 0.5])
    assert np.isclose(w.sum(), 1) and w.min() >= 0


@pytest.mark.parametrize(
    "make",
    [
        lambda p: puio.DescriptorSystem(p.E, np.full((5, 5), np.nan), p.B[0], p.R[0], p.C),
        lambda p: puio.DescriptorSystem(p.E, p.A[0], p.B[0], p.R[0], np.where(p.C > 0, np.inf, 0.0)),
        lambda p: puio.DescriptorSystem(p.E, p.A[0][:4], p.B[0], p.R[0], p.C),
        lambda p: puio.DescriptorSystem(p.E, p.A[0], p.B[0][:3], p.R[0], p.C),
        lambda p: puio.DescriptorSystem(p.E, p.A[0], p.B[0], p.R[0], p.C[:, :4]),
        lambda p: puio.PolytopicSystem(p.E, p.C, np.zeros((0, 5, 5)), p.B, p.R),
        lambda p: puio.PolytopicSystem(p.E, p.C, p.A, p.B[:3], p.R),
        lambda p: puio.design_observer(p, decay=-0.1),
        lambda p: puio.design_observer(p, decay=0.1, radius=0.0),
        lambda p: puio.design_observer(p, decay=0.1, variant="literal"),
        lambda p: p.at([0.5, 0.5, 0.5, -0.5]),
        lambda p: p.at([0.2, 0.2, 0.2, 0.2]),
        lambda p: p.at([1.0, 0.0, 0.0]),
        lambda p: puio.PolytopicSystem.from_vertices([]),
        lambda p: puio.MultilinearScheduler([[0, 0], [1, 0], [1, 1]], signals=[("u", 0), ("u", 1)]),
        lambda p: puio.design_observer("not a system", decay=0.1),
    ],
)
def test_bad_input_is_a_clear_value_error(paper, make):
    with pytest.raises(puio.PuioError) as exc:
        make(paper)
    assert isinstance(exc.value, ValueError)
    assert "`" in str(exc.value) or "must" in str(exc.value)


def test_riccati_design_scales_and_certifies_what_it_returns():
    """method='riccati': one gain from the shifted Riccati equation, certified with P = X^-1 at every vertex.
    Measured on the 41-tray benchmark column (box +-1 %): certified decay 0.026 in about 0.2 s."""
    col = puio.Column(41, 21, 0.5, puio.ConstantVolatility(1.5))
    poly = col.reduce().polytope(L=(2.70629 * 0.99, 2.70629 * 1.01), V=(3.20629 * 0.99, 3.20629 * 1.01), d=(1, 0.5))
    obs = puio.design_observer(poly, decay=0.01, method="riccati")
    assert obs.requested["method"] == "riccati"
    assert obs.decay >= 0.01
    assert np.allclose(obs.K[0], obs.K[3]) and np.allclose(obs.Phi[0], obs.Phi[1])  # one common gain
    lam = obs.error_matrices()
    # independent check of the certificate: Lam_i^T P + P Lam_i + 2 decay P <= 0 at every vertex
    for A in lam:
        S = A.T @ obs.P + obs.P @ A + 2 * obs.decay * obs.P
        assert np.linalg.eigvalsh(0.5 * (S + S.T)).max() <= 1e-8 * np.abs(S).max()
        assert np.linalg.eigvals(A).real.max() <= -obs.decay + 1e-9
    # the identities of the observer hold for this method too
    assert np.allclose(obs.U @ poly.E + obs.M @ poly.C, np.eye(41))


def test_riccati_design_says_when_one_gain_cannot_cover_the_vertices(paper):
    with pytest.raises(puio.DesignError, match="proves decay"):
        puio.design_observer(paper, decay=0.05, method="riccati")
    with pytest.raises(puio.ArgumentError, match="method"):
        puio.design_observer(paper, decay=0.05, method="magic")


def test_each_method_is_its_own_function_and_the_front_routes_to_it(paper, obs):
    """puio.design_observer routes `method` to the design of that method (same numbers), and refuses an
    option that design does not take, naming the option, the method and the method that takes it."""
    from puio.observers.pi_design import METHODS, design_lpv_lmi, design_lpv_riccati

    assert METHODS == {"lmi": design_lpv_lmi, "riccati": design_lpv_riccati}
    direct = design_lpv_lmi(paper, decay=0.3, radius=30.0)
    assert np.array_equal(direct.K, obs.K) and np.array_equal(direct.P, obs.P)
    with pytest.raises(puio.ArgumentError, match=r"`solver` is not an option of method='riccati'.*method='lmi' takes"):
        puio.design_observer(paper, decay=0.05, method="riccati", solver="CLARABEL")
    with pytest.raises(puio.ArgumentError, match=r"`region` is not an option of method='lmi'"):
        puio.design_observer(paper, decay=0.05, region=None)
    with pytest.raises(TypeError):
        design_lpv_riccati(paper, decay=0.05, margin=1e-6)  # its signature has only its own options


def test_the_observer_lowers_itself_and_names_its_formulation(obs):
    c = obs.compiled()
    assert type(c).__name__ == "Observer"
    assert obs.formulation == "descriptor"
