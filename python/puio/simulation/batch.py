"""Many simulations at once: parameter sweeps and Monte Carlo batches.

The compiled loop releases the GIL, so plain threads run scenarios in parallel on one machine;
any :class:`concurrent.futures.Executor` can be passed instead, e.g. a Dask cluster's
``client.get_executor()`` or an MPI pool, to go past one machine (plants, observers and results
pickle).
"""

from __future__ import annotations

import itertools
import os
import threading
from collections.abc import Iterable, Mapping
from concurrent.futures import Executor, Future, ThreadPoolExecutor
from dataclasses import dataclass
from typing import Any

import numpy as np

from .._util.progress import tqdm_bar
from .._util.validate import integer
from ..errors import ArgumentError
from .loop import simulate
from .result import SimulationResult

__all__ = ["ScenarioFailure", "simulate_many"]


@dataclass(frozen=True)
class ScenarioFailure:
    """A scenario of :func:`simulate_many` that raised; the others are not affected.

    Attributes
    ----------
    index : int
        Position of the scenario in the input.
    error : BaseException
        What it raised.
    """

    index: int
    error: BaseException

    def __bool__(self) -> bool:
        return False

    def __str__(self) -> str:
        return f"scenario {self.index} failed: {type(self.error).__name__}: {self.error}"


class _Cancelled(Exception):
    """Raised inside a running scenario (through its progress hook) once the batch is interrupted."""


#: Stop flags of the batches running in this process, by batch id (an id, not the Event itself, goes
#: to the executor, so that scenarios still pickle for process pools; there the flag is not seen and
#: only the pending scenarios are cancelled).
_STOP: dict[int, threading.Event] = {}
_BATCH_IDS = itertools.count()


def _run(scenario: Mapping[str, Any], batch: int | None = None) -> SimulationResult:
    kw = dict(scenario)
    plant = kw.pop("plant")
    observer = kw.pop("observer", None)
    stop = _STOP.get(batch) if batch is not None else None
    if stop is not None:
        if stop.is_set():
            raise _Cancelled("the batch was interrupted before this scenario started")
        user = kw.get("progress")
        user_callback = user if callable(user) else None

        def hook(step: int) -> None:  # called by the compiled loop every 0.5 % of the steps
            if stop.is_set():
                raise _Cancelled(f"the batch was interrupted (stopped at step {step})")
            if user_callback is not None:
                user_callback(step)

        kw["progress"] = hook
    return simulate(plant, observer, **kw)


def simulate_many(
    scenarios: Iterable[Mapping[str, Any]],
    *,
    executor: Executor | None = None,
    max_workers: int | None = None,
    progress: bool = True,
) -> list[SimulationResult | ScenarioFailure]:
    """Runs many :func:`simulate` calls in parallel; results come back in the order given.

    Parameters
    ----------
    scenarios : iterable of mappings
        Each holds the arguments of :func:`simulate`: ``plant``, optionally ``observer``, and the
        keyword arguments (``t_end``, ``dt``, ``u``, ``d``, ``seed``, ...).
    executor : concurrent.futures.Executor, optional
        Where to run them. Default: a thread pool of ``max_workers`` threads (the compiled loop
        releases the GIL). A Dask ``client.get_executor()`` or an MPI pool work as well.
    max_workers : int, optional
        Threads of the default pool (default: the number of CPUs).
    progress : bool
        Show a progress bar of the scenarios (needs ``tqdm``; silently off without it). A
        scenario's own ``progress`` callback is called; its ``progress=True`` bar is not shown
        (the batch's bar replaces it).

    Returns
    -------
    list
        One entry per scenario: its :class:`SimulationResult`, or a :class:`ScenarioFailure`
        holding the error it raised (a failure never loses the other results).

    Raises
    ------
    KeyboardInterrupt
        On Ctrl-C, promptly: the pending scenarios are cancelled and the running ones stopped
        (through their progress hook, within 0.5 % of their steps); with a process pool or a
        cluster executor only the pending ones are cancelled.

    Examples
    --------
    >>> import puio
    >>> sys = puio.examples.paper()
    >>> obs = puio.design_observer(sys, decay=0.3, radius=30.0)
    >>> base = dict(plant=sys, observer=obs, t_end=5.0, dt=0.01, u=[0.0, 0.0], d=[0.0, 0.0], noise=1e-3)
    >>> out = puio.simulate_many([{**base, "seed": s} for s in range(4)] + [{**base, "dt": -1.0}], progress=False)
    >>> [type(r).__name__ for r in out]
    ['SimulationResult', 'SimulationResult', 'SimulationResult', 'SimulationResult', 'ScenarioFailure']
    """
    if scenarios is None or isinstance(scenarios, (str, bytes, Mapping)) or not isinstance(scenarios, Iterable):
        raise ArgumentError(
            f"`scenarios` must be an iterable of mappings (one per scenario), got {type(scenarios).__name__}"
        )
    items = list(scenarios)
    for i, sc in enumerate(items):
        if not isinstance(sc, Mapping) or "plant" not in sc:
            raise ArgumentError(f"`scenarios[{i}]` must be a mapping with at least a 'plant' entry")
    if executor is not None and not isinstance(executor, Executor) and not callable(getattr(executor, "submit", None)):
        raise ArgumentError(
            f"`executor` must be a concurrent.futures.Executor (or have a submit method), got {executor!r:.80}"
        )
    if max_workers is not None:
        max_workers = integer("max_workers", max_workers, minimum=1, maximum=4096)
    if not isinstance(progress, (bool, np.bool_)):
        raise ArgumentError(f"`progress` must be True or False, got {progress!r:.80}")
    own = executor is None
    pool: Executor = executor if executor is not None else ThreadPoolExecutor(max_workers or os.cpu_count() or 1)
    batch = next(_BATCH_IDS)
    stop = _STOP[batch] = threading.Event()
    bar = tqdm_bar(len(items), "puio.simulate_many", "scenario") if progress and len(items) > 1 else None
    futures: list[Future] = []
    try:
        futures = [pool.submit(_run, sc, batch) for sc in items]
        if bar is not None:
            for f in futures:
                f.add_done_callback(lambda _f: bar.update(1))
        out: list[SimulationResult | ScenarioFailure] = []
        for i, f in enumerate(futures):
            try:
                out.append(f.result())
            except Exception as exc:  # reported per scenario, the batch goes on
                out.append(ScenarioFailure(i, exc))
        return out
    except BaseException:  # Ctrl-C (or any error of the batch itself): stop everything, promptly
        stop.set()
        for f in futures:
            f.cancel()
        raise
    finally:
        if own:
            pool.shutdown(wait=True, cancel_futures=True)  # the running scenarios stop within 0.5 % of their steps
        _STOP.pop(batch, None)
        if bar is not None:
            bar.close()
