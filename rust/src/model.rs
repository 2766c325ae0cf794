//! The one interface between a model and the loops that run it: [`Model`].
//!
//! A model is `E x' = g(x, u, d)` reduced to what an explicit integrator needs: an *integrated*
//! state `xs` (all trays of the full column, the dynamic trays of a reduced one, the differential
//! coordinates of a linear descriptor plant), its derivative with every algebraic part solved
//! inside, and the *full* state `x` that the outputs are taken from.
//!
//! The sizes and states have one vocabulary in the crate: `n_states` is always the length of the
//! full state `x`, `n_integrated` that of the integrated state `xs`; `integrated_state` takes `xs`
//! from `x`; `full_state_into` copies the full state into a caller's buffer, `full_state` borrows
//! it. The plant of the closed loop is a `Model`. The nonlinear observer's predictor,
//! [`crate::Balances`], is built on the same column models ([`crate::ColumnModel`],
//! [`crate::ReducedModel`]) and speaks this vocabulary, but evaluates the balances `g` (the
//! derivative before division by `E`), so it is not itself a `Model`.
//!
//! The closed loop is generic over its model ([`crate::ClosedLoop`]), so the calls below are
//! resolved at compile time: no dynamic dispatch on the per-stage path.

use crate::error::Result;

/// How far past its bound a state may grow in a run of a model without physical bounds (a linear
/// plant): `GROWTH` times the run's scale (the largest of 1, `|x0|`, `|u|`, `|d|` and the model's
/// own constants), then the run stops with [`crate::Error::OutOfRange`].
pub const GROWTH: f64 = 1e6;

/// How far outside [0, 1] a mole fraction may step before the run stops. Not round-off: a stable
/// run started on the boundary can overshoot it by RK4's truncation error (-3e-5 on the 5-tray
/// ethanol-water column started at x = 0 with dt at 90 % of the RK4 limit, the VLE clipping the
/// stages), so the tolerance leaves 30 times that; an unstable step grows past it within a few
/// steps, long before the values are meaningless.
pub const RANGE_TOL: f64 = 1e-3;

/// The real-axis stability limit of classical RK4: stable for `dt |lambda| <= 2.785` on a real
/// eigenvalue `lambda < 0` (`puio.rk4_max_step([-1.0])`).
pub const RK4_REAL_LIMIT: f64 = 2.785;

/// What a per-step check found: which state or input, with its value (`what`), and the likely
/// cause with what to do (`cause`). Built only when a check fails.
#[derive(Debug, Clone, PartialEq)]
pub struct Violation {
    pub what: String,
    pub cause: String,
}

/// A model that RK4 can integrate, with its algebraic part (if any) solved at every call.
pub trait Model {
    /// Length of the integrated state `xs`.
    fn n_integrated(&self) -> usize;
    /// Length of the full state `x` (what is measured and recorded).
    fn n_states(&self) -> usize;
    /// Widths `(u, d)` of the known and unknown inputs, `None` when any width is accepted.
    fn input_widths(&self) -> Option<(usize, usize)>;
    /// Number of scheduling weights the model reports (a polytopic plant's vertices; 0 otherwise).
    fn n_weights(&self) -> usize {
        0
    }
    /// Checks a full state before a run (shape, finite values, physical range).
    fn check_state(&self, x: &[f64]) -> Result<()>;
    /// The integrated state of the full state `x` into `xs`; `x` also seeds the solve of the
    /// algebraic part (warm start).
    fn integrated_state(&mut self, x: &[f64], xs: &mut [f64]);
    /// The derivative of the integrated state `xs` into `dxs`, for the known input `u` and the
    /// unknown input `d`.
    fn derivative(&mut self, xs: &[f64], u: &[f64], d: &[f64], dxs: &mut [f64]) -> Result<()>;
    /// The full state at the `xs` of the last [`Model::derivative`] call, copied into `x`
    /// (algebraic part solved there). Asked for only when an output or a record needs it: a plain
    /// integration skips the copy (criterion `column/*/rk4_step` through the loop).
    fn full_state_into(&self, xs: &[f64], x: &mut [f64]);
    /// The scheduling weights of the last [`Model::derivative`] call (`n_weights` values).
    fn weights(&self) -> &[f64] {
        &[]
    }
    /// Checks the inputs of a step before it is taken (a column's flows must stay feasible).
    /// Called once per step: O(1), no allocation unless it fails.
    fn check_inputs(&self, _u: &[f64], _d: &[f64]) -> Option<Violation> {
        None
    }
    /// Checks the integrated state `xs` after a step of length `dt` taken with inputs `u`, `d`:
    /// a physical range (a column's mole fractions) or growth past [`GROWTH`] times `scale`
    /// (a linear plant). O(n) per step, no allocation unless it fails.
    fn check_integrated(
        &mut self,
        _xs: &[f64],
        _u: &[f64],
        _d: &[f64],
        _dt: f64,
        _scale: f64,
    ) -> Option<Violation> {
        None
    }
}
