//! Criterion benches of the observer update and of one fused plant + observer RK4 step, on a
//! descriptor LPV plant with J = 4 vertices, 2 inputs, 2 unknown inputs and 2 outputs, rank E =
//! n - 2, for n = 5 (the paper's size), 11, 41, 161, 321; and the fused step of the nonlinear
//! column (all but three trays measured, as the PI observer needs) with an observer of its size.
//! Matrices are fixed pseudo-random (stable diagonal), so the numbers measure the arithmetic,
//! not a particular model.

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use puio::testing::lcg;
use puio::{
    Balances, ClosedLoop, Column, ColumnModel, DescriptorModel, DescriptorPlant, NonlinearObserver, Observer,
    ObserverShape, Ode, Output, PiObserver, PlantShape, PolytopicObserver, ReducedColumn, Rk4, Scheduler,
    Signal, Source, Vle,
};
use std::hint::black_box;

/// A small deterministic generator (no dependency needed for bench data).
fn filled(len: usize, seed: &mut u64, scale: f64) -> Vec<f64> {
    (0..len).map(|_| scale * lcg(seed)).collect()
}

fn stable(j: usize, n: usize, seed: &mut u64) -> Vec<f64> {
    let mut a = filled(j * n * n, seed, 0.2);
    for i in 0..j {
        for r in 0..n {
            a[(i * n + r) * n + r] -= 3.0;
        }
    }
    a
}

fn scheduler() -> Scheduler {
    Scheduler::new(
        vec![vec![-0.2, 0.2], vec![-0.2, 0.2]],
        vec![0, 1, 3, 2],
        vec![(Source::U, 0), (Source::U, 1)],
        vec![0.0, 0.0],
    )
    .unwrap()
}

fn case(n: usize) -> (PiObserver, DescriptorPlant, Vec<f64>) {
    let (j, nu, l, p) = (4, 2, 2, 2);
    let r = n - 2;
    let mut seed = 20261214u64;
    let obs = PiObserver::new(
        ObserverShape { n, nu, p, l, j },
        &stable(j, n, &mut seed),
        &filled(j * n * nu, &mut seed, 1.0),
        &filled(j * n * p, &mut seed, 1.0),
        &filled(j * n * l, &mut seed, 1.0),
        &filled(j * n, &mut seed, 0.1),
        &filled(j * l * p, &mut seed, 1.0),
        &filled(p * n, &mut seed, 1.0),
        &filled(n * p, &mut seed, 1.0),
    )
    .unwrap();
    let mut v = vec![0.0; n * n];
    for i in 0..n {
        v[i * n + i] = 1.0;
    }
    let plant = DescriptorPlant::new(
        PlantShape { n, r, nu, l, j },
        &stable(j, n, &mut seed),
        &filled(j * n * nu, &mut seed, 1.0),
        &filled(j * n * l, &mut seed, 1.0),
        &filled(j * n, &mut seed, 0.1),
        &vec![1.0; r],
        &v,
    )
    .unwrap();
    let mut c = vec![0.0; p * n];
    c[1] = 1.0;
    c[n + n - 2] = 1.0;
    (obs, plant, c)
}

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("observer");
    for n in [5usize, 11, 41, 161, 321] {
        let (obs, plant, cmat) = case(n);
        let mut work = obs.work();
        let s = vec![0.01; n + 2];
        let mut ds = vec![0.0; n + 2];
        let w = [0.1, 0.2, 0.3, 0.4];
        g.bench_with_input(BenchmarkId::new("update", n), &n, |b, _| {
            b.iter(|| {
                obs.derivative_at_weights(black_box(&w), &s, &[0.01, -0.02], &[0.1, 0.2], &mut work, &mut ds)
            })
        });
        let plant_part = DescriptorModel::new(plant.clone(), scheduler()).unwrap();
        let obs_part = PolytopicObserver::new(obs.clone(), scheduler()).unwrap();
        let mut lp = ClosedLoop::new(
            plant_part,
            Some(obs_part),
            &cmat,
            Signal::constant(&[0.05, -0.05]),
            Signal::constant(&[0.01, 0.0]),
            None,
            false,
        )
        .unwrap();
        let mut x = vec![0.01; lp.dim()];
        let mut rk = Rk4::new(lp.dim());
        g.bench_with_input(BenchmarkId::new("fused_plant_observer_rk4_step", n), &n, |b, _| {
            b.iter(|| rk.step(&mut lp, 0.0, 0, black_box(0.001), &mut x).unwrap())
        });
    }
    g.finish();
    let mut g = c.benchmark_group("column_with_observer");
    for n in [5usize, 11, 41, 161] {
        let col = Column::new(n, n / 2, &[0.5], Vle::ConstantVolatility { alpha: 1.5 }).unwrap();
        let p = n - 3;
        let mut seed = 7u64;
        let obs = PiObserver::new(
            ObserverShape { n, nu: 2, p, l: 2, j: 4 },
            &stable(4, n, &mut seed),
            &filled(4 * n * 2, &mut seed, 1.0),
            &filled(4 * n * p, &mut seed, 0.1),
            &filled(4 * n * 2, &mut seed, 1.0),
            &filled(4 * n, &mut seed, 0.1),
            &filled(4 * 2 * p, &mut seed, 0.1),
            &selection(n, p),
            &filled(n * p, &mut seed, 0.1),
        )
        .unwrap();
        let part = PolytopicObserver::new(obs, scheduler()).unwrap();
        let plant = ColumnModel::new(col);
        let mut lp = ClosedLoop::new(
            plant,
            Some(part),
            &selection(n, p),
            Signal::constant(&[0.05, 0.1]),
            Signal::constant(&[1.0, 0.5]),
            None,
            false,
        )
        .unwrap();
        let mut x: Vec<f64> = (0..n).map(|i| 0.9 - 0.8 * i as f64 / n as f64).collect();
        x.extend(vec![0.0; n + 2]);
        let mut rk = Rk4::new(lp.dim());
        g.bench_with_input(BenchmarkId::new("fused_rk4_step", n), &n, |b, _| {
            b.iter(|| rk.step(&mut lp, 0.0, 0, black_box(1e-4), &mut x).unwrap())
        });
    }
    g.finish();
}

/// The nonlinear observer's fused step on the column: plant + observer per RK4 step, with five
/// sensors (diagonal `U`, one entry per column of `M`, dense `K`), against the plant alone; and
/// the observer's update alone with four sensors, every tray dynamic and the compartment model.
fn nonlinear(c: &mut Criterion) {
    let mut g = c.benchmark_group("column_with_nonlinear_observer");
    for n in [41usize, 161] {
        for (name, vle) in
            [("alpha1.5", Vle::ConstantVolatility { alpha: 1.5 }), ("ethanol-water", Vle::ethanol_water())]
        {
            let col = Column::new(n, n / 2, &[0.5], vle).unwrap();
            let meas = [1, n / 4, n / 2, 3 * n / 4, n - 2];
            let p = meas.len();
            let mut cm = vec![0.0; p * n];
            let mut m = vec![0.0; n * p];
            let mut u = vec![0.0; n * n];
            for (k, &t) in meas.iter().enumerate() {
                cm[k * n + t] = 1.0;
                m[t * p + k] = 0.99;
            }
            for i in 0..n {
                u[i * n + i] = if meas.contains(&i) { 0.02 } else { 2.0 };
            }
            let mut seed = 5u64;
            let k = filled(n * p, &mut seed, 1.0);
            let phi = filled(2 * p, &mut seed, 0.1);
            let obs = NonlinearObserver::new(
                Balances::full(col.clone()),
                &u,
                &m,
                &k,
                &phi,
                Output::new(&cm, n).unwrap(),
                Scheduler::single(),
                &[0.0, 0.0],
                &[2.0, 1.0],
            )
            .unwrap();
            let (uu, dd) = (Signal::constant(&[2.70629, 3.20629]), Signal::constant(&[1.0, 0.5]));
            let mut lp = ClosedLoop::new(
                ColumnModel::new(col.clone()),
                Some(obs),
                &cm,
                uu.clone(),
                dd.clone(),
                None,
                false,
            )
            .unwrap();
            let mut x: Vec<f64> = (0..n).map(|i| 0.95 - 0.9 * i as f64 / n as f64).collect();
            x.extend(x.clone());
            x.extend([1.0, 0.5]);
            // the observer's update alone with four sensors (diagonal `U`, `M` selecting them),
            // as `reduce(dynamic_trays="all", measured=...)` designs it
            let four = [n / 4 - 2, n / 4 + 2, 3 * n / 4 - 2, 3 * n / 4 + 2];
            let mut c4 = vec![0.0; 4 * n];
            let mut m4 = vec![0.0; n * 4];
            let mut u4 = vec![0.0; n * n];
            for (k, &t) in four.iter().enumerate() {
                c4[k * n + t] = 1.0;
                m4[t * 4 + k] = 1.0;
            }
            for i in 0..n {
                u4[i * n + i] = if four.contains(&i) { 0.0 } else { 2.0 };
            }
            let mut obs4 = NonlinearObserver::new(
                Balances::full(col.clone()),
                &u4,
                &m4,
                &filled(n * 4, &mut seed, 1.0),
                &filled(2 * 4, &mut seed, 0.1),
                Output::new(&c4, n).unwrap(),
                Scheduler::single(),
                &[0.0, 0.0],
                &[2.0, 1.0],
            )
            .unwrap();
            let s4: Vec<f64> = x[n..].to_vec();
            let y4: Vec<f64> = four.iter().map(|&t| x[t]).collect();
            let mut ds4 = vec![0.0; n + 2];
            g.bench_with_input(
                BenchmarkId::new(format!("{name}/observer_update_4_sensors"), n),
                &n,
                |b, _| {
                    b.iter(|| obs4.derivative(black_box(&s4), &[2.70629, 3.20629], &y4, &mut ds4).unwrap())
                },
            );
            // the same four sensors with the compartment model (`reduce(measured=...)`): the sensor
            // trays, the feed tray and the ends dynamic, the trays between them eliminated; the
            // unknown inputs alternate between two values 1e-4 apart, so that every call solves
            let dynamic = [0, four[0], four[1], n / 2, four[2], four[3], n - 1];
            let nd = dynamic.len();
            let mut e = vec![0.0; n];
            let mut ud = vec![0.0; nd * nd];
            for (k, &t) in dynamic.iter().enumerate() {
                e[t] = 2.0;
                ud[k * nd + k] = 0.5;
            }
            let mut obs_c = NonlinearObserver::new(
                Balances::eliminating(ReducedColumn::new(col.clone(), &e).unwrap()),
                &ud,
                &vec![0.0; nd * 4],
                &filled(nd * 4, &mut seed, 1.0),
                &filled(2 * 4, &mut seed, 0.1),
                Output::new(&c4, n).unwrap(),
                Scheduler::single(),
                &[0.0, 0.0],
                &[2.0, 1.0],
            )
            .unwrap();
            let mut sc: Vec<f64> = dynamic.iter().map(|&t| x[t]).collect();
            sc.extend([1.0, 0.5]);
            let mut dsc = vec![0.0; nd + 2];
            let mut flip = 1e-4;
            g.bench_with_input(
                BenchmarkId::new(format!("{name}/compartment_update_4_sensors"), n),
                &n,
                |b, _| {
                    b.iter(|| {
                        flip = -flip;
                        sc[nd] += flip;
                        obs_c.derivative(black_box(&sc), &[2.70629, 3.20629], &y4, &mut dsc).unwrap()
                    })
                },
            );
            let mut rk = Rk4::new(lp.dim());
            g.bench_with_input(BenchmarkId::new(format!("{name}/plant_observer_rk4_step"), n), &n, |b, _| {
                b.iter(|| rk.step(&mut lp, 0.0, 0, black_box(1e-3), &mut x).unwrap())
            });
            let mut alone = ClosedLoop::<_, PolytopicObserver>::new(
                ColumnModel::new(col),
                None,
                &[],
                uu,
                dd,
                None,
                false,
            )
            .unwrap();
            let mut xp: Vec<f64> = (0..n).map(|i| 0.95 - 0.9 * i as f64 / n as f64).collect();
            let mut rk = Rk4::new(n);
            g.bench_with_input(BenchmarkId::new(format!("{name}/plant_rk4_step"), n), &n, |b, _| {
                b.iter(|| rk.step(&mut alone, 0.0, 0, black_box(1e-3), &mut xp).unwrap())
            });
        }
    }
    g.finish();
}

/// `p x n` selection of the trays 2..=p+1 (the measured trays).
fn selection(n: usize, p: usize) -> Vec<f64> {
    let mut c = vec![0.0; p * n];
    for k in 0..p {
        c[k * n + k + 1] = 1.0;
    }
    c
}

criterion_group!(benches, bench, nonlinear);
criterion_main!(benches);
