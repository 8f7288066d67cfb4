//! `gtm sim` and scenario files as a user meets them: the shipped scenarios load, bad ones are
//! refused with the file and the field named, and a run writes its log, summary and plots.

use std::path::{Path, PathBuf};
use std::process::Command;

use plant::sim::scenario::Scenario;

fn scenarios_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios")
}

fn scratch_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("gtm-sim-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

#[test]
fn shipped_scenarios_are_valid() {
    let mut names: Vec<String> = std::fs::read_dir(scenarios_dir())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".toml"))
        .collect();
    names.sort();
    assert_eq!(
        names,
        [
            "aileron_doublet.toml",
            "elevator_doublet.toml",
            "flight.toml",
            "gust_encounter.toml",
            "trim_hold.toml"
        ]
    );
    for name in names {
        let s = Scenario::from_file(&scenarios_dir().join(&name)).unwrap_or_else(|e| panic!("{e}"));
        assert!(!s.name.is_empty(), "{name}");
    }
}

#[test]
fn bad_scenarios_name_the_file_and_the_field() {
    let cases = [
        ("duration_s = -1.0", "duration_s", "positive"),
        ("duration_s = 1.0\nspeed = 3", "", "unknown field"),
        ("duration_s = 1.0\n[model]\nn = 13", "model.n", "1 to 12"),
        ("duration_s = 1.0\n[integrator]\nkind = \"euler\"", "", "unknown variant"),
        ("duration_s = 1.0\n[integrator]\nelastic_substeps = 0", "integrator.elastic_substeps", "1 to 64"),
        ("duration_s = 1.0\n[gust]\ngradient_m = 500.0\nstart_s = 1.0", "gust.gradient_m", "9 to 107"),
        ("duration_s = 1.0\n[output]\nlog_rate_hz = 5000.0", "output.log_rate_hz", "coupling rate"),
        ("duration_s = 1.0\n[plant]\nfailsafe_timeout_s = 0.0", "plant.failsafe_timeout_s", "positive"),
        ("duration_s = 1.0\n[plant]\nfailsafe_hold = \"zero\"", "", "unknown variant"),
        ("duration_s = 1.0\n[plant]\ncommand_window_s = 0.001", "plant.command_window_s", "shorter than the coupling period"),
        ("duration_s = 1.0\n[plant]\ncommand_window_s = -0.1", "plant.command_window_s", "positive"),
        ("duration_s = 1.0\n[plant]\npublish_lead_s = 0.02", "plant.publish_lead_s", "0 to 0.01"),
        (
            "duration_s = 1.0\n[integrator]\ncoupling_rate_hz = 4000.0\nrk4_step_s = 0.00005\n[plant]\ncommand_poll_s = 0.0003",
            "plant.command_poll_s",
            "shorter than the coupling period",
        ),
        ("duration_s = 1.0\n[controller]\nanswer_delay_s = 0.5", "controller.answer_delay_s", "0 to 0.1"),
        ("duration_s = 1.0\n[controller]\nstate_poll_s = nan", "controller.state_poll_s", "0 to 0.01"),
        ("duration_s = 1.0\n[controller]\nreduced_modes = 0", "controller.reduced_modes", "1 to 8"),
        ("duration_s = 1.0\n[[setpoint]]\ntime_s = 1.0\nphi_rad = 2.0", "setpoint[0].phi_rad", "must be in"),
        (
            "duration_s = 1.0\n[[setpoint]]\ntime_s = 2.0\n[[setpoint]]\ntime_s = 1.0",
            "setpoint[1].time_s",
            "previous",
        ),
        ("duration_s = 1.0\n[[setpoint]]\ntime_s = 1.0\nramp_s = -1.0", "setpoint[0].ramp_s", "non-negative"),
    ];
    for (text, field, reason) in cases {
        let e = Scenario::from_toml_str(text, "bad.toml").expect_err(text);
        assert_eq!(e.source, "bad.toml");
        assert_eq!(e.field, field, "{e}");
        assert!(e.to_string().contains(reason), "'{e}' should mention '{reason}'");
    }
    let s = Scenario::from_toml_str(
        "duration_s = 1.0\n[[input]]\ncontrol = \"flap\"\nshape = \"step\"\namplitude = 0.1",
        "bad.toml",
    )
    .unwrap();
    let e = s.control_inputs("bad.toml", Path::new(".")).unwrap_err();
    assert_eq!(e.field, "input[0].control");
    let s = Scenario::from_toml_str(
        "duration_s = 1.0\n[[input]]\ncontrol = \"elevator\"\nshape = \"csv\"\namplitude = 1.0\nfile = \"none.csv\"",
        "bad.toml",
    )
    .unwrap();
    assert_eq!(s.control_inputs("bad.toml", Path::new("/nonexistent")).unwrap_err().field, "input[0].file");
}

#[test]
fn sim_writes_log_summary_and_plots() {
    let dir = scratch_dir("run");
    std::fs::write(dir.join("elevator.csv"), "time_s,value\n0.0,0.0\n0.2,1.0\n0.4,0.0\n").unwrap();
    let scenario = dir.join("short.toml");
    std::fs::write(
        &scenario,
        "name = \"short\"\nduration_s = 1.0\n[model]\nn = 2\n[[input]]\ncontrol = \"elevator\"\nshape = \"csv\"\n\
         file = \"elevator.csv\"\nstart_s = 0.2\namplitude = 0.01\n[gust]\ngradient_m = 30.0\nstart_s = 0.3\n\
         [output]\nlog_rate_hz = 100.0\n",
    )
    .unwrap();
    let out = dir.join("out");
    let run = Command::new(env!("CARGO_BIN_EXE_gtm"))
        .args(["sim", "--scenario", scenario.to_str().unwrap(), "--out", out.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    let log = std::fs::read_to_string(out.join("log.csv")).unwrap();
    let header: Vec<&str> = log.lines().next().unwrap().split(',').collect();
    for column in [
        "time_s",
        "altitude_m",
        "theta_rad",
        "alpha_rad",
        "load_factor",
        "elevator_rad",
        "tip_deflection_right_wing_m",
        "root_bending_moment_left_wing_Nm",
        "mode7_amplitude",
    ] {
        assert!(header.contains(&column), "log lacks {column}");
    }
    assert_eq!(log.lines().count(), 1 + 101, "header and 100 Hz rows for 1 s");
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    for key in ["sim_time_s", "wall_time_s", "real_time_factor", "steps"] {
        assert!(summary[key].as_f64().is_some(), "summary lacks {key}");
    }
    assert_eq!(summary["steps"], 1000);
    assert!(std::fs::read_to_string(out.join("time_histories.svg")).unwrap().starts_with("<svg"));
    let elevator = header.iter().position(|c| *c == "elevator_rad").unwrap();
    let values: Vec<f64> =
        log.lines().skip(1).map(|l| l.split(',').nth(elevator).unwrap().parse().unwrap()).collect();
    let trim = values[0];
    assert!((values[40] - (trim + 0.01)).abs() < 1e-12, "the CSV input peaks at 0.4 s");
}

#[test]
fn lockstep_batch_runs_give_identical_logs() {
    let dir = scratch_dir("twice");
    let scenario = dir.join("s.toml");
    std::fs::write(&scenario, "duration_s = 0.5\n[model]\nn = 3\n[turbulence]\nintensity_m_s = 1.0\nseed = 3\n[output]\nplots = false\n").unwrap();
    let logs: Vec<String> = ["a", "b"]
        .iter()
        .map(|name| {
            let out = dir.join(name);
            let run = Command::new(env!("CARGO_BIN_EXE_gtm"))
                .args(["sim", "--scenario", scenario.to_str().unwrap(), "--out", out.to_str().unwrap()])
                .output()
                .unwrap();
            assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
            std::fs::read_to_string(out.join("log.csv")).unwrap()
        })
        .collect();
    assert_eq!(logs[0], logs[1]);
    let out = Command::new(env!("CARGO_BIN_EXE_gtm"))
        .args(["sim", "--scenario", "/nonexistent.toml"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("/nonexistent.toml"));
}
