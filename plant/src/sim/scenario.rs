//! Scenario files (TOML): what to fly, checked on load with the file, the field and the reason.
//!
//! ```toml
//! name = "elevator doublet"
//! duration_s = 20.0
//! [model]       # data (path relative to this file; the embedded GTM when absent), n, reduced_modes,
//!               # strip_theory = "quasi_steady" | "unsteady"
//! [trim]        # mach, altitude_m
//! [integrator]  # kind = "multirate" | "rk4" | "dopri5", coupling_rate_hz, elastic_substeps,
//!               # rk4_step_s, relative_tolerance, absolute_tolerance
//! [output]      # log_rate_hz, plots
//! [initial]     # perturbations of the trim: position_m, euler_rad, body_velocity_m_s, body_rates_rad_s
//! [[input]]     # control, shape = "step" | "pulse" | "doublet" | "sweep" | "csv", start_s,
//!               # duration_s, amplitude, f_start_hz, f_end_hz, file
//! [gust]        # gradient_m, amplitude_m_s (default: CS-25.341 U_ds), alleviation_factor,
//!               # start_s (when the nose meets the front), direction = "vertical" | "lateral"
//! [turbulence]  # intensity_m_s, length_scale_m, seed, components
//! [plant]       # closed loop (gtm fly): failsafe_timeout_s, lockstep_timeout_s,
//!               # failsafe_hold = "trim" | "last", status_rate_hz, [plant.limits]
//! [controller]  # closed loop: law = "baseline" | "mrac" | "ocm", reduced_modes, reference_wait_s
//! [controller.adaptive]  # mrac, ocm: gamma, nu, theta_max, filter_hz (schemas::config::AdaptiveConfig)
//! [[setpoint]]  # closed loop: time_s, ramp_s, theta_rad, phi_rad, airspeed_m_s, altitude_m
//!               # (absent values carry over from the previous point; the first from trim)
//! [bridge]      # gtm-bridge: system_id, gcs, bind, modal_amplitudes, signing_key, climb_rate_m_s,
//!               # speed_rate_m_s2, attitude_rate_rad_s, manual_pitch_rad, manual_bank_rad;
//!               # [bridge.home] latitude_deg, longitude_deg, altitude_m; [bridge.rates] *_hz
//!               # (schemas::config::BridgeConfig)
//! [fault]       # the flown aircraft only: elevator_effectiveness, wing_stiffness_factor,
//!               # cg_shift_mac, right_wing_outboard_lift_loss, outboard_from, input_delay_s
//! ```
//!
//! `gtm sim` flies the open loop (trim controls plus the inputs) and ignores the closed-loop
//! sections; `gtm fly` flies the same file closed loop, the inputs then adding to the
//! controller's commands. The `[fault]` section changes the plant's aircraft (and the trim it
//! starts from) but not the controller's nominal model: see [`FaultSection`].

use std::fmt;
use std::path::{Path, PathBuf};

use serde::Deserialize;

use super::inputs::{ControlChannel, ControlInput, Shape};
use crate::data::AircraftFault;
use crate::structure::shape::MAX_SHAPE_FUNCTIONS;

/// The built-in 60 s flight of `gtm fly`: trim, a pitch doublet, a 30° bank turn and back.
pub const DEFAULT_FLIGHT: &str = include_str!("../../scenarios/flight.toml");

/// Loads a flight scenario: the file, or the built-in flight; `model_order` replaces its
/// `[model] n` (checked as the file's value is).
pub fn load_flight(
    path: Option<&Path>,
    model_order: Option<usize>,
) -> Result<(Scenario, String, PathBuf), super::SimError> {
    let (mut scenario, mut source, base) = match path {
        Some(p) => {
            let scenario = Scenario::from_file(p)?;
            let base = p.parent().map(Path::to_path_buf).unwrap_or_default();
            (scenario, p.display().to_string(), base)
        }
        None => {
            let source = "built-in flight.toml";
            (Scenario::from_toml_str(DEFAULT_FLIGHT, source)?, source.to_string(), PathBuf::from("."))
        }
    };
    if let Some(n) = model_order {
        scenario.model.n = n;
        source = format!("{source} with --n {n}");
        scenario.validate(&source)?;
    }
    Ok((scenario, source, base))
}

/// A scenario as written in the file.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// Free-text name.
    #[serde(default)]
    pub name: String,
    /// Simulated time, s.
    pub duration_s: f64,
    /// The aircraft model.
    #[serde(default)]
    pub model: ModelSection,
    /// The trim point the flight starts from.
    #[serde(default)]
    pub trim: TrimSection,
    /// How to integrate.
    #[serde(default)]
    pub integrator: IntegratorSection,
    /// What to write.
    #[serde(default)]
    pub output: OutputSection,
    /// Perturbation of the trim state at t = 0.
    #[serde(default)]
    pub initial: InitialSection,
    /// Control inputs added to the trim controls.
    #[serde(default)]
    pub input: Vec<InputSection>,
    /// A discrete gust.
    pub gust: Option<GustSection>,
    /// Continuous turbulence.
    pub turbulence: Option<TurbulenceSection>,
    /// The plant process (closed loop).
    #[serde(default)]
    pub plant: schemas::config::PlantRuntime,
    /// The controller process (closed loop).
    #[serde(default)]
    pub controller: schemas::config::ControllerRuntime,
    /// The reference profile the controller tracks (closed loop).
    #[serde(default)]
    pub setpoint: Vec<SetpointSection>,
    /// Faults of the flown aircraft (none when absent).
    #[serde(default)]
    pub fault: FaultSection,
    /// The MAVLink bridge (closed loop).
    #[serde(default)]
    pub bridge: schemas::config::BridgeConfig,
}

/// `[fault]`: failures of the aircraft the plant flies, applied when the scenario is prepared
/// (`sim::prepare`), never to a data set read on its own, so the controller's model stays
/// nominal. Every field is optional; absent means healthy.
#[derive(Clone, Copy, Debug, Default, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct FaultSection {
    /// Factor k on the elevator's lift per radian c_lδ on both stabilizers, 0 < k ≤ 1
    /// (default 1): the trim and every response need about 1/k times the deflection.
    pub elevator_effectiveness: Option<f64>,
    /// Factor k on the flexural and torsional rigidities EI, GJ of both wing halves,
    /// 0 < k ≤ 1: the wing-dominated frequencies fall by at most √k.
    pub wing_stiffness_factor: Option<f64>,
    /// Centre-of-gravity shift s along body x at constant total mass, as a fraction of the
    /// wing's mean aerodynamic chord c̄ = ∫c² dy / ∫c dy, |s| ≤ 0.2, positive aft: the
    /// fuselage's mass and section inertias per length are redistributed linearly along its
    /// axis.
    pub cg_shift_mac: Option<f64>,
    /// Fraction f of the section lift (c_l0, c_lα, c_lδ; not the drag) lost on the right
    /// wing beyond `outboard_from`, 0 ≤ f < 1: rolls the aircraft right wing down.
    pub right_wing_outboard_lift_loss: Option<f64>,
    /// Where the right wing's outboard part starts, fraction of its length, 0 ≤ x < 1
    /// (default 0.5).
    pub outboard_from: Option<f64>,
    /// Transport delay τ of the controls, s, 0 ≤ τ ≤ 0.5 and a whole number of coupling
    /// periods: the integrator receives the controls of τ earlier (the trim controls before).
    pub input_delay_s: Option<f64>,
}

impl FaultSection {
    /// The data-set part of the fault, defaults filled in.
    pub fn aircraft_fault(&self) -> AircraftFault {
        let none = AircraftFault::NONE;
        AircraftFault {
            elevator_effectiveness: self.elevator_effectiveness.unwrap_or(none.elevator_effectiveness),
            wing_stiffness_factor: self.wing_stiffness_factor.unwrap_or(none.wing_stiffness_factor),
            cg_shift_mac: self.cg_shift_mac.unwrap_or(none.cg_shift_mac),
            right_wing_outboard_lift_loss: self
                .right_wing_outboard_lift_loss
                .unwrap_or(none.right_wing_outboard_lift_loss),
            outboard_from: self.outboard_from.unwrap_or(none.outboard_from),
        }
    }

    /// The input delay in whole coupling periods of `coupling_rate_hz` (0 when absent).
    pub fn input_delay_steps(&self, coupling_rate_hz: f64) -> usize {
        self.input_delay_s.map_or(0, |tau| (tau * coupling_rate_hz).round() as usize)
    }

    /// Checks every value's range; `coupling_rate_hz` is the scenario's (validated) rate.
    fn validate(&self, coupling_rate_hz: f64) -> Result<(), (&'static str, String)> {
        type Rule = (&'static str, Option<f64>, fn(f64) -> bool, &'static str);
        let rules: [Rule; 6] = [
            ("fault.elevator_effectiveness", self.elevator_effectiveness, |k| k > 0.0 && k <= 1.0, "(0, 1]"),
            ("fault.wing_stiffness_factor", self.wing_stiffness_factor, |k| k > 0.0 && k <= 1.0, "(0, 1]"),
            ("fault.cg_shift_mac", self.cg_shift_mac, |s| s.abs() <= 0.2, "[-0.2, 0.2]"),
            (
                "fault.right_wing_outboard_lift_loss",
                self.right_wing_outboard_lift_loss,
                |f| (0.0..1.0).contains(&f),
                "[0, 1)",
            ),
            ("fault.outboard_from", self.outboard_from, |x| (0.0..1.0).contains(&x), "[0, 1)"),
            ("fault.input_delay_s", self.input_delay_s, |t| (0.0..=0.5).contains(&t), "[0, 0.5]"),
        ];
        for (name, value, ok, range) in rules {
            if let Some(v) = value.filter(|v| !(v.is_finite() && ok(*v))) {
                return Err((name, format!("{v}: must be in {range}")));
            }
        }
        if let Some(tau) = self.input_delay_s {
            let period = 1.0 / coupling_rate_hz;
            let whole = (tau / period).round() * period;
            if (tau - whole).abs() > 1e-9 {
                return Err((
                    "fault.input_delay_s",
                    format!("{tau}: must be a whole number of coupling periods ({period} s)"),
                ));
            }
        }
        Ok(())
    }
}

/// `[[setpoint]]`: from `time_s`, move linearly over `ramp_s` to the given values; absent
/// values carry over.
#[derive(Clone, Copy, Debug, Default, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct SetpointSection {
    /// Start of the change, s.
    pub time_s: f64,
    /// Ramp duration, s (0: a step).
    #[serde(default)]
    pub ramp_s: f64,
    /// Pitch attitude, rad.
    pub theta_rad: Option<f64>,
    /// Bank angle, rad.
    pub phi_rad: Option<f64>,
    /// Airspeed, m/s.
    pub airspeed_m_s: Option<f64>,
    /// Altitude, m.
    pub altitude_m: Option<f64>,
}

/// `[model]`.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct ModelSection {
    /// Data file, relative to the scenario file; the embedded notional GTM when absent.
    pub data: Option<PathBuf>,
    /// Shape functions per displacement (1..=12).
    pub n: usize,
    /// Fly the reduced model on this many elastic modes.
    pub reduced_modes: Option<usize>,
    /// The strip aerodynamics, "quasi_steady" (default) or "unsteady" (docs/model.md §17).
    pub strip_theory: crate::aero::StripTheory,
}

impl Default for ModelSection {
    fn default() -> Self {
        Self {
            data: None,
            n: crate::model::DEFAULT_SHAPE_FUNCTIONS,
            reduced_modes: None,
            strip_theory: crate::aero::StripTheory::QuasiSteady,
        }
    }
}

/// `[trim]`.
#[derive(Clone, Copy, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct TrimSection {
    /// Mach number.
    pub mach: f64,
    /// Altitude, m.
    pub altitude_m: f64,
}

impl Default for TrimSection {
    fn default() -> Self {
        Self { mach: 0.8, altitude_m: 9144.0 }
    }
}

/// The integrator kinds.
#[derive(Clone, Copy, Debug, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum IntegratorKind {
    /// The production multi-rate scheme.
    Multirate,
    /// Fixed-step RK4 (reference).
    Rk4,
    /// Adaptive Dormand–Prince 5(4) (reference).
    Dopri5,
}

/// `[integrator]`.
#[derive(Clone, Copy, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct IntegratorSection {
    /// Which integrator.
    pub kind: IntegratorKind,
    /// Coupling rate: the rate at which controls are sampled (and the multi-rate macro step), Hz.
    pub coupling_rate_hz: f64,
    /// Elastic sub-steps per macro step (multirate): how often the elastic thread re-evaluates
    /// the drift of the aeroelastic feedback from its propagator's reference condition (the
    /// propagation itself is exact at any step; docs/model.md §15). Default 1.
    pub elastic_substeps: usize,
    /// RK4 step, s (must divide the macro step).
    pub rk4_step_s: f64,
    /// Dopri5 relative tolerance.
    pub relative_tolerance: f64,
    /// Dopri5 absolute tolerance.
    pub absolute_tolerance: f64,
}

impl Default for IntegratorSection {
    fn default() -> Self {
        Self {
            kind: IntegratorKind::Multirate,
            coupling_rate_hz: 1000.0,
            elastic_substeps: crate::integrate::DEFAULT_ELASTIC_SUBSTEPS,
            rk4_step_s: 1e-4,
            relative_tolerance: 1e-8,
            absolute_tolerance: 1e-9,
        }
    }
}

/// `[output]`.
#[derive(Clone, Copy, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct OutputSection {
    /// Rows of log.csv per second.
    pub log_rate_hz: f64,
    /// Write plots.
    pub plots: bool,
}

impl Default for OutputSection {
    fn default() -> Self {
        Self { log_rate_hz: 100.0, plots: true }
    }
}

/// `[initial]`: added to the trim state.
#[derive(Clone, Copy, Debug, Default, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct InitialSection {
    /// Position offset, NED, m.
    pub position_m: [f64; 3],
    /// Euler-angle offset, rad.
    pub euler_rad: [f64; 3],
    /// Body velocity offset, m/s.
    pub body_velocity_m_s: [f64; 3],
    /// Body-rate offset, rad/s.
    pub body_rates_rad_s: [f64; 3],
}

/// `[[input]]`.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct InputSection {
    /// thrust | aileron | elevator | rudder.
    pub control: String,
    /// step | pulse | doublet | sweep | csv.
    pub shape: String,
    /// Start, s.
    #[serde(default)]
    pub start_s: f64,
    /// Duration, s (pulse, doublet, sweep).
    #[serde(default)]
    pub duration_s: f64,
    /// Amplitude, N or rad (scales a CSV table).
    pub amplitude: f64,
    /// Sweep start frequency, Hz.
    pub f_start_hz: Option<f64>,
    /// Sweep end frequency, Hz.
    pub f_end_hz: Option<f64>,
    /// CSV file (time_s, value per line; relative to the scenario file).
    pub file: Option<PathBuf>,
}

/// `[gust]`.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct GustSection {
    /// Gradient distance H, m (9 to 107).
    pub gradient_m: f64,
    /// Design gust velocity (true airspeed), m/s; CS-25.341's U_ds when absent.
    pub amplitude_m_s: Option<f64>,
    /// Flight profile alleviation factor F_g (CS-25.341), 0..1.
    #[serde(default = "one")]
    pub alleviation_factor: f64,
    /// When the nose meets the gust front, s.
    pub start_s: f64,
    /// vertical | lateral.
    #[serde(default = "vertical")]
    pub direction: String,
}

fn one() -> f64 {
    1.0
}

fn vertical() -> String {
    "vertical".into()
}

/// `[turbulence]`.
#[derive(Clone, Copy, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct TurbulenceSection {
    /// Standard deviation of each component, m/s.
    pub intensity_m_s: f64,
    /// Scale length L, m.
    #[serde(default = "default_scale")]
    pub length_scale_m: f64,
    /// Seed of the phases.
    #[serde(default)]
    pub seed: u64,
    /// Cosines per axis.
    #[serde(default = "default_components")]
    pub components: usize,
}

fn default_scale() -> f64 {
    762.0
}

fn default_components() -> usize {
    64
}

/// A scenario that cannot be used.
#[derive(Clone, Debug, PartialEq)]
pub struct ScenarioError {
    /// The file.
    pub source: String,
    /// The field (TOML path), empty for file-level problems.
    pub field: String,
    /// Why.
    pub reason: String,
}

impl fmt::Display for ScenarioError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.field.is_empty() {
            write!(f, "{}: {}", self.source, self.reason)
        } else {
            write!(f, "{}: field '{}': {}", self.source, self.field, self.reason)
        }
    }
}

impl std::error::Error for ScenarioError {}

impl Scenario {
    /// Reads and validates a scenario file.
    pub fn from_file(path: &Path) -> Result<Self, ScenarioError> {
        let source = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|e| ScenarioError {
            source: source.clone(),
            field: String::new(),
            reason: format!("cannot read the file: {e}"),
        })?;
        Self::from_toml_str(&text, &source)
    }

    /// Parses and validates TOML text; `source` names it in errors.
    pub fn from_toml_str(text: &str, source: &str) -> Result<Self, ScenarioError> {
        let scenario: Scenario = toml::from_str(text).map_err(|e| ScenarioError {
            source: source.to_string(),
            field: String::new(),
            reason: schemas::config::toml_error_line(&e),
        })?;
        scenario.validate(source)?;
        Ok(scenario)
    }

    /// Checks every value's range.
    pub fn validate(&self, source: &str) -> Result<(), ScenarioError> {
        let err = |field: &str, reason: String| {
            Err(ScenarioError { source: source.into(), field: field.into(), reason })
        };
        let positive = |v: f64| v.is_finite() && v > 0.0;
        if !positive(self.duration_s) {
            return err("duration_s", format!("{}: must be positive", self.duration_s));
        }
        if !(1..=MAX_SHAPE_FUNCTIONS).contains(&self.model.n) {
            return err("model.n", format!("{}: must be 1 to {MAX_SHAPE_FUNCTIONS}", self.model.n));
        }
        if self.model.reduced_modes == Some(0) {
            return err("model.reduced_modes", "must be at least 1".into());
        }
        let i = &self.integrator;
        if !(positive(i.coupling_rate_hz) && i.coupling_rate_hz >= 10.0 && i.coupling_rate_hz <= 100_000.0) {
            return err(
                "integrator.coupling_rate_hz",
                format!("{}: must be in [10, 100000]", i.coupling_rate_hz),
            );
        }
        if !(1..=64).contains(&i.elastic_substeps) {
            return err("integrator.elastic_substeps", format!("{}: must be 1 to 64", i.elastic_substeps));
        }
        let substeps = 1.0 / (i.coupling_rate_hz * i.rk4_step_s);
        if !(positive(i.rk4_step_s) && (substeps - substeps.round()).abs() < 1e-6 && substeps >= 0.999) {
            return err(
                "integrator.rk4_step_s",
                format!("{}: must divide the macro step 1/coupling_rate_hz", i.rk4_step_s),
            );
        }
        if !(positive(i.relative_tolerance) && positive(i.absolute_tolerance)) {
            return err("integrator.relative_tolerance", "tolerances must be positive".into());
        }
        if !(positive(self.output.log_rate_hz) && self.output.log_rate_hz <= i.coupling_rate_hz) {
            return err(
                "output.log_rate_hz",
                format!("{}: must be positive and at most the coupling rate", self.output.log_rate_hz),
            );
        }
        let all_finite = |v: &[f64; 3]| v.iter().all(|x| x.is_finite());
        let init = &self.initial;
        for (name, v) in [
            ("initial.position_m", &init.position_m),
            ("initial.euler_rad", &init.euler_rad),
            ("initial.body_velocity_m_s", &init.body_velocity_m_s),
            ("initial.body_rates_rad_s", &init.body_rates_rad_s),
        ] {
            if !all_finite(v) {
                return err(name, "must be finite".into());
            }
        }
        self.validate_wind(source)?;
        self.fault.validate(i.coupling_rate_hz).map_err(|(field, reason)| ScenarioError {
            source: source.into(),
            field: field.into(),
            reason,
        })?;
        self.validate_closed_loop(source)
    }

    fn validate_closed_loop(&self, source: &str) -> Result<(), ScenarioError> {
        let err = |e: schemas::config::ConfigError| ScenarioError {
            source: source.into(),
            field: e.field,
            reason: e.reason,
        };
        self.plant.validate().map_err(err)?;
        self.plant.validate_timing(1.0 / self.integrator.coupling_rate_hz).map_err(err)?;
        self.controller.validate().map_err(err)?;
        self.bridge.validate().map_err(err)?;
        if self.setpoint.len() + 1 > schemas::wire::MAX_SETPOINTS {
            return Err(ScenarioError {
                source: source.into(),
                field: "setpoint".into(),
                reason: format!(
                    "{} points: at most {}",
                    self.setpoint.len(),
                    schemas::wire::MAX_SETPOINTS - 1
                ),
            });
        }
        let mut previous = 0.0;
        for (k, p) in self.setpoint.iter().enumerate() {
            let field = |name: &str| format!("setpoint[{k}].{name}");
            let values = [p.theta_rad, p.phi_rad, p.airspeed_m_s, p.altitude_m];
            for ((name, lo, hi), v) in schemas::check::SETPOINT_LIMITS.iter().zip(values) {
                if let Some(v) = v.filter(|v| !(v.is_finite() && (*lo..=*hi).contains(v))) {
                    return Err(ScenarioError {
                        source: source.into(),
                        field: field(name),
                        reason: format!("{v}: must be in [{lo}, {hi}]"),
                    });
                }
            }
            if !(p.time_s.is_finite() && p.time_s >= previous) {
                return Err(ScenarioError {
                    source: source.into(),
                    field: field("time_s"),
                    reason: format!(
                        "{}: must be finite and not before the previous point ({previous})",
                        p.time_s
                    ),
                });
            }
            if !(p.ramp_s.is_finite() && p.ramp_s >= 0.0) {
                return Err(ScenarioError {
                    source: source.into(),
                    field: field("ramp_s"),
                    reason: format!("{}: must be non-negative", p.ramp_s),
                });
            }
            previous = p.time_s;
        }
        Ok(())
    }

    /// The reference profile of the `[[setpoint]]` points, starting from the trim values
    /// (θ_trim, level wings, trim airspeed and altitude).
    pub fn reference_profile(
        &self,
        trim_theta_rad: f64,
        trim_airspeed_m_s: f64,
    ) -> schemas::wire::ReferenceProfile {
        use schemas::wire::{ReferenceProfile, SetpointPoint};
        let mut current = SetpointPoint {
            time_s: 0.0,
            ramp_s: 0.0,
            theta_rad: trim_theta_rad,
            phi_rad: 0.0,
            airspeed_m_s: trim_airspeed_m_s,
            altitude_m: self.trim.altitude_m,
        };
        let mut profile = ReferenceProfile { n_points: 1, ..ReferenceProfile::default() };
        profile.points[0] = current;
        for (k, p) in self.setpoint.iter().enumerate() {
            current = SetpointPoint {
                time_s: p.time_s,
                ramp_s: p.ramp_s,
                theta_rad: p.theta_rad.unwrap_or(current.theta_rad),
                phi_rad: p.phi_rad.unwrap_or(current.phi_rad),
                airspeed_m_s: p.airspeed_m_s.unwrap_or(current.airspeed_m_s),
                altitude_m: p.altitude_m.unwrap_or(current.altitude_m),
            };
            profile.points[k + 1] = current;
            profile.n_points += 1;
        }
        profile
    }

    fn validate_wind(&self, source: &str) -> Result<(), ScenarioError> {
        let err = |field: &str, reason: String| {
            Err(ScenarioError { source: source.into(), field: field.into(), reason })
        };
        if let Some(g) = &self.gust {
            if !(9.0..=107.0).contains(&g.gradient_m) {
                return err(
                    "gust.gradient_m",
                    format!("{}: CS-25.341 gradients are 9 to 107 m", g.gradient_m),
                );
            }
            if g.amplitude_m_s.is_some_and(|a| !a.is_finite() || a.abs() > 50.0) {
                return err("gust.amplitude_m_s", "must be finite and at most 50 m/s".into());
            }
            if !(0.0..=1.0).contains(&g.alleviation_factor) {
                return err(
                    "gust.alleviation_factor",
                    format!("{}: must be in [0, 1]", g.alleviation_factor),
                );
            }
            if !(g.start_s.is_finite() && g.start_s >= 0.0) {
                return err("gust.start_s", "must be at least 0".into());
            }
            if g.direction != "vertical" && g.direction != "lateral" {
                return err("gust.direction", format!("'{}': must be vertical or lateral", g.direction));
            }
        }
        if let Some(t) = &self.turbulence {
            if !(t.intensity_m_s.is_finite() && (0.0..=20.0).contains(&t.intensity_m_s)) {
                return err("turbulence.intensity_m_s", format!("{}: must be in [0, 20]", t.intensity_m_s));
            }
            if !(t.length_scale_m.is_finite() && t.length_scale_m > 1.0) {
                return err("turbulence.length_scale_m", "must exceed 1 m".into());
            }
            if !(1..=4096).contains(&t.components) {
                return err("turbulence.components", format!("{}: must be 1 to 4096", t.components));
            }
        }
        Ok(())
    }

    /// The control inputs, reading CSV tables relative to `base_dir`.
    pub fn control_inputs(&self, source: &str, base_dir: &Path) -> Result<Vec<ControlInput>, ScenarioError> {
        self.input.iter().enumerate().map(|(k, s)| s.to_input(k, source, base_dir)).collect()
    }
}

impl InputSection {
    fn to_input(&self, k: usize, source: &str, base_dir: &Path) -> Result<ControlInput, ScenarioError> {
        let field = |name: &str| format!("input[{k}].{name}");
        let err =
            |name: &str, reason: String| ScenarioError { source: source.into(), field: field(name), reason };
        let channel = ControlChannel::from_name(&self.control).ok_or_else(|| {
            err(
                "control",
                format!("unknown control '{}' (known: {})", self.control, ControlChannel::NAMES.join(", ")),
            )
        })?;
        if !(self.start_s.is_finite() && self.start_s >= 0.0) {
            return Err(err("start_s", format!("{}: must be at least 0", self.start_s)));
        }
        if !self.amplitude.is_finite() {
            return Err(err("amplitude", "must be finite".into()));
        }
        let needs_duration = matches!(self.shape.as_str(), "pulse" | "doublet" | "sweep");
        if needs_duration && !(self.duration_s.is_finite() && self.duration_s > 0.0) {
            return Err(err(
                "duration_s",
                format!("{}: a {} needs a positive duration", self.duration_s, self.shape),
            ));
        }
        let shape = match self.shape.as_str() {
            "step" => Shape::Step,
            "pulse" => Shape::Pulse,
            "doublet" => Shape::Doublet,
            "sweep" => {
                let f = |v: Option<f64>, name: &str| match v {
                    Some(x) if x.is_finite() && x >= 0.0 => Ok(x),
                    _ => Err(err(name, "a sweep needs a non-negative frequency".into())),
                };
                Shape::Sweep {
                    f_start_hz: f(self.f_start_hz, "f_start_hz")?,
                    f_end_hz: f(self.f_end_hz, "f_end_hz")?,
                }
            }
            "csv" => {
                let file =
                    self.file.as_ref().ok_or_else(|| err("file", "a csv input needs a file".into()))?;
                let (times_s, values) = read_table(&base_dir.join(file)).map_err(|r| err("file", r))?;
                Shape::Table { times_s, values }
            }
            other => {
                return Err(err(
                    "shape",
                    format!("unknown shape '{other}' (known: step, pulse, doublet, sweep, csv)"),
                ))
            }
        };
        Ok(ControlInput {
            channel,
            shape,
            start_s: self.start_s,
            duration_s: self.duration_s,
            amplitude: self.amplitude,
        })
    }
}

/// A two-column CSV table (time_s, value), '#' comments and one header line allowed.
fn read_table(path: &Path) -> Result<(Vec<f64>, Vec<f64>), String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let (mut times, mut values) = (Vec::new(), Vec::new());
    for (line_no, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let cells: Vec<&str> = line.split(',').map(str::trim).collect();
        let parsed: Option<Vec<f64>> = cells.iter().map(|c| c.parse::<f64>().ok()).collect();
        match parsed {
            Some(v) if v.len() == 2 && v.iter().all(|x| x.is_finite()) => {
                if times.last().is_some_and(|t| v[0] <= *t) {
                    return Err(format!("{} line {}: times must increase", path.display(), line_no + 1));
                }
                times.push(v[0]);
                values.push(v[1]);
            }
            None if times.is_empty() && line_no == 0 => {} // header
            _ => return Err(format!("{} line {}: expected 'time_s,value'", path.display(), line_no + 1)),
        }
    }
    if times.is_empty() {
        return Err(format!("{}: no rows", path.display()));
    }
    Ok((times, values))
}
