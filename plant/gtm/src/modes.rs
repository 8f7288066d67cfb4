//! `gtm modes`: mass properties and vacuum modes as text or JSON, optionally a mode-shape plot.

use std::fmt::Write as _;
use std::path::PathBuf;

use serde_json::json;

use super::CliError;
use plant::data::AircraftData;
use plant::modal::{describe_modes, ModeDescription};
use plant::structure::mass::MassProperties;
use plant::{Model, ModelOptions};

/// Arguments of `gtm modes`.
#[derive(Clone, Debug)]
pub struct ModesArgs {
    /// Data file; the embedded GTM when `None`.
    pub data: Option<PathBuf>,
    /// Shape functions per displacement.
    pub n: usize,
    /// JSON instead of text.
    pub json: bool,
    /// Elastic modes in the text table.
    pub count: usize,
    /// SVG file for the mode shapes.
    pub plot: Option<PathBuf>,
}

/// Runs the command and returns what it prints.
pub fn run_modes(args: &ModesArgs) -> Result<String, CliError> {
    let data = AircraftData::from_file_or_gtm(args.data.as_deref())?;
    let model = Model::build(data, ModelOptions::with_n(args.n))?;
    let modes = &model.modes;
    let described = describe_modes(&model, modes);
    let props = model.structure.mass.mass_properties(&nalgebra::DVector::zeros(model.n_e()));
    if let Some(path) = &args.plot {
        crate::plot::mode_shapes(&model, modes, &described, path)?;
    }
    Ok(if args.json {
        modes_json(&model, &modes.omega_squared, &described, &props)
    } else {
        modes_text(&model, &described, &props, args.count)
    })
}

fn modes_json(model: &Model, omega_squared: &[f64], modes: &[ModeDescription], p: &MassProperties) -> String {
    let rows = |m: &nalgebra::Matrix3<f64>| -> Vec<Vec<f64>> {
        (0..3).map(|r| (0..3).map(|c| m[(r, c)]).collect()).collect()
    };
    let described: Vec<_> = modes
        .iter()
        .map(|m| {
            json!({
                "number": m.number,
                "frequency_hz": m.frequency_hz,
                "rigid": m.rigid,
                "symmetry": m.symmetry.name(),
                "strain_energy_shares": m.shares.iter().map(|s| json!({
                    "component": s.component, "displacement": s.displacement.name(), "share": s.share
                })).collect::<Vec<_>>(),
            })
        })
        .collect();
    let value = json!({
        "data": model.data.name,
        "n": model.options.n_shape,
        "dof": model.n_dof(),
        "mass_kg": p.mass_kg,
        "cg_m": [p.cg_m.x, p.cg_m.y, p.cg_m.z],
        "inertia_cg_kgm2": rows(&p.inertia_cg_kgm2),
        "frequencies_hz": modes.iter().map(|m| m.frequency_hz).collect::<Vec<_>>(),
        "omega_squared": omega_squared,
        "modes": described,
    });
    format!("{}\n", serde_json::to_string_pretty(&value).unwrap_or_default())
}

fn modes_text(model: &Model, modes: &[ModeDescription], p: &MassProperties, count: usize) -> String {
    let mut out = String::new();
    let i = &p.inertia_cg_kgm2;
    let _ = writeln!(
        out,
        "{}  (n = {}, {} degrees of freedom)",
        model.data.name,
        model.options.n_shape,
        model.n_dof()
    );
    let _ = writeln!(out, "mass            {:.1} kg", p.mass_kg);
    let _ = writeln!(out, "CG (body axes)  x {:.4} m  y {:.4} m  z {:.4} m", p.cg_m.x, p.cg_m.y, p.cg_m.z);
    let _ = writeln!(
        out,
        "inertia at CG   Ixx {:.5e}  Iyy {:.5e}  Izz {:.5e}  Ixz {:.5e} kg m^2",
        i[(0, 0)],
        i[(1, 1)],
        i[(2, 2)],
        i[(0, 2)]
    );
    let rigid = modes.iter().filter(|m| m.rigid).count();
    let _ = writeln!(out, "\nvacuum modes ({rigid} rigid-body modes at 0 Hz not listed)");
    let _ = writeln!(out, "{:>5} {:>11}  {:<5}  strain energy", "mode", "freq [Hz]", "sym");
    for m in modes.iter().filter(|m| !m.rigid).take(count) {
        let _ = writeln!(
            out,
            "{:>5} {:>11.4}  {:<5}  {}",
            m.number,
            m.frequency_hz,
            m.symmetry.name(),
            m.summary(3)
        );
    }
    out
}
