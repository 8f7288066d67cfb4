//! Golden logs: `gtm sim`, `gtm fly --lockstep` and the FMU (driven by FMPy) give, byte for
//! byte, the logs recorded in `tests/golden/` for the scenario `tests/golden/scenario.toml`
//! (the FMU: its outputs at fixed 20 ms communication steps through the same elevator doublet,
//! `tests/fmu_check.py record`). Values are written in shortest round-trip form, so equal files
//! mean bit-identical numbers. A refactoring that moves no physics keeps these files; one
//! that changes a result must say so and record them again:
//!
//! ```text
//! GTM_RECORD_GOLDEN=1 cargo test --release -p system-tests --test golden
//! ```
//!
//! The numbers depend on the floating-point path only: the same binary on any x86-64 host
//! with AVX2 and FMA (faer picks its kernels at run time between that and scalar code, never
//! AVX-512 in this build).

use std::path::{Path, PathBuf};
use std::time::Duration;

use system_tests::{exclusive, pack_fmu, prefix, run_tool, scratch_dir, Proc};

fn golden(file: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("golden").join(file)
}

/// `produced` equals the recorded `file`, or is recorded as it when GTM_RECORD_GOLDEN is set.
fn assert_golden(produced: &Path, file: &str) {
    let text = std::fs::read_to_string(produced).unwrap_or_else(|e| panic!("{}: {e}", produced.display()));
    let path = golden(file);
    if std::env::var_os("GTM_RECORD_GOLDEN").is_some() {
        std::fs::write(&path, &text).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        println!("recorded {} ({} lines)", path.display(), text.lines().count());
        return;
    }
    let recorded = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let header = recorded.lines().next().unwrap_or_default();
    for (i, (a, b)) in recorded.lines().zip(text.lines()).enumerate() {
        if a != b {
            let column = a.split(',').zip(b.split(',')).position(|(x, y)| x != y).unwrap_or(0);
            let name = header.split(',').nth(column).unwrap_or("?");
            panic!(
                "{file}: line {} (time {}) differs first in column `{name}`: recorded {}, produced {}",
                i + 1,
                value_at(a, 0),
                value_at(a, column),
                value_at(b, column)
            );
        }
    }
    assert_eq!(recorded.lines().count(), text.lines().count(), "{file}: line counts differ");
    assert!(recorded.lines().count() > 50, "{file}: too short to be a flight");
    println!("{file}: {} lines equal", recorded.lines().count());
}

fn value_at(line: &str, column: usize) -> &str {
    line.split(',').nth(column).unwrap_or("?")
}

fn run_gtm(args: &[&str]) {
    let (status, stderr) = Proc::spawn("gtm", args).finish(Duration::from_secs(300));
    assert!(status.success(), "gtm {}: {status}: {stderr}", args[0]);
}

#[test]
fn gtm_sim_gives_the_recorded_log() {
    let dir = scratch_dir("golden_sim");
    let scenario = golden("scenario.toml");
    run_gtm(&["sim", "--scenario", scenario.to_str().unwrap(), "--out", dir.to_str().unwrap()]);
    assert_golden(&dir.join("log.csv"), "sim_log.csv");
}

#[test]
fn gtm_fly_in_lockstep_gives_the_recorded_logs() {
    let _one_at_a_time = exclusive();
    let dir = scratch_dir("golden_fly");
    let (scenario, p) = (golden("scenario.toml"), prefix("golden_fly"));
    let out = dir.to_str().unwrap();
    run_gtm(&[
        "fly",
        "--lockstep",
        "--scenario",
        scenario.to_str().unwrap(),
        "--out",
        out,
        "--prefix",
        &p,
        "--no-plots",
        "--no-bridge",
    ]);
    assert_golden(&dir.join("log.csv"), "fly_lockstep_log.csv");
    assert_golden(&dir.join("controller.csv"), "fly_lockstep_controller.csv");
}

#[test]
fn the_fmu_gives_the_recorded_outputs() {
    let dir = scratch_dir("golden_fmu");
    for version in ["2", "3"] {
        let fmu = pack_fmu(&dir, version);
        let out = dir.join(format!("fmu{version}.csv"));
        let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("fmu_check.py");
        let args =
            ["python3", script.to_str().unwrap(), "record", fmu.to_str().unwrap(), out.to_str().unwrap()];
        run_tool("fmu_check.py record", &args);
        assert_golden(&out, "fmu_outputs.csv");
    }
}
