"""Long computations that Ctrl-C stops at once: :func:`interruptible` runs a function in a worker
thread while the main thread waits in short slices, so that a ``KeyboardInterrupt`` reaches the
caller within a fraction of a second even while the worker is inside a compiled solver (LAPACK,
the SDP solver) that would otherwise only return to Python when it is done.

The worker is a daemon thread: after an interrupt it finishes its current solve in the background
(its result is dropped) and never keeps the interpreter from exiting.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from typing import Any, TypeVar

__all__ = ["interruptible", "POLL_S"]

T = TypeVar("T")
#: How often the waiting main thread looks for Ctrl-C (seconds).
POLL_S = 0.05


def interruptible(fn: Callable[..., T], *args: Any, **kwargs: Any) -> T:
    """``fn(*args, **kwargs)``, run in a worker thread when called from the main thread (so that
    Ctrl-C interrupts the wait at once), directly otherwise; its exception is raised here."""
    if threading.current_thread() is not threading.main_thread():
        return fn(*args, **kwargs)
    box: dict[str, Any] = {}

    def work() -> None:
        try:
            box["value"] = fn(*args, **kwargs)
        except BaseException as exc:  # handed to the caller
            box["error"] = exc

    worker = threading.Thread(target=work, name=f"puio-{getattr(fn, '__name__', 'work')}", daemon=True)
    worker.start()
    while worker.is_alive():
        worker.join(POLL_S)  # a KeyboardInterrupt is raised here, between two waits
    if "error" in box:
        raise box["error"]
    return box["value"]
