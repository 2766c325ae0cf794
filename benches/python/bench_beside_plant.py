"""Running beside a plant, end to end on historian-like data: the targets of the online estimator,
checked on exports made as a plant historian writes them.

Two records of the 41-tray ethanol-water column, each simulated by ``puio.simulate`` (dt = 0.05 min,
RK4 on the nonlinear column) and turned into a historian export: the 4 temperature sensors of
``puio.sensor_layout`` sampled every 0.5 min with 0.05 degC noise, +-2 s uniform jitter on the time
stamps, 2 % of the sensor readings NaN at random, one 10-min gap (20 rows removed), one row written
twice; a pandas DataFrame with named columns (``TI-1xx`` for the sensor on tray xx, ``FC-L``/``FC-V``
for the inputs, ``FI-F`` for the feed flowmeter) and a datetime index, passed through
``puio.online.prepare(..., sensors={...}, inputs={...}, duplicates="last")``. The estimates are those
of ``puio.estimate(observer, samples)`` and of one-sample ``OnlineEstimator.update`` calls.

1. The pinched point (``puio.examples.pinched_ethanol_water_column()``), F and zF unknown, +5 % step
   of F at ``T_STEP``.
2. The well-separated preset (``puio.examples.ethanol_water_column()``) with F measured (``FI-F``
   sampled with the temperatures, 0.002 kmol/min of noise), +0.01 step of zF at ``T_STEP``.
3. Design and tuning times (``puio.online.tune`` on the pinched record, a small grid).

The accuracy figures are the worst over ``--seeds`` noise seeds (defects, where they fall, and noise
drawn per seed); online against batch and the cost are measured on the first seed (best of 3). Two
remedies are run beside the plain estimates: the pinched observer's ``process`` tuned from the first
record by ``puio.online.tune``, and the gaps predicted through (a row of NaN readings one nominal step
after the last sample before each gap, so the observer stops correcting with the last reading there;
without it the last reading, its noise included, is held over the whole gap). Prints one table with
each target, the measured value and PASS/MISS, then the figures of each seed. About a minute.

    python benches/python/bench_beside_plant.py [--seeds 10]
"""

from __future__ import annotations

import argparse
import os
import time
import warnings
from dataclasses import dataclass, replace

# one BLAS thread (unless set): the designs' matrices are small, and on a shared machine more threads
# only wait for each other (docs/historian.md); OPENBLAS_NUM_THREADS=2 to measure without it
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

import puio  # noqa: E402
import puio.online  # noqa: E402
from puio.online import Flag  # noqa: E402

SD, F_SD, H = 0.05, 0.002, 0.5  # degC, kmol/min, min
PLANT_DT, T_STEP, T_END, STARTUP = 0.05, 90.0, 180.0, 30.0
JITTER_S, MISSING, GAP_ROWS = 2.0, 0.02, 20
STAMP0 = pd.Timestamp("2026-03-02 06:00")
# pinched point: random walks of F and zF as in bench_online.py (the intensities its coverage is for)
PINCHED_Q = (1e-8, 1e-5, 1e-7)
# well-separated preset, F measured: as in bench_plant.py and docs/sensors.md
SEPARATED_Q = (1e-8, 1e-2, 1e-7)
TUNE_GRID = {"q_x": [1e-8], "q_F": [1e-6, 1e-5, 1e-4, 1e-3], "q_zF": [1e-8, 1e-7, 1e-6]}


@dataclass
class Case:
    name: str
    column: puio.Column
    u: np.ndarray
    d: np.ndarray
    trays: list[int]
    region: puio.Region
    unknown: tuple[str, ...]
    step: int  # which of (F, zF) steps
    size: float
    design_s: float = 0.0
    observer: object = None


def pinched_case() -> Case:
    p = puio.examples.pinched_ethanol_water_column()
    u, d = np.asarray(p.u), np.asarray(p.d)
    layout = puio.sensor_layout(p.column, u, d, n_sensors=4, output="temperature", noise=SD)
    region = puio.Region(u=[(u[0] - 0.05, u[0] + 0.05), (u[1] - 0.05, u[1] + 0.05)], d=[(0.9, 1.15), (0.45, 0.55)])
    return Case("pinched", p.column, u, d, [int(s) for s in layout.trays], region, ("F", "zF"), 0, 0.05 * d[0])


def separated_case() -> Case:
    p = puio.examples.ethanol_water_column()
    u, d = np.asarray(p.u), np.asarray(p.d)
    layout = puio.sensor_layout(
        p.column, u, d, n_sensors=4, output="temperature", noise=SD, criterion="information",
        unknown=p.unknown_inputs, tolerate_loss=True,
    )  # fmt: skip
    region = puio.Region(u=[(u[0], u[0]), (u[1], u[1])], d=[(d[0] - 0.02, d[0] + 0.02), (d[1] - 0.02, d[1] + 0.02)])
    return Case("separated", p.column, u, d, [int(s) for s in layout.trays], region, p.unknown_inputs, 1, 0.01)


def design(case: Case, process: tuple[float, float, float], n_samples: int) -> None:
    t0 = time.perf_counter()
    case.observer = puio.design_observer(
        case.column, region=case.region, measured=case.trays, output="temperature", noise=SD, sample_time=H,
        process=process, unknown_inputs=case.unknown, n_samples=n_samples,
    )  # fmt: skip
    case.design_s = time.perf_counter() - t0


def plant(case: Case) -> puio.SimulationResult:
    """The true run (noise-free), recorded at every plant step."""
    stepped = case.d.copy()
    stepped[case.step] += case.size
    return puio.simulate(
        case.column, t_end=T_END, dt=PLANT_DT, u=case.u, d=lambda t: stepped if t >= T_STEP else case.d
    )


def truth(run: puio.SimulationResult, t: np.ndarray) -> np.ndarray:
    """The true (F, zF) at the sample times (the step held, as the plant ran it)."""
    idx = np.clip(np.searchsorted(run.t, t + 1e-9, side="right") - 1, 0, run.t.size - 1)
    return run.d[idx]


def export(case: Case, run: puio.SimulationResult, seed: int, flowmeter: bool) -> pd.DataFrame:
    """The historian export of one noise seed: jittered stamps, missing readings, a gap, a duplicate."""
    rng = np.random.default_rng(seed)
    nominal = np.arange(0.0, T_END + 1e-9, H)
    t = nominal + rng.uniform(-JITTER_S, JITTER_S, nominal.size) / 60.0
    t[0], t[-1] = 0.0, min(t[-1], T_END)
    x = np.array([np.interp(t, run.t, run.x[:, tr - 1]) for tr in case.trays]).T
    temps = case.column.vle.bubble_point(x.ravel()).reshape(x.shape) + SD * rng.standard_normal(x.shape)
    lost = rng.random(temps.shape) < MISSING
    lost[0] = False  # the estimators start from the first sample's temperatures
    temps[lost] = np.nan
    cols = {f"TI-1{tr:02d}": temps[:, i] for i, tr in enumerate(case.trays)}
    cols["FC-L"], cols["FC-V"] = case.u[0], case.u[1]
    if flowmeter:
        cols["FI-F"] = truth(run, t)[:, 0] + F_SD * rng.standard_normal(t.size)
    names = list(cols)
    order = [names[i] for i in rng.permutation(len(names))]  # the tag list's order, not the trays'
    frame = pd.DataFrame({k: cols[k] for k in order}, index=STAMP0 + pd.to_timedelta(t * 60.0, unit="s"))
    dup = int(rng.integers(20, t.size - 20))
    gap = int(rng.integers(40, t.size - GAP_ROWS - 40))
    while abs(gap - dup) < GAP_ROWS + 2:
        gap = int(rng.integers(40, t.size - GAP_ROWS - 40))
    frame = pd.concat([frame.iloc[: dup + 1], frame.iloc[dup : dup + 1], frame.iloc[dup + 1 :]])
    keep = np.ones(len(frame), bool)
    g = gap + (gap > dup)
    keep[g : g + GAP_ROWS] = False
    return frame[keep]


def prepare(case: Case, frame: pd.DataFrame, flowmeter: bool) -> puio.online.Samples:
    inputs = {"FC-L": "L", "FC-V": "V"}
    if flowmeter:
        inputs["FI-F"] = "F"
    return puio.online.prepare(
        frame, sensors={f"TI-1{tr:02d}": tr for tr in case.trays}, inputs=inputs, observer=case.observer,
        duplicates="last",
    )  # fmt: skip


def accuracy(case: Case, run, samples, est) -> dict:
    t, d = est.t, truth(run, est.t)
    e = est.dhat - d
    q = case.step
    before = (t >= T_STEP - 30.0) & (t < T_STEP)
    late = t >= STARTUP
    at60 = int(np.argmin(np.abs(t - (T_STEP + 60.0))))
    sd = est.info["dhat_std"]
    return dict(
        at60=abs(e[at60, q]) / (case.size if q == 0 else 1.0),
        mean60=abs(e[(t >= T_STEP + 55.0) & (t <= T_STEP + 65.0), q].mean()) / (case.size if q == 0 else 1.0),
        bias=abs(e[before, q].mean()) / (d[0, 0] if q == 0 else 1.0),
        zmax=float(np.abs(e[late, 1]).max()),
        cover=float(np.mean(np.abs(e[late, q]) <= 2 * sd[late, q])),
        sigma=float(np.median(sd[late, q])),
        gap=float(samples.t[np.argmax(np.diff(samples.t)) + 1]) - T_STEP,
        flagged=int(np.count_nonzero(est.info["flags"] & (Flag.OUTSIDE_REGION | Flag.DHAT_AT_BOUND))),
        n=int(t.size),
        gaps=int(samples.info["gaps"]),
        missing=int(samples.count(Flag.Y_MISSING)),
    )


def online(case: Case, samples, repeats: int = 3) -> dict:
    """One-sample updates against the batch on the same samples: largest difference, cost ratio."""
    obs, n = case.observer, len(samples) - 1
    d = samples.d
    batch_s, online_s = np.inf, np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        batch = puio.estimate(obs, samples)
        batch_s = min(batch_s, (time.perf_counter() - t0) / n)
        est = puio.OnlineEstimator(obs, samples.t[0], samples.u[0], samples.y[0], d0=None if d is None else d[0])
        xs, ds = [est.estimate.xhat], [est.estimate.dhat]
        t0 = time.perf_counter()
        for k in range(1, n + 1):
            e = est.update(
                samples.t[k], samples.u[k], samples.y[k], d=None if d is None else d[k], flags=samples.flags[k]
            )
            xs.append(e.xhat)
            ds.append(e.dhat)
        online_s = min(online_s, (time.perf_counter() - t0) / n)
    diff = max(float(np.abs(np.array(xs) - batch.xhat).max()), float(np.abs(np.array(ds) - batch.dhat).max()))
    return dict(diff=diff, batch_ms=1e3 * batch_s, online_ms=1e3 * online_s, ratio=online_s / batch_s)


def predict_through_gaps(s: puio.online.Samples) -> puio.online.Samples:
    """The samples with a row of NaN readings one nominal step after the last sample before each gap
    (inputs held): the observer's correction stops there and the model predicts through the gap,
    instead of holding the last reading (and its noise) over the whole gap."""
    k = np.flatnonzero(s.flags & Flag.GAP)
    step = s.info["median_step"]
    nan = np.full((k.size, s.y.shape[1]), np.nan)

    def insert(a: np.ndarray | None, rows: np.ndarray) -> np.ndarray | None:
        return None if a is None else np.insert(a, k, rows, axis=0)

    return replace(
        s, t=np.insert(s.t, k, s.t[k - 1] + step), u=insert(s.u, s.u[k - 1]), y=insert(s.y, nan),
        d=insert(s.d, None if s.d is None else s.d[k - 1]),
        flags=np.insert(s.flags, k, int(Flag.Y_MISSING | Flag.GAP)),
    )  # fmt: skip


def run_case(
    case: Case, seeds: int, flowmeter: bool, through_gaps: bool = False, timing: bool = True
) -> tuple[dict, dict | None, list]:
    run = plant(case)
    rows, first = [], None
    for seed in range(1, seeds + 1):
        samples = prepare(case, export(case, run, seed, flowmeter), flowmeter)
        if through_gaps:
            samples = predict_through_gaps(samples)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", puio.PlausibilityWarning)  # counted per seed instead
            est = puio.estimate(case.observer, samples)
        rows.append(accuracy(case, run, samples, est))
        if first is None:
            first = samples
    worst = {k: max(r[k] for r in rows) for k in ("at60", "mean60", "bias", "zmax")}
    worst["cover"] = float(np.mean([r["cover"] for r in rows]))
    return worst, online(case, first) if timing else None, [run, first, rows]


def pinched_rows(name: str, acc: dict, seeds: list[dict]) -> list[tuple]:
    ok60 = sum(r["at60"] <= 0.10 for r in seeds)
    return [
        (name, "abs(F_hat - F) at +60 min / step, worst seed", "<= 10 %", f"{100 * acc['at60']:.1f} %",
         acc["at60"] <= 0.10),
        (name, "... seeds within 10 %", "all", f"{ok60}/{len(seeds)}", ok60 == len(seeds)),
        (name, "... its 10-min mean (+55 to +65 min) / step, worst seed", "<= 10 %", f"{100 * acc['mean60']:.1f} %",
         acc["mean60"] <= 0.10),
        (name, "bias of F_hat before the step / F", "< 0.5 %", f"{100 * acc['bias']:.3f} %", acc["bias"] < 0.005),
        (name, f"max abs(zF_hat - zF) after {STARTUP:.0f} min", "<= 0.005", f"{acc['zmax']:.4f}",
         acc["zmax"] <= 0.005),
    ]  # fmt: skip


def separated_rows(name: str, acc: dict, seeds: list[dict]) -> list[tuple]:
    ok60 = sum(r["at60"] <= 0.002 for r in seeds)
    return [
        (name, "abs(zF_hat - zF) at +60 min, worst seed", "<= 0.002", f"{acc['at60']:.4f}", acc["at60"] <= 0.002),
        (name, "... seeds within 0.002", "all", f"{ok60}/{len(seeds)}", ok60 == len(seeds)),
        (name, "... its 10-min mean (+55 to +65 min), worst seed", "<= 0.002", f"{acc['mean60']:.4f}",
         acc["mean60"] <= 0.002),
        (name, "bias of zF_hat before the step", "< 0.001", f"{acc['bias']:.5f}", acc["bias"] < 0.001),
    ]  # fmt: skip


def online_rows(name: str, on: dict) -> list[tuple]:
    return [
        (name, "online vs batch, max difference", "<= 1e-9", f"{on['diff']:.1e}", on["diff"] <= 1e-9),
        (name, "online / batch cost per sample", "<= 2x",
         f"{on['ratio']:.2f}x ({on['online_ms']:.2f} / {on['batch_ms']:.2f} ms)", on["ratio"] <= 2.0),
    ]  # fmt: skip


def mark(ok: bool | None) -> str:
    return "" if ok is None else "PASS" if ok else "MISS"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=10)
    args = ap.parse_args()
    start = time.perf_counter()
    load0 = os.getloadavg()[0]
    pin, sep = pinched_case(), separated_case()
    design(pin, PINCHED_Q, 0)
    design(sep, SEPARATED_Q, 0)
    acc1, on1, (_, rec1, seeds1) = run_case(pin, args.seeds, False)
    acc2, on2, (_, _, seeds2) = run_case(sep, args.seeds, True)
    tuned = puio.online.tune(
        pin.column, rec1, region=pin.region, noise=SD, measured=pin.trays, output="temperature", n_samples=0,
        grid=TUNE_GRID, skip=STARTUP,
    )  # fmt: skip
    pin_tuned = Case(**{**pin.__dict__, "observer": tuned.observer})
    acc1t, _, (_, _, seeds1t) = run_case(pin_tuned, args.seeds, False, timing=False)
    acc1g, on1g, (_, _, seeds1g) = run_case(pin, args.seeds, False, through_gaps=True)
    acc2g, _, (_, _, seeds2g) = run_case(sep, args.seeds, True, through_gaps=True, timing=False)
    load1 = os.getloadavg()[0]
    s = args.seeds
    print(
        f"41-tray ethanol-water column, 4 temperature sensors, {H} min samples, {SD} degC noise, +-{JITTER_S:.0f} s "
        f"jitter, {100 * MISSING:.0f} % readings NaN, one {GAP_ROWS * H:.0f}-min gap, one duplicated row; step at "
        f"{T_STEP:.0f} min, {T_END:.0f} min recorded; worst of {s} noise seeds"
    )
    print(
        f"pinched point: sensors {pin.trays}, process {PINCHED_Q}; separated preset: sensors {sep.trays}, "
        f"process {SEPARATED_Q}, F measured ({F_SD} kmol/min noise); tuned (pinched): process {tuned.process}"
    )
    print(f"machine: {os.cpu_count()} cores, load average {load0:.1f} at the start, {load1:.1f} at the end\n")
    rows = (
        pinched_rows("1 pinched", acc1, seeds1)
        + online_rows("1 pinched", on1)
        + [
            ("1 pinched", f"2-sigma coverage of F after {STARTUP:.0f} min, this record (mean of seeds)", "(report)",
             f"{100 * acc1['cover']:.1f} %", None),
            ("1 pinched", "2-sigma coverage of F, 200 seeds (bench_online.py, quoted)", "90-98 %", "93.5 %", True),
        ]
        + pinched_rows("1 pinched, tuned from data", acc1t, seeds1t)
        + pinched_rows("1 pinched, gaps predicted through", acc1g, seeds1g)
        + online_rows("1 pinched, gaps predicted through", on1g)
        + separated_rows("2 separated", acc2, seeds2)
        + online_rows("2 separated", on2)
        + separated_rows("2 separated, gaps predicted through", acc2g, seeds2g)
        + [
            ("3 times", "design, pinched (F, zF unknown)", "<= 10 s", f"{pin.design_s:.1f} s", pin.design_s <= 10),
            ("3 times", "design, separated (F measured)", "<= 10 s", f"{sep.design_s:.1f} s", sep.design_s <= 10),
            ("3 times", f"tune, pinched record ({len(tuned.table)} candidates)", "<= 10 s",
             f"{tuned.tuning_time:.1f} s", tuned.tuning_time <= 10),
            ("3 times", "tune's final design", "<= 10 s", f"{tuned.design_time:.1f} s", tuned.design_time <= 10),
        ]
    )  # fmt: skip
    print("| record | quantity | target | measured | |")
    print("|---|---|---:|---:|---|")
    for name, what, target, value, ok in rows:
        print(f"| {name} | {what} | {target} | {value} | {mark(ok)} |")
    print(
        "\nPer seed: pinched F at +60 min / step, bias / F, max zF error, coverage of F, samples flagged outside the "
        "region or at a bound; separated zF at +60, bias; where the gap ends (min after the step):\n"
    )
    print("| seed | pinched | tuned | gaps predicted through | separated | gaps predicted through | gap ends |")
    print("|---:|---|---|---|---|---|---|")
    for k, (a, b, g, c, cg) in enumerate(zip(seeds1, seeds1t, seeds1g, seeds2, seeds2g, strict=True)):
        pin_row = [f"{100 * r['at60']:.1f} %, {100 * r['bias']:.2f} %, {r['zmax']:.4f}, {100 * r['cover']:.0f} %, "
                   f"{r['flagged']}" for r in (a, b, g)]  # fmt: skip
        sep_row = [f"{r['at60']:.4f}, {r['bias']:.5f}" for r in (c, cg)]
        print(f"| {k + 1} | {' | '.join(pin_row)} | {' | '.join(sep_row)} | {a['gap']:+.1f} / {c['gap']:+.1f} |")
    sigma = float(np.median([r["sigma"] for r in seeds1]))
    print(
        f"\nprepare on seed 1: {len(rec1)} samples, {rec1.info['gaps']} gap, {rec1.info['duplicates']} duplicate, "
        f"{rec1.count(Flag.Y_MISSING)} with a sensor missing; sigma of F_hat (median) {sigma:.4f}, "
        f"{100 * sigma / pin.size:.0f} % of the step"
    )
    print(f"total {time.perf_counter() - start:.0f} s")


if __name__ == "__main__":
    main()
