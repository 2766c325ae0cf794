"""The observability report against its definitions (least squares on the noise-scaled steady-state
gain, the frequency response of the Jacobian), and its verdicts on the well-separated preset: F and
zF nearly collinear when both are unknown, zF well seen when F is measured."""

import numpy as np
import pytest

import puio
from puio.errors import ArgumentError


@pytest.fixture(scope="module")
def plant():
    return puio.examples.ethanol_water_column()


SENSORS = [13, 16, 20, 25]


def test_the_figures_are_least_squares_on_the_noise_scaled_gain(plant):
    col, u, d = plant.column, plant.u, plant.d
    rep = puio.observability_report(col, u, d, measured=SENSORS, noise=0.05)
    G = puio.steady_state_gain(col, u, d, output="temperature")[np.array(SENSORS) - 1] / 0.05
    np.testing.assert_allclose(rep.gain, G)
    s = np.linalg.svd(G, compute_uv=False)
    np.testing.assert_allclose(rep.singular_values, s)
    assert rep.condition == pytest.approx(s[0] / s[-1])
    sd = np.sqrt(np.diag(np.linalg.inv(G.T @ G)))
    assert [rep.std["F"], rep.std["zF"]] == pytest.approx(sd.tolist())
    assert rep.std_alone["zF"] == pytest.approx(1 / np.linalg.norm(G[:, 1]))
    assert rep.cosine == pytest.approx(abs(G[:, 0] @ G[:, 1]) / np.linalg.norm(G[:, 0]) / np.linalg.norm(G[:, 1]))
    # a simulated least-squares estimate from noisy steady readings has that spread
    rng = np.random.default_rng(1)
    est = np.linalg.lstsq(G, rng.standard_normal((len(SENSORS), 4000)), rcond=None)[0]
    np.testing.assert_allclose(est.std(axis=1), sd, rtol=0.05)


def test_both_unknown_is_ill_posed_on_the_well_separated_point_and_the_report_says_the_way_out(plant):
    rep = puio.observability_report(plant.column, plant.u, plant.d, measured=SENSORS)
    assert rep.condition > 1e3 and 1 - rep.cosine < 1e-5
    assert rep.std["zF"] > 100 * rep.std_alone["zF"]
    assert "nearly collinear" in rep.verdict and "measure F" in rep.verdict and "add a sensor at tray" in rep.verdict
    assert rep.better_tray is not None and rep.better_tray not in SENSORS
    assert rep.better_std["zF"] < rep.std["zF"]
    text = str(rep)
    assert "sd, all unknown" in text and "cosine(F, zF) 1 - " in text and rep.verdict in text


def test_with_f_measured_zf_is_well_seen(plant):
    rep = puio.observability_report(plant.column, plant.u, plant.d, measured=SENSORS, unknown=("zF",))
    assert rep.unknown == ("zF",) and rep.gain.shape == (4, 1)
    assert rep.std["zF"] < 1e-4 and rep.condition == 1.0
    assert rep.verdict.startswith("zF is observable")
    old = puio.examples.pinched_ethanol_water_column()  # the pinched point: both unknown, well conditioned
    rep = puio.observability_report(old.column, old.u, old.d, measured=[21, 22, 23, 41])
    assert rep.verdict.startswith("F and zF can be told apart") and rep.condition < 100


def test_the_dynamic_gain_is_the_frequency_response_of_the_jacobian(plant):
    col, u, d = plant.column, plant.u, plant.d
    rep = puio.observability_report(col, u, d, measured=SENSORS, frequencies=[0.0, 0.01])
    np.testing.assert_allclose(rep.dynamic[0].singular_values, rep.singular_values, rtol=1e-6)
    assert rep.dynamic[0].cosine == pytest.approx(rep.cosine, abs=1e-9)
    x = col.steady_state(u, d)
    A = col.jacobian(x, u, d)
    Bd = col.balance_jacobians(x, u, d)[2] / col.holdup[:, None]
    C = np.eye(col.trays)[np.array(SENSORS) - 1] * col.vle.bubble_point_slope(np.clip(x, 0, 1))[None, :] / 0.05
    Gw = C @ np.linalg.solve(0.01j * np.eye(col.trays) - A, Bd)
    np.testing.assert_allclose(rep.dynamic[1].singular_values, np.linalg.svd(Gw, compute_uv=False), rtol=1e-8)
    auto = puio.observability_report(col, u, d, measured=SENSORS, frequencies="auto")
    assert [g.omega for g in auto.dynamic] == pytest.approx([1 / auto.time_constant, 10 / auto.time_constant])
    assert auto.dynamic[1].cosine < auto.dynamic[0].cosine  # transients tell F from zF a little better


def test_bad_arguments_name_themselves(plant):
    col, u, d = plant.column, plant.u, plant.d
    with pytest.raises(ArgumentError, match="`unknown`"):
        puio.observability_report(col, u, d, measured=SENSORS, unknown=("q",))
    with pytest.raises(ArgumentError, match="`frequencies`"):
        puio.observability_report(col, u, d, measured=SENSORS, frequencies="fast")
    with pytest.raises(ArgumentError, match="`measured`"):
        puio.observability_report(col, u, d, measured=[0, 3])
    with pytest.raises(ArgumentError, match="`noise`"):
        puio.observability_report(col, u, d, measured=SENSORS, noise=0.0)
