//! The fixed-layout samples the processes exchange (docs/runtime.md §2).
//!
//! Every type is `#[repr(C)]`, self-contained (no pointers, no `Drop`), padded explicitly and
//! asserted at compile time. iceoryx2 checks only the type name, size and alignment when a
//! service is opened, so each `type_name` carries the schema version: a layout change bumps it
//! and turns a mismatch between two builds into a clear "incompatible schema" error.
//!
//! Units are SI; angles in radians; controls in the order u = [F_e (N), δa, δe, δr (rad)].

#[cfg(feature = "ipc")]
use iceoryx2::prelude::ZeroCopySend;

/// The schema version carried in every type name.
pub const SCHEMA_VERSION: u32 = 2;

/// Elastic coordinates a state sample can carry: 6 beams × 2 displacements × 12 shape functions.
pub const MAX_ELASTIC: usize = 144;
/// Elastic vacuum-mode amplitudes carried (modes 7, 8, …).
pub const MAX_MODES: usize = 8;
/// Beams whose tip deflection and root bending moment are carried.
pub const MAX_BEAMS: usize = 6;
/// Points of a reference profile.
pub const MAX_SETPOINTS: usize = 32;

/// What every sample starts with: the sender's sequence number (from 1), its monotonic clock
/// (CLOCK_MONOTONIC, ns) when it sent, and the simulation time the sample refers to.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
#[cfg_attr(feature = "ipc", derive(ZeroCopySend), type_name("gtm.SampleHeader.v2"))]
#[repr(C)]
pub struct SampleHeader {
    /// Sequence number, counting from 1 per publisher.
    pub sequence: u64,
    /// Sender's CLOCK_MONOTONIC at send, ns.
    pub sent_ns: u64,
    /// Simulation time, s.
    pub sim_time_s: f64,
}

/// Flags of a [`PlantState`] and a [`PlantStatus`].
pub mod plant_flags {
    /// The plant is holding its failsafe command.
    pub const FAILSAFE: u32 = 1 << 0;
    /// The plant runs in lockstep (waits for the answer to every state).
    pub const LOCKSTEP: u32 = 1 << 1;
    /// The flight is over; this is the last sample.
    pub const FINISHED: u32 = 1 << 2;
}

/// The plant's state after a step: what a controller and a ground station need.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "ipc", derive(ZeroCopySend), type_name("gtm.PlantState.v2"))]
#[repr(C)]
pub struct PlantState {
    /// Sequence = step index + 1; `sim_time_s` = time of this state.
    pub header: SampleHeader,
    /// Sequence number of the command applied over the step that led here (0: none).
    pub applied_command_sequence: u64,
    /// [`plant_flags`].
    pub flags: u32,
    /// Controller holding authority (0: none).
    pub authority_controller: u32,
    /// Its authority epoch.
    pub authority_epoch: u32,
    /// Elastic coordinates carried in `elastic` and `elastic_rate`.
    pub n_elastic: u32,
    /// Modal amplitudes carried in `modal_amplitude` and `modal_rate`.
    pub n_modes: u32,
    /// Beams carried in `tip_deflection_m` and `root_bending_moment_nm`.
    pub n_beams: u32,
    /// Body-origin position, NED, m.
    pub position_ned_m: [f64; 3],
    /// Euler angles (φ, θ, ψ), rad.
    pub euler_rad: [f64; 3],
    /// Body-origin velocity in body axes (u, v, w), m/s.
    pub body_velocity_m_s: [f64; 3],
    /// Body rates (p, q, r), rad/s.
    pub body_rates_rad_s: [f64; 3],
    /// Specific force (aerodynamic + thrust) per unit mass, body axes, m/s².
    pub specific_force_m_s2: [f64; 3],
    /// Airspeed at the body origin, m/s.
    pub airspeed_m_s: f64,
    /// Angle of attack, rad.
    pub alpha_rad: f64,
    /// Sideslip, rad.
    pub beta_rad: f64,
    /// Mach number.
    pub mach: f64,
    /// Altitude −Z, m.
    pub altitude_m: f64,
    /// Load factor n_z.
    pub load_factor: f64,
    /// Controls applied over the step that led here.
    pub applied_controls: [f64; 4],
    /// Tip deflection of each beam along its own z axis, m (model's sensor order).
    pub tip_deflection_m: [f64; MAX_BEAMS],
    /// Root bending moment EI w″(0) of each beam, N m.
    pub root_bending_moment_nm: [f64; MAX_BEAMS],
    /// Amplitudes of the first elastic vacuum modes (modes 7, 8, …).
    pub modal_amplitude: [f64; MAX_MODES],
    /// Their rates, 1/s.
    pub modal_rate: [f64; MAX_MODES],
    /// Elastic coordinates q_e.
    pub elastic: [f64; MAX_ELASTIC],
    /// Their rates q̇_e.
    pub elastic_rate: [f64; MAX_ELASTIC],
    /// Real time: the state's deadline, the plant's CLOCK_MONOTONIC in ns, at which it is
    /// published (its lateness is `header.sent_ns` − this); 0 in lockstep and before the clock
    /// starts (docs/runtime.md §3).
    pub deadline_ns: u64,
    /// Real time: the period between deadlines, ns (the next state is due at `deadline_ns` +
    /// this); 0 in lockstep.
    pub period_ns: u64,
    /// Real time: the answer to this state is in time when it arrives within this long after
    /// `deadline_ns`; 0 in lockstep.
    pub command_window_ns: u64,
}

impl Default for PlantState {
    fn default() -> Self {
        Self {
            header: SampleHeader::default(),
            applied_command_sequence: 0,
            flags: 0,
            authority_controller: 0,
            authority_epoch: 0,
            n_elastic: 0,
            n_modes: 0,
            n_beams: 0,
            position_ned_m: [0.0; 3],
            euler_rad: [0.0; 3],
            body_velocity_m_s: [0.0; 3],
            body_rates_rad_s: [0.0; 3],
            specific_force_m_s2: [0.0; 3],
            airspeed_m_s: 0.0,
            alpha_rad: 0.0,
            beta_rad: 0.0,
            mach: 0.0,
            altitude_m: 0.0,
            load_factor: 0.0,
            applied_controls: [0.0; 4],
            tip_deflection_m: [0.0; MAX_BEAMS],
            root_bending_moment_nm: [0.0; MAX_BEAMS],
            modal_amplitude: [0.0; MAX_MODES],
            modal_rate: [0.0; MAX_MODES],
            elastic: [0.0; MAX_ELASTIC],
            elastic_rate: [0.0; MAX_ELASTIC],
            deadline_ns: 0,
            period_ns: 0,
            command_window_ns: 0,
        }
    }
}

/// A controller's command, answering one state sample.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
#[cfg_attr(feature = "ipc", derive(ZeroCopySend), type_name("gtm.Command.v2"))]
#[repr(C)]
pub struct Command {
    /// The controller's sequence; `sim_time_s` = time of the answered state.
    pub header: SampleHeader,
    /// Sequence number of the state sample this command answers.
    pub answers_state: u64,
    /// Controller's CLOCK_MONOTONIC when that state arrived, ns (hop latency).
    pub state_received_ns: u64,
    /// Controller id (non-zero).
    pub controller_id: u32,
    /// Authority epoch the controller claims or holds.
    pub epoch: u32,
    /// u = [F_e (N), δa, δe, δr (rad)].
    pub controls: [f64; 4],
}

/// Reasons a command is rejected, indices into [`PlantStatus::rejected`].
pub mod reject {
    /// A non-finite value.
    pub const NON_FINITE: usize = 0;
    /// Outside the plant's limits (clamped, counted, still applied).
    pub const CLAMPED: usize = 1;
    /// Answers an older state than the freshest command already received.
    pub const STALE: usize = 2;
    /// A sequence number already seen from that controller.
    pub const DUPLICATE: usize = 3;
    /// From a controller without authority (lower epoch).
    pub const NOT_AUTHORITY: usize = 4;
    /// Answers a state that was never published (from the future).
    pub const UNKNOWN_STATE: usize = 5;
    /// A malformed header (zero controller id or sequence).
    pub const MALFORMED: usize = 6;
    /// Number of kinds.
    pub const KINDS: usize = 8;
    /// Names, in index order.
    pub const NAMES: [&str; KINDS] = [
        "non_finite",
        "clamped",
        "stale",
        "duplicate",
        "not_authority",
        "unknown_state",
        "malformed",
        "spare",
    ];
}

/// Latency quantiles p50, p99, p99.9 in ns.
pub type Quantiles = [u64; 3];

/// The plant's running statistics, published at a low rate and at the end.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
#[cfg_attr(feature = "ipc", derive(ZeroCopySend), type_name("gtm.PlantStatus.v2"))]
#[repr(C)]
pub struct PlantStatus {
    /// Status sequence; `sim_time_s` = current simulation time.
    pub header: SampleHeader,
    /// [`plant_flags`].
    pub flags: u32,
    /// Controller holding authority (0: none).
    pub authority_controller: u32,
    /// Its epoch.
    pub authority_epoch: u32,
    /// 1 lockstep, 2 real time.
    pub mode: u32,
    /// Sequence of the last applied command.
    pub last_applied_sequence: u64,
    /// The last applied command u.
    pub last_applied: [f64; 4],
    /// Steps integrated.
    pub steps: u64,
    /// Commands applied.
    pub commands_applied: u64,
    /// Real time: states whose answer did not arrive within the command window.
    pub late_commands: u64,
    /// Steps with no answer at all (lockstep timeout, or real time without any fresh command).
    pub missing_commands: u64,
    /// Real time: states published more than half a period after their deadline.
    pub overruns: u64,
    /// FAILSAFE episodes entered.
    pub failsafe_episodes: u64,
    /// Authority changes.
    pub authority_changes: u64,
    /// Rejected commands by kind ([`reject`]).
    pub rejected: [u64; reject::KINDS],
    /// State published → its answer received, ns.
    pub round_trip_ns: Quantiles,
    /// State published → received by the controller.
    pub plant_to_controller_ns: Quantiles,
    /// Controller: state received → command sent.
    pub controller_compute_ns: Quantiles,
    /// Command sent → received by the plant.
    pub controller_to_plant_ns: Quantiles,
    /// Real time: state publication after its deadline, ns.
    pub publish_lateness_ns: Quantiles,
}

/// States of a controller.
pub mod controller_state {
    /// Designing, waiting for the plant.
    pub const STARTING: u32 = 0;
    /// Claimed authority and commanding.
    pub const ACTIVE: u32 = 1;
    /// Lost authority to another controller; stopping.
    pub const LOST_AUTHORITY: u32 = 2;
    /// Stopped.
    pub const STOPPED: u32 = 3;
}

/// A controller's status.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
#[cfg_attr(feature = "ipc", derive(ZeroCopySend), type_name("gtm.ControllerStatus.v3"))]
#[repr(C)]
pub struct ControllerStatus {
    /// Status sequence; `sim_time_s` of the last answered state.
    pub header: SampleHeader,
    /// Controller id.
    pub controller_id: u32,
    /// Epoch claimed.
    pub epoch: u32,
    /// [`controller_state`].
    pub state: u32,
    /// Law ([`crate::config::Law::code`]).
    pub law: u32,
    /// States answered.
    pub commands_sent: u64,
    /// State samples received (including duplicates ignored).
    pub states_received: u64,
    /// Current tracking errors: θ, φ (rad), airspeed (m/s), altitude (m).
    pub tracking_error: [f64; 4],
    /// Norm of the adaptive parameters (0 for the baseline).
    pub parameter_norm: f64,
    /// The adaptive law's settings in force: Γ, ν, the projection bound, the filter corner
    /// (Hz); zeros for the baseline.
    pub adaptive: [f64; 4],
}

/// Capacity of a [`ParameterTable`].
pub const MAX_PARAMETERS: usize = 32;

/// The live parameters (`schemas::parameters::TABLE`) as the MAVLink bridge holds them,
/// published on `gtm/parameters` after every set it accepts (docs/runtime.md §10).
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "ipc", derive(ZeroCopySend), type_name("gtm.ParameterTable.v1"))]
#[repr(C)]
pub struct ParameterTable {
    /// `sequence`: sets so far; `sim_time_s`: the simulated time of the last one.
    pub header: SampleHeader,
    /// Parameters in use (the length of the table).
    pub count: u32,
    /// The index of the parameter the last set changed.
    pub changed: u32,
    /// Bit k: parameter k was set by a ground station (the others keep what the processes
    /// were configured with).
    pub set_mask: u64,
    /// Every value, in table order.
    pub values: [f64; MAX_PARAMETERS],
}

impl Default for ParameterTable {
    fn default() -> Self {
        Self {
            header: SampleHeader::default(),
            count: 0,
            changed: 0,
            set_mask: 0,
            values: [0.0; MAX_PARAMETERS],
        }
    }
}

impl ParameterTable {
    /// The values in use.
    pub fn used(&self) -> &[f64] {
        &self.values[..(self.count as usize).min(MAX_PARAMETERS)]
    }

    /// Whether parameter `k` was set by a ground station.
    pub fn is_set(&self, k: usize) -> bool {
        k < 64 && self.set_mask & (1 << k) != 0
    }
}

/// One point of a reference profile: from `time_s`, the setpoint moves linearly over `ramp_s`
/// from the previous point's values to these (a step when `ramp_s` = 0).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
#[cfg_attr(feature = "ipc", derive(ZeroCopySend), type_name("gtm.SetpointPoint.v2"))]
#[repr(C)]
pub struct SetpointPoint {
    /// Simulation time the change starts, s.
    pub time_s: f64,
    /// Duration of the linear ramp, s.
    pub ramp_s: f64,
    /// Pitch attitude θ, rad.
    pub theta_rad: f64,
    /// Bank angle φ, rad.
    pub phi_rad: f64,
    /// Airspeed, m/s.
    pub airspeed_m_s: f64,
    /// Altitude, m.
    pub altitude_m: f64,
}

/// The reference the controller tracks, as a time profile (the newest profile replaces the
/// previous one); deterministic in lockstep since it is a function of simulation time.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
#[cfg_attr(feature = "ipc", derive(ZeroCopySend), type_name("gtm.ReferenceProfile.v2"))]
#[repr(C)]
pub struct ReferenceProfile {
    /// Profile sequence.
    pub header: SampleHeader,
    /// Points used.
    pub n_points: u32,
    /// Reserved, zero.
    pub reserved: u32,
    /// The points, `time_s` non-decreasing.
    pub points: [SetpointPoint; MAX_SETPOINTS],
}

/// Compile-time layout checks: sizes, alignment and the offsets other tools rely on.
const _: () = {
    use core::mem::{align_of, offset_of, size_of};
    assert!(size_of::<SampleHeader>() == 24);
    assert!(size_of::<SetpointPoint>() == 48);
    assert!(align_of::<PlantState>() == 8);
    assert!(offset_of!(PlantState, applied_command_sequence) == 24);
    assert!(offset_of!(PlantState, position_ned_m) == 56);
    assert!(offset_of!(PlantState, elastic) == 56 + 15 * 8 + 6 * 8 + 4 * 8 + 12 * 8 + 16 * 8);
    assert!(offset_of!(PlantState, deadline_ns) == offset_of!(PlantState, elastic) + 2 * MAX_ELASTIC * 8);
    assert!(size_of::<PlantState>() == offset_of!(PlantState, deadline_ns) + 3 * 8);
    assert!(size_of::<Command>() == 24 + 8 + 8 + 4 + 4 + 32);
    assert!(offset_of!(Command, controls) == 48);
    assert!(size_of::<PlantStatus>() == 24 + 16 + 8 + 32 + 7 * 8 + 8 * reject::KINDS + 5 * 24);
    assert!(size_of::<ControllerStatus>() == 24 + 16 + 16 + 32 + 8 + 32);
    assert!(size_of::<ParameterTable>() == 24 + 8 + 8 + 8 * MAX_PARAMETERS);
    assert!(size_of::<ReferenceProfile>() == 24 + 8 + 48 * MAX_SETPOINTS);
};
