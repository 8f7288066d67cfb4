//! The baseline flight-control law: a discrete-time LQR with integral action, designed at
//! start-up on the reduced linear model (m = 2 elastic modes) about trim. It holds airspeed
//! and altitude and tracks pitch-attitude and bank-angle setpoints.
//!
//! # Design model
//!
//! The reduced model's state is x = (X, Y, Z, φ, θ, ψ, η₁, η₂, u, v, w, p, q, r, η̇₁, η̇₂);
//! its elastic coordinates are the amplitudes η of the first two elastic vacuum modes
//! (6.96 Hz symmetric, 7.92 Hz antisymmetric with the shipped data), taken with the
//! canonical signs of [`canonical_mode_signs`]. The flat-earth equations do not depend on X,
//! Y and ψ: their columns of A vanish in every other row (checked at design time to 1e-9 of
//! each row's largest entry; with the shipped data they are exactly zero), so they are
//! dropped. Z stays: the ISA density depends on it. The design state is
//!
//! ```text
//! x_d = (Z, φ, θ, η₁, η₂, u, v, w, p, q, r, η̇₁, η̇₂)        (13 states)
//! ```
//!
//! The continuous model ẋ_d = A δx_d + B δu (central differences about trim, relative step
//! 1e-6 as `gtm linearize`) is discretized by zero-order hold, Φ = e^{AΔt},
//! Γ = ∫₀^Δt e^{As} ds B, and augmented with
//!
//! - a first-order roll-off of every command, u_f,k+1 = a u_f,k + (1 − a) u_k with
//!   a = exp(−2π f_c Δt) (f_c = 3 Hz by default), whose output is what the plant gets. The
//!   body rates the law feeds back carry every elastic mode of the real aircraft (inertial
//!   coupling of the body axes at the fuselage's aft end); without the roll-off the rate
//!   feedback destabilizes modes from 46 to 256 Hz of the n = 5 model (spillover). The
//!   design includes the filter, so the LQR accounts for its lag;
//! - two integrators, ξ_V,k+1 = ξ_V,k + Δt (V_k − V_ref) and ξ_h,k+1 = ξ_h,k + Δt (h_k − h_ref),
//!   with δV = cos α₀ δu + sin α₀ δw and h = −Z.
//!
//! ```text
//! z = (δx_d, δu_f, ξ)                                       (19 states)
//! δx_d,k+1 = Φ δx_d,k + Γ (a δu_f,k + (1 − a) δu_k)
//! δu_f,k+1 = a δu_f,k + (1 − a) δu_k
//! ξ_k+1    = ξ_k + Δt C δx_d,k,     C = (C_V; C_h)
//! ```
//!
//! The gain K = (K_x, K_f, K_ξ) minimizes Σ (zᵀ Q z + δuᵀ R δu) with Bryson's rule,
//! Q = diag(1/z_max²), R = diag(1/u_max²) from [`BaselineWeights`]; the Riccati equation is
//! solved in the scaled coordinates z/z_max, δu/u_max (Q = R = I there) for conditioning:
//! thrust in newtons next to deflections in radians.
//!
//! # Law
//!
//! ```text
//! u_k     = clamp(u_ff − K_x (x̂_k − x_ref) − K_f (u_f,k − u_ff) − K_ξ ξ_k)
//! u_f,k+1 = a u_f,k + (1 − a) u_k                 (applied over [t_k, t_k+1])
//! ```
//!
//! clamped to the [`ControlLimits`]; the integrators then advance unless that would push a
//! saturated command further out (conditional integration, per integrator). The roll-off's
//! output reaches the plant through a second first-order low-pass outside the design, the
//! structural filter (2.5 Hz by default, [`BaselineWeights::structural_filter_hz`]): with
//! 20 ms of input delay the law otherwise drives the 20.3 Hz fuselage-bending mode (through
//! the elevator) and then the 7.9 Hz antisymmetric mode (through aileron and rudder) unstable.
//! It costs 11° of phase at 0.5 Hz; the tracking figures below barely move.
//!
//! The reference (x_ref, u_ff) is the steady coordinated turn of the linear model, solved with
//! the exact gravity and turn kinematics: turn rate Ω = g tan φ / V, body rates
//! (p, q, r) = Ω (−sin θ, sin φ cos θ, cos φ cos θ), the extra angle of attack for the load
//! factor 1/cos φ and the matching thrust, elevator, aileron and rudder. The pitch setpoint is
//! read as a climb on γ = θ_ref − θ_level at the level-flight angle of attack, so a pitch step
//! comes with the thrust of its climb. The pitch slot of x_ref is θ_ref plus the turn's pitch
//! increase. The bank setpoint is shaped by a critically damped second-order filter
//! (ω_φ = 0.8 rad/s by default) before it enters the reference, and its rate φ̇_f is added
//! to p_ref, so a 30° step does not demand its whole error at once. At φ = 0 and the trim
//! speed and altitude the reference is the trim itself.
//!
//! # Pitch tracking against altitude hold
//!
//! A pitch attitude held away from the level-flight value is a climb (2° ≈ 8.5 m/s at Mach
//! 0.8), so a pitch setpoint and an altitude hold cannot both hold in steady state: the
//! altitude integrator wins in the end. The defaults weigh the altitude loosely (200 m on Z,
//! 20 000 m s on its integral) against 1° on θ. On the full n = 5 model a 2° pitch step
//! reaches 90 % in 1.6 s, overshoots by 6 % and stays within 10 % of the step from 2 s to
//! 8 s, while the aircraft climbs 45 m; a ±2° doublet of 2 s + 2 s is followed to within
//! 0.15° at its ends, the altitude peaks at 9 m and is back within 1 m 6 s later, and the
//! remainder is removed by the slowest closed-loop pair (0.012 rad/s, ζ = 0.93) over about
//! two minutes. A turn keeps its altitude through the feed-forward, not through the slow
//! altitude loop.

use std::convert::Infallible;
use std::f64::consts::PI;
use std::fmt;

use nalgebra::{Complex, DMatrix, DVector, SMatrix, SVector};
use plant::data::AircraftData;
use plant::dynamics::{ControlLimits, Controls, DynamicsError, Environment, StateLayout};
use plant::frames::STANDARD_GRAVITY;
use plant::linalg::central_difference;
use plant::linear::{eigenvalues, linearize, EigenError};
use plant::modal::ModalError;
use plant::trim::{trim_level_flight, Trim, TrimError, TrimRequest};
use plant::{Model, ModelError, ModelOptions, Support};

use crate::lqr::{dlqr, zoh, LqrError};

/// Elastic modes in the design model (the reduced model's order m).
pub const MODES: usize = 2;
/// Design states x_d (without the integrators).
pub const DESIGN_STATES: usize = 13;
/// Integrator states ξ = [ξ_V, ξ_h].
pub const INTEGRATORS: usize = 2;
/// Control inputs [F_e, δa, δe, δr].
pub const INPUTS: usize = 4;
/// Augmented states z = [δx_d; δu_f; ξ] (design state, roll-off filter outputs, integrators).
pub const AUGMENTED: usize = DESIGN_STATES + INPUTS + INTEGRATORS;
/// Default sample rate of the law, Hz.
pub const DEFAULT_RATE_HZ: f64 = 1000.0;
/// Relative central-difference step of the design linearization (as `gtm linearize`).
pub const LINEARIZATION_STEP: f64 = 1e-6;
/// Largest |bank| of a setpoint, rad (60°: load factor 2).
pub const MAX_BANK_RAD: f64 = PI / 3.0;
/// Largest |pitch| of a setpoint, rad (30°).
pub const MAX_PITCH_RAD: f64 = PI / 6.0;
/// Continuous-equivalent natural frequency below which a closed-loop mode counts as a
/// rigid-body (or integrator) mode, rad/s: 3 Hz, well under the first elastic mode (6.96 Hz).
pub const RIGID_BODY_BAND_RAD_S: f64 = 2.0 * PI * 3.0;

/// Indices into the design state x_d = [Z, φ, θ, η₁, η₂, u, v, w, p, q, r, η̇₁, η̇₂] and the
/// augmented state z = [x_d, u_f (F_e, δa, δe, δr), ξ_V, ξ_h].
pub mod index {
    /// Z (NED down), m.
    pub const Z: usize = 0;
    /// Bank φ, rad.
    pub const PHI: usize = 1;
    /// Pitch θ, rad.
    pub const THETA: usize = 2;
    /// First modal amplitude η₁ (η₂ follows).
    pub const ETA: usize = 3;
    /// Body u, m/s.
    pub const U: usize = 5;
    /// Body v, m/s.
    pub const V: usize = 6;
    /// Body w, m/s.
    pub const W: usize = 7;
    /// Roll rate p, rad/s.
    pub const P: usize = 8;
    /// Pitch rate q, rad/s.
    pub const Q: usize = 9;
    /// Yaw rate r, rad/s.
    pub const R: usize = 10;
    /// First modal rate η̇₁ (η̇₂ follows).
    pub const ETA_DOT: usize = 11;
    /// First roll-off filter output (the applied thrust; δa, δe, δr follow).
    pub const FILTER: usize = 13;
    /// ∫(V − V_ref) dt, m.
    pub const XI_AIRSPEED: usize = 17;
    /// ∫(h − h_ref) dt, m s.
    pub const XI_ALTITUDE: usize = 18;
}

/// Names of the augmented design state, with units.
pub const AUGMENTED_NAMES: [&str; AUGMENTED] = [
    "Z_m",
    "phi_rad",
    "theta_rad",
    "eta1",
    "eta2",
    "u_m_s",
    "v_m_s",
    "w_m_s",
    "p_rad_s",
    "q_rad_s",
    "r_rad_s",
    "eta1_dot",
    "eta2_dot",
    "applied_thrust_N",
    "applied_aileron_rad",
    "applied_elevator_rad",
    "applied_rudder_rad",
    "int_airspeed_m",
    "int_altitude_m_s",
];

/// The reduced model's state indices of x_d, for a model with `MODES` elastic coordinates.
fn kept_states(layout: &StateLayout) -> [usize; DESIGN_STATES] {
    let (v, w, e) = (layout.linear_velocity(), layout.angular_velocity(), layout.elastic_rate());
    let (pos, eul, ela) = (StateLayout::POSITION, StateLayout::EULER, StateLayout::ELASTIC);
    [pos + 2, eul, eul + 1, ela, ela + 1, v, v + 1, v + 2, w, w + 1, w + 2, e, e + 1]
}

/// The dropped states X, Y, ψ with their names.
const DROPPED: [(usize, &str); 3] =
    [(StateLayout::POSITION, "X"), (StateLayout::POSITION + 1, "Y"), (StateLayout::EULER + 2, "psi")];

/// Bryson's-rule weights: the largest acceptable excursion of every design state and
/// control, Q = diag(1/z_max²), R = diag(1/u_max²), and the roll-off of the commands. All
/// must be finite and positive. The roll-off filters' outputs (the applied controls) are
/// weighted with the control excursions, as the commands are.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BaselineWeights {
    /// Altitude error (on Z), m. Loose: see the module notes on pitch against altitude.
    pub altitude_m: f64,
    /// Bank error, rad.
    pub bank_rad: f64,
    /// Pitch-attitude error, rad.
    pub pitch_rad: f64,
    /// Modal amplitudes η₁, η₂ (M₀-normalized modal units; trim η₁ ≈ 1.6).
    pub modal_amplitude: f64,
    /// Body u (≈ airspeed) error, m/s.
    pub axial_velocity_m_s: f64,
    /// Body v (sideslip) error, m/s.
    pub lateral_velocity_m_s: f64,
    /// Body w (angle of attack × V) error, m/s.
    pub normal_velocity_m_s: f64,
    /// Roll rate p, rad/s.
    pub roll_rate_rad_s: f64,
    /// Pitch rate q, rad/s.
    pub pitch_rate_rad_s: f64,
    /// Yaw rate r, rad/s.
    pub yaw_rate_rad_s: f64,
    /// Modal rates η̇₁, η̇₂ (modal units per second).
    pub modal_rate: f64,
    /// ∫(V − V_ref) dt, m.
    pub airspeed_integral_m: f64,
    /// ∫(h − h_ref) dt, m s.
    pub altitude_integral_m_s: f64,
    /// Thrust excursion, N.
    pub thrust_n: f64,
    /// Aileron excursion, rad.
    pub aileron_rad: f64,
    /// Elevator excursion, rad.
    pub elevator_rad: f64,
    /// Rudder excursion, rad.
    pub rudder_rad: f64,
    /// Corner frequency f_c of the first-order roll-off u_f,k+1 = a u_f,k + (1 − a) u_k,
    /// a = exp(−2π f_c Δt), between the law and the plant, Hz. It keeps the rate feedback
    /// from driving the elastic modes the design model leaves out (spillover); the design
    /// includes it.
    pub roll_off_hz: f64,
    /// Natural frequency ω_φ of the critically damped second-order filter that shapes the
    /// bank setpoint, φ̈_f = ω_φ² (φ_ref − φ_f) − 2 ω_φ φ̇_f, rad/s: the reference follows the
    /// steady turn at φ_f with roll rate φ̇_f, so a bank step does not ask for its whole error
    /// at once (a 30° step reaches 99.7 % in 10 s at 0.8 rad/s).
    pub bank_command_rad_s: f64,
    /// Corner frequency of a second first-order low-pass between the roll-off and the plant,
    /// outside the design (the structural filter), Hz: gain stabilization of the elastic
    /// modes against input delay (with 20 ms the 20.3 Hz fuselage-bending mode goes unstable
    /// through the elevator at 8 Hz and above, the 7.9 Hz antisymmetric mode through aileron
    /// and rudder at 4 Hz). 0 leaves it out. Its lag at 0.5 Hz is 11° at 2.5 Hz.
    pub structural_filter_hz: f64,
}

impl Default for BaselineWeights {
    fn default() -> Self {
        let deg = 1f64.to_radians();
        Self {
            altitude_m: 200.0,
            bank_rad: 2.0 * deg,
            pitch_rad: 1.0 * deg,
            modal_amplitude: 1.0,
            axial_velocity_m_s: 1.0,
            lateral_velocity_m_s: 1.0,
            normal_velocity_m_s: 6.0,
            roll_rate_rad_s: 2.0 * deg,
            pitch_rate_rad_s: 1.0 * deg,
            yaw_rate_rad_s: 1.0 * deg,
            modal_rate: 10.0,
            airspeed_integral_m: 5.0,
            altitude_integral_m_s: 20_000.0,
            thrust_n: 20_000.0,
            aileron_rad: 3.0 * deg,
            elevator_rad: 2.0 * deg,
            rudder_rad: 3.0 * deg,
            roll_off_hz: 3.0,
            bank_command_rad_s: 0.8,
            structural_filter_hz: 2.5,
        }
    }
}

impl BaselineWeights {
    /// The excursions of z in state order, and of u in input order.
    pub fn excursions(&self) -> ([f64; AUGMENTED], [f64; INPUTS]) {
        let u = [self.thrust_n, self.aileron_rad, self.elevator_rad, self.rudder_rad];
        (
            [
                self.altitude_m,
                self.bank_rad,
                self.pitch_rad,
                self.modal_amplitude,
                self.modal_amplitude,
                self.axial_velocity_m_s,
                self.lateral_velocity_m_s,
                self.normal_velocity_m_s,
                self.roll_rate_rad_s,
                self.pitch_rate_rad_s,
                self.yaw_rate_rad_s,
                self.modal_rate,
                self.modal_rate,
                self.thrust_n,
                self.aileron_rad,
                self.elevator_rad,
                self.rudder_rad,
                self.airspeed_integral_m,
                self.altitude_integral_m_s,
            ],
            u,
        )
    }

    fn validate(&self) -> Result<(), DesignError> {
        let (z, u) = self.excursions();
        let names = AUGMENTED_NAMES
            .iter()
            .copied()
            .chain(Controls::NAMES)
            .chain(["roll_off_hz", "bank_command_rad_s"]);
        let extra = [self.roll_off_hz, self.bank_command_rad_s];
        for (name, value) in names.zip(z.iter().chain(u.iter()).chain(extra.iter())) {
            if !(value.is_finite() && *value > 0.0) {
                return Err(DesignError::Weight { name, value: *value });
            }
        }
        let f = self.structural_filter_hz;
        if !(f.is_finite() && f >= 0.0) {
            return Err(DesignError::Weight { name: "structural_filter_hz", value: f });
        }
        Ok(())
    }
}

/// Why a design failed.
#[derive(Debug)]
pub enum DesignError {
    /// The model is not a free-flying reduced model with `MODES` elastic coordinates.
    Model {
        /// What is wrong.
        reason: String,
    },
    /// Building the model from data failed.
    Build(ModelError),
    /// The modal analysis failed.
    Modal(ModalError),
    /// Trimming failed.
    Trim(TrimError),
    /// The linearization failed.
    Linearize(DynamicsError),
    /// A dropped state (X, Y, ψ) influences a kept one: the reduction would be wrong.
    DroppedStateCoupled {
        /// The dropped state.
        state: &'static str,
        /// The kept state whose derivative depends on it.
        row: String,
        /// ∂ẋ_row/∂state relative to the row's largest entry.
        relative: f64,
    },
    /// A weight is not finite and positive.
    Weight {
        /// Which.
        name: &'static str,
        /// Its value.
        value: f64,
    },
    /// The sample period is not finite and positive, or too long for the law.
    SamplePeriod(f64),
    /// Discretization or Riccati equation.
    Lqr(LqrError),
    /// A matrix of the design is singular.
    Singular(&'static str),
    /// Eigenvalues of the closed loop could not be computed.
    Eigen(EigenError),
}

impl fmt::Display for DesignError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Model { reason } => write!(f, "baseline design model: {reason}"),
            Self::Build(e) => write!(f, "baseline design: building the model: {e}"),
            Self::Modal(e) => write!(f, "baseline design: vacuum modes: {e}"),
            Self::Trim(e) => write!(f, "baseline design: {e}"),
            Self::Linearize(e) => write!(f, "baseline design: linearization about trim: {e}"),
            Self::DroppedStateCoupled { state, row, relative } => write!(
                f,
                "baseline design: dropped state {state} drives {row}_dot (relative {relative:.3e}); \
                 the design state cannot leave it out"
            ),
            Self::Weight { name, value } => {
                write!(f, "baseline weight for {name}: {value} (must be finite and positive)")
            }
            Self::SamplePeriod(dt) => {
                write!(f, "baseline sample period {dt} s: must be finite, positive and at most 0.1 s")
            }
            Self::Lqr(e) => write!(f, "baseline LQR: {e}"),
            Self::Singular(what) => write!(f, "baseline design: {what} is singular"),
            Self::Eigen(e) => write!(f, "baseline closed-loop eigenvalues: {e}"),
        }
    }
}

impl std::error::Error for DesignError {}

impl From<LqrError> for DesignError {
    fn from(e: LqrError) -> Self {
        Self::Lqr(e)
    }
}

/// Why a command or a reset was refused (the law's state is left unchanged).
#[derive(Clone, Debug, PartialEq)]
pub enum CommandError {
    /// A measurement field is NaN or infinite (or the airspeed is not positive).
    Measurement {
        /// Field name.
        field: &'static str,
        /// The offending value.
        value: f64,
    },
    /// A setpoint field is not finite or out of range.
    Setpoint {
        /// Field name.
        field: &'static str,
        /// The offending value.
        value: f64,
        /// The admissible range.
        range: [f64; 2],
    },
    /// A state vector handed to [`Measurement::from_state`] has the wrong length.
    StateLength {
        /// Expected.
        expected: usize,
        /// Found.
        found: usize,
    },
}

impl fmt::Display for CommandError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Measurement { field, value } => write!(f, "measurement {field} = {value} rejected"),
            Self::Setpoint { field, value, range } => {
                write!(f, "setpoint {field} = {value} rejected: must be in [{}, {}]", range[0], range[1])
            }
            Self::StateLength { expected, found } => {
                write!(f, "state vector has {found} entries, the model needs {expected}")
            }
        }
    }
}

impl std::error::Error for CommandError {}

/// What the law is asked to hold or track: the wire's setpoint (θ_ref is the wings-level
/// pitch attitude, the turn's pitch increase being the law's; φ_ref a steady coordinated turn;
/// true airspeed; altitude).
pub use schemas::check::Setpoint;

/// The setpoint ranges the law accepts.
fn validate_setpoint(sp: &Setpoint) -> Result<(), CommandError> {
    let checks = [
        ("theta_rad", sp.theta_rad, [-MAX_PITCH_RAD, MAX_PITCH_RAD]),
        ("phi_rad", sp.phi_rad, [-MAX_BANK_RAD, MAX_BANK_RAD]),
        ("airspeed_m_s", sp.airspeed_m_s, [1.0, 400.0]),
        ("altitude_m", sp.altitude_m, [-1000.0, 20_000.0]),
    ];
    for (field, value, range) in checks {
        if !(value.is_finite() && range[0] <= value && value <= range[1]) {
            return Err(CommandError::Setpoint { field, value, range });
        }
    }
    Ok(())
}

/// What the law reads at one sample (plain values: the transport is someone else's).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Measurement {
    /// Simulation time, s.
    pub time_s: f64,
    /// Body-origin position R, NED, m (altitude h = −Z).
    pub position_ned_m: [f64; 3],
    /// Euler angles (φ, θ, ψ), rad.
    pub euler_rad: [f64; 3],
    /// Body-origin velocity (u, v, w) in body axes, m/s.
    pub body_velocity_m_s: [f64; 3],
    /// Body rates (p, q, r), rad/s.
    pub body_rates_rad_s: [f64; 3],
    /// Amplitudes η₁, η₂ of the first two elastic vacuum modes (M₀-normalized).
    pub modal_amplitudes: [f64; MODES],
    /// Their rates η̇₁, η̇₂, 1/s.
    pub modal_rates: [f64; MODES],
    /// True airspeed, m/s; `None`: |v| (still air).
    pub airspeed_m_s: Option<f64>,
}

impl Measurement {
    fn validate(&self) -> Result<(), CommandError> {
        let groups: [(&'static str, &[f64]); 6] = [
            ("time_s", std::slice::from_ref(&self.time_s)),
            ("position_ned_m", &self.position_ned_m),
            ("euler_rad", &self.euler_rad),
            ("body_velocity_m_s", &self.body_velocity_m_s),
            ("body_rates_rad_s", &self.body_rates_rad_s),
            ("modal_amplitudes", &self.modal_amplitudes),
        ];
        for (field, values) in groups {
            if let Some(value) = values.iter().find(|v| !v.is_finite()) {
                return Err(CommandError::Measurement { field, value: *value });
            }
        }
        if let Some(value) = self.modal_rates.iter().find(|v| !v.is_finite()) {
            return Err(CommandError::Measurement { field: "modal_rates", value: *value });
        }
        let v = self.airspeed();
        if !(v.is_finite() && v > 0.0) {
            return Err(CommandError::Measurement { field: "airspeed_m_s", value: v });
        }
        Ok(())
    }

    /// The true airspeed: the measured one, or |v| in still air, m/s.
    pub fn airspeed(&self) -> f64 {
        self.airspeed_m_s.unwrap_or_else(|| {
            let [u, v, w] = self.body_velocity_m_s;
            (u * u + v * v + w * w).sqrt()
        })
    }

    /// Altitude h = −Z, m.
    pub fn altitude(&self) -> f64 {
        -self.position_ned_m[2]
    }

    /// The design state x_d = [Z, φ, θ, η₁, η₂, u, v, w, p, q, r, η̇₁, η̇₂].
    pub fn design_state(&self) -> SVector<f64, DESIGN_STATES> {
        let [_, _, z] = self.position_ned_m;
        let [phi, theta, _] = self.euler_rad;
        let [u, v, w] = self.body_velocity_m_s;
        let [p, q, r] = self.body_rates_rad_s;
        let [eta1, eta2] = self.modal_amplitudes;
        let [eta1_dot, eta2_dot] = self.modal_rates;
        SVector::from([z, phi, theta, eta1, eta2, u, v, w, p, q, r, eta1_dot, eta2_dot])
    }

    /// The measurement that has design state `x` (the inverse of [`Self::design_state`]; X, Y
    /// and ψ zero, airspeed |v|) at `time_s`: the design model flown as a plant.
    pub fn from_design_state(x: &SVector<f64, DESIGN_STATES>, time_s: f64) -> Self {
        use index::*;
        Self {
            time_s,
            position_ned_m: [0.0, 0.0, x[Z]],
            euler_rad: [x[PHI], x[THETA], 0.0],
            body_velocity_m_s: [x[U], x[V], x[W]],
            body_rates_rad_s: [x[P], x[Q], x[R]],
            modal_amplitudes: [x[ETA], x[ETA + 1]],
            modal_rates: [x[ETA_DOT], x[ETA_DOT + 1]],
            airspeed_m_s: None,
        }
    }

    /// The measurement of a plant state x (laid out by `layout`) at time `time_s`, with the
    /// modal amplitudes from `projection`; the airspeed is left to |v| (still air).
    /// Allocation-free.
    pub fn from_state(
        layout: &StateLayout,
        projection: &ModalProjection,
        x: &DVector<f64>,
        time_s: f64,
    ) -> Result<Self, CommandError> {
        if x.len() != layout.len() || projection.n_e() != layout.n_e {
            return Err(CommandError::StateLength { expected: layout.len(), found: x.len() });
        }
        let three = |offset: usize| [x[offset], x[offset + 1], x[offset + 2]];
        let measurement = Self {
            time_s,
            position_ned_m: three(StateLayout::POSITION),
            euler_rad: three(StateLayout::EULER),
            body_velocity_m_s: three(layout.linear_velocity()),
            body_rates_rad_s: three(layout.angular_velocity()),
            modal_amplitudes: projection.project(x, StateLayout::ELASTIC),
            modal_rates: projection.project(x, layout.elastic_rate()),
            airspeed_m_s: None,
        };
        measurement.validate()?;
        Ok(measurement)
    }
}

/// The amplitudes of the first two elastic vacuum modes from a model's elastic coordinates:
/// η = s (D⁻¹ q_e)₁…₂ with D the elastic rows of the elastic modes (q_e = D η), as the
/// simulator's log does, and s the canonical signs of [`canonical_mode_signs`] (an
/// eigenvector's sign is arbitrary and changes with n). For a reduced model the elastic
/// coordinates are the modal amplitudes themselves (times s). The modes are M₀-normalized,
/// so the amplitudes of a model with another n differ only as much as its modes do.
#[derive(Clone, Debug)]
pub struct ModalProjection {
    /// The first `MODES` rows of D⁻¹ (MODES × n_e).
    rows: DMatrix<f64>,
}

impl ModalProjection {
    /// The projection for `model` (full or reduced; at least `MODES` elastic coordinates).
    pub fn new(model: &Model) -> Result<Self, DesignError> {
        let n_e = model.n_e();
        if n_e < MODES || model.options.support != Support::Free {
            return Err(DesignError::Model {
                reason: format!(
                    "modal projection needs a free model with at least {MODES} elastic coordinates"
                ),
            });
        }
        // The plant's own projection (plant::modal::modal_projection): for the full model its
        // first MODES rows; a reduced model's coordinates are the amplitudes up to sign.
        let rows = if model.is_reduced() {
            let mut rows = DMatrix::identity(MODES, n_e);
            for (k, sign) in canonical_mode_signs(model)?.iter().enumerate() {
                rows.row_mut(k).scale_mut(*sign);
            }
            rows
        } else {
            model.modal_projection.rows(0, MODES).into_owned()
        };
        Ok(Self { rows })
    }

    /// Number of elastic coordinates it takes.
    pub fn n_e(&self) -> usize {
        self.rows.ncols()
    }

    /// η of the n_e elastic coordinates starting at `offset` in `x` (no allocation; the
    /// caller guarantees the length).
    pub fn project(&self, x: &DVector<f64>, offset: usize) -> [f64; MODES] {
        let mut eta = [0.0; MODES];
        for (i, value) in eta.iter_mut().enumerate() {
            *value = (0..self.n_e()).map(|j| self.rows[(i, j)] * x[offset + j]).sum();
        }
        eta
    }
}

/// The canonical signs s_k (±1) of the first `MODES` elastic vacuum modes of `model` (full
/// or reduced), as the plant publishes its modal amplitudes
/// ([`plant::modal::canonical_signs`]): multiplying the modal amplitudes by s_k makes them
/// independent of the eigensolver's arbitrary sign, hence of n.
pub fn canonical_mode_signs(model: &Model) -> Result<[f64; MODES], DesignError> {
    if model.n_e() < MODES || model.options.support != Support::Free {
        return Err(DesignError::Model {
            reason: format!("mode signs need a free model with at least {MODES} elastic coordinates"),
        });
    }
    let modes = &model.modes;
    // The signs of the amplitudes the plant publishes, η = P q_e (P its canonical projection);
    // a reduced model's coordinates are the amplitudes up to sign, so their signs are P's
    // diagonal.
    let mut signs = [1.0; MODES];
    if model.is_reduced() {
        let projection = &model.modal_projection;
        for (k, s) in signs.iter_mut().enumerate() {
            *s = projection[(k, k)].signum();
        }
    } else {
        signs.copy_from_slice(&plant::modal::canonical_signs(model, modes, MODES));
    }
    Ok(signs)
}

/// A steady flight condition: bank φ, flight-path angle γ, airspeed and altitude.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Condition {
    phi: f64,
    gamma: f64,
    v_ref: f64,
    h_ref: f64,
}

/// The steady coordinated turn (or climb) on the linear model, with the exact gravity and
/// turn kinematics: the unknowns y = (δu, δv, δw, δη₁, δη₂, δF_e, δa, δe, δr, δθ) solve
///
/// ```text
/// A_dyn δx(y) + B_dyn δu(y) + Δg(φ, θ) = 0                      (the 8 rows u̇ … η̈₂)
/// |v(y)| = V_ref
/// (u sin θ − v sin φ cos θ − w cos φ cos θ) / V_ref = sin γ     (ḣ = V sin γ)
/// ```
///
/// where δx(y) holds δZ = −(h_ref − h₀), φ, the body rates of the turn (p, q, r) =
/// Ω (−sin θ, sin φ cos θ, cos φ cos θ), Ω = g tan φ / V_ref, and Δg = g_b(φ, θ) − (its
/// linearization about trim) is the part of gravity the linear model misses (a uniform
/// field accelerates the body origin by exactly Δg: M⁻¹ of its generalized force is
/// (Δg, 0, 0)). Solved by a chord method with the Jacobian at trim.
#[derive(Clone, Debug)]
struct SteadyTurn {
    a_dyn: SMatrix<f64, DYNAMIC, DESIGN_STATES>,
    b_dyn: SMatrix<f64, DYNAMIC, INPUTS>,
    j_inv: SMatrix<f64, { turn::UNKNOWNS }, { turn::UNKNOWNS }>,
    x0: SVector<f64, DESIGN_STATES>,
}

/// Positions in the steady turn's unknowns y and in its residual (after the [`DYNAMIC`]
/// rows of the dynamics).
mod turn {
    /// δu.
    pub const U: usize = 0;
    /// δv.
    pub const V: usize = 1;
    /// δw.
    pub const W: usize = 2;
    /// δF_e (δa, δe, δr follow).
    pub const CONTROLS: usize = 5;
    /// δθ.
    pub const THETA: usize = 9;
    /// Unknowns (and residual rows).
    pub const UNKNOWNS: usize = 10;
    /// Residual row of |v| = V_ref.
    pub const SPEED_ROW: usize = 8;
    /// Residual row of ḣ = V sin γ.
    pub const CLIMB_ROW: usize = 9;
}

/// Rows of the dynamics in the steady turn's residual.
const DYNAMIC: usize = 8;

/// Chord iterations of the steady-turn solve at most (the contraction factor is about
/// 1 − cos φ, ≤ 0.5 for |φ| ≤ 60°).
const TURN_ITERATIONS: usize = 60;

/// Dynamic rows of x_d (its derivatives u̇, v̇, ẇ, ṗ, q̇, ṙ, η̈₁, η̈₂); the first three are
/// the translational ones, where gravity's nonlinear part acts.
const DYNAMIC_ROWS: [usize; DYNAMIC] =
    [index::U, index::V, index::W, index::P, index::Q, index::R, index::ETA_DOT, index::ETA_DOT + 1];
/// State columns of the first unknowns δu, δv, δw, δη₁, δη₂ (in their order in y).
const TURN_STATE_COLUMNS: [usize; 5] = [index::U, index::V, index::W, index::ETA, index::ETA + 1];

impl SteadyTurn {
    fn new(
        a: &SMatrix<f64, DESIGN_STATES, DESIGN_STATES>,
        b: &SMatrix<f64, DESIGN_STATES, INPUTS>,
        x0: SVector<f64, DESIGN_STATES>,
    ) -> Result<Self, DesignError> {
        let a_dyn = SMatrix::<f64, DYNAMIC, DESIGN_STATES>::from_fn(|i, j| a[(DYNAMIC_ROWS[i], j)]);
        let b_dyn = SMatrix::<f64, DYNAMIC, INPUTS>::from_fn(|i, j| b[(DYNAMIC_ROWS[i], j)]);
        let mut jac = SMatrix::<f64, { turn::UNKNOWNS }, { turn::UNKNOWNS }>::zeros();
        for i in 0..DYNAMIC {
            for (k, &c) in TURN_STATE_COLUMNS.iter().enumerate() {
                jac[(i, k)] = a_dyn[(i, c)];
            }
            for k in 0..INPUTS {
                jac[(i, turn::CONTROLS + k)] = b_dyn[(i, k)];
            }
            jac[(i, turn::THETA)] = a_dyn[(i, index::THETA)];
        }
        let (u0, w0, theta0) = (x0[index::U], x0[index::W], x0[index::THETA]);
        let v0 = (u0 * u0 + w0 * w0).sqrt();
        jac[(turn::SPEED_ROW, turn::U)] = u0 / v0;
        jac[(turn::SPEED_ROW, turn::W)] = w0 / v0;
        jac[(turn::CLIMB_ROW, turn::U)] = theta0.sin() / v0;
        jac[(turn::CLIMB_ROW, turn::W)] = -theta0.cos() / v0;
        jac[(turn::CLIMB_ROW, turn::THETA)] = (u0 * theta0.cos() + w0 * theta0.sin()) / v0;
        let j_inv = jac.try_inverse().ok_or(DesignError::Singular("the steady-turn Jacobian"))?;
        Ok(Self { a_dyn, b_dyn, j_inv, x0 })
    }

    /// δx_d and δu of the unknowns `y` for bank `phi`, airspeed `v_ref`, altitude `h_ref`.
    fn deltas(
        &self,
        y: &SVector<f64, { turn::UNKNOWNS }>,
        phi: f64,
        v_ref: f64,
        h_ref: f64,
    ) -> (SVector<f64, DESIGN_STATES>, SVector<f64, INPUTS>) {
        let theta = self.x0[index::THETA] + y[turn::THETA];
        let omega = STANDARD_GRAVITY * phi.tan() / v_ref;
        let mut dx = SVector::<f64, DESIGN_STATES>::zeros();
        dx[index::Z] = -h_ref - self.x0[index::Z];
        dx[index::PHI] = phi;
        dx[index::THETA] = y[turn::THETA];
        for (k, &c) in TURN_STATE_COLUMNS.iter().enumerate() {
            dx[c] = y[k];
        }
        dx[index::P] = -omega * theta.sin();
        dx[index::Q] = omega * phi.sin() * theta.cos();
        dx[index::R] = omega * phi.cos() * theta.cos();
        (dx, SVector::<f64, INPUTS>::from_fn(|k, _| y[turn::CONTROLS + k]))
    }

    fn residual(
        &self,
        y: &SVector<f64, { turn::UNKNOWNS }>,
        c: &Condition,
    ) -> SVector<f64, { turn::UNKNOWNS }> {
        let Condition { phi, gamma, v_ref, h_ref } = *c;
        let (dx, du) = self.deltas(y, phi, v_ref, h_ref);
        let dynamics = self.a_dyn * dx + self.b_dyn * du;
        let theta0 = self.x0[index::THETA];
        let d_theta = y[turn::THETA];
        let theta = theta0 + d_theta;
        let g = STANDARD_GRAVITY;
        let (sf, cf) = phi.sin_cos();
        let (st, ct) = theta.sin_cos();
        let (st0, ct0) = theta0.sin_cos();
        // Δg = g_b(φ, θ) − g_b(0, θ₀) − ∂g_b/∂θ δθ − ∂g_b/∂φ φ.
        let dg =
            [g * (-st + st0 + ct0 * d_theta), g * (sf * ct - ct0 * phi), g * (cf * ct - ct0 + st0 * d_theta)];
        let u = self.x0[index::U] + y[turn::U];
        let v = self.x0[index::V] + y[turn::V];
        let w = self.x0[index::W] + y[turn::W];
        let mut r = SVector::<f64, { turn::UNKNOWNS }>::zeros();
        for i in 0..DYNAMIC {
            r[i] = dynamics[i] + dg.get(i).copied().unwrap_or(0.0);
        }
        r[turn::SPEED_ROW] = (u * u + v * v + w * w).sqrt() - v_ref;
        r[turn::CLIMB_ROW] = (u * st - v * sf * ct - w * cf * ct) / v_ref - gamma.sin();
        r
    }

    /// (δx_d, δu) of the steady turn.
    fn solve(&self, c: &Condition) -> (SVector<f64, DESIGN_STATES>, SVector<f64, INPUTS>) {
        let mut y = SVector::<f64, { turn::UNKNOWNS }>::zeros();
        for _ in 0..TURN_ITERATIONS {
            let step = self.j_inv * self.residual(&y, c);
            y -= step;
            if step.amax() <= 1e-12 * (1.0 + y.amax()) {
                break;
            }
        }
        self.deltas(&y, c.phi, c.v_ref, c.h_ref)
    }
}

/// A closed-loop mode: discrete eigenvalue z and its continuous equivalent λ = ln(z)/Δt.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ClosedLoopMode {
    /// Eigenvalue of Φ_a − Γ_a K.
    pub z: Complex<f64>,
    /// ln(z)/Δt, 1/s.
    pub lambda: Complex<f64>,
}

impl ClosedLoopMode {
    /// Natural frequency |λ|, rad/s.
    pub fn omega_n(&self) -> f64 {
        self.lambda.norm()
    }

    /// Damping ratio −Re λ / |λ| (1 for λ = 0).
    pub fn zeta(&self) -> f64 {
        let w = self.omega_n();
        if w == 0.0 {
            1.0
        } else {
            -self.lambda.re / w
        }
    }
}

/// The discrete design over z = [δx_d; δu_f; ξ] (deviations from trim; the modal states in
/// the canonical signs of [`canonical_mode_signs`]), for the law and as a reference model:
/// z_{k+1} = Φ_cl z_k + Γ_r r_k.
///
/// With the roll-off u_f,k+1 = a u_f,k + (1 − a) u_k applied over [t_k, t_k+1]:
///
///   δx_{k+1} = Φ δx_k + Γ (a δu_f,k + (1 − a) δu_k),
///   δu_f,k+1 = a δu_f,k + (1 − a) δu_k,
///   ξ_{k+1}  = ξ_k + Δt C δx_k.
#[derive(Clone, Debug)]
pub struct ClosedLoop {
    /// Sample period Δt, s.
    pub dt_s: f64,
    /// Continuous design model ẋ_d = A δx_d + B δu (13 × 13), about trim.
    pub a: SMatrix<f64, DESIGN_STATES, DESIGN_STATES>,
    /// Its input matrix (13 × 4), columns [F_e, δa, δe, δr].
    pub b: SMatrix<f64, DESIGN_STATES, INPUTS>,
    /// Roll-off pole a = exp(−2π f_c Δt) of every channel.
    pub roll_off_pole: f64,
    /// Augmented state matrix Φ_a.
    pub phi: SMatrix<f64, AUGMENTED, AUGMENTED>,
    /// Augmented input matrix Γ_a.
    pub gamma: SMatrix<f64, AUGMENTED, INPUTS>,
    /// Gain K = [K_x K_f K_ξ] of δu = −K z.
    pub k: SMatrix<f64, INPUTS, AUGMENTED>,
    /// Closed loop Φ_cl = Φ_a − Γ_a K.
    pub phi_cl: SMatrix<f64, AUGMENTED, AUGMENTED>,
    /// How small reference changes r = [δθ_ref, φ_f, φ̇_f, δV_ref, δh_ref] (from trim; the
    /// shaped bank and its rate) enter the closed loop, linearized at trim (turn
    /// feed-forward and integrator inputs included).
    pub gamma_r: SMatrix<f64, AUGMENTED, REFERENCE_INPUTS>,
    /// The bank-setpoint filter s_{k+1} = Φ_φ s_k + Γ_φ φ_ref over s = [φ_f, φ̇_f] (exact
    /// discretization).
    pub bank_filter_phi: SMatrix<f64, 2, 2>,
    /// Its input vector Γ_φ.
    pub bank_filter_gamma: SVector<f64, 2>,
}

/// Entries of the reference input r = [δθ_ref, φ_f, φ̇_f, δV_ref, δh_ref].
pub const REFERENCE_INPUTS: usize = 5;

/// The designed law's fixed data (immutable once designed).
#[derive(Clone, Debug)]
pub struct BaselineDesign {
    /// Sample period, s.
    pub dt_s: f64,
    /// Weights the design used.
    pub weights: BaselineWeights,
    /// The trim state in design coordinates x_d,0 (canonical modal signs).
    pub x_trim: SVector<f64, DESIGN_STATES>,
    /// The trim controls u₀.
    pub u_trim: Controls,
    /// Trim airspeed, m/s.
    pub airspeed_trim_m_s: f64,
    /// Closed-loop matrices.
    pub closed_loop: ClosedLoop,
    /// Largest |A[kept, dropped]| relative to its row's largest entry (0 with the shipped
    /// data): the evidence that X, Y and ψ may be dropped.
    pub dropped_coupling: f64,
    turn: SteadyTurn,
    /// Weighted least squares for the bumpless reset: ξ = L (u_p − u_last).
    reset_map: SMatrix<f64, INTEGRATORS, INPUTS>,
    /// (a I − (1 − a) K_f)⁻¹: the roll-off correction that makes the first output exact.
    reset_filter_map: SMatrix<f64, INPUTS, INPUTS>,
}

impl BaselineDesign {
    /// Designs the law on `model` (reduced, `MODES` elastic modes) about `trim` for the
    /// sample period `dt_s`.
    pub fn new(model: &Model, trim: &Trim, dt_s: f64, weights: BaselineWeights) -> Result<Self, DesignError> {
        check_model(model)?;
        weights.validate()?;
        if !(dt_s.is_finite() && dt_s > 0.0 && dt_s <= 0.1) {
            return Err(DesignError::SamplePeriod(dt_s));
        }
        let layout = StateLayout::of(model);
        let lin = linearize(model, &trim.state, &trim.controls, &Environment::default(), LINEARIZATION_STEP)
            .map_err(DesignError::Linearize)?;
        let kept = kept_states(&layout);
        let dropped_coupling = check_dropped(&lin.a, &kept, &lin.state_names)?;
        let a = SMatrix::<f64, DESIGN_STATES, DESIGN_STATES>::from_fn(|i, j| lin.a[(kept[i], kept[j])]);
        let b = SMatrix::<f64, DESIGN_STATES, INPUTS>::from_fn(|i, j| lin.b[(kept[i], j)]);
        let x_trim = SVector::<f64, DESIGN_STATES>::from_fn(|i, _| trim.state[kept[i]]);
        let (a, b, x_trim) = canonical_signs(&a, &b, &x_trim, &canonical_mode_signs(model)?);
        let pole = (-2.0 * PI * weights.roll_off_hz * dt_s).exp();
        let (phi, gamma) = augmented_model(&a, &b, &x_trim, pole, dt_s)?;
        let k = scaled_lqr(&phi, &gamma, &weights)?;
        let turn = SteadyTurn::new(&a, &b, x_trim)?;
        let (_, u_max) = weights.excursions();
        let reset_map = reset_map(&k, &u_max)?;
        let k_f = k.fixed_columns::<INPUTS>(index::FILTER).into_owned();
        let reset_filter_map = (SMatrix::<f64, INPUTS, INPUTS>::identity() * pole - k_f * (1.0 - pole))
            .try_inverse()
            .ok_or(DesignError::Singular("a I − (1 − a) K_f (roll-off reset)"))?;
        let phi_cl = phi - gamma * k;
        let (bank_filter_phi, bank_filter_gamma) = bank_filter(weights.bank_command_rad_s, dt_s)?;
        let closed_loop = ClosedLoop {
            dt_s,
            a,
            b,
            roll_off_pole: pole,
            phi,
            gamma,
            k,
            phi_cl,
            gamma_r: SMatrix::zeros(),
            bank_filter_phi,
            bank_filter_gamma,
        };
        let mut design = Self {
            dt_s,
            weights,
            x_trim,
            u_trim: trim.controls,
            airspeed_trim_m_s: trim.airspeed_m_s,
            closed_loop,
            dropped_coupling,
            turn,
            reset_map,
            reset_filter_map,
        };
        design.closed_loop.gamma_r = design.reference_input_matrix();
        Ok(design)
    }

    /// Builds the full model (n shape functions) from `data`, reduces it to `m` = `MODES`
    /// elastic modes, trims it at `mach` and `altitude_m`, and designs the law.
    pub fn from_data(
        data: AircraftData,
        n: usize,
        m: usize,
        mach: f64,
        altitude_m: f64,
        dt_s: f64,
        weights: BaselineWeights,
    ) -> Result<Self, DesignError> {
        if m != MODES {
            return Err(DesignError::Model {
                reason: format!("{m} elastic modes: the law is designed for {MODES}"),
            });
        }
        let model = Model::build_full_or_reduced(data, ModelOptions::with_n(n), Some(m))
            .map_err(DesignError::Build)?;
        let request = TrimRequest { mach, altitude_m, ..TrimRequest::default() };
        let trim = trim_level_flight(&model, &request).map_err(DesignError::Trim)?;
        Self::new(&model, &trim, dt_s, weights)
    }

    /// The closed-loop modes, slowest first (continuous equivalents λ = ln(z)/Δt).
    pub fn modes(&self) -> Result<Vec<ClosedLoopMode>, DesignError> {
        let phi_cl = DMatrix::from_fn(AUGMENTED, AUGMENTED, |i, j| self.closed_loop.phi_cl[(i, j)]);
        let values = eigenvalues(&phi_cl).map_err(DesignError::Eigen)?;
        let mut modes: Vec<ClosedLoopMode> = values
            .iter()
            .map(|e| {
                let z = e.value;
                ClosedLoopMode { z, lambda: Complex::new(z.norm().ln(), z.arg()) / self.dt_s }
            })
            .collect();
        modes.sort_by(|a, b| a.omega_n().total_cmp(&b.omega_n()).then(a.lambda.im.total_cmp(&b.lambda.im)));
        Ok(modes)
    }

    /// The trim as a setpoint: θ₀, wings level, V₀, h₀.
    pub fn trim_setpoint(&self) -> Setpoint {
        Setpoint {
            theta_rad: self.x_trim[index::THETA],
            phi_rad: 0.0,
            airspeed_m_s: self.airspeed_trim_m_s,
            altitude_m: -self.x_trim[index::Z],
        }
    }

    /// The trim controls u₀ as a vector.
    pub fn u_trim_vector(&self) -> SVector<f64, INPUTS> {
        SVector::from(self.u_trim.to_array())
    }

    /// The reference of a (validated) setpoint at the shaped bank `bank` = [φ_f, φ̇_f]:
    /// x_ref and u_ff of the steady coordinated turn at φ_f, V_ref, h_ref on the flight path
    /// γ = θ_ref − θ_level (the pitch setpoint read as a climb at the level-flight angle of
    /// attack, so that a pitch step gets the thrust of its climb), with the roll rate φ̇_f
    /// added to p_ref. Its pitch slot is θ_ref plus the turn's pitch increase
    /// θ(φ_f, γ) − θ(0, γ).
    fn reference(&self, sp: &Setpoint, bank: [f64; 2]) -> Reference {
        let (v_ref, h_ref) = (sp.airspeed_m_s, sp.altitude_m);
        let level = Condition { phi: 0.0, gamma: 0.0, v_ref, h_ref };
        let theta_level = self.x_trim[index::THETA] + self.turn.solve(&level).0[index::THETA];
        let gamma = sp.theta_rad - theta_level;
        let (dx, du) = self.turn.solve(&Condition { phi: bank[0], gamma, v_ref, h_ref });
        let (straight, _) = self.turn.solve(&Condition { phi: 0.0, gamma, v_ref, h_ref });
        let mut x_ref = self.x_trim + dx;
        x_ref[index::THETA] = sp.theta_rad + (dx[index::THETA] - straight[index::THETA]);
        x_ref[index::P] += bank[1];
        Reference { setpoint: *sp, bank, x_ref, u_ff: self.u_trim_vector() + du }
    }

    /// The wings-level pitch setpoint that gives the reference pitch `theta_rad` at bank
    /// `phi_rad` (the inverse of the level turn's pitch increase).
    fn level_pitch(&self, theta_rad: f64, phi_rad: f64, airspeed: f64, altitude: f64) -> f64 {
        let condition = |phi| Condition { phi, gamma: 0.0, v_ref: airspeed, h_ref: altitude };
        let (turn, _) = self.turn.solve(&condition(phi_rad));
        let (level, _) = self.turn.solve(&condition(0.0));
        theta_rad - (turn[index::THETA] - level[index::THETA])
    }

    /// Γ_r by central differences of the reference about the trim setpoint. With
    /// δu = −K z + v, v = (u_ff − u₀) + K_x (x_ref − x₀) + K_f (u_ff − u₀), the reference
    /// enters as Γ_a v, and the integrators see −Δt [δV_ref; δh_ref].
    fn reference_input_matrix(&self) -> SMatrix<f64, AUGMENTED, REFERENCE_INPUTS> {
        let cl = &self.closed_loop;
        let k_x = cl.k.fixed_columns::<DESIGN_STATES>(0).into_owned();
        let k_f = cl.k.fixed_columns::<INPUTS>(index::FILTER).into_owned();
        let base = self.trim_setpoint();
        let steps = [1e-5, 1e-5, 1e-5, 1e-3, 1e-2];
        let mut gamma_r = SMatrix::<f64, AUGMENTED, REFERENCE_INPUTS>::zeros();
        for (j, step) in steps.into_iter().enumerate() {
            let input = |h: f64| {
                let mut sp = base;
                let mut bank = [0.0; 2];
                match j {
                    0 => sp.theta_rad += h,
                    1 => bank[0] += h,
                    2 => bank[1] += h,
                    3 => sp.airspeed_m_s += h,
                    _ => sp.altitude_m += h,
                }
                sp.phi_rad = bank[0];
                let r = self.reference(&sp, bank);
                let du_ff = r.u_ff - self.u_trim_vector();
                let v = du_ff + k_x * (r.x_ref - self.x_trim) + k_f * du_ff;
                let mut input = cl.gamma * v;
                input[index::XI_AIRSPEED] -= cl.dt_s * (sp.airspeed_m_s - base.airspeed_m_s);
                input[index::XI_ALTITUDE] -= cl.dt_s * (sp.altitude_m - base.altitude_m);
                input
            };
            let Ok(column) = central_difference(step, 1.0, |h| Ok::<_, Infallible>(input(h)));
            gamma_r.set_column(j, &column);
        }
        gamma_r
    }
}

fn check_model(model: &Model) -> Result<(), DesignError> {
    if model.options.support != Support::Free {
        return Err(DesignError::Model { reason: "a free-flying model is needed".into() });
    }
    if model.n_e() != MODES || !model.is_reduced() {
        return Err(DesignError::Model {
            reason: format!(
                "{} elastic coordinates ({}): the law is designed on the reduced model with {MODES} modes",
                model.n_e(),
                if model.is_reduced() { "reduced" } else { "full Galerkin" }
            ),
        });
    }
    Ok(())
}

/// Largest |A[i, j]| / max_k |A[i, k]| over kept rows i and dropped columns j; an error above
/// 1e-9.
fn check_dropped(
    a: &DMatrix<f64>,
    kept: &[usize; DESIGN_STATES],
    names: &[String],
) -> Result<f64, DesignError> {
    let mut worst: f64 = 0.0;
    for &(column, state) in &DROPPED {
        for &row in kept {
            let scale = a.row(row).amax().max(f64::MIN_POSITIVE);
            let relative = a[(row, column)].abs() / scale;
            if relative > 1e-9 {
                return Err(DesignError::DroppedStateCoupled { state, row: names[row].clone(), relative });
            }
            worst = worst.max(relative);
        }
    }
    Ok(worst)
}

/// The design model in canonical modal signs: x_c = S x_d with S = diag(1, …, s₁, s₂, …,
/// s₁, s₂, …) on η and η̇; A_c = S A S, B_c = S B.
fn canonical_signs(
    a: &SMatrix<f64, DESIGN_STATES, DESIGN_STATES>,
    b: &SMatrix<f64, DESIGN_STATES, INPUTS>,
    x: &SVector<f64, DESIGN_STATES>,
    signs: &[f64; MODES],
) -> (
    SMatrix<f64, DESIGN_STATES, DESIGN_STATES>,
    SMatrix<f64, DESIGN_STATES, INPUTS>,
    SVector<f64, DESIGN_STATES>,
) {
    let s = SVector::<f64, DESIGN_STATES>::from_fn(|i, _| match i {
        i if (index::ETA..index::ETA + MODES).contains(&i) => signs[i - index::ETA],
        i if (index::ETA_DOT..index::ETA_DOT + MODES).contains(&i) => signs[i - index::ETA_DOT],
        _ => 1.0,
    });
    (
        SMatrix::from_fn(|i, j| s[i] * a[(i, j)] * s[j]),
        SMatrix::from_fn(|i, j| s[i] * b[(i, j)]),
        x.component_mul(&s),
    )
}

type Augmented = (SMatrix<f64, AUGMENTED, AUGMENTED>, SMatrix<f64, AUGMENTED, INPUTS>);

/// Φ_a and Γ_a of [`ClosedLoop`]: the ZOH of (A, B), the roll-off and the two forward-Euler
/// integrators with C_V = [cos α₀ on u, sin α₀ on w] and C_h = −1 on Z.
fn augmented_model(
    a: &SMatrix<f64, DESIGN_STATES, DESIGN_STATES>,
    b: &SMatrix<f64, DESIGN_STATES, INPUTS>,
    x_trim: &SVector<f64, DESIGN_STATES>,
    pole: f64,
    dt: f64,
) -> Result<Augmented, DesignError> {
    let ad = DMatrix::from_fn(DESIGN_STATES, DESIGN_STATES, |i, j| a[(i, j)]);
    let bd = DMatrix::from_fn(DESIGN_STATES, INPUTS, |i, j| b[(i, j)]);
    let (phi_d, gamma_d) = zoh(&ad, &bd, dt)?;
    let mut phi = SMatrix::<f64, AUGMENTED, AUGMENTED>::zeros();
    let mut gamma = SMatrix::<f64, AUGMENTED, INPUTS>::zeros();
    for i in 0..DESIGN_STATES {
        for j in 0..DESIGN_STATES {
            phi[(i, j)] = phi_d[(i, j)];
        }
        for j in 0..INPUTS {
            phi[(i, index::FILTER + j)] = pole * gamma_d[(i, j)];
            gamma[(i, j)] = (1.0 - pole) * gamma_d[(i, j)];
        }
    }
    for j in 0..INPUTS {
        phi[(index::FILTER + j, index::FILTER + j)] = pole;
        gamma[(index::FILTER + j, j)] = 1.0 - pole;
    }
    let (u0, w0) = (x_trim[index::U], x_trim[index::W]);
    let v0 = (u0 * u0 + w0 * w0).sqrt();
    phi[(index::XI_AIRSPEED, index::U)] = dt * u0 / v0;
    phi[(index::XI_AIRSPEED, index::W)] = dt * w0 / v0;
    phi[(index::XI_AIRSPEED, index::XI_AIRSPEED)] = 1.0;
    phi[(index::XI_ALTITUDE, index::Z)] = -dt;
    phi[(index::XI_ALTITUDE, index::XI_ALTITUDE)] = 1.0;
    Ok((phi, gamma))
}

/// K of the Bryson-weighted problem, solved in scaled coordinates z̃ = S⁻¹ z, ũ = S_u⁻¹ δu
/// (Q̃ = I, R̃ = I): K = S_u K̃ S⁻¹.
fn scaled_lqr(
    phi: &SMatrix<f64, AUGMENTED, AUGMENTED>,
    gamma: &SMatrix<f64, AUGMENTED, INPUTS>,
    weights: &BaselineWeights,
) -> Result<SMatrix<f64, INPUTS, AUGMENTED>, DesignError> {
    let (z_max, u_max) = weights.excursions();
    let phi_s = DMatrix::from_fn(AUGMENTED, AUGMENTED, |i, j| phi[(i, j)] * z_max[j] / z_max[i]);
    let gamma_s = DMatrix::from_fn(AUGMENTED, INPUTS, |i, j| gamma[(i, j)] * u_max[j] / z_max[i]);
    let identity_q = DMatrix::identity(AUGMENTED, AUGMENTED);
    let lqr = dlqr(&phi_s, &gamma_s, &identity_q, &DMatrix::identity(INPUTS, INPUTS))?;
    Ok(SMatrix::<f64, INPUTS, AUGMENTED>::from_fn(|i, j| lqr.k[(i, j)] * u_max[i] / z_max[j]))
}

/// The exact discretization of the bank-setpoint filter s = [φ_f, φ̇_f],
/// ṡ = [[0, 1], [−ω², −2ω]] s + [0; ω²] φ_ref, over `dt`.
fn bank_filter(omega: f64, dt: f64) -> Result<(SMatrix<f64, 2, 2>, SVector<f64, 2>), DesignError> {
    let a = DMatrix::from_row_slice(2, 2, &[0.0, 1.0, -omega * omega, -2.0 * omega]);
    let b = DMatrix::from_row_slice(2, 1, &[0.0, omega * omega]);
    let (phi, gamma) = zoh(&a, &b, dt)?;
    Ok((SMatrix::from_fn(|i, j| phi[(i, j)]), SVector::from_fn(|i, _| gamma[(i, 0)])))
}

/// L = (K_ξᵀ W K_ξ)⁻¹ K_ξᵀ W with W = diag(1/u_max²): the integrator values whose command best
/// matches a given one, in the units of the allowed excursions.
fn reset_map(
    k: &SMatrix<f64, INPUTS, AUGMENTED>,
    u_max: &[f64; INPUTS],
) -> Result<SMatrix<f64, INTEGRATORS, INPUTS>, DesignError> {
    let k_xi = k.fixed_columns::<INTEGRATORS>(index::XI_AIRSPEED).into_owned();
    let w =
        SMatrix::<f64, INPUTS, INPUTS>::from_diagonal(&SVector::from_fn(|i, _| 1.0 / (u_max[i] * u_max[i])));
    let normal = k_xi.transpose() * w * k_xi;
    let inverse = normal.try_inverse().ok_or(DesignError::Singular("K_ξᵀ W K_ξ (integrator gains)"))?;
    Ok(inverse * k_xi.transpose() * w)
}

/// A setpoint's reference: the state to regulate to and the feed-forward controls.
#[derive(Clone, Copy, Debug)]
struct Reference {
    setpoint: Setpoint,
    /// The shaped bank [φ_f, φ̇_f] it was computed at.
    bank: [f64; 2],
    x_ref: SVector<f64, DESIGN_STATES>,
    u_ff: SVector<f64, INPUTS>,
}

/// The running baseline law: the design, the roll-off and integrator states, and the cached
/// reference.
#[derive(Clone, Debug)]
pub struct Baseline {
    design: BaselineDesign,
    limits: ControlLimits,
    k_x: SMatrix<f64, INPUTS, DESIGN_STATES>,
    k_f: SMatrix<f64, INPUTS, INPUTS>,
    k_xi: SMatrix<f64, INPUTS, INTEGRATORS>,
    /// Roll-off outputs.
    applied: SVector<f64, INPUTS>,
    /// Structural-filter outputs: the controls applied over the last period.
    structural: SVector<f64, INPUTS>,
    /// Its pole exp(−2π f_s Δt) (0: no filter).
    structural_pole: f64,
    xi: SVector<f64, INTEGRATORS>,
    /// The shaped bank setpoint [φ_f, φ̇_f].
    bank: [f64; 2],
    reference: Reference,
    saturated: [bool; INPUTS],
}

impl Baseline {
    /// The law of `design` with the default control limits, integrators at zero and the
    /// roll-off at the trim controls.
    pub fn new(design: BaselineDesign) -> Self {
        let k = design.closed_loop.k;
        let reference = design.reference(&design.trim_setpoint(), [0.0; 2]);
        Self {
            k_x: k.fixed_columns::<DESIGN_STATES>(0).into_owned(),
            k_f: k.fixed_columns::<INPUTS>(index::FILTER).into_owned(),
            k_xi: k.fixed_columns::<INTEGRATORS>(index::XI_AIRSPEED).into_owned(),
            applied: design.u_trim_vector(),
            structural: design.u_trim_vector(),
            structural_pole: if design.weights.structural_filter_hz > 0.0 {
                (-2.0 * PI * design.weights.structural_filter_hz * design.dt_s).exp()
            } else {
                0.0
            },
            design,
            limits: ControlLimits::default(),
            xi: SVector::zeros(),
            bank: [0.0; 2],
            reference,
            saturated: [false; INPUTS],
        }
    }

    /// Designs on `model` (reduced) about `trim` and builds the law (see
    /// [`BaselineDesign::new`]).
    pub fn design(
        model: &Model,
        trim: &Trim,
        dt_s: f64,
        weights: BaselineWeights,
    ) -> Result<Self, DesignError> {
        Ok(Self::new(BaselineDesign::new(model, trim, dt_s, weights)?))
    }

    /// With other control limits.
    pub fn with_limits(mut self, limits: ControlLimits) -> Self {
        self.limits = limits;
        self
    }

    /// The design.
    pub fn design_data(&self) -> &BaselineDesign {
        &self.design
    }

    /// The discrete closed loop (Φ_a − Γ_a K and its parts), for a reference model.
    pub fn closed_loop(&self) -> &ClosedLoop {
        &self.design.closed_loop
    }

    /// The integrator states [∫(V − V_ref) dt (m), ∫(h − h_ref) dt (m s)].
    pub fn integrators(&self) -> [f64; INTEGRATORS] {
        [self.xi[0], self.xi[1]]
    }

    /// The controls applied over the last period (the structural filter's outputs).
    pub fn applied(&self) -> Controls {
        Controls::from_array(self.structural.into())
    }

    /// Which commands the last call clamped, in [F_e, δa, δe, δr] order.
    pub fn saturated(&self) -> [bool; INPUTS] {
        self.saturated
    }

    /// The shaped bank setpoint [φ_f (rad), φ̇_f (rad/s)] the reference follows.
    pub fn shaped_bank(&self) -> [f64; 2] {
        self.bank
    }

    /// Zeroes the integrators and the shaped bank and sets the roll-off to the trim
    /// controls.
    pub fn reset(&mut self) {
        self.xi = SVector::zeros();
        self.bank = [0.0; 2];
        self.applied = self.design.u_trim_vector();
        self.structural = self.applied;
    }

    fn update_reference(&mut self, sp: &Setpoint) {
        if self.reference.setpoint != *sp || self.reference.bank != self.bank {
            self.reference = self.design.reference(sp, self.bank);
        }
    }

    /// Advances the bank-setpoint filter towards `phi_ref`; once within 1e-12 rad (and
    /// 1e-12 rad/s) it snaps onto it, so that the cached reference holds.
    fn shape_bank(&mut self, phi_ref: f64) {
        let cl = &self.design.closed_loop;
        let s = cl.bank_filter_phi * SVector::from(self.bank) + cl.bank_filter_gamma * phi_ref;
        self.bank =
            if (s[0] - phi_ref).abs() < 1e-12 && s[1].abs() < 1e-12 { [phi_ref, 0.0] } else { [s[0], s[1]] };
    }

    /// u_ff − K_x (x̂ − x_ref) − K_f (u_f − u_ff): the command without the integrator part.
    fn proportional(&self, m: &Measurement) -> SVector<f64, INPUTS> {
        let r = &self.reference;
        r.u_ff - self.k_x * (m.design_state() - r.x_ref) - self.k_f * (self.applied - r.u_ff)
    }

    /// The control to apply over the next period for measurement `m` and setpoint `sp`:
    ///
    ///   u_k = clamp(u_ff − K_x (x̂_k − x_ref) − K_f (u_f,k − u_ff) − K_ξ ξ_k),
    ///   u_f,k+1 = a u_f,k + (1 − a) u_k   (returned),
    ///
    /// then ξ advances by Δt [V − V_ref, h − h_ref] unless that would push a clamped command
    /// further out. Allocation-free; a new setpoint costs the two small fixed-size solves of
    /// its reference. A non-finite measurement or an out-of-range setpoint is refused and the
    /// law's state is left as it was.
    pub fn command(&mut self, m: &Measurement, sp: &Setpoint) -> Result<Controls, CommandError> {
        let u = self.unclamped(m, sp)?;
        Ok(self.advance(m, sp, &u))
    }

    /// The first half of [`Self::command`]: checks `m` and `sp`, brings the reference up to
    /// `sp` and returns the law's command before clamping, u_ff − K_x (x̂ − x_ref) −
    /// K_f (u_f − u_ff) − K_ξ ξ. The law's dynamic state is not advanced.
    pub fn unclamped(
        &mut self,
        m: &Measurement,
        sp: &Setpoint,
    ) -> Result<SVector<f64, INPUTS>, CommandError> {
        m.validate()?;
        validate_setpoint(sp)?;
        self.update_reference(sp);
        Ok(self.proportional(m) - self.k_xi * self.xi)
    }

    /// The second half of [`Self::command`] for a command `u` (the law's, or the law's plus an
    /// augmentation): clamps it, integrates conditionally, advances the roll-off and the
    /// bank shaping, and returns the control to apply. `m` and `sp` must be those just given
    /// to [`Self::unclamped`].
    pub fn advance(&mut self, m: &Measurement, sp: &Setpoint, u: &SVector<f64, INPUTS>) -> Controls {
        let ranges = self.limits.ranges();
        let clamped = SVector::<f64, INPUTS>::from_fn(|i, _| u[i].clamp(ranges[i][0], ranges[i][1]));
        let errors = [m.airspeed() - sp.airspeed_m_s, m.altitude() - sp.altitude_m];
        for (j, e) in errors.iter().enumerate() {
            let increment = self.design.dt_s * e;
            // The command change this integration causes: −K_ξ[:, j] · increment.
            let winds_up = (0..INPUTS).any(|i| {
                let change = -self.k_xi[(i, j)] * increment;
                (u[i] >= ranges[i][1] && change > 0.0) || (u[i] <= ranges[i][0] && change < 0.0)
            });
            if !winds_up {
                self.xi[j] += increment;
            }
        }
        for i in 0..INPUTS {
            self.saturated[i] = u[i] < ranges[i][0] || u[i] > ranges[i][1];
        }
        let a = self.design.closed_loop.roll_off_pole;
        self.applied = self.applied * a + clamped * (1.0 - a);
        let b = self.structural_pole;
        self.structural = self.structural * b + self.applied * (1.0 - b);
        self.shape_bank(sp.phi_rad);
        self.applied()
    }

    /// The reference in force: the design-state target x_ref and the feed-forward controls
    /// u_ff of the (shaped) setpoint last given.
    pub fn target(&self) -> (SVector<f64, DESIGN_STATES>, SVector<f64, INPUTS>) {
        (self.reference.x_ref, self.reference.u_ff)
    }

    /// The roll-off outputs (applied controls) as a vector.
    pub fn applied_vector(&self) -> SVector<f64, INPUTS> {
        self.applied
    }

    /// The integrator states as a vector.
    pub fn integrator_vector(&self) -> SVector<f64, INTEGRATORS> {
        self.xi
    }

    /// The control limits in force.
    pub fn limits(&self) -> &ControlLimits {
        &self.limits
    }

    /// Bumpless start with an explicit setpoint: the integrators are set so that the next
    /// command for `m` and `sp` matches `last_applied` as closely as the two integrator
    /// columns allow (least squares weighted with 1/u_max², with the roll-off at
    /// `last_applied`), and the roll-off state then takes up what is left, so that the
    /// first control returned equals `last_applied` (unless it is clamped) and the rest
    /// fades with the roll-off time constant.
    pub fn reset_from_with(
        &mut self,
        m: &Measurement,
        sp: &Setpoint,
        last_applied: &Controls,
    ) -> Result<(), CommandError> {
        m.validate()?;
        validate_setpoint(sp)?;
        for (field, value) in Controls::NAMES.iter().zip(last_applied.to_array()) {
            if !value.is_finite() {
                return Err(CommandError::Measurement { field, value });
            }
        }
        self.bank = [sp.phi_rad, 0.0];
        self.update_reference(sp);
        let last = SVector::from(last_applied.to_array());
        self.applied = last;
        self.structural = last;
        self.xi = self.design.reset_map * (self.proportional(m) - last);
        // The first output a u_f + (1 − a) u is off by (1 − a)(u_last − u); a change Δ of u_f
        // moves it by (a I − (1 − a) K_f) Δ.
        let a = self.design.closed_loop.roll_off_pole;
        let command = self.proportional(m) - self.k_xi * self.xi;
        self.applied += self.design.reset_filter_map * ((last - command) * (1.0 - a));
        Ok(())
    }

    /// Bumpless start holding the present flight condition: the setpoint captures the
    /// measured attitude (θ as its wings-level equivalent), airspeed and altitude, and the
    /// law is reset as by [`Self::reset_from_with`]. Returns the captured setpoint, to be
    /// used for the following commands.
    pub fn reset_from(&mut self, m: &Measurement, last_applied: &Controls) -> Result<Setpoint, CommandError> {
        m.validate()?;
        let phi = m.euler_rad[0].clamp(-MAX_BANK_RAD, MAX_BANK_RAD);
        let (v, h) = (m.airspeed(), m.altitude());
        let sp = Setpoint {
            theta_rad: self.design.level_pitch(m.euler_rad[1], phi, v, h),
            phi_rad: phi,
            airspeed_m_s: v,
            altitude_m: h,
        };
        self.reset_from_with(m, &sp, last_applied)?;
        Ok(sp)
    }
}
