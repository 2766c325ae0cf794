"""Operating points from product specifications, against the column's own steady states: specs met
at the returned (L, V), round trips from (L, V) to specs and back, and the refusals of specs no
reflux reaches (an azeotrope, too few trays, D outside (0, F), a material balance that cannot close)."""

import numpy as np
import pytest

import puio
from puio.column.operating_point import azeotropes, operating_point_at
from puio.errors import ArgumentError, ConvergenceError


@pytest.fixture(scope="module")
def ew():
    return puio.Column(21, 11, 0.5, puio.ethanol_water())


@pytest.fixture(scope="module")
def cv():
    return puio.Column(21, 11, 0.5, puio.ConstantVolatility(1.8))


@pytest.mark.parametrize("specs", [dict(xD=0.84, xB=0.002), dict(xD=0.8, D=0.2), dict(xB=0.01, D=0.22)])
def test_the_specs_hold_at_the_column_s_own_steady_state(ew, specs):
    op = ew.operating_point(d=[1.0, 0.2], **specs)
    x = ew.steady_state(op.u, op.d)  # from the cold start, not the solver's warm one
    assert np.abs(ew.rhs(x, op.u, op.d)).max() < 1e-9
    (L, V), F = op.u, 1.0
    assert op.D == pytest.approx(V - L, rel=1e-12) and op.B == pytest.approx(F - op.D, rel=1e-12)
    if "xD" in specs:
        assert x[0] == pytest.approx(specs["xD"], rel=1e-6)
    if "xB" in specs:
        assert x[-1] == pytest.approx(specs["xB"], rel=1e-6)
    if "D" in specs:
        assert op.D == pytest.approx(specs["D"], rel=1e-12)
    assert F * 0.2 == pytest.approx(op.D * x[0] + op.B * x[-1], rel=1e-8)  # the overall balance
    assert op.reflux_ratio == pytest.approx(L / op.D)


@pytest.mark.parametrize("which", ["cv", "ew"])
@pytest.mark.parametrize("pair", [("xD", "xB"), ("xD", "D"), ("xB", "D")])
def test_round_trip_from_flows_to_specs_and_back(cv, ew, which, pair):
    col, u, d = (cv, [2.0, 2.5], [1.0, 0.5]) if which == "cv" else (ew, [0.6, 0.83], [1.0, 0.2])
    x = col.steady_state(u, d)
    given = dict(xD=float(x[0]), xB=float(x[-1]), D=u[1] - u[0])
    op = col.operating_point(d=d, **{k: given[k] for k in pair})
    np.testing.assert_allclose(op.u, u, rtol=1e-6)
    np.testing.assert_allclose(op.x, x, atol=1e-7)


def test_the_method_is_the_function_and_the_start_does_not_matter(cv):
    a = cv.operating_point(d=[1.0, 0.5], xD=0.95, xB=0.05)
    b = puio.column.operating_point.operating_point(cv, d=[1.0, 0.5], xD=0.95, xB=0.05, L0=40.0)
    np.testing.assert_allclose(a.u, b.u, rtol=1e-7)
    assert isinstance(a, puio.OperatingPoint) and "reflux_ratio" in repr(a)
    at = operating_point_at(cv, a.u, a.d)
    assert at.xD == pytest.approx(0.95, rel=1e-7) and at.xB == pytest.approx(0.05, rel=1e-6)


def test_the_azeotrope_of_ethanol_water():
    vle = puio.ethanol_water()
    (a,) = azeotropes(vle)
    assert 0.85 < a < 0.95 and abs(float(vle.y([a])[0]) - a) < 1e-10
    assert azeotropes(puio.ConstantVolatility(1.5)) == []


def test_specs_no_reflux_reaches_are_refused_naming_them(ew):
    d = [1.0, 0.2]
    with pytest.raises(ArgumentError, match=r"`xD` = 0.92.*azeotrope"):  # above the azeotrope
        ew.operating_point(d=d, xD=0.92, xB=0.01)
    with pytest.raises(ArgumentError, match=r"`D` = 1.2 must be inside \(0, F\)"):
        ew.operating_point(d=d, D=1.2, xB=0.01)
    with pytest.raises(ArgumentError, match=r"`D` = 0.0 must be inside"):
        ew.operating_point(d=d, D=0.0, xD=0.8)
    with pytest.raises(ArgumentError, match="needs xB < zF < xD"):
        ew.operating_point(d=d, xD=0.8, xB=0.3)
    with pytest.raises(ArgumentError, match=r"`D` = 0.3 at `xD` = 0.8.*more than the feed brings"):
        ew.operating_point(d=d, D=0.3, xD=0.8)
    with pytest.raises(ArgumentError, match=r"xD = .* > 1"):
        ew.operating_point(d=d, D=0.1, xB=0.01)
    with pytest.raises(ArgumentError, match="exactly two"):
        ew.operating_point(d=d, xD=0.8)
    with pytest.raises(ArgumentError, match="exactly two"):
        ew.operating_point(d=d, xD=0.8, xB=0.01, D=0.2)
    with pytest.raises(ArgumentError, match="`xB` must be a mole fraction"):
        ew.operating_point(d=d, xD=0.8, xB=0.0)
    with pytest.raises(ArgumentError, match="zF"):
        ew.operating_point(d=[1.0, 1.0], xD=0.8, xB=0.01)


def test_a_separation_beyond_the_trays_is_refused_as_below_minimum_reflux():
    col = puio.Column(15, 8, 0.5, puio.ConstantVolatility(1.5))  # Fenske: 34 stages for 0.999 / 0.001
    with pytest.raises(ConvergenceError, match=r"`xD` = 0.999, `xB` = 0.001: .*not reached at any finite reflux"):
        col.operating_point(d=[1.0, 0.5], xD=0.999, xB=0.001)
    op = col.operating_point(d=[1.0, 0.5], xD=0.9, xB=0.1)  # a separation it can make
    assert op.xD == pytest.approx(0.9, rel=1e-6)


def test_the_presets_of_the_ethanol_water_column():
    plant = puio.examples.ethanol_water_column()
    col, p = plant.column, plant.point
    assert (col.trays, col.feed_tray) == (41, 21) and plant.unknown_inputs == ("zF",)
    assert plant.measured_inputs == ("F",)
    assert p.xD >= 0.84 and p.xB <= 0.002 and p.u[1] == 0.75
    assert p.D == pytest.approx(0.198 / 0.838)
    T = col.vle.bubble_point(np.clip(plant.x, 0, 1))
    assert 79 < T[18] < 80 and 99.5 < T[24] < 100  # the front between trays 19 and 25
    at_spec = puio.examples.ethanol_water_column(V=None)
    assert at_spec.point.xD == pytest.approx(0.84, rel=1e-6) and at_spec.point.xB == pytest.approx(0.002, rel=1e-6)
    with pytest.raises(ArgumentError, match="least boil-up that meets both is V = 0.69"):
        puio.examples.ethanol_water_column(V=0.65)
    old = puio.examples.pinched_ethanol_water_column()
    assert old.u.tolist() == [2.7, 3.2] and old.unknown_inputs == ("F", "zF")
    assert np.ptp(old.x[20:30]) < 1e-4 and abs(old.x[25] - 0.6422) < 1e-4  # the pinch
