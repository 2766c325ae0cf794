"""Helpers of the ``puio serve`` tests: a small simulated column served on 127.0.0.1 at a free port,
its observer, configurations for it, and the offline estimate of what a service stored."""

from __future__ import annotations

import asyncio
import socket
import threading
from pathlib import Path

import numpy as np

import puio
from puio.online.plant_server import PlantSpec

#: An 11-tray column with 3 temperature sensors: the point of these tests is the plumbing.
SPEC = PlantSpec(trays=11, feed_tray=6, sensors=(3, 8, 10), sample_time=0.5)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def write_config(
    folder: Path, url: str, observer: Path, *, server: str = "", outputs: tuple = ("x3", "x3_std"), extra: str = ""
) -> Path:
    """A configuration for SPEC's plant at ``url`` in ``folder`` (``server``: more [server] lines)."""
    (folder / "state").mkdir(exist_ok=True)
    text = SPEC.config_text(url, observer=str(observer), outputs=outputs)
    text = text.replace("[server]\n", "[server]\n" + server, 1).replace("[estimator]\n", "[estimator]\n" + extra, 1)
    path = folder / "serve.toml"
    path.write_text(text)
    return path


def offline(observer, store):
    """``puio.estimate`` on the samples a service stored, and the stored estimates."""
    samples = store.samples()
    t = np.array([s.t for s in samples])
    u = np.array([s.u for s in samples])
    y = np.array([s.y for s in samples])
    batch = puio.estimate(observer, t, u[:, :2], y, missing="skip")
    return t, y, batch, store.estimates()


class PlantThread:
    """A :class:`PlantServer` running in its own thread and event loop, so that one server (whose
    start-up takes seconds) serves several tests, each with its own loop for the service."""

    def __init__(self, server) -> None:
        self.server = server
        self.loop = asyncio.new_event_loop()
        self.thread = threading.Thread(target=self.loop.run_forever, daemon=True)
        self.thread.start()

    def call(self, coro, timeout=60.0):
        return asyncio.run_coroutine_threadsafe(coro, self.loop).result(timeout)

    async def acall(self, coro):
        """``call`` from inside another event loop, without blocking it."""
        return await asyncio.wrap_future(asyncio.run_coroutine_threadsafe(coro, self.loop))

    def close(self) -> None:
        self.call(self.server.stop())

        async def drain():
            tasks = [t for t in asyncio.all_tasks() if t is not asyncio.current_task()]
            for t in tasks:
                t.cancel()
            await asyncio.gather(*tasks, return_exceptions=True)

        self.call(drain())
        self.loop.call_soon_threadsafe(self.loop.stop)
        self.thread.join(10)
        self.loop.close()
