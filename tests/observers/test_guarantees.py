"""What a Lyapunov matrix certifies, recomputed: checked against the eigenvalues of the matrices, and
a matrix that certifies nothing refused with a DesignError (not numpy's LinAlgError)."""

import numpy as np
import pytest

import puio
from puio.observers.guarantees import lyapunov_guarantees


def test_identity_certificate_of_a_normal_matrix_is_its_spectrum():
    # for a symmetric A and P = I the certified decay is -max eig(A) and the radius the spectral norm
    A = np.diag([-1.0, -3.0, -0.5])
    g = lyapunov_guarantees(A[None], np.eye(3), np.ones((1, 3, 1)))
    assert g.decay == pytest.approx(0.5) and g.radius == pytest.approx(3.0)
    assert g.spectral_abscissa[0] == pytest.approx(-0.5)


def test_a_p_that_is_not_positive_definite_is_a_design_error():
    A = np.diag([-1.0, -2.0])
    with pytest.raises(puio.errors.DesignError, match="not positive definite"):
        lyapunov_guarantees(A[None], np.diag([1.0, -1e-12]), np.ones((1, 2, 1)))


def test_a_singular_jacobian_in_steady_state_gains_is_a_model_error(monkeypatch):
    col = puio.Column(5, 3, 0.5, puio.ConstantVolatility(1.5))
    real = col.balance_jacobians

    def singular(x, u, d):  # the Jacobian of a column so pure that it is singular to working precision
        Jx, Ju, Jd = real(x, u, d)
        return np.zeros_like(Jx), Ju, Jd

    monkeypatch.setattr(col, "balance_jacobians", singular)
    with pytest.raises(puio.errors.ModelError, match="singular"):
        puio.column.sensors.steady_state_gain(col, [2.0, 2.5], [1.0, 0.5])
