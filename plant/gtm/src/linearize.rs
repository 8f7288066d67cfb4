//! `gtm linearize`: the linear model about trim, its eigenvalues, and an export for NumPy/MATLAB.

use std::fmt::Write as _;
use std::path::PathBuf;

use serde_json::json;

use super::flight::{build_model, trim, FlightArgs};
use super::npy::{write_matrix_csv, write_matrix_npy, write_names_csv, write_names_npy};
use super::CliError;
use plant::atmosphere::isa;
use plant::dynamics::{Atmosphere, Environment};
use plant::linear::{eigenvalues, linearize, Eigenvalue, LinearModel};

/// Default relative central-difference step.
pub const DEFAULT_STEP: f64 = 1e-6;

/// Arguments of `gtm linearize` beyond the flight condition.
#[derive(Clone, Debug)]
pub struct LinearizeArgs {
    /// Hold the density at its trim value (the paper's Table 2).
    pub constant_density: bool,
    /// JSON instead of text.
    pub json: bool,
    /// Directory for A, B and the names as .npy and .csv.
    pub export: Option<PathBuf>,
    /// Relative finite-difference step.
    pub step: f64,
}

/// The environment of a linearization: ISA, or the density frozen at `altitude_m`.
pub fn linearization_environment(constant_density: bool, altitude_m: f64) -> Environment<'static> {
    let atmosphere = if constant_density {
        Atmosphere::Constant { density_kg_m3: isa(altitude_m).density_kg_m3 }
    } else {
        Atmosphere::Isa
    };
    Environment { atmosphere, ..Environment::default() }
}

/// Trims, linearizes and computes the eigenvalues.
pub fn linear_model(
    args: &FlightArgs,
    constant_density: bool,
    step: f64,
) -> Result<(LinearModel, Vec<Eigenvalue>), CliError> {
    if !(step.is_finite() && step > 0.0 && step < 1e-2) {
        return Err(CliError::Argument { name: "--step", reason: format!("{step}: must be in (0, 0.01)") });
    }
    let model = build_model(args)?;
    let t = trim(&model, args)?;
    let env = linearization_environment(constant_density, args.altitude_m);
    let lin = linearize(&model, &t.state, &t.controls, &env, step)?;
    let values = eigenvalues(&lin.a)?;
    Ok((lin, values))
}

/// Runs the command; returns what it prints.
pub fn run_linearize(args: &FlightArgs, options: &LinearizeArgs) -> Result<String, CliError> {
    let (lin, values) = linear_model(args, options.constant_density, options.step)?;
    if let Some(dir) = &options.export {
        export(&lin, dir)?;
    }
    if options.json {
        let value = json!({
            "states": lin.state_names,
            "inputs": lin.input_names,
            "constant_density": options.constant_density,
            "step": options.step,
            "eigenvalues": values.iter().map(|e| [e.value.re, e.value.im]).collect::<Vec<_>>(),
            "zeta": values.iter().map(Eigenvalue::zeta).collect::<Vec<_>>(),
            "natural_hz": values.iter().map(Eigenvalue::natural_hz).collect::<Vec<_>>(),
        });
        return Ok(format!("{}\n", serde_json::to_string_pretty(&value).unwrap_or_default()));
    }
    let mut s = String::new();
    let density = if options.constant_density { "density held constant" } else { "ISA density" };
    let _ =
        writeln!(s, "linear model about trim: {} states, {} inputs, {density}", lin.a.nrows(), lin.b.ncols());
    let _ = writeln!(
        s,
        "{:>4} {:>14} {:>14} {:>9} {:>11} {:>11}",
        "#", "Re [1/s]", "Im [1/s]", "zeta", "wn [Hz]", "wd [Hz]"
    );
    for (k, e) in values.iter().enumerate() {
        let _ = writeln!(
            s,
            "{:>4} {:>14.6e} {:>14.6e} {:>9.4} {:>11.5} {:>11.5}",
            k + 1,
            e.value.re,
            e.value.im,
            e.zeta(),
            e.natural_hz(),
            e.damped_hz()
        );
    }
    if let Some(dir) = &options.export {
        let _ = writeln!(s, "exported A, B, states and inputs (.npy, .csv) to {}", dir.display());
    }
    Ok(s)
}

fn export(lin: &LinearModel, dir: &std::path::Path) -> Result<(), CliError> {
    std::fs::create_dir_all(dir)
        .map_err(|e| CliError::Output { path: dir.display().to_string(), reason: e.to_string() })?;
    write_matrix_npy(&dir.join("A.npy"), &lin.a)?;
    write_matrix_npy(&dir.join("B.npy"), &lin.b)?;
    write_matrix_csv(&dir.join("A.csv"), &lin.a)?;
    write_matrix_csv(&dir.join("B.csv"), &lin.b)?;
    write_names_npy(&dir.join("states.npy"), &lin.state_names)?;
    write_names_npy(&dir.join("inputs.npy"), &lin.input_names)?;
    write_names_csv(&dir.join("states.csv"), &lin.state_names)?;
    write_names_csv(&dir.join("inputs.csv"), &lin.input_names)
}
