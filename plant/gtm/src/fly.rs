//! `gtm fly`: the main job. Starts the controller, MAVLink bridge and plant processes
//! (siblings of the `gtm` executable) in a fresh iceoryx2 domain, publishes the scenario's
//! reference profile, flies the scenario closed loop (real time by default, `--lockstep` as
//! fast as possible) under the supervisor of [`super::supervise`] (a failed or hung controller
//! or bridge is an episode answered by the restart policy), stops the bridge when the plant is
//! done, reaps the children, removes the domain, and prints and writes the summary with plots.
//!
//! Across hosts (docs/runtime.md §12), one `gtm fly` runs on each: `--remote-controller` on
//! the plant's host (the plant, the bridge and a listening `gtm-gateway`, no controller) and
//! `--remote-plant` on the controller's (the controller and a connecting gateway, started once
//! the plant's host has answered with its reference profile).

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::Command as Process;
use std::time::{Duration, Instant};

use schemas::services;
use schemas::summary::{BridgeSummary, ControllerSummary, LatencyUs, PlantSummary, Tracking};
use schemas::timing::CpuShare;
use schemas::wire::{plant_flags, ReferenceProfile, SampleHeader};

use super::supervise::{self, Policy, Recipe, Role, Supervision, Supervisor};
use super::CliError;
use plant::sim::scenario::load_flight;
use plant::sim::{self, Log};

/// What `gtm fly` is asked.
#[derive(Clone, Debug)]
pub struct FlyArgs {
    /// Flight scenario; the built-in 60 s flight when absent.
    pub scenario: Option<PathBuf>,
    /// Model order instead of the scenario's `[model] n`.
    pub n: Option<usize>,
    /// Output directory.
    pub out: PathBuf,
    /// Lockstep instead of real time.
    pub lockstep: bool,
    /// iceoryx2 domain; a fresh one per run when absent.
    pub prefix: Option<String>,
    /// Write plots.
    pub plots: bool,
    /// SCHED_FIFO priority of the plant (the controller gets one less), real time only.
    pub rt_priority: Option<i32>,
    /// The control law, instead of the scenario's `[controller] law`.
    pub law: Option<schemas::config::Law>,
    /// Start the MAVLink bridge, with this ground station address instead of the scenario's
    /// `[bridge] gcs` when given; no bridge when `None`.
    pub bridge: Option<Option<String>>,
    /// What to do when the controller or the bridge fails (docs/runtime.md §9).
    pub policy: Policy,
    /// A flight across hosts: this host's end of it; `None` flies everything here.
    pub link: Option<Link>,
}

/// This host's end of a flight across hosts.
#[derive(Clone, Debug, PartialEq)]
pub enum End {
    /// The plant (and the bridge) fly here, for a controller on another host; the gateway
    /// listens on these endpoints (the gateway's default when empty: loopback).
    Plant {
        /// `--listen` endpoints.
        listen: Vec<String>,
    },
    /// The controller flies here, against the plant of the host at these endpoints (the
    /// gateway's default when empty: loopback).
    Controller {
        /// `--connect` endpoints.
        connect: Vec<String>,
    },
}

/// A flight across hosts through a pair of `gtm-gateway`s (docs/runtime.md §12).
#[derive(Clone, Debug, PartialEq)]
pub struct Link {
    /// Which end this host is.
    pub end: End,
    /// The flight's name on Zenoh: both hosts must give the same.
    pub flight: String,
    /// The gateway's configuration file (TLS, authentication, services).
    pub config: Option<PathBuf>,
    /// How long one end waits for the other: the plant for its first command, the
    /// controller's host for the plant's (and the longest silence of the plant's host it
    /// bears before the flight counts as lost).
    pub wait: Duration,
}

impl Link {
    /// The longest wait `--link-wait` takes, s.
    pub const LONGEST_WAIT_S: f64 = 86_400.0;

    /// The link from the command line, checked: `wait_s` 1 s to a day.
    pub fn new(end: End, flight: String, config: Option<PathBuf>, wait_s: f64) -> Result<Self, CliError> {
        if !(1.0..=Self::LONGEST_WAIT_S).contains(&wait_s) {
            return Err(CliError::Argument {
                name: "--link-wait",
                reason: format!("{wait_s} s: must be 1 to {} s", Self::LONGEST_WAIT_S),
            });
        }
        Ok(Self { end, flight, config, wait: Duration::from_secs_f64(wait_s) })
    }

    /// The gateway of this end in domain `prefix`, its summary in `out`.
    fn gateway(&self, prefix: &str, out: &Path) -> Result<Process, CliError> {
        let mut p = Process::new(sibling(Role::Gateway.name())?);
        p.arg("--prefix").arg(prefix).arg("--flight").arg(&self.flight).arg("--out").arg(out).arg("--quiet");
        if let Some(c) = &self.config {
            p.arg("--config").arg(c);
        }
        let (side, option, endpoints) = match &self.end {
            End::Plant { listen } => ("plant", "--listen", listen),
            End::Controller { connect } => ("remote", "--connect", connect),
        };
        p.args(["--side", side]);
        for e in endpoints {
            p.arg(option).arg(e);
        }
        Ok(p)
    }

    /// The command to run on the other host, for the message at the start.
    fn other_end(&self, scenario: Option<&Path>) -> String {
        let connect = match &self.end {
            End::Plant { listen } => listen.iter().map(|e| format!(" --connect {e}")).collect::<String>(),
            End::Controller { .. } => String::new(),
        };
        let scenario = scenario.map_or(String::new(), |s| format!(" --scenario {}", s.display()));
        format!("gtm fly --remote-plant --flight {}{connect}{scenario}", self.flight)
    }
}

/// A flight that reached its end.
#[derive(Clone, Debug)]
pub struct Flown {
    /// The summary, as printed.
    pub text: String,
    /// No controller had authority at the end: the plant flew its last step on the failsafe
    /// hold (a controller was lost and not restarted). `gtm fly` then exits with
    /// [`FLOWN_IN_FAILSAFE`].
    pub ended_in_failsafe: bool,
}

/// The exit code of a `gtm fly` whose flight ended in FAILSAFE.
pub const FLOWN_IN_FAILSAFE: u8 = 3;

/// The executable `name` beside the running one.
pub(crate) fn sibling(name: &str) -> Result<PathBuf, CliError> {
    let exe =
        std::env::current_exe().map_err(|e| CliError::output("gtm", format!("cannot locate itself: {e}")))?;
    let path = exe.with_file_name(name);
    if path.is_file() {
        Ok(path)
    } else {
        Err(CliError::output(
            path.display(),
            format!(
                "{name} is missing beside gtm; build every process with `cargo build --release --workspace`"
            ),
        ))
    }
}

/// The MAVLink bridge's process name.
const BRIDGE: &str = "gtm-bridge";

/// A copy of `p`'s program and arguments (a generation's command line is built anew for
/// each start).
fn clone_command(p: &Process) -> Process {
    let mut copy = Process::new(p.get_program());
    copy.args(p.get_args());
    copy
}

/// The `gtm swap` command line that changes the law of the flight in domain `prefix`.
fn swap_command(prefix: &str, scenario: Option<&Path>) -> String {
    let scenario = scenario.map_or(String::new(), |s| format!(" --scenario {}", s.display()));
    format!("gtm swap --prefix {prefix} --law <baseline|mrac|ocm>{scenario}")
}

/// Flies the scenario under the supervisor; returns the printed summary and how it ended.
pub fn run_fly(args: &FlyArgs) -> Result<Flown, CliError> {
    if let Some(link @ Link { end: End::Controller { .. }, .. }) = &args.link {
        return run_controller_host(args, link);
    }
    let (scenario, source, base) = load_flight(args.scenario.as_deref(), args.n).map_err(CliError::Sim)?;
    let prepared = sim::prepare(scenario, &source, &base).map_err(CliError::Sim)?;
    let plant_exe = sibling("gtm-plant")?;
    let controller_exe = sibling("gtm-controller")?;
    std::fs::create_dir_all(&args.out).map_err(|e| CliError::output(args.out.display(), e))?;
    let prefix = flight_prefix(args);
    services::remove_dead_nodes(&prefix).map_err(ipc)?;
    let node = services::node(&prefix, "gtm-fly").map_err(ipc)?;
    let reference = services::reference_sender(&node).map_err(ipc)?;
    let status = services::plant_status_receiver(&node).map_err(ipc)?;
    let mut profile =
        prepared.scenario.reference_profile(prepared.trim.theta_rad, prepared.trim.airspeed_m_s);
    profile.header = SampleHeader { sequence: 1, sent_ns: schemas::monotonic_ns(), sim_time_s: 0.0 };
    reference.send(&profile).map_err(ipc)?;
    let mode = if args.lockstep { "lockstep" } else { "realtime" };
    let common = |exe: &Path| {
        let mut p = Process::new(exe);
        p.arg("--prefix").arg(&prefix).arg("--quiet");
        if let Some(s) = &args.scenario {
            p.arg("--scenario").arg(s);
        }
        p
    };
    let with_order = |mut p: Process| {
        if let Some(n) = args.n {
            p.arg("--n").arg(n.to_string());
        }
        p
    };
    let mut controller = with_order(common(&controller_exe));
    if let Some(law) = args.law {
        controller.args(["--law", law.name()]);
    }
    let mut plant = with_order(common(&plant_exe));
    plant.args(["--mode", mode]).arg("--out").arg(&args.out);
    if let Some(link) = &args.link {
        plant.arg("--first-command-wait").arg(link.wait.as_secs_f64().to_string());
    }
    if let (Some(p), false) = (args.rt_priority, args.lockstep) {
        // One priority for both: with two cores the controller shares one with the plant's
        // elastic thread, which polls (yielding) for its job as the controller computes it;
        // below that thread's priority the controller was held off until the poll ended
        // (plant→controller p50 67 µs against 10 µs).
        let p = p.to_string();
        plant.arg("--rt-priority").arg(&p);
        controller.arg("--rt-priority").arg(&p);
    }
    remove_stale_outputs(&args.out);
    let out = args.out.clone();
    let controller_recipe: Recipe = Box::new(move |generation| {
        let dir = supervise::controller_out(&out, generation);
        let mut p = clone_command(&controller);
        p.arg("--out").arg(&dir);
        if generation > 1 {
            std::fs::create_dir_all(&dir).map_err(|e| CliError::output(dir.display(), e))?;
            let _ = std::fs::remove_file(dir.join("controller_summary.json"));
            // The profile is in the reference service's history already.
            p.args(["--reference-wait", "2"]);
        } else {
            p.args(["--reference-wait", "10"]);
        }
        Ok(p)
    });
    let mut processes: Vec<(Role, Recipe)> = match &args.link {
        None => vec![(Role::Controller, controller_recipe)],
        Some(link) => {
            let gateway = link.gateway(&prefix, &args.out)?;
            vec![(Role::Gateway, Box::new(move |_| Ok(clone_command(&gateway))))]
        }
    };
    if let Some(gcs) = &args.bridge {
        let mut bridge = common(&sibling(BRIDGE)?);
        bridge.arg("--out").arg(&args.out);
        if let Some(address) = gcs {
            bridge.arg("--gcs").arg(address);
        }
        processes.push((Role::Bridge, Box::new(move |_| Ok(clone_command(&bridge)))));
    }
    processes.push((Role::Plant, Box::new(move |_| Ok(clone_command(&plant)))));
    let started = Instant::now();
    let supervisor = Supervisor::start(processes, args.policy)?;
    eprintln!(
        "gtm fly: {} ({mode}, {:.0} s) in iceoryx2 domain '{prefix}'; controller restart: {}",
        prepared.scenario.name,
        prepared.scenario.duration_s,
        args.policy.restart.name()
    );
    match &args.link {
        None => eprintln!(
            "gtm fly: to change the law in flight: {}",
            swap_command(&prefix, args.scenario.as_deref())
        ),
        Some(link) => eprintln!(
            "gtm fly: the plant waits {:.0} s for its controller from another host, flight '{}'; run there: {}",
            link.wait.as_secs_f64(),
            link.flight,
            link.other_end(args.scenario.as_deref())
        ),
    }
    let floor = (!args.lockstep)
        .then(|| HostFloor::start(prepared.scenario.integrator.coupling_rate_hz, args.rt_priority));
    let seen = supervisor.run(Some(&reference), &status, prepared.scenario.duration_s);
    let floor = floor.map(HostFloor::stop);
    drop((reference, status, node));
    // Every process the flight started is gone: what is left of the domain in /dev/shm goes
    // too (a node still alive in it, a `gtm swap` of the user's, keeps it).
    let _ = services::remove_domain(&prefix);
    let seen = seen?;
    if let Some(why) = &seen.startup_failure {
        return Err(CliError::output("gtm fly", format!("{why} (see its message above)")));
    }
    let wall = started.elapsed().as_secs_f64();
    warn_lost_helpers(&seen);
    let plant_ok = seen.plant_exit.is_some_and(|e| e.success());
    if !plant_ok {
        let exit = seen.plant_exit.map_or("an unknown status".into(), |e| supervise::describe(&e));
        let kept = write_crash_summary(args, mode, &prefix, &seen)?;
        return Err(CliError::output(
            "gtm-plant",
            format!(
                "ended with {exit} at t = {:.1} s (its last status); the flight is over. Kept in {}: {kept}",
                seen.last_sim_time_s,
                args.out.display()
            ),
        ));
    }
    report(args, mode, &prefix, wall, floor.as_ref(), &seen)
}

fn ipc(e: services::IpcError) -> CliError {
    CliError::output("iceoryx2", e)
}

/// The flight's iceoryx2 domain: `--prefix`, or a fresh one per run.
fn flight_prefix(args: &FlyArgs) -> String {
    args.prefix.clone().unwrap_or_else(|| format!("gtm_fly_{}", std::process::id()))
}

/// Outputs an earlier flight left in `out` must not pass for this one's.
fn remove_stale_outputs(out: &Path) {
    for name in
        ["controller_summary.json", "bridge_summary.json", "plant_summary.json", "gateway_summary.json"]
    {
        let _ = std::fs::remove_file(out.join(name));
    }
}

/// A warning for each helper (the bridge, the gateway) that failed and was not restarted:
/// the ground station's view or the link is lost, not the flight.
fn warn_lost_helpers(seen: &Supervision) {
    let lost = [(Role::Bridge, seen.bridge_failed), (Role::Gateway, seen.gateway_failed)];
    for (role, exit) in lost {
        if let Some(code) = exit {
            eprintln!(
                "gtm fly: warning: {} ended with {}; the flight went on without it",
                role.name(),
                supervise::describe(&code)
            );
        }
    }
}

/// The controller's end of a flight across hosts: a gateway connecting to the plant's host,
/// and, once that host's reference profile has crossed (the link is up, the plant ready), the
/// controller under the supervisor until the plant's status says FINISHED.
fn run_controller_host(args: &FlyArgs, link: &Link) -> Result<Flown, CliError> {
    let (scenario, ..) = load_flight(args.scenario.as_deref(), args.n).map_err(CliError::Sim)?;
    let controller_exe = sibling(Role::Controller.name())?;
    std::fs::create_dir_all(&args.out).map_err(|e| CliError::output(args.out.display(), e))?;
    let prefix = flight_prefix(args);
    services::remove_dead_nodes(&prefix).map_err(ipc)?;
    let node = services::node(&prefix, "gtm-fly").map_err(ipc)?;
    let reference = services::reference_receiver(&node).map_err(ipc)?;
    let status = services::plant_status_receiver(&node).map_err(ipc)?;
    remove_stale_outputs(&args.out);
    let mut controller = Process::new(controller_exe);
    controller.arg("--prefix").arg(&prefix).arg("--quiet");
    if let Some(s) = &args.scenario {
        controller.arg("--scenario").arg(s);
    }
    if let Some(n) = args.n {
        controller.arg("--n").arg(n.to_string());
    }
    if let Some(law) = args.law {
        controller.args(["--law", law.name()]);
    }
    if let Some(p) = args.rt_priority {
        controller.arg("--rt-priority").arg(p.to_string());
    }
    // The plant's silence it bears: the link's (the gateway reconnects), not the plant's end.
    controller.arg("--connect-timeout").arg(link.wait.as_secs_f64().to_string());
    let out = args.out.clone();
    let controller_recipe: Recipe = Box::new(move |generation| {
        let dir = supervise::controller_out(&out, generation);
        std::fs::create_dir_all(&dir).map_err(|e| CliError::output(dir.display(), e))?;
        let _ = std::fs::remove_file(dir.join("controller_summary.json"));
        let mut p = clone_command(&controller);
        // The profile is in the reference service's history already.
        p.arg("--out").arg(&dir).args(["--reference-wait", "2"]);
        Ok(p)
    });
    let gateway = link.gateway(&prefix, &args.out)?;
    let started = Instant::now();
    let mut supervisor = Supervisor::start(
        vec![(Role::Gateway, Box::new(move |_| Ok(clone_command(&gateway))))],
        args.policy,
    )?
    .plant_elsewhere(link.wait);
    eprintln!(
        "gtm fly: controller of flight '{}' in iceoryx2 domain '{prefix}', waiting up to {:.0} s for the plant's host (gtm fly --remote-controller there); controller restart: {}",
        link.flight,
        link.wait.as_secs_f64(),
        args.policy.restart.name()
    );
    let answered = wait_for_plant_host(&reference, &mut supervisor, link.wait);
    let seen = match answered {
        Ok(()) => {
            eprintln!("gtm fly: the plant's host answered; starting the controller");
            eprintln!(
                "gtm fly: to change the law in flight: {}",
                swap_command(&prefix, args.scenario.as_deref())
            );
            supervisor
                .add(Role::Controller, controller_recipe)
                .and_then(|()| supervisor.run(None, &status, scenario.duration_s))
        }
        Err(e) => {
            // Its gateway goes before the domain is removed.
            drop(supervisor);
            Err(e)
        }
    };
    drop((reference, status, node));
    let _ = services::remove_domain(&prefix);
    let seen = seen?;
    if let Some(why) = &seen.startup_failure {
        return Err(CliError::output("gtm fly", format!("{why} (see its message above)")));
    }
    warn_lost_helpers(&seen);
    report_controller_host(args, link, &prefix, started.elapsed().as_secs_f64(), &seen)
}

/// Waits for the reference profile of the plant's host to cross (its `gtm fly` publishes it
/// before the plant starts), tending the gateway meanwhile.
fn wait_for_plant_host(
    reference: &services::Receiver<ReferenceProfile>,
    supervisor: &mut Supervisor,
    wait: Duration,
) -> Result<(), CliError> {
    let until = Instant::now() + wait;
    loop {
        if let Some(why) = supervisor.tend()? {
            return Err(CliError::output("gtm fly", format!("{why} (see its message above)")));
        }
        reference.refresh();
        if reference.try_receive().map_err(ipc)?.is_some() {
            return Ok(());
        }
        if services::termination_requested() {
            return Err(CliError::output("gtm fly", "stopped by a signal before the plant's host answered"));
        }
        if Instant::now() >= until {
            return Err(CliError::output(
                "gtm fly",
                format!(
                    "no word from the plant's host within {:.0} s: is `gtm fly --remote-controller` running there, with the same --flight? Does --connect name its --listen endpoint, and do both ends give the same credentials ([auth] and [tls] of --gateway-config; a peer without them is refused)?",
                    wait.as_secs_f64()
                ),
            ));
        }
        std::thread::sleep(Duration::from_millis(10));
    }
}

/// The summary of the controller's end of a flight across hosts: the law and tracking from
/// the controller's summary, the link from the gateway's, the episodes.
fn report_controller_host(
    args: &FlyArgs,
    link: &Link,
    prefix: &str,
    wall: f64,
    seen: &Supervision,
) -> Result<Flown, CliError> {
    let latest = latest_controller(&args.out, seen.generations.controller)?;
    let mut t = String::new();
    let _ = writeln!(
        t,
        "closed-loop flight across hosts, the controller's end: flight '{}' in domain '{prefix}'",
        link.flight
    );
    let last = seen.last_status;
    let _ = writeln!(
        t,
        "plant          on the other host (its summary is there); last status at t = {:.2} s{}; {wall:.1} s in all",
        seen.last_sim_time_s,
        last.map_or(" (none arrived)", |s| if s.flags & plant_flags::FINISHED != 0 { ", finished" } else { "" })
    );
    match &latest {
        Some((generation, c)) => {
            controller_lines(&mut t, c, *generation, &args.out);
            let a = &c.state_age_us;
            // Lockstep states have no deadline.
            let age = (a.samples > 0).then(|| {
                format!("; state age at the controller, after its deadline: p50 {:.1} µs, p99 {:.1} µs (the two hosts' clocks)", a.p50, a.p99)
            });
            let _ =
                writeln!(t, "controller     {} commands sent{}", c.commands_sent, age.unwrap_or_default());
        }
        None => {
            let _ = writeln!(
                t,
                "law            no controller summary: the controller was lost and not restarted"
            );
        }
    }
    let gateway = gateway_line(&mut t, &args.out)?;
    let supervision = supervision_json(args, seen, None);
    episode_lines(&mut t, &supervision);
    let _ = writeln!(
        t,
        "cpu            of one core: controller {}",
        latest.as_ref().map_or("-".to_string(), |(_, c)| cpu_share(&c.cpu))
    );
    let finished = last.is_some_and(|s| s.flags & plant_flags::FINISHED != 0);
    let ended_in_failsafe = finished && last.is_some_and(|s| s.flags & plant_flags::FAILSAFE != 0);
    if !finished && seen.plant_lost.is_none() {
        let _ = writeln!(
            t,
            "stopped        by a signal at t = {:.2} s; the plant's host flies on (in FAILSAFE until a controller takes it)",
            seen.last_sim_time_s
        );
    }
    let combined = serde_json::json!({
        "mode": "remote-plant", "prefix": prefix, "flight": link.flight,
        "controller": latest.as_ref().map(|(_, c)| c), "gateway": gateway,
        "plant_last_status": last.map(|s| serde_json::json!({
            "sim_time_s": s.header.sim_time_s, "flags": s.flags,
            "authority": {"controller": s.authority_controller, "epoch": s.authority_epoch},
        })),
        "plant_lost": seen.plant_lost, "supervision": supervision
    });
    gtm_runtime::write_json(&args.out.join("fly_summary.json"), &combined)
        .map_err(|e| CliError::output("gtm fly", e))?;
    let mut files = vec!["fly_summary.json".to_string()];
    if let Some((g, _)) = &latest {
        let path = supervise::controller_out(&args.out, *g).join("controller.csv");
        files.insert(0, path.strip_prefix(&args.out).unwrap_or(&path).display().to_string());
        if args.plots {
            crate::plot::tracking(&read_log(&path)?, &args.out.join("tracking.svg"))?;
            files.push("tracking.svg".into());
        }
    }
    let _ = writeln!(t, "wrote          {} in {}", files.join(", "), args.out.display());
    if let Some(why) = &seen.plant_lost {
        return Err(CliError::output(
            "gtm fly",
            format!("{why}: the flight is lost. Kept in {}: {}", args.out.display(), files.join(", ")),
        ));
    }
    if ended_in_failsafe {
        let _ = writeln!(t, "ended          in FAILSAFE: no controller had authority at the end (exit code {FLOWN_IN_FAILSAFE})");
    }
    Ok(Flown { text: t, ended_in_failsafe })
}

/// The link's line from `gateway_summary.json` in `out` (none when the gateway wrote none);
/// returns the summary for `fly_summary.json`.
fn gateway_line(t: &mut String, out: &Path) -> Result<Option<serde_json::Value>, CliError> {
    let Some(g) = read_if_written::<serde_json::Value>(&out.join("gateway_summary.json"))? else {
        let _ = writeln!(t, "link           the gateway wrote no summary (see its message above)");
        return Ok(None);
    };
    let count = |service: &str, what: &str| g["services"][service][what].as_u64().unwrap_or(0);
    let refused: u64 = g["refused"].as_object().map_or(0, |r| r.values().filter_map(|v| v.as_u64()).sum());
    let peers = g["peers"].as_array().map_or(0, Vec::len);
    let _ = writeln!(
        t,
        "link           gtm-gateway ({} side, Zenoh {}): {peers} peer(s); states sent {} / received {}, commands sent {} / received {}; {refused} samples refused",
        g["side"].as_str().unwrap_or("?"),
        g["zenoh_id"].as_str().unwrap_or("?"),
        count("gtm/plant/state", "sent"),
        count("gtm/plant/state", "received"),
        count("gtm/controller/command", "sent"),
        count("gtm/controller/command", "received"),
    );
    Ok(Some(g))
}

/// The host's own floor: a bare sleep loop at the plant's rate (and priority), in a thread of
/// `gtm fly` beside the real-time flight.
struct HostFloor {
    stop: std::sync::Arc<std::sync::atomic::AtomicBool>,
    thread: std::thread::JoinHandle<schemas::timing::SleepLoopReport>,
}

impl HostFloor {
    fn start(rate_hz: f64, priority: Option<i32>) -> Self {
        let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
        let flag = stop.clone();
        let thread = std::thread::spawn(move || {
            if let Some(p) = priority {
                // Refused without the rights, like the plant's: then both run at normal priority.
                let _ = schemas::request_realtime_priority(p);
            }
            schemas::timing::bare_sleep_loop(Duration::from_secs_f64(1.0 / rate_hz), u64::MAX, &flag)
        });
        Self { stop, thread }
    }

    fn stop(self) -> schemas::timing::SleepLoopReport {
        self.stop.store(true, std::sync::atomic::Ordering::Relaxed);
        self.thread.join().unwrap_or_default()
    }
}

/// The law, structure and tracking lines from controller summary `c` of `generation`.
fn controller_lines(t: &mut String, c: &ControllerSummary, generation: u32, out: &Path) {
    if generation > 1 {
        let dir = supervise::controller_out(out, generation);
        let _ =
            writeln!(t, "controller     generation {generation} (restarted; its files in {})", dir.display());
    }
    let (rms, peak, m) = (&c.tracking.rms_error, &c.tracking.peak_error, &c.metrics);
    let _ = writeln!(
        t,
        "law            {}: against its reference model, pitch ISE {:.3e} rad² s (peak {:.3}°), bank ISE {:.3e} rad² s; ‖Θ‖ {:.3}",
        c.law.as_deref().unwrap_or("?"),
        m.pitch_ise,
        m.pitch_peak_error.to_degrees(),
        m.bank_ise,
        m.parameter_norm_final
    );
    let _ = writeln!(
        t,
        "structure      wing-root moment peak {:.3} MN m, RMS change {:.3} MN m; modal amplitude RMS {:.4}, modal rate RMS {:.4} 1/s",
        m.wing_root_moment_peak_nm / 1e6,
        m.wing_root_moment_rms_nm / 1e6,
        m.modal_amplitude_rms,
        m.modal_rate_rms
    );
    let deg = |k: usize| (rms[k].to_degrees(), peak[k].to_degrees());
    let _ = writeln!(t, "tracking       RMS (peak) error against the reference");
    let _ = writeln!(t, "  pitch        {:.3}° ({:.3}°)", deg(0).0, deg(0).1);
    let _ = writeln!(t, "  bank         {:.3}° ({:.3}°)", deg(1).0, deg(1).1);
    let shaped = deg(Tracking::SHAPED_BANK);
    let _ = writeln!(
        t,
        "    shaped     {:.3}° ({:.3}°) against the law's shaped bank command",
        shaped.0, shaped.1
    );
    let _ = writeln!(t, "  airspeed     {:.3} m/s ({:.3} m/s)", rms[2], peak[2]);
    let a = Tracking::ALTITUDE;
    let _ = writeln!(t, "  altitude     {:.2} m ({:.2} m)", rms[a], peak[a]);
}

/// The newest controller summary of the flight: of the last generation that wrote one, with
/// that generation.
fn latest_controller(out: &Path, generations: u32) -> Result<Option<(u32, ControllerSummary)>, CliError> {
    for g in (1..=generations.max(1)).rev() {
        let path = supervise::controller_out(out, g).join("controller_summary.json");
        if let Some(c) = read_if_written(&path)? {
            return Ok(Some((g, c)));
        }
    }
    Ok(None)
}

/// A process's CPU share from its summary: "0.93 (gtm-plant 0.61, gtm-elastic 0.32)".
fn cpu_share(cpu: &CpuShare) -> String {
    let threads: Vec<String> = cpu
        .threads
        .iter()
        .filter(|(_, t)| cpu.threads.len() > 1 && t.share >= 0.005)
        .map(|(name, t)| format!("{name} {:.2}", t.share))
        .collect();
    if threads.is_empty() {
        format!("{:.2}", cpu.share)
    } else {
        format!("{:.2} ({})", cpu.share, threads.join(", "))
    }
}

/// Reads a process's summary file as its type: a missing or renamed field is an error naming
/// the file and the field.
pub(crate) fn read_summary<T: for<'de> serde::Deserialize<'de>>(path: &Path) -> Result<T, CliError> {
    schemas::summary::read(path).map_err(|e| CliError::output("summary", e))
}

/// The summary at `path` as its type, `None` when the process did not write one.
pub(crate) fn read_if_written<T: for<'de> serde::Deserialize<'de>>(
    path: &Path,
) -> Result<Option<T>, CliError> {
    if path.is_file() {
        read_summary(path).map(Some)
    } else {
        Ok(None)
    }
}

pub(crate) fn read_log(path: &Path) -> Result<Log, CliError> {
    let text = std::fs::read_to_string(path).map_err(|e| CliError::output(path.display(), e))?;
    Log::from_csv(&text, &path.display().to_string()).map_err(|e| CliError::output(path.display(), e))
}

/// The combined summary: printed, and written as `fly_summary.json`; plots from the logs.
fn report(
    args: &FlyArgs,
    mode: &str,
    prefix: &str,
    wall: f64,
    floor: Option<&schemas::timing::SleepLoopReport>,
    seen: &Supervision,
) -> Result<Flown, CliError> {
    let plant: PlantSummary = read_summary(&args.out.join("plant_summary.json"))?;
    let latest = latest_controller(&args.out, seen.generations.controller)?;
    let mut t = String::new();
    let across = args.link.as_ref().map_or(String::new(), |l| {
        format!(", the plant's end of flight '{}' across hosts (its controller on the other)", l.flight)
    });
    let _ = writeln!(t, "closed-loop flight ({mode}) in domain '{prefix}'{across}");
    let _ = writeln!(
        t,
        "simulated      {:.2} s in {:.2} s of stepping ({:.1}x real time); {wall:.1} s in all",
        plant.sim_time_s, plant.wall_time_s, plant.real_time_factor
    );
    match &latest {
        Some((generation, c)) => controller_lines(&mut t, c, *generation, &args.out),
        None if args.link.is_some() => {
            let _ = writeln!(
                t,
                "law            flown by the controller on the other host (its summary and tracking are there)"
            );
        }
        None => {
            let _ = writeln!(
                t,
                "law            no controller summary: the controller was lost and not restarted"
            );
        }
    }
    let q = |l: &LatencyUs| format!("p50 {:.1} µs, p99 {:.1} µs, p99.9 {:.1} µs", l.p50, l.p99, l.p999);
    let _ = writeln!(t, "round trip     state→command→plant: {}", q(&plant.round_trip_us));
    let _ = writeln!(t, "  hops         plant→controller {}", q(&plant.plant_to_controller_us));
    let _ = writeln!(t, "               controller compute {}", q(&plant.controller_compute_us));
    let _ = writeln!(t, "               controller→plant {}", q(&plant.controller_to_plant_us));
    let _ = writeln!(
        t,
        "deadlines      {} steps: {} answered after the window, {} missing, {} overruns (miss ratio {:.4}); failsafe episodes {}",
        plant.steps,
        plant.late_commands,
        plant.missing_commands,
        plant.overruns,
        plant.deadline_miss_ratio,
        plant.failsafe_episodes
    );
    let supervision = supervision_json(args, seen, Some(&plant));
    episode_lines(&mut t, &supervision);
    if mode == "realtime" {
        let _ = writeln!(
            t,
            "schedule       period {:.0} µs, command window {:.0} µs; state published after its deadline {}",
            plant.schedule.period_s * 1e6,
            plant.schedule.command_window_s * 1e6,
            q(&plant.publish_lateness_us)
        );
        if let Some((_, c)) = &latest {
            let a = &c.state_age_us;
            let _ = writeln!(
                t,
                "  state age    at the controller, after the deadline: p50 {:.1} µs, p99 {:.1} µs, p99.9 {:.1} µs",
                a.p50, a.p99, a.p999
            );
        }
    }
    if let Some(h) = floor {
        let _ = writeln!(
            t,
            "host floor     a bare sleep loop beside the flight missed {} of {} periods (ratio {:.4}); wake lateness p50 {} µs, p99 {} µs{}",
            h.misses,
            h.periods,
            h.miss_ratio(),
            h.lateness_us[0],
            h.lateness_us[1],
            h.steal_share.map_or(String::new(), |s| format!("; hypervisor steal {:.2} % of CPU time", 100.0 * s))
        );
    }
    let _ = writeln!(
        t,
        "plant step     compute {}; integrator p50 {:.1} µs, p99 {:.1} µs; the rest of the step p50 {:.1} µs, p99 {:.1} µs (ratio {:.3}); publishing p50 {:.1} µs",
        q(&plant.step_compute_us),
        plant.integrator_step_us.p50,
        plant.integrator_step_us.p99,
        plant.step_overhead_us.p50,
        plant.step_overhead_us.p99,
        plant.overhead_ratio,
        plant.publishing_us.p50
    );
    let holder = plant
        .authority
        .map_or("none".to_string(), |h| format!("controller {} (epoch {})", h.controller, h.epoch));
    let _ = writeln!(
        t,
        "authority      {} change(s) of controller (swaps and restarts); holder at the end: {holder}",
        plant.authority_changes
    );
    let rejected: Vec<String> = plant.rejected.iter().map(|(k, n)| format!("{k} {n}")).collect();
    let _ = writeln!(t, "rejected       {}", rejected.join(", "));
    let gateway = match &args.link {
        Some(_) => gateway_line(&mut t, &args.out)?,
        None => None,
    };
    let bridge_summary = args.out.join("bridge_summary.json");
    let bridge: Option<BridgeSummary> = if args.bridge.is_some() && bridge_summary.is_file() {
        Some(read_summary(&bridge_summary)?)
    } else {
        None
    };
    if args.bridge.is_some() && bridge.is_none() {
        let _ = writeln!(t, "mavlink        the bridge stopped early (see its message above)");
    }
    if let Some(b) = &bridge {
        let _ = writeln!(
            t,
            "mavlink        udp {} → {}: {} states, sent {} messages; inbound {} datagrams, {} defects",
            b.local,
            b.gcs,
            b.states,
            b.sent.values().sum::<u64>(),
            b.datagrams,
            b.defects_total
        );
    }
    let _ = writeln!(
        t,
        "cpu            of one core: plant {}; controller {}{}",
        cpu_share(&plant.cpu),
        latest.as_ref().map_or("-".to_string(), |(_, c)| cpu_share(&c.cpu)),
        bridge.as_ref().map_or(String::new(), |b| format!("; bridge {}", cpu_share(&b.cpu)))
    );
    let host_floor = floor.map(|h| {
        serde_json::json!({
            "periods": h.periods, "misses": h.misses, "miss_ratio": h.miss_ratio(),
            "lateness_us": {"p50": h.lateness_us[0], "p99": h.lateness_us[1], "p999": h.lateness_us[2]},
            "steal_share": h.steal_share
        })
    });
    let combined = serde_json::json!({
        "mode": mode, "prefix": prefix, "flight": args.link.as_ref().map(|l| &l.flight),
        "plant": plant, "controller": latest.as_ref().map(|(_, c)| c),
        "bridge": bridge, "gateway": gateway, "host_floor": host_floor, "supervision": supervision
    });
    gtm_runtime::write_json(&args.out.join("fly_summary.json"), &combined)
        .map_err(|e| CliError::output("gtm fly", e))?;
    let mut files = vec!["log.csv".to_string()];
    let controller_csv =
        latest.as_ref().map(|(g, _)| supervise::controller_out(&args.out, *g).join("controller.csv"));
    if let Some(path) = &controller_csv {
        files.push(path.strip_prefix(&args.out).unwrap_or(path).display().to_string());
    }
    files.push("fly_summary.json".into());
    if args.plots {
        crate::plot::time_histories(
            &read_log(&args.out.join("log.csv"))?,
            &args.out.join("time_histories.svg"),
        )?;
        files.push("time_histories.svg".into());
        if let Some(path) = &controller_csv {
            crate::plot::tracking(&read_log(path)?, &args.out.join("tracking.svg"))?;
            files.push("tracking.svg".into());
        }
    }
    let _ = writeln!(t, "wrote          {} in {}", files.join(", "), args.out.display());
    let ended_in_failsafe = plant.ended_in_failsafe;
    if ended_in_failsafe {
        let _ = writeln!(t, "ended          in FAILSAFE: no controller had authority at the end (exit code {FLOWN_IN_FAILSAFE})");
    }
    Ok(Flown { text: t, ended_in_failsafe })
}

/// The supervision's record as JSON (`fly_summary.json`'s `supervision`): the policy, each
/// episode with the plant's FAILSAFE interval that followed it (from `plant`'s summary, when
/// there is one), the handovers and the restarts.
fn supervision_json(args: &FlyArgs, seen: &Supervision, plant: Option<&PlantSummary>) -> serde_json::Value {
    let intervals = plant.map_or(&[][..], |p| &p.failsafe);
    let mut used = 0;
    let episodes: Vec<serde_json::Value> = seen
        .episodes
        .iter()
        .map(|e| {
            // The first FAILSAFE interval not over before the episode (a controller's).
            let failsafe = (e.role == Role::Controller)
                .then(|| {
                    let k = intervals[used.min(intervals.len())..]
                        .iter()
                        .position(|i| i.end_s.is_none_or(|end| end >= e.sim_time_s - 0.2))?;
                    used += k + 1;
                    Some(intervals[used - 1])
                })
                .flatten();
            serde_json::json!({
                "process": e.role.name(), "what": e.what, "pid": e.pid, "generation": e.generation,
                "wall_s": e.wall_s, "sim_time_s": e.sim_time_s, "failsafe": failsafe,
                "restart": e.restart.as_ref().map(|r| serde_json::json!({
                    "wall_s": r.wall_s, "sim_time_s": r.sim_time_s, "generation": r.generation, "pid": r.pid
                })),
                "not_restarted": e.not_restarted,
            })
        })
        .collect();
    let handovers: Vec<serde_json::Value> = seen
        .handovers
        .iter()
        .map(|h| {
            serde_json::json!({
                "pid": h.pid, "wall_s": h.wall_s, "sim_time_s": h.sim_time_s,
                "holder": h.holder.map(|(id, epoch)| serde_json::json!({"controller": id, "epoch": epoch})),
            })
        })
        .collect();
    serde_json::json!({
        "policy": args.policy.restart.name(),
        "max_restarts": args.policy.max_restarts,
        "hang_grace_s": args.policy.hang_grace.as_secs_f64(),
        "restarts": {
            "controller": seen.generations.controller.saturating_sub(1),
            "bridge": seen.generations.bridge.saturating_sub(1),
            "gateway": seen.generations.gateway.saturating_sub(1),
        },
        "episodes": episodes,
        "handovers": handovers,
        "ended_in_failsafe": plant.map(|p| p.ended_in_failsafe),
    })
}

/// One line per episode and handover of `supervision` ([`supervision_json`]).
fn episode_lines(t: &mut String, supervision: &serde_json::Value) {
    let empty = Vec::new();
    let episodes = supervision["episodes"].as_array().unwrap_or(&empty);
    let handovers = supervision["handovers"].as_array().unwrap_or(&empty);
    if episodes.is_empty() && handovers.is_empty() {
        return;
    }
    let _ = writeln!(
        t,
        "episodes       {} (restart policy {})",
        episodes.len(),
        supervision["policy"].as_str().unwrap_or("?")
    );
    let num = |v: &serde_json::Value| v.as_f64().unwrap_or(f64::NAN);
    for e in episodes {
        let mut line = format!(
            "  t = {:.2} s (wall {:.2} s): {}",
            num(&e["sim_time_s"]),
            num(&e["wall_s"]),
            e["what"].as_str().unwrap_or("?")
        );
        let fs = &e["failsafe"];
        if fs.is_object() {
            match fs["end_s"].as_f64() {
                Some(end) => {
                    line += &format!(
                        "; FAILSAFE {:.3} s ({:.3}–{end:.3} s)",
                        end - num(&fs["start_s"]),
                        num(&fs["start_s"])
                    )
                }
                None => line += &format!("; FAILSAFE from {:.3} s to the end", num(&fs["start_s"])),
            }
        }
        if let Some(r) = e["restart"].as_object() {
            line += &format!(
                "; restarted at wall {:.2} s as generation {} (pid {})",
                num(&r["wall_s"]),
                r["generation"],
                r["pid"]
            );
        }
        if let Some(why) = e["not_restarted"].as_str() {
            line += &format!("; not restarted ({why})");
        }
        if let Some(h) = fs["holder"].as_object() {
            line += &format!("; then controller {} held authority (epoch {})", h["controller"], h["epoch"]);
        }
        let _ = writeln!(t, "{line}");
    }
    for h in handovers {
        let holder = h["holder"].as_object().map_or("another controller".to_string(), |x| {
            format!("controller {} (epoch {})", x["controller"], x["epoch"])
        });
        let _ = writeln!(
            t,
            "  t = {:.2} s (wall {:.2} s): controller {} handed over to {holder} (a swap; no failure)",
            num(&h["sim_time_s"]),
            num(&h["wall_s"]),
            h["pid"]
        );
    }
}

/// The plant failed: `fly_summary.json` with what there is (the supervision, and the other
/// processes' summaries, which they write when stopped), for the error message's list.
fn write_crash_summary(
    args: &FlyArgs,
    mode: &str,
    prefix: &str,
    seen: &Supervision,
) -> Result<String, CliError> {
    // What the processes left, as far as it reads: the plant's summary is usually missing.
    let plant: Option<PlantSummary> = read_summary(&args.out.join("plant_summary.json")).ok();
    let latest = latest_controller(&args.out, seen.generations.controller).ok().flatten();
    let bridge: Option<BridgeSummary> = read_summary(&args.out.join("bridge_summary.json")).ok();
    let combined = serde_json::json!({
        "mode": mode, "prefix": prefix, "plant": plant,
        "controller": latest.as_ref().map(|(_, c)| c),
        "bridge": bridge,
        "supervision": supervision_json(args, seen, plant.as_ref()),
        "plant_failed": true,
    });
    gtm_runtime::write_json(&args.out.join("fly_summary.json"), &combined)
        .map_err(|e| CliError::output("gtm fly", e))?;
    let mut kept: Vec<String> = ["log.csv", "plant_summary.json", "bridge_summary.json"]
        .iter()
        .filter(|name| args.out.join(name).is_file())
        .map(|name| name.to_string())
        .collect();
    if let Some((g, _)) = &latest {
        let dir = supervise::controller_out(&args.out, *g);
        let shown = |name: &str| {
            dir.join(name).strip_prefix(&args.out).map(|p| p.display().to_string()).unwrap_or_default()
        };
        kept.extend([shown("controller.csv"), shown("controller_summary.json")]);
    }
    kept.push("fly_summary.json".into());
    Ok(kept.join(", "))
}
