"""``puio serve`` against a real asyncua server on 127.0.0.1 (``puio plant``'s, started by the test at
a free port, at 600x real time): the served estimates equal the offline ``puio.estimate`` on the
stored samples; a sensor with a Bad status is missing; the server stopped and restarted, and the
service killed (SIGKILL) and restarted, lose nothing; the configuration is checked against the
server; Basic256Sha256 with self-signed certificates and a user name and password."""

from __future__ import annotations

import asyncio
import dataclasses
import datetime as dt
import os
import signal
import subprocess
import sys

import numpy as np
import pytest
from serve_setup import SPEC, free_port, offline, until, write_config

import puio
from puio.cli import main
from puio.online import Flag
from puio.online.plant_server import PlantServer, PlantThread
from puio.online.serve import check, serve
from puio.online.serve_config import ConfigError, load_config
from puio.online.serve_store import Store

pytest.importorskip("asyncua")

SPEED = 600.0  # a 0.5-min sample every 0.05 s


@pytest.fixture(scope="module")
def served():
    """The plant's server at a free port of 127.0.0.1, in a thread of its own."""
    p = PlantThread(PlantServer(SPEC, port=free_port(), speed=SPEED))
    yield p
    p.close()


def _runs(t, step):
    """Indices where a new run of consecutive samples starts (a gap before them)."""
    return np.flatnonzero(np.diff(t) > 1.5 * step) + 1


def test_served_estimates_equal_offline_through_faults(tmp_path, observer_file, served):
    """One run through every fault: a Bad sensor, the server restarted, the service killed."""
    plant = served.server
    config_path = write_config(tmp_path, plant.url, observer_file, extra="checkpoint_every = 7\n")
    config = load_config(config_path)
    obs = puio.load(observer_file)
    seen: list[float] = []

    async def scenario():
        stop = asyncio.Event()
        task = asyncio.create_task(serve(config, stop=stop, on_estimate=lambda t, *_: seen.append(t)))
        await until(lambda: len(seen) >= 15)
        plant.set_fault(1, bad=True)  # sensor on tray 8 reads Bad
        n_bad = len(seen)
        await until(lambda: len(seen) >= n_bad + 5)
        plant.set_fault(1, bad=False)
        await until(lambda: len(seen) >= n_bad + 15)
        await served.acall(plant.stop())  # the server goes away ...
        await asyncio.sleep(0.5)
        await served.acall(plant.start())  # ... and comes back; the service reconnects
        n_back = len(seen)
        await until(lambda: len(seen) >= n_back + 15)
        stop.set()
        await task
        # the service as a process, killed with SIGKILL (no final checkpoint), then restarted in-process
        env = dict(os.environ, PYTHONWARNINGS="ignore")
        proc = await asyncio.create_subprocess_exec(
            sys.executable,
            "-m",
            "puio.cli",
            "serve",
            "--quiet",
            str(config_path),
            env=env,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
        )
        store = Store(config.store)
        before = store.last_time()
        try:
            await until(lambda: (store.last_time() or 0) >= before + 10 * SPEC.sample_time, timeout=30)
        finally:
            proc.send_signal(signal.SIGKILL)
            err = (await proc.communicate())[1].decode()
            store.close()
        assert "Traceback" not in err, err
        # the plant goes on while the service is down: at least 10 samples (0.05 s each at 600x), a gap
        # longer than the 3 sample times the service flags, however fast the restart below is
        await asyncio.sleep(0.5)
        stop = asyncio.Event()
        seen.clear()
        task = asyncio.create_task(serve(config, stop=stop, on_estimate=lambda t, *_: seen.append(t)))
        await until(lambda: len(seen) >= 10)
        stop.set()
        engine = await task
        last = engine.estimator.estimate
        # the server holds the last estimate, with the sample's source timestamp and a Good status
        from asyncua import Client

        async with Client(plant.url) as client:
            dv = await client.get_node("ns=2;s=puio.F").read_data_value()
            flags = await client.get_node("ns=2;s=puio.flags").read_value()
            untouched = await client.get_node("ns=2;s=puio.x5").read_value()  # not in [outputs]
        assert np.isnan(untouched)
        return engine, last, dv, flags

    engine, last, dv, flags = asyncio.run(scenario())
    assert dv.StatusCode.is_good() and dv.Value.Value == last.dhat[0] and flags == last.flags
    stamp = (
        dv.SourceTimestamp.replace(tzinfo=dt.timezone.utc) if dv.SourceTimestamp.tzinfo is None else dv.SourceTimestamp
    )
    assert abs(engine.time_of(stamp) - last.t) < 1e-9

    t, y, batch, stored = offline(obs, engine.store)
    # every stored sample has its estimate, each written to the server
    assert np.array_equal(stored["t"], t) and stored["written"].all()
    # the served estimates (across the reconnection, the kill and the resume) are the offline ones
    assert np.abs(stored["dhat"] - batch.dhat).max() < 1e-9
    assert np.abs(stored["xhat"] - batch.xhat).max() < 1e-9
    assert np.abs(stored["dhat_std"] - batch.info["dhat_std"]).max() < 1e-9
    # the Bad sensor is missing (NaN) at a run of samples, flagged Y_MISSING; the others read
    bad = np.isnan(y[:, 1])
    assert 3 <= bad.sum() and not np.isnan(y[:, [0, 2]]).any()
    assert (stored["flags"][bad] & Flag.Y_MISSING).all() and not (stored["flags"][~bad] & Flag.Y_MISSING).any()
    # the samples the service could not read are not invented: three gaps (server away, service
    # stopped and started as a process, that process killed),
    # and the sample after each is flagged GAP; every other published sample is stored
    starts = _runs(t, SPEC.sample_time)
    assert len(starts) == 3, np.diff(t)[np.diff(t) > 0.6]
    assert all(stored["flags"][i] & Flag.GAP for i in starts)
    # a copy: the plant thread still appends
    published = np.array([engine.time_of(plant.stamp(p)) for p, _ in tuple(plant.published)])
    for a, b in zip(np.r_[0, starts], np.r_[starts, t.size], strict=True):
        inside = published[(published >= t[a] - 1e-9) & (published <= t[b - 1] + 1e-9)]
        assert inside.size == b - a and np.allclose(inside, t[a:b])
    assert plant.skipped > 0  # the plant went on while its server was down


def test_check_validates_against_the_server_and_writes_nothing(tmp_path, observer_file, served):
    good = load_config(write_config(tmp_path, served.server.url, observer_file))
    wrong = dataclasses.replace(good, sensors={**good.sensors, 8: "ns=2;s=TI-999"})

    async def run():
        summary = await check(good)
        with pytest.raises(ConfigError, match="TI-999"):
            await check(wrong)
        return summary

    summary = asyncio.run(run())
    assert "OK" in summary and "3 sensors" in summary
    assert not good.store.exists() and not good.checkpoint.exists()  # nothing written


def test_fault_offset_added_to_the_sensor(served):
    """A fault written to the plant's node TI-103.offset shifts that sensor's readings by it."""
    from asyncua import Client

    plant = served.server

    async def run():
        async with Client(plant.url) as client:
            await client.get_node("ns=2;s=TI-103.offset").write_value(5.0)
            await asyncio.sleep(0.3)
            dv = await client.get_node("ns=2;s=TI-103").read_data_value()
            await client.get_node("ns=2;s=TI-103.offset").write_value(0.0)
        return dv

    dv = asyncio.run(run())
    stamp = dv.SourceTimestamp.replace(tzinfo=None)
    (sample,) = [s for s in list(plant.samples) if plant.stamp(s.t).replace(tzinfo=None) == stamp]
    assert dv.Value.Value == sample.y[0] + 5.0


def test_check_cannot_connect_names_the_url(tmp_path, observer_file):
    config = load_config(write_config(tmp_path, f"opc.tcp://127.0.0.1:{free_port()}/none/", observer_file))
    with pytest.raises(puio.errors.PuioError, match="cannot connect"):
        asyncio.run(check(config))


def test_cli_serve_check_refuses_two_outputs_on_one_node(tmp_path, observer_file, capsys):
    path = write_config(tmp_path, "opc.tcp://127.0.0.1:4840/x/", observer_file)
    path.write_text(path.read_text() + 'x3 = "ns=2;s=puio.F"\n'.replace("x3", "x5"))
    assert main(["serve", "--check", str(path)]) == 2
    err = capsys.readouterr().err
    assert "F and x5 are both mapped to the node 'ns=2;s=puio.F'" in err


def _certificates(folder, name, uri):
    """A self-signed certificate (DER) and key (PEM) made with cryptography, for ``uri``."""
    from asyncua.crypto import cert_gen
    from cryptography.x509.oid import ExtendedKeyUsageOID

    key, cert = folder / f"{name}-key.pem", folder / f"{name}-cert.der"
    use = [ExtendedKeyUsageOID.CLIENT_AUTH, ExtendedKeyUsageOID.SERVER_AUTH]
    asyncio.run(cert_gen.setup_self_signed_certificate(key, cert, uri, "localhost", use, {"commonName": name}))
    return cert, key


def test_basic256sha256_with_user_and_password(tmp_path, observer_file, monkeypatch):
    server_cert, server_key = _certificates(tmp_path, "server", "urn:puio:plant:server")
    client_cert, client_key = _certificates(tmp_path, "client", "urn:puio:serve:client")
    port = free_port()
    plant = PlantServer(
        SPEC,
        port=port,
        speed=SPEED,
        certificate=server_cert,
        private_key=server_key,
        users={"operator": "s3cret"},
        secure_only=True,
    )
    monkeypatch.setenv("TEST_OPC_USER", "operator")
    monkeypatch.setenv("TEST_OPC_PASSWORD", "s3cret")
    server = (
        f'security = "Basic256Sha256"\nmode = "SignAndEncrypt"\ncertificate = "{client_cert}"\n'
        f'private_key = "{client_key}"\nuser_env = "TEST_OPC_USER"\npassword_env = "TEST_OPC_PASSWORD"\n'
    )
    config = load_config(write_config(tmp_path, plant.url, observer_file, server=server))
    monkeypatch.setenv("TEST_OPC_PASSWORD", "wrong")
    wrong_password = load_config(tmp_path / "serve.toml")
    (tmp_path / "plain").mkdir()
    no_security = load_config(write_config(tmp_path / "plain", plant.url, observer_file))
    seen: list[float] = []

    async def run():
        async with plant:
            with pytest.raises(ConfigError, match="refused"):
                await check(wrong_password)
            with pytest.raises(ConfigError, match="refused"):
                await check(no_security)
            stop = asyncio.Event()
            task = asyncio.create_task(serve(config, stop=stop, on_estimate=lambda t, *_: seen.append(t)))
            await until(lambda: len(seen) >= 5)
            stop.set()
            return await task

    engine = asyncio.run(run())
    t, y, batch, stored = offline(puio.load(observer_file), engine.store)
    assert stored["written"].all() and np.abs(stored["dhat"] - batch.dhat).max() < 1e-9
