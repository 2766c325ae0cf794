"""``puio plant``: an OPC UA server serving a simulated column in accelerated real time
(:class:`PlantServer`), to try ``puio serve`` on one machine and to test it.

The column (:class:`PlantSpec`, by default the 41-tray ethanol-water column at ``(L, V) = (2.7,
3.2)`` with temperature sensors on trays 21, 22, 23 and 41) is simulated by :func:`puio.simulate`
in chunks of samples (the compiled core; never Python per RK4 step). Its inputs move (L and V by
slow sines, F by +-3 % steps every 2 hours), its sensors read the bubble-point temperature of their
tray plus Gaussian noise. Every ``sample_time`` of plant time (``sample_time * 60 / speed`` seconds
of wall time) the server writes each tag with the sample's source timestamp (the plant's clock:
the start's wall time plus the plant minutes). Faults are injected as a sensor offset or a Bad
status, by :meth:`PlantServer.set_fault` or by writing the nodes ``<tag>.offset`` and ``<tag>.bad``.

Nodes (namespace ``urn:puio:plant``, index 2): ``FC-L``, ``FC-V``, ``FI-F`` (the true feed flow, for
observers given it), ``TI-1xx`` (the sensor on tray xx), and the writable outputs of ``puio serve``
under ``puio.``: ``puio.F``, ``puio.zF``, ``puio.F_std``, ``puio.zF_std``, ``puio.flags`` and
``puio.x<k>``, ``puio.x<k>_std`` for every tray, and the diagnosis' ``puio.status<k>`` for every
sensor, ``puio.alarm_kind``, ``puio.alarm_start``, ``puio.alarm_size`` and ``puio.used``. The server
listens on 127.0.0.1 unless told otherwise.
"""

from __future__ import annotations

import asyncio
import collections
import contextlib
import datetime as _dt
import logging
import math
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..column.model import Column
from ..column.vle import ethanol_water
from ..errors import ArgumentError
from ..observers.design import design_observer
from ..observers.region import Region
from ..simulation.loop import simulate
from .diagnosis import ObserverBank
from .serve import asyncua_module, ua_types

__all__ = ["PlantSpec", "Plant", "PlantServer", "PlantThread", "Sample", "NAMESPACE"]

log = logging.getLogger("puio.plant")

NAMESPACE = "urn:puio:plant"


@dataclass(frozen=True)
class PlantSpec:
    """The simulated column and how it is served.

    Attributes
    ----------
    trays, feed_tray : int
        The column (``Column(trays, feed_tray, holdup, ethanol_water())``).
    holdup : float
        Tray holdup (kmol).
    sensors : tuple of int
        Trays with a temperature sensor (from 1).
    u0, d0 : tuple of float
        ``(L, V)`` and ``(F, zF)`` around which the inputs move.
    amplitude : tuple of float
        Amplitudes of the sines of L and V (periods 90 and 130 min) and of the steps of F (every
        120 min, starting up), kmol/min.
    noise : float
        Standard deviation of the sensors' noise (degC).
    sample_time, dt : float
        Minutes between samples, and the RK4 step of the plant.
    seed : int
        Seed of the noise.
    """

    trays: int = 41
    feed_tray: int = 21
    holdup: float = 0.5
    sensors: tuple[int, ...] = (21, 22, 23, 41)
    u0: tuple[float, float] = (2.7, 3.2)
    d0: tuple[float, float] = (1.0, 0.5)
    amplitude: tuple[float, float, float] = (0.02, 0.02, 0.03)
    noise: float = 0.05
    sample_time: float = 0.5
    dt: float = 0.05
    seed: int = 0

    def column(self) -> Column:
        return Column(self.trays, self.feed_tray, self.holdup, ethanol_water())

    def inputs(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``u`` and ``d`` at the plant times ``t`` (minutes)."""
        a = self.amplitude
        u = np.column_stack(
            [self.u0[0] + a[0] * np.sin(2 * np.pi * t / 90.0), self.u0[1] + a[1] * np.sin(2 * np.pi * t / 130.0)]
        )
        step = np.where(np.floor(t / 120.0) % 2 == 1, a[2], 0.0)
        d = np.column_stack([self.d0[0] + step, np.full(t.size, self.d0[1])])
        return u, d

    def region(self) -> Region:
        """The region the observers of this plant are designed for: 0.05 kmol/min around ``u0``, F in
        (0.9, 1.15) times ``d0``, zF within 0.05 of ``d0``'s."""
        u0, d0 = self.u0, self.d0
        return Region(
            u=[(u0[0] - 0.05, u0[0] + 0.05), (u0[1] - 0.05, u0[1] + 0.05)],
            d=[(0.9 * d0[0], 1.15 * d0[0]), (d0[1] - 0.05, d0[1] + 0.05)],
        )

    def design_observer(self) -> Any:
        """The nonlinear observer of this plant's sensors, designed for its noise and sampling (a few
        seconds on 41 trays) on :meth:`region`, F and zF unknown, the process intensities those of
        ``benches/python/bench_online.py``."""
        return design_observer(self.column(), **self._design_options())

    def _design_options(self) -> dict[str, Any]:
        """The design arguments of this plant's observers (its sensors, noise, sampling, region)."""
        return dict(
            region=self.region(),
            measured=list(self.sensors),
            output="temperature",
            noise=self.noise,
            sample_time=self.sample_time,
            process=(1e-8, 1e-5, 1e-7),
            n_samples=0,
        )

    def design_bank(self) -> Any:
        """The observer bank of this plant's sensors for the diagnosis of ``puio serve``
        (:class:`~puio.ObserverBank`: the main observer and one without each sensor) on
        :meth:`region`: F given (the plant's ``FI-F`` node), zF unknown, the noise, sampling and
        intensities of :meth:`design_observer`."""
        return ObserverBank.design(self.column(), unknown_inputs=("zF",), **self._design_options())

    def config_text(
        self,
        url: str,
        observer: str = "observer.npz",
        outputs: tuple[str, ...] = (),
        speed: float = 1.0,
        bank: str | None = None,
    ) -> str:
        """A ``puio serve`` configuration (TOML) for this plant at ``url``: the inputs, the sensors,
        and as outputs F, zF, their standard deviations, the flags and ``outputs`` (more names);
        ``speed``: the server's plant minutes per wall minute (``clock_speed``). With ``bank`` (the
        file of :meth:`design_bank`'s bank, whose main observer is ``observer``): the feed flow as
        an input, the diagnosis' outputs (each sensor's status, the alarm's kind, start and size, the
        sensors in use) and its ``[diagnosis]`` section."""
        lines = [
            "[server]",
            f'url = "{url}"',
            "",
            "[estimator]",
            f'observer = "{observer}"',
            'checkpoint = "state/estimator.npz"',
            'store = "state/estimates.sqlite"',
            f"sample_time = {self.sample_time}",
            f"clock_speed = {float(speed)}",
            "",
            "[inputs]",
            'L = "ns=2;s=FC-L"',
            'V = "ns=2;s=FC-V"',
            *(['F = "ns=2;s=FI-F"'] if bank is not None else []),
            "",
            "[sensors]",
        ]
        lines += [f'{k} = "ns=2;s=TI-{100 + k}"' for k in self.sensors]
        lines += ["", "[outputs]"]
        names = ("F", "zF", "F_std", "zF_std", "flags", *outputs)
        if bank is not None:
            more = (*(f"status{k}" for k in self.sensors), "alarm_kind", "alarm_start", "alarm_size", "used")
            names += tuple(n for n in more if n not in names)
        lines += [f'{n} = "ns=2;s=puio.{n}"' for n in names]
        if bank is not None:
            lines += ["", "[diagnosis]", f'bank = "{bank}"']
        return "\n".join(lines) + "\n"

    def tags(self) -> dict[str, list[str]]:
        """The node ids (``ns=2;s=...``) the server serves: inputs, sensors, outputs."""
        outputs = ["F", "zF", "F_std", "zF_std", "flags"]
        outputs += [f"x{k}{s}" for k in range(1, self.trays + 1) for s in ("", "_std")]
        outputs += [f"status{k}" for k in self.sensors] + ["alarm_kind", "alarm_start", "alarm_size", "used"]
        return {
            "inputs": ["ns=2;s=FC-L", "ns=2;s=FC-V", "ns=2;s=FI-F"],
            "sensors": [f"ns=2;s=TI-{100 + k}" for k in self.sensors],
            "outputs": [f"ns=2;s=puio.{n}" for n in outputs],
        }


@dataclass(frozen=True)
class Sample:
    """One sample of the plant: time (min), inputs, true state and unknown inputs, readings."""

    t: float
    u: np.ndarray
    d: np.ndarray
    x: np.ndarray
    y: np.ndarray


class Plant:
    """The simulated column alone (no OPC UA): :meth:`advance` gives the next samples."""

    def __init__(self, spec: PlantSpec) -> None:
        self.spec = spec
        self.col: Any = spec.column()
        self._every = int(round(spec.sample_time / spec.dt))
        if self._every < 1 or abs(self._every * spec.dt - spec.sample_time) > 1e-9:
            raise ArgumentError(f"`sample_time` ({spec.sample_time}) must be a whole number of `dt` ({spec.dt})")
        for k in spec.sensors:
            if not 1 <= k <= spec.trays:
                raise ArgumentError(f"`sensors`: tray {k} is not a tray of the {spec.trays}-tray column")
        self._rng = np.random.default_rng(spec.seed)
        self.t = 0.0
        self.x: Any = None

    def _readings(self, x: np.ndarray) -> np.ndarray:
        trays = np.array(self.spec.sensors) - 1
        T = self.col.vle.bubble_point(x[:, trays].ravel()).reshape(-1, trays.size)
        return np.asarray(T + self.spec.noise * self._rng.standard_normal(T.shape))

    def advance(self, n: int) -> list[Sample]:
        """The next ``n`` samples (the first call starts with the sample at time 0, at steady state)."""
        if self.x is None:
            u, d = self.spec.inputs(np.array([0.0]))
            res = simulate(self.col, t_end=self.spec.dt, dt=self.spec.dt, u=u[0], d=d[0])
            self.x = np.asarray(res.x)[0]
            first = [Sample(0.0, u[0], d[0], self.x.copy(), self._readings(self.x[None])[0])]
            return first + self.advance(n - 1) if n > 1 else first
        steps = n * self._every
        grid = self.t + self.spec.dt * np.arange(steps + 1)
        u, d = self.spec.inputs(grid)
        res = simulate(
            self.col, t_end=steps * self.spec.dt, dt=self.spec.dt, u=u, d=d, x0=self.x, record_every=self._every
        )
        xs = np.asarray(res.x)[1:]
        ys = self._readings(xs)
        ts = self.t + self.spec.sample_time * np.arange(1, n + 1)
        k = np.arange(1, n + 1) * self._every
        self.t = float(ts[-1])
        self.x = xs[-1].copy()
        return [Sample(float(ts[i]), u[k[i]], d[k[i]], xs[i].copy(), ys[i]) for i in range(n)]


@dataclass
class _Users:
    """A user manager of user names and passwords (anonymous sessions refused when any is set)."""

    users: dict[str, str]

    def get_user(
        self, iserver: Any, username: str | None = None, password: str | None = None, certificate: Any = None
    ) -> Any:
        from asyncua.crypto.permission_rules import User, UserRole

        if username is not None and self.users.get(username) == password:
            return User(role=UserRole.User, name=username)
        return None


def _log_failure(task: asyncio.Task) -> None:
    """Logs the error that stopped the plant's loop (a task's exception is silent otherwise)."""
    if not task.cancelled() and task.exception() is not None:
        log.error("the plant stopped publishing", exc_info=task.exception())


@dataclass
class PlantServer:
    """An asyncua server serving a :class:`Plant` in accelerated real time.

    Parameters
    ----------
    spec : PlantSpec
        The plant.
    port : int
        TCP port (on ``host``).
    speed : float
        Plant minutes per wall minute (60: a 0.5-min sample every 0.5 s).
    host : str
        Address to listen on (default the loopback).
    certificate, private_key : Path, optional
        The server's certificate and key: with them the server offers Basic256Sha256 (Sign, and
        SignAndEncrypt) besides no security (unless ``secure_only``).
    users : dict, optional
        User name to password: sessions must log in as one of them.
    secure_only : bool
        Offer only Basic256Sha256 (needs ``certificate`` and ``private_key``).
    chunk : int
        Samples simulated per :func:`puio.simulate` call.
    keep : int
        Published samples kept in :attr:`samples` (with the true state, for comparisons).
    """

    spec: PlantSpec = field(default_factory=PlantSpec)
    port: int = 4840
    speed: float = 60.0
    host: str = "127.0.0.1"
    certificate: Path | None = None
    private_key: Path | None = None
    users: dict[str, str] | None = None
    secure_only: bool = False
    chunk: int = 20
    keep: int = 1000

    def __post_init__(self) -> None:
        if not self.speed > 0:
            raise ArgumentError(f"`speed` must be positive, got {self.speed!r}")
        self.plant = Plant(self.spec)
        self.offset = np.zeros(len(self.spec.sensors))
        self.bad = np.zeros(len(self.spec.sensors), dtype=bool)
        self.origin = _dt.datetime.now(_dt.timezone.utc).replace(microsecond=0)
        self._server: Any = None
        #: (plant time, wall time.time()) of the last 100 000 samples published
        self.published: collections.deque[tuple[float, float]] = collections.deque(maxlen=100_000)
        #: the last ``keep`` samples published, with the plant's true state and inputs
        self.samples: collections.deque[Sample] = collections.deque(maxlen=self.keep)
        self._task: asyncio.Task | None = None
        self._wall0: float | None = None
        self._queue: list[Sample] = []
        self.skipped = 0  #: samples due while the server was stopped (not published)

    @property
    def url(self) -> str:
        return f"opc.tcp://{self.host}:{self.port}/puio/plant/"

    def stamp(self, t: float) -> _dt.datetime:
        """The source timestamp of plant time ``t`` (minutes)."""
        return self.origin + _dt.timedelta(minutes=t)

    def set_fault(self, sensor: int, *, offset: float = 0.0, bad: bool = False) -> None:
        """Sensor ``sensor`` (index into ``spec.sensors``) reads ``offset`` too high, or Bad."""
        self.offset[sensor] = offset
        self.bad[sensor] = bad

    async def _build(self) -> Any:
        """The asyncua server with the plant's nodes (its standard address space takes seconds)."""
        asyncua = asyncua_module()
        ua = ua_types()

        server = asyncua.Server(user_manager=_Users(self.users) if self.users else None)
        await server.init()
        server.set_endpoint(self.url)
        server.set_server_name("puio simulated column")
        policies = [] if self.secure_only else [ua.SecurityPolicyType.NoSecurity]
        if self.certificate is not None:
            await server.load_certificate(str(self.certificate))
            await server.load_private_key(str(self.private_key))
            policies += [ua.SecurityPolicyType.Basic256Sha256_SignAndEncrypt, ua.SecurityPolicyType.Basic256Sha256_Sign]
        server.set_security_policy(policies)
        idx = await server.register_namespace(NAMESPACE)
        plant = await server.nodes.objects.add_object(idx, "Plant")
        self._nodes: dict[str, Any] = {}
        tags = self.spec.tags()
        for tag in tags["inputs"] + tags["sensors"]:
            name = tag.split(";s=", 1)[1]
            self._nodes[tag] = await plant.add_variable(ua.NodeId(name, idx), name, 0.0, ua.VariantType.Double)
        self._faults: list[tuple[Any, Any]] = []
        for tag in tags["sensors"]:
            name = tag.split(";s=", 1)[1]
            off = await plant.add_variable(ua.NodeId(f"{name}.offset", idx), f"{name}.offset", 0.0)
            bad = await plant.add_variable(ua.NodeId(f"{name}.bad", idx), f"{name}.bad", False)
            await off.set_writable()
            await bad.set_writable()
            self._faults.append((off, bad))
        out = await plant.add_folder(idx, "puio")
        for tag in tags["outputs"]:
            name = tag.split(";s=", 1)[1]
            whole = name in ("puio.flags", "puio.alarm_kind", "puio.used") or name.startswith("puio.status")
            vt = ua.VariantType.UInt32 if whole else ua.VariantType.Double
            first = ua.Variant(0 if vt == ua.VariantType.UInt32 else math.nan, vt)
            node = await out.add_variable(ua.NodeId(name, idx), name, first)
            await node.set_writable()
            self._nodes[tag] = node
        return server

    async def start(self) -> None:
        """Starts the server and the plant (the first sample is published at once); after
        :meth:`stop`, starts the same server again, the plant where it is due."""
        if self._task is not None:
            return
        if self._server is None:
            self._server = await self._build()
        await self._server.start()
        self._task = asyncio.create_task(self._run())
        self._task.add_done_callback(_log_failure)

    async def stop(self) -> None:
        """Stops the server; the plant keeps its clock: :meth:`start` again serves it where it is due
        then (the samples in between are not published)."""
        if self._task is not None:
            task, self._task = self._task, None
            task.cancel()
            with contextlib.suppress(asyncio.CancelledError, Exception):  # a failure was logged already
                await task
            await self._server.stop()

    async def _publish(self, s: Sample) -> None:
        ua = ua_types()

        offset, bad = self.offset.copy(), self.bad.copy()
        for i, (off_node, bad_node) in enumerate(self._faults):  # faults written by clients add to these
            offset[i] += float(await off_node.read_value())
            bad[i] |= bool(await bad_node.read_value())
        stamp = self.stamp(s.t)
        tags = self.spec.tags()
        values = [
            (tags["inputs"][0], s.u[0], True),
            (tags["inputs"][1], s.u[1], True),
            (tags["inputs"][2], s.d[0], True),
        ]
        values += [(tag, s.y[i] + offset[i], not bad[i]) for i, tag in enumerate(tags["sensors"])]
        for tag, v, good in values:
            status = ua.StatusCode(ua.StatusCodes.Good if good else ua.StatusCodes.BadSensorFailure)
            dv = ua.DataValue(
                ua.Variant(float(v), ua.VariantType.Double),
                StatusCode=status,
                SourceTimestamp=stamp,
                ServerTimestamp=_dt.datetime.now(_dt.timezone.utc),
            )
            await self._server.write_attribute_value(self._nodes[tag].nodeid, dv)
        self.published.append((s.t, time.time()))
        self.samples.append(s)

    async def _run(self) -> None:
        """Publishes each sample at its wall time; the samples due while the server was stopped are
        simulated but not published (a client could not have read them)."""
        period = self.spec.sample_time * 60.0 / self.speed
        resumed = time.time()
        if self._wall0 is None:
            self._wall0 = resumed
        while True:
            if not self._queue:
                self._queue = self.plant.advance(self.chunk)
            s = self._queue.pop(0)
            due = self._wall0 + s.t / self.spec.sample_time * period
            if due < resumed - period:
                self.skipped += 1
                continue
            delay = due - time.time()
            if delay > 0:
                await asyncio.sleep(delay)
            await self._publish(s)

    async def __aenter__(self) -> PlantServer:
        await self.start()
        return self

    async def __aexit__(self, *exc: object) -> None:
        await self.stop()


class PlantThread:
    """A :class:`PlantServer` running in a thread and event loop of its own (started at once), beside
    a service in another loop: one server (whose start-up takes seconds) for several runs."""

    def __init__(self, server: PlantServer) -> None:
        self.server = server
        self.loop = asyncio.new_event_loop()
        self.thread = threading.Thread(target=self.loop.run_forever, daemon=True)
        self.thread.start()
        self.call(server.start())

    def call(self, coro: Any, timeout: float = 60.0) -> Any:
        return asyncio.run_coroutine_threadsafe(coro, self.loop).result(timeout)

    async def acall(self, coro: Any) -> Any:
        """``call`` from inside another event loop, without blocking it."""
        return await asyncio.wrap_future(asyncio.run_coroutine_threadsafe(coro, self.loop))

    def close(self) -> None:
        self.call(self.server.stop())

        async def drain() -> None:
            tasks = [t for t in asyncio.all_tasks() if t is not asyncio.current_task()]
            for t in tasks:
                t.cancel()
            await asyncio.gather(*tasks, return_exceptions=True)

        self.call(drain())
        self.loop.call_soon_threadsafe(self.loop.stop)
        self.thread.join(10)
        self.loop.close()
