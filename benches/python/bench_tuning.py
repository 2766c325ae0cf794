"""Tuning from data: the process intensities chosen by ``puio.online.tune`` (the innovations'
likelihood over a grid) against the best of a grid of ``q_F`` chosen with knowledge of the truth,
and against the default design, on a recorded run of a 41-tray ethanol-water column.

The record: the full nonlinear column (every tray dynamic) at (L, V) = (2.7, 3.2), four composition
sensors from ``puio.sensor_layout`` with noise 1e-3 drawn per sample, 0.5-min samples, a +5 % step of F
at 50 min, 200 minutes. Two observers: every tray a state (the model that made the data) and the
compartment model (5 states, an approximation of the plant). The F error is taken after 20 minutes.

Run: ``python benches/python/bench_tuning.py`` (a few minutes on 2 cores; ``--quick``: the observer
with every tray a state only). Prints markdown tables.
"""

from __future__ import annotations

import argparse
import os
import time

# One BLAS thread: the designs' dense linear algebra is small (43 states), and OpenBLAS threads contending
# for 2 shared cores made each design about 4x slower. An explicit setting of the caller's is kept.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

import puio  # noqa: E402
from puio.online import tune  # noqa: E402

U0, D0 = [2.7, 3.2], [1.0, 0.5]
NOISE, DT, T_END, STEP_AT = 1e-3, 0.5, 200.0, 50.0
REGION = dict(u=[(2.65, 2.75), (3.15, 3.25)], d=[(0.95, 1.1), (0.45, 0.55)])
Q_F_GRID = (1e-7, 1e-6, 1e-5, 1e-4, 1e-3, 1e-2, 1e-1)
START = 20.0


def record(col: puio.Column, sensors: list[int]) -> tuple[puio.SimulationResult, np.ndarray]:
    run = puio.simulate(
        col,
        None,
        t_end=T_END,
        dt=0.01,
        u=U0,
        d=lambda t: [1.0 if t < STEP_AT else 1.05, 0.5],
        record_every=int(round(DT / 0.01)),
    )
    y = run.x[:, np.array(sensors) - 1] + NOISE * np.random.default_rng(1).standard_normal((run.t.size, len(sensors)))
    return run, y


def f_rms(obs: puio.NonlinearObserver, run: puio.SimulationResult, y: np.ndarray) -> float:
    est = puio.estimate(obs, run.t, run.u, y)
    after = run.t >= START
    return float(np.sqrt(np.mean((est.dhat[after, 0] - run.d[after, 0]) ** 2)))


def one(name: str, model: puio.Column | puio.ReducedColumn, extra: dict, run, y) -> dict:
    region = puio.Region(**REGION)
    t0 = time.perf_counter()
    tuned = tune(model, run.t, run.u, y, region=region, noise=NOISE, n_samples=0, **extra)
    total = time.perf_counter() - t0
    q_x, _, q_zF = tuned.process
    oracle = {}
    for qF in Q_F_GRID:
        obs = puio.design_observer(
            model, region=region, noise=NOISE, sample_time=DT, process=(q_x, qF, q_zF), n_samples=0, **extra
        )
        oracle[qF] = f_rms(obs, run, y)
    default = puio.design_observer(model, region=region, noise=NOISE, sample_time=DT, n_samples=0, **extra)
    best = min(oracle, key=oracle.get)
    rms = f_rms(tuned.observer, run, y)
    return dict(
        name=name,
        tuned=tuned,
        rms=rms,
        best_q_F=best,
        best=oracle[best],
        ratio=rms / oracle[best],
        default=f_rms(default, run, y),
        oracle=oracle,
        time=total,
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--quick", action="store_true", help="the observer with every tray a state only")
    args = ap.parse_args()
    blas = os.environ["OPENBLAS_NUM_THREADS"]
    print(f"machine: {os.cpu_count()} cores; puio {puio.__version__}; OPENBLAS_NUM_THREADS={blas}")
    col = puio.Column(41, 21, 0.5, puio.ethanol_water())
    sensors = [int(s) for s in puio.sensor_layout(col, U0, D0, n_sensors=4, output="composition", noise=NOISE).trays]
    run, y = record(col, sensors)
    print(
        f"41-tray ethanol-water column, composition sensors on trays {sensors}, noise {NOISE}, samples every {DT} min,"
    )
    print(f"+5 % step of F at {STEP_AT:g} min; F RMS error after {START:g} min\n")
    cases = [("every tray a state", col, dict(measured=sensors))]
    if not args.quick:
        cases.append(("compartment model", col.reduce(measured=sensors), {}))
    rows = [one(name, model, extra, run, y) for name, model, extra in cases]
    print(
        "| observer | tuned (q_x, q_F, q_zF) | F RMS tuned | best q_F (truth) | F RMS best | ratio | F RMS default "
        "| designs tried | design + tuning s |"
    )
    print("|---|---|---:|---:|---:|---:|---:|---:|---:|")
    for r in rows:
        q = ", ".join(f"{v:.0e}" for v in r["tuned"].process)
        print(
            f"| {r['name']} | ({q}) | {r['rms']:.2e} | {r['best_q_F']:.0e} | {r['best']:.2e} | {r['ratio']:.2f} "
            f"| {r['default']:.2e} | {len(r['tuned'].table)} | {r['time']:.1f} |"
        )
    for r in rows:
        tu = r["tuned"]
        print(f"\n{r['name']}: F RMS over the q_F grid (q_x, q_zF as tuned):")
        print("  " + ", ".join(f"{q:.0e}: {v:.2e}" for q, v in r["oracle"].items()))

        def fmt(v: np.ndarray) -> str:
            return ", ".join(f"{x:.2e}" for x in v)

        print(f"  Ljung-Box p-values per sensor: {fmt(tu.whiteness['p_value'])}")
        print(f"  noise stated {tu.noise['stated'][0]:g}, from the data {fmt(tu.noise['from_data'])}")
        print(f"  innovation std {fmt(tu.noise['innovation_std'])}, consistent {tu.noise['consistent'].tolist()}")
        print(f"  search {tu.tuning_time:.1f} s, final design {tu.design_time:.1f} s; the likelihood table:\n")
        print(tu.format_table())


if __name__ == "__main__":
    main()
