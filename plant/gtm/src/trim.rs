//! `gtm trim`: steady level flight of the full or reduced model.

use std::fmt::Write as _;

use serde_json::json;

use super::flight::{build_model, trim, FlightArgs};
use super::CliError;
use plant::dynamics::{outputs, Environment, Scratch};

/// Runs the command; returns what it prints.
pub fn run_trim(args: &FlightArgs, json_output: bool) -> Result<String, CliError> {
    let model = build_model(args)?;
    let t = trim(&model, args)?;
    let env = Environment::default();
    let out = outputs(&model, &t.state, &t.controls, &env, 0.0, &mut Scratch::new(&model))?;
    if json_output {
        let value = json!({
            "data": model.data.name,
            "n": model.options.n_shape,
            "reduced_modes": args.reduced,
            "mach": args.mach,
            "altitude_m": args.altitude_m,
            "airspeed_m_s": t.airspeed_m_s,
            "theta_rad": t.theta_rad,
            "alpha_rad": out.alpha_rad,
            "thrust_n": t.controls.thrust_n,
            "elevator_rad": t.controls.elevator_rad,
            "aileron_rad": t.controls.aileron_rad,
            "rudder_rad": t.controls.rudder_rad,
            "qe": t.q_e.as_slice(),
            "residual": t.residual,
            "weight_n": t.weight_n,
            "iterations": t.iterations,
            "load_factor": out.load_factor,
            "tip_deflection_m": out.tip_deflection_m.iter().map(|(c, v)| json!({"component": c, "value": v})).collect::<Vec<_>>(),
            "root_bending_moment_nm": out.root_bending_moment_nm.iter().map(|(c, v)| json!({"component": c, "value": v})).collect::<Vec<_>>(),
        });
        return Ok(format!("{}\n", serde_json::to_string_pretty(&value).unwrap_or_default()));
    }
    let mut s = String::new();
    let kind = match args.reduced {
        Some(m) => format!("reduced model, {m} elastic modes"),
        None => format!("full model, n = {}", model.options.n_shape),
    };
    let _ = writeln!(s, "trim in steady level flight: Mach {} at {} m ({kind})", args.mach, args.altitude_m);
    let _ = writeln!(s, "airspeed      {:.3} m/s", t.airspeed_m_s);
    let _ = writeln!(s, "theta         {:.6} rad", t.theta_rad);
    let _ = writeln!(s, "thrust F_e    {:.2} N", t.controls.thrust_n);
    let _ = writeln!(s, "elevator      {:.6} rad", t.controls.elevator_rad);
    let _ = writeln!(
        s,
        "aileron       {:.6} rad   rudder {:.6} rad",
        t.controls.aileron_rad, t.controls.rudder_rad
    );
    let _ = writeln!(s, "load factor   {:.6}", out.load_factor);
    for ((c, w), (_, m)) in out.tip_deflection_m.iter().zip(&out.root_bending_moment_nm) {
        let _ = writeln!(s, "  {c:<20} tip deflection {w:>10.5} m   root bending moment {m:>12.1} N m");
    }
    let _ = writeln!(
        s,
        "residual      {:.3e} (max |generalized force|, SI; weight {:.1} N), {} Newton iterations",
        t.residual, t.weight_n, t.iterations
    );
    Ok(s)
}
