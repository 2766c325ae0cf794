"""The bank's members on a recorded run, for :func:`~.diagnosis.diagnose`: each member (the observer
without one sensor) over the whole record, started where the main observer started, run only when the
decisions first read the members, and side by side in threads.

The compiled sampled-data core releases the GIL while it runs (``puio._core.SampledObserver.run``), so
``workers`` threads run that many members at once: the wall time of the members is about their sum over
``min(workers, members)``; the processor time is the same. The members' runs are the same whenever and
however they are run (each starts from the main observer's start and sees the same readings), so a
record the main observer's test never raises a fault on needs none of them, and one that does gets
what running them from the start would have given (a member that cannot run on the record is
then met only when needed). An interrupt waits for the members already running.
"""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from .._util.validate import integer

if TYPE_CHECKING:
    from .diagnosis import ObserverBank

__all__ = ["default_workers", "member_runs"]

Array = NDArray[np.float64]


def default_workers(workers: int | None) -> int:
    """``workers`` checked (an integer >= 1), or for None the processors this process may run on."""
    if workers is None:
        affinity = getattr(os, "sched_getaffinity", None)
        return max(1, len(affinity(0)) if affinity is not None else os.cpu_count() or 1)
    return integer("workers", workers, minimum=1)


def member_runs(bank: ObserverBank, t: Any, u: Any, y: Array, d: Any, start: dict[str, Any], workers: int) -> list[Any]:
    """Each member's :func:`puio.estimate` over the record ``(t, u, y, d)`` (``y`` with every sensor;
    each member gets its own columns), started at ``start`` (``xhat0``, ``dhat0``: the main observer's
    start), in up to ``workers`` threads; None where the bank has no member."""
    from ..simulation.recorded import estimate  # recorded imports puio.online, whose estimator imports this

    p = bank.main.n_outputs

    def one(i: int) -> Any:
        obs = bank.members[i]
        if obs is None:
            return None
        keep = [k for k in range(p) if k != i]
        return estimate(obs, t, u, y[:, keep], d=d, missing="skip", xhat0=start["xhat0"], dhat0=start["dhat0"])

    todo = [i for i in range(p) if bank.members[i] is not None]
    n = min(workers, len(todo))
    if n <= 1:
        return [one(i) for i in range(p)]
    with ThreadPoolExecutor(max_workers=n, thread_name_prefix="puio-member") as pool:
        done = dict(zip(todo, pool.map(one, todo), strict=True))
    return [done.get(i) for i in range(p)]
