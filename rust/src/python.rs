//! PyO3 bindings: thin wrappers that copy arrays in, release the GIL around the kernels, and map
//! [`Error`] once to the `puio.errors` classes. Every entry point runs inside [`guard`], so a Rust
//! panic surfaces as `puio.errors.InternalError`, never as a `PanicException`.

use std::panic::{catch_unwind, AssertUnwindSafe};

use numpy::{PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2};
use pyo3::prelude::*;

use crate::column::{Column, Tridiagonal, VleProfile};
use crate::error::Error;
use crate::reduced::{ReducedColumn, ReducedWork};
use crate::rk4::{integrate, n_records, Ode, Signal};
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

fn vec1(a: &PyReadonlyArray1<'_, f64>) -> Vec<f64> {
    a.as_array().iter().copied().collect()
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

/// Runs [`integrate`] on `ode` with the GIL released (and a panic guard inside the detached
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
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    if record_every == 0 {
        return Err(to_py(py, Error::invalid("record_every", "an integer >= 1")));
    }
    let m = ode.record_dim();
    let n_rec = n_records(n_steps, record_every);
    let result = py.detach(move || {
        let mut out = vec![0.0; n_rec * m];
        catch_unwind(AssertUnwindSafe(|| {
            integrate(&mut ode, &mut x, t0, dt, n_steps, record_every, &mut out)
        }))
        .map(|r| r.map(|_| out))
    });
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
            run_detached(py, ode, x, t0, dt, n_steps, record_every)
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
            run_detached(py, ReducedOde { red, work, u, d }, xd, t0, dt, n_steps, record_every)
        })
    }
}

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyVle>()?;
    m.add_class::<PyColumn>()?;
    m.add_class::<PyReducedColumn>()?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
