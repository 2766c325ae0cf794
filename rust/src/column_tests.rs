//! Unit tests of `column.rs`.

use super::*;

fn col(n: usize) -> Column {
    Column::new(n, n / 2, &[0.5], Vle::ConstantVolatility { alpha: 1.5 }).unwrap()
}

fn profile(n: usize) -> Vec<f64> {
    (0..n).map(|i| 0.95 - 0.9 * i as f64 / (n - 1) as f64).collect()
}

#[test]
fn constructor_rejects_bad_geometry() {
    let v = Vle::ConstantVolatility { alpha: 1.5 };
    assert!(Column::new(2, 1, &[1.0], v.clone()).is_err());
    assert!(Column::new(5, 0, &[1.0], v.clone()).is_err());
    assert!(Column::new(5, 4, &[1.0], v.clone()).is_err());
    assert!(Column::new(5, 2, &[0.0], v.clone()).is_err());
    assert!(Column::new(5, 2, &[1.0, 1.0], v.clone()).is_err());
    assert!(Column::new(5, 2, &[f64::NAN], v).is_err());
}

#[test]
fn flows_and_ranges_are_checked_per_step() {
    assert!(Column::check_flows(&[2.0, 2.5], &[1.0, 0.5]).is_none());
    for (u, d, needle) in [
        ([2.0, 2.5], [-0.1, 0.5], "F must be > 0"),
        ([2.0, 2.5], [1.0, 1.5], "zF must be in [0, 1]"),
        ([2.6, 2.5], [1.0, 0.5], "V > L"),
        ([2.0, 3.5], [1.0, 0.5], "V < L + F"),
        ([0.0, 0.5], [1.0, 0.5], "L must be > 0"),
        ([f64::NAN, 2.5], [1.0, 0.5], "L must be > 0"),
    ] {
        let v = Column::check_flows(&u, &d).expect("infeasible");
        assert!(v.what.contains(needle), "{}", v.what);
    }
    let c = col(5);
    let (u, d) = ([2.0, 2.5], [1.0, 0.5]);
    assert!(c.check_range(&[1.0, 0.5, 0.0, -1e-4, 1.0 + 1e-4], &[], &u, &d, 0.1).is_none());
    let v = c.check_range(&[0.9, 0.5, 1.2, 0.3, 0.1], &[], &u, &d, 10.0).unwrap();
    assert!(v.what.contains("tray 3") && v.cause.contains("too large for RK4"), "{v:?}");
    let v = c.check_range(&[0.9, f64::NAN], &[0, 4], &u, &d, 0.1).unwrap();
    assert!(v.what.contains("tray 5"), "{v:?}");
}

#[test]
fn warm_started_bubble_points_survive_any_jump_of_the_state() {
    // a clipped estimate can jump from anywhere in [0, 1] to anywhere: the warm start must not
    // send the bubble-point iteration astray (it once failed at x = 1 from T = 2637 K)
    let c = Column::new(3, 1, &[1.0], Vle::ethanol_water()).unwrap();
    let grid: Vec<f64> = (0..=40).map(|i| i as f64 / 40.0).chain([1e-9, 1.0 - 1e-9]).collect();
    for &a in &grid {
        for &b in &grid {
            let mut prof = VleProfile::new(3);
            c.vle_profile(&[a, a, a], &mut prof).unwrap();
            c.vle_profile(&[b, a, 1.0 - b], &mut prof).unwrap_or_else(|e| panic!("{a} -> {b}: {e}"));
        }
    }
}

#[test]
fn total_light_component_balance_closes() {
    // d/dt sum M_p x_p = F zF - D x_0 - B x_N.
    let c = col(11);
    let x = profile(11);
    let (u, d) = ([2.0, 2.5], [1.0, 0.5]);
    let mut prof = VleProfile::new(11);
    c.vle_profile(&x, &mut prof).unwrap();
    let mut g = vec![0.0; 11];
    c.balances(&x, &prof.y, &u, &d, &mut g);
    let dist = u[1] - u[0];
    let bot = u[0] + d[0] - u[1];
    let expected = d[0] * d[1] - dist * x[0] - bot * x[10];
    assert!((g.iter().sum::<f64>() - expected).abs() < 1e-12);
}

#[test]
fn jacobians_match_finite_differences() {
    let n = 9;
    let c = col(n);
    let x = profile(n);
    let (u, d) = ([2.0, 2.5], [1.0, 0.4]);
    let mut prof = VleProfile::new(n);
    c.vle_profile(&x, &mut prof).unwrap();
    let mut jac = Tridiagonal { lower: vec![0.0; n], diag: vec![0.0; n], upper: vec![0.0; n] };
    c.balance_jacobian(&prof, &u, &d, &mut jac);
    let g = |x: &[f64], u: &[f64], d: &[f64]| {
        let mut p = VleProfile::new(n);
        c.vle_profile(x, &mut p).unwrap();
        let mut out = vec![0.0; n];
        c.balances(x, &p.y, u, d, &mut out);
        out
    };
    let h = 1e-7;
    for j in 0..n {
        let (mut xp, mut xm) = (x.clone(), x.clone());
        xp[j] += h;
        xm[j] -= h;
        let (gp, gm) = (g(&xp, &u, &d), g(&xm, &u, &d));
        for i in 0..n {
            let fd = (gp[i] - gm[i]) / (2.0 * h);
            let an = if i == j {
                jac.diag[i]
            } else if j + 1 == i {
                jac.lower[i]
            } else if i + 1 == j {
                jac.upper[i]
            } else {
                0.0
            };
            assert!((fd - an).abs() < 1e-6, "({i},{j}) {fd} vs {an}");
        }
    }
    let (mut du, mut dd) = (vec![0.0; 2 * n], vec![0.0; 2 * n]);
    c.balance_input_jacobian(&x, &prof.y, &d, &mut du, &mut dd);
    for k in 0..2 {
        let (mut up, mut um) = (u, u);
        up[k] += h;
        um[k] -= h;
        let (mut dp, mut dm) = (d, d);
        dp[k] += h;
        dm[k] -= h;
        let (gu1, gu2, gd1, gd2) = (g(&x, &up, &d), g(&x, &um, &d), g(&x, &u, &dp), g(&x, &u, &dm));
        for i in 0..n {
            assert!(((gu1[i] - gu2[i]) / (2.0 * h) - du[2 * i + k]).abs() < 1e-6);
            assert!(((gd1[i] - gd2[i]) / (2.0 * h) - dd[2 * i + k]).abs() < 1e-6);
        }
    }
}
