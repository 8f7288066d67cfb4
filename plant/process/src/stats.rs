//! The plant process's counters and latency histograms (hdrhistogram, allocation-free once
//! created), published in its status and printed at exit.

use gtm_runtime::Latency;
use schemas::wire::PlantStatus;

/// FAILSAFE episodes kept with their times; later ones are counted only.
pub const FAILSAFE_LOG: usize = 64;

/// One FAILSAFE episode as the plant flew it: from the first step on the failsafe hold to the
/// first step on a command again, and whose command that was.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FailsafeInterval {
    /// Simulated time of the first step on the failsafe hold, s.
    pub start_s: f64,
    /// Simulated time of the first step on a command again, s; `None` while it lasts (at the
    /// end of the flight: it ended in FAILSAFE).
    pub end_s: Option<f64>,
    /// The authority that ended it: (epoch, controller id).
    pub holder: Option<(u32, u32)>,
}

impl Stats {
    /// Counts a FAILSAFE episode entered at `t`, s, and keeps it while the log has room.
    pub fn failsafe_entered(&mut self, t: f64) {
        self.failsafe_episodes += 1;
        if self.failsafe_log.len() < FAILSAFE_LOG.min(self.failsafe_log.capacity()) {
            self.failsafe_log.push(FailsafeInterval { start_s: t, end_s: None, holder: None });
        }
    }

    /// Ends the episode in force at `t`, s, under `holder`'s command.
    pub fn failsafe_left(&mut self, t: f64, holder: Option<(u32, u32)>) {
        if let Some(last) = self.failsafe_log.last_mut().filter(|l| l.end_s.is_none()) {
            (last.end_s, last.holder) = (Some(t), holder);
        }
    }
}

/// Everything the plant counts.
#[derive(Default)]
pub struct Stats {
    /// Steps integrated.
    pub steps: u64,
    /// Commands applied (answers to the current state).
    pub commands_applied: u64,
    /// Real time: the answer to a state did not arrive within the command window.
    pub late_commands: u64,
    /// No answer at all (lockstep timeout; real time: nothing valid within the failsafe timeout).
    pub missing_commands: u64,
    /// Real time: the state was published more than half a period after its deadline.
    pub overruns: u64,
    /// Real time: steps that missed their deadline in any way (overrun, late or missing
    /// command), each counted once.
    pub deadline_misses: u64,
    /// FAILSAFE episodes.
    pub failsafe_episodes: u64,
    /// The first [`FAILSAFE_LOG`] of them, in order (capacity reserved at start: no
    /// allocation in the loop).
    pub failsafe_log: Vec<FailsafeInterval>,
    /// The FAILSAFE parameters a ground station set, as applied (docs/runtime.md §10).
    pub parameter_changes: Vec<schemas::summary::ParameterChange>,
    /// Parameter tables refused by their check.
    pub bad_parameters: u64,
    /// State published → its answer received.
    pub round_trip: Latency,
    /// State published → received by the controller.
    pub plant_to_controller: Latency,
    /// Controller: state received → command sent.
    pub controller_compute: Latency,
    /// Command sent → received by the plant.
    pub controller_to_plant: Latency,
    /// Real time: state publication after its deadline.
    pub publish_lateness: Latency,
    /// Real time: how late the sleep before a deadline woke against its target (the deadline
    /// less the publish lead).
    pub wake_lateness: Latency,
    /// Real time: a state's age at the controller, its arrival there after its deadline.
    pub state_age: Latency,
    /// The step's work from the command to the next state ready: the controls, the
    /// integration, the state sample.
    pub step_compute: Latency,
    /// The integrator's macro step alone.
    pub integrator_step: Latency,
    /// The rest of a step's work beside the integrator, the wait for the command and the
    /// iceoryx2 sends: the controls, the state sample (air data, loads, tip deflections,
    /// modal amplitudes), the log row, the statistics and the status.
    pub step_overhead: Latency,
    /// The step's iceoryx2 calls: the sends (the state, and the status when due) with their
    /// wake-up notifications, and the consumption of the command notifications.
    pub publishing: Latency,
}

impl Stats {
    /// Steps that missed their deadline, per step.
    pub fn deadline_miss_ratio(&self) -> f64 {
        if self.steps == 0 {
            return 0.0;
        }
        self.deadline_misses as f64 / self.steps as f64
    }

    /// The step's work beside the integrator over the integrator's step, at their medians.
    pub fn overhead_ratio(&self) -> f64 {
        let integrator = self.integrator_step.quantiles()[0];
        if integrator == 0 {
            return 0.0;
        }
        self.step_overhead.quantiles()[0] as f64 / integrator as f64
    }

    /// Copies the counters and quantiles into a status sample.
    pub fn fill(&self, s: &mut PlantStatus) {
        s.steps = self.steps;
        s.commands_applied = self.commands_applied;
        s.late_commands = self.late_commands;
        s.missing_commands = self.missing_commands;
        s.overruns = self.overruns;
        s.failsafe_episodes = self.failsafe_episodes;
        s.round_trip_ns = self.round_trip.quantiles();
        s.plant_to_controller_ns = self.plant_to_controller.quantiles();
        s.controller_compute_ns = self.controller_compute.quantiles();
        s.controller_to_plant_ns = self.controller_to_plant.quantiles();
        s.publish_lateness_ns = self.publish_lateness.quantiles();
    }
}
