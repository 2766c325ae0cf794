"""Sensor layouts that carry information: the model-error criterion against an exhaustive search on
its definition, today's sigma_min layouts kept, layouts over the front of the well-separated preset
with F measured (no two adjacent), and layouts that survive the loss of any one sensor."""

import itertools

import numpy as np
import pytest

import puio
from puio.column import sensors
from puio.errors import ArgumentError, DesignError

KW = dict(output="temperature", noise=0.05)


def information(G, d, trays, cols, noise, me, ell):
    """The criterion from its definition: sqrt(lambda_min(G^T (noise^2 I + R_model)^-1 G))."""
    t = np.asarray(trays)
    g = G[t - 1][:, cols]
    sd = me * np.linalg.norm(G[t - 1] * d, axis=1)
    corr = np.exp(-np.abs(t[:, None] - t[None, :]) / ell)
    R = noise**2 * np.eye(t.size) + np.outer(sd, sd) * corr
    return np.sqrt(max(np.linalg.eigvalsh(g.T @ np.linalg.solve(R, g))[0], 0.0))


@pytest.fixture(scope="module")
def small():
    col = puio.Column(15, 8, 0.5, puio.ethanol_water())
    op = col.operating_point(d=[1.0, 0.3], xD=0.8, xB=0.01)
    return col, op.u, op.d, puio.steady_state_gain(col, op.u, op.d, output="temperature")


@pytest.mark.parametrize("unknown", [("F", "zF"), ("zF",)])
@pytest.mark.parametrize("spare", [False, True])
@pytest.mark.parametrize("me_ell", [(1e-3, 3.0), (1e-2, 2.0)])
def test_the_information_layout_is_the_exhaustive_optimum_of_its_criterion(small, unknown, spare, me_ell):
    col, u, d, G = small
    me, ell = me_ell
    cols = [("F", "zF").index(n) for n in unknown]

    def crit(c):
        if not spare:
            return information(G, d, c, cols, 0.05, me, ell)
        return min(information(G, d, [c[j] for j in range(3) if j != i], cols, 0.05, me, ell) for i in range(3))

    best = max(itertools.combinations(range(1, 16), 3), key=crit)
    lay = puio.sensor_layout(
        col, u, d, n_sensors=3, criterion="information", unknown=unknown, tolerate_loss=spare,
        model_error=me, correlation_length=ell, **KW,
    )  # fmt: skip
    assert lay.trays == list(best)
    assert lay.score == pytest.approx(crit(best), rel=1e-9)
    assert lay.criterion == "information" and lay.unknown == unknown and lay.tolerate_loss is spare


def test_greedy_and_swaps_come_near_the_exhaustive_optimum(small, monkeypatch):
    col, u, d, G = small
    exact = puio.sensor_layout(col, u, d, n_sensors=3, criterion="information", **KW)
    monkeypatch.setattr(sensors, "EXHAUSTIVE", 0)  # the search used above 5000 layouts
    greedy = puio.sensor_layout(col, u, d, n_sensors=3, criterion="information", **KW)
    assert greedy.score >= 0.9 * exact.score
    assert sensors.layout_score(G, d, greedy.trays, criterion="information", noise=0.05) == pytest.approx(greedy.score)


def test_today_s_sigma_min_layouts_stay_the_default():
    old = puio.examples.pinched_ethanol_water_column()
    four = puio.sensor_layout(old.column, old.u, old.d, n_sensors=4, **KW)
    assert four.trays == [21, 22, 23, 41] and four.criterion == "sigma_min"
    assert puio.sensor_layout(old.column, old.u, old.d, n_sensors=5, **KW).trays == [21, 22, 23, 24, 41]
    explicit = puio.sensor_layout(old.column, old.u, old.d, n_sensors=4, criterion="sigma_min", **KW)
    assert (explicit.trays, explicit.score) == (four.trays, four.score)
    # the information criterion spreads them over the pinch: one location counted once
    spread = puio.sensor_layout(old.column, old.u, old.d, n_sensors=4, criterion="information", **KW)
    assert spread.trays == [21, 24, 27, 41]
    assert spread.sigma_min == pytest.approx(four.sigma_min, rel=0.01)  # almost as well seen by noise alone


def test_with_f_measured_the_well_separated_preset_gets_sensors_over_its_front():
    plant = puio.examples.ethanol_water_column()
    col, u, d = plant.column, plant.u, plant.d
    assert puio.sensor_layout(col, u, d, n_sensors=4, **KW).trays == [21, 22, 23, 24]  # sigma_min: adjacent
    for k in (4, 5):
        lay = puio.sensor_layout(col, u, d, n_sensors=k, criterion="information", unknown=plant.unknown_inputs, **KW)
        assert len(lay.trays) == k and np.diff(lay.trays).min() >= 2, lay.trays  # none two adjacent
        T = col.vle.bubble_point(np.clip(plant.x[np.array(lay.trays) - 1], 0, 1))
        assert T.min() > 78.5 and T.max() < 99.9  # on the front, not on the flat ends
        rep = puio.observability_report(col, u, d, measured=lay.trays, unknown=("zF",))
        assert rep.std["zF"] < 1e-4


def test_a_layout_that_survives_the_loss_of_any_one_sensor():
    plant = puio.examples.ethanol_water_column()
    col, u, d = plant.column, plant.u, plant.d
    for unknown in (("zF",), ("F", "zF")):
        lay = puio.sensor_layout(
            col, u, d, n_sensors=4, criterion="information", unknown=unknown, tolerate_loss=True, **KW
        )
        G = lay.gain
        for lost in lay.trays:
            rest = [t for t in lay.trays if t != lost]
            rep = puio.observability_report(col, u, d, measured=rest, unknown=unknown)
            assert all(np.isfinite(v) for v in rep.std.values())
            assert sensors.layout_score(G, d, rest, criterion="information", unknown=unknown, noise=0.05) >= (
                lay.score * (1 - 1e-9)
            )
    with pytest.raises(ArgumentError, match="n_sensors"):
        puio.sensor_layout(col, u, d, n_sensors=2, tolerate_loss=True, **KW)  # 2 unknowns + 1 spare
    assert len(puio.sensor_layout(col, u, d, n_sensors=1, unknown="zF", **KW).trays) == 1


def test_bad_criteria_and_unknowns_are_refused():
    col = puio.Column(11, 6, 0.5, puio.ethanol_water())
    with pytest.raises(ArgumentError, match="`criterion`"):
        puio.sensor_layout(col, [2.7, 3.2], [1.0, 0.5], criterion="entropy", **KW)
    with pytest.raises(ArgumentError, match="`unknown`"):
        puio.sensor_layout(col, [2.7, 3.2], [1.0, 0.5], unknown=("F", "F"), **KW)
    with pytest.raises(ArgumentError, match="`model_error`"):
        puio.sensor_layout(col, [2.7, 3.2], [1.0, 0.5], criterion="information", model_error=-1.0, **KW)
    with pytest.raises(DesignError, match="see F at this"):  # no light component fed: F moves nothing
        puio.sensor_layout(col, [2.7, 3.2], [1.0, 0.0], unknown=("F",), n_sensors=2, **KW)
