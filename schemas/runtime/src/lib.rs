//! What the GTM process binaries (`gtm-plant`, `gtm-controller`, `gtm-bridge`) and the `gtm`
//! command share at start-up and exit: parsing arguments into exit codes, the real-time
//! priority request, progress lines, latency histograms and summary files
//! (docs/runtime.md §1).

use std::fmt;
use std::io::IsTerminal;
use std::path::Path;
use std::process::ExitCode;

use hdrhistogram::Histogram;
use schemas::wire::Quantiles;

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

/// A progress line on stderr: rewritten in place on a terminal, a line of its own otherwise
/// (a log file, a CI job), so that a log holds no carriage returns.
pub fn progress(line: &str) {
    use std::io::Write;
    let mut err = std::io::stderr().lock();
    let _ = if err.is_terminal() { write!(err, "\r{line}") } else { writeln!(err, "{line}") };
    let _ = err.flush();
}

/// A message among progress lines ([`progress`]): on a line of its own either way.
pub fn note(line: &str) {
    if std::io::stderr().is_terminal() {
        eprintln!("\r{line}");
    } else {
        eprintln!("{line}");
    }
}

/// Ends a run of progress lines: the line rewritten in place is closed on a terminal.
pub fn progress_done() {
    if std::io::stderr().is_terminal() {
        eprintln!();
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
