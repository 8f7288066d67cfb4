//! `gtm swap`: hands a running plant over to a new controller without stopping it.
//!
//! Starts `gtm-controller` (a sibling of `gtm`) in the plant's iceoryx2 domain with the law
//! asked for. The new controller reads the plant's last applied command from the state sample,
//! starts bumpless from it and claims authority with the holder's epoch + 1; the plant switches
//! at the next step boundary and the old controller, seeing the new holder in the next state,
//! stops. `gtm swap` watches the state samples for the handover, prints it, then stays with the
//! new controller until it ends (the flight's end, another swap, or SIGINT/SIGTERM).

use std::fmt::Write as _;
use std::path::PathBuf;
use std::process::Command as Process;
use std::time::{Duration, Instant};

use schemas::config::Law;
use schemas::services;

use super::fly::sibling;
use super::CliError;

/// What `gtm swap` is asked.
#[derive(Clone, Debug)]
pub struct SwapArgs {
    /// The running plant's iceoryx2 domain.
    pub prefix: String,
    /// The new controller's law.
    pub law: Law,
    /// The scenario the plant flies (data set, model order, flight condition, the laws'
    /// parameters); the built-in flight when absent.
    pub scenario: Option<PathBuf>,
    /// The new controller's output directory (controller.csv, controller_summary.json).
    pub out: Option<PathBuf>,
    /// How long to wait for the handover, s.
    pub timeout_s: f64,
}

/// Starts the new controller, waits for it to take authority and then for it to end.
pub fn run_swap(args: &SwapArgs) -> Result<String, CliError> {
    if !(args.timeout_s.is_finite() && args.timeout_s > 0.0) {
        return Err(CliError::Argument {
            name: "--timeout",
            reason: format!("{}: must be positive", args.timeout_s),
        });
    }
    let ipc = |e: services::IpcError| CliError::output("iceoryx2", e);
    let node = services::node(&args.prefix, &format!("gtm-swap-{}", std::process::id())).map_err(ipc)?;
    let states = services::plant_state_receiver(&node, false).map_err(ipc)?;
    let before =
        newest_state(&states, Duration::from_secs_f64(args.timeout_s)).map_err(ipc)?.ok_or_else(|| {
            CliError::output(
                &args.prefix,
                format!("no plant state in domain '{}' within {} s", args.prefix, args.timeout_s),
            )
        })?;
    let id = std::process::id().max(1);
    let exe = sibling("gtm-controller")?;
    let mut controller = Process::new(&exe);
    controller.args(["--prefix", &args.prefix, "--law", args.law.name(), "--id", &id.to_string()]);
    controller.args(["--reference-wait", "1"]);
    if let Some(s) = &args.scenario {
        controller.arg("--scenario").arg(s);
    }
    if let Some(o) = &args.out {
        controller.arg("--out").arg(o);
    }
    let mut child = controller.spawn().map_err(|e| CliError::output(exe.display(), e))?;
    let mut t = String::new();
    let _ = writeln!(
        t,
        "gtm swap: controller {id} ({}) started against the plant in '{}' at t = {:.3} s (holder: controller {}, epoch {})",
        args.law.name(),
        args.prefix,
        before.header.sim_time_s,
        before.authority_controller,
        before.authority_epoch
    );
    let give_up = Instant::now() + Duration::from_secs_f64(args.timeout_s);
    let handover = loop {
        if let Some(status) = child.try_wait().map_err(|e| CliError::output("gtm-controller", e))? {
            return Err(CliError::output(
                "gtm-controller",
                format!("exited with {status} before taking authority"),
            ));
        }
        if Instant::now() > give_up || services::termination_requested() {
            let _ = child.kill();
            let _ = child.wait();
            return Err(CliError::output(
                "gtm swap",
                format!("controller {id} did not take authority within {} s", args.timeout_s),
            ));
        }
        match newest_state(&states, Duration::from_millis(50)).map_err(ipc)? {
            Some(s) if s.authority_controller == id => break s,
            _ => {}
        }
    };
    let _ = writeln!(
        t,
        "gtm swap: controller {id} holds authority (epoch {}) from t = {:.3} s, state {}",
        handover.authority_epoch, handover.header.sim_time_s, handover.header.sequence
    );
    eprint!("{t}");
    let status = child.wait().map_err(|e| CliError::output("gtm-controller", e))?;
    if !status.success() {
        return Err(CliError::output("gtm-controller", format!("exited with {status}")));
    }
    Ok(format!("gtm swap: controller {id} ended normally\n"))
}

/// The newest valid state sample within `wait`.
fn newest_state(
    states: &services::Receiver<schemas::wire::PlantState>,
    wait: Duration,
) -> Result<Option<schemas::wire::PlantState>, services::IpcError> {
    let give_up = Instant::now() + wait;
    loop {
        let mut newest = None;
        while let Some(s) = states.try_receive()? {
            if s.check().is_ok() {
                newest = Some(s);
            }
        }
        if newest.is_some() || Instant::now() >= give_up {
            return Ok(newest);
        }
        std::thread::sleep(Duration::from_millis(2));
        states.refresh();
    }
}
