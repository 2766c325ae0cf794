//! Classical fixed-step RK4 with its stage buffers allocated once, and decimated recording.
//!
//! Inputs are held constant over each step (zero-order hold on the step grid): the system is
//! told the index of the step in progress and picks its inputs from it.

use crate::error::{Error, Result};

/// A system `x' = f(t, x)` that RK4 can integrate.
pub trait Ode {
    /// Length of the integrated state.
    fn dim(&self) -> usize;
    /// `dx = f(t, x)` during step `step` (inputs of that step).
    fn rhs(&mut self, t: f64, step: usize, x: &[f64], dx: &mut [f64]) -> Result<()>;
    /// Called once at the start of each step with the state there, before the RK4 stages
    /// (default: nothing). The first `rhs` call of the step that follows is at this same state
    /// (RK4's first stage), so a sampled-data part can take its samples there.
    fn begin_step(&mut self, _t: f64, _step: usize, _x: &[f64]) -> Result<()> {
        Ok(())
    }
    /// Called after each step with the new state (at `t` = the step's end, `step` = steps done),
    /// before the finiteness check: a system checks its physical range here (default: nothing).
    fn end_step(&mut self, _t: f64, _step: usize, _x: &[f64]) -> Result<()> {
        Ok(())
    }
    /// Length of one recorded sample (default: the state itself).
    fn record_dim(&self) -> usize {
        self.dim()
    }
    /// Writes one recorded sample at the start of step `step` (default: the state).
    fn record(&mut self, _t: f64, _step: usize, x: &[f64], out: &mut [f64]) -> Result<()> {
        out.copy_from_slice(x);
        Ok(())
    }
}

/// Stage buffers of RK4 for a state of fixed length.
#[derive(Debug, Clone)]
pub struct Rk4 {
    k1: Vec<f64>,
    k2: Vec<f64>,
    k3: Vec<f64>,
    k4: Vec<f64>,
    tmp: Vec<f64>,
}

impl Rk4 {
    pub fn new(n: usize) -> Self {
        Rk4 { k1: vec![0.0; n], k2: vec![0.0; n], k3: vec![0.0; n], k4: vec![0.0; n], tmp: vec![0.0; n] }
    }

    /// One step of length `dt` from `t`, in place.
    #[inline]
    pub fn step<S: Ode + ?Sized>(
        &mut self,
        sys: &mut S,
        t: f64,
        step: usize,
        dt: f64,
        x: &mut [f64],
    ) -> Result<()> {
        let h2 = 0.5 * dt;
        sys.rhs(t, step, x, &mut self.k1)?;
        for ((t, x), k) in self.tmp.iter_mut().zip(x.iter()).zip(&self.k1) {
            *t = x + h2 * k;
        }
        sys.rhs(t + h2, step, &self.tmp, &mut self.k2)?;
        for ((t, x), k) in self.tmp.iter_mut().zip(x.iter()).zip(&self.k2) {
            *t = x + h2 * k;
        }
        sys.rhs(t + h2, step, &self.tmp, &mut self.k3)?;
        for ((t, x), k) in self.tmp.iter_mut().zip(x.iter()).zip(&self.k3) {
            *t = x + dt * k;
        }
        sys.rhs(t + dt, step, &self.tmp, &mut self.k4)?;
        let h6 = dt / 6.0;
        let ks = self.k1.iter().zip(&self.k2).zip(&self.k3).zip(&self.k4);
        for (xi, (((k1, k2), k3), k4)) in x.iter_mut().zip(ks) {
            *xi += h6 * (k1 + 2.0 * (k2 + k3) + k4);
        }
        Ok(())
    }
}

/// Number of samples recorded by [`integrate`]: steps `0, k, 2k, ...` up to `n_steps`.
pub fn n_records(n_steps: usize, record_every: usize) -> usize {
    n_steps / record_every + 1
}

/// Integrates `n_steps` steps of length `dt` from `t0`, recording every `record_every`-th step
/// (the initial state included) into `out` (`n_records x record_dim`, row-major).
/// `x` holds the final state on return. Stops with [`Error::NonFinite`] at the first step whose
/// result is not finite.
pub fn integrate<S: Ode + ?Sized>(
    sys: &mut S,
    x: &mut [f64],
    t0: f64,
    dt: f64,
    n_steps: usize,
    record_every: usize,
    out: &mut [f64],
) -> Result<()> {
    integrate_observed(sys, x, t0, dt, n_steps, record_every, out, 0, |_| Ok(()))
}

/// [`integrate`], calling `on_progress(steps_done)` every `every` steps (never when `every` is
/// 0); an error from it stops the integration and is returned.
#[allow(clippy::too_many_arguments)]
pub fn integrate_observed<S: Ode + ?Sized, F: FnMut(usize) -> Result<()>>(
    sys: &mut S,
    x: &mut [f64],
    t0: f64,
    dt: f64,
    n_steps: usize,
    record_every: usize,
    out: &mut [f64],
    every: usize,
    mut on_progress: F,
) -> Result<()> {
    if !(dt.is_finite() && dt > 0.0) {
        return Err(Error::invalid("dt", format!("a finite step > 0, got {dt}")));
    }
    if record_every == 0 {
        return Err(Error::invalid("record_every", "an integer >= 1"));
    }
    if x.len() != sys.dim() {
        return Err(Error::invalid("x0", format!("length {}, got {}", sys.dim(), x.len())));
    }
    crate::error::check_finite("x0", x)?;
    let m = sys.record_dim();
    let n_rec = n_records(n_steps, record_every);
    if out.len() != n_rec * m {
        return Err(Error::invalid("out", format!("{n_rec} x {m} values")));
    }
    let mut rk = Rk4::new(x.len());
    sys.record(t0, 0, x, &mut out[..m])?;
    let mut r = 1;
    for s in 0..n_steps {
        let t = t0 + s as f64 * dt;
        sys.begin_step(t, s, x)?;
        rk.step(sys, t, s, dt, x)?;
        sys.end_step(t + dt, s + 1, x)?;
        if let Some(i) = x.iter().position(|v| !v.is_finite()) {
            return Err(Error::NonFinite { t: t + dt, step: s + 1, what: format!("state (component {i})") });
        }
        if (s + 1) % record_every == 0 {
            sys.record(t + dt, s + 1, x, &mut out[r * m..(r + 1) * m])?;
            r += 1;
        }
        if every != 0 && (s + 1) % every == 0 {
            on_progress(s + 1)?;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    struct Decay;
    impl Ode for Decay {
        fn dim(&self) -> usize {
            2
        }
        fn rhs(&mut self, _t: f64, _s: usize, x: &[f64], dx: &mut [f64]) -> Result<()> {
            dx[0] = x[1];
            dx[1] = -x[0];
            Ok(())
        }
    }

    #[test]
    fn rk4_is_fourth_order_on_the_harmonic_oscillator() {
        let err = |n: usize| {
            let mut x = [1.0, 0.0];
            let mut out = vec![0.0; 4];
            integrate(&mut Decay, &mut x, 0.0, 1.0 / n as f64, n, n, &mut out).unwrap();
            ((x[0] - 1f64.cos()).powi(2) + (x[1] + 1f64.sin()).powi(2)).sqrt()
        };
        let ratio = err(20) / err(40);
        assert!((ratio - 16.0).abs() < 0.5, "ratio {ratio}");
    }

    #[test]
    fn recording_is_decimated_and_keeps_the_initial_state() {
        let mut x = [1.0, 0.0];
        let mut out = vec![0.0; 2 * n_records(10, 3)];
        integrate(&mut Decay, &mut x, 0.0, 0.1, 10, 3, &mut out).unwrap();
        assert_eq!(n_records(10, 3), 4);
        assert_eq!(&out[..2], &[1.0, 0.0]);
        assert!((out[6] - 0.9f64.cos()).abs() < 1e-6);
    }

    #[test]
    fn bad_arguments_are_errors_not_panics() {
        let mut x = [1.0, 0.0];
        let mut out = vec![0.0; 4];
        assert!(integrate(&mut Decay, &mut x, 0.0, 0.0, 1, 1, &mut out).is_err());
        assert!(integrate(&mut Decay, &mut x, 0.0, 0.1, 1, 0, &mut out).is_err());
        assert!(integrate(&mut Decay, &mut x, 0.0, 0.1, 5, 1, &mut out).is_err());
    }
}
