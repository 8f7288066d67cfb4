//! The live parameters a ground station reads and sets through MAVLink's parameter protocol
//! (docs/runtime.md §10): their names, who applies each, their ranges and their values at the
//! start of a flight, taken from the scenario's sections.
//!
//! The bridge holds the table. A set it accepts is published on `gtm/parameters` as a
//! [`crate::wire::ParameterTable`] (every value, and which ones a ground station has set);
//! the controller applies the adaptive law's, the plant the FAILSAFE ones, the bridge its
//! own (setpoint limits, telemetry rates). Nothing restarts.

use crate::check::SETPOINT_LIMITS;
use crate::config::{FailsafeHold, ProcessSections};

/// Who applies a parameter.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Owner {
    /// The controller in authority (and every controller that starts later).
    Controller,
    /// The plant.
    Plant,
    /// The MAVLink bridge itself.
    Bridge,
}

/// One parameter.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Parameter {
    /// MAVLink parameter id (at most 16 characters).
    pub name: &'static str,
    /// Who applies it.
    pub owner: Owner,
    /// Smallest value.
    pub min: f64,
    /// Largest value.
    pub max: f64,
    /// Whether `min` itself is excluded (a rate, a bound that must be positive).
    pub above_min: bool,
    /// A whole number (sent as MAV_PARAM_TYPE_UINT8, its value cast to a float).
    pub integer: bool,
    /// Unit and meaning.
    pub description: &'static str,
}

const fn real(name: &'static str, owner: Owner, min: f64, max: f64, description: &'static str) -> Parameter {
    Parameter { name, owner, min, max, above_min: false, integer: false, description }
}

const fn positive(name: &'static str, owner: Owner, max: f64, description: &'static str) -> Parameter {
    Parameter { name, owner, min: 0.0, max, above_min: true, integer: false, description }
}

/// The adaptation rate Γ = γ I.
pub const ADAPT_GAMMA: usize = 0;
/// The OCM modification ν.
pub const ADAPT_NU: usize = 1;
/// The projection bound of Θ's columns.
pub const ADAPT_BOUND: usize = 2;
/// The adaptive law's input filter.
pub const ADAPT_FILT_HZ: usize = 3;
/// The control law in authority, by its code ([`crate::config::Law::code`]).
pub const CTRL_LAW: usize = 4;
/// The plant's FAILSAFE timeout.
pub const FS_TIMEOUT: usize = 5;
/// What the plant holds in FAILSAFE.
pub const FS_HOLD: usize = 6;
/// The first setpoint limit (θ min, θ max, |φ| max, airspeed min and max, altitude min and
/// max follow).
pub const SP_THETA_MIN: usize = 7;
/// The heartbeat's rate.
pub const SR_HEARTBEAT: usize = 14;
/// The first decimated stream's rate (in `BridgeRates::streams` order).
pub const SR_STREAMS: usize = 15;

/// Every parameter, in index order (the protocol's `param_index`).
pub const TABLE: [Parameter; 24] = [
    positive("ADAPT_GAMMA", Owner::Controller, 1e6, "adaptation rate Γ = γ I, 1/s"),
    real("ADAPT_NU", Owner::Controller, 0.0, 100.0, "OCM modification ν (the mrac law runs with 0)"),
    positive("ADAPT_BOUND", Owner::Controller, 1e3, "projection bound of each column of Θ"),
    positive("ADAPT_FILT_HZ", Owner::Controller, 100.0, "corner of the adaptive law's input filter, Hz"),
    Parameter {
        name: "CTRL_LAW",
        owner: Owner::Controller,
        min: 1.0,
        max: 3.0,
        above_min: false,
        integer: true,
        description: "control law 1: baseline, 2: mrac, 3: ocm; a change starts a controller \
                      with that law, which takes over bumpless as with gtm swap",
    },
    positive("FS_TIMEOUT", Owner::Plant, 10.0, "FAILSAFE after this long without a valid command, s"),
    Parameter {
        name: "FS_HOLD",
        owner: Owner::Plant,
        min: 0.0,
        max: 1.0,
        above_min: false,
        integer: true,
        description: "FAILSAFE holds 0: the trim controls, 1: the last valid command",
    },
    real(
        "SP_THETA_MIN",
        Owner::Bridge,
        SETPOINT_LIMITS[0].1,
        SETPOINT_LIMITS[0].2,
        "lowest pitch setpoint, rad",
    ),
    real(
        "SP_THETA_MAX",
        Owner::Bridge,
        SETPOINT_LIMITS[0].1,
        SETPOINT_LIMITS[0].2,
        "highest pitch setpoint, rad",
    ),
    real("SP_PHI_MAX", Owner::Bridge, 0.0, SETPOINT_LIMITS[1].2, "largest bank setpoint either way, rad"),
    real(
        "SP_SPEED_MIN",
        Owner::Bridge,
        SETPOINT_LIMITS[2].1,
        SETPOINT_LIMITS[2].2,
        "lowest airspeed setpoint, m/s",
    ),
    real(
        "SP_SPEED_MAX",
        Owner::Bridge,
        SETPOINT_LIMITS[2].1,
        SETPOINT_LIMITS[2].2,
        "highest airspeed setpoint, m/s",
    ),
    real(
        "SP_ALT_MIN",
        Owner::Bridge,
        SETPOINT_LIMITS[3].1,
        SETPOINT_LIMITS[3].2,
        "lowest altitude setpoint, m",
    ),
    real(
        "SP_ALT_MAX",
        Owner::Bridge,
        SETPOINT_LIMITS[3].1,
        SETPOINT_LIMITS[3].2,
        "highest altitude setpoint, m",
    ),
    real(
        "SR_HEARTBEAT",
        Owner::Bridge,
        crate::config::MIN_HEARTBEAT_HZ,
        10.0,
        "HEARTBEAT rate, Hz of wall-clock time",
    ),
    real("SR_SYS_STATUS", Owner::Bridge, 0.0, 1000.0, "SYS_STATUS rate, Hz (0: off)"),
    real("SR_ATTITUDE", Owner::Bridge, 0.0, 1000.0, "ATTITUDE rate, Hz (0: off)"),
    real("SR_GLOBAL_POS", Owner::Bridge, 0.0, 1000.0, "GLOBAL_POSITION_INT rate, Hz (0: off)"),
    real("SR_VFR_HUD", Owner::Bridge, 0.0, 1000.0, "VFR_HUD rate, Hz (0: off)"),
    real("SR_SERVO_OUT", Owner::Bridge, 0.0, 1000.0, "SERVO_OUTPUT_RAW rate, Hz (0: off)"),
    real("SR_NAMED_VALUE", Owner::Bridge, 0.0, 1000.0, "NAMED_VALUE_FLOAT rate, Hz (0: off)"),
    real("SR_GPS_RAW", Owner::Bridge, 0.0, 1000.0, "GPS_RAW_INT rate, Hz (0: off)"),
    real("SR_EXT_STATE", Owner::Bridge, 0.0, 1000.0, "EXTENDED_SYS_STATE rate, Hz (0: off)"),
    real("SR_HOME", Owner::Bridge, 0.0, 1000.0, "HOME_POSITION rate, Hz (0: off)"),
];

/// The index of the parameter named `name`.
pub fn index_of(name: &str) -> Option<usize> {
    TABLE.iter().position(|p| p.name == name)
}

impl Parameter {
    /// Checks `value` against the range (and wholeness); the error says why.
    pub fn check(&self, value: f64) -> Result<(), String> {
        let low = if self.above_min { value > self.min } else { value >= self.min };
        if !(value.is_finite() && low && value <= self.max) {
            let open = if self.above_min { "(" } else { "[" };
            return Err(format!("{}: {value} outside {open}{}, {}]", self.name, self.min, self.max));
        }
        if self.integer && value.fract() != 0.0 {
            return Err(format!("{}: {value} is not a whole number", self.name));
        }
        Ok(())
    }
}

/// The values at the start of a flight: those the scenario's sections configure.
pub fn initial_values(sections: &ProcessSections) -> [f64; TABLE.len()] {
    let a = &sections.controller.adaptive;
    let p = &sections.plant;
    let rates = &sections.bridge.rates;
    let hold = match p.failsafe_hold {
        FailsafeHold::Trim => 0.0,
        FailsafeHold::Last => 1.0,
    };
    let mut values = [0.0; TABLE.len()];
    values[..SP_THETA_MIN].copy_from_slice(&[
        a.gamma,
        a.nu,
        a.theta_max,
        a.filter_hz,
        f64::from(sections.controller.law.code()),
        p.failsafe_timeout_s,
        hold,
    ]);
    let [theta, phi, speed, altitude] = SETPOINT_LIMITS;
    values[SP_THETA_MIN..SR_HEARTBEAT]
        .copy_from_slice(&[theta.1, theta.2, phi.2, speed.1, speed.2, altitude.1, altitude.2]);
    values[SR_HEARTBEAT] = rates.heartbeat_hz;
    for (k, (_, rate)) in rates.streams().into_iter().enumerate() {
        values[SR_STREAMS + k] = rate;
    }
    values
}

/// Checks a whole table of values: each in its range, and each setpoint limit's minimum
/// below its maximum.
pub fn check_values(values: &[f64]) -> Result<(), String> {
    if values.len() != TABLE.len() {
        return Err(format!("{} values for {} parameters", values.len(), TABLE.len()));
    }
    for (p, v) in TABLE.iter().zip(values) {
        p.check(*v)?;
    }
    for (low, high) in [
        (SP_THETA_MIN, SP_THETA_MIN + 1),
        (SP_THETA_MIN + 3, SP_THETA_MIN + 4),
        (SP_THETA_MIN + 5, SP_THETA_MIN + 6),
    ] {
        if values[low] >= values[high] {
            return Err(format!(
                "{} {} is not below {} {}",
                TABLE[low].name, values[low], TABLE[high].name, values[high]
            ));
        }
    }
    Ok(())
}

/// The law a value of CTRL_LAW means (none for a value that is no law's code).
pub fn law(value: f64) -> Option<crate::config::Law> {
    crate::config::Law::ALL.into_iter().find(|l| f64::from(l.code()) == value)
}

/// The FAILSAFE hold a value of FS_HOLD means.
pub fn failsafe_hold(value: f64) -> FailsafeHold {
    if value >= 0.5 {
        FailsafeHold::Last
    } else {
        FailsafeHold::Trim
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_fit_mavlink_and_the_configured_values_are_in_range() {
        for (k, p) in TABLE.iter().enumerate() {
            assert!(p.name.len() <= 16 && p.name.is_ascii(), "{}", p.name);
            assert_eq!(index_of(p.name), Some(k));
        }
        let sections = ProcessSections::default();
        let values = initial_values(&sections);
        check_values(&values).unwrap();
        assert_eq!(values[ADAPT_GAMMA], sections.controller.adaptive.gamma);
        assert_eq!(values[SR_STREAMS + 1], sections.bridge.rates.attitude_hz);
        assert_eq!(TABLE[SR_STREAMS + 1].name, "SR_ATTITUDE");
    }

    #[test]
    fn values_out_of_range_or_crossed_limits_are_refused_with_the_name() {
        assert!(TABLE[ADAPT_GAMMA].check(0.0).unwrap_err().contains("ADAPT_GAMMA"));
        assert!(TABLE[ADAPT_GAMMA].check(f64::NAN).is_err());
        assert!(TABLE[FS_HOLD].check(0.5).unwrap_err().contains("whole"));
        assert!(TABLE[CTRL_LAW].check(4.0).is_err() && TABLE[CTRL_LAW].check(2.5).is_err());
        assert_eq!(law(3.0), Some(crate::config::Law::Ocm));
        assert_eq!(
            law(initial_values(&ProcessSections::default())[CTRL_LAW]),
            Some(crate::config::Law::Baseline)
        );
        assert!(TABLE[ADAPT_NU].check(0.0).is_ok());
        // A heartbeat so slow that its period overflows a Duration is refused.
        assert!(TABLE[SR_HEARTBEAT].check(1e-40).unwrap_err().contains("SR_HEARTBEAT"));
        let mut values = initial_values(&ProcessSections::default());
        values[SP_THETA_MIN] = values[SP_THETA_MIN + 1];
        assert!(check_values(&values).unwrap_err().contains("SP_THETA_MIN"));
        assert!(check_values(&values[1..]).is_err());
    }
}
