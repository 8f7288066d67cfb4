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

/// `gtm flutter` as a user runs it: its JSON agrees with the library's sweep, its diagrams
/// are written, bad speeds exit 2 and a bad density exits 1 with the reason.
#[test]
fn flutter_reports_the_crossing_the_divergence_and_draws_the_diagrams() {
    let dir = scratch_dir("flutter");
    let svg = dir.join("vg.svg");
    let out = gtm(&["flutter", "--format", "json", "--speeds", "20:120:5", "--plot", svg.to_str().unwrap()]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("one JSON object");
    let model = plant::Model::build(
        plant::sample::goland(),
        plant::ModelOptions { support: plant::Support::Clamped, ..plant::ModelOptions::with_n(6) },
    )
    .unwrap();
    let request = plant::flutter::FlutterRequest::every(1.225, 20.0, 120.0, 5.0);
    let library = plant::flutter::flutter_sweep(&model, &request).unwrap().flutter().unwrap();
    let speed = v["flutter"]["speed_m_s"].as_f64().expect("a flutter speed");
    assert!((speed / library.speed_m_s - 1.0).abs() < 1e-12, "{speed} against {}", library.speed_m_s);
    assert_eq!(v["flutter"]["vacuum_mode"].as_u64(), Some(2));
    assert_eq!(v["branches"].as_array().map(Vec::len), Some(12));
    assert!(
        v["divergence_speed_m_s"].as_f64().is_some_and(|d| (d - 252.4).abs() < 0.5),
        "{}",
        v["divergence_speed_m_s"]
    );
    assert!(std::fs::read_to_string(&svg).unwrap().contains("V [m/s]"));
    let text = gtm(&["flutter", "--wing", "hale"]);
    assert!(
        String::from_utf8_lossy(&text.stdout).contains("divergence   37.15"),
        "{}",
        String::from_utf8_lossy(&text.stdout)
    );
    assert_eq!(gtm(&["flutter", "--speeds", "1:2"]).status.code(), Some(2));
    let high = gtm(&["flutter", "--format", "json", "--altitude-m", "9144", "--speeds", "50:200:10"]);
    let v: serde_json::Value = serde_json::from_slice(&high.stdout).expect("one JSON object");
    let rho = plant::atmosphere::isa(9144.0).density_kg_m3;
    assert!((v["density_kg_m3"].as_f64().unwrap() / rho - 1.0).abs() < 1e-12, "{}", v["density_kg_m3"]);
    assert_eq!(gtm(&["flutter", "--altitude-m", "30000"]).status.code(), Some(1));
    assert_eq!(gtm(&["flutter", "--altitude-m", "0", "--density", "1"]).status.code(), Some(2));
    let bad = gtm(&["flutter", "--density=-1"]);
    assert_eq!(bad.status.code(), Some(1));
    assert!(
        String::from_utf8_lossy(&bad.stderr).contains("density"),
        "{}",
        String::from_utf8_lossy(&bad.stderr)
    );
}

/// `gtm flutter`'s other sweeps as a user runs them: each strip theory gives its own flutter
/// point, a sweep over dynamic pressure finds the speed sweep's crossing, the free GTM is swept
/// about its trim, and a density for the trimmed GTM is refused naming the flag.
#[test]
fn flutter_sweeps_each_strip_theory_dynamic_pressure_and_the_trimmed_gtm() {
    let json = |args: &[&str]| -> serde_json::Value {
        let out = gtm(&[&["flutter", "--format", "json"][..], args].concat());
        assert!(out.status.success(), "{args:?}: {}", String::from_utf8_lossy(&out.stderr));
        serde_json::from_slice(&out.stdout).expect("one JSON object")
    };
    // Goland at n = 3: Jones' states, the four-state fit (docs/model.md §17).
    for (strips, speed, frequency) in
        [("unsteady", 137.435, 69.364), ("unsteady-four-state", 137.090, 70.059)]
    {
        let v = json(&["--strips", strips, "--n", "3", "--speeds", "100:160:10"]);
        assert_eq!(v["aerodynamics"], strips.replace('-', "_"));
        let f = &v["flutter"];
        let (s, w) = (f["speed_m_s"].as_f64().unwrap(), f["frequency_rad_s"].as_f64().unwrap());
        assert!((s - speed).abs() < 0.01 && (w - frequency).abs() < 0.01, "{strips}: {f}");
    }
    // q = ρV²/2 from 2 to 8 kPa brackets the quasi-steady crossing at 90.89 m/s (5.06 kPa).
    let by_pressure = json(&["--pressures", "2000:8000:500"]);
    let by_speed = json(&["--speeds", "60:120:5"]);
    let speed = |v: &serde_json::Value| v["flutter"]["speed_m_s"].as_f64().expect("a crossing");
    assert!((speed(&by_pressure) / speed(&by_speed) - 1.0).abs() < 1e-5, "{by_pressure}");
    let gtm_sweep = json(&["--wing", "gtm", "--n", "2", "--speeds", "150:290:70"]);
    assert!(gtm_sweep["support"].as_str().unwrap().contains("trimmed in level flight at 9144 m"));
    assert!(gtm_sweep["flutter"].is_null() && gtm_sweep["unstable_at_lowest_speed"] == serde_json::json!([]));
    assert!(
        gtm_sweep["divergence_speed_m_s"].as_f64().is_some_and(|d| d > 290.0),
        "{}",
        gtm_sweep["divergence_speed_m_s"]
    );
    let refused = gtm(&["flutter", "--wing", "gtm", "--density", "1"]);
    assert_eq!(refused.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&refused.stderr).contains("--density"));
    assert_eq!(gtm(&["flutter", "--speeds", "1:2:1", "--pressures", "1:2:1"]).status.code(), Some(2));
    assert_eq!(gtm(&["flutter", "--strips", "theodorsen"]).status.code(), Some(2));
}
