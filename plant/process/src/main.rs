//! `gtm-plant`: command line of the plant process (the process itself: `plant_process`).
//!
//! Exit codes: 0 the flight finished (or was stopped by SIGINT/SIGTERM and shut down cleanly),
//! 1 an error (printed, naming the file, field or service), 2 bad arguments.

use std::process::ExitCode;

use clap::Parser;

use plant::sim;
use plant_process::{self as process, Mode, PlantError, PlantRun};

/// The flexible GTM plant process: publishes its state over iceoryx2 and integrates with the
/// commands that answer it.
#[derive(Debug, Parser)]
#[command(name = "gtm-plant", version)]
pub struct PlantArgs {
    /// The arguments every process takes.
    #[command(flatten)]
    pub common: gtm_runtime::CommonArgs,
    /// Model order: shape functions per displacement, 1–12 (the scenario's `[model] n` when
    /// absent).
    #[arg(long)]
    pub n: Option<usize>,
    /// Timing mode.
    #[arg(long, value_enum, default_value = "realtime")]
    pub mode: Mode,
    /// Simulated duration, s (the scenario's when absent).
    #[arg(long)]
    pub duration: Option<f64>,
    /// Real time: run the stepping loop and the elastic thread under SCHED_FIFO at this
    /// priority (1–99; needs root or CAP_SYS_NICE, goes on at normal priority otherwise).
    #[arg(long, value_name = "PRIORITY", value_parser = clap::value_parser!(i32).range(1..=99))]
    pub rt_priority: Option<i32>,
    /// Wait this long for the first command, s (0 to 86400; the scenario's
    /// `[plant] lockstep_timeout_s` when absent): a controller on another host may come late.
    #[arg(long, value_name = "SECONDS")]
    pub first_command_wait: Option<f64>,
}

/// Parses the arguments, runs the plant and reports.
fn main() -> ExitCode {
    gtm_runtime::process_main::<PlantArgs, _>("gtm-plant", run)
}

fn run(args: &PlantArgs) -> Result<(), PlantError> {
    let (scenario, source, base) =
        plant::sim::scenario::load_flight(args.common.scenario.as_deref(), args.n)?;
    let duration_s = match args.duration {
        Some(d) if d.is_finite() && d > 0.0 => d,
        Some(d) => {
            return Err(PlantError::Output(format!("--duration {d}: must be a positive number of seconds")))
        }
        None => scenario.duration_s,
    };
    let first_command_wait = match args.first_command_wait {
        Some(w) if w.is_finite() && (0.0..=86_400.0).contains(&w) => {
            Some(std::time::Duration::from_secs_f64(w))
        }
        Some(w) => return Err(PlantError::Output(format!("--first-command-wait {w}: must be 0 to 86400 s"))),
        None => None,
    };
    let prepared = sim::prepare(scenario, &source, &base)?;
    gtm_runtime::request_priority("gtm-plant", args.rt_priority);
    if let Some(out) = &args.common.out {
        std::fs::create_dir_all(out).map_err(|e| PlantError::Output(format!("{}: {e}", out.display())))?;
    }
    let log = args.common.out.as_ref().map(|out| out.join("log.csv"));
    let report = process::run(&PlantRun {
        prepared: &prepared,
        prefix: &args.common.prefix,
        mode: args.mode,
        duration_s,
        verbose: !args.common.quiet,
        log: log.as_deref(),
        first_command_wait,
    })?;
    if !args.common.quiet {
        process::print_summary(&report, args.mode);
    }
    if let Some(out) = &args.common.out {
        write_outputs(out, &report, args.mode)?;
    }
    match report.diverged_at_s {
        Some(t) => Err(PlantError::Diverged(t)),
        None => Ok(()),
    }
}

fn write_outputs(out: &std::path::Path, report: &process::PlantReport, mode: Mode) -> Result<(), PlantError> {
    gtm_runtime::write_json(&out.join("plant_summary.json"), &process::summary(report, mode))
        .map_err(PlantError::Output)
}
