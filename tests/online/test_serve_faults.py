"""``puio serve`` against a real asyncua server on 127.0.0.1 whose tags the test writes itself (value,
status and source timestamp): a sample stamped in the future is refused without poisoning the
samples after it, a sensor out of its plausible range is missing, tags stamped a few ms apart are
one sample, an input not rewritten is held, a late reading is logged, an output node deleted while
running leaves the service estimating, a burst of samples gives as many complete estimates, and
``--check`` refuses a Boolean node as a sensor."""

from __future__ import annotations

import asyncio
import datetime as dt
import json
import logging
import sqlite3

import numpy as np
import pytest
from serve_setup import SPEC, free_port, until, write_config

import puio
from puio.online import Flag
from puio.online.plant_server import Plant, PlantServer
from puio.online.serve import check, serve
from puio.online.serve_config import ConfigError, load_config
from puio.online.serve_store import Store, StoreError

ua = pytest.importorskip("asyncua").ua

TAGS = SPEC.tags()
INPUTS = TAGS["inputs"][:2]
SENSORS = TAGS["sensors"]


class Tags:
    """An asyncua server with the plant's nodes, written by the test (no plant loop)."""

    def __init__(self) -> None:
        self.ps = PlantServer(SPEC, port=free_port(), speed=1.0)
        self.samples = Plant(SPEC).advance(3000)
        self.k = 0
        self.t0 = dt.datetime.now(dt.timezone.utc).replace(microsecond=0) - dt.timedelta(hours=20)

    async def __aenter__(self) -> Tags:
        self.server = await self.ps._build()
        await self.server.start()
        return self

    async def __aexit__(self, *exc) -> None:
        await self.server.stop()

    async def write(self, tag, value, stamp, status=ua.StatusCodes.Good):
        dv = ua.DataValue(ua.Variant(float(value), ua.VariantType.Double), StatusCode=ua.StatusCode(status))
        dv.SourceTimestamp = stamp
        await self.server.write_attribute_value(self.ps._nodes[tag].nodeid, dv)

    def values(self):
        s = self.samples[self.k]
        self.k += 1
        return dict(zip(INPUTS, s.u[:2], strict=True)) | dict(zip(SENSORS, s.y, strict=True))

    async def publish(self, minute, override=None, skip=(), jitter_ms=0.0):
        stamp = self.t0 + dt.timedelta(minutes=minute)
        for i, (tag, v) in enumerate(self.values().items()):
            if tag not in skip:
                v = (override or {}).get(tag, v)
                await self.write(tag, v, stamp + dt.timedelta(milliseconds=jitter_ms * i))
        return stamp


def _config(tmp_path, url, observer_file):
    extra = "group_wait = 1.0\n"
    return load_config(write_config(tmp_path, url, observer_file, outputs=("x3",), speed=1.0, extra=extra))


def test_faults_of_tags_and_outputs_leave_the_service_estimating(tmp_path, observer_file, caplog):
    caplog.set_level(logging.INFO, logger="puio.serve")
    seen: list[tuple[float, dt.datetime, int]] = []

    async def scenario():
        async with Tags() as tags:
            config = _config(tmp_path, tags.ps.url, observer_file)
            stop = asyncio.Event()
            task = asyncio.create_task(
                serve(config, stop=stop, on_estimate=lambda t, s, e, r: seen.append((t, s, e.flags)))
            )
            m = 0.0

            async def step(n_more, **kw):
                nonlocal m
                m += 0.5
                n = len(seen)
                stamp = await tags.publish(m, **kw)
                await until(lambda: len(seen) >= n + n_more)
                return stamp

            await asyncio.sleep(1.5)  # connected and subscribed
            for _ in range(3):
                await step(1)
            # a complete sample a day ahead: refused, and the samples after it are taken
            await tags.publish(m + 1440.0)
            await step(1)
            await step(1)
            assert "ahead of this computer's clock" in caplog.text
            # a sensor reading -999 with a Good status: missing, not a refused sample
            bad = await step(1, override={SENSORS[0]: -999.0})
            assert seen[-1][1] == bad and seen[-1][2] & Flag.Y_MISSING
            await step(1)
            # tags stamped 3 ms apart: one sample
            n = len(seen)
            await step(1, jitter_ms=3.0)
            await asyncio.sleep(0.5)
            assert len(seen) == n + 1
            # L not rewritten (report by exception): held, not flagged
            for _ in range(2):
                await step(1, skip=(INPUTS[0],))
                assert not seen[-1][2] & Flag.U_HELD
            # a reading older than the last sample: dropped, and said so
            await tags.write(SENSORS[1], 85.0, tags.t0 + dt.timedelta(minutes=1.0))
            await step(1)
            assert "reading(s) dropped" in caplog.text and "clock stepped back" in caplog.text
            # an output node deleted while running: logged, estimating and storing go on
            await tags.server.delete_nodes([tags.ps._nodes["ns=2;s=puio.x3"]])
            for _ in range(3):
                await step(1)
            stop.set()
            return await asyncio.wait_for(task, 15)

    engine = asyncio.run(scenario())
    assert "writing the node 'ns=2;s=puio.x3' failed" in caplog.text
    assert "checkpoint written, stopped" in caplog.text
    samples = engine.store.samples()
    held = [s for s in samples if s.stamp in {x[1] for x in seen[-6:-4]}]
    assert len(held) == 2 and all(s.u[0] == samples[samples.index(held[0]) - 1].u[0] for s in held)
    bad = [s for s in samples if not np.isfinite(s.y[0])]
    assert len(bad) == 1 and np.isfinite(bad[0].y[1:]).all()
    assert len(samples) == len(seen) == 14
    engine.close()


def test_burst_gives_every_sample_complete(tmp_path, observer_file):
    """600 samples written at once, far more than a notification batch held before."""
    seen: list[int] = []
    n_burst = 600

    async def scenario():
        async with Tags() as tags:
            config = _config(tmp_path, tags.ps.url, observer_file)
            stop = asyncio.Event()
            task = asyncio.create_task(serve(config, stop=stop, on_estimate=lambda t, s, e, r: seen.append(e.flags)))
            await asyncio.sleep(1.5)
            await tags.publish(0.5)
            await until(lambda: len(seen) == 1)
            for k in range(n_burst):
                await tags.publish(1.0 + 0.5 * k)
            await until(lambda: len(seen) == 1 + n_burst, timeout=60)
            stop.set()
            return await asyncio.wait_for(task, 15)

    engine = asyncio.run(scenario())
    samples = engine.store.samples()
    assert len(samples) == 1 + n_burst and all(np.isfinite(s.y).all() and np.isfinite(s.u).all() for s in samples)
    assert not any(f & (Flag.Y_MISSING | Flag.U_HELD) for f in seen)
    engine.close()


def test_locked_store_loses_nothing_and_a_failing_one_stops_keeping_the_samples(tmp_path, observer_file):
    """A backup holding the store for 1.5 s: every sample stored after it; held past ``store_retry``:
    the service stops with StoreError, the samples not stored kept in a file, no checkpoint ahead."""
    seen: list[float] = []

    async def scenario():
        async with Tags() as tags:
            path = write_config(
                tmp_path,
                tags.ps.url,
                observer_file,
                outputs=("x3",),
                speed=1.0,
                extra="store_retry = 3.0\ncheckpoint_every = 1\n",
            )
            config = load_config(path)
            stop = asyncio.Event()
            task = asyncio.create_task(serve(config, stop=stop, on_estimate=lambda t, *_: seen.append(t)))
            await asyncio.sleep(1.5)
            for k in range(2):
                await tags.publish(0.5 * (k + 1))
            await until(lambda: len(seen) == 2)
            backup = sqlite3.connect(str(config.store), isolation_level=None, check_same_thread=False)
            backup.execute("BEGIN EXCLUSIVE")
            for k in range(2, 5):
                await tags.publish(0.5 * (k + 1))
            await asyncio.sleep(1.5)
            backup.execute("COMMIT")
            await until(lambda: len(seen) == 5)
            backup.execute("BEGIN EXCLUSIVE")  # now held for good
            await tags.publish(3.0)
            with pytest.raises(StoreError, match=r"serve.toml: \[estimator\] store: .* failed for"):
                await asyncio.wait_for(task, 15)
            backup.execute("COMMIT")
            backup.close()
            return config

    config = asyncio.run(scenario())
    store = Store(config.store)
    assert [s.t for s in store.samples()] == seen == [0.0, 0.5, 1.0, 1.5, 2.0]
    kept = [
        json.loads(line) for line in config.store.with_name("estimates.sqlite.unstored.jsonl").read_text().splitlines()
    ]
    assert len(kept) >= 1 and all(v is not None for v in kept[0]["values"].values())
    assert puio.load(config.checkpoint).t == 2.0  # not the sample the store did not take
    store.close()


def test_check_refuses_a_boolean_sensor(tmp_path, observer_file):
    async def scenario():
        async with Tags() as tags:
            path = write_config(tmp_path, tags.ps.url, observer_file, speed=1.0)
            path.write_text(path.read_text().replace('3 = "ns=2;s=TI-103"', '3 = "ns=2;s=TI-103.bad"'))
            with pytest.raises(ConfigError, match=r"'ns=2;s=TI-103.bad' holds Boolean, not a number"):
                await check(load_config(path))

    asyncio.run(scenario())


@pytest.mark.filterwarnings("ignore:coroutine 'MonitoredItemService.datachange_callback' was never awaited")
def test_an_input_node_deleted_while_running_leaves_the_service_estimating(tmp_path, observer_file, caplog):
    """As for an output node: logged, its readings missing (L held at its last value), estimating goes
    on, across a reconnection (the node still missing) too. (asyncua's server, deleting a monitored node,
    leaves a coroutine of its own not awaited: that warning is the test server's.)"""
    caplog.set_level(logging.INFO, logger="puio.serve")
    seen: list[tuple[float, dt.datetime, int]] = []

    async def scenario():
        async with Tags() as tags:
            config = _config(tmp_path, tags.ps.url, observer_file)
            stop = asyncio.Event()
            task = asyncio.create_task(
                serve(config, stop=stop, on_estimate=lambda t, s, e, r: seen.append((t, s, e.flags)))
            )
            await asyncio.sleep(1.5)  # connected and subscribed
            for k in range(9):
                if k == 3:
                    await tags.server.delete_nodes([tags.ps._nodes[INPUTS[0]]])
                if k == 6:  # the server restarts without the node: the service reconnects
                    await tags.server.stop()
                    await tags.server.start()
                    await until(lambda: "connected to" in caplog.text.split("connection to")[-1], timeout=15.0)
                n = len(seen)
                await tags.publish(0.5 * (k + 1), skip=(INPUTS[0],) if k >= 3 else ())
                await until(lambda n=n: len(seen) >= n + 1 or task.done(), timeout=15.0)
                assert not task.done(), task.exception()
            stop.set()
            return await asyncio.wait_for(task, 15)

    engine = asyncio.run(scenario())
    samples = engine.store.samples()
    assert len(samples) == len(seen) == 9
    plant = Plant(SPEC).advance(9)
    assert [s.u[1] for s in samples] == [x.u[1] for x in plant]  # V read throughout
    assert all(s.u[0] == plant[2].u[0] for s in samples[3:])  # L held at its last reading
    assert f"the input or sensor node {INPUTS[0]!r} cannot be read" in caplog.text
    engine.close()
