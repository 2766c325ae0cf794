//! The PI unknown-input observers, behind one interface ([`Observer`]) that the closed loop runs.
//!
//! The polytopic form (paper eq. (4) with affine terms), [`PiObserver`] with its scheduler:
//!
//! ```text
//! z'    = sum_i w_i (N_i z + G_i u + L_i y + H_i dhat + U offset_i)
//! xhat  = z + M y
//! dhat' = sum_i w_i Phi_i (y - C xhat)
//! ```
//!
//! with `offset_i` the affine term of vertex `i` of the plant model. Each vertex is folded at
//! construction into one affine map of the observer state `s = [z; dhat]` and `y` ([`PiObserver`],
//! nalgebra, column-major); when the weights or `u` change (once per step at most with a scheduler
//! on `u`) the folded vertices are blended, and a stage is that map (column `axpy`s, which
//! vectorise).
//! The nonlinear observer ([`crate::NonlinearObserver`]), whose predictor is the column model
//! itself ([`crate::Balances`]), implements the same trait.

use nalgebra::{DMatrix, DVector, DVectorView, DVectorViewMut};

use crate::check::{check_args, Arg};
use crate::error::{num, Error, Result};
use crate::model::{Violation, GROWTH};
use crate::scheduler::{blend, BlendKey, HeldWeights, Scheduler};
use crate::small;

/// What the closed loop needs of an observer with state `s = [z; dhat]`.
pub trait Observer {
    fn shape(&self) -> ObserverShape;
    /// Length of the observer state `[z; dhat]`.
    fn dim(&self) -> usize {
        let s = self.shape();
        s.n + s.l
    }
    /// Length of the state estimate `xhat` (the observer's states, or the full state when the
    /// observer eliminates algebraic states).
    fn n_estimate(&self) -> usize {
        self.shape().n
    }
    /// `z` such that the estimate at the first measurement `y0` is `xhat0` (`n_estimate` long).
    fn z_of(&self, xhat0: &[f64], y0: &[f64], z: &mut [f64]);
    /// The derivative of the observer state `s` into `ds`, for known input `u` and measurement `y`.
    fn derivative(&mut self, s: &[f64], u: &[f64], y: &[f64], ds: &mut [f64]) -> Result<()>;
    /// The state estimate (`n_estimate` long) and the scheduling weights at `s`, `u`, `y` (for
    /// recording).
    fn estimate(&mut self, s: &[f64], u: &[f64], y: &[f64]) -> Result<(&[f64], &[f64])>;
    /// Checks the observer state `s = [z; dhat]` after a step, `y` the last measurement: by
    /// default finite and within [`GROWTH`] times the run's `scale` (an observer that diverges is
    /// stopped long before it overflows). O(n) per step, allocates only on failure.
    fn check_state(&mut self, s: &[f64], _y: &[f64], scale: f64) -> Option<Violation> {
        let bound = GROWTH * scale;
        if s.iter().fold(true, |ok, v| ok & (v.abs() <= bound)) {
            return None;
        }
        let i = s.iter().position(|v| !v.is_finite() || v.abs() > bound)?;
        let n = self.shape().n;
        let name = if i < n { format!("z[{i}]") } else { format!("dhat[{}]", i - n) };
        Some(Violation {
            what: format!(
                "the observer state {name} = {} grew past {GROWTH:.0e} times the run's scale ({}: the \
                 largest of 1, |x0|, |u|, |d|, |y| and the observer start)",
                num(s[i]),
                num(scale)
            ),
            cause:
                "likely causes: an observer that is not stable on this plant or data, a dt too large for RK4 \
                    (see puio.rk4_max_step), or measurements far out of scale"
                    .into(),
        })
    }
}

/// The observer with its vertices folded: the update of each vertex as one affine map of the
/// observer state `s = [z; dhat]` and the measurement `y`, from `z' = N z + G u + L y + H dhat +
/// U offset` and `dhat' = Phi (y - C (z + M y))`:
///
/// ```text
/// ds = fs s + fy y + f0,   fs = [ N      H ]   fy = [ L             ]   f0 = [ G u + U offset ]
///                               [ -Phi C 0 ]        [ Phi (I - C M) ]        [ 0              ]
/// ```
///
/// The fold is linear in the vertex matrices, so the blend of the folded vertices is the fold of
/// the blend: a change of the weights is three blends, with no product.
#[derive(Debug, Clone, PartialEq)]
pub struct PiObserver {
    n: usize,
    nu: usize,
    p: usize,
    l: usize,
    /// Per vertex: `fs_i` (`(n + l) x (n + l)`), `fy_i` (`(n + l) x p`) and `[G_i U offset_i]`
    /// (`n x (nu + 1)`).
    fs: Vec<DMatrix<f64>>,
    fy: Vec<DMatrix<f64>>,
    gk: Vec<DMatrix<f64>>,
    m: DMatrix<f64>,
}

/// Scratch space of the observer update: the blends of the folded vertices at the last weights,
/// and `f0` at the last `u`, made when these change (a scheduler on `u` holds them over a step, so
/// the four RK4 stages share them).
#[derive(Debug, Clone)]
pub struct ObserverWork {
    fs: DMatrix<f64>,
    fy: DMatrix<f64>,
    gk: DMatrix<f64>,
    f0: DVector<f64>,
    key: BlendKey,
    /// The `u` of `f0` (valid when `u_valid`).
    u: Vec<f64>,
    u_valid: bool,
    pub xhat: DVector<f64>,
}

/// The argument shapes of [`PiObserver::new`]: `n` states, `nu` inputs, `p` outputs,
/// `l` unknown inputs, `j` vertices (scheduling weights).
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
    /// `H (j,n,l)`, `u_offset (j,n)` = `U offset_i`, `phi (j,l,p)`, `c (p,n)`, `m (n,p)`.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        s: ObserverShape,
        n_mat: &[f64],
        g: &[f64],
        l_mat: &[f64],
        h: &[f64],
        u_offset: &[f64],
        phi: &[f64],
        c: &[f64],
        m: &[f64],
    ) -> Result<Self> {
        let ObserverShape { n, nu, p, l, j } = s;
        if n == 0 || j == 0 {
            return Err(Error::invalid("observer", "at least one state and one vertex"));
        }
        check_args(&[
            Arg::per_vertex("N", n_mat, j, n, n),
            Arg::per_vertex("G", g, j, n, nu),
            Arg::per_vertex("L", l_mat, j, n, p),
            Arg::per_vertex("H", h, j, n, l),
            Arg::per_vertex_vector("U offset", u_offset, j, n),
            Arg::per_vertex("Phi", phi, j, l, p),
            Arg::matrix("C", c, p, n),
            Arg::matrix("M", m, n, p),
        ])?;
        let (c, m) = (DMatrix::from_row_slice(p, n, c), DMatrix::from_row_slice(n, p, m));
        let i_minus_cm = DMatrix::identity(p, p) - &c * &m;
        let at = |src: &[f64], i: usize, rows: usize, cols: usize| {
            DMatrix::from_row_slice(rows, cols, &src[i * rows * cols..(i + 1) * rows * cols])
        };
        let (mut fs, mut fy, mut gk) = (Vec::with_capacity(j), Vec::with_capacity(j), Vec::with_capacity(j));
        for i in 0..j {
            let phi_i = at(phi, i, l, p);
            let mut s_i = DMatrix::zeros(n + l, n + l);
            s_i.view_mut((0, 0), (n, n)).copy_from(&at(n_mat, i, n, n));
            s_i.view_mut((0, n), (n, l)).copy_from(&at(h, i, n, l));
            s_i.view_mut((n, 0), (l, n)).copy_from(&(-&phi_i * &c));
            let mut y_i = DMatrix::zeros(n + l, p);
            y_i.rows_mut(0, n).copy_from(&at(l_mat, i, n, p));
            y_i.rows_mut(n, l).copy_from(&(&phi_i * &i_minus_cm));
            let mut g_i = DMatrix::zeros(n, nu + 1);
            g_i.columns_mut(0, nu).copy_from(&at(g, i, n, nu));
            g_i.column_mut(nu).copy_from_slice(&u_offset[i * n..(i + 1) * n]);
            fs.push(s_i);
            fy.push(y_i);
            gk.push(g_i);
        }
        Ok(PiObserver { n, nu, p, l, fs, fy, gk, m })
    }

    /// Its sizes (what [`Observer::shape`] of the [`PolytopicObserver`] around it reports).
    pub fn sizes(&self) -> ObserverShape {
        ObserverShape { n: self.n, nu: self.nu, p: self.p, l: self.l, j: self.fs.len() }
    }

    pub fn work(&self) -> ObserverWork {
        let (n, p, l) = (self.n, self.p, self.l);
        ObserverWork {
            fs: DMatrix::zeros(n + l, n + l),
            fy: DMatrix::zeros(n + l, p),
            gk: DMatrix::zeros(n, self.nu + 1),
            f0: DVector::zeros(n + l),
            key: BlendKey::new(self.fs.len()),
            u: vec![0.0; self.nu],
            u_valid: false,
            xhat: DVector::zeros(n),
        }
    }

    /// The state estimate `xhat = z + M y` into `w.xhat`.
    #[inline]
    pub fn state_estimate(&self, z: &[f64], y: &[f64], w: &mut ObserverWork) {
        w.xhat.copy_from_slice(z);
        w.xhat.gemv(1.0, &self.m, &DVectorView::from_slice(y, self.p), 1.0);
    }

    /// The `z = xhat - M y` whose estimate at the measurement `y` is `xhat`.
    pub fn z_for_estimate(&self, xhat: &[f64], y: &[f64], z: &mut [f64]) {
        let mut z = DVectorViewMut::from_slice(z, self.n);
        z.copy_from_slice(xhat);
        z.gemv(-1.0, &self.m, &DVectorView::from_slice(y, self.p), 1.0);
    }

    /// The update's matrices `fs`, `fy`, `f0` of `w` (see [`PiObserver`]) for the weights `wt`
    /// and input `u`, made when these changed since the last call.
    pub fn prepare(&self, wt: &[f64], u: &[f64], w: &mut ObserverWork) {
        let (n, nu) = (self.n, self.nu);
        let reblend = w.key.changed(wt);
        if reblend {
            blend(&mut w.fs, &self.fs, wt);
            blend(&mut w.fy, &self.fy, wt);
            blend(&mut w.gk, &self.gk, wt);
        }
        if reblend || !w.u_valid || w.u != u {
            let (g, offset) = w.gk.as_slice().split_at(n * nu);
            small::affine_columns(g, u, offset, &mut w.f0.as_mut_slice()[..n]);
            w.u.copy_from_slice(u);
            w.u_valid = true;
        }
    }

    /// The derivative of the observer state `s = [z; dhat]` into `ds` for the measurement `y`,
    /// with the matrices of the last [`PiObserver::prepare`]: one affine map, `fs s + fy y + f0`.
    #[inline]
    pub fn derivative_prepared(&self, s: &[f64], y: &[f64], w: &ObserverWork, ds: &mut [f64]) {
        small::affine_columns2(w.fs.as_slice(), s, w.fy.as_slice(), y, w.f0.as_slice(), ds);
    }

    /// The derivative of the observer state `s = [z; dhat]` into `ds` at the given scheduling
    /// weights `wt` (the observer update: [`Observer::derivative`] of the [`PolytopicObserver`]
    /// takes the weights from its scheduler first), for known input `u` and measurement `y`.
    #[inline]
    pub fn derivative_at_weights(
        &self,
        wt: &[f64],
        s: &[f64],
        u: &[f64],
        y: &[f64],
        w: &mut ObserverWork,
        ds: &mut [f64],
    ) {
        self.prepare(wt, u, w);
        self.derivative_prepared(s, y, w, ds);
    }
}

/// The polytopic observer with its scheduler: the [`Observer`] the closed loop runs today.
#[derive(Debug, Clone)]
pub struct PolytopicObserver {
    obs: PiObserver,
    sched: Scheduler,
    work: ObserverWork,
    wt: Vec<f64>,
    /// `wt` kept while `u` is the same, for a schedule on `u`.
    held: HeldWeights,
    /// Whether `wt` or `u` may have changed since the last [`PiObserver::prepare`].
    stale: bool,
}

impl PolytopicObserver {
    pub fn new(obs: PiObserver, sched: Scheduler) -> Result<Self> {
        let s = obs.sizes();
        if sched.n_vertices() != s.j {
            return Err(Error::invalid(
                "observer",
                format!("a scheduler with {} vertices, got {}", s.j, sched.n_vertices()),
            ));
        }
        sched.check_signals(s.nu, s.p, 0)?;
        let work = obs.work();
        let held = HeldWeights::new(&sched);
        Ok(PolytopicObserver { obs, sched, work, wt: vec![0.0; s.j], held, stale: true })
    }
    pub fn pi(&self) -> &PiObserver {
        &self.obs
    }
}

impl Observer for PolytopicObserver {
    fn shape(&self) -> ObserverShape {
        self.obs.sizes()
    }
    fn z_of(&self, xhat0: &[f64], y0: &[f64], z: &mut [f64]) {
        self.obs.z_for_estimate(xhat0, y0, z);
    }
    #[inline]
    fn derivative(&mut self, s: &[f64], u: &[f64], y: &[f64], ds: &mut [f64]) -> Result<()> {
        // `held` reports fresh weights when `u` changed (or at every call, for a schedule on `y`):
        // otherwise `wt` and `u` are those of the last `prepare`
        self.stale |= self.held.weights(&self.sched, u, y, &[], &mut self.wt);
        if self.stale {
            self.obs.prepare(&self.wt, u, &mut self.work);
            self.stale = false;
        }
        self.obs.derivative_prepared(s, y, &self.work, ds);
        Ok(())
    }
    fn estimate(&mut self, s: &[f64], u: &[f64], y: &[f64]) -> Result<(&[f64], &[f64])> {
        self.stale |= self.held.weights(&self.sched, u, y, &[], &mut self.wt);
        self.obs.state_estimate(&s[..self.obs.n], y, &mut self.work);
        Ok((self.work.xhat.as_slice(), &self.wt))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scalar_observer_update_matches_the_formula() {
        // n = 1, nu = 1, p = 1, l = 1, one vertex: z' = a z + g u + lg y + h dhat + U offset
        let s = ObserverShape { n: 1, nu: 1, p: 1, l: 1, j: 1 };
        let obs =
            PiObserver::new(s, &[-2.0], &[0.5], &[3.0], &[1.5], &[0.25], &[4.0], &[2.0], &[0.1]).unwrap();
        let mut w = obs.work();
        let mut ds = [0.0; 2];
        let (z, dhat, u, y) = (0.3, -0.2, 1.2, 0.7);
        obs.derivative_at_weights(&[1.0], &[z, dhat], &[u], &[y], &mut w, &mut ds);
        let xhat = z + 0.1 * y;
        assert!((ds[0] - (-2.0 * z + 0.5 * u + 3.0 * y + 1.5 * dhat + 0.25)).abs() < 1e-15);
        assert!((ds[1] - 4.0 * (y - 2.0 * xhat)).abs() < 1e-15);
        assert!(PiObserver::new(s, &[-2.0, 1.0], &[0.5], &[3.0], &[1.5], &[0.25], &[4.0], &[2.0], &[0.1])
            .is_err());
    }
}
