//! Property tests of the compiled entry points on hostile input: whatever the values (NaN, inf,
//! out of range, mismatched lengths), each call returns `Ok` with finite numbers or an `Err`,
//! and never panics.

use proptest::prelude::*;
use puio::rk4::{integrate, n_records};
use puio::{
    Antoine, ClosedLoop, Column, ColumnModel, DescriptorPlant, Model, ObserverShape, Ode, PiObserver,
    PlantShape, PolytopicObserver, ReducedColumn, ReducedModel, Scheduler, Signal, Source, VanLaar, Vle,
    VleProfile,
};

fn any_f64() -> impl Strategy<Value = f64> {
    prop_oneof![
        4 => -2.0f64..3.0,
        1 => Just(f64::NAN),
        1 => Just(f64::INFINITY),
        1 => Just(f64::NEG_INFINITY),
        1 => Just(0.0),
        1 => Just(1.0),
        1 => -1e300f64..1e300,
    ]
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 2000, ..ProptestConfig::default() })]

    #[test]
    fn vle_eval_is_finite_or_an_error(x in any_f64(), guess in any_f64(), alpha in any_f64()) {
        for v in [Vle::ethanol_water(), Vle::ConstantVolatility { alpha }] {
            if v.check().is_err() {
                continue;
            }
            if let Ok(p) = v.eval(x, guess) {
                prop_assert!(p.y.is_finite() && p.dydx.is_finite());
                prop_assert!((0.0..=1.0).contains(&p.y));
            }
        }
    }

    #[test]
    fn vle_constants_are_checked(a in any_f64(), b in any_f64(), c in any_f64(), p in any_f64(), a12 in any_f64()) {
        let v = Vle::ModifiedRaoult {
            light: Antoine { a, b, c },
            heavy: Antoine { a: 8.07131, b: 1730.63, c: 233.426 },
            activity: VanLaar { a12, a21: 0.9227 },
            pressure: p,
        };
        if v.check().is_ok() {
            for i in 0..=10 {
                let _ = v.eval(i as f64 / 10.0, f64::NAN);
            }
        }
    }

    #[test]
    fn column_rhs_never_panics(
        n in 0usize..12, feed in 0usize..12, x in prop::collection::vec(any_f64(), 0..14),
        u in prop::collection::vec(any_f64(), 0..4), d in prop::collection::vec(any_f64(), 0..4),
        hold in any_f64(), raoult in any::<bool>(),
    ) {
        let vle = if raoult { Vle::ethanol_water() } else { Vle::ConstantVolatility { alpha: 1.5 } };
        let Ok(col) = Column::new(n, feed, &[hold], vle) else { return Ok(()) };
        if col.check_args(&x, &u, &d).is_err() {
            return Ok(());
        }
        let mut prof = VleProfile::new(col.trays());
        let mut out = vec![0.0; col.trays()];
        let _ = col.rhs(&x, &u, &d, &mut prof, &mut out);
    }

    #[test]
    fn rk4_with_bad_arguments_errs(dt in any_f64(), steps in 0usize..50, every in 0usize..5, x0 in prop::collection::vec(any_f64(), 0..8)) {
        let col = Column::new(5, 2, &[0.5], Vle::ConstantVolatility { alpha: 2.0 }).unwrap();
        struct Sys(Column, VleProfile);
        impl Ode for Sys {
            fn dim(&self) -> usize { 5 }
            fn rhs(&mut self, _t: f64, _s: usize, x: &[f64], dx: &mut [f64]) -> puio::Result<()> {
                self.0.rhs(x, &[2.0, 2.5], &[1.0, 0.5], &mut self.1, dx)
            }
        }
        let mut x = x0.clone();
        let every_ok = every.max(1);
        let mut out = vec![0.0; 5 * n_records(steps, every_ok)];
        let r = integrate(&mut Sys(col, VleProfile::new(5)), &mut x, 0.0, dt, steps, every, &mut out);
        if r.is_ok() {
            prop_assert!(x.iter().all(|v| v.is_finite()));
        }
    }

    #[test]
    fn signals_and_schedulers_validate(data in prop::collection::vec(any_f64(), 0..10), width in 0usize..4,
                                       a in any_f64(), b in any_f64(), off in any_f64()) {
        let _ = Signal::new("u", data, width);
        if let Ok(s) = Scheduler::new(vec![vec![a, b]], vec![0, 1], vec![(Source::U, 0)], vec![off]) {
            let mut w = [0.0; 2];
            s.weights(&[a + b], &[], &[], &mut w);
            if (a + b + off).is_finite() {
                prop_assert!(w.iter().all(|v| *v >= 0.0) && (w[0] + w[1] - 1.0).abs() < 1e-12);
            }
        }
    }

    #[test]
    fn observer_and_descriptor_plant_check_their_shapes(
        n in 0usize..4, nu in 0usize..3, p in 0usize..3, l in 0usize..3, j in 0usize..3,
        len in 0usize..40, v in any_f64(),
    ) {
        let buf = vec![v; len];
        let _ = PiObserver::new(ObserverShape { n, nu, p, l, j }, &buf, &buf, &buf, &buf, &buf, &buf, &buf, &buf);
        let _ = DescriptorPlant::new(PlantShape { n, r: p, nu, l, j }, &buf, &buf, &buf, &buf, &buf, &buf);
    }

    #[test]
    fn closed_loop_rejects_mismatches_and_runs_or_errs(
        x0 in prop::collection::vec(any_f64(), 5..6), dt in any_f64(), uw in 1usize..4, cw in 0usize..12,
    ) {
        let col = Column::new(5, 2, &[0.5], Vle::ConstantVolatility { alpha: 2.0 }).unwrap();
        let red = ReducedColumn::new(col.clone(), &[1.0, 0.0, 1.0, 0.0, 1.0]).unwrap();
        fn run<P: Model>(plant: P, x0: &[f64], dt: f64, uw: usize, cw: usize) {
            let c = vec![1.0; cw];
            let u = Signal::constant(&vec![2.0; uw]);
            let d = Signal::constant(&[1.0, 0.5]);
            let Ok(mut lp) = ClosedLoop::<P, PolytopicObserver>::new(plant, None, &c, u, d, None, false) else {
                return;
            };
            let x: Vec<f64> = x0.iter().map(|v| v.clamp(0.0, 1.0)).collect();
            let Ok(mut s) = lp.initial_state(&x, None) else { return };
            let m = lp.record_dim();
            let mut out = vec![0.0; m * n_records(20, 5)];
            let _ = integrate(&mut lp, &mut s, 0.0, dt, 20, 5, &mut out);
        }
        run(ColumnModel::new(col), &x0, dt, uw, cw);
        run(ReducedModel::new(red), &x0, dt, uw, cw);
        let obs = PiObserver::new(
            ObserverShape { n: 1, nu: 1, p: 1, l: 1, j: 1 }, &[-1.0], &[0.0], &[1.0], &[0.0], &[0.0], &[1.0], &[1.0], &[0.0],
        ).unwrap();
        prop_assert!(PolytopicObserver::new(obs, Scheduler::new(vec![vec![0.0, 1.0]], vec![0, 1], vec![(Source::U, 0)], vec![0.0]).unwrap()).is_err());
    }

    /// The in-run checks: a column run with inputs that may become infeasible and steps that may be
    /// too large for RK4 either records states inside [0, 1] (within the tolerance) or stops with
    /// a run error; it never records a value outside the range.
    #[test]
    fn column_runs_stay_in_range_or_stop(
        l0 in 0.5f64..3.0, v0 in 0.5f64..4.0, f0 in -0.5f64..2.0, zf0 in -0.2f64..1.2,
        slope in -0.3f64..0.3, dt in prop_oneof![Just(0.01), Just(0.1), Just(0.5), Just(2.0)],
        reduced in any::<bool>(),
    ) {
        let col = Column::new(5, 2, &[0.5], Vle::ConstantVolatility { alpha: 2.0 }).unwrap();
        let steps = 40;
        let (mut u, mut d) = (Vec::new(), Vec::new());
        for k in 0..=steps {
            let t = k as f64 * dt;
            u.extend_from_slice(&[l0 + slope * t, v0]);
            d.extend_from_slice(&[f0, zf0 - slope * t]);
        }
        let (u, d) = (Signal::new("u", u, 2).unwrap(), Signal::new("d", d, 2).unwrap());
        fn run<P: Model>(plant: P, u: Signal, d: Signal, dt: f64, steps: usize) -> Result<Vec<f64>, puio::Error> {
            let mut lp = ClosedLoop::<P, PolytopicObserver>::new(plant, None, &[], u, d, None, false)?;
            let mut s = lp.initial_state(&[0.9, 0.7, 0.5, 0.3, 0.1], None)?;
            let mut out = vec![0.0; lp.record_dim() * n_records(steps, 1)];
            integrate(&mut lp, &mut s, 0.0, dt, steps, 1, &mut out)?;
            Ok(out)
        }
        let r = if reduced {
            let red = ReducedColumn::new(col, &[1.0, 0.0, 1.0, 0.0, 1.0]).unwrap();
            run(ReducedModel::new(red), u, d, dt, steps)
        } else {
            run(ColumnModel::new(col), u, d, dt, steps)
        };
        match r {
            Ok(out) => prop_assert!(out.iter().all(|v| (-1e-3..=1.0 + 1e-3).contains(v)), "{out:?}"),
            Err(e) => prop_assert!(
                matches!(e, puio::Error::OutOfRange { .. } | puio::Error::NoConvergence { .. } | puio::Error::NonFinite { .. }),
                "{e:?}"
            ),
        }
    }
}
