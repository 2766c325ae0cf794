"""The commands ``puio serve`` and ``puio plant`` (:func:`run_serve`, :func:`run_plant`): logging to
stderr, Ctrl-C and SIGTERM stop them cleanly (the service after a checkpoint)."""

from __future__ import annotations

import asyncio
import contextlib
import logging
import signal
import sys
from pathlib import Path

from .._util.files import atomic_write_text, output_folder
from ..errors import ArgumentError
from . import serve as _serve
from .plant_server import PlantServer, PlantSpec
from .serve_config import load_config

__all__ = ["run_serve", "run_plant"]


def _logging(quiet: bool) -> None:
    logging.basicConfig(
        level=logging.WARNING if quiet else logging.INFO,
        format="%(asctime)s %(name)s %(levelname)s %(message)s",
        stream=sys.stderr,
    )
    logging.getLogger("asyncua").setLevel(logging.ERROR)


def _stop_on_signals(stop: asyncio.Event) -> None:
    loop = asyncio.get_running_loop()
    for sig in (signal.SIGINT, signal.SIGTERM):
        with contextlib.suppress(NotImplementedError, RuntimeError):
            loop.add_signal_handler(sig, stop.set)


def run_serve(path: str, *, check: bool = False, quiet: bool = False) -> None:
    """``puio serve CONFIG`` (``--check``: validate and return)."""
    _logging(quiet)
    config = load_config(path)

    async def main() -> None:
        if check:
            print(await _serve.check(config))
            return
        stop = asyncio.Event()
        _stop_on_signals(stop)
        await _serve.serve(config, stop=stop)

    asyncio.run(main())  # (a Ctrl-C before the handlers are installed: puio.cli.main, exit 130)


def run_plant(
    *,
    host: str = "127.0.0.1",
    port: int = 4840,
    speed: float = 60.0,
    seed: int = 0,
    duration: float | None = None,
    write_config: str | Path | None = None,
) -> None:
    """``puio plant``: serves the simulated column until Ctrl-C (or ``duration`` seconds)."""
    _logging(False)
    if not 0 < port < 65536:
        raise ArgumentError(f"`--port` must be a TCP port (1 to 65535), got {port}")
    spec = PlantSpec(seed=seed)
    plant = PlantServer(spec, port=port, speed=speed, host=host)
    if write_config is not None:
        folder = output_folder("--write-config", write_config)
        obs = spec.design_observer()
        obs.save(folder / "observer.npz")
        (folder / "state").mkdir(exist_ok=True)
        atomic_write_text(folder / "serve.toml", spec.config_text(plant.url, speed=speed), name="--write-config")
        print(f"wrote {folder / 'observer.npz'} and {folder / 'serve.toml'}", flush=True)

    async def main() -> None:
        stop = asyncio.Event()
        _stop_on_signals(stop)
        try:
            await plant.start()
        except OSError as exc:
            raise ArgumentError(f"`--port`: cannot listen on {host}:{port} ({exc.strerror or exc})") from None
        print(f"serving the simulated column at {plant.url} ({speed:g}x real time)", flush=True)
        try:
            with contextlib.suppress(asyncio.TimeoutError):
                await asyncio.wait_for(stop.wait(), timeout=duration)
        finally:
            await plant.stop()

    asyncio.run(main())
