//! Tridiagonal solves by the Thomas algorithm, in O(m) with no allocation: the algebraic trays of
//! a compartment model, whose balances couple each tray only to its two neighbours.

/// Solves `a_i x_{i-1} + b_i x_i + c_i x_{i+1} = r_i` (`i = 0..m`; `a_0` and `c_{m-1}` are not
/// used) into `x`, with `cp` (m long) as scratch. Returns `false` when the solution is not finite:
/// a zero pivot (the system is singular to the algorithm) or entries that are not finite.
///
/// Elimination without pivoting, stable for the diagonally dominant systems it is used on (the
/// balances' Jacobian on a block of algebraic trays). The forward sweep divides by each pivot
/// rather than multiplying by its inverse: its serial chain is then one multiply-add and one
/// division per row (the division's latency is the cost), with the two quotients of a row
/// independent of each other. A zero pivot gives an infinite quotient, and NaN from there on, so
/// one finiteness check of the solution replaces a check per pivot.
#[inline]
pub fn solve(a: &[f64], b: &[f64], c: &[f64], r: &[f64], x: &mut [f64], cp: &mut [f64]) -> bool {
    eliminate(a, b, c, r, x, cp);
    let mut next = 0.0;
    let mut ok = true;
    for (v, cp) in x.iter_mut().zip(cp.iter()).rev() {
        next = *v - cp * next;
        *v = next;
        ok &= next.is_finite();
    }
    ok
}

/// A Newton step on `x` for the tridiagonal Jacobian `(a, b, c)` and the residual `r`: `x` moves
/// by `-J^-1 r`, each entry kept inside `[lo, hi]`, and `dx` holds the move taken (after the
/// clipping). Returns the largest `|dx|` and whether a bound clipped any entry, or `None` when
/// `J^-1 r` is not finite (see [`solve`]).
///
/// The move is applied in the back substitution's sweep, whose serial multiply-add chain leaves
/// room for it (one pass over the rows instead of two).
#[inline]
pub fn newton_step(
    (a, b, c): (&[f64], &[f64], &[f64]),
    r: &[f64],
    (lo, hi): (f64, f64),
    x: &mut [f64],
    dx: &mut [f64],
    cp: &mut [f64],
) -> Option<(f64, bool)> {
    eliminate(a, b, c, r, dx, cp);
    // comparisons written out (one instruction each; `f64::max` and `clamp` add the handling of
    // NaN), with a sum of the solution to catch a NaN or infinity instead
    let (mut next, mut largest, mut sum) = (0.0f64, 0.0f64, 0.0f64);
    let mut clipped = false;
    for ((d, x), cp) in dx.iter_mut().zip(x.iter_mut()).zip(cp.iter()).rev() {
        next = *d - cp * next;
        sum += next;
        let free = *x - next;
        let mut new = if free < lo { lo } else { free };
        new = if new > hi { hi } else { new };
        clipped |= new != free;
        *d = new - *x;
        *x = new;
        let moved = d.abs();
        largest = if moved > largest { moved } else { largest };
    }
    sum.is_finite().then_some((largest, clipped))
}

/// The forward sweep: `cp` the normalised upper diagonal, `x` the eliminated right-hand side.
#[inline]
fn eliminate(a: &[f64], b: &[f64], c: &[f64], r: &[f64], x: &mut [f64], cp: &mut [f64]) {
    let (mut cprev, mut xprev) = (0.0, 0.0);
    // a_0 multiplies the zeros it starts from, so the first row needs no case of its own
    let rows = a.iter().zip(b).zip(c).zip(r);
    for ((((a, b), c), r), (x, cp)) in rows.zip(x.iter_mut().zip(cp.iter_mut())) {
        let den = b - a * cprev;
        cprev = c / den;
        xprev = (r - a * xprev) / den;
        *cp = cprev;
        *x = xprev;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{DMatrix, DVector};

    fn lcg(seed: &mut u64) -> f64 {
        *seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        ((*seed >> 11) as f64 / (1u64 << 53) as f64) - 0.5
    }

    #[test]
    fn matches_a_dense_lu_on_random_diagonally_dominant_systems() {
        let mut seed = 11u64;
        for m in [1usize, 2, 3, 5, 13, 40, 161] {
            for _ in 0..20 {
                let mut a: Vec<f64> = (0..m).map(|_| 4.0 * lcg(&mut seed)).collect();
                let mut c: Vec<f64> = (0..m).map(|_| 4.0 * lcg(&mut seed)).collect();
                // the ends the solve ignores hold values that must not leak into it
                a[0] = 1e3;
                c[m - 1] = -1e3;
                let b: Vec<f64> = (0..m)
                    .map(|i| {
                        let off =
                            if i > 0 { a[i].abs() } else { 0.0 } + if i + 1 < m { c[i].abs() } else { 0.0 };
                        let s = if lcg(&mut seed) < 0.0 { -1.0 } else { 1.0 };
                        s * (off + 0.1 + lcg(&mut seed).abs())
                    })
                    .collect();
                let r: Vec<f64> = (0..m).map(|_| lcg(&mut seed)).collect();
                let dense = DMatrix::from_fn(m, m, |i, j| match j as isize - i as isize {
                    0 => b[i],
                    -1 => a[i],
                    1 => c[i],
                    _ => 0.0,
                });
                let want = dense.clone().lu().solve(&DVector::from_vec(r.clone())).unwrap();
                let (mut x, mut cp) = (vec![0.0; m], vec![f64::NAN; m]);
                assert!(solve(&a, &b, &c, &r, &mut x, &mut cp));
                let scale = want.amax().max(1.0);
                for i in 0..m {
                    assert!(
                        (x[i] - want[i]).abs() <= 1e-13 * scale,
                        "m {m}, row {i}: {} vs {}",
                        x[i],
                        want[i]
                    );
                }
                // and the residual of the system itself
                let res = &dense * DVector::from_vec(x) - DVector::from_vec(r);
                assert!(res.amax() < 1e-13, "m {m}: residual {}", res.amax());
            }
        }
    }

    #[test]
    fn a_newton_step_moves_by_the_solution_within_the_bounds() {
        let mut seed = 3u64;
        let m = 17;
        let a: Vec<f64> = (0..m).map(|_| lcg(&mut seed)).collect();
        let c: Vec<f64> = (0..m).map(|_| lcg(&mut seed)).collect();
        let b: Vec<f64> = (0..m).map(|i| -(a[i].abs() + c[i].abs() + 1.0)).collect();
        let r: Vec<f64> = (0..m).map(|_| 0.1 * lcg(&mut seed)).collect();
        let (mut want, mut cp) = (vec![0.0; m], vec![0.0; m]);
        assert!(solve(&a, &b, &c, &r, &mut want, &mut cp));
        let x0: Vec<f64> = (0..m).map(|i| if i == 4 { 0.0 } else { 0.5 + 0.3 * lcg(&mut seed) }).collect();
        let (mut x, mut dx) = (x0.clone(), vec![0.0; m]);
        // the bound binds on one row at least: the one started at 0 with a move below it
        assert!(want[4] != 0.0);
        let (largest, clipped) = newton_step((&a, &b, &c), &r, (0.0, 1.0), &mut x, &mut dx, &mut cp).unwrap();
        assert!(clipped);
        let mut most: f64 = 0.0;
        for i in 0..m {
            let free = x0[i] - want[i];
            assert_eq!(x[i], free.clamp(0.0, 1.0), "row {i}");
            assert_eq!(dx[i], x[i] - x0[i], "row {i}");
            most = most.max(dx[i].abs());
        }
        assert_eq!(largest, most);
        // inside the bounds nothing is clipped
        let mut x: Vec<f64> = want.iter().map(|v| 0.5 + v).collect();
        let (_, clipped) = newton_step((&a, &b, &c), &r, (0.0, 1.0), &mut x, &mut dx, &mut cp).unwrap();
        assert!(!clipped);
        for (i, v) in x.iter().enumerate() {
            assert!((v - 0.5).abs() < 1e-15, "row {i}");
        }
        let mut x = x0.clone();
        let nan = vec![f64::NAN; m];
        assert!(newton_step((&a, &nan, &c), &r, (0.0, 1.0), &mut x, &mut dx, &mut cp).is_none());
    }

    #[test]
    fn a_zero_or_non_finite_pivot_is_reported() {
        let (mut x, mut cp) = (vec![0.0; 3], vec![0.0; 3]);
        // the second pivot is 1 - 1 * 1 = 0
        assert!(!solve(&[0.0, 1.0, 1.0], &[1.0, 1.0, 2.0], &[1.0, 1.0, 0.0], &[1.0; 3], &mut x, &mut cp));
        assert!(!solve(
            &[0.0, 1.0, 1.0],
            &[1.0, f64::NAN, 2.0],
            &[0.5, 0.5, 0.0],
            &[1.0; 3],
            &mut x,
            &mut cp
        ));
        assert!(solve(&[0.0, 1.0, 1.0], &[3.0, 3.0, 3.0], &[1.0, 1.0, 0.0], &[1.0; 3], &mut x, &mut cp));
    }
}
