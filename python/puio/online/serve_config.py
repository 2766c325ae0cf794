"""The configuration of ``puio serve`` (:func:`load_config`): a TOML file, read with the standard
library's :mod:`tomllib` (``tomli`` on Python 3.10), checked key by key with errors that name the key.

.. code-block:: toml

    [server]
    url = "opc.tcp://127.0.0.1:4840/puio/plant/"
    security = "Basic256Sha256"        # or "None" (the default)
    mode = "SignAndEncrypt"            # or "Sign"
    certificate = "client-cert.der"    # the service's certificate and key (with a security policy)
    private_key = "client-key.pem"
    server_certificate = "server-cert.der"   # optional: the server's certificate, pinned
    user_env = "PUIO_OPCUA_USER"       # user name and password: from the environment ...
    password_env = "PUIO_OPCUA_PASSWORD"
    # password_file = "secret.txt"     # ... or from a file (never in this file)
    timeout = 4.0                      # seconds per request
    publishing_interval = 10.0         # ms between the subscription's notifications

    [estimator]
    observer = "observer.npz"          # a designed observer (puio.save)
    checkpoint = "state/estimator.npz" # the online estimator's state, saved atomically
    store = "state/estimates.sqlite"   # every sample and estimate (SQLite)
    checkpoint_every = 20              # samples between checkpoints
    sample_time = 0.5                  # minutes between samples
    reconnect_max = 10.0               # the longest wait between reconnections (s)
    group_tolerance = 1.0              # s: readings stamped this close are one sample (default:
                                       #    10 % of sample_time, at most 1 s)
    group_wait = 2.0                   # s of wall time a sample waits for its missing tags
    hold = 90.0                        # s (plant time) an input not rewritten keeps its last value
                                       #    (default: 3 sample times)
    clock_speed = 1.0                  # plant minutes per wall minute (1: a real plant)
    future_tolerance = 300.0           # s of wall time a stamp may be ahead of this computer's clock
    store_retry = 60.0                 # s a locked or failing store is retried before the service stops

    [inputs]                           # the known inputs (and the feed flow, when measured)
    L = "ns=2;s=FC-L"
    V = "ns=2;s=FC-V"

    [sensors]                          # tray number = tag, one per sensor of the observer
    3 = "ns=2;s=TI-103"

    [outputs]                          # estimate = node: F, zF, F_std, zF_std, flags, x<tray>, x<tray>_std
    F = "ns=2;s=puio.F"
    status3 = "ns=2;s=puio.status3"    # with [diagnosis]: status<tray>, alarm_kind, alarm_start,
                                       #    alarm_size, used

    [diagnosis]                        # optional: diagnose sensor faults with a bank of observers
    bank = "bank.npz"                  # a saved puio.ObserverBank whose main observer is the observer
    window = 10                        # the test's settings, as OnlineEstimator(diagnosis=Monitor(...))
    false_alarm = 1e-3

Relative paths are relative to the configuration file's folder. User names and passwords are read
from the environment or a file named here, never from the configuration itself.
"""

from __future__ import annotations

import os
import re
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any
from urllib.parse import urlsplit

from ..errors import ArgumentError

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

__all__ = ["ServeConfig", "ConfigError", "load_config", "parse_config", "canonical_node", "POLICIES", "MODES"]

#: The security policies ``[server] security`` accepts (those of asyncua).
POLICIES = ("None", "Basic256Sha256", "Aes128Sha256RsaOaep", "Aes256Sha256RsaPss")
#: The message security modes ``[server] mode`` accepts.
MODES = ("Sign", "SignAndEncrypt")

_NODE = re.compile(r"^(ns=\d+;)?[isgb]=.+$")
_SECTIONS = {"server", "estimator", "inputs", "sensors", "outputs", "diagnosis"}
#: The keys of ``[diagnosis]``: a saved :class:`~puio.ObserverBank` and the settings of its test.
_DIAGNOSIS_KEYS = {"bank", "window", "false_alarm", "confirm", "clear", "startup"}
_SERVER_KEYS = {
    "url",
    "security",
    "mode",
    "certificate",
    "private_key",
    "server_certificate",
    "user_env",
    "password_env",
    "password_file",
    "timeout",
    "publishing_interval",
}
_ESTIMATOR_KEYS = {
    "observer",
    "checkpoint",
    "store",
    "checkpoint_every",
    "sample_time",
    "reconnect_max",
    "group_tolerance",
    "group_wait",
    "hold",
    "clock_speed",
    "future_tolerance",
    "store_retry",
}


class ConfigError(ArgumentError):
    """A configuration of ``puio serve`` that cannot be used (the message names the key)."""


@dataclass(frozen=True)
class ServeConfig:
    """A checked configuration of ``puio serve`` (see the module's documentation for the keys).

    Attributes
    ----------
    url : str
        The OPC UA server (``opc.tcp://host:port/path``).
    security, mode : str
        The security policy (:data:`POLICIES`) and the message security mode (:data:`MODES`).
    certificate, private_key, server_certificate : Path or None
        The service's certificate and private key, and the server's certificate when pinned.
    user, password : str or None
        Read from the environment or the password file at loading.
    observer, checkpoint, store : Path
        The observer file, the estimator's checkpoint and the SQLite store.
    checkpoint_every : int
        Samples between checkpoints.
    sample_time : float
        Minutes between samples: an interval longer than 3 of them is a gap, predicted through and
        flagged ``GAP`` (the estimator's ``max_gap``).
    inputs : dict
        Input name (``L``, ``V``, and ``F`` or ``zF`` when measured) to node id.
    sensors : dict
        Tray number to node id, in the observer's order.
    outputs : dict
        Output name to node id.
    timeout : float
        Seconds an OPC UA request may take.
    publishing_interval : float
        Milliseconds between the server's notifications of the subscription (the tags are sampled
        as they are written, and queued).
    reconnect_max : float
        The longest wait between reconnection attempts (seconds; the waits double from 0.1 s).
    group_tolerance : float
        Seconds: readings whose source timestamps lie this close are one sample.
    group_wait : float
        Seconds of wall time a sample waits for its missing tags before it is given out partial.
    hold : float
        Seconds of plant time an input that is not rewritten (report by exception) keeps its last
        Good value without the sample counting as partial.
    clock_speed : float
        Plant minutes per wall minute (1 for a real plant; a simulated plant may run faster).
    future_tolerance : float
        Seconds of wall time a source timestamp may lie ahead of this computer's clock (mapped to
        the plant's clock by ``clock_speed``); a sample further ahead is refused with a warning.
    store_retry : float
        Seconds a locked or failing store is retried (with a backoff) before the service stops.
    diagnosis : dict or None
        ``[diagnosis]``: ``bank`` (the Path of a saved ObserverBank whose main observer is the
        observer) and the settings of ``OnlineEstimator(diagnosis=...)`` given (``window``,
        ``false_alarm``, ``confirm``, ``clear``, ``startup``); None: no diagnosis.
    """

    url: str
    security: str
    mode: str
    certificate: Path | None
    private_key: Path | None
    server_certificate: Path | None
    user: str | None
    password: str | None
    observer: Path
    checkpoint: Path
    store: Path
    checkpoint_every: int
    sample_time: float
    inputs: dict[str, str]
    sensors: dict[int, str]
    outputs: dict[str, str]
    timeout: float = 4.0
    reconnect_max: float = 10.0
    publishing_interval: float = 10.0
    group_tolerance: float = 1.0
    group_wait: float = 2.0
    hold: float = 90.0
    clock_speed: float = 1.0
    future_tolerance: float = 300.0
    store_retry: float = 60.0
    diagnosis: dict[str, Any] | None = None
    source: str = field(default="<config>", compare=False)

    def tags(self) -> list[str]:
        """Every node the service reads: the inputs, then the sensors."""
        return list(self.inputs.values()) + list(self.sensors.values())


def _table(data: dict, name: str, where: str) -> dict:
    v = data.get(name)
    if not isinstance(v, dict):
        raise ConfigError(f"{where}: the table [{name}] is required")
    return v


def _unknown(table: dict, allowed: set[str], name: str, where: str) -> None:
    extra = sorted(set(table) - allowed)
    if extra:
        raise ConfigError(f"{where}: unknown key {extra[0]!r} in {name} (known: {', '.join(sorted(allowed))})")


def _text(table: dict, key: str, section: str, where: str, default: str | None = None) -> str | None:
    v = table.get(key, default)
    if v is not None and (not isinstance(v, str) or not v.strip()):
        raise ConfigError(f"{where}: [{section}] {key} must be a non-empty string, got {v!r}")
    return v


def _path(table: dict, key: str, section: str, where: str, base: Path, required: bool) -> Path | None:
    v = _text(table, key, section, where)
    if v is None:
        if required:
            raise ConfigError(f"{where}: [{section}] {key} is required")
        return None
    p = Path(v)
    return p if p.is_absolute() else base / p


def _number(table: dict, key: str, section: str, where: str, default: float, least: float = 0.0) -> float:
    v = table.get(key, default)
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not v > 0 or v == float("inf"):
        raise ConfigError(f"{where}: [{section}] {key} must be a positive number, got {v!r}")
    if v < least:
        raise ConfigError(f"{where}: [{section}] {key} must be at least {least:g}, got {v!r}")
    return float(v)


def canonical_node(value: str) -> str:
    """The canonical form of a node id (asyncua's parser: ``ns=02;s=A`` is ``ns=2;s=A``).

    Raises ValueError when ``value`` is not a node id."""
    try:
        from asyncua import ua
    except ImportError:  # pragma: no cover - the opcua extra is what serve needs anyway
        if not _NODE.match(value):
            raise ValueError(value) from None
        return value
    try:
        return str(ua.NodeId.from_string(value).to_string())
    except Exception as exc:  # asyncua's UaStringParsingError and what its parser raises
        raise ValueError(str(exc)) from None


def _node(value: Any, key: str, where: str) -> str:
    if isinstance(value, str) and _NODE.match(value.strip()):
        try:
            canonical_node(value.strip())
            return value.strip()
        except ValueError:
            pass
    raise ConfigError(f"{where}: {key} must be an OPC UA node id such as 'ns=2;s=TI-103', got {value!r}")


def check_aliases(inputs: dict, sensors: dict, outputs: dict, where: str) -> None:
    """Refuses two outputs on one node, an output on a node read, and a node read twice (node ids
    compared in their canonical form)."""
    read: dict[str, str] = {}
    for section, table in (("inputs", inputs), ("sensors", sensors)):
        for k, v in table.items():
            c = canonical_node(v)
            if c in read:
                raise ConfigError(f"{where}: {read[c]} and [{section}] {k} both read the node {c!r}")
            read[c] = f"[{section}] {k}"
    seen: dict[str, str] = {}
    for k, v in outputs.items():
        c = canonical_node(v)
        if c in seen:
            raise ConfigError(f"{where}: [outputs] {seen[c]} and {k} are both mapped to the node {c!r}")
        if c in read:
            raise ConfigError(f"{where}: [outputs] {k} is mapped to the node {c!r} that {read[c]} reads")
        seen[c] = k


def _secret(server: dict, where: str, base: Path) -> tuple[str | None, str | None]:
    user_env = _text(server, "user_env", "server", where)
    password_env = _text(server, "password_env", "server", where)
    password_file = _path(server, "password_file", "server", where, base, False)
    if password_env is not None and password_file is not None:
        raise ConfigError(f"{where}: [server] give password_env or password_file, not both")
    user = None
    if user_env is not None:
        user = os.environ.get(user_env)
        if not user:
            raise ConfigError(f"{where}: [server] user_env: the environment variable {user_env!r} is not set")
    password = None
    if password_env is not None:
        password = os.environ.get(password_env)
        if password is None:
            raise ConfigError(f"{where}: [server] password_env: the environment variable {password_env!r} is not set")
    elif password_file is not None:
        try:
            password = password_file.read_text(encoding="utf-8").rstrip("\r\n")
        except OSError as exc:
            raise ConfigError(f"{where}: [server] password_file: cannot read {str(password_file)!r} ({exc})") from None
    if (user is None) != (password is None):
        raise ConfigError(f"{where}: [server] a user name needs a password and a password a user name")
    return user, password


def parse_config(data: dict, *, base: str | Path = ".", source: str = "<config>") -> ServeConfig:
    """Checks a configuration given as the dict TOML gives (``base``: the folder of relative paths).

    Raises
    ------
    ConfigError
        Naming the key that is missing, unknown or wrong, and what was expected.
    """
    where = source
    base = Path(base)
    _unknown(data, _SECTIONS, "top level", where)
    server = _table(data, "server", where)
    _unknown(server, _SERVER_KEYS, "[server]", where)
    url = _text(server, "url", "server", where)
    if url is None or not url.startswith("opc.tcp://") or not urlsplit(url).hostname:
        raise ConfigError(f"{where}: [server] url must be an opc.tcp://host:port address, got {url!r}")
    security = _text(server, "security", "server", where, "None")
    if security not in POLICIES:
        raise ConfigError(f"{where}: [server] security must be one of {', '.join(POLICIES)}, got {security!r}")
    mode = _text(server, "mode", "server", where, "SignAndEncrypt")
    if mode not in MODES:
        raise ConfigError(f"{where}: [server] mode must be one of {', '.join(MODES)}, got {mode!r}")
    cert = _path(server, "certificate", "server", where, base, security != "None")
    key = _path(server, "private_key", "server", where, base, security != "None")
    server_cert = _path(server, "server_certificate", "server", where, base, False)
    for name, p in (("certificate", cert), ("private_key", key), ("server_certificate", server_cert)):
        if p is not None and not p.is_file():
            raise ConfigError(f"{where}: [server] {name}: no file {str(p)!r}")
    user, password = _secret(server, where, base)

    est = _table(data, "estimator", where)
    _unknown(est, _ESTIMATOR_KEYS, "[estimator]", where)
    observer = _path(est, "observer", "estimator", where, base, True)
    checkpoint = _path(est, "checkpoint", "estimator", where, base, True)
    store = _path(est, "store", "estimator", where, base, True)
    assert observer is not None and checkpoint is not None and store is not None
    if not observer.is_file():
        raise ConfigError(f"{where}: [estimator] observer: no file {str(observer)!r}")
    if checkpoint.suffix != ".npz":
        raise ConfigError(f"{where}: [estimator] checkpoint must end in .npz, got {str(checkpoint)!r}")
    every = est.get("checkpoint_every", 20)
    if isinstance(every, bool) or not isinstance(every, int) or every < 1:
        raise ConfigError(f"{where}: [estimator] checkpoint_every must be an integer >= 1, got {every!r}")

    inputs = {str(k): _node(v, f"[inputs] {k}", where) for k, v in _table(data, "inputs", where).items()}
    sensors: dict[int, str] = {}
    for k, v in _table(data, "sensors", where).items():
        if not str(k).isdigit() or int(k) < 1:
            raise ConfigError(f"{where}: [sensors] keys must be tray numbers (1, 2, ...), got {k!r}")
        sensors[int(k)] = _node(v, f"[sensors] {k}", where)
    outputs = {str(k): _node(v, f"[outputs] {k}", where) for k, v in _table(data, "outputs", where).items()}
    if not outputs:
        raise ConfigError(f"{where}: [outputs] names no node to write")
    check_aliases(inputs, sensors, outputs, where)
    sample_time = _number(est, "sample_time", "estimator", where, 0.5)
    tolerance = _number(est, "group_tolerance", "estimator", where, min(6.0 * sample_time, 1.0))
    if tolerance >= 30.0 * sample_time:
        raise ConfigError(
            f"{where}: [estimator] group_tolerance must be shorter than half a sample_time "
            f"({30.0 * sample_time:g} s), got {tolerance!r}"
        )
    return ServeConfig(
        diagnosis=_diagnosis(data, where, base),
        url=url,
        security=security,
        mode=mode,
        certificate=cert,
        private_key=key,
        server_certificate=server_cert,
        user=user,
        password=password,
        observer=observer,
        checkpoint=checkpoint,
        store=store,
        checkpoint_every=every,
        sample_time=sample_time,
        inputs=inputs,
        sensors=sensors,
        outputs=outputs,
        timeout=_number(server, "timeout", "server", where, 4.0, least=0.01),
        publishing_interval=_number(server, "publishing_interval", "server", where, 10.0),
        reconnect_max=_number(est, "reconnect_max", "estimator", where, 10.0, least=0.01),
        group_tolerance=tolerance,
        group_wait=_number(est, "group_wait", "estimator", where, 2.0, least=0.01),
        hold=_number(est, "hold", "estimator", where, 180.0 * sample_time),
        clock_speed=_number(est, "clock_speed", "estimator", where, 1.0),
        future_tolerance=_number(est, "future_tolerance", "estimator", where, 300.0),
        store_retry=_number(est, "store_retry", "estimator", where, 60.0, least=0.01),
        source=where,
    )


def _diagnosis(data: dict, where: str, base: Path) -> dict[str, Any] | None:
    """``[diagnosis]``: the bank file and the test's settings (checked again by the Monitor)."""
    if "diagnosis" not in data:
        return None
    diag = _table(data, "diagnosis", where)
    _unknown(diag, _DIAGNOSIS_KEYS, "[diagnosis]", where)
    bank = _path(diag, "bank", "diagnosis", where, base, True)
    assert bank is not None
    if not bank.is_file():
        raise ConfigError(f"{where}: [diagnosis] bank: no file {str(bank)!r}")
    out: dict[str, Any] = {"bank": bank}
    for key in ("window", "confirm", "clear"):
        if key in diag:
            v = diag[key]
            if isinstance(v, bool) or not isinstance(v, int) or v < (2 if key == "window" else 1):
                raise ConfigError(
                    f"{where}: [diagnosis] {key} must be an integer >= {2 if key == 'window' else 1}, got {v!r}"
                )
            out[key] = v
    if "false_alarm" in diag:
        v = diag["false_alarm"]
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not 0 < v < 1:
            raise ConfigError(f"{where}: [diagnosis] false_alarm must be a probability in (0, 1), got {v!r}")
        out["false_alarm"] = float(v)
    if "startup" in diag:
        out["startup"] = _number(diag, "startup", "diagnosis", where, 30.0)
    return out


def load_config(path: str | Path) -> ServeConfig:
    """Reads and checks the configuration file ``path`` (TOML).

    Parameters
    ----------
    path : str or Path
        The configuration file.

    Returns
    -------
    ServeConfig

    Raises
    ------
    ConfigError
        The file is missing or not TOML, or a key is missing, unknown or wrong (named).
    """
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise ConfigError(f"`CONFIG`: cannot read {str(p)!r} ({exc.strerror or exc})") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{p}: not valid TOML ({exc})") from None
    return parse_config(data, base=p.parent, source=str(p))
