//! The run summaries the processes write at exit (`plant_summary.json`,
//! `controller_summary.json`, `bridge_summary.json`; docs/formats.md §3), as types: each
//! process fills and writes its own, and `gtm fly`, `gtm compare` and the tests
//! (`tests/support.rs`, `json`) read them back with the same types. Reading refuses an unknown
//! field and a missing one (but for the `Option` fields, whose absence reads as `None`), so a
//! renamed field is an error that names it, never a NaN. Numbers that are not finite are
//! written as `null` and read back as NaN.

use std::collections::BTreeMap;
use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::timing::CpuShare;

/// `f64` fields: a number, or `null` for a value that is not finite; `null` reads as NaN.
pub mod real {
    use serde::{Deserialize, Deserializer, Serializer};

    /// Writes `v`, `null` when it is not finite.
    pub fn serialize<S: Serializer>(v: &f64, s: S) -> Result<S::Ok, S::Error> {
        if v.is_finite() {
            s.serialize_f64(*v)
        } else {
            s.serialize_none()
        }
    }

    /// Reads a number, `null` as NaN.
    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
        Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
    }
}

/// `[f64; N]` fields, element by element as [`real`].
pub mod reals {
    use serde::de::Error;
    use serde::{Deserialize, Deserializer, Serializer};

    /// Writes the elements, `null` for one that is not finite.
    pub fn serialize<S: Serializer, const N: usize>(v: &[f64; N], s: S) -> Result<S::Ok, S::Error> {
        s.collect_seq(v.iter().map(|x| x.is_finite().then_some(*x)))
    }

    /// Reads exactly `N` numbers, `null` as NaN.
    pub fn deserialize<'de, D: Deserializer<'de>, const N: usize>(d: D) -> Result<[f64; N], D::Error> {
        let v = Vec::<Option<f64>>::deserialize(d)?;
        let n = v.len();
        let v: Vec<f64> = v.into_iter().map(|x| x.unwrap_or(f64::NAN)).collect();
        v.try_into().map_err(|_| D::Error::invalid_length(n, &format!("{N} numbers").as_str()))
    }
}

/// Reads a summary file; the error names the file and, for a bad document, the field.
pub fn read<T: for<'de> Deserialize<'de>>(path: &Path) -> Result<T, String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
    serde_json::from_str(&text).map_err(|e| format!("{}: {e}", path.display()))
}

/// Latency quantiles, µs.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LatencyUs {
    /// Median.
    #[serde(with = "real")]
    pub p50: f64,
    /// 99th percentile.
    #[serde(with = "real")]
    pub p99: f64,
    /// 99.9th percentile.
    #[serde(with = "real")]
    pub p999: f64,
}

impl LatencyUs {
    /// From [p50, p99, p99.9] in ns.
    pub fn from_ns(q: [u64; 3]) -> Self {
        Self { p50: q[0] as f64 / 1e3, p99: q[1] as f64 / 1e3, p999: q[2] as f64 / 1e3 }
    }
}

/// A controller's authority: its epoch and id.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Holder {
    /// Authority epoch.
    pub epoch: u32,
    /// Controller id.
    pub controller: u32,
}

/// One FAILSAFE interval as the plant flew it.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FailsafeRecord {
    /// First step on the failsafe hold, simulated s.
    pub start_s: f64,
    /// First step on a command again, simulated s; `None`: it lasted to the end.
    pub end_s: Option<f64>,
    /// `end_s − start_s`.
    pub duration_s: Option<f64>,
    /// Whose command ended it.
    pub holder: Option<Holder>,
}

/// A parameter set by a ground station (docs/runtime.md §10): asked of the bridge, or
/// applied by the process that owns it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ParameterChange {
    /// The parameter's name (`ADAPT_GAMMA`, …).
    pub name: String,
    /// The value asked for, or applied (`null` when it was not a finite number: the refusal
    /// says what it was).
    #[serde(with = "real")]
    pub value: f64,
    /// Simulated time of the set (the latest state's), s.
    pub sim_time_s: f64,
    /// Whether it was taken; why not otherwise.
    pub refused: Option<String>,
}

/// ω·h of the stiffest elastic mode.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OmegaH {
    /// At the macro (coupling) step.
    #[serde(rename = "macro", with = "real")]
    pub macro_step: f64,
    /// At the elastic sub-step.
    #[serde(with = "real")]
    pub elastic: f64,
}

/// The real-time schedule in force, s (docs/runtime.md §3).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Schedule {
    /// Period.
    pub period_s: f64,
    /// Command window after each deadline.
    pub command_window_s: f64,
    /// How long before a deadline the plant stops sleeping and polls.
    pub publish_lead_s: f64,
    /// Poll interval for commands inside the window.
    pub command_poll_s: f64,
}

/// Where the integrator's time goes, µs per step.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct IntegratorTimes {
    /// The rigid force balance.
    #[serde(with = "real")]
    pub force_balance: f64,
    /// The rest of the main thread's step.
    #[serde(with = "real")]
    pub main_other: f64,
    /// The main thread waiting for the elastic thread.
    #[serde(with = "real")]
    pub main_waiting: f64,
    /// The elastic propagation.
    #[serde(with = "real")]
    pub elastic_propagation: f64,
    /// The elastic thread waiting for work.
    #[serde(with = "real")]
    pub elastic_waiting: f64,
    /// The elastic thread picking up its inputs.
    #[serde(with = "real")]
    pub elastic_pickup: f64,
}

/// `plant_summary.json`: what a finished plant run reports (docs/formats.md §3).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlantSummary {
    /// `lockstep` or `realtime`.
    pub mode: String,
    /// Simulated time, s.
    pub sim_time_s: f64,
    /// Wall time of the stepping loop, s.
    pub wall_time_s: f64,
    /// Simulated over wall time.
    #[serde(with = "real")]
    pub real_time_factor: f64,
    /// Steps flown.
    pub steps: u64,
    /// Stopped by SIGINT/SIGTERM.
    pub interrupted: bool,
    /// When the state stopped being finite, s.
    pub diverged_at_s: Option<f64>,
    /// Steps flown on a controller's command.
    pub commands_applied: u64,
    /// Answers after the command window.
    pub late_commands: u64,
    /// Steps without an answer.
    pub missing_commands: u64,
    /// Steps whose compute overran the period.
    pub overruns: u64,
    /// States published more than half a period late.
    pub deadline_misses: u64,
    /// `deadline_misses / steps`.
    #[serde(with = "real")]
    pub deadline_miss_ratio: f64,
    /// FAILSAFE episodes.
    pub failsafe_episodes: u64,
    /// The first episodes with their times.
    pub failsafe: Vec<FailsafeRecord>,
    /// The FAILSAFE parameters a ground station set in flight, as applied.
    pub parameter_changes: Vec<ParameterChange>,
    /// Parameter tables refused by their check.
    pub bad_parameters: u64,
    /// The last step was flown on the failsafe hold.
    pub ended_in_failsafe: bool,
    /// Authority handovers.
    pub authority_changes: u64,
    /// The authority at the end.
    pub authority: Option<Holder>,
    /// Rejected commands by reason.
    pub rejected: BTreeMap<String, u64>,
    /// State to the command answering it, back at the plant.
    pub round_trip_us: LatencyUs,
    /// State publication to its reception at the controller.
    pub plant_to_controller_us: LatencyUs,
    /// The controller's compute.
    pub controller_compute_us: LatencyUs,
    /// Command publication to its reception at the plant.
    pub controller_to_plant_us: LatencyUs,
    /// State publication after its deadline.
    pub publish_lateness_us: LatencyUs,
    /// Age of the state a command answers, when it is applied.
    pub state_age_us: LatencyUs,
    /// Wake-up after the timer's deadline.
    pub wake_lateness_us: LatencyUs,
    /// A step's compute.
    pub step_compute_us: LatencyUs,
    /// The integrator's step.
    pub integrator_step_us: LatencyUs,
    /// The step's work beside the integrator.
    pub step_overhead_us: LatencyUs,
    /// Publishing a state.
    pub publishing_us: LatencyUs,
    /// Overhead over the integrator step, at the medians.
    #[serde(with = "real")]
    pub overhead_ratio: f64,
    /// Round trips measured.
    pub latency_samples: u64,
    /// The strip aerodynamics flown (`quasi_steady`, `unsteady`, `unsteady_four_state`).
    pub strip_theory: String,
    /// Length of the state vector, lag states included.
    pub states: u64,
    /// ω·h of the stiffest mode.
    pub omega_h: OmegaH,
    /// The schedule in force.
    pub schedule: Schedule,
    /// Times the command poll backed off to sleeping.
    pub poll_back_offs: u64,
    /// CPU time.
    pub cpu: CpuShare,
    /// Elastic sub-steps in use.
    pub elastic_substeps: u64,
    /// Propagators rebuilt for a new flight condition.
    pub propagator_refreshes: u64,
    /// Where the integrator's time goes.
    pub integrator_us_per_step: IntegratorTimes,
}

/// The tracking errors of a controller run, per quantity of [`Tracking::QUANTITIES`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Tracking {
    /// The quantities, in order.
    pub quantities: Vec<String>,
    /// ∫ e² dt.
    #[serde(with = "reals")]
    pub integral_squared_error: [f64; 5],
    /// √(∫ e² dt / T).
    #[serde(with = "reals")]
    pub rms_error: [f64; 5],
    /// Peak |e|.
    #[serde(with = "reals")]
    pub peak_error: [f64; 5],
}

impl Tracking {
    /// The quantities tracked: θ, φ, airspeed, altitude against the reference, and φ against
    /// the law's shaped bank command.
    pub const QUANTITIES: [&str; 5] =
        ["theta_rad", "phi_rad", "airspeed_m_s", "altitude_m", "phi_vs_shaped_command_rad"];
    /// Index of the altitude.
    pub const ALTITUDE: usize = 3;
    /// Index of the bank angle against the shaped command.
    pub const SHAPED_BANK: usize = 4;
}

/// Flight metrics of a controller run against its reference model.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FlightMetrics {
    /// Simulated time covered, s.
    #[serde(with = "real")]
    pub duration_s: f64,
    /// ∫ (θ_m − θ)² dt, rad² s.
    #[serde(with = "real")]
    pub pitch_ise: f64,
    /// ∫ (φ_m − φ)² dt, rad² s.
    #[serde(with = "real")]
    pub bank_ise: f64,
    /// ∫ (q_m − q)² dt, rad² s⁻¹.
    #[serde(with = "real")]
    pub pitch_rate_ise: f64,
    /// Peak |θ_m − θ|, rad.
    #[serde(with = "real")]
    pub pitch_peak_error: f64,
    /// Peak |φ_m − φ|, rad.
    #[serde(with = "real")]
    pub bank_peak_error: f64,
    /// ∫ u̇² dt per control.
    #[serde(with = "reals")]
    pub control_rate_integral: [f64; 4],
    /// Peak |M| at the scored wing roots, N m.
    #[serde(with = "real")]
    pub wing_root_moment_peak_nm: f64,
    /// RMS of the wing-root moment's change, N m.
    #[serde(with = "real")]
    pub wing_root_moment_rms_nm: f64,
    /// RMS of ‖η − η(0)‖.
    #[serde(with = "real")]
    pub modal_amplitude_rms: f64,
    /// RMS of ‖η̇‖, 1/s.
    #[serde(with = "real")]
    pub modal_rate_rms: f64,
    /// Largest ‖Θ‖.
    #[serde(with = "real")]
    pub parameter_norm_peak: f64,
    /// ‖Θ‖ at the end.
    #[serde(with = "real")]
    pub parameter_norm_final: f64,
}

/// Age of the states at the controller, µs, with the number of samples.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AgeUs {
    /// Median.
    pub p50: f64,
    /// 99th percentile.
    pub p99: f64,
    /// 99.9th percentile.
    pub p999: f64,
    /// Samples.
    pub samples: u64,
}

/// How the controller waited for states, s.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Waiting {
    /// Wakes this long before a state is due.
    pub state_lead_s: f64,
    /// Polls this often from then on.
    pub state_poll_s: f64,
    /// Artificial answer delay.
    pub answer_delay_s: f64,
}

/// `controller_summary.json` (docs/formats.md §3).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ControllerSummary {
    /// Why it ended (`Finished`, `Signal`, `LostAuthority`, …).
    pub ending: String,
    /// Simulated time of the last state, s.
    pub sim_time_s: f64,
    /// Commands sent.
    pub commands_sent: u64,
    /// States received.
    pub states_received: u64,
    /// States refused by the checks.
    pub bad_states: u64,
    /// Reference profiles refused.
    pub bad_profiles: u64,
    /// Reference profiles taken.
    pub profiles: u64,
    /// Steps the law failed.
    pub law_errors: u64,
    /// Plant restarts seen.
    pub plant_restarts: u64,
    /// Tracking errors.
    pub tracking: Tracking,
    /// The law flown.
    pub law: Option<String>,
    /// Flight metrics.
    pub metrics: FlightMetrics,
    /// Age of the states it answered.
    pub state_age_us: AgeUs,
    /// How it waited for states.
    pub waiting: Waiting,
    /// CPU time.
    pub cpu: CpuShare,
    /// Times the state poll backed off to sleeping.
    pub poll_back_offs: u64,
    /// The adaptive law's settings at the end: Γ, ν, projection bound, filter corner (Hz);
    /// `None` for the baseline.
    pub adaptive: Option<[f64; 4]>,
    /// The adaptive law's parameters a ground station set in flight, as applied.
    pub parameter_changes: Vec<ParameterChange>,
    /// Parameter tables refused by their check.
    pub bad_parameters: u64,
}

/// `bridge_summary.json` (docs/formats.md §3).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BridgeSummary {
    /// The bridge's own UDP address.
    pub local: String,
    /// The ground station's address.
    pub gcs: String,
    /// MAVLink system id.
    pub system_id: u8,
    /// Whether MAVLink 2 signing was on.
    pub signed: bool,
    /// Plant states received.
    pub states: u64,
    /// Plant states refused.
    pub bad_states: u64,
    /// Messages sent, by message name.
    pub sent: BTreeMap<String, u64>,
    /// Send errors.
    pub send_errors: u64,
    /// Datagrams received.
    pub datagrams: u64,
    /// Frames accepted, by message name.
    pub received: BTreeMap<String, u64>,
    /// Refused frames by defect.
    pub defects: BTreeMap<String, u64>,
    /// Refused frames.
    pub defects_total: u64,
    /// Commands acknowledged, by result.
    pub acks: BTreeMap<String, u64>,
    /// Messages sent in answer to requests (MAV_CMD_REQUEST_MESSAGE and the like, the mission
    /// protocol), by message name.
    pub answered: BTreeMap<String, u64>,
    /// Frames refused, by reason.
    pub refused: BTreeMap<String, u64>,
    /// Reference profiles published.
    pub profiles_published: u64,
    /// Every parameter set asked for (PARAM_SET), taken or refused.
    pub parameter_sets: Vec<ParameterChange>,
    /// Items of the mission held at the end.
    pub mission_items: u64,
    /// Mission waypoints reached (MISSION_ITEM_REACHED sent).
    pub waypoints_reached: u64,
    /// CPU time.
    pub cpu: CpuShare,
}
