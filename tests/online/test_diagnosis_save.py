"""An online estimator with diagnosis saved and loaded: the bank, every member's state, the alarms
and the samples of the window not yet complete come back, and the run goes on with the numbers of
an uninterrupted one, through a sensor fault; a file whose diagnosis state does not fit its bank is
refused."""

import json
import warnings

import numpy as np
import pytest
from diagnosis_setup import SETTINGS, record

import puio
from puio.errors import ArgumentError
from puio.online.diagnosis_online import Monitor


@pytest.fixture(scope="module")
def faulty():
    return record(220, sensor=1, offset=0.5, start=50.0)


def start(bank, t, u, f, y):
    return puio.OnlineEstimator(bank.main, t[0], u[0], y[0], d0=f[0], diagnosis=Monitor(bank, **SETTINGS))


def test_a_saved_estimator_with_diagnosis_goes_on_as_an_uninterrupted_one(plant_bank, faulty, tmp_path):
    t, u, f, y = faulty
    whole = start(plant_bank, t, u, f, y)
    ref = [whole.update(t[k], u[k], y[k], d=f[k]) for k in range(1, t.size)]
    (a,) = whole.alarms
    assert a.kind == "sensor" and a.sensor == 1 and 50.0 <= a.detected < a.isolated < 80.0, whole.alarms
    # saved while the fault is detected, not yet isolated, half a window in; again once isolated.
    # Saving resets the compiled solvers' warm starts (of the saved estimator too): the saved and the
    # loaded one go on bit for bit; the uninterrupted run differs from them by round-off only
    cut = [int(np.searchsorted(t, (a.detected + a.isolated) / 2)) + 3, int(np.searchsorted(t, a.isolated)) + 5]
    est = start(plant_bank, t, u, f, y)
    loaded = est
    for k in range(1, t.size):
        if k in cut:
            path = tmp_path / f"est{k}.npz"
            loaded.save(path)
            est, loaded = loaded, puio.load(path)
            assert loaded.t == t[k - 1] and loaded.estimate.used == ref[k - 2].used
            assert np.array_equal(loaded.estimate.dhat, est.estimate.dhat)
            assert [vars(x) for x in loaded.estimate.alarms] == [vars(x) for x in est.estimate.alarms]
            # the test's covariance tracked along the run goes on from where it was
            tracks = list(zip(est.diagnosis._tracks, loaded.diagnosis._tracks, strict=True))
            assert all(a.P is not None and np.array_equal(a.P, b.P) and a.t == b.t for a, b in tracks)
        e, r = est.update(t[k], u[k], y[k], d=f[k]), ref[k - 1]
        b = e if loaded is est else loaded.update(t[k], u[k], y[k], d=f[k])
        assert np.array_equal(e.xhat, b.xhat) and np.array_equal(e.dhat, b.dhat), k
        assert np.array_equal(e.dhat_std, b.dhat_std) and e.flags == b.flags and e.used == b.used == r.used, k
        assert [vars(x) for x in e.alarms] == [vars(x) for x in b.alarms], k
        assert [(x.kind, x.start, x.detected, x.isolated) for x in b.alarms] == [
            (x.kind, x.start, x.detected, x.isolated) for x in r.alarms
        ], k
        np.testing.assert_allclose(b.dhat, r.dhat, rtol=0, atol=1e-10)
    assert [vars(x) for x in loaded.alarms] == [vars(x) for x in est.alarms]
    assert [(x.kind, x.sensor, x.isolated) for x in loaded.alarms] == [(a.kind, a.sensor, a.isolated)]
    assert b.used == (0, 2, 3)
    # and it is the offline diagnosis of the record
    dg = puio.diagnose(plant_bank, t, u, y, d=f, **SETTINGS)
    assert [(x.kind, x.sensor, x.detected, x.isolated) for x in dg.alarms] == [
        (a.kind, a.sensor, a.detected, a.isolated)
    ]
    np.testing.assert_allclose(b.dhat, dg.dhat[-1], atol=1e-10)


def _altered(src, dst, **arrays):
    data = dict(np.load(src))
    data.update({k: np.asarray(v) for k, v in arrays.items()})
    for k in [k for k, v in arrays.items() if v is None]:
        del data[k]
    np.savez(dst, **data)
    return dst


def _edit_alarm(data, **fields):
    dec = json.loads(str(data["diag.decisions"]))
    dec["alarms"][-1].update(fields)
    return json.dumps(dec)


def test_a_diagnosis_state_that_does_not_fit_its_bank_is_refused(plant_bank, faulty, tmp_path):
    t, u, f, y = faulty
    est = start(plant_bank, t, u, f, y)
    est.update(t[1:117], u[1:117], y[1:117], d=f[1:117])
    assert est.alarms  # the fault is active
    src = tmp_path / "est.npz"
    est.save(src)
    data = np.load(src)
    skew = 1e-3 * np.abs(data["diag.P0"]).max() * np.triu(np.ones_like(data["diag.P0"]), 1)
    bad = {
        "a member at another time": ({"diag.core0.state": data["diag.core0.state"] + [0.5, 0, 0]}, "member 0"),
        "an unknown alarm kind": (
            {"diag.decisions": str(data["diag.decisions"]).replace('"detected", "start"', '"odd", "start"')},
            "kind",
        ),
        "a window longer than the window": ({"diag.buf0": np.arange(12.0)}, "fewer than the window"),
        "a diagnosis without its bank": ({"bank.bank": None}, "without its bank"),
        # what a member or the window copies from the estimator or from another array must equal it
        "a member's inputs": ({"diag.core1.u": data["diag.core1.u"] + 0.1}, "member 1's 'u' is not the estimator's"),
        "a member's readings": ({"diag.core1.y": data["diag.core1.y"] + 1}, "member 1's 'y' is not the estimator's"),
        "a member's last record": ({"diag.last1": data["diag.last1"] + 0.1}, "last record of member 1"),
        "a member's last record removed": ({"diag.last1": None}, "exactly when samples came"),
        "the window's times moved": ({"diag.buf0": data["diag.buf0"] + 100}, "window times must increase"),
        "the window's last reading": (
            {"diag.buf2": data["diag.buf2"] + np.r_[np.zeros((len(data["diag.buf2"]) - 1, 4)), np.ones((1, 4))]},
            "window's last sample",
        ),
        "an alarm detected after the last sample": (
            {"diag.decisions": _edit_alarm(data, detected=1000.0)},
            "in order and not after",
        ),
        "an alarm started after its detection": ({"diag.decisions": _edit_alarm(data, start=99.0)}, "in order"),
        # the innovations' covariance tracked along the run
        "a tracked covariance not positive": ({"diag.P0": -data["diag.P0"]}, "positive semidefinite"),
        "a tracked covariance of another size": ({"diag.P1": data["diag.P1"][1:, 1:]}, "'diag.P1' must be"),
        "a tracked covariance of no observer": ({"diag.P9": data["diag.P1"]}, "does not have"),
        "a tracked covariance not symmetric": ({"diag.P0": data["diag.P0"] + skew}, "symmetric"),
        "a tracked covariance before any tested window": ({"diag.history": None}, "no tested window"),
        "a tracked covariance without its time": ({"diag.Pt0": None}, "together"),
        "a covariance's time after the last sample": ({"diag.Pt0": data["diag.Pt0"] + 10.0}, "at most a period"),
    }
    for what, (change, match) in bad.items():
        with pytest.raises(ArgumentError, match=match):
            puio.load(_altered(src, tmp_path / "bad.npz", **change))
        assert what
    # a file saved before the covariance was tracked loads, and says its test starts afresh; a member
    # not yet tested has none (its test is computed only while a fault is raised): no warning
    with pytest.warns(UserWarning, match="no tracked covariance 'diag.P0'"):
        old = puio.load(_altered(src, tmp_path / "old.npz", **{"diag.P0": None, "diag.Pt0": None}))
    assert old.diagnosis._tracks[0].P is None and old.diagnosis._tracks[1].P is not None
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        quiet = start(plant_bank, t, u, f, y)
        quiet.update(t[1:80], u[1:80], y[1:80], d=f[1:80])  # fault-free so far: no member tested
        assert quiet.diagnosis._history and quiet.diagnosis._tracks[1].P is None
        quiet.save(tmp_path / "quiet.npz")
        back = puio.load(tmp_path / "quiet.npz")
        puio.load(_altered(src, tmp_path / "m.npz", **{"diag.P1": None, "diag.Pt1": None}))
    assert back.diagnosis._tracks[1].P is None and back.diagnosis._tracks[0].P is not None
    with pytest.raises(ArgumentError, match="must be after the start transient"):
        puio.load(_altered(src, tmp_path / "bad.npz", **{"diag.Pt1": np.array([t[0] + 1.0])}))


def test_a_bank_is_saved_and_loaded(plant_bank, tmp_path):
    puio.save(plant_bank, tmp_path / "bank.npz")
    back = puio.load(tmp_path / "bank.npz")
    assert isinstance(back, puio.ObserverBank) and back.reasons == plant_bank.reasons
    for a, b in zip(back.observers, plant_bank.observers, strict=True):
        assert a.measured == b.measured and np.array_equal(a.K, b.K) and np.array_equal(a.P, b.P)


def test_a_member_of_another_design_is_refused(plant_bank):
    main = plant_bank.main
    recipe = dict(region=main.region, output="temperature", noise=0.05, process=(1e-8, 1e-5, 1e-7), n_samples=0,
                  unknown_inputs=("zF",))  # fmt: skip
    trays = [s for k, s in enumerate(main.measured) if k != 1]
    other_column = puio.Column(main.column.trays, main.column.feed_tray - 1, main.column.holdup, main.column.vle)
    for what, member in {
        "column": puio.design_observer(other_column, measured=trays, sample_time=0.5, **recipe),
        "'sample_time'": puio.design_observer(main.column, measured=trays, sample_time=2.0, **recipe),
    }.items():
        members = list(plant_bank.members)
        members[1] = member
        with pytest.raises(ArgumentError, match=f"members\\[1\\]. must be designed as the main observer.*{what}"):
            puio.ObserverBank(main, tuple(members), plant_bank.reasons)
    with pytest.raises(ArgumentError, match="reasons"):
        puio.ObserverBank(main, plant_bank.members, ("refused", None, None, None))


def test_an_update_that_fails_in_the_diagnosis_leaves_the_estimator_where_it_was(plant_bank, faulty, monkeypatch):
    """An error raised while a window is tested (after the members ran and the tracks moved) leaves
    the estimator, its members, buffers, decisions, tracked covariances and sampling intervals at the
    last sample, and the alarms a caller holds live: the same update given again goes on as an
    uninterrupted run."""
    t, u, f, y = faulty
    whole = start(plant_bank, t, u, f, y)
    ref = [whole.update(t[k], u[k], y[k], d=f[k]) for k in range(1, t.size)]
    est = start(plant_bank, t, u, f, y)
    mon = est.diagnosis
    real_test = mon._test
    failed, held = [], []

    def fails_once(cat, k):
        known = list(est.alarms)  # what the caller has seen
        real_test(cat, k)  # everything moved on, then the error
        if not failed and len(failed) < 2 and known:
            failed.append(float(cat[0][0]))
            held.extend(known)
            raise FloatingPointError("raised inside the diagnosis")

    monkeypatch.setattr(mon, "_test", fails_once)
    for k in range(1, t.size):
        try:
            e = est.update(t[k], u[k], y[k], d=f[k])
        except FloatingPointError:
            assert est.t == t[k - 1] and [vars(a) for a in est.alarms] == [vars(a) for a in ref[k - 2].alarms]
            e = est.update(t[k], u[k], y[k], d=f[k])
        r = ref[k - 1]
        np.testing.assert_allclose(e.dhat, r.dhat, rtol=0, atol=1e-10)
        assert [(x.kind, x.sensor, x.start, x.detected, x.isolated) for x in e.alarms] == [
            (x.kind, x.sensor, x.start, x.detected, x.isolated) for x in r.alarms
        ], k
    assert failed and held  # the error came while an alarm was raised and known
    assert held[0] is est.alarms[0] and held[0].kind == "sensor" and held[0].isolated is not None  # still live
    assert est._watch.recent == whole._watch.recent
    tracks = zip(est.diagnosis._tracks, whole.diagnosis._tracks, strict=True)
    assert all(np.allclose(a.P, b.P, rtol=1e-9, atol=0) and a.t == b.t for a, b in tracks)


def test_members_tested_only_where_the_decisions_read_them_give_the_same_alarms(plant_bank, faulty, monkeypatch):
    """``members="on alarm"`` (the default, and the online monitor's way) computes every member's test
    from the window a fault is raised until a sensor is isolated, then only that of the member without
    the sensor (a further fault) until the fault clears: here the alarms are those of testing every
    window, and the members' statistics are there on those windows and NaN elsewhere (after the fault
    clears too)."""
    t, u, f, y = faulty
    y = y.copy()
    y[t >= 75.0, 1] -= 0.5  # the offset gone again: the fault clears
    lazy = puio.diagnose(plant_bank, t, u, y, d=f, **SETTINGS)
    full = puio.diagnose(plant_bank, t, u, y, d=f, members="always", **SETTINGS)
    assert [vars(a) for a in lazy.alarms] == [vars(a) for a in full.alarms] and lazy.alarms
    np.testing.assert_array_equal(lazy.statistics[:, 0], full.statistics[:, 0])
    (a,) = lazy.alarms
    assert a.kind == "sensor" and a.cleared is not None
    t1 = lazy.windows[:, 1]
    read = (t1 >= a.detected) & (t1 <= a.isolated)  # every member's
    alone = (t1 > a.isolated) & (t1 <= a.cleared)  # the member without the isolated sensor's alone
    assert alone.sum() >= 3 and (t1 > a.cleared).sum() >= 3
    j = 1 + a.sensor
    others = [c for c in range(1, lazy.statistics.shape[1]) if c != j]
    assert np.isfinite(lazy.statistics[read, 1:]).all() and np.isfinite(lazy.statistics[alone, j]).all()
    assert np.isnan(lazy.statistics[~read & ~alone, 1:]).all() and np.isnan(lazy.statistics[alone][:, others]).all()
    np.testing.assert_allclose(lazy.statistics[read, 1:], full.statistics[read, 1:], rtol=0.02)
    np.testing.assert_allclose(lazy.statistics[alone, j], full.statistics[alone, j], rtol=0.02)
    # the isolated sensor's member's windows computed ahead in one pass give the numbers of one by one
    import puio.online.diagnosis as D

    monkeypatch.setattr(D, "CHUNK", 1)
    one_by_one = puio.diagnose(plant_bank, t, u, y, d=f, **SETTINGS)
    np.testing.assert_allclose(one_by_one.statistics, lazy.statistics, rtol=1e-12, atol=0)
    assert [vars(x) for x in one_by_one.alarms] == [vars(x) for x in lazy.alarms]
    assert np.isfinite(full.statistics).all()
    with pytest.raises(ArgumentError, match="`members` must be"):
        puio.diagnose(plant_bank, t, u, y, d=f, members="sometimes", **SETTINGS)


def test_a_bank_told_a_swing_keeps_its_rate_and_period(plant_bank, tmp_path):
    import dataclasses

    bank = dataclasses.replace(plant_bank, motion={"zF": (1e-4, 600.0)})
    np.testing.assert_array_equal(bank._rates_of(bank.main), [[1e-4, 600.0]])
    puio.save(bank, tmp_path / "bank.npz")
    back = puio.load(tmp_path / "bank.npz")
    np.testing.assert_array_equal(back._rates_of(back.main), [[1e-4, 600.0]])
    for bad, match in (((1e-4, -5.0), "periods must be > 0"), ((1e-4, 600.0, 1.0), "a pair"), ("fast", "a rate")):
        with pytest.raises(ArgumentError, match=match):
            dataclasses.replace(plant_bank, motion={"zF": bad})


def test_a_further_fault_is_saved_checked_and_optional_in_older_files(plant_bank, faulty, tmp_path):
    """An isolated sensor's alarm keeps its further fault through a save; a further fault before the
    isolation or after the last sample is refused; a file saved before further faults were told (no
    such field) loads with none."""
    t, u, f, y = faulty
    est = start(plant_bank, t, u, f, y)
    est.update(t[1:], u[1:], y[1:], d=f[1:])
    (a,) = est.alarms
    assert a.kind == "sensor" and a.isolated is not None and a.further is None
    src = tmp_path / "est.npz"
    est.save(src)
    data = np.load(src)
    told = puio.load(_altered(src, tmp_path / "told.npz", **{"diag.decisions": _edit_alarm(data, further=a.isolated)}))
    assert told.alarms[0].further == a.isolated and told.t == est.t
    for further, match in ((a.isolated - 0.5, "while a sensor is isolated"), (t[-1] + 1.0, "after the estimator's")):
        with pytest.raises(ArgumentError, match=match):
            puio.load(_altered(src, tmp_path / "bad.npz", **{"diag.decisions": _edit_alarm(data, further=further)}))
    dec = json.loads(str(data["diag.decisions"]))
    for alarm in dec["alarms"]:
        del alarm["further"]
    old = puio.load(_altered(src, tmp_path / "old.npz", **{"diag.decisions": json.dumps(dec)}))
    assert [vars(x) for x in old.alarms] == [vars(x) for x in est.alarms]
