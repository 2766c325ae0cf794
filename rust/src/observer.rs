//! The polytopic PI unknown-input observer update (paper eq. (4) with affine terms):
//!
//! ```text
//! z'    = sum_i w_i (N_i z + G_i u + L_i y + H_i dhat + U k_i)
//! xhat  = z + M y
//! dhat' = sum_i w_i Phi_i (y - C xhat)
//! ```
//!
//! The per-vertex matrices are stacked into one row-major block `[N_i G_i L_i H_i U k_i]` per
//! vertex, applied to `v = [z; u; y; dhat; 1]` in one pass.

use crate::error::{Error, Result};

#[derive(Debug, Clone, PartialEq)]
pub struct PiObserver {
    n: usize,
    nu: usize,
    p: usize,
    l: usize,
    j: usize,
    /// `j` blocks of `n x width` with `width = n + nu + p + l + 1`.
    blocks: Vec<f64>,
    /// `j` blocks of `l x p`.
    phi: Vec<f64>,
    /// `p x n`.
    c: Vec<f64>,
    /// `n x p`.
    m: Vec<f64>,
}

/// Scratch space of the observer update.
#[derive(Debug, Clone)]
pub struct ObserverWork {
    v: Vec<f64>,
    innovation: Vec<f64>,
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
            for r in 0..n {
                let row = &mut blocks[(i * n + r) * width..(i * n + r + 1) * width];
                let (a, rest) = row.split_at_mut(n);
                a.copy_from_slice(&n_mat[(i * n + r) * n..(i * n + r + 1) * n]);
                let (b, rest) = rest.split_at_mut(nu);
                b.copy_from_slice(&g[(i * n + r) * nu..(i * n + r + 1) * nu]);
                let (cc, rest) = rest.split_at_mut(p);
                cc.copy_from_slice(&l_mat[(i * n + r) * p..(i * n + r + 1) * p]);
                let (d, rest) = rest.split_at_mut(l);
                d.copy_from_slice(&h[(i * n + r) * l..(i * n + r + 1) * l]);
                rest[0] = uk[i * n + r];
            }
        }
        Ok(PiObserver { n, nu, p, l, j, blocks, phi: phi.to_vec(), c: c.to_vec(), m: m.to_vec() })
    }

    pub fn shape(&self) -> ObserverShape {
        ObserverShape { n: self.n, nu: self.nu, p: self.p, l: self.l, j: self.j }
    }

    /// Length of the observer state `[z; dhat]`.
    pub fn dim(&self) -> usize {
        self.n + self.l
    }

    pub fn work(&self) -> ObserverWork {
        ObserverWork {
            v: vec![0.0; self.n + self.nu + self.p + self.l + 1],
            innovation: vec![0.0; self.p],
            xhat: vec![0.0; self.n],
        }
    }

    /// `xhat = z + M y` into `w.xhat`.
    #[inline]
    pub fn estimate(&self, z: &[f64], y: &[f64], w: &mut ObserverWork) {
        for (r, (xh, zr)) in w.xhat.iter_mut().zip(z).enumerate() {
            let mrow = &self.m[r * self.p..(r + 1) * self.p];
            *xh = zr + mrow.iter().zip(y).map(|(a, b)| a * b).sum::<f64>();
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
            *inn = y[k] - crow.iter().zip(&w.xhat).map(|(a, b)| a * b).sum::<f64>();
        }
        dz.fill(0.0);
        ddhat.fill(0.0);
        let width = w.v.len();
        for (i, &wi) in wt.iter().enumerate() {
            if wi == 0.0 {
                continue;
            }
            let block = &self.blocks[i * n * width..(i + 1) * n * width];
            for (dzr, row) in dz.iter_mut().zip(block.chunks_exact(width)) {
                *dzr += wi * row.iter().zip(&w.v).map(|(a, b)| a * b).sum::<f64>();
            }
            let phi = &self.phi[i * l * p..(i + 1) * l * p];
            for (dd, row) in ddhat.iter_mut().zip(phi.chunks_exact(p.max(1))) {
                *dd += wi * row.iter().zip(&w.innovation).map(|(a, b)| a * b).sum::<f64>();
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
