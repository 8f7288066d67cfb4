//! The library side of the `gtm` command: each subcommand is a function that returns what it
//! prints, so tests can drive it without a process.

pub mod compare;
pub mod flight;
pub mod flutter;
pub mod fly;
pub mod fmu;
pub mod linearize;
pub mod modes;
pub mod npy;
pub mod plot;
pub mod report;
pub mod sim;
pub mod supervise;
pub mod swap;
pub mod trim;

use std::fmt;

use plant::data::DataError;
use plant::modal::ModalError;
use plant::model::ModelError;

/// Why a command failed.
#[derive(Debug, thiserror::Error)]
pub enum CliError {
    /// The data set was refused.
    #[error("{0}")]
    Data(#[from] DataError),
    /// The model could not be built.
    #[error("{0}")]
    Model(#[from] ModelError),
    /// A modal analysis failed.
    #[error("{0}")]
    Modal(#[from] ModalError),
    /// The trim failed.
    #[error("{0}")]
    Trim(#[from] plant::trim::TrimError),
    /// The equations of motion could not be evaluated.
    #[error("{0}")]
    Dynamics(#[from] plant::dynamics::DynamicsError),
    /// An eigenvalue computation failed.
    #[error("{0}")]
    Eigen(#[from] plant::linear::EigenError),
    /// A simulation failed.
    #[error("{0}")]
    Sim(#[from] plant::sim::SimError),
    /// A command-line value is out of range.
    #[error("{name}: {reason}")]
    Argument {
        /// The option.
        name: &'static str,
        /// Why.
        reason: String,
    },
    /// Writing an output failed.
    #[error("{path}: {reason}")]
    Output {
        /// The file.
        path: String,
        /// What went wrong.
        reason: String,
    },
}

impl CliError {
    /// An [`CliError::Output`] failure of `what` (a file, a process, a service) for `reason`.
    pub fn output(what: impl fmt::Display, reason: impl fmt::Display) -> Self {
        Self::Output { path: what.to_string(), reason: reason.to_string() }
    }
}
