//! Plots (SVG through plotters, with an embedded font: no system font libraries).

use std::path::Path;
use std::sync::Once;

use nalgebra::{DVector, Vector3};
use plotters::prelude::*;
use plotters::style::FontStyle;

use crate::cli::CliError;
use crate::modal::{ModeDescription, VacuumModes};
use crate::Model;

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
        let lines = aircraft_lines(model, &modes.elastic_part(k));
        let d = &described[k];
        let caption =
            format!("mode {} {:.3} Hz {}: {}", d.number, d.frequency_hz, d.symmetry.name(), d.summary(2));
        draw_view(&panels[2 * row], &lines, |p| (p.y, -p.z), &format!("{caption} (front)")).map_err(err)?;
        draw_view(&panels[2 * row + 1], &lines, |p| (p.x, -p.z), "side view").map_err(err)?;
    }
    root.present().map_err(|e| err(e.to_string()))
}

/// Beam axes and, for lifting beams, leading and trailing edges, with their displacement for
/// the elastic shape `phi` (model coordinates), scaled for display.
fn aircraft_lines(model: &Model, phi: &DVector<f64>) -> Vec<Line> {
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
    if largest > 0.0 {
        let scale = DISPLAY_SCALE * size / largest;
        lines.iter_mut().flat_map(|l| &mut l.displacement).for_each(|d| *d *= scale);
    }
    lines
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
