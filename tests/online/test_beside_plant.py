"""The historian pipeline end to end, a small version of benches/python/bench_beside_plant.py: a
simulated column turned into a historian export (datetime index, named columns in the tag list's
order, jittered stamps, missing readings, a gap, a duplicated row), ``prepare``, then ``estimate``
on the samples and one-sample ``OnlineEstimator.update`` calls: the two agree, and the estimate
follows the simulated step."""

import numpy as np
import pytest

import puio
import puio.online
from puio.online import Flag

pd = pytest.importorskip("pandas")

U0 = [2.7, 3.2]
H, SD, T_STEP, T_END = 0.5, 0.05, 10.0, 40.0
TRAYS = [3, 8, 10]


@pytest.fixture(scope="module")
def column():
    return puio.Column(11, 6, 0.5, puio.ethanol_water())


def _observer(column, unknown):
    region = puio.Region(u=[(2.67, 2.73), (3.17, 3.23)], d=[(0.95, 1.1), (0.45, 0.55)])
    return puio.design_observer(
        column, region=region, measured=TRAYS, output="temperature", noise=SD, sample_time=H,
        process=(1e-8, 1e-4, 1e-6), unknown_inputs=unknown, n_samples=0,
    )  # fmt: skip


def _export(column, stepped, flowmeter, seed=3):
    """A historian export of a run with (F, zF) stepping to ``stepped`` at T_STEP, and the truth."""
    plant = puio.simulate(column, t_end=T_END, dt=0.05, u=U0, d=lambda t: stepped if t >= T_STEP else [1.0, 0.5])
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, T_END + 1e-9, H) + rng.uniform(-2, 2, int(T_END / H) + 1) / 60.0
    t[0], t[-1] = 0.0, T_END
    x = np.array([np.interp(t, plant.t, plant.x[:, k - 1]) for k in TRAYS]).T
    temps = column.vle.bubble_point(x.ravel()).reshape(x.shape) + SD * rng.standard_normal(x.shape)
    lost = [(7, 0), (30, 2), (50, 1)]
    for i, j in lost:
        temps[i, j] = np.nan
    cols = {"FC-V": np.full(t.size, U0[1]), "TI-110": temps[:, 2], "TI-103": temps[:, 0], "FC-L": U0[0]}
    cols["TI-108"] = temps[:, 1]
    if flowmeter:
        cols["FI-F"] = np.where(t >= T_STEP, stepped[0], 1.0) + 0.002 * rng.standard_normal(t.size)
    frame = pd.DataFrame(cols, index=pd.Timestamp("2026-01-05 08:00") + pd.to_timedelta(t * 60, unit="s"))
    frame = pd.concat([frame.iloc[:41], frame.iloc[40:41], frame.iloc[41:]])  # row 40 written twice
    frame = frame.drop(frame.index[60:68])  # 4 min lost (rows 59..66 of the record)
    keep = np.r_[0:59, 67 : t.size]
    return frame, t[keep], len(lost)


def _prepare(frame, obs, flowmeter):
    inputs = {"FC-L": "L", "FC-V": "V"} | ({"FI-F": "F"} if flowmeter else {})
    return puio.online.prepare(
        frame, sensors={"TI-103": 3, "TI-108": 8, "TI-110": 10}, inputs=inputs, observer=obs, duplicates="last",
        max_gap=2.0,
    )  # fmt: skip


def _online(obs, s):
    d = s.d
    est = puio.OnlineEstimator(obs, s.t[0], s.u[0], s.y[0], d0=None if d is None else d[0])
    xs, ds = [est.estimate.xhat], [est.estimate.dhat]
    for k in range(1, len(s)):
        e = est.update(s.t[k], s.u[k], s.y[k], d=None if d is None else d[k], flags=s.flags[k])
        xs.append(e.xhat)
        ds.append(e.dhat)
    return np.array(xs), np.array(ds)


@pytest.mark.parametrize("flowmeter", [False, True], ids=["F-unknown", "F-measured"])
def test_historian_export_online_equals_batch_and_follows_the_step(column, flowmeter):
    stepped = [1.0, 0.52] if flowmeter else [1.05, 0.5]
    obs = _observer(column, ("zF",) if flowmeter else ("F", "zF"))
    frame, t_kept, n_lost = _export(column, stepped, flowmeter)
    s = _prepare(frame, obs, flowmeter)

    # what prepare made of the defects, against the export as built
    assert len(s) == t_kept.size
    assert np.allclose(s.t, t_kept, atol=1e-6)  # the datetimes back in minutes from the first sample
    assert s.info["duplicates"] == 1 and s.count(Flag.DUPLICATE) == 1
    assert s.count(Flag.GAP) == 1 and s.t[s.flags & Flag.GAP > 0][0] == pytest.approx(t_kept[59], abs=1e-6)
    assert s.count(Flag.Y_MISSING) == n_lost == int(np.isnan(s.y).any(axis=1).sum())
    assert (s.d is not None) == flowmeter

    batch = puio.estimate(obs, s)
    xs, ds = _online(obs, s)
    assert np.abs(xs - batch.xhat).max() <= 1e-9 and np.abs(ds - batch.dhat).max() <= 1e-9
    assert np.isfinite(batch.info["dhat_std"]).all()

    # the estimate follows the step: the last 10 min within 30 % of it, before the step within 30 %
    q, size = (1, 0.02) if flowmeter else (0, 0.05)
    late, before = s.t >= T_END - 10.0, (s.t >= 4.0) & (s.t < T_STEP)
    assert abs(batch.dhat[late, q].mean() - stepped[q]) < 0.3 * size
    assert abs(batch.dhat[before, q].mean() - [1.0, 0.5][q]) < 0.3 * size
