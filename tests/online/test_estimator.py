"""OnlineEstimator: one sample at a time gives the batch numbers, saving and resuming continues bit for
bit, two threads on one estimator are refused, bad input is named, flags are set."""

import dataclasses
import threading
import time
import warnings

import numpy as np
import pytest
from online_setup import D0, U0

import puio
from puio.online import Flag


def run_online(obs, t, u, y, blocks=None, **kw):
    est = puio.OnlineEstimator(obs, t[0], u[0], y[0], **kw)
    xs, ds = [est.estimate.xhat], [est.estimate.dhat]
    k = 1
    for size in blocks or [1] * (t.size - 1):
        e = est.update(t[k : k + size] if size > 1 else t[k], u[k : k + size], y[k : k + size] if size > 1 else y[k])
        xs.append(e.xhat)
        ds.append(e.dhat)
        k += size
    return est, np.array(xs), np.array(ds)


@pytest.fixture(scope="module")
def data(temp_record):
    t, y, x0 = temp_record
    y = y.copy()
    y[7, 2] = np.nan  # a missing sensor sample
    return t, np.tile(U0, (t.size, 1)), y, x0


def test_one_sample_at_a_time_gives_the_batch_numbers(temp_obs, data):
    t, u, y, x0 = data
    batch = puio.estimate(temp_obs, t, u, y, xhat0=x0, dhat0=D0, missing="skip")
    _, xs, ds = run_online(temp_obs, t, u, y, xhat0=x0, dhat0=D0)
    assert np.abs(xs - batch.xhat).max() <= 1e-12 and np.abs(ds - batch.dhat).max() <= 1e-12
    # blocks of any size: the estimate at the end of each block is the batch's there
    est, _, db = run_online(temp_obs, t, u, y, blocks=[3, 1, 10, t.size - 15], xhat0=x0, dhat0=D0)
    assert np.abs(db[-1] - batch.dhat[-1]).max() <= 1e-12 and est.t == t[-1]
    # default start: as estimate starts
    default = puio.estimate(temp_obs, t, u, y, missing="skip")
    _, _, dd = run_online(temp_obs, t, u, y)
    assert np.abs(dd - default.dhat).max() <= 1e-12
    # the standard deviations are the batch's, sample by sample
    e = puio.OnlineEstimator(temp_obs, t[0], u[0], y[0], xhat0=x0, dhat0=D0).update(t[1:], u[1:], y[1:])
    np.testing.assert_allclose(e.dhat_std, batch.info["dhat_std"][-1], rtol=1e-12)
    assert e.flags & Flag.Y_MISSING  # sample 7 of the block


def test_a_saved_estimator_continues_bit_for_bit(temp_obs, data, tmp_path):
    t, u, y, x0 = data
    est, _, _ = run_online(temp_obs, t[:20], u[:20], y[:20], xhat0=x0, dhat0=D0)
    path = tmp_path / "est.npz"
    est.save(path)
    again = puio.load(path)
    assert isinstance(again, puio.OnlineEstimator) and again.t == est.t
    assert np.array_equal(again.estimate.dhat, est.estimate.dhat)
    for k in range(20, t.size):
        a, b = est.update(t[k], u[k], y[k]), again.update(t[k], u[k], y[k])
        assert np.array_equal(a.xhat, b.xhat) and np.array_equal(a.dhat, b.dhat)
        assert np.array_equal(a.dhat_std, b.dhat_std) and a.flags == b.flags
    # and it is the batch run, to round-off
    batch = puio.estimate(temp_obs, t, u, y, xhat0=x0, dhat0=D0, missing="skip")
    assert np.abs(again.estimate.dhat - batch.dhat[-1]).max() < 1e-9


def test_a_pi_observer_runs_online_and_holds_a_missing_sensor(paper_obs, tmp_path):
    rng = np.random.default_rng(5)
    t = np.cumsum(np.r_[0.0, rng.uniform(0.005, 0.03, 200)])
    u = 0.01 * rng.standard_normal((t.size, 2))
    y = 0.01 * rng.standard_normal((t.size, 2))
    y[50:53, 0] = np.nan
    batch = puio.estimate(paper_obs, t, u, y, missing="skip", noise=1e-3, sample_time=0.02)
    est, xs, ds = run_online(paper_obs, t, u, y, noise=1e-3, sample_time=0.02)
    assert np.abs(xs - batch.xhat).max() <= 1e-12 and np.abs(ds - batch.dhat).max() <= 1e-12
    assert est.estimate.dhat_std.shape == (2,) and np.all(est.estimate.dhat_std > 0)
    np.testing.assert_allclose(est.estimate.dhat_std, batch.info["dhat_std"][-1], rtol=1e-12)
    assert puio.OnlineEstimator(paper_obs, 0.0, u[0], y[0]).estimate.dhat_std is None  # no noise stated
    est.save(tmp_path / "pi.npz")
    assert puio.load(tmp_path / "pi.npz").t == t[-1]


def test_two_threads_on_one_estimator_are_refused_one_per_thread_works(paper_obs):
    t = np.arange(20001) * 0.01
    y = np.zeros((t.size, 2))
    est = puio.OnlineEstimator(paper_obs, 0.0, [0, 0], [0, 0])
    errors, started = [], threading.Event()

    def long_block():
        started.set()
        while True:  # the other thread's refused calls hold the estimator for an instant: retry then
            try:
                est.update(t[1:], [0.0, 0.0], y[1:])
                return
            except puio.online.estimator.BusyError:
                pass

    th = threading.Thread(target=long_block)
    th.start()
    started.wait()
    refused = 0
    while th.is_alive() and not refused:
        try:  # a time before the start: refused as busy while the block runs, as too early otherwise,
            est.update(-1.0, [0, 0], [0, 0])  # so this thread never changes the estimator
        except puio.online.estimator.BusyError:
            refused += 1
        except puio.ArgumentError:  # not yet inside, or already done: let the block in (without the
            errors.append(1)  # pause this loop can hold the lock whenever the block asks: a livelock)
            time.sleep(0.001)
    th.join()
    assert est.t == t[-1] and (refused == 1 or errors)
    # one estimator per thread: each gets the numbers it gets alone
    rng = np.random.default_rng(1)
    ys = [0.01 * rng.standard_normal((t.size, 2)) for _ in range(2)]
    alone = [puio.estimate(paper_obs, t, [0, 0], yy).dhat[-1] for yy in ys]
    out = [None, None]

    def one(i):
        e = puio.OnlineEstimator(paper_obs, 0.0, [0, 0], ys[i][0])
        out[i] = e.update(t[1:], [0.0, 0.0], ys[i][1:]).dhat

    ths = [threading.Thread(target=one, args=(i,)) for i in range(2)]
    [th.start() for th in ths]
    [th.join() for th in ths]
    for i in range(2):
        assert np.array_equal(out[i], alone[i])


def test_bad_input_is_named(paper_obs):
    est = puio.OnlineEstimator(paper_obs, 0.0, [0, 0], [0, 0])
    est.update(0.1, [0, 0], [0, 0])
    with pytest.raises(puio.ArgumentError, match=r"t\[0\] = 0.1 follows 0.1"):
        est.update(0.1, [0, 0], [0, 0])
    with pytest.raises(puio.ArgumentError, match=r"t\[1\]"):
        est.update([0.2, 0.15], [0, 0], [[0, 0], [0, 0]])
    with pytest.raises(puio.DimensionError, match="`y`"):
        est.update(0.2, [0, 0], [0, 0, 0])
    with pytest.raises(puio.ArgumentError, match="`u` must be finite"):
        est.update(0.2, [np.nan, 0], [0, 0])
    with pytest.raises(puio.ArgumentError, match="`y` must be finite or NaN"):
        est.update(0.2, [0, 0], [np.inf, 0])
    with pytest.raises(puio.ArgumentError, match="y0 must be finite"):
        puio.OnlineEstimator(paper_obs, 0.0, [0, 0], [np.nan, 0])
    with pytest.raises(puio.ArgumentError, match="observer"):
        puio.OnlineEstimator("obs", 0.0, [0, 0], [0, 0])
    assert est.t == 0.1  # nothing refused moved it


def test_plausibility_flags(ew, temp_obs, temp_record):
    t, y, x0 = temp_record
    narrow = dataclasses.replace(temp_obs, d_bounds=np.array([[0.99, 1.01], [0.45, 0.55]]))
    est = puio.OnlineEstimator(narrow, t[0], U0, y[0], xhat0=x0, dhat0=D0)
    e = est.update(t[1:], U0, y[1:])  # F steps to 1.04: held at the bound
    assert e.flags & Flag.DHAT_AT_BOUND and not e.flags & Flag.INPUT_OUTSIDE_REGION
    outside = est.update(t[-1] + 0.1, [U0[0] + 0.2, U0[1] + 0.2], y[-1])
    assert outside.flag & Flag.INPUT_OUTSIDE_REGION
    clean = puio.OnlineEstimator(temp_obs, t[0], U0, y[0], xhat0=x0, dhat0=D0).update(t[1:5], U0, y[1:5])
    assert clean.flags == 0
    held = est.update(t[-1] + 0.2, U0, y[-1], flags=Flag.U_HELD)  # a bit set by the caller's preprocessing
    assert held.flag & Flag.U_HELD
    with pytest.warns(puio.PlausibilityWarning, match="DHAT_AT_BOUND on [0-9]+ of") as caught:
        res = puio.estimate(narrow, t, U0, y, xhat0=x0, dhat0=D0)
    assert len(caught) == 1  # once per run, not per sample
    counts = res.info["flag_counts"]
    assert counts["DHAT_AT_BOUND"] == int(np.count_nonzero(res.info["flags"] & Flag.DHAT_AT_BOUND)) > 0
    assert f"DHAT_AT_BOUND on {counts['DHAT_AT_BOUND']} of" in str(caught[0].message)
    assert (res.info["flags"] & Flag.DHAT_AT_BOUND).any() and res.info["flags"][0] == 0  # started inside
    with warnings.catch_warnings():
        warnings.simplefilter("error", puio.PlausibilityWarning)
        quiet = puio.estimate(temp_obs, t[:5], U0, y[:5], xhat0=x0, dhat0=D0)  # nothing implausible: no warning
    assert not quiet.info["flags"].any()


def test_estimate_takes_prepared_historian_samples(temp_obs, temp_record):
    t, y, x0 = temp_record
    raw_t = np.r_[t[:10], t[9], t[10:30]]  # a duplicated row
    raw_y = np.vstack([y[:10], y[9:10], y[10:30]])
    raw_y[15, 1] = np.nan  # a missing reading
    samples = puio.online.prepare(raw_t, np.tile(U0, (raw_t.size, 1)), raw_y, duplicates="last", observer=temp_obs)
    res = puio.estimate(temp_obs, samples, xhat0=x0, dhat0=D0)
    ref = puio.estimate(temp_obs, samples.t, samples.u, samples.y, missing="skip", xhat0=x0, dhat0=D0)
    np.testing.assert_array_equal(res.dhat, ref.dhat)
    assert res.info["flags"][9] & Flag.DUPLICATE and res.info["flags"][14] & Flag.Y_MISSING
    with pytest.raises(puio.ArgumentError, match="inside it"):
        puio.estimate(temp_obs, samples, U0, samples.y)


def test_update_refuses_infeasible_inputs_and_a_failed_update_keeps_the_state(temp_obs, temp_record):
    t, y, x0 = temp_record
    est = puio.OnlineEstimator(temp_obs, t[0], U0, y[0], xhat0=x0, dhat0=D0)
    e = est.update(t[1:10], U0, y[1:10])
    for bad, need in (([2.7, 5.0], "V < L \\+ F"), ([-2.7, 3.2], "L > 0"), ([2.7, 0.0], "V > L")):
        with pytest.raises(puio.ModelError, match=f"`u`: infeasible operating point at sample 0.*{need}"):
            est.update(t[10], bad, y[10])
    with pytest.raises(puio.ModelError, match="`u0`"):
        puio.OnlineEstimator(temp_obs, t[0], [2.7, 5.0], y[0], xhat0=x0, dhat0=D0)
    with pytest.raises(puio.ModelError, match="sample 3"):  # estimate checks every sample as well
        puio.estimate(temp_obs, t[:6], np.r_[np.tile(U0, (3, 1)), np.tile([2.7, 5.0], (3, 1))], y[:6])
    # feasible but far outside the design: the observer diverges inside the compiled run, which fails
    wild = np.r_[np.tile(U0, (4, 1)), np.tile([27.0, 27.5], (6, 1))]
    with pytest.raises(puio.SimulationError, match="diverged"):
        est.update(t[10:20], wild, y[10:20])
    assert est.t == e.t and est.estimate.t == e.t  # the estimator stays at its last sample
    again = est.update(t[10:20], U0, y[10:20])  # and continues as if the failed call had not happened
    fresh = puio.OnlineEstimator(temp_obs, t[0], U0, y[0], xhat0=x0, dhat0=D0)
    fresh.update(t[1:10], U0, y[1:10])
    # to round-off: the compiled solvers' warm starts (bubble points) are where the failed run left them
    np.testing.assert_allclose(again.dhat, fresh.update(t[10:20], U0, y[10:20]).dhat, rtol=0, atol=1e-12)


def test_a_time_axis_in_seconds_is_refused(temp_obs, temp_record):
    t, y, x0 = temp_record
    with pytest.raises(puio.ArgumentError, match="time unit looks wrong.*t / 60"):
        puio.estimate(temp_obs, t * 60, U0, y, xhat0=x0, dhat0=D0)
    est = puio.OnlineEstimator(temp_obs, t[0] * 60, U0, y[0], xhat0=x0, dhat0=D0)
    with pytest.raises(puio.ArgumentError, match="time unit looks wrong"):  # one sample at a time
        for k in range(1, 10):
            est.update(t[k] * 60, U0, y[k])
    assert k <= 4  # caught within the first few samples
    for j in range(k + 1, k + 4):  # and refused again on the next ones, one at a time
        with pytest.raises(puio.ArgumentError, match="time unit looks wrong"):
            est.update(t[j] * 60, U0, y[j])
    gap = puio.OnlineEstimator(temp_obs, t[0], U0, y[0], xhat0=x0, dhat0=D0)
    gap.update(t[1:5], U0, y[1:5])
    gap.update(t[5] + 30.0, U0, y[5])  # one long gap in minutes is a gap, not a unit error
    gap.update(t[6:9] + 30.0, U0, y[6:9])
    # two long gaps among the first intervals, then samples in minutes one at a time: refused while
    # the gaps are most of the intervals watched, then taken (the estimator is not locked out)
    two = puio.OnlineEstimator(temp_obs, t[0], U0, y[0], xhat0=x0, dhat0=D0)
    two.update(t[0] + 30.0, U0, y[1])
    two.update(t[0] + 60.0, U0, y[2])
    refused = 0
    for k in range(3, 12):
        try:
            two.update(t[0] + 60.0 + (t[k] - t[2]), U0, y[k])
        except puio.ArgumentError:
            refused += 1
    assert refused <= 2 and two.t == t[0] + 60.0 + (t[11] - t[2])


def test_caller_flags_must_be_flag_bits(temp_obs, temp_record):
    t, y, x0 = temp_record
    est = puio.OnlineEstimator(temp_obs, t[0], U0, y[0], xhat0=x0, dhat0=D0)
    for bad in ("x", 2.5, -1, 1 << 20, [1, 2, 3]):
        with pytest.raises(puio.ArgumentError, match="`flags` must be puio.online.Flag bits"):
            est.update(t[1], U0, y[1], flags=bad)
    assert est.update(t[1], U0, y[1], flags=[Flag.GAP]).flag & Flag.GAP


def test_a_gap_is_predicted_through_after_one_sampling_period(temp_obs, temp_record):
    t, y, x0 = temp_record
    keep = np.r_[np.arange(10), np.arange(25, t.size)]  # a gap of 15 samples (about 3 min)
    tg, yg = t[keep], y[keep]
    h = temp_obs.requested["sample_time"]
    res = puio.estimate(temp_obs, tg, U0, yg, xhat0=x0, dhat0=D0)
    assert res.info["flags"][10] & Flag.GAP and not (res.info["flags"][:10] & Flag.GAP).any()
    # the same as a record with a sample of no readings one period into the gap, and no bridging
    tb = np.r_[tg[:10], tg[9] + h, tg[10:]]
    yb = np.vstack([yg[:10], np.full((1, 3), np.nan), yg[10:]])
    by_hand = puio.estimate(temp_obs, tb, np.r_[np.tile(U0, (10, 1)), np.tile(U0, (tg.size - 9, 1))], yb,
                            xhat0=x0, dhat0=D0, missing="skip", max_gap=np.inf)  # fmt: skip
    np.testing.assert_array_equal(res.dhat, np.delete(by_hand.dhat, 10, axis=0))
    held = puio.estimate(temp_obs, tg, U0, yg, xhat0=x0, dhat0=D0, max_gap=np.inf)  # the old behaviour
    assert np.abs(held.dhat[10] - res.dhat[10]).max() > 1e-6  # bridging changes the estimate after the gap
    est = puio.OnlineEstimator(temp_obs, tg[0], U0, yg[0], xhat0=x0, dhat0=D0)
    for k in range(1, tg.size):
        e = est.update(tg[k], U0, yg[k])
        assert bool(e.flags & Flag.GAP) == (k == 10)
        np.testing.assert_array_equal(e.dhat, res.dhat[k])  # online and batch bridge alike
    with pytest.raises(puio.ArgumentError, match="`max_gap`"):
        puio.estimate(temp_obs, tg, U0, yg, max_gap=0.0)
