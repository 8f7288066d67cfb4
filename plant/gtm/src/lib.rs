//! The library side of the `gtm` command: each subcommand is a function that returns what it
//! prints, so tests can drive it without a process.

pub mod compare;
pub mod flight;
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
#[derive(Debug)]
pub enum CliError {
    /// The data set was refused.
    Data(DataError),
    /// The model could not be built.
    Model(ModelError),
    /// A modal analysis failed.
    Modal(ModalError),
    /// The trim failed.
    Trim(plant::trim::TrimError),
    /// The equations of motion could not be evaluated.
    Dynamics(plant::dynamics::DynamicsError),
    /// An eigenvalue computation failed.
    Eigen(plant::linear::EigenError),
    /// A simulation failed.
    Sim(plant::sim::SimError),
    /// A command-line value is out of range.
    Argument {
        /// The option.
        name: &'static str,
        /// Why.
        reason: String,
    },
    /// Writing an output failed.
    Output {
        /// The file.
        path: String,
        /// What went wrong.
        reason: String,
    },
}

impl CliError {
    /// An [`CliError::Output`] failure of `what` (a file, a process, a service) for `reason`.
    pub fn output(what: &str, reason: impl fmt::Display) -> Self {
        Self::Output { path: what.to_string(), reason: reason.to_string() }
    }
}

impl fmt::Display for CliError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Data(e) => write!(f, "{e}"),
            Self::Model(e) => write!(f, "{e}"),
            Self::Modal(e) => write!(f, "{e}"),
            Self::Trim(e) => write!(f, "{e}"),
            Self::Dynamics(e) => write!(f, "{e}"),
            Self::Eigen(e) => write!(f, "{e}"),
            Self::Sim(e) => write!(f, "{e}"),
            Self::Argument { name, reason } => write!(f, "{name}: {reason}"),
            Self::Output { path, reason } => write!(f, "{path}: {reason}"),
        }
    }
}

impl std::error::Error for CliError {}

impl From<DataError> for CliError {
    fn from(e: DataError) -> Self {
        Self::Data(e)
    }
}

impl From<ModelError> for CliError {
    fn from(e: ModelError) -> Self {
        Self::Model(e)
    }
}

impl From<ModalError> for CliError {
    fn from(e: ModalError) -> Self {
        Self::Modal(e)
    }
}

impl From<plant::trim::TrimError> for CliError {
    fn from(e: plant::trim::TrimError) -> Self {
        Self::Trim(e)
    }
}

impl From<plant::dynamics::DynamicsError> for CliError {
    fn from(e: plant::dynamics::DynamicsError) -> Self {
        Self::Dynamics(e)
    }
}

impl From<plant::linear::EigenError> for CliError {
    fn from(e: plant::linear::EigenError) -> Self {
        Self::Eigen(e)
    }
}
