"""What a column model shows the rest of puio: the shared argument checks of puio.column.profile, the
compiled objects (``core``), the RK4 step eigenvalues and the balance Jacobian of the reduced model."""

from __future__ import annotations

import numpy as np
import pytest

import puio
from puio import _core
from puio.column.profile import MAX_FLOW, check_disturbances, check_inputs, check_profile

X, U, D = [0.9, 0.7, 0.5, 0.3, 0.1], [2.0, 2.5], [1.0, 0.5]


def _column() -> puio.Column:
    return puio.Column(5, 3, 0.5, puio.ConstantVolatility(1.5))


def test_profile_checks_name_the_argument():
    assert check_profile("x", X, 5).tolist() == X
    assert check_profile("x", [1.5, -0.2, 0.0], 3).tolist() == [1.5, -0.2, 0.0]  # not physical: any fraction
    with pytest.raises(puio.ArgumentError, match=r"`xhat0` must hold mole fractions in \[0, 1\]; tray 2 holds -0.2"):
        check_profile("xhat0", [0.5, -0.2, 0.0], 3, physical=True)
    with pytest.raises(puio.DimensionError, match="x0"):
        check_profile("x0", X, 4)
    with pytest.raises(puio.ArgumentError, match=r"`x`: mole fractions \(states\) of magnitude 2e\+06"):
        check_profile("x", [2e6, 0.0, 0.0], 3)
    assert check_inputs(U).tolist() == U and check_disturbances(D).tolist() == D
    with pytest.raises(puio.ArgumentError, match=r"`u`: flows \(kmol/min\)"):
        check_inputs([2.0 * MAX_FLOW, 1.0])
    with pytest.raises(puio.ArgumentError, match="`d`: feed flow and composition"):
        check_disturbances([2.0 * MAX_FLOW, 0.5])
    with pytest.raises(puio.DimensionError, match="`u0`"):
        check_inputs([1.0, 2.0, 3.0], "u0")


def test_every_column_model_refuses_the_same_way():
    col = _column()
    red = col.reduce()
    bad = [0.5, -0.2, 0.5, 0.5, 0.5]
    for call in (
        lambda: col.integrate(bad, t_end=0.1, dt=0.01, u=U, d=D),
        lambda: red.integrate(bad, t_end=0.1, dt=0.01, u=U, d=D),
        lambda: puio.simulate(col, t_end=0.1, dt=0.01, u=U, d=D, x0=bad),
    ):
        with pytest.raises(puio.ArgumentError, match=r"`x0` must hold mole fractions in \[0, 1\]; tray 2 holds -0.2"):
            call()
    with pytest.raises(puio.ArgumentError, match=r"`x` must hold mole fractions in \[0, 1\]"):
        red.kvalue_form(bad, U, D)
    for call in (lambda: col.rhs(X, [1.0], D), lambda: red.solve_algebraic(X, [1.0], D)):
        with pytest.raises(puio.DimensionError, match="`u`"):
            call()


def test_the_compiled_objects_are_public_and_read_only():
    col = _column()
    red = col.reduce()
    assert isinstance(col.core, _core.Column) and isinstance(red.core, _core.ReducedColumn)
    assert isinstance(col.vle.core, _core.Vle)
    for obj in (col, red, col.vle):
        with pytest.raises(AttributeError):
            obj.core = None  # type: ignore[misc]
    with pytest.raises(puio.ArgumentError, match="`column` must be a puio.Column"):
        puio.ReducedColumn(object())  # type: ignore[arg-type]


def test_step_eigenvalues_bound_the_spectrum():
    col = _column()
    lo, hi = col.step_eigenvalues(X, U, D)
    ev = np.sort(np.linalg.eigvals(col.jacobian(X, U, D)).real)
    np.testing.assert_allclose([lo, hi], [ev[0], ev[-1]], rtol=1e-10)
    red = col.reduce()
    xs = red.solve_algebraic(X, U, D)
    poles = red.step_eigenvalues(xs, U, D)
    assert poles.size == len(red.dynamic_trays) and np.all(poles.real < 0)
    assert puio.rk4_max_step(poles) > 0


def test_reduced_balance_jacobian_is_the_columns():
    red = _column().reduce()
    assert np.array_equal(red.balance_jacobian(X, U, D), red.column.balance_jacobians(X, U, D)[0])
