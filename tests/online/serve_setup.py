"""Helpers of the ``puio serve`` tests: a small simulated column served on 127.0.0.1 at a free port,
configurations for it, waiting for a condition, and the offline estimate of what a service stored
(its observer file: the ``observer_file`` fixture of ``conftest.py``)."""

from __future__ import annotations

import asyncio
import socket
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


async def until(cond, timeout: float = 10.0) -> None:
    """Waits until ``cond()`` holds, failing the test after ``timeout`` seconds."""
    loop = asyncio.get_running_loop()
    end = loop.time() + timeout
    while not cond():
        if loop.time() > end:
            raise AssertionError("timed out waiting")
        await asyncio.sleep(0.02)


def write_config(
    folder: Path,
    url: str,
    observer: Path,
    *,
    server: str = "",
    outputs: tuple = ("x3", "x3_std"),
    extra: str = "",
    speed: float = 600.0,
) -> Path:
    """A configuration for SPEC's plant at ``url`` in ``folder`` (``server``: more [server] lines;
    ``speed``: the plant's clock speed, the tests' 600x by default)."""
    (folder / "state").mkdir(exist_ok=True)
    text = SPEC.config_text(url, observer=str(observer), outputs=outputs, speed=speed)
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
