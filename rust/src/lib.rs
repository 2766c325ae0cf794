//! Compiled core of puio. Pure kernels on slices (no Python) in the modules below; the PyO3
//! bindings live in `python.rs`, behind the `python` feature that maturin turns on.

pub mod column;
pub mod descriptor;
pub mod error;
pub mod linalg;
pub mod observer;
pub mod reduced;
pub mod rk4;
pub mod scheduler;
pub mod simulate;
pub mod vle;

#[cfg(feature = "python")]
mod python;

pub use column::{Column, Tridiagonal, VleProfile};
pub use descriptor::{DescriptorPlant, PlantShape};
pub use error::{Error, Result};
pub use observer::{ObserverShape, PiObserver};
pub use reduced::{ReducedColumn, ReducedWork};
pub use rk4::{integrate, Ode, Rk4, Signal};
pub use scheduler::{Scheduler, Source};
pub use simulate::{ClosedLoop, ObserverPart, Plant};
pub use vle::{Antoine, VanLaar, Vle, VlePoint};
