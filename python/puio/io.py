"""Saving and loading: designed observers, systems and simulation results, in numpy's open ``.npz``
format with a format name and version, written atomically (a temporary file in the same folder,
flushed to disk, then renamed over the target: an interruption never leaves a half-written file).

Arrays round-trip bit for bit. Load with :func:`load` (any kind) or :func:`load_observer`.

This module knows no puio class: each savable class registers itself with :func:`register` at the
bottom of its own module, or of its file-format module (the observers: ``puio.observers.pi_file``,
``puio.observers.nonlinear_file``); ``kind`` is the name stored in the file, ``to_arrays`` gives the
arrays to store, ``from_arrays`` rebuilds the object from them and ``verify`` re-runs what made it,
so that ``save`` and ``load`` find it; it inherits its ``save`` method from :class:`Saveable`.
Files may be signed (``key``: HMAC-SHA256, :mod:`puio._util.signing`).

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
import zipfile
import zlib
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ._util import signing
from ._util.files import atomic_open
from ._util.validate import as_array, integer, real
from .errors import ArgumentError, PuioError

__all__ = [
    "save",
    "load",
    "load_observer",
    "register",
    "arrays_of",
    "from_arrays",
    "Saveable",
    "encode_json",
    "decode_json",
    "FORMAT",
    "VERSION",
    "MAX_BYTES",
]

FORMAT = "puio-npz"
VERSION = 2

Arrays = dict[str, np.ndarray]


@dataclass(frozen=True)
class _Codec:
    kind: str
    cls: type
    to_arrays: Callable[[Any], Arrays]
    from_arrays: Callable[[Stored], Any]
    verify: Callable[[Any], None] | None = None


_BY_KIND: dict[str, _Codec] = {}
_BY_CLASS: dict[type, _Codec] = {}


def register(
    kind: str,
    cls: type,
    to_arrays: Callable[[Any], Arrays],
    from_arrays: Callable[[Stored], Any],
    verify: Callable[[Any], None] | None = None,
) -> None:
    """Makes ``cls`` savable with :func:`save` and loadable with :func:`load` under the name ``kind``.

    ``to_arrays(obj)`` returns the arrays to store (names must not start with ``__``, which the file
    header uses); ``from_arrays(arrays)`` rebuilds the object from them, in the current format
    (older files are upgraded before it is called). ``verify(obj)``, optional, re-runs what the
    object was made by and raises when the result differs (``load(..., verify=True)``).
    """
    if not isinstance(kind, str) or not kind:
        raise ArgumentError(f"`kind` must be a non-empty string, got {kind!r}")
    if not isinstance(cls, type):
        raise ArgumentError(f"`cls` must be a class, got {cls!r}")
    if not (callable(to_arrays) and callable(from_arrays)) or (verify is not None and not callable(verify)):
        raise ArgumentError("`to_arrays`, `from_arrays` (and `verify`, when given) must be callables")
    if kind in _BY_KIND and _BY_KIND[kind].cls is not cls:
        raise ArgumentError(f"`kind`: {kind!r} is already registered for {_BY_KIND[kind].cls.__name__}")
    codec = _Codec(kind, cls, to_arrays, from_arrays, verify)
    _BY_KIND[kind] = codec
    _BY_CLASS[cls] = codec


def _codec_of(obj: Any) -> _Codec:
    for klass in type(obj).__mro__:
        if klass in _BY_CLASS:
            return _BY_CLASS[klass]
    raise ArgumentError(f"`obj` must be one of {', '.join(sorted(_BY_KIND))}, got {type(obj).__name__}")


def arrays_of(obj: Any) -> tuple[str, Arrays]:
    """The kind and the arrays :func:`save` would store for ``obj`` (without the file header), for
    a class that stores another savable object inside its own file.

    Parameters
    ----------
    obj : object
        An object of a registered class.
    """
    codec = _codec_of(obj)
    return codec.kind, codec.to_arrays(obj)


def from_arrays(kind: str, arrays: Stored) -> Any:
    """The object of the registered ``kind`` rebuilt from its ``arrays`` (what :func:`arrays_of`
    gave, checked as :func:`load` checks them).

    Parameters
    ----------
    kind : str
        A registered kind, e.g. ``"NonlinearObserver"``.
    arrays : Stored
        Its arrays.
    """
    if kind not in _BY_KIND:
        raise ArgumentError(f"unknown kind {kind!r:.60}; known: {sorted(_BY_KIND)}")
    return _BY_KIND[kind].from_arrays(arrays)


def check_redesign(stored: Any, again: Any, names: tuple[str, ...]) -> None:
    """The ``verify`` step of a codec: ``stored``'s arrays ``names`` equal (to 1e-6 relative) those of
    ``again``, the design its recipe gives again; an :class:`~puio.errors.ArgumentError` names the first
    that differs."""
    for name in names:
        a, b = getattr(stored, name), getattr(again, name)
        scale = max(float(np.abs(b).max(initial=0.0)), 1e-300)
        if a.shape != b.shape or float(np.abs(a - b).max(initial=0.0)) > 1e-6 * scale:
            raise ArgumentError(
                f"`verify`: the stored {name} is not what the stored design recipe gives again "
                "(the gains come from another design, or the file was altered)"
            )


def _path_arg(path: Any) -> Path:
    if not isinstance(path, (str, os.PathLike)) or isinstance(os.fspath(path), bytes):
        raise ArgumentError(f"`path` must be a str or Path, got {type(path).__name__}")
    return Path(path)


def _atomic_write(path: Path, arrays: Arrays) -> None:
    path = _path_arg(path)
    if path.suffix != ".npz":
        raise ArgumentError(f"`path` must end in .npz, got {str(path)!r}")
    with atomic_open(path, name="path") as fh:
        np.savez(fh, **arrays)  # type: ignore[arg-type]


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


def decode_json(a: np.ndarray | str) -> Any:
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


def save(obj: Any, path: str | Path, *, key: bytes | str | None = None) -> None:
    """Saves ``obj`` (any registered class: an observer, a system or a SimulationResult) to
    ``path`` (``.npz``), atomically.

    Parameters
    ----------
    obj : PIObserver, NonlinearObserver, DescriptorSystem, PolytopicSystem or SimulationResult
        What to save.
    path : str or Path
        File to write (written to a temporary file first, then renamed).
    key : bytes or str, optional
        Sign the file with HMAC-SHA256 under this key (at least 16 bytes; a str is taken as UTF-8):
        ``load(path, key=key)`` then refuses any change to it. The key is not stored.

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
    path = _path_arg(path)
    secret = None if key is None else signing.check_key(key)
    payload = codec.to_arrays(obj)
    bad = [name for name in payload if name.startswith("__")]
    if bad:
        raise ArgumentError(f"`obj`: the {codec.kind} codec stores reserved names {bad} (names starting with __)")
    arrays = {**_header(codec.kind), **payload}
    if secret is not None:
        arrays[signing.TAG] = signing.sign(secret, {k: np.asarray(v) for k, v in arrays.items()})
    _atomic_write(Path(path), arrays)


class Saveable:
    """The ``save`` method of every savable class (each also registers itself with :func:`register`)."""

    def save(self, path: str | Path, *, key: bytes | str | None = None) -> None:
        """Saves this object to ``path`` (``.npz``, atomic); load it with :func:`puio.load`.

        The same as :func:`puio.save` ``(self, path, key=key)``.

        Parameters
        ----------
        path : str or Path
            File to write (must end in ``.npz``; written to a temporary file first, then renamed).
        key : bytes or str, optional
            Sign the file with HMAC-SHA256 under this key (not stored in the file).
        """
        save(self, path, key=key)


#: Largest total size, in bytes, of the arrays of one file that :func:`load` inflates (1 GiB);
#: pass ``max_bytes`` to load larger files. Checked in the zip directory and in each array's
#: ``.npy`` header before anything is read.
MAX_BYTES = 2**30
#: Largest number of arrays in one file.
MAX_ARRAYS = 10_000
#: The dtype kinds a file may hold: floats (float32 and other widths converted to float64 where a
#: real array is expected), signed/unsigned integers, booleans and unicode strings (header, JSON).
_KINDS = "fiubU"


class MissingArrayError(ArgumentError, KeyError):
    """A file lacks an array its class needs (also a ``KeyError``, for codecs that look keys up)."""

    __str__ = Exception.__str__  # the message, not KeyError's repr of it


class Stored(Mapping[str, np.ndarray]):
    """The arrays of a file, as given to the ``from_arrays`` of a codec: a missing key, and an array
    of the wrong kind, shape or value, is an :class:`~puio.ArgumentError` naming the key (and
    :func:`load` adds the file)."""

    def __init__(self, arrays: Mapping[str, np.ndarray]) -> None:
        self._arrays = dict(arrays)

    def __getitem__(self, key: str) -> np.ndarray:
        try:
            return self._arrays[key]
        except KeyError:
            raise MissingArrayError(f"the array {key!r} is missing") from None

    def __contains__(self, key: object) -> bool:
        return key in self._arrays

    def get(self, key: str, default: Any = None) -> Any:
        return self._arrays.get(key, default)

    def __iter__(self) -> Any:
        return iter(self._arrays)

    def __len__(self) -> int:
        return len(self._arrays)

    def real(self, key: str, **kw: Any) -> np.ndarray:
        """The array ``key`` as finite float64 (float32 and integers converted), checked like
        :func:`puio._util.validate.as_array` (``ndim``, ``shape``, ``allow_empty``)."""
        a = self[key]
        if a.dtype.kind not in "fiu":
            raise ArgumentError(f"the array {key!r} must hold real numbers, got dtype {a.dtype}")
        return as_array(key, a, **kw)

    def number(self, key: str) -> float:
        """The 0-d array ``key`` as a finite float."""
        return real(key, self.real(key, ndim=0, allow_empty=True))

    def text(self, key: str) -> str:
        """The 0-d string array ``key``."""
        a = self[key]
        if a.dtype.kind != "U" or a.ndim != 0:
            raise ArgumentError(f"the array {key!r} must be a single string, got dtype {a.dtype} and shape {a.shape}")
        return str(a)

    def json(self, key: str) -> Any:
        """The JSON text stored in ``key`` by :func:`encode_json`, decoded."""
        text = self.text(key)
        try:
            return decode_json(text)
        except (ValueError, RecursionError) as exc:
            raise ArgumentError(f"the array {key!r} is not valid JSON ({type(exc).__name__})") from None


def _where(p: Path) -> str:
    return f"`path`: {str(p)!r}"


def _read_members(p: Path, max_bytes: int) -> dict[str, np.ndarray]:
    """The arrays of the zip ``p``, after checking the sizes declared in the zip directory and in
    each ``.npy`` header against ``max_bytes`` and the dtypes against :data:`_KINDS`."""
    fmt = np.lib.format
    arrays: dict[str, np.ndarray] = {}
    with zipfile.ZipFile(p) as zf:
        infos = zf.infolist()
        if len(infos) > MAX_ARRAYS:
            raise ArgumentError(f"{_where(p)} holds {len(infos)} arrays, more than {MAX_ARRAYS}")
        total = sum(i.file_size for i in infos)
        if total > max_bytes:
            raise ArgumentError(
                f"{_where(p)} inflates to {total / 2**20:.1f} MiB, more than the limit of {max_bytes / 2**20:.0f} MiB "
                "(pass `max_bytes` to load larger files)"
            )
        for info in infos:
            if not info.filename.endswith(".npy") or info.is_dir():
                raise ArgumentError(f"{_where(p)} holds {info.filename!r}, which is not a .npy array")
            key = info.filename[: -len(".npy")]
            if key in arrays:
                raise ArgumentError(f"{_where(p)} holds the array {key!r} twice")
            with zf.open(info) as fh:
                version = fmt.read_magic(fh)
                if version == (1, 0):
                    shape, fortran, dtype = fmt.read_array_header_1_0(fh)
                elif version == (2, 0):
                    shape, fortran, dtype = fmt.read_array_header_2_0(fh)
                else:
                    raise ArgumentError(f"{_where(p)}: the array {key!r} has .npy format {version}, not 1.0 or 2.0")
                if dtype.hasobject or dtype.names is not None or dtype.kind not in _KINDS or dtype.subdtype:
                    raise ArgumentError(
                        f"{_where(p)}: the array {key!r} has dtype {dtype}; puio files hold only real numbers, "
                        "integers, booleans and strings"
                    )
                nbytes = int(np.prod([int(s) for s in shape], dtype=object)) * dtype.itemsize
                if nbytes > info.file_size or nbytes > max_bytes:
                    raise ArgumentError(
                        f"{_where(p)}: the header of array {key!r} declares shape {shape} ({nbytes:.3g} bytes) but the "
                        f"file holds {info.file_size} bytes for it (limit {max_bytes})"
                    )
                fh.seek(0)
                arrays[key] = fmt.read_array(fh, allow_pickle=False)
                if fh.read(1):  # reading to the end also makes zipfile check the CRC of the member
                    raise ArgumentError(f"{_where(p)}: the array {key!r} is followed by bytes that are not part of it")
    return arrays


def _read(path: str | Path, max_bytes: int = MAX_BYTES, key: bytes | None = None) -> tuple[str, Arrays]:
    p = _path_arg(path)
    if not p.is_file():
        raise ArgumentError(f"`path`: no file {str(p)!r}")
    if not zipfile.is_zipfile(p):
        raise ArgumentError(f"{_where(p)} is not a {FORMAT} file (not a .npz zip archive)")
    try:
        data = _read_members(p, max_bytes)
    except PuioError:
        raise
    except (OSError, ValueError, EOFError, zipfile.BadZipFile, NotImplementedError, zlib.error, MemoryError) as exc:
        raise ArgumentError(f"{_where(p)} is damaged or not a {FORMAT} file ({type(exc).__name__}: {exc})") from None
    if key is not None:  # before anything in the file is interpreted
        signing.verify(key, data, _where(p))
    head = Stored(data)
    try:
        if head.text("__format__") != FORMAT:
            raise ArgumentError(f"`__format__` is {head.text('__format__')!r:.40}, not {FORMAT!r}")
        v = head["__version__"]
        if v.ndim != 0 or v.dtype.kind not in "iu":
            raise ArgumentError(f"`__version__` must be one integer, got dtype {v.dtype} and shape {v.shape}")
        version = int(v)
        kind = head.text("__kind__")
    except ArgumentError as exc:
        raise ArgumentError(f"{_where(p)} is not a {FORMAT} file or its header is damaged: {exc}") from None
    if version > VERSION:
        raise ArgumentError(
            f"{_where(p)} has format version {version}, newer than this puio reads ({VERSION}); upgrade puio to load it"
        )
    if version < 1:
        raise ArgumentError(f"{_where(p)} has format version {version}; versions start at 1")
    arrays = {name: a for name, a in data.items() if not name.startswith("__")}
    for v_ in range(version, VERSION):
        arrays = _UPGRADES[v_](kind, arrays)
    return kind, arrays


def _decode(kind: str, arrays: Arrays, path: str | Path, verify: bool = False) -> Any:
    where = _where(Path(path))
    if kind not in _BY_KIND:
        raise ArgumentError(f"{where} holds an unknown kind {kind!r:.60} (known: {', '.join(sorted(_BY_KIND))})")
    codec = _BY_KIND[kind]
    if verify and codec.verify is None:
        raise ArgumentError(f"`verify`: a {kind} file holds no design to re-run; sign it (`key`) instead")
    try:
        obj = codec.from_arrays(Stored(arrays))
        if verify:
            codec.verify(obj)  # type: ignore[misc]
        return obj
    except MissingArrayError as exc:
        raise ArgumentError(f"{where} (a {kind} file): {exc}") from None
    except PuioError as exc:  # keep the class (DimensionError, DesignError, ...), add the file
        raise type(exc)(f"{where} (a {kind} file): {exc}") from None
    except (Exception, RecursionError) as exc:  # a damaged file must not give a raw error
        raise ArgumentError(f"{where} (a {kind} file) is damaged: {type(exc).__name__}: {exc}") from None


def _max_bytes(max_bytes: Any) -> int:
    return integer("max_bytes", max_bytes, minimum=0)


def _flag(name: str, value: Any) -> bool:
    if not isinstance(value, (bool, np.bool_)):
        raise ArgumentError(f"`{name}` must be True or False, got {value!r:.60}")
    return bool(value)


def load(path: str | Path, *, max_bytes: int = MAX_BYTES, key: bytes | str | None = None, verify: bool = False) -> Any:
    """Loads what :func:`save` wrote: a PIObserver, NonlinearObserver, DescriptorSystem,
    PolytopicSystem or SimulationResult (checks the format name and version; older versions are
    upgraded).

    Nothing in the file is trusted (what a loaded file guarantees, and what only ``verify`` or
    ``key`` do, is in the docs, "What a saved file guarantees"): the sizes in the zip directory and
    in every array header are checked against ``max_bytes`` before anything is inflated, every
    array against the dtype, shape and finiteness its class needs, and every stored quantity of an
    observer that follows from others is derived again and compared (a file that differs is
    refused). Every failure is an :class:`~puio.ArgumentError` (or :class:`~puio.DimensionError`)
    naming the file and the array.

    Parameters
    ----------
    path : str or Path
        File written by :func:`save`.
    max_bytes : int
        Largest total size of the arrays, inflated, in bytes (default :data:`MAX_BYTES`, 1 GiB).
    key : bytes or str, optional
        The key the file was signed with (``save(..., key=...)``): a file without a signature, or
        with one that does not match, is refused before anything in it is read.
    verify : bool
        Also re-run the observer's stored design recipe and refuse the file unless it gives the
        stored gains (bounded: a design estimated to cost more than the stated limit is refused
        before it starts).
    """
    secret = None if key is None else signing.check_key(key)
    return _decode(*_read(path, _max_bytes(max_bytes), secret), path, _flag("verify", verify))


def load_observer(
    path: str | Path, *, max_bytes: int = MAX_BYTES, key: bytes | str | None = None, verify: bool = False
) -> Any:
    """Loads a :class:`PIObserver` saved with :func:`save` or :meth:`PIObserver.save` (checked as
    :func:`load` does).

    Parameters
    ----------
    path : str or Path
        File written by :func:`save`.
    max_bytes : int
        Largest total size of the arrays, inflated, in bytes (default :data:`MAX_BYTES`, 1 GiB).
    key : bytes or str, optional
        The key the file was signed with, as for :func:`load`.
    verify : bool
        Re-run the stored design recipe, as for :func:`load`.
    """
    secret = None if key is None else signing.check_key(key)
    kind, arrays = _read(path, _max_bytes(max_bytes), secret)
    if kind != "PIObserver":
        raise ArgumentError(f"`path` holds a {kind}, not a PIObserver")
    return _decode(kind, arrays, path, _flag("verify", verify))
