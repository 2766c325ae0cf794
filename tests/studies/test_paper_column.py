"""The paper decoded: its vertex matrices are the K-value form of eq. (29) of a nonlinear
ethanol-water column at four (non-steady) points; puio's paper column reproduces them."""

import numpy as np
import pytest

import puio
from puio import examples as ex

PRINTED = ex.paper()  # exactly as printed (B4[4, 2] = -0.0986)


def _decode_lstsq(A: np.ndarray, B: np.ndarray, R: np.ndarray) -> tuple[np.ndarray, float, float]:
    """Independent decoding: ``(x1..x5, zF)`` by least squares over every entry that involves
    them (the L and V columns of B, the F and zF columns of R), with ``K_p = A[p-1, p] / V``.
    Returns the unknowns, the residual norm and V."""
    V = -A[0, 0]
    K = np.r_[np.nan, [A[p - 1, p] / V for p in range(1, 5)]]
    rows, rhs = [], []

    def eq(coef: dict[int, float], value: float) -> None:
        r = np.zeros(6)
        for j, c in coef.items():
            r[j] = c
        rows.append(r)
        rhs.append(value)

    for p in range(1, 5):  # L column: x_{p-1} - x_p
        eq({p - 1: 1.0, p: -1.0}, B[p, 0])
    eq({2: 1.0, 3: -1.0}, R[3, 0])
    eq({3: 1.0, 4: -1.0}, R[4, 0])
    eq({5: 1.0, 2: -1.0}, R[2, 0])  # zF - x3
    eq({1: K[1], 0: -1.0}, B[0, 1])  # y2 - x1
    for p in range(1, 4):  # V column: y_{p+1} - y_p
        eq({p + 1: K[p + 1], p: -K[p]}, B[p, 1])
    eq({4: 1.0 - K[4]}, B[4, 1])  # x5 - y5
    M, b = np.array(rows), np.array(rhs)
    sol, *_ = np.linalg.lstsq(M, b, rcond=None)
    return sol, float(np.linalg.norm(M @ sol - b)), V


def test_paper_points_match_an_independent_decoding():
    pts = ex.paper_points()
    assert len(pts) == 4
    corrected = ex.paper(corrected=True)
    for i, (x, u, d) in enumerate(pts):
        sol, res, V = _decode_lstsq(corrected.A[i], corrected.B[i], corrected.R[i])
        assert res < 5e-4, f"vertex {i}: the printed entries are not consistent ({res})"
        np.testing.assert_allclose(x, sol[:5], atol=5e-4)
        np.testing.assert_allclose(d, [1.0, sol[5]], atol=5e-4)
        np.testing.assert_allclose(u, ex.PAPER_VERTICES_LV[i])
        assert V == pytest.approx(u[1])
        assert d[1] == pytest.approx(0.470, abs=1e-3)
        assert x[4] == pytest.approx(0.25, abs=0.005)


def test_b4_misprint_is_the_only_inconsistency():
    """With the printed B4[4, 2] = -0.0986 vertex 4 cannot be decoded consistently; -0.0886 fixes it."""
    _, res_printed, _ = _decode_lstsq(PRINTED.A[3], PRINTED.B[3], PRINTED.R[3])
    _, res_fixed, _ = _decode_lstsq(PRINTED.A[3], ex.paper(corrected=True).B[3], PRINTED.R[3])
    assert PRINTED.B[3, 3, 1] == ex.PAPER_B4_PRINTED
    assert res_printed > 0.005 > 20 * res_fixed
    for i in range(3):  # the other vertices are consistent as printed
        assert _decode_lstsq(PRINTED.A[i], PRINTED.B[i], PRINTED.R[i])[1] < 5e-4


def test_kvalue_form_reconstructs_the_printed_vertices():
    red = ex.paper_column().reduce()
    np.testing.assert_allclose(red.E, PRINTED.E)
    corrected = ex.paper(corrected=True)
    for i, (x, u, d) in enumerate(ex.paper_points()):
        A, B, R = red.kvalue_form(x, u, d)
        assert np.abs(A - PRINTED.A[i]).max() <= 0.05, i
        assert np.abs(B - corrected.B[i]).max() <= 0.01, i
        assert np.abs(R - PRINTED.R[i]).max() <= 0.01, i
        # the K-value form is exact at its point; the Jacobian is something else (up to 18.6 away)
        g = A @ x
        g[2] += d[0] * d[1]
        np.testing.assert_allclose(g, red.balances(x, u, d), atol=1e-12)
    # the printed B4 is 0.0126 off at that entry, beyond the tolerance: the misprint
    x, u, d = ex.paper_points()[3]
    assert np.abs(red.kvalue_form(x, u, d)[1] - PRINTED.B[3]).max() > 0.01


def test_the_paper_points_are_not_steady_states():
    red = ex.paper_column().reduce()
    for x, u, d in ex.paper_points():
        assert abs(red.balances(x, u, d)[4]) > 0.05  # the reboiler balance is off


@pytest.mark.parametrize(("trays", "feed"), [(3, 2), (5, 3), (8, 4), (9, 8)])
def test_kvalue_form_identity_any_column(trays, feed):
    rng = np.random.default_rng(trays)
    for vle in (puio.ConstantVolatility(2.3), puio.ethanol_water()):
        red = puio.Column(trays, feed, 0.5, vle).reduce()
        x = rng.uniform(0.0, 1.0, trays)
        x[0] = 0.0  # K = dy/dx at x = 0
        u, d = np.array([1.1, 1.6]), np.array([1.2, 0.4])
        A, B, R = red.kvalue_form(x, u, d)
        g = A @ x
        g[feed - 1] += d[0] * d[1]
        np.testing.assert_allclose(g, red.balances(x, u, d), atol=1e-12)
        J, Bj, Rj = red.column.balance_jacobians(x, u, d)
        np.testing.assert_array_equal(B, Bj)
        np.testing.assert_array_equal(R, Rj)
        assert np.count_nonzero(np.triu(A, 2)) == np.count_nonzero(np.tril(A, -2)) == 0
        # equal to the Jacobian for a linear VLE only: with curvature they differ
        if isinstance(vle, puio.ModifiedRaoult):
            assert np.abs(A - J).max() > 1e-3


def test_kvalue_form_refuses_bad_points():
    red = ex.paper_column().reduce()
    with pytest.raises(puio.ArgumentError, match="`x`"):
        red.kvalue_form([0.5, 0.5, 1.2, 0.5, 0.5], [1.0, 1.5], [1.0, 0.47])
    with pytest.raises(puio.PuioError, match="`u`"):
        red.kvalue_form([0.5] * 5, [1.0], [1.0, 0.47])


def test_paper_absolute_is_exact_at_the_decoded_points():
    sys = ex.paper_absolute()
    col = ex.paper_column()
    for i, (x, u, d) in enumerate(ex.paper_points()):
        w = sys.weights(u=u)
        np.testing.assert_allclose(w, np.eye(4)[i], atol=1e-12)
        model = sys.A[i] @ x + sys.B[i] @ u + sys.R[i] @ d + sys.offset[i]
        np.testing.assert_allclose(model, col.balances(x, u, d), atol=1e-12)
