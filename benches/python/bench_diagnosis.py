"""Diagnosis of sensor and actuator faults (docs/diagnosis.md, "When a sensor lies"): detection
delays, isolation results, false alarms, F-hat after isolation, and the cost of the bank.

Two setups of the 41-tray ethanol-water column, 0.5-min samples with 0.05 degC noise, five
temperature sensors, a bank of the main observer and one member without each sensor:

A. The docs point (``puio.examples.pinched_ethanol_water_column()``), F and zF unknown, six sensors
   from ``puio.sensor_layout(..., isolable=True, points=...)`` (the design's schedule nodes; it refuses
   five: at the node (L, V) = (2.65, 3.25) the bottom section is stripped to water, see docs/diagnosis.md;
   ``--five`` cuts the region's upper V bound and places five, below).
B. The well-separated preset (``puio.examples.ethanol_water_column()``), F measured (0.002 kmol/min
   flowmeter noise, stated to the bank), five sensors from ``sensor_layout(criterion="information",
   unknown=("zF",), isolable=True)``.

The layouts of the earlier run (``tolerate_loss=True`` alone: A [21, 22, 23, 40, 41], B [15, 17, 21,
24, 26]) are printed beside them with ``--old`` (their rows double the run).

Per setup: a fault-free run of ``--free`` min (2000) with F, zF (and L, V where the region lets them
move) moving slowly inside the design region: the number of alarms. Then, per sensor, a +0.5 degC
bias, a 0.02 degC/min drift and a stuck reading from ``T_FAULT`` (targets: a bias detected within 10 min
and isolated within 30, a drift or a stuck reading detected within 30 min and isolated to its sensor);
a second sensor's bias 40 min after the first's (told as a further fault: not a target);
the reflux and the boilup 3 % below their setpoints (the targets ask the reflux): detection and
isolation delays, what was isolated, and |F_hat - F| (A) or |zF_hat - zF| (B) over the last 10 min of
the run (after isolation). Prints the tables. About eight minutes.

    python benches/python/bench_diagnosis.py [--free 2000] [--seed 1] [--separated-free] [--separated]
        [--separated-qx 1e-8] [--five] [--motion 8.24e-5] [--motion-period 610] [--schedule-points 0]
        [--schedule-by profile]
        [--run-noise 0.05] [--pinched-qf 1e-5]

``--separated-free``: only B's fault-free rows (no diagnosability table, cost or fault rows);
``--separated``: only B; ``--separated-qx``: B's state intensity q_x (1e-8; 1e-4 corrects the
estimated front directly, see docs/diagnosis.md "Moving unknowns"). B prints
``puio.online.motion_check`` for its fault-free zF motion; ``--motion RATE`` tells B's bank that zF moves
up to RATE per minute (``ObserverBank(motion=...)``: the innovations' mean of that motion joins the test's
covariance); the default is the fault-free motion's largest rate, 2 pi 0.008 / 610 = 8.24e-5 (0: none),
and ``--motion-period T`` that it swings over periods of at least T min (``motion={"zF": (RATE, T)}``: the
means of such swings join too); the default is the motion's period, 610 (0: a steady ramp only).
``--schedule-points N``: B's gains along zF on
N nodes (``schedule=("zF",)``), following zF through ``--schedule-by`` (``profile``, the default, or
``estimate``). ``--pinched-qf``: A's random-walk intensity of F (1e-5). ``--run-noise``: the simulated
sensors' noise (the banks keep their stated 0.05 degC; 1e-9 shows the innovations an observer's own
transient leaves).

``--cost-only``: each setup's fault-free rows and its cost rows only (that record's, and a record of the
same length with a +0.5 degC bias on sensor 0 from its middle, on which the members run).

``--five``: only A, with five sensors from the same ``sensor_layout(..., isolable=True, points=...)`` call
on A's region with its upper V bound cut (``five_region``): the distillate leaves near the azeotrope,
``x_top`` (0.884, the top tray at the point with the middle of d), so a node keeps ethanol in the bottom
section while (V - L) x_top < F zF; the cut keeps every node's at most ``1 - FIVE_MARGIN`` (98 %) of the
F zF = 0.5125 fed at the middle of d: V up to L_low + 0.98 F zF / x_top = 3.2184 (D <= 0.568 at L = 2.65).
The fault-free run's V moves by 0.0184 instead of 0.02, inside the cut region.
"""

from __future__ import annotations

import argparse
import os
import time
import warnings

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

import puio  # noqa: E402

SD, H = 0.05, 0.5
T_FAULT, T_END = 100.0, 200.0
PINCHED_Q = (1e-8, 1e-5, 1e-7)
SEPARATED_Q = (1e-8, 1e-2, 1e-7)  # q_x from --separated-qx
ZF_PERIOD = 610.0  # the period of B's fault-free zF motion, min
ZF_RATE = 0.008 * 2 * np.pi / ZF_PERIOD  # its largest rate, per min
FLOWMETER = 0.002  # kmol/min, the metered F's noise
FIVE_MARGIN = 0.02  # --five: every node's distillate carries at most 98 % of the ethanol fed


def five_region(column, u: np.ndarray, d: np.ndarray) -> puio.Region:
    """Setup A's region with its upper V bound cut so that no node strips the bottom section.

    The distillate leaves near the azeotrope, ``x_top`` (the top tray's ethanol fraction at the point
    with the middle of d); a node keeps ethanol in the bottom section while D x_top < F zF. The cut:
    V <= L_low + (1 - FIVE_MARGIN) F zF / x_top, both at the middle of d.
    """
    lo, hi = u - 0.05, u + 0.05
    d_range = [(0.9, 1.15), (0.45, 0.55)]
    d_mid = np.asarray(d_range).mean(axis=1)
    x_top = float(np.asarray(column.steady_state(u, d_mid))[0])
    v_hi = min(hi[1], lo[0] + (1.0 - FIVE_MARGIN) * d_mid[0] * d_mid[1] / x_top)
    return puio.Region(u=[(lo[0], hi[0]), (lo[1], v_hi)], d=d_range)


def nodes(region: puio.Region) -> list[tuple[np.ndarray, np.ndarray]]:
    """The design's schedule nodes: each (L, V) of the region's grid, with the middle of d."""
    d_mid = np.asarray(region.d).mean(axis=1)
    return [(u, d_mid) for u in {tuple(u): u for u, _ in region.operating_points()}.values()]


def setups(
    old: bool = False,
    separated_qx: float = SEPARATED_Q[0],
    five: bool = False,
    motion: float = 0.0,
    motion_period: float = 0.0,
    schedule: tuple[int, str] | None = None,
    pinched_q: tuple[float, float, float] = PINCHED_Q,
) -> list[dict]:
    p = puio.examples.pinched_ethanol_water_column()
    u, d = np.asarray(p.u), np.asarray(p.d)
    region = puio.Region(u=[(u[0] - 0.05, u[0] + 0.05), (u[1] - 0.05, u[1] + 0.05)], d=[(0.9, 1.15), (0.45, 0.55)])
    if five:
        region = five_region(p.column, u, d)
        lay = puio.sensor_layout(
            p.column, u, d, n_sensors=5, output="temperature", noise=SD, isolable=True, points=nodes(region)
        )
        (v_lo, v_hi) = region.u[1]
        name = f"A docs point, five sensors (V {v_lo:.3f}-{v_hi:.4f})"
        a_v = min(0.02, float(v_hi - u[1]))  # V's motion kept inside the cut region
        return [dict(name=name, col=p.column, u=u, d=d, trays=[int(s) for s in lay.trays], plain=None,
                     region=region, unknown=("F", "zF"), q=pinched_q, dt=0.01,
                     free=[(f"F zF L V moving (V by {a_v:.4f})", (0.04, 0.02, 0.02, a_v))])]  # fmt: skip
    if old:
        lay = puio.sensor_layout(p.column, u, d, n_sensors=5, output="temperature", noise=SD, tolerate_loss=True)
    else:
        lay = puio.sensor_layout(
            p.column, u, d, n_sensors=6, output="temperature", noise=SD, isolable=True, points=nodes(region)
        )
    a = dict(name="A docs point" + (" (old layout)" if old else ""), col=p.column, u=u, d=d,
             trays=[int(s) for s in lay.trays], plain=None,
             region=region, unknown=("F", "zF"), q=pinched_q, dt=0.01,
             free=[("F zF L V moving", (0.04, 0.02, 0.02, 0.02))])  # fmt: skip
    s = puio.examples.ethanol_water_column()
    u, d = np.asarray(s.u), np.asarray(s.d)
    region = puio.Region(u=[(u[0], u[0]), (u[1], u[1])], d=[(d[0] - 0.02, d[0] + 0.02), (d[1] - 0.02, d[1] + 0.02)])
    lay = puio.sensor_layout(
        s.column, u, d, n_sensors=5, output="temperature", noise=SD, criterion="information",
        unknown=s.unknown_inputs, tolerate_loss=True, isolable=not old, points=nodes(region),
    )  # fmt: skip
    b = dict(name="B separated, F measured" + (" (old layout)" if old else ""), col=s.column, u=u, d=d,
             trays=[int(t) for t in lay.trays], plain=None,
             region=region, unknown=s.unknown_inputs, q=(separated_qx, *SEPARATED_Q[1:]), model_points=21,
             motion={"zF": (motion, motion_period) if motion_period > 0 else motion} if motion > 0 else None,
             **({} if schedule is None else
                dict(schedule=("zF",), schedule_points=schedule[0], schedule_by=schedule[1])),
             dt=0.05 if separated_qx <= 1e-6 else 0.025,  # RK4 on the observer's faster modes
             free=[("F moving (metered), zF constant", (0.008, 0.0, 0.0, 0.0)),
                   ("F and zF moving", (0.008, 0.008, 0.0, 0.0))])  # fmt: skip
    return [a, b]


def design(case: dict, trays: list[int]) -> puio.ObserverBank:
    return puio.ObserverBank.design(
        case["col"], region=case["region"], measured=trays, output="temperature", noise=SD, sample_time=H,
        process=case["q"], unknown_inputs=case["unknown"], n_samples=0,
        input_noise=None if "F" in case["unknown"] else {"F": FLOWMETER}, model_points=case.get("model_points"),
        motion=case.get("motion"), schedule=case.get("schedule", "u"), schedule_points=case.get("schedule_points"),
        schedule_by=case.get("schedule_by", "estimate"),
    )  # fmt: skip


def run(case: dict, bank: puio.ObserverBank, t_end: float, faults: list, seed: int, moves: tuple | None = None):
    u0, d0, dt = case["u"], case["d"], case["dt"]
    n = int(round(t_end / dt))
    t = np.arange(n + 1) * dt
    if moves is not None:  # slow moves inside the region: F, zF, L, V by (amplitudes), periods 470, 610, 530, 390 min
        aF, az, aL, aV = moves
        d = np.column_stack([d0[0] + aF * np.sin(2 * np.pi * t / 470), d0[1] + az * np.sin(2 * np.pi * t / 610)])
        u = np.column_stack([u0[0] + aL * np.sin(2 * np.pi * t / 530), u0[1] + aV * np.sin(2 * np.pi * t / 390)])
    else:
        d, u = np.broadcast_to(d0, (n + 1, 2)).copy(), np.broadcast_to(u0, (n + 1, 2)).copy()
    measured_f = "F" not in case["unknown"]
    res = puio.simulate(
        case["col"], bank.main, t_end=t_end, dt=dt, u=u, d=d, noise=case.get("run_noise", SD), seed=seed,
        measurement="held",
        record_every=int(round(H / dt)), faults=faults, input_noise={"F": FLOWMETER} if measured_f else None,
    )  # fmt: skip
    given = res.dhat[:, [0]] if measured_f else None  # the flowmeter's readings, as the observer was given them
    t0 = time.perf_counter()
    dg = puio.diagnose(bank, res.t, res.u, res.y, d=given)
    return res, dg, time.perf_counter() - t0


def cost(case: dict, bank: puio.ObserverBank, records: list) -> list[dict[str, tuple[float, float]]]:
    """Per record ``(res, given)``: best of 3, interleaved, of wall and processor time (all threads):
    the main observer's estimate alone (``one``), the bank's observers' estimates one after another
    with the members started where the main observer started, as diagnose starts them (``bank``: what
    the target calls the bank's observers), the same each started on its own (``apart``), and
    ``diagnose`` (its members run only if a fault is raised, side by side in threads), and ``diagnose``
    with them in one thread (``serial``)."""
    p = len(case["trays"])
    subsets = [list(range(p)) if j == 0 else [k for k in range(p) if k != j - 1] for j in range(p + 1)]
    out = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", puio.errors.PlausibilityWarning)  # a faulty sensor's estimates
        for res, given in records:
            out.append(_timed(bank, subsets, res, given))
    return out


def _timed(bank: puio.ObserverBank, subsets: list[list[int]], res: puio.SimulationResult, given) -> dict:
    """One record's times for :func:`cost`."""
    main = puio.estimate(bank.main, res.t, res.u, res.y, d=given, missing="skip")
    start = dict(xhat0=main.xhat[0], dhat0=main.dhat[0, bank.main.unknown_index])
    times: dict[str, list[tuple[float, float]]] = {"one": [], "bank": [], "apart": [], "diagnose": [], "serial": []}
    for _ in range(3):
        for key in ("bank", "apart"):
            w0, c0 = time.perf_counter(), time.process_time()
            for j, obs in enumerate(bank.observers):
                if obs is not None:
                    kw = start if j and key == "bank" else {}
                    puio.estimate(obs, res.t, res.u, res.y[:, subsets[j]], d=given, missing="skip", **kw)
                if j == 0 and key == "bank":
                    times["one"].append((time.perf_counter() - w0, time.process_time() - c0))
            times[key].append((time.perf_counter() - w0, time.process_time() - c0))
        for key, workers in (("diagnose", None), ("serial", 1)):
            w0, c0 = time.perf_counter(), time.process_time()
            puio.diagnose(bank, res.t, res.u, res.y, d=given, workers=workers)
            times[key].append((time.perf_counter() - w0, time.process_time() - c0))
    return {k: (min(a for a, _ in v), min(b for _, b in v)) for k, v in times.items()}


def cost_row(name: str, what: str, c: dict[str, tuple[float, float]], n_obs: int, n: int) -> tuple:
    """The row of one record's :func:`cost`: diagnose over the bank's observers, in processor time with
    the members in one thread (the target: like for like) and in wall time with them side by side."""
    (dw, dc), (sw, sc), (bw, bc), (_, ac), (_, oc) = (c[k] for k in ("diagnose", "serial", "bank", "apart", "one"))
    got = (
        f"processor {sc / bc:.2f} (one thread: {sc:.2f} / {bc:.2f} s), wall {dw / bw:.2f} ({os.cpu_count()} "
        f"threads: {dw:.2f} / {bw:.2f} s, processor {dc / bc:.2f}); {sc / ac:.2f} of their estimates each "
        f"started on its own; {sc / oc:.1f}x the main observer's {oc:.2f} s; {n} samples, {n_obs} observers"
    )
    return (name, what, "<= 1 (bank only)", got, sc <= bc)


def floor(case: dict, bank: puio.ObserverBank, t_end: float, seed: int) -> str:
    """What the target "F-hat after isolation within 0.005" asks of each observer with no fault: on a
    fault-free run at the point (inputs constant), the share of 10-min windows whose mean |F-hat - F|
    is over 0.005, per observer (the main one, then the one without each sensor)."""
    res, _, _ = run(case, bank, t_end, [], seed + 100)
    p = len(case["trays"])
    shares = []
    for j, obs in enumerate(bank.observers):
        if obs is None:
            shares.append("-")
            continue
        keep = list(range(p)) if j == 0 else [k for k in range(p) if k != j - 1]
        est = puio.estimate(obs, res.t, res.u, res.y[:, keep], missing="skip")
        e = np.abs((est.dhat[:, 0] - res.d[:, 0])[res.t > 60.0])
        n = int(10.0 / H)
        means = e[: e.size // n * n].reshape(-1, n).mean(axis=1)  # as the target: the mean of |F-hat - F|
        shares.append(f"{(means > 0.005).mean():.2f}")
    return f"share of 10-min means over 0.005: main {shares[0]}, without each sensor " + " / ".join(shares[1:])


def describe(dg: puio.Diagnosis) -> str:
    return "; ".join(repr(a) for a in dg.alarms) or "no alarm"


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--free", type=float, default=2000.0)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--old", action="store_true", help="also the earlier layouts (tolerate_loss=True alone)")
    ap.add_argument("--separated-free", action="store_true", help="only the separated preset's fault-free rows")
    ap.add_argument("--separated", action="store_true", help="only the separated preset (B)")
    ap.add_argument("--separated-qx", type=float, default=SEPARATED_Q[0], help="B's state intensity q_x")
    ap.add_argument("--five", action="store_true", help="only A, five sensors on the region with V's upper bound cut")
    ap.add_argument("--motion", type=float, default=ZF_RATE, help="B's bank told zF moves up to this rate (per min)")
    ap.add_argument("--motion-period", type=float, default=ZF_PERIOD, help="... swinging over at least this (min)")
    ap.add_argument("--cost-only", action="store_true", help="only each setup's cost row (after its fault-free run)")
    ap.add_argument("--schedule-points", type=int, default=0, help="B's gains along zF on this many nodes (0: none)")
    ap.add_argument("--schedule-by", default="profile", help="how B's schedule follows zF: estimate or profile")
    ap.add_argument("--pinched-qf", type=float, default=PINCHED_Q[1], help="A's random-walk intensity of F")
    ap.add_argument("--run-noise", type=float, default=SD, help="the simulated sensors' noise (the banks keep SD)")
    args = ap.parse_args()
    if args.motion_period < 0:
        ap.error("--motion-period must be >= 0 (0: a steady ramp)")
    rows = []
    pinched = (PINCHED_Q[0], args.pinched_qf, PINCHED_Q[2])
    if args.five:
        cases = setups(five=True, pinched_q=pinched)
    else:
        sched = (args.schedule_points, args.schedule_by) if args.schedule_points else None
        cases = setups(
            separated_qx=args.separated_qx, motion=args.motion, motion_period=args.motion_period, schedule=sched,
            pinched_q=pinched,
        )  # fmt: skip
        cases += setups(old=True) if args.old else []
    if args.separated_free or args.separated:
        cases = [c for c in cases if c["name"].startswith("B")]
    for case in cases:
        case["run_noise"] = args.run_noise
        t0 = time.perf_counter()
        bank = design(case, case["trays"])
        print(f"{case['name']}: sensors on trays {case['trays']}, bank designed in {time.perf_counter() - t0:.1f} s")
        extra = f", motion {case['motion']}" if case.get("motion") else ""
        if case.get("schedule"):
            extra += f", gains along zF ({case['schedule_points']} nodes, by {case['schedule_by']})"
        extra += f", run noise {args.run_noise:g}" if args.run_noise != SD else ""
        print(f"  process {case['q']}, dt {case['dt']}" + extra)
        if args.five:
            (l_lo, l_hi), (v_lo, v_hi) = case["region"].u
            (f_lo, f_hi), (z_lo, z_hi) = case["region"].d
            print(f"  region L {l_lo:g}-{l_hi:g}, V {v_lo:g}-{v_hi:.4f}, F {f_lo:g}-{f_hi:g}, zF {z_lo:g}-{z_hi:g}")
        if "F" not in case["unknown"]:  # zF moving as in the fault-free row below, at most 8.2e-5 per min
            rate = {"zF": ZF_RATE}
            print("  " + repr(puio.online.motion_check(bank.main, rate, input_noise={"F": FLOWMETER})))
        if not args.separated_free:
            print("  diagnosability (detection probability per window once settled, and isolability):")
            print("  " + str(puio.diagnosability(bank)).replace("\n", "\n  "))
        for label, moves in case["free"]:
            res, dg, _ = run(case, bank, args.free, [], args.seed, moves=moves)
            n_win = dg.windows.shape[0]
            j = 0 if "F" in case["unknown"] else 1
            err = float(np.abs(dg.dhat[:, j] - res.d[:, j])[res.t > 60.0].max())
            over = int((dg.statistics[:, 0] > dg.thresholds[0]).sum())
            rows.append((case["name"], f"fault-free {args.free:g} min, {label}", "<= 1 alarm",
                         f"{len(dg.alarms)} alarm(s) in {n_win} windows (design {dg.false_alarm * n_win:.2f}; "
                         f"{over} over, largest statistic {np.nanmax(dg.statistics[:, 0]):.0f}); "
                         f"max |{'F' if j == 0 else 'zF'} err| {err:.4f}", len(dg.alarms) <= 1))  # fmt: skip
        if args.separated_free:
            continue
        if "F" in case["unknown"] and not args.cost_only:
            rows.append((case["name"], f"F-hat's own error, fault-free {args.free:g} min at the point", "(context)",
                         floor(case, bank, args.free, args.seed), None))  # fmt: skip
        n_obs = sum(o is not None for o in bank.observers)
        given = res.dhat[:, [0]] if "F" not in case["unknown"] else None
        t_mid = float(res.t[res.t.size // 2])
        biased, bdg, _ = run(case, bank, args.free, [puio.SensorFault(0, "bias", 0.5, t_mid)], args.seed + 30)
        bias_given = biased.dhat[:, [0]] if given is not None else None
        quiet, loud = cost(case, bank, [(res, given), (biased, bias_given)])
        ran = "no fault raised: the members not run" if not dg.alarms else f"{len(dg.alarms)} alarm(s): the members run"
        rows.append(cost_row(case["name"], f"cost of diagnose / the bank's observers, that record ({ran})",
                             quiet, n_obs, res.t.size))  # fmt: skip
        ran = "the members run" if bdg.alarms else "no fault raised: the members not run"
        rows.append(cost_row(case["name"], f"cost, a +0.5 degC bias on sensor 0 from {t_mid:g} min ({ran})",
                             loud, n_obs, biased.t.size))  # fmt: skip
        if args.cost_only:
            continue
        # the targets: a bias detected within 10 min and isolated within 30; a drift and a stuck sensor
        # detected within 30 min and isolated to the right sensor (before the run's end)
        kinds = (("bias", 0.5, 10.0, 30.0), ("drift", 0.02, 30.0, None), ("stuck", 0.0, 30.0, None))
        for kind, size, det, iso in kinds:
            for i, tray in enumerate(case["trays"]):
                try:
                    res, dg, _ = run(case, bank, T_END, [puio.SensorFault(i, kind, size, T_FAULT)], args.seed + 1 + i)
                except puio.errors.SimulationError:  # the simulated plant's own observer run (the flowmeter's record)
                    rows.append((case["name"], f"{kind} on sensor {i} (tray {tray})", "", "observer diverged", False))
                    continue
                a = dg.alarms[0] if dg.alarms else None
                ok_det = a is not None and a.detected - T_FAULT <= det
                ok_iso = (
                    a is not None
                    and a.kind == "sensor"
                    and a.sensor == i
                    and a.isolated is not None
                    and (iso is None or a.isolated - T_FAULT <= iso)
                )
                last = res.t >= T_END - 10.0
                j = 0 if "F" in case["unknown"] else 1
                err = float(np.abs(dg.dhat[last, j] - res.d[last, j]).mean())
                what = "F" if j == 0 else "zF"
                tgt = f"det <= {det:g}, " + ("isolated" if iso is None else f"iso <= {iso:g} min")
                tgt += ", |F err| <= 0.005" if j == 0 and kind == "bias" else ""
                further = a is not None and a.further is not None  # a single fault must tell no further one
                ok = ok_det and ok_iso and not further and (err <= 0.005 if j == 0 and kind == "bias" else True)
                got = (
                    (f"det {a.detected - T_FAULT:+.1f}, " if a else "no alarm, ")
                    + (
                        f"{a.kind} {a.sensor if a.kind == 'sensor' else a.input} at {a.isolated - T_FAULT:+.1f} min, "
                        if a and a.isolated is not None
                        else "not isolated, "
                    )
                    + f"|{what} err| {err:.4f}"
                    + (
                        f", a further fault told at {a.further - T_FAULT:+.1f} min"
                        if a and a.further is not None
                        else ""
                    )
                )
                rows.append((case["name"], f"{kind} on sensor {i} (tray {tray})", tgt, got, ok))
        # a second sensor's bias 40 min after the first's (not a target): told as a further fault
        second = T_FAULT + 40.0
        pair = [puio.SensorFault(0, "bias", 0.5, T_FAULT), puio.SensorFault(1, "bias", 0.5, second)]
        res, dg, _ = run(case, bank, T_END, pair, args.seed + 40)
        a = dg.alarms[0] if dg.alarms else None
        got = describe(dg)
        if a is not None and a.kind == "sensor" and a.sensor == 0 and a.further is not None:
            got += f" (+{a.further - second:.1f} min after the second)"
        rows.append((case["name"], f"bias on sensor 0, then on sensor 1 from +{second - T_FAULT:g} min",
                     "further fault told", got, None))  # fmt: skip
        for name, what in (("L", "reflux"), ("V", "boilup")):
            res, dg, _ = run(case, bank, T_END, [puio.ActuatorFault(name, -0.03, T_FAULT)], args.seed + 20)
            a = dg.alarms[0] if dg.alarms else None
            ok = a is not None and a.detected - T_FAULT <= 20.0 and all(x.kind != "sensor" for x in dg.alarms)
            rows.append((case["name"], f"{what} 3 % below setpoint", "det <= 20 min, no sensor blamed",
                         describe(dg), ok if name == "L" else None))  # fmt: skip
    print()
    print("| setup | case | target | measured | |")
    print("|---|---|---|---|---|")
    for name, case, tgt, got, ok in rows:
        print(f"| {name} | {case} | {tgt} | {got} | {'' if ok is None else ('PASS' if ok else 'MISS')} |")


if __name__ == "__main__":
    main()
