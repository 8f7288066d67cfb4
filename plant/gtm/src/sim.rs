//! `gtm sim`: runs a scenario in-process and writes log.csv, summary.json and plots.

use std::fmt::Write as _;

use std::path::Path;

use serde_json::json;

use super::CliError;
use plant::sim::scenario::{IntegratorKind, Scenario};
use plant::sim::{prepare, run, Log, Summary};

/// Runs the scenario file and writes its outputs into `out`; returns the printed summary.
pub fn run_sim(scenario_path: &Path, out: &Path) -> Result<String, CliError> {
    let scenario = Scenario::from_file(scenario_path).map_err(|e| CliError::Sim(e.into()))?;
    let source = scenario_path.display().to_string();
    let base = scenario_path.parent().unwrap_or(Path::new("."));
    let prepared = prepare(scenario, &source, base).map_err(CliError::Sim)?;
    let duration_s = prepared.scenario.duration_s;
    let mut bar = gtm_runtime::Progress::new("gtm sim", duration_s, "s");
    let (log, summary) =
        run(&prepared, &mut |fraction| bar.set(fraction * duration_s)).map_err(CliError::Sim)?;
    bar.finish();
    let output = |e: std::io::Error, p: &Path| CliError::Output {
        path: p.display().to_string(),
        reason: e.to_string(),
    };
    std::fs::create_dir_all(out).map_err(|e| output(e, out))?;
    let log_path = out.join("log.csv");
    std::fs::write(&log_path, log.to_csv()).map_err(|e| output(e, &log_path))?;
    let summary_json = summary_json(&prepared, &log, &summary);
    let summary_path = out.join("summary.json");
    std::fs::write(
        &summary_path,
        format!("{}\n", serde_json::to_string_pretty(&summary_json).unwrap_or_default()),
    )
    .map_err(|e| output(e, &summary_path))?;
    if prepared.scenario.output.plots {
        crate::plot::time_histories(&log, &out.join("time_histories.svg"))?;
    }
    Ok(summary_text(&prepared, &log, &summary, out))
}

fn peak(log: &Log, column: &str) -> f64 {
    log.column(column).unwrap_or_default().iter().fold(0.0, |m: f64, v| m.max(v.abs()))
}

fn summary_json(p: &plant::sim::Prepared, log: &Log, s: &Summary) -> serde_json::Value {
    let peaks: serde_json::Map<String, serde_json::Value> = log
        .columns
        .iter()
        .filter(|c| c.starts_with("tip_deflection_") || c.starts_with("root_bending_moment_"))
        .map(|c| (c.clone(), json!(peak(log, c))))
        .collect();
    let load = log.column("load_factor").unwrap_or_default();
    json!({
        "name": p.scenario.name,
        "integrator": s.integrator,
        "n": p.model.options.n_shape,
        "reduced_modes": p.scenario.model.reduced_modes,
        "coupling_rate_hz": p.scenario.integrator.coupling_rate_hz,
        "elastic_substeps": (p.scenario.integrator.kind == IntegratorKind::Multirate).then_some(s.inner_steps),
        "sim_time_s": s.sim_time_s,
        "wall_time_s": s.wall_time_s,
        "real_time_factor": s.real_time_factor(),
        "steps": s.steps,
        "log_rows": log.rows.len(),
        "stiffest_mode_hz": s.stiffest_mode_hz,
        "omega_h_macro_step": s.omega_h.0,
        "omega_h_inner_step": s.omega_h.1,
        "trim": {
            "theta_rad": p.trim.theta_rad,
            "thrust_n": p.trim.controls.thrust_n,
            "elevator_rad": p.trim.controls.elevator_rad,
        },
        "load_factor_min": load.iter().cloned().fold(f64::INFINITY, f64::min),
        "load_factor_max": load.iter().cloned().fold(f64::NEG_INFINITY, f64::max),
        "peaks": peaks,
    })
}

fn summary_text(p: &plant::sim::Prepared, log: &Log, s: &Summary, out: &Path) -> String {
    let mut t = String::new();
    let _ = writeln!(t, "scenario      {}", p.scenario.name);
    let _ =
        writeln!(t, "model         n = {}, {} elastic coordinates", p.model.options.n_shape, p.model.n_e());
    let i = &p.scenario.integrator;
    let detail = match i.kind {
        IntegratorKind::Multirate => {
            format!("{} elastic sub-steps in use ({} asked)", s.inner_steps, i.elastic_substeps)
        }
        IntegratorKind::Rk4 => format!("fixed step {} s", i.rk4_step_s),
        IntegratorKind::Dopri5 => {
            format!("adaptive, tolerances {:e} / {:e}", i.relative_tolerance, i.absolute_tolerance)
        }
    };
    let _ = writeln!(
        t,
        "integrator    {} at {} Hz (controls held over each step), {detail}",
        s.integrator, i.coupling_rate_hz
    );
    let _ = writeln!(
        t,
        "stiffest mode {:.1} Hz: omega*h = {:.3} (macro step), {:.3} (inner step)",
        s.stiffest_mode_hz, s.omega_h.0, s.omega_h.1
    );
    let _ = writeln!(
        t,
        "simulated     {:.3} s in {:.3} s wall: {:.1}x real time, {} steps",
        s.sim_time_s,
        s.wall_time_s,
        s.real_time_factor(),
        s.steps
    );
    let load = log.column("load_factor").unwrap_or_default();
    let (lo, hi) = load.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(*v), b.max(*v)));
    let _ = writeln!(t, "load factor   {lo:.4} .. {hi:.4}");
    for c in log.columns.iter().filter(|c| c.contains("_wing_")) {
        let _ = writeln!(t, "peak |{c}| = {:.4e}", peak(log, c));
    }
    let _ = writeln!(
        t,
        "wrote         {}/log.csv, summary.json{}",
        out.display(),
        if p.scenario.output.plots { ", time_histories.svg" } else { "" }
    );
    t
}
