//! What `gtm trim`, `gtm linearize` and `gtm report` share: the model and its trim.

use std::path::PathBuf;

use super::CliError;
use plant::data::AircraftData;
use plant::trim::{trim_level_flight, Trim, TrimRequest};
use plant::{Model, ModelOptions};

/// The model and flight condition of a command.
#[derive(Clone, Debug)]
pub struct FlightArgs {
    /// Data file; the embedded GTM when `None`.
    pub data: Option<PathBuf>,
    /// Shape functions per displacement.
    pub n: usize,
    /// Reduced model of this many elastic modes, or the full model.
    pub reduced: Option<usize>,
    /// Mach number.
    pub mach: f64,
    /// Altitude, m.
    pub altitude_m: f64,
}

/// The model the arguments ask for (full, or reduced on the first m elastic modes).
pub fn build_model(args: &FlightArgs) -> Result<Model, CliError> {
    let data = AircraftData::from_file_or_gtm(args.data.as_deref())?;
    Ok(Model::build_full_or_reduced(data, ModelOptions::with_n(args.n), args.reduced)?)
}

/// Trims `model` at the requested condition.
pub fn trim(model: &Model, args: &FlightArgs) -> Result<Trim, CliError> {
    let request = TrimRequest { mach: args.mach, altitude_m: args.altitude_m, ..TrimRequest::default() };
    Ok(trim_level_flight(model, &request)?)
}
