//! The paper's LPV plant with its PI observer (5 states, 4 vertices, the bilinear scheduler on `u`),
//! run as `puio.simulate` runs it (RK4 at dt 0.01 through [`puio::integrate`], a record every 10
//! steps), as a plain binary for `valgrind --tool=callgrind` (instruction counts are repeatable on a
//! shared machine where times are not):
//!
//! ```text
//! cargo build --profile profiling --example paper_loop
//! python benches/rust/callgrind_breakdown.py --example paper_loop
//! ```
//!
//! The job of the last section of `benches/python/bench_peers.py`: the plant and the observer of
//! `benches/rust/paper_loop.txt` (written by `benches/rust/paper_loop_data.py` from
//! `puio.examples.paper()` and `design_observer(decay=0.2, radius=30)`), the scenario of
//! `PAPER_SCENARIO` (ramps of (L, V) between levels) and the feed pulse `PAPER_PULSE`, from the
//! start `x0 = xhat0` with `dhat0 = 0`. `observer N R` runs N steps of plant + observer (default
//! 30000, the 300 minutes) R times (default once), `plant N R` the plant alone; both print the last
//! state and the time per step (the best of the R runs: a rough guide on a shared machine).

use std::collections::HashMap;

use puio::{
    integrate, ClosedLoop, DescriptorModel, DescriptorPlant, ObserverShape, ObserverStart, Ode, PiObserver,
    PlantShape, PolytopicObserver, Scheduler, Signal, Source,
};

const DT: f64 = 0.01;
const EVERY: usize = 10;

/// The arrays of `paper_loop.txt` by name.
fn data() -> HashMap<&'static str, Vec<f64>> {
    include_str!("paper_loop.txt")
        .lines()
        .map(|line| {
            let mut it = line.split_whitespace();
            let name = it.next().expect("a name");
            let len: usize = it.next().and_then(|s| s.parse().ok()).expect("a length");
            let v: Vec<f64> = it.map(|s| s.parse().expect("a number")).collect();
            assert_eq!(v.len(), len, "{name}");
            (name, v)
        })
        .collect()
}

/// `u` (deviation of (L, V) from the centre) and `d = (F pulse, 0)` of each step, as
/// `PAPER_SCENARIO.deviation` and `PAPER_PULSE` give them at `t = k dt`.
fn scenario(a: &HashMap<&str, Vec<f64>>, steps: usize) -> (Vec<f64>, Vec<f64>) {
    let (times, levels, ramp, centre, pulse) =
        (&a["times"], &a["levels"], a["ramp"][0], &a["centre"], &a["pulse"]);
    let mut u = Vec::with_capacity(2 * steps);
    let mut d = Vec::with_capacity(2 * steps);
    for k in 0..steps {
        let t = k as f64 * DT;
        let (mut l, mut v) = (levels[0], levels[1]);
        for (i, &t0) in times.iter().enumerate().skip(1) {
            if t > t0 {
                let frac = ((t - t0) / ramp).min(1.0);
                l += frac * (levels[2 * i] - levels[2 * i - 2]);
                v += frac * (levels[2 * i + 1] - levels[2 * i - 1]);
            }
        }
        u.extend([l - centre[0], v - centre[1]]);
        d.extend([if pulse[1] <= t && t <= pulse[2] { pulse[0] } else { 0.0 }, 0.0]);
    }
    (u, d)
}

fn scheduler(a: &HashMap<&str, Vec<f64>>) -> Scheduler {
    Scheduler::new(
        vec![a["axis0"].clone(), a["axis1"].clone()],
        a["vertex_of_grid"].iter().map(|&v| v as usize).collect(),
        vec![(Source::U, 0), (Source::U, 1)],
        a["sched_offset"].clone(),
    )
    .expect("the scheduler")
}

/// Runs the loop over `steps` steps `runs` times; the best time per step (us) and the last state.
fn best_of<O: puio::Observer>(
    lp: &mut ClosedLoop<DescriptorModel, O>,
    x0: &[f64],
    start: Option<&ObserverStart>,
    steps: usize,
    runs: usize,
) -> puio::Result<(f64, Vec<f64>)> {
    let mut best = f64::INFINITY;
    let mut last = Vec::new();
    for _ in 0..runs.max(1) {
        let mut s = lp.initial_state(x0, start)?;
        let mut out = vec![0.0; puio::rk4::n_records(steps, EVERY) * lp.record_dim()];
        let t0 = std::time::Instant::now();
        integrate(lp, &mut s, 0.0, DT, steps, EVERY, &mut out)?;
        best = best.min(1e6 * t0.elapsed().as_secs_f64() / steps.max(1) as f64);
        last = s;
    }
    Ok((best, last))
}

fn main() -> puio::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let mode = args.get(1).map_or("observer", String::as_str);
    let steps: usize = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(30000);
    let runs: usize = args.get(3).and_then(|s| s.parse().ok()).unwrap_or(1);
    let a = data();
    let sh: Vec<usize> = a["shape"].iter().map(|&v| v as usize).collect();
    let (n, r, nu, l, j, p) = (sh[0], sh[1], sh[2], sh[3], sh[4], sh[5]);
    let plant = DescriptorPlant::new(
        PlantShape { n, r, nu, l, j },
        &a["at"],
        &a["bt"],
        &a["rt"],
        &a["offset_t"],
        &a["sr"],
        &a["v"],
    )?;
    let plant = DescriptorModel::new(plant, scheduler(&a))?;
    // the whole scenario whatever the steps, so that its set-up cancels in the breakdown (N steps less 0)
    let (u, d) = scenario(&a, steps.max(30000));
    let (u, d) = (Signal::new("u", u, nu)?, Signal::new("d", d, l)?);
    let x0 = &a["x0"];
    if mode == "plant" {
        let mut lp = ClosedLoop::<_, PolytopicObserver>::new(plant, None, &a["c"], u, d, None, false)?;
        let (us, x) = best_of(&mut lp, x0, None, steps, runs)?;
        println!("the paper's plant alone, {steps} steps: xi = {x:.6?}, {us:.3} us per step");
        return Ok(());
    }
    let pi = PiObserver::new(
        ObserverShape { n, nu, p, l, j },
        &a["n"],
        &a["g"],
        &a["l"],
        &a["h"],
        &a["u_offset"],
        &a["phi"],
        &a["c"],
        &a["m"],
    )?;
    let obs = PolytopicObserver::new(pi, scheduler(&a))?;
    let mut lp = ClosedLoop::new(plant, Some(obs), &a["c"], u, d, None, false)?;
    let start = ObserverStart::Xhat { xhat: x0.clone(), dhat: vec![0.0; l] };
    let (us, s) = best_of(&mut lp, x0, Some(&start), steps, runs)?;
    assert_eq!(s.len(), lp.dim());
    println!(
        "the paper's plant + PI observer, {steps} steps: xi = {:.9?}, z = {:.9?}, dhat = {:.9?}; {us:.3} us per step",
        &s[..r],
        &s[r..r + n],
        &s[r + n..]
    );
    Ok(())
}
