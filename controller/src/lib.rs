//! Flight control of the flexible Generic Transport Model (Tuzcu & Nguyen, AIAA 2010-2622).
//!
//! - [`lqr`]: zero-order-hold discretization, the discrete algebraic Riccati equation by
//!   structured doubling, and the LQR gain.
//! - [`baseline`]: the baseline law, a discrete LQR with integral action on airspeed and
//!   altitude, designed at start-up on the reduced model (two elastic modes) about trim;
//!   it tracks pitch-attitude and bank-angle setpoints.
//! - [`adaptive`]: the reference model (the baseline's discrete closed loop on the design
//!   model), model-reference adaptive control with Nguyen's optimal control modification,
//!   and [`FlightLaw`], the laws `baseline`, `mrac` and `ocm` as the process and batch
//!   studies run them.

#![warn(missing_docs)]

pub mod adaptive;
pub mod baseline;
pub mod lqr;
pub mod margins;
pub mod metrics;
pub mod process;

pub use adaptive::{Adaptation, AdaptiveDesign, FlightLaw, ReferenceModel};
pub use baseline::{
    canonical_mode_signs, Baseline, BaselineDesign, BaselineWeights, ClosedLoop, ClosedLoopMode,
    CommandError, DesignError, Measurement, ModalProjection, Setpoint,
};
