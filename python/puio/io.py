"""Saving and loading: designed observers, systems and simulation results, in numpy's open ``.npz``
format with a format name and version, written atomically (a temporary file in the same folder,
flushed to disk, then renamed over the target: an interruption never leaves a half-written file).

Arrays round-trip bit for bit. Load with :func:`load` (any kind) or :func:`load_observer`.
"""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from .descriptor import DescriptorSystem
from .errors import ArgumentError
from .observer import Guarantees, PIObserver
from .polytopic import MultilinearScheduler, PolytopicSystem
from .result import SimulationResult

__all__ = ["save", "load", "load_observer", "FORMAT", "VERSION"]

FORMAT = "puio-npz"
VERSION = 1


def _atomic_write(path: Path, arrays: dict[str, np.ndarray]) -> None:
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


def _header(kind: str) -> dict[str, np.ndarray]:
    return {"__format__": np.array(FORMAT), "__version__": np.array(VERSION), "__kind__": np.array(kind)}


def _json(obj: Any) -> np.ndarray:
    def default(o: Any) -> Any:
        if isinstance(o, np.ndarray):
            return {"__ndarray__": o.tolist()}
        if isinstance(o, (np.floating, np.integer, np.bool_)):
            return o.item()
        raise TypeError(f"cannot store {type(o).__name__}")

    return np.array(json.dumps(obj, default=default))


def _unjson(a: np.ndarray) -> Any:
    def hook(d: dict) -> Any:
        return np.array(d["__ndarray__"]) if set(d) == {"__ndarray__"} else d

    return json.loads(str(a), object_hook=hook)


def _scheduler_arrays(s: MultilinearScheduler | None, prefix: str) -> dict[str, np.ndarray]:
    if s is None:
        return {}
    return {
        f"{prefix}points": s.points,
        f"{prefix}signals": np.array([f"{k}:{i}" for k, i in s.signals]),
        f"{prefix}offset": s.offset,
    }


def _scheduler(data: Any, prefix: str) -> MultilinearScheduler | None:
    if f"{prefix}points" not in data:
        return None
    signals = [(str(v).split(":")[0], int(str(v).split(":")[1])) for v in data[f"{prefix}signals"]]
    return MultilinearScheduler(data[f"{prefix}points"], signals, data[f"{prefix}offset"])


def save(obj: PIObserver | DescriptorSystem | PolytopicSystem | SimulationResult, path: str | Path) -> None:
    """Saves ``obj`` to ``path`` (``.npz``), atomically.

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
    if isinstance(obj, PIObserver):
        g = obj.guarantees
        arrays = {
            **_header("PIObserver"),
            **{k: getattr(obj, k) for k in ("U", "M", "N", "G", "L", "H", "Phi", "K", "P", "k", "E", "C")},
            "g_decay": np.array(g.decay),
            "g_radius": np.array(g.radius),
            "g_spectral_abscissa": g.spectral_abscissa,
            "g_max_modulus": g.max_modulus,
            "g_gain_norm": g.gain_norm,
            "requested": _json(obj.requested),
            "design_time": np.array(obj.design_time),
            **_scheduler_arrays(obj.scheduler, "sched_"),
        }
    elif isinstance(obj, PolytopicSystem):
        arrays = {
            **_header("PolytopicSystem"),
            **{k: getattr(obj, k) for k in ("E", "C", "A", "B", "R", "k")},
            **_scheduler_arrays(obj.scheduler, "sched_"),
            "metadata": _json(getattr(obj, "metadata", None)),
        }
    elif isinstance(obj, DescriptorSystem):
        arrays = {
            **_header("DescriptorSystem"),
            **{k: getattr(obj, k) for k in ("E", "A", "B", "R", "C", "k")},
            "metadata": _json(getattr(obj, "metadata", None)),
        }
    elif isinstance(obj, SimulationResult):
        arrays = {**_header("SimulationResult"), "info": _json(obj.info)}
        for k in ("t", "x", "y", "u", "d", "xhat", "dhat", "weights"):
            v = getattr(obj, k)
            if v is not None:
                arrays[k] = v
    else:
        raise ArgumentError(
            "`obj` must be a PIObserver, DescriptorSystem, PolytopicSystem or SimulationResult, "
            f"got {type(obj).__name__}"
        )
    _atomic_write(Path(path), arrays)


def load(path: str | Path) -> PIObserver | DescriptorSystem | PolytopicSystem | SimulationResult:
    """Loads what :func:`save` wrote (checks the format name and version).

    Parameters
    ----------
    path : str or Path
        File written by :func:`save`.
    """
    p = Path(path)
    if not p.is_file():
        raise ArgumentError(f"`path`: no file {str(p)!r}")
    try:
        data = np.load(p, allow_pickle=False)
    except (OSError, ValueError) as exc:
        raise ArgumentError(f"`path`: {str(p)!r} is not a puio .npz file ({exc})") from None
    with data:
        if "__format__" not in data or str(data["__format__"]) != FORMAT:
            raise ArgumentError(f"`path`: {str(p)!r} is not a {FORMAT} file")
        version = int(data["__version__"])
        if version > VERSION:
            raise ArgumentError(f"`path`: format version {version} is newer than this puio reads ({VERSION})")
        kind = str(data["__kind__"])
        if kind == "PIObserver":
            g = Guarantees(
                decay=float(data["g_decay"]),
                radius=float(data["g_radius"]),
                spectral_abscissa=data["g_spectral_abscissa"],
                max_modulus=data["g_max_modulus"],
                gain_norm=data["g_gain_norm"],
            )
            return PIObserver(
                **{k: data[k] for k in ("U", "M", "N", "G", "L", "H", "Phi", "K", "P", "k", "E", "C")},
                scheduler=_scheduler(data, "sched_"),
                guarantees=g,
                requested=_unjson(data["requested"]),
                design_time=float(data["design_time"]),
            )
        if kind == "PolytopicSystem":
            sys_ = PolytopicSystem(
                data["E"], data["C"], data["A"], data["B"], data["R"], data["k"], _scheduler(data, "sched_")
            )
            meta = _unjson(data["metadata"])
            if meta is not None:
                sys_.metadata = meta
            return sys_
        if kind == "DescriptorSystem":
            sys1 = DescriptorSystem(data["E"], data["A"], data["B"], data["R"], data["C"], data["k"])
            meta = _unjson(data["metadata"])
            if meta is not None:
                sys1.metadata = meta
            return sys1
        if kind == "SimulationResult":
            fields: dict[str, Any] = {
                k: (data[k] if k in data else None) for k in ("t", "x", "y", "u", "d", "xhat", "dhat", "weights")
            }
            return SimulationResult(**fields, info=_unjson(data["info"]))
    raise ArgumentError(f"`path`: unknown kind {kind!r}")


def load_observer(path: str | Path) -> PIObserver:
    """Loads a :class:`PIObserver` saved with :func:`save` or :meth:`PIObserver.save`.

    Parameters
    ----------
    path : str or Path
        File written by :func:`save`.
    """
    obj = load(path)
    if not isinstance(obj, PIObserver):
        raise ArgumentError(f"`path` holds a {type(obj).__name__}, not a PIObserver")
    return obj
