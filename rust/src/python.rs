//! PyO3 bindings: thin wrappers that copy arrays in, release the GIL around the kernels, and map
//! [`Error`] once to the `puio.errors` classes. Every entry point runs inside [`guard`], so a Rust
//! panic surfaces as `puio.errors.InternalError`, never as a `PanicException`.

use std::panic::{catch_unwind, AssertUnwindSafe};

use numpy::{PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2, PyReadonlyArray3};
use pyo3::prelude::*;

use crate::column::{Column, Tridiagonal, VleProfile};
use crate::descriptor::{DescriptorPlant, PlantShape};
use crate::error::Error;
use crate::observer::{ObserverShape, PiObserver};
use crate::reduced::{ReducedColumn, ReducedWork};
use crate::rk4::{integrate_observed, n_records, Ode, Signal};
use crate::scheduler::{Scheduler, Source};
use crate::simulate::{ClosedLoop, ObserverPart, Plant};
use crate::vle::{Antoine, VanLaar, Vle};

fn py_error(py: Python<'_>, class: &str, msg: String) -> PyErr {
    match py.import("puio.errors").and_then(|m| m.getattr(class)) {
        Ok(cls) => PyErr::from_value(
            cls.call1((msg,)).unwrap_or_else(|e| e.into_value(py).into_bound(py).into_any()),
        ),
        Err(e) => e,
    }
}

fn to_py(py: Python<'_>, e: Error) -> PyErr {
    let class = match &e {
        Error::Invalid { .. } => "ArgumentError",
        Error::NoConvergence { .. } => "ConvergenceError",
        Error::NonFinite { .. } => "SimulationError",
        Error::Interrupted { .. } => "SimulationError",
    };
    py_error(py, class, e.to_string())
}

/// Runs `f`, turning a panic into `puio.errors.InternalError`.
fn guard<T>(py: Python<'_>, f: impl FnOnce() -> PyResult<T>) -> PyResult<T> {
    match catch_unwind(AssertUnwindSafe(f)) {
        Ok(r) => r,
        Err(payload) => {
            let what = payload
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| payload.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "unknown panic".into());
            Err(py_error(
                py,
                "InternalError",
                format!("internal error in puio's compiled core (please report): {what}"),
            ))
        }
    }
}

/// A computed result must be finite: arguments that are finite but so large that the arithmetic
/// overflows end here as an `ArgumentError`, never as a silent inf or NaN.
fn finite_result(py: Python<'_>, what: &str, v: &[f64]) -> PyResult<()> {
    match v.iter().position(|x| !x.is_finite()) {
        None => Ok(()),
        Some(i) => Err(to_py(
            py,
            Error::invalid(
                what,
                format!(
                    "arguments whose result is finite (entry {i} overflowed to {}); scale them down",
                    v[i]
                ),
            ),
        )),
    }
}

fn vec1(a: &PyReadonlyArray1<'_, f64>) -> Vec<f64> {
    a.as_array().iter().copied().collect()
}

fn vec3(a: &PyReadonlyArray3<'_, f64>) -> (Vec<f64>, [usize; 3]) {
    let v = a.as_array();
    let (j, r, c) = v.dim();
    (v.iter().copied().collect(), [j, r, c])
}

fn vec2(a: &PyReadonlyArray2<'_, f64>) -> (Vec<f64>, usize, usize) {
    let v = a.as_array();
    let (r, c) = v.dim();
    (v.iter().copied().collect(), r, c)
}

fn array2<'py>(
    py: Python<'py>,
    v: Vec<f64>,
    rows: usize,
    cols: usize,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    PyArray1::from_vec(py, v).reshape([rows, cols])
}

/// Sampled inputs `(u, d)` of two columns each, checked.
fn signals(
    py: Python<'_>,
    u: &PyReadonlyArray2<'_, f64>,
    d: &PyReadonlyArray2<'_, f64>,
) -> PyResult<(Signal, Signal)> {
    let (uv, _, uc) = vec2(u);
    let (dv, _, dc) = vec2(d);
    if uc != 2 || dc != 2 {
        return Err(to_py(py, Error::invalid(if uc != 2 { "u" } else { "d" }, "2 columns")));
    }
    Ok((
        Signal::new("u", uv, 2).map_err(|e| to_py(py, e))?,
        Signal::new("d", dv, 2).map_err(|e| to_py(py, e))?,
    ))
}

/// `x0` copied out and checked: `n` finite values.
fn initial_state(py: Python<'_>, x0: &PyReadonlyArray1<'_, f64>, n: usize) -> PyResult<Vec<f64>> {
    let x = vec1(x0);
    crate::error::check_len("x0", &x, n)
        .and_then(|_| crate::error::check_finite("x0", &x))
        .map_err(|e| to_py(py, e))?;
    Ok(x)
}

/// Progress reporting of a long run: every `every` steps (0: never) check for Ctrl-C and call
/// `callback(steps_done)` if given.
#[derive(Default)]
struct Progress {
    every: usize,
    callback: Option<Py<PyAny>>,
}

/// Runs [`integrate_observed`] on `ode` with the GIL released (and a panic guard inside the detached
/// closure); returns the recorded samples as a `(n_records, record_dim)` array.
#[allow(clippy::too_many_arguments)]
fn run_detached<'py, O: Ode + Send>(
    py: Python<'py>,
    mut ode: O,
    mut x: Vec<f64>,
    t0: f64,
    dt: f64,
    n_steps: usize,
    record_every: usize,
    progress: Progress,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    if record_every == 0 {
        return Err(to_py(py, Error::invalid("record_every", "an integer >= 1")));
    }
    let m = ode.record_dim();
    let n_rec = n_records(n_steps, record_every);
    let mut out = Vec::new();
    let fits = n_rec
        .checked_mul(m)
        .filter(|&len| len <= isize::MAX as usize / 8)
        .is_some_and(|len| out.try_reserve_exact(len).is_ok());
    if !fits {
        return Err(to_py(
            py,
            Error::invalid(
                "record_every",
                format!(
                    "a record that fits in memory ({n_rec} samples of {m} values do not); record less often"
                ),
            ),
        ));
    }
    out.resize(n_rec * m, 0.0);
    let Progress { every, callback } = progress;
    let mut pending: Option<PyErr> = None;
    let result = py.detach(|| {
        catch_unwind(AssertUnwindSafe(|| {
            // Every `every` steps: take the GIL for a moment to let Python see Ctrl-C and to
            // call the progress callback; an exception from either stops the run.
            let on_progress = |step: usize| {
                Python::attach(|py| {
                    let r = py.check_signals().and_then(|_| match &callback {
                        Some(f) => f.call1(py, (step,)).map(|_| ()),
                        None => Ok(()),
                    });
                    r.map_err(|e| {
                        pending = Some(e);
                        Error::Interrupted { step }
                    })
                })
            };
            integrate_observed(&mut ode, &mut x, t0, dt, n_steps, record_every, &mut out, every, on_progress)
        }))
        .map(|r| r.map(|_| out))
    });
    if let Some(e) = pending {
        return Err(e);
    }
    match result {
        Ok(Ok(out)) => array2(py, out, n_rec, m),
        Ok(Err(e)) => Err(to_py(py, e)),
        Err(_) => {
            Err(py_error(py, "InternalError", "internal error during integration (please report)".into()))
        }
    }
}

/// A VLE model (constant volatility or modified Raoult with Van Laar and Antoine).
#[pyclass(name = "Vle", module = "puio._core", frozen)]
pub struct PyVle {
    inner: Vle,
}

#[pymethods]
impl PyVle {
    #[staticmethod]
    fn constant_volatility(py: Python<'_>, alpha: f64) -> PyResult<Self> {
        guard(py, || {
            let inner = Vle::ConstantVolatility { alpha };
            inner.check().map_err(|e| to_py(py, e))?;
            Ok(PyVle { inner })
        })
    }

    #[staticmethod]
    fn modified_raoult(
        py: Python<'_>,
        light: (f64, f64, f64),
        heavy: (f64, f64, f64),
        a12: f64,
        a21: f64,
        pressure: f64,
    ) -> PyResult<Self> {
        guard(py, || {
            let inner = Vle::ModifiedRaoult {
                light: Antoine { a: light.0, b: light.1, c: light.2 },
                heavy: Antoine { a: heavy.0, b: heavy.1, c: heavy.2 },
                activity: VanLaar { a12, a21 },
                pressure,
            };
            inner.check().map_err(|e| to_py(py, e))?;
            Ok(PyVle { inner })
        })
    }

    /// `(y, dy/dx, T)` at each entry of `x` (T is NaN for constant volatility).
    #[allow(clippy::type_complexity)]
    fn eval<'py>(
        &self,
        py: Python<'py>,
        x: PyReadonlyArray1<'py, f64>,
    ) -> PyResult<(Bound<'py, PyArray1<f64>>, Bound<'py, PyArray1<f64>>, Bound<'py, PyArray1<f64>>)> {
        guard(py, || {
            let x = vec1(&x);
            let n = x.len();
            let (mut y, mut k, mut t) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
            for i in 0..n {
                let p = self.inner.eval(x[i], f64::NAN).map_err(|e| to_py(py, e))?;
                y[i] = p.y;
                k[i] = p.dydx;
                t[i] = p.temperature;
            }
            Ok((PyArray1::from_vec(py, y), PyArray1::from_vec(py, k), PyArray1::from_vec(py, t)))
        })
    }
}

/// The compiled N-tray column (see `column.rs`).
#[pyclass(name = "Column", module = "puio._core", frozen)]
pub struct PyColumn {
    inner: Column,
}

struct ColumnOde<'a> {
    col: &'a Column,
    prof: VleProfile,
    u: Signal,
    d: Signal,
}

impl Ode for ColumnOde<'_> {
    fn dim(&self) -> usize {
        self.col.trays()
    }
    #[inline]
    fn rhs(&mut self, _t: f64, step: usize, x: &[f64], dx: &mut [f64]) -> crate::Result<()> {
        self.col.rhs(x, self.u.at(step), self.d.at(step), &mut self.prof, dx)
    }
}

impl PyColumn {
    fn args(
        &self,
        py: Python<'_>,
        x: &PyReadonlyArray1<'_, f64>,
        u: &PyReadonlyArray1<'_, f64>,
        d: &PyReadonlyArray1<'_, f64>,
    ) -> PyResult<(Vec<f64>, Vec<f64>, Vec<f64>)> {
        let (x, u, d) = (vec1(x), vec1(u), vec1(d));
        self.inner.check_args(&x, &u, &d).map_err(|e| to_py(py, e))?;
        Ok((x, u, d))
    }
}

#[pymethods]
impl PyColumn {
    /// `trays`, 0-based `feed`, `holdup` (1 or `trays` values), `vle`.
    #[new]
    fn new(
        py: Python<'_>,
        trays: usize,
        feed: usize,
        holdup: PyReadonlyArray1<'_, f64>,
        vle: &PyVle,
    ) -> PyResult<Self> {
        guard(py, || {
            let inner =
                Column::new(trays, feed, &vec1(&holdup), vle.inner.clone()).map_err(|e| to_py(py, e))?;
            Ok(PyColumn { inner })
        })
    }

    /// `x' = f(x, u, d)`.
    fn rhs<'py>(
        &self,
        py: Python<'py>,
        x: PyReadonlyArray1<'py, f64>,
        u: PyReadonlyArray1<'py, f64>,
        d: PyReadonlyArray1<'py, f64>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        guard(py, || {
            let (x, u, d) = self.args(py, &x, &u, &d)?;
            let n = self.inner.trays();
            let mut prof = VleProfile::new(n);
            let mut out = vec![0.0; n];
            self.inner.rhs(&x, &u, &d, &mut prof, &mut out).map_err(|e| to_py(py, e))?;
            finite_result(py, "x, u, d (rhs)", &out)?;
            Ok(PyArray1::from_vec(py, out))
        })
    }

    /// Tray balances `g = M x'` and the VLE profile `(g, y, dy/dx, T)`.
    #[allow(clippy::type_complexity)]
    fn balances<'py>(
        &self,
        py: Python<'py>,
        x: PyReadonlyArray1<'py, f64>,
        u: PyReadonlyArray1<'py, f64>,
        d: PyReadonlyArray1<'py, f64>,
    ) -> PyResult<(
        Bound<'py, PyArray1<f64>>,
        Bound<'py, PyArray1<f64>>,
        Bound<'py, PyArray1<f64>>,
        Bound<'py, PyArray1<f64>>,
    )> {
        guard(py, || {
            let (x, u, d) = self.args(py, &x, &u, &d)?;
            let n = self.inner.trays();
            let mut prof = VleProfile::new(n);
            self.inner.vle_profile(&x, &mut prof).map_err(|e| to_py(py, e))?;
            let mut g = vec![0.0; n];
            self.inner.balances(&x, &prof.y, &u, &d, &mut g);
            finite_result(py, "x, u, d (balances)", &g)?;
            Ok((
                PyArray1::from_vec(py, g),
                PyArray1::from_vec(py, prof.y),
                PyArray1::from_vec(py, prof.dydx),
                PyArray1::from_vec(py, prof.temperature),
            ))
        })
    }

    /// Jacobians of the balances `(dg/dx (n x n), dg/du (n x 2), dg/dd (n x 2))`.
    #[allow(clippy::type_complexity)]
    fn balance_jacobians<'py>(
        &self,
        py: Python<'py>,
        x: PyReadonlyArray1<'py, f64>,
        u: PyReadonlyArray1<'py, f64>,
        d: PyReadonlyArray1<'py, f64>,
    ) -> PyResult<(Bound<'py, PyArray2<f64>>, Bound<'py, PyArray2<f64>>, Bound<'py, PyArray2<f64>>)> {
        guard(py, || {
            let (x, u, d) = self.args(py, &x, &u, &d)?;
            let n = self.inner.trays();
            let mut prof = VleProfile::new(n);
            self.inner.vle_profile(&x, &mut prof).map_err(|e| to_py(py, e))?;
            let mut jac = Tridiagonal { lower: vec![0.0; n], diag: vec![0.0; n], upper: vec![0.0; n] };
            self.inner.balance_jacobian(&prof, &u, &d, &mut jac);
            let mut dense = vec![0.0; n * n];
            for p in 0..n {
                dense[p * n + p] = jac.diag[p];
                if p > 0 {
                    dense[p * n + p - 1] = jac.lower[p];
                }
                if p + 1 < n {
                    dense[p * n + p + 1] = jac.upper[p];
                }
            }
            let (mut du, mut dd) = (vec![0.0; 2 * n], vec![0.0; 2 * n]);
            self.inner.balance_input_jacobian(&x, &prof.y, &d, &mut du, &mut dd);
            for part in [&dense, &du, &dd] {
                finite_result(py, "x, u, d (Jacobian)", part)?;
            }
            Ok((array2(py, dense, n, n)?, array2(py, du, n, 2)?, array2(py, dd, n, 2)?))
        })
    }

    /// RK4 from `x0` over `n_steps` steps of `dt`; `u`, `d` are `(rows, 2)` held per step (one row:
    /// constant). Returns the `(n_steps // record_every + 1, trays)` recorded states.
    #[allow(clippy::too_many_arguments)]
    fn integrate<'py>(
        &self,
        py: Python<'py>,
        x0: PyReadonlyArray1<'py, f64>,
        t0: f64,
        dt: f64,
        n_steps: usize,
        record_every: usize,
        u: PyReadonlyArray2<'py, f64>,
        d: PyReadonlyArray2<'py, f64>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        guard(py, || {
            let n = self.inner.trays();
            let x = initial_state(py, &x0, n)?;
            let (u, d) = signals(py, &u, &d)?;
            let ode = ColumnOde { col: &self.inner, prof: VleProfile::new(n), u, d };
            run_detached(py, ode, x, t0, dt, n_steps, record_every, Progress::default())
        })
    }

    /// Test hook: panics inside the compiled core so tests can check the panic guard.
    #[staticmethod]
    fn _panic_for_test(py: Python<'_>) -> PyResult<()> {
        guard(py, || panic!("deliberate panic for the test suite"))
    }
}

/// The reduced (descriptor) column: dynamic trays integrated, algebraic trays solved per stage.
#[pyclass(name = "ReducedColumn", module = "puio._core", frozen)]
pub struct PyReducedColumn {
    inner: ReducedColumn,
}

struct ReducedOde<'a> {
    red: &'a ReducedColumn,
    work: ReducedWork,
    u: Signal,
    d: Signal,
}

impl Ode for ReducedOde<'_> {
    fn dim(&self) -> usize {
        self.red.n_dynamic()
    }
    fn rhs(&mut self, _t: f64, step: usize, x: &[f64], dx: &mut [f64]) -> crate::Result<()> {
        self.red.rhs(x, self.u.at(step), self.d.at(step), &mut self.work, dx)
    }
    fn record_dim(&self) -> usize {
        self.red.column().trays()
    }
    fn record(&mut self, _t: f64, step: usize, x: &[f64], out: &mut [f64]) -> crate::Result<()> {
        for (k, &p) in self.red.dynamic_indices().iter().enumerate() {
            self.work.x[p] = x[k];
        }
        self.red.solve_algebraic(self.u.at(step), self.d.at(step), &mut self.work)?;
        out.copy_from_slice(&self.work.x);
        Ok(())
    }
}

#[pymethods]
impl PyReducedColumn {
    #[new]
    fn new(py: Python<'_>, column: PyRef<'_, PyColumn>, e: PyReadonlyArray1<'_, f64>) -> PyResult<Self> {
        guard(py, || {
            let inner = ReducedColumn::new(column.inner.clone(), &vec1(&e)).map_err(|e| to_py(py, e))?;
            Ok(PyReducedColumn { inner })
        })
    }

    /// The full tray state with the algebraic trays solved for the dynamic trays of `x`
    /// (its algebraic entries are the starting point).
    fn solve_algebraic<'py>(
        &self,
        py: Python<'py>,
        x: PyReadonlyArray1<'py, f64>,
        u: PyReadonlyArray1<'py, f64>,
        d: PyReadonlyArray1<'py, f64>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        guard(py, || {
            let (x, u, d) = (vec1(&x), vec1(&u), vec1(&d));
            self.inner.column().check_args(&x, &u, &d).map_err(|e| to_py(py, e))?;
            let mut w = ReducedWork::new(x.len());
            w.x.copy_from_slice(&x);
            self.inner.solve_algebraic(&u, &d, &mut w).map_err(|e| to_py(py, e))?;
            Ok(PyArray1::from_vec(py, w.x))
        })
    }

    /// RK4 of the dynamic trays from the full state `x0`; records full tray states.
    #[allow(clippy::too_many_arguments)]
    fn integrate<'py>(
        &self,
        py: Python<'py>,
        x0: PyReadonlyArray1<'py, f64>,
        t0: f64,
        dt: f64,
        n_steps: usize,
        record_every: usize,
        u: PyReadonlyArray2<'py, f64>,
        d: PyReadonlyArray2<'py, f64>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        guard(py, || {
            let n = self.inner.column().trays();
            let x0 = initial_state(py, &x0, n)?;
            let (u, d) = signals(py, &u, &d)?;
            let red = &self.inner;
            let mut work = ReducedWork::new(n);
            work.x.copy_from_slice(&x0);
            let xd: Vec<f64> = red.dynamic_indices().iter().map(|&p| x0[p]).collect();
            run_detached(
                py,
                ReducedOde { red, work, u, d },
                xd,
                t0,
                dt,
                n_steps,
                record_every,
                Progress::default(),
            )
        })
    }
}

/// Scheduling weights as data (multilinear interpolation over a grid); see `scheduler.rs`.
#[pyclass(name = "Scheduler", module = "puio._core", frozen)]
pub struct PyScheduler {
    inner: Scheduler,
}

#[pymethods]
impl PyScheduler {
    /// `axes`: grid values per variable; `vertex_of_grid`: vertex at each flat grid index;
    /// `signals`: `("u" | "y", index)` per variable; `offset`: added to the signals.
    #[new]
    fn new(
        py: Python<'_>,
        axes: Vec<Vec<f64>>,
        vertex_of_grid: Vec<usize>,
        signals: Vec<(String, usize)>,
        offset: Vec<f64>,
    ) -> PyResult<Self> {
        guard(py, || {
            let mut sig = Vec::with_capacity(signals.len());
            for (kind, i) in signals {
                sig.push(match kind.as_str() {
                    "u" => (Source::U, i),
                    "y" => (Source::Y, i),
                    other => {
                        return Err(to_py(
                            py,
                            Error::invalid("signals", format!("'u' or 'y', got {other:?}")),
                        ))
                    }
                });
            }
            let inner = Scheduler::new(axes, vertex_of_grid, sig, offset).map_err(|e| to_py(py, e))?;
            Ok(PyScheduler { inner })
        })
    }

    /// The single-model scheduler (weight 1).
    #[staticmethod]
    fn single() -> Self {
        PyScheduler { inner: Scheduler::single() }
    }

    /// Weights at the signals `u`, `y` (1-D arrays).
    fn weights<'py>(
        &self,
        py: Python<'py>,
        u: PyReadonlyArray1<'py, f64>,
        y: PyReadonlyArray1<'py, f64>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        guard(py, || {
            let (u, y) = (vec1(&u), vec1(&y));
            self.inner.check_signals(u.len(), y.len()).map_err(|e| to_py(py, e))?;
            crate::error::check_finite("u", &u)
                .and_then(|_| crate::error::check_finite("y", &y))
                .map_err(|e| to_py(py, e))?;
            let mut w = vec![0.0; self.inner.n_vertices()];
            self.inner.weights(&u, &y, &mut w);
            Ok(PyArray1::from_vec(py, w))
        })
    }
}

/// The compiled PI observer (stacked vertex matrices) with its scheduler.
#[pyclass(name = "Observer", module = "puio._core", frozen)]
pub struct PyObserver {
    inner: PiObserver,
    sched: Scheduler,
}

#[pymethods]
impl PyObserver {
    /// Stacks `N (J,n,n)`, `G (J,n,k)`, `L (J,n,p)`, `H (J,n,l)`, `Phi (J,l,p)`, `Uk (J,n)`,
    /// `C (p,n)`, `M (n,p)` and the scheduler.
    #[new]
    #[allow(clippy::too_many_arguments)]
    #[pyo3(signature = (n, g, l, h, phi, uk, c, m, scheduler))]
    fn new(
        py: Python<'_>,
        n: PyReadonlyArray3<'_, f64>,
        g: PyReadonlyArray3<'_, f64>,
        l: PyReadonlyArray3<'_, f64>,
        h: PyReadonlyArray3<'_, f64>,
        phi: PyReadonlyArray3<'_, f64>,
        uk: PyReadonlyArray2<'_, f64>,
        c: PyReadonlyArray2<'_, f64>,
        m: PyReadonlyArray2<'_, f64>,
        scheduler: &PyScheduler,
    ) -> PyResult<Self> {
        guard(py, || {
            let (nv, sn) = vec3(&n);
            let (gv, sg) = vec3(&g);
            let (lv, sl) = vec3(&l);
            let (hv, sh) = vec3(&h);
            let (pv, _) = vec3(&phi);
            let shape = ObserverShape { n: sn[1], nu: sg[2], p: sl[2], l: sh[2], j: sn[0] };
            let inner =
                PiObserver::new(shape, &nv, &gv, &lv, &hv, &vec2(&uk).0, &pv, &vec2(&c).0, &vec2(&m).0)
                    .map_err(|e| to_py(py, e))?;
            ObserverPart::check(&inner, &scheduler.inner).map_err(|e| to_py(py, e))?;
            Ok(PyObserver { inner, sched: scheduler.inner.clone() })
        })
    }

    /// The derivative of `[z; dhat]` at weights `w`, input `u` and measurement `y` (tests).
    fn rhs<'py>(
        &self,
        py: Python<'py>,
        w: PyReadonlyArray1<'py, f64>,
        s: PyReadonlyArray1<'py, f64>,
        u: PyReadonlyArray1<'py, f64>,
        y: PyReadonlyArray1<'py, f64>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        guard(py, || {
            let sh = self.inner.shape();
            let (w, s, u, y) = (vec1(&w), vec1(&s), vec1(&u), vec1(&y));
            crate::error::check_len("w", &w, sh.j)
                .and_then(|_| crate::error::check_len("s", &s, sh.n + sh.l))
                .and_then(|_| crate::error::check_len("u", &u, sh.nu))
                .and_then(|_| crate::error::check_len("y", &y, sh.p))
                .map_err(|e| to_py(py, e))?;
            let mut work = self.inner.work();
            let mut ds = vec![0.0; sh.n + sh.l];
            self.inner.rhs(&w, &s, &u, &y, &mut work, &mut ds);
            Ok(PyArray1::from_vec(py, ds))
        })
    }
}

/// A linear (polytopic) descriptor plant in SVD coordinates; see `descriptor.rs`.
#[pyclass(name = "DescriptorPlant", module = "puio._core", frozen)]
pub struct PyDescriptorPlant {
    inner: DescriptorPlant,
    sched: Scheduler,
}

#[pymethods]
impl PyDescriptorPlant {
    #[new]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        at: PyReadonlyArray3<'_, f64>,
        bt: PyReadonlyArray3<'_, f64>,
        rt: PyReadonlyArray3<'_, f64>,
        kt: PyReadonlyArray2<'_, f64>,
        sr: PyReadonlyArray1<'_, f64>,
        v: PyReadonlyArray2<'_, f64>,
        scheduler: &PyScheduler,
    ) -> PyResult<Self> {
        guard(py, || {
            let (a, sa) = vec3(&at);
            let (b, sb) = vec3(&bt);
            let (r, sr3) = vec3(&rt);
            let sv = vec1(&sr);
            let shape = PlantShape { n: sa[1], r: sv.len(), nu: sb[2], l: sr3[2], j: sa[0] };
            let inner = DescriptorPlant::new(shape, &a, &b, &r, &vec2(&kt).0, &sv, &vec2(&v).0)
                .map_err(|e| to_py(py, e))?;
            if scheduler.inner.n_vertices() != shape.j {
                return Err(to_py(py, Error::invalid("scheduler", format!("{} vertices", shape.j))));
            }
            Ok(PyDescriptorPlant { inner, sched: scheduler.inner.clone() })
        })
    }
}

fn signal(py: Python<'_>, name: &str, a: &PyReadonlyArray2<'_, f64>) -> PyResult<Signal> {
    let (v, _, c) = vec2(a);
    Signal::new(name, v, c).map_err(|e| to_py(py, e))
}

/// Runs `loop_` with RK4 with the GIL released; returns the recorded samples.
fn run_loop<'py>(
    py: Python<'py>,
    lp: ClosedLoop,
    s0: Vec<f64>,
    dt: f64,
    n_steps: usize,
    record_every: usize,
    progress: Progress,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    if s0.len() != lp.dim() {
        return Err(to_py(
            py,
            Error::invalid("initial state", format!("{} values, got {}", lp.dim(), s0.len())),
        ));
    }
    crate::error::check_finite("initial state", &s0).map_err(|e| to_py(py, e))?;
    run_detached(py, lp, s0, 0.0, dt, n_steps, record_every, progress)
}

/// Plant + observer (or plant alone): `plant` is a compiled `Column`, `ReducedColumn` or
/// `DescriptorPlant`; `x0` its full initial state; `s0` the observer's `[z; dhat]`.
#[pyfunction]
#[allow(clippy::too_many_arguments)]
#[pyo3(signature = (plant, c, observer, x0, s0, u, d, noise, dt, n_steps, record_every, held, progress_every=0, progress=None))]
fn simulate<'py>(
    py: Python<'py>,
    plant: &Bound<'py, PyAny>,
    c: PyReadonlyArray2<'py, f64>,
    observer: Option<PyRef<'py, PyObserver>>,
    x0: PyReadonlyArray1<'py, f64>,
    s0: PyReadonlyArray1<'py, f64>,
    u: PyReadonlyArray2<'py, f64>,
    d: PyReadonlyArray2<'py, f64>,
    noise: Option<PyReadonlyArray2<'py, f64>>,
    dt: f64,
    n_steps: usize,
    record_every: usize,
    held: bool,
    progress_every: usize,
    progress: Option<Py<PyAny>>,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    guard(py, || {
        let x0 = vec1(&x0);
        crate::error::check_finite("x0", &x0).map_err(|e| to_py(py, e))?;
        let (plant, xs) = if let Ok(col) = plant.cast::<PyColumn>() {
            let col = col.get().inner.clone();
            crate::error::check_len("x0", &x0, col.trays()).map_err(|e| to_py(py, e))?;
            let n = col.trays();
            (Plant::Column { col, prof: VleProfile::new(n) }, x0)
        } else if let Ok(red) = plant.cast::<PyReducedColumn>() {
            let red = red.get().inner.clone();
            let n = red.column().trays();
            crate::error::check_len("x0", &x0, n).map_err(|e| to_py(py, e))?;
            let mut work = ReducedWork::new(n);
            work.x.copy_from_slice(&x0);
            let xs = red.dynamic_indices().iter().map(|&p| x0[p]).collect();
            (Plant::Reduced { red, work }, xs)
        } else if let Ok(dp) = plant.cast::<PyDescriptorPlant>() {
            let dp = dp.get();
            crate::error::check_len("x0", &x0, dp.inner.n_states()).map_err(|e| to_py(py, e))?;
            let xs = dp.inner.differential_coordinates(&x0);
            let plant = Plant::Descriptor {
                plant: dp.inner.clone(),
                sched: dp.sched.clone(),
                work: dp.inner.work(),
                wt: vec![0.0; dp.sched.n_vertices()],
            };
            (plant, xs)
        } else {
            return Err(to_py(
                py,
                Error::invalid("plant", "a compiled Column, ReducedColumn or DescriptorPlant"),
            ));
        };
        let obs = match &observer {
            Some(o) => Some(ObserverPart::new(o.inner.clone(), o.sched.clone()).map_err(|e| to_py(py, e))?),
            None => None,
        };
        let noise = match &noise {
            Some(v) => Some(signal(py, "noise", v)?),
            None => None,
        };
        let lp =
            ClosedLoop::new(plant, obs, vec2(&c).0, signal(py, "u", &u)?, signal(py, "d", &d)?, noise, held)
                .map_err(|e| to_py(py, e))?;
        let mut s = xs;
        s.extend(vec1(&s0));
        run_loop(py, lp, s, dt, n_steps, record_every, Progress { every: progress_every, callback: progress })
    })
}

/// The observer alone on recorded `(u, y)` held per step; records `[y; xhat; dhat; weights]`.
#[pyfunction]
#[allow(clippy::too_many_arguments)]
#[pyo3(signature = (observer, s0, u, y, dt, n_steps, record_every, progress_every=0, progress=None))]
fn estimate<'py>(
    py: Python<'py>,
    observer: PyRef<'py, PyObserver>,
    s0: PyReadonlyArray1<'py, f64>,
    u: PyReadonlyArray2<'py, f64>,
    y: PyReadonlyArray2<'py, f64>,
    dt: f64,
    n_steps: usize,
    record_every: usize,
    progress_every: usize,
    progress: Option<Py<PyAny>>,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    guard(py, || {
        let obs =
            ObserverPart::new(observer.inner.clone(), observer.sched.clone()).map_err(|e| to_py(py, e))?;
        let plant = Plant::Data { y: signal(py, "y", &y)? };
        let lp = ClosedLoop::new(
            plant,
            Some(obs),
            vec![],
            signal(py, "u", &u)?,
            Signal::constant(&[0.0]),
            None,
            true,
        )
        .map_err(|e| to_py(py, e))?;
        run_loop(
            py,
            lp,
            vec1(&s0),
            dt,
            n_steps,
            record_every,
            Progress { every: progress_every, callback: progress },
        )
    })
}

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyVle>()?;
    m.add_class::<PyColumn>()?;
    m.add_class::<PyReducedColumn>()?;
    m.add_class::<PyScheduler>()?;
    m.add_class::<PyObserver>()?;
    m.add_class::<PyDescriptorPlant>()?;
    m.add_function(wrap_pyfunction!(simulate, m)?)?;
    m.add_function(wrap_pyfunction!(estimate, m)?)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
