//! The `puio.errors` classes, declared once; every [`Error`] becomes one of them through `?`,
//! and every entry point runs inside [`guard`], so a Rust panic surfaces as
//! `puio.errors.InternalError`, never as a `PanicException`.

use std::panic::{catch_unwind, AssertUnwindSafe};

use pyo3::prelude::*;

use crate::error::Error;

pyo3::import_exception!(puio.errors, ArgumentError);
pyo3::import_exception!(puio.errors, ConvergenceError);
pyo3::import_exception!(puio.errors, SimulationError);
pyo3::import_exception!(puio.errors, InternalError);

impl From<Error> for PyErr {
    fn from(e: Error) -> PyErr {
        let msg = e.to_string();
        match e {
            Error::Invalid { .. } => ArgumentError::new_err(msg),
            Error::NoConvergence { .. } => ConvergenceError::new_err(msg),
            Error::NonFinite { .. } | Error::Interrupted { .. } | Error::OutOfRange { .. } => {
                SimulationError::new_err(msg)
            }
        }
    }
}

/// The message of a caught panic.
fn panic_message(payload: &(dyn std::any::Any + Send)) -> String {
    payload
        .downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| payload.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "unknown panic".into())
}

/// The error of a caught panic.
pub fn internal(payload: &(dyn std::any::Any + Send)) -> PyErr {
    InternalError::new_err(format!(
        "internal error in puio's compiled core (please report): {}",
        panic_message(payload)
    ))
}

/// Runs `f`, turning a panic into `puio.errors.InternalError`.
pub fn guard<T>(f: impl FnOnce() -> PyResult<T>) -> PyResult<T> {
    catch_unwind(AssertUnwindSafe(f)).unwrap_or_else(|payload| Err(internal(&*payload)))
}

/// A computed result must be finite: arguments that are finite but so large that the arithmetic
/// overflows end here as an `ArgumentError`, never as a silent inf or NaN.
pub fn finite_result(what: &str, v: &[f64]) -> PyResult<()> {
    match v.iter().position(|x| !x.is_finite()) {
        None => Ok(()),
        Some(i) => Err(Error::invalid(
            what,
            format!("arguments whose result is finite (entry {i} overflowed to {}); scale them down", v[i]),
        )
        .into()),
    }
}
