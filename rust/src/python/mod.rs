//! PyO3 bindings, split by job (after pydantic-core's layout):
//! - `errors.rs`: the `puio.errors` classes, `From<Error> for PyErr` and the panic guard;
//! - `convert.rs`: numpy arrays in and out;
//! - `models.rs`: the model classes (`Vle`, `Column`, `ReducedColumn`, `DescriptorPlant`) and
//!   the `Scheduler` data;
//! - `observer.rs`: the compiled observers (polytopic and nonlinear PI);
//! - `run.rs`: the run driver (`simulate`) with the GIL released;
//! - `sampled.rs`: the sampled-data observer on recorded or live samples (`SampledObserver`).

mod convert;
mod errors;
mod models;
mod observer;
mod run;
mod sampled;

use pyo3::prelude::*;

/// The totals of the algebraic tray solves of reduced models in this process (a debug counter for
/// benchmarks): `(solves, evaluations, reused)`, reused being the solves answered by the last one
/// (same inputs); `reset` starts them again from zero.
#[pyfunction]
#[pyo3(signature = (reset=false))]
fn solve_totals(reset: bool) -> (u64, u64, u64) {
    let [a, b, c] = crate::reduced::solve_totals(reset);
    (a, b, c)
}

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<models::PyVle>()?;
    m.add_class::<models::PyColumn>()?;
    m.add_class::<models::PyReducedColumn>()?;
    m.add_class::<models::PyScheduler>()?;
    m.add_class::<models::PyDescriptorPlant>()?;
    m.add_class::<observer::PyObserver>()?;
    m.add_class::<observer::PyNonlinearObserver>()?;
    m.add_class::<sampled::PySampled>()?;
    m.add_function(wrap_pyfunction!(run::simulate, m)?)?;
    m.add_function(wrap_pyfunction!(solve_totals, m)?)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
