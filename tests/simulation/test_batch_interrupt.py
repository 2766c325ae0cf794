"""Ctrl-C stops ``simulate_many`` promptly: the pending scenarios are cancelled (they never start)
and the running ones are stopped (they do not reach their last step). Run in a subprocess: the
interrupt is a real SIGINT."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap

import puio

_SCRIPT = textwrap.dedent(
    """
    import json, os, signal, puio
    col = puio.Column(41, 21, 0.5, puio.ConstantVolatility(1.5))
    last = {}
    def hook(i):
        def f(step):
            last[i] = step
            if i == 0 and step >= 2000 and "sent" not in last:
                last["sent"] = step
                os.kill(os.getpid(), signal.SIGINT)  # Ctrl-C, while scenario 0 runs
        return f
    N_STEPS = 200_000
    base = dict(plant=col, t_end=2000.0, dt=0.01, u=[2.70629, 3.20629], d=[1.0, 0.5])
    sc = [dict(base, progress=hook(i)) for i in range(8)]
    try:
        puio.simulate_many(sc, max_workers=2, progress=False)
        print(json.dumps({"interrupted": False}))
    except KeyboardInterrupt:
        print(json.dumps({"interrupted": True, "last": {str(k): v for k, v in last.items() if k != "sent"},
                          "n_steps": N_STEPS}))
    """
)


def test_ctrl_c_cancels_pending_and_stops_running_scenarios():
    run = subprocess.run([sys.executable, "-c", _SCRIPT], capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, run.stderr
    out = json.loads(run.stdout.strip().splitlines()[-1])
    assert out["interrupted"], "simulate_many ran every scenario to the end"
    last = {int(k): v for k, v in out["last"].items()}
    # two workers: scenarios 0 and 1 at most had started; the six pending ones never ran
    assert set(last) <= {0, 1}, last
    # the running ones were stopped long before their last step (the batch would take minutes)
    assert all(step < out["n_steps"] // 2 for step in last.values()), last


def test_the_interrupted_batch_cleans_its_stop_flag():
    from puio.simulation import batch

    sys_ = puio.examples.paper()
    out = puio.simulate_many([dict(plant=sys_, t_end=1.0, dt=0.1, u=[0.0, 0.0], d=[0.0, 0.0])] * 2, progress=False)
    assert all(isinstance(r, puio.SimulationResult) for r in out)
    assert batch._STOP == {}


def test_a_scenarios_own_progress_callback_is_still_called():
    sys_ = puio.examples.paper()
    seen = []
    sc = dict(plant=sys_, t_end=10.0, dt=0.01, u=[0.0, 0.0], d=[0.0, 0.0], progress=seen.append)
    (res,) = puio.simulate_many([sc], progress=False)
    assert isinstance(res, puio.SimulationResult) and seen and seen[-1] <= 1000
    assert seen == sorted(seen)
