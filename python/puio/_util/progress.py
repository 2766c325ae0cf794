"""Progress of long runs: a tqdm bar when tqdm is installed (silently none without it), or the
user's callback; the compiled loop looks for Ctrl-C at the same rhythm."""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterator
from typing import Any

__all__ = ["tqdm_bar", "step_progress"]


def tqdm_bar(total: int, desc: str, unit: str) -> Any:
    """A tqdm bar, or None when tqdm is not installed."""
    try:
        from tqdm.auto import tqdm
    except ImportError:
        return None
    return tqdm(total=total, desc=desc, unit=unit, unit_scale=unit == "step")


@contextlib.contextmanager
def step_progress(progress: bool | Callable[[int], Any] | None, n_steps: int) -> Iterator[tuple[int, Any]]:
    """``(every, callback)`` for the compiled loop: Ctrl-C is looked for every 1 % of the steps
    (at least every 1000); ``progress`` adds a tqdm bar (``True``) or the user's callback."""
    every = max(1000, n_steps // 100)
    if progress is False or progress is None:
        yield every, None
        return
    if callable(progress):
        yield max(1, n_steps // 200), progress
        return
    bar = tqdm_bar(n_steps, "puio.simulate", "step")
    if bar is None:
        yield every, None
        return
    done = [0]

    def update(step: int) -> None:
        bar.update(step - done[0])
        done[0] = step

    try:
        yield max(1, n_steps // 200), update
    finally:
        bar.close()
