//! Derived outputs a user expects (docs/model.md §7): CG motion, air data, load factor, elastic
//! deflections and loads, energy.

use nalgebra::{DVector, Vector3};

use super::{force_balance, Controls, DynamicsError, Environment, RigidState, Scratch, StateLayout};
use crate::atmosphere::isa;
use crate::frames::{direction_cosines, STANDARD_GRAVITY};
use crate::model::Model;

/// Outputs at one state.
#[derive(Clone, Debug, PartialEq)]
pub struct Outputs {
    /// Body-origin position, NED, m.
    pub position_ned_m: Vector3<f64>,
    /// Altitude −Z, m.
    pub altitude_m: f64,
    /// Euler angles (φ, θ, ψ), rad.
    pub euler_rad: Vector3<f64>,
    /// Body-origin velocity in body axes (u, v, w), m/s.
    pub body_velocity_m_s: Vector3<f64>,
    /// Body rates (p, q, r), rad/s.
    pub body_rates_rad_s: Vector3<f64>,
    /// Centre of mass (deformed), NED, m.
    pub cg_position_ned_m: Vector3<f64>,
    /// Centre-of-mass velocity, NED, m/s.
    pub cg_velocity_ned_m_s: Vector3<f64>,
    /// Airspeed at the body origin, m/s.
    pub airspeed_m_s: f64,
    /// Mach number (ISA speed of sound at the current altitude).
    pub mach: f64,
    /// Angle of attack, rad.
    pub alpha_rad: f64,
    /// Sideslip, rad.
    pub beta_rad: f64,
    /// Load factor n_z = −(aerodynamic + thrust force)·z_b / (m g).
    pub load_factor: f64,
    /// Per beam: its own bending deflection at the tip along zᵢ, m.
    pub tip_deflection_m: Vec<(String, f64)>,
    /// Per beam: root bending moment EI w″(0), N m.
    pub root_bending_moment_nm: Vec<(String, f64)>,
    /// Kinetic energy ½ Vᵀ M V, J.
    pub kinetic_energy_j: f64,
    /// Strain energy ½ q_eᵀ K q_e, J.
    pub strain_energy_j: f64,
}

/// Air data and loads at one state: what the plant publishes every step, without allocation.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct FlightData {
    /// Airspeed at the body origin, m/s.
    pub airspeed_m_s: f64,
    /// Mach number (ISA speed of sound at the current altitude).
    pub mach: f64,
    /// Angle of attack, rad.
    pub alpha_rad: f64,
    /// Sideslip, rad.
    pub beta_rad: f64,
    /// Load factor n_z = −(aerodynamic + thrust force)·z_b / (m g).
    pub load_factor: f64,
    /// (Aerodynamic + thrust force) / m in body axes, m/s².
    pub specific_force_m_s2: Vector3<f64>,
}

/// Evaluates the air data and loads at state `x` with controls `u`; leaves the force balance
/// (q, q̇, loads) of that state in `scratch`.
pub fn flight_data(
    model: &Model,
    x: &DVector<f64>,
    u: &Controls,
    env: &Environment,
    t: f64,
    scratch: &mut Scratch,
) -> Result<FlightData, DynamicsError> {
    force_balance(model, x, u, env, t, scratch)?;
    Ok(air_data(model, x, &scratch.loads.force, env, t))
}

/// The air data at state `x`, and the load factor and specific force of the applied loads'
/// force resultant `force` (gravity, thrust, aerodynamics; body axes, N) — from a force balance
/// ([`flight_data`]) or from the integrator's own (`MultiRate::applied_force`).
pub fn air_data(
    model: &Model,
    x: &DVector<f64>,
    force: &Vector3<f64>,
    env: &Environment,
    t: f64,
) -> FlightData {
    let RigidState { position, euler, v, .. } = RigidState::of(&StateLayout::of(model), x);
    let c = direction_cosines(euler.x, euler.y, euler.z);
    let m = model.structure.mass.total_mass();
    let wind = env.wind.map(|w| c * w.velocity_ned(&position, t)).unwrap_or_default();
    let air = v - wind;
    let airspeed = air.norm();
    let gravity = if env.gravity { c.column(2) * (STANDARD_GRAVITY * m) } else { Vector3::zeros() };
    let specific = (force - gravity) / m;
    FlightData {
        airspeed_m_s: airspeed,
        mach: airspeed / isa(-position.z).speed_of_sound_m_s,
        alpha_rad: air.z.atan2(air.x),
        beta_rad: if airspeed > 0.0 { (air.y / airspeed).asin() } else { 0.0 },
        load_factor: -specific.z / STANDARD_GRAVITY,
        specific_force_m_s2: specific,
    }
}

/// Evaluates the outputs at state `x` with controls `u`.
pub fn outputs(
    model: &Model,
    x: &DVector<f64>,
    u: &Controls,
    env: &Environment,
    t: f64,
    scratch: &mut Scratch,
) -> Result<Outputs, DynamicsError> {
    let air = flight_data(model, x, u, env, t, scratch)?;
    let RigidState { position, euler, v, omega } = RigidState::of(&StateLayout::of(model), x);
    let c = direction_cosines(euler.x, euler.y, euler.z);
    let mass = &model.structure.mass;
    let m = mass.total_mass();
    let cg_body = mass.first_moment(&scratch.q) / m;
    let cg_velocity_body = v + omega.cross(&cg_body) + mass.s1() * &scratch.q_dot / m;
    let q = &scratch.q;
    let sensors = &model.sensors;
    Ok(Outputs {
        position_ned_m: position,
        altitude_m: -position.z,
        euler_rad: euler,
        body_velocity_m_s: v,
        body_rates_rad_s: omega,
        cg_position_ned_m: position + c.transpose() * cg_body,
        cg_velocity_ned_m_s: c.transpose() * cg_velocity_body,
        airspeed_m_s: air.airspeed_m_s,
        mach: air.mach,
        alpha_rad: air.alpha_rad,
        beta_rad: air.beta_rad,
        load_factor: air.load_factor,
        tip_deflection_m: sensors
            .iter()
            .map(|s| (s.component.clone(), s.tip_deflection_of(q.as_slice())))
            .collect(),
        root_bending_moment_nm: sensors
            .iter()
            .map(|s| (s.component.clone(), s.root_bending_moment_of(q.as_slice())))
            .collect(),
        kinetic_energy_j: 0.5 * scratch.velocity.dot(&scratch.momentum),
        strain_energy_j: 0.5 * q.dot(&(&model.structure.stiffness * q)),
    })
}
