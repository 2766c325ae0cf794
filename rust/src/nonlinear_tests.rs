//! Unit tests of `nonlinear.rs`.

use super::*;
use crate::column::VleProfile;
use crate::profile_schedule::ProfileSchedule;
use crate::scheduler::Source;
use crate::vle::Vle;

#[test]
fn the_update_matches_the_formula_and_holds_dhat_at_its_bounds() {
    let col = Column::new(3, 1, &[1.0], Vle::ConstantVolatility { alpha: 2.0 }).unwrap();
    let (u, d) = ([1.0, 1.5], [1.0, 0.5]);
    // U = I, M = 0, C = [0 1 0], K = [0.1, 0.2, 0.3]^T, Phi = [[2], [-1]]
    let eye = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0];
    let mut obs = NonlinearObserver::new(
        Balances::full(col.clone()),
        &eye,
        &[0.0; 3],
        &[0.1, 0.2, 0.3],
        &[2.0, -1.0],
        Output::new(&[0.0, 1.0, 0.0], 3).unwrap(),
        Scheduler::single(),
        &[0.5, 0.0],
        &[1.5, 1.0],
    )
    .unwrap();
    let s = [0.8, 0.5, 0.2, d[0], d[1]];
    let y = [0.6];
    let mut ds = [0.0; 5];
    obs.derivative(&s, &u, &y, &mut ds).unwrap();
    let mut prof = VleProfile::new(3);
    col.vle_profile(&s[..3], &mut prof).unwrap();
    let mut g = [0.0; 3];
    col.balances(&s[..3], &prof.y, &u, &d, &mut g);
    let e = 0.6 - 0.5;
    for (i, k) in [0.1, 0.2, 0.3].iter().enumerate() {
        assert!((ds[i] - (g[i] + k * e)).abs() < 1e-14);
    }
    assert!((ds[3] - 2.0 * e).abs() < 1e-14 && (ds[4] + e).abs() < 1e-14);
    // at its upper bound F-hat does not grow; zF-hat at its lower bound does not fall
    let s = [0.8, 0.5, 0.2, 1.5, 0.0];
    obs.derivative(&s, &u, &y, &mut ds).unwrap();
    assert_eq!((ds[3], ds[4]), (0.0, 0.0));
    // the estimate is clipped to [0, 1]
    let (xh, _) = obs.estimate(&[1.2, -0.1, 0.5, 1.0, 0.5], &u, &y).unwrap();
    assert_eq!(xh, &[1.0, 0.0, 0.5]);
}

#[test]
fn an_eliminating_model_solves_its_algebraic_trays_and_reads_its_sensors_on_the_full_state() {
    let col = Column::new(7, 4, &[0.5], Vle::ethanol_water()).unwrap();
    let mut e = vec![0.0; 7];
    for (p, h) in [(0, 1.0), (3, 1.5), (6, 1.0)] {
        e[p] = h;
    }
    let red = ReducedColumn::new(col.clone(), &e).unwrap();
    let mut bal = Balances::eliminating(red);
    assert_eq!((bal.n_integrated(), bal.n_states()), (3, 7));
    let (u, d) = ([2.0, 2.5], [1.0, 0.5]);
    let xs = [0.8, 0.45, 0.1];
    let mut g = [0.0; 3];
    bal.balances(&xs, &u, &d, &mut g).unwrap();
    let full = bal.full_state(&xs).to_vec();
    // the dynamic trays are the given states, the algebraic trays' balances vanish
    assert_eq!([full[0], full[3], full[6]], xs);
    let mut prof = VleProfile::new(7);
    col.vle_profile(&full, &mut prof).unwrap();
    let mut all = [0.0; 7];
    col.balances(&full, &prof.y, &u, &d, &mut all);
    // to the observer's tolerance (its last step may be a chord step, whose balances are updated
    // to first order with the Jacobian of the factorisation)
    for p in [1, 2, 4, 5] {
        assert!(all[p].abs() < 0.5 * crate::reduced::OBSERVER_NEWTON_TOL, "tray {}: {}", p + 1, all[p]);
    }
    for (gk, p) in g.iter().zip([0, 3, 6]) {
        assert!((gk - all[p]).abs() < 0.5 * crate::reduced::OBSERVER_NEWTON_TOL, "{gk} vs {}", all[p]);
    }
    // a temperature sensor on an eliminated tray reads the bubble point of the solved state
    let mut out = Output::temperature(&[0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0], 7, col.vle()).unwrap();
    let mut t = [0.0];
    out.apply(&full, &mut t).unwrap();
    let want = col.vle().eval(full[4], f64::NAN).unwrap().temperature;
    assert!((t[0] - want).abs() < 1e-9);
    let mut back = [0.0; 3];
    bal.integrated_state(&full, &mut back);
    assert_eq!(back, xs);
}
#[test]
fn a_measured_disturbance_is_an_input_and_dhat_holds_only_the_unknown_ones() {
    let col = Column::new(3, 1, &[1.0], Vle::ConstantVolatility { alpha: 2.0 }).unwrap();
    let eye = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0];
    let out = || Output::new(&[0.0, 1.0, 0.0], 3).unwrap();
    let (k, phi) = ([0.1, 0.2, 0.3], [2.0, -1.0]);
    let mut both = NonlinearObserver::new(
        Balances::full(col.clone()),
        &eye,
        &[0.0; 3],
        &k,
        &phi,
        out(),
        Scheduler::single(),
        &[0.5, 0.0],
        &[1.5, 1.0],
    )
    .unwrap();
    // F measured: the inputs are (L, V, F), dhat is zF alone with the zF row of Phi
    let mut zf = NonlinearObserver::with_measured_inputs(
        Balances::full(col),
        &eye,
        &[0.0; 3],
        &k,
        &phi[1..],
        out(),
        Scheduler::single(),
        &[0.0],
        &[1.0],
        &[0],
    )
    .unwrap();
    let sh = zf.shape();
    assert_eq!((sh.nu, sh.l, zf.dim()), (3, 1, 4));
    assert_eq!(zf.disturbances(), (&[0usize][..], &[1usize][..]));
    let (x, y) = ([0.8, 0.5, 0.2], [0.6]);
    let (mut d_both, mut d_zf) = ([0.0; 5], [0.0; 4]);
    both.derivative(&[x[0], x[1], x[2], 1.1, 0.4], &[1.0, 1.5], &y, &mut d_both).unwrap();
    zf.derivative(&[x[0], x[1], x[2], 0.4], &[1.0, 1.5, 1.1], &y, &mut d_zf).unwrap();
    assert_eq!(d_zf[..3], d_both[..3]);
    assert_eq!(d_zf[3], d_both[4]);
    // the model's own d cannot all be measured, nor an index repeated or out of range
    for bad in [&[0usize, 1][..], &[2][..], &[0, 0][..]] {
        let col = Column::new(3, 1, &[1.0], Vle::ConstantVolatility { alpha: 2.0 }).unwrap();
        let r = NonlinearObserver::with_measured_inputs(
            Balances::full(col),
            &eye,
            &[0.0; 3],
            &k,
            &[],
            out(),
            Scheduler::single(),
            &[],
            &[],
            bad,
        );
        assert!(r.is_err(), "{bad:?}");
    }
}

#[test]
fn every_storage_of_a_map_applies_as_the_dense_product() {
    // diagonal, a few entries, sparse and dense matrices, each against the dense product
    let mut seed = 3u64;
    let mut next = || {
        seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        ((seed >> 11) as f64 / (1u64 << 53) as f64) - 0.5
    };
    let (n, p) = (9, 4);
    let diag: Vec<f64> = (0..n * n).map(|k| if k % (n + 1) == 0 { 1.0 + next() } else { 0.0 }).collect();
    let mut few = vec![0.0; n * p];
    for (k, &t) in [1usize, 4, 5, 8].iter().enumerate() {
        few[t * p + k] = next();
    }
    let sparse: Vec<f64> = (0..n * n).map(|k| if k % 5 == 0 { next() } else { 0.0 }).collect();
    let dense: Vec<f64> = (0..n * p).map(|_| next()).collect();
    let cases: [(&[f64], usize, &str); 4] =
        [(&diag, n, "diagonal"), (&few, p, "entries"), (&sparse, n, "sparse"), (&dense, p, "dense")];
    for (a, cols, kind) in cases {
        let map = Map::new(n, cols, a);
        let stored = match map {
            Map::Diagonal(_) => "diagonal",
            Map::Entries(..) => "entries",
            Map::Sparse(_) => "sparse",
            Map::Dense(_) => "dense",
        };
        assert_eq!(stored, kind);
        assert_eq!(map.ncols(), cols);
        let x: Vec<f64> = (0..cols).map(|_| next()).collect();
        for (beta, alpha) in [(0.0, 1.0), (1.0, -1.0), (0.5, 2.0)] {
            let y0: Vec<f64> = (0..n).map(|_| next()).collect();
            let mut y = y0.clone();
            map.apply(beta, &mut y, alpha, &x);
            for i in 0..n {
                let ax: f64 = (0..cols).map(|j| a[i * cols + j] * x[j]).sum();
                let want = if beta == 0.0 { alpha * ax } else { beta * y0[i] + alpha * ax };
                assert!((y[i] - want).abs() < 1e-14, "{kind}, beta {beta}, row {i}: {} vs {want}", y[i]);
            }
        }
    }
}

#[test]
fn weights_held_for_a_held_input_follow_a_new_one() {
    // a scheduler on u: the observer keeps its weights while u is the same and recomputes them
    // when u changes; its derivative equals that of a fresh observer at every input
    let col = Column::new(5, 2, &[0.5], Vle::ConstantVolatility { alpha: 1.5 }).unwrap();
    let sched = Scheduler::new(
        vec![vec![2.6, 2.8], vec![3.1, 3.3]],
        vec![0, 1, 3, 2],
        vec![(Source::U, 0), (Source::U, 1)],
        vec![0.0, 0.0],
    )
    .unwrap();
    let eye: Vec<f64> = (0..25).map(|k| if k % 6 == 0 { 2.0 } else { 0.0 }).collect();
    let k: Vec<f64> = (0..4 * 5).map(|i| 0.1 * i as f64).collect();
    let phi: Vec<f64> = (0..4 * 2).map(|i| 0.05 * i as f64 - 0.2).collect();
    let make = || {
        NonlinearObserver::new(
            Balances::full(col.clone()),
            &eye,
            &[0.0; 5],
            &k,
            &phi,
            Output::new(&[0.0, 1.0, 0.0, 0.0, 0.0], 5).unwrap(),
            sched.clone(),
            &[0.5, 0.0],
            &[1.5, 1.0],
        )
        .unwrap()
    };
    let mut held = make();
    let s = [0.9, 0.7, 0.5, 0.3, 0.1, 1.0, 0.5];
    let y = [0.72];
    for u in [[2.65, 3.15], [2.65, 3.15], [2.75, 3.25], [2.75, 3.25], [2.62, 3.28]] {
        let (mut a, mut b) = ([0.0; 7], [0.0; 7]);
        held.derivative(&s, &u, &y, &mut a).unwrap();
        make().derivative(&s, &u, &y, &mut b).unwrap();
        assert_eq!(a, b, "u = {u:?}");
    }
}

#[test]
fn the_profile_value_is_the_nearest_point_of_the_polyline() {
    // against a dense search along every segment, on random polylines and points
    let mut seed = 7u64;
    let mut r = move || crate::testing::lcg(&mut seed) + 0.5; // uniform in [0, 1)
    for _ in 0..50 {
        let (j, n) = (2 + (r() * 6.0) as usize, 1 + (r() * 9.0) as usize);
        let values: Vec<f64> = (0..j).map(|i| 0.1 * i as f64 + 0.05 * r()).collect();
        let states: Vec<f64> = (0..j * n).map(|_| r()).collect();
        let x: Vec<f64> = (0..n).map(|_| 1.4 * r() - 0.2).collect();
        let p = ProfileSchedule::new(0, values.clone(), states.clone(), n);
        // per segment, the nearest of 20001 points; the polyline's nearest is the best of them
        let mut per_segment = Vec::new();
        for s in 0..j - 1 {
            let mut seg = (f64::INFINITY, 0.0);
            for k in 0..=20000 {
                let t = k as f64 / 20000.0;
                let d: f64 = (0..n)
                    .map(|i| {
                        (x[i] - states[s * n + i] - t * (states[(s + 1) * n + i] - states[s * n + i])).powi(2)
                    })
                    .sum();
                if d < seg.0 {
                    seg = (d, values[s] + t * (values[s + 1] - values[s]));
                }
            }
            per_segment.push(seg);
        }
        per_segment.sort_by(|a, b| a.0.total_cmp(&b.0));
        let (dist, got) = p.nearest(&x);
        assert!(
            dist <= per_segment[0].0 + 1e-12 && dist >= per_segment[0].0 - 1e-7,
            "{dist} {per_segment:?}"
        );
        assert_eq!(p.value(&x), got);
        if per_segment.len() < 2 || per_segment[1].0 - per_segment[0].0 > 1e-6 {
            // a unique nearest segment: the same point on it
            assert!((got - per_segment[0].1).abs() < 2e-5, "got {got}, want {}", per_segment[0].1);
        }
    }
}

#[test]
fn a_profile_schedule_needs_a_scheduler_on_its_input_alone() {
    let col = Column::new(5, 2, &[0.5], Vle::ConstantVolatility { alpha: 1.5 }).unwrap();
    let on = |signals| Scheduler::new(vec![vec![0.4, 0.5, 0.6]], vec![0, 1, 2], signals, vec![0.0]).unwrap();
    let eye: Vec<f64> = (0..25).map(|k| if k % 6 == 0 { 2.0 } else { 0.0 }).collect();
    let make = |sched| {
        NonlinearObserver::new(
            Balances::full(col.clone()),
            &eye,
            &[0.0; 5],
            &[0.1; 3 * 5],
            &[0.05; 3 * 2],
            Output::new(&[0.0, 1.0, 0.0, 0.0, 0.0], 5).unwrap(),
            sched,
            &[0.5, 0.0],
            &[1.5, 1.0],
        )
        .unwrap()
    };
    let states: Vec<f64> = (0..15).map(|i| 0.05 * i as f64).collect();
    let mut obs = make(on(vec![(Source::D, 1)]));
    assert!(obs.follow_profile(1, &states).is_ok());
    assert!(obs.follow_profile(0, &states).is_err()); // not the scheduled entry
    assert!(ProfileSchedule::new(0, vec![0.4, 0.5], vec![0.0, 1.0], 1).value(&[f64::NAN]).is_nan());
    assert!(obs.follow_profile(1, &states[..10]).is_err()); // rows missing
    assert!(make(on(vec![(Source::U, 0)])).follow_profile(1, &states).is_err());
    // the weights follow the profile: at node 2's state the derivative is that of its gains alone
    let s = [0.50, 0.55, 0.60, 0.65, 0.70, 1.0, 0.3];
    let mut ds = [0.0; 7];
    obs.derivative(&s, &[2.7, 3.2], &[0.6], &mut ds).unwrap();
    assert_eq!(obs.estimate(&s, &[2.7, 3.2], &[0.6]).unwrap().1, &[0.0, 0.0, 1.0]);
}
