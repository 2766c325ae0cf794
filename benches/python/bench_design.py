"""Observer design time: the paper's example, and a 41-tray column linearised at four operating points.

python benches/python/bench_design.py [--skip-41]
"""

from __future__ import annotations

import argparse
import time

import puio


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--skip-41", action="store_true", help="only the paper's example")
    args = ap.parse_args()
    t0 = time.perf_counter()
    obs = puio.design_observer(puio.examples.paper(), decay=0.3, radius=30.0)
    print(f"paper example (n=5, 4 vertices, decay 0.3, radius 30): {time.perf_counter() - t0:.2f} s  {obs!r}")
    if args.skip_41:
        return
    col = puio.Column(41, 21, 0.5, puio.ConstantVolatility(1.5))
    t0 = time.perf_counter()
    poly = col.reduce().polytope(L=(2.65, 2.76), V=(3.15, 3.26), d=(1.0, 0.5))
    t_model = time.perf_counter() - t0
    for kw in (dict(decay=0.002, method="riccati"), dict(decay=0.01, method="riccati"), dict(decay=0.002)):
        t0 = time.perf_counter()
        try:
            obs = puio.design_observer(poly, **kw)
            print(
                f"41 trays, 4 vertices, {kw}: model {t_model:.2f} s, design {time.perf_counter() - t0:.1f} s  {obs!r}"
            )
        except puio.DesignError as exc:
            print(f"41 trays, {kw}: design failed after {time.perf_counter() - t0:.1f} s: {exc}")


if __name__ == "__main__":
    main()
