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
import logging
import math
from collections.abc import Callable
from typing import Any

from .. import io
from ..errors import PuioError
from .serve_config import ConfigError, ServeConfig
from .serve_engine import Engine, plan

__all__ = ["serve", "check", "Assembler", "asyncua_module", "ua_types"]

log = logging.getLogger("puio.serve")

#: Readings of one time stamp wait at most this many later time stamps for their missing tags.
_MAX_PENDING = 8


def asyncua_module() -> Any:
    """The asyncua package, or a clear error when the ``opcua`` extra is not installed."""
    try:
        import asyncua
    except ImportError:  # pragma: no cover - the dev extra has it
        raise PuioError("puio serve needs asyncua: pip install 'puio[opcua]'") from None
    return asyncua


def ua_types() -> Any:
    """asyncua's ``ua`` module (its types, status codes and ids), untyped for the checker."""
    asyncua_module()
    from asyncua import ua

    return ua


class Assembler:
    """Readings of several tags into samples, one per source timestamp, in time order.

    A time stamp is complete when every tag has a reading at it; it is given out then, or, with a
    tag missing, once a later time stamp is complete (or more than a few are waiting): the tag is
    missing at that sample (NaN). Readings at or before the last time stamp given out are dropped.
    """

    def __init__(self, tags: list[str]) -> None:
        self.tags = list(tags)
        self._pending: dict[Any, dict[str, float]] = {}
        self.last: Any = None

    def add(self, tag: str, stamp: Any, value: float) -> list[tuple[Any, dict[str, float]]]:
        """Adds one reading; returns the samples now ready, oldest first."""
        if self.last is not None and stamp <= self.last:
            return []
        self._pending.setdefault(stamp, {})[tag] = value
        stamps = sorted(self._pending)
        complete = [s for s in stamps if len(self._pending[s]) == len(self.tags)]
        upto = complete[-1] if complete else None
        if len(stamps) > _MAX_PENDING:
            upto = stamps[-_MAX_PENDING - 1] if upto is None else max(upto, stamps[-_MAX_PENDING - 1])
        out = []
        for s in stamps:
            if upto is None or s > upto:
                break
            got = self._pending.pop(s)
            out.append((s, {tag: got.get(tag, math.nan) for tag in self.tags}))
            self.last = s
        return out


def _reading(dv: Any) -> float:
    """A DataValue as a float: NaN for a Bad or Uncertain status or a value that is not a number."""
    if dv.StatusCode is not None and not dv.StatusCode.is_good():
        return math.nan
    try:
        v = float(dv.Value.Value)
    except (TypeError, ValueError, AttributeError):
        return math.nan
    return v if math.isfinite(v) else math.nan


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


_TYPES = ("Double", "Float", "Int16", "Int32", "Int64", "UInt16", "UInt32", "UInt64")


async def _check_nodes(client: Any, engine: Engine) -> dict[str, Any]:
    """Reads every configured node; returns the variant type of each output node.

    Raises ConfigError naming the first node the server does not have or that cannot take a number."""
    ua = ua_types()

    where = engine.config.source
    types: dict[str, Any] = {}
    for tag in engine.plan.tags:
        try:
            await client.get_node(tag).read_data_value()
        except ua.UaStatusCodeError as exc:
            raise ConfigError(f"{where}: the node {tag!r} cannot be read on {engine.config.url} ({exc})") from None
    for name, node in engine.plan.outputs:
        n = client.get_node(node)
        try:
            vt = await n.read_data_type_as_variant_type()
            level = await n.read_attribute(ua.AttributeIds.UserAccessLevel)
        except ua.UaStatusCodeError as exc:
            raise ConfigError(f"{where}: [outputs] {name}: the node {node!r} cannot be read ({exc})") from None
        if vt.name not in _TYPES:
            raise ConfigError(f"{where}: [outputs] {name}: the node {node!r} holds {vt.name}, not a number")
        if not int(level.Value.Value) & int(ua.AccessLevel.CurrentWrite.mask):
            raise ConfigError(f"{where}: [outputs] {name}: the node {node!r} is not writable by this user")
        types[node] = vt
    return types


async def _write(client: Any, engine: Engine, types: dict[str, Any], items: list[tuple[float, Any, Any]]) -> None:
    """Writes the estimates ``(t, stamp, estimate)`` in one request per estimate, marks them written."""
    ua = ua_types()

    for t, stamp, est in items:
        nodes, dvs = [], []
        for node, value in engine.values(est):
            vt = types[node]
            v: Any = value if vt.name in ("Double", "Float") else int(value)
            dvs.append(
                ua.DataValue(ua.Variant(v, vt), StatusCode=ua.StatusCode(ua.StatusCodes.Good), SourceTimestamp=stamp)
            )
            nodes.append(client.get_node(node))
        await client.write_values(nodes, dvs)
        engine.store.mark_written([t])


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
    p = plan(config, obs)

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
        await _check_nodes(client, _Probe())  # type: ignore[arg-type]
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


async def _session(client: Any, engine: Engine, stop: asyncio.Event, on_estimate: Callable | None) -> None:
    ua = ua_types()

    types = await _check_nodes(client, engine)
    pending = engine.store.unwritten()
    if pending:
        await _write(client, engine, types, [(t, s, f) for t, s, f in pending])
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
    for tag, r in zip(engine.plan.tags, results, strict=True):
        if isinstance(r, ua.StatusCode):
            raise ConfigError(f"{engine.config.source}: cannot subscribe to {tag!r} ({r})")
    assembler = Assembler(engine.plan.tags)  # readings at or before the last sample are dropped by the engine
    arrived: dict[Any, Any] = {}  # source timestamp -> the latest server timestamp of its readings
    state = client.get_node(ua.ObjectIds.Server_ServerStatus_State)
    while not stop.is_set():
        try:
            tag, dv = await asyncio.wait_for(queue.get(), timeout=1.0)
        except asyncio.TimeoutError:
            await asyncio.wait_for(state.read_value(), timeout=engine.config.timeout)  # raises when gone
            continue
        if tag is None:
            raise ConnectionError(f"subscription status changed: {dv}")
        stamp = dv.SourceTimestamp
        if stamp is None:
            log.warning("a reading of %s has no source timestamp; dropped", tag)
            continue
        if dv.ServerTimestamp is not None:
            arrived[stamp] = max(arrived.get(stamp, dv.ServerTimestamp), dv.ServerTimestamp)
        written = []
        for s, values in assembler.add(tag, stamp, _reading(dv)):
            # in a worker thread (the compiled update releases the GIL): the connection stays served
            got = await asyncio.to_thread(engine.take, s, values)
            if got is not None:
                written.append((got[0], s, got[1]))
        if written:
            await _write(client, engine, types, written)
            for t, s, est in written:
                served = arrived.pop(s, None)
                if on_estimate is not None:
                    on_estimate(t, s, est, served)
            for s in [s for s in arrived if s <= written[-1][1]]:
                del arrived[s]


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
    backoff, connected = 0.1, False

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
                connected, backoff = True, 0.1
                await _session(client, engine, stop, on_estimate)
            except ConfigError:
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
    finally:
        engine.checkpoint()
    return engine
