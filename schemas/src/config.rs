//! Runtime configuration shared by the processes, as TOML sections (`[plant]`, `[controller]`
//! of a flight scenario), checked on load: errors name the field and the reason.

use serde::Deserialize;

/// What the plant holds while in FAILSAFE.
#[derive(Clone, Copy, Debug, Default, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum FailsafeHold {
    /// The trim command.
    #[default]
    Trim,
    /// The last valid command.
    Last,
}

/// Admissible command ranges, [min, max] per control.
#[derive(Clone, Copy, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct CommandLimits {
    /// Total thrust, N.
    pub thrust_n: [f64; 2],
    /// Aileron, rad.
    pub aileron_rad: [f64; 2],
    /// Elevator, rad.
    pub elevator_rad: [f64; 2],
    /// Rudder, rad.
    pub rudder_rad: [f64; 2],
}

impl CommandLimits {
    /// The ranges in control order [F_e, δa, δe, δr].
    pub fn ranges(&self) -> [[f64; 2]; 4] {
        [self.thrust_n, self.aileron_rad, self.elevator_rad, self.rudder_rad]
    }
}

/// `[plant]`: the plant process's timing and command handling.
#[derive(Clone, Copy, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct PlantRuntime {
    /// Real time: FAILSAFE when no valid command arrived for this long, s.
    pub failsafe_timeout_s: f64,
    /// Lockstep: how long to wait for the answer to a state before holding the failsafe
    /// command for that step, s.
    pub lockstep_timeout_s: f64,
    /// What FAILSAFE holds.
    pub failsafe_hold: FailsafeHold,
    /// Status publication rate, Hz.
    pub status_rate_hz: f64,
    /// Command limits; the model's control limits when absent.
    pub limits: Option<CommandLimits>,
}

impl Default for PlantRuntime {
    fn default() -> Self {
        Self {
            failsafe_timeout_s: 0.02,
            lockstep_timeout_s: 10.0,
            failsafe_hold: FailsafeHold::Trim,
            status_rate_hz: 10.0,
            limits: None,
        }
    }
}

/// A configuration value out of its range: the field (TOML path) and why.
#[derive(Clone, Debug, PartialEq)]
pub struct ConfigError {
    /// The field, e.g. `plant.failsafe_timeout_s`.
    pub field: String,
    /// Why it is refused.
    pub reason: String,
}

impl std::fmt::Display for ConfigError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "field '{}': {}", self.field, self.reason)
    }
}

impl std::error::Error for ConfigError {}

fn refuse(field: &str, reason: String) -> ConfigError {
    ConfigError { field: field.to_string(), reason }
}

fn positive(field: &str, v: f64, max: f64) -> Result<(), ConfigError> {
    if v.is_finite() && v > 0.0 && v <= max {
        Ok(())
    } else {
        Err(refuse(field, format!("{v}: must be positive and at most {max}")))
    }
}

impl PlantRuntime {
    /// Checks the ranges; the error names the field.
    pub fn validate(&self) -> Result<(), ConfigError> {
        positive("plant.failsafe_timeout_s", self.failsafe_timeout_s, 10.0)?;
        positive("plant.lockstep_timeout_s", self.lockstep_timeout_s, 3600.0)?;
        positive("plant.status_rate_hz", self.status_rate_hz, 1000.0)?;
        if let Some(l) = &self.limits {
            let names = ["thrust_n", "aileron_rad", "elevator_rad", "rudder_rad"];
            for (name, [lo, hi]) in names.iter().zip(l.ranges()) {
                if !(lo.is_finite() && hi.is_finite() && lo < hi) {
                    return Err(refuse(
                        &format!("plant.limits.{name}"),
                        format!("[{lo}, {hi}]: need finite min < max"),
                    ));
                }
            }
        }
        Ok(())
    }
}

/// Control laws a controller process can run.
#[derive(Clone, Copy, Debug, Default, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum Law {
    /// LQR with integral action on the reduced model.
    #[default]
    Baseline,
    /// The baseline augmented by direct model-reference adaptive control (ν = 0).
    Mrac,
    /// The baseline augmented by MRAC with Nguyen's optimal control modification (ν > 0).
    Ocm,
}

impl Law {
    /// The code carried in [`crate::wire::ControllerStatus::law`].
    pub fn code(self) -> u32 {
        match self {
            Self::Baseline => 1,
            Self::Mrac => 2,
            Self::Ocm => 3,
        }
    }

    /// Lower-case name.
    pub fn name(self) -> &'static str {
        match self {
            Self::Baseline => "baseline",
            Self::Mrac => "mrac",
            Self::Ocm => "ocm",
        }
    }

    /// All laws, in code order.
    pub const ALL: [Self; 3] = [Self::Baseline, Self::Mrac, Self::Ocm];

    /// The law of a lower-case name (as `--law` takes it); the error lists the names.
    pub fn parse(name: &str) -> Result<Self, String> {
        Self::ALL.into_iter().find(|l| l.name() == name).ok_or_else(|| {
            let names: Vec<&str> = Self::ALL.iter().map(|l| l.name()).collect();
            format!("'{name}': not a control law (one of {})", names.join(", "))
        })
    }
}

/// `[controller.adaptive]`: the adaptive augmentation of the MRAC and OCM laws,
///
///   Θ̇ = −Γ Φ(x) (eᵀ P B − ν Φ(x)ᵀ Θ Bᵀ P A_m⁻¹ B),   u = u_bl − Θᵀ Φ(x),
///
/// with e the rigid-body tracking error against the reference model and Φ the regressor,
/// both in the Bryson-scaled units of the baseline design (an error of one allowed
/// excursion is 1). The defaults are the ones `gtm compare` is run with.
#[derive(Clone, Copy, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct AdaptiveConfig {
    /// Adaptation rate Γ = γ I, 1/s.
    pub gamma: f64,
    /// OCM modification parameter ν of the `ocm` law (the `mrac` law uses ν = 0).
    pub nu: f64,
    /// Projection bound: every column θ_j of Θ stays in the ball ‖θ_j‖ ≤ theta_max.
    pub theta_max: f64,
    /// Corner frequency of the second-order low-pass through which the tracking error and
    /// the regressor pass before they reach the adaptive law, Hz: below the first elastic
    /// mode, so that structural vibration does not drive the adaptation.
    pub filter_hz: f64,
}

impl Default for AdaptiveConfig {
    fn default() -> Self {
        Self { gamma: 0.25, nu: 0.5, theta_max: 1.5, filter_hz: 1.5 }
    }
}

impl AdaptiveConfig {
    /// Checks the ranges; the error names the field.
    pub fn validate(&self) -> Result<(), ConfigError> {
        positive("controller.adaptive.gamma", self.gamma, 1e6)?;
        if !(self.nu.is_finite() && (0.0..=100.0).contains(&self.nu)) {
            return Err(refuse("controller.adaptive.nu", format!("{}: must be 0 to 100", self.nu)));
        }
        positive("controller.adaptive.theta_max", self.theta_max, 1e3)?;
        positive("controller.adaptive.filter_hz", self.filter_hz, 100.0)
    }
}

/// `[controller]`: which law, on which design model.
#[derive(Clone, Copy, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct ControllerRuntime {
    /// The law.
    pub law: Law,
    /// Elastic modes of the reduced design model.
    pub reduced_modes: usize,
    /// How long to wait at start for a reference profile before holding trim, s.
    pub reference_wait_s: f64,
    /// The adaptive augmentation (laws `mrac` and `ocm`).
    pub adaptive: AdaptiveConfig,
}

impl Default for ControllerRuntime {
    fn default() -> Self {
        Self {
            law: Law::Baseline,
            reduced_modes: 2,
            reference_wait_s: 0.0,
            adaptive: AdaptiveConfig::default(),
        }
    }
}

impl ControllerRuntime {
    /// Checks the ranges; the error names the field.
    pub fn validate(&self) -> Result<(), ConfigError> {
        if !(1..=8).contains(&self.reduced_modes) {
            return Err(refuse(
                "controller.reduced_modes",
                format!("{}: must be 1 to 8", self.reduced_modes),
            ));
        }
        if !(self.reference_wait_s.is_finite() && (0.0..=60.0).contains(&self.reference_wait_s)) {
            let reason = format!("{}: must be 0 to 60", self.reference_wait_s);
            return Err(refuse("controller.reference_wait_s", reason));
        }
        self.adaptive.validate()
    }
}
