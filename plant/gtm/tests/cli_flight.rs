//! `gtm trim`, `gtm linearize` and `gtm report` as a user runs them; the exported matrices
//! are read back by NumPy (installed by .ci/run).

use std::path::PathBuf;
use std::process::{Command, Output};

fn gtm(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_gtm")).args(args).output().expect("gtm runs")
}

fn json(out: &Output) -> serde_json::Value {
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    serde_json::from_slice(&out.stdout).expect("one JSON object")
}

fn scratch_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("gtm-cli-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

#[test]
fn trim_json_has_the_documented_fields() {
    let v = json(&gtm(&["trim", "--format", "json"]));
    for key in ["theta_rad", "thrust_n", "elevator_rad", "aileron_rad", "rudder_rad", "qe", "residual"] {
        assert!(v.get(key).is_some(), "missing {key}");
    }
    assert!((v["theta_rad"].as_f64().unwrap() - 0.0556).abs() < 1e-4);
    assert_eq!(v["qe"].as_array().unwrap().len(), 60);
    let reduced = json(&gtm(&["trim", "--reduced", "--format", "json"]));
    assert_eq!(reduced["qe"].as_array().unwrap().len(), 2);
    let three = json(&gtm(&["trim", "--reduced", "3", "--n", "4", "--format", "json"]));
    assert_eq!(three["qe"].as_array().unwrap().len(), 3);
}

#[test]
fn trim_reports_impossible_conditions() {
    let out = gtm(&["trim", "--mach", "1.5"]);
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("mach"));
    let out = gtm(&["trim", "--altitude-m", "abc"]);
    assert_eq!(out.status.code(), Some(2));
}

#[test]
fn linearize_prints_eigenvalues_and_exports_for_numpy() {
    let dir = scratch_dir("export");
    let v = json(&gtm(&[
        "linearize",
        "--n",
        "2",
        "--constant-density",
        "--format",
        "json",
        "--export",
        dir.to_str().unwrap(),
    ]));
    let eig = v["eigenvalues"].as_array().unwrap();
    assert_eq!(eig.len(), 2 * (6 + 24));
    let zeros = eig.iter().filter(|e| e[0].as_f64().unwrap().hypot(e[1].as_f64().unwrap()) < 1e-7).count();
    assert_eq!(zeros, 4);
    let script = format!(
        "import numpy as np\n\
         a = np.load('{d}/A.npy'); b = np.load('{d}/B.npy'); s = np.load('{d}/states.npy'); i = np.load('{d}/inputs.npy')\n\
         c = np.loadtxt('{d}/A.csv', delimiter=',')\n\
         assert a.shape == (60, 60) and b.shape == (60, 4), (a.shape, b.shape)\n\
         assert np.array_equal(a, c), 'csv and npy agree'\n\
         assert list(s[:6]) == ['X_m', 'Y_m', 'Z_m', 'phi_rad', 'theta_rad', 'psi_rad'], s[:6]\n\
         assert list(i) == ['thrust_N', 'aileron_rad', 'elevator_rad', 'rudder_rad'], i\n\
         ev = np.linalg.eigvals(a)\n\
         print(int(np.sum(np.abs(ev) < 1e-6)), float(np.max(ev.real[np.abs(ev) >= 1e-6])))\n",
        d = dir.display()
    );
    let out =
        Command::new("python3").args(["-c", &script]).output().expect("python3 with numpy (see .ci/run)");
    assert!(out.status.success(), "numpy check failed: {}", String::from_utf8_lossy(&out.stderr));
    let printed = String::from_utf8_lossy(&out.stdout);
    let mut fields = printed.split_whitespace();
    assert_eq!(fields.next(), Some("4"), "numpy sees four zero eigenvalues: {printed}");
    let max_real: f64 = fields.next().unwrap().parse().unwrap();
    assert!(max_real < 0.0, "numpy sees the other eigenvalues stable: {printed}");
}

#[test]
fn report_writes_markdown_and_plots() {
    let dir = scratch_dir("report");
    let out = gtm(&["report", "--out", dir.to_str().unwrap()]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let md = std::fs::read_to_string(dir.join("report.md")).unwrap();
    for part in
        ["Eq. (64)", "Eq. (65)", "Table 2", "Fig. 3", "5326.2", "λ39–40", "eigenvalues.svg", "trim_shape.svg"]
    {
        assert!(md.contains(part), "report lacks '{part}'");
    }
    for svg in ["eigenvalues.svg", "trim_shape.svg", "modes.svg"] {
        let text = std::fs::read_to_string(dir.join(svg)).unwrap();
        assert!(text.starts_with("<svg") && text.len() > 5000, "{svg}");
    }
}
