//! Checks a receiver runs on every sample before using it: a sample that fails is counted and
//! dropped, never integrated or acted on.

use std::fmt;

use crate::wire::{
    PlantState, ReferenceProfile, SetpointPoint, MAX_BEAMS, MAX_ELASTIC, MAX_MODES, MAX_SETPOINTS,
};

/// Why a sample was refused: the field and the reason.
#[derive(Clone, Debug, PartialEq)]
pub struct SampleError {
    /// Field concerned.
    pub field: &'static str,
    /// Reason.
    pub reason: String,
}

impl fmt::Display for SampleError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "field '{}': {}", self.field, self.reason)
    }
}

impl std::error::Error for SampleError {}

fn refuse(field: &'static str, reason: impl Into<String>) -> SampleError {
    SampleError { field, reason: reason.into() }
}

fn finite(field: &'static str, values: &[f64]) -> Result<(), SampleError> {
    match values.iter().position(|v| !v.is_finite()) {
        Some(k) => Err(refuse(field, format!("element {k} is {}", values[k]))),
        None => Ok(()),
    }
}

fn count(field: &'static str, n: u32, capacity: usize) -> Result<usize, SampleError> {
    let n = n as usize;
    if n > capacity {
        return Err(refuse(field, format!("{n} exceeds the capacity {capacity}")));
    }
    Ok(n)
}

impl PlantState {
    /// Counts within capacity, a sequence number, and every used value finite.
    pub fn check(&self) -> Result<(), SampleError> {
        if self.header.sequence == 0 {
            return Err(refuse("header.sequence", "zero (sequences count from 1)"));
        }
        finite("header.sim_time_s", &[self.header.sim_time_s])?;
        let n_e = count("n_elastic", self.n_elastic, MAX_ELASTIC)?;
        let n_m = count("n_modes", self.n_modes, MAX_MODES)?;
        let n_b = count("n_beams", self.n_beams, MAX_BEAMS)?;
        finite("position_ned_m", &self.position_ned_m)?;
        finite("euler_rad", &self.euler_rad)?;
        finite("body_velocity_m_s", &self.body_velocity_m_s)?;
        finite("body_rates_rad_s", &self.body_rates_rad_s)?;
        finite("specific_force_m_s2", &self.specific_force_m_s2)?;
        let air =
            [self.airspeed_m_s, self.alpha_rad, self.beta_rad, self.mach, self.altitude_m, self.load_factor];
        finite("air data", &air)?;
        finite("applied_controls", &self.applied_controls)?;
        finite("tip_deflection_m", &self.tip_deflection_m[..n_b])?;
        finite("root_bending_moment_nm", &self.root_bending_moment_nm[..n_b])?;
        finite("modal_amplitude", &self.modal_amplitude[..n_m])?;
        finite("modal_rate", &self.modal_rate[..n_m])?;
        finite("elastic", &self.elastic[..n_e])?;
        finite("elastic_rate", &self.elastic_rate[..n_e])
    }
}

/// The four tracked quantities of a setpoint.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Setpoint {
    /// Pitch attitude θ, rad.
    pub theta_rad: f64,
    /// Bank angle φ, rad.
    pub phi_rad: f64,
    /// Airspeed, m/s.
    pub airspeed_m_s: f64,
    /// Altitude, m.
    pub altitude_m: f64,
}

impl Setpoint {
    fn of(p: &SetpointPoint) -> Self {
        Self {
            theta_rad: p.theta_rad,
            phi_rad: p.phi_rad,
            airspeed_m_s: p.airspeed_m_s,
            altitude_m: p.altitude_m,
        }
    }

    fn blend(a: &Self, b: &Self, s: f64) -> Self {
        let mix = |x: f64, y: f64| x + (y - x) * s;
        Self {
            theta_rad: mix(a.theta_rad, b.theta_rad),
            phi_rad: mix(a.phi_rad, b.phi_rad),
            airspeed_m_s: mix(a.airspeed_m_s, b.airspeed_m_s),
            altitude_m: mix(a.altitude_m, b.altitude_m),
        }
    }
}

/// Limits on a setpoint: |θ| ≤ 30°, |φ| ≤ 60°, 50…350 m/s, −500…15 000 m.
pub const SETPOINT_LIMITS: [(&str, f64, f64); 4] = [
    ("theta_rad", -std::f64::consts::FRAC_PI_6, std::f64::consts::FRAC_PI_6),
    ("phi_rad", -std::f64::consts::FRAC_PI_3, std::f64::consts::FRAC_PI_3),
    ("airspeed_m_s", 50.0, 350.0),
    ("altitude_m", -500.0, 15_000.0),
];

impl crate::wire::ParameterTable {
    /// The table's length is the parameters', every value in its range, the set mask within
    /// the table, the changed index a set one.
    pub fn check(&self) -> Result<(), SampleError> {
        let n = crate::parameters::TABLE.len();
        if self.count as usize != n {
            return Err(refuse("count", format!("{} parameters, this build has {n}", self.count)));
        }
        if self.set_mask >> n != 0 || !self.is_set(self.changed as usize) {
            return Err(refuse("set_mask", format!("{:#x} with changed = {}", self.set_mask, self.changed)));
        }
        crate::parameters::check_values(self.used()).map_err(|e| refuse("values", e))
    }
}

impl ReferenceProfile {
    /// The points in use.
    pub fn used(&self) -> &[SetpointPoint] {
        &self.points[..(self.n_points as usize).min(MAX_SETPOINTS)]
    }

    /// 1…32 points, finite, times non-decreasing, ramps non-negative, setpoints in range.
    pub fn check(&self) -> Result<(), SampleError> {
        let n = count("n_points", self.n_points, MAX_SETPOINTS)?;
        if n == 0 {
            return Err(refuse("n_points", "a profile needs at least one point"));
        }
        let mut previous = f64::NEG_INFINITY;
        for p in self.used() {
            finite("points", &[p.time_s, p.ramp_s, p.theta_rad, p.phi_rad, p.airspeed_m_s, p.altitude_m])?;
            if p.time_s < previous {
                return Err(refuse("points.time_s", format!("{} s comes before {previous} s", p.time_s)));
            }
            if p.ramp_s < 0.0 {
                return Err(refuse("points.ramp_s", format!("{} s is negative", p.ramp_s)));
            }
            let values = [p.theta_rad, p.phi_rad, p.airspeed_m_s, p.altitude_m];
            for ((name, lo, hi), v) in SETPOINT_LIMITS.iter().zip(values) {
                if !(*lo..=*hi).contains(&v) {
                    return Err(refuse("points", format!("{name} = {v} outside [{lo}, {hi}]")));
                }
            }
            previous = p.time_s;
        }
        Ok(())
    }

    /// The setpoint at simulation time `t` (the first point's values before it starts);
    /// `None` for an empty profile.
    pub fn at(&self, t: f64) -> Option<Setpoint> {
        let points = self.used();
        let mut current = Setpoint::of(points.first()?);
        for p in &points[1..] {
            if t < p.time_s {
                break;
            }
            let target = Setpoint::of(p);
            let s = if p.ramp_s > 0.0 { ((t - p.time_s) / p.ramp_s).min(1.0) } else { 1.0 };
            current = Setpoint::blend(&current, &target, s);
        }
        Some(current)
    }
}
