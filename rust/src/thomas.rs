//! Tridiagonal solves by the Thomas algorithm, in O(m) with no allocation: the algebraic trays of
//! a compartment model, whose balances couple each tray only to its two neighbours.
//!
//! The elimination runs from both ends at once and meets in the middle (a twisted
//! factorisation): each sweep is a serial chain of one multiply-add and one division per row, and
//! two independent chains of half the length take about half the time of one (the division's
//! latency, not the number of operations, is the cost of a long block).

/// Solves `a_i x_{i-1} + b_i x_i + c_i x_{i+1} = r_i` (`i = 0..m`; `a_0` and `c_{m-1}` are not
/// used) into `x`, with `cp` and `piv` (m long each) as scratch: they hold the factorisation on
/// return. Returns `false` when the solution is not finite: a zero pivot (the system is singular
/// to the algorithm) or entries that are not finite.
///
/// Elimination without pivoting, stable for the diagonally dominant systems it is used on (the
/// balances' Jacobian on a block of algebraic trays). A zero pivot gives an infinite quotient, and
/// NaN from there on, so one finiteness check of the solution replaces a check per pivot.
#[inline]
pub fn solve(
    a: &[f64],
    b: &[f64],
    c: &[f64],
    r: &[f64],
    x: &mut [f64],
    cp: &mut [f64],
    piv: &mut [f64],
) -> bool {
    let mut sum = 0.0f64;
    twisted((a, b, c), r, x, cp, piv, |_, v, slot| {
        sum += v;
        *slot = v;
    });
    sum.is_finite()
}

/// What a Newton step gives each entry: `x_i` moves by `-v`, kept inside `[lo, hi]`, the move
/// taken written to the slot; `acc` gathers the sum of the `v` (a NaN or infinity check), the
/// largest move and whether a bound clipped one.
#[inline(always)]
fn mover<'a>(
    x: &'a mut [f64],
    (lo, hi): (f64, f64),
    acc: &'a mut (f64, f64, bool),
) -> impl FnMut(usize, f64, &mut f64) + 'a {
    // comparisons written out (one instruction each; `f64::max` and `clamp` add the handling of
    // NaN), with a sum of the solution to catch a NaN or infinity instead
    move |i, v, slot| {
        acc.0 += v;
        let old = x[i];
        let free = old - v;
        let mut new = if free < lo { lo } else { free };
        new = if new > hi { hi } else { new };
        acc.2 |= new != free;
        *slot = new - old;
        x[i] = new;
        let moved = slot.abs();
        acc.1 = if moved > acc.1 { moved } else { acc.1 };
    }
}

/// A Newton step on `x` for the tridiagonal Jacobian `(a, b, c)` and the residual `r`: `x` moves
/// by `-J^-1 r`, each entry kept inside `[lo, hi]`, and `dx` holds the move taken (after the
/// clipping). Returns the largest `|dx|` and whether a bound clipped any entry, or `None` when
/// `J^-1 r` is not finite (see [`solve`]). `cp` and `piv` hold the factorisation on return (for
/// [`chord_step`]).
///
/// The move is applied in the back substitution's sweeps, whose serial multiply-add chains leave
/// room for it (one pass over the rows instead of two).
#[inline]
pub fn newton_step(
    jac: (&[f64], &[f64], &[f64]),
    r: &[f64],
    bounds: (f64, f64),
    x: &mut [f64],
    dx: &mut [f64],
    (cp, piv): (&mut [f64], &mut [f64]),
) -> Option<(f64, bool)> {
    let mut acc = (0.0f64, 0.0f64, false);
    twisted(jac, r, dx, cp, piv, mover(x, bounds, &mut acc));
    acc.0.is_finite().then_some((acc.1, acc.2))
}

/// A chord step: [`newton_step`] with the factorisation `(cp, piv)` that an earlier
/// [`newton_step`] (or [`solve`]) left for a Jacobian of the off-diagonals `(a, c)`, the residual
/// `r` new. No division: the sweeps are a multiply-add and a multiplication per row.
#[inline]
pub fn chord_step(
    (a, c): (&[f64], &[f64]),
    (cp, piv): (&[f64], &[f64]),
    r: &[f64],
    bounds: (f64, f64),
    x: &mut [f64],
    dx: &mut [f64],
) -> Option<(f64, bool)> {
    let mut acc = (0.0f64, 0.0f64, false);
    resweep((a, c), (cp, piv), r, dx, mover(x, bounds, &mut acc));
    acc.0.is_finite().then_some((acc.1, acc.2))
}

/// The twisted elimination: rows `0..k` eliminated downwards (`cp` their normalised upper
/// diagonal), rows `k+1..m` upwards (`cp` their normalised lower diagonal), the two sweeps in one
/// loop; row `k` solved from both; then the substitution outwards from `k`, both ways in one loop.
/// `piv` receives the inverse of each row's pivot, so that `(cp, piv)` is the factorisation
/// [`chord_step`] solves with again. `emit(i, x_i, &mut w[i])` receives each entry of the solution
/// once (`w` holds the eliminated right-hand side until then: the callback writes what it keeps
/// there).
#[inline(always)]
fn twisted(
    (a, b, c): (&[f64], &[f64], &[f64]),
    r: &[f64],
    w: &mut [f64],
    cp: &mut [f64],
    piv: &mut [f64],
    emit: impl FnMut(usize, f64, &mut f64),
) {
    let m = b.len();
    if m == 0 {
        return;
    }
    let (a, c, r, w, cp, piv) = (&a[..m], &c[..m], &r[..m], &mut w[..m], &mut cp[..m], &mut piv[..m]);
    // rows above k: 0..k; below: k+1..m (as many or one more)
    let k = (m - 1) / 2;
    let (mut cu, mut wu) = (0.0, 0.0); // downward sweep: normalised upper diagonal, right-hand side
    let (mut al, mut wl) = (0.0, 0.0); // upward sweep: normalised lower diagonal, right-hand side
    for j in 0..k {
        let i = j;
        (cu, wu, piv[i]) = eliminate(a[i], b[i], c[i], r[i], cu, wu);
        cp[i] = cu;
        w[i] = wu;
        let i = m - 1 - j;
        (al, wl, piv[i]) = eliminate(c[i], b[i], a[i], r[i], al, wl);
        cp[i] = al;
        w[i] = wl;
    }
    if m - 1 - k > k {
        // the one row more below
        let i = k + 1;
        (al, wl, piv[i]) = eliminate(c[i], b[i], a[i], r[i], al, wl);
        cp[i] = al;
        w[i] = wl;
    }
    // row k: a_k x_{k-1} + b_k x_k + c_k x_{k+1} = r_k with x_{k-1} = wu - cu x_k (when k > 0)
    // and x_{k+1} = wl - al x_k (when k + 1 < m): the zeros the sweeps start from cover the ends
    let inv = 1.0 / (b[k] - a[k] * cu - c[k] * al);
    piv[k] = inv;
    let xk = (r[k] - a[k] * wu - c[k] * wl) * inv;
    substitute(k, xk, w, cp, emit);
}

/// One row of a sweep: the row `prev x_prev + diag x + next x_next = r` with `x_prev = w_prev -
/// m_prev x` from the row before gives `x = w - m x_next`; returns `(m, w, 1 / pivot)`. The
/// multiplier's division is the serial chain; the inverse pivot, divided beside it, takes the
/// right-hand side's division off the chain (and is what a chord step reuses).
#[inline(always)]
fn eliminate(prev: f64, diag: f64, next: f64, r: f64, m_prev: f64, w_prev: f64) -> (f64, f64, f64) {
    let den = diag - prev * m_prev;
    let inv = 1.0 / den;
    (next / den, (r - prev * w_prev) * inv, inv)
}

/// The substitution outwards from row `k` (solved: `xk`), both ways in one loop.
#[inline(always)]
fn substitute(k: usize, xk: f64, w: &mut [f64], cp: &[f64], mut emit: impl FnMut(usize, f64, &mut f64)) {
    let m = w.len();
    emit(k, xk, &mut w[k]);
    let (mut up, mut down) = (xk, xk);
    for j in 1..=k {
        let i = k - j;
        up = w[i] - cp[i] * up;
        emit(i, up, &mut w[i]);
        let i = k + j;
        down = w[i] - cp[i] * down;
        emit(i, down, &mut w[i]);
    }
    if m - 1 - k > k {
        let i = m - 1;
        down = w[i] - cp[i] * down;
        emit(i, down, &mut w[i]);
    }
}

/// The twisted elimination's forward sweeps again with the factorisation `(cp, piv)` of an
/// earlier [`twisted`] call on a system of the same off-diagonals `(a, c)`: a multiply-add and a
/// multiplication per row, no division.
#[inline(always)]
fn resweep(
    (a, c): (&[f64], &[f64]),
    (cp, piv): (&[f64], &[f64]),
    r: &[f64],
    w: &mut [f64],
    emit: impl FnMut(usize, f64, &mut f64),
) {
    let m = piv.len();
    if m == 0 {
        return;
    }
    let (a, c, r, w, cp) = (&a[..m], &c[..m], &r[..m], &mut w[..m], &cp[..m]);
    let k = (m - 1) / 2;
    let (mut wu, mut wl) = (0.0, 0.0);
    for j in 0..k {
        let i = j;
        wu = (r[i] - a[i] * wu) * piv[i];
        w[i] = wu;
        let i = m - 1 - j;
        wl = (r[i] - c[i] * wl) * piv[i];
        w[i] = wl;
    }
    if m - 1 - k > k {
        let i = k + 1;
        wl = (r[i] - c[i] * wl) * piv[i];
        w[i] = wl;
    }
    // row k's inverse pivot holds the sweeps' multipliers next to it
    let xk = (r[k] - a[k] * wu - c[k] * wl) * piv[k];
    substitute(k, xk, w, cp, emit);
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testing::lcg;
    use nalgebra::{DMatrix, DVector};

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
                let (mut x, mut cp, mut piv) = (vec![0.0; m], vec![f64::NAN; m], vec![f64::NAN; m]);
                assert!(solve(&a, &b, &c, &r, &mut x, &mut cp, &mut piv));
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
        let (mut want, mut cp, mut piv) = (vec![0.0; m], vec![0.0; m], vec![0.0; m]);
        assert!(solve(&a, &b, &c, &r, &mut want, &mut cp, &mut piv));
        let x0: Vec<f64> = (0..m).map(|i| if i == 4 { 0.0 } else { 0.5 + 0.3 * lcg(&mut seed) }).collect();
        let (mut x, mut dx) = (x0.clone(), vec![0.0; m]);
        // the bound binds on one row at least: the one started at 0 with a move below it
        assert!(want[4] != 0.0);
        let (largest, clipped) =
            newton_step((&a, &b, &c), &r, (0.0, 1.0), &mut x, &mut dx, (&mut cp, &mut piv)).unwrap();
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
        let (_, clipped) =
            newton_step((&a, &b, &c), &r, (0.0, 1.0), &mut x, &mut dx, (&mut cp, &mut piv)).unwrap();
        assert!(!clipped);
        for (i, v) in x.iter().enumerate() {
            assert!((v - 0.5).abs() < 1e-15, "row {i}");
        }
        let mut x = x0.clone();
        let nan = vec![f64::NAN; m];
        assert!(newton_step((&a, &nan, &c), &r, (0.0, 1.0), &mut x, &mut dx, (&mut cp, &mut piv)).is_none());
    }

    #[test]
    fn a_zero_or_non_finite_pivot_is_reported() {
        let (mut x, mut cp, mut piv) = (vec![0.0; 3], vec![0.0; 3], vec![0.0; 3]);
        // singular: [1 1 0; 1 2 1; 0 1 1] (the middle pivot is 2 - 1 - 1 = 0)
        assert!(!solve(
            &[0.0, 1.0, 1.0],
            &[1.0, 2.0, 1.0],
            &[1.0, 1.0, 0.0],
            &[1.0; 3],
            &mut x,
            &mut cp,
            &mut piv
        ));
        // a zero pivot of the downward sweep (its second, 1 - 1 * 1), the matrix itself regular
        let (mut x5, mut cp5, mut piv5) = (vec![0.0; 5], vec![0.0; 5], vec![0.0; 5]);
        let (a5, b5, c5) = ([0.0, 1.0, 1.0, 1.0, 1.0], [1.0, 1.0, 3.0, 3.0, 3.0], [1.0, 1.0, 1.0, 1.0, 0.0]);
        assert!(!solve(&a5, &b5, &c5, &[1.0; 5], &mut x5, &mut cp5, &mut piv5));
        assert!(!solve(
            &[0.0, 1.0, 1.0],
            &[1.0, f64::NAN, 2.0],
            &[0.5, 0.5, 0.0],
            &[1.0; 3],
            &mut x,
            &mut cp,
            &mut piv
        ));
        assert!(solve(
            &[0.0, 1.0, 1.0],
            &[3.0, 3.0, 3.0],
            &[1.0, 1.0, 0.0],
            &[1.0; 3],
            &mut x,
            &mut cp,
            &mut piv
        ));
    }

    #[test]
    fn a_chord_step_solves_with_the_last_factorisation() {
        let mut seed = 5u64;
        for m in [1usize, 2, 3, 4, 9, 40] {
            let a: Vec<f64> = (0..m).map(|_| lcg(&mut seed)).collect();
            let c: Vec<f64> = (0..m).map(|_| lcg(&mut seed)).collect();
            let b: Vec<f64> = (0..m).map(|i| -(a[i].abs() + c[i].abs() + 1.0)).collect();
            let r1: Vec<f64> = (0..m).map(|_| 0.1 * lcg(&mut seed)).collect();
            let r2: Vec<f64> = (0..m).map(|_| 0.1 * lcg(&mut seed)).collect();
            let (mut cp, mut piv) = (vec![f64::NAN; m], vec![f64::NAN; m]);
            let (mut x, mut dx) = (vec![0.5; m], vec![0.0; m]);
            newton_step((&a, &b, &c), &r1, (0.0, 1.0), &mut x, &mut dx, (&mut cp, &mut piv)).unwrap();
            let x1 = x.clone();
            let (largest, clipped) =
                chord_step((&a, &c), (&cp, &piv), &r2, (0.0, 1.0), &mut x, &mut dx).unwrap();
            assert!(!clipped);
            // the same move as a fresh solve of J dx = r2
            let (mut want, mut cp2, mut piv2) = (vec![0.0; m], vec![0.0; m], vec![0.0; m]);
            assert!(solve(&a, &b, &c, &r2, &mut want, &mut cp2, &mut piv2));
            let mut most: f64 = 0.0;
            for i in 0..m {
                assert!((x[i] - (x1[i] - want[i])).abs() < 1e-15, "m {m}, row {i}");
                assert_eq!(dx[i], x[i] - x1[i]);
                most = most.max(dx[i].abs());
            }
            assert_eq!(largest, most);
            let nan = vec![f64::NAN; m];
            assert!(chord_step((&a, &c), (&cp, &piv), &nan, (0.0, 1.0), &mut x, &mut dx).is_none());
        }
    }
}
