"""Which fault explains an alarm: the innovations' responses to the faults are those of a noise-free
simulation of the plant and the observer (a different code path: the compiled nonlinear loop); the
fit recovers a response's size and onset exactly; on the well-separated preset with F metered a
reflux 3 % low is named an actuator's fault of about that size, and a sensor bias stays that sensor's
(not an actuator's) with the actuators among the hypotheses."""

import warnings

import numpy as np
import pytest

import puio
from puio.errors import PlausibilityWarning
from puio.online import diagnosis as D
from puio.online import diagnosis_glr as G

COL = puio.Column(11, 6, 0.5, puio.ethanol_water())
U0, D0 = [2.7, 3.2], [1.0, 0.5]
KW = dict(t_end=160.0, dt=0.05, u=U0, d=D0, seed=1, measurement="held", record_every=10)


@pytest.fixture(scope="module")
def small():
    region = puio.Region(u=[(2.7, 2.7), (3.2, 3.2)], d=[(0.95, 1.05), (0.45, 0.55)])
    return puio.ObserverBank.design(
        COL, region=region, measured=[8, 9, 10, 11], output="temperature", noise=0.05, sample_time=0.5,
        process=(1e-8, 1e-5, 1e-7), n_samples=0, unknown_inputs=("zF",),
    )  # fmt: skip


@pytest.mark.parametrize(
    "fault, h, scale",
    [
        (puio.ActuatorFault("L", -0.001, 100.0), 0, -0.001 * U0[0]),
        (puio.ActuatorFault("V", 0.001, 100.0), 1, 0.001 * U0[1]),
        (puio.SensorFault(1, "bias", 0.05, 100.0), 2 + 1, 0.05),
        (puio.SensorFault(2, "drift", 0.002, 100.0), 2 + 4 + 2, 0.002),
    ],
)
def test_the_responses_are_the_innovations_of_a_noise_free_run(small, fault, h, scale):
    """A small fault's effect on the main observer's innovations, simulated without noise, against
    the model's response (lag 0 at the fault's first sample)."""
    res = puio.simulate(COL, small.main, faults=[fault], noise=0.0, **KW)
    est = puio.estimate(small.main, res.t, res.u, res.y, d=res.d[:, [0]])
    e = D.innovations(small.main, est.xhat, res.y)
    k0 = int(np.searchsorted(res.t, fault.start - 1e-9))
    seen = e[k0 : k0 + 80] - e[k0 - 5 : k0].mean(axis=0)
    model = small.models(10)[0].signature(np.ones(1), np.asarray(D0))[:, h] * scale
    assert np.abs(model).max() > 0.002  # a response well above the simulation's rounding
    np.testing.assert_allclose(seen, model, atol=0.03 * np.abs(model).max())


def test_the_fit_recovers_a_response_exactly():
    """Window means that are exactly one hypothesis's response (its size, its onset) leave J = 0 for
    it, with its size, and more for every other."""
    rng = np.random.default_rng(3)
    p, w, n = 3, 5, 6
    sig = np.cumsum(rng.standard_normal((n * w, 2 + 2 * p, p)), axis=0) * 0.1
    V = np.array([np.eye(p) * 0.01 + 0.001 for _ in range(n)])
    for h, onset, size in [(0, 7, -0.4), (4, 12, 2.0)]:
        means = G.window_signatures(sig, n, w)[onset, :, h] * size
        J, s, used = G.glr_fit(sig, np.ones(sig.shape[1]), means, V, w)
        assert used == n and J[h] < 1e-18 * float(np.sum(means**2) / 0.01) + 1e-20
        assert s[h] == pytest.approx(size, rel=1e-9)
        assert np.delete(J, h).min() > 1e-3


@pytest.fixture(scope="module")
def separated():
    """The well-separated preset with F metered, five sensors isolating every sensor's bias (trays
    13, 19, 21, 24, 26: ``sensor_layout(..., isolable=True)`` there), zF unknown."""
    s = puio.examples.ethanol_water_column()
    u, d = np.asarray(s.u), np.asarray(s.d)
    region = puio.Region(u=[(u[0], u[0]), (u[1], u[1])], d=[(d[0] - 0.02, d[0] + 0.02), (d[1] - 0.02, d[1] + 0.02)])
    bank = puio.ObserverBank.design(
        s.column, region=region, measured=[13, 19, 21, 24, 26], output="temperature", noise=0.05, sample_time=0.5,
        process=(1e-8, 1e-2, 1e-7), unknown_inputs=("zF",), n_samples=0, input_noise={"F": 0.002},
    )  # fmt: skip
    return s.column, u, d, bank


def run_separated(separated, fault, seed):
    col, u, d, bank = separated
    res = puio.simulate(
        col, bank.main, t_end=200.0, dt=0.05, u=u, d=d, noise=0.05, seed=seed, measurement="held", record_every=10,
        faults=[fault], input_noise={"F": 0.002},
    )  # fmt: skip
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", PlausibilityWarning)
        return puio.diagnose(bank, res.t, res.u, res.y, d=res.dhat[:, [0]])


def test_a_reflux_fault_is_named_the_reflux_with_its_size(separated):
    table = puio.diagnosability(separated[3])
    assert table.not_sensor[-2]  # the reflux 3 % low: detected by every observer
    dg = run_separated(separated, puio.ActuatorFault("L", -0.03, 100.0), seed=21)
    assert dg.alarms and all(a.kind != "sensor" for a in dg.alarms), dg
    a = dg.alarms[0]
    assert a.detected - 100.0 <= 20.0 and a.kind == "actuator" and a.input == "L", dg
    assert abs(a.size + 0.03) < 0.3 * 0.03, dg


def test_a_bias_stays_its_sensors_with_the_actuators_among_the_hypotheses(separated):
    dg = run_separated(separated, puio.SensorFault(2, "bias", 0.5, 100.0), seed=3)
    assert len(dg.alarms) == 1 and dg.alarms[0].kind == "sensor" and dg.alarms[0].sensor == 2, dg
    assert abs(dg.alarms[0].size - 0.5) < 0.1


def test_online_the_reflux_fault_is_named_as_in_the_batch_and_survives_a_save(separated, tmp_path):
    col, u, d, bank = separated
    res = puio.simulate(
        col, bank.main, t_end=160.0, dt=0.05, u=u, d=d, noise=0.05, seed=21, measurement="held", record_every=10,
        faults=[puio.ActuatorFault("L", -0.03, 100.0)], input_noise={"F": 0.002},
    )  # fmt: skip
    given = res.dhat[:, [0]]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", PlausibilityWarning)
        dg = puio.diagnose(bank, res.t, res.u, res.y, d=given)
        est = puio.OnlineEstimator(bank.main, res.t[0], res.u[0], res.y[0], d0=given[0], diagnosis=bank)
        half = int(np.searchsorted(res.t, 112.0))  # inside the fault, before it is named
        for k in range(1, half):
            est.update(res.t[k], res.u[k], res.y[k], d=given[k])
        est.save(tmp_path / "est.npz")
        est = puio.load(tmp_path / "est.npz")
        for k in range(half, res.t.size):
            est.update(res.t[k], res.u[k], res.y[k], d=given[k])
    (a,), (b,) = est.alarms, dg.alarms
    assert (
        (a.kind, a.input, a.detected, a.isolated)
        == (b.kind, b.input, b.detected, b.isolated)
        == ("actuator", "L", b.detected, b.isolated)
    )
    assert a.size == pytest.approx(b.size, rel=1e-9)
