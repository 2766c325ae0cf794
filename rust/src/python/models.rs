//! The model classes of `puio._core`: VLE, the full and the reduced column, the linear descriptor
//! plant, and the scheduler data. Each holds the pure kernel object; the run driver clones it into
//! a [`crate::Model`].

use numpy::{PyArray1, PyArray2, PyReadonlyArray1, PyReadonlyArray2, PyReadonlyArray3};
use pyo3::prelude::*;

use super::convert::{array2, vec1, vec2, vec3};
use super::errors::{finite_result, guard};
use crate::column::{Column, Tridiagonal, VleProfile};
use crate::descriptor::{DescriptorModel, DescriptorPlant, PlantShape};
use crate::error::Error;
use crate::reduced::{ReducedColumn, ReducedWork};
use crate::scheduler::{Scheduler, Source};
use crate::vle::{Antoine, VanLaar, Vle};

/// A VLE model (constant volatility or modified Raoult with Van Laar and Antoine).
#[pyclass(name = "Vle", module = "puio._core", frozen)]
pub struct PyVle {
    inner: Vle,
}

#[pymethods]
impl PyVle {
    #[staticmethod]
    fn constant_volatility(alpha: f64) -> PyResult<Self> {
        guard(|| {
            let inner = Vle::ConstantVolatility { alpha };
            inner.check()?;
            Ok(PyVle { inner })
        })
    }

    #[staticmethod]
    fn modified_raoult(
        light: (f64, f64, f64),
        heavy: (f64, f64, f64),
        a12: f64,
        a21: f64,
        pressure: f64,
    ) -> PyResult<Self> {
        guard(|| {
            let inner = Vle::ModifiedRaoult {
                light: Antoine { a: light.0, b: light.1, c: light.2 },
                heavy: Antoine { a: heavy.0, b: heavy.1, c: heavy.2 },
                activity: VanLaar { a12, a21 },
                pressure,
            };
            inner.check()?;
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
        guard(|| {
            let x = vec1(&x);
            let n = x.len();
            let (mut y, mut k, mut t) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
            for i in 0..n {
                let p = self.inner.eval(x[i], f64::NAN)?;
                y[i] = p.y;
                k[i] = p.dydx;
                t[i] = p.temperature;
            }
            Ok((PyArray1::from_vec(py, y), PyArray1::from_vec(py, k), PyArray1::from_vec(py, t)))
        })
    }

    /// `dT/dx` of the bubble point at each entry of `x` (analytic; NaN for constant volatility).
    fn temperature_slope<'py>(
        &self,
        py: Python<'py>,
        x: PyReadonlyArray1<'py, f64>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        guard(|| {
            let x = vec1(&x);
            let s = x
                .iter()
                .map(|&v| self.inner.eval(v, f64::NAN).map(|p| p.dtdx))
                .collect::<Result<Vec<_>, _>>()?;
            Ok(PyArray1::from_vec(py, s))
        })
    }
}

/// The compiled N-tray column (see `column.rs`).
#[pyclass(name = "Column", module = "puio._core", frozen)]
pub struct PyColumn {
    pub(super) inner: Column,
}

/// A checked `(x, u, d)` with the VLE profile at `x`.
type Args = (Vec<f64>, Vec<f64>, Vec<f64>, VleProfile);

impl PyColumn {
    /// `(x, u, d)` copied out and checked, with the column's VLE profile at `x`.
    fn args(
        &self,
        x: &PyReadonlyArray1<'_, f64>,
        u: &PyReadonlyArray1<'_, f64>,
        d: &PyReadonlyArray1<'_, f64>,
    ) -> PyResult<Args> {
        let (x, u, d) = (vec1(x), vec1(u), vec1(d));
        self.inner.check_args(&x, &u, &d)?;
        let mut prof = VleProfile::new(self.inner.trays());
        self.inner.vle_profile(&x, &mut prof)?;
        Ok((x, u, d, prof))
    }
}

#[pymethods]
impl PyColumn {
    /// `trays`, 0-based `feed`, `holdup` (1 or `trays` values), `vle`.
    #[new]
    fn new(trays: usize, feed: usize, holdup: PyReadonlyArray1<'_, f64>, vle: &PyVle) -> PyResult<Self> {
        guard(|| Ok(PyColumn { inner: Column::new(trays, feed, &vec1(&holdup), vle.inner.clone())? }))
    }

    /// `x' = f(x, u, d)`.
    fn rhs<'py>(
        &self,
        py: Python<'py>,
        x: PyReadonlyArray1<'py, f64>,
        u: PyReadonlyArray1<'py, f64>,
        d: PyReadonlyArray1<'py, f64>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        guard(|| {
            let (x, u, d, mut prof) = self.args(&x, &u, &d)?;
            let mut out = vec![0.0; self.inner.trays()];
            self.inner.rhs(&x, &u, &d, &mut prof, &mut out)?;
            finite_result("x, u, d (rhs)", &out)?;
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
        guard(|| {
            let (x, u, d, prof) = self.args(&x, &u, &d)?;
            let mut g = vec![0.0; self.inner.trays()];
            self.inner.balances(&x, &prof.y, &u, &d, &mut g);
            finite_result("x, u, d (balances)", &g)?;
            Ok((
                PyArray1::from_vec(py, g),
                PyArray1::from_vec(py, prof.y),
                PyArray1::from_vec(py, prof.dydx),
                PyArray1::from_vec(py, prof.temperature),
            ))
        })
    }

    /// Jacobians of the balances: `dg/dx` as its three bands `(3, n)` (rows `lower`, `diag`,
    /// `upper`: `lower[p] = dg_p/dx_{p-1}`, `upper[p] = dg_p/dx_{p+1}`, unused ends 0), `dg/du`
    /// `(n, 2)` and `dg/dd` `(n, 2)`. The dense `n x n` matrix is Python's to build, after it has
    /// checked that it fits in memory.
    #[allow(clippy::type_complexity)]
    fn balance_jacobians<'py>(
        &self,
        py: Python<'py>,
        x: PyReadonlyArray1<'py, f64>,
        u: PyReadonlyArray1<'py, f64>,
        d: PyReadonlyArray1<'py, f64>,
    ) -> PyResult<(Bound<'py, PyArray2<f64>>, Bound<'py, PyArray2<f64>>, Bound<'py, PyArray2<f64>>)> {
        guard(|| {
            let (x, u, d, prof) = self.args(&x, &u, &d)?;
            let n = self.inner.trays();
            let mut jac = Tridiagonal { lower: vec![0.0; n], diag: vec![0.0; n], upper: vec![0.0; n] };
            self.inner.balance_jacobian(&prof, &u, &d, &mut jac);
            let (mut du, mut dd) = (vec![0.0; 2 * n], vec![0.0; 2 * n]);
            self.inner.balance_input_jacobian(&x, &prof.y, &d, &mut du, &mut dd);
            let Tridiagonal { mut lower, diag, upper } = jac;
            lower.extend_from_slice(&diag);
            lower.extend_from_slice(&upper);
            for part in [&lower, &du, &dd] {
                finite_result("x, u, d (Jacobian)", part)?;
            }
            Ok((array2(py, lower, 3, n)?, array2(py, du, n, 2)?, array2(py, dd, n, 2)?))
        })
    }

    /// Test hook: panics inside the compiled core so tests can check the panic guard.
    #[staticmethod]
    fn _panic_for_test() -> PyResult<()> {
        guard(|| panic!("deliberate panic for the test suite"))
    }
}

/// The reduced (descriptor) column: dynamic trays integrated, algebraic trays solved per stage.
#[pyclass(name = "ReducedColumn", module = "puio._core", frozen)]
pub struct PyReducedColumn {
    pub(super) inner: ReducedColumn,
}

#[pymethods]
impl PyReducedColumn {
    #[new]
    fn new(column: PyRef<'_, PyColumn>, e: PyReadonlyArray1<'_, f64>) -> PyResult<Self> {
        guard(|| Ok(PyReducedColumn { inner: ReducedColumn::new(column.inner.clone(), &vec1(&e))? }))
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
        guard(|| {
            let (x, u, d) = (vec1(&x), vec1(&u), vec1(&d));
            self.inner.column().check_args(&x, &u, &d)?;
            let mut w = ReducedWork::new(x.len());
            w.x.copy_from_slice(&x);
            self.inner.solve_algebraic(&u, &d, &mut w)?;
            Ok(PyArray1::from_vec(py, w.x))
        })
    }
}

/// Scheduling weights as data (multilinear interpolation over a grid); see `scheduler.rs`.
#[pyclass(name = "Scheduler", module = "puio._core", frozen)]
pub struct PyScheduler {
    pub(super) inner: Scheduler,
}

#[pymethods]
impl PyScheduler {
    /// `axes`: grid values per variable; `vertex_of_grid`: vertex at each flat grid index;
    /// `signals`: `("u" | "y" | "d", index)` per variable (`"d"`: a nonlinear observer's estimate of
    /// its unknown inputs); `offset`: added to the signals.
    #[new]
    fn new(
        axes: Vec<Vec<f64>>,
        vertex_of_grid: Vec<usize>,
        signals: Vec<(String, usize)>,
        offset: Vec<f64>,
    ) -> PyResult<Self> {
        guard(|| {
            let sig = signals
                .into_iter()
                .map(|(kind, i)| match kind.as_str() {
                    "u" => Ok((Source::U, i)),
                    "y" => Ok((Source::Y, i)),
                    "d" => Ok((Source::D, i)),
                    other => Err(Error::invalid("signals", format!("'u', 'y' or 'd', got {other:?}"))),
                })
                .collect::<Result<Vec<_>, _>>()?;
            Ok(PyScheduler { inner: Scheduler::new(axes, vertex_of_grid, sig, offset)? })
        })
    }

    /// The single-model scheduler (weight 1).
    #[staticmethod]
    fn single() -> Self {
        PyScheduler { inner: Scheduler::single() }
    }

    /// Weights at the signals `u`, `y`, `d` (1-D arrays; `d` the unknown-input estimate).
    fn weights<'py>(
        &self,
        py: Python<'py>,
        u: PyReadonlyArray1<'py, f64>,
        y: PyReadonlyArray1<'py, f64>,
        d: PyReadonlyArray1<'py, f64>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        guard(|| {
            let (u, y, d) = (vec1(&u), vec1(&y), vec1(&d));
            self.inner.check_signals(u.len(), y.len(), d.len())?;
            crate::error::check_finite("u", &u)?;
            crate::error::check_finite("y", &y)?;
            crate::error::check_finite("d", &d)?;
            let mut w = vec![0.0; self.inner.n_vertices()];
            self.inner.weights(&u, &y, &d, &mut w);
            Ok(PyArray1::from_vec(py, w))
        })
    }
}

/// A linear (polytopic) descriptor plant in SVD coordinates with its scheduler (on `u` only);
/// see `descriptor.rs`.
#[pyclass(name = "DescriptorPlant", module = "puio._core", frozen)]
pub struct PyDescriptorPlant {
    pub(super) inner: DescriptorModel,
}

#[pymethods]
impl PyDescriptorPlant {
    /// The vertex stacks in SVD coordinates `at = U_s^T A_i V (J,n,n)`, `bt = U_s^T B_i (J,n,nu)`,
    /// `rt = U_s^T R_i (J,n,l)`, `offset_t = U_s^T offset_i (J,n)` (the affine terms), the nonzero
    /// singular values `sr` of `E`, `v = V (n,n)` and the scheduler.
    #[new]
    #[allow(clippy::too_many_arguments)]
    fn new(
        at: PyReadonlyArray3<'_, f64>,
        bt: PyReadonlyArray3<'_, f64>,
        rt: PyReadonlyArray3<'_, f64>,
        offset_t: PyReadonlyArray2<'_, f64>,
        sr: PyReadonlyArray1<'_, f64>,
        v: PyReadonlyArray2<'_, f64>,
        scheduler: &PyScheduler,
    ) -> PyResult<Self> {
        guard(|| {
            let (a, sa) = vec3(&at);
            let (b, sb) = vec3(&bt);
            let (r, sr3) = vec3(&rt);
            let sv = vec1(&sr);
            let shape = PlantShape { n: sa[1], r: sv.len(), nu: sb[2], l: sr3[2], j: sa[0] };
            let plant = DescriptorPlant::new(shape, &a, &b, &r, &vec2(&offset_t).0, &sv, &vec2(&v).0)?;
            Ok(PyDescriptorPlant { inner: DescriptorModel::new(plant, scheduler.inner.clone())? })
        })
    }
}
