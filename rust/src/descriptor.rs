//! Linear (polytopic) descriptor plants `E x' = sum_i w_i (A_i x + B_i u + R_i d + offset_i)`,
//! integrated in SVD coordinates (the output `y = C x` is the closed loop's business).
//!
//! With `E = U_s S V^T` and `xi = V^T x`, the equations `U_s^T (...)` split into `r = rank E`
//! differential rows `s_j xi1_j' = (A~ xi + b~)_j` and `n - r` algebraic rows
//! `0 = A~21 xi1 + A~22 xi2 + b~2`. The algebraic coordinates are eliminated exactly (index 1
//! means `A~22` is invertible): `xi2 = K xi1 + c`, `K = -A~22^{-1} A~21`, `c = -A~22^{-1} b~2`,
//! so the differential rows are `xi1' = (A~11 + A~12 K) xi1 / s + (b~1 + A~12 c) / s`. These are
//! formed once per change of the weights or inputs (held over a step: once per step at most),
//! and an RK4 stage is two small affine products (the derivative and `x = V xi`).

use nalgebra::{DMatrix, DVector, DVectorView, DVectorViewMut};

use crate::check::{check_args, Arg};
use crate::error::{num, Error, Result};
use crate::model::{Model, Violation, GROWTH};
use crate::scheduler::{blend, Scheduler, Source};
use crate::small;

#[derive(Debug, Clone, PartialEq)]
pub struct DescriptorPlant {
    n: usize,
    r: usize,
    nu: usize,
    l: usize,
    /// Per vertex: `U_s^T A_i V` (n x n), `U_s^T B_i` (n x nu), `U_s^T R_i` (n x l), and the
    /// transformed affine term `U_s^T offset_i` (n).
    at: Vec<DMatrix<f64>>,
    /// `[U_s^T B_i  U_s^T R_i  U_s^T offset_i]` (n x (nu + l + 1)): `b~ = bro [u; d; 1]`.
    bro: Vec<DMatrix<f64>>,
    /// The largest `|offset|` entry of the vertices: part of a run's scale (the growth bound).
    offset_scale: f64,
    sr: Vec<f64>,
    v: DMatrix<f64>,
}

/// Scratch space: the blend of the vertices and the plant with its algebraic part eliminated,
/// kept while the weights and inputs stay the same (they are held over a step, so the four RK4
/// stages share them and a stage is two small affine products).
#[derive(Debug, Clone)]
pub struct DescriptorWork {
    a: DMatrix<f64>,
    bro: DMatrix<f64>,
    b: DVector<f64>,
    /// `-A22^{-1} [A21 b2] = [K c]` (`(n - r) x (r + 1)`): the algebraic coordinates are
    /// `xi2 = K xi1 + c`.
    kc: DMatrix<f64>,
    /// `xi1' = ar xi1 + br`: `(A11 + A12 K) / s` and `(b1 + A12 c) / s` (row `i` over `s_i`).
    ar: DMatrix<f64>,
    br: DVector<f64>,
    /// `x = V xi = p xi1 + q`: `V1 + V2 K` and `V2 c`.
    p: DMatrix<f64>,
    q: DVector<f64>,
    /// `[weights; u; d]` of the matrices above (valid when `cached`).
    key: Vec<f64>,
    cached: bool,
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

/// Vertex `i` of a row-major stack of `rows x cols` matrices.
fn vertex(stack: &[f64], i: usize, rows: usize, cols: usize) -> DMatrix<f64> {
    DMatrix::from_row_slice(rows, cols, &stack[i * rows * cols..(i + 1) * rows * cols])
}

impl DescriptorPlant {
    /// Transformed stacks (row-major, leading axis = vertex): `at = U_s^T A_i V (j,n,n)`,
    /// `bt (j,n,nu)`, `rt (j,n,l)`, `offset_t = U_s^T offset_i (j,n)`, the nonzero singular values
    /// `sr (r)`, `v = V (n,n)` (`x = V xi`).
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        s: PlantShape,
        at: &[f64],
        bt: &[f64],
        rt: &[f64],
        offset_t: &[f64],
        sr: &[f64],
        v: &[f64],
    ) -> Result<Self> {
        let PlantShape { n, r, nu, l, j } = s;
        if n == 0 || j == 0 || r > n {
            return Err(Error::invalid("plant", "n >= 1 states, 1 <= J vertices and rank E <= n"));
        }
        check_args(&[
            Arg::per_vertex("A", at, j, n, n),
            Arg::per_vertex("B", bt, j, n, nu),
            Arg::per_vertex("R", rt, j, n, l),
            Arg::per_vertex_vector("offset", offset_t, j, n),
            Arg::vector("singular values of E", sr, r),
            Arg::matrix("V", v, n, n),
        ])?;
        if sr.iter().any(|&x| x <= 0.0) {
            return Err(Error::invalid("E", "positive nonzero singular values"));
        }
        Ok(DescriptorPlant {
            n,
            r,
            nu,
            l,
            at: (0..j).map(|i| vertex(at, i, n, n)).collect(),
            bro: (0..j)
                .map(|i| {
                    let mut m = DMatrix::zeros(n, nu + l + 1);
                    m.columns_mut(0, nu).copy_from(&vertex(bt, i, n, nu));
                    m.columns_mut(nu, l).copy_from(&vertex(rt, i, n, l));
                    m.column_mut(nu + l).copy_from_slice(&offset_t[i * n..(i + 1) * n]);
                    m
                })
                .collect(),
            offset_scale: offset_t.iter().fold(0.0, |m: f64, v| m.max(v.abs())),
            sr: sr.to_vec(),
            v: DMatrix::from_row_slice(n, n, v),
        })
    }

    pub fn shape(&self) -> PlantShape {
        PlantShape { n: self.n, r: self.r, nu: self.nu, l: self.l, j: self.at.len() }
    }

    pub fn work(&self) -> DescriptorWork {
        let (n, r) = (self.n, self.r);
        DescriptorWork {
            a: DMatrix::zeros(n, n),
            bro: DMatrix::zeros(n, self.nu + self.l + 1),
            b: DVector::zeros(n),
            kc: DMatrix::zeros(n - r, r + 1),
            ar: DMatrix::zeros(r, r),
            br: DVector::zeros(r),
            p: DMatrix::zeros(n, r),
            q: DVector::zeros(n),
            key: vec![0.0; self.at.len() + self.nu + self.l],
            cached: false,
        }
    }

    /// The matrices of `w` for weights `wt` and inputs `u`, `d`, made when these changed since the
    /// last call: the blend of the vertices and the elimination of the algebraic coordinates
    /// (`A22 xi2 = -(A21 xi1 + b2)`, index 1: `A22` invertible), by an LU of `A22` on the stack
    /// for blocks up to 8 x 8 ([`small::solve_in_place`]).
    pub fn prepare(&self, u: &[f64], d: &[f64], wt: &[f64], w: &mut DescriptorWork) -> Result<()> {
        let (n, r, nu) = (self.n, self.r, self.nu);
        let (m, j) = (n - r, self.at.len());
        if w.cached && w.key[..j] == *wt && w.key[j..j + nu] == *u && w.key[j + nu..] == *d {
            return Ok(());
        }
        w.cached = false;
        blend(&mut w.a, &self.at, wt);
        blend(&mut w.bro, &self.bro, wt);
        let (bm, rest) = w.bro.as_slice().split_at(n * nu);
        let (rm, offset) = rest.split_at(n * self.l);
        small::affine_columns2(bm, u, rm, d, offset, w.b.as_mut_slice());
        w.kc.view_mut((0, 0), (m, r)).copy_from(&w.a.view((r, 0), (m, r)));
        w.kc.column_mut(r).copy_from(&w.b.rows_range(r..));
        w.kc.neg_mut();
        if !small::solve_in_place(w.a.view((r, r), (m, m)), &mut w.kc) || w.kc.iter().any(|v| !v.is_finite())
        {
            return Err(Error::NoConvergence {
                what: "algebraic solve of the descriptor plant".into(),
                detail: "the algebraic block A22 is singular at this point: the plant is not of index 1"
                    .into(),
            });
        }
        let (k, c) = (w.kc.columns(0, r), w.kc.column(r));
        let a12 = w.a.view((0, r), (r, m));
        w.ar.copy_from(&w.a.view((0, 0), (r, r)));
        w.ar.gemm(1.0, &a12, &k, 1.0);
        w.br.copy_from(&w.b.rows_range(..r));
        w.br.gemv(1.0, &a12, &c, 1.0);
        for (i, &s) in self.sr.iter().enumerate() {
            w.ar.row_mut(i).apply(|v| *v /= s);
            w.br[i] /= s;
        }
        let v2 = self.v.columns(r, m);
        w.p.copy_from(&self.v.columns(0, r));
        w.p.gemm(1.0, &v2, &k, 1.0);
        w.q.gemv(1.0, &v2, &c, 0.0);
        w.key[..j].copy_from_slice(wt);
        w.key[j..j + nu].copy_from_slice(u);
        w.key[j + nu..].copy_from_slice(d);
        w.cached = true;
        Ok(())
    }

    /// Whether `w` holds the matrices of the inputs `u`, `d` (of the last [`DescriptorPlant::prepare`]).
    #[inline]
    pub fn prepared_for(&self, u: &[f64], d: &[f64], w: &DescriptorWork) -> bool {
        let at = w.key.len() - self.nu - self.l;
        w.cached && w.key[at..at + self.nu] == *u && w.key[at + self.nu..] == *d
    }

    /// `dxi1` at `xi1` with the matrices of the last [`DescriptorPlant::prepare`].
    #[inline]
    pub fn rhs_prepared(&self, xi1: &[f64], w: &DescriptorWork, dxi1: &mut [f64]) {
        small::affine_columns(w.ar.as_slice(), xi1, w.br.as_slice(), dxi1);
    }

    /// `dxi1 = (A~ xi + b~)[..r] / s` with the algebraic part `xi2 = K xi1 + c` eliminated.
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
        self.prepare(u, d, wt, w)?;
        self.rhs_prepared(xi1, w, dxi1);
        Ok(())
    }

    /// The full state `x = V xi` at `xi1` (its algebraic part solved) for the weights and inputs
    /// of the last [`DescriptorPlant::rhs`] call, into `x`.
    #[inline]
    pub fn full_state_into(&self, w: &DescriptorWork, xi1: &[f64], x: &mut [f64]) {
        small::affine_columns(w.p.as_slice(), xi1, w.q.as_slice(), x);
    }

    /// Length of the integrated state: the `r = rank E` differential coordinates.
    pub fn n_integrated(&self) -> usize {
        self.r
    }

    /// Length of the full state `x`.
    pub fn n_states(&self) -> usize {
        self.n
    }

    /// `xi1 = (V^T x)[..r]`: the differential coordinates of a full state, into `xi1`.
    pub fn differential_coordinates(&self, x: &[f64], xi1: &mut [f64]) {
        let x = DVectorView::from_slice(x, self.n);
        DVectorViewMut::from_slice(xi1, self.r).gemv_tr(1.0, &self.v.columns_range(..self.r), &x, 0.0);
    }
}

/// A polytopic descriptor plant as a [`Model`]: the differential coordinates are integrated, the
/// weights follow the known input `u` (a plant's own state cannot schedule it).
#[derive(Debug, Clone)]
pub struct DescriptorModel {
    plant: DescriptorPlant,
    sched: Scheduler,
    work: DescriptorWork,
    /// The weights of the `u` of `work` (the plant's schedule is on `u` only, so they change with
    /// it: both are kept while `u` and `d` are the same, i.e. over a step).
    wt: Vec<f64>,
}

impl DescriptorModel {
    pub fn new(plant: DescriptorPlant, sched: Scheduler) -> Result<Self> {
        let j = plant.at.len();
        if sched.n_vertices() != j {
            return Err(Error::invalid(
                "plant scheduler",
                format!("{j} vertices (the plant's), got {}", sched.n_vertices()),
            ));
        }
        if sched.signals().iter().any(|(s, _)| *s == Source::Y) {
            return Err(Error::invalid("plant scheduler", "scheduling on u only (y depends on the state)"));
        }
        sched.check_signals(plant.nu, 0, 0)?;
        let work = plant.work();
        Ok(DescriptorModel { plant, sched, work, wt: vec![0.0; j] })
    }
    pub fn plant(&self) -> &DescriptorPlant {
        &self.plant
    }
}

impl Model for DescriptorModel {
    fn n_integrated(&self) -> usize {
        self.plant.r
    }
    fn n_states(&self) -> usize {
        self.plant.n
    }
    fn input_widths(&self) -> Option<(usize, usize)> {
        Some((self.plant.nu, self.plant.l))
    }
    fn n_weights(&self) -> usize {
        self.wt.len()
    }
    fn check_state(&self, x: &[f64]) -> Result<()> {
        crate::error::check_len("x0", x, self.plant.n)?;
        crate::error::check_finite("x0", x)
    }
    fn integrated_state(&mut self, x: &[f64], xs: &mut [f64]) {
        self.plant.differential_coordinates(x, xs);
    }
    #[inline]
    fn derivative(&mut self, xs: &[f64], u: &[f64], d: &[f64], dxs: &mut [f64]) -> Result<()> {
        if !self.plant.prepared_for(u, d, &self.work) {
            self.sched.weights(u, &[], &[], &mut self.wt);
            self.plant.prepare(u, d, &self.wt, &mut self.work)?;
        }
        self.plant.rhs_prepared(xs, &self.work, dxs);
        Ok(())
    }
    fn full_state_into(&self, xs: &[f64], x: &mut [f64]) {
        self.plant.full_state_into(&self.work, xs, x);
    }
    fn weights(&self) -> &[f64] {
        &self.wt
    }
    /// The state may not grow past [`GROWTH`] times the run's scale (and the plant's offsets): a
    /// linear plant has no physical range, so this catches a blow-up long before it overflows.
    #[inline]
    fn check_integrated(
        &mut self,
        xs: &[f64],
        u: &[f64],
        d: &[f64],
        _dt: f64,
        scale: f64,
    ) -> Option<Violation> {
        // the vertices' largest offset is part of the run's scale (the growth bound)
        let scale = scale.max(self.plant.offset_scale);
        let bound = GROWTH * scale;
        if xs.iter().fold(true, |ok, v| ok & (v.abs() <= bound)) {
            return None;
        }
        let k = xs.iter().position(|v| !v.is_finite() || v.abs() > bound)?;
        // the full state (algebraic part solved) names the state that grew; on failure only
        let n = self.plant.n;
        let mut dx = vec![0.0; xs.len()];
        let mut x = vec![0.0; n];
        let what = if self.derivative(xs, u, d, &mut dx).is_ok() {
            self.full_state_into(xs, &mut x);
            let i = (0..n).max_by(|&a, &b| x[a].abs().total_cmp(&x[b].abs())).unwrap_or(0);
            format!(
                "state x[{i}] = {} of the linear plant grew past {GROWTH:.0e} times the run's scale",
                num(x[i])
            )
        } else {
            format!("differential coordinate {k} = {} of the linear plant grew past {GROWTH:.0e} times the run's scale", num(xs[k]))
        };
        Some(Violation {
            what: format!("{what} ({}: the largest of 1, |x0|, |u|, |d| and |offset|)", num(scale)),
            cause: "likely causes: an unstable plant (or vertex), a dt too large for RK4 (see puio.rk4_max_step; \
                    check_step=False skips that check), or inputs far out of scale"
                .into(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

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

    #[test]
    fn a_singular_algebraic_block_is_an_error_not_a_nan() {
        // x1' = -x1, 0 = 0 x2 + x1: not of index 1
        let s = PlantShape { n: 2, r: 1, nu: 1, l: 0, j: 1 };
        let plant = DescriptorPlant::new(
            s,
            &[-1.0, 0.0, 1.0, 0.0],
            &[0.0, 0.0],
            &[],
            &[0.0, 0.0],
            &[1.0],
            &[1.0, 0.0, 0.0, 1.0],
        )
        .unwrap();
        let mut w = plant.work();
        let mut dx = [0.0];
        assert!(matches!(
            plant.rhs(&[0.4], &[1.0], &[], &[1.0], &mut w, &mut dx),
            Err(Error::NoConvergence { .. })
        ));
    }
}
