//! The N-tray binary distillation column of the paper's eq. (27)/(28).
//!
//! Trays `0..n` from the top (0 = total condenser, n-1 = reboiler), feed tray `feed` in
//! `1..=n-2`, constant molar overflow, saturated-liquid feed. Inputs `u = (L, V)`, disturbances
//! `d = (F, zF)`. With `y_p = y(x_p)` and the liquid flows `Lin_p` (into tray p from above) and
//! `Lout_p` (leaving tray p downwards) equal to `L` above the feed and `L + F` from it down:
//!
//! ```text
//! M_0 x_0'   = V y_1 - V x_0                                  (condenser, D = V - L)
//! M_p x_p'   = V (y_{p+1} - y_p) + Lin_p x_{p-1} - Lout_p x_p (+ F zF on the feed tray)
//! M_N x_N'   = (L + F) x_{N-1} - (L + F - V) x_N - V y_N      (reboiler, B = L + F - V)
//! ```
//! The right-hand sides before division by `M_p` are the tray *balances* `g_p(x, u, d)`.

use crate::error::{check_finite, check_len, num, Error, Result};
use crate::model::{Model, Violation, RANGE_TOL, RK4_REAL_LIMIT};
use crate::vle::Vle;

/// Largest change (K) of a bubble point predicted from the last one by its slope; beyond it the
/// last bubble point itself warm-starts the iteration.
const MAX_PREDICTION: f64 = 20.0;

/// Column geometry and thermodynamics. Construct with [`Column::new`].
#[derive(Debug, Clone, PartialEq)]
pub struct Column {
    n: usize,
    feed: usize,
    holdup: Vec<f64>,
    vle: Vle,
}

/// Per-tray scratch space: equilibrium `y`, `dy/dx` and bubble points (warm starts).
#[derive(Debug, Clone)]
pub struct VleProfile {
    pub y: Vec<f64>,
    pub dydx: Vec<f64>,
    pub temperature: Vec<f64>,
    /// `x` and `dT/dx` of the last evaluation per tray: the next bubble point is predicted as
    /// `T + dT/dx (x_new - x)` (one Newton correction instead of several).
    x_prev: Vec<f64>,
    dtdx: Vec<f64>,
}

impl VleProfile {
    pub fn new(n: usize) -> Self {
        VleProfile {
            y: vec![0.0; n],
            dydx: vec![0.0; n],
            temperature: vec![f64::NAN; n],
            x_prev: vec![f64::NAN; n],
            dtdx: vec![f64::NAN; n],
        }
    }
}

/// The tridiagonal Jacobian `d g / d x` (or `d f / d x`): `lower[p] = d/dx_{p-1}` (p >= 1),
/// `diag[p]`, `upper[p] = d/dx_{p+1}` (p <= n-2); unused ends are 0.
#[derive(Debug, Clone, PartialEq)]
pub struct Tridiagonal {
    pub lower: Vec<f64>,
    pub diag: Vec<f64>,
    pub upper: Vec<f64>,
}

impl Tridiagonal {
    /// The dense `n x n` matrix.
    pub fn dense(&self) -> nalgebra::DMatrix<f64> {
        let n = self.diag.len();
        nalgebra::DMatrix::from_fn(n, n, |r, c| match c as isize - r as isize {
            0 => self.diag[r],
            -1 => self.lower[r],
            1 => self.upper[r],
            _ => 0.0,
        })
    }
}

impl Column {
    /// `n` trays (>= 3), feed tray `feed` (0-based, in `1..=n-2`), holdups (one value for every
    /// tray, or one per tray; each finite and > 0).
    pub fn new(n: usize, feed: usize, holdup: &[f64], vle: Vle) -> Result<Self> {
        if n < 3 {
            return Err(Error::invalid(
                "trays",
                format!("at least 3 trays (condenser, feed, reboiler), got {n}"),
            ));
        }
        if feed < 1 || feed > n - 2 {
            return Err(Error::invalid(
                "feed_tray",
                format!("a tray strictly between condenser and reboiler, 2..={} counted from 1 at the top, got {}", n - 1, feed + 1),
            ));
        }
        let holdup = match holdup.len() {
            1 => vec![holdup[0]; n],
            m if m == n => holdup.to_vec(),
            m => return Err(Error::invalid("holdup", format!("a scalar or {n} values, got {m}"))),
        };
        if let Some(i) = holdup.iter().position(|m| !(m.is_finite() && *m > 0.0)) {
            return Err(Error::invalid(
                "holdup",
                format!("finite holdups > 0 (tray {} has {})", i + 1, holdup[i]),
            ));
        }
        vle.check()?;
        Ok(Column { n, feed, holdup, vle })
    }

    pub fn trays(&self) -> usize {
        self.n
    }
    pub fn feed(&self) -> usize {
        self.feed
    }
    pub fn holdup(&self) -> &[f64] {
        &self.holdup
    }
    pub fn vle(&self) -> &Vle {
        &self.vle
    }

    /// Checks a state and the inputs before they reach the kernels.
    pub fn check_args(&self, x: &[f64], u: &[f64], d: &[f64]) -> Result<()> {
        check_len("x", x, self.n)?;
        check_finite("x", x)?;
        check_len("u", u, 2)?;
        check_finite("u", u)?;
        check_len("d", d, 2)?;
        check_finite("d", d)
    }

    /// Checks a full tray state: `n` finite mole fractions in [0, 1]; `arg` names it.
    pub fn check_state(&self, arg: &str, x: &[f64]) -> Result<()> {
        check_len(arg, x, self.n)?;
        check_finite(arg, x)?;
        match x.iter().position(|v| !(0.0..=1.0).contains(v)) {
            None => Ok(()),
            Some(i) => {
                Err(Error::invalid(arg, format!("mole fractions in [0, 1] (tray {} holds {})", i + 1, x[i])))
            }
        }
    }

    /// The inputs of a run step checked for feasibility, as `Column.check_operating_point` does at
    /// the start: `L > 0`, `F > 0`, `D = V - L > 0`, `B = L + F - V > 0`, `zF` in [0, 1].
    /// O(1), allocates only the message of a failure.
    pub fn check_flows(u: &[f64], d: &[f64]) -> Option<Violation> {
        let (l, v, f, zf) = (u[0], u[1], d[0], d[1]);
        // `a > b` that is false for NaN, as a comparison clippy accepts
        let gt = |a: f64, b: f64| a.partial_cmp(&b) == Some(std::cmp::Ordering::Greater);
        let bad = if !gt(l, 0.0) {
            "the reflux L must be > 0"
        } else if !gt(f, 0.0) {
            "the feed flow F must be > 0"
        } else if !gt(v, l) {
            "the distillate D = V - L must be > 0 (V > L)"
        } else if !gt(l + f, v) {
            "the bottoms B = L + F - V must be > 0 (V < L + F)"
        } else if !(0.0..=1.0).contains(&zf) {
            "the feed composition zF must be in [0, 1]"
        } else {
            return None;
        };
        Some(Violation {
            what: format!(
                "infeasible column inputs (L = {}, V = {}, F = {}, zF = {}): {bad}",
                num(l),
                num(v),
                num(f),
                num(zf)
            ),
            cause: "the inputs u = (L, V) or d = (F, zF) left the column's operating range during the run; \
                    keep L < V < L + F, F > 0 and zF in [0, 1] over the whole horizon"
                .into(),
        })
    }

    /// The first tray of `xs` (the trays `trays[k]`, or all trays in order when `trays` is empty)
    /// outside [0, 1] by more than [`RANGE_TOL`] (or not finite), as a [`Violation`] whose cause
    /// names the step `dt`: the inputs were feasible (checked before the step), so RK4 at this
    /// step is the likely cause. O(n), allocates only on failure.
    pub fn check_range(
        &self,
        xs: &[f64],
        trays: &[usize],
        u: &[f64],
        d: &[f64],
        dt: f64,
    ) -> Option<Violation> {
        let range = -RANGE_TOL..=1.0 + RANGE_TOL;
        // branch-free over all trays (vectorises); the position only when one is out
        if xs.iter().fold(true, |ok, v| ok & range.contains(v)) {
            return None;
        }
        let k = xs.iter().position(|v| !range.contains(v))?;
        let tray = if trays.is_empty() { k } else { trays[k] };
        let what = format!(
            "the column left its physical range: tray {} holds the mole fraction {}, outside [0, 1]",
            tray + 1,
            num(xs[k])
        );
        let rate = self.fastest_rate_bound(xs, trays, u, d);
        let dts = num(dt);
        let cause = match rate {
            Some(r) if dt * r > RK4_REAL_LIMIT => format!(
                "the inputs of the step were feasible, so the likely cause is the step: dt = {dts} is too large \
                 for RK4 here (the column's fastest rate is at most {} /min by Gershgorin's bound on its \
                 Jacobian, and RK4 is stable for dt <= {} on it); reduce dt",
                num(r),
                num(RK4_REAL_LIMIT / r)
            ),
            _ => format!(
                "the inputs of the step were feasible, so the likely cause is the step: dt = {dts} too large for \
                 RK4 at this point of the run (or inputs that change too fast); reduce dt"
            ),
        };
        Some(Violation { what, cause })
    }

    /// Gershgorin's bound on the largest |eigenvalue| of `df/dx` at `xs` clipped to [0, 1], for the
    /// full column (`trays` empty; `None` for a reduced one, whose aggregated holdups and algebraic
    /// trays give other rates). Called only when a check fails (it allocates).
    fn fastest_rate_bound(&self, xs: &[f64], trays: &[usize], u: &[f64], d: &[f64]) -> Option<f64> {
        if !trays.is_empty() {
            return None;
        }
        let n = self.n;
        let x: Vec<f64> = xs.iter().map(|v| if v.is_finite() { v.clamp(0.0, 1.0) } else { 0.5 }).collect();
        let mut prof = VleProfile::new(n);
        self.vle_profile(&x, &mut prof).ok()?;
        let mut jac = Tridiagonal { lower: vec![0.0; n], diag: vec![0.0; n], upper: vec![0.0; n] };
        self.balance_jacobian(&prof, u, d, &mut jac);
        let r = (0..n)
            .map(|p| (jac.lower[p].abs() + jac.diag[p].abs() + jac.upper[p].abs()) / self.holdup[p])
            .fold(0.0, f64::max);
        r.is_finite().then_some(r)
    }

    /// Fills `prof` with `y(x_p)`, `dy/dx(x_p)` (bubble points warm-started from `prof`).
    /// States are clipped to [0, 1] for the VLE only (RK4 stages may step a hair outside).
    #[inline]
    pub fn vle_profile(&self, x: &[f64], prof: &mut VleProfile) -> Result<()> {
        let VleProfile { y, dydx, temperature, x_prev, dtdx } = prof;
        let rows =
            y.iter_mut().zip(dydx.iter_mut()).zip(temperature.iter_mut()).zip(x_prev.iter_mut()).zip(dtdx);
        for (xp, ((((y, k), t), xo), dt)) in x.iter().zip(rows).take(self.n) {
            let xp = xp.clamp(0.0, 1.0);
            // the prediction only for a small move: after a jump (an estimate clipped from 0 to 1)
            // the slope at the old point can send the guess thousands of kelvin away, where the
            // warm-started iteration creeps (seen as a bubble point not converging at x = 1)
            let guess = match *t + *dt * (xp - *xo) {
                g if dt.is_finite() && (g - *t).abs() <= MAX_PREDICTION => g,
                _ => *t,
            };
            let pt = self.vle.eval(xp, guess)?;
            *y = pt.y;
            *k = pt.dydx;
            *t = pt.temperature;
            *dt = pt.dtdx;
            *xo = xp;
        }
        Ok(())
    }

    /// `prof.y` and `prof.dydx` at `x` (what the balances and their Jacobian need): with constant
    /// volatility in one branch-free pass (no temperatures), otherwise [`Column::vle_profile`].
    #[inline]
    pub fn vle_slopes(&self, x: &[f64], prof: &mut VleProfile) -> Result<()> {
        if let Vle::ConstantVolatility { alpha } = self.vle {
            let am1 = alpha - 1.0;
            for ((yp, kp), xp) in prof.y.iter_mut().zip(prof.dydx.iter_mut()).zip(&x[..self.n]) {
                let xc = xp.clamp(0.0, 1.0);
                let r = 1.0 / (1.0 + am1 * xc);
                *yp = alpha * xc * r;
                *kp = alpha * r * r;
            }
            Ok(())
        } else {
            self.vle_profile(x, prof)
        }
    }

    /// Tray balances `g_p = M_p x_p'` given the equilibrium vapour `y`.
    #[inline]
    pub fn balances(&self, x: &[f64], y: &[f64], u: &[f64], d: &[f64], out: &mut [f64]) {
        self.sections::<false>(x, y, u, d, out);
    }

    /// `x' = f(x, u, d)`, i.e. the balances divided by the holdups.
    ///
    /// The hot path of every column simulation: with constant volatility only `y` is computed
    /// (no slopes), and the balances run section by section (rectifying, feed, stripping) so
    /// that the loop bodies carry no branches.
    #[inline]
    pub fn rhs(&self, x: &[f64], u: &[f64], d: &[f64], prof: &mut VleProfile, out: &mut [f64]) -> Result<()> {
        self.equilibrium(x, prof)?;
        self.sections::<true>(x, &prof.y, u, d, out);
        Ok(())
    }

    /// The balances `g(x, u, d)` (what [`Column::rhs`] divides by the holdups), by the same fast
    /// path: the nonlinear observer's predictor.
    #[inline]
    pub fn balances_at(
        &self,
        x: &[f64],
        u: &[f64],
        d: &[f64],
        prof: &mut VleProfile,
        out: &mut [f64],
    ) -> Result<()> {
        self.equilibrium(x, prof)?;
        self.sections::<false>(x, &prof.y, u, d, out);
        Ok(())
    }

    /// The equilibrium vapour `prof.y` at `x`: with constant volatility only `y` (no slopes, no
    /// temperatures), otherwise the full VLE profile.
    #[inline]
    fn equilibrium(&self, x: &[f64], prof: &mut VleProfile) -> Result<()> {
        if let Vle::ConstantVolatility { alpha } = self.vle {
            let am1 = alpha - 1.0;
            for (yp, xp) in prof.y.iter_mut().zip(&x[..self.n]) {
                let xc = xp.clamp(0.0, 1.0);
                *yp = alpha * xc / (1.0 + am1 * xc);
            }
            Ok(())
        } else {
            self.vle_profile(x, prof)
        }
    }

    /// The balances section by section (rectifying, feed, stripping), divided by the holdups when
    /// `DIVIDE`: loop bodies without branches.
    #[inline]
    fn sections<const DIVIDE: bool>(&self, x: &[f64], y: &[f64], u: &[f64], d: &[f64], out: &mut [f64]) {
        let n = self.n;
        let (x, y, out, m) = (&x[..n], &y[..n], &mut out[..n], &self.holdup[..n]);
        let scale = |p: usize, g: f64| if DIVIDE { g / m[p] } else { g };
        let (l, v, f, zf) = (u[0], u[1], d[0], d[1]);
        let lf = l + f;
        let fd = self.feed;
        out[0] = scale(0, v * (y[1] - x[0]));
        for p in 1..fd {
            out[p] = scale(p, v * (y[p + 1] - y[p]) + l * (x[p - 1] - x[p]));
        }
        out[fd] = scale(fd, v * (y[fd + 1] - y[fd]) + l * x[fd - 1] - lf * x[fd] + f * zf);
        for p in fd + 1..n - 1 {
            out[p] = scale(p, v * (y[p + 1] - y[p]) + lf * (x[p - 1] - x[p]));
        }
        out[n - 1] = scale(n - 1, lf * x[n - 2] - (lf - v) * x[n - 1] - v * y[n - 1]);
    }

    /// Jacobian of the balances `d g / d x` (tridiagonal) from a filled VLE profile, section by
    /// section as [`Column::balances`] (loop bodies without branches).
    #[inline]
    pub fn balance_jacobian(&self, prof: &VleProfile, u: &[f64], d: &[f64], jac: &mut Tridiagonal) {
        let n = self.n;
        let (l, v, f) = (u[0], u[1], d[0]);
        let lf = l + f;
        let fd = self.feed;
        let (k, lower, diag, upper) =
            (&prof.dydx[..n], &mut jac.lower[..n], &mut jac.diag[..n], &mut jac.upper[..n]);
        lower[0] = 0.0;
        diag[0] = -v;
        upper[0] = v * k[1];
        // (Lin_p, Lout_p): (L, L) above the feed, (L, L + F) on it, (L + F, L + F) below
        let mut rows = |range: std::ops::Range<usize>, lin: f64, lout: f64| {
            for p in range {
                lower[p] = lin;
                diag[p] = -v * k[p] - lout;
                upper[p] = v * k[p + 1];
            }
        };
        rows(1..fd, l, l);
        rows(fd..fd + 1, l, lf);
        rows(fd + 1..n - 1, lf, lf);
        lower[n - 1] = lf;
        diag[n - 1] = -(lf - v) - v * k[n - 1];
        upper[n - 1] = 0.0;
    }

    /// Sensitivities of the balances to `u = (L, V)` and `d = (F, zF)`: `n x 2` row-major each.
    pub fn balance_input_jacobian(&self, x: &[f64], y: &[f64], d: &[f64], du: &mut [f64], dd: &mut [f64]) {
        let n = self.n;
        let (f, zf) = (d[0], d[1]);
        // Row 0: g = V (y1 - x0)
        du[0] = 0.0;
        du[1] = y[1] - x[0];
        dd[0] = 0.0;
        dd[1] = 0.0;
        for p in 1..n - 1 {
            du[2 * p] = x[p - 1] - x[p];
            du[2 * p + 1] = y[p + 1] - y[p];
            // F enters Lin below the feed and Lout from the feed down.
            let din = if p > self.feed { 1.0 } else { 0.0 };
            let dout = if p >= self.feed { 1.0 } else { 0.0 };
            dd[2 * p] = din * x[p - 1] - dout * x[p];
            dd[2 * p + 1] = 0.0;
        }
        dd[2 * self.feed] += zf;
        dd[2 * self.feed + 1] = f;
        du[2 * (n - 1)] = x[n - 2] - x[n - 1];
        du[2 * (n - 1) + 1] = x[n - 1] - y[n - 1];
        dd[2 * (n - 1)] = x[n - 2] - x[n - 1];
        dd[2 * (n - 1) + 1] = 0.0;
    }
}

/// The full column as a [`Model`]: every tray is integrated, and the full state is the
/// integrated one.
#[derive(Debug, Clone)]
pub struct ColumnModel {
    col: Column,
    prof: VleProfile,
}

impl ColumnModel {
    pub fn new(col: Column) -> Self {
        let prof = VleProfile::new(col.trays());
        ColumnModel { col, prof }
    }
    pub fn column(&self) -> &Column {
        &self.col
    }
    /// The balances `g(x, u, d)` at the full state `x` into `out` (the derivative before division
    /// by the holdups, [`Column::balances_at`]): what a nonlinear observer predicts with.
    #[inline]
    pub fn balances(&mut self, x: &[f64], u: &[f64], d: &[f64], out: &mut [f64]) -> Result<()> {
        self.col.balances_at(x, u, d, &mut self.prof, out)
    }
}

impl Model for ColumnModel {
    fn n_integrated(&self) -> usize {
        self.col.n
    }
    fn n_states(&self) -> usize {
        self.col.n
    }
    fn input_widths(&self) -> Option<(usize, usize)> {
        Some((2, 2))
    }
    fn check_state(&self, x: &[f64]) -> Result<()> {
        self.col.check_state("x0", x)
    }
    fn integrated_state(&mut self, x: &[f64], xs: &mut [f64]) {
        xs.copy_from_slice(x);
    }
    #[inline]
    fn derivative(&mut self, xs: &[f64], u: &[f64], d: &[f64], dxs: &mut [f64]) -> Result<()> {
        self.col.rhs(xs, u, d, &mut self.prof, dxs)
    }
    fn full_state_into(&self, xs: &[f64], x: &mut [f64]) {
        x.copy_from_slice(xs);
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
        self.col.check_range(xs, &[], u, d, dt)
    }
}

#[cfg(test)]
#[path = "column_tests.rs"]
mod tests;
