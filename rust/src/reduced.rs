//! The singular-perturbation (reduced) column: a few trays stay dynamic, the others are
//! quasi-static (`0 = g_p(x)`), giving the descriptor model `E x' = g(x, u, d)` with `E` the
//! diagonal of aggregated holdups (zero on algebraic trays). The algebraic trays are solved by
//! Newton's method on their tridiagonal Jacobian (Thomas algorithm), warm-started.

use crate::column::{Column, Tridiagonal, VleProfile};
use crate::error::{Error, Result};
use crate::model::{Model, Violation};

/// Residual of the algebraic balances (kmol/min) at which the Newton solve stops.
pub const NEWTON_TOL: f64 = 1e-13;

/// A Newton step no larger than this (in mole fraction) ends the solve without another
/// evaluation: a balance depends on two equilibria `V y(x)`, so the residual left is at most
/// `V max|y''| step^2`, i.e. below [`NEWTON_TOL`] for `V max|y''|` up to 1000 (constant
/// volatility: `max|y''| = 2 alpha (alpha - 1)`, 4.8 V at alpha 1.5; ethanol-water below 200 V).
pub const NEWTON_LAST_STEP: f64 = 1e-8;

/// The observer's tolerance (its eliminated trays, [`ReducedModel::for_observer`]): a residual of
/// 1e-10 kmol/min moves an eliminated tray by about 1e-10 / |dg/dx| (below 1e-10 in mole fraction),
/// far below an RK4 step's own error at the observer's steps and below any sensor's noise, and it
/// ends most stages' solves after one Newton step from the last stage's solution.
pub const OBSERVER_NEWTON_TOL: f64 = 1e-10;

/// Most Newton iterations of one algebraic solve.
pub const NEWTON_MAX_ITER: usize = 60;

#[derive(Debug, Clone, PartialEq)]
pub struct ReducedColumn {
    col: Column,
    dynamic: Vec<bool>,
    /// Aggregated holdup of each tray (zero on algebraic trays).
    e: Vec<f64>,
    /// Indices of the dynamic trays.
    dyn_idx: Vec<usize>,
}

/// Scratch space of the algebraic solve.
#[derive(Debug, Clone)]
pub struct ReducedWork {
    pub prof: VleProfile,
    jac: Tridiagonal,
    pub(crate) g: Vec<f64>,
    cp: Vec<f64>,
    dp: Vec<f64>,
    /// Full tray state (dynamic trays from the integrator, algebraic trays warm starts).
    pub x: Vec<f64>,
}

impl ReducedWork {
    pub fn new(n: usize) -> Self {
        ReducedWork {
            prof: VleProfile::new(n),
            jac: Tridiagonal { lower: vec![0.0; n], diag: vec![0.0; n], upper: vec![0.0; n] },
            g: vec![0.0; n],
            cp: vec![0.0; n],
            dp: vec![0.0; n],
            x: vec![0.5; n],
        }
    }
}

impl ReducedColumn {
    /// `e`: aggregated holdups, > 0 on dynamic trays and exactly 0 on algebraic ones.
    pub fn new(col: Column, e: &[f64]) -> Result<Self> {
        let n = col.trays();
        if e.len() != n {
            return Err(Error::invalid("E", format!("{n} aggregated holdups, got {}", e.len())));
        }
        if e.iter().any(|v| !(v.is_finite() && *v >= 0.0)) {
            return Err(Error::invalid("E", "finite aggregated holdups >= 0"));
        }
        let dynamic: Vec<bool> = e.iter().map(|v| *v > 0.0).collect();
        let dyn_idx: Vec<usize> = (0..n).filter(|&i| dynamic[i]).collect();
        if dyn_idx.is_empty() {
            return Err(Error::invalid("dynamic_trays", "at least one dynamic tray"));
        }
        Ok(ReducedColumn { col, dynamic, e: e.to_vec(), dyn_idx })
    }

    pub fn column(&self) -> &Column {
        &self.col
    }
    pub fn n_dynamic(&self) -> usize {
        self.dyn_idx.len()
    }
    pub fn dynamic_indices(&self) -> &[usize] {
        &self.dyn_idx
    }

    /// Solves `g_p(x) = 0` on the algebraic trays for the dynamic trays held in `w.x`; the
    /// algebraic entries of `w.x` are the starting point and hold the solution on return, and
    /// `w.g` the balances of every tray there.
    ///
    /// Newton on the tridiagonal Jacobian, stopped at a residual below [`NEWTON_TOL`] (or below
    /// 1e-10 when it no longer halves), or right after a step no larger than [`NEWTON_LAST_STEP`]:
    /// the residual it leaves is second order in the step (below the tolerance, see the
    /// constant), so the balances there are updated to first order from the Jacobian instead of
    /// evaluated once more. At most [`NEWTON_MAX_ITER`] iterations.
    pub fn solve_algebraic(&self, u: &[f64], d: &[f64], w: &mut ReducedWork) -> Result<()> {
        self.solve_algebraic_to(u, d, w, NEWTON_TOL)
    }

    /// [`ReducedColumn::solve_algebraic`] to the residual `tol` (at most 1e-10): the last step
    /// allowed without another evaluation scales as `sqrt(tol)` (its residual is second order).
    pub fn solve_algebraic_to(&self, u: &[f64], d: &[f64], w: &mut ReducedWork, tol: f64) -> Result<()> {
        let tol = tol.clamp(NEWTON_TOL, 1e-10);
        let last_step = NEWTON_LAST_STEP * (tol / NEWTON_TOL).sqrt();
        let n = self.col.trays();
        let mut last = f64::INFINITY;
        for _ in 0..NEWTON_MAX_ITER {
            self.col.vle_slopes(&w.x, &mut w.prof)?;
            self.col.balances(&w.x, &w.prof.y, u, d, &mut w.g);
            let mut res: f64 = 0.0;
            for p in 0..n {
                if !self.dynamic[p] {
                    res = res.max(w.g[p].abs());
                }
            }
            if res < tol || (res < 1e-10 && res >= 0.5 * last) {
                return Ok(());
            }
            last = res;
            self.col.balance_jacobian(&w.prof, u, d, &mut w.jac);
            // Thomas algorithm on rows of algebraic trays; dynamic rows are identity with rhs 0.
            let (a, b, c) = (&w.jac.lower, &w.jac.diag, &w.jac.upper);
            for p in 0..n {
                let (ap, bp, cp_, rhs) = if self.dynamic[p] {
                    (0.0, 1.0, 0.0, 0.0)
                } else {
                    let ap = if p > 0 && !self.dynamic[p - 1] { a[p] } else { 0.0 };
                    let cp_ = if p + 1 < n && !self.dynamic[p + 1] { c[p] } else { 0.0 };
                    (ap, b[p], cp_, -w.g[p])
                };
                let (cprev, dprev) = if p > 0 { (w.cp[p - 1], w.dp[p - 1]) } else { (0.0, 0.0) };
                let den = bp - ap * cprev;
                if den == 0.0 || !den.is_finite() {
                    return Err(Error::NoConvergence {
                        what: "algebraic tray solve".into(),
                        detail: format!("singular tridiagonal Jacobian at tray {}", p + 1),
                    });
                }
                w.cp[p] = cp_ / den;
                w.dp[p] = (rhs - ap * dprev) / den;
            }
            for p in (0..n).rev() {
                let next = if p + 1 < n { w.cp[p] * w.dp[p + 1] } else { 0.0 };
                w.dp[p] -= next;
            }
            let mut step: f64 = 0.0;
            for p in 0..n {
                if self.dynamic[p] {
                    w.dp[p] = 0.0;
                } else {
                    // Newton step, kept inside [0, 1] (the trays' physical range); `dp` becomes
                    // the step taken
                    let x = (w.x[p] + w.dp[p]).clamp(0.0, 1.0);
                    w.dp[p] = x - w.x[p];
                    w.x[p] = x;
                    step = step.max(w.dp[p].abs());
                }
            }
            if step <= last_step {
                // g(x + dx) = g(x) + J dx + O(dx^2): the balances at the solution
                let dx = &w.dp;
                for p in 0..n {
                    let mut dg = b[p] * dx[p];
                    if p > 0 {
                        dg += a[p] * dx[p - 1];
                    }
                    if p + 1 < n {
                        dg += c[p] * dx[p + 1];
                    }
                    w.g[p] += dg;
                }
                return Ok(());
            }
        }
        Err(Error::NoConvergence {
            what: "algebraic tray solve".into(),
            detail: format!(
                "Newton did not reach the tolerance in {NEWTON_MAX_ITER} iterations (residual {last:.3e})"
            ),
        })
    }

    /// `xd' = g_d(x) / E_d` for the dynamic states `xd`; the algebraic trays are solved first.
    pub fn rhs(&self, xd: &[f64], u: &[f64], d: &[f64], w: &mut ReducedWork, out: &mut [f64]) -> Result<()> {
        for (k, &p) in self.dyn_idx.iter().enumerate() {
            w.x[p] = xd[k];
        }
        // On success `w.g` holds the balances at the returned state (the solve returns right
        // after evaluating them), so they are not evaluated again.
        self.solve_algebraic(u, d, w)?;
        for (k, &p) in self.dyn_idx.iter().enumerate() {
            out[k] = w.g[p] / self.e[p];
        }
        Ok(())
    }
}

/// The reduced column as a [`Model`]: the dynamic trays are integrated, the full state has the
/// algebraic trays solved (warm-started from the last solution).
#[derive(Debug, Clone)]
pub struct ReducedModel {
    red: ReducedColumn,
    work: ReducedWork,
    /// Residual of the algebraic solve: [`NEWTON_TOL`] (a plant), [`OBSERVER_NEWTON_TOL`] (an
    /// observer's predictor).
    tol: f64,
}

impl ReducedModel {
    pub fn new(red: ReducedColumn) -> Self {
        let work = ReducedWork::new(red.col.trays());
        ReducedModel { red, work, tol: NEWTON_TOL }
    }
    /// The model an observer predicts with: its algebraic trays solved to [`OBSERVER_NEWTON_TOL`].
    pub fn for_observer(red: ReducedColumn) -> Self {
        ReducedModel { tol: OBSERVER_NEWTON_TOL, ..Self::new(red) }
    }
    pub fn reduced(&self) -> &ReducedColumn {
        &self.red
    }
    /// Solves the algebraic trays for the dynamic trays `xs`, `u`, `d`, warm-started from the last
    /// solution: the full state is then [`ReducedModel::full_state`].
    pub fn complete(&mut self, xs: &[f64], u: &[f64], d: &[f64]) -> Result<()> {
        for (&p, v) in self.red.dyn_idx.iter().zip(xs) {
            self.work.x[p] = *v;
        }
        self.red.solve_algebraic_to(u, d, &mut self.work, self.tol)
    }
    /// The balances `g` of the dynamic trays at `xs` into `out` (`n_dynamic` long), the algebraic
    /// trays solved first ([`ReducedModel::complete`]): what a nonlinear observer predicts with.
    #[inline]
    pub fn balances(&mut self, xs: &[f64], u: &[f64], d: &[f64], out: &mut [f64]) -> Result<()> {
        self.complete(xs, u, d)?;
        // on success `work.g` holds the balances at the solved state
        for (o, &p) in out.iter_mut().zip(&self.red.dyn_idx) {
            *o = self.work.g[p];
        }
        Ok(())
    }
    /// The full tray state of the last solve ([`Model::derivative`], [`ReducedModel::complete`] or
    /// [`ReducedModel::balances`]), borrowed.
    pub fn full_state(&self) -> &[f64] {
        &self.work.x
    }
}

impl Model for ReducedModel {
    fn n_integrated(&self) -> usize {
        self.red.n_dynamic()
    }
    fn n_states(&self) -> usize {
        self.red.col.trays()
    }
    fn input_widths(&self) -> Option<(usize, usize)> {
        Some((2, 2))
    }
    fn check_state(&self, x: &[f64]) -> Result<()> {
        self.red.col.check_state("x0", x)
    }
    fn integrated_state(&mut self, x: &[f64], xs: &mut [f64]) {
        self.work.x.copy_from_slice(x);
        for (k, &p) in self.red.dyn_idx.iter().enumerate() {
            xs[k] = x[p];
        }
    }
    #[inline]
    fn derivative(&mut self, xs: &[f64], u: &[f64], d: &[f64], dxs: &mut [f64]) -> Result<()> {
        self.red.rhs(xs, u, d, &mut self.work, dxs)
    }
    fn full_state_into(&self, _xs: &[f64], x: &mut [f64]) {
        x.copy_from_slice(self.full_state());
    }
    #[inline]
    fn check_inputs(&self, u: &[f64], d: &[f64]) -> Option<Violation> {
        Column::check_flows(u, d)
    }
    #[inline]
    fn check_integrated(
        &mut self,
        xs: &[f64],
        u: &[f64],
        d: &[f64],
        dt: f64,
        _scale: f64,
    ) -> Option<Violation> {
        self.red.col.check_range(xs, &self.red.dyn_idx, u, d, dt)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::vle::Vle;

    #[test]
    fn algebraic_solve_zeroes_the_quasi_static_balances() {
        let col = Column::new(11, 5, &[0.5], Vle::ConstantVolatility { alpha: 2.0 }).unwrap();
        let mut e = vec![0.0; 11];
        e[0] = 1.0;
        e[5] = 3.0;
        e[10] = 1.5;
        let red = ReducedColumn::new(col.clone(), &e).unwrap();
        let mut w = ReducedWork::new(11);
        w.x[0] = 0.9;
        w.x[5] = 0.5;
        w.x[10] = 0.1;
        let (u, d) = ([2.0, 2.5], [1.0, 0.5]);
        red.solve_algebraic(&u, &d, &mut w).unwrap();
        let mut prof = VleProfile::new(11);
        col.vle_profile(&w.x, &mut prof).unwrap();
        let mut g = vec![0.0; 11];
        col.balances(&w.x, &prof.y, &u, &d, &mut g);
        for p in 0..11 {
            if e[p] == 0.0 {
                assert!(g[p].abs() < 1e-12, "tray {p}: {}", g[p]);
            }
        }
        assert!(ReducedColumn::new(col.clone(), &[0.0; 11]).is_err());
        assert!(ReducedColumn::new(col, &[1.0; 3]).is_err());
    }

    #[test]
    fn the_observers_tolerance_stays_within_1e_9_of_the_tight_solve() {
        // the same warm-started sequence solved to NEWTON_TOL and to OBSERVER_NEWTON_TOL
        let col = Column::new(41, 21, &[0.5], Vle::ConstantVolatility { alpha: 1.5 }).unwrap();
        let dynamic = [0, 14, 15, 20, 29, 30, 40];
        let mut e = vec![0.0; 41];
        for p in dynamic {
            e[p] = 1.0;
        }
        let red = ReducedColumn::new(col, &e).unwrap();
        let (mut tight, mut loose) = (ReducedWork::new(41), ReducedWork::new(41));
        for p in 0..41 {
            tight.x[p] = 0.95 - 0.9 * p as f64 / 40.0;
        }
        let (u, d) = ([2.70629, 3.20629], [1.0, 0.5]);
        red.solve_algebraic(&u, &d, &mut tight).unwrap();
        loose.x.copy_from_slice(&tight.x);
        for k in 0..400 {
            for p in dynamic {
                let v = (tight.x[p] + 1e-3 * ((3 * k + p) as f64).sin()).clamp(0.0, 1.0);
                tight.x[p] = v;
                loose.x[p] = v;
            }
            red.solve_algebraic(&u, &d, &mut tight).unwrap();
            red.solve_algebraic_to(&u, &d, &mut loose, OBSERVER_NEWTON_TOL).unwrap();
            for p in 0..41 {
                assert!((tight.x[p] - loose.x[p]).abs() < 1e-9, "step {k}, tray {p}");
                assert!((tight.g[p] - loose.g[p]).abs() < 1e-9, "step {k}, tray {p}");
            }
        }
    }

    #[test]
    fn warm_started_solve_leaves_the_balances_of_its_solution() {
        // the solve that ends right after a small Newton step updates the balances to first order:
        // they must equal a fresh evaluation at the state it returns, for both VLE models
        for vle in [Vle::ConstantVolatility { alpha: 1.5 }, Vle::ethanol_water()] {
            let col = Column::new(21, 10, &[0.5], vle).unwrap();
            let mut e = vec![0.0; 21];
            for p in [0, 5, 10, 15, 20] {
                e[p] = 1.0;
            }
            let red = ReducedColumn::new(col.clone(), &e).unwrap();
            let mut w = ReducedWork::new(21);
            for p in 0..21 {
                w.x[p] = 0.9 - 0.8 * p as f64 / 20.0;
            }
            let (u, d) = ([2.7, 3.2], [1.0, 0.5]);
            red.solve_algebraic(&u, &d, &mut w).unwrap();
            for k in 0..200 {
                // the dynamic trays move as over the stages of an RK4 step
                for p in [0, 5, 10, 15, 20] {
                    w.x[p] = (w.x[p] + 2e-5 * ((k + p) as f64).sin()).clamp(0.0, 1.0);
                }
                red.solve_algebraic(&u, &d, &mut w).unwrap();
                let mut prof = VleProfile::new(21);
                col.vle_profile(&w.x, &mut prof).unwrap();
                let mut g = vec![0.0; 21];
                col.balances(&w.x, &prof.y, &u, &d, &mut g);
                for p in 0..21 {
                    assert!((g[p] - w.g[p]).abs() < 1e-13, "step {k}, tray {p}: {} vs {}", g[p], w.g[p]);
                    if e[p] == 0.0 {
                        assert!(g[p].abs() < 1e-12, "step {k}, tray {p}: residual {}", g[p]);
                    }
                }
            }
        }
    }
}
