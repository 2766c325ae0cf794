//! The one error type of the compiled core. The Python bindings map each variant once to a
//! `puio` exception class (see `python.rs`); nothing here panics on user data.

use std::fmt;

/// Everything that can go wrong in the compiled core.
#[derive(Debug, Clone, PartialEq)]
pub enum Error {
    /// An argument has the wrong value or shape. `arg` names it, `expected` says what was wanted.
    Invalid { arg: String, expected: String },
    /// A per-tray nonlinear solve (bubble point, algebraic trays) did not converge.
    NoConvergence { what: String, detail: String },
    /// The state became non-finite during integration.
    NonFinite { t: f64, step: usize, what: String },
    /// A progress callback asked to stop (e.g. the user pressed Ctrl-C) after `step` steps.
    Interrupted { step: usize },
    /// A state left its physical range, grew past its bound, or the inputs of a step are
    /// infeasible, during a run (caught before the run goes non-finite). `what` says which state
    /// or input and its value, `cause` the likely cause and what to do.
    OutOfRange { t: f64, step: usize, what: String, cause: String },
}

impl Error {
    pub fn invalid(arg: impl Into<String>, expected: impl Into<String>) -> Self {
        Error::Invalid { arg: arg.into(), expected: expected.into() }
    }
}

impl fmt::Display for Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Error::Invalid { arg, expected } => write!(f, "invalid `{arg}`: expected {expected}"),
            Error::NoConvergence { what, detail } => write!(f, "{what} did not converge: {detail}"),
            Error::NonFinite { t, step, what } => {
                write!(f, "non-finite {what} at t = {t} (step {step})")
            }
            Error::Interrupted { step } => write!(f, "interrupted after step {step}"),
            Error::OutOfRange { t, step, what, cause } => {
                write!(f, "{what} at t = {} (step {step}); {cause}", num(*t))
            }
        }
    }
}

impl std::error::Error for Error {}

pub type Result<T> = std::result::Result<T, Error>;

/// Checks that every entry of `v` is finite; names `arg` otherwise.
pub fn check_finite(arg: &str, v: &[f64]) -> Result<()> {
    match v.iter().position(|x| !x.is_finite()) {
        None => Ok(()),
        Some(i) => Err(Error::invalid(arg, format!("finite values (entry {i} is {})", v[i]))),
    }
}

/// Checks the length of `v`.
pub fn check_len(arg: &str, v: &[f64], n: usize) -> Result<()> {
    if v.len() == n {
        Ok(())
    } else {
        Err(Error::invalid(arg, format!("length {n}, got {}", v.len())))
    }
}

/// A number for a message: plain for moderate magnitudes (up to 6 decimals, trailing zeros
/// trimmed), in scientific notation for huge or tiny ones.
pub fn num(v: f64) -> String {
    let a = v.abs();
    if !v.is_finite() || (a != 0.0 && !(1e-4..1e6).contains(&a)) {
        return if v.is_finite() { format!("{v:.3e}") } else { format!("{v}") };
    }
    let s = format!("{v:.6}");
    s.trim_end_matches('0').trim_end_matches('.').to_string()
}
