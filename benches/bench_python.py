"""Python benchmark: puio's compiled RK4 against the numpy reference, in one run, as ratios.

    python benches/bench_python.py [--quick]

Prints the time per RK4 step of each implementation on the same scenario and the ratio
(numpy / puio). Absolute times depend on the machine; the ratios are what to quote.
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
    print(f"{'scenario':34s} {'N':>4s} {'puio us/step':>13s} {'numpy us/step':>14s} {'numpy/puio':>11s}")
    for name, n, tp, tn in rows:
        print(f"{name:34s} {n:4d} {tp * 1e6:13.3f} {tn * 1e6:14.1f} {tn / tp:10.0f}x")


if __name__ == "__main__":
    main()
