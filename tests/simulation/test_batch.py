"""simulate_many: parallel batches on threads or any executor; failures reported per scenario."""

from __future__ import annotations

import pickle
from concurrent.futures import ProcessPoolExecutor

import numpy as np
import pytest

import puio


@pytest.fixture(scope="module")
def setup():
    sys = puio.examples.paper()
    obs = puio.design_observer(sys, decay=0.3, radius=30.0)
    base = dict(
        plant=sys, observer=obs, t_end=20.0, dt=0.01, u=[0.02, -0.01], d=[0.01, 0.0], noise=1e-3, record_every=10
    )
    return sys, obs, base


def test_results_in_order_and_equal_to_sequential_runs(setup):
    sys, obs, base = setup
    scenarios = [{**base, "seed": s} for s in range(6)]
    out = puio.simulate_many(scenarios, max_workers=2, progress=False)
    assert len(out) == 6
    for s, r in zip(range(6), out, strict=True):
        ref = puio.simulate(sys, obs, **{k: v for k, v in base.items() if k not in ("plant", "observer")}, seed=s)
        assert np.array_equal(r.xhat, ref.xhat) and r.info["seed"] == s


def test_a_failed_scenario_does_not_lose_the_others(setup):
    _, _, base = setup
    bad = {**base, "dt": 0.0}
    out = puio.simulate_many([{**base, "seed": 1}, bad, {**base, "seed": 2}], progress=False)
    assert isinstance(out[0], puio.SimulationResult) and isinstance(out[2], puio.SimulationResult)
    assert isinstance(out[1], puio.ScenarioFailure) and not out[1]
    assert isinstance(out[1].error, puio.ArgumentError) and "dt" in str(out[1])
    with pytest.raises(puio.ArgumentError, match="plant"):
        puio.simulate_many([{"t_end": 1.0}])


def test_column_plants_pickle_and_run_in_processes():
    col = puio.Column(5, 3, 0.5, puio.ethanol_water())
    red = col.reduce()
    for obj in (col, red, col.vle):
        assert repr(pickle.loads(pickle.dumps(obj))) == repr(obj)
    x = [0.8, 0.6, 0.5, 0.3, 0.1]
    assert np.array_equal(
        pickle.loads(pickle.dumps(col)).rhs(x, [1.2, 1.7], [1, 0.5]), col.rhs(x, [1.2, 1.7], [1, 0.5])
    )
    scenarios = [
        dict(plant=col, t_end=5.0, dt=0.01, u=[1.2, 1.7 + 0.01 * k], d=[1.0, 0.5], record_every=100) for k in range(3)
    ]
    with ProcessPoolExecutor(2) as ex:
        out = puio.simulate_many(scenarios, executor=ex, progress=False)
    local = puio.simulate_many(scenarios, progress=False)
    for a, b in zip(out, local, strict=True):
        assert np.array_equal(a.x, b.x)


def test_dask_local_cluster_executor(setup):
    distributed = pytest.importorskip("distributed")
    _, _, base = setup
    with distributed.Client(n_workers=1, threads_per_worker=2, processes=False, dashboard_address=None) as client:
        out = puio.simulate_many(
            [{**base, "seed": s} for s in range(3)], executor=client.get_executor(), progress=False
        )
    assert [r.info["seed"] for r in out] == [0, 1, 2]
