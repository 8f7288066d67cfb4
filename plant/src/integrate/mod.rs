//! Time integration of the equations of motion (docs/model.md §7, §13, §15).
//!
//! - [`Rk4`]: fixed-step classical Runge–Kutta over the one right-hand side (reference).
//! - [`DormandPrince`]: adaptive embedded Runge–Kutta 5(4) with error control (reference).
//! - [`MultiRate`]: the production scheme, rigid body at the coupling rate and the elastic
//!   modes on their own thread, propagated exactly with their aerodynamic stiffness and
//!   damping ([`exponential`] computes the matrix functions).

mod dopri;
mod elastic;
pub mod exponential;
mod multirate;
mod rk4;

pub use dopri::{AdaptiveStats, DormandPrince, Tolerances};
pub use elastic::{REFRESH_LAG_S, REFRESH_TOLERANCE};
pub use multirate::{
    AeroelasticCondition, Handoff, MultiRate, MultiRateError, MultiRateOptions, StepTimes,
    DEFAULT_ELASTIC_SUBSTEPS,
};
pub use rk4::Rk4;
