"""Python benchmark: puio's compiled loops against the numpy reference, in one run, as ratios.

    python benches/bench_python.py [--quick]

Prints the time per RK4 step of each implementation on the same scenario and the ratio
(numpy / puio). Scenarios: the column RHS + RK4 (two VLE models, N = 5, 41, 161), and the
paper's section IV scenario (its LPV descriptor plant + the PI observer, scheduled inputs, the
pulse in F, 300 min at dt = 0.01): puio runs all 30 000 steps, the numpy reference loop the
first 3 000 (it costs the same per step). Absolute times depend on the machine; quote ratios.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

import puio
from puio import reference


def best_of(fn, repeat: int) -> float:
    best = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def column_case(n: int, vle, steps_puio: int, steps_numpy: int, repeat: int):
    col = puio.Column(n, n // 2 + 1, 0.5, vle)
    x0 = np.linspace(0.99, 0.01, n)
    u, d = np.array([2.70629 * 1.01, 3.20629]), np.array([1.0, 0.5])
    dt = 0.01

    def run_puio():
        col.integrate(x0, t_end=steps_puio * dt, dt=dt, u=u, d=d, record_every=100)

    def run_numpy():
        def f(t, s, x):
            return reference.column_rhs(vle, col.feed_tray, col.holdup, x, u, d)

        reference.rk4(f, x0, dt, steps_numpy, 100)

    tp = best_of(run_puio, repeat) / steps_puio
    tn = best_of(run_numpy, max(1, repeat // 2)) / steps_numpy
    return tp, tn


def paper_case(steps_numpy: int, repeat: int):
    """Per-step cost of the paper's scenario, plant + observer, puio (whole horizon) vs numpy."""
    from puio import examples as ex

    sys = ex.paper()
    obs = puio.design_observer(sys, decay=0.2, radius=30.0)
    dt, n = 0.01, 30000
    t = np.arange(n + 1) * dt
    us = np.array([ex.PAPER_SCENARIO.deviation(tt) for tt in t])
    ds = np.array([[ex.PAPER_PULSE(tt), 0.0] for tt in t])
    x0 = np.zeros(5)

    def run_puio():
        puio.simulate(sys, obs, t_end=n * dt, dt=dt, u=us, d=ds, x0=x0, record_every=10)

    def run_numpy():
        s0 = np.zeros(7)
        reference.simulate_descriptor(sys, x0, dt, steps_numpy, us, ds, 10, observer=obs, s0=s0)

    tp = best_of(run_puio, repeat) / n
    tn = best_of(run_numpy, 1) / steps_numpy
    return tp, tn


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer steps (a smoke run)")
    args = ap.parse_args()
    scale = 0.1 if args.quick else 1.0
    rows = []
    for label, vle in [("alpha = 1.5", puio.ConstantVolatility(1.5)), ("ethanol-water", puio.ethanol_water())]:
        for n in (5, 41, 161):
            tp, tn = column_case(n, vle, int(20000 * scale), int(2000 * scale), 5)
            rows.append((f"column RK4, {label}", n, tp, tn))
    tp, tn = paper_case(int(3000 * scale), 5)
    rows.append(("paper IV: LPV plant + PI observer", 5, tp, tn))
    print(f"{'scenario':34s} {'N':>4s} {'puio us/step':>13s} {'numpy us/step':>14s} {'numpy/puio':>11s}")
    for name, n, tp, tn in rows:
        print(f"{name:34s} {n:4d} {tp * 1e6:13.3f} {tn * 1e6:14.1f} {tn / tp:10.0f}x")


if __name__ == "__main__":
    main()
