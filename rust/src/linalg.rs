//! Small dense kernels of the per-step loops that nalgebra does not offer without allocating:
//! a dot product with a fixed summation order, and an LU factorisation with partial pivoting in
//! caller-owned buffers (nalgebra's `LU::new` takes its matrix by value and allocates its
//! permutation, once per factorisation; the descriptor plant refactors at every step whose
//! inputs changed). The LU is checked against nalgebra's in the tests below.

/// `a . b` over the common length, with four independent accumulators (so the additions do not
/// wait on each other and the compiler can vectorise); the order of summation is fixed, so the
/// result is deterministic.
#[inline]
pub fn dot(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len().min(b.len());
    let (a, b) = (&a[..n], &b[..n]);
    let mut acc = [0.0f64; 4];
    let mut ca = a.chunks_exact(4);
    let mut cb = b.chunks_exact(4);
    for (x, y) in (&mut ca).zip(&mut cb) {
        acc[0] += x[0] * y[0];
        acc[1] += x[1] * y[1];
        acc[2] += x[2] * y[2];
        acc[3] += x[3] * y[3];
    }
    let mut tail = 0.0;
    for (x, y) in ca.remainder().iter().zip(cb.remainder()) {
        tail += x * y;
    }
    (acc[0] + acc[1]) + (acc[2] + acc[3]) + tail
}

/// LU factorisation with partial pivoting of the `m x m` row-major `a`, in place (unit lower
/// factor below the diagonal, rows swapped as recorded in `piv`). Returns `false` when a pivot is
/// (numerically) zero: the matrix is singular.
pub fn lu_factor(a: &mut [f64], piv: &mut [usize], m: usize) -> bool {
    let scale = a.iter().fold(0.0f64, |s, v| s.max(v.abs()));
    for k in 0..m {
        let (mut best, mut p) = (a[k * m + k].abs(), k);
        for i in k + 1..m {
            if a[i * m + k].abs() > best {
                best = a[i * m + k].abs();
                p = i;
            }
        }
        if best <= 1e-13 * scale || !best.is_finite() {
            return false;
        }
        piv[k] = p;
        if p != k {
            for c in 0..m {
                a.swap(k * m + c, p * m + c);
            }
        }
        let d = a[k * m + k];
        for i in k + 1..m {
            let f = a[i * m + k] / d;
            a[i * m + k] = f;
            for c in k + 1..m {
                a[i * m + c] -= f * a[k * m + c];
            }
        }
    }
    true
}

/// Solves `A z = rhs` in place with the factors of [`lu_factor`].
pub fn lu_solve(a: &[f64], piv: &[usize], m: usize, rhs: &mut [f64]) {
    for (k, &p) in piv.iter().enumerate().take(m) {
        rhs.swap(k, p);
    }
    for k in 0..m {
        let s = dot(&a[k * m..k * m + k], &rhs[..k]);
        rhs[k] -= s;
    }
    for k in (0..m).rev() {
        let s = dot(&a[k * m + k + 1..(k + 1) * m], &rhs[k + 1..m]);
        rhs[k] = (rhs[k] - s) / a[k * m + k];
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dot_matches_the_plain_sum() {
        for n in 0..11 {
            let a: Vec<f64> = (0..n).map(|i| 1.0 + i as f64).collect();
            let b: Vec<f64> = (0..n).map(|i| 0.5 * i as f64 - 1.0).collect();
            let plain: f64 = a.iter().zip(&b).map(|(x, y)| x * y).sum();
            assert!((dot(&a, &b) - plain).abs() < 1e-12, "n = {n}");
        }
    }

    #[test]
    fn lu_solves_a_pivoting_system_as_nalgebra_does() {
        let a0 = vec![0.0, 2.0, 1.0, 1.0, 1.0, 0.0, 3.0, 0.0, 1.0];
        let mut a = a0.clone();
        let mut piv = vec![0; 3];
        let mut z = vec![5.0, 2.0, 7.0];
        assert!(lu_factor(&mut a, &mut piv, 3));
        lu_solve(&a, &piv, 3, &mut z);
        let na = nalgebra::DMatrix::from_row_slice(3, 3, &a0);
        let zn = na.lu().solve(&nalgebra::DVector::from_column_slice(&[5.0, 2.0, 7.0])).unwrap();
        for i in 0..3 {
            assert!((z[i] - zn[i]).abs() < 1e-12, "{} vs {}", z[i], zn[i]);
        }
        let mut sing = vec![1.0, 2.0, 2.0, 4.0];
        assert!(!lu_factor(&mut sing, &mut piv, 2));
    }
}
