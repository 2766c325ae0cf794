"""Estimation on the nonlinear column: puio's nonlinear PI observer against the polytopic LPV
observer (the paper's method) and an augmented extended Kalman filter in numpy (the peer a
practitioner writes), on the same plant, sensors and noise; and the cost of the observer.

Run: ``python benches/python/bench_nonlinear.py`` (about two minutes on 2 cores; ``--quick`` shortens the
EKF runs). Prints markdown tables (the README's) and writes ``bench_nonlinear.json``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import time

import numpy as np

import puio
from puio.studies.reproduce import OWN_BOX, OWN_DESIGN, OWN_SCENARIO
from puio.testing.ekf import augmented_ekf

HOLDUPS = [0.073, 0.1, 0.69, 0.1, 189.4]
BOX5 = dict(u=[(1.10, 1.25), (1.62, 1.76)], d=[(1.0, 1.0), (0.5, 0.5)])
EDGE_WINDOW = 15.0
#: Process-noise intensities (per minute) of the states, of F and of zF: both estimators.
PROCESS = (1e-6, 1e-2, 1e-4)


def pulse(t: float) -> list[float]:
    return [1.0 + (0.08 if 120 <= t < 140 else 0.0), 0.5]


def f_metrics(t: np.ndarray, d: np.ndarray, dhat: np.ndarray, edges: tuple[float, ...], start: float = 30.0) -> dict:
    """True errors of the unknown-input estimate: |F - Fhat| after the start-up outside the windows
    of EDGE_WINDOW minutes after each edge, inside them past their first 10 minutes, RMS, zF."""
    eF, ez = np.abs(dhat[:, 0] - d[:, 0]), np.abs(dhat[:, 1] - d[:, 1])
    after = t >= start
    win = np.zeros(t.size, bool)
    late = np.zeros(t.size, bool)
    for e in edges:
        win |= (t >= e) & (t < e + EDGE_WINDOW)
        late |= (t >= e + 10.0) & (t < e + EDGE_WINDOW)
    return dict(
        F_max_outside_edges=float(eF[after & ~win].max()),
        F_max_10_to_15_min_after_edges=float(eF[late].max()),
        F_rms=float(np.sqrt(np.mean(eF[after] ** 2))),
        zF_max=float(ez[after].max()),
    )


def five_tray(quick: bool) -> dict:
    """puio's nonlinear observer, the LPV observer and the EKF on the same plant, sensors, noise and
    sampling (0.05 min). puio's observer and the EKF each get the random-walk intensity of F from
    Q_F in {1e-3, 1e-2, 1e-1, 1} that gives the smallest RMS error of F with the noise (the other
    intensities are PROCESS), and keep it noise-free."""
    col = puio.Column(5, 3, HOLDUPS, puio.ethanol_water())
    dt, std = 0.05, 1e-3
    u = OWN_SCENARIO.absolute
    edges = (120.0, 140.0)
    runs = {
        nz: puio.simulate(col, None, t_end=OWN_SCENARIO.t_end, dt=dt, u=u, d=pulse, noise=nz, seed=7, record_every=1)
        for nz in (None, std)
    }
    C = np.zeros((2, 5))
    C[0, 1] = C[1, 3] = 1.0
    runs = {nz: dataclasses.replace(r, y=r.y[:, [1, 3]]) for nz, r in runs.items()}  # sensors: trays 2 and 4
    n_ekf = runs[None].t.size if not quick else int(160 / dt) + 1
    out: dict = {}

    def puio_run(qF: float, nz: float | None) -> tuple[dict, float]:
        obs = puio.design_observer(
            col,
            region=puio.Region(**BOX5),
            measured=[2, 4],
            noise=std,
            sample_time=dt,
            process=(PROCESS[0], qF, PROCESS[2]),
            n_samples=0,
        )
        r = runs[nz]
        t0 = time.perf_counter()
        est = puio.estimate(obs, r.t, r.u, r.y)
        step = (time.perf_counter() - t0) / (r.t.size - 1)
        return f_metrics(r.t, r.d, est.dhat, edges), step

    def ekf_run(qF: float, nz: float | None) -> tuple[dict, float]:
        r = runs[nz]
        e = augmented_ekf(
            col.vle,
            col.feed_tray,
            col.holdup,
            C,
            r.t[:n_ekf],
            r.u[:n_ekf],
            r.y[:n_ekf],
            r.x[0],
            np.array([1.0, 0.5]),
            P0=np.diag([1e-4] * 5 + [1e-2, 1e-4]),
            Q=np.diag([PROCESS[0]] * 5 + [qF, PROCESS[2]]),
            R=std**2 * np.eye(2),
        )
        return f_metrics(r.t[:n_ekf], r.d[:n_ekf], e["dhat"], edges), e["time_per_step"]

    for name, run in (("puio_nonlinear", puio_run), ("numpy_ekf", ekf_run)):
        sweep = {qF: run(qF, std) for qF in (1e-3, 1e-2, 1e-1, 1.0)}
        best = min(sweep, key=lambda q: sweep[q][0]["F_rms"])
        clean, step = run(best, None)
        out[name] = dict(q_F=best, noisy=sweep[best][0], noise_free=clean, time_per_step_us=1e6 * step)
    red = col.reduce()
    poly = red.polytope(L=OWN_BOX[0], V=OWN_BOX[1], d=(1.0, 0.5))
    lpv = puio.design_observer(poly, **OWN_DESIGN)
    lpv_m = {}
    for nz, r in runs.items():
        est = puio.estimate(lpv, r.t, r.u, r.y, xhat0=r.x[0], dhat0=[1.0, 0.5])
        lpv_m["noise_free" if nz is None else "noisy"] = f_metrics(r.t, r.d, est.dhat, edges)
    out["lpv_observer"] = dict(q_F=None, **lpv_m, time_per_step_us=float("nan"))
    out["ekf_horizon_min"] = float(runs[None].t[n_ekf - 1])
    return out


def forty_one_tray() -> dict:
    col = puio.Column(41, 21, 0.5, puio.ConstantVolatility(1.5))
    red = col.reduce()
    region = puio.Region(u=[(2.65, 2.76), (3.15, 3.26)], d=[(1.0, 1.0), (0.5, 0.5)])
    t0 = time.perf_counter()
    obs = puio.design_observer(red, region=region, n_samples=0)
    design = time.perf_counter() - t0
    u0 = [2.70629, 3.20629]
    res = puio.simulate(red, obs, t_end=130.0, dt=0.02, u=u0, d=lambda t: [1.0 if t < 10 else 1.05, 0.5])
    after = res.t >= 70.0  # 60 minutes after the step
    within = float(np.abs(res.dhat[after, 0] - 1.05).max() / 0.05)
    bias = []
    for u in [(2.65, 3.15), (2.65, 3.26), (2.76, 3.15), (2.76, 3.26), tuple(u0)]:
        x = col.steady_state(u, [1.0, 0.5])
        r = puio.simulate(
            red, obs, t_end=300.0, dt=0.02, u=u, d=[1.0, 0.5], xhat0=np.clip(x + 2e-3, 0, 1), dhat0=[1.02, 0.5]
        )
        bias.append(float(abs(r.dhat[-1, 0] - 1.0)))
    return dict(
        design_time_s=design,
        step_error_after_60_min_fraction_of_step=within,
        zF_max=float(np.abs(res.dhat[:, 1] - 0.5).max()),
        steady_state_bias_percent_max=100 * max(bias),
    )


def cost(trays: int, vle: str) -> dict:
    """Per RK4 step: nonlinear plant alone, and plant + nonlinear observer (compiled loop)."""
    v = puio.ConstantVolatility(1.5) if vle == "cv" else puio.ethanol_water()
    col = puio.Column(trays, trays // 2 + 1, 0.5, v)
    u0 = [2.70629, 3.20629]
    x0 = col.steady_state(u0, [1.0, 0.5])
    region = puio.Region(u=[(u0[0] - 0.02, u0[0] + 0.02), (u0[1] - 0.02, u0[1] + 0.02)], d=[(1.0, 1.0), (0.5, 0.5)])
    meas = [2, trays // 4, trays // 2 + 1, 3 * trays // 4, trays - 1]
    obs = puio.design_observer(col, region=region, measured=meas, n_samples=0)
    n, dt = 20000, 0.01
    best = {}
    for name, o in (("plant", None), ("plant_observer", obs)):
        times = []
        for _ in range(3):
            r = puio.simulate(col, o, t_end=n * dt, dt=dt, u=u0, d=[1.0, 0.5], x0=x0, record_every=n, check_step=False)
            times.append(r.info["core_time"] / n)
        best[name] = min(times)
    return dict(
        trays=trays,
        vle=vle,
        sensors=len(meas),
        plant_us=1e6 * best["plant"],
        plant_observer_us=1e6 * best["plant_observer"],
        ratio=best["plant_observer"] / best["plant"],
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--quick", action="store_true", help="EKF on the first 160 minutes only")
    ap.add_argument("--out", default="bench_nonlinear.json")
    args = ap.parse_args()
    print(f"machine: {os.cpu_count()} cores; puio {puio.__version__}")
    five = five_tray(args.quick)
    print("\n5-tray ethanol-water column (the full nonlinear column is the plant), operating point moving over")
    print("the box, 0.08 pulse in F on 120-140 min, sensors on trays 2 and 4, sampled every 0.05 min; |F - Fhat|")
    print(f"after a 30-minute start-up (EKF over the first {five['ekf_horizon_min']:.0f} min)")
    print("\n| estimator | Q_F | noise | max outside 15 min after edges | max 10-15 min after edges | RMS | zF max |")
    print("|---|---:|---|---:|---:|---:|---:|")
    for name in ("puio_nonlinear", "numpy_ekf", "lpv_observer"):
        r = five[name]
        for case, label in (("noise_free", "none"), ("noisy", "0.001")):
            m = r[case]
            print(
                f"| {name} | {r['q_F']} | {label} | {m['F_max_outside_edges']:.4f} "
                f"| {m['F_max_10_to_15_min_after_edges']:.4f} | {m['F_rms']:.4f} | {m['zF_max']:.4f} |"
            )
    ratio = five["numpy_ekf"]["time_per_step_us"] / five["puio_nonlinear"]["time_per_step_us"]
    print(
        f"\ncost per step (observer alone on the record): puio {five['puio_nonlinear']['time_per_step_us']:.1f} µs, "
        f"numpy EKF {five['numpy_ekf']['time_per_step_us']:.0f} µs: {ratio:.0f}x\n"
    )
    forty = forty_one_tray()
    print("41-tray column (alpha 1.5, feed 21, reduced model, 38 sensors), +5 % step in F at 10 min:")
    for k, v in forty.items():
        print(f"  {k}: {v:.4g}")
    print("\n| trays | VLE | sensors | plant µs/step | plant + observer µs/step | ratio |")
    print("|---:|---|---:|---:|---:|---:|")
    costs = [cost(41, "cv"), cost(41, "ew"), cost(161, "cv")]
    for c in costs:
        print(
            f"| {c['trays']} | {c['vle']} | {c['sensors']} | {c['plant_us']:.2f} | {c['plant_observer_us']:.2f} "
            f"| {c['ratio']:.2f} |"
        )
    with open(args.out, "w") as fh:
        json.dump(dict(five_tray=five, forty_one_tray=forty, cost=costs), fh, indent=2)


if __name__ == "__main__":
    main()
