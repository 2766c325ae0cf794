"""The configuration of ``puio serve`` without a server: each wrong key refused with its name and what
was expected; the configuration checked against the observer; the sample assembler; the store."""

from __future__ import annotations

import datetime as dt
import math

import numpy as np
import pytest
from serve_setup import SPEC, write_config

import puio
from puio.online.serve import Assembler
from puio.online.serve_config import ConfigError, load_config
from puio.online.serve_engine import Engine, output_names, output_value, plan
from puio.online.serve_store import Store

URL = "opc.tcp://127.0.0.1:4840/puio/plant/"


def _edit(path, old, new):
    text = path.read_text()
    assert old in text
    path.write_text(text.replace(old, new, 1))
    return path


@pytest.mark.parametrize(
    "old, new, message",
    [
        ('url = "opc', 'url = "http', r"\[server\] url must be an opc.tcp://host:port address"),
        ('url = "opc.tcp://127.0.0.1:4840/puio/plant/"', 'url = "opc.tcp://"', r"url must be an opc.tcp://host"),
        ("[server]\n", "[server]\ntimeout = 1e-9\n", r"\[server\] timeout must be at least 0.01"),
        ('V = "ns=2;s=FC-V"', 'V = "ns=2;i=abc"', r"\[inputs\] V must be an OPC UA node id"),
        ('V = "ns=2;s=FC-V"', 'V = "ns=2;g=notaguid"', r"\[inputs\] V must be an OPC UA node id"),
        ('zF = "ns=2;s=puio.zF"', 'zF = "ns=02;s=puio.F"', "F and zF are both mapped to the node 'ns=2;s=puio.F'"),
        (
            'F = "ns=2;s=puio.F"',
            'F = "ns=02;s=FC-L"',
            r"\[outputs\] F is mapped to the node 'ns=2;s=FC-L' that \[inputs\] L",
        ),
        ('8 = "ns=2;s=TI-108"', '8 = "ns=02;s=TI-103"', r"\[sensors\] 3 and \[sensors\] 8 both read the node"),
        ("sample_time = 0.5", "sample_time = 0.5\ngroup_tolerance = 20", r"group_tolerance must be shorter than"),
        ("sample_time = 0.5", "sample_time = 0.5\nstore_retry = 0", r"store_retry must be a positive number"),
        ("[server]\n", '[server]\nsecurity = "Basic128"\n', r"\[server\] security must be one of None, Basic256Sha256"),
        ("[server]\n", '[server]\nsecurity = "Basic256Sha256"\n', r"\[server\] certificate is required"),
        ("[server]\n", '[server]\nmode = "Encrypt"\n', r"\[server\] mode must be one of Sign, SignAndEncrypt"),
        ("[server]\n", "[server]\nport = 4840\n", r"unknown key 'port' in \[server\]"),
        ("[server]\n", '[server]\nuser_env = "PUIO_TEST_NO_SUCH_VAR"\n', "'PUIO_TEST_NO_SUCH_VAR' is not set"),
        ("[server]\n", '[server]\npassword_file = "nope.txt"\n', r"password_file: cannot read"),
        ('observer = "', 'observer = "missing-', r"\[estimator\] observer: no file"),
        ('checkpoint = "state/estimator.npz"', 'checkpoint = "state/estimator.pkl"', "checkpoint must end in .npz"),
        ("sample_time = 0.5", "sample_time = -1", r"\[estimator\] sample_time must be a positive number"),
        ("sample_time = 0.5", "sample_time = 0.5\ncheckpoint_every = 0", "checkpoint_every must be an integer >= 1"),
        ('3 = "ns=2;s=TI-103"', 'three = "ns=2;s=TI-103"', r"\[sensors\] keys must be tray numbers"),
        ('3 = "ns=2;s=TI-103"', '3 = "TI-103"', r"\[sensors\] 3 must be an OPC UA node id"),
        ('zF = "ns=2;s=puio.zF"', 'zF = "ns=2;s=puio.F"', "F and zF are both mapped to the node 'ns=2;s=puio.F'"),
        ('zF = "ns=2;s=puio.zF"', 'zF = "ns=2;s=TI-103"', r"\[outputs\] zF is mapped to the node 'ns=2;s=TI-103' that"),
        ("[inputs]", "[input]", "unknown key 'input' in top level"),
    ],
)
def test_wrong_key_refused_with_its_name(tmp_path, observer_file, old, new, message):
    path = _edit(write_config(tmp_path, URL, observer_file), old, new)
    with pytest.raises(ConfigError, match=message):
        load_config(path)


def test_not_toml_and_missing_file(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[server\nurl = 1")
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_config(bad)
    with pytest.raises(ConfigError, match="cannot read"):
        load_config(tmp_path / "none.toml")
    assert issubclass(ConfigError, ValueError)


def test_password_from_a_file_never_from_the_config(tmp_path, observer_file, monkeypatch):
    (tmp_path / "pw.txt").write_text("hunter2\n")
    monkeypatch.setenv("PUIO_TEST_USER", "op")
    path = write_config(tmp_path, URL, observer_file, server='user_env = "PUIO_TEST_USER"\npassword_file = "pw.txt"\n')
    cfg = load_config(path)
    assert (cfg.user, cfg.password) == ("op", "hunter2")
    with pytest.raises(ConfigError, match="unknown key 'password'"):
        load_config(_edit(path, "[server]\n", '[server]\npassword = "hunter2"\n'))


@pytest.mark.parametrize(
    "old, new, message",
    [
        ('3 = "ns=2;s=TI-103"', '4 = "ns=2;s=TI-103"', r"\[sensors\] must name exactly the observer's measured trays"),
        ('V = "ns=2;s=FC-V"', 'V = "ns=2;s=FC-V"\nF = "ns=2;s=FI-F"', r"\[inputs\] must name exactly"),
        ('flags = "ns=2;s=puio.flags"', 'flags = "ns=2;s=puio.flags"\nx12 = "ns=2;s=puio.x12"', "'x12' is not an"),
    ],
)
def test_config_checked_against_the_observer(tmp_path, observer_file, old, new, message):
    cfg = load_config(_edit(write_config(tmp_path, URL, observer_file), old, new))
    with pytest.raises(ConfigError, match=message):
        plan(cfg, puio.load(observer_file))


def test_output_names_and_values(observer_file):
    obs = puio.load(observer_file)
    names = output_names(obs)
    assert names[:5] == ["F", "zF", "F_std", "zF_std", "flags"] and names[-1] == f"x{SPEC.trays}_std"
    est = puio.OnlineEstimator(obs, 0.0, SPEC.u0, [80.0, 85.0, 90.0]).estimate
    assert output_value("zF", est) == est.dhat[1] and output_value("x4_std", est) == est.xhat_std[3]
    assert output_value("flags", est) == est.flags


def _taken(a, out):
    """The samples ``out`` given to the estimator (committed), as they would be by the service."""
    for s, v in out:
        a.commit(s, v)
    return out


def test_assembler_one_sample_per_time_stamp():
    clock = [0.0]
    a = Assembler(["u", "y1", "y2"], wait=2.0, clock=lambda: clock[0])
    assert a.add("u", 1, 1.0) == [] and a.add("y1", 1, 2.0) == []
    assert _taken(a, a.add("y2", 1, 3.0)) == [(1, {"u": 1.0, "y1": 2.0, "y2": 3.0})]
    assert a.add("y1", 1, 9.0) == [] and a.dropped == 1  # late: at or before the last sample, counted
    # y2 never arrives at stamp 2: stamp 3, complete, waits for it; both go once stamp 2 has waited
    a.add("u", 2, 1.0), a.add("y1", 2, 2.0)
    assert [s for tag in ("u", "y1", "y2") for s in a.add(tag, 3, 5.0)] == [] and a.expire() == []
    clock[0] = 2.0
    out = _taken(a, a.expire())
    assert [s for s, _ in out] == [2, 3] and math.isnan(out[0][1]["y2"]) and out[1][1]["y2"] == 5.0


def test_assembler_refused_sample_does_not_make_later_ones_late():
    """The last time is the caller's to commit: a sample the estimator refused poisons nothing."""
    a = Assembler(["u", "y"])
    a.add("u", 100, 1.0)
    assert len(a.add("y", 100, 2.0)) == 1  # not committed (refused)
    a.add("u", 2, 1.0)
    assert _taken(a, a.add("y", 2, 3.0)) == [(2, {"u": 1.0, "y": 3.0})]


def test_assembler_burst_by_tag_gives_every_sample_complete():
    """2000 samples read tag by tag (as a notification batch may hold them): 2000 complete samples."""
    tags = ["u", "y1", "y2", "y3"]
    a = Assembler(tags, tolerance=0.0)
    out = []
    for k, tag in enumerate(tags):
        for i in range(2000):
            out += _taken(a, a.add(tag, 30.0 * i, 10.0 * k + i))
    assert len(out) == 2000 and [s for s, _ in out] == [30.0 * i for i in range(2000)]
    assert all(v == {t: 10.0 * k + i for k, t in enumerate(tags)} for i, (_, v) in enumerate(out))


def test_assembler_groups_stamps_within_tolerance_and_waits_by_time():
    clock = [0.0]
    a = Assembler(["u", "y1", "y2"], tolerance=1.0, wait=2.0, clock=lambda: clock[0])
    a.add("u", 30.000, 1.0), a.add("y1", 30.004, 2.0)
    (out,) = _taken(a, a.add("y2", 29.997, 3.0))  # a few ms apart: one sample
    assert out == (30.000, {"u": 1.0, "y1": 2.0, "y2": 3.0}) and a.grouped == 2
    a.add("u", 60.0, 1.0), a.add("y1", 60.0, 2.0)
    assert a.expire() == []  # y2 may still come
    clock[0] = 2.5
    (late,) = _taken(a, a.expire())  # the window closed: given out without y2
    assert late[0] == 60.0 and math.isnan(late[1]["y2"])
    # y2 did not report at 60: not waited for at 90 (released when u and y1 have reported)
    a.add("u", 90.0, 1.0)
    assert len(a.add("y1", 90.0, 2.0)) == 1


def test_assembler_holds_an_input_not_rewritten():
    """A report-by-exception input keeps its last Good value for ``hold`` seconds of plant time."""
    clock = [0.0]
    a = Assembler(["u", "y"], tolerance=0.5, wait=1.0, held=["u"], hold=60.0, clock=lambda: clock[0])
    a.add("u", 0.0, 4.0)
    _taken(a, a.add("y", 0.0, 1.0))
    got = []
    for k in range(1, 5):  # y every 30 s, u never again
        got += _taken(a, a.add("y", 30.0 * k, 1.0 + k))
        clock[0] += 5.0
        got += _taken(a, a.expire())
    assert len(got) == 4
    assert [v["u"] for _, v in got[:2]] == [4.0, 4.0]  # held (30 s and 60 s after its reading)
    assert all(math.isnan(v["u"]) for _, v in got[2:])  # past the hold: missing


def test_engine_resumes_from_checkpoint_and_store(tmp_path, observer_file):
    """A killed service (no checkpoint of its last samples) resumes by replaying them from the store."""
    obs = puio.load(observer_file)
    cfg = load_config(write_config(tmp_path, URL, observer_file, extra="checkpoint_every = 4\n"))
    rng = np.random.default_rng(1)
    origin = dt.datetime(2026, 1, 1, tzinfo=dt.timezone.utc)
    y0 = np.array([80.3, 84.9, 88.6])
    eng = Engine(cfg, obs)
    tags = eng.plan.tags
    for k in range(10):
        values = dict(zip(tags, [*SPEC.u0, *(y0 + 0.05 * rng.standard_normal(3))], strict=True))
        eng.take(origin + dt.timedelta(minutes=0.5 * k), values)
    last = eng.estimator.estimate
    eng.close()  # 10 samples, checkpoint at 8: samples 9 and 10 are in the store only
    again = Engine(cfg)
    assert again.replayed == 2 and again.estimator.t == last.t
    assert np.abs(again.estimator.estimate.dhat - last.dhat).max() < 1e-9
    assert again.take(origin, dict(zip(tags, [*SPEC.u0, *y0], strict=True))) is None  # not after the last sample
    # an input read Bad: the last one held and the sample flagged U_HELD
    t, e = again.take(origin + dt.timedelta(minutes=5.0), dict(zip(tags, [math.nan, SPEC.u0[1], *y0], strict=True)))
    assert e.flags & puio.online.Flag.U_HELD and t == 5.0
    again.close()


def test_store_keeps_missing_readings_as_nan(tmp_path):
    s = Store(tmp_path / "x.sqlite")

    class E:
        dhat, dhat_std, xhat, xhat_std, flags = np.ones(2), None, np.zeros(3), None, 2

    stamp = dt.datetime(2026, 1, 1, tzinfo=dt.timezone.utc)
    s.add(0.0, stamp, [1.0, 2.0], [np.nan, 3.0], 2, E())
    (row,) = s.samples()
    assert np.isnan(row.y[0]) and row.y[1] == 3.0 and row.stamp == stamp
    assert np.isnan(s.estimates()["dhat_std"]).all()
    s.close()


def test_cli_errors_name_the_argument(tmp_path, capsys):
    from puio.cli import main

    assert main(["serve", str(tmp_path / "none.toml")]) == 2
    assert "cannot read" in capsys.readouterr().err
    assert main(["plant", "--port", "70000"]) == 2
    assert "`--port` must be a TCP port" in capsys.readouterr().err
    assert main(["plant", "--speed", "0"]) == 2
    assert "--speed" in capsys.readouterr().err


def test_a_non_numeric_reading_is_logged_once_per_service(caplog):
    """Each service keeps its own record of the tags it logged: a second service in the same
    process logs the same tag again (a module-wide record would silence it)."""
    ua = pytest.importorskip("asyncua").ua
    from puio.online.serve_nodes import reading

    dv = ua.DataValue(ua.Variant("on", ua.VariantType.String))
    first, second = set(), set()
    with caplog.at_level("ERROR", logger="puio"):
        assert np.isnan(reading(dv, "TI-103", first)) and np.isnan(reading(dv, "TI-103", first))
        assert np.isnan(reading(dv, "TI-103", second))
    assert caplog.text.count("not a number") == 2 and first == second == {"TI-103"}
    assert reading(ua.DataValue(ua.Variant(81.5, ua.VariantType.Double)), "TI-103", first) == 81.5
