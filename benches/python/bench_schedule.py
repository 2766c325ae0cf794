"""Gains scheduled along the unknown zF (docs/nonlinear-observer.md, "Gains along an unknown input"):
the estimates of the well-separated preset with and without a schedule.

The 41-tray ethanol-water column of ``puio.examples.ethanol_water_column()``, F metered (0.002 kmol/min
flowmeter noise), zF unknown, the five temperature sensors of the diagnosis benchmark (setup B of
``bench_diagnosis.py``: ``sensor_layout(criterion="information", isolable=True)``), 0.5-min samples with
0.05 degC noise, 2000 min with F and zF moving (amplitudes 0.008, periods 470 and 610 min: zF crosses the
feed balance where the steady-state front jumps across every sensor). Per design (the intensities
``process``; constant gains, gains along zF-hat, gains along the estimated profile): the RMS and largest
error of zF-hat and of the worst tray's composition (after 60 min), from ``puio.estimate`` on the record,
and the time of that estimate (best of 3) against the constant gains' (the first row of each intensity).

    python benches/python/bench_schedule.py [--t-end 2000] [--seed 1]

About a minute on 2 cores.
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402
from bench_diagnosis import FLOWMETER, SD, H, setups  # noqa: E402

import puio  # noqa: E402

DESIGNS = [  # (label, schedule, schedule_points, schedule_by)
    ("constant gains", "u", None, "estimate"),
    ("along zF-hat, 9 nodes", ("zF",), 9, "estimate"),
    ("along zF-hat, 17 nodes", ("zF",), 17, "estimate"),
    ("along the profile, 9 nodes", ("zF",), 9, "profile"),
    ("along the profile, 17 nodes", ("zF",), 17, "profile"),
]
PROCESS = [(1e-8, 1e-2, 1e-7), (1e-6, 1e-2, 1e-7)]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--t-end", type=float, default=2000.0)
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args()
    case = next(c for c in setups() if c["name"].startswith("B"))
    u0, d0, dt = case["u"], case["d"], case["dt"]
    n = int(round(args.t_end / dt))
    t = np.arange(n + 1) * dt
    d = np.column_stack([d0[0] + 0.008 * np.sin(2 * np.pi * t / 470), d0[1] + 0.008 * np.sin(2 * np.pi * t / 610)])
    print(f"sensors on trays {case['trays']}; {args.t_end:g} min, F and zF moving; errors after 60 min")
    col, trays = case["col"], case["trays"]
    print("the sensors' steady-state temperatures (degC) along zF, F = 1:")
    for zf in np.linspace(0.18, 0.22, 17):
        y = col.vle.bubble_point(col.steady_state(u0, [1.0, zf])[np.asarray(trays) - 1])
        print(f"  zF {zf:.4f}: " + " ".join(f"{v:6.2f}" for v in np.atleast_1d(y)))
    print()
    print(
        "| process (q_x, q_F, q_zF) | gains | zF-hat RMS | zF-hat max | worst tray RMS | worst tray max | design s "
        "| estimate time / constant gains' |"
    )
    print("|---|---|---|---|---|---|---|---|")
    base = 1.0
    for q in PROCESS:
        for label, schedule, points, by in DESIGNS:
            t0 = time.perf_counter()
            obs = puio.design_observer(
                case["col"], region=case["region"], measured=case["trays"], output="temperature", noise=SD,
                sample_time=H, process=q, unknown_inputs=case["unknown"], n_samples=0, schedule=schedule,
                schedule_points=points, schedule_by=by,
            )  # fmt: skip
            took = time.perf_counter() - t0
            res = puio.simulate(
                case["col"], obs, t_end=args.t_end, dt=dt, u=u0, d=d, noise=SD, seed=args.seed,
                measurement="held", record_every=int(round(H / dt)), input_noise={"F": FLOWMETER},
            )  # fmt: skip
            runs = []
            for _ in range(3):  # best of 3: the estimate's time against the constant gains'
                t1 = time.perf_counter()
                est = puio.estimate(obs, res.t, res.u, res.y, d=res.dhat[:, [0]])  # the flowmeter's readings
                runs.append(time.perf_counter() - t1)
            base = min(runs) if schedule == "u" else base
            keep = res.t > 60.0
            ez = est.dhat[keep, 1] - res.d[keep, 1]
            ex = np.abs(est.xhat[keep] - res.x[keep]).max(axis=1)
            print(
                f"| {q} | {label} | {np.sqrt(np.mean(ez**2)):.5f} | {np.abs(ez).max():.4f} | "
                f"{np.sqrt(np.mean(ex**2)):.4f} | {ex.max():.3f} | {took:.1f} | {min(runs) / base:.2f} |",
                flush=True,
            )


if __name__ == "__main__":
    main()
