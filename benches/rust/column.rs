//! Criterion benches of the compiled column core: RHS and one RK4 step at N = 5, 11, 41, 161, 321, for both
//! VLE models. Run with `cargo bench`; compiled in CI with `cargo bench --no-run`.

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use puio::{Column, Ode, Rk4, Vle, VleProfile};
use std::hint::black_box;

fn vles() -> Vec<(&'static str, Vle)> {
    vec![("alpha1.5", Vle::ConstantVolatility { alpha: 1.5 }), ("ethanol-water", Vle::ethanol_water())]
}

struct Ode1<'a> {
    col: &'a Column,
    prof: VleProfile,
}

impl Ode for Ode1<'_> {
    fn dim(&self) -> usize {
        self.col.trays()
    }
    fn rhs(&mut self, _t: f64, _s: usize, x: &[f64], dx: &mut [f64]) -> puio::Result<()> {
        self.col.rhs(x, &[2.70629, 3.20629], &[1.0, 0.5], &mut self.prof, dx)
    }
}

fn bench(c: &mut Criterion) {
    for (name, vle) in vles() {
        let mut g = c.benchmark_group(format!("column/{name}"));
        for n in [5usize, 11, 41, 161, 321] {
            let col = Column::new(n, n / 2, &[0.5], vle.clone()).unwrap();
            let x: Vec<f64> = (0..n).map(|i| 0.99 - 0.98 * i as f64 / (n - 1) as f64).collect();
            let mut prof = VleProfile::new(n);
            let mut dx = vec![0.0; n];
            g.bench_with_input(BenchmarkId::new("rhs", n), &n, |b, _| {
                b.iter(|| {
                    col.rhs(black_box(&x), &[2.70629, 3.20629], &[1.0, 0.5], &mut prof, &mut dx).unwrap()
                })
            });
            let mut ode = Ode1 { col: &col, prof: VleProfile::new(n) };
            let mut rk = Rk4::new(n);
            let mut xs = x.clone();
            g.bench_with_input(BenchmarkId::new("rk4_step", n), &n, |b, _| {
                b.iter(|| rk.step(&mut ode, 0.0, 0, black_box(0.01), &mut xs).unwrap())
            });
        }
        g.finish();
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);
