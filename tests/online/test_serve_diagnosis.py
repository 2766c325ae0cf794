"""``puio serve`` with diagnosis, against a real asyncua server on 127.0.0.1 (``puio plant``'s, at
600x real time): a +0.5 degC offset written to a sensor's ``.offset`` node mid-run raises the alarm
for that sensor's node, and the served F-hat and zF-hat come from the bank member without it, as the
offline ``OnlineEstimator(diagnosis=...)`` on the stored samples gives them; ``--check`` validates
the diagnosis' nodes; the checkpoint holds the bank."""

from __future__ import annotations

import asyncio
import dataclasses

import numpy as np
import pytest
from diagnosis_setup import SETTINGS, SPEC
from serve_setup import free_port, until

import puio
from puio.online.diagnosis_online import Monitor
from puio.online.plant_server import PlantServer, PlantThread
from puio.online.serve import check, serve
from puio.online.serve_config import ConfigError, load_config
from puio.online.serve_engine import ALARM_KINDS

pytest.importorskip("asyncua")

SPEED = 600.0  # a 0.5-min sample every 0.05 s
OUTPUTS = (*(f"status{k}" for k in SPEC.sensors), "alarm_kind", "alarm_start", "alarm_size", "used")


def _config(folder, url, plant_bank):
    plant_bank.main.save(folder / "observer.npz")
    puio.save(plant_bank, folder / "bank.npz")
    (folder / "state").mkdir()
    text = SPEC.config_text(url, outputs=OUTPUTS, speed=SPEED).replace("[inputs]\n", '[inputs]\nF = "ns=2;s=FI-F"\n')
    text += '\n[diagnosis]\nbank = "bank.npz"\n' + "".join(f"{k} = {v}\n" for k, v in SETTINGS.items())
    (folder / "serve.toml").write_text(text)
    return load_config(folder / "serve.toml")


def test_a_sensor_offset_raises_its_alarm_and_the_served_estimate_leaves_it_out(tmp_path, plant_bank):
    from asyncua import Client

    served = PlantThread(PlantServer(SPEC, port=free_port(), speed=SPEED))
    config = _config(tmp_path, served.server.url, plant_bank)
    seen: list[float] = []

    async def scenario():
        assert "OK" in await check(config)
        wrong = dataclasses.replace(config, outputs={**config.outputs, "status9": "ns=2;s=puio.nothing"})
        with pytest.raises(ConfigError, match="puio.nothing"):
            await check(wrong)
        stop = asyncio.Event()
        task = asyncio.create_task(serve(config, stop=stop, on_estimate=lambda t, *_: seen.append(t)))
        await until(lambda: seen and seen[-1] >= 45.0, timeout=30.0)
        async with Client(served.server.url) as client:
            await client.get_node("ns=2;s=TI-109.offset").write_value(0.5)  # sensor 1, tray 9
            await until(lambda: seen[-1] >= 100.0, timeout=30.0)
            stop.set()
            engine = await task
            values = {n: await client.get_node(f"ns=2;s=puio.{n}").read_value() for n in ("zF", *OUTPUTS)}
        return engine, values

    try:
        engine, values = asyncio.run(scenario())
    finally:
        served.close()
    samples = engine.store.samples()
    t = np.array([s.t for s in samples])
    u = np.array([s.u for s in samples])
    y = np.array([s.y for s in samples])
    stored = engine.store.estimates()
    engine.close()
    # the offline estimator with the same bank on the stored samples, one at a time
    est = puio.OnlineEstimator(
        plant_bank.main, t[0], u[0, :2], y[0], d0=u[0, 2:], max_gap=3 * SPEC.sample_time,
        diagnosis=Monitor(plant_bank, **SETTINGS),
    )  # fmt: skip
    ref = [est.estimate] + [est.update(t[k], u[k, :2], y[k], d=u[k, 2:]) for k in range(1, t.size)]
    (a,) = est.alarms
    assert a.kind == "sensor" and a.sensor == 1 and abs(a.size - 0.5) < 0.1, est.alarms
    served_alarms = engine.estimator.alarms
    assert [(x.kind, x.sensor, x.start, x.detected, x.isolated) for x in served_alarms] == [
        (a.kind, a.sensor, a.start, a.detected, a.isolated)
    ]
    # the served estimates are the offline ones: from the member without tray 9 after the isolation
    dhat = np.array([r.dhat for r in ref])
    assert np.abs(stored["dhat"] - dhat).max() < 1e-9
    after = t > a.isolated
    assert after.sum() > 10 and all(ref[k].used == (0, 2, 3) for k in np.flatnonzero(after))
    assert values["zF"] == stored["dhat"][-1, 1]
    # the alarm's nodes: tray 9 isolated, the others ok, the kind, start and size, the sensors used
    assert [values[f"status{k}"] for k in SPEC.sensors] == [0, 2, 0, 0]
    assert values["alarm_kind"] == ALARM_KINDS["sensor"] and values["alarm_start"] == a.start
    assert values["alarm_size"] == engine.estimator.alarms[0].size and values["used"] == 0b1101
    # the checkpoint holds the bank and its alarms
    back = puio.load(config.checkpoint)
    assert [(x.kind, x.sensor, x.isolated) for x in back.alarms] == [(a.kind, a.sensor, a.isolated)]


def test_puio_plant_writes_a_configuration_that_serves_the_diagnosis(tmp_path):
    # `puio plant --write-config DIR --diagnosis`: the bank, its main observer and serve.toml, which
    # `puio serve --check` accepts against the plant and which serves every sensor's status
    from asyncua import Client

    from puio.online.serve_cli import write_plant_config

    served = PlantThread(PlantServer(SPEC, port=free_port(), speed=SPEED))
    seen: list[float] = []
    try:
        written = write_plant_config(SPEC, tmp_path / "cfg", served.server.url, speed=SPEED, diagnosis=True)
        assert [p.name for p in written] == ["observer.npz", "bank.npz", "serve.toml"]
        config = load_config(written[-1])
        assert config.diagnosis is not None and config.diagnosis["bank"] == written[1]
        assert config.inputs["F"] == "ns=2;s=FI-F" and "status9" in config.outputs
        bank, main = puio.load(written[1]), puio.load(written[0])
        assert np.array_equal(bank.main.K, main.K) and main.unknown_inputs == ("zF",)
        assert sum(m is not None for m in bank.members) == len(SPEC.sensors)

        async def scenario():
            assert "OK" in await check(config)
            stop = asyncio.Event()
            task = asyncio.create_task(serve(config, stop=stop, on_estimate=lambda t, *_: seen.append(t)))
            await until(lambda: seen and seen[-1] >= 40.0, timeout=30.0)
            stop.set()
            engine = await task
            async with Client(served.server.url) as client:
                status = [await client.get_node(f"ns=2;s=puio.status{k}").read_value() for k in SPEC.sensors]
                used = await client.get_node("ns=2;s=puio.used").read_value()
            return engine, status, used

        engine, status, used = asyncio.run(scenario())
        engine.close()
    finally:
        served.close()
    assert status == [0, 0, 0, 0] and used == 0b1111 and not engine.estimator.alarms


def test_the_sensors_status_tells_a_further_fault(plant_bank):
    """``status<tray>``: 2 for the isolated sensor, 0 for the others, and 1 for the others once the
    member without the isolated sensor alarms in its turn (a further fault, not isolable)."""
    from types import SimpleNamespace

    from puio.online.diagnosis_logic import Alarm
    from puio.online.serve_engine import diagnosis_value

    obs = plant_bank.main
    alarm = Alarm("sensor", start=50.0, detected=54.5, isolated=59.5, sensor=1, mode="offset", size=0.5)
    est = SimpleNamespace(alarms=[alarm], used=(0, 2, 3))

    def status():
        return [diagnosis_value(f"status{k}", obs, est) for k in SPEC.sensors]  # type: ignore[arg-type]

    assert status() == [0.0, 2.0, 0.0, 0.0]
    alarm.further = 80.0
    assert status() == [1.0, 2.0, 1.0, 1.0]
    assert diagnosis_value("alarm_kind", obs, est) == ALARM_KINDS["sensor"]  # type: ignore[arg-type]
