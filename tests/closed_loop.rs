//! Closed loop across real processes: `gtm-plant` and `gtm-controller` over iceoryx2 shared
//! memory, each test in its own domain. Timing tests assert quantiles and miss ratios only.

use std::path::{Path, PathBuf};
use std::time::Duration;

use iceoryx2::prelude::*;
use system_tests::{
    bare_loop, doublet_scenario, exclusive, json, number, prefix, scenario, scratch_dir, Proc,
};

struct Flight {
    dir: PathBuf,
    plant: serde_json::Value,
    controller: serde_json::Value,
}

/// Runs the controller and the plant in `mode` on `text`; both must exit 0.
fn fly(test: &str, text: &str, mode: &str) -> Flight {
    let _one_at_a_time = exclusive();
    fly_holding_the_lock(test, text, mode)
}

/// [`fly`] for a caller that holds [`exclusive`] already.
fn fly_holding_the_lock(test: &str, text: &str, mode: &str) -> Flight {
    let dir = scratch_dir(test);
    let path = scenario(&dir, "scenario.toml", text);
    let p = prefix(test);
    let (s, d) = (path.to_str().unwrap(), dir.to_str().unwrap());
    let common = ["--scenario", s, "--prefix", &p, "--out", d, "--quiet"];
    let controller = Proc::spawn("gtm-controller", &[&common[..], &["--reference-wait", "0"]].concat());
    let plant = Proc::spawn("gtm-plant", &[&common[..], &["--mode", mode]].concat());
    let (status, stderr) = plant.finish(Duration::from_secs(300));
    assert!(status.success(), "gtm-plant: {status}: {stderr}");
    let (status, stderr) = controller.finish(Duration::from_secs(20));
    assert!(status.success(), "gtm-controller: {status}: {stderr}");
    let plant = json(&dir.join("plant_summary.json"));
    let controller = json(&dir.join("controller_summary.json"));
    println!("{test}: plant {plant}\n{test}: controller {controller}");
    Flight { dir, plant, controller }
}

fn read(dir: &Path, file: &str) -> Vec<u8> {
    std::fs::read(dir.join(file)).unwrap_or_else(|e| panic!("{file}: {e}"))
}

#[test]
fn lockstep_ten_thousand_steps_lose_and_duplicate_nothing_and_round_trip_under_a_millisecond() {
    let f = fly("lockstep10k", &doublet_scenario(10.0), "lockstep");
    let steps = number(&f.plant, &["steps"]);
    assert_eq!(steps, 10_000.0);
    assert_eq!(number(&f.plant, &["commands_applied"]), steps, "a step went without its answer");
    assert_eq!(number(&f.plant, &["missing_commands"]), 0.0);
    assert_eq!(number(&f.plant, &["failsafe_episodes"]), 0.0);
    for kind in ["duplicate", "stale", "unknown_state", "malformed", "non_finite", "not_authority"] {
        assert_eq!(number(&f.plant, &["rejected", kind]), 0.0, "{kind} commands");
    }
    // Every state, the final one included, was answered exactly once.
    assert_eq!(number(&f.controller, &["commands_sent"]), steps + 1.0);
    assert_eq!(f.controller["ending"], "Finished");
    assert!(number(&f.plant, &["latency_samples"]) >= steps);
    let p99 = number(&f.plant, &["round_trip_us", "p99"]);
    assert!(p99 < 1000.0, "round trip p99 {p99} µs");
    // The plant's own work beside the integrator (the state sample, publishing it, the log row,
    // the statistics) is at most a quarter of the integrator's step, at their medians.
    let overhead = number(&f.plant, &["overhead_ratio"]);
    println!(
        "lockstep: integrator step p50 {} µs, the rest of the step p50 {} µs (ratio {overhead:.3})",
        number(&f.plant, &["integrator_step_us", "p50"]),
        number(&f.plant, &["step_overhead_us", "p50"])
    );
    assert!(overhead < 0.25, "the plant's work beside the integrator is {overhead} of its step");
    // The log's time column advances by exactly one log period: no step lost or repeated.
    let log = String::from_utf8(read(&f.dir, "log.csv")).unwrap();
    let times: Vec<f64> =
        log.lines().skip(1).map(|l| l.split(',').next().unwrap().parse().unwrap()).collect();
    assert_eq!(times.len(), 1001);
    assert!(times.windows(2).all(|w| ((w[1] - w[0]) - 0.01).abs() < 1e-9));
}

/// Real time at 1 kHz for 10 s, against a bare sleep loop run beside it by this test (the
/// host's own floor). Bounds, all host-relative:
/// - the deadline-miss ratio under 1 %, or, when the host itself is noisier, four times what the
///   bare loop misses plus 1 % (after a stall of the host the plant and the controller, two
///   processes, both catch up);
/// - every state answered within its command window, but for a share as small: the answers
///   that missed it are counted;
/// - the publish lateness p99 at most twice the bare loop's wake lateness p99 plus 100 µs (the
///   plant wakes ahead of each deadline and polls to it, so on a quiet host it is far below;
///   when the host stalls its vCPUs, a thread pinned to one waits the stall out where the
///   unpinned bare loop may move: with the loop at 6 % of its periods missed, p99 1.74 ms,
///   the plant's lateness p99 was 2.13 ms);
/// - the controller's own measure of the states' age (its receipt after their deadline) is the
///   plant's publish lateness plus the hop: its median is at least the lateness's, and it
///   equals the age the plant reads from the commands' receipt times.
#[test]
fn real_time_at_one_kilohertz_keeps_every_state_on_its_deadline() {
    let _one_at_a_time = exclusive();
    let beside = std::thread::spawn(|| {
        // The flight starts after the controller's design (well under a second); the loop
        // covers its 10 s.
        std::thread::sleep(Duration::from_millis(500));
        bare_loop(10_000)
    });
    let f = fly_holding_the_lock("realtime", &doublet_scenario(10.0), "realtime");
    let machine = beside.join().expect("the sleep loop");
    let steps = number(&f.plant, &["steps"]);
    assert_eq!(steps, 10_000.0);
    let ratio = number(&f.plant, &["deadline_miss_ratio"]);
    let late = number(&f.plant, &["late_commands"]) / steps;
    let floor = machine.miss_ratio();
    let bound = 0.01f64.max(4.0 * floor + 0.01);
    let q = |v: &serde_json::Value, path: &[&str]| number(v, path);
    let (lateness, age_plant, age_controller, hop) = (
        [q(&f.plant, &["publish_lateness_us", "p50"]), q(&f.plant, &["publish_lateness_us", "p99"])],
        q(&f.plant, &["state_age_us", "p50"]),
        q(&f.controller, &["state_age_us", "p50"]),
        q(&f.plant, &["plant_to_controller_us", "p50"]),
    );
    println!(
        "deadline-miss ratio {ratio:.4}, answers outside the window {late:.4} (bound {bound:.4}; the bare loop beside it missed {floor:.4}, wake lateness p99 {} µs); \
         publish lateness p50 {} µs p99 {} µs; state age at the controller p50 {age_controller} µs (the plant's reading {age_plant} µs; hop {hop} µs); \
         round trip p50 {} µs p99 {} µs",
        machine.lateness_us[1],
        lateness[0],
        lateness[1],
        q(&f.plant, &["round_trip_us", "p50"]),
        q(&f.plant, &["round_trip_us", "p99"]),
    );
    assert!(ratio < bound, "deadline-miss ratio {ratio} against a bound of {bound}");
    assert!(late < bound, "{late} of the answers missed the command window (bound {bound})");
    assert!(
        lateness[1] <= 2.0 * machine.lateness_us[1] + 100.0,
        "publish lateness p99 {} µs against the bare loop's wake lateness p99 {} µs",
        lateness[1],
        machine.lateness_us[1]
    );
    assert!(
        age_controller >= lateness[0],
        "state age {age_controller} µs below the publish lateness {} µs",
        lateness[0]
    );
    assert!(
        (age_controller - age_plant).abs() <= 0.1 * age_controller.max(age_plant) + 2.0,
        "the controller measured a state age of {age_controller} µs, the plant {age_plant} µs"
    );
    let p99 = q(&f.plant, &["round_trip_us", "p99"]);
    assert!(p99 < 2000.0, "round trip p99 {p99} µs");
    let rtf = q(&f.plant, &["real_time_factor"]);
    assert!((rtf - 1.0).abs() < 0.05, "real time ran at {rtf}x");
}

/// A controller that answers after the command window (0.7 ms after each state, the window
/// being 0.5 ms): every answer is counted late, yet the plant integrates on time with the
/// freshest valid command (the previous one, zero-order hold), publishes every state on its
/// deadline and never enters FAILSAFE.
#[test]
fn answers_after_the_window_are_counted_late_and_the_plant_keeps_its_schedule() {
    let _one_at_a_time = exclusive();
    let text = doublet_scenario(3.0) + "[controller]\nanswer_delay_s = 0.0007\n";
    let beside = std::thread::spawn(|| {
        std::thread::sleep(Duration::from_millis(500));
        bare_loop(3_000)
    });
    let f = fly_holding_the_lock("late_answers", &text, "realtime");
    let machine = beside.join().expect("the sleep loop");
    let steps = number(&f.plant, &["steps"]);
    assert_eq!(steps, 3000.0);
    let late = number(&f.plant, &["late_commands"]);
    let lateness = number(&f.plant, &["publish_lateness_us", "p50"]);
    println!(
        "{late} of {steps} answers late; publish lateness p50 {lateness} µs, p99 {} µs; round trip p50 {} µs; failsafe episodes {}",
        number(&f.plant, &["publish_lateness_us", "p99"]),
        number(&f.plant, &["round_trip_us", "p50"]),
        number(&f.plant, &["failsafe_episodes"])
    );
    assert!(late >= 0.95 * steps, "only {late} of {steps} answers counted late");
    assert_eq!(
        number(&f.plant, &["failsafe_episodes"]),
        0.0,
        "the held command is within the failsafe timeout"
    );
    assert_eq!(number(&f.plant, &["commands_applied"]), steps, "every step applied the freshest command");
    assert!(number(&f.plant, &["round_trip_us", "p50"]) >= 700.0, "the delay was not applied");
    // On its deadline: the late answers do not delay the states.
    assert!(lateness < 100.0, "publish lateness p50 {lateness} µs");
    // Steps that overran their period, against what the host allowed a bare sleep loop beside
    // the flight (a loaded host misses in both).
    let (overruns, floor) = (number(&f.plant, &["overruns"]), machine.miss_ratio());
    let bound = 0.05 + 4.0 * floor;
    println!("{overruns} of {steps} steps overran (bound {bound:.4} of them; the bare loop beside missed {floor:.4})");
    assert!(overruns < bound * steps, "{overruns} of {steps} steps overran, bound {bound:.4}");
}

#[test]
fn two_lockstep_runs_give_bit_identical_logs() {
    let text = doublet_scenario(3.0);
    let a = fly("determinism_a", &text, "lockstep");
    let b = fly("determinism_b", &text, "lockstep");
    assert_eq!(read(&a.dir, "log.csv"), read(&b.dir, "log.csv"), "plant logs differ");
    assert_eq!(read(&a.dir, "controller.csv"), read(&b.dir, "controller.csv"), "controller logs differ");
    // And the doublet did move the aircraft (the comparison is not between two constants).
    let log = String::from_utf8(read(&a.dir, "log.csv")).unwrap();
    let theta: Vec<f64> =
        log.lines().skip(1).map(|l| l.split(',').nth(5).unwrap().parse().unwrap()).collect();
    let spread = theta.iter().cloned().fold(f64::NEG_INFINITY, f64::max)
        - theta.iter().cloned().fold(f64::INFINITY, f64::min);
    assert!(spread > 1e-4, "pitch moved only {spread} rad");
}

/// Unsteady strips (docs/model.md §17) in the plant process: the lag states ride in its state
/// and the apparent mass in its integrator; the closed loop in lockstep stays bit-identical
/// run to run, and the flight differs from the quasi-steady one.
#[test]
fn the_plant_process_flies_unsteady_strips_in_lockstep_deterministically() {
    let quasi_steady = doublet_scenario(2.0);
    let text = quasi_steady.replace("n = 5\n", "n = 5\nstrip_theory = \"unsteady\"\n");
    let a = fly("unsteady_a", &text, "lockstep");
    let b = fly("unsteady_b", &text, "lockstep");
    let qs = fly("unsteady_qs", &quasi_steady, "lockstep");
    assert_eq!(a.plant["strip_theory"], "unsteady", "{}", a.plant);
    assert_eq!(qs.plant["strip_theory"], "quasi_steady", "{}", qs.plant);
    // 2 N = 132 and two lag states on each of the 196 strips.
    assert_eq!((number(&a.plant, &["states"]), number(&qs.plant, &["states"])), (524.0, 132.0));
    assert_eq!(number(&a.plant, &["missing_commands"]), 0.0, "{}", a.plant);
    assert_eq!(number(&a.plant, &["steps"]), 2000.0);
    assert_eq!(read(&a.dir, "log.csv"), read(&b.dir, "log.csv"), "plant logs differ");
    assert_eq!(read(&a.dir, "controller.csv"), read(&b.dir, "controller.csv"), "controller logs differ");
    assert_ne!(read(&a.dir, "log.csv"), read(&qs.dir, "log.csv"), "the strip theory changed nothing");
}

/// The command payload of an older schema: same size and alignment, another version.
#[derive(Clone, Copy, Debug, ZeroCopySend)]
#[type_name("gtm.Command.v0")]
#[repr(C)]
struct OldCommand {
    words: [u64; core::mem::size_of::<schemas::wire::Command>() / 8],
}

#[test]
fn a_schema_version_mismatch_between_processes_is_a_clear_error_at_connect() {
    let _one_at_a_time = exclusive();
    let p = prefix("schema");
    let node = schemas::services::node(&p, "old-controller").unwrap();
    let name = ServiceName::new(schemas::services::COMMAND).unwrap();
    let _old = node.service_builder(&name).publish_subscribe::<OldCommand>().open_or_create().unwrap();
    let dir = scratch_dir("schema");
    let path = scenario(&dir, "scenario.toml", &doublet_scenario(1.0));
    let plant = Proc::spawn(
        "gtm-plant",
        &["--scenario", path.to_str().unwrap(), "--prefix", &p, "--mode", "lockstep", "--quiet"],
    );
    let (status, stderr) = plant.finish(Duration::from_secs(60));
    assert_eq!(status.code(), Some(1), "{stderr}");
    assert!(stderr.contains("incompatible schema") && stderr.contains("gtm.Command.v2"), "{stderr}");
    assert!(stderr.contains(schemas::services::COMMAND), "{stderr}");
}

#[test]
fn gtm_fly_flies_a_scenario_with_setpoints_and_writes_its_summary_and_plots() {
    let _one_at_a_time = exclusive();
    let dir = scratch_dir("fly");
    let text = format!(
        "{}\n[[setpoint]]\ntime_s = 0.5\ntheta_rad = 0.0730\n[[setpoint]]\ntime_s = 1.5\nramp_s = 0.5\nphi_rad = 0.1\n",
        doublet_scenario(3.0)
    );
    let path = scenario(&dir, "scenario.toml", &text);
    let out = dir.join("out");
    let fly = Proc::spawn(
        "gtm",
        &["fly", "--lockstep", "--scenario", path.to_str().unwrap(), "--out", out.to_str().unwrap()],
    );
    let (status, stderr) = fly.finish(Duration::from_secs(120));
    assert!(status.success(), "gtm fly: {status}: {stderr}");
    let summary = json(&out.join("fly_summary.json"));
    assert_eq!(number(&summary, &["plant", "steps"]), 3000.0);
    assert_eq!(number(&summary, &["plant", "missing_commands"]), 0.0);
    assert_eq!(number(&summary, &["controller", "profiles"]), 1.0, "the reference profile did not arrive");
    // The MAVLink bridge ran beside the flight and sent its telemetry: ATTITUDE at 50 Hz of
    // simulated time (reading every 2 ms, it sees every state of a lockstep flight up to 16x
    // real time: 32 queued).
    assert!(
        number(&summary, &["bridge", "sent", "ATTITUDE"]) >= 0.9 * 50.0 * 3.0,
        "the bridge sent too little: {}",
        summary["bridge"]
    );
    // The pitch setpoint was tracked: within 0.5° of +1° above trim by the end.
    let log = String::from_utf8(read(&out, "controller.csv")).unwrap();
    let last: Vec<f64> = log.lines().last().unwrap().split(',').map(|v| v.parse().unwrap()).collect();
    let (theta_ref, theta) = (last[1], last[6]);
    assert!((theta - theta_ref).abs() < 0.5f64.to_radians(), "θ {theta} against θ_ref {theta_ref}");
    for file in ["log.csv", "controller.csv", "plant_summary.json", "time_histories.svg", "tracking.svg"] {
        assert!(out.join(file).is_file(), "{file} missing");
    }
}

#[test]
fn sigterm_stops_the_plant_cleanly_with_its_summary() {
    let _one_at_a_time = exclusive();
    let dir = scratch_dir("sigterm");
    let path = scenario(&dir, "scenario.toml", &doublet_scenario(600.0));
    let p = prefix("sigterm");
    let (s, d) = (path.to_str().unwrap(), dir.to_str().unwrap());
    let common = ["--scenario", s, "--prefix", &p, "--out", d, "--quiet"];
    let controller = Proc::spawn("gtm-controller", &[&common[..], &["--reference-wait", "0"]].concat());
    let plant = Proc::spawn("gtm-plant", &[&common[..], &["--mode", "realtime"]].concat());
    std::thread::sleep(Duration::from_secs(3));
    plant.signal(libc::SIGTERM);
    let (status, stderr) = plant.finish(Duration::from_secs(20));
    assert!(status.success(), "gtm-plant after SIGTERM: {status}: {stderr}");
    let summary = json(&dir.join("plant_summary.json"));
    assert_eq!(summary["interrupted"], true);
    assert!(number(&summary, &["steps"]) > 100.0);
    // The controller saw the end of the flight and stopped by itself.
    let (status, stderr) = controller.finish(Duration::from_secs(20));
    assert!(status.success(), "gtm-controller: {status}: {stderr}");
    assert_eq!(json(&dir.join("controller_summary.json"))["ending"], "Finished");
}

#[test]
fn an_invalid_reference_profile_is_counted_and_dropped_and_a_valid_one_is_used() {
    use schemas::wire::{ReferenceProfile, SampleHeader, SetpointPoint};
    let _one_at_a_time = exclusive();
    let dir = scratch_dir("profiles");
    let path = scenario(&dir, "scenario.toml", &doublet_scenario(2.0));
    let p = prefix("profiles");
    let node = schemas::services::node(&p, "test-reference").unwrap();
    let reference = schemas::services::reference_sender(&node).unwrap();
    let point = |theta: f64| SetpointPoint {
        time_s: 0.0,
        ramp_s: 0.0,
        theta_rad: theta,
        phi_rad: 0.0,
        airspeed_m_s: 242.5,
        altitude_m: 9144.0,
    };
    let mut bad = ReferenceProfile { n_points: 1, ..ReferenceProfile::default() };
    bad.header = SampleHeader { sequence: 1, sent_ns: schemas::monotonic_ns(), sim_time_s: 0.0 };
    bad.points[0] = point(f64::NAN);
    let mut good = bad;
    good.points[0] = point(0.0556);
    let (s, d) = (path.to_str().unwrap(), dir.to_str().unwrap());
    let common = ["--scenario", s, "--prefix", &p, "--out", d, "--quiet"];
    let controller = Proc::spawn("gtm-controller", &[&common[..], &["--reference-wait", "10"]].concat());
    // The bad profile until the waiting controller is connected (a send then reaches it), then
    // the good one; it must drop the bad ones and fly the good one.
    let connected = std::time::Instant::now() + Duration::from_secs(30);
    while reference.send(&bad).unwrap() == 0 {
        assert!(std::time::Instant::now() < connected, "the controller never subscribed");
        std::thread::sleep(Duration::from_millis(20));
        bad.header.sequence += 1;
    }
    good.header.sequence = bad.header.sequence + 1;
    reference.send(&good).unwrap();
    let plant = Proc::spawn("gtm-plant", &[&common[..], &["--mode", "lockstep"]].concat());
    let (status, stderr) = plant.finish(Duration::from_secs(120));
    assert!(status.success(), "gtm-plant: {status}: {stderr}");
    let (status, stderr) = controller.finish(Duration::from_secs(20));
    assert!(status.success(), "gtm-controller: {status}: {stderr}");
    let summary = json(&dir.join("controller_summary.json"));
    assert!(number(&summary, &["bad_profiles"]) >= 1.0, "{summary}");
    assert_eq!(number(&summary, &["profiles"]), 1.0, "{summary}");
    assert_eq!(number(&summary, &["law_errors"]), 0.0);
}

#[test]
fn a_bridge_that_cannot_start_loses_the_ground_station_not_the_flight() {
    let _one_at_a_time = exclusive();
    let dir = scratch_dir("bridge_down");
    // Hold the bridge's port so that it cannot bind.
    let busy = std::net::UdpSocket::bind("127.0.0.1:0").expect("a port");
    let port = busy.local_addr().expect("its address").port();
    let text = format!("{}[bridge]\nbind = \"127.0.0.1:{port}\"\n", doublet_scenario(1.0));
    let path = scenario(&dir, "scenario.toml", &text);
    let out = dir.join("out");
    let p = prefix("bridge_down");
    let fly = Proc::spawn(
        "gtm",
        &[
            "fly",
            "--lockstep",
            "--no-plots",
            "--prefix",
            &p,
            "--scenario",
            path.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ],
    );
    let (status, stderr) = fly.finish(Duration::from_secs(120));
    assert!(status.success(), "gtm fly: {status}: {stderr}");
    assert!(stderr.contains("Address already in use") && stderr.contains("went on without it"), "{stderr}");
    let summary = json(&out.join("fly_summary.json"));
    assert_eq!(number(&summary, &["plant", "steps"]), 1000.0);
    assert!(summary["bridge"].is_null());
    drop(busy);
}
