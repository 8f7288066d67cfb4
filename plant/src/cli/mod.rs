//! The library side of the `gtm` command: each subcommand is a function that returns what it
//! prints, so tests can drive it without a process.

pub mod compare;
pub mod flight;
pub mod fly;
pub mod fmu;
pub mod linearize;
pub mod modes;
pub mod npy;
pub mod plant_process;
pub mod report;
pub mod sim;
pub mod supervise;
pub mod swap;
pub mod trim;
pub mod zip;

use std::fmt;
use std::process::ExitCode;

use crate::data::DataError;
use crate::modal::ModalError;
use crate::model::ModelError;

/// A progress line on stderr: rewritten in place on a terminal, a line of its own otherwise
/// (a log file, a CI job), so that a log holds no carriage returns.
pub fn progress(line: &str) {
    use std::io::{IsTerminal, Write};
    let mut err = std::io::stderr().lock();
    let _ = if err.is_terminal() { write!(err, "\r{line}") } else { writeln!(err, "{line}") };
    let _ = err.flush();
}

/// A message among progress lines ([`progress`]): on a line of its own either way.
pub fn note(line: &str) {
    use std::io::IsTerminal;
    if std::io::stderr().is_terminal() {
        eprintln!("\r{line}");
    } else {
        eprintln!("{line}");
    }
}

/// Ends a run of progress lines: the line rewritten in place is closed on a terminal.
pub fn progress_done() {
    use std::io::IsTerminal;
    if std::io::stderr().is_terminal() {
        eprintln!();
    }
}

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
    Trim(crate::trim::TrimError),
    /// The equations of motion could not be evaluated.
    Dynamics(crate::dynamics::DynamicsError),
    /// An eigenvalue computation failed.
    Eigen(crate::linear::EigenError),
    /// A simulation failed.
    Sim(crate::sim::SimError),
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

impl From<crate::trim::TrimError> for CliError {
    fn from(e: crate::trim::TrimError) -> Self {
        Self::Trim(e)
    }
}

impl From<crate::dynamics::DynamicsError> for CliError {
    fn from(e: crate::dynamics::DynamicsError) -> Self {
        Self::Dynamics(e)
    }
}

impl From<crate::linear::EigenError> for CliError {
    fn from(e: crate::linear::EigenError) -> Self {
        Self::Eigen(e)
    }
}

/// The `main` of a process binary (`gtm-plant`, `gtm-controller`): parses the arguments `A`
/// and runs them. Exit codes: 0 success, 1 an error (printed after `name`), 2 bad arguments
/// (`--help` and `--version` exit 0).
pub fn process_main<A: clap::Parser, E: fmt::Display>(
    name: &str,
    run: impl FnOnce(&A) -> Result<(), E>,
) -> ExitCode {
    let args = match A::try_parse() {
        Ok(a) => a,
        Err(e) => {
            let _ = e.print();
            return if e.use_stderr() { ExitCode::from(2) } else { ExitCode::SUCCESS };
        }
    };
    match run(&args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("{name}: {e}");
            ExitCode::from(1)
        }
    }
}
