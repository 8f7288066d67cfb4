//! Across hosts through Zenoh (docs/runtime.md §12): two iceoryx2 domains on this machine
//! stand for two hosts, each with its `gtm-gateway`, the two gateways Zenoh peers over TCP on
//! 127.0.0.1. The plant flies in domain A, the controller in domain B, both unchanged.

use std::net::TcpListener;
use std::path::{Path, PathBuf};
use std::time::Duration;

use schemas::wire::plant_flags;
use std::time::Instant;
use system_tests::{
    assert_domain_gone, doublet_scenario, exclusive, json, number, pid_of, pids_of, prefix, scenario,
    scratch_dir, signal, Proc, Watch,
};

/// A TCP port free on 127.0.0.1 now.
fn free_port() -> u16 {
    TcpListener::bind("127.0.0.1:0").and_then(|l| l.local_addr()).map(|a| a.port()).expect("a free port")
}

/// The two hosts of a test: their domains, the link's endpoint and the flight's name.
struct Hosts {
    plant_domain: String,
    remote_domain: String,
    endpoint: String,
    flight: String,
    dir: PathBuf,
}

impl Hosts {
    fn new(test: &str) -> Self {
        let dir = scratch_dir(test);
        Hosts {
            plant_domain: prefix(&format!("{test}_a")),
            remote_domain: prefix(&format!("{test}_b")),
            endpoint: format!("tcp/127.0.0.1:{}", free_port()),
            flight: prefix(test),
            dir,
        }
    }

    /// The plant side's gateway, listening; its summary goes to `out`.
    fn plant_gateway(&self, out: &Path) -> Proc {
        let o = out.to_str().unwrap();
        std::fs::create_dir_all(out).unwrap();
        let args = ["--prefix", &self.plant_domain, "--side", "plant", "--flight", &self.flight];
        Proc::spawn(
            "gtm-gateway",
            &[&args[..], &["--listen", &self.endpoint, "--out", o, "--quiet"]].concat(),
        )
    }

    /// The remote side's gateway, connecting.
    fn remote_gateway(&self, out: &Path) -> Proc {
        let o = out.to_str().unwrap();
        std::fs::create_dir_all(out).unwrap();
        let args = ["--prefix", &self.remote_domain, "--side", "remote", "--flight", &self.flight];
        Proc::spawn(
            "gtm-gateway",
            &[&args[..], &["--connect", &self.endpoint, "--out", o, "--quiet"]].concat(),
        )
    }

    /// The controller in domain B and the plant in domain A on scenario `path`.
    fn fly(&self, path: &Path, mode: &str) -> (Proc, Proc) {
        let (s, d) = (path.to_str().unwrap(), self.dir.to_str().unwrap());
        let controller = Proc::spawn(
            "gtm-controller",
            &[
                "--scenario",
                s,
                "--prefix",
                &self.remote_domain,
                "--out",
                d,
                "--quiet",
                "--reference-wait",
                "0",
            ],
        );
        let plant = Proc::spawn(
            "gtm-plant",
            &["--scenario", s, "--prefix", &self.plant_domain, "--out", d, "--quiet", "--mode", mode],
        );
        (controller, plant)
    }

    /// Both gateways, then the controller in B and the plant in A on `path` in `mode`, to the
    /// flight's end; every process exits 0. Returns the gateways' summaries (A's, B's).
    fn fly_through_gateways(&self, path: &Path, mode: &str) -> (serde_json::Value, serde_json::Value) {
        let (out_a, out_b) = (self.dir.join("gateway_a"), self.dir.join("gateway_b"));
        let gateway_a = self.plant_gateway(&out_a);
        let gateway_b = self.remote_gateway(&out_b);
        let (controller, plant) = self.fly(path, mode);
        let (status, stderr) = plant.finish(Duration::from_secs(300));
        assert!(status.success(), "gtm-plant: {status}: {stderr}");
        let (status, stderr) = controller.finish(Duration::from_secs(20));
        assert!(status.success(), "gtm-controller: {status}: {stderr}");
        (stop_gateway(gateway_a, &out_a), stop_gateway(gateway_b, &out_b))
    }
}

/// Stops a gateway with SIGTERM; it must exit 0 and leave its summary in `out`.
fn stop_gateway(gateway: Proc, out: &Path) -> serde_json::Value {
    gateway.signal(libc::SIGTERM);
    let (status, stderr) = gateway.finish(Duration::from_secs(10));
    assert!(status.success(), "gtm-gateway: {status}: {stderr}");
    print!("{stderr}");
    json(&out.join("gateway_summary.json"))
}

/// The same flight in one domain, for reference.
fn fly_in_one_domain(test: &str, text: &str) -> PathBuf {
    let dir = scratch_dir(test);
    let path = scenario(&dir, "scenario.toml", text);
    let (s, d, p) = (path.to_str().unwrap(), dir.to_str().unwrap(), prefix(test));
    let controller = Proc::spawn(
        "gtm-controller",
        &["--scenario", s, "--prefix", &p, "--out", d, "--quiet", "--reference-wait", "0"],
    );
    let plant = Proc::spawn(
        "gtm-plant",
        &["--scenario", s, "--prefix", &p, "--out", d, "--quiet", "--mode", "lockstep"],
    );
    let (status, stderr) = plant.finish(Duration::from_secs(300));
    assert!(status.success(), "gtm-plant: {status}: {stderr}");
    let (status, stderr) = controller.finish(Duration::from_secs(20));
    assert!(status.success(), "gtm-controller: {status}: {stderr}");
    dir
}

#[test]
fn a_controller_across_the_link_flies_the_plant_in_lockstep_bit_identically() {
    let _one_at_a_time = exclusive();
    let text = doublet_scenario(10.0);
    let reference = fly_in_one_domain("gw_one_domain", &text);
    let hosts = Hosts::new("gw_lockstep");
    let path = scenario(&hosts.dir, "scenario.toml", &text);
    let (a, b) = hosts.fly_through_gateways(&path, "lockstep");
    println!("gateway A: {a}\ngateway B: {b}");
    let plant_summary = json(&hosts.dir.join("plant_summary.json"));
    assert_eq!(number(&plant_summary, &["steps"]), 10_000.0);
    assert_eq!(number(&plant_summary, &["missing_commands"]), 0.0, "{plant_summary}");
    assert_eq!(number(&plant_summary, &["failsafe_episodes"]), 0.0, "{plant_summary}");
    let read = |dir: &Path| std::fs::read(dir.join("log.csv")).expect("log.csv");
    assert!(
        read(&reference) == read(&hosts.dir),
        "the plant's log across the link differs from the one-domain flight's"
    );
    // Every state crossed, and every command came back.
    let state = &a["services"]["gtm/plant/state"];
    let command = &a["services"]["gtm/controller/command"];
    assert!(number(state, &["sent"]) >= 10_000.0, "{a}");
    assert!(number(command, &["received"]) >= 10_000.0, "{a}");
    assert!(a["refused"].as_object().unwrap().values().all(|v| v == 0), "{a}");
    assert_eq!(a["peers"].as_array().map(Vec::len), Some(1), "{a}");
}

#[test]
fn real_time_at_one_kilohertz_through_the_gateways_answers_every_state_or_counts_it() {
    let _one_at_a_time = exclusive();
    let hosts = Hosts::new("gw_realtime");
    let path = scenario(&hosts.dir, "scenario.toml", &doublet_scenario(10.0));
    let (a, b) = hosts.fly_through_gateways(&path, "realtime");
    let p = json(&hosts.dir.join("plant_summary.json"));
    let steps = number(&p, &["steps"]);
    let (applied, late, missing) = (
        number(&p, &["commands_applied"]),
        number(&p, &["late_commands"]),
        number(&p, &["missing_commands"]),
    );
    println!(
        "through the gateways at 1 kHz: {steps} states, {applied} steps flown on a command, {late} answers after the \
         window, {missing} unanswered, {} FAILSAFE episodes; round trip p50 {} µs p99 {} µs p99.9 {} µs\n gateway A {a}\n gateway B {b}",
        number(&p, &["failsafe_episodes"]),
        number(&p, &["round_trip_us", "p50"]),
        number(&p, &["round_trip_us", "p99"]),
        number(&p, &["round_trip_us", "p999"]),
    );
    assert_eq!(steps, 10_000.0);
    // Every state crossed, every command the controller sent came back (but those in flight
    // when the gateways stopped), and each step was flown on an answer or counted unanswered.
    // (A controller answers the newest state it finds, so a state that arrived late beside
    // its successor gets no command of its own.)
    assert!(number(&a["services"]["gtm/plant/state"], &["sent"]) >= steps, "{a}");
    assert!(number(&b["services"]["gtm/plant/state"], &["received"]) >= steps, "{b}");
    let (sent, received) = (
        number(&b["services"]["gtm/controller/command"], &["sent"]),
        number(&a["services"]["gtm/controller/command"], &["received"]),
    );
    assert!(received + 2.0 >= sent, "{sent} commands sent, {received} crossed");
    assert_eq!(applied + missing, steps, "{p}");
    // Loose, CI-safe: most answers come back within the 0.5 ms window on a 2-core host that
    // runs the plant, the controller and both gateways.
    assert!(late <= 0.5 * steps, "{late} of {steps} answers after the window: {p}");
    assert!(
        missing <= 0.05 * steps && applied >= 0.95 * steps,
        "{missing} of {steps} states unanswered: {p}"
    );
}

/// The link fails: the controller's gateway is killed mid-flight. The controller's silence puts
/// the plant in FAILSAFE within its timeout, and it flies on; the gateway restarted, the
/// controller, still the holder, sees the plant's hold and answers again from what the plant
/// applied (bumpless), which ends the episode; the plant's summary lists it.
#[test]
fn a_killed_gateway_is_failsafe_for_the_plant_and_a_restarted_one_gives_the_controller_back() {
    let _one_at_a_time = exclusive();
    let hosts = Hosts::new("gw_kill");
    let path = scenario(&hosts.dir, "scenario.toml", &doublet_scenario(12.0));
    let (out_a, out_b) = (hosts.dir.join("gateway_a"), hosts.dir.join("gateway_b"));
    let gateway_a = hosts.plant_gateway(&out_a);
    let gateway_b = hosts.remote_gateway(&out_b);
    let (controller, plant) = hosts.fly(&path, "realtime");
    let watch = Watch::new(&hosts.plant_domain, "gw-kill-watch");
    let before = watch.until(3.0);
    assert_eq!(before.flags & plant_flags::FAILSAFE, 0, "FAILSAFE before the kill");
    gateway_b.signal(libc::SIGKILL);
    let killed = Instant::now();
    let failsafe = loop {
        let s = watch.newest(Duration::from_millis(200)).expect("plant states");
        if s.flags & plant_flags::FAILSAFE != 0 {
            break killed.elapsed();
        }
        assert!(killed.elapsed() < Duration::from_secs(2), "no FAILSAFE after the gateway was killed");
    };
    println!("FAILSAFE {:.1} ms after the gateway's SIGKILL (timeout 20 ms)", failsafe.as_secs_f64() * 1e3);
    assert!(failsafe < Duration::from_millis(250), "FAILSAFE {failsafe:?} after the kill");
    drop(gateway_b.finish(Duration::from_secs(5)));
    std::thread::sleep(Duration::from_secs(1));
    let restarted = hosts.remote_gateway(&out_b);
    let back = Instant::now();
    let taken = loop {
        let s = watch.newest(Duration::from_millis(200)).expect("plant states");
        if s.flags & plant_flags::FAILSAFE == 0 && s.authority_controller == before.authority_controller {
            break s;
        }
        assert!(back.elapsed() < Duration::from_secs(5), "the controller did not take authority again");
    };
    println!(
        "the controller flew the plant again {:.0} ms after the gateway's restart, at t = {:.3} s (epoch {}, as before: {})",
        back.elapsed().as_secs_f64() * 1e3,
        taken.header.sim_time_s,
        taken.authority_epoch,
        before.authority_epoch
    );
    assert_eq!(taken.authority_epoch, before.authority_epoch, "the holder came back; no other claimed");
    let (status, stderr) = plant.finish(Duration::from_secs(60));
    assert!(status.success(), "gtm-plant: {status}: {stderr}");
    let (status, stderr) = controller.finish(Duration::from_secs(20));
    assert!(status.success(), "gtm-controller: {status}: {stderr}");
    stop_gateway(restarted, &out_b);
    stop_gateway(gateway_a, &out_a);
    let p = json(&hosts.dir.join("plant_summary.json"));
    let episodes = p["failsafe"].as_array().expect("failsafe episodes");
    println!("FAILSAFE episodes: {}", p["failsafe"]);
    assert_eq!(number(&p, &["steps"]), 12_000.0, "the plant flew on");
    assert!(!episodes.is_empty() && episodes.iter().all(|e| e["end_s"].is_number()), "{}", p["failsafe"]);
    let first = &episodes[0];
    let start = number(first, &["start_s"]);
    assert!(start > before.header.sim_time_s && start < taken.header.sim_time_s, "{first}");
    assert_eq!(p["ended_in_failsafe"], false, "{p}");
    assert_eq!(
        first["holder"]["controller"].as_u64(),
        Some(u64::from(before.authority_controller)),
        "{first}"
    );
}

/// A Zenoh peer of the test's own, connecting to `endpoint` (with `user`/`password` if given).
fn rogue_peer(endpoint: &str, credentials: Option<(&str, &str)>) -> zenoh::Session {
    use zenoh::Wait;
    let auth = credentials
        .map(|(u, p)| format!("transport: {{ auth: {{ usrpwd: {{ user: \"{u}\", password: \"{p}\" }} }} }},"))
        .unwrap_or_default();
    let json5 = format!(
        "{{ mode: \"peer\", connect: {{ endpoints: [\"{endpoint}\"], timeout_ms: -1, exit_on_failure: false, \
           retry: {{ period_init_ms: 100, period_max_ms: 200 }} }}, \
           scouting: {{ multicast: {{ enabled: false }}, gossip: {{ enabled: false }} }}, {auth} }}"
    );
    zenoh::open(zenoh::Config::from_json5(&json5).expect("rogue config")).wait().expect("rogue session")
}

/// A command sample's bytes (a valid one but for its schema version's tag).
fn command_bytes() -> Vec<u8> {
    let c = schemas::wire::Command {
        header: schemas::wire::SampleHeader { sequence: 1, sent_ns: 1, sim_time_s: 0.0 },
        answers_state: 1,
        state_received_ns: 1,
        controller_id: 77,
        epoch: 1,
        controls: [0.0; 4],
    };
    // SAFETY: a plain-old-data wire sample (`schemas::wire`: every byte initialized).
    unsafe {
        std::slice::from_raw_parts(
            (&c as *const schemas::wire::Command).cast::<u8>(),
            std::mem::size_of_val(&c),
        )
    }
    .to_vec()
}

/// Wrong inputs across the link: samples tagged with another schema version are counted and
/// dropped, never published locally; a peer whose schema table differs stops the gateway at
/// connect with the error a local process gets.
#[test]
fn a_wrong_schema_version_across_the_link_is_refused() {
    use zenoh::Wait;
    let _one_at_a_time = exclusive();
    let hosts = Hosts::new("gw_schema");
    let out_a = hosts.dir.join("gateway_a");
    let gateway_a = hosts.plant_gateway(&out_a);
    // Not a gateway: it only puts commands of an older schema, and one of the wrong size.
    let rogue = rogue_peer(&hosts.endpoint, None);
    let key = format!("gtm/{}/controller/command", hosts.flight);
    let deadline = Instant::now() + Duration::from_secs(10);
    while rogue.info().peers_zid().wait().count() == 0 {
        assert!(Instant::now() < deadline, "the test's peer did not connect");
        std::thread::sleep(Duration::from_millis(50));
    }
    std::thread::sleep(Duration::from_millis(300));
    for _ in 0..5 {
        rogue.put(&key, command_bytes()).attachment(b"gtm.Command.v1".to_vec()).wait().unwrap();
    }
    rogue.put(&key, vec![0u8; 8]).attachment(b"gtm.Command.v2".to_vec()).wait().unwrap();
    std::thread::sleep(Duration::from_millis(500));
    let a = stop_gateway(gateway_a, &out_a);
    println!("gateway A after the foreign samples: {a}");
    assert_eq!(number(&a, &["refused", "schema"]), 5.0, "{a}");
    assert_eq!(number(&a, &["refused", "size"]), 1.0, "{a}");
    assert_eq!(number(&a["services"]["gtm/controller/command"], &["received"]), 0.0, "{a}");
    // A gateway built from another schema: it announces gtm.Command.v1.
    let gateway_a = hosts.plant_gateway(&out_a);
    let size = std::mem::size_of::<schemas::wire::Command>();
    let table = format!("gtm/controller/command gtm.Command.v1 {size}\n");
    let _schema = rogue
        .declare_queryable(format!("gtm/{}/@schema/{}", hosts.flight, rogue.zid()))
        .callback(move |q| {
            let _ = q.reply(q.key_expr().clone(), table.clone()).wait();
        })
        .wait()
        .unwrap();
    let (status, stderr) = gateway_a.finish(Duration::from_secs(10));
    println!("gateway A with a peer of another schema: {status}: {stderr}");
    assert_eq!(status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains("incompatible schema")
            && stderr.contains("gtm.Command.v2")
            && stderr.contains("gtm.Command.v1"),
        "{stderr}"
    );
}

/// Only the configured peers: with user/password authentication the plant's gateway admits
/// the remote gateway that holds the credentials and refuses a peer without them at the
/// handshake (it never becomes a peer, and its samples never arrive).
#[test]
fn a_peer_without_the_credentials_is_refused() {
    use zenoh::Wait;
    let _one_at_a_time = exclusive();
    let hosts = Hosts::new("gw_auth");
    let secret = hosts.dir.join("password");
    std::fs::write(&secret, "correct-horse\n").unwrap();
    let config = |side: &str, endpoint: (&str, &str)| {
        let path = hosts.dir.join(format!("{side}.toml"));
        let text = format!(
            "side = \"{side}\"\nflight = \"{}\"\n{} = [\"{}\"]\n[auth]\nuser = \"gtm\"\npassword_file = \"{}\"\n",
            hosts.flight,
            endpoint.0,
            endpoint.1,
            secret.display()
        );
        std::fs::write(&path, text).unwrap();
        path
    };
    let (plant_toml, remote_toml) =
        (config("plant", ("listen", &hosts.endpoint)), config("remote", ("connect", &hosts.endpoint)));
    let (out_a, out_b) = (hosts.dir.join("gateway_a"), hosts.dir.join("gateway_b"));
    let spawn = |domain: &str, toml: &Path, out: &Path| {
        let args = [
            "--prefix",
            domain,
            "--config",
            toml.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--quiet",
        ];
        Proc::spawn("gtm-gateway", &args)
    };
    let gateway_a = spawn(&hosts.plant_domain, &plant_toml, &out_a);
    let intruder = rogue_peer(&hosts.endpoint, None);
    let wrong = rogue_peer(&hosts.endpoint, Some(("gtm", "wrong")));
    let gateway_b = spawn(&hosts.remote_domain, &remote_toml, &out_b);
    std::thread::sleep(Duration::from_secs(2));
    let key = format!("gtm/{}/controller/command", hosts.flight);
    for peer in [&intruder, &wrong] {
        peer.put(&key, command_bytes()).attachment(b"gtm.Command.v2".to_vec()).wait().unwrap();
    }
    std::thread::sleep(Duration::from_millis(300));
    let (intruders, wrongs) =
        (intruder.info().peers_zid().wait().count(), wrong.info().peers_zid().wait().count());
    let (a, b) = (stop_gateway(gateway_a, &out_a), stop_gateway(gateway_b, &out_b));
    println!("peers of the intruder {intruders}, of the wrong password {wrongs}; gateway A {a}");
    assert_eq!((intruders, wrongs), (0, 0), "a peer without the credentials connected");
    assert_eq!(a["peers"].as_array().map(Vec::len), Some(1), "{a}");
    assert_eq!(b["peers"].as_array().map(Vec::len), Some(1), "{b}");
    assert_eq!(number(&a["services"]["gtm/controller/command"], &["received"]), 0.0, "{a}");
    assert!(a["refused"].as_object().unwrap().values().all(|v| v == 0), "{a}");
}

impl Hosts {
    /// `gtm fly` at one end of the link in `domain`, writing to `out`: `end` is
    /// `--remote-controller` (listening on the hosts' endpoint) or `--remote-plant`
    /// (connecting to it).
    fn gtm_fly(&self, end: &str, domain: &str, out: &Path, path: &Path, extra: &[&str]) -> Proc {
        let endpoint = if end == "--remote-controller" { "--listen" } else { "--connect" };
        let (s, o) = (path.to_str().unwrap(), out.to_str().unwrap());
        let args = ["fly", end, endpoint, &self.endpoint, "--flight", &self.flight, "--prefix", domain];
        Proc::spawn("gtm", &[&args[..], &["--scenario", s, "--out", o, "--no-plots"], extra].concat())
    }

    /// Both ends flown by `gtm fly`, the controller's host first (it waits for the plant's),
    /// until both have exited 0; returns their stdout-less stderr and the two directories.
    fn gtm_fly_both(&self, path: &Path, plant_extra: &[&str], during: impl FnOnce()) -> (PathBuf, PathBuf) {
        let (out_a, out_b) = (self.dir.join("host_a"), self.dir.join("host_b"));
        let b = self.gtm_fly("--remote-plant", &self.remote_domain, &out_b, path, &[]);
        std::thread::sleep(Duration::from_millis(500));
        let a = self.gtm_fly("--remote-controller", &self.plant_domain, &out_a, path, plant_extra);
        during();
        let (status, stderr) = a.finish(Duration::from_secs(300));
        assert!(status.success(), "gtm fly --remote-controller: {status}: {stderr}");
        println!("plant's host:\n{stderr}");
        let (status, stderr) = b.finish(Duration::from_secs(60));
        assert!(status.success(), "gtm fly --remote-plant: {status}: {stderr}");
        println!("controller's host:\n{stderr}");
        for domain in [&self.plant_domain, &self.remote_domain] {
            assert_domain_gone(domain);
        }
        (out_a, out_b)
    }
}

/// `gtm fly --remote-controller` on one "host" and `gtm fly --remote-plant` on the other fly
/// the scenario in lockstep as one `gtm fly --lockstep` does: the plant's log and the
/// controller's log are bit-identical to the one-host flight's, each end's summary names the
/// link, and nothing of either domain is left.
#[test]
fn gtm_fly_across_hosts_in_lockstep_logs_what_one_host_logs() {
    let _one_at_a_time = exclusive();
    let text = doublet_scenario(4.0);
    let one_host = scratch_dir("gw_fly_one_host");
    let path = scenario(&one_host, "scenario.toml", &text);
    let (s, d) = (path.to_str().unwrap(), one_host.to_str().unwrap());
    let p = prefix("gw_fly_one_host");
    let fly = Proc::spawn(
        "gtm",
        &["fly", "--lockstep", "--no-bridge", "--no-plots", "--prefix", &p, "--scenario", s, "--out", d],
    );
    let (status, stderr) = fly.finish(Duration::from_secs(300));
    assert!(status.success(), "gtm fly --lockstep: {status}: {stderr}");
    let hosts = Hosts::new("gw_fly_lockstep");
    let path = scenario(&hosts.dir, "scenario.toml", &text);
    let (a, b) = hosts.gtm_fly_both(&path, &["--lockstep", "--no-bridge"], || ());
    let same = |name: &str, dir: &Path| {
        let read = |d: &Path| std::fs::read(d.join(name)).unwrap_or_else(|e| panic!("{name} in {d:?}: {e}"));
        assert!(read(&one_host) == read(dir), "{name} across hosts differs from the one-host flight's");
    };
    same("log.csv", &a);
    same("controller.csv", &b);
    let (fa, fb) = (json(&a.join("fly_summary.json")), json(&b.join("fly_summary.json")));
    assert_eq!(number(&fa, &["plant", "steps"]), 4000.0, "{fa}");
    assert_eq!(number(&fa, &["plant", "missing_commands"]), 0.0, "{fa}");
    assert_eq!(fa["flight"].as_str(), Some(hosts.flight.as_str()), "{fa}");
    assert_eq!(fa["gateway"]["peers"].as_array().map(Vec::len), Some(1), "{fa}");
    assert!(fa["controller"].is_null(), "the plant's host ran no controller: {fa}");
    let flags = number(&fb, &["plant_last_status", "flags"]) as u32;
    assert_ne!(flags & plant_flags::FINISHED, 0, "{fb}");
    assert_eq!(number(&fb, &["controller", "commands_sent"]), 4001.0, "{fb}");
    assert_eq!(number(&fb, &["gateway", "services", "gtm/plant/state", "received"]), 4001.0, "{fb}");
}

/// Real time across hosts with the link broken mid-flight: the controller's host's gateway is
/// killed; its `gtm fly` restarts it and lists the episode; the plant was in FAILSAFE within
/// its timeout meanwhile, flew on, and the controller took it back.
#[test]
fn gtm_fly_across_hosts_restarts_a_killed_gateway_and_the_plant_flies_on() {
    let _one_at_a_time = exclusive();
    let hosts = Hosts::new("gw_fly_kill");
    let path = scenario(&hosts.dir, "scenario.toml", &doublet_scenario(8.0));
    let mut at = 0.0;
    let (a, b) = hosts.gtm_fly_both(&path, &["--no-bridge"], || {
        let watch = Watch::new(&hosts.plant_domain, "gw-fly-kill-watch");
        at = watch.until(3.0).header.sim_time_s;
        signal(pid_of("gtm-gateway", &hosts.remote_domain), libc::SIGKILL);
    });
    let (fa, fb) = (json(&a.join("fly_summary.json")), json(&b.join("fly_summary.json")));
    let episodes = &fb["supervision"]["episodes"];
    println!(
        "killed at t = {at:.3} s; the controller's host's episodes {episodes}; the plant's FAILSAFE {}",
        fa["plant"]["failsafe"]
    );
    assert_eq!(episodes.as_array().map(Vec::len), Some(1), "{fb}");
    assert_eq!(episodes[0]["process"], "gtm-gateway", "{fb}");
    assert_eq!(episodes[0]["restart"]["generation"], 2, "{fb}");
    assert_eq!(number(&fb, &["supervision", "restarts", "gateway"]), 1.0, "{fb}");
    let plant = &fa["plant"];
    assert_eq!(number(plant, &["steps"]), 8000.0, "the plant flew on: {fa}");
    assert_eq!(plant["ended_in_failsafe"], false, "{fa}");
    let failsafe = plant["failsafe"].as_array().expect("FAILSAFE intervals");
    let first = failsafe.iter().find(|i| number(i, &["start_s"]) >= at).expect("a FAILSAFE after the kill");
    let (start, end) = (number(first, &["start_s"]), number(first, &["end_s"]));
    // The timeout (20 ms) and a loose margin for the kill's delivery on a loaded host.
    assert!(start - at < 0.5, "FAILSAFE at {start} s, the gateway killed at {at} s");
    assert!(end - start < 5.0, "the controller was back at {end} s only: {first}");
}

/// What a user gets wrong: `--remote-plant` with a mode or a bridge (the plant's host decides
/// those), endpoints without their end, a wait out of range; and a plant's host that never
/// answers, which is an error naming the wait, with nothing of the domain left behind.
#[test]
fn gtm_fly_across_hosts_refuses_wrong_arguments_and_a_silent_plant_host() {
    let dir = scratch_dir("gw_fly_wrong");
    let refused = |args: &[&str], code: i32, says: &str| {
        let (status, stderr) =
            Proc::spawn("gtm", &[&["fly"][..], args].concat()).finish(Duration::from_secs(60));
        assert_eq!(status.code(), Some(code), "gtm fly {args:?}: {stderr}");
        assert!(stderr.contains(says), "gtm fly {args:?}: expected '{says}' in: {stderr}");
    };
    refused(&["--remote-plant", "--lockstep"], 2, "--lockstep");
    refused(&["--remote-plant", "--gcs", "127.0.0.1:14550"], 2, "--gcs");
    refused(&["--remote-plant", "--remote-controller"], 2, "--remote-controller");
    refused(&["--listen", "tcp/127.0.0.1:7447"], 2, "--remote-controller");
    refused(&["--remote-controller", "--connect", "tcp/127.0.0.1:7447"], 1, "--connect");
    refused(&["--remote-plant", "--listen", "tcp/127.0.0.1:7447"], 1, "--listen");
    refused(&["--flight", "f"], 2, "--flight");
    refused(&["--remote-plant", "--link-wait", "0.5"], 1, "--link-wait");
    let p = prefix("gw_fly_silent");
    let out = dir.join("silent");
    let endpoint = format!("tcp/127.0.0.1:{}", free_port());
    let o = out.to_str().unwrap();
    let args = ["--remote-plant", "--connect", &endpoint, "--link-wait", "2", "--prefix", &p, "--out", o];
    refused(&args, 1, "no word from the plant's host within 2 s");
    assert_domain_gone(&p);
}

/// The user kills the controller's host's `gtm fly` outright mid-flight (its processes follow
/// it) and starts it again: the plant is in FAILSAFE meanwhile and flies on, the new
/// controller takes it back with the next epoch (bumpless, from what the plant applies), and
/// both ends finish normally.
#[test]
fn a_controller_host_killed_and_started_again_takes_the_plant_back() {
    let _one_at_a_time = exclusive();
    let hosts = Hosts::new("gw_fly_again");
    let path = scenario(&hosts.dir, "scenario.toml", &doublet_scenario(10.0));
    let (out_a, out_b) = (hosts.dir.join("host_a"), hosts.dir.join("host_b"));
    let a = hosts.gtm_fly("--remote-controller", &hosts.plant_domain, &out_a, &path, &["--no-bridge"]);
    let b = hosts.gtm_fly("--remote-plant", &hosts.remote_domain, &out_b, &path, &[]);
    let watch = Watch::new(&hosts.plant_domain, "gw-fly-again-watch");
    let before = watch.until(3.0);
    b.signal(libc::SIGKILL);
    drop(b.finish(Duration::from_secs(10)));
    let give_up = Instant::now() + Duration::from_secs(10);
    while ["gtm-controller", "gtm-gateway"].iter().any(|exe| !pids_of(exe, &hosts.remote_domain).is_empty()) {
        assert!(Instant::now() < give_up, "the killed gtm fly's processes are still running");
        std::thread::sleep(Duration::from_millis(20));
    }
    let gone = watch.newest(Duration::from_secs(1)).expect("plant states");
    let again = hosts.gtm_fly("--remote-plant", &hosts.remote_domain, &out_b, &path, &[]);
    let (status, stderr) = a.finish(Duration::from_secs(120));
    assert!(status.success(), "gtm fly --remote-controller: {status}: {stderr}");
    let (status, stderr) = again.finish(Duration::from_secs(60));
    assert!(status.success(), "the second gtm fly --remote-plant: {status}: {stderr}");
    // The plant's domain holds this test's watch still.
    assert_domain_gone(&hosts.remote_domain);
    let plant = json(&out_a.join("plant_summary.json"));
    println!(
        "killed at t = {:.3} s; its processes gone at t = {:.3} s; the plant's FAILSAFE {}",
        before.header.sim_time_s, gone.header.sim_time_s, plant["failsafe"]
    );
    assert_eq!(number(&plant, &["steps"]), 10_000.0, "{plant}");
    assert_eq!(plant["ended_in_failsafe"], false, "{plant}");
    assert_eq!(number(&plant, &["authority", "epoch"]), f64::from(before.authority_epoch + 1), "{plant}");
    let failsafe = plant["failsafe"].as_array().expect("FAILSAFE intervals");
    let episode =
        failsafe.iter().find(|i| number(i, &["start_s"]) >= before.header.sim_time_s).expect("the episode");
    assert!(number(episode, &["start_s"]) <= gone.header.sim_time_s + 0.5, "{episode}");
    assert_eq!(number(episode, &["holder", "epoch"]), f64::from(before.authority_epoch + 1), "{episode}");
    let b = json(&out_b.join("fly_summary.json"));
    assert_ne!(number(&b, &["plant_last_status", "flags"]) as u32 & plant_flags::FINISHED, 0, "{b}");
}

/// Credentials through `gtm fly`: the plant's host admits only peers with its `[auth]`
/// (`--gateway-config`). A controller's host with a wrong password is refused at Zenoh's
/// handshake, never hears from the plant and stops after `--link-wait` with an error that
/// names the credentials; one with the right password then flies the plant.
#[test]
fn gtm_fly_across_hosts_with_a_wrong_password_is_refused_and_the_right_one_flies() {
    let _one_at_a_time = exclusive();
    let hosts = Hosts::new("gw_fly_auth");
    let path = scenario(&hosts.dir, "scenario.toml", &doublet_scenario(1.0));
    let credentials = |name: &str, password: &str| {
        let secret = hosts.dir.join(format!("{name}.password"));
        std::fs::write(&secret, format!("{password}\n")).unwrap();
        let toml = hosts.dir.join(format!("{name}.toml"));
        let text = format!("[auth]\nuser = \"gtm\"\npassword_file = \"{}\"\n", secret.display());
        std::fs::write(&toml, text).unwrap();
        toml.to_str().unwrap().to_string()
    };
    let (right, wrong) = (credentials("right", "correct-horse"), credentials("wrong", "battery-staple"));
    let (out_a, out_b) = (hosts.dir.join("host_a"), hosts.dir.join("host_b"));
    let plant_end = ["--lockstep", "--no-bridge", "--gateway-config", &right, "--link-wait", "60"];
    let a = hosts.gtm_fly("--remote-controller", &hosts.plant_domain, &out_a, &path, &plant_end);
    let refused = hosts.gtm_fly(
        "--remote-plant",
        &hosts.remote_domain,
        &out_b,
        &path,
        &["--gateway-config", &wrong, "--link-wait", "3"],
    );
    let (status, stderr) = refused.finish(Duration::from_secs(60));
    println!("with the wrong password: {status}: {stderr}");
    assert_eq!(status.code(), Some(1), "{stderr}");
    assert!(stderr.contains("no word from the plant's host within 3 s"), "{stderr}");
    assert!(stderr.contains("credentials"), "{stderr}");
    assert_domain_gone(&hosts.remote_domain);
    let admitted =
        hosts.gtm_fly("--remote-plant", &hosts.remote_domain, &out_b, &path, &["--gateway-config", &right]);
    let (status, stderr) = a.finish(Duration::from_secs(120));
    assert!(status.success(), "gtm fly --remote-controller: {status}: {stderr}");
    let (status, stderr) = admitted.finish(Duration::from_secs(60));
    assert!(status.success(), "gtm fly --remote-plant with the right password: {status}: {stderr}");
    let fa = json(&out_a.join("fly_summary.json"));
    assert_eq!(number(&fa, &["plant", "steps"]), 1000.0, "{fa}");
    assert_eq!(number(&fa, &["plant", "missing_commands"]), 0.0, "{fa}");
    assert_eq!(fa["gateway"]["peers"].as_array().map(Vec::len), Some(1), "only the admitted peer: {fa}");
}
