//! The plant process `gtm-plant` (docs/runtime.md §3): the multi-rate
//! simulator behind iceoryx2 services. Each step it publishes the state, obtains the command
//! that answers it, and integrates one macro step.
//!
//! - **lockstep**: publish state k, wait (woken by the command event, never spinning) for the
//!   valid command answering k or the lockstep timeout, integrate to k + 1. Deterministic: the
//!   log holds only simulation quantities, so two runs with the same inputs are bit-identical.
//! - **real time**, on a fixed phase (docs/runtime.md §3): state k leaves at its deadline
//!   t₀ + k/f; state k + 1 is integrated as soon as the command answering k is in, or at the
//!   end of the command window with the freshest valid command (zero-order hold), and answers
//!   after the window are counted late. The clock starts when the first command arrives (a
//!   controller designing its law at start-up is not a missed deadline).
//!
//! Commands pass the [`gate::CommandGate`] first. Without a valid command for the failsafe
//! timeout (real time) or the lockstep timeout, the plant holds the failsafe command (trim, or
//! the last valid one) and flags FAILSAFE until a valid command arrives.

pub mod gate;
pub mod log_stream;
pub mod stats;

use std::path::Path;
use std::time::{Duration, Instant};

use nalgebra::DVector;
use schemas::config::{FailsafeHold, PlantRuntime};
use schemas::monotonic_ns;
use schemas::services::{self, IpcError};
use schemas::summary::{
    FailsafeRecord, Holder, IntegratorTimes, LatencyUs, OmegaH, ParameterChange, PlantSummary, Schedule,
};
use schemas::wire::{
    plant_flags, reject, Command, ParameterTable, PlantState, PlantStatus, MAX_BEAMS, MAX_ELASTIC, MAX_MODES,
};

use gate::CommandGate;
use plant::dynamics::{Controls, FlightData, RigidState, StateLayout};
use plant::integrate::{Handoff, MultiRate, StepTimes};
use plant::sim::{self, Flight, Integration, Prepared, SimError};
use stats::Stats;

/// How long a lockstep plant waits on the command event before re-announcing its state (for a
/// controller that connected after the state was sent).
const REANNOUNCE: Duration = Duration::from_millis(20);

/// Timing mode.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Mode {
    /// Wait for the answer to every state; deterministic, as fast as possible.
    Lockstep,
    /// Paced by wall-clock deadlines at the coupling rate.
    Realtime,
}

impl Mode {
    /// The code carried in [`PlantStatus::mode`].
    pub fn code(self) -> u32 {
        match self {
            Self::Lockstep => 1,
            Self::Realtime => 2,
        }
    }
}

/// Why the plant process stopped with an error.
#[derive(Debug, thiserror::Error)]
pub enum PlantError {
    /// Scenario, model, trim or integrator.
    #[error("{0}")]
    Sim(#[from] SimError),
    /// Shared memory.
    #[error("{0}")]
    Ipc(#[from] IpcError),
    /// Writing the outputs.
    #[error("{0}")]
    Output(String),
    /// A model the wire format cannot carry.
    #[error("{0}")]
    Capacity(String),
    /// The state stopped being finite (the flight diverged) at this time, s.
    #[error("the state is no longer finite at t = {0:.3} s: the flight diverged")]
    Diverged(f64),
}

/// What a finished plant run reports.
pub struct PlantReport {
    /// Counters and latencies.
    pub stats: Stats,
    /// Command gate (rejections, authority).
    pub gate: CommandGate,
    /// Simulated time, s.
    pub sim_time_s: f64,
    /// Wall time of the stepping loop, s.
    pub wall_time_s: f64,
    /// Stopped by SIGINT/SIGTERM before the end.
    pub interrupted: bool,
    /// The last step was flown on the failsafe hold: no controller had authority at the end.
    pub ended_in_failsafe: bool,
    /// The state stopped being finite at this time, s: the flight diverged (the log and the
    /// counters cover it up to there).
    pub diverged_at_s: Option<f64>,
    /// The strip aerodynamics flown (`StripTheory::name`).
    pub strip_theory: &'static str,
    /// The length of the state vector, lag states included.
    pub states: usize,
    /// ω·h of the stiffest mode at the macro and elastic step.
    pub omega_h: (f64, f64),
    /// Elastic sub-steps in use.
    pub elastic_substeps: usize,
    /// Propagators rebuilt for a new flight condition.
    pub propagator_refreshes: u64,
    /// Where the integrator's steps spent their time.
    pub integrator_times: StepTimes,
    /// The real-time schedule: period, command window, publish lead, command poll, s.
    pub schedule: [f64; 4],
    /// Times the main thread, found preempted while it polled, blocked instead for a while.
    pub poll_back_offs: u64,
    /// CPU time of the process and its threads (main, elastic, propagator), s.
    pub cpu: schemas::timing::CpuUsage,
}

/// Settings of one plant run.
pub struct PlantRun<'a> {
    /// The prepared scenario.
    pub prepared: &'a Prepared,
    /// iceoryx2 domain.
    pub prefix: &'a str,
    /// Timing mode.
    pub mode: Mode,
    /// Simulated duration, s.
    pub duration_s: f64,
    /// Print progress and the summary.
    pub verbose: bool,
    /// Write the log here as the flight goes (docs/formats.md); none when `None`.
    pub log: Option<&'a Path>,
    /// How long to wait for the first command, instead of `[plant] lockstep_timeout_s` (a
    /// controller on another host, started by hand, may take longer to come).
    pub first_command_wait: Option<Duration>,
}

/// The real-time schedule of a flight, ns (docs/runtime.md §3).
#[derive(Clone, Copy)]
struct Timing {
    period_ns: u64,
    /// The answer to a state is in time within this long after its deadline.
    command_window_ns: u64,
    /// The plant wakes this long before a deadline and polls to it.
    publish_lead_ns: u64,
    /// After publishing, it polls this long for the answer before waiting on the event.
    command_poll_ns: u64,
}

impl Timing {
    fn of(runtime: &PlantRuntime, period_s: f64) -> Self {
        let ns = |s: f64| (s * 1e9).round() as u64;
        Timing {
            period_ns: ns(period_s),
            command_window_ns: ns(runtime.command_window(period_s)),
            publish_lead_ns: ns(runtime.publish_lead_s),
            command_poll_ns: ns(runtime.command_poll_s),
        }
    }
}

/// The loop's working set: ports, integrator, gate, statistics, the sample being built.
struct Plant<'a> {
    p: &'a Prepared,
    runtime: PlantRuntime,
    mode: Mode,
    state_tx: services::Sender<PlantState>,
    command_rx: services::Receiver<Command>,
    status_tx: services::Sender<PlantStatus>,
    parameters_rx: services::Receiver<ParameterTable>,
    gate: CommandGate,
    stats: Stats,
    sample: Box<PlantState>,
    status: Box<PlantStatus>,
    /// Sequence, send time and deadline (0: none) of the state in force.
    published: (u64, u64, u64),
    /// Newest state answered by an accepted command.
    answered: u64,
    /// The freshest accepted command and when it arrived.
    latest: Option<(Command, Instant)>,
    last_valid: Controls,
    failsafe: bool,
    applied: (Controls, u64),
    ranges: [[f64; 2]; 4],
    /// Time spent in this step's iceoryx2 calls off the critical path: the sends (state and
    /// status) and the consumption of the command notifications.
    sending: Duration,
    /// The schedule; its period and command window are carried by every real-time state.
    timing: Timing,
    /// How the main thread polls before a state's deadline and for its answer (real time).
    poller: schemas::timing::Poller,
    /// The wait for the first command.
    first_command_wait: Duration,
}

/// Runs the plant in its own node of domain `prefix` until the scenario's end or SIGINT/SIGTERM.
pub fn run(run: &PlantRun) -> Result<PlantReport, PlantError> {
    let p = run.prepared;
    check_capacity(p)?;
    let cleaned = services::remove_dead_nodes(run.prefix)?;
    if cleaned > 0 && run.verbose {
        eprintln!(
            "gtm-plant: removed the stale resources of {cleaned} dead node(s) in domain '{}'",
            run.prefix
        );
    }
    let node = services::node(run.prefix, "gtm-plant")?;
    let runtime = p.scenario.plant;
    let ranges = runtime.command_limits().ranges();
    let mut plant = Plant {
        p,
        runtime,
        mode: run.mode,
        state_tx: services::plant_state_sender(&node)?,
        command_rx: services::command_receiver(&node, true)?,
        status_tx: services::plant_status_sender(&node)?,
        parameters_rx: services::parameters_receiver(&node)?,
        gate: CommandGate::new(ranges),
        stats: Stats { failsafe_log: Vec::with_capacity(stats::FAILSAFE_LOG), ..Stats::default() },
        sample: Box::default(),
        status: Box::default(),
        published: (0, 0, 0),
        answered: 0,
        latest: None,
        last_valid: p.trim.controls,
        failsafe: false,
        applied: (p.trim.controls, 0),
        ranges,
        sending: Duration::ZERO,
        timing: Timing::of(&runtime, 1.0 / p.scenario.integrator.coupling_rate_hz),
        poller: schemas::timing::Poller::spinning(),
        first_command_wait: run
            .first_command_wait
            .unwrap_or(Duration::from_secs_f64(runtime.lockstep_timeout_s)),
    };
    plant.fly(run)
}

fn check_capacity(p: &Prepared) -> Result<(), PlantError> {
    let (n_e, beams) = (p.model.n_e(), p.model.sensors.len());
    if n_e > MAX_ELASTIC || beams > MAX_BEAMS {
        return Err(PlantError::Capacity(format!(
            "the model has {n_e} elastic coordinates and {beams} beams; a state sample carries at most \
             {MAX_ELASTIC} and {MAX_BEAMS}"
        )));
    }
    Ok(())
}

impl Plant<'_> {
    fn fly(&mut self, run: &PlantRun) -> Result<PlantReport, PlantError> {
        let p = self.p;
        let model = &p.model;
        let placement = (self.mode == Mode::Realtime && self.runtime.pin_to_cores)
            .then(schemas::timing::Placement::on_this_machine);
        let integration = Integration::Production {
            // Lockstep: steps a round trip to the controller apart, which the elastic thread
            // polls through yielding (a busy poll took a core from the controller). Real time:
            // the jobs come at the coupling rate; on a core of its own the elastic thread
            // wakes ahead of them, beside the plant's main thread it blocks (they take turns).
            handoff: match (self.mode, placement) {
                (Mode::Lockstep, _) => Handoff::YIELDING,
                (Mode::Realtime, Some(cores)) if cores.elastic_alone() => Handoff::REAL_TIME,
                (Mode::Realtime, _) => Handoff::PACED,
            },
            elastic_core: placement.map(|cores| cores.elastic),
        };
        let mut flight = Flight::new(p, integration)?;
        // Pinned after the integrator started its threads: the elastic thread pins itself, the
        // propagator worker keeps the process's cores.
        if let Some(cores) = placement {
            if let Err(e) = schemas::timing::pin_to_cores(&[cores.plant]) {
                eprintln!("gtm-plant: not pinned, {e}");
            }
        }
        if self.mode == Mode::Realtime {
            if let Err(e) = schemas::timing::prefer_low_latency() {
                eprintln!("gtm-plant: {e}");
            }
        }
        let period = flight.macro_step();
        let coupling_rate_hz = p.scenario.integrator.coupling_rate_hz;
        let steps = (run.duration_s / period).round() as u64;
        let mut progress = run.verbose.then(|| gtm_runtime::Progress::new("gtm-plant", run.duration_s, "s"));
        let log_every = ((coupling_rate_hz / p.scenario.output.log_rate_hz).round() as u64).max(1);
        let status_every = ((coupling_rate_hz / self.runtime.status_rate_hz).round() as u64).max(1);
        let columns = sim::log_columns(model);
        let log_rate = p.scenario.output.log_rate_hz;
        let mut log = match run.log {
            Some(path) => {
                Some(log_stream::LogStream::create(path, &columns, log_rate).map_err(PlantError::Output)?)
            }
            None => None,
        };
        let mut interrupted = false;
        let mut diverged_at_s = None;
        let timing = self.timing;
        self.prepare_state(&mut flight, 0, 0)?;
        self.send_state()?;
        // Real time: state k's deadline is t₀ + k P, t₀ when the first answer arrived (a
        // controller designing its law at start-up is not a missed deadline).
        let mut clock: Option<u64> = None;
        // The wall time counts from the first answer (not the controller's start-up).
        let mut started: Option<Instant> = None;
        let mut k = 0;
        while k < steps {
            let t = k as f64 * period;
            let misses_before = self.stats.late_commands + self.stats.missing_commands;
            let command = match (self.mode, clock) {
                (Mode::Realtime, Some(t0)) => self.obtain_in_window(t0 + k * timing.period_ns)?,
                _ => {
                    let c = self.obtain_lockstep()?;
                    if self.mode == Mode::Realtime && c.is_some() {
                        clock = Some(monotonic_ns() - k * timing.period_ns);
                    }
                    if c.is_some() && started.is_none() {
                        started = Some(Instant::now());
                    }
                    c
                }
            };
            if services::termination_requested() {
                interrupted = true;
                break;
            }
            let computing = Instant::now();
            self.sending = Duration::ZERO;
            let u = self.apply(&mut flight, command, t);
            if let (Some(log), 0) = (&mut log, k % log_every) {
                push_log_row(log.rows(), &self.sample, &u);
                log.hand_over();
            }
            let integrating = Instant::now();
            flight.advance()?;
            let integrated = integrating.elapsed();
            if flight.diverged() {
                diverged_at_s = Some(t + period);
                break;
            }
            self.stats.steps += 1;
            k += 1;
            let flags = if k == steps { plant_flags::FINISHED } else { 0 };
            let deadline = clock.map_or(0, |t0| t0 + k * timing.period_ns);
            self.prepare_state(&mut flight, flags, deadline)?;
            // Off the critical path: the notifications of the commands taken while polling
            // (counted with the sends, as the step's IPC).
            let acknowledging = Instant::now();
            self.before_blocking()?;
            self.sending += acknowledging.elapsed();
            let prepared = computing.elapsed();
            self.stats.step_compute.record(prepared.as_nanos() as u64);
            if deadline > 0 {
                // Fixed phase: the state leaves at its deadline.
                // Commands that come meanwhile (a claim for authority after the holder's
                // answer) are taken as they come: under a flood of them the queue would keep
                // only the newest few until the next window.
                let mut poller = self.poller;
                let woke =
                    schemas::timing::wait_until_ns_with(deadline, timing.publish_lead_ns, &mut poller, |t| {
                        self.take_commands_until(t)
                    });
                self.poller = poller;
                self.stats.wake_lateness.record(woke?);
            }
            let sent_at = Instant::now();
            let sent = self.send_state()?;
            if deadline > 0 {
                let late = sent.saturating_sub(deadline);
                self.stats.publish_lateness.record(late);
                let overrun = late > timing.period_ns / 2;
                self.stats.overruns += u64::from(overrun);
                let commanded = self.stats.late_commands + self.stats.missing_commands;
                if overrun || commanded > misses_before {
                    self.stats.deadline_misses += 1;
                }
            }
            if k % status_every == 0 {
                self.publish_status(k as f64 * period, false)?;
            }
            if let Some(p) = progress.as_mut().filter(|_| k % (steps / 100).max(1) == 0) {
                p.set(k as f64 * period);
            }
            self.stats.integrator_step.record(integrated.as_nanos() as u64);
            self.stats.publishing.record(self.sending.as_nanos() as u64);
            let overhead = (prepared + sent_at.elapsed()).saturating_sub(integrated + self.sending);
            self.stats.step_overhead.record(overhead.as_nanos() as u64);
        }
        if let (Some(log), true) = (&mut log, steps > 0 && k == steps) {
            push_log_row(log.rows(), &self.sample, &flight.applied());
        }
        if interrupted || diverged_at_s.is_some() {
            // Tell the controllers the flight is over.
            self.sample.flags |= plant_flags::FINISHED;
            self.sample.header.sequence += 1;
            self.sample.header.sent_ns = monotonic_ns();
            self.state_tx.send(&self.sample)?;
        }
        if let Some(log) = log {
            log.finish().map_err(PlantError::Output)?;
        }
        let wall = started.map_or(0.0, |s| s.elapsed().as_secs_f64());
        self.publish_status(k as f64 * period, true)?;
        if let Some(p) = &progress {
            p.finish();
        }
        let production = flight.multirate();
        Ok(PlantReport {
            stats: std::mem::take(&mut self.stats),
            gate: self.gate.clone(),
            sim_time_s: k as f64 * period,
            wall_time_s: wall,
            interrupted,
            ended_in_failsafe: self.failsafe,
            diverged_at_s,
            strip_theory: flight.prepared().model.aero.theory.name(),
            states: StateLayout::of(&flight.prepared().model).len(),
            omega_h: flight.omega_h(),
            elastic_substeps: flight.inner_steps(),
            propagator_refreshes: production.map_or(0, MultiRate::propagator_refreshes),
            integrator_times: production.map(MultiRate::step_times).unwrap_or_default(),
            schedule: [
                timing.period_ns,
                timing.command_window_ns,
                timing.publish_lead_ns,
                timing.command_poll_ns,
            ]
            .map(|ns| ns as f64 * 1e-9),
            cpu: schemas::timing::cpu_usage(),
            poll_back_offs: self.poller.back_offs(),
        })
    }

    /// Lockstep: waits for the valid answer to the state in force (polling for the command
    /// poll, then on the command event, re-announcing the state every 20 ms for late
    /// subscribers) or the lockstep timeout. In FAILSAFE (a step went unanswered for the whole
    /// timeout: the controller is gone) it waits one period per step only, so that a flight
    /// without a controller goes on at real-time pace until one claims authority. Before the
    /// first command it waits [`PlantRun::first_command_wait`].
    fn obtain_lockstep(&mut self) -> Result<Option<Command>, PlantError> {
        let start = monotonic_ns();
        let wait = if self.failsafe {
            Duration::from_nanos(self.timing.period_ns)
        } else if self.latest.is_none() {
            self.first_command_wait
        } else {
            Duration::from_secs_f64(self.runtime.lockstep_timeout_s)
        };
        let give_up = Instant::now() + wait;
        loop {
            if self.take_commands()? {
                return Ok(self.latest.map(|(c, _)| c));
            }
            let now = Instant::now();
            if now >= give_up || services::termination_requested() {
                self.stats.missing_commands += 1;
                return Ok(None);
            }
            if monotonic_ns() < start + self.timing.command_poll_ns {
                std::thread::yield_now();
            } else if self.before_blocking()? {
                return Ok(self.latest.map(|(c, _)| c));
            } else if !self.command_rx.wait(REANNOUNCE.min(give_up - now))? {
                self.state_tx.refresh();
                self.state_tx.notify()?;
            }
        }
    }

    /// Real time: the answer to the state published at `deadline_ns`, polled for the command
    /// poll and then waited for on the command event until the end of the command window;
    /// taken as soon as it is in. Without it in the window (counted late), the freshest valid
    /// command, unless none arrived within the failsafe timeout.
    fn obtain_in_window(&mut self, deadline_ns: u64) -> Result<Option<Command>, PlantError> {
        let window_end = deadline_ns + self.timing.command_window_ns;
        let poll_end = (deadline_ns + self.timing.command_poll_ns).min(window_end);
        let mut answered = false;
        self.poller.start();
        loop {
            answered |= self.take_commands()?;
            let now = monotonic_ns();
            if answered || now >= window_end || services::termination_requested() {
                break;
            }
            if now < poll_end && self.poller.may_poll() {
                self.poller.pause();
            } else if self.before_blocking()? {
                answered = true;
            } else {
                self.command_rx.wait(Duration::from_nanos(window_end - now))?;
            }
        }
        if !answered {
            self.stats.late_commands += 1;
        }
        let timeout = Duration::from_secs_f64(self.runtime.failsafe_timeout_s);
        match self.latest {
            Some((c, at)) if at.elapsed() <= timeout => Ok(Some(c)),
            _ => {
                self.stats.missing_commands += 1;
                Ok(None)
            }
        }
    }

    /// Real time, between a step's answer and the next state's deadline: waits on the command
    /// event until CLOCK_MONOTONIC reads `until_ns`, taking the commands that come (judged,
    /// the freshest valid one held for a step without an answer in its window).
    fn take_commands_until(&mut self, until_ns: u64) -> Result<(), PlantError> {
        loop {
            let now = monotonic_ns();
            if now >= until_ns || services::termination_requested() {
                return Ok(());
            }
            self.command_rx.wait(Duration::from_nanos(until_ns - now))?;
            self.take_commands()?;
        }
    }

    /// Consumes the command event's notifications, then takes the queue once more (a command
    /// whose notification was consumed must not be left for a blocking wait to miss); true
    /// when one answers the state in force. Polling costs no system call: the notifications
    /// are consumed only here, before a blocking wait, and once a step off the critical path.
    fn before_blocking(&mut self) -> Result<bool, PlantError> {
        self.command_rx.acknowledge()?;
        self.take_commands()
    }

    /// Takes every queued command through the gate; true when one answers the state in force.
    fn take_commands(&mut self) -> Result<bool, PlantError> {
        let mut answered_current = false;
        while let Some(c) = self.command_rx.try_receive()? {
            let received = monotonic_ns();
            let (seq, sent, deadline) = self.published;
            let Some(accepted) = self.gate.judge(&c, seq, self.answered) else { continue };
            if accepted.answers_state == seq && self.answered < seq {
                self.record_hops(&accepted, sent, received);
                if deadline > 0 {
                    self.stats.state_age.record(accepted.state_received_ns.saturating_sub(deadline));
                }
            }
            answered_current |= accepted.answers_state == seq;
            self.answered = accepted.answers_state;
            self.latest = Some((accepted, Instant::now()));
        }
        Ok(answered_current)
    }

    fn record_hops(&mut self, c: &Command, state_sent: u64, received: u64) {
        let s = &mut self.stats;
        s.round_trip.record(received.saturating_sub(state_sent));
        s.plant_to_controller.record(c.state_received_ns.saturating_sub(state_sent));
        s.controller_compute.record(c.header.sent_ns.saturating_sub(c.state_received_ns));
        s.controller_to_plant.record(received.saturating_sub(c.header.sent_ns));
    }

    /// The controls for the step from `t`: the command (or the failsafe hold) plus the
    /// scenario's open-loop inputs, clamped to the limits, then delayed by the scenario's
    /// input delay (what reaches the integrator, and what is published as applied).
    fn apply(&mut self, flight: &mut Flight<&Prepared>, command: Option<Command>, t: f64) -> Controls {
        let base = match command {
            Some(c) => {
                if self.failsafe {
                    self.stats.failsafe_left(t, self.gate.authority());
                }
                self.failsafe = false;
                self.last_valid = Controls::from_array(c.controls);
                self.stats.commands_applied += 1;
                self.applied.1 = c.header.sequence;
                self.last_valid
            }
            None => {
                if !self.failsafe {
                    self.failsafe = true;
                    self.stats.failsafe_entered(t);
                }
                self.applied.1 = 0;
                match self.runtime.failsafe_hold {
                    FailsafeHold::Trim => self.p.trim.controls,
                    FailsafeHold::Last => self.last_valid,
                }
            }
        };
        let trim = self.p.trim.controls.to_array();
        let open_loop = flight.open_loop_controls().to_array();
        let mut u = base.to_array();
        for (i, v) in u.iter_mut().enumerate() {
            *v = (*v + open_loop[i] - trim[i]).clamp(self.ranges[i][0], self.ranges[i][1]);
        }
        self.applied.0 = flight.apply(Controls::from_array(u));
        self.applied.0
    }

    /// Fills the state sample of the flight's current step, for [`Self::send_state`].
    fn prepare_state(
        &mut self,
        flight: &mut Flight<&Prepared>,
        flags: u32,
        deadline_ns: u64,
    ) -> Result<(), PlantError> {
        let air = flight.flight_data()?;
        self.fill_sample(flight.state(), &air, flight.time());
        let s = &mut self.sample;
        s.header.sequence = flight.steps() + 1;
        s.flags = flags
            | if self.failsafe { plant_flags::FAILSAFE } else { 0 }
            | if self.mode == Mode::Lockstep { plant_flags::LOCKSTEP } else { 0 };
        let (epoch, id) = self.gate.authority().unwrap_or((0, 0));
        (s.authority_epoch, s.authority_controller) = (epoch, id);
        s.applied_command_sequence = self.applied.1;
        s.applied_controls = self.applied.0.to_array();
        (s.deadline_ns, s.period_ns, s.command_window_ns) = match deadline_ns {
            0 => (0, 0, 0),
            d => (d, self.timing.period_ns, self.timing.command_window_ns),
        };
        Ok(())
    }

    /// Publishes the prepared state sample; returns when it was sent (CLOCK_MONOTONIC, ns).
    fn send_state(&mut self) -> Result<u64, PlantError> {
        let s = &mut self.sample;
        s.header.sent_ns = monotonic_ns();
        let sending = Instant::now();
        self.state_tx.send(s)?;
        self.sending += sending.elapsed();
        self.published = (s.header.sequence, s.header.sent_ns, s.deadline_ns);
        Ok(s.header.sent_ns)
    }

    /// The state's quantities, with the air data `air` of state `x` at time `t`
    /// (allocation-free with the production integrator: [`Flight::flight_data`]).
    fn fill_sample(&mut self, x: &DVector<f64>, air: &FlightData, t: f64) {
        let model = &self.p.model;
        let layout = StateLayout::of(model);
        let r = RigidState::of(&layout, x);
        let s = &mut self.sample;
        s.header.sim_time_s = t;
        s.position_ned_m = r.position.into();
        s.euler_rad = r.euler.into();
        s.body_velocity_m_s = r.v.into();
        s.body_rates_rad_s = r.omega.into();
        s.specific_force_m_s2 = air.specific_force_m_s2.into();
        s.airspeed_m_s = air.airspeed_m_s;
        s.alpha_rad = air.alpha_rad;
        s.beta_rad = air.beta_rad;
        s.mach = air.mach;
        s.altitude_m = -r.position.z;
        s.load_factor = air.load_factor;
        let n_e = layout.n_e;
        let q = &x.as_slice()[StateLayout::ELASTIC..StateLayout::ELASTIC + n_e];
        let q_dot = &x.as_slice()[layout.elastic_rate()..layout.elastic_rate() + n_e];
        s.n_elastic = n_e as u32;
        s.elastic[..n_e].copy_from_slice(q);
        s.elastic_rate[..n_e].copy_from_slice(q_dot);
        let projection = &model.modal_projection;
        let n_modes = projection.nrows().min(MAX_MODES);
        s.n_modes = n_modes as u32;
        for i in 0..n_modes {
            let row = projection.row(i);
            s.modal_amplitude[i] = row.iter().zip(q.iter()).map(|(a, b)| a * b).sum();
            s.modal_rate[i] = row.iter().zip(q_dot.iter()).map(|(a, b)| a * b).sum();
        }
        s.n_beams = model.sensors.len() as u32;
        for (i, sensor) in model.sensors.iter().enumerate() {
            s.tip_deflection_m[i] = sensor.tip_deflection_of(q);
            s.root_bending_moment_nm[i] = sensor.root_bending_moment_of(q);
        }
    }

    /// Applies the FAILSAFE parameters of the newest valid table that a ground station set and
    /// that differ from those in force (checked with the status, off the critical path),
    /// recording each change at `t`.
    fn take_parameters(&mut self, t: f64) -> Result<(), PlantError> {
        use schemas::parameters::{failsafe_hold, FS_HOLD, FS_TIMEOUT};
        let (newest, refused) = services::newest_parameters(&self.parameters_rx)?;
        self.stats.bad_parameters += refused;
        let Some(table) = newest else { return Ok(()) };
        let mut record = |name: &str, value: f64| {
            let change = ParameterChange { name: name.into(), value, sim_time_s: t, refused: None };
            self.stats.parameter_changes.push(change);
        };
        let timeout = table.values[FS_TIMEOUT];
        if table.is_set(FS_TIMEOUT) && timeout != self.runtime.failsafe_timeout_s {
            self.runtime.failsafe_timeout_s = timeout;
            record("FS_TIMEOUT", timeout);
        }
        let hold = failsafe_hold(table.values[FS_HOLD]);
        if table.is_set(FS_HOLD) && hold != self.runtime.failsafe_hold {
            self.runtime.failsafe_hold = hold;
            record("FS_HOLD", table.values[FS_HOLD]);
        }
        Ok(())
    }

    fn publish_status(&mut self, t: f64, finished: bool) -> Result<(), PlantError> {
        self.take_parameters(t)?;
        let s = &mut self.status;
        s.header.sequence += 1;
        s.header.sim_time_s = t;
        s.mode = self.mode.code();
        s.flags = if self.failsafe { plant_flags::FAILSAFE } else { 0 }
            | if finished { plant_flags::FINISHED } else { 0 }
            | if self.mode == Mode::Lockstep { plant_flags::LOCKSTEP } else { 0 };
        s.last_applied = self.applied.0.to_array();
        s.last_applied_sequence = self.applied.1;
        self.stats.fill(s);
        self.gate.fill(s);
        s.header.sent_ns = monotonic_ns();
        let sending = Instant::now();
        self.status_tx.send(s)?;
        self.sending += sending.elapsed();
        Ok(())
    }
}

/// One log row ([`sim::log_signals`]) from the state sample and the controls applied from it.
fn push_log_row(rows: &mut Vec<f64>, s: &PlantState, u: &Controls) {
    let beams = s.n_beams as usize;
    plant::sim::signals::SignalValues {
        time_s: s.header.sim_time_s,
        position_ned_m: s.position_ned_m,
        altitude_m: s.altitude_m,
        euler_rad: s.euler_rad,
        body_velocity_m_s: s.body_velocity_m_s,
        body_rates_rad_s: s.body_rates_rad_s,
        alpha_rad: s.alpha_rad,
        beta_rad: s.beta_rad,
        airspeed_m_s: s.airspeed_m_s,
        mach: s.mach,
        load_factor: s.load_factor,
        controls: u.to_array(),
        tip_deflection_m: &s.tip_deflection_m[..beams],
        root_bending_moment_nm: &s.root_bending_moment_nm[..beams],
        modal_amplitude: &s.modal_amplitude[..s.n_modes as usize],
    }
    .push_row(rows);
}

/// The run's summary (written as `plant_summary.json`).
pub fn summary(r: &PlantReport, mode: Mode) -> PlantSummary {
    let us = |l: &gtm_runtime::Latency| LatencyUs::from_ns(l.quantiles());
    let s = &r.stats;
    let holder = |(epoch, controller): (u32, u32)| Holder { epoch, controller };
    let rejected = reject::NAMES
        .iter()
        .zip(r.gate.rejected)
        .filter(|(name, _)| **name != "spare")
        .map(|(name, n)| (name.to_string(), n))
        .collect();
    let [force_balance, main_other, main_waiting, elastic_propagation, elastic_waiting, elastic_pickup] =
        r.integrator_times.per_step_us();
    PlantSummary {
        mode: match mode {
            Mode::Lockstep => "lockstep",
            Mode::Realtime => "realtime",
        }
        .into(),
        sim_time_s: r.sim_time_s,
        wall_time_s: r.wall_time_s,
        real_time_factor: if r.wall_time_s > 0.0 { r.sim_time_s / r.wall_time_s } else { 0.0 },
        steps: s.steps,
        interrupted: r.interrupted,
        diverged_at_s: r.diverged_at_s,
        commands_applied: s.commands_applied,
        late_commands: s.late_commands,
        missing_commands: s.missing_commands,
        overruns: s.overruns,
        deadline_misses: s.deadline_misses,
        deadline_miss_ratio: s.deadline_miss_ratio(),
        failsafe_episodes: s.failsafe_episodes,
        failsafe: s
            .failsafe_log
            .iter()
            .map(|f| FailsafeRecord {
                start_s: f.start_s,
                end_s: f.end_s,
                duration_s: f.end_s.map(|e| e - f.start_s),
                holder: f.holder.map(holder),
            })
            .collect(),
        ended_in_failsafe: r.ended_in_failsafe,
        parameter_changes: s.parameter_changes.clone(),
        bad_parameters: s.bad_parameters,
        authority_changes: r.gate.authority_changes,
        authority: r.gate.authority().map(holder),
        rejected,
        round_trip_us: us(&s.round_trip),
        plant_to_controller_us: us(&s.plant_to_controller),
        controller_compute_us: us(&s.controller_compute),
        controller_to_plant_us: us(&s.controller_to_plant),
        publish_lateness_us: us(&s.publish_lateness),
        state_age_us: us(&s.state_age),
        wake_lateness_us: us(&s.wake_lateness),
        step_compute_us: us(&s.step_compute),
        integrator_step_us: us(&s.integrator_step),
        step_overhead_us: us(&s.step_overhead),
        publishing_us: us(&s.publishing),
        overhead_ratio: s.overhead_ratio(),
        latency_samples: s.round_trip.len(),
        strip_theory: r.strip_theory.to_string(),
        states: r.states as u64,
        omega_h: OmegaH { macro_step: r.omega_h.0, elastic: r.omega_h.1 },
        schedule: Schedule {
            period_s: r.schedule[0],
            command_window_s: r.schedule[1],
            publish_lead_s: r.schedule[2],
            command_poll_s: r.schedule[3],
        },
        poll_back_offs: r.poll_back_offs,
        cpu: r.cpu.share(r.wall_time_s),
        elastic_substeps: r.elastic_substeps as u64,
        propagator_refreshes: r.propagator_refreshes,
        integrator_us_per_step: IntegratorTimes {
            force_balance,
            main_other,
            main_waiting,
            elastic_propagation,
            elastic_waiting,
            elastic_pickup,
        },
    }
}

/// The summary printed at exit.
pub fn print_summary(r: &PlantReport, mode: Mode) {
    let s = &r.stats;
    let q = |l: &gtm_runtime::Latency| {
        let [a, b, c] = l.quantiles();
        format!("p50 {:.1} µs, p99 {:.1} µs, p99.9 {:.1} µs", a as f64 / 1e3, b as f64 / 1e3, c as f64 / 1e3)
    };
    eprintln!(
        "gtm-plant: {:?}, {} steps, {:.2} s simulated in {:.2} s ({:.1}x real time){}",
        mode,
        s.steps,
        r.sim_time_s,
        r.wall_time_s,
        r.sim_time_s / r.wall_time_s.max(1e-9),
        if r.interrupted { ", interrupted" } else { "" }
    );
    eprintln!(
        "  commands applied {}, late {}, missing {}, overruns {}, deadline misses {} (ratio {:.4}), failsafe episodes {}",
        s.commands_applied,
        s.late_commands,
        s.missing_commands,
        s.overruns,
        s.deadline_misses,
        s.deadline_miss_ratio(),
        s.failsafe_episodes
    );
    let rejected: Vec<String> = reject::NAMES
        .iter()
        .zip(r.gate.rejected)
        .filter(|(_, n)| *n > 0)
        .map(|(name, n)| format!("{name} {n}"))
        .collect();
    eprintln!(
        "  rejected: {}; authority changes {}",
        if rejected.is_empty() { "none".to_string() } else { rejected.join(", ") },
        r.gate.authority_changes
    );
    eprintln!("  round trip state→command: {}", q(&s.round_trip));
    eprintln!(
        "  plant→controller {}; controller compute {}",
        q(&s.plant_to_controller),
        q(&s.controller_compute)
    );
    eprintln!("  controller→plant {}", q(&s.controller_to_plant));
    eprintln!(
        "  integrator step {}; the rest of the step {} (ratio {:.3} at p50); publishing {}",
        q(&s.integrator_step),
        q(&s.step_overhead),
        s.overhead_ratio(),
        q(&s.publishing)
    );
    if mode == Mode::Realtime {
        eprintln!(
            "  publish lateness: {}; state age at the controller {}",
            q(&s.publish_lateness),
            q(&s.state_age)
        );
        eprintln!("  wake lateness: {}; step compute {}", q(&s.wake_lateness), q(&s.step_compute));
    }
}
