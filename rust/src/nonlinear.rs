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
//! Some of the model's disturbances `d` may be measured (a column's feed flow `F`): they are then
//! known inputs of the observer, appended to its input vector (`[u; d_measured]`), and `dhat`
//! estimates only the unknown ones; the model is evaluated at the full `d` assembled from both
//! (see [`NonlinearObserver::with_measured_inputs`]).
//!
//! `h` is the [`Output`] map of the full state: measured compositions (`C x`) or the bubble-point
//! temperatures of the measured trays. A compartment model eliminates its algebraic trays inside
//! [`Balances::Eliminating`] (solved for `xhat`, `u`, `dhat` at every evaluation), so its observer
//! states are the dynamic trays and `h` reads the solved full state: a sensor on an eliminated
//! tray has a direct term in `dhat`.
//!
//! `g` is evaluated at the full estimate, with no algebraic solve: for a reduced column the
//! algebraic residuals enter the error dynamics through the columns of `U` on the algebraic rows.
//! The gains are constant or scheduled: `K = sum_i w_i K_i`, `Phi = sum_i w_i Phi_i` with the
//! weights of a [`Scheduler`] on `u`, `y` and the unknown inputs, these through `dhat` or through
//! the estimated profile ([`ProfileSchedule`]).

use nalgebra::{DMatrix, DVector, DVectorView, DVectorViewMut};
use nalgebra_sparse::CsrMatrix;

use crate::check::{check_args, Arg};
use crate::column::{Column, ColumnModel};
use crate::error::{num, Error, Result};
use crate::model::{Model, Violation};
use crate::observer::{Observer, ObserverShape};
use crate::output::Output;
use crate::profile_schedule::ProfileSchedule;
use crate::reduced::{ReducedColumn, ReducedModel};
use crate::scheduler::{blend, BlendKey, HeldWeights, Scheduler};

/// What a nonlinear observer predicts with: the tray balances `g(x, u, d)` of a column model (the
/// state derivative before division by the holdups), evaluated at the observer's estimate.
///
/// In the vocabulary of [`Model`]: `n_states` is the full tray state (what outputs read and
/// records hold), `n_integrated` the states the observer integrates (the length of its `z` and of
/// the estimate that `g` takes); [`Balances::integrated_state`] takes them from a full state and
/// [`Balances::full_state`] borrows the full state back (where [`Model::full_state_into`] copies).
// one per observer, built once and never moved on the per-stage path: boxing the larger variant
// would only add an indirection to every evaluation
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone)]
pub enum Balances {
    /// Every tray: the full column, or a reduced one with every algebraic tray measured (only `E`,
    /// hence `U`, differs). The observer's states are the full state.
    Full(ColumnModel),
    /// A compartment model whose algebraic trays are eliminated (solved by Newton at every
    /// evaluation, warm-started from the last solution): the observer's states are its dynamic
    /// trays.
    Eliminating(ReducedModel),
}

impl Balances {
    /// The balances of every tray of `col`.
    pub fn full(col: Column) -> Self {
        Balances::Full(ColumnModel::new(col))
    }

    /// The balances of the dynamic trays of `red`, its algebraic trays eliminated.
    pub fn eliminating(red: ReducedColumn) -> Self {
        Balances::Eliminating(ReducedModel::for_observer(red))
    }

    /// Length of the full tray state.
    pub fn n_states(&self) -> usize {
        match self {
            Balances::Full(m) => m.n_states(),
            Balances::Eliminating(m) => m.n_states(),
        }
    }

    /// Length of the states the observer integrates: every tray, or the dynamic trays.
    pub fn n_integrated(&self) -> usize {
        match self {
            Balances::Full(m) => m.n_integrated(),
            Balances::Eliminating(m) => m.n_integrated(),
        }
    }

    /// Widths `(u, d)`: a column's `(L, V)` and `(F, zF)`.
    pub fn input_widths(&self) -> (usize, usize) {
        (2, 2)
    }

    /// `g(xs, u, d)` into `out` (`n_integrated` long) at the integrated states `xs`; an
    /// eliminating model solves its algebraic trays first and keeps the full state for
    /// [`Balances::full_state`].
    #[inline]
    pub fn balances(&mut self, xs: &[f64], u: &[f64], d: &[f64], out: &mut [f64]) -> Result<()> {
        match self {
            Balances::Full(m) => m.balances(xs, u, d, out),
            Balances::Eliminating(m) => m.balances(xs, u, d, out),
        }
    }

    /// Solves the eliminated trays for `xs`, `u`, `d` (nothing to do when none is eliminated).
    pub fn complete(&mut self, xs: &[f64], u: &[f64], d: &[f64]) -> Result<()> {
        match self {
            Balances::Full(_) => Ok(()),
            Balances::Eliminating(m) => m.complete(xs, u, d),
        }
    }

    /// The full state at the last [`Balances::balances`] or [`Balances::complete`] call, borrowed:
    /// `xs` itself when nothing is eliminated.
    pub fn full_state<'a>(&'a self, xs: &'a [f64]) -> &'a [f64] {
        match self {
            Balances::Full(_) => xs,
            Balances::Eliminating(m) => m.full_state(),
        }
    }

    /// The integrated states of the full state `x`, into `xs` (no warm start is touched).
    pub fn integrated_state(&self, x: &[f64], xs: &mut [f64]) {
        match self {
            Balances::Full(_) => xs.copy_from_slice(x),
            Balances::Eliminating(m) => {
                for (v, &p) in xs.iter_mut().zip(m.reduced().dynamic_indices()) {
                    *v = x[p];
                }
            }
        }
    }

    /// Physical bounds of the states (mole fractions; the estimate is clipped to them).
    pub fn state_bounds(&self) -> (f64, f64) {
        (0.0, 1.0)
    }
}

/// A matrix applied as `y = beta y + alpha A x`, stored by its structure: diagonal (`U` of a
/// column: `U E + M C = I` with `M` selecting the measured trays), a few entries (`M`: one per
/// measured tray; fewer nonzeros than rows), sparse (CSR, nalgebra-sparse) when at most a quarter
/// of its entries are nonzero, dense otherwise. The first two take one pass without indices per
/// row (callgrind: the CSR walk over a 41 x 41 diagonal `U` and a 41 x 4 `M` was a third of the
/// observer's instructions per stage).
#[derive(Debug, Clone)]
enum Map {
    Diagonal(Vec<f64>),
    /// `(row, column, value)` of each nonzero, and the matrix's columns.
    Entries(Vec<(usize, usize, f64)>, usize),
    Sparse(CsrMatrix<f64>),
    Dense(DMatrix<f64>),
}

impl Map {
    fn new(rows: usize, cols: usize, row_major: &[f64]) -> Self {
        let nnz = row_major.iter().filter(|v| **v != 0.0).count();
        let off_diagonal = (0..rows).any(|i| (0..cols).any(|j| i != j && row_major[i * cols + j] != 0.0));
        if rows == cols && !off_diagonal {
            return Map::Diagonal((0..rows).map(|i| row_major[i * cols + i]).collect());
        }
        if nnz < rows {
            let entries = (0..rows)
                .flat_map(|i| (0..cols).map(move |j| (i, j)))
                .filter(|&(i, j)| row_major[i * cols + j] != 0.0)
                .map(|(i, j)| (i, j, row_major[i * cols + j]))
                .collect();
            return Map::Entries(entries, cols);
        }
        let dense = DMatrix::from_row_slice(rows, cols, row_major);
        if 4 * nnz <= rows * cols {
            Map::Sparse(CsrMatrix::from(&dense))
        } else {
            Map::Dense(dense)
        }
    }
    fn ncols(&self) -> usize {
        match self {
            Map::Diagonal(d) => d.len(),
            Map::Entries(_, cols) => *cols,
            Map::Sparse(a) => a.ncols(),
            Map::Dense(a) => a.ncols(),
        }
    }
    #[inline]
    fn apply(&self, beta: f64, y: &mut [f64], alpha: f64, x: &[f64]) {
        match self {
            Map::Diagonal(d) => {
                if beta == 0.0 {
                    for ((yi, di), xi) in y.iter_mut().zip(d).zip(x) {
                        *yi = alpha * di * xi;
                    }
                } else {
                    for ((yi, di), xi) in y.iter_mut().zip(d).zip(x) {
                        *yi = beta * *yi + alpha * di * xi;
                    }
                }
            }
            Map::Entries(entries, _) => {
                if beta == 0.0 {
                    y.fill(0.0);
                } else if beta != 1.0 {
                    y.iter_mut().for_each(|v| *v *= beta);
                }
                for &(i, j, v) in entries {
                    y[i] += alpha * v * x[j];
                }
            }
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

/// The nonlinear PI-UIO over the balances of a column.
#[derive(Debug, Clone)]
pub struct NonlinearObserver {
    model: Balances,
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
    /// Indices into the model's `d` of the measured disturbances (appended to the observer's
    /// inputs, in this order) and of the unknown ones (the entries of `dhat`, in this order).
    measured_d: Vec<usize>,
    unknown_d: Vec<usize>,
    /// The weights in `wt`, recomputed only when `u` changes for a schedule on `u`.
    held: HeldWeights,
    /// A schedule that follows an unknown input through the estimated profile (see
    /// [`ProfileSchedule`]); None: through `dhat`.
    profile: Option<ProfileSchedule>,
    /// The unknown inputs the scheduler reads: `dclip`, with the profile's value in its entry.
    dsched: Vec<f64>,
    // scratch
    wt: Vec<f64>,
    k_blend: DMatrix<f64>,
    phi_blend: DMatrix<f64>,
    key: BlendKey,
    xhat: DVector<f64>,
    dclip: Vec<f64>,
    /// The model's full `d`: measured entries from the inputs, unknown ones from `dhat` (clipped).
    dfull: Vec<f64>,
    g: DVector<f64>,
    cx: Vec<f64>,
    innovation: DVector<f64>,
}

impl NonlinearObserver {
    /// `u (n x n)`, `m (n x p)` row-major with `n` the model's integrated states; `k (J, n, p)`
    /// and `phi (J, l, p)` stacked per vertex of `sched`; `out`: the output map of the model's full
    /// state; `d_lo`, `d_hi`: the range that `dhat` may not wind up past. Every disturbance of the
    /// model is unknown (`l` of them).
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        model: Balances,
        u: &[f64],
        m: &[f64],
        k: &[f64],
        phi: &[f64],
        out: Output,
        sched: Scheduler,
        d_lo: &[f64],
        d_hi: &[f64],
    ) -> Result<Self> {
        Self::with_measured_inputs(model, u, m, k, phi, out, sched, d_lo, d_hi, &[])
    }

    /// As [`NonlinearObserver::new`] with the disturbances at the indices `measured` of the model's
    /// `d` measured: the observer's inputs are `[u; d[measured]]` (in the order of `measured`), and
    /// `dhat`, `phi`'s rows, `d_lo` and `d_hi` are over the other (unknown) disturbances, in the
    /// order of `d`.
    #[allow(clippy::too_many_arguments)]
    pub fn with_measured_inputs(
        model: Balances,
        u: &[f64],
        m: &[f64],
        k: &[f64],
        phi: &[f64],
        out: Output,
        sched: Scheduler,
        d_lo: &[f64],
        d_hi: &[f64],
        measured: &[usize],
    ) -> Result<Self> {
        let (n, nf) = (model.n_integrated(), model.n_states());
        let (nu_model, nd) = model.input_widths();
        if measured.iter().any(|&i| i >= nd)
            || (1..measured.len()).any(|i| measured[..i].contains(&measured[i]))
            || measured.len() >= nd
        {
            return Err(Error::invalid(
                "measured inputs",
                format!(
                    "distinct indices below {nd} (the model's disturbances), leaving at least one unknown"
                ),
            ));
        }
        let unknown_d: Vec<usize> = (0..nd).filter(|i| !measured.contains(i)).collect();
        let (nu, l) = (nu_model + measured.len(), unknown_d.len());
        let j = sched.n_vertices();
        if !out.fits(nf) {
            return Err(Error::invalid("C", format!("an output map of the {nf} states of the model")));
        }
        let p = out.n_outputs();
        check_args(&[
            Arg::matrix("U", u, n, n),
            Arg::matrix("M", m, n, p),
            Arg::per_vertex("K", k, j, n, p),
            Arg::per_vertex("Phi", phi, j, l, p),
            Arg::vector("dhat lower bounds", d_lo, l).any_values(),
            Arg::vector("dhat upper bounds", d_hi, l).any_values(),
        ])?;
        if matches!(out, Output::Temperature { .. }) && m.iter().any(|v| *v != 0.0) {
            return Err(Error::invalid(
                "M",
                "M = 0 with temperature measurements (xhat = z + M y mixes units)",
            ));
        }
        if d_lo.iter().zip(d_hi).any(|(a, b)| a.partial_cmp(b).is_none_or(|o| o.is_gt())) {
            return Err(Error::invalid("dhat bounds", "lower <= upper (not NaN) for every unknown input"));
        }
        sched.check_signals(nu, p, l)?;
        let held = HeldWeights::new(&sched);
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
            measured_d: measured.to_vec(),
            unknown_d,
            held,
            profile: None,
            dsched: vec![0.0; l],
            wt: vec![0.0; j],
            k_blend: DMatrix::zeros(n, p),
            phi_blend: DMatrix::zeros(l, p),
            key: BlendKey::new(j),
            xhat: DVector::zeros(n),
            dclip: vec![0.0; l],
            dfull: vec![0.0; nd],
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
        let nu = u.len() - self.measured_d.len();
        for (&i, v) in self.measured_d.iter().zip(&u[nu..]) {
            self.dfull[i] = *v;
        }
        for (&i, v) in self.unknown_d.iter().zip(&self.dclip) {
            self.dfull[i] = *v;
        }
        self.dsched.copy_from_slice(&self.dclip);
        if let Some(p) = &self.profile {
            self.dsched[p.entry] = p.value(self.xhat.as_slice());
        }
        self.held.weights(&self.sched, u, y, &self.dsched, &mut self.wt);
    }

    /// Schedules the gains along the unknown input `entry` (an index into `dhat`) through the
    /// estimated profile instead of its estimate: `states` (one row of the observer's integrated
    /// states per node, row-major, in the order of the scheduler's axis) are the steady states at the
    /// nodes, whose values are the axis (less its offset). The scheduler must follow `dhat[entry]`
    /// alone.
    pub fn follow_profile(&mut self, entry: usize, states: &[f64]) -> Result<()> {
        let k = self.sched.n_vertices();
        if self.sched.signals() != [(crate::scheduler::Source::D, entry)] || k < 2 {
            return Err(Error::invalid(
                "profile schedule",
                format!("a scheduler on dhat[{entry}] alone with at least 2 nodes ({k} nodes)"),
            ));
        }
        check_args(&[Arg::matrix("profile states", states, k, self.n)])?;
        let offset = self.sched.offset()[0];
        let values = self.sched.axes()[0].iter().map(|a| a - offset).collect();
        self.profile = Some(ProfileSchedule::new(entry, values, states.to_vec(), self.n));
        Ok(())
    }

    /// Indices into the model's `d` of the measured disturbances (the observer's inputs past the
    /// model's own) and of the unknown ones (the entries of `dhat`).
    pub fn disturbances(&self) -> (&[usize], &[usize]) {
        (&self.measured_d, &self.unknown_d)
    }

    /// The model's inputs (`u` without the measured disturbances appended to it).
    #[inline]
    fn model_inputs<'a>(&self, u: &'a [f64]) -> &'a [f64] {
        &u[..u.len() - self.measured_d.len()]
    }

    fn blend_gains(&mut self) {
        if self.key.changed(&self.wt) {
            blend(&mut self.k_blend, &self.k, &self.wt);
            blend(&mut self.phi_blend, &self.phi, &self.wt);
        }
    }
}

impl Observer for NonlinearObserver {
    fn shape(&self) -> ObserverShape {
        let nu = self.model.input_widths().0 + self.measured_d.len();
        ObserverShape { n: self.n, nu, p: self.m.ncols(), l: self.unknown_d.len(), j: self.wt.len() }
    }

    fn n_estimate(&self) -> usize {
        self.model.n_states()
    }

    fn z_of(&self, xhat0: &[f64], y0: &[f64], z: &mut [f64]) {
        self.model.integrated_state(xhat0, z);
        self.m.apply(1.0, z, -1.0, y0);
    }

    #[inline]
    fn derivative(&mut self, s: &[f64], u: &[f64], y: &[f64], ds: &mut [f64]) -> Result<()> {
        let n = self.n;
        let (z, dhat) = s.split_at(n);
        let (dz, ddhat) = ds.split_at_mut(n);
        self.estimate_into(z, dhat, u, y);
        self.blend_gains();
        let um = self.model_inputs(u);
        self.model.balances(self.xhat.as_slice(), um, &self.dfull, self.g.as_mut_slice())?;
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
        let um = self.model_inputs(u);
        self.model.complete(self.xhat.as_slice(), um, &self.dfull)?;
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
#[path = "nonlinear_tests.rs"]
mod tests;
