//! `gtm fly`: the main job. Starts the controller, MAVLink bridge and plant processes
//! (siblings of the `gtm` executable) in a fresh iceoryx2 domain, publishes the scenario's
//! reference profile, flies the scenario closed loop (real time by default, `--lockstep` as
//! fast as possible), stops the bridge when the plant is done, reaps the children, and prints
//! and writes the summary with plots.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::{Child, Command as Process, ExitStatus};
use std::time::{Duration, Instant};

use schemas::services;
use schemas::wire::SampleHeader;

use super::CliError;
use crate::process::load_flight;
use crate::sim::{self, Log};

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
}

fn fail(what: &str, reason: impl std::fmt::Display) -> CliError {
    CliError::Output { path: what.to_string(), reason: reason.to_string() }
}

/// The executable `name` beside the running one.
pub(crate) fn sibling(name: &str) -> Result<PathBuf, CliError> {
    let exe = std::env::current_exe().map_err(|e| fail("gtm", format!("cannot locate itself: {e}")))?;
    let path = exe.with_file_name(name);
    if path.is_file() {
        Ok(path)
    } else {
        Err(fail(
            &path.display().to_string(),
            format!(
                "{name} is missing beside gtm; build every process with `cargo build --release --workspace`"
            ),
        ))
    }
}

/// The MAVLink bridge's process name.
const BRIDGE: &str = "gtm-bridge";

/// Children, killed and reaped if the supervisor returns early.
struct Children(Vec<(&'static str, Child)>);

impl Drop for Children {
    fn drop(&mut self) {
        for (_, c) in &mut self.0 {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

/// Flies the scenario; returns the printed summary.
pub fn run_fly(args: &FlyArgs) -> Result<String, CliError> {
    let (scenario, source, base) = load_flight(args.scenario.as_deref(), args.n).map_err(CliError::Sim)?;
    let prepared = sim::prepare(scenario, &source, &base).map_err(CliError::Sim)?;
    let plant_exe = sibling("gtm-plant")?;
    let controller_exe = sibling("gtm-controller")?;
    std::fs::create_dir_all(&args.out).map_err(|e| fail(&args.out.display().to_string(), e))?;
    let prefix = args.prefix.clone().unwrap_or_else(|| format!("gtm_fly_{}", std::process::id()));
    let ipc = |e: services::IpcError| fail("iceoryx2", e);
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
        p.arg("--prefix").arg(&prefix).arg("--out").arg(&args.out).arg("--quiet");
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
    let started = Instant::now();
    let mut children = Children(Vec::new());
    let mut controller = with_order(common(&controller_exe));
    controller.args(["--reference-wait", "10"]);
    if let Some(law) = args.law {
        controller.args(["--law", law.name()]);
    }
    let mut plant = with_order(common(&plant_exe));
    plant.args(["--mode", mode]);
    if let (Some(p), false) = (args.rt_priority, args.lockstep) {
        // One priority for both: with two cores the controller shares one with the plant's
        // elastic thread, which polls (yielding) for its job as the controller computes it;
        // below that thread's priority the controller was held off until the poll ended
        // (plant→controller p50 67 µs against 10 µs).
        let p = p.to_string();
        plant.arg("--rt-priority").arg(&p);
        controller.arg("--rt-priority").arg(&p);
    }
    let controller = controller.spawn();
    children
        .0
        .push(("gtm-controller", controller.map_err(|e| fail(&controller_exe.display().to_string(), e))?));
    if let Some(gcs) = &args.bridge {
        let bridge_exe = sibling(BRIDGE)?;
        // A summary left by an earlier flight must not pass for this one's.
        let _ = std::fs::remove_file(args.out.join("bridge_summary.json"));
        let mut bridge = common(&bridge_exe);
        if let Some(address) = gcs {
            bridge.arg("--gcs").arg(address);
        }
        let bridge = bridge.spawn().map_err(|e| fail(&bridge_exe.display().to_string(), e))?;
        children.0.push((BRIDGE, bridge));
    }
    let plant = plant.spawn();
    children.0.push(("gtm-plant", plant.map_err(|e| fail(&plant_exe.display().to_string(), e))?));
    eprintln!(
        "gtm fly: {} ({mode}, {:.0} s) in iceoryx2 domain '{prefix}'",
        prepared.scenario.name, prepared.scenario.duration_s
    );
    let floor = (!args.lockstep).then(|| HostFloor::start(prepared.scenario.integrator.coupling_rate_hz, args.rt_priority));
    let statuses = supervise(&mut children, &reference, &status, prepared.scenario.duration_s);
    let floor = floor.map(HostFloor::stop);
    let statuses = statuses?;
    let wall = started.elapsed().as_secs_f64();
    for ((name, _), code) in children.0.iter().zip(&statuses) {
        if *name == BRIDGE && !code.success() {
            // The ground station's view is lost, not the flight.
            eprintln!("gtm fly: warning: {BRIDGE} exited with {code}; the flight went on without it");
        } else if !code.success() {
            return Err(fail(name, format!("exited with {code}")));
        }
    }
    children.0.clear();
    report(args, mode, &prefix, wall, floor.as_ref())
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

/// Waits for the children, refreshing the reference publisher (a late subscriber gets the
/// profile from the history) and printing progress from the plant's status. When one child
/// fails, the others are stopped with SIGTERM.
fn supervise(
    children: &mut Children,
    reference: &services::Sender<schemas::wire::ReferenceProfile>,
    status: &services::Receiver<schemas::wire::PlantStatus>,
    duration_s: f64,
) -> Result<Vec<ExitStatus>, CliError> {
    let mut done: Vec<Option<ExitStatus>> = vec![None; children.0.len()];
    let mut next_report = duration_s / 10.0;
    let mut stopping: Option<Instant> = None;
    while done.iter().any(Option::is_none) {
        reference.refresh();
        status.refresh();
        while let Ok(Some(s)) = status.try_receive() {
            if s.header.sim_time_s >= next_report {
                eprint!("\r  t = {:5.1} s of {duration_s:.0} s", s.header.sim_time_s);
                next_report += duration_s / 10.0;
            }
        }
        for (k, (name, child)) in children.0.iter_mut().enumerate() {
            if done[k].is_none() {
                done[k] = child.try_wait().map_err(|e| fail(name, e))?;
            }
        }
        // A failed bridge loses the ground station's view, not the flight.
        let failed = children
            .0
            .iter()
            .zip(&done)
            .any(|((name, _), s)| *name != BRIDGE && s.is_some_and(|s| !s.success()));
        let plant_done = done.last().is_some_and(Option::is_some);
        if (failed || plant_done || services::termination_requested()) && stopping.is_none() {
            stopping = Some(Instant::now());
            if failed {
                terminate(children, &done, |_| true);
            } else if plant_done {
                // The bridge serves the ground station until the flight is over.
                terminate(children, &done, |name| name == BRIDGE);
            }
        }
        if stopping.is_some_and(|t| t.elapsed() > Duration::from_secs(10)) {
            terminate(children, &done, |_| true);
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    eprintln!();
    Ok(done.into_iter().flatten().collect())
}

/// Sends SIGTERM to the children still running whose name `which` selects.
fn terminate(children: &Children, done: &[Option<ExitStatus>], which: impl Fn(&str) -> bool) {
    for ((name, child), d) in children.0.iter().zip(done) {
        if d.is_none() && which(name) {
            // SAFETY: sending SIGTERM to a child we spawned and have not reaped yet.
            unsafe { libc::kill(child.id() as i32, libc::SIGTERM) };
        }
    }
}

/// A process's CPU share from its summary's `cpu`: "0.93 (gtm-plant 0.61, gtm-elastic 0.32)".
fn cpu_share(cpu: &serde_json::Value) -> String {
    let share = cpu["share"].as_f64().unwrap_or(f64::NAN);
    let threads: Vec<String> = cpu["threads"]
        .as_object()
        .map(|m| {
            m.iter()
                .filter(|(_, t)| m.len() > 1 && t["share"].as_f64().is_some_and(|s| s >= 0.005))
                .map(|(name, t)| format!("{name} {:.2}", t["share"].as_f64().unwrap_or(f64::NAN)))
                .collect()
        })
        .unwrap_or_default();
    if threads.is_empty() {
        format!("{share:.2}")
    } else {
        format!("{share:.2} ({})", threads.join(", "))
    }
}

pub(crate) fn read_json(path: &Path) -> Result<serde_json::Value, CliError> {
    let text = std::fs::read_to_string(path).map_err(|e| fail(&path.display().to_string(), e))?;
    serde_json::from_str(&text).map_err(|e| fail(&path.display().to_string(), e))
}

pub(crate) fn read_log(path: &Path) -> Result<Log, CliError> {
    let text = std::fs::read_to_string(path).map_err(|e| fail(&path.display().to_string(), e))?;
    Log::from_csv(&text, &path.display().to_string()).map_err(|e| fail(&path.display().to_string(), e))
}

/// The combined summary: printed, and written as `fly_summary.json`; plots from the logs.
fn report(
    args: &FlyArgs,
    mode: &str,
    prefix: &str,
    wall: f64,
    floor: Option<&schemas::timing::SleepLoopReport>,
) -> Result<String, CliError> {
    let plant = read_json(&args.out.join("plant_summary.json"))?;
    let controller = read_json(&args.out.join("controller_summary.json"))?;
    let f = |v: &serde_json::Value, path: &[&str]| {
        path.iter().fold(v, |v, k| &v[*k]).as_f64().unwrap_or(f64::NAN)
    };
    let rms = |k: usize| controller["tracking"]["rms_error"][k].as_f64().unwrap_or(f64::NAN);
    let peak = |k: usize| controller["tracking"]["peak_error"][k].as_f64().unwrap_or(f64::NAN);
    let mut t = String::new();
    let _ = writeln!(t, "closed-loop flight ({mode}) in domain '{prefix}'");
    let _ = writeln!(
        t,
        "simulated      {:.2} s in {:.2} s of stepping ({:.1}x real time); {wall:.1} s in all",
        f(&plant, &["sim_time_s"]),
        f(&plant, &["wall_time_s"]),
        f(&plant, &["real_time_factor"])
    );
    let metric = |k: &str| controller["metrics"][k].as_f64().unwrap_or(f64::NAN);
    let _ = writeln!(
        t,
        "law            {}: against its reference model, pitch ISE {:.3e} rad² s (peak {:.3}°), bank ISE {:.3e} rad² s; ‖Θ‖ {:.3}",
        controller["law"].as_str().unwrap_or("?"),
        metric("pitch_ise"),
        metric("pitch_peak_error").to_degrees(),
        metric("bank_ise"),
        metric("parameter_norm_final")
    );
    let _ = writeln!(
        t,
        "structure      wing-root moment peak {:.3} MN m, RMS change {:.3} MN m; modal amplitude RMS {:.4}, modal rate RMS {:.4} 1/s",
        metric("wing_root_moment_peak_nm") / 1e6,
        metric("wing_root_moment_rms_nm") / 1e6,
        metric("modal_amplitude_rms"),
        metric("modal_rate_rms")
    );
    let _ = writeln!(t, "tracking       RMS (peak) error against the reference");
    let _ = writeln!(t, "  pitch        {:.3}° ({:.3}°)", rms(0).to_degrees(), peak(0).to_degrees());
    let _ = writeln!(t, "  bank         {:.3}° ({:.3}°)", rms(1).to_degrees(), peak(1).to_degrees());
    let _ = writeln!(
        t,
        "    shaped     {:.3}° ({:.3}°) against the law's shaped bank command",
        rms(4).to_degrees(),
        peak(4).to_degrees()
    );
    let _ = writeln!(t, "  airspeed     {:.3} m/s ({:.3} m/s)", rms(2), peak(2));
    let _ = writeln!(t, "  altitude     {:.2} m ({:.2} m)", rms(3), peak(3));
    let q = |name: &str| {
        format!(
            "p50 {:.1} µs, p99 {:.1} µs, p99.9 {:.1} µs",
            f(&plant, &[name, "p50"]),
            f(&plant, &[name, "p99"]),
            f(&plant, &[name, "p999"])
        )
    };
    let _ = writeln!(t, "round trip     state→command→plant: {}", q("round_trip_us"));
    let _ = writeln!(t, "  hops         plant→controller {}", q("plant_to_controller_us"));
    let _ = writeln!(t, "               controller compute {}", q("controller_compute_us"));
    let _ = writeln!(t, "               controller→plant {}", q("controller_to_plant_us"));
    let _ = writeln!(
        t,
        "deadlines      {} steps: {} answered after the window, {} missing, {} overruns (miss ratio {:.4}); failsafe episodes {}",
        f(&plant, &["steps"]),
        f(&plant, &["late_commands"]),
        f(&plant, &["missing_commands"]),
        f(&plant, &["overruns"]),
        f(&plant, &["deadline_miss_ratio"]),
        f(&plant, &["failsafe_episodes"])
    );
    if mode == "realtime" {
        let _ = writeln!(
            t,
            "schedule       period {:.0} µs, command window {:.0} µs; state published after its deadline {}",
            f(&plant, &["schedule", "period_s"]) * 1e6,
            f(&plant, &["schedule", "command_window_s"]) * 1e6,
            q("publish_lateness_us")
        );
        let _ = writeln!(
            t,
            "  state age    at the controller, after the deadline: p50 {:.1} µs, p99 {:.1} µs, p99.9 {:.1} µs",
            f(&controller, &["state_age_us", "p50"]),
            f(&controller, &["state_age_us", "p99"]),
            f(&controller, &["state_age_us", "p999"])
        );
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
        q("step_compute_us"),
        f(&plant, &["integrator_step_us", "p50"]),
        f(&plant, &["integrator_step_us", "p99"]),
        f(&plant, &["step_overhead_us", "p50"]),
        f(&plant, &["step_overhead_us", "p99"]),
        f(&plant, &["overhead_ratio"]),
        f(&plant, &["publishing_us", "p50"])
    );
    let _ = writeln!(
        t,
        "authority      {} change(s) of controller (swaps); holder at the end: controller {} (epoch {})",
        f(&plant, &["authority_changes"]),
        plant["authority"]["controller"],
        plant["authority"]["epoch"]
    );
    let _ = writeln!(t, "rejected       {}", plant["rejected"]);
    let bridge_summary = args.out.join("bridge_summary.json");
    let bridge = if args.bridge.is_some() && bridge_summary.is_file() {
        Some(read_json(&bridge_summary)?)
    } else {
        None
    };
    if args.bridge.is_some() && bridge.is_none() {
        let _ = writeln!(t, "mavlink        the bridge stopped early (see its message above)");
    }
    if let Some(b) = &bridge {
        let _ = writeln!(
            t,
            "mavlink        udp {} → {}: {} states, sent {}; inbound {} datagrams, {} defects",
            b["local"].as_str().unwrap_or("?"),
            b["gcs"].as_str().unwrap_or("?"),
            b["states"],
            b["sent"],
            b["datagrams"],
            b["defects_total"]
        );
    }
    let _ = writeln!(
        t,
        "cpu            of one core: plant {}; controller {}{}",
        cpu_share(&plant["cpu"]),
        cpu_share(&controller["cpu"]),
        bridge.as_ref().map_or(String::new(), |b| format!("; bridge {}", cpu_share(&b["cpu"])))
    );
    let host_floor = floor.map(|h| {
        serde_json::json!({
            "periods": h.periods, "misses": h.misses, "miss_ratio": h.miss_ratio(),
            "lateness_us": {"p50": h.lateness_us[0], "p99": h.lateness_us[1], "p999": h.lateness_us[2]},
            "steal_share": h.steal_share
        })
    });
    let combined = serde_json::json!({
        "mode": mode, "prefix": prefix, "plant": plant, "controller": controller, "bridge": bridge,
        "host_floor": host_floor
    });
    let path = args.out.join("fly_summary.json");
    let text = serde_json::to_string_pretty(&combined).unwrap_or_default() + "\n";
    std::fs::write(&path, text).map_err(|e| fail(&path.display().to_string(), e))?;
    let mut files = vec!["log.csv", "controller.csv", "fly_summary.json"];
    if args.plots {
        crate::plot::time_histories(
            &read_log(&args.out.join("log.csv"))?,
            &args.out.join("time_histories.svg"),
        )?;
        crate::plot::tracking(&read_log(&args.out.join("controller.csv"))?, &args.out.join("tracking.svg"))?;
        files.extend(["time_histories.svg", "tracking.svg"]);
    }
    let _ = writeln!(t, "wrote          {} in {}", files.join(", "), args.out.display());
    Ok(t)
}
