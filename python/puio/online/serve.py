"""``puio serve``: the online estimator as an OPC UA client service (:func:`serve`, :func:`check`).

The service connects to the server of its configuration (:mod:`puio.online.serve_config`), with the
security policy, certificates and user it names, subscribes to the input and sensor tags (every
change of value, status or source timestamp, queued), assembles the readings of one source timestamp
into one sample, runs the online estimator on it (:class:`~puio.online.serve_engine.Engine`) and
writes the configured estimates back, each with the sample's source timestamp and a Good status,
in one write request. Every sample and estimate goes to the SQLite store first; the estimator is
checkpointed every ``checkpoint_every`` samples. When the server goes away, the service reconnects
with a backoff (0.1 s doubling up to ``reconnect_max``); samples it could not read are not invented:
the next sample after the gap is predicted through and flagged ``GAP`` by the estimator, and the
estimates not yet written are written once the server is back.

asyncua is imported here only (``pip install 'puio[opcua]'``): ``import puio`` does not load it.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import logging
import math
from collections.abc import Callable
from typing import Any

from .. import io
from ..errors import PuioError
from .serve_assembler import Assembler
from .serve_config import ConfigError, ServeConfig
from .serve_engine import Engine, check_state, load_monitor, plan
from .serve_nodes import asyncua_module, check_nodes, reading, ua_types, unreadable, watch_tags
from .serve_store import StoreError

__all__ = ["serve", "check", "Assembler", "asyncua_module", "ua_types"]

log = logging.getLogger("puio.serve")


class _Handler:
    def __init__(self, queue: asyncio.Queue, tags: dict[Any, str]) -> None:
        self.queue = queue
        self.tags = tags

    def datachange_notification(self, node: Any, val: Any, data: Any) -> None:
        self.queue.put_nowait((self.tags.get(node.nodeid.to_string()), data.monitored_item.Value))

    def status_change_notification(self, status: Any) -> None:
        self.queue.put_nowait((None, status))


async def _client(config: ServeConfig) -> Any:
    asyncua = asyncua_module()
    from asyncua import ua
    from asyncua.crypto import security_policies, uacrypto
    from cryptography import x509

    client = asyncua.Client(url=config.url, timeout=config.timeout)
    client.session_timeout = 600_000  # ms: what asyncua servers grant (the default asks for more, and warns)
    if config.security != "None":
        cert = await uacrypto.load_certificate(str(config.certificate))
        with contextlib.suppress(x509.ExtensionNotFound):  # the application URI is the certificate's
            san = cert.extensions.get_extension_for_class(x509.SubjectAlternativeName)
            uris = san.value.get_values_for_type(x509.UniformResourceIdentifier)
            if uris:
                client.application_uri = uris[0]
        policy = getattr(security_policies, f"SecurityPolicy{config.security}")
        await client.set_security(
            policy,
            str(config.certificate),
            str(config.private_key),
            server_certificate=None if config.server_certificate is None else str(config.server_certificate),
            mode=getattr(ua.MessageSecurityMode, config.mode),
        )
    if config.user is not None:
        client.set_user(config.user)
        client.set_password(config.password or "")
    return client


class _Writer:
    """Writes estimates; a node whose write fails is logged, left out and retried with a backoff
    (doubling from 1 s up to 60 s), while the other nodes are written."""

    def __init__(self, client: Any, engine: Engine, types: dict[str, Any], clock: Callable[[], float]) -> None:
        self.client, self.engine, self.types, self.clock = client, engine, types, clock
        self.failing: dict[str, tuple[float, float]] = {}  # node -> (next try, backoff)
        for _, node in engine.plan.outputs:
            if node not in types:
                self.failing[node] = (clock() + 1.0, 1.0)

    def _fail(self, node: str, exc: Exception) -> None:
        _, backoff = self.failing.get(node, (0.0, 0.5))
        backoff = min(2 * backoff, 60.0)
        if node not in self.failing:
            log.error("writing the node %r failed (%s); estimating goes on, the write is retried", node, exc)
        self.failing[node] = (self.clock() + backoff, backoff)

    async def _retry_type(self, node: str) -> bool:
        ua = ua_types()
        try:
            self.types[node] = await self.client.get_node(node).read_data_type_as_variant_type()
            return True
        except ua.UaStatusCodeError as exc:
            self._fail(node, exc)
            return False

    async def write(self, items: list[tuple[float, Any, Any]]) -> None:
        """Writes the estimates ``(t, stamp, estimate)`` in one request per estimate, marks them written."""
        ua = ua_types()
        now = self.clock()
        for node, (when, _) in list(self.failing.items()):
            if when <= now and (node in self.types or await self._retry_type(node)):
                self.failing[node] = (-1.0, self.failing[node][1])  # tried below
        for t, stamp, est in items:
            nodes, dvs = [], []
            for node, value in self.engine.values(est):
                if node not in self.types or self.failing.get(node, (-1.0, 0.0))[0] > now:
                    continue
                vt = self.types[node]
                if vt.name not in ("Double", "Float") and not math.isfinite(value):
                    continue  # (no alarm: no start or size to write to an integer node)
                v: Any = value if vt.name in ("Double", "Float") else int(value)
                dvs.append(
                    ua.DataValue(
                        ua.Variant(v, vt), StatusCode=ua.StatusCode(ua.StatusCodes.Good), SourceTimestamp=stamp
                    )
                )
                nodes.append(node)
            if nodes:
                results = await self.client.write_values(
                    [self.client.get_node(n) for n in nodes], dvs, raise_on_partial_error=False
                )
                for node, r in zip(nodes, results, strict=True):
                    if r.is_good():
                        if node in self.failing:
                            log.info("writing the node %r works again", node)
                            del self.failing[node]
                    else:
                        self._fail(node, ua.UaStatusCodeError(r.value))
            await asyncio.to_thread(self.engine.store.mark_written, [t])


async def check(config: ServeConfig) -> str:
    """Validates ``config`` against the server and the observer, writing nothing; returns a summary.

    Raises
    ------
    ConfigError
        The observer or the checkpoint does not fit, or a node is missing or not writable.
    PuioError
        The server cannot be reached.
    """
    try:
        obs = io.load(config.observer)
    except PuioError as exc:
        raise ConfigError(f"{config.source}: [estimator] observer: {exc}") from None
    if config.diagnosis is not None:
        obs = load_monitor(config, obs).bank.main
    p = plan(config, obs)
    check_state(config, obs)

    class _Probe:  # the nodes only: no store, no checkpoint touched
        def __init__(self) -> None:
            self.config, self.plan = config, p

    client = await _client(config)
    try:
        await client.connect()
    except (OSError, asyncio.TimeoutError) as exc:
        raise PuioError(f"{config.source}: [server] url: cannot connect to {config.url} ({exc})") from None
    except Exception as exc:
        raise ConfigError(f"{config.source}: [server]: the server refused the session ({exc})") from None
    try:
        await check_nodes(client, _Probe())  # type: ignore[arg-type]
    finally:
        with contextlib.suppress(Exception):
            await client.disconnect()
    return (
        f"{config.source}: OK: {config.url} ({config.security}), observer {config.observer.name} "
        f"({len(p.input_tags)} inputs, {len(p.sensor_tags)} sensors), {len(p.outputs)} outputs writable"
    )


def _requests(ua: Any, client: Any, tags: list[str]) -> list[Any]:
    """Monitored items of the tags' values: every change of value, status or source timestamp (a
    reading equal to the last one is a sample too), sampled as written, queued (no reading dropped)."""
    trigger = ua.DataChangeFilter(Trigger=ua.DataChangeTrigger.StatusValueTimestamp)
    out = []
    for handle, tag in enumerate(tags, start=1):
        params = ua.MonitoringParameters(
            ClientHandle=handle, SamplingInterval=0.0, QueueSize=1000, DiscardOldest=True, Filter=trigger
        )
        read = ua.ReadValueId(NodeId=client.get_node(tag).nodeid, AttributeId=ua.AttributeIds.Value)
        out.append(
            ua.MonitoredItemCreateRequest(
                ItemToMonitor=read, MonitoringMode=ua.MonitoringMode.Reporting, RequestedParameters=params
            )
        )
    return out


async def _session(client: Any, engine: Engine, stop: asyncio.Event, on_estimate: Callable | None, first: bool) -> None:
    ua = ua_types()

    types = await check_nodes(client, engine, strict=first)
    writer = _Writer(client, engine, types, asyncio.get_running_loop().time)
    pending = engine.store.unwritten()
    if pending:
        await writer.write([(t, s, f) for t, s, f in pending])
        log.info("wrote %d estimates kept while the server was away", len(pending))
    queue: asyncio.Queue = asyncio.Queue()
    ids = {client.get_node(tag).nodeid.to_string(): tag for tag in engine.plan.tags}
    sub = await client.create_subscription(
        ua.CreateSubscriptionParameters(
            RequestedPublishingInterval=engine.config.publishing_interval,
            RequestedMaxKeepAliveCount=100,
            RequestedLifetimeCount=1000,
            MaxNotificationsPerPublish=0,
        ),
        _Handler(queue, ids),
    )
    results = await sub.create_monitored_items(_requests(ua, client, engine.plan.tags))
    gone: set[str] = set()  # read nodes the server no longer has
    for name, r in zip(engine.plan.tags, results, strict=True):
        if isinstance(r, ua.StatusCode):
            if not first:  # a node deleted while the service ran: as a node that sends nothing
                unreadable(name, r)
                gone.add(name)
                continue
            raise ConfigError(f"{engine.config.source}: cannot subscribe to {name!r} ({r})")
    cfg = engine.config
    assembler = Assembler(
        engine.plan.tags,
        tolerance=cfg.group_tolerance,
        wait=cfg.group_wait,
        held=engine.plan.input_tags,
        hold=cfg.hold,
        clock=asyncio.get_running_loop().time,
    )
    if engine.estimator is not None and engine.store.origin() is not None:
        last = engine.store.samples(engine.t - 1e-9)
        if last:
            vals = [*last[-1].u, *last[-1].y]
            assembler.commit(last[-1].stamp, dict(zip(engine.plan.tags, vals, strict=False)))
    read_nodes = [(tag, client.get_node(tag)) for tag in engine.plan.tags]
    arrived: dict[Any, Any] = {}  # source timestamp -> the latest server timestamp of its readings
    state = client.get_node(ua.ObjectIds.Server_ServerStatus_State)
    loop = asyncio.get_running_loop()
    polled, grouped_warned = loop.time(), 0
    wait_step = min(1.0, cfg.group_wait)
    while not stop.is_set():
        ready = []
        tag: Any
        dv: Any
        try:
            tag, dv = await asyncio.wait_for(queue.get(), timeout=wait_step)
        except asyncio.TimeoutError:
            tag, dv = None, None
        if dv is not None and tag is None:
            raise ConnectionError(f"subscription status changed: {dv}")
        if dv is not None:
            stamp = dv.SourceTimestamp
            if stamp is None:
                log.warning("a reading of %s has no source timestamp; dropped", tag)
                continue
            if dv.ServerTimestamp is not None:
                arrived[stamp] = max(arrived.get(stamp, dv.ServerTimestamp), dv.ServerTimestamp)
            ready = assembler.add(str(tag), stamp, reading(dv, str(tag), engine.not_numbers))
        if queue.empty():  # no reading waiting: a sample that waited long enough goes out partial
            ready += assembler.expire()
            if loop.time() - polled >= 1.0:
                await asyncio.wait_for(state.read_value(), timeout=cfg.timeout)  # raises when gone
                await watch_tags(client, read_nodes, gone, cfg.timeout)
                polled = loop.time()
        if assembler.grouped >= grouped_warned + 100:
            log.warning(
                "%d readings grouped with others stamped up to %g s apart (group_tolerance): the tags' "
                "source timestamps of one sample differ",
                assembler.grouped,
                cfg.group_tolerance,
            )
            grouped_warned = assembler.grouped
        written = []
        for k, (s, values) in enumerate(ready):
            # in a worker thread (the compiled update releases the GIL): the connection stays served
            try:
                got = await asyncio.to_thread(engine.take, s, values)
            except StoreError:
                _keep_unstored(engine, ready[k:] + assembler.flush(), queue)
                raise
            if got is not None:
                assembler.commit(s, values)
                written.append((got[0], s, got[1]))
        if written:
            await writer.write(written)
            for t, s, est in written:
                served = arrived.pop(s, None)
                if on_estimate is not None:
                    on_estimate(t, s, est, served)
            for s in [s for s in arrived if s <= written[-1][1]]:
                del arrived[s]


def _keep_unstored(engine: Engine, samples: list[tuple[Any, dict[str, float]]], queue: asyncio.Queue) -> None:
    """Writes the samples not stored and the readings still queued to ``<store>.unstored.jsonl``
    (one JSON object a line: source timestamp, tag to reading, null = missing), for a store that failed."""
    path = engine.config.store.with_name(engine.config.store.name + ".unstored.jsonl")
    lines = []
    for stamp, values in samples:
        vals = {t: (None if not math.isfinite(v) else v) for t, v in values.items()}
        lines.append(json.dumps({"stamp": stamp.isoformat(), "values": vals}))
    while not queue.empty():
        tag, dv = queue.get_nowait()
        if tag is not None and dv.SourceTimestamp is not None:
            v = reading(dv, tag, engine.not_numbers)
            lines.append(
                json.dumps({"stamp": dv.SourceTimestamp.isoformat(), "values": {tag: v if math.isfinite(v) else None}})
            )
    try:
        with open(path, "a", encoding="utf-8") as f:
            f.write("".join(line + "\n" for line in lines))
        log.error("%d samples and readings not stored are kept in %s", len(lines), path)
    except OSError as exc:
        log.error("%d samples and readings not stored could not be kept in %s (%s)", len(lines), path, exc)


async def serve(
    config: ServeConfig,
    *,
    stop: asyncio.Event | None = None,
    engine: Engine | None = None,
    on_estimate: Callable[[float, Any, Any, Any], Any] | None = None,
) -> Engine:
    """Runs the service until ``stop`` is set (or the task is cancelled); returns its engine.

    Parameters
    ----------
    config : ServeConfig
        The configuration (:func:`~puio.online.serve_config.load_config`).
    stop : asyncio.Event, optional
        Set it to stop the service (after a final checkpoint).
    engine : Engine, optional
        Default: a new one on ``config`` (resumed from its checkpoint and store).
    on_estimate : callable, optional
        Called with ``(t, stamp, estimate, received)`` after each estimate is written: the sample's
        time (minutes) and source timestamp, the :class:`~puio.online.estimator.Estimate`, and the
        latest server timestamp of the sample's readings (when the server had the sample; None when
        the server gives none).

    Raises
    ------
    ConfigError
        At the first connection: a node is missing or not writable, the server refuses the session.
    """
    ua = ua_types()

    stop = stop or asyncio.Event()
    engine = engine or Engine(config)
    backoff, connected, first = 0.1, False, True

    async def wait() -> None:
        nonlocal backoff
        with contextlib.suppress(asyncio.TimeoutError):
            await asyncio.wait_for(stop.wait(), timeout=backoff)
        backoff = min(2 * backoff, config.reconnect_max)

    try:
        while not stop.is_set():
            client = await _client(config)
            try:
                await client.connect()
            except (OSError, asyncio.TimeoutError) as exc:
                log.warning("cannot connect to %s (%s); next try in %.1f s", config.url, exc, backoff)
                await wait()
                continue
            except ua.UaError as exc:
                if not connected:  # a session refused at the start is the configuration's
                    raise ConfigError(f"{config.source}: [server]: the server refused the session ({exc})") from None
                log.warning("the server refused the session (%s); next try in %.1f s", exc, backoff)
                await wait()
                continue
            try:
                log.info("connected to %s", config.url)
                first, connected, backoff = not connected, True, 0.1
                await _session(client, engine, stop, on_estimate, first)
            except (ConfigError, StoreError):
                raise
            except (OSError, asyncio.TimeoutError, ConnectionError, ua.UaError) as exc:
                log.warning("connection to %s lost (%s); reconnecting", config.url, exc or type(exc).__name__)
            except Exception:  # anything else asyncua raises: logged in full, then a new connection
                log.exception("unexpected error in the session with %s; reconnecting in %.1f s", config.url, backoff)
                await wait()
            finally:
                engine.checkpoint()
                with contextlib.suppress(Exception):
                    await asyncio.wait_for(client.disconnect(), timeout=1.0)
    except StoreError as exc:
        log.error(
            "%s: %s; the service stops (the store and checkpoint agree up to the last stored sample)",
            config.source,
            exc,
        )
        raise StoreError(f"{config.source}: {exc}") from None
    finally:
        engine.checkpoint()
        log.info("checkpoint written, stopped" if not engine.store_failed else "stopped")
    return engine
