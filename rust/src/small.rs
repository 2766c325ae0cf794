//! Small dense kernels of the linear plants and the PI observer: the per-stage affine product
//! `out = b + A x` on nalgebra's column-major storage (a kernel of fixed row count up to 8 rows),
//! and the solve of a small algebraic block by an LU on the stack (nalgebra's fixed-size `SMatrix`
//! for blocks up to 8 x 8, its dynamic LU above).
//!
//! The plant and the observer form their matrices once per change of the scheduling weights or
//! inputs (held over a step, so the four RK4 stages share them); what runs at every stage is the
//! affine product, which on these sizes (a few rows) costs less as column `axpy`s of a known
//! length than through nalgebra's `gemv` or a loop of run-time length (their checks, dispatch and
//! remainder loops cost more than the arithmetic: callgrind on the `paper_loop` example).

use nalgebra::{DMatrix, DMatrixView, SMatrix};

/// The most rows of an affine product with a kernel of its own size (the rows unrolled, the
/// accumulators in registers); more rows take the generic loop.
pub const MAX_FIXED_ROWS: usize = 8;

/// `out = b + A x + B y` for the column-major `A`, `B` with `out.len()` rows (`x.len()` and
/// `y.len()` columns): one `axpy` per column (independent additions, which vectorise), by a kernel
/// of the row count for up to [`MAX_FIXED_ROWS`] rows (a match on the rows per call, a
/// well-predicted branch) and a generic loop above.
#[inline]
pub fn affine_columns2(a: &[f64], x: &[f64], bm: &[f64], y: &[f64], b: &[f64], out: &mut [f64]) {
    debug_assert!(a.len() == out.len() * x.len() && bm.len() == out.len() * y.len() && b.len() == out.len());
    match out.len() {
        0 => {}
        1 => fixed::<1>(a, x, bm, y, b, out),
        2 => fixed::<2>(a, x, bm, y, b, out),
        3 => fixed::<3>(a, x, bm, y, b, out),
        4 => fixed::<4>(a, x, bm, y, b, out),
        5 => fixed::<5>(a, x, bm, y, b, out),
        6 => fixed::<6>(a, x, bm, y, b, out),
        7 => fixed::<7>(a, x, bm, y, b, out),
        8 => fixed::<8>(a, x, bm, y, b, out),
        _ => generic(a, x, bm, y, b, out),
    }
}

/// `out = b + A x` (column-major `A` with `out.len()` rows): [`affine_columns2`] with one input.
#[inline]
pub fn affine_columns(a: &[f64], x: &[f64], b: &[f64], out: &mut [f64]) {
    affine_columns2(a, x, &[], &[], b, out);
}

/// The kernel of [`affine_columns2`] for `R` rows: the accumulators in an array of fixed size.
#[inline]
fn fixed<const R: usize>(a: &[f64], x: &[f64], bm: &[f64], y: &[f64], b: &[f64], out: &mut [f64]) {
    let mut acc = [0.0; R];
    acc.copy_from_slice(&b[..R]);
    // two loops, not a chained iterator (whose state test per column cost a third of the kernel)
    for (col, &xc) in a.chunks_exact(R).zip(x) {
        for (o, v) in acc.iter_mut().zip(col) {
            *o += xc * v;
        }
    }
    for (col, &yc) in bm.chunks_exact(R).zip(y) {
        for (o, v) in acc.iter_mut().zip(col) {
            *o += yc * v;
        }
    }
    out[..R].copy_from_slice(&acc);
}

/// The kernel of [`affine_columns2`] for any number of rows. The first column is fused with the
/// copy of `b`, so that no call to `memcpy` is made.
fn generic(a: &[f64], x: &[f64], bm: &[f64], y: &[f64], b: &[f64], out: &mut [f64]) {
    let rows = out.len();
    for (o, v) in out.iter_mut().zip(b) {
        *o = *v;
    }
    for (col, &xc) in a.chunks_exact(rows).zip(x) {
        for (o, v) in out.iter_mut().zip(col) {
            *o += xc * v;
        }
    }
    for (col, &yc) in bm.chunks_exact(rows).zip(y) {
        for (o, v) in out.iter_mut().zip(col) {
            *o += yc * v;
        }
    }
}

/// The largest block solved by a fixed-size LU on the stack.
pub const MAX_FIXED: usize = 8;

/// `rhs <- A^{-1} rhs` for the square block `a` (`m x m`, `m` the rows of `rhs`) by LU with
/// partial pivoting; `false` when a pivot is zero (the block is singular). Blocks up to
/// [`MAX_FIXED`] are copied into an `SMatrix` and factorised on the stack (no allocation);
/// larger ones by nalgebra's dynamic LU (one allocation per call, small beside its `m^3`).
pub fn solve_in_place(a: DMatrixView<'_, f64>, rhs: &mut DMatrix<f64>) -> bool {
    debug_assert!(a.nrows() == a.ncols() && a.nrows() == rhs.nrows());
    // the block copied into an `M x M` matrix on the stack; nalgebra's solve takes any right-hand
    // side with M rows, so the dynamic one is solved in place
    macro_rules! fixed {
        ($m:literal) => {
            SMatrix::<f64, $m, $m>::from_fn(|i, j| a[(i, j)]).lu().solve_mut(rhs)
        };
    }
    match a.nrows() {
        0 => true,
        1 => fixed!(1),
        2 => fixed!(2),
        3 => fixed!(3),
        4 => fixed!(4),
        5 => fixed!(5),
        6 => fixed!(6),
        7 => fixed!(7),
        8 => fixed!(8),
        _ => a.clone_owned().lu().solve_mut(rhs),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testing::lcg;
    use nalgebra::DVector;

    #[test]
    fn the_affine_products_equal_nalgebras_gemv() {
        let mut seed = 3u64;
        for rows in 0..MAX_FIXED_ROWS + 3 {
            for cols in 0..MAX_FIXED_ROWS + 3 {
                let a = DMatrix::from_fn(rows, cols, |_, _| lcg(&mut seed));
                let bm = DMatrix::from_fn(rows, 2, |_, _| lcg(&mut seed));
                let x = DVector::from_fn(cols, |_, _| lcg(&mut seed));
                let y = DVector::from_fn(2, |_, _| lcg(&mut seed));
                let b = DVector::from_fn(rows, |_, _| lcg(&mut seed));
                let want = &b + &a * &x;
                let mut out = vec![f64::NAN; rows];
                affine_columns(a.as_slice(), x.as_slice(), b.as_slice(), &mut out);
                assert!(want.iter().zip(&out).all(|(w, o)| (w - o).abs() < 1e-15), "{rows} x {cols}");
                let want2 = &want + &bm * &y;
                affine_columns2(
                    a.as_slice(),
                    x.as_slice(),
                    bm.as_slice(),
                    y.as_slice(),
                    b.as_slice(),
                    &mut out,
                );
                assert!(want2.iter().zip(&out).all(|(w, o)| (w - o).abs() < 1e-15), "{rows} x {cols}");
            }
        }
    }

    #[test]
    fn the_fixed_size_solves_equal_the_dynamic_lu_and_refuse_a_singular_block() {
        let mut seed = 5u64;
        for m in 1..=MAX_FIXED + 2 {
            let a = DMatrix::from_fn(m, m, |i, j| lcg(&mut seed) - if i == j { 2.0 } else { 0.0 });
            let rhs0 = DMatrix::from_fn(m, 3, |_, _| lcg(&mut seed));
            let want = a.clone().lu().solve(&rhs0).unwrap();
            let mut rhs = rhs0.clone();
            assert!(solve_in_place(a.view((0, 0), (m, m)), &mut rhs));
            let err = (&rhs - &want).amax();
            assert!(err < 1e-13, "m = {m}: {err}");
            // and it solves: A z = rhs0 (the residual, independently of nalgebra's own LU)
            assert!((&a * &rhs - &rhs0).amax() < 1e-13, "m = {m}");
            // a block with a zero column is singular
            let mut s = a.clone();
            s.column_mut(m - 1).fill(0.0);
            let mut rhs = rhs0.clone();
            assert!(!solve_in_place(s.view((0, 0), (m, m)), &mut rhs), "m = {m}");
        }
        let mut empty = DMatrix::<f64>::zeros(0, 2);
        assert!(solve_in_place(DMatrix::<f64>::zeros(0, 0).view((0, 0), (0, 0)), &mut empty));
    }
}
