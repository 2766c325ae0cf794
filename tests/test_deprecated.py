"""Deprecated names still work for one release, each with a DeprecationWarning naming its replacement."""

from __future__ import annotations

import numpy as np
import pytest

import puio

E, A, B, R, C = np.diag([1.0, 0.0]), [[-1.0, 1.0], [1.0, -2.0]], [[1.0], [0.0]], [[0.0], [1.0]], [[0.0, 1.0]]


def test_the_affine_term_keyword_k_warns_and_still_works():
    with pytest.warns(DeprecationWarning, match="keyword `k` of DescriptorSystem is deprecated.*use `offset`"):
        sys_ = puio.DescriptorSystem(E, A, B, R, C, k=[0.5, -1.0])
    assert sys_.offset.tolist() == [0.5, -1.0]
    with pytest.warns(DeprecationWarning, match="keyword `k` of PolytopicSystem"):
        poly = puio.PolytopicSystem(E, C, [A, A], [B, B], [R, R], k=[[0.5, -1.0], [0.0, 1.0]])
    assert poly.offset.tolist() == [[0.5, -1.0], [0.0, 1.0]] and poly.vertex(1).offset.tolist() == [0.0, 1.0]


def test_the_warning_points_at_the_callers_line():
    with pytest.warns(DeprecationWarning) as record:
        puio.DescriptorSystem(E, A, B, R, C, k=[0.0, 0.0])
        _ = puio.DescriptorSystem(E, A, B, R, C).k
    assert [w.filename for w in record] == [__file__, __file__]


def test_passing_both_names_is_refused():
    with pytest.raises(puio.ArgumentError, match="`k` is the deprecated name of `offset` in DescriptorSystem"):
        puio.DescriptorSystem(E, A, B, R, C, [0.0, 0.0], k=[0.0, 0.0])
    with pytest.raises(puio.ArgumentError, match="in PolytopicSystem: pass only `offset`"):
        puio.PolytopicSystem(E, C, [A], [B], [R], offset=[[0.0, 0.0]], k=[[0.0, 0.0]])


def test_the_attribute_k_warns_and_returns_offset():
    sys_ = puio.DescriptorSystem(E, A, B, R, C, offset=[0.5, -1.0])
    poly = puio.PolytopicSystem.from_vertices([sys_, sys_])
    for obj, name in ((sys_, "DescriptorSystem"), (poly, "PolytopicSystem")):
        with pytest.warns(DeprecationWarning, match=rf"{name}\.k is deprecated.*use {name}\.offset"):
            k = obj.k
        assert k is obj.offset


def test_reduced_column_jacobian_is_now_balance_jacobian():
    red = puio.Column(5, 3, 0.5, puio.ConstantVolatility(1.5)).reduce()
    x, u, d = [0.9, 0.7, 0.5, 0.3, 0.1], [2.0, 2.5], [1.0, 0.5]
    with pytest.warns(DeprecationWarning, match=r"ReducedColumn\.jacobian is deprecated.*use ReducedColumn\.balance_j"):
        old = red.jacobian(x, u, d)
    assert np.array_equal(old, red.balance_jacobian(x, u, d))
    assert np.array_equal(red.balance_jacobian(x, u, d), red.column.balance_jacobians(x, u, d)[0])
