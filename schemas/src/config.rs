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
}

impl Law {
    /// The code carried in [`crate::wire::ControllerStatus::law`].
    pub fn code(self) -> u32 {
        match self {
            Self::Baseline => 1,
        }
    }

    /// Lower-case name.
    pub fn name(self) -> &'static str {
        match self {
            Self::Baseline => "baseline",
        }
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
}

impl Default for ControllerRuntime {
    fn default() -> Self {
        Self { law: Law::Baseline, reduced_modes: 2, reference_wait_s: 0.0 }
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
        Ok(())
    }
}
