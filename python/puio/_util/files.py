"""Writing files safely: one atomic-write helper for :func:`puio.save`, ``puio reproduce`` and
``puio scale``.

Every file is written to a temporary file in the target's folder, flushed to disk, then renamed
over the target (``os.replace``), so a reader sees the old file or the new one, never half of one.

- The temporary file is named ``.NAME.puio-tmp-<pid>-<n>``; it is removed on every path Python
  sees (an exception, Ctrl-C). One left by a process that was killed (``kill -9``, power loss) is
  removed by the next write of the same ``NAME`` once its process is gone or it is older than
  :data:`STALE_AFTER_S`.
- The temporary file is created with ``O_EXCL | O_NOFOLLOW`` and mode ``0o666`` minus the umask,
  so a new file's mode follows the umask; when the target exists as a regular file its mode is
  kept (an existing ``0644`` file stays ``0644``).
- No symlink is followed: when the target is a symbolic link, the link itself is replaced by the
  new regular file (the file the link pointed to is not touched).
"""

from __future__ import annotations

import contextlib
import itertools
import os
import stat
import time
from collections.abc import Iterator
from pathlib import Path
from typing import IO, Any

from ..errors import ArgumentError

__all__ = [
    "atomic_open",
    "atomic_write_text",
    "output_folder",
    "save_figure",
    "sweep_stale",
    "STALE_AFTER_S",
    "TMP_MARK",
]

#: A temporary file of a dead write older than this (seconds) is removed even if its pid is alive
#: (the pid may have been reused).
STALE_AFTER_S = 600.0
#: The marker in temporary file names: ``.NAME.puio-tmp-<pid>-<n>``.
TMP_MARK = ".puio-tmp-"

_COUNTER = itertools.count()


def _pid_alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OSError):
        return True  # exists (another user's) or cannot tell: keep it until it is old
    return True


def sweep_stale(folder: Path, name: str, *, now: float | None = None) -> list[str]:
    """Removes the temporary files of earlier writes of ``name`` in ``folder`` whose process is
    gone or that are older than :data:`STALE_AFTER_S`; returns the names removed."""
    prefix = f".{name}{TMP_MARK}"
    now = time.time() if now is None else now
    removed: list[str] = []
    try:
        entries = list(os.scandir(folder))
    except OSError:
        return removed
    for entry in entries:
        if not entry.name.startswith(prefix):
            continue
        pid_text = entry.name[len(prefix) :].split("-", 1)[0]
        try:
            st = entry.stat(follow_symlinks=False)
            pid = int(pid_text)
        except (OSError, ValueError):
            continue
        if pid == os.getpid() and now - st.st_mtime < STALE_AFTER_S:
            continue  # a write of this process (another thread) may be running
        if _pid_alive(pid) and now - st.st_mtime < STALE_AFTER_S:
            continue
        with contextlib.suppress(OSError):
            os.unlink(entry.path)
            removed.append(entry.name)
    return removed


def _cannot(name: str, path: Path, exc: OSError) -> ArgumentError:
    why = exc.strerror or type(exc).__name__
    return ArgumentError(f"`{name}`: cannot write {str(path)!r} ({why})")


@contextlib.contextmanager
def atomic_open(path: str | Path, *, name: str = "path", text: bool = False) -> Iterator[IO[Any]]:
    """A file handle whose content replaces ``path`` atomically when the block ends without an
    exception (the temporary file is removed otherwise). ``name`` is the argument named in errors."""
    path = Path(path)
    folder = path.parent if str(path.parent) else Path(".")
    if not folder.is_dir():
        raise ArgumentError(f"`{name}`: folder {str(folder)!r} does not exist")
    try:
        st = os.lstat(path)
    except FileNotFoundError:
        st = None
    except OSError as exc:
        raise _cannot(name, path, exc) from None
    if st is not None and stat.S_ISDIR(st.st_mode):
        raise ArgumentError(f"`{name}`: {str(path)!r} is a folder, not a file")
    keep_mode = stat.S_IMODE(st.st_mode) if st is not None and stat.S_ISREG(st.st_mode) else None
    sweep_stale(folder, path.name)
    tmp = folder / f".{path.name}{TMP_MARK}{os.getpid()}-{next(_COUNTER)}"
    flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_BINARY", 0)
    try:
        fd = os.open(tmp, flags, 0o666)
    except OSError as exc:
        raise _cannot(name, path, exc) from None
    try:
        if keep_mode is not None:
            os.fchmod(fd, keep_mode)
        fh = os.fdopen(fd, "w", encoding="utf-8", newline="\n") if text else os.fdopen(fd, "wb")
        with fh:
            yield fh
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)  # replaces a symlink at `path` itself, never its target
    except OSError as exc:
        raise _cannot(name, path, exc) from None
    finally:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
    with contextlib.suppress(OSError):  # make the rename durable
        dfd = os.open(folder, os.O_RDONLY)
        try:
            os.fsync(dfd)
        finally:
            os.close(dfd)


def atomic_write_text(path: str | Path, text: str, *, name: str = "path") -> None:
    """Writes ``text`` (UTF-8) to ``path`` with :func:`atomic_open`."""
    with atomic_open(path, name=name, text=True) as fh:
        fh.write(text)


def save_figure(fig: Any, path: str | Path, *, name: str = "path", dpi: int = 120) -> None:
    """Saves the matplotlib figure ``fig`` to ``path`` with :func:`atomic_open` (the format from the
    file's suffix, PNG by default)."""
    fmt = Path(path).suffix.lstrip(".").lower() or "png"
    with atomic_open(path, name=name) as fh:
        fig.savefig(fh, format=fmt, dpi=dpi)


def output_folder(name: str, path: str | Path) -> Path:
    """``path`` as a folder that exists (created with its parents) and can be written to; checked
    before any work so that a bad ``--out`` fails in a second, not after the computation."""
    if not isinstance(path, (str, os.PathLike)) or not str(os.fspath(path)).strip():
        raise ArgumentError(f"`{name}` must name a folder, got {path!r:.60} (use '.' for the current folder)")
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise ArgumentError(f"`{name}`: {str(p)!r} is a file, not a folder")
    try:
        p.mkdir(parents=True, exist_ok=True)
    except FileExistsError:
        raise ArgumentError(f"`{name}`: {str(p)!r} is under a file, not a folder") from None
    except NotADirectoryError:
        raise ArgumentError(f"`{name}`: {str(p)!r} is under a file, not a folder") from None
    except OSError as exc:
        raise ArgumentError(f"`{name}`: cannot create the folder {str(p)!r} ({exc.strerror})") from None
    probe = p / f".puio-probe{TMP_MARK}{os.getpid()}-{next(_COUNTER)}"
    try:
        fd = os.open(probe, os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_NOFOLLOW", 0), 0o600)
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise ArgumentError(f"`{name}`: cannot write in the folder {str(p)!r} ({exc.strerror})") from None
    return p
