//! Criterion bench that decided the LU of the descriptor plant's algebraic block (refactored at
//! every step whose inputs changed): nalgebra's `LU`, which takes its matrix by value and allocates
//! its permutation (so it gets a fresh copy of the block each time, as the plant gave it), against
//! the hand-written LU in caller-owned buffers that puio used before (kept here only to compare),
//! and the plant's solve today, `puio::small::solve_in_place` (nalgebra's fixed-size LU on the
//! stack up to 8 x 8, its dynamic LU above), on a right-hand side of one column.

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use nalgebra::{DMatrix, DVector};
use std::hint::black_box;

/// `a . b` over the common length, with four independent accumulators (so the additions do not
/// wait on each other and the compiler can vectorise); the order of summation is fixed, so the
/// result is deterministic.
#[inline]
fn dot(a: &[f64], b: &[f64]) -> f64 {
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
fn lu_factor(a: &mut [f64], piv: &mut [usize], m: usize) -> bool {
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
fn lu_solve(a: &[f64], piv: &[usize], m: usize, rhs: &mut [f64]) {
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

fn block(m: usize) -> Vec<f64> {
    let mut seed = 11u64;
    let mut a: Vec<f64> = (0..m * m)
        .map(|_| {
            seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            ((seed >> 11) as f64 / (1u64 << 53) as f64) - 0.5
        })
        .collect();
    for i in 0..m {
        a[i * m + i] -= 3.0;
    }
    a
}

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("algebraic_block_lu");
    for m in [2usize, 8, 39, 158] {
        let a0 = block(m);
        let rhs: Vec<f64> = (0..m).map(|i| 1.0 + i as f64).collect();
        let (mut a, mut piv, mut z) = (a0.clone(), vec![0usize; m], rhs.clone());
        g.bench_with_input(BenchmarkId::new("hand_written", m), &m, |b, _| {
            b.iter(|| {
                a.copy_from_slice(&a0);
                z.copy_from_slice(&rhs);
                assert!(lu_factor(black_box(&mut a), &mut piv, m));
                lu_solve(&a, &piv, m, &mut z);
            })
        });
        let na = DMatrix::from_row_slice(m, m, &a0);
        let mut zn = DVector::from_column_slice(&rhs);
        g.bench_with_input(BenchmarkId::new("nalgebra", m), &m, |b, _| {
            b.iter(|| {
                zn.copy_from_slice(&rhs);
                let lu = black_box(na.clone()).lu();
                assert!(lu.solve_mut(&mut zn));
            })
        });
        let mut zs = DMatrix::from_column_slice(m, 1, &rhs);
        g.bench_with_input(BenchmarkId::new("solve_in_place", m), &m, |b, _| {
            b.iter(|| {
                zs.copy_from_slice(&rhs);
                assert!(puio::small::solve_in_place(black_box(&na).view((0, 0), (m, m)), &mut zs));
            })
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
