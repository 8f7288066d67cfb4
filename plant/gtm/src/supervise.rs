//! The supervisor of `gtm fly` (docs/runtime.md §9): it runs the plant, the controller and the
//! MAVLink bridge as child processes, watches them and the plant's status, and keeps the
//! flight going when a controller or the bridge fails.
//!
//! - A controller that exits with an error or is killed by a signal is an **episode**; the
//!   plant meanwhile holds its failsafe command (it needs nobody for that).
//! - A controller that is alive but silent (stopped, deadlocked, looping) shows as the plant's
//!   FAILSAFE flag in its status while the process still runs: after the hang grace the
//!   supervisor kills it (SIGKILL), which makes it an episode like any other.
//! - A controller that exits normally (exit code 0) while the plant flies has handed over:
//!   `gtm swap` put another one in authority. No failure. Should the plant then fall into
//!   FAILSAFE for the hang grace with no controller of the supervisor running (the one swapped
//!   in has gone), that is an episode too.
//! - Each episode is answered by the restart policy: a new generation of the controller (or
//!   the bridge) is started after a back-off; a controller claims authority with the next
//!   epoch and starts bumpless from the plant's last applied command.
//! - The plant ending ends the flight: normally, the bridge is stopped and the controllers see
//!   the last state; with an error or a signal, every child is stopped and the flight fails.
//! - The first controller failing before the plant has flown a step is a setup error (the
//!   scenario, the law's design): every child is stopped and the flight fails; a restart
//!   would only repeat it.
//! - Across hosts (docs/runtime.md §12) a `gtm-gateway` is supervised like the bridge. On the
//!   plant's host it is stopped shortly after the plant, once the last state has crossed; on
//!   the controller's host ([`Supervisor::plant_elsewhere`]) the plant's status arrives through
//!   it, the flight ends when that status says FINISHED (the gateway is stopped once the
//!   controllers have seen it), and a plant silent for too long is a lost flight.

use std::path::PathBuf;
use std::process::{Child, Command as Process, ExitStatus};
use std::time::{Duration, Instant};

use schemas::services;
use schemas::wire::{plant_flags, PlantStatus, ReferenceProfile};

use super::CliError;

/// What the supervisor does when a controller or the bridge ends before the flight.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RestartPolicy {
    /// No restart: the flight goes on in FAILSAFE (without telemetry) to its end.
    Never,
    /// One restart per process, then as `Never`.
    Once,
    /// Up to `max_restarts` per process.
    Always,
}

impl RestartPolicy {
    /// Parses `never`, `once` or `always`.
    pub fn parse(s: &str) -> Result<Self, String> {
        match s {
            "never" => Ok(Self::Never),
            "once" => Ok(Self::Once),
            "always" => Ok(Self::Always),
            _ => Err(format!("'{s}': expected never, once or always")),
        }
    }

    /// The name [`Self::parse`] reads.
    pub fn name(self) -> &'static str {
        match self {
            Self::Never => "never",
            Self::Once => "once",
            Self::Always => "always",
        }
    }
}

/// How the supervisor answers failures.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Policy {
    /// Whether to restart.
    pub restart: RestartPolicy,
    /// Restarts per process under [`RestartPolicy::Always`].
    pub max_restarts: u32,
    /// How long the plant may be in FAILSAFE with a controller of the supervisor alive (or
    /// with none running) before the supervisor acts.
    pub hang_grace: Duration,
}

impl Default for Policy {
    fn default() -> Self {
        Self { restart: RestartPolicy::Always, max_restarts: 5, hang_grace: Duration::from_millis(500) }
    }
}

impl Policy {
    /// The longest back-off between two restarts.
    pub const LONGEST_BACK_OFF: Duration = Duration::from_secs(4);
    /// A restarted controller that has not taken authority this long after its start, while
    /// the plant is in FAILSAFE, counts as hung (its start-up designs the law first).
    pub const START_TIMEOUT: Duration = Duration::from_secs(10);

    /// The policy from the command line's figures, checked: the hang grace in s (0 to 60),
    /// at most 100 restarts.
    pub fn new(restart: RestartPolicy, max_restarts: u32, hang_grace_s: f64) -> Result<Self, CliError> {
        if !(0.0..=60.0).contains(&hang_grace_s) {
            return Err(CliError::Argument {
                name: "--hang-grace",
                reason: format!("{hang_grace_s} s: must be 0 to 60 s"),
            });
        }
        if max_restarts > 100 {
            return Err(CliError::Argument {
                name: "--max-restarts",
                reason: format!("{max_restarts}: at most 100"),
            });
        }
        Ok(Self { restart, max_restarts, hang_grace: Duration::from_secs_f64(hang_grace_s) })
    }

    /// Restarts a process may have.
    pub fn limit(&self) -> u32 {
        match self.restart {
            RestartPolicy::Never => 0,
            RestartPolicy::Once => 1,
            RestartPolicy::Always => self.max_restarts,
        }
    }

    /// The wait before restart number `k` (1, 2, …): none before the first (the flight is in
    /// FAILSAFE meanwhile), then 0.25 s doubled each time up to [`Self::LONGEST_BACK_OFF`], so
    /// that a process that fails at once does not spin.
    pub fn back_off(k: u32) -> Duration {
        if k <= 1 {
            return Duration::ZERO;
        }
        let quarter = Duration::from_millis(250);
        quarter.saturating_mul(1 << (k - 2).min(8)).min(Self::LONGEST_BACK_OFF)
    }
}

/// The processes the supervisor runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Role {
    /// `gtm-controller`.
    Controller,
    /// `gtm-bridge`.
    Bridge,
    /// `gtm-plant`.
    Plant,
    /// `gtm-gateway`.
    Gateway,
}

impl Role {
    /// The executable's name.
    pub fn name(self) -> &'static str {
        match self {
            Self::Controller => "gtm-controller",
            Self::Bridge => "gtm-bridge",
            Self::Plant => "gtm-plant",
            Self::Gateway => "gtm-gateway",
        }
    }
}

/// The command line of a process's generation `g` (1 for the first start).
pub type Recipe = Box<dyn Fn(u32) -> Result<Process, CliError>>;

/// One supervised process and its generations.
struct Member {
    role: Role,
    recipe: Recipe,
    child: Option<Child>,
    /// The running (or last) generation, from 1.
    generation: u32,
    started: Instant,
    /// The running generation has held authority (controllers).
    claimed: bool,
    /// A restart due at this time, answering this episode.
    restart_at: Option<(Instant, usize)>,
    /// The running generation was killed as hung in this episode.
    killed_in: Option<usize>,
    /// No more restarts (the policy's limit was reached, or the flight is over).
    gave_up: bool,
    /// The last generation's exit, once it is not restarted.
    exit: Option<ExitStatus>,
    /// SIGTERM was sent to the running generation at the flight's end.
    stopped: bool,
}

/// A restart that answered an episode.
#[derive(Clone, Debug, PartialEq)]
pub struct Restart {
    /// Wall time since the flight's start, s.
    pub wall_s: f64,
    /// Simulated time at the plant's last status, s.
    pub sim_time_s: f64,
    /// The new generation (2 for the first restart).
    pub generation: u32,
    /// Its process id (a controller's id in its commands).
    pub pid: u32,
}

/// A failure and what the supervisor did about it.
#[derive(Clone, Debug, PartialEq)]
pub struct Episode {
    /// The process that failed.
    pub role: Role,
    /// What happened, in words.
    pub what: String,
    /// Its process id and generation.
    pub pid: u32,
    /// The generation that failed.
    pub generation: u32,
    /// Wall time since the flight's start, s.
    pub wall_s: f64,
    /// Simulated time at the plant's last status before it, s.
    pub sim_time_s: f64,
    /// The restart, when the policy allowed one.
    pub restart: Option<Restart>,
    /// Why there was none.
    pub not_restarted: Option<String>,
}

/// A controller that ended normally while the plant flew: it handed authority over.
#[derive(Clone, Debug, PartialEq)]
pub struct Handover {
    /// The controller that ended (its process id).
    pub pid: u32,
    /// Wall time since the flight's start, s.
    pub wall_s: f64,
    /// Simulated time at the plant's last status, s.
    pub sim_time_s: f64,
    /// The authority seen next in the plant's status: (controller id, epoch).
    pub holder: Option<(u32, u32)>,
}

/// The last generation of each process the supervisor ran (0: not run).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Generations {
    /// Of `gtm-controller`.
    pub controller: u32,
    /// Of `gtm-bridge`.
    pub bridge: u32,
    /// Of `gtm-gateway`.
    pub gateway: u32,
}

/// What the supervision saw.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Supervision {
    /// Failures and restarts, in order.
    pub episodes: Vec<Episode>,
    /// Controllers that handed over (swaps).
    pub handovers: Vec<Handover>,
    /// The plant's exit (None if it could not be reaped).
    pub plant_exit: Option<ExitStatus>,
    /// The last generation of each role.
    pub generations: Generations,
    /// The last exit of the bridge's last generation, when it failed and was not restarted.
    pub bridge_failed: Option<ExitStatus>,
    /// The same of the gateway.
    pub gateway_failed: Option<ExitStatus>,
    /// The plant on another host went silent for good (why, in words).
    pub plant_lost: Option<String>,
    /// The plant's last status.
    pub last_status: Option<PlantStatus>,
    /// Simulated time at the plant's last status, s.
    pub last_sim_time_s: f64,
    /// The first controller failed before the plant flew a step: the flight is stopped.
    pub startup_failure: Option<String>,
}

/// The supervisor: its children, the policy, and the plant's status as last seen.
pub struct Supervisor {
    members: Vec<Member>,
    policy: Policy,
    started: Instant,
    status: Option<PlantStatus>,
    /// Since when the plant's status shows FAILSAFE.
    failsafe_since: Option<Instant>,
    /// Controllers that ended normally while the plant flew, until its status shows why:
    /// the flight's end, or another holder (a handover).
    left: Vec<Handover>,
    seen: Supervision,
    /// The flight's progress while [`Supervisor::run`] watches it.
    progress: Option<gtm_runtime::Progress>,
    /// The plant flies on another host: its silence this long ends the flight.
    remote_silence: Option<Duration>,
    /// When the plant's last status arrived.
    heard: Instant,
    /// Since when, at the end, no plant or controller runs here.
    quiet_since: Option<Instant>,
}

/// How long after the plant's end the gateway on its host stays, so that the last state and
/// status reach the other host.
const GATEWAY_LINGER: Duration = Duration::from_millis(500);

/// Why a process ended, in words: "exit code 3", "signal 9 (SIGKILL)".
pub fn describe(status: &ExitStatus) -> String {
    use std::os::unix::process::ExitStatusExt;
    match (status.code(), status.signal()) {
        (Some(c), _) => format!("exit code {c}"),
        (None, Some(s)) => format!("signal {s} ({})", signal_name(s)),
        _ => status.to_string(),
    }
}

fn signal_name(signal: i32) -> &'static str {
    match signal {
        libc::SIGKILL => "SIGKILL",
        libc::SIGTERM => "SIGTERM",
        libc::SIGINT => "SIGINT",
        libc::SIGSEGV => "SIGSEGV",
        libc::SIGABRT => "SIGABRT",
        libc::SIGBUS => "SIGBUS",
        libc::SIGFPE => "SIGFPE",
        libc::SIGILL => "SIGILL",
        libc::SIGHUP => "SIGHUP",
        libc::SIGQUIT => "SIGQUIT",
        libc::SIGPIPE => "SIGPIPE",
        _ => "signal",
    }
}

/// Starts generation `generation` of `role`. The child gets SIGTERM should `gtm fly` itself
/// die (killed outright, it cannot stop them): no flight goes on unsupervised.
fn spawn(role: Role, recipe: &Recipe, generation: u32) -> Result<Child, CliError> {
    use std::os::unix::process::CommandExt;
    let mut command = recipe(generation)?;
    // SAFETY: prctl is async-signal-safe and touches only the child's own attributes.
    unsafe {
        command.pre_exec(|| {
            if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            Ok(())
        });
    }
    command.spawn().map_err(|e| CliError::output(role.name(), format!("cannot start: {e}")))
}

fn signal(child: &Child, signal: i32) {
    // SAFETY: a signal to our own child, not yet reaped (it is reaped only by try_wait/wait,
    // after which the child is dropped from its member).
    unsafe { libc::kill(child.id() as i32, signal) };
}

/// A message on a line of its own (above the progress bar while there is one).
fn note(progress: &Option<gtm_runtime::Progress>, line: &str) {
    match progress {
        Some(p) => p.note(line),
        None => eprintln!("{line}"),
    }
}

impl Supervisor {
    /// Starts the processes in the order given (a controller before the plant, so that it
    /// is ready for the first state) and supervises them by `policy`.
    pub fn start(processes: Vec<(Role, Recipe)>, policy: Policy) -> Result<Self, CliError> {
        // Built first: should a later process not start, dropping it stops the earlier ones.
        let mut supervisor = Self {
            members: Vec::with_capacity(processes.len()),
            policy,
            started: Instant::now(),
            status: None,
            failsafe_since: None,
            left: Vec::new(),
            seen: Supervision::default(),
            progress: None,
            remote_silence: None,
            heard: Instant::now(),
            quiet_since: None,
        };
        for (role, recipe) in processes {
            supervisor.add(role, recipe)?;
        }
        Ok(supervisor)
    }

    /// Starts one more process, supervised from now on.
    pub fn add(&mut self, role: Role, recipe: Recipe) -> Result<(), CliError> {
        let child = spawn(role, &recipe, 1)?;
        self.members.push(Member {
            role,
            recipe,
            child: Some(child),
            generation: 1,
            started: Instant::now(),
            claimed: false,
            restart_at: None,
            killed_in: None,
            gave_up: false,
            exit: None,
            stopped: false,
        });
        Ok(())
    }

    /// Before [`Self::run`]: reaps what ended and starts the restarts that are due. Returns
    /// why the flight cannot start when a first generation failed at start-up.
    pub fn tend(&mut self) -> Result<Option<String>, CliError> {
        self.reap()?;
        self.restart_due();
        Ok(self.seen.startup_failure.clone())
    }

    /// The plant flies on another host, its status coming through the gateway: the flight
    /// ends when the status says FINISHED, or as lost when no status came for `silence`
    /// (from the start, or since the last one).
    pub fn plant_elsewhere(mut self, silence: Duration) -> Self {
        self.remote_silence = Some(silence);
        self
    }

    /// Supervises until every process has ended, refreshing the reference publisher (a late
    /// subscriber gets the profile from the history; none on the controller's host of a
    /// flight across hosts) and printing progress from the plant's status. Errors only when a
    /// process cannot be waited for (what runs is then killed).
    pub fn run(
        mut self,
        reference: Option<&services::Sender<ReferenceProfile>>,
        status: &services::Receiver<PlantStatus>,
        duration_s: f64,
    ) -> Result<Supervision, CliError> {
        self.progress = Some(gtm_runtime::Progress::new("gtm fly", duration_s, "s"));
        self.heard = Instant::now();
        let mut stopping: Option<Instant> = None;
        loop {
            if let Some(r) = reference {
                r.refresh();
            }
            status.refresh();
            while let Ok(Some(s)) = status.try_receive() {
                if let Some(p) = &mut self.progress {
                    p.set(s.header.sim_time_s);
                }
                self.heard = Instant::now();
                self.observe(s);
            }
            self.reap()?;
            let plant_over = !self.plant_flying();
            if self.seen.startup_failure.is_some() && stopping.is_none() {
                stopping = Some(Instant::now());
            }
            if stopping.is_none() && self.plant_silent() {
                stopping = Some(Instant::now());
                self.stop_all(false);
            }
            if (plant_over || services::termination_requested()) && stopping.is_none() {
                stopping = Some(Instant::now());
                self.stop_all(plant_over);
            }
            if stopping.is_none() {
                self.watch_failsafe();
                self.restart_due();
            }
            if stopping.is_some() {
                self.stop_gateway();
            }
            if stopping.is_some_and(|t| t.elapsed() > Duration::from_secs(10)) {
                for m in &self.members {
                    if let Some(c) = &m.child {
                        signal(c, libc::SIGKILL);
                    }
                }
            }
            if self.members.iter().all(|m| m.child.is_none()) {
                break;
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        if let Some(p) = self.progress.take() {
            p.finish();
        }
        let generation = |role| self.member(role).map_or(0, |m| m.generation);
        self.seen.generations = Generations {
            controller: generation(Role::Controller),
            bridge: generation(Role::Bridge),
            gateway: generation(Role::Gateway),
        };
        self.seen.plant_exit = self.member(Role::Plant).and_then(|m| m.exit);
        let failed = |role| self.member(role).and_then(|m| m.exit).filter(|e| !e.success());
        (self.seen.bridge_failed, self.seen.gateway_failed) = (failed(Role::Bridge), failed(Role::Gateway));
        self.seen.last_sim_time_s = self.sim_time();
        self.seen.last_status = self.status;
        Ok(std::mem::take(&mut self.seen))
    }

    /// The flight goes on: the plant process runs, or, on another host, its status has not
    /// said FINISHED.
    fn plant_flying(&self) -> bool {
        match self.member(Role::Plant) {
            Some(m) => m.child.is_some(),
            None => self.status.is_none_or(|s| s.flags & plant_flags::FINISHED == 0),
        }
    }

    /// The plant on another host has been silent for longer than allowed: the flight is lost
    /// (recorded as such).
    fn plant_silent(&mut self) -> bool {
        let Some(silence) = self.remote_silence else { return false };
        if !self.plant_flying() || self.heard.elapsed() < silence {
            return false;
        }
        let why = match self.status {
            None => format!("no status of the plant's host arrived within {:.0} s", silence.as_secs_f64()),
            Some(s) => format!(
                "the plant's host has been silent for {:.0} s, since t = {:.2} s",
                silence.as_secs_f64(),
                s.header.sim_time_s
            ),
        };
        note(&self.progress, &format!("gtm fly: {why}; stopping"));
        self.seen.plant_lost = Some(why);
        true
    }

    /// At the end: the gateway goes [`GATEWAY_LINGER`] after the last plant or controller
    /// here has ended, so that what they published last (the plant's FINISHED) has crossed.
    fn stop_gateway(&mut self) {
        let busy = self
            .members
            .iter()
            .any(|m| matches!(m.role, Role::Controller | Role::Plant) && m.child.is_some());
        if busy {
            self.quiet_since = None;
            return;
        }
        if self.quiet_since.get_or_insert_with(Instant::now).elapsed() < GATEWAY_LINGER {
            return;
        }
        for m in &mut self.members {
            if let (Role::Gateway, Some(c), false) = (m.role, &m.child, m.stopped) {
                signal(c, libc::SIGTERM);
                m.stopped = true;
            }
        }
    }

    /// Records an episode of `role`'s `generation` (process `pid`, 0 for none) now: at this
    /// wall time and the plant's last status. Returns its index.
    fn record(&mut self, role: Role, what: String, pid: u32, generation: u32) -> usize {
        let (wall_s, sim_time_s) = (self.wall(), self.sim_time());
        let episode =
            Episode { role, what, pid, generation, wall_s, sim_time_s, restart: None, not_restarted: None };
        self.seen.episodes.push(episode);
        self.seen.episodes.len() - 1
    }

    fn member(&self, role: Role) -> Option<&Member> {
        self.members.iter().find(|m| m.role == role)
    }

    fn wall(&self) -> f64 {
        self.started.elapsed().as_secs_f64()
    }

    fn sim_time(&self) -> f64 {
        self.status.map_or(0.0, |s| s.header.sim_time_s)
    }

    /// Takes a plant status: the FAILSAFE flag's clock, the controller's claim, the holder
    /// after a handover.
    fn observe(&mut self, s: PlantStatus) {
        let failsafe = s.flags & plant_flags::FAILSAFE != 0 && s.flags & plant_flags::FINISHED == 0;
        if !failsafe {
            self.failsafe_since = None;
        } else if self.failsafe_since.is_none() {
            self.failsafe_since = Some(Instant::now());
        }
        for m in &mut self.members {
            if let (Role::Controller, Some(c)) = (m.role, &m.child) {
                m.claimed |= s.authority_controller == c.id();
            }
        }
        if s.flags & plant_flags::FINISHED != 0 {
            self.left.clear();
        } else if s.authority_controller != 0 {
            for mut h in self.left.extract_if(.., |h| h.pid != s.authority_controller) {
                h.holder = Some((s.authority_controller, s.authority_epoch));
                note(
                    &self.progress,
                    &format!(
                        "gtm fly: controller {} handed over to controller {} (epoch {})",
                        h.pid, s.authority_controller, s.authority_epoch
                    ),
                );
                self.seen.handovers.push(h);
            }
        }
        self.status = Some(s);
    }

    /// Reaps the processes that ended and judges each end.
    fn reap(&mut self) -> Result<(), CliError> {
        let plant_running = self.plant_flying();
        let (wall, sim) = (self.wall(), self.sim_time());
        for k in 0..self.members.len() {
            let m = &mut self.members[k];
            let Some(child) = &mut m.child else { continue };
            let Some(exit) = child.try_wait().map_err(|e| CliError::output(m.role.name(), e))? else {
                continue;
            };
            let pid = child.id();
            m.child = None;
            m.exit = Some(exit);
            if m.role == Role::Plant || !plant_running || m.stopped {
                // The plant's end is the flight's; a process stopped at the end is no failure.
                continue;
            }
            if m.role == Role::Controller && exit.success() && m.killed_in.is_none() {
                // It saw the flight's end, or lost authority to another controller (gtm swap)
                // and left: no failure either way; the plant's next status tells which.
                self.left.push(Handover { pid, wall_s: wall, sim_time_s: sim, holder: None });
                continue;
            }
            let first = matches!(m.role, Role::Controller | Role::Gateway) && m.generation == 1;
            if first && self.status.is_none() {
                // The flight never started: a setup error (the scenario, the design, the
                // gateway's configuration or endpoint), which a restart would only repeat.
                let why = format!(
                    "{} {pid} ended with {} before the flight started",
                    m.role.name(),
                    describe(&exit)
                );
                self.seen.startup_failure = Some(why);
                self.stop_all(false);
                continue;
            }
            let episode = match m.killed_in.take() {
                Some(e) => e,
                None => {
                    let (role, generation) = (m.role, m.generation);
                    self.record(
                        role,
                        format!("{} {pid} ended with {}", role.name(), describe(&exit)),
                        pid,
                        generation,
                    )
                }
            };
            note(&self.progress, &format!("gtm fly: {}", self.seen.episodes[episode].what));
            self.schedule_restart(k, episode);
        }
        Ok(())
    }

    /// Schedules member `k`'s restart for `episode` by the policy, or records why not.
    fn schedule_restart(&mut self, k: usize, episode: usize) {
        let limit = self.policy.limit();
        let m = &mut self.members[k];
        let restarts = m.generation - 1;
        if restarts < limit {
            m.restart_at = Some((Instant::now() + Policy::back_off(restarts + 1), episode));
        } else {
            m.gave_up = true;
            let why = match self.policy.restart {
                RestartPolicy::Never => "restart policy never".to_string(),
                _ => format!("restart limit reached ({limit})"),
            };
            let going_on = match m.role {
                Role::Controller => "in FAILSAFE",
                Role::Gateway => "without the link to the other host",
                _ => "without telemetry",
            };
            note(
                &self.progress,
                &format!("gtm fly: {} not restarted ({why}); the flight goes on {going_on}", m.role.name()),
            );
            self.seen.episodes[episode].not_restarted = Some(why);
        }
    }

    /// Acts on a FAILSAFE that lasts: kills a hung controller, or answers a FAILSAFE with no
    /// controller of the supervisor running as an episode.
    fn watch_failsafe(&mut self) {
        let Some(since) = self.failsafe_since else { return };
        let (grace, now) = (self.policy.hang_grace, Instant::now());
        let Some(k) = self.members.iter().position(|m| m.role == Role::Controller) else { return };
        let m = &self.members[k];
        if m.restart_at.is_some() || m.gave_up {
            return;
        }
        let generation = m.generation;
        match &m.child {
            Some(child) if m.killed_in.is_none() => {
                let due = if m.claimed {
                    since.max(m.started) + grace
                } else {
                    (m.started + Policy::START_TIMEOUT).max(since + grace)
                };
                if now < due {
                    return;
                }
                let what = if m.claimed {
                    format!(
                        "gtm-controller {} hung: alive, but the plant has been in FAILSAFE for {:.2} s; killed",
                        child.id(),
                        (now - since).as_secs_f64()
                    )
                } else {
                    format!(
                        "gtm-controller {} did not take authority within {} s of its start; killed",
                        child.id(),
                        Policy::START_TIMEOUT.as_secs()
                    )
                };
                signal(child, libc::SIGKILL);
                let pid = child.id();
                let e = self.record(Role::Controller, what, pid, generation);
                self.members[k].killed_in = Some(e);
            }
            None if now >= since + grace => {
                let what = format!(
                    "the plant in FAILSAFE for {:.2} s with no controller of gtm fly running (the one swapped in has gone)",
                    (now - since).as_secs_f64()
                );
                note(&self.progress, &format!("gtm fly: {what}"));
                let e = self.record(Role::Controller, what, 0, generation);
                self.schedule_restart(k, e);
            }
            _ => {}
        }
    }

    /// Starts the restarts that are due. One that cannot start (its executable gone) is
    /// the end of that process's restarts, not of the flight.
    fn restart_due(&mut self) {
        let (wall, sim) = (self.wall(), self.sim_time());
        for m in &mut self.members {
            let Some((at, episode)) = m.restart_at else { continue };
            if Instant::now() < at || m.child.is_some() {
                continue;
            }
            let generation = m.generation + 1;
            let child = match spawn(m.role, &m.recipe, generation) {
                Ok(child) => child,
                Err(e) => {
                    note(&self.progress, &format!("gtm fly: {} not restarted: {e}", m.role.name()));
                    (m.restart_at, m.gave_up) = (None, true);
                    self.seen.episodes[episode].not_restarted = Some(e.to_string());
                    continue;
                }
            };
            let pid = child.id();
            note(
                &self.progress,
                &format!("gtm fly: {} restarted (generation {generation}, pid {pid})", m.role.name()),
            );
            (m.child, m.generation, m.started, m.claimed, m.restart_at, m.exit) =
                (Some(child), generation, Instant::now(), false, None, None);
            self.seen.episodes[episode].restart =
                Some(Restart { wall_s: wall, sim_time_s: sim, generation, pid });
        }
    }

    /// The end: after the plant (`plant_over`), the bridge is stopped and pending restarts
    /// dropped (a controller ends by itself on the plant's last state); on SIGINT/SIGTERM,
    /// every process is stopped. The gateway is stopped last, by [`Self::stop_gateway`].
    fn stop_all(&mut self, plant_over: bool) {
        let failed = self.member(Role::Plant).and_then(|m| m.exit).filter(|e| !e.success());
        let plant_failed = failed.is_some();
        if let Some(exit) = failed {
            let e = self.record(Role::Plant, format!("gtm-plant ended with {}", describe(&exit)), 0, 1);
            self.seen.episodes[e].not_restarted = Some("the plant is the flight".into());
        }
        for m in &mut self.members {
            m.restart_at = None;
            m.gave_up = true;
            let stop = (!plant_over || plant_failed || m.role == Role::Bridge) && m.role != Role::Gateway;
            if let (Some(c), true) = (&m.child, stop) {
                signal(c, libc::SIGTERM);
                m.stopped = true;
            }
        }
    }
}

impl Drop for Supervisor {
    /// A supervisor that returns early (a child that cannot be waited for) leaves nothing
    /// running: what is left is killed and reaped.
    fn drop(&mut self) {
        for m in &mut self.members {
            if let Some(mut c) = m.child.take() {
                let _ = c.kill();
                let _ = c.wait();
            }
        }
    }
}

/// The output directory of a controller's generation `g`: the flight's own for the first,
/// `controller-<g>/` inside it for a restarted one.
pub fn controller_out(out: &std::path::Path, generation: u32) -> PathBuf {
    if generation <= 1 {
        out.to_path_buf()
    } else {
        out.join(format!("controller-{generation}"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_policy_bounds_the_restarts_and_backs_off() {
        let p = |restart| Policy { restart, ..Policy::default() };
        assert_eq!(p(RestartPolicy::Never).limit(), 0);
        assert_eq!(p(RestartPolicy::Once).limit(), 1);
        assert_eq!(p(RestartPolicy::Always).limit(), 5);
        let waits: Vec<f64> = (1..=8).map(|k| Policy::back_off(k).as_secs_f64()).collect();
        assert_eq!(waits, [0.0, 0.25, 0.5, 1.0, 2.0, 4.0, 4.0, 4.0]);
        assert_eq!(Policy::back_off(u32::MAX), Policy::LONGEST_BACK_OFF);
        for name in ["never", "once", "always"] {
            assert_eq!(RestartPolicy::parse(name).unwrap().name(), name);
        }
        assert!(RestartPolicy::parse("sometimes").unwrap_err().contains("never, once or always"));
        assert!(Policy::new(RestartPolicy::Always, 5, 61.0).is_err());
        assert!(Policy::new(RestartPolicy::Always, 5, f64::NAN).is_err());
        assert!(Policy::new(RestartPolicy::Always, 101, 0.5).is_err());
        assert_eq!(Policy::new(RestartPolicy::Always, 5, 0.5).unwrap(), Policy::default());
    }

    #[test]
    fn exits_are_described_by_code_or_signal() {
        use std::os::unix::process::ExitStatusExt;
        assert_eq!(describe(&ExitStatus::from_raw(3 << 8)), "exit code 3");
        assert_eq!(describe(&ExitStatus::from_raw(libc::SIGKILL)), "signal 9 (SIGKILL)");
        assert_eq!(controller_out(std::path::Path::new("o"), 1), PathBuf::from("o"));
        assert_eq!(controller_out(std::path::Path::new("o"), 3), PathBuf::from("o/controller-3"));
    }
}
