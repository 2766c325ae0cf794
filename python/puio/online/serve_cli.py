"""The commands ``puio serve`` and ``puio plant`` (:func:`run_serve`, :func:`run_plant`): logging to
stderr, Ctrl-C and SIGTERM stop them cleanly (the service after a checkpoint)."""

from __future__ import annotations

import asyncio
import contextlib
import logging
import signal
import sys
from pathlib import Path

from .. import io
from .._util.files import atomic_write_text, output_folder
from ..errors import ArgumentError
from . import serve as _serve
from .plant_server import PlantServer, PlantSpec
from .serve_config import load_config

__all__ = ["run_serve", "run_plant", "write_plant_config"]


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


def write_plant_config(
    spec: PlantSpec, folder: str | Path, url: str, *, speed: float = 60.0, diagnosis: bool = False
) -> list[Path]:
    """``puio plant --write-config DIR``: the observer of ``spec``'s plant (``observer.npz``), a
    ``state`` folder and ``serve.toml`` for ``puio serve`` at ``url``; with ``diagnosis``
    (``--diagnosis``), the observer bank (``bank.npz``, its main observer the observer) and the
    configuration's ``[diagnosis]``. Returns the files written."""
    out = output_folder("--write-config", folder)
    written = [out / "observer.npz"]
    if diagnosis:
        bank = spec.design_bank()
        bank.main.save(out / "observer.npz")
        io.save(bank, out / "bank.npz")
        written.append(out / "bank.npz")
    else:
        spec.design_observer().save(out / "observer.npz")
    (out / "state").mkdir(exist_ok=True)
    text = spec.config_text(url, speed=speed, bank="bank.npz" if diagnosis else None)
    atomic_write_text(out / "serve.toml", text, name="--write-config")
    return [*written, out / "serve.toml"]


def run_plant(
    *,
    host: str = "127.0.0.1",
    port: int = 4840,
    speed: float = 60.0,
    seed: int = 0,
    duration: float | None = None,
    write_config: str | Path | None = None,
    diagnosis: bool = False,
) -> None:
    """``puio plant``: serves the simulated column until Ctrl-C (or ``duration`` seconds)."""
    _logging(False)
    if not 0 < port < 65536:
        raise ArgumentError(f"`--port` must be a TCP port (1 to 65535), got {port}")
    if diagnosis and write_config is None:
        raise ArgumentError("`--diagnosis` designs the bank written with the configuration: give `--write-config DIR`")
    spec = PlantSpec(seed=seed)
    plant = PlantServer(spec, port=port, speed=speed, host=host)
    if write_config is not None:
        written = write_plant_config(spec, write_config, plant.url, speed=speed, diagnosis=diagnosis)
        print("wrote " + ", ".join(str(p) for p in written), flush=True)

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
