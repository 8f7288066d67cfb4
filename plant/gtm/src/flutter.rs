//! `gtm flutter`: the elastic roots of a clamped sample wing, or of the free GTM about its
//! trim, over airspeed or dynamic pressure (docs/model.md §16), with quasi-steady or unsteady
//! strips (§17): the crossings and the divergence speed as a table or JSON, the V–g and V–f
//! diagrams.

use std::fmt::Write as _;
use std::path::PathBuf;

use serde_json::json;

use super::CliError;
use crate::plot::{curve_panels, Curve, CurvePanel};
use plant::aero::StripTheory;
use plant::data::AircraftData;
use plant::flutter::{flutter_sweep, FlutterAnalysis, FlutterRequest};
use plant::{sample, Model, ModelOptions, Support};

/// The wings `gtm flutter` sweeps.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Wing {
    /// `sample::goland()`.
    Goland,
    /// `sample::hale_wing()`.
    Hale,
    /// The free notional GTM, trimmed in level flight at each speed.
    Gtm,
}

/// What the sweep steps through: airspeeds, or dynamic pressures at the sweep's density.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Sweep {
    /// FROM:TO:STEP, m/s.
    Speeds([f64; 3]),
    /// FROM:TO:STEP, Pa.
    Pressures([f64; 3]),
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
    /// Speeds or dynamic pressures: from, to, step.
    pub sweep: Sweep,
    /// The strip aerodynamics.
    pub strip_theory: StripTheory,
    /// JSON instead of text.
    pub json: bool,
    /// SVG file for the V–g and V–f diagrams.
    pub plot: Option<PathBuf>,
}

/// Runs the sweep and returns what it prints.
pub fn run_flutter(args: &FlutterArgs) -> Result<String, CliError> {
    let (name, [from, to, step]) = match args.sweep {
        Sweep::Speeds(range) => ("--speeds", range),
        Sweep::Pressures(range) => ("--pressures", range),
    };
    if !(from.is_finite() && to.is_finite() && step.is_finite() && from > 0.0 && to > from && step > 0.0) {
        return Err(CliError::Argument {
            name,
            reason: format!("{from}:{to}:{step}: needs 0 < from < to and a positive step"),
        });
    }
    if (to - from) / step > 10_000.0 {
        return Err(CliError::Argument { name, reason: format!("{step}: more than 10 000 points") });
    }
    let altitude = args.altitude_m.map(checked_altitude).transpose()?;
    let strips =
        |support| ModelOptions { support, strip_theory: args.strip_theory, ..ModelOptions::with_n(args.n) };
    let (model, mut request) = match args.wing {
        Wing::Gtm => {
            if args.density.is_some() {
                return Err(CliError::Argument {
                    name: "--density",
                    reason: "the GTM is trimmed at an altitude: give --altitude-m (9144 m when absent)"
                        .into(),
                });
            }
            let model = Model::build(AircraftData::from_file_or_gtm(None)?, strips(Support::Free))?;
            (model, FlutterRequest::trimmed(altitude.unwrap_or(9144.0), from, to, step))
        }
        Wing::Goland | Wing::Hale => {
            let (data, own_density) = match args.wing {
                Wing::Goland => (sample::goland(), 1.225),
                _ => (sample::hale_wing(), 0.0889),
            };
            let density = match (args.density, altitude) {
                (Some(rho), _) => rho,
                (None, Some(h)) => plant::atmosphere::isa(h).density_kg_m3,
                (None, None) => own_density,
            };
            (Model::build(data, strips(Support::Clamped))?, FlutterRequest::every(density, from, to, step))
        }
    };
    if let Sweep::Pressures(_) = args.sweep {
        // The same points in dynamic pressure, q̄ = ½ ρ V², taken to speeds.
        let rho = request.density_kg_m3;
        if rho <= 0.0 {
            return Err(CliError::Argument {
                name,
                reason: "a dynamic-pressure sweep needs a positive density".into(),
            });
        }
        request.speeds_m_s.iter_mut().for_each(|q| *q = (2.0 * *q / rho).sqrt());
    }
    let analysis = flutter_sweep(&model, &request).map_err(|e| CliError::output("gtm flutter", e))?;
    if let Some(path) = &args.plot {
        diagrams(&analysis, path)?;
    }
    Ok(if args.json { as_json(&model, &analysis) } else { as_text(&model, &analysis) })
}

/// An ISA altitude the model covers.
fn checked_altitude(h: f64) -> Result<f64, CliError> {
    use plant::atmosphere::{CEILING_M, FLOOR_M};
    if !(h.is_finite() && (FLOOR_M..=CEILING_M).contains(&h)) {
        return Err(CliError::Argument {
            name: "--altitude-m",
            reason: format!("{h}: must be {FLOOR_M} to {CEILING_M} m (the ISA modelled)"),
        });
    }
    Ok(h)
}

/// How the model is held: clamped, or free about its trim at an altitude.
fn support_text(a: &FlutterAnalysis) -> String {
    match a.request.trim_altitude_m {
        Some(h) => format!("free, trimmed in level flight at {h} m"),
        None => "clamped".into(),
    }
}

fn as_text(model: &Model, a: &FlutterAnalysis) -> String {
    let mut out = String::new();
    let speeds = &a.request.speeds_m_s;
    let _ = writeln!(
        out,
        "{} {}, n = {}, ρ = {} kg/m³, {} speeds from {} to {} m/s ({} strips)",
        model.data.name,
        support_text(a),
        model.options.n_shape,
        a.request.density_kg_m3,
        speeds.len(),
        speeds[0],
        speeds[speeds.len() - 1],
        model.options.strip_theory.name()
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
        "aerodynamics": model.options.strip_theory.name(),
        "support": support_text(a),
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
