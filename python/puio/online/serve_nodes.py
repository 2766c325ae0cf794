"""The OPC UA nodes ``puio serve`` reads and writes, apart from the session: asyncua loaded on demand
(the ``opcua`` extra), a reading as a number, the check of every configured node at the start (and,
leniently, at each reconnection), and the watch on the read nodes while running (a node deleted on
the server: logged once, its readings missing, estimating goes on; subscribed again when it is back).
"""

from __future__ import annotations

import asyncio
import logging
import math
from typing import TYPE_CHECKING, Any

from ..errors import PuioError
from .serve_config import ConfigError

if TYPE_CHECKING:
    from .serve_engine import Engine

__all__ = ["asyncua_module", "ua_types", "reading", "check_nodes", "unreadable", "watch_tags"]

log = logging.getLogger("puio.serve")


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


def reading(dv: Any, tag: str = "", logged: set[str] | None = None) -> float:
    """A DataValue as a float: NaN for a Bad or Uncertain status or a value that is not a number
    (a Boolean or a string is not read as one: logged once per tag of ``logged``, the set of tags
    a service has already logged so, which this adds to; every time without it)."""
    if dv.StatusCode is not None and not dv.StatusCode.is_good():
        return math.nan
    v = getattr(dv.Value, "Value", None)
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        if logged is None or tag not in logged:
            if logged is not None:
                logged.add(tag)
            log.error("the node %r holds %s %r, not a number: read as missing", tag, type(v).__name__, v)
        return math.nan
    v = float(v)
    return v if math.isfinite(v) else math.nan


_TYPES = ("Double", "Float", "Int16", "Int32", "Int64", "UInt16", "UInt32", "UInt64")


async def check_nodes(client: Any, engine: Engine, strict: bool = True) -> dict[str, Any]:
    """Reads every configured node; returns the variant type of each output node.

    Raises ConfigError naming the first node the server does not have, an input or sensor that
    does not hold a number, or an output that cannot take one; with ``strict`` False (a service
    already running), an output node that fails is logged and left out (retried later)."""
    ua = ua_types()

    where = engine.config.source
    types: dict[str, Any] = {}
    for tag in engine.plan.tags:
        n = client.get_node(tag)
        try:
            await n.read_data_value()
            vt = await n.read_data_type_as_variant_type()
        except ua.UaStatusCodeError as exc:
            if not strict:  # (a read node gone while the service ran: logged when it is subscribed)
                continue
            raise ConfigError(f"{where}: the node {tag!r} cannot be read on {engine.config.url} ({exc})") from None
        if vt.name not in _TYPES:
            raise ConfigError(
                f"{where}: the input or sensor node {tag!r} holds {vt.name}, not a number (one of {', '.join(_TYPES)})"
            )
    for name, node in engine.plan.outputs:
        n = client.get_node(node)
        try:
            vt = await n.read_data_type_as_variant_type()
            level = await n.read_attribute(ua.AttributeIds.UserAccessLevel)
            if vt.name not in _TYPES:
                raise ConfigError(f"{where}: [outputs] {name}: the node {node!r} holds {vt.name}, not a number")
            if not int(level.Value.Value) & int(ua.AccessLevel.CurrentWrite.mask):
                raise ConfigError(f"{where}: [outputs] {name}: the node {node!r} is not writable by this user")
        except ua.UaStatusCodeError as exc:
            if not strict:
                log.error("[outputs] %s: the node %r cannot be read (%s); retried later", name, node, exc)
                continue
            raise ConfigError(f"{where}: [outputs] {name}: the node {node!r} cannot be read ({exc})") from None
        except ConfigError as exc:
            if not strict:
                log.error("%s; its writes are retried later", exc)
                continue
            raise
        types[node] = vt
    return types


def unreadable(tag: str, why: Any) -> None:
    log.error(
        "the input or sensor node %r cannot be read (%s): its readings are missing, estimating goes on; "
        "it is subscribed again at the next connection",
        tag,
        why,
    )


async def watch_tags(client: Any, nodes: list[tuple[str, Any]], gone: set[str], timeout: float) -> None:
    """Reads the read nodes' values once (every second, with the server's state): a node deleted on a
    server that does not tell its subscriptions is logged once, its readings missing; one back is
    subscribed again (a new session)."""
    ua = ua_types()
    dvs = await asyncio.wait_for(client.read_attributes([n for _, n in nodes]), timeout=timeout)
    for (tag, _), dv in zip(nodes, dvs, strict=True):
        unknown = dv.StatusCode is not None and dv.StatusCode.value == ua.StatusCodes.BadNodeIdUnknown
        if unknown and tag not in gone:
            gone.add(tag)
            unreadable(tag, dv.StatusCode)
        elif not unknown and tag in gone:
            raise ConnectionError(f"the node {tag!r} is back; subscribing again")
