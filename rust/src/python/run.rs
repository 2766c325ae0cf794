//! The run driver: one compiled loop ([`ClosedLoop`] under RK4) for every run from Python —
//! a plant alone (`Column.integrate`, `ReducedColumn.integrate`, `simulate` without an observer),
//! plant + observer (`simulate`); the observer on recorded data is `sampled.rs`. The loop runs with
//! the GIL released; every `progress_every` steps it takes the GIL for a moment to let Python see
//! Ctrl-C and to call the progress callback.

use std::panic::{catch_unwind, AssertUnwindSafe};

use numpy::{PyArray2, PyReadonlyArray1, PyReadonlyArray2};
use pyo3::prelude::*;

use super::convert::{array2, signal, vec1, vec2};
use super::errors::{guard, internal};
use super::models::{PyColumn, PyDescriptorPlant, PyReducedColumn};
use super::observer::{PyNonlinearObserver, PyObserver};
use crate::closed_loop::{ClosedLoop, ObserverStart};
use crate::column::ColumnModel;
use crate::error::Error;
use crate::model::Model;
use crate::observer::{Observer, PolytopicObserver};
use crate::output::Output;
use crate::reduced::ReducedModel;
use crate::rk4::{integrate_observed, n_records, Ode};
use crate::signal::Signal;

/// The plant argument of [`simulate`]: one of the compiled model classes.
#[derive(FromPyObject)]
enum PlantArg<'py> {
    Column(PyRef<'py, PyColumn>),
    Reduced(PyRef<'py, PyReducedColumn>),
    Descriptor(PyRef<'py, PyDescriptorPlant>),
}

/// The observer argument: either compiled observer.
#[derive(FromPyObject)]
enum ObserverArg<'py> {
    Polytopic(PyRef<'py, PyObserver>),
    Nonlinear(PyRef<'py, PyNonlinearObserver>),
}

/// Step grid, recording and progress of one run.
struct Run {
    dt: f64,
    n_steps: usize,
    every: usize,
    progress_every: usize,
    progress: Option<Py<PyAny>>,
}

/// The observer start from the optional `z0` / `xhat0` (not both; default `z0 = 0`) and `dhat0`
/// (default 0).
fn observer_start<O: Observer>(
    obs: &O,
    z0: Option<Vec<f64>>,
    xhat0: Option<Vec<f64>>,
    dhat0: Option<Vec<f64>>,
) -> PyResult<ObserverStart> {
    let sh = obs.shape();
    let dhat = dhat0.unwrap_or_else(|| vec![0.0; sh.l]);
    Ok(match (z0, xhat0) {
        (Some(_), Some(_)) => return Err(Error::invalid("z0, xhat0", "one of them, not both").into()),
        (_, Some(xhat)) => ObserverStart::Xhat { xhat, dhat },
        (z, None) => ObserverStart::Z { z: z.unwrap_or_else(|| vec![0.0; sh.n]), dhat },
    })
}

/// Builds the start of `lp` and runs it with the GIL released; returns the recorded samples as a
/// `(n_records, record_dim)` array.
fn run<'py, P: Model + Send, O: Observer + Send>(
    py: Python<'py>,
    mut lp: ClosedLoop<P, O>,
    x0: &[f64],
    start: Option<&ObserverStart>,
    run: Run,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let Run { dt, n_steps, every, progress_every, progress } = run;
    if every == 0 {
        return Err(Error::invalid("record_every", "an integer >= 1").into());
    }
    let mut s = lp.initial_state(x0, start)?;
    let m = lp.record_dim();
    let n_rec = n_records(n_steps, every);
    let mut out = Vec::new();
    let fits = n_rec
        .checked_mul(m)
        .filter(|&len| len <= isize::MAX as usize / 8)
        .is_some_and(|len| out.try_reserve_exact(len).is_ok());
    if !fits {
        return Err(Error::invalid(
            "record_every",
            format!("a record that fits in memory ({n_rec} samples of {m} values do not); record less often"),
        )
        .into());
    }
    out.resize(n_rec * m, 0.0);
    let mut pending: Option<PyErr> = None;
    let result = py.detach(|| {
        catch_unwind(AssertUnwindSafe(|| {
            // an exception from the signal check or the callback stops the run
            let on_progress = |step: usize| {
                Python::attach(|py| {
                    let r = py.check_signals().and_then(|_| match &progress {
                        Some(f) => f.call1(py, (step,)).map(|_| ()),
                        None => Ok(()),
                    });
                    r.map_err(|e| {
                        pending = Some(e);
                        Error::Interrupted { step }
                    })
                })
            };
            integrate_observed(
                &mut lp,
                &mut s,
                0.0,
                dt,
                n_steps,
                every,
                &mut out,
                progress_every,
                on_progress,
            )
        }))
    });
    if let Some(e) = pending {
        return Err(e);
    }
    match result {
        Ok(Ok(())) => array2(py, out, n_rec, m),
        Ok(Err(e)) => Err(e.into()),
        Err(payload) => Err(internal(&*payload)),
    }
}

/// The observer start from the optional `z0` / `xhat0` / `dhat0` arrays.
type StartArgs<'py> = (
    Option<PyReadonlyArray1<'py, f64>>,
    Option<PyReadonlyArray1<'py, f64>>,
    Option<PyReadonlyArray1<'py, f64>>,
);

/// The signals of a run: `u`, `d`, the measurement noise and the observer's own inputs (when they
/// are not `u`: `u` with the measured disturbances appended).
type Signals = (Signal, Signal, Option<Signal>, Option<Signal>);

/// The loop of `plant` with the optional observer `O`.
#[allow(clippy::too_many_arguments)]
fn run_with<'py, P: Model + Send, O: Observer + Send>(
    py: Python<'py>,
    plant: P,
    c: &Output,
    obs: Option<O>,
    start: &StartArgs<'py>,
    x0: &[f64],
    (u, d, noise, obs_u): Signals,
    held: bool,
    r: Run,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let start = match &obs {
        Some(o) => Some(observer_start(
            o,
            start.0.as_ref().map(vec1),
            start.1.as_ref().map(vec1),
            start.2.as_ref().map(vec1),
        )?),
        None => None,
    };
    let lp = match (obs, obs_u) {
        (Some(o), Some(v)) => ClosedLoop::with_observer_inputs(plant, o, c.clone(), u, d, v, noise, held)?,
        (None, Some(_)) => {
            return Err(Error::invalid("observer_u", "no observer inputs without an observer").into());
        }
        (obs, None) => ClosedLoop::with_output(plant, obs, c.clone(), u, d, noise, held)?,
    };
    run(py, lp, x0, start.as_ref(), r)
}

/// The loop of `plant` with the observer given from Python (or none).
#[allow(clippy::too_many_arguments)]
fn run_plant<'py, P: Model + Send>(
    py: Python<'py>,
    plant: P,
    c: &Output,
    obs: Option<&ObserverArg<'py>>,
    start: &StartArgs<'py>,
    x0: &[f64],
    signals: Signals,
    held: bool,
    r: Run,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    match obs {
        None => run_with(py, plant, c, None::<PolytopicObserver>, start, x0, signals, held, r),
        Some(ObserverArg::Polytopic(o)) => {
            run_with(py, plant, c, Some(o.inner.clone()), start, x0, signals, held, r)
        }
        Some(ObserverArg::Nonlinear(o)) => {
            run_with(py, plant, c, Some(o.inner.clone()), start, x0, signals, held, r)
        }
    }
}

/// Plant + observer, or the plant alone: `plant` is a compiled `Column`, `ReducedColumn` or
/// `DescriptorPlant`; `x0` its full initial state; `c` the output matrix (`(0, n)`: no outputs);
/// `temperature`: the measurements are the bubble points of the trays that the rows of `c`
/// select (a column plant with a temperature VLE); `observer_u`: the observer's inputs when they
/// are not `u` (`u` with the measured disturbances appended, as the sensors read them).
#[pyfunction]
#[allow(clippy::too_many_arguments)]
#[pyo3(signature = (plant, c, observer, x0, u, d, noise, dt, n_steps, every, held,
                    z0=None, xhat0=None, dhat0=None, progress_every=0, progress=None, temperature=false,
                    observer_u=None))]
pub fn simulate<'py>(
    py: Python<'py>,
    plant: &Bound<'py, PyAny>,
    c: PyReadonlyArray2<'py, f64>,
    observer: Option<&Bound<'py, PyAny>>,
    x0: PyReadonlyArray1<'py, f64>,
    u: PyReadonlyArray2<'py, f64>,
    d: PyReadonlyArray2<'py, f64>,
    noise: Option<PyReadonlyArray2<'py, f64>>,
    dt: f64,
    n_steps: usize,
    every: usize,
    held: bool,
    z0: Option<PyReadonlyArray1<'py, f64>>,
    xhat0: Option<PyReadonlyArray1<'py, f64>>,
    dhat0: Option<PyReadonlyArray1<'py, f64>>,
    progress_every: usize,
    progress: Option<Py<PyAny>>,
    temperature: bool,
    observer_u: Option<PyReadonlyArray2<'py, f64>>,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    guard(|| {
        let plant: PlantArg<'_> = plant.extract().map_err(|_| {
            PyErr::from(Error::invalid("plant", "a compiled Column, ReducedColumn or DescriptorPlant"))
        })?;
        let obs: Option<ObserverArg<'_>> = observer.map(|o| o.extract()).transpose().map_err(|_| {
            PyErr::from(Error::invalid("observer", "a compiled Observer or NonlinearObserver"))
        })?;
        let start = (z0, xhat0, dhat0);
        let noise = noise.as_ref().map(|v| signal("noise", v)).transpose()?;
        let obs_u = observer_u.as_ref().map(|v| signal("observer_u", v)).transpose()?;
        let signals = (signal("u", &u)?, signal("d", &d)?, noise, obs_u);
        let (x0, c) = (vec1(&x0), vec2(&c).0);
        let r = Run { dt, n_steps, every, progress_every, progress };
        let col = match &plant {
            PlantArg::Column(p) => Some(&p.inner),
            PlantArg::Reduced(p) => Some(p.inner.column()),
            PlantArg::Descriptor(_) => None,
        };
        let n = match &plant {
            PlantArg::Descriptor(p) => p.inner.n_states(),
            _ => col.map_or(0, |c| c.trays()),
        };
        let c = match (temperature, col) {
            (false, _) => Output::new(&c, n)?,
            (true, Some(col)) => Output::temperature(&c, n, col.vle())?,
            (true, None) => {
                return Err(Error::invalid(
                    "plant",
                    "a column (Column or ReducedColumn) for temperature outputs",
                )
                .into())
            }
        };
        match plant {
            PlantArg::Column(p) => {
                let m = ColumnModel::new(p.inner.clone());
                run_plant(py, m, &c, obs.as_ref(), &start, &x0, signals, held, r)
            }
            PlantArg::Reduced(p) => {
                let m = ReducedModel::new(p.inner.clone());
                run_plant(py, m, &c, obs.as_ref(), &start, &x0, signals, held, r)
            }
            PlantArg::Descriptor(p) => {
                let m = p.inner.clone();
                run_plant(py, m, &c, obs.as_ref(), &start, &x0, signals, held, r)
            }
        }
    })
}
