//! Checks of the array arguments of a constructor: each argument's length against the shape it must
//! have (a stack of per-vertex matrices, one matrix, or a vector) and its finiteness, the failing
//! argument named in the error.

use crate::error::{check_finite, Error, Result};

/// One row-major argument and the shape it must have. Built by [`Arg::per_vertex`],
/// [`Arg::per_vertex_vector`], [`Arg::matrix`] or [`Arg::vector`]; its values must be finite
/// unless [`Arg::any_values`] says otherwise.
#[derive(Debug, Clone, Copy)]
pub struct Arg<'a> {
    name: &'a str,
    values: &'a [f64],
    /// `(vertices, rows, cols)`; `vertices = None` for a single matrix or vector.
    vertices: Option<usize>,
    rows: usize,
    cols: Option<usize>,
    finite: bool,
}

impl<'a> Arg<'a> {
    /// `vertices` matrices of `rows x cols`, the vertex the leading axis.
    pub fn per_vertex(name: &'a str, values: &'a [f64], vertices: usize, rows: usize, cols: usize) -> Self {
        Arg { name, values, vertices: Some(vertices), rows, cols: Some(cols), finite: true }
    }
    /// `vertices` vectors of `len` values, the vertex the leading axis.
    pub fn per_vertex_vector(name: &'a str, values: &'a [f64], vertices: usize, len: usize) -> Self {
        Arg { name, values, vertices: Some(vertices), rows: len, cols: None, finite: true }
    }
    /// One `rows x cols` matrix.
    pub fn matrix(name: &'a str, values: &'a [f64], rows: usize, cols: usize) -> Self {
        Arg { name, values, vertices: None, rows, cols: Some(cols), finite: true }
    }
    /// One vector of `len` values.
    pub fn vector(name: &'a str, values: &'a [f64], len: usize) -> Self {
        Arg { name, values, vertices: None, rows: len, cols: None, finite: true }
    }
    /// Values that need not be finite (bounds, which may be infinite; the caller checks them).
    pub fn any_values(self) -> Self {
        Arg { finite: false, ..self }
    }

    fn len(&self) -> usize {
        self.vertices.unwrap_or(1) * self.rows * self.cols.unwrap_or(1)
    }

    /// What the argument must hold, for the error: `"24 values (4 vertices of 3 x 2)"`.
    fn expected(&self) -> String {
        let each = match self.cols {
            Some(c) => format!("{} x {c}", self.rows),
            None => format!("{}", self.rows),
        };
        match (self.vertices, self.cols) {
            (Some(j), _) => format!("{} values ({j} vertices of {each})", self.len()),
            (None, Some(_)) => format!("{} values ({each})", self.len()),
            (None, None) => format!("{} values", self.len()),
        }
    }
}

/// Checks the length of every argument, then the finiteness of those that must be finite; the
/// first that fails is the error, named.
pub fn check_args(args: &[Arg<'_>]) -> Result<()> {
    for a in args {
        if a.values.len() != a.len() {
            return Err(Error::invalid(a.name, format!("{}, got {}", a.expected(), a.values.len())));
        }
    }
    for a in args.iter().filter(|a| a.finite) {
        check_finite(a.name, a.values)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_first_wrong_length_then_the_first_non_finite_value_is_named() {
        let (k, m) = ([0.0; 6], [1.0, f64::NAN]);
        assert!(check_args(&[Arg::per_vertex("K", &k, 2, 3, 1), Arg::matrix("M", &[1.0, 2.0], 1, 2)]).is_ok());
        let err = check_args(&[Arg::matrix("M", &m, 1, 2), Arg::per_vertex("K", &k, 2, 2, 2)]).unwrap_err();
        assert_eq!(err.to_string(), "invalid `K`: expected 8 values (2 vertices of 2 x 2), got 6");
        let err = check_args(&[Arg::vector("lo", &[0.0], 1), Arg::matrix("M", &m, 2, 1)]).unwrap_err();
        assert!(err.to_string().starts_with("invalid `M`: expected finite values (entry 1 is NaN)"), "{err}");
        let err = check_args(&[Arg::per_vertex_vector("offset", &k, 2, 2)]).unwrap_err();
        assert_eq!(err.to_string(), "invalid `offset`: expected 4 values (2 vertices of 2), got 6");
        assert!(check_args(&[Arg::vector("hi", &[f64::INFINITY], 1).any_values()]).is_ok());
    }
}
