"""Historian data as it comes: every defect of real exports gets a clear error or a flag, and the
prepared samples give the same estimates as clean data would."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

import puio
from puio.online.historian import GAP_FACTOR, Flag, Samples, prepare, resample

HOLDUPS = [0.073, 0.1, 0.69, 0.1, 189.4]
REGION = dict(u=[(1.10, 1.25), (1.62, 1.76)], d=[(1.0, 1.0), (0.5, 0.5)])
U0 = [1.17, 1.69]


@pytest.fixture(scope="module")
def column():
    return puio.Column(5, 3, HOLDUPS, puio.ethanol_water())


@pytest.fixture(scope="module")
def temp_obs(column):
    """A temperature observer on trays 2 and 4, designed for 0.5-min samples."""
    red = column.reduce(measured=[2, 4], output="temperature")
    return puio.design_observer(red, region=puio.Region(**REGION), noise=0.05, sample_time=0.5, n_samples=0)


@pytest.fixture(scope="module")
def record(column, temp_obs):
    """Temperatures every 0.5 min from the plant (noise-free), as a historian would hold them."""
    res = puio.simulate(column, None, t_end=30.0, dt=0.01, u=U0, d=[1.0, 0.5], record_every=50)
    y = np.array([column.vle.bubble_point(row) for row in res.x[:, [1, 3]]])
    return res.t, np.tile(U0, (res.t.size, 1)), y


def test_clean_float_minutes_pass_unchanged(record, temp_obs):
    t, u, y = record
    s = prepare(t + 100.0, u, y, observer=temp_obs)
    assert isinstance(s, Samples)
    np.testing.assert_allclose(s.t, t, atol=1e-12)
    assert s.t0 is None and s.info["t_start"] == 100.0
    assert np.array_equal(s.y, y) and not s.flags.any()
    assert s.info["median_step"] == pytest.approx(0.5) and s.info["max_gap"] == pytest.approx(GAP_FACTOR * 0.5)


@pytest.mark.parametrize(("unit", "scale"), [("s", 60.0), ("h", 1 / 60.0)])
def test_time_units_convert_to_minutes(unit, scale):
    t = np.arange(5) * 0.5
    s = prepare(t * scale, u=[1.0], y=np.zeros((5, 1)), time_unit=unit)
    np.testing.assert_allclose(s.t, t, rtol=1e-12)


def test_datetimes_numpy_and_pandas_keep_the_epoch():
    start = np.datetime64("2026-03-01T06:00:00")
    times = start + np.arange(4) * np.timedelta64(30, "s")
    for t in (times, pd.DatetimeIndex(times), pd.DatetimeIndex(times).tz_localize("Europe/Berlin")):
        s = prepare(t, u=[1.0], y=np.zeros((4, 1)))
        np.testing.assert_allclose(s.t, [0.0, 0.5, 1.0, 1.5])
        assert s.t0 is not None
        assert np.array_equal(
            s.times.astype("datetime64[s]")[1:] - s.times.astype("datetime64[s]")[:-1],
            np.full(3, np.timedelta64(30, "s")),
        )


def test_a_time_zone_aware_time_column_and_a_list_of_datetimes():
    import datetime

    stamps = pd.date_range("2026-03-29 00:59", periods=4, freq="30s", tz="Europe/Berlin")  # across the DST switch
    frame = pd.DataFrame({"when": stamps, "y": 1.0, "L": 1.0})
    s = prepare(frame, time_column="when", sensors=None, inputs=None, u=frame[["L"]], y=frame[["y"]])
    np.testing.assert_allclose(s.t, [0.0, 0.5, 1.0, 1.5])
    assert str(s.t0).startswith("2026-03-28T23:59")  # UTC
    start = datetime.datetime(2026, 3, 1, 6, 0)
    s = prepare([start + datetime.timedelta(seconds=30 * k) for k in range(3)], u=[1.0], y=np.zeros((3, 1)))
    np.testing.assert_allclose(s.t, [0.0, 0.5, 1.0])


def test_a_duplicated_timestamp_by_policy():
    t = [0.0, 0.5, 0.5, 1.0]
    u = [[1.0, 2.0], [1.0, 2.0], [3.0, 2.0], [1.0, 2.0]]
    y = [[1.0], [2.0], [4.0], [5.0]]
    with pytest.raises(puio.ArgumentError, match=r"duplicated time stamp: t\[2\] = t\[1\]"):
        prepare(t, u, y)
    last = prepare(t, u, y, duplicates="last")
    assert last.y[:, 0].tolist() == [1.0, 4.0, 5.0] and last.u[1, 0] == 3.0
    mean = prepare(t, u, y, duplicates="mean")
    assert mean.y[:, 0].tolist() == [1.0, 3.0, 5.0] and mean.u[1, 0] == 2.0
    assert mean.flags.tolist() == [0, int(Flag.DUPLICATE), 0] and mean.info["duplicates"] == 1


def test_one_time_written_twice_is_not_a_record():
    with pytest.raises(puio.DimensionError, match="at least 2 distinct sample times"):
        prepare([1.0, 1.0], u=[1.0], y=[[1.0], [2.0]], duplicates="last")


def test_a_duplicated_datetime_names_the_time():
    times = np.datetime64("2026-03-01T06:00:00") + np.array([0, 30, 30, 60]) * np.timedelta64(1, "s")
    with pytest.raises(puio.ArgumentError, match=r"t\[2\] = t\[1\] \(2026-03-01T06:00:30"):
        prepare(times, u=[1.0], y=np.zeros((4, 1)))


def test_times_going_back_are_refused_with_the_index():
    with pytest.raises(puio.ArgumentError, match=r"t\[3\] .* is before t\[2\]"):
        prepare([0.0, 0.5, 1.0, 0.9, 1.5], u=[1.0], y=np.zeros((5, 1)))
    with pytest.raises(puio.ArgumentError, match=r"t\[1\]"):
        prepare([0.0, np.nan, 1.0], u=[1.0], y=np.zeros((3, 1)))


def test_a_nan_in_u_is_held_and_flagged_and_at_the_start_refused():
    u = np.array([[1.0, 2.0], [np.nan, 2.5], [np.nan, np.nan], [1.5, 3.0]])
    s = prepare(np.arange(4.0), u, np.zeros((4, 1)))
    np.testing.assert_array_equal(s.u, [[1.0, 2.0], [1.0, 2.5], [1.0, 2.5], [1.5, 3.0]])
    assert [bool(f & Flag.U_HELD) for f in s.flags] == [False, True, True, False] and s.info["u_held"] == 2
    u[0, 1] = np.nan
    with pytest.raises(puio.ArgumentError, match=r"`u\[0, 1\]` is NaN at the first sample"):
        prepare(np.arange(4.0), u, np.zeros((4, 1)))


def test_a_nan_in_y_is_kept_and_flagged_a_row_of_nan_counts_as_missing():
    y = np.array([[1.0, 2.0], [np.nan, 2.0], [np.nan, np.nan], [1.0, 2.0]])
    s = prepare(np.arange(4.0), [1.0], y)
    assert np.array_equal(np.isnan(s.y), np.isnan(y))
    assert s.count(Flag.Y_MISSING) == 2 and s.info["y_missing"] == 3 and s.info["rows_missing"] == 1


def test_infinite_values_are_refused():
    with pytest.raises(puio.ArgumentError, match=r"`y\[1, 0\]` is infinite"):
        prepare(np.arange(3.0), [1.0], [[1.0], [np.inf], [1.0]])


def test_a_removed_row_and_a_gap():
    t = np.delete(np.arange(40) * 0.5, 10)  # one row removed: a step of 1 min, not a gap
    t = np.r_[t[t < 15], t[t >= 15] + 10.0]  # a 10-minute hole after t = 14.5
    s = prepare(t, [1.0], np.zeros((t.size, 1)))
    gap = np.flatnonzero(s.flags & Flag.GAP)
    assert gap.tolist() == [int(np.flatnonzero(t >= 25)[0])]  # the sample after the gap, only that one
    assert s.info["gaps"] == 1 and s.info["longest_gap"] == pytest.approx(10.5)
    assert prepare(t, [1.0], np.zeros((t.size, 1)), max_gap=20.0).info["gaps"] == 0


def test_jitter_is_absorbed_by_resampling(record, temp_obs):
    t, u, y = record
    jitter = np.random.default_rng(0).uniform(-1, 1, t.size) / 60.0  # ±1 s
    jitter[0] = 0.0
    s = prepare(t + jitter, u, y, observer=temp_obs)
    np.testing.assert_allclose(s.t, t + jitter, atol=1e-12)
    g = resample(s, 0.5)
    np.testing.assert_allclose(g.t, t, atol=1e-12)
    assert np.array_equal(g.y, y)  # the nearest sample of every grid time is its own
    a = puio.estimate(temp_obs, g.t, g.u, g.y)
    b = puio.estimate(temp_obs, t, u, y)
    assert np.array_equal(a.dhat, b.dhat)


def test_resample_marks_grid_times_inside_a_gap():
    t = np.r_[np.arange(5) * 0.5, 5.0 + np.arange(3) * 0.5]
    s = prepare(t, [[1.0]] * t.size, np.arange(t.size, dtype=float)[:, None])
    g = resample(s, 0.5)
    inside = (g.t > 2.0) & (g.t < 5.0)
    assert np.isnan(g.y[inside, 0]).all() and not np.isnan(g.y[~inside, 0]).any()
    assert np.all(g.flags[inside] & Flag.GAP) and g.info["grid_without_sample"] == int(inside.sum())


def test_seconds_given_as_minutes_are_caught(record, temp_obs):
    t, u, y = record
    with pytest.raises(puio.ArgumentError, match=r"time_unit='s'") as exc:
        prepare(t * 60.0, u, y, observer=temp_obs)  # 0.5-min samples written as seconds, read as minutes
    assert "30 min" in str(exc.value)
    ok = prepare(t * 60.0, u, y, observer=temp_obs, time_unit="s")
    np.testing.assert_allclose(ok.t, t, atol=1e-9)
    assert prepare(t * 60.0, u, y, observer=temp_obs, check=False).info["median_step"] == pytest.approx(30.0)


def test_kelvin_readings_are_refused_as_today(record, temp_obs):
    t, u, y = record
    with pytest.raises(puio.ArgumentError, match="kelvin"):
        prepare(t, u, y + 273.15, observer=temp_obs)


def test_sensor_columns_in_reverse_order_are_caught(record, temp_obs):
    t, u, y = record
    with pytest.raises(puio.ArgumentError, match="out of the order of the observer's trays"):
        prepare(t, u, y[:, ::-1], observer=temp_obs)
    prepare(t, u, y, observer=temp_obs)  # the right order passes


def test_dataframe_columns_mapped_by_name_in_any_order(record, temp_obs):
    t, u, y = record
    times = pd.Timestamp("2026-03-01 06:00") + pd.to_timedelta(t, unit="min")
    frame = pd.DataFrame({"TI-104": y[:, 1], "FC-V": u[:, 1], "TI-102": y[:, 0], "FC-L": u[:, 0]}, index=times)
    s = prepare(frame, sensors={"TI-104": 4, "TI-102": 2}, inputs={"FC-V": "V", "FC-L": "L"}, observer=temp_obs)
    np.testing.assert_array_equal(s.y, y)
    np.testing.assert_array_equal(s.u, u)
    np.testing.assert_allclose(s.t, t, atol=1e-9)
    est = puio.estimate(temp_obs, s.t, s.u, s.y)
    assert np.array_equal(est.dhat, puio.estimate(temp_obs, t, u, y).dhat)
    with pytest.raises(
        puio.ArgumentError, match="trays 2 and 4, 'TI-104' and 'TI-102'.*which tray each tag"
    ):  # tags swapped
        prepare(frame, sensors={"TI-104": 2, "TI-102": 4}, inputs={"FC-V": "V", "FC-L": "L"}, observer=temp_obs)


def test_dataframe_time_column(record, temp_obs):
    t, u, y = record
    frame = pd.DataFrame({"time": t * 60.0, "a": y[:, 0], "b": y[:, 1], "L": u[:, 0], "V": u[:, 1]})
    s = prepare(
        frame,
        time_column="time",
        time_unit="s",
        sensors={"a": 2, "b": 4},
        inputs={"L": "L", "V": "V"},
        observer=temp_obs,
    )
    np.testing.assert_allclose(s.t, t, atol=1e-9)


@pytest.mark.parametrize(
    ("sensors", "inputs", "match"),
    [
        ({"TI-102": 2, "TI-199": 4}, {"L": "L", "V": "V"}, "names column 'TI-199'"),
        ({"TI-102": 2, "TI-104": 3}, {"L": "L", "V": "V"}, r"tray the observer measures \(its trays: \[2, 4\]\)"),
        ({"TI-102": 2}, {"L": "L", "V": "V"}, "maps no column to tray 4"),
        ({"TI-102": 2, "TI-104": 4}, {"L": "L"}, "maps no column to input 'V'"),
        ({"TI-102": 2, "TI-104": 4}, {"L": "L", "V": "F"}, r"`inputs\['V'\]` must be one of \['L', 'V'\]"),
        (None, {"L": "L", "V": "V"}, "needs `sensors=`"),
    ],
)
def test_mapping_errors_name_what_is_wrong(record, temp_obs, sensors, inputs, match):
    t, u, y = record
    frame = pd.DataFrame({"TI-102": y[:, 0], "TI-104": y[:, 1], "L": u[:, 0], "V": u[:, 1]}, index=t)
    with pytest.raises(puio.ArgumentError, match=match):
        prepare(frame, sensors=sensors, inputs=inputs, observer=temp_obs)


def test_sensors_mapping_needs_the_observer(record):
    t, u, y = record
    frame = pd.DataFrame({"a": y[:, 0], "b": y[:, 1]}, index=t)
    with pytest.raises(puio.ArgumentError, match="observer="):
        prepare(t, u, frame, sensors={"a": 2, "b": 4})


def test_wrong_widths_and_policies_are_refused(record, temp_obs):
    t, u, y = record
    with pytest.raises(puio.DimensionError, match="`y` must have 2 columns"):
        prepare(t, u, y[:, :1], observer=temp_obs)
    with pytest.raises(puio.ArgumentError, match="`duplicates` must be one of"):
        prepare(t, u, y, duplicates="first")
    with pytest.raises(puio.ArgumentError, match="`time_unit` must be one of"):
        prepare(t, u, y, time_unit="ms")


def test_an_lpv_observer_gets_the_unit_check_too():
    plant = puio.examples.paper()
    obs = puio.design_observer(plant, decay=0.3, radius=30.0)
    t = np.arange(0, 30.01, 0.5)
    y = np.zeros((t.size, obs.n_outputs))
    prepare(t, [0.0, 0.0], y, observer=obs)
    with pytest.raises(puio.ArgumentError, match="slowest time constant"):
        prepare(t * 60.0, [0.0, 0.0], y, observer=obs)


def test_a_metered_feed_flow_is_mapped_held_and_passed_on(column, record):
    """An observer given F (designed with unknown_inputs=("zF",)): its column maps to `d`."""
    red = column.reduce(measured=[2, 4], output="temperature")
    obs = puio.design_observer(
        red, region=puio.Region(**REGION), noise=0.05, sample_time=0.5, n_samples=0, unknown_inputs=("zF",)
    )
    t, u, y = record
    F = np.full(t.size, 1.0)
    frame = pd.DataFrame({"TI-102": y[:, 0], "TI-104": y[:, 1], "L": u[:, 0], "V": u[:, 1], "FI-F": F}, index=t)
    frame.iloc[7, 4] = np.nan
    maps = dict(sensors={"TI-102": 2, "TI-104": 4}, observer=obs)
    s = prepare(frame, inputs={"L": "L", "V": "V", "FI-F": "F"}, **maps)
    assert s.d.shape == (t.size, 1) and np.array_equal(s.d[:, 0], F) and s.flags[7] & Flag.U_HELD
    est = puio.estimate(obs, s.t, s.u, s.y, d=s.d)
    assert np.array_equal(est.dhat, puio.estimate(obs, t, u, y, d=F[:, None]).dhat)
    g = resample(s, 0.5)
    assert np.array_equal(g.d, s.d)
    with pytest.raises(puio.ArgumentError, match="maps no column to input 'F'"):
        prepare(frame, inputs={"L": "L", "V": "V"}, **maps)
    with pytest.raises(puio.ArgumentError, match=r"`d`: the observer is given the measured inputs \('F',\)"):
        prepare(t, u, y, observer=obs)
    assert np.array_equal(prepare(t, u, y, d=F, observer=obs).d[:, 0], F)


def test_a_measured_disturbance_for_an_observer_that_measures_none_is_refused():
    col = puio.Column(11, 6, 0.5, puio.ethanol_water())
    reg = puio.Region(u=[(2.67, 2.73), (3.17, 3.23)], d=[(0.95, 1.1), (0.45, 0.55)])
    obs = puio.design_observer(col, region=reg, measured=[3, 8, 10], output="temperature", noise=0.05, n_samples=0)
    T = col.vle.bubble_point(col.steady_state([2.7, 3.2], [1.0, 0.5])[[2, 7, 9]])
    idx = pd.date_range("2026-01-01", periods=6, freq="30s")
    df = pd.DataFrame({"TI-3": T[0], "TI-8": T[1], "TI-10": T[2], "FC-L": 2.7, "FC-V": 3.2, "FI-F": 1.0}, index=idx)
    sensors, inputs = {"TI-3": 3, "TI-8": 8, "TI-10": 10}, {"FC-L": "L", "FC-V": "V"}
    with pytest.raises(puio.ArgumentError, match="measures none of"):
        puio.online.prepare(df, sensors=sensors, inputs=inputs, observer=obs, d=np.ones(6))
    with pytest.raises(puio.ArgumentError, match="measures no disturbance"):
        puio.online.prepare(df, sensors=sensors, inputs={**inputs, "FI-F": "F"}, observer=obs)
