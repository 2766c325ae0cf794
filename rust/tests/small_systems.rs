//! The eliminated descriptor plant and the folded PI observer against the direct formulas, on
//! random systems of 1 to 8 states (every rank of `E`, one to three vertices), at weights and
//! inputs that change between calls, return to earlier values and stay the same:
//!
//! - the plant: blend the vertices, solve `A22 xi2 = -(A21 xi1 + b2)` by nalgebra's dynamic LU,
//!   `xi1' = (A xi + b)[..r] / s` and `x = V xi` (the per-stage solve the plant did before);
//! - the observer: `z' = sum_i w_i (N_i z + G_i u + L_i y + H_i dhat + U offset_i)`,
//!   `dhat' = sum_i w_i Phi_i (y - C (z + M y))`.

use nalgebra::{DMatrix, DVector};
use puio::testing::lcg;
use puio::{
    DescriptorModel, DescriptorPlant, Model, Observer, ObserverShape, PiObserver, PlantShape,
    PolytopicObserver, Scheduler, Source,
};

fn random(len: usize, seed: &mut u64) -> Vec<f64> {
    (0..len).map(|_| lcg(seed)).collect()
}

/// `J` row-major `n x n` matrices whose algebraic blocks (rows and columns `r..`) are diagonally
/// dominant at every vertex and every convex blend (index 1 everywhere).
fn vertices_a(j: usize, n: usize, r: usize, seed: &mut u64) -> Vec<f64> {
    let mut a = random(j * n * n, seed);
    for v in 0..j {
        for i in r..n {
            a[(v * n + i) * n + i] = -(n as f64) - 1.0;
        }
    }
    a
}

/// A random orthogonal `n x n` matrix (row-major): the `Q` of a random matrix.
fn orthogonal(n: usize, seed: &mut u64) -> Vec<f64> {
    let q = DMatrix::from_row_slice(n, n, &random(n * n, seed)).qr().q();
    q.transpose().as_slice().to_vec()
}

/// The weights of vertex sets of size `j` visited in turn: changes, repeats, returns.
fn weight_sequence(j: usize, seed: &mut u64) -> Vec<Vec<f64>> {
    let mut ws: Vec<Vec<f64>> = (0..3)
        .map(|_| {
            let w: Vec<f64> = (0..j).map(|_| lcg(seed) + 0.5).collect();
            let s: f64 = w.iter().sum();
            w.iter().map(|v| v / s).collect()
        })
        .collect();
    let mut vertex = vec![0.0; j];
    vertex[j - 1] = 1.0;
    ws.push(vertex);
    vec![
        ws[0].clone(),
        ws[0].clone(),
        ws[1].clone(),
        ws[3].clone(),
        ws[0].clone(),
        ws[2].clone(),
        ws[2].clone(),
    ]
}

/// The rows `i..i + rows` of vertex `v` of a row-major stack of `rows x cols` matrices.
fn mat(stack: &[f64], v: usize, rows: usize, cols: usize) -> DMatrix<f64> {
    DMatrix::from_row_slice(rows, cols, &stack[v * rows * cols..(v + 1) * rows * cols])
}

fn blend(stack: &[f64], w: &[f64], rows: usize, cols: usize) -> DMatrix<f64> {
    w.iter()
        .enumerate()
        .fold(DMatrix::zeros(rows, cols), |acc, (v, &wi)| acc + mat(stack, v, rows, cols) * wi)
}

fn close(a: &[f64], b: &[f64], tol: f64) -> bool {
    let scale = b.iter().fold(1.0f64, |m, v| m.max(v.abs()));
    a.len() == b.len() && a.iter().zip(b).all(|(x, y)| (x - y).abs() <= tol * scale)
}

#[test]
fn the_eliminated_plant_equals_the_per_stage_solve() {
    let mut seed = 17u64;
    for n in 1..=8 {
        for r in 0..=n {
            for j in 1..=3 {
                let (nu, l) = (2, 1);
                let at = vertices_a(j, n, r, &mut seed);
                let (bt, rt, ot) =
                    (random(j * n * nu, &mut seed), random(j * n * l, &mut seed), random(j * n, &mut seed));
                let sr: Vec<f64> = (0..r).map(|i| 0.5 + i as f64).collect();
                let v = orthogonal(n, &mut seed);
                let plant =
                    DescriptorPlant::new(PlantShape { n, r, nu, l, j }, &at, &bt, &rt, &ot, &sr, &v).unwrap();
                let mut w = plant.work();
                let inputs = [random(nu + l, &mut seed), random(nu + l, &mut seed)];
                for (k, wt) in weight_sequence(j, &mut seed).iter().enumerate() {
                    // the inputs change every other call, the weights as the sequence does
                    let (u, d) = inputs[k / 2 % 2].split_at(nu);
                    let xi1 = random(r, &mut seed);
                    let mut dxi1 = vec![f64::NAN; r];
                    plant.rhs(&xi1, u, d, wt, &mut w, &mut dxi1).unwrap();
                    let mut x = vec![f64::NAN; n];
                    plant.full_state_into(&w, &xi1, &mut x);
                    // the reference: blend, per-stage solve of the algebraic coordinates
                    let a = blend(&at, wt, n, n);
                    let b = blend(&bt, wt, n, nu) * DVector::from_column_slice(u)
                        + blend(&rt, wt, n, l) * DVector::from_column_slice(d)
                        + blend(&ot, wt, n, 1);
                    let mut xi = DVector::zeros(n);
                    xi.rows_mut(0, r).copy_from_slice(&xi1);
                    let rhs2 =
                        -(a.view((r, 0), (n - r, r)) * DVector::from_column_slice(&xi1) + b.rows(r, n - r));
                    if r < n {
                        // (nalgebra's LU panics on an empty block: nothing to solve then)
                        let xi2 = a.view((r, r), (n - r, n - r)).clone_owned().lu().solve(&rhs2).unwrap();
                        xi.rows_mut(r, n - r).copy_from(&xi2);
                    }
                    let full = &a * &xi + &b;
                    let want: Vec<f64> = (0..r).map(|i| full[(i, 0)] / sr[i]).collect();
                    let want_x = DMatrix::from_row_slice(n, n, &v) * &xi;
                    assert!(close(&dxi1, &want, 1e-12), "n {n} r {r} J {j} call {k}: {dxi1:?} vs {want:?}");
                    assert!(close(&x, want_x.as_slice(), 1e-12), "n {n} r {r} J {j} call {k}: x");
                }
            }
        }
    }
}

#[test]
fn the_plant_model_follows_its_inputs_through_the_schedule() {
    // two vertices on u[0] over [0, 1]: a model that keys its matrices on (u, d) gives, at every
    // call, the derivative of the plant blended at the weights of that call's u
    let mut seed = 29u64;
    let (n, r, nu, l, j) = (4, 2, 2, 1, 2);
    let at = vertices_a(j, n, r, &mut seed);
    let (bt, rt, ot) =
        (random(j * n * nu, &mut seed), random(j * n * l, &mut seed), random(j * n, &mut seed));
    let v = orthogonal(n, &mut seed);
    let plant =
        DescriptorPlant::new(PlantShape { n, r, nu, l, j }, &at, &bt, &rt, &ot, &[1.0, 2.0], &v).unwrap();
    let sched = Scheduler::new(vec![vec![0.0, 1.0]], vec![0, 1], vec![(Source::U, 0)], vec![0.0]).unwrap();
    let mut model = DescriptorModel::new(plant.clone(), sched.clone()).unwrap();
    let mut fresh = plant.work();
    let xs = [0.3, -0.2];
    for (u, d) in [
        ([0.25, 1.0], [0.5]),
        ([0.25, 1.0], [0.5]),
        ([0.75, 1.0], [0.5]),
        ([0.75, 1.0], [-0.5]),
        ([0.25, 1.0], [0.5]),
    ] {
        let mut got = [0.0; 2];
        model.derivative(&xs, &u, &d, &mut got).unwrap();
        let mut wt = [0.0; 2];
        sched.weights(&u, &[], &[], &mut wt);
        let mut want = [0.0; 2];
        plant.rhs(&xs, &u, &d, &wt, &mut fresh, &mut want).unwrap();
        assert_eq!(got, want, "u {u:?} d {d:?}");
        assert_eq!(model.weights(), &wt);
    }
}

/// A random observer of `n` states with `p` outputs and `l` unknown inputs on `j` vertices.
fn observer(n: usize, p: usize, l: usize, j: usize, seed: &mut u64) -> (ObserverShape, Vec<Vec<f64>>) {
    let nu = 2;
    let parts = vec![
        random(j * n * n, seed),
        random(j * n * nu, seed),
        random(j * n * p, seed),
        random(j * n * l, seed),
        random(j * n, seed),
        random(j * l * p, seed),
        random(p * n, seed),
        random(n * p, seed),
    ];
    (ObserverShape { n, nu, p, l, j }, parts)
}

#[test]
fn the_folded_observer_equals_the_observer_equations() {
    let mut seed = 41u64;
    for n in 1..=8 {
        for (p, l) in [(1, 0), (1, 1), (2, 2), (3, 1)] {
            for j in 1..=3 {
                let (sh, m) = observer(n, p, l, j, &mut seed);
                let obs =
                    PiObserver::new(sh, &m[0], &m[1], &m[2], &m[3], &m[4], &m[5], &m[6], &m[7]).unwrap();
                let mut w = obs.work();
                let us = [random(2, &mut seed), random(2, &mut seed)];
                for (k, wt) in weight_sequence(j, &mut seed).iter().enumerate() {
                    // u changes on its own (calls 1, 3, 5) and with the weights
                    let u = &us[k % 2];
                    let (s, y) = (random(n + l, &mut seed), random(p, &mut seed));
                    let mut ds = vec![f64::NAN; n + l];
                    obs.derivative_at_weights(wt, &s, u, &y, &mut w, &mut ds);
                    let (z, dhat) =
                        (DVector::from_column_slice(&s[..n]), DVector::from_column_slice(&s[n..]));
                    let (uv, yv) = (DVector::from_column_slice(u), DVector::from_column_slice(&y));
                    let xhat = &z + DMatrix::from_row_slice(n, p, &m[7]) * &yv;
                    let innovation = &yv - DMatrix::from_row_slice(p, n, &m[6]) * &xhat;
                    let dz = blend(&m[0], wt, n, n) * &z
                        + blend(&m[1], wt, n, 2) * &uv
                        + blend(&m[2], wt, n, p) * &yv
                        + blend(&m[3], wt, n, l) * &dhat
                        + blend(&m[4], wt, n, 1);
                    let dd = blend(&m[5], wt, l, p) * &innovation;
                    let want: Vec<f64> = dz.iter().chain(dd.iter()).copied().collect();
                    assert!(close(&ds, &want, 1e-12), "n {n} p {p} l {l} J {j} call {k}: {ds:?} vs {want:?}");
                }
            }
        }
    }
}

#[test]
fn the_scheduled_observer_refolds_when_u_changes_between_an_estimate_and_a_stage() {
    // the held weights are refreshed by `estimate` (a record) as well as by `derivative`: the
    // folded map must follow the `u` of each derivative call whichever call saw it first
    let mut seed = 53u64;
    let (sh, m) = observer(3, 2, 1, 2, &mut seed);
    let pi = PiObserver::new(sh, &m[0], &m[1], &m[2], &m[3], &m[4], &m[5], &m[6], &m[7]).unwrap();
    let sched = Scheduler::new(vec![vec![-1.0, 1.0]], vec![0, 1], vec![(Source::U, 1)], vec![0.0]).unwrap();
    let mut obs = PolytopicObserver::new(pi.clone(), sched.clone()).unwrap();
    let mut fresh = pi.work();
    let (s, y) = (random(4, &mut seed), random(2, &mut seed));
    let steps = [[0.1, 0.2], [0.1, 0.2], [0.3, 0.2], [0.3, -0.6], [0.1, 0.2]];
    for (k, u) in steps.iter().enumerate() {
        if k % 2 == 1 {
            obs.estimate(&s, u, &y).unwrap();
        }
        let mut got = [0.0; 4];
        obs.derivative(&s, u, &y, &mut got).unwrap();
        let mut wt = [0.0; 2];
        sched.weights(u, &y, &[], &mut wt);
        let mut want = [0.0; 4];
        pi.derivative_at_weights(&wt, &s, u, &y, &mut fresh, &mut want);
        assert_eq!(got, want, "call {k}, u {u:?}");
    }
}

#[test]
fn a_blend_with_a_singular_algebraic_block_is_an_error_and_the_next_weights_solve_again() {
    // x1' = -x1 + x2, 0 = x1 + a22 x2 + u with a22 = +1 at one vertex and -1 at the other: the
    // even blend has a22 = 0 (not of index 1), either vertex alone is regular
    let s = PlantShape { n: 2, r: 1, nu: 1, l: 0, j: 2 };
    let at = [-1.0, 1.0, 1.0, 1.0, -1.0, 1.0, 1.0, -1.0];
    let plant =
        DescriptorPlant::new(s, &at, &[0.0, 1.0, 0.0, 1.0], &[], &[0.0; 4], &[1.0], &[1.0, 0.0, 0.0, 1.0])
            .unwrap();
    let mut w = plant.work();
    let mut dx = [0.0];
    for (wt, a22) in [([1.0, 0.0], 1.0), ([0.5, 0.5], 0.0), ([0.5, 0.5], 0.0), ([0.0, 1.0], -1.0)] {
        let got = plant.rhs(&[0.4], &[1.0], &[], &wt, &mut w, &mut dx);
        if a22 == 0.0 {
            assert!(matches!(got, Err(puio::Error::NoConvergence { .. })), "{wt:?}: {got:?}");
        } else {
            got.unwrap();
            let x2 = -(0.4 + 1.0) / a22;
            assert!((dx[0] - (-0.4 + x2)).abs() < 1e-15, "{wt:?}: {}", dx[0]);
        }
    }
}
