//! The nonlinear PI unknown-input observer: the model itself is the predictor.
//!
//! For `E x' = g(x, u, d)` and `y = C x`, with `U E + M C = I` (so that `x = U E x + M y`: the
//! observer's `z` estimates `U E x` and the measurement supplies the rest; see
//! `docs/nonlinear-observer.md`):
//!
//! ```text
//! xhat  = clip(z + M y)                      (compositions kept in their physical range)
//! z'    = U g(xhat, u, dhat) + K (y - h(xhat))
//! dhat' = Phi (y - h(xhat))                  (held at its bounds when it would wind up past them)
//! ```
//!
//! `h` is the [`Output`] map of the full state: measured compositions (`C x`) or the bubble-point
//! temperatures of the measured trays. A compartment model eliminates its algebraic trays inside
//! [`ColumnBalances`] (solved for `xhat`, `u`, `dhat` at every evaluation), so its observer states
//! are the dynamic trays and `h` reads the solved full state: a sensor on an eliminated tray has a
//! direct term in `dhat`.
//!
//! `g` is evaluated at the full estimate, with no algebraic solve: for a reduced column the
//! algebraic residuals enter the error dynamics through the columns of `U` on the algebraic rows.
//! The gains are constant or scheduled: `K = sum_i w_i K_i`, `Phi = sum_i w_i Phi_i` with the
//! weights of a [`Scheduler`] on `(u, y)`.

use nalgebra::{DMatrix, DVector, DVectorView, DVectorViewMut};
use nalgebra_sparse::CsrMatrix;

use crate::column::{Column, VleProfile};
use crate::error::{check_finite, num, Error, Result};
use crate::model::Violation;
use crate::observer::{Observer, ObserverShape};
use crate::output::Output;
use crate::reduced::{ReducedColumn, ReducedWork};
use crate::scheduler::{blend, BlendKey, Scheduler};

/// A model `E x' = g(x, u, d)` evaluated at a given state (the observer's states): what a
/// nonlinear observer predicts with. A model may eliminate algebraic states inside (solve them
/// for the given states, `u` and `d`): its full state then differs from the observer's.
pub trait Balances {
    /// Length of the observer's state (what `balances` takes).
    fn n_states(&self) -> usize;
    /// Length of the full state (what outputs and records read).
    fn n_full(&self) -> usize {
        self.n_states()
    }
    /// Widths `(u, d)`.
    fn input_widths(&self) -> (usize, usize);
    /// `g(x, u, d)` into `out` (`n_states` long); an eliminating model solves its algebraic states
    /// first and keeps the full state for [`Balances::full_state`].
    fn balances(&mut self, x: &[f64], u: &[f64], d: &[f64], out: &mut [f64]) -> Result<()>;
    /// Solves the eliminated states for `x`, `u`, `d` (nothing to do for a model that eliminates
    /// none).
    fn complete(&mut self, x: &[f64], u: &[f64], d: &[f64]) -> Result<()>;
    /// The full state at the last `balances` or `complete` call: `x` itself when nothing is
    /// eliminated.
    fn full_state<'a>(&'a self, x: &'a [f64]) -> &'a [f64];
    /// The observer's states taken from a full state.
    fn states_of(&self, full: &[f64], x: &mut [f64]);
    /// Physical bounds of the states (the estimate is clipped to them).
    fn state_bounds(&self) -> (f64, f64);
}

/// The tray balances of a column: full or reduced with every algebraic tray measured (only `E`,
/// hence `U`, differs), or a compartment model whose algebraic trays are eliminated (solved by
/// Newton at every evaluation, warm-started) so that the observer's states are its dynamic trays.
#[derive(Debug, Clone)]
pub struct ColumnBalances {
    col: Column,
    prof: VleProfile,
    eliminated: Option<(ReducedColumn, ReducedWork)>,
}

impl ColumnBalances {
    pub fn new(col: Column) -> Self {
        let prof = VleProfile::new(col.trays());
        ColumnBalances { col, prof, eliminated: None }
    }

    /// The balances of the dynamic trays of `red`, its algebraic trays eliminated.
    pub fn eliminating(red: ReducedColumn) -> Self {
        let col = red.column().clone();
        let work = ReducedWork::new(col.trays());
        ColumnBalances { prof: VleProfile::new(col.trays()), col, eliminated: Some((red, work)) }
    }
}

impl Balances for ColumnBalances {
    fn n_states(&self) -> usize {
        match &self.eliminated {
            Some((red, _)) => red.n_dynamic(),
            None => self.col.trays(),
        }
    }
    fn n_full(&self) -> usize {
        self.col.trays()
    }
    fn input_widths(&self) -> (usize, usize) {
        (2, 2)
    }
    #[inline]
    fn balances(&mut self, x: &[f64], u: &[f64], d: &[f64], out: &mut [f64]) -> Result<()> {
        match &mut self.eliminated {
            None => self.col.balances_at(x, u, d, &mut self.prof, out),
            Some(_) => {
                self.complete(x, u, d)?;
                // on success `w.g` holds the balances at the solved state
                if let Some((red, w)) = &self.eliminated {
                    for (o, &p) in out.iter_mut().zip(red.dynamic_indices()) {
                        *o = w.g[p];
                    }
                }
                Ok(())
            }
        }
    }
    fn complete(&mut self, x: &[f64], u: &[f64], d: &[f64]) -> Result<()> {
        if let Some((red, w)) = &mut self.eliminated {
            for (&p, v) in red.dynamic_indices().iter().zip(x) {
                w.x[p] = *v;
            }
            red.solve_algebraic(u, d, w)?;
        }
        Ok(())
    }
    fn full_state<'a>(&'a self, x: &'a [f64]) -> &'a [f64] {
        match &self.eliminated {
            Some((_, w)) => &w.x,
            None => x,
        }
    }
    fn states_of(&self, full: &[f64], x: &mut [f64]) {
        match &self.eliminated {
            Some((red, _)) => {
                for (v, &p) in x.iter_mut().zip(red.dynamic_indices()) {
                    *v = full[p];
                }
            }
            None => x.copy_from_slice(full),
        }
    }
    fn state_bounds(&self) -> (f64, f64) {
        (0.0, 1.0)
    }
}

/// A matrix applied as `y = beta y + alpha A x`: sparse (CSR, nalgebra-sparse) when at most a
/// quarter of its entries are nonzero, as `U` (diagonal for a column) and `M` (one entry per
/// measured tray) are; dense otherwise.
#[derive(Debug, Clone)]
enum Map {
    Sparse(CsrMatrix<f64>),
    Dense(DMatrix<f64>),
}

impl Map {
    fn new(rows: usize, cols: usize, row_major: &[f64]) -> Self {
        let dense = DMatrix::from_row_slice(rows, cols, row_major);
        let nnz = row_major.iter().filter(|v| **v != 0.0).count();
        if 4 * nnz <= rows * cols {
            Map::Sparse(CsrMatrix::from(&dense))
        } else {
            Map::Dense(dense)
        }
    }
    fn ncols(&self) -> usize {
        match self {
            Map::Sparse(a) => a.ncols(),
            Map::Dense(a) => a.ncols(),
        }
    }
    #[inline]
    fn apply(&self, beta: f64, y: &mut [f64], alpha: f64, x: &[f64]) {
        match self {
            Map::Sparse(a) => {
                // the CSR arrays of nalgebra-sparse walked row by row: with its generic
                // `spmm_csr_dense` the 41-tray fused step took 2.15 instead of 1.84 us (bench `observer`)
                let (offsets, cols, vals) = (a.row_offsets(), a.col_indices(), a.values());
                for (i, yi) in y.iter_mut().enumerate() {
                    let mut acc = 0.0;
                    for k in offsets[i]..offsets[i + 1] {
                        acc += vals[k] * x[cols[k]];
                    }
                    *yi = if beta == 0.0 { alpha * acc } else { beta * *yi + alpha * acc };
                }
            }
            Map::Dense(a) => {
                let (n, m) = (y.len(), x.len());
                DVectorViewMut::from_slice(y, n).gemv(alpha, a, &DVectorView::from_slice(x, m), beta)
            }
        }
    }
}

/// The nonlinear PI-UIO over the balances `B`.
#[derive(Debug, Clone)]
pub struct NonlinearObserver<B: Balances> {
    model: B,
    n: usize,
    u: Map,
    m: Map,
    /// Per vertex of the gain schedule: `K_i` (n x p) and `Phi_i` (l x p).
    k: Vec<DMatrix<f64>>,
    phi: Vec<DMatrix<f64>>,
    c: Output,
    sched: Scheduler,
    d_lo: Vec<f64>,
    d_hi: Vec<f64>,
    // scratch
    wt: Vec<f64>,
    k_blend: DMatrix<f64>,
    phi_blend: DMatrix<f64>,
    key: BlendKey,
    xhat: DVector<f64>,
    dclip: Vec<f64>,
    g: DVector<f64>,
    cx: Vec<f64>,
    innovation: DVector<f64>,
}

impl<B: Balances> NonlinearObserver<B> {
    /// `u (n x n)`, `m (n x p)` row-major with `n` the model's states; `k (J, n, p)` and
    /// `phi (J, l, p)` stacked per vertex of `sched`; `out`: the output map of the model's full
    /// state; `d_lo`, `d_hi`: the range that `dhat` may not wind up past.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        model: B,
        u: &[f64],
        m: &[f64],
        k: &[f64],
        phi: &[f64],
        out: Output,
        sched: Scheduler,
        d_lo: &[f64],
        d_hi: &[f64],
    ) -> Result<Self> {
        let (n, nf) = (model.n_states(), model.n_full());
        let (nu, l) = model.input_widths();
        let j = sched.n_vertices();
        if !out.fits(nf) {
            return Err(Error::invalid("C", format!("an output map of the {nf} states of the model")));
        }
        let p = out.n_outputs();
        let sizes = [
            ("U", u.len(), n * n),
            ("M", m.len(), n * p),
            ("K", k.len(), j * n * p),
            ("Phi", phi.len(), j * l * p),
            ("dhat lower bounds", d_lo.len(), l),
            ("dhat upper bounds", d_hi.len(), l),
        ];
        for (name, got, want) in sizes {
            if got != want {
                return Err(Error::invalid(name, format!("{want} values, got {got}")));
            }
        }
        for (name, v) in [("U", u), ("M", m), ("K", k), ("Phi", phi)] {
            check_finite(name, v)?;
        }
        if matches!(out, Output::Temperature { .. }) && m.iter().any(|v| *v != 0.0) {
            return Err(Error::invalid(
                "M",
                "M = 0 with temperature measurements (xhat = z + M y mixes units)",
            ));
        }
        if d_lo.iter().zip(d_hi).any(|(a, b)| a.partial_cmp(b).is_none_or(|o| o.is_gt())) {
            return Err(Error::invalid("dhat bounds", "lower <= upper (not NaN) for every unknown input"));
        }
        sched.check_signals(nu, p)?;
        Ok(NonlinearObserver {
            model,
            n,
            u: Map::new(n, n, u),
            m: Map::new(n, p, m),
            k: (0..j).map(|i| DMatrix::from_row_slice(n, p, &k[i * n * p..(i + 1) * n * p])).collect(),
            phi: (0..j).map(|i| DMatrix::from_row_slice(l, p, &phi[i * l * p..(i + 1) * l * p])).collect(),
            c: out,
            sched,
            d_lo: d_lo.to_vec(),
            d_hi: d_hi.to_vec(),
            wt: vec![0.0; j],
            k_blend: DMatrix::zeros(n, p),
            phi_blend: DMatrix::zeros(l, p),
            key: BlendKey::new(j),
            xhat: DVector::zeros(n),
            dclip: vec![0.0; l],
            g: DVector::zeros(n),
            cx: vec![0.0; p],
            innovation: DVector::zeros(p),
        })
    }

    /// `xhat = clip(z + M y)` into `self.xhat`, the clipped `dhat` into `self.dclip` and the
    /// weights at `(u, y)` into `self.wt`.
    #[inline]
    fn estimate_into(&mut self, z: &[f64], dhat: &[f64], u: &[f64], y: &[f64]) {
        self.xhat.copy_from_slice(z);
        self.m.apply(1.0, self.xhat.as_mut_slice(), 1.0, y);
        let (lo, hi) = self.model.state_bounds();
        self.xhat.apply(|v| *v = v.clamp(lo, hi));
        for ((c, d), (lo, hi)) in self.dclip.iter_mut().zip(dhat).zip(self.d_lo.iter().zip(&self.d_hi)) {
            *c = d.clamp(*lo, *hi);
        }
        self.sched.weights(u, y, &mut self.wt);
    }

    fn blend_gains(&mut self) {
        if self.key.changed(&self.wt) {
            blend(&mut self.k_blend, &self.k, &self.wt);
            blend(&mut self.phi_blend, &self.phi, &self.wt);
        }
    }
}

impl<B: Balances> Observer for NonlinearObserver<B> {
    fn shape(&self) -> ObserverShape {
        let (nu, l) = self.model.input_widths();
        ObserverShape { n: self.n, nu, p: self.m.ncols(), l, j: self.wt.len() }
    }

    fn n_estimate(&self) -> usize {
        self.model.n_full()
    }

    fn z_of(&self, xhat0: &[f64], y0: &[f64], z: &mut [f64]) {
        self.model.states_of(xhat0, z);
        self.m.apply(1.0, z, -1.0, y0);
    }

    #[inline]
    fn derivative(&mut self, s: &[f64], u: &[f64], y: &[f64], ds: &mut [f64]) -> Result<()> {
        let n = self.n;
        let (z, dhat) = s.split_at(n);
        let (dz, ddhat) = ds.split_at_mut(n);
        self.estimate_into(z, dhat, u, y);
        self.blend_gains();
        self.model.balances(self.xhat.as_slice(), u, &self.dclip, self.g.as_mut_slice())?;
        self.c.apply(self.model.full_state(self.xhat.as_slice()), &mut self.cx)?;
        for ((e, yk), cx) in self.innovation.iter_mut().zip(y).zip(&self.cx) {
            *e = yk - cx;
        }
        self.u.apply(0.0, dz, 1.0, self.g.as_slice());
        DVectorViewMut::from_slice(dz, n).gemv(1.0, &self.k_blend, &self.innovation, 1.0);
        let l = ddhat.len();
        DVectorViewMut::from_slice(ddhat, l).gemv(1.0, &self.phi_blend, &self.innovation, 0.0);
        // anti-windup: an estimate at a bound does not move past it
        for (i, dd) in ddhat.iter_mut().enumerate() {
            if (dhat[i] >= self.d_hi[i] && *dd > 0.0) || (dhat[i] <= self.d_lo[i] && *dd < 0.0) {
                *dd = 0.0;
            }
        }
        Ok(())
    }

    fn estimate(&mut self, s: &[f64], u: &[f64], y: &[f64]) -> Result<(&[f64], &[f64])> {
        let n = self.n;
        let (z, dhat) = s.split_at(n);
        self.estimate_into(z, dhat, u, y);
        self.model.complete(self.xhat.as_slice(), u, &self.dclip)?;
        Ok((self.model.full_state(self.xhat.as_slice()), &self.wt))
    }

    /// The estimate before clipping, `z + M y`, may not leave its bounds by more than their width,
    /// nor `dhat` its range by more than the range's width (at least 1): clipping would otherwise
    /// hide an observer that diverges. Non-finite values are refused too.
    fn check_state(&mut self, s: &[f64], y: &[f64], _scale: f64) -> Option<Violation> {
        let n = self.n;
        let (lo, hi) = self.model.state_bounds();
        let w = hi - lo;
        self.xhat.copy_from_slice(&s[..n]);
        self.m.apply(1.0, self.xhat.as_mut_slice(), 1.0, y);
        if let Some(i) = self.xhat.iter().position(|v| !(lo - w..=hi + w).contains(v)) {
            return Some(Violation {
                what: format!(
                    "the nonlinear observer diverged: its estimate of state {} (0-based) before clipping is {}, far \
                     outside [{lo}, {hi}]",
                    i,
                    num(self.xhat[i])
                ),
                cause:
                    "likely causes: a dt too large for RK4 on the observer, inputs or measurements outside \
                        the region it was designed for, or a start far from the plant; reduce dt or redesign \
                        over a region that covers the run"
                        .into(),
            });
        }
        let dhat = &s[n..];
        for (i, ((d, a), b)) in dhat.iter().zip(&self.d_lo).zip(&self.d_hi).enumerate() {
            let w = (b - a).max(1.0);
            if !(a - w..=b + w).contains(d) {
                return Some(Violation {
                    what: format!(
                        "the nonlinear observer diverged: its unknown-input estimate dhat[{i}] = {} is far \
                         outside its range [{a}, {b}]",
                        num(*d)
                    ),
                    cause: "likely causes: a dt too large for RK4 on the observer, or measurements outside the \
                            region it was designed for; reduce dt or redesign over a region that covers the run"
                        .into(),
                });
            }
        }
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::vle::Vle;

    #[test]
    fn the_update_matches_the_formula_and_holds_dhat_at_its_bounds() {
        let col = Column::new(3, 1, &[1.0], Vle::ConstantVolatility { alpha: 2.0 }).unwrap();
        let (u, d) = ([1.0, 1.5], [1.0, 0.5]);
        // U = I, M = 0, C = [0 1 0], K = [0.1, 0.2, 0.3]^T, Phi = [[2], [-1]]
        let eye = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0];
        let mut obs = NonlinearObserver::new(
            ColumnBalances::new(col.clone()),
            &eye,
            &[0.0; 3],
            &[0.1, 0.2, 0.3],
            &[2.0, -1.0],
            Output::new(&[0.0, 1.0, 0.0], 3).unwrap(),
            Scheduler::single(),
            &[0.5, 0.0],
            &[1.5, 1.0],
        )
        .unwrap();
        let s = [0.8, 0.5, 0.2, d[0], d[1]];
        let y = [0.6];
        let mut ds = [0.0; 5];
        obs.derivative(&s, &u, &y, &mut ds).unwrap();
        let mut prof = VleProfile::new(3);
        col.vle_profile(&s[..3], &mut prof).unwrap();
        let mut g = [0.0; 3];
        col.balances(&s[..3], &prof.y, &u, &d, &mut g);
        let e = 0.6 - 0.5;
        for (i, k) in [0.1, 0.2, 0.3].iter().enumerate() {
            assert!((ds[i] - (g[i] + k * e)).abs() < 1e-14);
        }
        assert!((ds[3] - 2.0 * e).abs() < 1e-14 && (ds[4] + e).abs() < 1e-14);
        // at its upper bound F-hat does not grow; zF-hat at its lower bound does not fall
        let s = [0.8, 0.5, 0.2, 1.5, 0.0];
        obs.derivative(&s, &u, &y, &mut ds).unwrap();
        assert_eq!((ds[3], ds[4]), (0.0, 0.0));
        // the estimate is clipped to [0, 1]
        let (xh, _) = obs.estimate(&[1.2, -0.1, 0.5, 1.0, 0.5], &u, &y).unwrap();
        assert_eq!(xh, &[1.0, 0.0, 0.5]);
    }

    #[test]
    fn an_eliminating_model_solves_its_algebraic_trays_and_reads_its_sensors_on_the_full_state() {
        let col = Column::new(7, 4, &[0.5], Vle::ethanol_water()).unwrap();
        let mut e = vec![0.0; 7];
        for (p, h) in [(0, 1.0), (3, 1.5), (6, 1.0)] {
            e[p] = h;
        }
        let red = ReducedColumn::new(col.clone(), &e).unwrap();
        let mut bal = ColumnBalances::eliminating(red);
        assert_eq!((bal.n_states(), bal.n_full()), (3, 7));
        let (u, d) = ([2.0, 2.5], [1.0, 0.5]);
        let xs = [0.8, 0.45, 0.1];
        let mut g = [0.0; 3];
        bal.balances(&xs, &u, &d, &mut g).unwrap();
        let full = bal.full_state(&xs).to_vec();
        // the dynamic trays are the given states, the algebraic trays' balances vanish
        assert_eq!([full[0], full[3], full[6]], xs);
        let mut prof = VleProfile::new(7);
        col.vle_profile(&full, &mut prof).unwrap();
        let mut all = [0.0; 7];
        col.balances(&full, &prof.y, &u, &d, &mut all);
        for p in [1, 2, 4, 5] {
            assert!(all[p].abs() < 1e-12, "tray {}: {}", p + 1, all[p]);
        }
        for (gk, p) in g.iter().zip([0, 3, 6]) {
            assert!((gk - all[p]).abs() < 1e-12, "{gk} vs {}", all[p]);
        }
        // a temperature sensor on an eliminated tray reads the bubble point of the solved state
        let mut out = Output::temperature(&[0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0], 7, col.vle()).unwrap();
        let mut t = [0.0];
        out.apply(&full, &mut t).unwrap();
        let want = col.vle().eval(full[4], f64::NAN).unwrap().temperature;
        assert!((t[0] - want).abs() < 1e-9);
        let mut back = [0.0; 3];
        bal.states_of(&full, &mut back);
        assert_eq!(back, xs);
    }
}
