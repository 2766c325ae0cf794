//! Unit tests of `reduced.rs`.

use super::*;
use crate::vle::Vle;

#[test]
fn algebraic_solve_zeroes_the_quasi_static_balances() {
    let col = Column::new(11, 5, &[0.5], Vle::ConstantVolatility { alpha: 2.0 }).unwrap();
    let mut e = vec![0.0; 11];
    e[0] = 1.0;
    e[5] = 3.0;
    e[10] = 1.5;
    let red = ReducedColumn::new(col.clone(), &e).unwrap();
    let mut w = ReducedWork::new(11);
    w.x[0] = 0.9;
    w.x[5] = 0.5;
    w.x[10] = 0.1;
    let (u, d) = ([2.0, 2.5], [1.0, 0.5]);
    red.solve_algebraic(&u, &d, &mut w).unwrap();
    let mut prof = VleProfile::new(11);
    col.vle_profile(&w.x, &mut prof).unwrap();
    let mut g = vec![0.0; 11];
    col.balances(&w.x, &prof.y, &u, &d, &mut g);
    for p in 0..11 {
        if e[p] == 0.0 {
            assert!(g[p].abs() < 1e-12, "tray {p}: {}", g[p]);
        }
    }
    assert!(ReducedColumn::new(col.clone(), &[0.0; 11]).is_err());
    assert!(ReducedColumn::new(col, &[1.0; 3]).is_err());
}

#[test]
fn the_observers_tolerance_stays_within_its_bound_of_the_tight_solve() {
    // the same warm-started sequence solved to NEWTON_TOL and to OBSERVER_NEWTON_TOL
    let col = Column::new(41, 21, &[0.5], Vle::ConstantVolatility { alpha: 1.5 }).unwrap();
    let dynamic = [0, 14, 15, 20, 29, 30, 40];
    let mut e = vec![0.0; 41];
    for p in dynamic {
        e[p] = 1.0;
    }
    let red = ReducedColumn::new(col, &e).unwrap();
    let (mut tight, mut loose) = (ReducedWork::new(41), ReducedWork::new(41));
    for p in 0..41 {
        tight.x[p] = 0.95 - 0.9 * p as f64 / 40.0;
    }
    let (u, d) = ([2.70629, 3.20629], [1.0, 0.5]);
    red.solve_algebraic(&u, &d, &mut tight).unwrap();
    loose.x.copy_from_slice(&tight.x);
    for k in 0..400 {
        for p in dynamic {
            let v = (tight.x[p] + 1e-3 * ((3 * k + p) as f64).sin()).clamp(0.0, 1.0);
            tight.x[p] = v;
            loose.x[p] = v;
        }
        red.solve_algebraic(&u, &d, &mut tight).unwrap();
        red.solve_algebraic_to(&u, &d, &mut loose, OBSERVER_NEWTON_TOL).unwrap();
        // a residual below the tolerance moves a tray by at most about the tolerance over the
        // balances' smallest flow (L here): 1e-7 / 2.7 in mole fraction, the dynamic trays'
        // balances by the flows times that
        let (mut dx, mut dg) = (0.0f64, 0.0f64);
        for (p, ep) in e.iter().enumerate() {
            dx = dx.max((tight.x[p] - loose.x[p]).abs());
            if *ep > 0.0 {
                dg = dg.max((tight.g[p] - loose.g[p]).abs());
            }
        }
        assert!(dx < OBSERVER_NEWTON_TOL / u[0], "step {k}: trays {dx:e} apart");
        assert!(dg < 2.0 * OBSERVER_NEWTON_TOL, "step {k}: balances {dg:e} apart");
    }
}

#[test]
fn warm_started_solve_leaves_the_balances_of_its_solution() {
    // the solve that ends right after a small Newton step updates the balances to first order:
    // they must equal a fresh evaluation at the state it returns, for both VLE models
    for vle in [Vle::ConstantVolatility { alpha: 1.5 }, Vle::ethanol_water()] {
        let col = Column::new(21, 10, &[0.5], vle).unwrap();
        let mut e = vec![0.0; 21];
        for p in [0, 5, 10, 15, 20] {
            e[p] = 1.0;
        }
        let red = ReducedColumn::new(col.clone(), &e).unwrap();
        let mut w = ReducedWork::new(21);
        for p in 0..21 {
            w.x[p] = 0.9 - 0.8 * p as f64 / 20.0;
        }
        let (u, d) = ([2.7, 3.2], [1.0, 0.5]);
        red.solve_algebraic(&u, &d, &mut w).unwrap();
        for k in 0..200 {
            // the dynamic trays move as over the stages of an RK4 step
            for p in [0, 5, 10, 15, 20] {
                w.x[p] = (w.x[p] + 2e-5 * ((k + p) as f64).sin()).clamp(0.0, 1.0);
            }
            red.solve_algebraic(&u, &d, &mut w).unwrap();
            let mut prof = VleProfile::new(21);
            col.vle_profile(&w.x, &mut prof).unwrap();
            let mut g = vec![0.0; 21];
            col.balances(&w.x, &prof.y, &u, &d, &mut g);
            for p in 0..21 {
                if e[p] > 0.0 {
                    assert!((g[p] - w.g[p]).abs() < 1e-13, "step {k}, tray {p}: {} vs {}", g[p], w.g[p]);
                } else {
                    assert!(g[p].abs() < 1e-12, "step {k}, tray {p}: residual {}", g[p]);
                }
            }
        }
    }
}

#[test]
fn a_repeated_completion_is_answered_by_the_last_solve() {
    // the same inputs twice: no second solve, and the state and balances a fresh solve gives
    let col = Column::new(41, 21, &[0.5], Vle::ConstantVolatility { alpha: 1.5 }).unwrap();
    let dynamic = [0, 14, 15, 20, 29, 30, 40];
    let mut e = vec![0.0; 41];
    for p in dynamic {
        e[p] = 1.0;
    }
    let red = ReducedColumn::new(col, &e).unwrap();
    let mut m = ReducedModel::for_observer(red.clone());
    let xs: Vec<f64> = dynamic.iter().map(|&p| 0.95 - 0.9 * p as f64 / 40.0).collect();
    let (u, d) = ([2.70629, 3.20629], [1.0, 0.5]);
    let mut g1 = vec![0.0; 7];
    m.balances(&xs, &u, &d, &mut g1).unwrap();
    let solves = m.counts().solves;
    let mut g2 = vec![0.0; 7];
    m.balances(&xs, &u, &d, &mut g2).unwrap();
    assert_eq!(m.counts().solves, solves);
    assert_eq!(g1, g2);
    // a fresh solve from the same warm start as the first gives the same
    let mut fresh = ReducedModel::for_observer(red);
    let mut g3 = vec![0.0; 7];
    fresh.balances(&xs, &u, &d, &mut g3).unwrap();
    assert_eq!(g1, g3);
    assert_eq!(m.full_state(), fresh.full_state());
    // any change of an input solves again
    for k in 0..3 {
        let (mut xs2, mut u2, mut d2) = (xs.clone(), u, d);
        match k {
            0 => xs2[3] += 1e-9,
            1 => u2[1] += 1e-9,
            _ => d2[0] += 1e-9,
        }
        let before = m.counts().solves;
        m.balances(&xs2, &u2, &d2, &mut g2).unwrap();
        assert_eq!(m.counts().solves, before + 1, "change {k}");
        m.balances(&xs, &u, &d, &mut g2).unwrap();
    }
}

#[test]
fn newton_counts_its_evaluations() {
    // from a cold start the solve takes several Newton iterations, from its own solution one
    let col = Column::new(21, 10, &[0.5], Vle::ConstantVolatility { alpha: 1.5 }).unwrap();
    let mut e = vec![0.0; 21];
    for p in [0, 10, 20] {
        e[p] = 1.0;
    }
    let red = ReducedColumn::new(col, &e).unwrap();
    let mut w = ReducedWork::new(21);
    w.x[0] = 0.9;
    w.x[10] = 0.5;
    w.x[20] = 0.1;
    let (u, d) = ([2.7, 3.2], [1.0, 0.5]);
    red.solve_algebraic(&u, &d, &mut w).unwrap();
    let cold = w.counts;
    assert_eq!(cold.solves, 1);
    assert!(cold.evaluations >= 3, "{cold:?}");
    red.solve_algebraic(&u, &d, &mut w).unwrap();
    assert_eq!(w.counts.solves, 2);
    assert_eq!(w.counts.evaluations, cold.evaluations + 1);
}

#[test]
fn a_chord_step_that_does_not_contract_falls_back_to_newton() {
    // from a cold start far from the solution the Jacobian changes along the way: a chord step
    // from the first factorisation does not divide the residual by CHORD_CONTRACTION, and a full
    // step follows; the solution is that of the tight solve all the same
    let col = Column::new(21, 10, &[0.5], Vle::ConstantVolatility { alpha: 4.0 }).unwrap();
    let mut e = vec![0.0; 21];
    for p in [0, 10, 20] {
        e[p] = 1.0;
    }
    let red = ReducedColumn::new(col.clone(), &e).unwrap();
    let mut w = ReducedWork::new(21);
    w.x[0] = 0.99;
    w.x[10] = 0.5;
    w.x[20] = 0.01;
    let (u, d) = ([2.7, 3.2], [1.0, 0.5]);
    red.solve_algebraic(&u, &d, &mut w).unwrap();
    let c = w.counts;
    assert!(c.chord_fallbacks >= 1, "{c:?}");
    // chord steps were taken: fewer factorisations than steps (one per evaluation but the last)
    assert!(c.factorisations + 1 < c.evaluations, "{c:?}");
    let mut prof = VleProfile::new(21);
    col.vle_profile(&w.x, &mut prof).unwrap();
    let mut g = vec![0.0; 21];
    col.balances(&w.x, &prof.y, &u, &d, &mut g);
    for p in 0..21 {
        if e[p] == 0.0 {
            assert!(g[p].abs() < 1e-12, "tray {p}: {}", g[p]);
        }
    }
    // near the solution the steps after the first are chord steps: one factorisation
    for p in [0, 10, 20] {
        w.x[p] += 1e-4;
    }
    let before = w.counts;
    red.solve_algebraic_to(&u, &d, &mut w, OBSERVER_NEWTON_TOL).unwrap();
    let (evals, facts) =
        (w.counts.evaluations - before.evaluations, w.counts.factorisations - before.factorisations);
    assert!(evals >= 2 && facts == 1, "{:?}", w.counts);
    assert_eq!(w.counts.chord_fallbacks, before.chord_fallbacks);
}
