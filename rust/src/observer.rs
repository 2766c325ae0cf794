//! The polytopic PI unknown-input observer update (paper eq. (4) with affine terms):
//!
//! ```text
//! z'    = sum_i w_i (N_i z + G_i u + L_i y + H_i dhat + U k_i)
//! xhat  = z + M y
//! dhat' = sum_i w_i Phi_i (y - C xhat)
//! ```
//!
//! The per-vertex matrices are stacked into one block `[N_i G_i L_i H_i U k_i]` per vertex,
//! applied to `v = [z; u; y; dhat; 1]` in one pass. The blocks are stored column by column, so
//! the update is a sequence of `axpy`s (`dz += (w_i v_c) * column_c`) whose additions are
//! independent of each other; that vectorises, where row-wise dot products of this short length
//! would wait on each addition.

use crate::error::{Error, Result};
use crate::linalg::dot;

#[derive(Debug, Clone, PartialEq)]
pub struct PiObserver {
    n: usize,
    nu: usize,
    p: usize,
    l: usize,
    j: usize,
    /// `j` blocks of `n x width` with `width = n + nu + p + l + 1`, each stored column-major
    /// (`width` columns of `n`).
    blocks: Vec<f64>,
    /// `j` blocks of `l x p`, each stored column-major (`p` columns of `l`).
    phi: Vec<f64>,
    /// `p x n`.
    c: Vec<f64>,
    /// `n x p`.
    m: Vec<f64>,
}

/// Scratch space of the observer update: the blended block and `Phi` of the last weights (the
/// weights of a scheduler on `u` are held over a step, so the four RK4 stages reuse the blend).
#[derive(Debug, Clone)]
pub struct ObserverWork {
    v: Vec<f64>,
    innovation: Vec<f64>,
    blend: Vec<f64>,
    phi_blend: Vec<f64>,
    key: Vec<f64>,
    cached: bool,
    pub xhat: Vec<f64>,
}

/// The argument shapes of [`PiObserver::new`]: `n` states, `nu` inputs, `p` outputs,
/// `l` unknown inputs, `j` vertices.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ObserverShape {
    pub n: usize,
    pub nu: usize,
    pub p: usize,
    pub l: usize,
    pub j: usize,
}

impl PiObserver {
    /// Stacks (row-major, leading axis = vertex) `N (j,n,n)`, `G (j,n,nu)`, `L (j,n,p)`,
    /// `H (j,n,l)`, `uk (j,n)` = `U k_i`, `phi (j,l,p)`, `c (p,n)`, `m (n,p)`.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        s: ObserverShape,
        n_mat: &[f64],
        g: &[f64],
        l_mat: &[f64],
        h: &[f64],
        uk: &[f64],
        phi: &[f64],
        c: &[f64],
        m: &[f64],
    ) -> Result<Self> {
        let ObserverShape { n, nu, p, l, j } = s;
        if n == 0 || j == 0 {
            return Err(Error::invalid("observer", "at least one state and one vertex"));
        }
        let sizes = [
            ("N", n_mat.len(), j * n * n),
            ("G", g.len(), j * n * nu),
            ("L", l_mat.len(), j * n * p),
            ("H", h.len(), j * n * l),
            ("U k", uk.len(), j * n),
            ("Phi", phi.len(), j * l * p),
            ("C", c.len(), p * n),
            ("M", m.len(), n * p),
        ];
        for (name, got, want) in sizes {
            if got != want {
                return Err(Error::invalid(name, format!("{want} values, got {got}")));
            }
        }
        for (name, v) in
            [("N", n_mat), ("G", g), ("L", l_mat), ("H", h), ("U k", uk), ("Phi", phi), ("C", c), ("M", m)]
        {
            crate::error::check_finite(name, v)?;
        }
        let width = n + nu + p + l + 1;
        let mut blocks = vec![0.0; j * n * width];
        for i in 0..j {
            let block = &mut blocks[i * n * width..(i + 1) * n * width];
            for r in 0..n {
                let row = i * n + r;
                let mut col = 0;
                for (src, w) in [(n_mat, n), (g, nu), (l_mat, p), (h, l)] {
                    for c in 0..w {
                        block[(col + c) * n + r] = src[row * w + c];
                    }
                    col += w;
                }
                block[col * n + r] = uk[row];
            }
        }
        let mut phi_t = vec![0.0; j * l * p];
        for i in 0..j {
            for r in 0..l {
                for c in 0..p {
                    phi_t[i * l * p + c * l + r] = phi[(i * l + r) * p + c];
                }
            }
        }
        Ok(PiObserver { n, nu, p, l, j, blocks, phi: phi_t, c: c.to_vec(), m: m.to_vec() })
    }

    pub fn shape(&self) -> ObserverShape {
        ObserverShape { n: self.n, nu: self.nu, p: self.p, l: self.l, j: self.j }
    }

    /// Length of the observer state `[z; dhat]`.
    pub fn dim(&self) -> usize {
        self.n + self.l
    }

    pub fn work(&self) -> ObserverWork {
        let width = self.n + self.nu + self.p + self.l + 1;
        ObserverWork {
            v: vec![0.0; width],
            innovation: vec![0.0; self.p],
            blend: vec![0.0; self.n * width],
            phi_blend: vec![0.0; self.l * self.p],
            key: vec![0.0; self.j],
            cached: false,
            xhat: vec![0.0; self.n],
        }
    }

    /// `xhat = z + M y` into `w.xhat`.
    #[inline]
    pub fn estimate(&self, z: &[f64], y: &[f64], w: &mut ObserverWork) {
        for (r, (xh, zr)) in w.xhat.iter_mut().zip(z).enumerate() {
            let mrow = &self.m[r * self.p..(r + 1) * self.p];
            *xh = zr + dot(mrow, y);
        }
    }

    /// The derivative of the observer state `s = [z; dhat]` into `ds`, for weights `wt`, known
    /// input `u` and measurement `y`. Leaves `w.xhat` = `z + M y`.
    #[inline]
    pub fn rhs(&self, wt: &[f64], s: &[f64], u: &[f64], y: &[f64], w: &mut ObserverWork, ds: &mut [f64]) {
        let (n, p, l) = (self.n, self.p, self.l);
        let (z, dhat) = s.split_at(n);
        let (dz, ddhat) = ds.split_at_mut(n);
        let nu = self.nu;
        w.v[..n].copy_from_slice(z);
        w.v[n..n + nu].copy_from_slice(u);
        w.v[n + nu..n + nu + p].copy_from_slice(y);
        w.v[n + nu + p..n + nu + p + l].copy_from_slice(dhat);
        w.v[n + nu + p + l] = 1.0;
        self.estimate(z, y, w);
        for (k, inn) in w.innovation.iter_mut().enumerate() {
            let crow = &self.c[k * n..(k + 1) * n];
            *inn = y[k] - dot(crow, &w.xhat);
        }
        let width = w.v.len();
        if !(w.cached && w.key == *wt) {
            w.blend.fill(0.0);
            w.phi_blend.fill(0.0);
            for (i, &wi) in wt.iter().enumerate() {
                if wi == 0.0 {
                    continue;
                }
                for (b, a) in w.blend.iter_mut().zip(&self.blocks[i * n * width..(i + 1) * n * width]) {
                    *b += wi * a;
                }
                for (b, a) in w.phi_blend.iter_mut().zip(&self.phi[i * l * p..(i + 1) * l * p]) {
                    *b += wi * a;
                }
            }
            w.key.copy_from_slice(wt);
            w.cached = true;
        }
        dz.fill(0.0);
        for (col, &vc) in w.blend.chunks_exact(n).zip(&w.v) {
            for (dzr, a) in dz.iter_mut().zip(col) {
                *dzr += vc * a;
            }
        }
        ddhat.fill(0.0);
        if l > 0 {
            for (col, &e) in w.phi_blend.chunks_exact(l).zip(&w.innovation) {
                for (dd, a) in ddhat.iter_mut().zip(col) {
                    *dd += e * a;
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scalar_observer_update_matches_the_formula() {
        // n = 1, nu = 1, p = 1, l = 1, one vertex: z' = a z + g u + lg y + h dhat + uk
        let s = ObserverShape { n: 1, nu: 1, p: 1, l: 1, j: 1 };
        let obs =
            PiObserver::new(s, &[-2.0], &[0.5], &[3.0], &[1.5], &[0.25], &[4.0], &[2.0], &[0.1]).unwrap();
        let mut w = obs.work();
        let mut ds = [0.0; 2];
        let (z, dhat, u, y) = (0.3, -0.2, 1.2, 0.7);
        obs.rhs(&[1.0], &[z, dhat], &[u], &[y], &mut w, &mut ds);
        let xhat = z + 0.1 * y;
        assert!((ds[0] - (-2.0 * z + 0.5 * u + 3.0 * y + 1.5 * dhat + 0.25)).abs() < 1e-15);
        assert!((ds[1] - 4.0 * (y - 2.0 * xhat)).abs() < 1e-15);
        assert!(PiObserver::new(s, &[-2.0, 1.0], &[0.5], &[3.0], &[1.5], &[0.25], &[4.0], &[2.0], &[0.1])
            .is_err());
    }
}
