//! `gtm fly` as a supervisor (docs/runtime.md §9), with real processes: a controller killed,
//! stopped or lost for good mid-flight, in real time and in lockstep; the bridge killed under
//! a pymavlink ground station; the plant killed. Every run is a real `gtm fly` in a domain of
//! its own; the processes are found by their command lines and signalled as a user would.
//!
//! Bounds are loose where the host's scheduling enters; every measured figure is printed.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use schemas::services;
use schemas::wire::PlantState;
use system_tests::{
    assert_domain_gone, assert_rows_1ms_apart, csv_columns, exclusive, json, number, pid_of, pids_of, prefix,
    scenario, scratch_dir, signal, Proc, Watch,
};

/// A flight of `duration` s: trim, then a 15° bank held from 3 s; every step logged; no plots.
fn bank_hold(duration: f64, extra: &str) -> String {
    format!(
        "name = \"bank hold\"\nduration_s = {duration}\n[model]\nn = 5\n[output]\nlog_rate_hz = 1000.0\n\
         plots = false\n{extra}\n[[setpoint]]\ntime_s = 1.0\nramp_s = 2.0\nphi_rad = 0.2618\n"
    )
}

/// A `gtm fly` of scenario `text` in its own domain and directory.
struct Flight {
    fly: Proc,
    prefix: String,
    dir: PathBuf,
}

impl Flight {
    fn start(test: &str, text: &str, extra: &[&str]) -> Self {
        let dir = scratch_dir(test);
        let path = scenario(&dir, "s.toml", text);
        let prefix = prefix(test);
        let (s, d) = (path.to_str().unwrap(), dir.to_str().unwrap());
        let args = [&["fly", "--prefix", &prefix, "--scenario", s, "--out", d][..], extra].concat();
        Self { fly: Proc::spawn("gtm", &args), prefix, dir }
    }

    /// Once the flight reaches `t` s, sends `sig` to its one `exe`; returns the state at `t`.
    fn signal_at(&self, t: f64, exe: &str, sig: i32) -> PlantState {
        let reached = Watch::new(&self.prefix, "supervisor-watch").until(t);
        signal(pid_of(exe, &self.prefix), sig);
        reached
    }

    /// Waits for the end: exit code and stderr.
    fn finish(self) -> (Option<i32>, String, PathBuf, String) {
        let (status, stderr) = self.fly.finish(Duration::from_secs(120));
        (status.code(), stderr, self.dir, self.prefix)
    }
}

fn log_columns(dir: &Path, names: &[&str]) -> Vec<Vec<f64>> {
    csv_columns(&dir.join("log.csv"), names)
}

/// Every step logged, 1 ms apart, `duration` s in all.
fn assert_every_row(dir: &Path, duration: f64) {
    let [time] = <[Vec<f64>; 1]>::try_from(log_columns(dir, &["time_s"])).unwrap();
    assert_eq!(time.len(), (duration * 1e3) as usize + 1, "rows of log.csv");
    assert_rows_1ms_apart(&time);
}

/// The largest difference of pitch and bank between two flights' logs, rad.
fn excursion(dir: &Path, reference: &Path) -> (f64, f64) {
    let names = ["time_s", "theta_rad", "phi_rad"];
    let [time, theta, phi] = <[Vec<f64>; 3]>::try_from(log_columns(dir, &names)).unwrap();
    let [time_ref, theta_ref, phi_ref] = <[Vec<f64>; 3]>::try_from(log_columns(reference, &names)).unwrap();
    assert_eq!(time, time_ref, "the two flights' rows");
    let worst = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max);
    (worst(&theta, &theta_ref), worst(&phi, &phi_ref))
}

/// The same flight without the failure, in lockstep: the reference the episode is judged by.
fn reference_flight(test: &str, text: &str) -> PathBuf {
    let flight = Flight::start(&format!("{test}_ref"), text, &["--no-bridge", "--lockstep"]);
    let (code, stderr, dir, _) = flight.finish();
    assert_eq!(code, Some(0), "the reference flight: {stderr}");
    dir
}

/// The supervision record of `fly_summary.json`.
fn supervision(dir: &Path) -> serde_json::Value {
    json(&dir.join("fly_summary.json"))["supervision"].clone()
}

/// Kills the controller at `kill_at` s of a `duration` s flight and checks the episode: the
/// exit code, every row, FAILSAFE within the timeout and a margin, a new holder within 2 s,
/// the attitude, the summary. Returns the flight's directory and the episode.
fn kill_controller(
    test: &str,
    duration: f64,
    kill_at: f64,
    extra: &str,
    args: &[&str],
) -> (PathBuf, serde_json::Value) {
    let _one_at_a_time = exclusive();
    let flight = Flight::start(test, &bank_hold(duration, extra), &[&["--no-bridge"][..], args].concat());
    let watch = Watch::new(&flight.prefix, "supervisor-watch");
    let before = watch.until(kill_at);
    let pid = pid_of("gtm-controller", &flight.prefix);
    assert_eq!(before.authority_controller, pid as u32, "the controller's id is its pid");
    signal(pid, libc::SIGKILL);
    let killed_at =
        watch.newest(Duration::from_millis(100)).map_or(before.header.sim_time_s, |s| s.header.sim_time_s);
    let lockstep = args.contains(&"--lockstep");
    if !lockstep {
        let (took, holder) =
            watch.new_holder(pid as u32, Duration::from_secs(10)).expect("a new controller took over");
        println!(
            "{test}: controller {} holds authority (epoch {}) {:.2} s after the kill",
            holder.authority_controller,
            holder.authority_epoch,
            took.as_secs_f64()
        );
        assert!(took < Duration::from_secs(2), "the restarted controller took {took:?}");
    }
    drop(watch);
    let (code, stderr, dir, prefix) = flight.finish();
    assert_eq!(code, Some(0), "gtm fly: {stderr}");
    println!("{test}:\n{stderr}");
    assert_every_row(&dir, duration);
    let s = supervision(&dir);
    let episodes = s["episodes"].as_array().expect("episodes");
    assert_eq!(episodes.len(), 1, "{s}");
    let e = episodes[0].clone();
    assert_eq!(e["process"], "gtm-controller");
    assert!(e["what"].as_str().unwrap().contains("SIGKILL"), "{e}");
    assert_eq!(e["restart"]["generation"], 2, "{e}");
    let fs = &e["failsafe"];
    let (start, end) = (number(fs, &["start_s"]), number(fs, &["end_s"]));
    assert!(end - start < 2.0, "FAILSAFE lasted {} s", end - start);
    println!("{test}: killed at t ≈ {killed_at:.3} s; FAILSAFE {start:.3}–{end:.3} s");
    assert!(start >= before.header.sim_time_s, "FAILSAFE before the kill");
    if !lockstep {
        // The plant's timeout is 20 ms; the margin is the host's (a status is 10 Hz).
        assert!(start - killed_at < 0.15, "FAILSAFE {:.3} s after the kill", start - killed_at);
    }
    assert_eq!(number(fs, &["holder", "epoch"]), f64::from(before.authority_epoch + 1));
    // The episode's effect on the attitude: against the same flight without it.
    let (theta, phi) = excursion(&dir, &reference_flight(test, &bank_hold(duration, "")));
    println!(
        "{test}: attitude against the flight without the kill: pitch {:.3}°, bank {:.3}° at most",
        theta.to_degrees(),
        phi.to_degrees()
    );
    assert!(theta < 1f64.to_radians() && phi < 3f64.to_radians(), "attitude excursion");
    assert!(stderr.contains("gtm swap --prefix"), "the swap command is printed: {stderr}");
    assert_domain_gone(&prefix);
    (dir, e)
}

#[test]
fn a_killed_controller_is_restarted_and_the_real_time_flight_completes() {
    let (dir, e) = kill_controller("sup_kill", 15.0, 5.0, "", &[]);
    let restarted = json(&dir.join("controller-2").join("controller_summary.json"));
    assert_eq!(restarted["ending"], "Finished");
    let fly = json(&dir.join("fly_summary.json"));
    assert_eq!(fly["plant"]["authority"]["controller"], e["restart"]["pid"]);
}

/// In lockstep the plant waits for the answer up to its lockstep timeout; a restart within it
/// leaves no FAILSAFE at all. With a timeout shorter than a restart takes (20 ms), the plant
/// enters FAILSAFE, flies on at real-time pace, and the restarted controller takes over.
#[test]
fn a_killed_controller_in_lockstep_waits_out_the_lockstep_timeout_and_the_flight_completes() {
    let (_, e) =
        kill_controller("sup_lockstep", 15.0, 5.0, "[plant]\nlockstep_timeout_s = 0.02", &["--lockstep"]);
    let lasted = number(&e["failsafe"], &["duration_s"]);
    let wall = number(&e["restart"], &["wall_s"]) - number(&e, &["wall_s"]);
    println!("sup_lockstep: FAILSAFE {lasted:.3} s of simulated time; restart {wall:.3} s after the exit");
}

#[test]
fn a_stopped_controller_is_found_hung_killed_after_the_grace_and_restarted() {
    let _one_at_a_time = exclusive();
    let flight = Flight::start("sup_stop", &bank_hold(12.0, ""), &["--no-bridge", "--hang-grace", "0.5"]);
    let watch = Watch::new(&flight.prefix, "supervisor-watch");
    watch.until(4.0);
    let pid = pid_of("gtm-controller", &flight.prefix);
    signal(pid, libc::SIGSTOP);
    let (took, _) =
        watch.new_holder(pid as u32, Duration::from_secs(10)).expect("a new controller took over");
    println!("sup_stop: a new controller holds authority {:.2} s after SIGSTOP", took.as_secs_f64());
    drop(watch);
    let (code, stderr, dir, prefix) = flight.finish();
    println!("sup_stop:\n{stderr}");
    assert_eq!(code, Some(0), "gtm fly: {stderr}");
    assert_every_row(&dir, 12.0);
    let s = supervision(&dir);
    let e = &s["episodes"][0];
    assert_eq!(s["episodes"].as_array().unwrap().len(), 1, "{s}");
    assert!(e["what"].as_str().unwrap().contains("hung"), "{e}");
    assert_eq!(e["restart"]["generation"], 2);
    let lasted = number(&e["failsafe"], &["duration_s"]);
    println!("sup_stop: FAILSAFE lasted {lasted:.3} s (grace 0.5 s)");
    assert!((0.5..3.0).contains(&lasted), "FAILSAFE {lasted} s");
    assert!(pids_of("gtm-controller", &prefix).is_empty(), "the stopped controller is still there");
    assert_domain_gone(&prefix);
}

#[test]
fn without_restarts_the_flight_finishes_in_failsafe_with_exit_code_3() {
    let _one_at_a_time = exclusive();
    let flight =
        Flight::start("sup_never", &bank_hold(10.0, ""), &["--no-bridge", "--controller-restart", "never"]);
    let before = flight.signal_at(4.0, "gtm-controller", libc::SIGKILL);
    let (code, stderr, dir, prefix) = flight.finish();
    println!("sup_never:\n{stderr}");
    assert_eq!(code, Some(3), "gtm fly: {stderr}");
    assert!(stderr.contains("not restarted (restart policy never)"), "{stderr}");
    assert_every_row(&dir, 10.0);
    let s = supervision(&dir);
    assert_eq!(s["ended_in_failsafe"], true);
    assert_eq!(s["episodes"][0]["not_restarted"], "restart policy never");
    assert!(s["episodes"][0]["failsafe"]["end_s"].is_null(), "{s}");
    assert!(number(&s["episodes"][0]["failsafe"], &["start_s"]) >= before.header.sim_time_s);
    assert_domain_gone(&prefix);
}

#[test]
fn a_killed_bridge_is_restarted_and_the_ground_station_sees_heartbeats_again() {
    let _one_at_a_time = exclusive();
    let port =
        std::net::UdpSocket::bind("127.0.0.1:0").and_then(|s| s.local_addr()).expect("a free port").port();
    let dir = scratch_dir("sup_bridge");
    let seen = dir.join("client.json");
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("mavlink_client.py");
    let mut client = Command::new("python3")
        .arg(script)
        .args(["telemetry", "--seconds", "13", "--port", &port.to_string(), "--out", seen.to_str().unwrap()])
        .stdout(Stdio::null())
        .spawn()
        .expect("python3 with pymavlink (installed by .ci/run)");
    let client_started = Instant::now();
    std::thread::sleep(Duration::from_millis(500));
    let flight = Flight::start("sup_bridge", &bank_hold(12.0, ""), &["--gcs", &format!("127.0.0.1:{port}")]);
    flight.signal_at(4.0, "gtm-bridge", libc::SIGKILL);
    let killed = client_started.elapsed().as_secs_f64();
    let (code, stderr, dir, prefix) = flight.finish();
    println!("sup_bridge:\n{stderr}");
    assert_eq!(code, Some(0), "gtm fly: {stderr}");
    assert!(client.wait().expect("client").success(), "the ground station failed");
    let s = supervision(&dir);
    let e = &s["episodes"][0];
    assert_eq!(e["process"], "gtm-bridge", "{s}");
    assert_eq!(e["restart"]["generation"], 2, "{s}");
    let heartbeats: Vec<f64> = json(&seen)["messages"]
        .as_array()
        .expect("messages")
        .iter()
        .filter(|m| m["mavpackettype"] == "HEARTBEAT")
        .map(|m| m["_wall"].as_f64().unwrap())
        .collect();
    let (before, after) = (
        heartbeats.iter().filter(|t| **t < killed).count(),
        heartbeats.iter().filter(|t| **t > killed + 0.5).count(),
    );
    let gap = heartbeats.windows(2).map(|w| w[1] - w[0]).fold(0.0, f64::max);
    println!("sup_bridge: heartbeats {before} before the kill, {after} after it; longest gap {gap:.2} s");
    assert!(before >= 2 && after >= 3, "heartbeats before {before}, after {after}");
    assert_domain_gone(&prefix);
}

#[test]
fn a_killed_plant_ends_the_flight_with_an_error_and_keeps_the_log() {
    let _one_at_a_time = exclusive();
    let flight = Flight::start("sup_plant", &bank_hold(12.0, ""), &[]);
    let before = flight.signal_at(4.0, "gtm-plant", libc::SIGKILL);
    let (code, stderr, dir, prefix) = flight.finish();
    println!("sup_plant:\n{stderr}");
    assert_eq!(code, Some(1), "gtm fly: {stderr}");
    assert!(stderr.contains("gtm-plant: ended with signal 9 (SIGKILL)"), "{stderr}");
    let [time] = <[Vec<f64>; 1]>::try_from(log_columns(&dir, &["time_s"])).unwrap();
    let last = time.last().copied().unwrap_or(0.0);
    println!("sup_plant: killed at t ≥ {:.3} s; the log goes to t = {last:.3} s", before.header.sim_time_s);
    assert!(last >= before.header.sim_time_s - 0.2, "the log stops at {last} s");
    assert_rows_1ms_apart(&time);
    let fly = json(&dir.join("fly_summary.json"));
    assert_eq!(fly["plant_failed"], true);
    assert_eq!(fly["supervision"]["episodes"][0]["process"], "gtm-plant");
    assert!(dir.join("controller_summary.json").is_file(), "the controller's summary is kept");
    assert_domain_gone(&prefix);
}

#[test]
fn killing_gtm_fly_itself_stops_every_process_of_its_flight() {
    let _one_at_a_time = exclusive();
    let flight = Flight::start("sup_self", &bank_hold(30.0, ""), &[]);
    let watch = Watch::new(&flight.prefix, "supervisor-watch");
    watch.until(2.0);
    drop(watch);
    let running = ["gtm-plant", "gtm-controller", "gtm-bridge"].map(|exe| pids_of(exe, &flight.prefix).len());
    assert_eq!(running, [1, 1, 1], "the flight's processes");
    flight.fly.signal(libc::SIGKILL);
    let killed = Instant::now();
    let left = || {
        ["gtm-plant", "gtm-controller", "gtm-bridge"]
            .iter()
            .map(|exe| pids_of(exe, &flight.prefix).len())
            .sum::<usize>()
    };
    while left() > 0 && killed.elapsed() < Duration::from_secs(15) {
        std::thread::sleep(Duration::from_millis(20));
    }
    println!(
        "sup_self: the flight's processes were gone {:.2} s after gtm fly was killed",
        killed.elapsed().as_secs_f64()
    );
    assert_eq!(left(), 0, "processes of the flight still running after gtm fly was killed");
    let _ = services::remove_domain(&flight.prefix);
}
