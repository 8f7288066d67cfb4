//! The MAVLink bridge against a third-party client (pymavlink, `tests/mavlink_client.py`):
//! real iceoryx2 processes (plant, controller, bridge) and real UDP sockets on loopback.
//!
//! - the heartbeat and the telemetry arrive at their configured rates, with values that
//!   match the plant's log at the same time stamp;
//! - a change-altitude command is acknowledged and the controller climbs to the new altitude;
//!   an unsupported command is answered UNSUPPORTED;
//! - with a signing key, unsigned and wrongly signed commands are refused and counted, a
//!   correctly signed one is accepted;
//! - random datagrams, truncated and corrupted frames are counted and dropped, and the bridge
//!   keeps serving;
//! - a ground station's connect requests (QGroundControl's sequence, the legacy requests,
//!   message intervals, COMMAND_INT, a command no dialect knows) are each answered once, at
//!   once, and what the answers and the new streams say is true of the flight.

use std::collections::HashMap;
use std::net::UdpSocket;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

use system_tests::{exclusive, json, number, prefix, scenario, scratch_dir, Proc};

/// The client script beside this file.
fn client_script() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("mavlink_client.py")
}

/// A free UDP port on loopback for the client to listen on.
fn free_port() -> u16 {
    UdpSocket::bind("127.0.0.1:0").and_then(|s| s.local_addr()).map(|a| a.port()).expect("a free port")
}

/// A trimmed flight of `duration` s with the plant's log at every step.
fn flight(duration: f64, extra: &str) -> String {
    format!(
        r#"name = "mavlink"
duration_s = {duration}
[model]
n = 5
[output]
log_rate_hz = 1000.0
plots = false
[controller]
law = "baseline"
[bridge.rates]
attitude_hz = 50.0
global_position_int_hz = 10.0
vfr_hud_hz = 5.0
named_value_float_hz = 2.0
{extra}"#
    )
}

/// A flight with the bridge and the client: the client's JSON and the flight's directory.
struct Run {
    client: serde_json::Value,
    bridge: serde_json::Value,
    dir: PathBuf,
}

fn fly_with_client(test: &str, text: &str, mode: &str, client_args: &[&str], bridge_args: &[&str]) -> Run {
    let dir = scratch_dir(test);
    let path = scenario(&dir, "scenario.toml", text);
    let p = prefix(test);
    let port = free_port();
    let gcs = format!("127.0.0.1:{port}");
    let out = dir.join("client.json");
    let mut client = Command::new("python3")
        .arg(client_script())
        .args(client_args)
        .args(["--port", &port.to_string(), "--out", out.to_str().unwrap()])
        .spawn()
        .expect("python3 with pymavlink (installed by .ci/run)");
    // The processes start once the client listens (importing pymavlink takes a while).
    let ready = dir.join("client.json.ready");
    let listening = (0..200).any(|_| {
        std::thread::sleep(Duration::from_millis(50));
        ready.exists()
    });
    assert!(listening, "the client did not start listening within 10 s");
    let (s, d) = (path.to_str().unwrap(), dir.to_str().unwrap());
    let common = ["--scenario", s, "--prefix", &p, "--out", d, "--quiet"];
    let bridge = Proc::spawn("gtm-bridge", &[&common[..], &["--gcs", &gcs], bridge_args].concat());
    let controller = Proc::spawn("gtm-controller", &[&common[..], &["--reference-wait", "0"]].concat());
    let plant = Proc::spawn("gtm-plant", &[&common[..], &["--mode", mode]].concat());
    let status = client.wait().expect("client");
    let (plant_status, stderr) = plant.finish(Duration::from_secs(120));
    assert!(plant_status.success(), "gtm-plant: {plant_status}: {stderr}");
    let (controller_status, stderr) = controller.finish(Duration::from_secs(20));
    assert!(controller_status.success(), "gtm-controller: {controller_status}: {stderr}");
    bridge.signal(libc::SIGTERM);
    let (bridge_status, stderr) = bridge.finish(Duration::from_secs(10));
    assert!(bridge_status.success(), "gtm-bridge: {bridge_status}: {stderr}");
    assert!(status.success(), "the client failed: {status}");
    let bridge = json(&dir.join("bridge_summary.json"));
    println!("{test}: bridge {bridge}");
    Run { client: json(&out), bridge, dir }
}

/// The plant's log: column name → values.
fn plant_log(dir: &Path) -> HashMap<String, Vec<f64>> {
    let text = std::fs::read_to_string(dir.join("log.csv")).expect("log.csv");
    let mut lines = text.lines();
    let names: Vec<String> = lines.next().expect("header").split(',').map(str::to_string).collect();
    let mut columns: Vec<Vec<f64>> = vec![Vec::new(); names.len()];
    for line in lines {
        for (k, v) in line.split(',').enumerate() {
            columns[k].push(v.parse().expect("a number"));
        }
    }
    names.into_iter().zip(columns).collect()
}

fn messages<'a>(client: &'a serde_json::Value, kind: &'a str) -> impl Iterator<Item = &'a serde_json::Value> {
    client["messages"].as_array().expect("messages").iter().filter(move |m| m["mavpackettype"] == kind)
}

#[test]
fn telemetry_arrives_at_its_rates_and_matches_the_plant_log() {
    let _one_at_a_time = exclusive();
    let run =
        fly_with_client("telemetry", &flight(8.0, ""), "realtime", &["telemetry", "--seconds", "9"], &[]);
    assert_eq!(number(&run.client, &["component_id"]), 1.0);
    assert!(number(&run.client, &["system_id"]) > 0.0);
    let log = plant_log(&run.dir);
    let row = |ms: f64| (ms / 1.0).round() as usize;
    // Values: every ATTITUDE against the log row at its time stamp (the log has every step).
    let mut worst = 0.0_f64;
    let attitude: Vec<&serde_json::Value> = messages(&run.client, "ATTITUDE").collect();
    for m in &attitude {
        let k = row(number(m, &["time_boot_ms"]));
        for (field, column) in
            [("roll", "phi_rad"), ("pitch", "theta_rad"), ("yaw", "psi_rad"), ("pitchspeed", "q_rad_s")]
        {
            worst = worst.max((number(m, &[field]) - log[column][k]).abs());
        }
    }
    println!("{} ATTITUDE messages, largest difference from the log {worst:.2e} rad", attitude.len());
    assert!(worst < 1e-3, "attitude differs from the plant's log by {worst} rad");
    let mut altitude_error = 0.0_f64;
    for m in messages(&run.client, "GLOBAL_POSITION_INT") {
        let k = row(number(m, &["time_boot_ms"]));
        altitude_error = altitude_error.max((number(m, &["alt"]) / 1000.0 - log["altitude_m"][k]).abs());
    }
    assert!(altitude_error < 0.01, "GLOBAL_POSITION_INT altitude off by {altitude_error} m");
    // Rates over the flight's middle 6 s of simulation time: by time stamp, or (for the
    // messages without one) by arrival between the ATTITUDE messages of 1 s and 7 s, which in
    // real time are 6 s of wall-clock time apart.
    let arrival = |ms: f64| {
        messages(&run.client, "ATTITUDE")
            .find(|m| number(m, &["time_boot_ms"]) >= ms)
            .map(|m| number(m, &["_wall"]))
            .expect("ATTITUDE over the window")
    };
    let (w1, w2) = (arrival(1000.0), arrival(7000.0));
    let in_window = |kind: &str| {
        messages(&run.client, kind)
            .filter(|m| match m["time_boot_ms"].as_f64() {
                Some(ms) => (1000.0..7000.0).contains(&ms),
                None => (w1..w2).contains(&number(m, &["_wall"])),
            })
            .count() as f64
            / 6.0
    };
    for (kind, rate, per_sample) in [
        ("ATTITUDE", 50.0, 1.0),
        ("GLOBAL_POSITION_INT", 10.0, 1.0),
        ("VFR_HUD", 5.0, 1.0),
        ("SYS_STATUS", 2.0, 1.0),
        ("SERVO_OUTPUT_RAW", 10.0, 1.0),
        // Two names per beam and four modal amplitudes.
        ("NAMED_VALUE_FLOAT", 2.0, 16.0),
    ] {
        let measured = in_window(kind) / per_sample;
        println!("{kind}: {measured:.2} Hz (configured {rate} Hz)");
        assert!(
            measured > 0.9 * rate && measured <= rate + 1.0 / 6.0,
            "{kind}: {measured} Hz against {rate}"
        );
    }
    let names: Vec<&str> =
        messages(&run.client, "NAMED_VALUE_FLOAT").filter_map(|m| m["name"].as_str()).collect();
    for name in ["tip_rwing", "rbm_rwing", "tip_fus", "eta7", "eta10"] {
        assert!(names.contains(&name), "no NAMED_VALUE_FLOAT {name}");
    }
    // The heartbeat in wall-clock time: 1 Hz.
    let beats: Vec<f64> = messages(&run.client, "HEARTBEAT").map(|m| number(m, &["_wall"])).collect();
    let span = beats.last().unwrap() - beats.first().unwrap();
    let rate = (beats.len() - 1) as f64 / span;
    println!("HEARTBEAT: {} in {span:.2} s ({rate:.3} Hz)", beats.len());
    assert!(beats.len() >= 7 && (0.85..1.15).contains(&rate), "heartbeat at {rate} Hz");
    assert!(messages(&run.client, "HEARTBEAT").any(|m| m["system_status"] == 4), "never MAV_STATE_ACTIVE");
    assert!(messages(&run.client, "HEARTBEAT").all(|m| m["type"] == 1), "not MAV_TYPE_FIXED_WING");
}

#[test]
fn a_change_altitude_command_is_acknowledged_and_the_aircraft_climbs_to_it() {
    let _one_at_a_time = exclusive();
    let text = flight(45.0, "");
    let run =
        fly_with_client("climb", &text, "lockstep", &["climb", "--seconds", "15", "--climb", "100"], &[]);
    let acks: Vec<(f64, f64)> = run.client["acks"]
        .as_array()
        .expect("acks")
        .iter()
        .map(|a| (a[0].as_f64().unwrap(), a[1].as_f64().unwrap()))
        .collect();
    println!("acknowledgements (command, result): {acks:?}");
    assert!(acks.contains(&(186.0, 0.0)), "MAV_CMD_DO_CHANGE_ALTITUDE not ACCEPTED: {acks:?}");
    assert!(acks.contains(&(17.0, 3.0)), "an unsupported command not answered UNSUPPORTED: {acks:?}");
    assert_eq!(number(&run.bridge, &["profiles_published"]), 1.0);
    let log = plant_log(&run.dir);
    let target = number(&run.client, &["target_m"]);
    let h = &log["altitude_m"];
    let commanded = number(&run.client, &["commanded_at_ms"]) / 1000.0;
    let end = *h.last().unwrap();
    let peak = h.iter().cloned().fold(f64::MIN, f64::max);
    println!(
        "commanded {target:.1} m at t ≥ {commanded:.2} s from {:.1} m: peak {peak:.1} m, {end:.1} m at the end",
        h[0]
    );
    assert!((end - target).abs() < 10.0, "the aircraft ended at {end} m, commanded {target} m");
    assert!(peak > target - 5.0 && peak < target + 15.0, "peak {peak} m against {target} m");
}

/// 64 hex digits.
const KEY: &str = "000102030405060708090a0b0c0d0e0f101112131415161718191a1b1c1d1e1f";

#[test]
fn with_a_signing_key_unsigned_and_wrongly_signed_commands_are_refused() {
    let _one_at_a_time = exclusive();
    let extra = format!("[bridge]\nsigning_key = \"{KEY}\"\n");
    let run = fly_with_client("signing", &flight(12.0, &extra), "realtime", &["signing", "--key", KEY], &[]);
    let c = &run.client;
    assert_eq!(c["unsigned_acks"].as_array().map(Vec::len), Some(0), "an unsigned command was answered: {c}");
    assert_eq!(
        c["wrong_key_acks"].as_array().map(Vec::len),
        Some(0),
        "a wrongly signed command was answered"
    );
    let signed: Vec<&serde_json::Value> = c["signed_acks"].as_array().expect("acks").iter().collect();
    assert!(
        signed.iter().any(|a| a[0] == 178 && a[1] == 0),
        "the signed command was not accepted: {signed:?}"
    );
    assert!(number(&run.bridge, &["defects", "unsigned"]) >= 1.0);
    assert!(number(&run.bridge, &["defects", "bad_signature"]) >= 1.0);
    assert_eq!(run.bridge["signed"], true);
    assert!(
        number(c, &["signed_messages_after_key"]) > 0.0,
        "signed telemetry was not accepted by the client"
    );
}

#[test]
fn noise_and_truncated_frames_are_counted_and_the_bridge_keeps_serving() {
    let _one_at_a_time = exclusive();
    let bridge_port = free_port().to_string();
    let bind = format!("127.0.0.1:{bridge_port}");
    let client = ["fuzz", "--seconds", "3", "--bridge-port", &bridge_port];
    let run = fly_with_client("fuzz", &flight(10.0, ""), "realtime", &client, &["--bind", &bind]);
    let sent = &run.client["sent"];
    println!("client sent {sent}");
    assert_eq!(run.client["ack_after"], 0, "no acknowledgement after the burst");
    // Random requests and commands (random ids, NaN and infinite parameters): each answered.
    let (commands, acks) = (number(&run.client, &["commands"]), number(&run.client, &["protocol_acks"]));
    println!("{commands} random commands, {acks} acknowledgements");
    assert!(acks >= commands && acks <= commands + 1.0, "{acks} acknowledgements of {commands} commands");
    let b = &run.bridge;
    for kind in ["noise", "truncated", "bad_checksum"] {
        assert!(number(b, &["defects", kind]) > 0.0, "no {kind} counted: {b}");
    }
    // Each corrupted frame is refused (the flipped bit breaks its checksum, or its length
    // makes it truncated) and no random request changes the reference: none is acted on.
    assert_eq!(number(b, &["profiles_published"]), 1.0, "only the final valid command changes the reference");
    assert!(number(b, &["datagrams"]) >= number(sent, &["random"]) * 0.9);
}

/// MAV_RESULT values.
const ACCEPTED: f64 = 0.0;
const DENIED: f64 = 2.0;
const UNSUPPORTED: f64 = 3.0;

#[test]
fn a_ground_stations_connect_requests_are_all_answered_at_once() {
    let _one_at_a_time = exclusive();
    let client = ["connect", "--seconds", "4"];
    let run = fly_with_client("connect", &flight(16.0, ""), "realtime", &client, &[]);
    let steps = &run.client["steps"];
    let step = |name: &str| &steps[name];
    // Every command answered once, well inside QGroundControl's 1 s acknowledgement timeout
    // (the bridge's loop wakes every 2 ms), addressed to the requester.
    for (name, result) in [
        ("autopilot_version", ACCEPTED),
        ("available_modes", UNSUPPORTED),
        ("component_metadata", UNSUPPORTED),
        ("home_position", ACCEPTED),
        ("get_home_position", ACCEPTED),
        ("capabilities", ACCEPTED),
        ("gps_raw_int", ACCEPTED),
        ("extended_sys_state", ACCEPTED),
        ("unknown_command", UNSUPPORTED),
        ("set_interval", ACCEPTED),
        ("too_fast", DENIED),
        ("get_interval", ACCEPTED),
    ] {
        let s = step(name);
        let seconds = s["ack_s"].as_f64().unwrap_or_else(|| panic!("{name}: no answer within 1 s: {s}"));
        println!("{name}: result {} in {:.1} ms", s["result"], seconds * 1e3);
        assert_eq!(number(s, &["result"]), result, "{name}: {s}");
        assert!(seconds < 0.5, "{name}: answered after {seconds} s");
        assert_eq!(s["ack_target"], serde_json::json!([255, 190]), "{name}: {s}");
        if s["reply"].is_string() {
            assert!(s["reply_message"].is_object(), "{name}: no {} after the acknowledgement", s["reply"]);
        }
    }
    let list = step("mission_list");
    println!("mission list: {list}");
    assert!(list["seconds"].as_f64().is_some_and(|s| s < 0.5), "the mission list took {list}");
    assert_eq!((number(list, &["count"]), number(list, &["mission_type"])), (0.0, 0.0));
    let int = step("command_int");
    assert_eq!(number(int, &["result"]), ACCEPTED, "COMMAND_INT: {int}");
    // What the answers say.
    let version = &step("autopilot_version")["reply_message"];
    let capabilities = number(version, &["capabilities"]) as u64;
    // MAVLink 2, COMMAND_INT, SET_ATTITUDE_TARGET; no mission or parameter protocol claimed.
    assert_eq!(capabilities, 8192 | 8 | 64, "capabilities {capabilities:#x}");
    let home = &step("home_position")["reply_message"];
    assert_eq!((number(home, &["latitude"]), number(home, &["longitude"])), (379_402_000.0, -754_664_000.0));
    let gps = &step("gps_raw_int")["reply_message"];
    assert_eq!(number(gps, &["fix_type"]), 3.0);
    assert!((number(gps, &["alt"]) / 1000.0 - 9144.0).abs() < 50.0, "{gps}");
    assert_eq!(number(&step("extended_sys_state")["reply_message"], &["landed_state"]), 2.0);
    assert_eq!(number(&step("get_interval")["reply_message"], &["interval_us"]), 100_000.0);
    // (The unknown command's acknowledgement was matched by its command id, 45 000.)
    // Streams: GPS_RAW_INT, EXTENDED_SYS_STATE and HOME_POSITION arrive unasked; ATTITUDE at
    // the 10 Hz asked for after MAV_CMD_SET_MESSAGE_INTERVAL (simulated time stamps over the
    // last 3 s of the recording).
    for kind in ["GPS_RAW_INT", "EXTENDED_SYS_STATE", "HOME_POSITION", "STATUSTEXT"] {
        assert!(messages(&run.client, kind).count() > 0, "no {kind}");
    }
    let set_at = number(&run.client, &["interval_set_at"]);
    let stamps: Vec<f64> = messages(&run.client, "ATTITUDE")
        .filter(|m| number(m, &["_wall"]) > set_at + 0.5)
        .map(|m| number(m, &["time_boot_ms"]) / 1000.0)
        .collect();
    let rate = (stamps.len() - 1) as f64 / (stamps.last().unwrap() - stamps[0]);
    println!("ATTITUDE after SET_MESSAGE_INTERVAL 100 ms: {rate:.2} Hz over {} messages", stamps.len());
    assert!((rate - 10.0).abs() < 0.5, "ATTITUDE at {rate} Hz");
    // The heartbeat flags no custom mode; SYS_STATUS reports healthy sensors and loops in flight.
    assert!(messages(&run.client, "HEARTBEAT").all(|m| number(m, &["base_mode"]) as u64 & 1 == 0));
    let status = messages(&run.client, "SYS_STATUS").last().expect("SYS_STATUS");
    let present = number(status, &["onboard_control_sensors_present"]) as u64;
    let health = number(status, &["onboard_control_sensors_health"]) as u64;
    let enabled = number(status, &["onboard_control_sensors_enabled"]) as u64;
    println!("SYS_STATUS present {present:#x} enabled {enabled:#x} health {health:#x}");
    assert_eq!((present, enabled), (health, health), "SYS_STATUS in flight: {status}");
    for bit in [1, 2, 4, 8, 16, 32, 1024, 2048, 8192, 32768] {
        assert!(health & bit != 0, "bit {bit:#x} not healthy: {health:#x}");
    }
    let texts: Vec<&str> = messages(&run.client, "STATUSTEXT").filter_map(|m| m["text"].as_str()).collect();
    assert!(texts.iter().any(|t| t.contains("(baseline) holds authority")), "{texts:?}");
    assert!(number(&run.bridge, &["answered", "AUTOPILOT_VERSION"]) >= 2.0);
}
