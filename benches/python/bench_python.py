"""Python benchmark: puio against its peers on the same work, in one process, as ratios.

    python benches/python/bench_python.py [--quick]

Sections (each prints peer time / puio time, so > 1 means puio is faster):

1. Column RK4 (constant volatility and ethanol–water, N = 5, 41, 161): puio vs the numpy reference.
2. The 41-tray benchmark column after a +1 % reflux step, 200 min at dt = 0.01, recorded every
   minute: puio RK4, the numpy reference RK4, a numba-jitted RK4 of the same algorithm (when numba
   is installed), and scipy's ``solve_ivp`` (RK45, LSODA) at the loosest tolerance whose error is
   no larger than RK4's (errors against RK4 at dt / 4). The same column with ethanol–water VLE.
3. Plant + observer: the paper's section IV scenario, and the 41-tray column with an observer of
   its own LPV model, against the numpy reference loop.
4. ``simulate_many`` throughput on 2 threads vs 1, and the peak memory of a 10^6-step run.

Absolute times depend on the machine (these are shared and noisy); quote the ratios. The numpy
reference runs a prefix of each horizon (its cost per step is constant) and is compared per step.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import textwrap
import time

import numpy as np

import puio
from puio import reference

L41, V41, D41 = 2.70629, 3.20629, np.array([1.0, 0.5])


def best_of(fn, repeat: int) -> float:
    best = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def row(rows, section, name, n, t_puio, t_peer, extra=""):
    rows.append((section, name, n, t_puio, t_peer, extra))


# --- 1. column RK4 ------------------------------------------------------------------------


def column_case(n: int, vle, steps_puio: int, steps_numpy: int, repeat: int):
    col = puio.Column(n, n // 2 + 1, 0.5, vle)
    x0 = np.linspace(0.99, 0.01, n)
    u, d = np.array([L41 * 1.01, V41]), D41
    dt = 0.01

    def run_puio():
        col.integrate(x0, t_end=steps_puio * dt, dt=dt, u=u, d=d, record_every=100)

    def run_numpy():
        def f(t, s, x):
            return reference.column_rhs(vle, col.feed_tray, col.holdup, x, u, d)

        reference.rk4(f, x0, dt, steps_numpy, 100)

    return best_of(run_puio, repeat) / steps_puio, best_of(run_numpy, max(1, repeat // 2)) / steps_numpy


# --- 2. the 41-tray benchmark column against peers ------------------------------------------


def numba_rk4():
    """A numba RK4 of the same algorithm (constant volatility column, inputs held), or None."""
    try:
        from numba import njit
    except ImportError:
        return None

    @njit(cache=False, fastmath=False)
    def rhs(x, L, V, F, zF, alpha, f, hold, y, out):
        n = x.size
        for p in range(n):
            xp = min(max(x[p], 0.0), 1.0)
            y[p] = alpha * xp / (1.0 + (alpha - 1.0) * xp)
        out[0] = V * (y[1] - x[0]) / hold[0]
        for p in range(1, n - 1):
            lin = L if p <= f else L + F
            lout = L if p < f else L + F
            g = V * (y[p + 1] - y[p]) + lin * x[p - 1] - lout * x[p]
            if p == f:
                g += F * zF
            out[p] = g / hold[p]
        out[n - 1] = ((L + F) * x[n - 2] - (L + F - V) * x[n - 1] - V * y[n - 1]) / hold[n - 1]

    @njit(cache=False)
    def integrate(x0, dt, n_steps, every, L, V, F, zF, alpha, f, hold):
        n = x0.size
        x = x0.copy()
        k1, k2, k3, k4, tmp, y = np.empty(n), np.empty(n), np.empty(n), np.empty(n), np.empty(n), np.empty(n)
        out = np.empty((n_steps // every + 1, n))
        out[0] = x
        r = 1
        for s in range(n_steps):
            rhs(x, L, V, F, zF, alpha, f, hold, y, k1)
            for i in range(n):
                tmp[i] = x[i] + 0.5 * dt * k1[i]
            rhs(tmp, L, V, F, zF, alpha, f, hold, y, k2)
            for i in range(n):
                tmp[i] = x[i] + 0.5 * dt * k2[i]
            rhs(tmp, L, V, F, zF, alpha, f, hold, y, k3)
            for i in range(n):
                tmp[i] = x[i] + dt * k3[i]
            rhs(tmp, L, V, F, zF, alpha, f, hold, y, k4)
            for i in range(n):
                x[i] += dt / 6.0 * (k1[i] + 2.0 * (k2[i] + k3[i]) + k4[i])
            if (s + 1) % every == 0:
                out[r] = x
                r += 1
        return out

    return integrate


def benchmark_column(rows, quick: bool) -> None:
    from scipy.integrate import solve_ivp

    section = "41-tray column, +1% reflux, 200 min"
    col = puio.Column(41, 21, 0.5, puio.ConstantVolatility(1.5))
    x0 = col.steady_state([L41, V41], D41)
    u = np.array([L41 * 1.01, V41])
    dt, t_end = 0.01, 200.0
    n = int(round(t_end / dt))
    every = 100  # every minute
    run = col.integrate(x0, t_end=t_end, dt=dt, u=u, d=D41, record_every=every)
    t, x = run.t, run.x
    x_fine = col.integrate(x0, t_end=t_end, dt=dt / 4, u=u, d=D41, record_every=4 * every).x
    err_rk4 = float(np.abs(x - x_fine).max())
    tp = best_of(lambda: col.integrate(x0, t_end=t_end, dt=dt, u=u, d=D41, record_every=every), 5)
    steps_np = 200 if quick else 2000

    def f_np(tt, s, xx):
        return reference.column_rhs(col.vle, 21, col.holdup, xx, u, D41)

    tn = best_of(lambda: reference.rk4(f_np, x0, dt, steps_np, every), 1) / steps_np * n
    row(rows, section, "numpy reference RK4", 41, tp, tn, f"RK4 error {err_rk4:.1e}")
    integ = numba_rk4()
    if integ is not None:
        hold = np.array(col.holdup)
        integ(x0, dt, 10, 10, u[0], u[1], 1.0, 0.5, 1.5, 20, hold)  # compile outside the timing
        xn = integ(x0, dt, n, every, u[0], u[1], 1.0, 0.5, 1.5, 20, hold)
        tb = best_of(lambda: integ(x0, dt, n, every, u[0], u[1], 1.0, 0.5, 1.5, 20, hold), 5)
        row(rows, section, "numba RK4 (same algorithm)", 41, tp, tb, f"max |numba - puio| {np.abs(xn - x).max():.1e}")
    else:
        row(rows, section, "numba RK4 (numba not installed)", 41, tp, None)

    def fun(tt, xx):
        return reference.column_rhs(col.vle, 21, col.holdup, xx, u, D41)

    # Equal accuracy both ways: solve_ivp at a tolerance, against puio RK4 at the largest step
    # whose error is no larger than solve_ivp's (errors against RK4 at dt / 4 on the same records).
    puio_err = {}
    for h in (0.01, 0.02, 0.05, 0.1, 0.2, 0.25):
        try:
            xh = col.integrate(x0, t_end=t_end, dt=h, u=u, d=D41, record_every=int(round(1.0 / h))).x
        except puio.SimulationError:  # RK4 unstable at this step (integrate refuses it): not a candidate
            continue
        puio_err[h] = float(np.abs(xh - x_fine).max())
    for method in ("RK45", "LSODA"):
        for rtol in (1e-6,) if quick else (1e-6, 1e-9):
            t0 = time.perf_counter()
            sol = solve_ivp(fun, (0.0, t_end), x0, method=method, t_eval=t, rtol=rtol, atol=rtol * 1e-2)
            el = time.perf_counter() - t0
            err = float(np.abs(sol.y.T - x_fine).max())
            ok = [h for h, e in puio_err.items() if e <= err]
            h = max(ok) if ok else 0.01
            th = best_of(
                lambda h=h: col.integrate(x0, t_end=t_end, dt=h, u=u, d=D41, record_every=int(round(1 / h))), 5
            )
            row(
                rows,
                section,
                f"scipy solve_ivp {method} rtol {rtol:g}",
                41,
                th,
                el,
                f"error {err:.1e} ({sol.nfev} RHS calls) vs puio RK4 dt {h} error {puio_err[h]:.1e}",
            )

    vle = puio.ethanol_water()
    cew = puio.Column(41, 21, 0.5, vle)
    x0e = cew.steady_state([L41, V41], D41)
    tpe = best_of(lambda: cew.integrate(x0e, t_end=t_end, dt=dt, u=u, d=D41, record_every=every), 3)

    def f_ew(tt, s, xx):
        return reference.column_rhs(vle, 21, cew.holdup, xx, u, D41)

    steps_ew = 100 if quick else 1000
    tne = best_of(lambda: reference.rk4(f_ew, x0e, dt, steps_ew, every), 1) / steps_ew * n
    row(rows, section + ", ethanol-water", "numpy reference RK4", 41, tpe, tne)


# --- 3. plant + observer --------------------------------------------------------------------


def benchmark_observer(rows, quick: bool) -> None:
    from puio import examples as ex

    sys_ = ex.paper()
    obs = puio.design_observer(sys_, decay=0.2, radius=30.0)
    dt, n = 0.01, 30000
    tt = np.arange(n + 1) * dt
    us = np.array([ex.PAPER_SCENARIO.deviation(t) for t in tt])
    ds = np.array([[ex.PAPER_PULSE(t), 0.0] for t in tt])
    x0 = np.zeros(5)
    runs = []
    tp = best_of(
        lambda: runs.append(puio.simulate(sys_, obs, t_end=n * dt, dt=dt, u=us, d=ds, x0=x0, record_every=10)), 5
    )
    core = min(r.info["core_time"] for r in runs)
    steps_np = 300 if quick else 3000
    tn = (
        best_of(
            lambda: reference.simulate_descriptor(sys_, x0, dt, steps_np, us, ds, 10, observer=obs, s0=np.zeros(7)), 1
        )
        / steps_np
        * n
    )
    row(
        rows,
        "plant + observer",
        "paper IV: LPV plant + PI observer, 300 min (numpy)",
        5,
        tp,
        tn,
        f"compiled loop alone: {tn / core:.0f}x",
    )

    col = puio.Column(41, 21, 0.5, puio.ConstantVolatility(1.5))
    poly = col.reduce().polytope(L=(L41 * 0.995, L41 * 1.005), V=(V41 * 0.995, V41 * 1.005), d=D41)
    o41 = puio.design_observer(poly, decay=0.002, method="riccati")
    x0 = col.steady_state([L41, V41], D41)
    u = np.array([L41 * 1.002, V41])
    n = 20000
    runs = []
    tp = best_of(
        lambda: runs.append(
            puio.simulate(col, o41, t_end=n * dt, dt=dt, u=u, d=D41, x0=x0, dhat0=D41, record_every=100)
        ),
        3,
    )
    core = min(r.info["core_time"] for r in runs)
    s0 = np.concatenate([np.zeros(41), D41])
    steps_np = 100 if quick else 1000
    tn = (
        best_of(
            lambda: reference.simulate_column(
                col.vle, 21, col.holdup, x0, dt, steps_np, u[None], D41[None], 100, observer=o41, s0=s0
            ),
            1,
        )
        / steps_np
        * n
    )
    row(
        rows,
        "plant + observer",
        "41-tray column + its LPV observer, 200 min (numpy)",
        41,
        tp,
        tn,
        f"compiled loop alone: {tn / core:.0f}x",
    )


# --- 4. batches and memory ------------------------------------------------------------------


def benchmark_batch(rows, quick: bool) -> None:
    col = puio.Column(41, 21, 0.5, puio.ethanol_water())
    x0 = col.steady_state([L41, V41], D41)
    n_sc = 4 if quick else 8
    scen = [
        dict(
            plant=col,
            t_end=20.0 if quick else 60.0,
            dt=0.01,
            u=[L41 * (1 + 0.001 * k), V41],
            d=D41,
            x0=x0,
            record_every=100,
        )
        for k in range(n_sc)
    ]
    t1 = best_of(lambda: puio.simulate_many(scen, max_workers=1, progress=False), 2)
    t2 = best_of(lambda: puio.simulate_many(scen, max_workers=2, progress=False), 2)
    row(rows, "batches", f"simulate_many, {n_sc} ethanol-water runs: 2 threads vs 1", 41, t2, t1)

    code = textwrap.dedent(
        """
        import resource, sys, numpy as np, puio
        n = int(sys.argv[1])
        col = puio.Column(41, 21, 0.5, puio.ConstantVolatility(1.5))
        x0 = col.steady_state([2.70629, 3.20629], [1.0, 0.5])
        res = puio.simulate(col, t_end=n * 0.01, dt=0.01, u=[2.7333, 3.20629], d=[1.0, 0.5], x0=x0, record_every=100)
        print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss, res.x.nbytes + res.y.nbytes)
        """
    )
    parts = []
    for n in (10**4, 10**5) if quick else (10**5, 10**6):
        r = subprocess.run([sys.executable, "-c", code, str(n)], capture_output=True, text=True, check=True)
        peak, rec = (int(v) for v in r.stdout.split())
        parts.append(f"{n:.0e} steps: peak RSS {peak / 1024:.1f} MiB (recorded samples {rec / 2**20:.1f} MiB)")
    print("memory, 41-tray column recorded every 100 steps: " + "; ".join(parts))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer steps (a smoke run)")
    args = ap.parse_args()
    scale = 0.1 if args.quick else 1.0
    rows: list = []
    for label, vle in [("alpha = 1.5", puio.ConstantVolatility(1.5)), ("ethanol-water", puio.ethanol_water())]:
        for n in (5, 41, 161):
            tp, tn = column_case(n, vle, int(20000 * scale), int(2000 * scale), 5)
            row(rows, f"column RK4 per step, {label}", "numpy reference RK4", n, tp, tn)
    benchmark_column(rows, args.quick)
    benchmark_observer(rows, args.quick)
    benchmark_batch(rows, args.quick)
    print(f"{'section':42s} {'peer':52s} {'N':>4s} {'peer / puio':>12s}  notes")
    for section, name, n, tp, tpeer, extra in rows:
        ratio = "-" if tpeer is None else f"{tpeer / tp:10.2f}x"
        print(f"{section:42s} {name:52s} {n:4d} {ratio:>12s}  {extra}")


if __name__ == "__main__":
    main()
