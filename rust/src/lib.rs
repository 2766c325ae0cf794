//! Compiled core of puio. Pure kernels (no Python) in the modules below; the PyO3 bindings live
//! in `python/`, behind the `python` feature that maturin turns on.
//!
//! Where things are: the column RHS is [`Column::rhs`] (`column.rs`), the observer update
//! [`PiObserver::derivative_at_weights`] (`observer.rs`), the plant + observer loop [`ClosedLoop`]
//! (`closed_loop.rs`), RK4 [`Rk4`] (`rk4.rs`) on inputs held per step ([`Signal`], `signal.rs`);
//! every model the loop runs implements [`Model`] (`model.rs`), every observer [`Observer`]: the
//! polytopic [`PiObserver`] (the paper's) and the [`NonlinearObserver`] (`nonlinear.rs`), whose
//! predictor is the column model itself ([`Balances`]). The array arguments of the constructors are
//! checked by one helper (`check.rs`).

pub mod check;
pub mod closed_loop;
pub mod column;
pub mod descriptor;
pub mod error;
pub mod model;
pub mod nonlinear;
pub mod observer;
pub mod output;
pub mod profile_schedule;
pub mod reduced;
pub mod rk4;
pub mod sampled;
pub mod scheduler;
pub mod signal;
pub mod small;
#[doc(hidden)]
pub mod testing;
pub mod thomas;
pub mod vle;

#[cfg(feature = "python")]
mod python;

pub use closed_loop::{ClosedLoop, ObserverStart};
pub use column::{Column, ColumnModel, Tridiagonal, VleProfile};
pub use descriptor::{DescriptorModel, DescriptorPlant, PlantShape};
pub use error::{Error, Result};
pub use model::Model;
pub use nonlinear::{Balances, NonlinearObserver};
pub use observer::{Observer, ObserverShape, PiObserver, PolytopicObserver};
pub use output::Output;
pub use reduced::{ReducedColumn, ReducedModel, ReducedWork};
pub use rk4::{integrate, Ode, Rk4};
pub use scheduler::{Scheduler, Source};
pub use signal::Signal;
pub use vle::{Antoine, VanLaar, Vle, VlePoint};
