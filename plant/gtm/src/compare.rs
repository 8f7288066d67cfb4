//! `gtm compare`: every scenario of a directory flown closed loop (lockstep, through the real
//! processes, as `gtm fly --lockstep`) with each control law, then a table and plots of the
//! figures of merit, and the time-delay margins of MRAC and OCM as Γ and ν vary.
//!
//! Outputs in `--out`: `<scenario>/<law>/` (each flight's logs and summaries),
//! `<scenario>/compare.svg` (the laws against each other), `margins.json`, `compare.json`
//! and `compare.md` (the tables). A flight that diverges is reported with the time it
//! diverged at and its figures up to there; the comparison goes on.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use schemas::config::Law;

use controller::margins::MarginStudy;
use plant::sim::scenario::load_flight;
use schemas::summary::{ControllerSummary, FlightMetrics, PlantSummary};

use super::fly::{read_if_written, read_log, run_fly, FlyArgs};
use super::supervise::{Policy, RestartPolicy};
use super::CliError;
use crate::plot::{curve_panels, Curve, CurvePanel};

/// What `gtm compare` is asked.
#[derive(Clone, Debug)]
pub struct CompareArgs {
    /// Directory of scenario files (`*.toml`).
    pub scenarios: PathBuf,
    /// Output directory.
    pub out: PathBuf,
    /// Laws to fly, in table order.
    pub laws: Vec<Law>,
    /// Write the plots.
    pub plots: bool,
    /// Estimate the time-delay margins.
    pub margins: bool,
    /// iceoryx2 domain prefix of the flights (flight k, law j flies in `<prefix>_<k>_<j>`);
    /// `gtm_cmp_<pid>` when absent.
    pub prefix: Option<String>,
}

/// One flight of the comparison.
#[derive(Clone, Debug)]
struct Run {
    scenario: String,
    law: Law,
    /// `None`: finished; otherwise why not.
    failure: Option<String>,
    diverged_at_s: Option<f64>,
    failsafe_episodes: Option<u64>,
    metrics: Option<FlightMetrics>,
}

/// The scenario files of `dir`, sorted by name.
fn scenario_files(dir: &Path) -> Result<Vec<PathBuf>, CliError> {
    let entries = std::fs::read_dir(dir).map_err(|e| CliError::output(dir.display(), e))?;
    let mut files: Vec<PathBuf> = entries
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .collect();
    files.sort();
    if files.is_empty() {
        return Err(CliError::output(dir.display(), "no scenario files (*.toml)"));
    }
    Ok(files)
}

/// Flies every scenario with every law and writes the comparison; returns the printed table.
pub fn run_compare(args: &CompareArgs) -> Result<String, CliError> {
    if args.laws.is_empty() {
        return Err(CliError::Argument { name: "--laws", reason: "at least one law".into() });
    }
    let files = scenario_files(&args.scenarios)?;
    std::fs::create_dir_all(&args.out).map_err(|e| CliError::output(args.out.display(), e))?;
    let base = args.prefix.clone().unwrap_or_else(|| format!("gtm_cmp_{}", std::process::id()));
    let mut runs = Vec::new();
    for (k, file) in files.iter().enumerate() {
        let name = file.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
        for (j, &law) in args.laws.iter().enumerate() {
            let out = args.out.join(&name).join(law.name());
            let fly = FlyArgs {
                scenario: Some(file.clone()),
                n: None,
                out: out.clone(),
                lockstep: true,
                prefix: Some(format!("{base}_{k}_{j}")),
                plots: false,
                rt_priority: None,
                law: Some(law),
                bridge: None,
                // A law that fails is the finding: flown on in FAILSAFE, not restarted.
                policy: Policy { restart: RestartPolicy::Never, ..Policy::default() },
                link: None,
            };
            let failure = run_fly(&fly).err().map(|e| e.to_string());
            runs.push(collect(&name, law, &out, failure)?);
        }
        if args.plots {
            plot_scenario(&args.out.join(&name), &runs[runs.len() - args.laws.len()..])?;
        }
    }
    let margins = if args.margins { Some(margins()?) } else { None };
    let table = table(&runs, margins.as_ref());
    let json = serde_json::json!({
        "scenarios": args.scenarios.display().to_string(),
        "runs": runs.iter().map(|r| serde_json::json!({
            "scenario": r.scenario,
            "law": r.law.name(),
            "finished": r.failure.is_none(),
            "failure": r.failure,
            "diverged_at_s": r.diverged_at_s,
            "failsafe_episodes": r.failsafe_episodes,
            "metrics": r.metrics,
        })).collect::<Vec<_>>(),
        "margins": margins,
    });
    let path = args.out.join("compare.json");
    std::fs::write(&path, serde_json::to_string_pretty(&json).unwrap_or_default() + "\n")
        .map_err(|e| CliError::output(path.display(), e))?;
    let path = args.out.join("compare.md");
    std::fs::write(&path, &table).map_err(|e| CliError::output(path.display(), e))?;
    Ok(table + &format!("wrote compare.md, compare.json and the flights in {}\n", args.out.display()))
}

/// What one flight left in `out` (a failed flight leaves what it wrote before it stopped:
/// a summary it did not write is `None`; one it wrote must read as its type).
fn collect(scenario: &str, law: Law, out: &Path, failure: Option<String>) -> Result<Run, CliError> {
    let plant: Option<PlantSummary> = read_if_written(&out.join("plant_summary.json"))?;
    let controller: Option<ControllerSummary> = read_if_written(&out.join("controller_summary.json"))?;
    Ok(Run {
        scenario: scenario.to_string(),
        law,
        failure,
        diverged_at_s: plant.as_ref().and_then(|p| p.diverged_at_s),
        failsafe_episodes: plant.as_ref().map(|p| p.failsafe_episodes),
        metrics: controller.map(|c| c.metrics),
    })
}

/// The time-delay margins of the laws on the built-in flight's design
/// (`controller::margins::MarginStudy`).
fn margins() -> Result<MarginStudy, CliError> {
    let (scenario, source, _) = load_flight(None, None).map_err(CliError::Sim)?;
    let (design, _) = controller::process::design_of(&scenario).map_err(|e| CliError::output(&source, e))?;
    MarginStudy::run(&design, &scenario.controller.adaptive).map_err(|e| CliError::output("margin study", e))
}

/// Metrics of a flight that left none: every figure NaN, printed as such.
fn nan_metrics() -> FlightMetrics {
    let n = f64::NAN;
    FlightMetrics {
        duration_s: n,
        pitch_ise: n,
        bank_ise: n,
        pitch_rate_ise: n,
        pitch_peak_error: n,
        bank_peak_error: n,
        control_rate_integral: [n; 4],
        wing_root_moment_peak_nm: n,
        wing_root_moment_rms_nm: n,
        modal_amplitude_rms: n,
        modal_rate_rms: n,
        parameter_norm_peak: n,
        parameter_norm_final: n,
    }
}

/// The markdown tables: figures of merit per scenario and law, then the margins.
fn table(runs: &[Run], margins: Option<&MarginStudy>) -> String {
    let mut t = String::new();
    let _ = writeln!(t, "# Baseline against MRAC and OCM\n");
    let _ = writeln!(
        t,
        "Errors against the reference model (the baseline closed loop on the reduced design model); \
         ∫u̇² of the elevator; wing-root bending moment peak (absolute) and RMS (change from the \
         first sample); RMS of the elastic modal amplitudes' change and of their rates; ‖Θ‖ at \
         the end.\n"
    );
    let _ = writeln!(
        t,
        "| scenario | law | outcome | pitch ISE [rad² s] | vs baseline | peak θ error [°] | bank ISE [rad² s] \
         | ∫δė² [rad²/s] | WRBM peak [MN m] | WRBM RMS [MN m] | modal RMS | modal-rate RMS [1/s] | ‖Θ‖ | failsafe |"
    );
    let _ = writeln!(t, "|---|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|");
    let nan = nan_metrics();
    for r in runs {
        let m = r.metrics.as_ref().unwrap_or(&nan);
        let baseline = runs
            .iter()
            .find(|b| b.scenario == r.scenario && b.law == Law::Baseline)
            .and_then(|b| b.metrics.as_ref())
            .map_or(f64::NAN, |b| b.pitch_ise);
        let outcome = match (&r.failure, r.diverged_at_s) {
            (None, _) => "finished".to_string(),
            (Some(_), Some(t)) => format!("diverged at {t:.2} s"),
            (Some(e), None) => format!("failed: {e}"),
        };
        let _ = writeln!(
            t,
            "| {} | {} | {outcome} | {:.3e} | {:.2} | {:.3} | {:.3e} | {:.3e} | {:.3} | {:.3} | {:.4} | {:.4} | {:.3} | {} |",
            r.scenario,
            r.law.name(),
            m.pitch_ise,
            m.pitch_ise / baseline,
            m.pitch_peak_error.to_degrees(),
            m.bank_ise,
            m.control_rate_integral[2],
            m.wing_root_moment_peak_nm / 1e6,
            m.wing_root_moment_rms_nm / 1e6,
            m.modal_amplitude_rms,
            m.modal_rate_rms,
            m.parameter_norm_final,
            r.failsafe_episodes.map_or("-".to_string(), |n| n.to_string())
        );
    }
    if let Some(margins) = margins {
        let _ = writeln!(
            t,
            "\n## Time-delay margin estimates\n\nOn the linear reduced design model with the elevator \
             effectiveness halved: the largest input delay for which a ±2° pitch doublet stays bounded \
             and its oscillations do not grow (bisection on whole periods; `controller::margins`).\n"
        );
        let _ = writeln!(
            t,
            "| law | Γ | ν | time-delay margin [ms] | pitch ISE against the model, undelayed [rad² s] |"
        );
        let _ = writeln!(t, "|---|---:|---:|---:|---:|");
        for c in &margins.cells {
            let _ = writeln!(
                t,
                "| {} | {} | {} | {:.0} | {:.3e} |",
                c.law,
                c.gamma,
                c.nu,
                c.time_delay_margin_s * 1e3,
                c.undelayed.pitch_model_ise
            );
        }
    }
    t
}

/// One flight's logs for the plots.
struct FlightLogs {
    law: Law,
    controller: Option<plant::sim::Log>,
    plant: Option<plant::sim::Log>,
    diverged: bool,
}

impl FlightLogs {
    fn log(&self, from_controller: bool) -> Option<&plant::sim::Log> {
        if from_controller {
            self.controller.as_ref()
        } else {
            self.plant.as_ref()
        }
    }
}

/// `compare.svg` of one scenario from its `runs`: pitch, bank, elevator, aileron, first
/// elastic mode and right-wing root moment of every law, with the first run's reference model.
fn plot_scenario(dir: &Path, runs: &[Run]) -> Result<(), CliError> {
    let flights: Vec<FlightLogs> = runs
        .iter()
        .map(|r| {
            let d = dir.join(r.law.name());
            FlightLogs {
                law: r.law,
                controller: read_log(&d.join("controller.csv")).ok(),
                plant: read_log(&d.join("log.csv")).ok(),
                diverged: r.diverged_at_s.is_some(),
            }
        })
        .collect();
    let curve = |log: &plant::sim::Log, column: &str, name: String| {
        let t = log.column("time_s")?;
        Some(Curve { name, points: t.into_iter().zip(log.column(column)?).collect() })
    };
    // (title, column, from the controller's log (else the plant's), reference-model column)
    let spec: [(&str, &str, bool, Option<&str>); 6] = [
        ("pitch attitude [rad]", "theta_rad", true, Some("theta_model_rad")),
        ("bank angle [rad]", "phi_rad", true, Some("phi_model_rad")),
        ("elevator [rad]", "elevator_rad", true, None),
        ("aileron [rad]", "aileron_rad", true, None),
        ("first elastic mode amplitude", "mode7_amplitude", false, None),
        ("right wing root bending moment [N m]", "root_bending_moment_right_wing_Nm", false, None),
    ];
    let mut panels = Vec::new();
    for (title, column, from_controller, model) in spec {
        let mut curves: Vec<Curve> = flights
            .iter()
            .filter_map(|f| curve(f.log(from_controller)?, column, f.law.name().into()))
            .collect();
        if let (Some(model), Some(c)) = (model, flights.first().and_then(|f| f.controller.as_ref())) {
            curves.extend(curve(c, model, "reference model".into()));
        }
        let range = finished_range(&flights, column, from_controller);
        panels.push(CurvePanel { title: title.to_string(), x_label: "t [s]", curves, range });
    }
    curve_panels(&panels, 3, &dir.join("compare.svg"))
}

/// The value range of `column` over the flights that did not diverge (so that a diverged one
/// does not flatten the others); `None` when all did.
fn finished_range(flights: &[FlightLogs], column: &str, from_controller: bool) -> Option<(f64, f64)> {
    let values = flights
        .iter()
        .filter(|f| !f.diverged)
        .filter_map(|f| f.log(from_controller)?.column(column))
        .flatten();
    values.fold(None, |range, v| Some(range.map_or((v, v), |(lo, hi): (f64, f64)| (lo.min(v), hi.max(v)))))
}
