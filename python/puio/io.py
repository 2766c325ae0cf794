"""Saving and loading: designed observers, systems and simulation results, in numpy's open ``.npz``
format with a format name and version, written atomically (a temporary file in the same folder,
flushed to disk, then renamed over the target: an interruption never leaves a half-written file).

Arrays round-trip bit for bit. Load with :func:`load` (any kind) or :func:`load_observer`.

This module knows no puio class: each savable class registers itself with :func:`register` at the
bottom of its own module (``kind`` is the name stored in the file, ``to_arrays`` gives the arrays to
store, ``from_arrays`` rebuilds the object from them), so that ``save`` and ``load`` find it.

Format history
--------------
1
    The first format.
2
    The affine term of descriptor, polytopic and observer files is stored as ``offset`` (was ``k``).
    Version-1 files are read (upgraded in memory).
"""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .errors import ArgumentError

__all__ = ["save", "load", "load_observer", "register", "encode_json", "decode_json", "FORMAT", "VERSION"]

FORMAT = "puio-npz"
VERSION = 2

Arrays = dict[str, np.ndarray]


@dataclass(frozen=True)
class _Codec:
    kind: str
    cls: type
    to_arrays: Callable[[Any], Arrays]
    from_arrays: Callable[[Mapping[str, np.ndarray]], Any]


_BY_KIND: dict[str, _Codec] = {}
_BY_CLASS: dict[type, _Codec] = {}


def register(
    kind: str, cls: type, to_arrays: Callable[[Any], Arrays], from_arrays: Callable[[Mapping[str, np.ndarray]], Any]
) -> None:
    """Makes ``cls`` savable with :func:`save` and loadable with :func:`load` under the name ``kind``.

    ``to_arrays(obj)`` returns the arrays to store (names must not start with ``__``, which the file
    header uses); ``from_arrays(arrays)`` rebuilds the object from them, in the current format
    (older files are upgraded before it is called).
    """
    if not isinstance(kind, str) or not kind:
        raise ArgumentError(f"`kind` must be a non-empty string, got {kind!r}")
    if not isinstance(cls, type):
        raise ArgumentError(f"`cls` must be a class, got {cls!r}")
    if not (callable(to_arrays) and callable(from_arrays)):
        raise ArgumentError("`to_arrays` and `from_arrays` must be callables")
    if kind in _BY_KIND and _BY_KIND[kind].cls is not cls:
        raise ArgumentError(f"`kind`: {kind!r} is already registered for {_BY_KIND[kind].cls.__name__}")
    codec = _Codec(kind, cls, to_arrays, from_arrays)
    _BY_KIND[kind] = codec
    _BY_CLASS[cls] = codec


def _codec_of(obj: Any) -> _Codec:
    for klass in type(obj).__mro__:
        if klass in _BY_CLASS:
            return _BY_CLASS[klass]
    raise ArgumentError(f"`obj` must be one of {', '.join(sorted(_BY_KIND))}, got {type(obj).__name__}")


def _atomic_write(path: Path, arrays: Arrays) -> None:
    path = Path(path)
    if path.suffix != ".npz":
        raise ArgumentError(f"`path` must end in .npz, got {str(path)!r}")
    folder = path.parent if str(path.parent) else Path(".")
    if not folder.is_dir():
        raise ArgumentError(f"`path`: folder {str(folder)!r} does not exist")
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=folder)
    try:
        with os.fdopen(fd, "wb") as fh:
            np.savez(fh, **arrays)  # type: ignore[arg-type]
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def _header(kind: str) -> Arrays:
    return {"__format__": np.array(FORMAT), "__version__": np.array(VERSION), "__kind__": np.array(kind)}


def encode_json(obj: Any) -> np.ndarray:
    """``obj`` (dicts, lists, numbers, strings, None and ndarrays) as a 0-d string array of JSON."""

    def default(o: Any) -> Any:
        if isinstance(o, np.ndarray):
            return {"__ndarray__": o.tolist()}
        if isinstance(o, (np.floating, np.integer, np.bool_)):
            return o.item()
        raise TypeError(f"cannot store {type(o).__name__}")

    return np.array(json.dumps(obj, default=default))


def decode_json(a: np.ndarray) -> Any:
    """The inverse of :func:`encode_json` (ndarrays come back as ndarrays)."""

    def hook(d: dict) -> Any:
        return np.array(d["__ndarray__"]) if set(d) == {"__ndarray__"} else d

    return json.loads(str(a), object_hook=hook)


def _v1_to_v2(kind: str, arrays: Arrays) -> Arrays:
    if kind in ("DescriptorSystem", "PolytopicSystem", "PIObserver") and "k" in arrays:
        arrays["offset"] = arrays.pop("k")
    return arrays


#: ``_UPGRADES[v]`` turns the arrays of a version-``v`` file into those of version ``v + 1``.
_UPGRADES: dict[int, Callable[[str, Arrays], Arrays]] = {1: _v1_to_v2}


def save(obj: Any, path: str | Path) -> None:
    """Saves ``obj`` (a PIObserver, DescriptorSystem, PolytopicSystem or SimulationResult) to
    ``path`` (``.npz``), atomically.

    Parameters
    ----------
    obj : PIObserver, DescriptorSystem, PolytopicSystem or SimulationResult
        What to save.
    path : str or Path
        File to write (written to a temporary file first, then renamed).

    Examples
    --------
    >>> import tempfile, os, numpy as np, puio
    >>> obs = puio.design_observer(puio.examples.paper(), decay=0.3, radius=30.0)
    >>> path = os.path.join(tempfile.mkdtemp(), "observer.npz")
    >>> puio.save(obs, path)
    >>> back = puio.load_observer(path)
    >>> bool(np.array_equal(back.L, obs.L)) and back.decay == obs.decay
    True
    """
    codec = _codec_of(obj)
    payload = codec.to_arrays(obj)
    bad = [name for name in payload if name.startswith("__")]
    if bad:
        raise ArgumentError(f"`obj`: the {codec.kind} codec stores reserved names {bad} (names starting with __)")
    _atomic_write(Path(path), {**_header(codec.kind), **payload})


def _read(path: str | Path) -> tuple[str, Arrays]:
    p = Path(path)
    if not p.is_file():
        raise ArgumentError(f"`path`: no file {str(p)!r}")
    try:
        data = np.load(p, allow_pickle=False)
    except (OSError, ValueError) as exc:
        raise ArgumentError(f"`path`: {str(p)!r} is not a puio .npz file ({exc})") from None
    if not isinstance(data, np.lib.npyio.NpzFile):
        raise ArgumentError(f"`path`: {str(p)!r} is a single .npy array, not a {FORMAT} file")
    with data:
        if "__format__" not in data or str(data["__format__"]) != FORMAT:
            raise ArgumentError(f"`path`: {str(p)!r} is not a {FORMAT} file")
        try:
            version = int(data["__version__"])
            kind = str(data["__kind__"])
        except (KeyError, TypeError, ValueError):
            raise ArgumentError(f"`path`: {str(p)!r} has a damaged {FORMAT} header (version or kind)") from None
        if version > VERSION:
            raise ArgumentError(
                f"`path`: {str(p)!r} has format version {version}, newer than this puio reads ({VERSION}); "
                "upgrade puio to load it"
            )
        if version < 1:
            raise ArgumentError(f"`path`: {str(p)!r} has format version {version}; versions start at 1")
        arrays = {name: data[name] for name in data.files if not name.startswith("__")}
    for v in range(version, VERSION):
        arrays = _UPGRADES[v](kind, arrays)
    return kind, arrays


def _decode(kind: str, arrays: Arrays, path: str | Path) -> Any:
    if kind not in _BY_KIND:
        raise ArgumentError(
            f"`path`: {str(path)!r} holds an unknown kind {kind!r} (known: {', '.join(sorted(_BY_KIND))})"
        )
    try:
        return _BY_KIND[kind].from_arrays(arrays)
    except KeyError as exc:
        raise ArgumentError(f"`path`: {str(path)!r} is a {kind} file without the array {exc}") from None


def load(path: str | Path) -> Any:
    """Loads what :func:`save` wrote: a PIObserver, DescriptorSystem, PolytopicSystem or
    SimulationResult (checks the format name and version; older versions are upgraded).

    Parameters
    ----------
    path : str or Path
        File written by :func:`save`.
    """
    return _decode(*_read(path), path)


def load_observer(path: str | Path) -> Any:
    """Loads a :class:`PIObserver` saved with :func:`save` or :meth:`PIObserver.save`.

    Parameters
    ----------
    path : str or Path
        File written by :func:`save`.
    """
    kind, arrays = _read(path)
    if kind != "PIObserver":
        raise ArgumentError(f"`path` holds a {kind}, not a PIObserver")
    return _decode(kind, arrays, path)
