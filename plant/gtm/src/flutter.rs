//! `gtm flutter`: a clamped sample wing's elastic roots over airspeed (docs/model.md §16):
//! the crossings and the divergence speed as a table or JSON, the V–g and V–f diagrams.

use std::fmt::Write as _;
use std::path::PathBuf;

use serde_json::json;

use super::CliError;
use crate::plot::{curve_panels, Curve, CurvePanel};
use plant::flutter::{flutter_sweep, FlutterAnalysis, FlutterRequest};
use plant::{sample, Model, ModelOptions, Support};

/// The wings `gtm flutter` sweeps.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Wing {
    /// `sample::goland()`.
    Goland,
    /// `sample::hale_wing()`.
    Hale,
}

/// Arguments of `gtm flutter`.
#[derive(Clone, Debug)]
pub struct FlutterArgs {
    /// Which wing.
    pub wing: Wing,
    /// Shape functions per displacement.
    pub n: usize,
    /// Density, kg/m³ (the wing's own when absent: sea level for Goland's, 20 km for the HALE).
    pub density: Option<f64>,
    /// Or the ISA altitude whose density to take, m.
    pub altitude_m: Option<f64>,
    /// Speeds: from, to, step, m/s.
    pub speeds: [f64; 3],
    /// JSON instead of text.
    pub json: bool,
    /// SVG file for the V–g and V–f diagrams.
    pub plot: Option<PathBuf>,
}

/// Runs the sweep and returns what it prints.
pub fn run_flutter(args: &FlutterArgs) -> Result<String, CliError> {
    let [from, to, step] = args.speeds;
    if !(from.is_finite() && to.is_finite() && step.is_finite() && from > 0.0 && to > from && step > 0.0) {
        return Err(CliError::Argument {
            name: "--speeds",
            reason: format!("{from}:{to}:{step}: needs 0 < from < to and a positive step"),
        });
    }
    if (to - from) / step > 10_000.0 {
        return Err(CliError::Argument {
            name: "--speeds",
            reason: format!("{step} m/s: more than 10 000 speeds"),
        });
    }
    let (data, own_density) = match args.wing {
        Wing::Goland => (sample::goland(), 1.225),
        Wing::Hale => (sample::hale_wing(), 0.0889),
    };
    let model =
        Model::build(data, ModelOptions { support: Support::Clamped, ..ModelOptions::with_n(args.n) })?;
    let density = match (args.density, args.altitude_m) {
        (Some(rho), _) => rho,
        (None, Some(h)) => {
            use plant::atmosphere::{isa, CEILING_M, FLOOR_M};
            if !(h.is_finite() && (FLOOR_M..=CEILING_M).contains(&h)) {
                return Err(CliError::Argument {
                    name: "--altitude-m",
                    reason: format!("{h}: must be {FLOOR_M} to {CEILING_M} m (the ISA modelled)"),
                });
            }
            isa(h).density_kg_m3
        }
        (None, None) => own_density,
    };
    let request = FlutterRequest::every(density, from, to, step);
    let analysis = flutter_sweep(&model, &request).map_err(|e| CliError::output("gtm flutter", e))?;
    if let Some(path) = &args.plot {
        diagrams(&analysis, path)?;
    }
    Ok(if args.json { as_json(&model, &analysis) } else { as_text(&model, &analysis) })
}

fn as_text(model: &Model, a: &FlutterAnalysis) -> String {
    let mut out = String::new();
    let speeds = &a.request.speeds_m_s;
    let _ = writeln!(
        out,
        "{} clamped, n = {}, ρ = {} kg/m³, {} speeds from {} to {} m/s (quasi-steady strips)",
        model.data.name,
        model.options.n_shape,
        a.request.density_kg_m3,
        speeds.len(),
        speeds[0],
        speeds[speeds.len() - 1]
    );
    match a.flutter() {
        Some(f) => {
            let b = &a.branches[f.branch];
            let _ = writeln!(
                out,
                "flutter      {:.3} m/s at {:.3} rad/s ({:.3} Hz): vacuum mode {} ({:.2} rad/s, {})",
                f.speed_m_s,
                f.frequency_rad_s,
                f.frequency_rad_s / std::f64::consts::TAU,
                b.vacuum_mode,
                b.vacuum_rad_s,
                b.description
            );
        }
        None => {
            let _ = writeln!(out, "flutter      none from {} to {} m/s", speeds[0], speeds[speeds.len() - 1]);
        }
    }
    match a.divergence_speed_m_s {
        Some(v) => {
            let _ = writeln!(out, "divergence   {v:.3} m/s");
        }
        None => {
            let _ = writeln!(out, "divergence   none");
        }
    }
    for b in &a.unstable_at_lowest_speed {
        let _ = writeln!(
            out,
            "already unstable at {} m/s: vacuum mode {}",
            speeds[0], a.branches[*b].vacuum_mode
        );
    }
    let _ = writeln!(out, "\n{:>6} {:>11} {:>12}  vacuum mode", "mode", "V [m/s]", "ω [rad/s]");
    for c in &a.crossings {
        let b = &a.branches[c.branch];
        let _ = writeln!(
            out,
            "{:>6} {:>11.3} {:>12.3}  {}",
            b.vacuum_mode, c.speed_m_s, c.frequency_rad_s, b.description
        );
    }
    out
}

fn as_json(model: &Model, a: &FlutterAnalysis) -> String {
    let crossing = |c: &plant::flutter::Crossing| json!({"vacuum_mode": a.branches[c.branch].vacuum_mode, "speed_m_s": c.speed_m_s, "frequency_rad_s": c.frequency_rad_s});
    let value = json!({
        "data": model.data.name,
        "n": model.options.n_shape,
        "density_kg_m3": a.request.density_kg_m3,
        "aerodynamics": "quasi-steady",
        "speeds_m_s": a.request.speeds_m_s,
        "flutter": a.flutter().as_ref().map(crossing),
        "crossings": a.crossings.iter().map(crossing).collect::<Vec<_>>(),
        "divergence_speed_m_s": a.divergence_speed_m_s,
        "unstable_at_lowest_speed": a.unstable_at_lowest_speed.iter().map(|b| a.branches[*b].vacuum_mode).collect::<Vec<_>>(),
        "branches": a.branches.iter().map(|b| json!({
            "vacuum_mode": b.vacuum_mode,
            "vacuum_rad_s": b.vacuum_rad_s,
            "description": b.description,
            "re": b.roots.iter().map(|r| r.re).collect::<Vec<_>>(),
            "im": b.roots.iter().map(|r| r.im).collect::<Vec<_>>(),
        })).collect::<Vec<_>>(),
    });
    format!("{}\n", serde_json::to_string_pretty(&value).unwrap_or_default())
}

/// The V–g (g = 2 Re λ/|Im λ| of the oscillatory roots, clipped to [−1, 0.5]) and V–f
/// diagrams of the first eight branches.
fn diagrams(a: &FlutterAnalysis, path: &std::path::Path) -> Result<(), CliError> {
    let speeds = &a.request.speeds_m_s;
    let (mut g, mut f) = (Vec::new(), Vec::new());
    for b in a.branches.iter().take(8) {
        let name = format!("mode {}", b.vacuum_mode);
        let oscillatory = |j: usize| b.roots[j].im > 0.0;
        g.push(Curve {
            name: name.clone(),
            points: (0..speeds.len())
                .filter(|&j| oscillatory(j))
                .map(|j| (speeds[j], b.damping_g(j)))
                .collect(),
        });
        f.push(Curve {
            name,
            points: speeds.iter().zip(&b.roots).map(|(v, r)| (*v, r.im / std::f64::consts::TAU)).collect(),
        });
    }
    let panels = [
        CurvePanel {
            title: "damping g = 2 Re λ / |Im λ|".into(),
            x_label: "V [m/s]",
            curves: g,
            range: Some((-1.0, 0.5)),
        },
        CurvePanel {
            title: "frequency |Im λ| / 2π [Hz]".into(), x_label: "V [m/s]", curves: f, range: None
        },
    ];
    curve_panels(&panels, 1, path)
}
