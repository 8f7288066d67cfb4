//! `gtm modes` as a user runs it: the real binary, its JSON, its plot and its exit codes.

use std::path::PathBuf;
use std::process::{Command, Output};

fn gtm(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_gtm")).args(args).output().expect("gtm runs")
}

fn scratch_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("gtm-cli-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

#[test]
fn json_output_has_all_frequencies_and_mass_properties() {
    let out = gtm(&["modes", "--format", "json", "--n", "3"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("one JSON object");
    let f: Vec<f64> = v["frequencies_hz"].as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect();
    assert_eq!(f.len(), 6 + 12 * 3);
    assert!(f.windows(2).all(|w| w[0] <= w[1]), "ascending");
    assert!(f[..6].iter().all(|x| *x < 1e-3) && f[6] > 5.0, "six rigid modes first: {:?}", &f[..7]);
    assert!((v["mass_kg"].as_f64().unwrap() - 89_461.0).abs() < 1.0);
    assert_eq!(v["cg_m"].as_array().unwrap().len(), 3);
    let inertia = v["inertia_cg_kgm2"].as_array().unwrap();
    assert!(inertia.len() == 3 && inertia.iter().all(|r| r.as_array().unwrap().len() == 3));
    assert_eq!(v["modes"][6]["symmetry"], "sym");
}

#[test]
fn text_output_lists_the_calibrated_modes() {
    let out = gtm(&["modes"]);
    assert!(out.status.success());
    let text = String::from_utf8(out.stdout).unwrap();
    assert!(text.contains("89460.9 kg"), "{text}");
    let mode7 = text.lines().find(|l| l.trim_start().starts_with("7 ")).expect("mode 7 row");
    assert!(
        mode7.contains("6.9600") && mode7.contains("sym") && mode7.contains("fuselage bending"),
        "{mode7}"
    );
}

#[test]
fn plot_is_written_as_svg() {
    let path = scratch_dir("plot").join("modes.svg");
    let out = gtm(&["modes", "--plot", path.to_str().unwrap()]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let svg = std::fs::read_to_string(&path).unwrap();
    assert!(svg.starts_with("<svg") && svg.contains("mode 7") && svg.matches("<polyline").count() >= 40);
}

#[test]
fn bad_inputs_fail_with_a_message_and_an_exit_code() {
    let out = gtm(&["modes", "--n", "13"]);
    assert_eq!(out.status.code(), Some(2), "usage error");
    let out = gtm(&["modes", "--format", "yaml"]);
    assert_eq!(out.status.code(), Some(2));
    let dir = scratch_dir("bad");
    let path = dir.join("bad.json");
    let text = plant::data::GTM_NOTIONAL_JSON.replacen("\"length\": 46.0", "\"length\": -46.0", 1);
    std::fs::write(&path, text).unwrap();
    let out = gtm(&["modes", "--data", path.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("bad.json") && err.contains("fuselage") && err.contains("length"), "{err}");
    let out = gtm(&["modes", "--plot", "/nonexistent-dir/x.svg"]);
    assert_eq!(out.status.code(), Some(1), "unwritable plot path");
}
