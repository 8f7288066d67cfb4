//! What the GTM process binaries (`gtm-plant`, `gtm-controller`, `gtm-bridge`) and the `gtm`
//! command share at start-up and exit: parsing arguments into exit codes, the real-time
//! priority request, progress lines, latency histograms and summary files
//! (docs/runtime.md §1).

use std::fmt;
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use hdrhistogram::Histogram;
use schemas::wire::Quantiles;

/// The arguments every process binary takes (`gtm-plant`, `gtm-controller`, `gtm-bridge`),
/// flattened into each one's own.
#[derive(Clone, Debug, clap::Args)]
pub struct CommonArgs {
    /// Flight scenario (TOML): the data set, model, flight condition and the processes'
    /// sections; the built-in 60 s flight when absent.
    #[arg(long)]
    pub scenario: Option<PathBuf>,
    /// iceoryx2 domain: the prefix of every shared-memory resource (the processes of one
    /// flight must agree).
    #[arg(long, default_value = "gtm")]
    pub prefix: String,
    /// Directory for the process's log and summary.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// No progress or messages on stderr but errors.
    #[arg(long)]
    pub quiet: bool,
}

/// The `main` of a process binary: parses the arguments `A` and runs them. Exit codes: 0
/// success, 1 an error (printed after `name`), 2 bad arguments (`--help` and `--version`
/// exit 0).
pub fn process_main<A: clap::Parser, E: fmt::Display>(
    name: &str,
    run: impl FnOnce(&A) -> Result<(), E>,
) -> ExitCode {
    let args = match A::try_parse() {
        Ok(a) => a,
        Err(e) => {
            let _ = e.print();
            return if e.use_stderr() { ExitCode::from(2) } else { ExitCode::SUCCESS };
        }
    };
    match run(&args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("{name}: {e}");
            ExitCode::from(1)
        }
    }
}

/// Asks for SCHED_FIFO at `priority` when one is given (`--rt-priority`); a refusal is a
/// warning after `who`, and the process goes on at normal priority.
pub fn request_priority(who: &str, priority: Option<i32>) {
    if let Some(priority) = priority {
        if let Err(e) = schemas::request_realtime_priority(priority) {
            eprintln!("{who}: {e}; running at normal priority");
        }
    }
}

/// Writes `value` as pretty JSON with a final newline to `path`; the error names the file.
pub fn write_json(path: &Path, value: &impl serde::Serialize) -> Result<(), String> {
    let text = serde_json::to_string_pretty(value).map_err(|e| format!("{}: {e}", path.display()))? + "\n";
    std::fs::write(path, text).map_err(|e| format!("{}: {e}", path.display()))
}

/// Progress of a long run on stderr: a progress bar (indicatif) on a terminal; elsewhere (a
/// log file, a CI job) a plain line at each tenth of the way, so that a log holds no carriage
/// returns or redrawn lines.
pub struct Progress {
    bar: Option<indicatif::ProgressBar>,
    label: String,
    total: f64,
    unit: &'static str,
    next_line: f64,
}

/// Steps of the bar.
const BAR_STEPS: u64 = 1000;

impl Progress {
    /// A run of `total` (in `unit`, e.g. "s" of simulated time) under `label`.
    pub fn new(label: &str, total: f64, unit: &'static str) -> Self {
        let bar = std::io::stderr().is_terminal().then(|| {
            let bar = indicatif::ProgressBar::new(BAR_STEPS);
            if let Ok(style) = indicatif::ProgressStyle::with_template("{prefix} [{bar:40}] {msg}") {
                bar.set_style(style.progress_chars("#>-"));
            }
            bar.set_prefix(label.to_string());
            bar
        });
        Self { bar, label: label.to_string(), total: total.max(f64::MIN_POSITIVE), unit, next_line: 0.0 }
    }

    /// `done` of the total.
    pub fn set(&mut self, done: f64) {
        let (total, unit) = (self.total, self.unit);
        match &self.bar {
            Some(bar) => {
                bar.set_position(((done / total).clamp(0.0, 1.0) * BAR_STEPS as f64) as u64);
                bar.set_message(format!("{done:.1} of {total:.1} {unit}"));
            }
            None if done >= self.next_line => {
                eprintln!("{}: {done:5.1} {unit} of {total:.1} {unit}", self.label);
                while self.next_line <= done {
                    self.next_line += total / 10.0;
                }
            }
            None => {}
        }
    }

    /// A message on a line of its own, above the bar on a terminal.
    pub fn note(&self, line: &str) {
        match &self.bar {
            Some(bar) => bar.suspend(|| eprintln!("{line}")),
            None => eprintln!("{line}"),
        }
    }

    /// Ends the run: the bar is cleared from the terminal.
    pub fn finish(&self) {
        if let Some(bar) = &self.bar {
            bar.finish_and_clear();
        }
    }
}

/// Latencies are recorded from 1 ns to 100 s with 2 significant digits (1 % resolution):
/// reading quantiles walks every bucket, and the status reads six histograms ten times a
/// second inside the real-time loop — with 3 digits that walk took milliseconds.
fn histogram() -> Histogram<u64> {
    Histogram::new_with_bounds(1, 100_000_000_000, 2).expect("constant, valid bounds")
}

/// A latency histogram with its quantiles (hdrhistogram, allocation-free once created).
#[derive(Clone, Debug)]
pub struct Latency(Histogram<u64>);

impl Default for Latency {
    fn default() -> Self {
        Self(histogram())
    }
}

impl Latency {
    /// Records `ns` (saturating at the bounds).
    pub fn record(&mut self, ns: u64) {
        self.0.saturating_record(ns.max(1));
    }

    /// p50, p99, p99.9 in ns (zeros when empty).
    pub fn quantiles(&self) -> Quantiles {
        if self.0.is_empty() {
            return [0; 3];
        }
        [0.5, 0.99, 0.999].map(|q| self.0.value_at_quantile(q))
    }

    /// Samples recorded.
    pub fn len(&self) -> u64 {
        self.0.len()
    }

    /// Whether none was recorded.
    pub fn is_empty(&self) -> bool {
        self.0.is_empty()
    }
}
