"""sensor_layout(..., isolable=True, points=...) refuses a layout whose observers cannot be designed at
one of the points: at the docs point, a high (L, V) node of the design region strips the bottom
section to water, the sensors there see a tiny gain of full rank and the main observer's Riccati
design fails. Checked against the design itself and a PBH test of the augmented pair at that node."""

import numpy as np
import pytest

import puio
from puio.errors import DesignError
from puio.observers.formulation import formulation

SD, H = 0.05, 0.5
Q = (1e-8, 1e-5, 1e-7)
BELOW_FEED = [30, 31, 37, 38, 39]  # isolable at the centre, blind at (L, V) = (2.65, 3.25)


@pytest.fixture(scope="module")
def case():
    p = puio.examples.pinched_ethanol_water_column()
    u, d = np.asarray(p.u), np.asarray(p.d)
    region = puio.Region(u=[(u[0] - 0.05, u[0] + 0.05), (u[1] - 0.05, u[1] + 0.05)], d=[(0.9, 1.15), (0.45, 0.55)])
    d_mid = np.asarray(region.d).mean(axis=1)
    nodes = [(np.array(v), d_mid) for v in {tuple(a): a for a, _ in region.operating_points()}]
    return p, u, d, region, nodes


def layout(case, n, **kw):
    p, u, d, _, nodes = case
    return puio.sensor_layout(
        p.column, u, d, n_sensors=n, output="temperature", noise=SD, isolable=True, points=nodes, **kw
    )


def bank(case, trays):
    p, _, _, region, _ = case
    return puio.ObserverBank.design(
        p.column, region=region, measured=trays, output="temperature", noise=SD, sample_time=H, process=Q,
        unknown_inputs=("F", "zF"), n_samples=0,
    )  # fmt: skip


def pbh_at_zero(case, trays, node):
    """Smallest singular value of [A; C] of the augmented (x, F, zF) pair at the node's steady state
    (the integrators of the unknowns are detectable iff it is nonzero), relative to the largest."""
    p, _, _, region, _ = case
    d_mid = np.asarray(region.d).mean(axis=1)
    form = formulation(p.column, trays, "temperature", ("F", "zF"))
    A, C = form.jacobians(p.column.steady_state(node, d_mid), np.asarray(node), d_mid)
    s = np.linalg.svd(np.vstack([A, C]), compute_uv=False)
    return s[-1] / s[0]


def test_a_layout_the_node_check_rejects_fails_to_design(case):
    with pytest.raises(DesignError, match=r"\(L, V\) = \(2\.65, 3\.25\).*Riccati"):
        layout(case, 5, candidates=BELOW_FEED)
    with pytest.raises(DesignError, match="Riccati"):
        bank(case, BELOW_FEED)
    # independently: the augmented pair is undetectable at 0 at that node, detectable at the centre
    assert pbh_at_zero(case, BELOW_FEED, [2.65, 3.25]) < 1e-12
    assert pbh_at_zero(case, BELOW_FEED, [2.7, 3.2]) > 1e-4


def test_the_layout_returned_designs(case):
    lay = layout(case, 6)
    b = bank(case, lay.trays)
    assert len(b.observers) == 1 + len(lay.trays)
    for node, _ in case[4]:
        assert pbh_at_zero(case, lay.trays, node) > 1e-8


def test_five_sensors_are_refused_with_the_reason(case):
    # every five-sensor layout of trays 14-41 with three or more of 14-26 (the ones that see at the
    # stripped node) fails isolation at the centre: the refusal says so, not a layout that fails design
    with pytest.raises(DesignError, match="no layout of 5"):
        layout(case, 5, candidates=list(range(14, 42)))


@pytest.mark.parametrize("v_high", [3.23, 3.24])
def test_the_node_check_and_the_design_agree_on_a_smaller_region(case, v_high):
    # V up to 3.23: no node strips the bottom section, the layout is accepted and designs; up to 3.24:
    # the node (2.65, 3.24) does, the check refuses and the design fails
    p, u, d, _, _ = case
    region = puio.Region(u=[(2.65, 2.75), (3.15, v_high)], d=[(0.9, 1.15), (0.45, 0.55)])
    d_mid = np.asarray(region.d).mean(axis=1)
    nodes = [(np.array(v), d_mid) for v in {tuple(a): a for a, _ in region.operating_points()}]
    try:
        puio.sensor_layout(
            p.column, u, d, n_sensors=5, output="temperature", noise=SD, isolable=True, points=nodes,
            candidates=BELOW_FEED,
        )  # fmt: skip
        accepted = True
    except DesignError:
        accepted = False
    try:
        puio.ObserverBank.design(
            p.column, region=region, measured=BELOW_FEED, output="temperature", noise=SD, sample_time=H,
            process=Q, unknown_inputs=("F", "zF"), n_samples=0,
        )  # fmt: skip
        designed = True
    except DesignError:
        designed = False
    assert accepted == designed == (v_high < 3.235)
