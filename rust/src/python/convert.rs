//! numpy arrays in (copied to owned data, so the GIL can be released) and out.

use numpy::{PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2, PyReadonlyArray3};
use pyo3::prelude::*;

use crate::signal::Signal;

pub fn vec1(a: &PyReadonlyArray1<'_, f64>) -> Vec<f64> {
    a.as_array().iter().copied().collect()
}

/// Row-major values and `(rows, cols)`.
pub fn vec2(a: &PyReadonlyArray2<'_, f64>) -> (Vec<f64>, usize, usize) {
    let v = a.as_array();
    let (r, c) = v.dim();
    (v.iter().copied().collect(), r, c)
}

/// Row-major values and the shape `[j, rows, cols]`.
pub fn vec3(a: &PyReadonlyArray3<'_, f64>) -> (Vec<f64>, [usize; 3]) {
    let v = a.as_array();
    let (j, r, c) = v.dim();
    (v.iter().copied().collect(), [j, r, c])
}

pub fn array2<'py>(
    py: Python<'py>,
    v: Vec<f64>,
    rows: usize,
    cols: usize,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    PyArray1::from_vec(py, v).reshape([rows, cols])
}

/// A `(rows, width)` array as a signal held per step (one row: constant); `name` names it in errors.
pub fn signal(name: &str, a: &PyReadonlyArray2<'_, f64>) -> PyResult<Signal> {
    let (v, _, c) = vec2(a);
    Ok(Signal::new(name, v, c)?)
}
