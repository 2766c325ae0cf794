//! The compiled observers of `puio._core`: the polytopic PI observer (stacked vertex matrices and
//! a scheduler) and the nonlinear PI observer over a column's balances.

use numpy::{PyArray1, PyReadonlyArray1, PyReadonlyArray2, PyReadonlyArray3};
use pyo3::prelude::*;

use super::convert::{vec1, vec2, vec3};
use super::errors::guard;
use super::models::{PyColumn, PyReducedColumn, PyScheduler};
use crate::error::{check_len, Error};
use crate::nonlinear::{Balances, NonlinearObserver};
use crate::observer::{ObserverShape, PiObserver, PolytopicObserver};
use crate::output::Output;

/// The compiled PI observer (stacked vertex matrices) with its scheduler.
#[pyclass(name = "Observer", module = "puio._core", frozen)]
pub struct PyObserver {
    pub(super) inner: PolytopicObserver,
}

#[pymethods]
impl PyObserver {
    /// Stacks `N (J,n,n)`, `G (J,n,nu)`, `L (J,n,p)`, `H (J,n,l)`, `Phi (J,l,p)`,
    /// `u_offset (J,n)` (`U offset_i`, the affine term of each vertex through `U`), `C (p,n)`,
    /// `M (n,p)` and the scheduler.
    #[new]
    #[allow(clippy::too_many_arguments)]
    #[pyo3(signature = (n, g, l, h, phi, u_offset, c, m, scheduler))]
    fn new(
        n: PyReadonlyArray3<'_, f64>,
        g: PyReadonlyArray3<'_, f64>,
        l: PyReadonlyArray3<'_, f64>,
        h: PyReadonlyArray3<'_, f64>,
        phi: PyReadonlyArray3<'_, f64>,
        u_offset: PyReadonlyArray2<'_, f64>,
        c: PyReadonlyArray2<'_, f64>,
        m: PyReadonlyArray2<'_, f64>,
        scheduler: &PyScheduler,
    ) -> PyResult<Self> {
        guard(|| {
            let (nv, sn) = vec3(&n);
            let (gv, sg) = vec3(&g);
            let (lv, sl) = vec3(&l);
            let (hv, sh) = vec3(&h);
            let (pv, _) = vec3(&phi);
            let shape = ObserverShape { n: sn[1], nu: sg[2], p: sl[2], l: sh[2], j: sn[0] };
            let offset = vec2(&u_offset).0;
            let pi = PiObserver::new(shape, &nv, &gv, &lv, &hv, &offset, &pv, &vec2(&c).0, &vec2(&m).0)?;
            Ok(PyObserver { inner: PolytopicObserver::new(pi, scheduler.inner.clone())? })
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
        guard(|| {
            let pi = self.inner.pi();
            let sh = pi.sizes();
            let (w, s, u, y) = (vec1(&w), vec1(&s), vec1(&u), vec1(&y));
            check_len("w", &w, sh.j)?;
            check_len("s", &s, sh.n + sh.l)?;
            check_len("u", &u, sh.nu)?;
            check_len("y", &y, sh.p)?;
            let mut work = pi.work();
            let mut ds = vec![0.0; sh.n + sh.l];
            pi.derivative_at_weights(&w, &s, &u, &y, &mut work, &mut ds);
            Ok(PyArray1::from_vec(py, ds))
        })
    }
}

/// The nonlinear PI observer over the balances of a column (full or reduced: `U` carries `E`).
#[pyclass(name = "NonlinearObserver", module = "puio._core", frozen)]
pub struct PyNonlinearObserver {
    pub(super) inner: NonlinearObserver,
}

#[pymethods]
impl PyNonlinearObserver {
    /// `U (n,n)`, `M (n,p)`, gain stacks `K (J,n,p)`, `Phi (J,l,p)` over the vertices of the
    /// scheduler, `C (p,N)` on the column's `N` trays, and the range `[d_lo, d_hi]` of the
    /// unknown-input estimate. With `reduced`, the observer's states are its dynamic trays
    /// (`n` of them) and its algebraic trays are eliminated; with `temperature`, the measurements
    /// are the bubble points of the trays that the rows of `C` select. `measured_inputs`: indices
    /// into `(F, zF)` of the measured disturbances, appended to the observer's inputs (`Phi`,
    /// `d_lo`, `d_hi` are then over the unknown ones only). `profile = (entry, states)`: the
    /// scheduler follows `dhat[entry]` through the estimated profile (`states`: one row of the
    /// observer's states per node of the scheduler's axis, in its order; see `ProfileSchedule`).
    #[new]
    #[allow(clippy::too_many_arguments)]
    #[pyo3(signature = (column, u, m, k, phi, c, scheduler, d_lo, d_hi, reduced=None, temperature=false,
                        measured_inputs=Vec::new(), profile=None))]
    fn new(
        column: &PyColumn,
        u: PyReadonlyArray2<'_, f64>,
        m: PyReadonlyArray2<'_, f64>,
        k: PyReadonlyArray3<'_, f64>,
        phi: PyReadonlyArray3<'_, f64>,
        c: PyReadonlyArray2<'_, f64>,
        scheduler: &PyScheduler,
        d_lo: PyReadonlyArray1<'_, f64>,
        d_hi: PyReadonlyArray1<'_, f64>,
        reduced: Option<PyRef<'_, PyReducedColumn>>,
        temperature: bool,
        measured_inputs: Vec<usize>,
        profile: Option<(usize, PyReadonlyArray2<'_, f64>)>,
    ) -> PyResult<Self> {
        guard(|| {
            let model = match &reduced {
                Some(r) => {
                    if r.inner.column() != &column.inner {
                        return Err(Error::invalid("reduced", "a reduction of `column`").into());
                    }
                    Balances::eliminating(r.inner.clone())
                }
                None => Balances::full(column.inner.clone()),
            };
            let (c, trays) = (vec2(&c).0, column.inner.trays());
            let out = if temperature {
                Output::temperature(&c, trays, column.inner.vle())?
            } else {
                Output::new(&c, trays)?
            };
            let mut inner = NonlinearObserver::with_measured_inputs(
                model,
                &vec2(&u).0,
                &vec2(&m).0,
                &vec3(&k).0,
                &vec3(&phi).0,
                out,
                scheduler.inner.clone(),
                &vec1(&d_lo),
                &vec1(&d_hi),
                &measured_inputs,
            )?;
            if let Some((entry, states)) = &profile {
                inner.follow_profile(*entry, &vec2(states).0)?;
            }
            Ok(PyNonlinearObserver { inner })
        })
    }
}
