//! `gtm report`: this model's figures beside the paper's (Eqs. 64–65, Table 2, Fig. 3), as
//! Markdown with SVG plots.

use std::fmt::Write as _;
use std::path::Path;

use super::flight::{build_model, trim, FlightArgs};
use super::linearize::linearization_environment;
use super::CliError;
use plant::linear::{eigenvalues, linearize, Eigenvalue};
use plant::modal::describe_modes;
use plant::paper::{self, Table2Row, METRES_PER_FOOT, NEWTONS_PER_POUND};
use plant::trim::Trim;
use plant::Model;

/// Writes `out/report.md`, `out/eigenvalues.svg`, `out/trim_shape.svg` and `out/modes.svg`;
/// returns a short summary for the terminal.
pub fn run_report(args: &FlightArgs, out: &Path) -> Result<String, CliError> {
    std::fs::create_dir_all(out)
        .map_err(|e| CliError::Output { path: out.display().to_string(), reason: e.to_string() })?;
    let full = build_model(&FlightArgs { reduced: None, ..args.clone() })?;
    let full_trim = trim(&full, args)?;
    let reduced = full.reduced(2)?;
    let reduced_trim = trim(&reduced, args)?;
    let env = linearization_environment(true, args.altitude_m);
    let lin = linearize(&full, &full_trim.state, &full_trim.controls, &env, super::linearize::DEFAULT_STEP)?;
    let values = eigenvalues(&lin.a)?;
    let modes = &full.modes;
    let described = describe_modes(&full, modes);

    crate::plot::mode_shapes(&full, modes, &described, &out.join("modes.svg"))?;
    let scale = crate::plot::deformed_shape(
        &full,
        &full_trim.q_e,
        "elastic shape at trim",
        &out.join("trim_shape.svg"),
    )?;
    let ours: Vec<(f64, f64)> = values.iter().map(|e| (e.value.re, e.value.im)).collect();
    crate::plot::eigenvalue_map(
        &ours[..ours.len().min(40)],
        &paper_eigenvalues(),
        3.0,
        &out.join("eigenvalues.svg"),
    )?;

    let mut md = String::new();
    let _ = writeln!(md, "# The flexible GTM beside Tuzcu & Nguyen (AIAA 2010-2622)\n");
    let _ = writeln!(
        md,
        "Data: {}; n = {} shape functions per displacement ({} degrees of freedom); Mach {} at {} m (ISA), V = {:.3} m/s.\n",
        full.data.name,
        full.options.n_shape,
        full.n_dof(),
        args.mach,
        args.altitude_m,
        full_trim.airspeed_m_s
    );
    trim_section(&mut md, &full, &full_trim);
    reduced_section(&mut md, &reduced_trim);
    modes_section(&mut md, &described);
    table2_section(&mut md, &values);
    let _ = writeln!(md, "## Figures\n");
    let _ = writeln!(md, "![eigenvalue map](eigenvalues.svg)\n");
    let _ = writeln!(md, "![elastic shape at trim, displacements x{scale:.0}](trim_shape.svg)\n");
    let _ = writeln!(md, "![first elastic vacuum modes](modes.svg)");
    let path = out.join("report.md");
    std::fs::write(&path, md)
        .map_err(|e| CliError::Output { path: path.display().to_string(), reason: e.to_string() })?;
    Ok(format!(
        "wrote {} (trim theta {:.5} rad, F_e {:.1} N, elevator {:.5} rad; {} eigenvalues)\n",
        path.display(),
        full_trim.theta_rad,
        full_trim.controls.thrust_n,
        full_trim.controls.elevator_rad,
        values.len()
    ))
}

fn percent(ours: f64, theirs: f64) -> String {
    if theirs == 0.0 {
        "–".into()
    } else {
        format!("{:+.2} %", 100.0 * (ours / theirs - 1.0))
    }
}

/// The θ, F_e and δe rows against the paper's (θ rad, F_e lb, δe rad).
fn trim_table(md: &mut String, t: &Trim, (theta, thrust_lb, elevator): (f64, f64, f64)) {
    let _ = writeln!(md, "| quantity | paper | this model | difference |\n|---|---|---|---|");
    let _ = writeln!(md, "| θ [rad] | {theta} | {:.6} | {} |", t.theta_rad, percent(t.theta_rad, theta));
    let ours_lb = t.controls.thrust_n / NEWTONS_PER_POUND;
    let _ = writeln!(
        md,
        "| F_e [lb] | {thrust_lb} | {ours_lb:.2} ({:.1} N) | {} |",
        t.controls.thrust_n,
        percent(ours_lb, thrust_lb)
    );
    let e = t.controls.elevator_rad;
    let _ = writeln!(md, "| δe [rad] | {elevator} | {e:.6} | {} |", percent(e, elevator));
}

fn trim_section(md: &mut String, model: &Model, t: &Trim) {
    use paper::trim_full as p;
    let _ = writeln!(md, "## Elastic trim, Eq. (64)\n");
    trim_table(md, t, (p::THETA_RAD, p::THRUST_LB, p::ELEVATOR_RAD));
    let _ = writeln!(
        md,
        "| δa, δr [rad] | 0, 0 | {:.1e}, {:.1e} | |",
        t.controls.aileron_rad, t.controls.rudder_rad
    );
    let _ = writeln!(
        md,
        "\nResidual of the {} equations: {:.2e} (SI, weight {:.0} N), {} Newton iterations.\n",
        model.n_dof(),
        t.residual,
        t.weight_n,
        t.iterations
    );
    let _ = writeln!(
        md,
        "Elastic coordinates, this model converted to feet (bending) and radians (torsion). The paper does not \
         state its shape-function normalisation; here ∫U² dx = ∫Ψ² dx = L, so only signs and relative sizes compare.\n"
    );
    let layout = model.structure.skeleton.layout;
    let index = |name: &str| model.data.component_index(name);
    let rows: [(&str, &str, bool, &[f64; 5]); 5] = [
        ("q_f", "fuselage", true, &p::Q_FUSELAGE_FT),
        ("q_w", "right_wing", true, &p::Q_WING_FT),
        ("q_h", "right_stabilizer", true, &p::Q_STABILIZER_FT),
        ("ξ_w", "right_wing", false, &p::XI_WING_RAD),
        ("ξ_h", "right_stabilizer", false, &p::XI_STABILIZER_RAD),
    ];
    let _ = writeln!(md, "| coordinate | paper | this model |\n|---|---|---|");
    for (label, component, bending, theirs) in rows {
        let Some(i) = index(component) else { continue };
        let range = if bending { layout.bending(i) } else { layout.torsion(i) };
        let unit = if bending { METRES_PER_FOOT } else { 1.0 };
        let ours: Vec<String> = range.map(|k| format!("{:.6}", t.q_e[k] / unit)).collect();
        let paper: Vec<String> = theirs.iter().map(|v| format!("{v:.6}")).collect();
        let _ = writeln!(md, "| {label} ({component}) | {} | {} |", paper.join(", "), ours.join(", "));
    }
    let _ = writeln!(md);
}

fn reduced_section(md: &mut String, t: &Trim) {
    use paper::trim_reduced as p;
    let _ = writeln!(md, "## Reduced-model trim (m = 2), Eq. (65)\n");
    trim_table(md, t, (p::THETA_RAD, p::THRUST_LB, p::ELEVATOR_RAD));
    let zeta: Vec<String> = t.q_e.iter().map(|z| format!("{z:.6}")).collect();
    let _ = writeln!(
        md,
        "| ζ | {:?} (\"ft\") | [{}] (modal coordinates of M₀-orthonormal modes, kg^½ m) | |\n",
        p::ZETA,
        zeta.join(", ")
    );
}

fn modes_section(md: &mut String, described: &[plant::modal::ModeDescription]) {
    let _ = writeln!(md, "## Vacuum modes, Fig. 3\n");
    let _ = writeln!(
        md,
        "| mode | paper [Hz] | this model [Hz] | symmetry | strain energy |\n|---|---|---|---|---|"
    );
    for d in described.iter().filter(|d| !d.rigid).take(16) {
        let theirs = paper::VACUUM_MODES_HZ.iter().find(|(n, _)| *n == d.number).map(|(_, f)| format!("{f}"));
        let _ = writeln!(
            md,
            "| {} | {} | {:.4} | {} | {} |",
            d.number,
            theirs.unwrap_or_default(),
            d.frequency_hz,
            d.symmetry.name(),
            d.summary(3)
        );
    }
    let _ = writeln!(md);
}

fn table2_section(md: &mut String, values: &[Eigenvalue]) {
    let _ = writeln!(md, "## Eigenvalues at trim, Table 2 (density held constant)\n");
    let _ = writeln!(
        md,
        "{} eigenvalues in all (the paper: {}). Rows in order of |λ|, real roots and complex pairs each one row; \
         the two columns are each model's own ordering, so a row pairs eigenvalues by rank, not by mode.\n",
        values.len(),
        paper::EIGENVALUE_COUNT
    );
    let ours = grouped_rows(values);
    let _ = writeln!(md, "| paper | | this model | |\n|---|---|---|---|");
    for (k, row) in paper::TABLE_2.iter().enumerate() {
        let (first, last) = row.numbers;
        let label = if last > first { format!("λ{first}–{last}") } else { format!("λ{first}") };
        let (our_label, our_text) = ours.get(k).cloned().unwrap_or_default();
        let _ = writeln!(md, "| {label} | {} | {our_label} | {our_text} |", describe_paper(row));
    }
    let _ = writeln!(md);
}

/// Our eigenvalues as Table 2 rows: the zero ones together, then each real root and each
/// complex pair, labelled with their numbers.
fn grouped_rows(values: &[Eigenvalue]) -> Vec<(String, String)> {
    let zero = values.iter().take_while(|e| e.omega_n() < ZERO_EIGENVALUE).count();
    let mut rows = Vec::new();
    if zero > 0 {
        rows.push((format!("λ1–{zero}"), "0".to_string()));
    }
    let mut k = zero;
    while k < values.len() {
        let e = &values[k];
        let width = if e.value.im == 0.0 { 1 } else { 2 };
        let label = if width == 1 { format!("λ{}", k + 1) } else { format!("λ{}–{}", k + 1, k + 2) };
        rows.push((label, describe(e)));
        k += width;
    }
    rows
}

/// |λ| below which an eigenvalue counts as zero, 1/s.
const ZERO_EIGENVALUE: f64 = 1e-7;

fn describe(e: &Eigenvalue) -> String {
    if e.value.im == 0.0 {
        format!("σ = {:.4}", e.value.re)
    } else {
        format!("ζ = {:.4}, ωₙ = {:.4} Hz", e.zeta(), e.natural_hz())
    }
}

fn describe_paper(row: &Table2Row) -> String {
    match row.real {
        Some(sigma) => format!("σ = {sigma}"),
        None if row.vibration_hz > 0.0 => {
            format!("ζ = {}, ωₙ = {} Hz (vacuum {} Hz)", row.zeta, row.omega_n_hz, row.vibration_hz)
        }
        None => format!("ζ = {}, ωₙ = {} Hz", row.zeta, row.omega_n_hz),
    }
}

/// The paper's Table 2 as points λ = −ζω ± iω√(1−ζ²) (ω = 2π ωₙ) and real roots σ.
fn paper_eigenvalues() -> Vec<(f64, f64)> {
    let mut points = Vec::new();
    for row in paper::TABLE_2 {
        match row.real {
            Some(sigma) => {
                points.extend(std::iter::repeat_n((sigma, 0.0), row.numbers.1 - row.numbers.0 + 1))
            }
            None => {
                let w = std::f64::consts::TAU * row.omega_n_hz;
                let im = w * (1.0 - row.zeta * row.zeta).sqrt();
                points.extend([(-row.zeta * w, im), (-row.zeta * w, -im)]);
            }
        }
    }
    points
}
