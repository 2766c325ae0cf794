"""Many simulations at once: parameter sweeps and Monte Carlo batches.

The compiled loop releases the GIL, so plain threads run scenarios in parallel on one machine;
any :class:`concurrent.futures.Executor` can be passed instead, e.g. a Dask cluster's
``client.get_executor()`` or an MPI pool, to go past one machine (plants, observers and results
pickle).
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Mapping
from concurrent.futures import Executor, Future, ThreadPoolExecutor
from dataclasses import dataclass
from typing import Any

from ._progress import tqdm_bar
from .errors import ArgumentError
from .result import SimulationResult
from .simulate import simulate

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


def _run(scenario: Mapping[str, Any]) -> SimulationResult:
    kw = dict(scenario)
    plant = kw.pop("plant")
    observer = kw.pop("observer", None)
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
        Show a progress bar (needs ``tqdm``; silently off without it).

    Returns
    -------
    list
        One entry per scenario: its :class:`SimulationResult`, or a :class:`ScenarioFailure`
        holding the error it raised (a failure never loses the other results).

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
    items = list(scenarios)
    for i, sc in enumerate(items):
        if not isinstance(sc, Mapping) or "plant" not in sc:
            raise ArgumentError(f"`scenarios[{i}]` must be a mapping with at least a 'plant' entry")
    if max_workers is not None and (not isinstance(max_workers, int) or max_workers < 1):
        raise ArgumentError(f"`max_workers` must be an integer >= 1, got {max_workers!r}")
    own = executor is None
    pool: Executor = executor if executor is not None else ThreadPoolExecutor(max_workers or os.cpu_count() or 1)
    bar = tqdm_bar(len(items), "puio.simulate_many", "scenario") if progress and len(items) > 1 else None
    try:
        futures: list[Future] = [pool.submit(_run, sc) for sc in items]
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
    finally:
        if bar is not None:
            bar.close()
        if own:
            pool.shutdown(wait=True)
