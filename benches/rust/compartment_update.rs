//! The compartment observer's update on the 41-tray column with four composition sensors, as a
//! plain binary for `valgrind --tool=callgrind` (instruction counts are repeatable on a shared
//! machine where times are not):
//!
//! ```text
//! cargo build --profile profiling --example compartment_update
//! valgrind --tool=callgrind --dump-instr=yes target/profiling/examples/compartment_update observer 2000
//! valgrind --tool=callgrind --dump-instr=yes target/profiling/examples/compartment_update plant 2000
//! ```
//!
//! The job of `benches/python/bench_peers.py`: alpha 1.5, feed tray 21, sensors on trays 15, 16,
//! 30, 31, the compartment model `reduce(measured=...)` (dynamic trays 1, 15, 16, 21, 30, 31, 41),
//! the gains of its design's nominal vertex (`u` is held, so the scheduled design blends to them),
//! noise 1e-3 on every 0.01-min step, +5 % F step after 10 minutes. `observer N` runs N steps of
//! plant + observer, `plant N` the plant alone (their difference is the observer's share); both
//! print their time per step (the fastest chunk of 1000 steps: a rough guide on a shared machine) and the observer the algebraic
//! solves counted.

use puio::testing::lcg;
use puio::{
    Balances, ClosedLoop, Column, ColumnModel, NonlinearObserver, Output, PolytopicObserver, ReducedColumn,
    Rk4, Scheduler, Signal, Vle,
};

const N: usize = 41;
const DT: f64 = 0.01;
/// 0-based dynamic trays of the compartment model and their aggregated holdups.
const DYNAMIC: [usize; 7] = [0, 14, 15, 20, 29, 30, 40];
const E: [f64; 7] = [3.75, 3.75, 1.5, 3.5, 2.5, 2.75, 2.75];
const SENSORS: [usize; 4] = [14, 15, 29, 30];
/// The design's nominal-vertex gains (7 x 4 and 2 x 4, row-major), to 7 digits.
const K: [f64; 28] = [
    5.229517e-03,
    3.543922e-03,
    -2.258987e-04,
    1.651284e-04,
    1.843831e-01,
    2.733545e-01,
    5.370757e-02,
    -3.973501e-02,
    2.733545e-01,
    4.692392e-01,
    1.099815e-01,
    -7.907680e-02,
    7.285711e-01,
    1.523375e+00,
    4.324487e-01,
    -3.073003e-01,
    5.370757e-02,
    1.099815e-01,
    1.156969e+00,
    1.251024e+00,
    -3.973501e-02,
    -7.907680e-02,
    1.251024e+00,
    1.459436e+00,
    -7.041259e-02,
    -1.305092e-01,
    4.597250e-01,
    5.861635e-01,
];
const PHI: [f64; 8] = [
    -1.234355e+00,
    -2.552960e+00,
    1.984387e+01,
    2.445771e+01,
    1.138728e+00,
    2.743204e+00,
    9.852013e-01,
    -4.555340e-01,
];
const U0: [f64; 2] = [2.70629, 3.20629];

/// A small deterministic generator of noise in [-0.5, 0.5).
/// Runs `step(k)` for `k` in `0..steps`: the fastest of its chunks of 1000 steps, in us per step
/// (the least disturbed by the other work of a shared machine).
fn timed(steps: usize, mut step: impl FnMut(usize) -> puio::Result<()>) -> puio::Result<f64> {
    let mut best = f64::INFINITY;
    for chunk in (0..steps).collect::<Vec<_>>().chunks(1000) {
        let t0 = std::time::Instant::now();
        for &k in chunk {
            step(k)?;
        }
        best = best.min(1e6 * t0.elapsed().as_secs_f64() / chunk.len() as f64);
    }
    Ok(best)
}

fn main() -> puio::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let mode = args.get(1).map_or("observer", String::as_str);
    let steps: usize = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(2000);
    let col = Column::new(N, 20, &[0.5], Vle::ConstantVolatility { alpha: 1.5 })?;
    let mut c = vec![0.0; SENSORS.len() * N];
    for (k, &t) in SENSORS.iter().enumerate() {
        c[k * N + t] = 1.0;
    }
    // the steady state: the plant alone for 600 minutes from a linear profile
    let mut x0: Vec<f64> = (0..N).map(|i| 0.99 - 0.98 * i as f64 / (N - 1) as f64).collect();
    let mut warm = ClosedLoop::<_, PolytopicObserver>::new(
        ColumnModel::new(col.clone()),
        None,
        &[],
        Signal::constant(&U0),
        Signal::constant(&[1.0, 0.5]),
        None,
        false,
    )?;
    let mut rk = Rk4::new(N);
    for k in 0..60000 {
        rk.step(&mut warm, 0.0, k, 0.01, &mut x0)?;
    }
    let feed: Vec<f64> =
        (0..steps.max(1)).flat_map(|k| [if k as f64 * DT < 10.0 { 1.0 } else { 1.05 }, 0.5]).collect();
    let d = Signal::new("d", feed, 2)?;
    let mut seed = 1u64;
    let noise: Vec<f64> =
        (0..steps.max(1) * SENSORS.len()).map(|_| 2e-3 * 3f64.sqrt() * lcg(&mut seed)).collect();
    let noise = Signal::new("noise", noise, SENSORS.len())?;
    let u = Signal::constant(&U0);
    if mode == "plant" {
        let mut lp = ClosedLoop::<_, PolytopicObserver>::new(
            ColumnModel::new(col),
            None,
            &c,
            u,
            d,
            Some(noise),
            false,
        )?;
        let mut x = x0.clone();
        let us = timed(steps, |k| rk.step(&mut lp, k as f64 * DT, k, DT, &mut x))?;
        println!("plant alone, {steps} steps: x[20] = {:.6}, {us:.3} us per step", x[20]);
        return Ok(());
    }
    let mut e = vec![0.0; N];
    let mut udiag = vec![0.0; DYNAMIC.len() * DYNAMIC.len()];
    for (k, (&t, &v)) in DYNAMIC.iter().zip(&E).enumerate() {
        e[t] = v;
        udiag[k * DYNAMIC.len() + k] = 1.0 / v;
    }
    let red = ReducedColumn::new(col.clone(), &e)?;
    let obs = NonlinearObserver::new(
        Balances::eliminating(red),
        &udiag,
        &vec![0.0; DYNAMIC.len() * SENSORS.len()],
        &K,
        &PHI,
        Output::new(&c, N)?,
        Scheduler::single(),
        &[0.69375, 0.325],
        &[1.35625, 0.675],
    )?;
    let mut lp = ClosedLoop::new(ColumnModel::new(col), Some(obs), &c, u, d, Some(noise), false)?;
    let mut x = x0.clone();
    x.extend(DYNAMIC.iter().map(|&t| x0[t]));
    x.extend([1.0, 0.5]);
    let mut rk = Rk4::new(x.len());
    puio::reduced::solve_totals(true);
    let us = timed(steps, |k| rk.step(&mut lp, k as f64 * DT, k, DT, &mut x))?;
    let [solves, evals, _] = puio::reduced::solve_totals(false);
    println!(
        "plant + compartment observer, {steps} steps: F-hat {:.5}, zF-hat {:.5}; {:.2} solves per step, {:.2} \
         evaluations per solve; {us:.3} us per step",
        x[x.len() - 2],
        x[x.len() - 1],
        solves as f64 / steps as f64,
        evals as f64 / solves as f64
    );
    Ok(())
}
