//! Linear (polytopic) descriptor plants `E x' = sum_i w_i (A_i x + B_i u + R_i d + k_i)`,
//! integrated in SVD coordinates (the output `y = C x` is the closed loop's business).
//!
//! With `E = U_s S V^T` and `xi = V^T x`, the equations `U_s^T (...)` split into `r = rank E`
//! differential rows `s_j xi1_j' = (A~ xi + b~)_j` and `n - r` algebraic rows
//! `0 = A~21 xi1 + A~22 xi2 + b~2`. The algebraic coordinates are solved exactly at every stage
//! (index 1 means `A~22` is invertible) by an LU factorisation in preallocated buffers.

use crate::error::{Error, Result};
use crate::linalg::dot;

#[derive(Debug, Clone, PartialEq)]
pub struct DescriptorPlant {
    n: usize,
    r: usize,
    nu: usize,
    l: usize,
    j: usize,
    at: Vec<f64>,
    bt: Vec<f64>,
    rt: Vec<f64>,
    kt: Vec<f64>,
    sr: Vec<f64>,
    v: Vec<f64>,
}

/// Scratch space: blended matrices and the LU of the algebraic block, kept while the weights
/// and inputs stay the same (they are held over a step, so the four RK4 stages share them).
#[derive(Debug, Clone)]
pub struct DescriptorWork {
    a: Vec<f64>,
    b: Vec<f64>,
    lu: Vec<f64>,
    piv: Vec<usize>,
    /// `[weights; u; d]` of the blend in `a`, `b`, `lu` (valid when `cached`).
    key: Vec<f64>,
    cached: bool,
    pub xi: Vec<f64>,
}

/// Sizes of a [`DescriptorPlant`]: `n` states, `r = rank E`, `nu` inputs, `l` unknown inputs,
/// `j` vertices.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PlantShape {
    pub n: usize,
    pub r: usize,
    pub nu: usize,
    pub l: usize,
    pub j: usize,
}

impl DescriptorPlant {
    /// Transformed stacks (row-major, leading axis = vertex): `at = U_s^T A_i V (j,n,n)`,
    /// `bt (j,n,nu)`, `rt (j,n,l)`, `kt (j,n)`, the nonzero singular values `sr (r)`, `v = V (n,n)`
    /// (`x = V xi`).
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        s: PlantShape,
        at: &[f64],
        bt: &[f64],
        rt: &[f64],
        kt: &[f64],
        sr: &[f64],
        v: &[f64],
    ) -> Result<Self> {
        let PlantShape { n, r, nu, l, j } = s;
        if n == 0 || j == 0 || r > n {
            return Err(Error::invalid("plant", "n >= 1 states, 1 <= J vertices and rank E <= n"));
        }
        let sizes = [
            ("A", at.len(), j * n * n),
            ("B", bt.len(), j * n * nu),
            ("R", rt.len(), j * n * l),
            ("k", kt.len(), j * n),
            ("singular values of E", sr.len(), r),
            ("V", v.len(), n * n),
        ];
        for (name, got, want) in sizes {
            if got != want {
                return Err(Error::invalid(name, format!("{want} values, got {got}")));
            }
        }
        for (name, x) in [("A", at), ("B", bt), ("R", rt), ("k", kt), ("V", v), ("E", sr)] {
            crate::error::check_finite(name, x)?;
        }
        if sr.iter().any(|&x| x <= 0.0) {
            return Err(Error::invalid("E", "positive nonzero singular values"));
        }
        Ok(DescriptorPlant {
            n,
            r,
            nu,
            l,
            j,
            at: at.to_vec(),
            bt: bt.to_vec(),
            rt: rt.to_vec(),
            kt: kt.to_vec(),
            sr: sr.to_vec(),
            v: v.to_vec(),
        })
    }

    pub fn shape(&self) -> PlantShape {
        PlantShape { n: self.n, r: self.r, nu: self.nu, l: self.l, j: self.j }
    }

    pub fn work(&self) -> DescriptorWork {
        let m = self.n - self.r;
        DescriptorWork {
            a: vec![0.0; self.n * self.n],
            b: vec![0.0; self.n],
            lu: vec![0.0; m * m],
            piv: vec![0; m],
            key: vec![0.0; self.j + self.nu + self.l],
            cached: false,
            xi: vec![0.0; self.n],
        }
    }

    /// Blends the vertices with weights `wt` into `w.a`, `w.b` and solves the algebraic
    /// coordinates for `xi1`: on return `w.xi = [xi1; xi2]`.
    fn solve(&self, xi1: &[f64], u: &[f64], d: &[f64], wt: &[f64], w: &mut DescriptorWork) -> Result<()> {
        let (n, r, nu, l, j) = (self.n, self.r, self.nu, self.l, self.j);
        let m = n - r;
        let same = w.cached && w.key[..j] == *wt && w.key[j..j + nu] == *u && w.key[j + nu..] == *d;
        if !same {
            w.cached = false;
            w.a.fill(0.0);
            w.b.fill(0.0);
            for (i, &wi) in wt.iter().enumerate() {
                if wi == 0.0 {
                    continue;
                }
                for (a, b) in w.a.iter_mut().zip(&self.at[i * n * n..(i + 1) * n * n]) {
                    *a += wi * b;
                }
                for row in 0..n {
                    let bu = &self.bt[(i * n + row) * nu..(i * n + row + 1) * nu];
                    let rd = &self.rt[(i * n + row) * l..(i * n + row + 1) * l];
                    w.b[row] += wi * (dot(bu, u) + dot(rd, d) + self.kt[i * n + row]);
                }
            }
            for q in 0..m {
                w.lu[q * m..(q + 1) * m].copy_from_slice(&w.a[(r + q) * n + r..(r + q + 1) * n]);
            }
            lu_factor(&mut w.lu, &mut w.piv, m)?;
            w.key[..j].copy_from_slice(wt);
            w.key[j..j + nu].copy_from_slice(u);
            w.key[j + nu..].copy_from_slice(d);
            w.cached = true;
        }
        w.xi[..r].copy_from_slice(xi1);
        // A22 xi2 = -(A21 xi1 + b2)
        for q in 0..m {
            let row = &w.a[(r + q) * n..(r + q + 1) * n];
            w.xi[r + q] = -(dot(&row[..r], xi1) + w.b[r + q]);
        }
        lu_solve(&w.lu, &w.piv, m, &mut w.xi[r..]);
        Ok(())
    }

    /// `dxi1 = (A~ xi + b~)[..r] / s` with the algebraic part solved (left in `w.xi`).
    #[inline]
    pub fn rhs(
        &self,
        xi1: &[f64],
        u: &[f64],
        d: &[f64],
        wt: &[f64],
        w: &mut DescriptorWork,
        dxi1: &mut [f64],
    ) -> Result<()> {
        self.solve(xi1, u, d, wt, w)?;
        let n = self.n;
        for (q, out) in dxi1.iter_mut().enumerate() {
            let row = &w.a[q * n..(q + 1) * n];
            *out = (dot(row, &w.xi) + w.b[q]) / self.sr[q];
        }
        Ok(())
    }

    /// The full state `x = V xi` of the last [`DescriptorPlant::rhs`] call (held in `w.xi`).
    #[inline]
    pub fn state_of(&self, w: &DescriptorWork, x: &mut [f64]) {
        let n = self.n;
        for (row, xr) in x.iter_mut().enumerate() {
            *xr = dot(&self.v[row * n..(row + 1) * n], &w.xi);
        }
    }

    pub fn n_differential(&self) -> usize {
        self.r
    }

    pub fn n_states(&self) -> usize {
        self.n
    }

    /// `xi1 = (V^T x)[..r]`: the differential coordinates of a full state.
    pub fn differential_coordinates(&self, x: &[f64]) -> Vec<f64> {
        let n = self.n;
        (0..self.r).map(|q| (0..n).map(|row| self.v[row * n + q] * x[row]).sum()).collect()
    }
}

/// `y = C x` for a row-major `C` of `y.len() x n`.
#[inline]
pub fn output(c: &[f64], n: usize, x: &[f64], y: &mut [f64]) {
    for (k, yk) in y.iter_mut().enumerate() {
        *yk = dot(&c[k * n..(k + 1) * n], x);
    }
}

/// LU factorisation with partial pivoting of the `m x m` row-major `a`, in place (unit lower
/// factor below the diagonal, rows swapped as recorded in `piv`). A (numerically) zero pivot
/// means the algebraic block is singular: the plant is not of index 1 there.
fn lu_factor(a: &mut [f64], piv: &mut [usize], m: usize) -> Result<()> {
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
            return Err(Error::NoConvergence {
                what: "algebraic solve of the descriptor plant".into(),
                detail: "the algebraic block A22 is singular at this point: the plant is not of index 1"
                    .into(),
            });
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
    Ok(())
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lu_solves_a_pivoting_system() {
        let mut a = vec![0.0, 2.0, 1.0, 1.0, 1.0, 0.0, 3.0, 0.0, 1.0];
        let a0 = a.clone();
        let mut piv = vec![0; 3];
        let mut z = vec![5.0, 2.0, 7.0];
        let rhs = z.clone();
        lu_factor(&mut a, &mut piv, 3).unwrap();
        lu_solve(&a, &piv, 3, &mut z);
        for i in 0..3 {
            let s: f64 = (0..3).map(|c| a0[i * 3 + c] * z[c]).sum();
            assert!((s - rhs[i]).abs() < 1e-12);
        }
        let mut sing = vec![1.0, 2.0, 2.0, 4.0];
        assert!(lu_factor(&mut sing, &mut piv, 2).is_err());
    }

    #[test]
    fn index_one_plant_solves_its_algebraic_equation() {
        // x1' = -x1 + x2, 0 = x1 - 2 x2 + u  (E = diag(1, 0), V = I)
        let s = PlantShape { n: 2, r: 1, nu: 1, l: 0, j: 1 };
        let plant = DescriptorPlant::new(
            s,
            &[-1.0, 1.0, 1.0, -2.0],
            &[0.0, 1.0],
            &[],
            &[0.0, 0.0],
            &[1.0],
            &[1.0, 0.0, 0.0, 1.0],
        )
        .unwrap();
        let mut w = plant.work();
        let mut dx = [0.0];
        plant.rhs(&[0.4], &[1.0], &[], &[1.0], &mut w, &mut dx).unwrap();
        let x2 = (0.4 + 1.0) / 2.0;
        assert!((dx[0] - (-0.4 + x2)).abs() < 1e-15);
    }
}
