"""Diagnosis by the observer bank: each fault kind raises one alarm, for the right sensor, in time;
the estimates after isolation are those of the observer without the faulty sensor; an actuator
fault is not reported as a sensor's; and the false-alarm rate of the windowed test is its design
value on a long fault-free run."""

import numpy as np
import pytest
from scipy import stats

import puio
from puio.errors import ArgumentError, DimensionError
from puio.online import diagnosis as D

COL = puio.Column(11, 6, 0.5, puio.ethanol_water())
U0, D0 = [2.7, 3.2], [1.0, 0.5]
SD, H = 0.05, 0.5
KW = dict(t_end=200.0, dt=0.05, u=U0, d=D0, noise=SD, seed=4, measurement="held", record_every=10)


@pytest.fixture(scope="module")
def bank():
    layout = puio.sensor_layout(
        COL, U0, D0, n_sensors=4, output="temperature", noise=SD, criterion="information", unknown=("zF",),
        tolerate_loss=True,
    )  # fmt: skip
    region = puio.Region(u=[(2.7, 2.7), (3.2, 3.2)], d=[(0.95, 1.05), (0.45, 0.55)])
    return puio.ObserverBank.design(
        COL, region=region, measured=layout.trays, output="temperature", noise=SD, sample_time=H,
        process=(1e-8, 1e-5, 1e-7), n_samples=0, unknown_inputs=("zF",),
    )  # fmt: skip


def run(bank, faults, **kw):
    res = puio.simulate(COL, bank.main, faults=faults, **dict(KW, **kw))
    return res, puio.diagnose(bank, res.t, res.u, res.y, d=res.d[:, [0]])


@pytest.mark.parametrize(
    "fault, detect, isolate",
    [
        (puio.SensorFault(1, "bias", 0.5, 60.0), 10.0, 30.0),
        (puio.SensorFault(2, "drift", 0.02, 60.0), 30.0, 30.0),
        (puio.SensorFault(0, "stuck", 0.0, 60.0), 30.0, 30.0),
        (puio.SensorFault(3, "bias", -0.5, 60.0), 10.0, 30.0),
    ],
)
def test_a_sensor_fault_is_detected_and_isolated_to_its_sensor(bank, fault, detect, isolate):
    res, dg = run(bank, [fault])
    assert len(dg.alarms) == 1, dg
    a = dg.alarms[0]
    assert a.kind == "sensor" and a.sensor == fault.sensor, dg
    assert a.detected - fault.start <= detect and a.isolated - fault.start <= isolate, dg
    assert a.mode == ("stuck" if fault.kind == "stuck" else "offset") and a.further is None
    assert dg.isolated == fault.sensor
    if fault.kind == "bias":
        assert abs(a.size - fault.size) < 0.1
    if fault.kind == "drift":  # the offset of the last window, as the observer without the sensor sees it
        assert abs(a.size - fault.size * (dg.windows[-1].mean() - fault.start)) < 0.15
    # reconfigured: from the isolation on, the estimates of the observer run without the sensor
    keep = [k for k in range(4) if k != fault.sensor]
    alone = puio.estimate(
        bank.members[fault.sensor], res.t, res.u, res.y[:, keep], d=res.d[:, [0]], xhat0=dg.xhat[0],
        dhat0=dg.dhat[0, [1]],
    )  # fmt: skip
    after = res.t >= a.isolated
    np.testing.assert_allclose(dg.dhat[after], alone.dhat[after], atol=1e-12)
    assert not dg.used[after, fault.sensor].any() and dg.used[~after].all()
    assert abs(dg.dhat[-1, 1] - D0[1]) < 0.01  # zF-hat stays right without the faulty sensor


def test_no_fault_no_alarm(bank):
    _, dg = run(bank, [])
    assert dg.alarms == [] and dg.isolated is None and dg.used.all()


def test_the_members_run_once_read_and_the_same_in_any_number_of_threads(bank, monkeypatch):
    """With members="on alarm" a record the main observer's test never raises a fault on runs no
    member; one with a fault runs them once, over the whole record, and gives the estimates and alarms
    of running them first (members="always"), in one thread or in several."""
    calls = []

    def counted(*args):
        calls.append(args[-1])  # the workers
        return real(*args)

    real = D.member_runs
    monkeypatch.setattr(D, "member_runs", counted)
    _, quiet = run(bank, [])
    assert quiet.alarms == [] and calls == [] and np.isnan(quiet.statistics[:, 1:]).all()
    res = puio.simulate(COL, bank.main, faults=[puio.SensorFault(1, "bias", 0.5, 60.0)], **KW)
    got = [puio.diagnose(bank, res.t, res.u, res.y, d=res.d[:, [0]], workers=n) for n in (1, 3)]
    assert calls == [1, 3]
    first = puio.diagnose(bank, res.t, res.u, res.y, d=res.d[:, [0]], members="always", workers=2)
    assert [(a.kind, a.sensor) for a in first.alarms] == [("sensor", 1)]
    for dg in got:
        assert [vars(a) for a in dg.alarms] == [vars(a) for a in got[0].alarms]
        assert [(a.kind, a.sensor, a.detected, a.isolated) for a in dg.alarms] == [
            (a.kind, a.sensor, a.detected, a.isolated) for a in first.alarms
        ]
        assert np.array_equal(dg.dhat, first.dhat) and np.array_equal(dg.xhat, first.xhat)
    with pytest.raises(ArgumentError, match="workers"):
        puio.diagnose(bank, res.t, res.u, res.y, d=res.d[:, [0]], workers=0)


def test_an_actuator_fault_is_detected_and_not_blamed_on_a_sensor(bank):
    _, dg = run(bank, [puio.ActuatorFault("L", -0.03, 60.0)])
    assert dg.alarms and dg.alarms[0].detected - 60.0 <= 20.0, dg
    assert all(a.kind != "sensor" for a in dg.alarms), dg
    assert dg.isolated is None and dg.used.all()


def test_the_false_alarm_rate_is_the_design_value_on_a_long_fault_free_run(bank):
    """Per window, each observer's statistic exceeds its threshold with probability ``false_alarm``
    when the truth is what the design assumed (the sensors' noise, and zF a random walk of the
    design's intensity): on 3000 fault-free windows the count is within 4 binomial standard
    deviations of it (the quantile of one degree of freedom fewer would not be)."""
    alpha, w, t_end, dt = 0.03, 10, 10000.0, 0.1
    rng = np.random.default_rng(5)
    n_steps = int(round(t_end / dt))
    zf = D0[1] + np.cumsum(np.sqrt(1e-7 * dt) * rng.standard_normal(n_steps + 1))
    d = np.column_stack([np.full(n_steps + 1, D0[0]), zf])
    res = puio.simulate(COL, bank.main, **dict(KW, t_end=t_end, dt=dt, d=d, seed=11, record_every=5))
    dg = puio.diagnose(bank, res.t, res.u, res.y, d=res.d[:, [0]], window=w, false_alarm=alpha, members="always")
    n = dg.statistics.shape[0]
    sd = np.sqrt(n * alpha * (1 - alpha))
    for j in range(5):  # the main observer and every member
        hits = int((dg.statistics[:, j] > dg.thresholds[j]).sum())
        assert abs(hits - n * alpha) < 4 * sd, (j, hits, n * alpha)
    # the statistic is the window mean whitened by the model covariance V; the quantile of fewer
    # degrees of freedom (a wrong threshold) would not give the design rate
    # (V blended over the region's d grid by the window's mean d-hat: here, where d stays near the
    # middle, within a few per cent of the middle's model)
    model = bank.models(w)[0]
    e = D.innovations(bank.main, puio.estimate(bank.main, res.t, res.u, res.y, d=res.d[:, [0]]).xhat, res.y)
    m = D.window_means(e, np.searchsorted(res.t, dg.windows[:, 0]), w)
    np.testing.assert_allclose(np.einsum("ka,ab,kb->k", m, np.linalg.inv(model.V[0]), m), dg.statistics[:, 0], rtol=0.1)
    assert (dg.statistics[:, 0] > stats.chi2.ppf(1 - alpha, 3)).sum() - n * alpha > 4 * sd


def test_bad_arguments_are_refused(bank):
    res = puio.simulate(COL, bank.main, **dict(KW, t_end=20.0))
    args = (res.t, res.u, res.y)
    with pytest.raises(ArgumentError, match="window"):
        puio.diagnose(bank, *args, d=res.d[:, [0]], window=1)
    with pytest.raises(ArgumentError, match="window"):  # a window no run could fill would test nothing
        puio.OnlineEstimator(bank.main, res.t[0], res.u[0], res.y[0], d0=res.d[0, :1],
                             diagnosis=puio.online.diagnosis_online.Monitor(bank, window=10**9))  # fmt: skip
    with pytest.raises(ArgumentError, match="false_alarm"):
        puio.diagnose(bank, *args, d=res.d[:, [0]], false_alarm=0.0)
    with pytest.raises(DimensionError, match="one column per sensor"):
        puio.diagnose(bank, res.t, res.u, res.y[:, :3], d=res.d[:, [0]])
    with pytest.raises(ArgumentError, match="ObserverBank"):
        puio.diagnose(bank.main, *args)
    with pytest.raises(ArgumentError, match="members"):
        puio.ObserverBank(bank.main, bank.members[::-1], bank.reasons)
    pi = puio.design_observer(puio.examples.paper(), decay=0.3, radius=30.0)
    with pytest.raises(ArgumentError, match="NonlinearObserver"):
        puio.ObserverBank(pi, (None, None), (None, None))


def test_online_diagnosis_raises_the_alarms_of_the_batch_and_reconfigures(bank):
    res = puio.simulate(COL, bank.main, faults=[puio.SensorFault(2, "bias", 0.5, 60.0)], **KW)
    dg = puio.diagnose(bank, res.t, res.u, res.y, d=res.d[:, [0]])
    est = puio.OnlineEstimator(bank.main, res.t[0], res.u[0], res.y[0], d0=res.d[0, [0]], diagnosis=bank)
    raised = None
    for k in range(1, res.t.size):
        e = est.update(res.t[k], res.u[k], res.y[k], d=res.d[k, [0]])
        if e.alarms and raised is None:
            raised = res.t[k]
            assert e.alarms[0].kind == "detected" and e.used == (0, 1, 2, 3)
    assert raised == dg.alarms[0].detected
    (a,), (b,) = est.alarms, dg.alarms
    assert (a.kind, a.sensor, a.detected, a.isolated) == (b.kind, b.sensor, b.detected, b.isolated)
    assert e.used == (0, 1, 3)
    np.testing.assert_allclose(e.dhat, dg.dhat[-1], atol=1e-12)  # from the member without sensor 2
    with pytest.raises(ArgumentError, match="main observer"):
        puio.OnlineEstimator(bank.members[0], res.t[0], res.u[0], res.y[0, 1:], d0=res.d[0, [0]], diagnosis=bank)


def test_a_further_fault_while_a_sensor_is_isolated_is_told_online_as_offline(bank):
    """After sensor 1 is isolated the estimates come from the member without it; a second sensor's
    bias then makes that member alarm, which the alarm tells as a further fault (the bank, with no
    observer without two sensors, cannot isolate it), within the bias' detection time, online as
    offline; a single fault tells none (the test above)."""
    faults = [puio.SensorFault(1, "bias", 0.5, 60.0), puio.SensorFault(2, "bias", 0.5, 120.0)]
    res, dg = run(bank, faults)
    (a,) = dg.alarms
    assert a.kind == "sensor" and a.sensor == 1 and a.isolated < 120.0 and a.cleared is None
    assert a.further is not None and 120.0 < a.further <= 130.0, dg
    assert "further fault at" in repr(a)
    est = puio.OnlineEstimator(bank.main, res.t[0], res.u[0], res.y[0], d0=res.d[0, [0]], diagnosis=bank)
    est.update(res.t[1:], res.u[1:], res.y[1:], d=res.d[1:, [0]])
    assert [vars(x) for x in est.alarms] == [vars(x) for x in dg.alarms]


def test_the_diagnosability_table_predicts_the_detection_rate_of_a_settled_bias(bank):
    """The predicted probability that a window detects a settled bias (noncentral chi-square of
    its steady-state signature) is the fraction of windows that do, on a long run with the bias."""
    small = puio.diagnosability(bank, bias=0.05)
    i = int(np.argmin(np.abs(small.detect[:4, 0] - 0.5)))  # a sensor whose small bias is sometimes detected
    assert 0.1 < small.detect[i, 0] < 0.9
    assert np.all(np.abs(small.detect[np.arange(4), 1 + np.arange(4)] - 1e-3) < 1e-12)  # a member misses its sensor
    res = puio.simulate(COL, bank.main, faults=[puio.SensorFault(i, "bias", 0.05, 0.0)], **dict(KW, t_end=4000.0))
    dg = puio.diagnose(bank, res.t, res.u, res.y, d=res.d[:, [0]])
    settled = dg.windows[:, 0] > 100.0
    seen = float((dg.statistics[settled, 0] > dg.thresholds[0]).mean())
    assert abs(seen - small.detect[i, 0]) < 0.08, (seen, small.detect[i, 0])
    table = puio.diagnosability(bank)
    assert table.isolable[0] and table.not_sensor[4:].all()
    assert str(table).count("\n") == 7


def test_the_flowmeter_noise_is_in_the_innovations_model(bank):
    """The observers are given a metered F with noise; a bank that states that noise whitens the
    window means with their true covariance (the statistic's mean is its degrees of freedom, the
    sensors each observer reads), a bank that leaves it out does not (and raises false alarms)."""
    sf = 0.01
    res = puio.simulate(COL, bank.main, **dict(KW, t_end=2000.0, dt=0.1, seed=3, record_every=5), input_noise={"F": sf})
    stated = puio.ObserverBank(bank.main, bank.members, bank.reasons, {"F": sf})
    dof = np.array([o.n_outputs for o in bank.observers], dtype=float)
    means = {}
    for name, b in (("left out", bank), ("stated", stated)):
        dg = puio.diagnose(b, res.t, res.u, res.y, d=res.dhat[:, [0]], window=10, members="always")
        means[name] = np.nanmean(dg.statistics, axis=0)
        if name == "stated":
            assert len(dg.alarms) <= 1, dg
    np.testing.assert_allclose(means["stated"], dof, rtol=0.2)
    assert means["left out"][0] > 1.4 * dof[0], means
    with pytest.raises(ArgumentError, match="input_noise"):
        puio.ObserverBank(bank.main, bank.members, bank.reasons, {"zF": sf})
