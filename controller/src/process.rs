//! The controller process `gtm-controller`: answers every plant state with a command.
//!
//! It designs its law at start-up on the reduced model about trim (the scenario's data set,
//! model order and flight condition), then sleeps on the plant's state event. For each new
//! state it checks the sample, reads the reference profile in force (from `gtm/reference`;
//! the trim hold until one arrives), computes the command and publishes it with the answered
//! state's sequence number. The first command is bumpless: the integrators start so that it
//! equals the command the plant last applied. It claims authority with an epoch one above the
//! holder's, stops when another controller takes authority over, and exits when the plant
//! announces the end of the flight. When the plant stops publishing it waits up to
//! `--connect-timeout` for another: a new plant's states are newer by send time although their
//! sequence starts again, and the controller claims the new plant and starts bumpless again.
//! After a FAILSAFE hold it restarts bumpless from what the plant applied (Θ = 0 for the
//! adaptive laws).
//!
//! Exit codes: 0 finished (the flight ended, authority was handed over, or SIGINT/SIGTERM),
//! 1 an error, 2 bad arguments.

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::{Duration, Instant};

use clap::Parser;
use gtm_runtime::Latency;
use plant::dynamics::Controls;
use plant::sim::scenario::{load_flight, Scenario};
use schemas::config::{AdaptiveConfig, Law};
use schemas::monotonic_ns;
use schemas::services::{self, IpcError};
use schemas::summary::{self, AgeUs, ControllerSummary, ParameterChange, Tracking};
use schemas::wire::{
    controller_state, plant_flags, Command, ControllerStatus, ParameterTable, PlantState, ReferenceProfile,
};

use crate::adaptive::FlightLaw;
use crate::baseline::{BaselineWeights, Measurement, Setpoint, MODES};
use crate::metrics::{Metrics, MetricsSample, WING_COMPONENTS};

/// How long to sleep on the state event before checking for signals and a vanished plant.
const POLL: Duration = Duration::from_millis(100);

/// The GTM controller process: answers the plant's states over iceoryx2.
#[derive(Debug, Parser)]
#[command(name = "gtm-controller", version)]
pub struct ControllerArgs {
    /// The arguments every process takes.
    #[command(flatten)]
    pub common: gtm_runtime::CommonArgs,
    /// Model order of the plant it designs for, 1–12 (the scenario's `[model] n` when absent).
    #[arg(long)]
    pub n: Option<usize>,
    /// Control law: baseline, mrac or ocm (the scenario's `[controller] law` when absent).
    #[arg(long, value_parser = Law::parse)]
    pub law: Option<Law>,
    /// Controller id carried in every command (non-zero; the process id when absent).
    #[arg(long)]
    pub id: Option<u32>,
    /// Wait this long at start for a reference profile, s (the scenario's
    /// `[controller] reference_wait_s` when absent); without one the law holds the flight
    /// condition it starts from.
    #[arg(long)]
    pub reference_wait: Option<f64>,
    /// Give up when no plant state arrives for this long, s.
    #[arg(long, default_value_t = 30.0)]
    pub connect_timeout: f64,
    /// Log every this many answered states.
    #[arg(long, default_value_t = 10)]
    pub log_every: u64,
    /// Run under SCHED_FIFO at this priority (1–99; needs root or CAP_SYS_NICE, goes on at
    /// normal priority otherwise).
    #[arg(long, value_name = "PRIORITY", value_parser = clap::value_parser!(i32).range(1..=99))]
    pub rt_priority: Option<i32>,
    /// Do not fly: design the laws, estimate the time-delay margins of MRAC and OCM over a
    /// grid of Γ and ν on the linear design model with the elevator effectiveness halved
    /// (see `controller::margins`), write them as JSON to this file and exit.
    #[arg(long, value_name = "FILE.json")]
    pub margins: Option<PathBuf>,
}

/// Why the controller stopped with an error.
#[derive(Debug, thiserror::Error)]
pub enum ControllerError {
    /// Configuration or design.
    #[error("{0}")]
    Setup(String),
    /// Shared memory.
    #[error("{0}")]
    Ipc(#[from] IpcError),
    /// No plant.
    #[error("no plant state arrived within {0} s")]
    NoPlant(f64),
    /// Writing outputs.
    #[error("{0}")]
    Output(String),
}

/// Parses the arguments and runs the controller.
pub fn main() -> ExitCode {
    gtm_runtime::process_main::<ControllerArgs, _>("gtm-controller", run)
}

/// Why the answering loop ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Ending {
    /// The plant announced the end of the flight.
    Finished,
    /// Another controller took authority.
    LostAuthority,
    /// SIGINT or SIGTERM.
    Signal,
    /// The plant stopped publishing.
    PlantSilent,
}

/// Counters and tracking statistics of a run.
#[derive(Clone, Debug, Default)]
pub struct ControllerReport {
    /// States answered.
    pub commands_sent: u64,
    /// State samples received.
    pub states_received: u64,
    /// Samples refused by their check (counted, dropped).
    pub bad_states: u64,
    /// Reference profiles refused.
    pub bad_profiles: u64,
    /// Profiles taken into use.
    pub profiles: u64,
    /// Commands the law refused to compute (measurement out of its range).
    pub law_errors: u64,
    /// Σ e² Δt of (θ − θ_ref), (φ − φ_ref), (V − V_ref), (h − h_ref) against the profile,
    /// and of (φ − φ_cmd) against the law's shaped bank command.
    pub integral_squared_error: [f64; 5],
    /// Peak |error| of the same.
    pub peak_error: [f64; 5],
    /// Simulated time covered, s.
    pub sim_time_s: f64,
    /// Why it ended.
    pub ending: Option<Ending>,
    /// The law flown.
    pub law: Option<Law>,
    /// New plants taken over after the one flown stopped publishing (killed, restarted).
    pub plant_restarts: u64,
    /// Figures of merit against the reference model, loads and elastic response.
    pub metrics: Metrics,
    /// The log: the columns of [`LOG_COLUMNS`].
    pub log: Vec<[f64; LOG_WIDTH]>,
    /// Real time: each state's age on arrival, after its deadline, ns.
    pub state_age: Latency,
    /// The waiting it was configured with: state lead and poll, answer delay, s.
    pub waiting: [f64; 3],
    /// CPU time of the process and its threads, s.
    pub cpu: schemas::timing::CpuUsage,
    /// The wall time it ran (from its first state), s.
    pub wall_s: f64,
    /// Times it was found preempted while it polled for a state and blocked instead for a while.
    pub poll_back_offs: u64,
    /// The adaptive parameters and the law a ground station set, as applied (docs/runtime.md
    /// §10).
    pub parameter_changes: Vec<ParameterChange>,
    /// Parameter tables refused by their check.
    pub bad_parameters: u64,
    /// The adaptive law's settings at the end (Γ, ν, bound, filter Hz); `None` for the baseline.
    pub adaptive: Option<[f64; 4]>,
}

/// Columns of `controller.csv`.
pub const LOG_WIDTH: usize = 19;

/// Columns of `controller.csv`.
pub const LOG_COLUMNS: [&str; LOG_WIDTH] = [
    "time_s",
    "theta_ref_rad",
    "phi_ref_rad",
    "airspeed_ref_m_s",
    "altitude_ref_m",
    "phi_cmd_rad",
    "theta_rad",
    "phi_rad",
    "airspeed_m_s",
    "altitude_m",
    "thrust_N",
    "aileron_rad",
    "elevator_rad",
    "rudder_rad",
    "theta_model_rad",
    "phi_model_rad",
    "adaptive_aileron_rad",
    "adaptive_elevator_rad",
    "parameter_norm",
];

fn run(args: &ControllerArgs) -> Result<(), ControllerError> {
    let (scenario, source, _) = load_flight(args.common.scenario.as_deref(), args.n)
        .map_err(|e| ControllerError::Setup(e.to_string()))?;
    let law = args.law.unwrap_or(scenario.controller.law);
    let id = args.id.unwrap_or(std::process::id()).max(1);
    if args.id == Some(0) {
        return Err(ControllerError::Setup("--id 0: controller ids are non-zero".into()));
    }
    if !(args.connect_timeout.is_finite() && args.connect_timeout > 0.0) {
        return Err(ControllerError::Setup(format!(
            "--connect-timeout {}: must be positive",
            args.connect_timeout
        )));
    }
    if args.log_every == 0 {
        return Err(ControllerError::Setup("--log-every 0: must be at least 1".into()));
    }
    let started = Instant::now();
    let (design, wings) = design_of(&scenario)
        .map_err(|e| ControllerError::Setup(format!("{source}: {} law: {e}", law.name())))?;
    if let Some(path) = &args.margins {
        return write_margins(path, &design, &scenario.controller.adaptive);
    }
    if !args.common.quiet {
        eprintln!(
            "gtm-controller {id}: {} law designed on the reduced model (m = {}) in {:.2} s",
            law.name(),
            scenario.controller.reduced_modes,
            started.elapsed().as_secs_f64()
        );
    }
    let mut flight_law = FlightLaw::new(design, law, &scenario.controller.adaptive)
        .map_err(|e| ControllerError::Setup(format!("{source}: design of the {} law: {e}", law.name())))?;
    gtm_runtime::request_priority(&format!("gtm-controller {id}"), args.rt_priority);
    let reference_wait = args.reference_wait.unwrap_or(scenario.controller.reference_wait_s);
    if !(reference_wait.is_finite() && (0.0..=60.0).contains(&reference_wait)) {
        return Err(ControllerError::Setup(format!("--reference-wait {reference_wait}: must be 0 to 60 s")));
    }
    let c = &scenario.controller;
    let waiting = Waiting {
        lead_ns: (c.state_lead_s * 1e9).round() as u64,
        poll_ns: (c.state_poll_s * 1e9).round() as u64,
        delay_ns: (c.answer_delay_s * 1e9).round() as u64,
        pin: c.pin_to_core,
    };
    let report = answer(args, id, &mut flight_law, wings, reference_wait, &waiting)?;
    if !args.common.quiet {
        print_report(id, &report);
    }
    if let Some(out) = &args.common.out {
        write_outputs(out, &report)?;
    }
    Ok(())
}

fn write_margins(
    path: &Path,
    design: &crate::BaselineDesign,
    config: &schemas::config::AdaptiveConfig,
) -> Result<(), ControllerError> {
    let study = crate::margins::MarginStudy::run(design, config)
        .map_err(|e| ControllerError::Setup(format!("margin sweep: {e}")))?;
    gtm_runtime::write_json(path, &study).map_err(ControllerError::Output)
}

/// The process's ports.
struct Ports {
    states: services::Receiver<PlantState>,
    commands: services::Sender<Command>,
    status: services::Sender<ControllerStatus>,
    reference: services::Receiver<ReferenceProfile>,
    parameters: services::Receiver<ParameterTable>,
}

/// The beam indices of the scored wings ([`WING_COMPONENTS`]) in the data's component order
/// (the order of the state sample's beams).
/// The baseline design of a flight scenario (its data set, model order, reduced modes, trim
/// and coupling period, the default weights; docs/model.md §9), with the indices of its two
/// wing beams.
pub fn design_of(scenario: &Scenario) -> Result<(crate::BaselineDesign, [usize; 2]), String> {
    let data = plant::data::AircraftData::from_file_or_gtm(scenario.model.data.as_deref())
        .map_err(|e| e.to_string())?;
    let wings = wing_beams(&data)?;
    let design = crate::BaselineDesign::from_data(
        data,
        scenario.model.n,
        scenario.controller.reduced_modes,
        scenario.trim.mach,
        scenario.trim.altitude_m,
        1.0 / scenario.integrator.coupling_rate_hz,
        BaselineWeights::default(),
    )
    .map_err(|e| format!("design: {e}"))?;
    Ok((design, wings))
}

fn wing_beams(data: &plant::data::AircraftData) -> Result<[usize; 2], String> {
    let mut beams = [0; 2];
    for (slot, name) in beams.iter_mut().zip(WING_COMPONENTS) {
        *slot =
            data.components.iter().position(|c| c.name == name).ok_or_else(|| {
                format!("component '{name}': not in the data set (its root moment is scored)")
            })?;
    }
    Ok(beams)
}

/// How the controller waits for states and answers them (the scenario's `[controller]`).
struct Waiting {
    /// Real time: wake this long before the next state is due and poll.
    lead_ns: u64,
    /// Poll at most this long past the due time, then wait on the event.
    poll_ns: u64,
    /// Answer this long after a state arrived (0: at once).
    delay_ns: u64,
    /// Real time: run on the controller's core.
    pin: bool,
}

fn answer(
    args: &ControllerArgs,
    id: u32,
    law: &mut FlightLaw,
    wings: [usize; 2],
    reference_wait_s: f64,
    waiting: &Waiting,
) -> Result<ControllerReport, ControllerError> {
    let node = services::node(&args.common.prefix, &format!("gtm-controller-{id}"))?;
    let ports = Ports {
        states: services::plant_state_receiver(&node, true)?,
        commands: services::command_sender(&node)?,
        status: services::controller_status_sender(&node)?,
        reference: services::reference_receiver(&node)?,
        parameters: services::parameters_receiver(&node)?,
    };
    let mut report = ControllerReport {
        law: Some(law.law()),
        waiting: [
            waiting.lead_ns as f64 * 1e-9,
            waiting.poll_ns as f64 * 1e-9,
            waiting.delay_ns as f64 * 1e-9,
        ],
        adaptive: law.adaptive_config().map(|c| settings(&c)),
        ..ControllerReport::default()
    };
    let mut profile = wait_for_profile(&ports, reference_wait_s, &mut report)?;
    // Real time: how it polls for the state due next, across the states.
    let mut poller = schemas::timing::Poller::spinning();
    let Some((first, first_received_ns)) =
        next_state(&ports, Duration::from_secs_f64(args.connect_timeout), None, &mut poller, &mut report)?
    else {
        return if services::termination_requested() {
            report.ending = Some(Ending::Signal);
            Ok(report)
        } else {
            Err(ControllerError::NoPlant(args.connect_timeout))
        };
    };
    if first.flags & plant_flags::LOCKSTEP == 0 {
        // Real time: a core of its own, away from the plant's main loop, and close timing.
        if waiting.pin {
            let core = schemas::timing::Placement::on_this_machine().controller;
            if let Err(e) = schemas::timing::pin_to_cores(&[core]) {
                eprintln!("gtm-controller {id}: not pinned, {e}");
            }
        }
        if let Err(e) = schemas::timing::prefer_low_latency() {
            eprintln!("gtm-controller {id}: {e}");
        }
    }
    let mut epoch = first.authority_epoch + 1;
    let mut status =
        ControllerStatus { controller_id: id, epoch, law: law.law().code(), ..ControllerStatus::default() };
    let mut hold = start_bumpless(law, &first, profile.as_ref())
        .map_err(|e| ControllerError::Setup(format!("bumpless start: {e}")))?;
    let mut state = first;
    let mut law_change = LawChange { since_ns: monotonic_ns(), seen: None, successor: None };
    let mut last_command = Controls::from_array(first.applied_controls);
    let mut sequence = 0u64;
    let silence = Duration::from_secs_f64(args.connect_timeout);
    let started = Instant::now();
    let mut received_ns = first_received_ns;
    loop {
        if state.deadline_ns > 0 {
            report.state_age.record(received_ns.saturating_sub(state.deadline_ns));
        }
        let table = take_parameters(&ports, law, &mut report, state.header.sim_time_s)?;
        let holder = state.authority_controller == id && state.authority_epoch == epoch;
        law_change.take(args, table.as_ref(), law.law(), holder, &mut report, state.header.sim_time_s);
        if let Some(p) = take_profile(&ports, &mut report)? {
            // Several publishers (gtm fly, the MAVLink bridge): the latest sent is in force.
            if profile.is_none_or(|current| p.header.sent_ns >= current.header.sent_ns) {
                profile = Some(p);
            }
        }
        let sp = setpoint(profile.as_ref(), &hold, state.header.sim_time_s);
        let m = measurement(&state);
        let u = match law.command(&m, &sp) {
            Ok(u) => u,
            Err(e) => {
                // The law refused (a measurement or setpoint outside its range): answer with the
                // last command so the plant is not left waiting, and say why once.
                if report.law_errors == 0 {
                    eprintln!(
                        "gtm-controller {id}: t = {:.3} s: {e}; holding the last command",
                        state.header.sim_time_s
                    );
                }
                report.law_errors += 1;
                last_command
            }
        };
        last_command = u;
        sequence += 1;
        if waiting.delay_ns > 0 {
            schemas::timing::sleep_until_ns(received_ns + waiting.delay_ns);
        }
        let mut c = Command {
            answers_state: state.header.sequence,
            state_received_ns: received_ns,
            controller_id: id,
            epoch,
            controls: u.to_array(),
            ..Command::default()
        };
        c.header = schemas::wire::SampleHeader {
            sequence,
            sent_ns: monotonic_ns(),
            sim_time_s: state.header.sim_time_s,
        };
        ports.commands.send(&c)?;
        report.commands_sent += 1;
        // Off the critical path: the notifications of the states taken while polling.
        ports.states.acknowledge()?;
        track(&mut report, &state, &sp, law, wings, &u, args.log_every);
        status.state = controller_state::ACTIVE;
        publish_status(&ports, &mut status, &report, &state, &sp)?;
        if state.flags & plant_flags::FINISHED != 0 {
            report.ending = Some(Ending::Finished);
            break;
        }
        let expected = Expected::after(&state, waiting);
        let Some((next, next_received_ns)) =
            next_state(&ports, silence, Some(expected), &mut poller, &mut report)?
        else {
            report.ending =
                Some(if services::termination_requested() { Ending::Signal } else { Ending::PlantSilent });
            break;
        };
        if next.header.sequence <= state.header.sequence {
            // A new plant in the domain (the old one was killed): claim authority afresh and
            // start bumpless from what it applies.
            report.plant_restarts += 1;
            epoch = next.authority_epoch + 1;
            status.epoch = epoch;
            if !args.common.quiet {
                eprintln!(
                    "gtm-controller {id}: a new plant started (state {} at t = {:.3} s); claiming it with epoch {epoch}",
                    next.header.sequence, next.header.sim_time_s
                );
            }
            hold = start_bumpless(law, &next, profile.as_ref()).unwrap_or(hold);
            (state, received_ns) = (next, next_received_ns);
            continue;
        }
        if (next.authority_epoch, next.authority_controller) > (epoch, id) {
            report.ending = Some(Ending::LostAuthority);
            status.state = controller_state::LOST_AUTHORITY;
            publish_status(&ports, &mut status, &report, &next, &sp)?;
            break;
        }
        if next.applied_command_sequence == 0 && next.flags & plant_flags::FAILSAFE != 0 {
            // The plant held its failsafe: start again from what it applied.
            hold = start_bumpless(law, &next, profile.as_ref()).unwrap_or(hold);
        }
        (state, received_ns) = (next, next_received_ns);
    }
    status.state = controller_state::STOPPED;
    publish_status(
        &ports,
        &mut status,
        &report,
        &state,
        &setpoint(profile.as_ref(), &hold, state.header.sim_time_s),
    )?;
    report.sim_time_s = state.header.sim_time_s;
    report.wall_s = started.elapsed().as_secs_f64();
    report.poll_back_offs = poller.back_offs();
    report.cpu = schemas::timing::cpu_usage();
    Ok(report)
}

/// Waits up to `wait_s` for a valid reference profile.
fn wait_for_profile(
    ports: &Ports,
    wait_s: f64,
    report: &mut ControllerReport,
) -> Result<Option<ReferenceProfile>, ControllerError> {
    let give_up = Instant::now() + Duration::from_secs_f64(wait_s);
    loop {
        if let Some(p) = take_profile(ports, report)? {
            return Ok(Some(p));
        }
        if Instant::now() >= give_up || services::termination_requested() {
            return Ok(None);
        }
        std::thread::sleep(Duration::from_millis(5));
        ports.reference.refresh();
    }
}

/// The newest valid profile queued (by send time: the publishers' histories reach a late
/// subscriber in no particular order), if any; invalid ones are counted and dropped.
fn take_profile(
    ports: &Ports,
    report: &mut ControllerReport,
) -> Result<Option<ReferenceProfile>, ControllerError> {
    let mut newest: Option<ReferenceProfile> = None;
    while let Some(p) = ports.reference.try_receive()? {
        if p.check().is_ok() {
            report.profiles += 1;
            if newest.is_none_or(|n| p.header.sent_ns >= n.header.sent_ns) {
                newest = Some(p);
            }
        } else {
            report.bad_profiles += 1;
        }
    }
    Ok(newest)
}

/// The adaptive settings as the four values of the parameter table and the status.
fn settings(c: &AdaptiveConfig) -> [f64; 4] {
    [c.gamma, c.nu, c.theta_max, c.filter_hz]
}

/// Applies the adaptive law's parameters of the newest valid table that a ground station set
/// and that differ from those in force, recording each change at `t`. Returns that table.
fn take_parameters(
    ports: &Ports,
    law: &mut FlightLaw,
    report: &mut ControllerReport,
    t: f64,
) -> Result<Option<ParameterTable>, ControllerError> {
    let (newest, refused) = services::newest_parameters(&ports.parameters)?;
    report.bad_parameters += refused;
    if let Some(table) = &newest {
        retune(table, law, report, t);
    }
    Ok(newest)
}

/// The adaptive settings of `table` that a ground station set, applied to `law` (an
/// adaptive one) when they differ from those in force.
fn retune(table: &ParameterTable, law: &mut FlightLaw, report: &mut ControllerReport, t: f64) {
    use schemas::parameters::{ADAPT_GAMMA, TABLE};
    let Some(config) = law.adaptive_config() else { return };
    let current = settings(&config);
    let mut wanted = current;
    for (k, value) in wanted.iter_mut().enumerate() {
        if table.is_set(ADAPT_GAMMA + k) {
            *value = table.values[ADAPT_GAMMA + k];
        }
    }
    if wanted == current {
        return;
    }
    let [gamma, nu, theta_max, filter_hz] = wanted;
    let retuned = AdaptiveConfig { gamma, nu, theta_max, filter_hz };
    let refused = law.retune(&retuned).err().map(|e| e.to_string());
    report.adaptive = law.adaptive_config().map(|c| settings(&c));
    for k in (0..4).filter(|&k| wanted[k] != current[k]) {
        report.parameter_changes.push(ParameterChange {
            name: TABLE[ADAPT_GAMMA + k].name.to_string(),
            value: wanted[k],
            sim_time_s: t,
            refused: refused.clone(),
        });
    }
}

/// A change of the control law asked through CTRL_LAW (docs/runtime.md §10): the controller
/// in authority starts a successor with that law, which takes over bumpless as a
/// `gtm swap` controller does (§5); this one then sees the new holder and stops.
#[derive(Debug)]
struct LawChange {
    /// When this controller started answering (CLOCK_MONOTONIC ns): a law asked for before
    /// is not a change for it to make (it may be the successor started for it, or a
    /// `gtm swap` controller started since).
    since_ns: u64,
    /// The sequence of the newest parameter table seen.
    seen: Option<u64>,
    /// The successor started and its law, until it takes over or ends.
    successor: Option<(std::process::Child, Law)>,
}

impl LawChange {
    /// Looks at `table` (the newest parameter table, if one arrived) with the law in force
    /// `current`; starts the successor when a ground station's latest set asks this
    /// controller, the holder, for another law, and records a successor that ended before
    /// taking over.
    fn take(
        &mut self,
        args: &ControllerArgs,
        table: Option<&ParameterTable>,
        current: Law,
        holder: bool,
        report: &mut ControllerReport,
        t: f64,
    ) {
        use schemas::parameters::{law, CTRL_LAW};
        self.reap(holder, report, t);
        let Some(table) = table else { return };
        if self.seen.is_some_and(|s| table.header.sequence <= s) {
            return;
        }
        self.seen = Some(table.header.sequence);
        let asked = table.values[CTRL_LAW];
        let changed = table.changed as usize == CTRL_LAW && table.is_set(CTRL_LAW);
        let Some(wanted) = law(asked) else { return };
        let before = table.header.sent_ns < self.since_ns;
        if before || !changed || !holder || wanted == current || self.successor.is_some() {
            return;
        }
        let refused = match start_successor(args, wanted) {
            Ok(child) => {
                if !args.common.quiet {
                    eprintln!(
                        "gtm-controller: CTRL_LAW {}: controller {} started to take over at t = {t:.3} s",
                        wanted.name(),
                        child.id()
                    );
                }
                self.successor = Some((child, wanted));
                None
            }
            Err(e) => Some(format!("CTRL_LAW {}: the controller did not start: {e}", wanted.name())),
        };
        report.parameter_changes.push(ParameterChange {
            name: "CTRL_LAW".into(),
            value: asked,
            sim_time_s: t,
            refused,
        });
    }

    /// A successor that ended while this controller still holds authority did not take over:
    /// recorded as the change refused.
    fn reap(&mut self, holder: bool, report: &mut ControllerReport, t: f64) {
        let Some((child, wanted)) = self.successor.as_mut() else { return };
        if !holder {
            return;
        }
        let Ok(Some(status)) = child.try_wait() else { return };
        report.parameter_changes.push(ParameterChange {
            name: "CTRL_LAW".into(),
            value: f64::from(wanted.code()),
            sim_time_s: t,
            refused: Some(format!("the {} controller ended ({status}) before taking over", wanted.name())),
        });
        self.successor = None;
    }
}

/// Starts `gtm-controller` (this executable) with `law` in this controller's domain, with its
/// scenario, model order and settings, writing to `<out>/ctrl-law-<law>/`.
fn start_successor(args: &ControllerArgs, law: Law) -> std::io::Result<std::process::Child> {
    let mut c = std::process::Command::new(std::env::current_exe()?);
    c.args(["--prefix", &args.common.prefix, "--law", law.name(), "--reference-wait", "1"]);
    c.args(["--connect-timeout", &args.connect_timeout.to_string()]);
    c.args(["--log-every", &args.log_every.to_string()]);
    if let Some(s) = &args.common.scenario {
        c.arg("--scenario").arg(s);
    }
    if let Some(o) = &args.common.out {
        c.arg("--out").arg(o.join(format!("ctrl-law-{}", law.name())));
    }
    if let Some(n) = args.n {
        c.args(["--n", &n.to_string()]);
    }
    if let Some(p) = args.rt_priority {
        c.args(["--rt-priority", &p.to_string()]);
    }
    if args.common.quiet {
        c.arg("--quiet");
    }
    c.spawn()
}

/// The next state a controller expects: newer than the one it answered and, in real time,
/// due at that state's deadline plus the period.
struct Expected {
    after_ns: u64,
    /// Real time: (sleep until, poll until), CLOCK_MONOTONIC ns.
    window: Option<(u64, u64)>,
}

impl Expected {
    fn after(state: &PlantState, waiting: &Waiting) -> Self {
        let window = (state.deadline_ns > 0 && state.period_ns > 0 && waiting.lead_ns > 0).then(|| {
            let due = state.deadline_ns + state.period_ns;
            (due.saturating_sub(waiting.lead_ns), due + waiting.poll_ns)
        });
        Expected { after_ns: state.header.sent_ns, window }
    }
}

/// The newest valid state sent after the state last answered, waiting up to `silence`: in real
/// time, on the state event until the lead before the state is due, then polling until it
/// comes or the poll runs out, then on the event again (deadline-aware waiting); in lockstep
/// on the event. `None` when the plant stays silent or a signal asks to stop. Send times order
/// the samples of one plant as their sequence numbers do, and also those of a plant restarted
/// in the domain, whose sequence starts again at 1.
fn next_state(
    ports: &Ports,
    silence: Duration,
    expected: Option<Expected>,
    poller: &mut schemas::timing::Poller,
    report: &mut ControllerReport,
) -> Result<Option<(PlantState, u64)>, ControllerError> {
    let give_up = Instant::now() + silence;
    let after_ns = expected.as_ref().map_or(0, |e| e.after_ns);
    let window = expected.and_then(|e| e.window);
    let mut polling = false;
    loop {
        let mut newest: Option<(PlantState, u64)> = None;
        // Polling costs no system call: the notifications are consumed only once a state was
        // taken, and the queue is read again after that, so that no state is left behind for
        // a blocking wait to miss.
        take_states(ports, after_ns, &mut newest, report)?;
        if newest.is_some() {
            return Ok(newest);
        }
        let now = Instant::now();
        if now >= give_up || services::termination_requested() {
            return Ok(None);
        }
        let clock = monotonic_ns();
        if window.is_some_and(|(wake, poll_end)| (wake..poll_end).contains(&clock)) && poller.may_poll() {
            // Polling: no system call.
            if !polling {
                poller.start();
                polling = true;
            }
            poller.pause();
            continue;
        }
        // Before blocking, consume the notifications and take the queue once more: a state
        // whose notification was consumed must not be left for the wait to miss.
        ports.states.acknowledge()?;
        take_states(ports, after_ns, &mut newest, report)?;
        if newest.is_some() {
            return Ok(newest);
        }
        match window {
            Some((wake, _)) if clock < wake => {
                ports.states.wait(Duration::from_nanos(wake - clock).min(POLL))?;
            }
            _ => {
                if !ports.states.wait(POLL.min(give_up - now))? {
                    ports.states.refresh();
                }
            }
        }
    }
}

/// Takes the queued states, keeping in `newest` the newest valid one sent after `after_ns`
/// with the time it was taken (CLOCK_MONOTONIC, ns).
fn take_states(
    ports: &Ports,
    after_ns: u64,
    newest: &mut Option<(PlantState, u64)>,
    report: &mut ControllerReport,
) -> Result<(), ControllerError> {
    while let Some(s) = ports.states.try_receive()? {
        let received_ns = monotonic_ns();
        report.states_received += 1;
        if s.check().is_err() {
            report.bad_states += 1;
        } else if s.header.sent_ns > after_ns
            && newest.is_none_or(|(n, _)| s.header.sent_ns > n.header.sent_ns)
        {
            *newest = Some((s, received_ns));
        }
    }
    Ok(())
}

/// The measurement the law reads from a (checked) state sample.
pub fn measurement(s: &PlantState) -> Measurement {
    let mut modal_amplitudes = [0.0; MODES];
    let mut modal_rates = [0.0; MODES];
    let n = (s.n_modes as usize).min(MODES);
    modal_amplitudes[..n].copy_from_slice(&s.modal_amplitude[..n]);
    modal_rates[..n].copy_from_slice(&s.modal_rate[..n]);
    Measurement {
        time_s: s.header.sim_time_s,
        position_ned_m: s.position_ned_m,
        euler_rad: s.euler_rad,
        body_velocity_m_s: s.body_velocity_m_s,
        body_rates_rad_s: s.body_rates_rad_s,
        modal_amplitudes,
        modal_rates,
        airspeed_m_s: Some(s.airspeed_m_s),
    }
}

/// The setpoint at `t`: the profile's, or the hold captured at start.
fn setpoint(profile: Option<&ReferenceProfile>, hold: &Setpoint, t: f64) -> Setpoint {
    profile.and_then(|p| p.at(t)).unwrap_or(*hold)
}

/// Initializes the law from the plant's last applied command; returns the hold setpoint used
/// until a profile arrives.
fn start_bumpless(
    law: &mut FlightLaw,
    s: &PlantState,
    profile: Option<&ReferenceProfile>,
) -> Result<Setpoint, crate::CommandError> {
    let m = measurement(s);
    let last = Controls::from_array(s.applied_controls);
    match profile.and_then(|p| p.at(s.header.sim_time_s)) {
        Some(sp) => {
            law.reset_from_with(&m, &sp, &last)?;
            Ok(sp)
        }
        None => law.reset_from(&m, &last),
    }
}

fn errors(s: &PlantState, sp: &Setpoint) -> [f64; 4] {
    [
        s.euler_rad[1] - sp.theta_rad,
        s.euler_rad[0] - sp.phi_rad,
        s.airspeed_m_s - sp.airspeed_m_s,
        s.altitude_m - sp.altitude_m,
    ]
}

fn track(
    report: &mut ControllerReport,
    s: &PlantState,
    sp: &Setpoint,
    law: &FlightLaw,
    wings: [usize; 2],
    u: &Controls,
    log_every: u64,
) {
    let phi_cmd = law.shaped_bank()[0];
    let model_error = law.model_error();
    let command = u.to_array();
    let modes = (s.n_modes as usize).min(s.modal_amplitude.len());
    report.metrics.record(&MetricsSample {
        time_s: s.header.sim_time_s,
        model_error: &model_error,
        command: &command,
        wing_root_moment_nm: wings.map(|i| s.root_bending_moment_nm[i]),
        modal_amplitude: &s.modal_amplitude[..modes],
        modal_rate: &s.modal_rate[..modes],
        parameter_norm: law.parameter_norm(),
    });
    let [a, b, c, d] = errors(s, sp);
    let e = [a, b, c, d, s.euler_rad[0] - phi_cmd];
    let dt = if report.commands_sent <= 1 { 0.0 } else { s.header.sim_time_s - report.sim_time_s };
    for (i, error) in e.iter().enumerate() {
        report.integral_squared_error[i] += error * error * dt.max(0.0);
        report.peak_error[i] = report.peak_error[i].max(error.abs());
    }
    report.sim_time_s = s.header.sim_time_s;
    if (report.commands_sent - 1).is_multiple_of(log_every) {
        let u = command;
        let u_ad = law.adaptive_command();
        report.log.push([
            s.header.sim_time_s,
            sp.theta_rad,
            sp.phi_rad,
            sp.airspeed_m_s,
            sp.altitude_m,
            phi_cmd,
            s.euler_rad[1],
            s.euler_rad[0],
            s.airspeed_m_s,
            s.altitude_m,
            u[0],
            u[1],
            u[2],
            u[3],
            s.euler_rad[1] + model_error[1],
            s.euler_rad[0] + model_error[0],
            u_ad[1],
            u_ad[2],
            law.parameter_norm(),
        ]);
    }
}

fn publish_status(
    ports: &Ports,
    status: &mut ControllerStatus,
    report: &ControllerReport,
    s: &PlantState,
    sp: &Setpoint,
) -> Result<(), ControllerError> {
    status.header.sequence += 1;
    status.header.sim_time_s = s.header.sim_time_s;
    status.commands_sent = report.commands_sent;
    status.states_received = report.states_received;
    status.tracking_error = errors(s, sp);
    status.adaptive = report.adaptive.unwrap_or_default();
    status.header.sent_ns = monotonic_ns();
    ports.status.send(status)?;
    Ok(())
}

fn print_report(id: u32, r: &ControllerReport) {
    let rms = |i: usize| (r.integral_squared_error[i] / r.sim_time_s.max(1e-9)).sqrt();
    eprintln!(
        "gtm-controller {id}: {:?} after {:.2} s: {} commands, {} states received ({} refused), {} profile(s)",
        r.ending.unwrap_or(Ending::Signal),
        r.sim_time_s,
        r.commands_sent,
        r.states_received,
        r.bad_states,
        r.profiles
    );
    eprintln!(
        "  RMS tracking error: pitch {:.3}°, bank {:.3}° ({:.3}° against the shaped command), airspeed {:.3} m/s, altitude {:.2} m",
        rms(0).to_degrees(),
        rms(1).to_degrees(),
        rms(4).to_degrees(),
        rms(2),
        rms(3)
    );
}

/// The report's summary (`controller_summary.json`).
pub fn summary(r: &ControllerReport) -> ControllerSummary {
    let t = r.sim_time_s.max(1e-9);
    let [p50, p99, p999] = r.state_age.quantiles().map(|q| q as f64 / 1e3);
    ControllerSummary {
        ending: format!("{:?}", r.ending.unwrap_or(Ending::Signal)),
        sim_time_s: r.sim_time_s,
        commands_sent: r.commands_sent,
        states_received: r.states_received,
        bad_states: r.bad_states,
        bad_profiles: r.bad_profiles,
        profiles: r.profiles,
        law_errors: r.law_errors,
        plant_restarts: r.plant_restarts,
        tracking: Tracking {
            quantities: Tracking::QUANTITIES.map(String::from).to_vec(),
            integral_squared_error: r.integral_squared_error,
            rms_error: r.integral_squared_error.map(|e| (e / t).sqrt()),
            peak_error: r.peak_error,
        },
        law: r.law.map(|l| l.name().to_string()),
        metrics: r.metrics.figures.clone(),
        state_age_us: AgeUs { p50, p99, p999, samples: r.state_age.len() },
        waiting: summary::Waiting {
            state_lead_s: r.waiting[0],
            state_poll_s: r.waiting[1],
            answer_delay_s: r.waiting[2],
        },
        cpu: r.cpu.share(r.wall_s),
        poll_back_offs: r.poll_back_offs,
        adaptive: r.adaptive,
        parameter_changes: r.parameter_changes.clone(),
        bad_parameters: r.bad_parameters,
    }
}

fn write_outputs(out: &Path, r: &ControllerReport) -> Result<(), ControllerError> {
    let fail = |e: std::io::Error, p: &Path| ControllerError::Output(format!("{}: {e}", p.display()));
    std::fs::create_dir_all(out).map_err(|e| fail(e, out))?;
    let log = plant::sim::Log {
        columns: LOG_COLUMNS.iter().map(|c| c.to_string()).collect(),
        rows: r.log.iter().map(|row| row.to_vec()).collect(),
    };
    let path = out.join("controller.csv");
    std::fs::write(&path, log.to_csv()).map_err(|e| fail(e, &path))?;
    gtm_runtime::write_json(&out.join("controller_summary.json"), &summary(r))
        .map_err(ControllerError::Output)
}
