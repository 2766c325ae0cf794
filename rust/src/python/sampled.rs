//! `puio._core.SampledObserver`: the sampled-data observer ([`crate::sampled::Sampled`]) on
//! recorded or live samples, behind both `puio.estimate` and `puio.OnlineEstimator`. Its `run`
//! releases the GIL; a second thread calling into the same object while one runs is refused by
//! PyO3's borrow check (the Python wrapper serialises its callers with a lock first).

use std::panic::{catch_unwind, AssertUnwindSafe};

use numpy::{PyArray1, PyArray2, PyReadonlyArray1, PyReadonlyArray2};
use pyo3::prelude::*;

use super::convert::{array2, vec1, vec2};
use super::errors::{guard, internal};
use super::models::PyColumn;
use super::observer::{PyNonlinearObserver, PyObserver};
use crate::error::{check_len, Error, Result};
use crate::nonlinear::NonlinearObserver;
use crate::observer::{Observer, PolytopicObserver};
use crate::output::Output;
use crate::sampled::{Sampled, SampledState, Substeps};

// one per estimator, built once: boxing the larger variant would only add an indirection
#[allow(clippy::large_enum_variant)]
enum Inner {
    Polytopic(Sampled<PolytopicObserver>),
    Nonlinear(Sampled<NonlinearObserver>),
}

/// Calls `$body` with `$s` bound to the [`Sampled`] inside either variant.
macro_rules! with {
    ($inner:expr, $s:ident => $body:expr) => {
        match $inner {
            Inner::Polytopic($s) => $body,
            Inner::Nonlinear($s) => $body,
        }
    };
}

/// The observer state `[z; dhat]` from `z0` or `xhat0` (through the first measurement) and `dhat0`.
fn start<O: Observer>(
    obs: &O,
    z0: Option<Vec<f64>>,
    xhat0: Option<Vec<f64>>,
    dhat0: Vec<f64>,
    y0: &[f64],
) -> Result<Vec<f64>> {
    let sh = obs.shape();
    check_len("dhat0", &dhat0, sh.l)?;
    check_len("y0", y0, sh.p)?;
    let mut z = vec![0.0; sh.n];
    match (z0, xhat0) {
        (Some(_), Some(_)) => return Err(Error::invalid("z0, xhat0", "one of them, not both")),
        (Some(z0), None) => {
            check_len("z0", &z0, sh.n)?;
            z = z0;
        }
        (None, Some(x)) => {
            check_len("xhat0", &x, obs.n_estimate())?;
            crate::error::check_finite("y0 (to start from xhat0)", y0)?;
            obs.z_of(&x, y0, &mut z);
        }
        (None, None) => {}
    }
    z.extend_from_slice(&dhat0);
    Ok(z)
}

/// A compiled observer on its samples, from the first sample on.
#[pyclass(name = "SampledObserver", module = "puio._core")]
pub struct PySampled {
    inner: Inner,
}

#[pymethods]
impl PySampled {
    /// `observer` (a compiled `Observer` or `NonlinearObserver`) at its first sample `(t0, u0, y0)`,
    /// started from `z0` or `xhat0` and `dhat0`; `step_bound`: the observer's stable RK4 step
    /// (`inf`: one step per interval), or `substeps` per interval. `mask = (C, temperature,
    /// column)`: the observer's output map, when its formulation allows masking a missing sensor's
    /// innovation (else a missing sensor's last value is held).
    #[new]
    #[allow(clippy::too_many_arguments)]
    #[pyo3(signature = (observer, t0, u0, y0, dhat0, step_bound, z0=None, xhat0=None, substeps=None, mask=None))]
    fn new(
        observer: &Bound<'_, PyAny>,
        t0: f64,
        u0: PyReadonlyArray1<'_, f64>,
        y0: PyReadonlyArray1<'_, f64>,
        dhat0: PyReadonlyArray1<'_, f64>,
        step_bound: f64,
        z0: Option<PyReadonlyArray1<'_, f64>>,
        xhat0: Option<PyReadonlyArray1<'_, f64>>,
        substeps: Option<usize>,
        mask: Option<(PyReadonlyArray2<'_, f64>, bool, PyRef<'_, PyColumn>)>,
    ) -> PyResult<Self> {
        guard(|| {
            let (u0, y0, d0) = (vec1(&u0), vec1(&y0), vec1(&dhat0));
            let (z0, xhat0) = (z0.as_ref().map(vec1), xhat0.as_ref().map(vec1));
            let sub = match substeps {
                Some(m) => Substeps::Fixed(m),
                None => Substeps::Stable(step_bound),
            };
            let output = match &mask {
                None => None,
                Some((c, temperature, col)) => {
                    let (c, trays) = (vec2(c).0, col.inner.trays());
                    Some(if *temperature {
                        Output::temperature(&c, trays, col.inner.vle())?
                    } else {
                        Output::new(&c, trays)?
                    })
                }
            };
            let first = (t0, &u0[..], &y0[..]);
            let inner = if let Ok(o) = observer.extract::<PyRef<'_, PyObserver>>() {
                if output.is_some() {
                    return Err(
                        Error::invalid("mask", "None for a PI observer (it holds missing sensors)").into()
                    );
                }
                let s0 = start(&o.inner, z0, xhat0, d0, &y0)?;
                Inner::Polytopic(Sampled::new(o.inner.clone(), s0, first, sub, None)?)
            } else if let Ok(o) = observer.extract::<PyRef<'_, PyNonlinearObserver>>() {
                let s0 = start(&o.inner, z0, xhat0, d0, &y0)?;
                Inner::Nonlinear(Sampled::new(o.inner.clone(), s0, first, sub, output)?)
            } else {
                return Err(Error::invalid("observer", "a compiled Observer or NonlinearObserver").into());
            };
            Ok(PySampled { inner })
        })
    }

    /// Time of the current (last) sample.
    #[getter]
    fn time(&self) -> f64 {
        with!(&self.inner, s => s.time())
    }

    /// Length of one record: `[xhat; dhat; weights; y as seen]`.
    #[getter]
    fn record_dim(&self) -> usize {
        with!(&self.inner, s => s.record_dim())
    }

    /// The record of the current sample.
    fn record<'py>(&mut self, py: Python<'py>) -> PyResult<Bound<'py, PyArray1<f64>>> {
        guard(|| {
            let r = with!(&self.inner, s => s.record_dim());
            let mut out = vec![0.0; r];
            with!(&mut self.inner, s => s.record(&mut out))?;
            Ok(PyArray1::from_vec(py, out))
        })
    }

    /// Advances through the samples `t (T,)`, `u (T, nu)`, `y (T, p)` (NaN: a missing sensor) with
    /// the GIL released; returns their records `(T, record_dim)`. On an error the observer stays at
    /// the last sample it reached.
    #[pyo3(signature = (t, u, y, progress_every=0, progress=None))]
    fn run<'py>(
        &mut self,
        py: Python<'py>,
        t: PyReadonlyArray1<'py, f64>,
        u: PyReadonlyArray2<'py, f64>,
        y: PyReadonlyArray2<'py, f64>,
        progress_every: usize,
        progress: Option<Py<PyAny>>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let (t, (u, _, _), (y, _, _)) = (vec1(&t), vec2(&u), vec2(&y));
        let r = with!(&self.inner, s => s.record_dim());
        let n = t.len();
        let mut out = Vec::new();
        if n.checked_mul(r).is_none_or(|len| out.try_reserve_exact(len).is_err()) {
            return Err(Error::invalid(
                "t",
                format!("a record that fits in memory ({n} samples of {r} values)"),
            )
            .into());
        }
        out.resize(n * r, 0.0);
        let mut pending: Option<PyErr> = None;
        let inner = &mut self.inner;
        let result = py.detach(|| {
            catch_unwind(AssertUnwindSafe(|| {
                let on_progress = |k: usize| {
                    Python::attach(|py| {
                        let res = py.check_signals().and_then(|_| match &progress {
                            Some(f) => f.call1(py, (k,)).map(|_| ()),
                            None => Ok(()),
                        });
                        res.map_err(|e| {
                            pending = Some(e);
                            Error::Interrupted { step: k }
                        })
                    })
                };
                with!(inner, s => s.run(&t, &u, &y, &mut out, progress_every, on_progress))
            }))
        });
        if let Some(e) = pending {
            return Err(e);
        }
        match result {
            Ok(Ok(())) => array2(py, out, n, r),
            Ok(Err(e)) => Err(e.into()),
            Err(payload) => Err(internal(&*payload)),
        }
    }

    /// The state as `(t, s, u, y, y_last, masked, scale, steps)` (`masked` as 0/1 floats).
    #[allow(clippy::type_complexity)]
    fn state(&self) -> (f64, Vec<f64>, Vec<f64>, Vec<f64>, Vec<f64>, Vec<f64>, f64, usize) {
        let st = with!(&self.inner, s => s.save());
        let masked = st.masked.iter().map(|m| if *m { 1.0 } else { 0.0 }).collect();
        (st.t, st.s, st.u, st.y, st.y_last, masked, st.scale, st.steps)
    }

    /// Puts back a state from [`PySampled::state`].
    #[allow(clippy::too_many_arguments)]
    fn restore(
        &mut self,
        t: f64,
        s: Vec<f64>,
        u: Vec<f64>,
        y: Vec<f64>,
        y_last: Vec<f64>,
        masked: Vec<f64>,
        scale: f64,
        steps: usize,
    ) -> PyResult<()> {
        guard(|| {
            let masked = masked.iter().map(|m| *m != 0.0).collect();
            let st = SampledState { t, s, u, y, y_last, masked, scale, steps };
            Ok(with!(&mut self.inner, x => x.restore(st))?)
        })
    }
}
