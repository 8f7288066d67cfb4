//! The FMU of the plant, FMI 2.0 and 3.0, against a third-party importer (FMPy,
//! `tests/fmu_check.py`): `gtm fmu` packs it, `fmpy validate` finds no problem, FMPy's own
//! driver runs it, and an
//! elevator doublet driven through FMPy at variable communication steps gives outputs equal
//! to `gtm sim`'s log of the same scenario within 1e-9 of each output's peak; two instances
//! side by side do not interfere, fmi2Reset starts a flight afresh, and refused calls return
//! fmi2Error with a message through the logger. With the `strip_theory` parameter the FMU flies
//! unsteady strips (docs/model.md §17) as `gtm sim` does.

use std::path::{Path, PathBuf};
use std::time::Duration;

use system_tests::{json, number, pack_fmu, run_tool, scenario, scratch_dir, Proc};

fn script() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("fmu_check.py")
}

/// `gtm sim`'s 1 kHz log of the reference flight, a 0.5° elevator doublet from 1 s (as
/// `fmu_check.py` flies it), with `model` as the scenario's `[model]` table.
fn sim_log(dir: &Path, name: &str, model: &str) -> PathBuf {
    let text = format!(
        r#"name = "FMU reference: elevator doublet"
duration_s = 3.0
[model]
{model}[[input]]
control = "elevator"
shape = "doublet"
start_s = 1.0
duration_s = 1.0
amplitude = 0.008726646
[output]
log_rate_hz = 1000.0
plots = false
"#
    );
    let reference = scenario(dir, &format!("{name}.toml"), &text);
    let out = dir.join(name);
    let sim = Proc::spawn(
        "gtm",
        &["sim", "--scenario", reference.to_str().unwrap(), "--out", out.to_str().unwrap()],
    );
    let (status, stderr) = sim.finish(Duration::from_secs(120));
    assert!(status.success(), "gtm sim: {status}: {stderr}");
    out.join("log.csv")
}

/// The FMI versions packed.
const VERSIONS: [&str; 2] = ["2", "3"];

#[test]
fn fmpy_validates_the_fmu_and_runs_it() {
    let dir = scratch_dir("fmu_validate");
    for version in VERSIONS {
        let fmu = pack_fmu(&dir, version);
        let (f, out) = (fmu.to_str().unwrap(), dir.join(format!("validate{version}.json")));
        run_tool("fmpy validate", &["python3", "-m", "fmpy", "validate", f]);
        run_tool(
            "fmu_check.py validate",
            &["python3", script().to_str().unwrap(), "validate", f, out.to_str().unwrap()],
        );
        let v = json(&out);
        println!("FMI {version}: {v}");
        assert_eq!(v["problems"].as_array().map(Vec::len), Some(0), "FMI {version}: {v}");
        assert_eq!(number(&v, &["rows"]), 501.0);
        assert_eq!(v["finite"], true);
        // Started at trim (θ ≈ 3.19°, docs/model.md §11) and held it.
        let (start, end) = (number(&v, &["theta_start"]), number(&v, &["theta_end"]));
        assert!((start.to_degrees() - 3.19).abs() < 0.05 && (end - start).abs() < 1e-6, "not at trim: {v}");
    }
}

#[test]
fn a_doublet_through_fmpy_equals_the_in_process_simulation() {
    let dir = scratch_dir("fmu_doublet");
    let log = sim_log(&dir, "doublet", "n = 5\n");
    for version in VERSIONS {
        let fmu = pack_fmu(&dir, version);
        let out = dir.join(format!("doublet{version}.json"));
        let check = script();
        let args = [
            check.to_str().unwrap(),
            "doublet",
            fmu.to_str().unwrap(),
            log.to_str().unwrap(),
            out.to_str().unwrap(),
        ];
        run_tool("fmu_check.py doublet", &[&["python3"][..], &args].concat());
        let r = json(&out);
        println!(
            "FMI {version}: {} communication points, {} outputs compared: largest difference {} (single), {} (after reset), {} (side by side) of the output's peak; trim instance drifted {} rad",
            r["communication_points"],
            r["compared_outputs"],
            r["single"],
            r["after_reset"],
            r["side_by_side"],
            r["trim_instance_theta_drift"]
        );
        assert_eq!(r["fmi_version"], format!("{version}.0"));
        assert_eq!(number(&r, &["compared_outputs"]), 41.0, "every log output is compared");
        assert!(number(&r, &["communication_points"]) > 900.0);
        for key in ["single", "after_reset", "side_by_side"] {
            let worst = number(&r, &[key]);
            assert!(
                worst <= 1e-9,
                "FMI {version}, {key}: {worst} of the peak (worst output {})",
                r["single_worst_output"]
            );
        }
        // The instance flown at trim beside the doublet stayed there.
        assert!(number(&r, &["trim_instance_theta_drift"]) < 1e-9, "the trim instance moved: {r}");
        for (call, e) in r["errors"].as_object().expect("errors") {
            assert_eq!(e["refused"], true, "FMI {version}: {call} was not refused: {e}");
            assert_eq!(e["logged"], true, "FMI {version}: {call}: no message through the logger: {e}");
        }
    }
}

#[test]
fn the_fmu_flies_unsteady_strips_as_the_in_process_simulation_does() {
    let dir = scratch_dir("fmu_unsteady");
    let log = sim_log(&dir, "unsteady", "n = 3\nstrip_theory = \"unsteady\"\n");
    for version in VERSIONS {
        let fmu = pack_fmu(&dir, version);
        let out = dir.join(format!("unsteady{version}.json"));
        let check = script();
        let args = [
            check.to_str().unwrap(),
            "strips",
            fmu.to_str().unwrap(),
            "3",
            "unsteady",
            log.to_str().unwrap(),
            out.to_str().unwrap(),
        ];
        run_tool("fmu_check.py strips", &[&["python3"][..], &args].concat());
        let r = json(&out);
        println!(
            "FMI {version}, unsteady strips: largest difference {} of the output's peak ({}); quasi-steady strips differ by {}",
            r["against_reference"], r["worst_output"], r["quasi_steady_against_reference"]
        );
        assert_eq!(r["strip_theory"], "unsteady");
        assert_eq!(number(&r, &["compared_outputs"]), 41.0);
        assert!(number(&r, &["against_reference"]) <= 1e-9, "FMI {version}: {r}");
        assert!(
            number(&r, &["quasi_steady_against_reference"]) > 1e-4,
            "the strip theory had no effect: {r}"
        );
        let e = &r["unknown_theory"];
        assert!(
            e["refused"] == true && e["logged"] == true,
            "FMI {version}: an unknown theory was not refused: {e}"
        );
    }
}
