"""``puio serve`` on ``puio plant``, end to end over OPC UA on 127.0.0.1: latency, equality with the
offline estimate, and a soak.

The plant is ``puio plant`` (a process of its own): the 41-tray ethanol-water column, L and V moving,
F stepping +3 % every 2 h, 4 temperature sensors on trays 21, 22, 23 and 41 with 0.05 degC noise,
0.5-min samples, served by an asyncua server on 127.0.0.1. The service (``puio.online.serve.serve``)
runs in this process, an OPC UA client of that server, with the observer of
``PlantSpec.design_observer`` (what ``puio plant --write-config`` writes).

1. At 60x real time (a sample every 0.5 s), ``--samples`` samples: the latency from the server's
   time stamp of a sample's last reading (the plant's write into its server) to the server's
   acknowledgement of the write of its estimates (F, zF, their standard deviations, the flags and
   the 4 measured trays' compositions and standard deviations: 13 nodes), median and 99th
   percentile, the first sample (the estimator's start) apart; the largest difference between the
   served estimates and ``puio.estimate`` on the samples the service stored; samples lost (missing
   from the plant's 0.5-min grid between the first and last stored).
2. A soak of ``--hours`` of plant time at 600x (a sample every 0.05 s): samples lost, the growth of
   this process's resident memory (RSS) from the end of the first tenth to the end, errors logged by
   the service (puio, asyncua) and by the plant.

Run: ``python benches/python/bench_serve.py`` (about 4 minutes; ``--samples 120 --hours 24``).
"""

from __future__ import annotations

import argparse
import asyncio
import datetime as dt
import logging
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

import puio  # noqa: E402
from puio.online.plant_server import PlantSpec  # noqa: E402
from puio.online.serve import serve  # noqa: E402
from puio.online.serve_config import load_config  # noqa: E402

SPEC = PlantSpec()
OUTPUTS = tuple(f"x{k}{s}" for k in SPEC.sensors for s in ("", "_std"))


class Count(logging.Handler):
    """The warnings and errors logged."""

    def __init__(self) -> None:
        super().__init__(logging.WARNING)
        self.records: list[tuple[int, str]] = []

    def emit(self, record: logging.LogRecord) -> None:
        self.records.append((record.levelno, f"{record.levelname} {record.name}: {record.getMessage()}"))

    def errors(self) -> int:
        return sum(level >= logging.ERROR for level, _ in self.records)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def rss_mb() -> float:
    with open("/proc/self/status") as fh:
        for line in fh:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    return float("nan")


def configure(folder: Path, url: str, observer: Path, speed: float) -> puio.online.serve_config.ServeConfig:
    (folder / "state").mkdir(parents=True, exist_ok=True)
    text = SPEC.config_text(url, observer=str(observer), outputs=OUTPUTS, speed=speed)
    (folder / "serve.toml").write_text(text)
    return load_config(folder / "serve.toml")


def start_plant(speed: float, port: int, log: Path) -> subprocess.Popen:
    """``puio plant`` as a process of its own (its server and simulation off this process's GIL)."""
    cmd = [sys.executable, "-m", "puio.cli", "plant", "--port", str(port), "--speed", str(speed)]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=log.open("w"), text=True)
    assert proc.stdout is not None
    line = proc.stdout.readline()  # "serving the simulated column at ..." once it listens
    if "serving" not in line:
        raise RuntimeError(f"puio plant did not start: {line!r}; see {log}")
    return proc


def run(speed: float, n: int, folder: Path, observer: Path, soak: bool) -> dict:
    port = free_port()
    folder.mkdir(parents=True, exist_ok=True)
    plant = start_plant(speed, port, folder / "plant.log")
    config = configure(folder, f"opc.tcp://127.0.0.1:{port}/puio/plant/", observer, speed)
    lat: list[tuple[float, float]] = []  # (received, acknowledged), wall seconds
    memory: list[tuple[int, float]] = []
    count = [0]

    def on_estimate(t: float, stamp, est, received) -> None:
        count[0] += 1
        if received is not None:
            lat.append((received.replace(tzinfo=dt.timezone.utc).timestamp(), time.time()))
        if soak and count[0] in (max(n // 10, 1), n):
            memory.append((count[0], rss_mb()))

    async def main() -> puio.online.serve_engine.Engine:
        stop = asyncio.Event()
        task = asyncio.create_task(serve(config, stop=stop, on_estimate=on_estimate))
        while count[0] < n:
            await asyncio.sleep(0.05)
            if task.done():
                return task.result()
        stop.set()
        return await task

    t0 = time.time()
    try:
        engine = asyncio.run(main())
    finally:
        plant.send_signal(signal.SIGINT)
        plant.wait(30)
    wall = time.time() - t0
    plant_log = (folder / "plant.log").read_text()
    stored = engine.store.estimates()
    samples = engine.store.samples()
    t = np.array([s.t for s in samples])
    expected = int(round((t[-1] - t[0]) / SPEC.sample_time)) + 1  # the plant publishes every sample of its grid
    u = np.array([s.u for s in samples])
    y = np.array([s.y for s in samples])
    batch = puio.estimate(engine.observer, t, u[:, :2], y, missing="skip")
    diff = max(np.abs(batch.dhat - stored["dhat"]).max(), np.abs(batch.xhat - stored["xhat"]).max())
    engine.close()
    # the first sample starts the estimator (paid once); the samples that came in meanwhile wait for it
    rec, ack = np.array(lat).T
    after = rec > ack[0]
    return dict(
        n=count[0],
        wall=wall,
        lat=(ack - rec)[after] * 1000,
        first=(ack[0] - rec[0]) * 1000,
        backlog=int((~after).sum()) - 1,
        diff=diff,
        lost=expected - t.size,
        expected=expected,
        memory=memory,
        plant_errors=sum("ERROR" in line or "Traceback" in line for line in plant_log.splitlines()),
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=120, help="samples of the 60x run")
    ap.add_argument("--hours", type=float, default=24.0, help="plant hours of the 600x soak")
    args = ap.parse_args()
    log = Count()
    logging.getLogger("puio").addHandler(log)
    logging.getLogger("asyncua").addHandler(log)
    load0 = os.getloadavg()[0]
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        t0 = time.perf_counter()
        SPEC.design_observer().save(folder / "observer.npz")
        design = time.perf_counter() - t0
        a = run(60.0, args.samples, folder / "a", folder / "observer.npz", soak=False)
        warnings_a = len(log.records)
        n_soak = int(round(args.hours * 60 / SPEC.sample_time))
        b = run(600.0, n_soak, folder / "b", folder / "observer.npz", soak=True)
    load1 = os.getloadavg()[0]
    print(
        f"puio serve on puio plant over OPC UA (127.0.0.1): {SPEC.trays}-tray ethanol-water column, "
        f"{len(SPEC.sensors)} temperature sensors {list(SPEC.sensors)}, {SPEC.sample_time}-min samples, "
        f"{len(OUTPUTS) + 5} output nodes; design {design:.1f} s"
    )
    print(f"machine: {os.cpu_count()} cores (shared), load average {load0:.1f} at the start, {load1:.1f} at the end\n")
    (n0, rss0), (n1, rss1) = b["memory"]
    rows = [
        ("60x: samples served", "", f"{a['n']} in {a['wall']:.0f} s", ""),
        (
            "60x: sample to written estimate, median (after the start)",
            "<= 100 ms",
            f"{np.median(a['lat']):.1f} ms",
            np.median(a["lat"]) <= 100,
        ),
        (
            "60x: ... 99th percentile",
            "<= 100 ms",
            f"{np.percentile(a['lat'], 99):.1f} ms",
            np.percentile(a["lat"], 99) <= 100,
        ),
        ("60x: ... max", "(report)", f"{a['lat'].max():.1f} ms", ""),
        (
            "60x: the first sample (the estimator's start), and samples that waited for it",
            "(report)",
            f"{a['first']:.0f} ms, {a['backlog']}",
            "",
        ),
        ("60x: served vs offline estimate, max difference", "<= 1e-9", f"{a['diff']:.1e}", a["diff"] <= 1e-9),
        ("60x: samples lost", "0", f"{a['lost']} of {a['expected']}", a["lost"] == 0),
        (f"600x soak: {args.hours:g} h of plant time", "", f"{b['n']} samples in {b['wall']:.0f} s", ""),
        ("600x soak: samples lost", "0", f"{b['lost']} of {b['expected']}", b["lost"] == 0),
        (
            f"600x soak: RSS growth (sample {n0} to {n1})",
            "< 10 MB",
            f"{rss1 - rss0:+.1f} MB ({rss0:.0f} -> {rss1:.0f})",
            rss1 - rss0 < 10,
        ),
        ("600x soak: served vs offline, max difference", "<= 1e-9", f"{b['diff']:.1e}", b["diff"] <= 1e-9),
        (
            "600x soak: sample to written estimate, median / p99",
            "(report)",
            f"{np.median(b['lat']):.1f} / {np.percentile(b['lat'], 99):.1f} ms",
            "",
        ),
        ("errors logged by the service (both runs)", "0", f"{log.errors()}", log.errors() == 0),
        (
            "errors logged by the plant (both runs)",
            "0",
            f"{a['plant_errors'] + b['plant_errors']}",
            a["plant_errors"] + b["plant_errors"] == 0,
        ),
        ("warnings logged (60x run, soak)", "(report)", f"{warnings_a}, {len(log.records) - warnings_a}", ""),
    ]
    print("| quantity | target | measured | |\n|---|---:|---:|---|")
    for name, target, value, ok in rows:
        mark = "" if ok == "" else ("PASS" if ok else "MISS")
        print(f"| {name} | {target} | {value} | {mark} |")
    for text in sorted({text for _, text in log.records}):
        print("logged:", text)


if __name__ == "__main__":
    main()
