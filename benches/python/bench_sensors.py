"""Four temperature sensors on long columns: accuracy of the nonlinear observer with 4 sensors placed by
``puio.sensor_layout`` on the nonlinear column, design times at 41, 81 and 161 trays, for both
formulations (every tray a state; the compartment model), and the observer against the augmented EKF
in numpy (``puio.testing.ekf.augmented_ekf``) on the same recorded temperatures. Prints the README's
tables.

    python benches/python/bench_sensors.py [--out bench_sensors.json]

A +5 % step of F at 10 min; "within" is max |F - F_hat| from 60 min after the step to the end, as a
fraction of the step; "bias" is |mean F_hat - F| over the last 30 minutes, in % of F.
"""

from __future__ import annotations

import argparse
import json
import os
import time

import numpy as np

import puio
from puio.testing.ekf import augmented_ekf

D0 = (1.0, 0.5)
STEP = 0.05


def accuracy(vle: str, output: str, formulation: str, noise: float | None) -> dict:
    col = puio.Column(41, 21, 0.5, puio.ConstantVolatility(1.5) if vle == "cv" else puio.ethanol_water())
    u0 = [2.70629, 3.20629] if vle == "cv" else [2.7, 3.2]
    sd = 0.05 if output == "temperature" else 1e-3  # the design's noise (degC or mole fraction)
    layout = puio.sensor_layout(col, u0, D0, n_sensors=4, output=output, noise=sd)
    region = puio.Region(u=[(u0[0] - 0.05, u0[0] + 0.05), (u0[1] - 0.05, u0[1] + 0.05)], d=[(0.95, 1.1), (0.45, 0.55)])
    model = col if formulation == "dynamic" else col.reduce(measured=layout.trays, output=output)
    t0 = time.perf_counter()
    obs = puio.design_observer(
        model,
        region=region,
        measured=layout.trays if formulation == "dynamic" else None,
        output=output,
        noise=sd,
        process=(1e-6, 1e-4, 1e-6),
        n_samples=0,
    )
    design = time.perf_counter() - t0
    res = puio.simulate(
        col,
        obs,
        t_end=200.0,
        dt=0.01,
        u=u0,
        d=lambda t: [1.0 if t < 10 else 1.0 + STEP, 0.5],
        noise=noise,
        seed=1,
        record_every=10,
        check_step=False,
    )
    after, last = res.t >= 70.0, res.t >= 170.0
    e = np.abs(res.dhat[:, 0] - (1.0 + STEP))
    settle = res.t[(res.t > 10) & (e > 0.15 * STEP)]
    return dict(
        vle=vle,
        output=output,
        formulation=formulation,
        sensors=layout.trays,
        noise=noise,
        design_s=design,
        within_fraction_of_step=float(e[after].max() / STEP),
        bias_percent=float(abs(res.dhat[last, 0].mean() - (1.0 + STEP)) / (1.0 + STEP) * 100),
        settle_15_percent_min=float(settle.max() - 10.0) if settle.size else 0.0,
    )


def against_ekf() -> dict:
    """41-tray ethanol-water column, 4 temperature sensors sampled every 0.05 min with 0.05 degC noise,
    +5 % step of F at 10 min: puio's observers (``estimate`` on the samples) and the numpy EKF on the
    same samples, each with the random-walk intensity of F (from 1e-5 to 1e-2) that gives it the
    smallest RMS error of F after 30 minutes."""
    col = puio.Column(41, 21, 0.5, puio.ethanol_water())
    u0, h, sd = [2.7, 3.2], 0.05, 0.05
    layout = puio.sensor_layout(col, u0, D0, n_sensors=4, output="temperature", noise=sd)
    region = puio.Region(u=[(u0[0] - 0.05, u0[0] + 0.05), (u0[1] - 0.05, u0[1] + 0.05)], d=[(0.95, 1.1), (0.45, 0.55)])
    plant = puio.simulate(
        col, t_end=150.0, dt=0.01, u=u0, d=lambda t: [1.0 if t < 10 else 1.0 + STEP, 0.5], record_every=5
    )
    # the samples a historian keeps: the compositions' bubble points plus noise, every 0.05 min
    rng = np.random.default_rng(7)
    T = col.vle.bubble_point(plant.x[:, np.array(layout.trays) - 1].ravel()).reshape(-1, 4)
    y = T + sd * rng.standard_normal(T.shape)
    t, F = plant.t, plant.d[:, 0]
    late = t >= 40.0

    def metrics(dhat: np.ndarray) -> dict:
        e = np.abs(dhat[:, 0] - F)
        return dict(
            rms=float(np.sqrt(np.mean(e[late] ** 2))),
            max_after_60=float(e[t >= 70].max()),
            bias_percent=float(abs(dhat[t >= 120, 0].mean() - F[-1]) / F[-1] * 100),
        )

    out: dict = {"sensors": layout.trays}
    for form in ("dynamic", "compartment"):
        best = None
        for q in (1e-5, 1e-4, 1e-3, 1e-2):
            model = col if form == "dynamic" else col.reduce(measured=layout.trays, output="temperature")
            obs = puio.design_observer(
                model,
                region=region,
                measured=layout.trays if form == "dynamic" else None,
                output="temperature",
                noise=sd,
                sample_time=h,
                process=(1e-6, q, q / 100),
                n_samples=0,
            )
            est = puio.estimate(obs, t, u=u0, y=y, xhat0=plant.x[0], dhat0=list(D0))
            m = dict(q_F=q, **metrics(est.dhat), us_per_sample=1e6 * est.info["core_time"] / (t.size - 1))
            if best is None or m["rms"] < best["rms"]:
                best = m
        out[f"puio_{form}"] = best
    best = None
    n = col.trays
    C = np.zeros((4, n))
    C[np.arange(4), np.array(layout.trays) - 1] = 1.0
    for q in (1e-5, 1e-4, 1e-3, 1e-2):
        ekf = augmented_ekf(
            col.vle,
            col.feed_tray,
            col.holdup,
            C,
            t,
            np.tile(u0, (t.size, 1)),
            y,
            plant.x[0],
            np.array(D0),
            P0=np.diag([1e-4] * n + [1e-2, 1e-4]),
            Q=np.diag([1e-6] * n + [q, q / 100]),
            R=sd**2 * np.eye(4),
            output="temperature",
        )
        m = dict(q_F=q, **metrics(ekf["dhat"]), us_per_sample=1e6 * ekf["time_per_step"])
        if best is None or m["rms"] < best["rms"]:
            best = m
    out["numpy_ekf"] = best
    return out


def design_time(trays: int, formulation: str) -> dict:
    col = puio.Column(trays, trays // 2 + 1, 0.5, puio.ConstantVolatility(1.5))
    u0 = [2.70629, 3.20629]
    region = puio.Region(u=[(2.68, 2.73), (3.18, 3.23)], d=[(0.95, 1.1), (0.45, 0.55)])
    t0 = time.perf_counter()
    meas = puio.sensor_layout(col, u0, D0, n_sensors=4, noise=1e-3).trays
    model = col if formulation == "dynamic" else col.reduce(measured=meas)
    puio.design_observer(model, region=region, measured=meas if formulation == "dynamic" else None, n_samples=0)
    return dict(trays=trays, formulation=formulation, layout_and_design_s=time.perf_counter() - t0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--out", default="bench_sensors.json")
    args = ap.parse_args()
    print(f"machine: {os.cpu_count()} cores; puio {puio.__version__}")
    rows = []
    for vle, output in (("cv", "composition"), ("ew", "temperature")):
        for form in ("dynamic", "compartment"):
            for noisy in (False, True):
                sd = (0.05 if output == "temperature" else 1e-3) if noisy else None
                rows.append(accuracy(vle, output, form, sd))
    print("\n41 trays, 4 sensors (sensor_layout), +5 % step of F at 10 min, nonlinear column as the plant:\n")
    print("| column | sensors | formulation | noise | design s | max error after 60 min | bias % | within 15 % after |")
    print("|---|---|---|---:|---:|---:|---:|---:|")
    for r in rows:
        col = "alpha 1.5" if r["vle"] == "cv" else "ethanol-water"
        unit = "" if r["noise"] is None else (" degC" if r["output"] == "temperature" else "")
        print(
            f"| {col} | {r['output']} {r['sensors']} | {r['formulation']} | {r['noise'] or 0}{unit} "
            f"| {r['design_s']:.2f} | {100 * r['within_fraction_of_step']:.1f} % | {r['bias_percent']:.3f} "
            f"| {r['settle_15_percent_min']:.1f} min |"
        )
    peer = against_ekf()
    print(
        f"\nthe same 41-tray ethanol-water column, temperature sensors {peer['sensors']} sampled every 0.05 min "
        "(0.05 degC noise), +5 % step of F at 10 min; the observers and the EKF on the same samples, each with its "
        "best Q_F; |F - F_hat|:\n"
    )
    print("| estimator | Q_F | RMS after 30 min | max after 60 min | bias % | µs per sample | cost vs EKF |")
    print("|---|---:|---:|---:|---:|---:|---:|")
    for name in ("puio_dynamic", "puio_compartment", "numpy_ekf"):
        r = peer[name]
        print(
            f"| {name} | {r['q_F']:g} | {r['rms']:.4f} | {r['max_after_60']:.4f} | {r['bias_percent']:.3f} "
            f"| {r['us_per_sample']:.1f} | {r['us_per_sample'] / peer['numpy_ekf']['us_per_sample']:.4f} |"
        )
    times = [design_time(n, f) for n in (41, 81, 161) for f in ("dynamic", "compartment")]
    print("\nsensor layout + observer design, 4 composition sensors (alpha 1.5):\n")
    print("| trays | formulation | seconds |")
    print("|---:|---|---:|")
    for t in times:
        print(f"| {t['trays']} | {t['formulation']} | {t['layout_and_design_s']:.2f} |")
    with open(args.out, "w") as f:
        json.dump(dict(accuracy=rows, ekf=peer, design=times), f, indent=2)


if __name__ == "__main__":
    main()
