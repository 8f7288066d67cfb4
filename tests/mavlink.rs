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
//!   once, and what the answers and the new streams say is true of the flight;
//! - the parameter protocol: the list, reads, sets taken and refused; a set of the adaptive
//!   Γ reaches the running controller, the FAILSAFE timeout the plant, a setpoint limit and
//!   a telemetry rate the bridge.

use std::collections::HashMap;
use std::net::UdpSocket;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

use system_tests::{exclusive, json, number, prefix, scenario, scratch_dir, Proc};

/// A client script beside this file: `mavlink_client.py` (pymavlink) or `mavsdk_client.py`.
fn client_script(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(name)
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
    fly_with(test, text, mode, "mavlink_client.py", client_args, bridge_args)
}

/// A flight with the bridge and the client script `script` given `client_args`.
fn fly_with(
    test: &str,
    text: &str,
    mode: &str,
    script: &str,
    client_args: &[&str],
    bridge_args: &[&str],
) -> Run {
    let dir = scratch_dir(test);
    let path = scenario(&dir, "scenario.toml", text);
    let p = prefix(test);
    let port = free_port();
    let gcs = format!("127.0.0.1:{port}");
    let out = dir.join("client.json");
    let mut client = Command::new("python3")
        .arg(client_script(script))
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
    let controller = Proc::spawn("gtm-controller", &common);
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

/// A flight of `duration` s under the OCM law (whose adaptive parameters can be set).
fn ocm_flight(duration: f64) -> String {
    flight(duration, "").replace("law = \"baseline\"", "law = \"ocm\"")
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
    // MAVLink 2, COMMAND_INT, SET_ATTITUDE_TARGET, MISSION_INT, parameters cast to floats.
    assert_eq!(capabilities, 8192 | 8 | 64 | 4 | 131_072, "capabilities {capabilities:#x}");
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

#[test]
fn parameters_are_listed_read_and_set_live_in_the_controller_plant_and_bridge() {
    let _one_at_a_time = exclusive();
    let run = fly_with_client("params", &ocm_flight(16.0), "realtime", &["params", "--seconds", "4"], &[]);
    let c = &run.client;
    // The whole list: every index once, one count.
    let list = c["list"].as_array().expect("list");
    let count = number(&list[0], &["param_count"]);
    println!("PARAM_REQUEST_LIST: {} values in {:.1} ms", list.len(), number(c, &["list_s"]) * 1e3);
    assert_eq!(list.len() as f64, count);
    for (k, p) in list.iter().enumerate() {
        assert_eq!((number(p, &["param_index"]), number(p, &["param_count"])), (k as f64, count), "{p}");
    }
    let named = |p: &serde_json::Value| p["param_id"].as_str().unwrap_or("").to_string();
    assert_eq!(named(&list[0]), "ADAPT_GAMMA");
    assert_eq!(number(&list[0], &["param_value"]), 0.25);
    // Reads by name and index; an unknown name is a PARAM_ERROR.
    assert_eq!(named(&c["read_name"]["reply"]), "ADAPT_GAMMA");
    assert_eq!(named(&c["read_index"]["reply"]), "SR_HEARTBEAT");
    assert_eq!(number(&c["read_unknown"]["reply"], &["error"]), 1.0, "{}", c["read_unknown"]);
    // Sets: echoed with the value in force.
    let sets = &c["sets"];
    let echo = |key: &str| number(&sets[key]["reply"], &["param_value"]);
    for key in ["gamma", "gamma_refused", "fs_timeout", "attitude_rate", "altitude_max"] {
        let seconds = number(&sets[key], &["seconds"]);
        println!("PARAM_SET {key}: echo {} in {:.1} ms", echo(key), seconds * 1e3);
        assert!(seconds < 0.5, "{key}: {seconds} s");
    }
    assert_eq!((echo("gamma"), echo("gamma_refused")), (0.5, 0.5));
    assert!((echo("fs_timeout") - 0.05).abs() < 1e-7);
    assert_eq!(number(&sets["unknown"]["reply"], &["error"]), 1.0);
    // The climb above the new altitude limit is refused.
    let acks: Vec<&serde_json::Value> = c["acks"].as_array().expect("acks").iter().collect();
    assert!(acks.iter().any(|a| a[0] == 186 && a[1] == 2), "the climb was not DENIED: {acks:?}");
    // The running controller took Γ, the plant the FAILSAFE timeout, each at its set's
    // simulated time; the bridge logged every set.
    let controller = json(&run.dir.join("controller_summary.json"));
    let changes = &controller["parameter_changes"];
    println!("controller: {changes}, adaptive at the end {}", controller["adaptive"]);
    assert_eq!(changes[0]["name"], "ADAPT_GAMMA");
    assert_eq!(number(&changes[0], &["value"]), 0.5);
    assert_eq!(controller["adaptive"][0].as_f64(), Some(0.5), "{}", controller["adaptive"]);
    let plant = json(&run.dir.join("plant_summary.json"));
    println!("plant: {}", plant["parameter_changes"]);
    assert_eq!(plant["parameter_changes"][0]["name"], "FS_TIMEOUT");
    let bridge_sets = run.bridge["parameter_sets"].as_array().expect("parameter_sets");
    assert_eq!(bridge_sets.len(), 6, "{bridge_sets:?}");
    assert!(bridge_sets[1]["refused"].as_str().is_some_and(|r| r.contains("ADAPT_GAMMA")));
    let set_time = number(&bridge_sets[0], &["sim_time_s"]);
    let applied = number(&changes[0], &["sim_time_s"]);
    println!("ADAPT_GAMMA set at t = {set_time:.3} s, applied by the controller at t = {applied:.3} s");
    assert!(applied >= set_time && applied - set_time < 0.5, "applied at {applied} s, set at {set_time} s");
    // CTRL_LAW 1: a baseline controller started by the one in authority took over, bumpless
    // (no FAILSAFE), and the ground station was told.
    assert_eq!(echo("law"), 1.0);
    println!("CTRL_LAW = 1: {:?} after {} s", c["law_change_text"], c["law_change_s"]);
    assert!(number(c, &["law_change_s"]) < 10.0);
    let law_set =
        changes.as_array().and_then(|a| a.iter().find(|p| p["name"] == "CTRL_LAW")).expect("CTRL_LAW");
    assert_eq!((number(law_set, &["value"]), law_set["refused"].is_null()), (1.0, true), "{law_set}");
    assert_eq!(controller["ending"], "LostAuthority");
    let successor = run.dir.join("ctrl-law-baseline").join("controller_summary.json");
    assert!((0..200).any(|_| successor.exists() || {
        std::thread::sleep(Duration::from_millis(50));
        false
    }));
    std::thread::sleep(Duration::from_millis(200));
    let successor = json(&successor);
    assert_eq!(
        (&successor["law"], &successor["ending"]),
        (&serde_json::json!("baseline"), &serde_json::json!("Finished"))
    );
    // One handover (the first claim is not a change), to the successor, with no FAILSAFE.
    assert_eq!(number(&plant, &["authority_changes"]), 1.0);
    let holder = number(&plant, &["authority", "controller"]);
    assert!(c["law_change_text"].as_str().is_some_and(|t| t.contains(&format!("controller {holder} "))));
    assert_eq!(number(&plant, &["failsafe_episodes"]), 0.0, "{}", plant["failsafe"]);
    // ATTITUDE at the 5 Hz set.
    let after = number(&sets["attitude_rate"], &["wall"]) + 0.5;
    let stamps: Vec<f64> = messages(c, "ATTITUDE")
        .filter(|m| number(m, &["_wall"]) > after)
        .map(|m| number(m, &["time_boot_ms"]) / 1000.0)
        .collect();
    let rate = (stamps.len() - 1) as f64 / (stamps.last().unwrap() - stamps[0]);
    println!("ATTITUDE after SR_ATTITUDE = 5: {rate:.2} Hz");
    assert!((rate - 5.0).abs() < 0.3, "ATTITUDE at {rate} Hz");
}

#[test]
fn mavsdk_discovers_the_vehicle_sees_it_healthy_and_sets_a_parameter() {
    let _one_at_a_time = exclusive();
    let run = fly_with("mavsdk", &ocm_flight(20.0), "realtime", "mavsdk_client.py", &[], &[]);
    let c = &run.client;
    println!("MAVSDK: {c}");
    assert!(c["error"].is_null(), "{}", c["error"]);
    assert_eq!(number(c, &["system_id"]), 1.0);
    // Position and home about NASA Wallops, at the trim altitude.
    let at = |key: &str, k: usize| c[key][k].as_f64().unwrap_or_else(|| panic!("no {key}[{k}] in {c}"));
    let (lat, lon, alt) = (at("position", 0), at("position", 1), at("position", 2));
    assert!(
        (lat - 37.94).abs() < 0.1 && (lon + 75.47).abs() < 0.1 && (alt - 9144.0).abs() < 50.0,
        "{}",
        c["position"]
    );
    assert!((at("home", 0) - 37.9402).abs() < 1e-6);
    assert!(at("attitude_deg", 1).abs() < 10.0);
    let health = c["health"].as_object().expect("health");
    let unhealthy: Vec<&String> =
        health.iter().filter(|(_, v)| v != &&serde_json::Value::Bool(true)).map(|(k, _)| k).collect();
    println!("MAVSDK health after {:.2} s: {health:?}", number(c, &["health_s"]));
    assert!(!health.is_empty() && unhealthy.is_empty(), "not healthy: {unhealthy:?}");
    assert_eq!(number(c, &["gamma"]), 0.25);
    assert!((number(c, &["gamma_after"]) - 0.4).abs() < 1e-6);
    let controller = json(&run.dir.join("controller_summary.json"));
    assert_eq!(
        controller["parameter_changes"][0]["name"], "ADAPT_GAMMA",
        "{}",
        controller["parameter_changes"]
    );
}

#[test]
fn mavproxy_lists_every_parameter_and_sets_the_running_controllers_gamma() {
    let _one_at_a_time = exclusive();
    let run = fly_with("mavproxy", &ocm_flight(25.0), "realtime", "mavproxy_client.py", &[], &[]);
    let c = &run.client;
    println!("MAVProxy: {c}");
    assert!(c["error"].is_null(), "{}", c["error"]);
    let table = schemas::parameters::TABLE;
    assert_eq!(number(c, &["received"]), table.len() as f64);
    let shown: Vec<&str> = c["shown"].as_array().expect("shown").iter().filter_map(|v| v.as_str()).collect();
    for p in table {
        assert!(shown.contains(&p.name), "param show lacks {}: {shown:?}", p.name);
    }
    assert!((number(c, &["gamma_after"]) - 0.6).abs() < 1e-6);
    let controller = json(&run.dir.join("controller_summary.json"));
    let change = &controller["parameter_changes"][0];
    assert_eq!(
        (change["name"].as_str(), change["value"].as_f64()),
        (Some("ADAPT_GAMMA"), Some(0.6f32 as f64))
    );
    assert_eq!(controller["adaptive"][0].as_f64(), Some(0.6f32 as f64));
}

/// The corners of the rectangle the mission test flies, north and east of home, m: 60 km
/// north, 50 km east, back south, back home (the aircraft starts at home heading north). At
/// 240 m/s the fly-by turns have radii of about 16 km: the legs are long enough to settle on.
const RECTANGLE: [[f64; 2]; 4] = [[60_000.0, 0.0], [60_000.0, 50_000.0], [0.0, 50_000.0], [0.0, 0.0]];

#[test]
fn a_mission_loaded_by_mavproxy_is_flown_waypoint_by_waypoint() {
    let _one_at_a_time = exclusive();
    let dir = scratch_dir("mission_file");
    let home = schemas::config::Home::default();
    let mut wpl = String::from("QGC WPL 110\n");
    for (k, [north, east]) in RECTANGLE.iter().enumerate() {
        let (lat, lon) = bridge::mission::item_position(&home, *north, *east);
        let (lat, lon) = (f64::from(lat) * 1e-7, f64::from(lon) * 1e-7);
        wpl += &format!("{k}\t0\t0\t16\t0\t0\t0\t0\t{lat:.7}\t{lon:.7}\t9144\t1\n");
    }
    let file = dir.join("rectangle.waypoints");
    std::fs::write(&file, wpl).expect("waypoint file");
    let text = r#"name = "mission"
duration_s = 900.0
[model]
n = 5
[output]
log_rate_hz = 10.0
plots = false
[controller]
law = "baseline"
# The flight starts with the mission: the controller waits for the first reference,
# which the bridge's guidance sends once the upload is complete, and the plant for it.
reference_wait_s = 60.0
[plant]
lockstep_timeout_s = 90.0
[bridge.rates]
attitude_hz = 2.0
named_value_float_hz = 0.0
servo_output_raw_hz = 0.0
"#;
    let client = ["--mission", file.to_str().unwrap(), "--timeout", "400"];
    let run = fly_with("mission", text, "lockstep", "mavproxy_client.py", &client, &[]);
    let c = &run.client;
    println!("MAVProxy: {c}");
    assert!(c["error"].is_null(), "{}", c["error"]);
    assert_eq!(number(c, &["sent"]), 4.0);
    // Every waypoint reached, in order, and seen by MAVProxy.
    assert_eq!(number(&run.bridge, &["waypoints_reached"]), 4.0, "{}", run.bridge);
    assert_eq!(number(c, &["tlog", "MISSION_ITEM_REACHED"]), 4.0);
    assert!(number(c, &["tlog", "MISSION_CURRENT"]) > 0.0);
    // The track: the cross-track error on each leg once the turn onto it has settled and
    // before the next begins (from 20 km along it to 18 km before its end), and how close it
    // came to each corner (the fly-by turns cut them by R(1/cos 45° − 1), about 6.6 km).
    let log = plant_log(&run.dir);
    let (time, north, east) = (&log["time_s"], &log["X_m"], &log["Y_m"]);
    let mut worst = [0.0_f64; 4];
    let mut closest = [f64::INFINITY; 4];
    for ((t, n), e) in time.iter().zip(north).zip(east) {
        for k in 0..4 {
            let b = RECTANGLE[k];
            if *t > 60.0 {
                // (The last corner is home, where the flight starts.)
                closest[k] = closest[k].min((n - b[0]).hypot(e - b[1]));
            }
            let a = if k == 0 { [0.0, 0.0] } else { RECTANGLE[k - 1] };
            let length = (b[0] - a[0]).hypot(b[1] - a[1]);
            let u = [(b[0] - a[0]) / length, (b[1] - a[1]) / length];
            let along = (n - a[0]) * u[0] + (e - a[1]) * u[1];
            let cross = ((n - a[0]) * u[1] - (e - a[1]) * u[0]).abs();
            if along > 20_000.0 && along < length - 18_000.0 && cross < 10_000.0 {
                worst[k] = worst[k].max(cross);
            }
        }
    }
    println!("closest approach to each corner (m): {closest:.0?}; settled cross-track error on each leg (m): {worst:.1?}");
    for (k, w) in worst.iter().enumerate() {
        assert!(*w < 100.0, "leg {k}: cross-track error {w} m");
    }
    for (k, d) in closest[..3].iter().enumerate() {
        assert!((6_000.0..7_300.0).contains(d), "corner {k}: passed {d} m from it, not on the fly-by circle");
    }
    assert!(closest[3] < bridge::mission::ACCEPTANCE_M, "home: passed {} m from it", closest[3]);
}

#[test]
fn the_mission_protocol_uploads_downloads_refuses_retries_and_clears() {
    let _one_at_a_time = exclusive();
    let run = fly_with_client(
        "mission_protocol",
        &flight(16.0, ""),
        "realtime",
        &["mission", "--seconds", "1"],
        &[],
    );
    let c = &run.client;
    println!(
        "mission protocol: {}",
        serde_json::json!({
            "upload": c["upload"], "download_s": c["download_s"], "set_current_s": c["set_current_s"],
            "refused": c["refused"], "unanswered": c["unanswered"]["log"], "count_after": c["count_after"],
        })
    );
    // The upload: each item asked for in turn, then ACCEPTED and the first item current.
    assert_eq!(c["upload"]["log"], serde_json::json!([["request", 0], ["request", 1], ["ack", 0]]));
    assert!(number(&c["upload"], &["seconds"]) < 0.5);
    assert_eq!(
        (number(&c["current_after_upload"], &["seq"]), number(&c["current_after_upload"], &["total"])),
        (0.0, 2.0)
    );
    // The download gives back what was sent.
    let items = c["download"].as_array().expect("download");
    assert_eq!(items.len(), 2);
    assert_eq!((number(&items[0], &["command"]), number(&items[1], &["command"])), (16.0, 17.0));
    assert_eq!(number(&items[0], &["x"]), ((37.9402 + 0.5) * 1e7_f64).trunc());
    assert_eq!(number(&items[1], &["param3"]), 3000.0);
    assert!(number(c, &["download_s"]) < 0.5 && number(c, &["set_current_s"]) < 0.5);
    // An unsupported item ends its upload (MAV_MISSION_UNSUPPORTED), the mission stays.
    let refused = c["refused"]["log"].as_array().expect("refused");
    assert_eq!(refused.last(), Some(&serde_json::json!(["ack", 3])), "{refused:?}");
    // An unanswered request is asked again.
    let requests = c["unanswered"]["log"].as_array().expect("unanswered").len();
    assert!(requests >= 2, "{} requests", requests);
    assert_eq!(number(c, &["count_after"]), 2.0);
    assert_eq!(number(c, &["clear_ack"]), 0.0);
    assert_eq!(number(&run.bridge, &["mission_items"]), 0.0);
}
