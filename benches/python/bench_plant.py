"""A column as plants run it: the 41-tray ethanol–water preset at its well-separated point
(``puio.examples.ethanol_water_column()``: xD >= 0.84, xB <= 0.002), four temperature sensors placed by
``puio.sensor_layout`` (``criterion="information"``, ``unknown=("zF",)``, ``tolerate_loss=True``), 0.05 degC
of noise sampled every 0.5 min, the feed flow measured by a flowmeter (0.002 kmol/min of noise). Prints the
targets' table: the layout, the design time, the bias of zF_hat before a +0.01 step of zF and its error
60 min after it, over several noise seeds; then what the design with both F and zF unknown does there.

    python benches/python/bench_plant.py [--seeds 5] [--out bench_plant.json]

The plant runs at dt = 0.05 min (RK4 on the nonlinear column) from its steady state; the step is at
``T_STEP`` = 120 min and the run ends 120 min after it. The temperatures of the sensor trays are recorded
every 0.5 min with the noise added, and ``puio.estimate`` runs the observer on them with the recorded F.
"bias" is |mean(zF_hat - zF)| over the 30 min before the step; "at +60" is |zF_hat - zF| at 60 min after
it; "10-min mean at +60" averages 55 to 65 min after it (a plant's display filter).
"""

from __future__ import annotations

import argparse
import json
import os
import time

import numpy as np

import puio
from puio.errors import DesignError

T_STEP, AFTER, STEP = 120.0, 120.0, 0.01
NOISE, F_NOISE, SAMPLE = 0.05, 0.002, 0.5
PROCESS = (1e-8, 1e-2, 1e-7)  # state noise, F (unused: measured), zF random walk


def setup() -> tuple:
    plant = puio.examples.ethanol_water_column()
    col, u, d = plant.column, plant.u, plant.d
    layout = puio.sensor_layout(
        col, u, d, n_sensors=4, output="temperature", noise=NOISE, criterion="information",
        unknown=plant.unknown_inputs, tolerate_loss=True,
    )  # fmt: skip
    region = puio.Region(u=[(u[0], u[0]), (u[1], u[1])], d=[(d[0] - 0.02, d[0] + 0.02), (d[1] - 0.02, d[1] + 0.02)])
    return plant, layout, region


def design(plant, layout, region, unknown) -> tuple:
    t0 = time.perf_counter()
    obs = puio.design_observer(
        plant.column, region=region, measured=layout.trays, output="temperature", noise=NOISE,
        sample_time=SAMPLE, process=PROCESS, unknown_inputs=unknown, n_samples=200,
    )  # fmt: skip
    return obs, time.perf_counter() - t0


def run(plant, obs, trays, seed: int) -> dict:
    col, u, d = plant.column, plant.u, plant.d
    stepped = np.array([d[0], d[1] + STEP])
    sim = puio.simulate(
        col, t_end=T_STEP + AFTER, dt=0.05, u=u, d=lambda t: stepped if t >= T_STEP else d,
        record_every=int(round(SAMPLE / 0.05)),
    )  # fmt: skip
    rng = np.random.default_rng(seed)
    xs = sim.x[:, np.asarray(trays) - 1]
    y = col.vle.bubble_point(xs.ravel()).reshape(xs.shape) + NOISE * rng.standard_normal(xs.shape)
    f = sim.d[:, :1] + F_NOISE * rng.standard_normal((sim.t.size, 1))
    t0 = time.perf_counter()
    est = puio.estimate(obs, sim.t, sim.u, y, d=f)
    t, e = est.t, est.dhat[:, 1] - sim.d[:, 1]
    before = (t >= T_STEP - 30) & (t < T_STEP)
    return dict(
        seed=seed,
        bias=float(abs(e[before].mean())),
        sd_before=float(e[before].std()),
        at60=float(abs(e[np.searchsorted(t, T_STEP + 60)])),
        mean60=float(abs(e[(t >= T_STEP + 55) & (t <= T_STEP + 65)].mean())),
        max_after60=float(np.abs(e[t >= T_STEP + 60]).max()),
        estimate_s=time.perf_counter() - t0,
        substeps=est.info["substeps"],
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--out", default=None)
    args = ap.parse_args()
    plant, layout, region = setup()
    p = plant.point
    trays = layout.trays
    print(f"{plant}\nmachine: {os.cpu_count()} cores")
    temps = plant.column.vle.bubble_point(p.x)
    print(f"temperatures {temps.min():.2f} to {temps.max():.2f} degC, xD = {p.xD:.4f}, xB = {p.xB:.2g}")
    print(f"sensor_layout (information, zF unknown, tolerate_loss): {trays}; smallest spacing {np.diff(trays).min()}")
    obs, t_design = design(plant, layout, region, ("zF",))
    print(f"design with F measured: {t_design:.2f} s, {obs}")
    rows = [run(plant, obs, trays, seed) for seed in range(1, args.seeds + 1)]
    print()
    print(
        "| seed | bias before (target < 0.001) | sd before | error at +60 min (target < 0.002) "
        "| 10-min mean at +60 | max after +60 |"
    )
    print("|---:|---:|---:|---:|---:|---:|")
    for r in rows:
        print(
            f"| {r['seed']} | {r['bias']:.2e} | {r['sd_before']:.2e} | {r['at60']:.2e} | {r['mean60']:.2e} | "
            f"{r['max_after60']:.2e} |"
        )
    ok_bias = sum(r["bias"] < 0.001 for r in rows)
    ok_at60 = sum(r["at60"] < 0.002 for r in rows)
    ok_mean = sum(r["mean60"] < 0.002 for r in rows)
    print(
        f"\nbias < 0.001 in {ok_bias}/{len(rows)} seeds; error at +60 min < 0.002 in {ok_at60}/{len(rows)}; "
        f"10-min mean < 0.002 in {ok_mean}/{len(rows)}; design {t_design:.2f} s (target <= 10 s)"
    )
    rep = puio.observability_report(plant.column, plant.u, plant.d, measured=trays, noise=NOISE)
    t0 = time.perf_counter()
    try:
        design(plant, layout, region, ("F", "zF"))
        both = "designed (not refused)"
    except DesignError as exc:
        both = f"refused before solving in {time.perf_counter() - t0:.2f} s: {exc}"
    print(f"\nboth F and zF unknown, same sensors: condition {rep.condition:.3g}, sd(zF) {rep.std['zF']:.3g} "
          f"per noise sd ({rep.std['zF'] / rep.std_alone['zF']:.3g} times zF alone)\n{both}")  # fmt: skip
    if args.out:
        with open(args.out, "w") as fh:
            json.dump(dict(trays=trays, design_s=t_design, runs=rows, both=both), fh, indent=1)


if __name__ == "__main__":
    main()
