//! Flight control of the flexible Generic Transport Model (Tuzcu & Nguyen, AIAA 2010-2622).
//!
//! - [`lqr`]: zero-order-hold discretization, the discrete algebraic Riccati equation by
//!   structured doubling, and the LQR gain.
//! - [`baseline`]: the baseline law, a discrete LQR with integral action on airspeed and
//!   altitude, designed at start-up on the reduced model (two elastic modes) about trim;
//!   it tracks pitch-attitude and bank-angle setpoints. Its discrete closed loop is the
//!   reference model of the adaptive augmentation to come.

#![warn(missing_docs)]

pub mod baseline;
pub mod lqr;
pub mod process;

pub use baseline::{
    canonical_mode_signs, Baseline, BaselineDesign, BaselineWeights, ClosedLoop, ClosedLoopMode,
    CommandError, DesignError, Measurement, ModalProjection, Setpoint,
};
