//! The sampled-data observer on recorded or live samples: one integration path behind both
//! `puio.estimate` (a whole record) and `puio.OnlineEstimator` (one sample or a block at a time),
//! so the two agree by construction.
//!
//! The observer state `s = [z; dhat]` sits at the time `t` of the last sample, with that sample's
//! `u` and `y` held. [`Sampled::advance`] to a new sample at `t' > t` integrates over `[t, t')`
//! with the held sample, in `m` RK4 substeps of length `(t' - t) / m` (`m = 1` when the interval is
//! within the stable RK4 step `h` of the observer, else `ceil((t' - t) / (0.95 h))`, or a fixed
//! `m`), then holds the new sample. Any spacing is allowed.
//!
//! A missing measurement (NaN in one sensor of a sample) is handled by the observer's formulation:
//! - with an innovation map (a nonlinear observer with `M = 0`: its `y` enters only through the
//!   innovation `y - h(xhat)`), the sensor's innovation is masked over the interval: at every RK4
//!   stage its `y` is replaced by the observer's own prediction `h_j(xhat)`, so the sensor's rows
//!   of the correction are zero (the model predicts alone);
//! - otherwise (a PI observer, whose `y` also enters through `L y` and `M y`, or a nonlinear one
//!   with `M != 0`), the sensor's last finite value is held (refused before it has one).

use crate::error::{num, Error, Result};
use crate::observer::Observer;
use crate::output::Output;
use crate::rk4::{Ode, Rk4};

/// Most RK4 substeps one sample interval may take: a time axis in the wrong unit (seconds for
/// minutes) is refused instead of integrated with millions of steps.
pub const MAX_SUBSTEPS: usize = 1_000_000;

/// How many RK4 substeps an interval takes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Substeps {
    /// `1` when the interval is at most `h` (the observer's stable RK4 step), else
    /// `ceil(dt / (0.95 h))` (`h = inf`: always one).
    Stable(f64),
    /// A fixed number per interval.
    Fixed(usize),
}

impl Substeps {
    fn count(&self, dt: f64) -> usize {
        match *self {
            Substeps::Fixed(m) => m,
            Substeps::Stable(h) => {
                if dt <= h {
                    1
                } else {
                    let m = (dt / (0.95 * h)).ceil();
                    if m.is_finite() && m < MAX_SUBSTEPS as f64 {
                        m as usize
                    } else {
                        MAX_SUBSTEPS + 1
                    }
                }
            }
        }
    }
}

/// The observer with the held sample: what RK4 integrates over one interval.
struct Held<O: Observer> {
    obs: O,
    u: Vec<f64>,
    /// The held measurement (missing sensors: their last finite value when held, or anything when
    /// masked: it is replaced at every stage).
    y: Vec<f64>,
    /// Sensors whose innovation is masked over the interval.
    masked: Vec<bool>,
    any_masked: bool,
    /// The observer's output map, when its formulation allows masking.
    output: Option<Output>,
    hy: Vec<f64>,
    ysub: Vec<f64>,
}

impl<O: Observer> Held<O> {
    /// The measurement the observer sees at state `s`: the held `y`, its masked sensors replaced by
    /// the observer's prediction `h(xhat(s))`, into `self.ysub`.
    fn substitute(&mut self, s: &[f64]) -> Result<()> {
        self.ysub.copy_from_slice(&self.y);
        if !self.any_masked {
            return Ok(());
        }
        let Held { obs, u, output, hy, ysub, masked, .. } = self;
        let out =
            output.as_mut().ok_or_else(|| Error::invalid("y", "no masked sensors without an output map"))?;
        let (xhat, _) = obs.estimate(s, u, ysub)?;
        out.apply(xhat, hy)?;
        for ((v, h), m) in ysub.iter_mut().zip(hy.iter()).zip(masked.iter()) {
            if *m {
                *v = *h;
            }
        }
        Ok(())
    }
}

impl<O: Observer> Ode for Held<O> {
    fn dim(&self) -> usize {
        self.obs.dim()
    }
    #[inline]
    fn rhs(&mut self, _t: f64, _step: usize, s: &[f64], ds: &mut [f64]) -> Result<()> {
        if self.any_masked {
            self.substitute(s)?;
            let Held { obs, u, ysub, .. } = self;
            obs.derivative(s, u, ysub, ds)
        } else {
            let Held { obs, u, y, .. } = self;
            obs.derivative(s, u, y, ds)
        }
    }
}

/// The saved state of a [`Sampled`] observer (everything its next step depends on, apart from
/// the warm starts of its solvers).
#[derive(Debug, Clone, PartialEq)]
pub struct SampledState {
    pub t: f64,
    pub s: Vec<f64>,
    pub u: Vec<f64>,
    pub y: Vec<f64>,
    pub y_last: Vec<f64>,
    pub masked: Vec<bool>,
    pub scale: f64,
    pub steps: usize,
}

/// A sampled-data observer on its samples (see the module docs).
pub struct Sampled<O: Observer> {
    held: Held<O>,
    rk: Rk4,
    s: Vec<f64>,
    t: f64,
    /// Each sensor's last finite value (NaN before the first).
    y_last: Vec<f64>,
    substeps: Substeps,
    scale: f64,
    /// RK4 steps taken so far.
    steps: usize,
}

impl<O: Observer> Sampled<O> {
    /// The observer at its first sample `(t0, u0, y0)` with the observer state `s0 = [z; dhat]`;
    /// `output`: the observer's output map when its formulation allows masking a sensor.
    pub fn new(
        obs: O,
        s0: Vec<f64>,
        (t0, u0, y0): (f64, &[f64], &[f64]),
        substeps: Substeps,
        output: Option<Output>,
    ) -> Result<Self> {
        let sh = obs.shape();
        if s0.len() != obs.dim() {
            return Err(Error::invalid(
                "observer start",
                format!("{} values [z; dhat], got {}", obs.dim(), s0.len()),
            ));
        }
        crate::error::check_finite("observer start", &s0)?;
        if let Substeps::Fixed(0) = substeps {
            return Err(Error::invalid("substeps", "an integer >= 1"));
        }
        if let Substeps::Stable(h) = substeps {
            if h.is_nan() || h <= 0.0 {
                return Err(Error::invalid("step bound", format!("a step > 0, got {h}")));
            }
        }
        let p = sh.p;
        let held = Held {
            obs,
            u: vec![0.0; sh.nu],
            y: vec![0.0; p],
            masked: vec![false; p],
            any_masked: false,
            output,
            hy: vec![0.0; p],
            ysub: vec![0.0; p],
        };
        let scale = s0.iter().fold(1.0f64, |m, v| m.max(v.abs()));
        let mut me = Sampled {
            held,
            rk: Rk4::new(s0.len()),
            s: s0,
            t: t0,
            y_last: vec![f64::NAN; p],
            substeps,
            scale,
            steps: 0,
        };
        if !t0.is_finite() {
            return Err(Error::invalid("t", format!("finite sample times, got {t0}")));
        }
        me.take_sample(u0, y0)?;
        Ok(me)
    }

    /// The observer state `[z; dhat]`.
    pub fn state(&self) -> &[f64] {
        &self.s
    }

    pub fn time(&self) -> f64 {
        self.t
    }

    pub fn observer(&self) -> &O {
        &self.held.obs
    }

    /// Everything the next step depends on.
    pub fn save(&self) -> SampledState {
        SampledState {
            t: self.t,
            s: self.s.clone(),
            u: self.held.u.clone(),
            y: self.held.y.clone(),
            y_last: self.y_last.clone(),
            masked: self.held.masked.clone(),
            scale: self.scale,
            steps: self.steps,
        }
    }

    /// Puts back a saved state (its lengths checked).
    pub fn restore(&mut self, st: SampledState) -> Result<()> {
        let sh = self.held.obs.shape();
        let ok = st.s.len() == self.s.len()
            && st.u.len() == sh.nu
            && st.y.len() == sh.p
            && st.y_last.len() == sh.p
            && st.masked.len() == sh.p;
        if !ok {
            return Err(Error::invalid("state", "a saved state of this observer (its lengths differ)"));
        }
        if st.masked.iter().any(|m| *m) && self.held.output.is_none() {
            return Err(Error::invalid("state", "no masked sensors for an observer that holds them"));
        }
        crate::error::check_finite("state", &st.s)?;
        self.t = st.t;
        self.s = st.s;
        self.held.u = st.u;
        self.held.y = st.y;
        self.y_last = st.y_last;
        self.held.any_masked = st.masked.iter().any(|m| *m);
        self.held.masked = st.masked;
        self.scale = st.scale;
        self.steps = st.steps;
        Ok(())
    }

    /// Holds the sample `(u, y)` from now on: a NaN in `y` masked or held (see the module docs).
    // one index over the sensor's entries of four arrays
    #[allow(clippy::needless_range_loop)]
    fn take_sample(&mut self, u: &[f64], y: &[f64]) -> Result<()> {
        let sh = self.held.obs.shape();
        crate::error::check_len("u", u, sh.nu)?;
        crate::error::check_len("y", y, sh.p)?;
        if let Some(i) = u.iter().position(|v| !v.is_finite()) {
            return Err(Error::invalid(
                "u",
                format!("finite inputs at t = {} (entry {i} is {})", num(self.t), u[i]),
            ));
        }
        if let Some(i) = y.iter().position(|v| v.is_infinite()) {
            return Err(Error::invalid(
                "y",
                format!("finite or NaN measurements at t = {} (entry {i} is {})", num(self.t), y[i]),
            ));
        }
        self.held.u.copy_from_slice(u);
        let can_mask = self.held.output.is_some();
        let mut any = false;
        for j in 0..sh.p {
            if y[j].is_nan() {
                if can_mask {
                    self.held.masked[j] = true;
                    any = true;
                    self.held.y[j] = if self.y_last[j].is_nan() { 0.0 } else { self.y_last[j] };
                } else if self.y_last[j].is_nan() {
                    return Err(Error::invalid(
                        "y",
                        format!(
                            "a measurement of sensor {j} before its first gap at t = {} (this observer holds a \
                             missing sensor's last value, and it has none yet)",
                            num(self.t)
                        ),
                    ));
                } else {
                    self.held.masked[j] = false;
                    self.held.y[j] = self.y_last[j];
                }
            } else {
                self.held.masked[j] = false;
                self.held.y[j] = y[j];
                self.y_last[j] = y[j];
            }
        }
        self.held.any_masked = any;
        self.scale = u.iter().chain(self.held.y.iter()).fold(self.scale, |m, v| m.max(v.abs()));
        Ok(())
    }

    /// The record of the current sample into `out`: `[xhat (n_estimate); dhat (l); weights (J);
    /// y as the observer saw it (p)]`.
    pub fn record(&mut self, out: &mut [f64]) -> Result<()> {
        let sh = self.held.obs.shape();
        let (ne, l, j, p) = (self.held.obs.n_estimate(), sh.l, sh.j, sh.p);
        if out.len() != ne + l + j + p {
            return Err(Error::invalid("record", format!("{} values", ne + l + j + p)));
        }
        self.held.substitute(&self.s)?;
        let Held { obs, u, ysub, .. } = &mut self.held;
        let (xhat, wt) = obs.estimate(&self.s, u, ysub)?;
        out[..ne].copy_from_slice(xhat);
        out[ne..ne + l].copy_from_slice(&self.s[self.s.len() - l..]);
        out[ne + l..ne + l + j].copy_from_slice(wt);
        out[ne + l + j..].copy_from_slice(ysub);
        Ok(())
    }

    /// Length of one record.
    pub fn record_dim(&self) -> usize {
        let sh = self.held.obs.shape();
        self.held.obs.n_estimate() + sh.l + sh.j + sh.p
    }

    /// Integrates from the current sample to the sample `(t, u, y)` and holds it.
    pub fn advance(&mut self, t: f64, u: &[f64], y: &[f64]) -> Result<()> {
        let dt = t - self.t;
        if !(t.is_finite() && dt > 0.0) {
            return Err(Error::invalid(
                "t",
                format!("increasing sample times: t = {} follows t = {}", num(t), num(self.t)),
            ));
        }
        let m = self.substeps.count(dt);
        if m > MAX_SUBSTEPS {
            return Err(Error::invalid(
                "t",
                format!(
                    "sample intervals the observer can integrate in at most {MAX_SUBSTEPS} RK4 steps; the interval \
                     from t = {} to {} needs more: is the time axis in minutes?",
                    num(self.t),
                    num(t)
                ),
            ));
        }
        let h = dt / m as f64;
        for i in 0..m {
            let ti = self.t + i as f64 * h;
            self.rk.step(&mut self.held, ti, self.steps, h, &mut self.s)?;
            self.steps += 1;
            let Held { obs, y, .. } = &mut self.held;
            if let Some(v) = obs.check_state(&self.s, y, self.scale) {
                return Err(Error::OutOfRange { t: ti + h, step: self.steps, what: v.what, cause: v.cause });
            }
            if let Some(k) = self.s.iter().position(|v| !v.is_finite()) {
                return Err(Error::NonFinite {
                    t: ti + h,
                    step: self.steps,
                    what: format!("observer state (component {k})"),
                });
            }
        }
        self.t = t;
        self.take_sample(u, y)
    }

    /// Advances through the samples `t[k]`, `u` and `y` (row-major, `t.len()` rows), recording each
    /// into `out` (`t.len()` records); `on_progress(k)` is called after every `every`-th sample
    /// (never when `every` is 0).
    pub fn run<F: FnMut(usize) -> Result<()>>(
        &mut self,
        t: &[f64],
        u: &[f64],
        y: &[f64],
        out: &mut [f64],
        every: usize,
        mut on_progress: F,
    ) -> Result<()> {
        let sh = self.held.obs.shape();
        let (nu, p, r) = (sh.nu, sh.p, self.record_dim());
        let n = t.len();
        if u.len() != n * nu || y.len() != n * p || out.len() != n * r {
            return Err(Error::invalid("samples", format!("{n} rows of u ({nu}), y ({p}) and the record")));
        }
        for k in 0..n {
            self.advance(t[k], &u[k * nu..(k + 1) * nu], &y[k * p..(k + 1) * p])?;
            self.record(&mut out[k * r..(k + 1) * r])?;
            if every != 0 && (k + 1) % every == 0 {
                on_progress(k + 1)?;
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::observer::{ObserverShape, PiObserver, PolytopicObserver};
    use crate::scheduler::Scheduler;

    /// `z' = -2 z + y`, `xhat = z`, `dhat' = y - xhat`.
    fn scalar() -> PolytopicObserver {
        let s = ObserverShape { n: 1, nu: 1, p: 1, l: 1, j: 1 };
        let pi = PiObserver::new(s, &[-2.0], &[0.0], &[1.0], &[0.0], &[0.0], &[1.0], &[1.0], &[0.0]).unwrap();
        PolytopicObserver::new(pi, Scheduler::single()).unwrap()
    }

    #[test]
    fn one_interval_in_substeps_matches_rk4_on_the_held_sample() {
        let mut a =
            Sampled::new(scalar(), vec![0.0, 0.0], (0.0, &[0.0], &[1.0]), Substeps::Fixed(4), None).unwrap();
        a.advance(1.0, &[0.0], &[1.0]).unwrap();
        // z' = -2 z + 1 from 0: exact 0.5 (1 - e^-2); RK4 with 4 steps is within 1e-3
        let exact = 0.5 * (1.0 - (-2.0f64).exp());
        assert!((a.state()[0] - exact).abs() < 1e-3);
        // split into two calls of two steps: the same numbers
        let mut b =
            Sampled::new(scalar(), vec![0.0, 0.0], (0.0, &[0.0], &[1.0]), Substeps::Fixed(2), None).unwrap();
        b.advance(0.5, &[0.0], &[1.0]).unwrap();
        b.advance(1.0, &[0.0], &[1.0]).unwrap();
        assert!((a.state()[0] - b.state()[0]).abs() < 1e-15);
    }

    #[test]
    fn a_missing_sample_is_held_and_times_must_increase() {
        let mut a =
            Sampled::new(scalar(), vec![0.0, 0.0], (0.0, &[0.0], &[1.0]), Substeps::Stable(0.1), None)
                .unwrap();
        let mut b =
            Sampled::new(scalar(), vec![0.0, 0.0], (0.0, &[0.0], &[1.0]), Substeps::Stable(0.1), None)
                .unwrap();
        a.advance(0.3, &[0.0], &[f64::NAN]).unwrap();
        a.advance(0.7, &[0.0], &[2.0]).unwrap();
        b.advance(0.3, &[0.0], &[1.0]).unwrap();
        b.advance(0.7, &[0.0], &[2.0]).unwrap();
        assert_eq!(a.state(), b.state());
        assert!(a.advance(0.7, &[0.0], &[1.0]).is_err());
        assert!(Sampled::new(scalar(), vec![0.0, 0.0], (0.0, &[0.0], &[f64::NAN]), Substeps::Fixed(1), None)
            .is_err());
    }
}
