//! Adaptive control through the real processes: `gtm compare` flies every shipped scenario
//! with the baseline, MRAC and OCM laws (lockstep, plant and controller in their own
//! processes over iceoryx2) and the figures it writes are checked against the claims;
//! and MRAC against OCM at a large adaptation rate.

use std::path::{Path, PathBuf};
use std::time::Duration;

use system_tests::{exclusive, json, number, prefix, scenario, scratch_dir, Proc};

fn shipped_scenarios() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../plant/scenarios/adaptive")
}

/// The run of `law` in `scenario` from compare.json.
fn run<'a>(compare: &'a serde_json::Value, scenario: &str, law: &str) -> &'a serde_json::Value {
    compare["runs"]
        .as_array()
        .and_then(|runs| runs.iter().find(|r| r["scenario"] == scenario && r["law"] == law))
        .unwrap_or_else(|| panic!("no {law} run of {scenario} in compare.json"))
}

#[test]
fn compare_flies_every_scenario_and_ocm_beats_the_baseline_where_it_should() {
    let _one_at_a_time = exclusive();
    let out = scratch_dir("compare");
    let p = prefix("compare");
    let compare = Proc::spawn(
        "gtm",
        &[
            "compare",
            "--scenarios",
            shipped_scenarios().to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--prefix",
            &p,
        ],
    );
    let (status, stderr) = compare.finish(Duration::from_secs(900));
    assert!(status.success(), "gtm compare: {status}: {stderr}");
    let c = json(&out.join("compare.json"));
    let runs = c["runs"].as_array().expect("runs");
    assert_eq!(runs.len(), 7 * 3, "seven scenarios, three laws");
    for r in runs {
        let (s, l) = (r["scenario"].as_str().unwrap(), r["law"].as_str().unwrap());
        assert_eq!(r["finished"], true, "{s} with {l} did not finish: {}", r["failure"]);
        assert_eq!(number(r, &["failsafe_episodes"]), 0.0, "{s} with {l} entered FAILSAFE");
        assert_eq!(number(r, &["metrics", "duration_s"]), 30.0, "{s} with {l}");
        assert!(out.join(s).join("compare.svg").is_file(), "{s}: compare.svg missing");
    }
    let ise = |s: &str, l: &str| number(run(&c, s, l), &["metrics", "pitch_ise"]);
    let (baseline, ocm) = (ise("elevator_half", "baseline"), ise("elevator_half", "ocm"));
    println!("elevator halved: pitch ISE baseline {baseline:.3e}, OCM {ocm:.3e} ({:.2}×)", ocm / baseline);
    assert!(
        ocm <= 0.7 * baseline,
        "OCM cut the pitch ISE by less than 30 %: {ocm:.3e} against {baseline:.3e}"
    );
    // Bounded: the projection keeps every column of Θ within θ_max = 1.5 (4 columns).
    let norm = number(run(&c, "elevator_half", "ocm"), &["metrics", "parameter_norm_peak"]);
    assert!(norm > 0.0 && norm <= 1.5 * 2.0 + 1e-9, "‖Θ‖ peaked at {norm}");
    let (baseline, ocm) = (ise("nominal", "baseline"), ise("nominal", "ocm"));
    println!("nominal: pitch ISE baseline {baseline:.3e}, OCM {ocm:.3e}");
    assert!(
        ocm <= 1.05 * baseline,
        "nominal tracking worse than the baseline's: {ocm:.3e} against {baseline:.3e}"
    );
    // The margin sweep: MRAC loses its delay margin as Γ grows, OCM with ν = 2 keeps one.
    let cells = c["margins"]["cells"].as_array().expect("margin cells");
    let margin = |law: &str, gamma: f64, nu: f64| {
        cells
            .iter()
            .find(|x| x["law"] == law && x["gamma"] == gamma && x["nu"] == nu)
            .map(|x| number(x, &["time_delay_margin_s"]))
            .unwrap_or_else(|| panic!("no {law} Γ {gamma} ν {nu} cell"))
    };
    let (mrac, ocm) = (margin("mrac", 16.0, 0.0), margin("ocm", 16.0, 2.0));
    println!("time-delay margin at Γ = 16: MRAC {mrac:.3} s, OCM (ν = 2) {ocm:.3} s");
    assert!(ocm > mrac + 0.05, "OCM's margin {ocm} s does not exceed MRAC's {mrac} s at Γ = 16");
    assert!(out.join("compare.md").is_file());
}

/// The nominal scenario with `[controller.adaptive] gamma`.
fn with_gamma(dir: &Path, gamma: f64) -> PathBuf {
    let text = std::fs::read_to_string(shipped_scenarios().join("nominal.toml")).expect("nominal.toml");
    let text = text.replacen(
        "reduced_modes = 2\n",
        &format!("reduced_modes = 2\n[controller.adaptive]\ngamma = {gamma}\n"),
        1,
    );
    assert!(text.contains("[controller.adaptive]"), "nominal.toml has no [controller] reduced_modes line");
    scenario(dir, "nominal_large_gamma.toml", &text)
}

#[test]
fn mrac_with_a_large_gamma_excites_the_elastic_modes_more_than_ocm_with_the_same_gamma() {
    let _one_at_a_time = exclusive();
    let dir = scratch_dir("large_gamma");
    let path = with_gamma(&dir, 2.0);
    let mut rms = Vec::new();
    for law in ["mrac", "ocm"] {
        let out = dir.join(law);
        let p = prefix(&format!("gamma_{law}"));
        let fly = Proc::spawn(
            "gtm",
            &[
                "fly",
                "--lockstep",
                "--no-plots",
                "--law",
                law,
                "--prefix",
                &p,
                "--scenario",
                path.to_str().unwrap(),
                "--out",
                out.to_str().unwrap(),
            ],
        );
        let (status, stderr) = fly.finish(Duration::from_secs(300));
        let plant = json(&out.join("plant_summary.json"));
        let controller = json(&out.join("controller_summary.json"));
        let diverged = plant["diverged_at_s"].as_f64();
        // A diverged flight is scored up to its end (its RMS is then astronomical).
        let amplitude = controller["metrics"]["modal_amplitude_rms"].as_f64().unwrap_or(f64::INFINITY);
        println!("Γ = 2, {law}: RMS modal amplitude {amplitude:.4} (diverged at {diverged:?})");
        if law == "ocm" {
            assert!(status.success(), "OCM with Γ = 2: {status}: {stderr}");
            assert_eq!(diverged, None);
        }
        rms.push(amplitude);
    }
    assert!(rms[0] > 1.5 * rms[1], "MRAC {:.4} against OCM {:.4}", rms[0], rms[1]);
}
