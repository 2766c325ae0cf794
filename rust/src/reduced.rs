//! The singular-perturbation (reduced) column: a few trays stay dynamic, the others are
//! quasi-static (`0 = g_p(x)`), giving the descriptor model `E x' = g(x, u, d)` with `E` the
//! diagonal of aggregated holdups (zero on algebraic trays). The algebraic trays are solved by
//! Newton's method on their tridiagonal Jacobian (Thomas algorithm), warm-started.

use std::sync::atomic::{AtomicU64, Ordering};

use crate::column::{Column, Tridiagonal, VleProfile};
use crate::error::{Error, Result};
use crate::model::{Model, Violation};
use crate::thomas;

/// Process-wide totals of the algebraic solves (a debug counter for benchmarks): solves,
/// evaluations of the balances (the bulk of a solve's cost), solves skipped because a model's
/// inputs equal those of its last solve.
static TOTALS: [AtomicU64; 3] = [AtomicU64::new(0), AtomicU64::new(0), AtomicU64::new(0)];

/// The totals of every algebraic solve in this process since the last reset: `[solves,
/// evaluations, reused]` (reused: [`ReducedModel::complete`] calls answered by the last solve,
/// not counted as solves); with `reset`, they start again from zero.
pub fn solve_totals(reset: bool) -> [u64; 3] {
    let mut out = [0; 3];
    for (o, t) in out.iter_mut().zip(&TOTALS) {
        *o = if reset { t.swap(0, Ordering::Relaxed) } else { t.load(Ordering::Relaxed) };
    }
    out
}

/// Counts of the algebraic solves of one [`ReducedWork`].
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct SolveCounts {
    /// Solves (calls).
    pub solves: u64,
    /// Evaluations of the equilibria and balances (one per Newton iteration).
    pub evaluations: u64,
    /// Newton steps with a new Jacobian and its factorisation (the others are chord steps).
    pub factorisations: u64,
    /// Of those, the ones after a chord step that did not divide the residual by
    /// [`CHORD_CONTRACTION`] (the chord's fallback).
    pub chord_fallbacks: u64,
}

/// Residual of the algebraic balances (kmol/min) at which the Newton solve stops.
pub const NEWTON_TOL: f64 = 1e-13;

/// The observer's tolerance (its eliminated trays, [`ReducedModel::for_observer`]), in kmol/min.
///
/// An observer's stage moves its unknown inputs by their gain times the innovation (about 1e-4
/// per stage on a noisy record), so the first Newton step from the last stage's solution is of
/// that size and leaves a residual of about `V max|y''| dx^2` (a few 1e-8 kmol/min). This
/// tolerance takes that step as the solution: one evaluation and one factorisation per stage
/// (a tolerance of 1e-10 needed a second, chord step on half the stages, a third of the update's
/// instructions). What it leaves is a bias of the eliminated trays of the order of the residual
/// over the balances' flows, about 1e-8 in mole fraction, five orders below the composition a
/// 0.05 degC sensor or an analyser resolves: the observers' estimates stay within 1e-7 of the
/// numpy reference's, which solves to 1e-14 (tests/observers, `ELIMINATED_GAP`).
pub const OBSERVER_NEWTON_TOL: f64 = 1e-7;

/// The least factor by which a chord step (the last full Newton step's Jacobian) must divide the
/// residual for the next step to be a chord step too: above it, the next is a full Newton step.
pub const CHORD_CONTRACTION: f64 = 0.25;

/// Most Newton iterations of one algebraic solve.
pub const NEWTON_MAX_ITER: usize = 60;

#[derive(Debug, Clone, PartialEq)]
pub struct ReducedColumn {
    col: Column,
    /// 1 on the algebraic trays, 0 on the dynamic ones (masks for loops over every tray: at a
    /// few hundred trays a branch-free pass over all of them is cheaper than one per block).
    algebraic: Vec<f64>,
    /// Aggregated holdup of each tray (zero on algebraic trays).
    e: Vec<f64>,
    /// Indices of the dynamic trays.
    dyn_idx: Vec<usize>,
    /// The runs of consecutive algebraic trays, `start..end`: each is bounded by dynamic trays (or
    /// the column's ends), so its Jacobian is a tridiagonal block of its own.
    blocks: Vec<(usize, usize)>,
    /// [`crate::vle::Vle::curvature_bound`] of the column's equilibrium (the balances' only nonlinearity).
    curvature: f64,
}

/// Scratch space of the algebraic solve.
#[derive(Debug, Clone)]
pub struct ReducedWork {
    pub prof: VleProfile,
    jac: Tridiagonal,
    pub(crate) g: Vec<f64>,
    /// The factorisation of the last Newton step's Jacobian (the tridiagonal elimination's
    /// multipliers and inverse pivots), for chord steps.
    cp: Vec<f64>,
    piv: Vec<f64>,
    /// The last Newton step taken by each algebraic tray (zero on the dynamic trays).
    dp: Vec<f64>,
    /// Full tray state (dynamic trays from the integrator, algebraic trays warm starts).
    pub x: Vec<f64>,
    /// Counts of this work's solves.
    pub counts: SolveCounts,
}

impl ReducedWork {
    pub fn new(n: usize) -> Self {
        ReducedWork {
            prof: VleProfile::new(n),
            jac: Tridiagonal { lower: vec![0.0; n], diag: vec![0.0; n], upper: vec![0.0; n] },
            g: vec![0.0; n],
            cp: vec![0.0; n],
            piv: vec![0.0; n],
            dp: vec![0.0; n],
            x: vec![0.5; n],
            counts: SolveCounts::default(),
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
        let mut blocks = Vec::new();
        let mut p = 0;
        while p < n {
            if dynamic[p] {
                p += 1;
                continue;
            }
            let start = p;
            while p < n && !dynamic[p] {
                p += 1;
            }
            blocks.push((start, p));
        }
        let algebraic = dynamic.iter().map(|&d| if d { 0.0 } else { 1.0 }).collect();
        let curvature = col.vle().curvature_bound();
        if !curvature.is_finite() {
            return Err(Error::invalid("vle", "an equilibrium curve defined over [0, 1]"));
        }
        Ok(ReducedColumn { col, algebraic, e: e.to_vec(), dyn_idx, blocks, curvature })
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
    /// `w.g` the balances of the dynamic trays there (those of the algebraic trays are below the
    /// tolerance, held in `w.g` as last evaluated or updated).
    ///
    /// Newton on the tridiagonal Jacobian, one block of consecutive algebraic trays at a time
    /// (their coupling to the dynamic trays around them is part of the balances, not of the
    /// unknowns), stopped at a residual below [`NEWTON_TOL`] (or below 1e-10 when it no longer
    /// halves), or right after a step small enough that the residual it leaves is below the
    /// tolerance: a balance is linear in `x` but for the two equilibria `V y(x)` in it, so after
    /// a step `dx` its residual is `g + J dx` plus at most `V max|y''| max|dx|^2`
    /// ([`crate::vle::Vle::curvature_bound`]), and the balances there are updated to first order from the
    /// Jacobian instead of evaluated once more. The steps after a full one are chord steps (its
    /// Jacobian's factorisation reused, no division) while each divides the residual by
    /// [`CHORD_CONTRACTION`]; one that does not is followed by a full step. At most
    /// [`NEWTON_MAX_ITER`] iterations.
    pub fn solve_algebraic(&self, u: &[f64], d: &[f64], w: &mut ReducedWork) -> Result<()> {
        self.solve_algebraic_to(u, d, w, NEWTON_TOL)
    }

    /// [`ReducedColumn::solve_algebraic`] to the residual `tol` (between [`NEWTON_TOL`] and
    /// [`OBSERVER_NEWTON_TOL`]): the last step allowed without another evaluation is
    /// `sqrt(tol / (2 V max|y''|))`. `w.g` holds the balances of the dynamic trays at the solution;
    /// those of the algebraic trays are below `tol` (updated to first order only when a bound
    /// clipped the last step, where they are tested).
    pub fn solve_algebraic_to(&self, u: &[f64], d: &[f64], w: &mut ReducedWork, tol: f64) -> Result<()> {
        w.counts.solves += 1;
        TOTALS[0].fetch_add(1, Ordering::Relaxed);
        self.newton(u, d, w, tol, NEWTON_MAX_ITER)
    }

    /// The equilibria, their slopes and the balances at `w.x` (one evaluation, counted).
    #[inline]
    fn evaluate(&self, u: &[f64], d: &[f64], w: &mut ReducedWork) -> Result<()> {
        w.counts.evaluations += 1;
        TOTALS[1].fetch_add(1, Ordering::Relaxed);
        self.col.vle_slopes(&w.x, &mut w.prof)?;
        self.col.balances(&w.x, &w.prof.y, u, d, &mut w.g);
        Ok(())
    }

    /// The largest balance of an algebraic tray in `w.g`.
    #[inline]
    fn residual(&self, w: &ReducedWork) -> f64 {
        // the comparison written out (`f64::max` adds the handling of NaN, which a sum catches)
        let (mut res, mut sum) = (0.0f64, 0.0f64);
        for (g, a) in w.g.iter().zip(&self.algebraic) {
            let v = a * g.abs();
            sum += v;
            res = if v > res { v } else { res };
        }
        if sum.is_finite() {
            res
        } else {
            f64::NAN
        }
    }

    /// One Newton step on every block of algebraic trays from the balances in `w.g`: the trays
    /// move by `-J^-1 g`, kept inside [0, 1] (their physical range), and `w.dp` holds the step
    /// taken (zero on the dynamic trays). With `chord`, `J` is the Jacobian of the last full step
    /// (its factorisation in `w.cp`, `w.piv`), else the one in `w.jac`, factorised anew. Returns
    /// the largest move and whether a bound clipped it.
    #[inline]
    fn step(&self, w: &mut ReducedWork, chord: bool) -> Result<(f64, bool)> {
        let ReducedWork { jac, g, cp, piv, dp, x, .. } = w;
        let (mut largest, mut clipped) = (0.0f64, false);
        for &(s, e) in &self.blocks {
            let r = s..e;
            let (a, b, c) = (&jac.lower[r.clone()], &jac.diag[r.clone()], &jac.upper[r.clone()]);
            let (g, x, dp) = (&g[r.clone()], &mut x[r.clone()], &mut dp[r.clone()]);
            let moved = if chord {
                thomas::chord_step((a, c), (&cp[r.clone()], &piv[r]), g, (0.0, 1.0), x, dp)
            } else {
                thomas::newton_step((a, b, c), g, (0.0, 1.0), x, dp, (&mut cp[r.clone()], &mut piv[r]))
            };
            let Some((moved, clip)) = moved else {
                return Err(Error::NoConvergence {
                    what: "algebraic tray solve".into(),
                    detail: format!("singular tridiagonal Jacobian on trays {}..={}", s + 1, e),
                });
            };
            largest = largest.max(moved);
            clipped |= clip;
        }
        Ok((largest, clipped))
    }

    /// The balances updated to first order by the last step `w.dp` (zero on the dynamic trays):
    /// `g(x + dx) = g(x) + J dx + O(dx^2)`.
    #[inline]
    fn update_balances(&self, w: &mut ReducedWork) {
        let ReducedWork { jac, g, dp, .. } = w;
        for ((g, b), dx) in g.iter_mut().zip(&jac.diag).zip(dp.iter()) {
            *g += b * dx;
        }
        for ((g, a), dx) in g[1..].iter_mut().zip(&jac.lower[1..]).zip(dp.iter()) {
            *g += a * dx;
        }
        for ((g, c), dx) in g.iter_mut().zip(&jac.upper).zip(&dp[1..]) {
            *g += c * dx;
        }
    }

    /// [`ReducedColumn::update_balances`] on the dynamic trays alone (their own step is zero: a
    /// dynamic tray's balance moves with its neighbours' steps).
    #[inline]
    fn update_dynamic_balances(&self, w: &mut ReducedWork) {
        let ReducedWork { jac, g, dp, .. } = w;
        let n = g.len();
        for &p in &self.dyn_idx {
            if p > 0 {
                g[p] += jac.lower[p] * dp[p - 1];
            }
            if p + 1 < n {
                g[p] += jac.upper[p] * dp[p + 1];
            }
        }
    }

    /// Newton from the algebraic entries of `w.x`, at most `max_iter` iterations (see
    /// [`ReducedColumn::solve_algebraic`]).
    ///
    /// After a full Newton step whose residual has contracted, the next steps are chord steps
    /// (the same Jacobian and its factorisation, no division) for as long as each divides the
    /// residual by [`CHORD_CONTRACTION`] at least; a chord step that does not is followed by a
    /// full step. A chord step's residual beyond its linear part also holds the change of the
    /// slopes since the factorisation: with `s` the largest move of a tray since then, a step
    /// `dx` leaves at most `V max|y''| (dx^2 + 2 s dx)`, the bound the last step is held to.
    fn newton(&self, u: &[f64], d: &[f64], w: &mut ReducedWork, tol: f64, max_iter: usize) -> Result<()> {
        let tol = tol.clamp(NEWTON_TOL, OBSERVER_NEWTON_TOL);
        // the residual a step leaves beyond its linear part is below `V max|y''| step^2`: half the
        // tolerance for it, half for the linear part (zero for a linear equilibrium)
        let vc = u[1].abs() * self.curvature;
        // the balances' update reads the step of every tray: none on the dynamic ones
        for &p in &self.dyn_idx {
            w.dp[p] = 0.0;
        }
        let mut last = f64::INFINITY;
        // the largest move of a tray since the factorisation in `w.cp`, `w.piv` (none: infinite)
        let mut since = f64::INFINITY;
        for _ in 0..max_iter {
            self.evaluate(u, d, w)?;
            let res = self.residual(w);
            if res < tol || (res < 1e-10 && res >= 0.5 * last) {
                return Ok(());
            }
            let chord = since.is_finite() && res <= CHORD_CONTRACTION * last;
            last = res;
            if !chord {
                self.col.balance_jacobian(&w.prof, u, d, &mut w.jac);
                w.counts.factorisations += 1;
                w.counts.chord_fallbacks += since.is_finite() as u64;
                since = 0.0;
            }
            let (moved, clipped) = self.step(w, chord)?;
            if vc * moved * (moved + 2.0 * since) <= 0.5 * tol {
                if !clipped {
                    // the step solved the linear part: only the dynamic trays' balances are read
                    self.update_dynamic_balances(w);
                    return Ok(());
                }
                // what is left is the linear part where the step was clipped at 0 or 1:
                // evaluated again when it is not below the tolerance
                self.update_balances(w);
                if self.residual(w) < 0.5 * tol {
                    return Ok(());
                }
            }
            since += moved;
        }
        Err(Error::NoConvergence {
            what: "algebraic tray solve".into(),
            detail: format!(
                "Newton did not reach the tolerance in {max_iter} iterations (residual {last:.3e})"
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
    /// The dynamic trays and inputs of the last successful solve (`n_dynamic + 4` values), when
    /// `w.x` and `w.g` still hold its solution: a call with the same values is answered by it.
    last_in: Vec<f64>,
    solved: bool,
}

impl ReducedModel {
    pub fn new(red: ReducedColumn) -> Self {
        let work = ReducedWork::new(red.col.trays());
        let last_in = vec![0.0; red.n_dynamic() + 4];
        ReducedModel { red, work, tol: NEWTON_TOL, last_in, solved: false }
    }
    /// The model an observer predicts with: its algebraic trays solved to [`OBSERVER_NEWTON_TOL`].
    pub fn for_observer(red: ReducedColumn) -> Self {
        ReducedModel { tol: OBSERVER_NEWTON_TOL, ..Self::new(red) }
    }
    /// Counts of this model's algebraic solves.
    pub fn counts(&self) -> SolveCounts {
        self.work.counts
    }
    pub fn reduced(&self) -> &ReducedColumn {
        &self.red
    }
    /// Solves the algebraic trays for the dynamic trays `xs`, `u`, `d`, warm-started from the last
    /// solution: the full state is then [`ReducedModel::full_state`].
    ///
    /// A call with the same `xs`, `u`, `d` as the last successful solve (as the first stage of an
    /// RK4 step after the estimate at the end of the last one) is answered by that solve, which
    /// is what a new one would return.
    pub fn complete(&mut self, xs: &[f64], u: &[f64], d: &[f64]) -> Result<()> {
        let (nd, nu) = (xs.len(), u.len());
        if self.solved
            && self.last_in.len() == nd + nu + d.len()
            && self.last_in[..nd] == *xs
            && self.last_in[nd..nd + nu] == *u
            && self.last_in[nd + nu..] == *d
        {
            TOTALS[2].fetch_add(1, Ordering::Relaxed);
            return Ok(());
        }
        self.solved = false;
        for (&p, v) in self.red.dyn_idx.iter().zip(xs) {
            self.work.x[p] = *v;
        }
        self.red.solve_algebraic_to(u, d, &mut self.work, self.tol)?;
        self.last_in.clear();
        self.last_in.extend_from_slice(xs);
        self.last_in.extend_from_slice(u);
        self.last_in.extend_from_slice(d);
        self.solved = true;
        Ok(())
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
        self.solved = false;
        for (k, &p) in self.red.dyn_idx.iter().enumerate() {
            xs[k] = x[p];
        }
    }
    #[inline]
    fn derivative(&mut self, xs: &[f64], u: &[f64], d: &[f64], dxs: &mut [f64]) -> Result<()> {
        self.solved = false;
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
#[path = "reduced_tests.rs"]
mod tests;
