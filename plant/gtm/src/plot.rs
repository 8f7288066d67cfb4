//! Plots (SVG through plotters, with an embedded font: no system font libraries).

use std::path::Path;
use std::sync::Once;

use nalgebra::{DVector, Vector3};
use plotters::prelude::*;
use plotters::style::FontStyle;

use crate::CliError;
use plant::modal::{ModeDescription, VacuumModes};
use plant::Model;

/// DejaVu Sans (Bitstream Vera licence, see assets/DejaVuSans.LICENSE).
static FONT: &[u8] = include_bytes!("../assets/DejaVuSans.ttf");
static REGISTER_FONT: Once = Once::new();

/// Makes the embedded font the "sans-serif" family (plotters keeps fonts in a global table).
pub fn register_embedded_font() {
    REGISTER_FONT.call_once(|| {
        // The font is a valid TTF shipped with the crate; a failure would only lose the labels.
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, FONT);
    });
}

/// Elastic modes drawn by [`mode_shapes`].
const PLOTTED_MODES: usize = 4;
/// Stations per beam in the drawings.
const STATIONS: usize = 41;
/// Largest drawn displacement as a fraction of the aircraft's size.
const DISPLAY_SCALE: f64 = 0.08;

/// A polyline of the aircraft: undeformed points and their modal displacement.
struct Line {
    points: Vec<Vector3<f64>>,
    displacement: Vec<Vector3<f64>>,
}

/// Draws the first elastic vacuum modes: a front view (y, −z) and a side view (x, −z) of each,
/// undeformed in grey, deformed in colour; lifting beams show their leading and trailing edges
/// so twist is visible.
pub fn mode_shapes(
    model: &Model,
    modes: &VacuumModes,
    described: &[ModeDescription],
    path: &Path,
) -> Result<(), CliError> {
    register_embedded_font();
    let err = |e: String| CliError::Output { path: path.display().to_string(), reason: e };
    let elastic: Vec<usize> = (modes.rigid_modes..modes.omega_squared.len()).take(PLOTTED_MODES).collect();
    let root = SVGBackend::new(path, (1200, 300 * elastic.len() as u32 + 40)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(e.to_string()))?;
    let title = format!("{}: first elastic vacuum modes (n = {})", model.data.name, model.options.n_shape);
    let body = root.titled(&title, ("sans-serif", 22)).map_err(|e| err(e.to_string()))?;
    let panels = body.split_evenly((elastic.len(), 2));
    for (row, &k) in elastic.iter().enumerate() {
        let (lines, _) = aircraft_lines(model, &modes.elastic_part(k));
        let d = &described[k];
        let caption =
            format!("mode {} {:.3} Hz {}: {}", d.number, d.frequency_hz, d.symmetry.name(), d.summary(2));
        draw_view(&panels[2 * row], &lines, |p| (p.y, -p.z), &format!("{caption} (front)")).map_err(err)?;
        draw_view(&panels[2 * row + 1], &lines, |p| (p.x, -p.z), "side view").map_err(err)?;
    }
    root.present().map_err(|e| err(e.to_string()))
}

/// Beam axes and, for lifting beams, leading and trailing edges, with their displacement for
/// the elastic shape `phi` (model coordinates), scaled for display; returns the scale factor.
fn aircraft_lines(model: &Model, phi: &DVector<f64>) -> (Vec<Line>, f64) {
    let s = &model.structure;
    let mut lines = Vec::new();
    for (i, c) in model.data.components.iter().enumerate() {
        let mut offsets = vec![0.0];
        if let Some(aero) = &c.aero {
            let lead = 0.25 + aero.ac_ahead_of_ea;
            offsets.extend([lead, lead - 1.0]);
        }
        for along_chord in offsets {
            let mut line = Line { points: Vec::new(), displacement: Vec::new() };
            for k in 0..STATIONS {
                let x = c.length * k as f64 / (STATIONS - 1) as f64;
                let chord = c.section_at(x / c.length).chord.unwrap_or(0.0);
                let point = s.point(i, x, &Vector3::new(along_chord * chord, 0.0, 0.0));
                line.displacement.push(&point.p * phi);
                line.points.push(point.p0);
            }
            lines.push(line);
        }
    }
    let size = lines.iter().flat_map(|l| &l.points).map(|p| p.norm()).fold(0.0, f64::max);
    let largest = lines.iter().flat_map(|l| &l.displacement).map(|d| d.norm()).fold(0.0, f64::max);
    let scale = if largest > 0.0 { DISPLAY_SCALE * size / largest } else { 1.0 };
    lines.iter_mut().flat_map(|l| &mut l.displacement).for_each(|d| *d *= scale);
    (lines, scale)
}

/// Draws the elastic deformation `q_e` (e.g. at trim) in front and side views; returns the
/// exaggeration factor used.
pub fn deformed_shape(model: &Model, q_e: &DVector<f64>, title: &str, path: &Path) -> Result<f64, CliError> {
    register_embedded_font();
    let err = |e: String| CliError::Output { path: path.display().to_string(), reason: e };
    let root = SVGBackend::new(path, (1200, 380)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(e.to_string()))?;
    let (lines, scale) = aircraft_lines(model, q_e);
    let body = root
        .titled(&format!("{title} (displacements x{scale:.0})"), ("sans-serif", 20))
        .map_err(|e| err(e.to_string()))?;
    let panels = body.split_evenly((1, 2));
    draw_view(&panels[0], &lines, |p| (p.y, -p.z), "front view (y, -z)").map_err(err)?;
    draw_view(&panels[1], &lines, |p| (p.x, -p.z), "side view (x, -z)").map_err(err)?;
    root.present().map_err(|e| err(e.to_string()))?;
    Ok(scale)
}

/// Eigenvalues in the complex plane: this model's (blue circles) and a reference set (red
/// crosses), on the whole map and zoomed on the rigid-body region |λ| < `zoom`.
pub fn eigenvalue_map(
    ours: &[(f64, f64)],
    reference: &[(f64, f64)],
    zoom: f64,
    path: &Path,
) -> Result<(), CliError> {
    register_embedded_font();
    let err = |e: String| CliError::Output { path: path.display().to_string(), reason: e };
    let root = SVGBackend::new(path, (1200, 520)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(e.to_string()))?;
    let panels = root.split_evenly((1, 2));
    let near: Vec<(f64, f64)> = ours.iter().copied().filter(|(re, im)| re.hypot(*im) < zoom).collect();
    let near_ref: Vec<(f64, f64)> =
        reference.iter().copied().filter(|(re, im)| re.hypot(*im) < zoom).collect();
    scatter(&panels[0], ours, reference, "eigenvalues (blue: this model, red: paper Table 2)")
        .map_err(err)?;
    scatter(&panels[1], &near, &near_ref, &format!("rigid-body region |lambda| < {zoom} 1/s"))
        .map_err(err)?;
    root.present().map_err(|e| err(e.to_string()))
}

fn scatter(
    area: &DrawingArea<SVGBackend, plotters::coord::Shift>,
    ours: &[(f64, f64)],
    reference: &[(f64, f64)],
    caption: &str,
) -> Result<(), String> {
    let all = ours.iter().chain(reference);
    let (x0, x1) = bounds(all.clone().map(|p| p.0));
    let (y0, y1) = bounds(all.map(|p| p.1));
    let pad = |lo: f64, hi: f64| {
        let d = (hi - lo).abs().max(1e-3) * 0.08;
        (lo - d)..(hi + d)
    };
    let mut chart = ChartBuilder::on(area)
        .caption(caption, ("sans-serif", 15))
        .margin(10)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d(pad(x0.min(0.0), x1.max(0.0)), pad(y0, y1))
        .map_err(|e| e.to_string())?;
    chart
        .configure_mesh()
        .x_desc("Re [1/s]")
        .y_desc("Im [1/s]")
        .label_style(("sans-serif", 12))
        .draw()
        .map_err(|e| e.to_string())?;
    chart
        .draw_series(ours.iter().map(|p| Circle::new(*p, 4, BLUE.stroke_width(1))))
        .map_err(|e| e.to_string())?;
    chart
        .draw_series(reference.iter().map(|p| Cross::new(*p, 5, RED.stroke_width(1))))
        .map_err(|e| e.to_string())?;
    Ok(())
}

fn draw_view(
    area: &DrawingArea<SVGBackend, plotters::coord::Shift>,
    lines: &[Line],
    project: impl Fn(&Vector3<f64>) -> (f64, f64),
    caption: &str,
) -> Result<(), String> {
    let all: Vec<(f64, f64)> = lines
        .iter()
        .flat_map(|l| l.points.iter().zip(&l.displacement).flat_map(|(p, d)| [project(p), project(&(p + d))]))
        .collect();
    let (x0, x1) = bounds(all.iter().map(|p| p.0));
    let (y0, y1) = bounds(all.iter().map(|p| p.1));
    // Equal scales on both axes: pad the narrower range.
    let (w, h) = area.dim_in_pixel();
    let span = ((x1 - x0) / f64::from(w)).max((y1 - y0) / f64::from(h)) * 1.1;
    let (cx, cy) = ((x0 + x1) / 2.0, (y0 + y1) / 2.0);
    let (hx, hy) = (span * f64::from(w) / 2.0, span * f64::from(h) / 2.0);
    let mut chart = ChartBuilder::on(area)
        .caption(caption, ("sans-serif", 14))
        .margin(8)
        .build_cartesian_2d(cx - hx..cx + hx, cy - hy..cy + hy)
        .map_err(|e| e.to_string())?;
    for line in lines {
        let undeformed = line.points.iter().map(&project);
        chart.draw_series(LineSeries::new(undeformed, RGBColor(170, 170, 170))).map_err(|e| e.to_string())?;
        let deformed = line.points.iter().zip(&line.displacement).map(|(p, d)| project(&(p + d)));
        chart.draw_series(LineSeries::new(deformed, BLUE.stroke_width(2))).map_err(|e| e.to_string())?;
    }
    Ok(())
}

fn bounds(values: impl Iterator<Item = f64>) -> (f64, f64) {
    values.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| (lo.min(v), hi.max(v)))
}

/// One panel of [`time_histories`]: a title and the log columns drawn in it.
struct Panel {
    title: &'static str,
    columns: Vec<String>,
}

/// Time histories of a simulation log: attitude and air data, rates, altitude, controls,
/// load factor, elastic deflections and loads, modal amplitudes.
pub fn time_histories(log: &plant::sim::Log, path: &Path) -> Result<(), CliError> {
    register_embedded_font();
    let err = |e: String| CliError::Output { path: path.display().to_string(), reason: e };
    let with_prefix = |prefix: &str| -> Vec<String> {
        log.columns.iter().filter(|c| c.starts_with(prefix)).cloned().collect()
    };
    let panels = [
        Panel {
            title: "attitude and air data [rad]",
            columns: vec!["theta_rad".into(), "alpha_rad".into(), "phi_rad".into(), "beta_rad".into()],
        },
        Panel {
            title: "body rates [rad/s]",
            columns: vec!["p_rad_s".into(), "q_rad_s".into(), "r_rad_s".into()],
        },
        Panel { title: "altitude [m]", columns: vec!["altitude_m".into()] },
        Panel {
            title: "surfaces [rad]",
            columns: vec!["aileron_rad".into(), "elevator_rad".into(), "rudder_rad".into()],
        },
        Panel { title: "load factor", columns: vec!["load_factor".into()] },
        Panel { title: "tip deflections [m]", columns: with_prefix("tip_deflection_") },
        Panel { title: "root bending moments [N m]", columns: with_prefix("root_bending_moment_") },
        Panel { title: "modal amplitudes", columns: with_prefix("mode") },
    ];
    let root = SVGBackend::new(path, (1400, 1400)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(e.to_string()))?;
    let time = log.column("time_s").unwrap_or_default();
    for (area, panel) in root.split_evenly((4, 2)).iter().zip(&panels) {
        let series: Vec<(String, Vec<f64>)> =
            panel.columns.iter().filter_map(|c| log.column(c).map(|v| (c.clone(), v))).collect();
        line_panel(area, panel.title, &time, &series).map_err(err)?;
    }
    root.present().map_err(|e| err(e.to_string()))
}

/// Tracking of a closed-loop flight: each quantity against its setpoint, and the commands
/// (`log` holds the controller's columns: `*_ref_*` beside the measured ones).
pub fn tracking(log: &plant::sim::Log, path: &Path) -> Result<(), CliError> {
    register_embedded_font();
    let err = |e: String| CliError::Output { path: path.display().to_string(), reason: e };
    let pair = |a: &str, b: &str| vec![a.to_string(), b.to_string()];
    let panels = [
        ("pitch attitude [rad]", pair("theta_ref_rad", "theta_rad")),
        ("bank angle [rad]", vec!["phi_ref_rad".into(), "phi_cmd_rad".into(), "phi_rad".into()]),
        ("airspeed [m/s]", pair("airspeed_ref_m_s", "airspeed_m_s")),
        ("altitude [m]", pair("altitude_ref_m", "altitude_m")),
        ("surfaces [rad]", vec!["aileron_rad".into(), "elevator_rad".into(), "rudder_rad".into()]),
        ("thrust [N]", vec!["thrust_N".into()]),
    ];
    let root = SVGBackend::new(path, (1400, 1050)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(e.to_string()))?;
    let time = log.column("time_s").unwrap_or_default();
    for (area, (title, columns)) in root.split_evenly((3, 2)).iter().zip(&panels) {
        let series: Vec<(String, Vec<f64>)> =
            columns.iter().filter_map(|c| log.column(c).map(|v| (c.clone(), v))).collect();
        line_panel(area, title, &time, &series).map_err(err)?;
    }
    root.present().map_err(|e| err(e.to_string()))
}

const PALETTE: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
    RGBColor(255, 127, 14),
    RGBColor(23, 190, 207),
];

fn line_panel(
    area: &DrawingArea<SVGBackend, plotters::coord::Shift>,
    title: &str,
    time: &[f64],
    series: &[(String, Vec<f64>)],
) -> Result<(), String> {
    let curves: Vec<Curve> = series
        .iter()
        .map(|(name, values)| Curve {
            name: name.clone(),
            points: time.iter().copied().zip(values.iter().copied()).collect(),
        })
        .collect();
    xy_panel(area, title, &curves, None, "t [s]")
}

/// A named curve of (t, value) points.
pub struct Curve {
    /// Legend entry.
    pub name: String,
    /// The points.
    pub points: Vec<(f64, f64)>,
}

/// One panel of curves; `range` fixes the value axis (values outside are clipped to it),
/// otherwise it spans the finite values.
fn xy_panel(
    area: &DrawingArea<SVGBackend, plotters::coord::Shift>,
    title: &str,
    curves: &[Curve],
    range: Option<(f64, f64)>,
    x_desc: &str,
) -> Result<(), String> {
    let finite = |c: &Curve| c.points.clone().into_iter().filter(|(t, v)| t.is_finite() && v.is_finite());
    let (t0, t1) = bounds(curves.iter().flat_map(|c| finite(c).map(|p| p.0)));
    let (lo, hi) = range.unwrap_or_else(|| bounds(curves.iter().flat_map(|c| finite(c).map(|p| p.1))));
    let pad = ((hi - lo).abs() * 0.05).max(1e-9 * hi.abs().max(1.0));
    let (lo, hi) = if lo.is_finite() { (lo - pad, hi + pad) } else { (-1.0, 1.0) };
    let t0 = if t0.is_finite() { t0 } else { 0.0 };
    let mut chart = ChartBuilder::on(area)
        .caption(title, ("sans-serif", 15))
        .margin(8)
        .x_label_area_size(30)
        .y_label_area_size(70)
        .build_cartesian_2d(t0..t1.max(t0 + 1e-9), lo..hi)
        .map_err(|e| e.to_string())?;
    chart
        .configure_mesh()
        .x_desc(x_desc)
        .label_style(("sans-serif", 11))
        .draw()
        .map_err(|e| e.to_string())?;
    for (k, curve) in curves.iter().enumerate() {
        let color = PALETTE[k % PALETTE.len()];
        chart
            .draw_series(LineSeries::new(
                finite(curve).map(|(t, v)| (t, v.clamp(lo, hi))),
                color.stroke_width(1),
            ))
            .map_err(|e| e.to_string())?
            .label(curve.name.clone())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 15, y)], color));
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .label_font(("sans-serif", 10))
        .draw()
        .map_err(|e| e.to_string())
}

/// A panel of [`curve_panels`]: its title, curves, and a fixed value range (values outside
/// are clipped) or `None` for the range of the finite values.
pub struct CurvePanel {
    /// Caption.
    pub title: String,
    /// The abscissa's label ("t [s]", "V [m/s]").
    pub x_label: &'static str,
    /// What it draws.
    pub curves: Vec<Curve>,
    /// The value axis.
    pub range: Option<(f64, f64)>,
}

/// Panels of curves on a grid of `rows` × 2: runs whose time bases differ (`gtm compare`),
/// the V–g and V–f diagrams of `gtm flutter`.
pub fn curve_panels(panels: &[CurvePanel], rows: usize, path: &Path) -> Result<(), CliError> {
    register_embedded_font();
    let err = |e: String| CliError::Output { path: path.display().to_string(), reason: e };
    let root = SVGBackend::new(path, (1400, 350 * rows as u32)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(e.to_string()))?;
    for (area, panel) in root.split_evenly((rows, 2)).iter().zip(panels) {
        xy_panel(area, &panel.title, &panel.curves, panel.range, panel.x_label).map_err(err)?;
    }
    root.present().map_err(|e| err(e.to_string()))
}
