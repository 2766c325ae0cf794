//! The plant + observer loop: one RK4 on the stacked state `[plant state; z; dhat]`.
//!
//! Per stage: the plant's full state (algebraic parts solved), its measurement `y = C x` plus
//! the noise of the step, the scheduling weights from `(u, y)`, the observer update. With
//! `held = true` the observer sees the measurement taken at the start of each step and held over
//! the step (a sampled-data observer; what [`Plant::Data`], i.e. recorded data, gives as well).
//! A recorded sample is `[x (nx); y (p); xhat (n); dhat (l); weights (J)]` with an observer and
//! `[x; y; weights]` without one.

use crate::column::{Column, VleProfile};
use crate::descriptor::{output, DescriptorPlant, DescriptorWork};
use crate::error::{Error, Result};
use crate::observer::{ObserverWork, PiObserver};
use crate::reduced::{ReducedColumn, ReducedWork};
use crate::rk4::{Ode, Signal};
use crate::scheduler::{Scheduler, Source};

/// What produces the measurements.
pub enum Plant {
    /// The full nonlinear column; state = all trays.
    Column { col: Column, prof: VleProfile },
    /// The reduced (DAE) column; state = the dynamic trays.
    Reduced { red: ReducedColumn, work: ReducedWork },
    /// A linear (polytopic) descriptor plant; state = the differential coordinates.
    Descriptor { plant: DescriptorPlant, sched: Scheduler, work: DescriptorWork, wt: Vec<f64> },
    /// Recorded measurements, `y` held per step (no plant state).
    Data { y: Signal },
}

impl Plant {
    /// Length of the integrated plant state.
    pub fn dim(&self) -> usize {
        match self {
            Plant::Column { col, .. } => col.trays(),
            Plant::Reduced { red, .. } => red.n_dynamic(),
            Plant::Descriptor { plant, .. } => plant.n_differential(),
            Plant::Data { .. } => 0,
        }
    }
    /// Length of the full (recorded) plant state.
    pub fn full_dim(&self) -> usize {
        match self {
            Plant::Column { col, .. } => col.trays(),
            Plant::Reduced { red, .. } => red.column().trays(),
            Plant::Descriptor { plant, .. } => plant.n_states(),
            Plant::Data { .. } => 0,
        }
    }

    /// Input widths `(u, d)` the plant expects (`None` for recorded data: any).
    pub fn input_widths(&self) -> Option<(usize, usize)> {
        match self {
            Plant::Column { .. } | Plant::Reduced { .. } => Some((2, 2)),
            Plant::Descriptor { plant, .. } => Some((plant.shape().nu, plant.shape().l)),
            Plant::Data { .. } => None,
        }
    }

    /// The derivative of the plant state `xs` into `dx` and the full state into `x`.
    #[inline]
    fn stage(&mut self, xs: &[f64], u: &[f64], d: &[f64], dx: &mut [f64], x: &mut [f64]) -> Result<()> {
        match self {
            Plant::Column { col, prof } => {
                col.rhs(xs, u, d, prof, dx)?;
                x.copy_from_slice(xs);
            }
            Plant::Reduced { red, work } => {
                red.rhs(xs, u, d, work, dx)?;
                x.copy_from_slice(&work.x);
            }
            Plant::Descriptor { plant, sched, work, wt } => {
                sched.weights(u, &[], wt);
                plant.rhs(xs, u, d, wt, work, dx)?;
                plant.state_of(work, x);
            }
            Plant::Data { .. } => {}
        }
        Ok(())
    }
}

/// The observer with its scheduler and scratch space.
pub struct ObserverPart {
    pub obs: PiObserver,
    pub sched: Scheduler,
    work: ObserverWork,
    wt: Vec<f64>,
}

impl ObserverPart {
    pub fn new(obs: PiObserver, sched: Scheduler) -> Result<Self> {
        Self::check(&obs, &sched)?;
        let work = obs.work();
        let j = obs.shape().j;
        Ok(ObserverPart { obs, sched, work, wt: vec![0.0; j] })
    }

    /// Whether `sched` fits `obs`: one weight per vertex, signals within `u` and `y`.
    pub fn check(obs: &PiObserver, sched: &Scheduler) -> Result<()> {
        let s = obs.shape();
        if sched.n_vertices() != s.j {
            return Err(Error::invalid(
                "observer",
                format!("a scheduler with {} vertices, got {}", s.j, sched.n_vertices()),
            ));
        }
        sched.check_signals(s.nu, s.p)
    }
}

/// The output map `y = C x`: a selection of state entries when `C` is one (the usual case:
/// measured trays), which costs `p` instead of `p n` per evaluation.
enum Output {
    Select(Vec<usize>),
    Dense(Vec<f64>),
}

impl Output {
    fn new(c: Vec<f64>, n: usize) -> Self {
        let rows: Vec<&[f64]> = c.chunks_exact(n.max(1)).collect();
        let pick: Option<Vec<usize>> = rows
            .iter()
            .map(|r| {
                let nz: Vec<usize> = (0..r.len()).filter(|&i| r[i] != 0.0).collect();
                (nz.len() == 1 && r[nz[0]] == 1.0).then(|| nz[0])
            })
            .collect();
        match pick {
            Some(idx) => Output::Select(idx),
            None => Output::Dense(c),
        }
    }

    #[inline]
    fn apply(&self, n: usize, x: &[f64], y: &mut [f64]) {
        match self {
            Output::Select(idx) => {
                for (yk, &i) in y.iter_mut().zip(idx) {
                    *yk = x[i];
                }
            }
            Output::Dense(c) => output(c, n, x, y),
        }
    }
}

/// The stacked plant + observer system that [`crate::rk4::integrate`] runs.
pub struct ClosedLoop {
    plant: Plant,
    obs: Option<ObserverPart>,
    c: Output,
    u: Signal,
    d: Signal,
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
}

impl ClosedLoop {
    /// `c`: the `p x nx` output matrix (ignored for [`Plant::Data`], whose `y` has `p` columns).
    /// `noise`: `p` columns added to `y`, held per step.
    pub fn new(
        plant: Plant,
        obs: Option<ObserverPart>,
        c: Vec<f64>,
        u: Signal,
        d: Signal,
        noise: Option<Signal>,
        held: bool,
    ) -> Result<Self> {
        let np = plant.dim();
        let nx = plant.full_dim();
        let p = match &plant {
            Plant::Data { y } => y.width(),
            _ => {
                if nx == 0 || c.len() % nx != 0 {
                    return Err(Error::invalid("C", format!("an output matrix with {nx} columns")));
                }
                crate::error::check_finite("C", &c)?;
                c.len() / nx
            }
        };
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
        if let Plant::Descriptor { sched, .. } = &plant {
            if sched.signals().iter().any(|(s, _)| *s == Source::Y) {
                return Err(Error::invalid(
                    "plant scheduler",
                    "scheduling on u only (y depends on the state)",
                ));
            }
            sched.check_signals(u.width(), 0)?;
        }
        if let Some(o) = &obs {
            let s = o.obs.shape();
            if s.p != p {
                return Err(Error::invalid(
                    "observer",
                    format!("{p} measurements (the plant's), got {}", s.p),
                ));
            }
            if s.nu != u.width() {
                return Err(Error::invalid(
                    "observer",
                    format!("{} inputs (u has), got {}", u.width(), s.nu),
                ));
            }
        }
        if let Some(v) = &noise {
            if v.width() != p {
                return Err(Error::invalid("noise", format!("{p} columns (one per measurement)")));
            }
        }
        Ok(ClosedLoop {
            plant,
            obs,
            c: Output::new(c, nx),
            u,
            d,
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
        })
    }

    /// The full plant state at stage state `s` during step `step` into `self.x`, and the plant
    /// derivative into `self.dx` or `dx`; with `with_y`, the measurement into `self.y`.
    #[inline]
    fn measure(&mut self, step: usize, s: &[f64], dx: Option<&mut [f64]>, with_y: bool) -> Result<()> {
        let (u, d) = (self.u.at(step), self.d.at(step));
        let dx = match dx {
            Some(dx) => dx,
            None => &mut self.dx[..],
        };
        self.plant.stage(&s[..self.np], u, d, dx, &mut self.x)?;
        if !with_y {
            return Ok(());
        }
        match &self.plant {
            Plant::Data { y } => self.y.copy_from_slice(y.at(step)),
            _ => self.c.apply(self.nx, &self.x, &mut self.y),
        }
        if let Some(v) = &self.noise {
            for (y, e) in self.y.iter_mut().zip(v.at(step)) {
                *y += e;
            }
        }
        Ok(())
    }

    /// Lengths `(nx, p, n, l, J)` of the parts of a recorded sample (`n = l = 0` and `J` the
    /// plant's vertices without an observer).
    pub fn record_layout(&self) -> (usize, usize, usize, usize, usize) {
        match &self.obs {
            Some(o) => {
                let s = o.obs.shape();
                (self.nx, self.p, s.n, s.l, s.j)
            }
            None => {
                let j = match &self.plant {
                    Plant::Descriptor { wt, .. } => wt.len(),
                    _ => 0,
                };
                (self.nx, self.p, 0, 0, j)
            }
        }
    }
}

impl Ode for ClosedLoop {
    fn dim(&self) -> usize {
        self.np + self.obs.as_ref().map_or(0, |o| o.obs.dim())
    }

    fn begin_step(&mut self, _t: f64, _step: usize, _s: &[f64]) -> Result<()> {
        self.take_held = self.held && self.obs.is_some();
        Ok(())
    }

    #[inline]
    fn rhs(&mut self, _t: f64, step: usize, s: &[f64], ds: &mut [f64]) -> Result<()> {
        let np = self.np;
        let (dplant, dobs) = ds.split_at_mut(np);
        // y is needed at every stage by a continuous-time observer, and at the first stage of a
        // step (the step-start state) by a sampled-data one, which holds it over the step
        let with_y = self.obs.is_some() && (!self.held || self.take_held);
        self.measure(step, s, Some(dplant), with_y)?;
        if self.take_held {
            self.y_held.copy_from_slice(&self.y);
            self.take_held = false;
        }
        if let Some(o) = &mut self.obs {
            let y = if self.held { &self.y_held } else { &self.y };
            let u = self.u.at(step);
            o.sched.weights(u, y, &mut o.wt);
            o.obs.rhs(&o.wt, &s[np..], u, y, &mut o.work, dobs);
        }
        Ok(())
    }

    fn record_dim(&self) -> usize {
        let (nx, p, n, l, j) = self.record_layout();
        nx + p + n + l + j
    }

    fn record(&mut self, _t: f64, step: usize, s: &[f64], out: &mut [f64]) -> Result<()> {
        self.measure(step, s, None, true)?;
        let (nx, p, n, l, j) = self.record_layout();
        out[..nx].copy_from_slice(&self.x);
        out[nx..nx + p].copy_from_slice(&self.y);
        let rest = &mut out[nx + p..];
        match &mut self.obs {
            Some(o) => {
                let u = self.u.at(step);
                o.sched.weights(u, &self.y, &mut o.wt);
                o.obs.estimate(&s[self.np..self.np + n], &self.y, &mut o.work);
                rest[..n].copy_from_slice(&o.work.xhat);
                rest[n..n + l].copy_from_slice(&s[self.np + n..]);
                rest[n + l..].copy_from_slice(&o.wt);
            }
            None => {
                if let Plant::Descriptor { wt, .. } = &self.plant {
                    rest[..j].copy_from_slice(wt);
                }
            }
        }
        Ok(())
    }
}
