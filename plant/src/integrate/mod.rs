//! Time integration of the equations of motion (MODEL.md §7, §13).
//!
//! - [`Rk4`]: fixed-step classical Runge–Kutta over the one right-hand side (reference).
//! - [`DormandPrince`]: adaptive embedded Runge–Kutta 5(4) with error control (reference).
//! - [`MultiRate`]: the production scheme, rigid body at the coupling rate and the elastic
//!   modes on their own thread at a multiple of it.

mod dopri;
mod multirate;
mod rk4;

pub use dopri::{AdaptiveStats, DormandPrince, Tolerances};
pub use multirate::{Handoff, MultiRate, MultiRateError, MultiRateOptions, MAX_SUBSTEP_TURN_RAD};
pub use rk4::Rk4;
