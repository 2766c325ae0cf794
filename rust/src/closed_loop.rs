//! The plant + observer loop: one RK4 on the stacked state `[plant state; z; dhat]`.
//!
//! Per stage: the plant's derivative and full state (any [`Model`], algebraic parts solved), its
//! measurement `y = C x` plus the noise of the step, the observer's derivative (any
//! [`Observer`]). With `held = true` the observer sees the measurement taken at the start of each
//! step and held over the step (a sampled-data observer).
//! A recorded sample is `[x (nx); y (p); xhat (n); dhat (l); weights (J)]` with an observer and
//! `[x; y; weights]` (the plant's weights) without one.
//!
//! The observer's inputs are the plant's `u`, or a signal of their own
//! ([`ClosedLoop::with_observer_inputs`]): `u` with the measured disturbances appended, as a
//! flowmeter reads them (with its own noise), for an observer that takes some of `d` as known.
//!
//! The loop is generic over the plant and the observer: every call below is static.

use crate::error::{check_finite, check_len, Error, Result};
use crate::model::{Model, Violation};
use crate::observer::Observer;
use crate::output::Output;
use crate::rk4::Ode;
use crate::signal::Signal;

/// Where the measurements come from.
enum Measurements {
    /// `y = C x` of the plant's full state.
    Plant(Output),
}

/// How the observer starts: as `z` or as the estimate `xhat = z + M y(0)`, with `dhat`.
#[derive(Debug, Clone, PartialEq)]
pub enum ObserverStart {
    Z { z: Vec<f64>, dhat: Vec<f64> },
    Xhat { xhat: Vec<f64>, dhat: Vec<f64> },
}

/// The stacked plant + observer system that [`crate::rk4::integrate`] runs.
pub struct ClosedLoop<P: Model, O: Observer> {
    plant: P,
    obs: Option<O>,
    meas: Measurements,
    u: Signal,
    d: Signal,
    /// The observer's inputs when they are not the plant's `u` (see the module docs).
    obs_u: Option<Signal>,
    noise: Option<Signal>,
    held: bool,
    np: usize,
    nx: usize,
    p: usize,
    x: Vec<f64>,
    y: Vec<f64>,
    y_held: Vec<f64>,
    /// Set at the start of each step: the next stage (RK4's first, at the step-start state) takes
    /// the held measurement, so holding costs no extra plant evaluation.
    take_held: bool,
    dx: Vec<f64>,
    /// The run's scale (the largest of 1, `|x0|`, `|u|`, `|d|`, the observer's own inputs and
    /// its start), set by [`ClosedLoop::initial_state`]: states without a physical range may
    /// not grow past [`crate::model::GROWTH`] times it.
    scale: f64,
    /// Start time of the step in progress (the step length is known at its end).
    t_begin: f64,
}

impl<P: Model, O: Observer> ClosedLoop<P, O> {
    /// `c`: the row-major `p x nx` output matrix (`p = 0`: no outputs, e.g. a plain integration).
    /// `noise`: `p` columns added to `y`, held per step.
    pub fn new(
        plant: P,
        obs: Option<O>,
        c: &[f64],
        u: Signal,
        d: Signal,
        noise: Option<Signal>,
        held: bool,
    ) -> Result<Self> {
        let out = Output::new(c, plant.n_states())?;
        Self::with_output(plant, obs, out, u, d, noise, held)
    }

    /// As [`ClosedLoop::new`] with the plant's output map given (e.g. tray temperatures).
    pub fn with_output(
        plant: P,
        obs: Option<O>,
        out: Output,
        u: Signal,
        d: Signal,
        noise: Option<Signal>,
        held: bool,
    ) -> Result<Self> {
        if let Some((nu, nd)) = plant.input_widths() {
            if u.width() != nu {
                return Err(Error::invalid(
                    "u",
                    format!("{nu} columns (the plant's inputs), got {}", u.width()),
                ));
            }
            if d.width() != nd {
                return Err(Error::invalid(
                    "d",
                    format!("{nd} columns (the plant's unknown inputs), got {}", d.width()),
                ));
            }
        }
        Self::assemble(plant, obs, Measurements::Plant(out), (u, d, None), noise, held)
    }

    /// As [`ClosedLoop::with_output`], the observer taking its inputs from `obs_u` (e.g. `u` with
    /// the measured disturbances appended) rather than from the plant's `u`.
    #[allow(clippy::too_many_arguments)]
    pub fn with_observer_inputs(
        plant: P,
        obs: O,
        out: Output,
        u: Signal,
        d: Signal,
        obs_u: Signal,
        noise: Option<Signal>,
        held: bool,
    ) -> Result<Self> {
        let lp = Self::with_output(plant, None, out, u, d, noise, held)?;
        let Self { plant, meas, u, d, noise, .. } = lp;
        Self::assemble(plant, Some(obs), meas, (u, d, Some(obs_u)), noise, held)
    }

    fn assemble(
        plant: P,
        obs: Option<O>,
        meas: Measurements,
        (u, d, obs_u): (Signal, Signal, Option<Signal>),
        noise: Option<Signal>,
        held: bool,
    ) -> Result<Self> {
        let p = match &meas {
            Measurements::Plant(c) => c.n_outputs(),
        };
        if let Some(o) = &obs {
            let s = o.shape();
            if s.p != p {
                return Err(Error::invalid(
                    "observer",
                    format!("{p} measurements (the plant's), got {}", s.p),
                ));
            }
            let (width, what) = match &obs_u {
                Some(v) => (v.width(), "the observer's input signal has"),
                None => (u.width(), "u has"),
            };
            if s.nu != width {
                return Err(Error::invalid("observer", format!("{width} inputs ({what}), got {}", s.nu)));
            }
        }
        if let Some(v) = &noise {
            if v.width() != p {
                return Err(Error::invalid("noise", format!("{p} columns (one per measurement)")));
            }
        }
        let (np, nx) = (plant.n_integrated(), plant.n_states());
        Ok(ClosedLoop {
            plant,
            obs,
            meas,
            u,
            d,
            obs_u,
            noise,
            held,
            np,
            nx,
            p,
            x: vec![0.0; nx],
            y: vec![0.0; p],
            y_held: vec![0.0; p],
            take_held: false,
            dx: vec![0.0; np],
            scale: 1.0,
            t_begin: 0.0,
        })
    }

    /// The stacked start `[xs; z; dhat]` from the plant's full state `x0` (its algebraic part
    /// only seeds the solve) and the observer's start (`None` without an observer). A start given
    /// as `xhat` is turned into `z` with the first measurement, exactly as the loop measures it.
    pub fn initial_state(&mut self, x0: &[f64], start: Option<&ObserverStart>) -> Result<Vec<f64>> {
        self.plant.check_state(x0)?;
        let own = self.obs_u.as_ref().map_or(0.0, |v| v.max_abs());
        let inputs = self.u.max_abs().max(self.d.max_abs()).max(own);
        self.scale = x0.iter().fold(inputs.max(1.0), |m, v| m.max(v.abs()));
        let mut s = vec![0.0; self.np];
        self.plant.integrated_state(x0, &mut s);
        let Some(sh) = self.obs.as_ref().map(|o| o.shape()) else {
            if start.is_some() {
                return Err(Error::invalid("observer start", "no start without an observer"));
            }
            return Ok(s);
        };
        let Some(start) = start else {
            return Err(Error::invalid("observer start", "a start (z or xhat, and dhat)"));
        };
        let (dhat, z) = match start {
            ObserverStart::Z { z, dhat } => {
                check_len("z0", z, sh.n)?;
                check_finite("z0", z)?;
                (dhat, z.clone())
            }
            ObserverStart::Xhat { xhat, dhat } => {
                let ne = self.obs.as_ref().map_or(sh.n, |o| o.n_estimate());
                check_len("xhat0", xhat, ne)?;
                check_finite("xhat0", xhat)?;
                let xs = s.clone();
                self.measure(0, &xs, None, true)?;
                let mut z = vec![0.0; sh.n];
                if let Some(o) = &self.obs {
                    o.z_of(xhat, &self.y, &mut z);
                }
                (dhat, z)
            }
        };
        check_len("dhat0", dhat, sh.l)?;
        check_finite("dhat0", dhat)?;
        s.extend_from_slice(&z);
        s.extend_from_slice(dhat);
        self.scale = s[self.np..].iter().fold(self.scale, |m, v| m.max(v.abs()));
        Ok(s)
    }

    /// A failed per-step check as the error of the run.
    fn out_of_range(t: f64, step: usize, v: Violation) -> Error {
        Error::OutOfRange { t, step, what: v.what, cause: v.cause }
    }

    /// The plant derivative at stage state `s` during step `step` into `self.dx` or `dx`; with
    /// `with_y`, the full plant state into `self.x` and the measurement into `self.y`.
    #[inline]
    fn measure(&mut self, step: usize, s: &[f64], dx: Option<&mut [f64]>, with_y: bool) -> Result<()> {
        let (u, d) = (self.u.at(step), self.d.at(step));
        let dx = match dx {
            Some(dx) => dx,
            None => &mut self.dx[..],
        };
        self.plant.derivative(&s[..self.np], u, d, dx)?;
        if !with_y {
            return Ok(());
        }
        self.plant.full_state_into(&s[..self.np], &mut self.x);
        match &mut self.meas {
            Measurements::Plant(c) => c.apply(&self.x, &mut self.y)?,
        }
        if let Some(v) = &self.noise {
            for (y, e) in self.y.iter_mut().zip(v.at(step)) {
                *y += e;
            }
        }
        Ok(())
    }

    /// Lengths `(nx, p, n, l, J)` of the parts of a recorded sample (`n = l = 0` and `J` the
    /// plant's weights without an observer).
    pub fn record_layout(&self) -> (usize, usize, usize, usize, usize) {
        match &self.obs {
            Some(o) => {
                let s = o.shape();
                (self.nx, self.p, o.n_estimate(), s.l, s.j)
            }
            None => (self.nx, self.p, 0, 0, self.plant.n_weights()),
        }
    }
}

impl<P: Model, O: Observer> Ode for ClosedLoop<P, O> {
    fn dim(&self) -> usize {
        self.np + self.obs.as_ref().map_or(0, |o| o.dim())
    }

    fn begin_step(&mut self, t: f64, step: usize, _s: &[f64]) -> Result<()> {
        self.take_held = self.held && self.obs.is_some();
        self.t_begin = t;
        // the inputs of the step, before it is taken (a column's flows must stay feasible)
        match self.plant.check_inputs(self.u.at(step), self.d.at(step)) {
            None => Ok(()),
            Some(v) => Err(Self::out_of_range(t, step, v)),
        }
    }

    /// After each step: the plant's state in its range (or bound) and the observer's state; the
    /// run stops at the first step that leaves it, with the time, the step and the likely cause.
    fn end_step(&mut self, t: f64, step: usize, s: &[f64]) -> Result<()> {
        let np = self.np;
        let taken = step.saturating_sub(1);
        let dt = t - self.t_begin;
        let (u, d) = (self.u.at(taken), self.d.at(taken));
        if let Some(v) = self.plant.check_integrated(&s[..np], u, d, dt, self.scale) {
            return Err(Self::out_of_range(t, step, v));
        }
        if let Some(o) = &mut self.obs {
            let y = if self.held { &self.y_held } else { &self.y };
            if let Some(v) = o.check_state(&s[np..], y, self.scale) {
                return Err(Self::out_of_range(t, step, v));
            }
        }
        Ok(())
    }

    #[inline]
    fn rhs(&mut self, t: f64, step: usize, s: &[f64], ds: &mut [f64]) -> Result<()> {
        let np = self.np;
        let (dplant, dobs) = ds.split_at_mut(np);
        // y is needed at every stage by a continuous-time observer, and at the first stage of a
        // step (the step-start state) by a sampled-data one, which holds it over the step
        let with_y = self.obs.is_some() && (!self.held || self.take_held);
        self.measure(step, s, Some(dplant), with_y).map_err(|e| during_step(e, t, step))?;
        if self.take_held {
            self.y_held.copy_from_slice(&self.y);
            self.take_held = false;
        }
        if let Some(o) = &mut self.obs {
            let y = if self.held { &self.y_held } else { &self.y };
            let u = self.obs_u.as_ref().unwrap_or(&self.u).at(step);
            o.derivative(&s[np..], u, y, dobs)?;
        }
        Ok(())
    }

    fn record_dim(&self) -> usize {
        let (nx, p, n, l, j) = self.record_layout();
        nx + p + n + l + j
    }

    fn record(&mut self, _t: f64, step: usize, s: &[f64], out: &mut [f64]) -> Result<()> {
        self.measure(step, s, None, true)?;
        let (nx, p, n, l, _) = self.record_layout();
        out[..nx].copy_from_slice(&self.x);
        out[nx..nx + p].copy_from_slice(&self.y);
        let rest = &mut out[nx + p..];
        let np = self.np;
        match &mut self.obs {
            Some(o) => {
                let u = self.obs_u.as_ref().unwrap_or(&self.u).at(step);
                let (xhat, wt) = o.estimate(&s[np..], u, &self.y)?;
                rest[..n].copy_from_slice(xhat);
                rest[n..n + l].copy_from_slice(&s[s.len() - l..]);
                rest[n + l..].copy_from_slice(wt);
            }
            None => rest.copy_from_slice(self.plant.weights()),
        }
        Ok(())
    }
}

/// A solve of the plant that failed inside an RK4 stage, with the time and step it happened at and
/// the likely cause (a stage that left the physical range, or inputs out of range).
fn during_step(e: Error, t: f64, step: usize) -> Error {
    match e {
        Error::NoConvergence { what, detail } => Error::NoConvergence {
            what,
            detail: format!(
                "{detail}, in an RK4 stage at t = {} (step {step}); likely causes: a dt too large for RK4 (the stage \
                 left the physical range) or inputs out of range",
                crate::error::num(t)
            ),
        },
        e => e,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::descriptor::{DescriptorModel, DescriptorPlant, PlantShape};
    use crate::observer::{ObserverShape, PiObserver, PolytopicObserver};
    use crate::rk4::integrate;
    use crate::scheduler::Scheduler;

    /// `x' = -x + u`, `y = x`, and an observer `z' = -2 z + u + y`, `xhat = z + 0.5 y`, `dhat' = 0`.
    fn scalar_loop() -> ClosedLoop<DescriptorModel, PolytopicObserver> {
        let s = PlantShape { n: 1, r: 1, nu: 1, l: 0, j: 1 };
        let plant = DescriptorPlant::new(s, &[-1.0], &[1.0], &[], &[0.0], &[1.0], &[1.0]).unwrap();
        let plant = DescriptorModel::new(plant, Scheduler::single()).unwrap();
        let os = ObserverShape { n: 1, nu: 1, p: 1, l: 0, j: 1 };
        let pi = PiObserver::new(os, &[-2.0], &[1.0], &[1.0], &[], &[0.0], &[], &[1.0], &[0.5]).unwrap();
        let obs = PolytopicObserver::new(pi, Scheduler::single()).unwrap();
        let (u, d) = (Signal::constant(&[0.2]), Signal::constant(&[0.0; 0]));
        ClosedLoop::new(plant, Some(obs), &[1.0], u, d, None, false).unwrap()
    }

    #[test]
    fn a_start_given_as_xhat_becomes_z_through_the_first_measurement() {
        let mut lp = scalar_loop();
        let xhat = ObserverStart::Xhat { xhat: vec![0.3], dhat: vec![] };
        let s = lp.initial_state(&[0.8], Some(&xhat)).unwrap();
        assert_eq!(s.len(), 2);
        assert!((s[1] - (0.3 - 0.5 * 0.8)).abs() < 1e-15, "z0 = {}", s[1]);
        // the first record holds x0, y0 = x0 and the estimate xhat0
        let mut out = vec![0.0; lp.record_dim() * 2];
        let mut st = s.clone();
        integrate(&mut lp, &mut st, 0.0, 0.1, 1, 1, &mut out).unwrap();
        let m = lp.record_dim();
        assert_eq!(m, 3 + 1); // x, y, xhat, one weight
        assert!((out[0] - 0.8).abs() < 1e-15 && (out[1] - 0.8).abs() < 1e-15);
        assert!((out[2] - 0.3).abs() < 1e-15);
        let z = ObserverStart::Z { z: vec![0.25], dhat: vec![] };
        assert_eq!(lp.initial_state(&[0.8], Some(&z)).unwrap(), vec![0.8, 0.25]);
        assert!(lp.initial_state(&[0.8], None).is_err());
        assert!(lp.initial_state(&[0.8, 1.0], Some(&z)).is_err());
    }

    #[test]
    fn a_linear_plant_that_grows_past_its_bound_stops_the_run_where_the_analytic_solution_does() {
        // x' = x from x0 = 1: the bound 1e6 * max(1, |x0|, |u|) is passed at t = ln(1e6) = 13.8
        let s = PlantShape { n: 1, r: 1, nu: 1, l: 0, j: 1 };
        let plant = DescriptorPlant::new(s, &[1.0], &[1.0], &[], &[0.0], &[1.0], &[1.0]).unwrap();
        let plant = DescriptorModel::new(plant, Scheduler::single()).unwrap();
        let (u, d) = (Signal::constant(&[0.0]), Signal::constant(&[0.0; 0]));
        let mut lp = ClosedLoop::<_, PolytopicObserver>::new(plant, None, &[1.0], u, d, None, false).unwrap();
        let mut x = lp.initial_state(&[1.0], None).unwrap();
        let mut out = vec![0.0; lp.record_dim() * 3];
        let err = integrate(&mut lp, &mut x, 0.0, 0.01, 3000, 1500, &mut out).unwrap_err();
        let Error::OutOfRange { t, step, what, .. } = err else { panic!("{err:?}") };
        assert_eq!(step, (1e6f64.ln() / 0.01).ceil() as usize, "{t} {what}");
        assert!(what.contains("x[0]"), "{what}");
    }

    #[test]
    fn an_observer_that_diverges_is_stopped() {
        // the observer z' = +2 z (unstable) on the stable plant: z passes 1e6 at t = ln(1e6) / 2
        let s = PlantShape { n: 1, r: 1, nu: 1, l: 0, j: 1 };
        let plant = DescriptorPlant::new(s, &[-1.0], &[1.0], &[], &[0.0], &[1.0], &[1.0]).unwrap();
        let plant = DescriptorModel::new(plant, Scheduler::single()).unwrap();
        let os = ObserverShape { n: 1, nu: 1, p: 1, l: 0, j: 1 };
        let pi = PiObserver::new(os, &[2.0], &[0.0], &[0.0], &[], &[0.0], &[], &[1.0], &[0.0]).unwrap();
        let obs = PolytopicObserver::new(pi, Scheduler::single()).unwrap();
        let (u, d) = (Signal::constant(&[0.0]), Signal::constant(&[0.0; 0]));
        let mut lp = ClosedLoop::new(plant, Some(obs), &[1.0], u, d, None, false).unwrap();
        let z = ObserverStart::Z { z: vec![1.0], dhat: vec![] };
        let mut x = lp.initial_state(&[0.5], Some(&z)).unwrap();
        let mut out = vec![0.0; lp.record_dim() * 2];
        let err = integrate(&mut lp, &mut x, 0.0, 0.01, 2000, 2000, &mut out).unwrap_err();
        let Error::OutOfRange { step, what, .. } = err else { panic!("{err:?}") };
        assert_eq!(step, (1e6f64.ln() / 2.0 / 0.01).ceil() as usize, "{what}");
        assert!(what.contains("observer state z[0]"), "{what}");
    }

    #[test]
    fn mismatched_parts_are_refused() {
        let s = PlantShape { n: 1, r: 1, nu: 1, l: 0, j: 1 };
        let plant = DescriptorPlant::new(s, &[-1.0], &[1.0], &[], &[0.0], &[1.0], &[1.0]).unwrap();
        let plant = DescriptorModel::new(plant, Scheduler::single()).unwrap();
        let bad_u = ClosedLoop::<_, PolytopicObserver>::new(
            plant.clone(),
            None,
            &[1.0],
            Signal::constant(&[0.0, 0.0]),
            Signal::constant(&[]),
            None,
            false,
        );
        assert!(bad_u.is_err());
        let noise = Some(Signal::constant(&[0.0, 0.0]));
        let bad_noise = ClosedLoop::<_, PolytopicObserver>::new(
            plant,
            None,
            &[1.0],
            Signal::constant(&[0.0]),
            Signal::constant(&[]),
            noise,
            false,
        );
        assert!(bad_noise.is_err());
    }
}
