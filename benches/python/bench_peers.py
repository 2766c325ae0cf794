"""Speed against compiled peers: puio's estimators beside an EKF and a PI observer loop written in
numba, on the same job, with the accuracy of each.

    pip install -e '.[bench]'        # numba; without it the numba rows are printed as skipped
    python benches/python/bench_peers.py [--quick] [--out bench_peers.json]

1. The few-sensor job: the 41-tray constant-volatility column (alpha 1.5, feed tray 21), four
   composition sensors placed by ``puio.sensor_layout`` (both sections), noise 1e-3 on every
   0.01-min sample, +5 % step of F at 10 min, 130 min; every estimator with the process intensities
   q_x 1e-10, q_F 1e-5, q_zF 1e-7 and the measurement noise's variance. puio's observer (compartment
   model, and every tray dynamic) runs ``estimate`` on the samples; the augmented EKF (analytic
   Jacobian, dense covariance, RK4 of the Riccati equation) runs in numba and, on a prefix, in numpy.
   F-hat RMS is over the last 60 minutes (from 70 min on), zF-hat max error over the whole run.
2. The cost of the observer's update against the plant's RK4 step (``simulate`` of plant + observer
   minus the plant alone, per step) on 41 and 161 trays with four sensors (the 161-tray column with
   alpha 1.1: at alpha 1.5 and these flows its ends are pure and F, zF are not identifiable).
3. The paper's LPV plant with its PI observer (5 states, 300 min at dt 0.01): puio's fused loop
   against a naive numba loop of the same algorithm.

Times are per step, best of a few runs, on a shared machine: quote the ratios.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

import numpy as np

import puio
from puio.testing.ekf import augmented_ekf as numpy_ekf

sys.path.insert(0, os.path.dirname(__file__))
import numba_peers  # noqa: E402

D0 = (1.0, 0.5)
U0 = [2.70629, 3.20629]
NOISE, DT, T_END, STEP_AT, STEP = 1e-3, 0.01, 130.0, 10.0, 0.05
PROCESS = (1e-10, 1e-5, 1e-7)
REGION = puio.Region(u=[(U0[0] - 0.05, U0[0] + 0.05), (U0[1] - 0.05, U0[1] + 0.05)], d=[(0.95, 1.1), (0.45, 0.55)])


def best_of(fn, repeat: int) -> float:
    best = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def feed(t: float) -> list[float]:
    return [1.0 if t < STEP_AT else 1.0 + STEP, 0.5]


def metrics(t: np.ndarray, F: np.ndarray, dhat: np.ndarray) -> dict:
    late = t >= STEP_AT + 60.0
    return dict(
        F_rms_last_60_min=float(np.sqrt(np.mean((dhat[late, 0] - F[late]) ** 2))),
        zF_max_error=float(np.abs(dhat[:, 1] - 0.5).max()),
    )


def plant_step(col: puio.Column, x0: np.ndarray, n: int, repeat: int) -> float:
    """Per RK4 step of the plant alone (the compiled run's own time)."""
    times = []
    for _ in range(repeat):
        r = puio.simulate(col, t_end=n * DT, dt=DT, u=U0, d=D0, x0=x0, record_every=n, check_step=False)
        times.append(r.info["core_time"] / n)
    return min(times)


def few_sensor_job(quick: bool) -> dict:
    col = puio.Column(41, 21, 0.5, puio.ConstantVolatility(1.5))
    layout = puio.sensor_layout(col, U0, D0, n_sensors=4, output="composition", noise=NOISE)
    trays = list(layout.trays)
    x0 = col.steady_state(U0, D0)
    t_end = 80.0 if quick else T_END
    truth = puio.simulate(col, t_end=t_end, dt=DT, u=U0, d=feed, x0=x0, noise=NOISE, seed=1, record_every=1)
    t, F = truth.t, truth.d[:, 0]
    y = truth.y[:, np.array(trays) - 1]
    u_rows = np.tile(U0, (t.size, 1))
    out: dict = dict(sensors=trays, samples=int(t.size))
    plant = plant_step(col, x0, 20000, 3)
    out["plant_us"] = 1e6 * plant
    rows = []
    for name, model in (
        ("puio, compartment model", col.reduce(measured=trays)),
        ("puio, every tray dynamic", col.reduce(dynamic_trays="all", measured=trays)),
    ):
        obs = puio.design_observer(model, region=REGION, noise=NOISE, sample_time=DT, process=PROCESS, n_samples=0)
        ests = []
        best_of(lambda obs=obs, ests=ests: ests.append(puio.estimate(obs, t, U0, y, xhat0=x0, dhat0=D0)), 3)
        core = min(e.info["core_time"] for e in ests) / (t.size - 1)
        rows.append(
            dict(
                estimator=name,
                us_per_step=1e6 * core,
                substeps=int(ests[0].info["substeps"]),
                **metrics(t, F, ests[0].dhat),
            )
        )
    n = x0.size
    P0 = np.diag([1e-6] * n + [1e-4, 1e-6])
    Q = np.diag([PROCESS[0]] * n + list(PROCESS[1:]))
    R = NOISE**2 * np.eye(len(trays))
    sensors = np.array(trays) - 1
    if numba_peers.available():
        args = (1.5, 21, col.holdup, sensors, u_rows, y, x0, np.array(D0))
        numba_peers.augmented_ekf(*args[:4], u_rows[:5], y[:5], *args[6:], dt=DT, P0=P0, Q=Q, R=R)  # compile
        dh = []
        tb = best_of(lambda: dh.append(numba_peers.augmented_ekf(*args, dt=DT, P0=P0, Q=Q, R=R)), 3)
        rows.append(dict(estimator="augmented EKF, numba", us_per_step=1e6 * tb / (t.size - 1), **metrics(t, F, dh[0])))
    else:
        rows.append(dict(estimator="augmented EKF, numba (not installed: pip install -e '.[bench]')"))
        dh = None
    k = 200 if quick else 1000
    C = np.zeros((len(trays), n))
    C[np.arange(len(trays)), sensors] = 1.0
    e = numpy_ekf(col.vle, 21, col.holdup, C, t[:k], u_rows[:k], y[:k], x0, np.array(D0), P0=P0, Q=Q, R=R)
    row = dict(estimator=f"augmented EKF, numpy (first {k} samples)", us_per_step=1e6 * e["time_per_step"])
    if dh is not None:
        row["max_diff_to_numba"] = float(np.abs(e["dhat"] - dh[0][:k]).max())
    rows.append(row)
    out["rows"] = rows
    return out


def observer_cost(trays: int, alpha: float) -> dict:
    """Per RK4 step of ``simulate``: the plant alone, and plant + observer, with the four
    composition sensors of ``sensor_layout`` and the job's tuning."""
    col = puio.Column(trays, trays // 2 + 1, 0.5, puio.ConstantVolatility(alpha))
    x0 = col.steady_state(U0, D0)
    meas = list(puio.sensor_layout(col, U0, D0, n_sensors=4, output="composition", noise=NOISE).trays)
    n = 20000 if trays <= 41 else 5000
    plant = plant_step(col, x0, n, 3)
    rows = []
    for name, model in (
        ("compartment", col.reduce(measured=meas)),
        ("every tray dynamic", col.reduce(dynamic_trays="all", measured=meas)),
    ):
        obs = puio.design_observer(model, region=REGION, noise=NOISE, sample_time=DT, process=PROCESS, n_samples=0)
        times = []
        puio._core.solve_totals(reset=True)
        for _ in range(3):
            # the job's noise and feed step: the eliminated trays move at every stage
            kw = dict(t_end=n * DT, dt=DT, u=U0, d=feed, x0=x0, noise=NOISE, seed=1, record_every=n, check_step=False)
            r = puio.simulate(col, obs, **kw)
            times.append(r.info["core_time"] / n)
        both = min(times)
        # the compartment observer's algebraic solves (a debug counter in the compiled core)
        solves, evals, _ = puio._core.solve_totals(reset=True)
        rows.append(
            dict(
                formulation=name,
                plant_us=1e6 * plant,
                both_us=1e6 * both,
                ratio=(both - plant) / plant,
                solves_per_step=solves / (3 * n),
                evaluations_per_solve=evals / solves if solves else 0.0,
            )
        )
    return dict(trays=trays, alpha=alpha, sensors=meas, rows=rows)


def pi_observer(quick: bool) -> dict:
    from puio import examples as ex

    sys_ = ex.paper()
    obs = puio.design_observer(sys_, decay=0.2, radius=30.0)
    n = 3000 if quick else 30000
    tt = np.arange(n + 1) * DT
    us = np.array([ex.PAPER_SCENARIO.deviation(t) for t in tt])
    ds = np.array([[ex.PAPER_PULSE(t), 0.0] for t in tt])
    x0 = puio.simulate(sys_, t_end=DT, dt=DT, u=us[:2], d=ds[:2], x0=np.zeros(5)).x[0]  # algebraic part solved
    runs = []
    kw = dict(t_end=n * DT, dt=DT, u=us, d=ds, x0=x0, xhat0=x0, dhat0=[0.0, 0.0], record_every=10)
    best_of(lambda: runs.append(puio.simulate(sys_, obs, **kw)), 5)
    core = min(r.info["core_time"] for r in runs) / n
    out = dict(states=5, puio_us=1e6 * core)
    if numba_peers.available():
        s0 = np.r_[x0 - obs.M @ (sys_.C @ x0), 0.0, 0.0]
        run, split = numba_peers.plant_observer_loop(sys_, obs, x0, s0, DT, us[:n], ds[:n], 10)
        rec = run()  # compile, and the result to compare
        tb = best_of(run, 5) / n
        out.update(numba_us=1e6 * tb, ratio=tb / core, max_dhat_diff=float(np.abs(split(rec)[1] - runs[0].dhat).max()))
    return out


def print_pi(pi: dict) -> None:
    print("\nThe paper's LPV plant + PI observer (5 states), per RK4 step:")
    if "numba_us" in pi:
        print(
            f"  puio {pi['puio_us']:.3f} µs, naive numba loop {pi['numba_us']:.3f} µs: numba / puio {pi['ratio']:.1f}x "
            f"(max |dhat numba - puio| {pi['max_dhat_diff']:.1e})"
        )
    else:
        print(f"  puio {pi['puio_us']:.3f} µs; numba not installed (pip install -e '.[bench]'): peer skipped")


def main() -> None:
    global PROCESS
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="shorter runs (a smoke run)")
    ap.add_argument("--out", default="bench_peers.json")
    ap.add_argument(
        "--q-zf", type=float, default=PROCESS[2], help="process intensity of zF for every estimator (default 1e-7)"
    )
    ap.add_argument("--job-only", action="store_true", help="only the few-sensor job (its accuracy and cost)")
    ap.add_argument("--pi-only", action="store_true", help="only the paper's LPV plant + PI observer (section 3)")
    args = ap.parse_args()
    PROCESS = (PROCESS[0], PROCESS[1], args.q_zf)
    print(f"machine: {os.cpu_count()} cores (shared: quote the ratios); puio {puio.__version__}")
    if args.pi_only:
        pi = pi_observer(args.quick)
        print_pi(pi)
        with open(args.out, "w") as fh:
            json.dump(dict(pi_observer=pi), fh, indent=2)
        return
    job = few_sensor_job(args.quick)
    ekf = next((r for r in job["rows"] if r["estimator"] == "augmented EKF, numba"), None)
    print(
        f"\n41-tray alpha-1.5 column, composition sensors {job['sensors']}, noise {NOISE} every {DT} min, "
        f"+{STEP:.0%} F at {STEP_AT:.0f} min, {job['samples']} samples, q (x, F, zF) {PROCESS}; "
        f"plant RK4 step {job['plant_us']:.2f} µs\n"
    )
    print("| estimator | F̂ RMS, last 60 min | ẑF max error | µs per step | vs plant step | numba EKF / this |")
    print("|---|---:|---:|---:|---:|---:|")
    for r in job["rows"]:
        if "us_per_step" not in r:
            print(f"| {r['estimator']} | – | – | – | – | – |")
            continue
        acc = (
            (f"{r['F_rms_last_60_min']:.2e}", f"{r['zF_max_error']:.4f}")
            if "F_rms_last_60_min" in r
            else (f"(equal to numba's within {r['max_diff_to_numba']:.0e})" if "max_diff_to_numba" in r else "–", "–")
        )
        vs = f"{ekf['us_per_step'] / r['us_per_step']:.1f}x" if ekf else "–"
        print(
            f"| {r['estimator']} | {acc[0]} | {acc[1]} | {r['us_per_step']:.2f} "
            f"| {r['us_per_step'] / job['plant_us']:.1f}x | {vs} |"
        )
    if args.job_only:
        with open(args.out, "w") as fh:
            json.dump(dict(job=job, process=PROCESS), fh, indent=2)
        return
    costs = [observer_cost(41, 1.5), observer_cost(161, 1.1)]
    print(
        "\nObserver update per RK4 step (simulate with the job's noise and F step: plant + observer minus the plant"
        " alone), four sensors:\n"
    )
    print(
        "| trays | alpha | sensors | formulation | plant µs | plant + observer µs | observer / plant "
        "| tray solves per step | evaluations per solve |"
    )
    print("|---:|---:|---|---|---:|---:|---:|---:|---:|")
    for c in costs:
        for r in c["rows"]:
            counts = ("–", "–")
            if r["solves_per_step"]:
                counts = (f"{r['solves_per_step']:.2f}", f"{r['evaluations_per_solve']:.2f}")
            print(
                f"| {c['trays']} | {c['alpha']} | {c['sensors']} | {r['formulation']} | {r['plant_us']:.2f} "
                f"| {r['both_us']:.2f} | {r['ratio']:.2f}x | {counts[0]} | {counts[1]} |"
            )
    pi = pi_observer(args.quick)
    print_pi(pi)
    with open(args.out, "w") as fh:
        json.dump(dict(job=job, observer_cost=costs, pi_observer=pi), fh, indent=2)


if __name__ == "__main__":
    main()
