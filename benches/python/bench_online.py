"""Running beside a plant: the cost of one-sample ``OnlineEstimator.update`` calls against the batch
``estimate`` on the same record, their agreement, and the coverage of the 2-sigma band of F-hat.

The 41-tray ethanol-water column (``puio.ethanol_water()``, feed tray 21, u = (2.7, 3.2)) with the 4
temperature sensors of ``puio.sensor_layout``, sampled every 0.5 min with 0.05 degC noise; the
nonlinear observer designed for that noise and sampling (``sample_time=0.5``) with the process
intensities ``Q`` below. For the coverage, the truth is a random walk of F and zF with those very
intensities (the noise the standard deviations are stated for), simulated on the full nonlinear
column, over ``SEEDS`` noise seeds; a sample is covered when |F - F-hat| <= 2 sigma, counted from 30
minutes on.

Run: ``python benches/python/bench_online.py`` (about 3 minutes on a 2-core machine; ``--seeds N``
for fewer seeds).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

import puio

U0, D0 = [2.7, 3.2], (1.0, 0.5)
SD, H = 0.05, 0.5
Q = (1e-8, 1e-5, 1e-7)
T_END, PLANT_DT = 120.0, 0.05


def setup() -> tuple[puio.Column, list[int], puio.NonlinearObserver, float]:
    col = puio.Column(41, 21, 0.5, puio.ethanol_water())
    t0 = time.perf_counter()
    layout = puio.sensor_layout(col, U0, D0, n_sensors=4, output="temperature", noise=SD)
    region = puio.Region(u=[(U0[0] - 0.05, U0[0] + 0.05), (U0[1] - 0.05, U0[1] + 0.05)], d=[(0.9, 1.15), (0.45, 0.55)])
    obs = puio.design_observer(
        col, region=region, measured=layout.trays, output="temperature", noise=SD, sample_time=H, process=Q, n_samples=0
    )
    return col, layout.trays, obs, time.perf_counter() - t0


def record(col: puio.Column, trays: list[int], seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Sample times, temperatures, the true F and the true start of one seed."""
    rng = np.random.default_rng(seed)
    n, every = int(round(T_END / PLANT_DT)), int(round(H / PLANT_DT))
    ns = n // every
    F = D0[0] + np.r_[0, np.cumsum(rng.standard_normal(ns) * np.sqrt(Q[1] * H))]
    z = D0[1] + np.r_[0, np.cumsum(rng.standard_normal(ns) * np.sqrt(Q[2] * H))]
    d = np.column_stack([np.repeat(F, every)[: n + 1], np.repeat(z, every)[: n + 1]])
    plant = puio.simulate(col, t_end=T_END, dt=PLANT_DT, u=U0, d=d, record_every=every)
    T = col.vle.bubble_point(plant.x[:, np.array(trays) - 1].ravel()).reshape(-1, len(trays))
    return plant.t, T + SD * rng.standard_normal(T.shape), plant.d[:, 0], plant.x[0]


def timing(obs: puio.NonlinearObserver, t: np.ndarray, y: np.ndarray, x0: np.ndarray, repeats: int = 3) -> dict:
    """Per-sample wall time of the batch and of one-sample updates (best of ``repeats``), and the
    largest difference between their estimates."""
    n = t.size - 1
    batch_best, online_best, core_best = np.inf, np.inf, np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        batch = puio.estimate(obs, t, U0, y, xhat0=x0, dhat0=D0)
        batch_best = min(batch_best, (time.perf_counter() - t0) / n)
        core_best = min(core_best, batch.info["core_time"] / n)
        est = puio.OnlineEstimator(obs, t[0], U0, y[0], xhat0=x0, dhat0=D0)
        xs, ds = [est.estimate.xhat], [est.estimate.dhat]
        t0 = time.perf_counter()
        for k in range(1, t.size):
            e = est.update(t[k], U0, y[k])
            xs.append(e.xhat)
            ds.append(e.dhat)
        online_best = min(online_best, (time.perf_counter() - t0) / n)
    diff = max(float(np.abs(np.array(xs) - batch.xhat).max()), float(np.abs(np.array(ds) - batch.dhat).max()))
    return dict(
        batch_ms=1e3 * batch_best,
        core_ms=1e3 * core_best,
        online_ms=1e3 * online_best,
        max_diff=diff,
        substeps=batch.info["substeps"],
    )


def coverage(obs: puio.NonlinearObserver, col: puio.Column, trays: list[int], seeds: int) -> dict:
    inside2, inside1, rms = [], [], []
    for seed in range(seeds):
        t, y, F, x0 = record(col, trays, seed)
        est = puio.estimate(obs, t, U0, y, xhat0=x0, dhat0=D0)
        late = t >= 30.0
        err = np.abs(est.dhat[late, 0] - F[late])
        sd = est.info["dhat_std"][late, 0]
        inside2.append(np.mean(err <= 2 * sd))
        inside1.append(np.mean(err <= sd))
        rms.append(np.sqrt(np.mean(err**2)))
    return dict(
        two_sigma=float(np.mean(inside2)),
        one_sigma=float(np.mean(inside1)),
        rms=float(np.mean(rms)),
        sigma=float(np.median(sd)),
        seeds=seeds,
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=200)
    args = ap.parse_args()
    col, trays, obs, design_s = setup()
    t, y, _, x0 = record(col, trays, 0)
    tm = timing(obs, t, y, x0)
    cov = coverage(obs, col, trays, args.seeds)
    print(
        f"41-tray ethanol-water column, temperature sensors {trays}, 0.5-min samples, {SD} degC noise, "
        f"{t.size} samples ({T_END:.0f} min); design + sensor layout {design_s:.1f} s; "
        f"{tm['substeps']} RK4 substeps per sample\n"
    )
    print("| | value |")
    print("|---|---:|")
    print(f"| batch `estimate`, per sample | {tm['batch_ms']:.3f} ms |")
    print(f"| batch `estimate`, its compiled run alone, per sample | {tm['core_ms']:.3f} ms |")
    print(f"| one-sample `OnlineEstimator.update`, per sample | {tm['online_ms']:.3f} ms |")
    print(f"| online / batch | {tm['online_ms'] / tm['batch_ms']:.2f}x |")
    print(f"| online / batch's compiled run | {tm['online_ms'] / tm['core_ms']:.2f}x |")
    print(f"| max difference online vs batch (xhat, dhat) | {tm['max_diff']:.1e} |")
    print(f"| 2-sigma coverage of F after 30 min ({cov['seeds']} seeds) | {100 * cov['two_sigma']:.1f} % |")
    print(f"| 1-sigma coverage of F after 30 min | {100 * cov['one_sigma']:.1f} % |")
    print(f"| sigma of F-hat (median) / RMS error of F-hat | {cov['sigma']:.4f} / {cov['rms']:.4f} |")


if __name__ == "__main__":
    main()
