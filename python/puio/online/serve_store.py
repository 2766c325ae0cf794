"""The local store of ``puio serve`` (:class:`Store`): every sample the service read and every
estimate it made, in one SQLite file (the standard library's :mod:`sqlite3`), so that no estimate is
lost while the OPC UA server is away and a restarted service can replay the samples after its last
checkpoint.

Tables: ``meta`` (``origin``: the source timestamp that is minute 0 of the estimator's time axis),
``samples`` (time in minutes, the source timestamp, ``u``, ``y`` as JSON with ``null`` for a missing
reading, the flags the service set) and ``estimates`` (time, timestamp, ``dhat``, ``dhat_std``,
``xhat``, ``xhat_std``, flags, and whether it was written to the server).
"""

from __future__ import annotations

import datetime as _dt
import json
import logging
import math
import sqlite3
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, NamedTuple, TypeVar

import numpy as np

from ..errors import ArgumentError, PuioError

__all__ = ["Store", "StoredSample", "StoreError"]

log = logging.getLogger("puio.serve")
_T = TypeVar("_T")


class StoreError(PuioError):
    """The store failed (locked, full, unreadable) for longer than the service retries it."""


_SCHEMA = """
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS samples (
    t REAL PRIMARY KEY, stamp TEXT NOT NULL, u TEXT NOT NULL, y TEXT NOT NULL, flags INTEGER NOT NULL);
CREATE TABLE IF NOT EXISTS estimates (
    t REAL PRIMARY KEY, stamp TEXT NOT NULL, dhat TEXT NOT NULL, dhat_std TEXT, xhat TEXT NOT NULL,
    xhat_std TEXT, flags INTEGER NOT NULL, written INTEGER NOT NULL DEFAULT 0);
"""


def _dump(a: Any) -> str | None:
    if a is None:
        return None
    return json.dumps([None if not math.isfinite(v) else float(v) for v in np.ravel(a)])


def _load(text: str | None) -> Any:
    if text is None:
        return None
    return np.array([np.nan if v is None else v for v in json.loads(text)], dtype=float)


class StoredSample(NamedTuple):
    """A stored sample: time (minutes), source timestamp, inputs, readings (NaN: missing), flags."""

    t: float
    stamp: _dt.datetime
    u: np.ndarray
    y: np.ndarray
    flags: int


class Store:
    """The SQLite store of one service (one file, one writer).

    Parameters
    ----------
    path : str or Path
        The SQLite file (created with its tables when missing; its folder must exist).
    retry : float
        Seconds a write is retried while the file is locked or failing (waits doubling from
        0.05 s up to 2 s); then :class:`StoreError`.
    create : bool
        False: refuse a file that does not exist (for checking only).
    """

    def __init__(self, path: str | Path, *, retry: float = 60.0, create: bool = True) -> None:
        p = Path(path)
        if not p.parent.is_dir():
            raise ArgumentError(f"[estimator] store: folder {str(p.parent)!r} does not exist")
        self.retry = float(retry)
        try:
            if not create and not p.is_file():
                raise sqlite3.OperationalError("no such file")
            self._db = sqlite3.connect(str(p), isolation_level=None, check_same_thread=False, timeout=1.0)
            self._db.execute("PRAGMA journal_mode=WAL")
            self._db.execute("PRAGMA synchronous=NORMAL")
            self._db.executescript(_SCHEMA)
            row = self._db.execute("PRAGMA quick_check").fetchone()
            if row is None or row[0] != "ok":
                raise sqlite3.DatabaseError(f"quick_check: {row}")
        except sqlite3.Error as exc:
            raise ArgumentError(f"[estimator] store: {str(p)!r} is not a usable SQLite file ({exc})") from None
        self.path = p

    def _retried(self, what: str, job: Callable[[], _T]) -> _T:
        """Runs ``job``, again with a backoff while SQLite fails, for ``retry`` seconds at most."""
        start, wait, warned = time.monotonic(), 0.05, False
        while True:
            try:
                return job()
            except sqlite3.Error as exc:
                spent = time.monotonic() - start
                if spent >= self.retry:
                    raise StoreError(
                        f"[estimator] store: {str(self.path)!r}: {what} failed for {spent:.0f} s ({exc})"
                    ) from None
                if not warned:
                    log.warning("store %s: %s failed (%s); retrying for up to %g s", self.path, what, exc, self.retry)
                    warned = True
                time.sleep(min(wait, max(self.retry - spent, 0.0)))
                wait = min(2 * wait, 2.0)

    def close(self) -> None:
        self._db.close()

    # --- the time axis -----------------------------------------------------------------------
    def origin(self) -> _dt.datetime | None:
        """The source timestamp of minute 0 (None before the first sample)."""
        row = self._db.execute("SELECT value FROM meta WHERE key = 'origin'").fetchone()
        return None if row is None else _dt.datetime.fromisoformat(row[0])

    def set_origin(self, stamp: _dt.datetime) -> None:
        self.set_meta("origin", stamp.isoformat())

    def get_meta(self, key: str) -> str | None:
        """A value of the ``meta`` table (None when absent)."""
        row = self._db.execute("SELECT value FROM meta WHERE key = ?", (key,)).fetchone()
        return None if row is None else str(row[0])

    def set_meta(self, key: str, value: str) -> None:
        """Sets a value of the ``meta`` table (retried while the file is locked)."""
        self._retried(
            f"setting {key}", lambda: self._db.execute("INSERT OR REPLACE INTO meta VALUES (?, ?)", (key, value))
        )

    # --- samples and estimates ---------------------------------------------------------------
    def add(self, t: float, stamp: _dt.datetime, u: Any, y: Any, flags: int, est: Any) -> None:
        """Stores a sample and its estimate (one transaction)."""
        s = stamp.isoformat()
        row = (t, s, _dump(est.dhat), _dump(est.dhat_std), _dump(est.xhat), _dump(est.xhat_std), int(est.flags))

        def job() -> None:
            with self._db:
                self._db.execute("BEGIN")
                self._db.execute(
                    "INSERT OR REPLACE INTO samples VALUES (?, ?, ?, ?, ?)", (t, s, _dump(u), _dump(y), int(flags))
                )
                self._db.execute("INSERT OR REPLACE INTO estimates VALUES (?, ?, ?, ?, ?, ?, ?, 0)", row)

        self._retried("storing a sample", job)

    def mark_written(self, ts: list[float]) -> None:
        """Marks the estimates at the times ``ts`` as written to the server."""

        def job() -> None:
            with self._db:
                self._db.execute("BEGIN")
                self._db.executemany("UPDATE estimates SET written = 1 WHERE t = ?", [(t,) for t in ts])

        self._retried("marking estimates written", job)

    def samples(self, after: float = -math.inf) -> list[StoredSample]:
        """The stored samples after the time ``after`` (minutes), in time order."""
        rows = self._db.execute("SELECT t, stamp, u, y, flags FROM samples WHERE t > ? ORDER BY t", (after,))
        return [
            StoredSample(float(t), _dt.datetime.fromisoformat(s), _load(u), _load(y), int(f)) for t, s, u, y, f in rows
        ]

    def last_time(self) -> float | None:
        row = self._db.execute("SELECT max(t) FROM samples").fetchone()
        return None if row[0] is None else float(row[0])

    def unwritten(self, limit: int = 1000) -> list[tuple[float, _dt.datetime, dict[str, Any]]]:
        """The last ``limit`` estimates not yet written, oldest first, as ``(t, stamp, fields)``."""
        rows = self._db.execute(
            "SELECT t, stamp, dhat, dhat_std, xhat, xhat_std, flags FROM estimates WHERE written = 0 "
            "ORDER BY t DESC LIMIT ?",
            (limit,),
        ).fetchall()
        out = []
        for t, s, d, ds, x, xs, f in reversed(rows):
            fields = dict(dhat=_load(d), dhat_std=_load(ds), xhat=_load(x), xhat_std=_load(xs), flags=int(f))
            out.append((float(t), _dt.datetime.fromisoformat(s), fields))
        return out

    def estimates(self) -> dict[str, np.ndarray]:
        """Every stored estimate as arrays: ``t``, ``dhat``, ``dhat_std``, ``xhat``, ``xhat_std``, ``flags``,
        ``written`` (rows in time order; a std column is NaN where none was stated)."""
        rows = self._db.execute(
            "SELECT t, dhat, dhat_std, xhat, xhat_std, flags, written FROM estimates ORDER BY t"
        ).fetchall()
        out: dict[str, np.ndarray] = {"t": np.array([r[0] for r in rows], dtype=float)}
        for i, name in enumerate(("dhat", "dhat_std", "xhat", "xhat_std"), start=1):
            vals = [_load(r[i]) for r in rows]
            width = max((v.size for v in vals if v is not None), default=0)
            out[name] = np.array([np.full(width, np.nan) if v is None else v for v in vals]).reshape(len(rows), width)
        out["flags"] = np.array([r[5] for r in rows], dtype=np.int64)
        out["written"] = np.array([r[6] for r in rows], dtype=bool)
        return out
