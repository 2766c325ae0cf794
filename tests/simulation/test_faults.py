"""Faults injected into ``simulate``: each kind changes the readings (or the plant's input) exactly
as its definition says, against a fault-free run of the same seed, and bad faults are refused."""

import numpy as np
import pytest

import puio
from puio.errors import ArgumentError

COL = puio.Column(5, 3, 0.5, puio.ConstantVolatility(1.5))
U0, D0 = [2.7, 3.2], [1.0, 0.5]
KW = dict(t_end=20.0, dt=0.05, u=U0, d=D0, noise=0.001, seed=3, record_every=10, measurement="held")


@pytest.fixture(scope="module")
def clean():
    return puio.simulate(COL, **KW)


def test_bias_and_drift_add_their_offsets_from_their_start(clean):
    faults = [puio.SensorFault(1, "bias", 0.2, 5.0), puio.SensorFault(3, "drift", 0.01, 8.0)]
    res = puio.simulate(COL, faults=faults, **KW)
    expected = np.zeros_like(clean.y)
    expected[clean.t >= 5.0, 1] = 0.2
    on = clean.t >= 8.0
    expected[on, 3] = 0.01 * (clean.t[on] - 8.0)
    np.testing.assert_allclose(res.y - clean.y, expected, atol=1e-12)
    np.testing.assert_array_equal(res.x, clean.x)  # the plant does not see its sensors' faults
    assert [f["kind"] for f in res.info["faults"]] == ["bias", "drift"]


def test_a_stuck_sensor_keeps_its_reading_at_the_fault(clean):
    res = puio.simulate(COL, faults=[puio.SensorFault(2, "stuck", start=6.0)], **KW)
    on = clean.t >= 6.0
    last = clean.y[np.flatnonzero(on)[0], 2]
    np.testing.assert_array_equal(res.y[on, 2], last)
    np.testing.assert_allclose(np.delete(res.y, 2, axis=1), np.delete(clean.y, 2, axis=1), atol=1e-14)
    assert np.ptp(clean.y[on, 2]) > 0  # the fault-free reading does move


def test_an_actuator_fault_runs_the_plant_on_the_applied_input_and_records_the_commanded_one():
    kw = dict(KW, noise=None)
    res = puio.simulate(COL, faults=[puio.ActuatorFault("L", -0.03, 5.0)], **kw)
    applied = puio.simulate(COL, **dict(kw, u=lambda t: [U0[0] * (0.97 if t >= 5.0 else 1.0), U0[1]]))
    np.testing.assert_allclose(res.x, applied.x, atol=1e-13)
    np.testing.assert_array_equal(res.u, np.broadcast_to(U0, res.u.shape))
    assert res.info["faults"][0]["fault"] == "ActuatorFault"


@pytest.mark.parametrize(
    "fault, match",
    [
        (lambda: puio.SensorFault(9, "bias", 0.1, 1.0), "sensor 9"),
        (lambda: puio.SensorFault(0, "spike", 0.1, 1.0), "kind"),
        (lambda: puio.SensorFault(0, "bias", float("nan"), 1.0), "size"),
        (lambda: puio.SensorFault(0, "bias", 0.1, -1.0), "start"),
        (lambda: puio.ActuatorFault("F", -0.03, 1.0), "input"),
        (lambda: puio.ActuatorFault("L", -1.5, 1.0), "size"),
        (lambda: "bias", "SensorFault"),
    ],
)
def test_bad_faults_are_refused(fault, match):
    with pytest.raises(ArgumentError, match=match):
        puio.simulate(COL, faults=[fault()], **KW)
