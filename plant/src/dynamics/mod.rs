//! Equations of motion (docs/model.md §7, Eq. 35): the one right-hand side that trim,
//! linearization and the integrators all drive.
//!
//! State x = [R, Θ, q_e, v, ω, q̇_e] (2N numbers, N = 6 + N_e): inertial position R (NED, m),
//! Euler angles Θ = (φ, θ, ψ) (rad), elastic coordinates, and the generalized velocity
//! V = [v, ω, q̇_e] in body axes. With p = M(q_e) V (Eq. 14) Lagrange's equations in
//! quasi-coordinates read
//!
//!   ṗ_v = −ω × p_v + F,  ṗ_ω = −v × p_v − ω × p_ω + M_o,  ṗ_e = ∂T/∂q_e − K q_e − D q̇_e + Q_e,
//!
//! integrated in velocity form M V̇ = ṗ − Ṁ V, with Ṙ = C(Θ)ᵀ v, Θ̇ = E(Θ)⁻¹ ω, q̇_e = V_e.
//!
//! With unsteady strips (docs/model.md §17) the state ends with the aerodynamic lag states
//! λ = [λ₁; …; λ_P] (P per strip: two with Jones' approximation, four with the fitted one), λ̇
//! from the strips, and the apparent mass ρ M_a joins M.

mod loads;
mod outputs;

use std::fmt;

use nalgebra::{DMatrix, DVector, Matrix3, Vector3};

pub use loads::{BeamSensor, Engine};
pub use outputs::{air_data, flight_data, outputs, FlightData, Outputs};

use crate::aero::{add_strip_loads, strip_positions, AeroScratch, Flow, GeneralizedForce, StripMotion};
use crate::atmosphere::isa;
use crate::frames::{direction_cosines, euler_rates, STANDARD_GRAVITY};
use crate::linalg::{cholesky_in_place, cholesky_solve_in_place};
use crate::model::{Model, Support};
use crate::structure::mass::MassTerms;

/// Where each part of the state vector sits, for N_e elastic coordinates and N_λ aerodynamic
/// lag states.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct StateLayout {
    /// Number of elastic coordinates N_e.
    pub n_e: usize,
    /// Number of aerodynamic lag states N_λ = P × strips (0 with quasi-steady strips).
    pub n_lag: usize,
    /// Lag states per strip P, one per pair of the strip theory's indicial approximation.
    pub lag_poles: usize,
}

impl StateLayout {
    /// Layout of `model`'s state.
    pub fn of(model: &Model) -> Self {
        Self { n_e: model.n_e(), n_lag: model.aero.lag_states(), lag_poles: model.aero.theory.wagner().len() }
    }

    /// N = 6 + N_e generalized velocities.
    pub fn n_dof(&self) -> usize {
        6 + self.n_e
    }

    /// Length of the state vector, 2N + N_λ.
    pub fn len(&self) -> usize {
        2 * self.n_dof() + self.n_lag
    }

    /// Always false (a state has at least the rigid-body part).
    pub fn is_empty(&self) -> bool {
        false
    }

    /// Offset of R (3).
    pub const POSITION: usize = 0;
    /// Offset of Θ (3).
    pub const EULER: usize = 3;
    /// Offset of q_e (N_e).
    pub const ELASTIC: usize = 6;

    /// Offset of V = [v, ω, q̇_e].
    pub fn velocity(&self) -> usize {
        self.n_dof()
    }

    /// Offset of v (3).
    pub fn linear_velocity(&self) -> usize {
        self.n_dof()
    }

    /// Offset of ω (3).
    pub fn angular_velocity(&self) -> usize {
        self.n_dof() + 3
    }

    /// Offset of q̇_e (N_e).
    pub fn elastic_rate(&self) -> usize {
        self.n_dof() + 6
    }

    /// Number of strips with lag states (N_λ/P).
    pub fn lag_strips(&self) -> usize {
        self.n_lag.checked_div(self.lag_poles).unwrap_or(0)
    }

    /// Offset of the lag states λ = [λ₁; …; λ_P] (N_λ): strip k's λᵢ at
    /// `lag() + (i − 1) N_λ/P + k`.
    pub fn lag(&self) -> usize {
        2 * self.n_dof()
    }

    /// Names of the state variables, with units.
    pub fn names(&self) -> Vec<String> {
        let mut names: Vec<String> =
            ["X_m", "Y_m", "Z_m", "phi_rad", "theta_rad", "psi_rad"].iter().map(|s| s.to_string()).collect();
        names.extend((0..self.n_e).map(|k| format!("qe{k}")));
        names.extend(
            ["u_m_s", "v_m_s", "w_m_s", "p_rad_s", "q_rad_s", "r_rad_s"].iter().map(|s| s.to_string()),
        );
        names.extend((0..self.n_e).map(|k| format!("qe{k}_dot")));
        let strips = self.lag_strips();
        for i in 1..=self.lag_poles {
            names.extend((0..strips).map(|k| format!("lag{i}_strip{k}_rad")));
        }
        names
    }
}

/// The control inputs u = [F_e, δa, δe, δr] (docs/model.md §6).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Controls {
    /// Total thrust F_e along body x, N.
    pub thrust_n: f64,
    /// Aileron δa, rad (positive rolls right).
    pub aileron_rad: f64,
    /// Elevator δe, rad (positive trailing edge down).
    pub elevator_rad: f64,
    /// Rudder δr, rad (positive yaws left).
    pub rudder_rad: f64,
}

impl Controls {
    /// Names of the inputs, with units, in vector order.
    pub const NAMES: [&'static str; 4] = ["thrust_N", "aileron_rad", "elevator_rad", "rudder_rad"];

    /// As the vector [F_e, δa, δe, δr].
    pub fn to_array(&self) -> [f64; 4] {
        [self.thrust_n, self.aileron_rad, self.elevator_rad, self.rudder_rad]
    }

    /// From the vector [F_e, δa, δe, δr].
    pub fn from_array(u: [f64; 4]) -> Self {
        Self { thrust_n: u[0], aileron_rad: u[1], elevator_rad: u[2], rudder_rad: u[3] }
    }

    /// The surface deflections [δa, δe, δr].
    pub fn surfaces(&self) -> [f64; 3] {
        [self.aileron_rad, self.elevator_rad, self.rudder_rad]
    }
}

/// Admissible ranges of the controls: one type for the plant, the trim, the controllers and
/// the scenario's `[plant.limits]`.
pub use schemas::config::ControlLimits;

/// A wind or gust velocity field w(X, t) in inertial (NED) axes.
pub trait WindField: Send + Sync {
    /// Wind velocity at inertial position `position_ned` (m) and time `t` (s), m/s.
    fn velocity_ned(&self, position_ned: &Vector3<f64>, t: f64) -> Vector3<f64>;
}

/// How air density and the speed of sound are obtained.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Atmosphere {
    /// ISA at the current altitude −Z.
    Isa,
    /// Fixed density and speed of sound (the paper's linearization: four zero eigenvalues).
    Constant {
        /// Density, kg/m³.
        density_kg_m3: f64,
    },
}

impl Atmosphere {
    /// Density at altitude `altitude_m`.
    pub fn density(&self, altitude_m: f64) -> f64 {
        match self {
            Self::Isa => isa(altitude_m).density_kg_m3,
            Self::Constant { density_kg_m3 } => *density_kg_m3,
        }
    }
}

/// What acts on the aircraft besides its own inertia and elasticity.
#[derive(Clone, Copy)]
pub struct Environment<'a> {
    /// Air density model.
    pub atmosphere: Atmosphere,
    /// Optional wind/gust field.
    pub wind: Option<&'a dyn WindField>,
    /// Gravity on (default) or off (vacuum checks).
    pub gravity: bool,
    /// Aerodynamics on (default) or off (vacuum checks).
    pub aerodynamics: bool,
}

impl Default for Environment<'_> {
    fn default() -> Self {
        Self { atmosphere: Atmosphere::Isa, wind: None, gravity: true, aerodynamics: true }
    }
}

impl Environment<'_> {
    /// In vacuum without gravity: only inertia and elasticity.
    pub fn vacuum() -> Self {
        Self { atmosphere: Atmosphere::Isa, wind: None, gravity: false, aerodynamics: false }
    }
}

/// The right-hand side could not be evaluated.
#[derive(Clone, Debug, PartialEq)]
pub enum DynamicsError {
    /// M(q_e) lost positive definiteness (an absurd deformation) or the state holds NaN.
    SingularMass,
    /// The state vector has the wrong length.
    StateLength {
        /// Expected 2N + N_λ.
        expected: usize,
        /// Given.
        found: usize,
    },
}

impl fmt::Display for DynamicsError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::SingularMass => write!(f, "the mass matrix M(q_e) is not positive definite at this state"),
            Self::StateLength { expected, found } => {
                write!(f, "state vector has {found} entries, the model needs {expected}")
            }
        }
    }
}

impl std::error::Error for DynamicsError {}

/// Working memory of the right-hand side, sized once for a model; the evaluation itself
/// does not allocate.
#[derive(Clone, Debug)]
pub struct Scratch {
    mass: DMatrix<f64>,
    mass_terms: MassTerms,
    mass_elastic: DMatrix<f64>,
    q: DVector<f64>,
    q_dot: DVector<f64>,
    velocity: DVector<f64>,
    momentum: DVector<f64>,
    rate_term: DVector<f64>,
    /// f − ṀV = M V̇ (N): the generalized force balance.
    balance: DVector<f64>,
    /// V̇ (N).
    acceleration: DVector<f64>,
    kinetic_gradient: DVector<f64>,
    elastic_rhs: DVector<f64>,
    loads: GeneralizedForce,
    /// Air density of the last evaluation, kg/m³ (0 without aerodynamics).
    density: f64,
    aero: AeroScratch,
    strip_points: Vec<Vector3<f64>>,
    strip_wind: Vec<Vector3<f64>>,
}

impl Scratch {
    /// Buffers for `model`.
    pub fn new(model: &Model) -> Self {
        let (n, n_e) = (model.n_dof(), model.n_e());
        let strips = model.aero.len();
        Scratch {
            mass: DMatrix::zeros(n, n),
            mass_terms: MassTerms::new(n_e),
            mass_elastic: DMatrix::zeros(n_e, n_e),
            q: DVector::zeros(n_e),
            q_dot: DVector::zeros(n_e),
            velocity: DVector::zeros(n),
            momentum: DVector::zeros(n),
            rate_term: DVector::zeros(n),
            balance: DVector::zeros(n),
            acceleration: DVector::zeros(n),
            kinetic_gradient: DVector::zeros(n_e),
            elastic_rhs: DVector::zeros(n_e),
            loads: GeneralizedForce::zeros(n_e),
            density: 0.0,
            aero: AeroScratch::new(&model.aero),
            strip_points: vec![Vector3::zeros(); strips],
            strip_wind: vec![Vector3::zeros(); strips],
        }
    }

    /// The applied loads of the last evaluation (gravity, thrust, aerodynamics).
    pub fn loads(&self) -> &GeneralizedForce {
        &self.loads
    }

    /// out += α (M(q_e) − M₀) a at the q_e of the last evaluation.
    pub fn add_mass_change_times(&self, model: &Model, alpha: f64, a: &DVector<f64>, out: &mut DVector<f64>) {
        model.structure.mass.add_change_times(&self.mass_terms, alpha, a, out);
    }

    /// The strips' working vectors of the last evaluation (the unsteady strips' lag rates and
    /// three-quarter-chord angles).
    pub fn aero(&self) -> &AeroScratch {
        &self.aero
    }

    /// f − ṀV = M V̇ of the last evaluation (by [`force_balance`] or [`rhs`]): zero in steady
    /// flight (the trim equations).
    pub fn balance(&self) -> &DVector<f64> {
        &self.balance
    }
}

/// The rigid-body part of a state x.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RigidState {
    /// R, NED, m.
    pub position: Vector3<f64>,
    /// Θ = (φ, θ, ψ), rad.
    pub euler: Vector3<f64>,
    /// v, body axes, m/s.
    pub v: Vector3<f64>,
    /// ω, body axes, rad/s.
    pub omega: Vector3<f64>,
}

impl RigidState {
    /// Reads R, Θ, v and ω out of `x` (laid out by `layout`).
    pub fn of(layout: &StateLayout, x: &DVector<f64>) -> Self {
        RigidState {
            position: x.fixed_rows::<3>(StateLayout::POSITION).into_owned(),
            euler: x.fixed_rows::<3>(StateLayout::EULER).into_owned(),
            v: x.fixed_rows::<3>(layout.linear_velocity()).into_owned(),
            omega: x.fixed_rows::<3>(layout.angular_velocity()).into_owned(),
        }
    }

    /// C(Θ): inertial to body components.
    pub fn direction_cosines(&self) -> Matrix3<f64> {
        direction_cosines(self.euler.x, self.euler.y, self.euler.z)
    }
}

fn unpack(model: &Model, x: &DVector<f64>, scratch: &mut Scratch) -> Result<RigidState, DynamicsError> {
    let layout = StateLayout::of(model);
    if x.len() != layout.len() {
        return Err(DynamicsError::StateLength { expected: layout.len(), found: x.len() });
    }
    scratch.q.copy_from(&x.rows(StateLayout::ELASTIC, layout.n_e));
    scratch.q_dot.copy_from(&x.rows(layout.elastic_rate(), layout.n_e));
    scratch.velocity.copy_from(&x.rows(layout.velocity(), layout.n_dof()));
    Ok(RigidState::of(&layout, x))
}

/// Gravity (Eq. 34), thrust and aerodynamics (Eqs. 27–33) as generalized forces, into
/// `scratch.loads`. Gravity needs no loop over points: Σ m g_b = m g_b,
/// Σ m p × g_b = c(q_e) × g_b, Σ m Pᵀ g_b = S₁ᵀ g_b with g_b = g C(Θ) e_Z.
fn applied_loads(
    model: &Model,
    x: &DVector<f64>,
    s: &RigidState,
    u: &Controls,
    env: &Environment,
    t: f64,
    scratch: &mut Scratch,
) {
    let loads = &mut scratch.loads;
    loads.clear();
    scratch.density = 0.0;
    let c = s.direction_cosines();
    let mass = &model.structure.mass;
    if env.gravity {
        let g_body = c.column(2) * STANDARD_GRAVITY;
        loads.force += g_body * mass.total_mass();
        loads.moment += mass.first_moment(&scratch.q).cross(&g_body);
        loads.elastic.gemv_tr(1.0, mass.s1(), &g_body, 1.0);
    }
    for engine in &model.engines {
        engine.add_thrust(u.thrust_n, &scratch.q, loads);
    }
    if !env.aerodynamics || model.aero.is_empty() {
        scratch.aero.clear_lag_rate();
        return;
    }
    let wind_origin = env.wind.map(|w| c * w.velocity_ned(&s.position, t)).unwrap_or_default();
    let airspeed = (s.v - wind_origin).norm();
    let wind_body = match env.wind {
        Some(field) => {
            strip_positions(&model.aero, &scratch.q, &mut scratch.aero, &mut scratch.strip_points);
            for (w, p) in scratch.strip_wind.iter_mut().zip(&scratch.strip_points) {
                *w = c * field.velocity_ned(&(s.position + c.transpose() * p), t);
            }
            Some(scratch.strip_wind.as_slice())
        }
        None => None,
    };
    scratch.density = env.atmosphere.density(-s.position.z);
    let flow = Flow { density_kg_m3: scratch.density, wind_body, airspeed_m_s: airspeed };
    let lag = &x.as_slice()[StateLayout::of(model).lag()..];
    let motion = StripMotion { q: &scratch.q, q_dot: &scratch.q_dot, v: &s.v, omega: &s.omega, lag };
    add_strip_loads(&model.aero, &motion, &flow, &u.surfaces(), &mut scratch.aero, loads);
}

/// The generalized force balance f − ṀV (= M V̇) at state `x`, into `scratch.balance`:
/// f = [−ω × p_v + F, −v × p_v − ω × p_ω + M_o, ∂T/∂q_e − K q_e − D q̇_e + Q_e].
/// Leaves the products of M(q_e)'s varying parts in the scratch (M itself is never formed).
pub fn force_balance(
    model: &Model,
    x: &DVector<f64>,
    u: &Controls,
    env: &Environment,
    t: f64,
    scratch: &mut Scratch,
) -> Result<(), DynamicsError> {
    let s = unpack(model, x, scratch)?;
    applied_loads(model, x, &s, u, env, t, scratch);
    let mass = &model.structure.mass;
    mass.terms_into(&scratch.q, &scratch.q_dot, &mut scratch.mass_terms);
    mass.times(&scratch.mass_terms, &scratch.velocity, &mut scratch.momentum);
    let p_v = scratch.momentum.fixed_rows::<3>(0).into_owned();
    let p_w = scratch.momentum.fixed_rows::<3>(3).into_owned();
    let loads = &scratch.loads;
    let f_v = -s.omega.cross(&p_v) + loads.force;
    let f_w = -s.v.cross(&p_v) - s.omega.cross(&p_w) + loads.moment;
    mass.kinetic_gradient(&scratch.mass_terms, &s.v, &s.omega, &mut scratch.kinetic_gradient);
    mass.rate_times_velocity(&scratch.mass_terms, &s.v, &s.omega, &mut scratch.rate_term);
    let n_e = model.n_e();
    let balance = &mut scratch.balance;
    balance.fixed_rows_mut::<3>(0).copy_from(&f_v);
    balance.fixed_rows_mut::<3>(3).copy_from(&f_w);
    let mut elastic = balance.rows_mut(6, n_e);
    elastic.copy_from(&scratch.kinetic_gradient);
    elastic += &loads.elastic;
    if let Some(d) = &model.damping {
        elastic.gemv(-1.0, d, &scratch.q_dot, 1.0);
    }
    model.structure.stiffness_sparse.gemv_add(
        -1.0,
        scratch.q.as_slice(),
        &mut balance.as_mut_slice()[6..6 + n_e],
    );
    *balance -= &scratch.rate_term;
    Ok(())
}

/// Sets the lag states of `x` to their steady values at its motion, every λᵢ = α_¾ of its strip
/// (docs/model.md §17): the aerodynamic states of a trim, or of a state held steady. Nothing to
/// do for quasi-steady strips.
pub fn settle_lag_states(
    model: &Model,
    x: &mut DVector<f64>,
    u: &Controls,
    env: &Environment,
    scratch: &mut Scratch,
) -> Result<(), DynamicsError> {
    let layout = StateLayout::of(model);
    if layout.n_lag == 0 || !env.aerodynamics {
        return Ok(());
    }
    force_balance(model, x, u, env, 0.0, scratch)?;
    let strips = layout.lag_strips();
    let alpha = scratch.aero.three_quarter_alpha();
    for i in 0..layout.lag_poles {
        x.rows_mut(layout.lag() + i * strips, strips).copy_from(alpha);
    }
    Ok(())
}

/// ẋ = g(x, u, t): the equations of motion of docs/model.md §7 (Eq. 35).
pub fn rhs(
    model: &Model,
    x: &DVector<f64>,
    u: &Controls,
    env: &Environment,
    t: f64,
    scratch: &mut Scratch,
    x_dot: &mut DVector<f64>,
) -> Result<(), DynamicsError> {
    force_balance(model, x, u, env, t, scratch)?;
    model.structure.mass.assemble_into(&scratch.mass_terms, &mut scratch.mass);
    let layout = StateLayout::of(model);
    let n_e = layout.n_e;
    x_dot.fill(0.0);
    x_dot.rows_mut(StateLayout::ELASTIC, n_e).copy_from(&scratch.q_dot);
    if layout.n_lag > 0 {
        // M + ρ M_a (docs/model.md §17, Eq. U6) and λ̇ (Eq. U2).
        let density = scratch.density;
        scratch.mass.zip_apply(&model.aero.added_mass_per_density, |m, a| *m += density * a);
        x_dot.rows_mut(layout.lag(), layout.n_lag).copy_from(scratch.aero.lag_rate());
    }
    if model.options.support == Support::Clamped {
        scratch.mass_elastic.copy_from(&scratch.mass.view((6, 6), (n_e, n_e)));
        scratch.elastic_rhs.copy_from(&scratch.balance.rows(6, n_e));
        if !cholesky_in_place(&mut scratch.mass_elastic) {
            return Err(DynamicsError::SingularMass);
        }
        cholesky_solve_in_place(&scratch.mass_elastic, &mut scratch.elastic_rhs);
        x_dot.rows_mut(layout.elastic_rate(), n_e).copy_from(&scratch.elastic_rhs);
        return Ok(());
    }
    if !cholesky_in_place(&mut scratch.mass) {
        return Err(DynamicsError::SingularMass);
    }
    scratch.acceleration.copy_from(&scratch.balance);
    cholesky_solve_in_place(&scratch.mass, &mut scratch.acceleration);
    x_dot.rows_mut(layout.velocity(), layout.n_dof()).copy_from(&scratch.acceleration);
    let s = RigidState::of(&layout, x);
    x_dot.fixed_rows_mut::<3>(StateLayout::POSITION).copy_from(&(s.direction_cosines().transpose() * s.v));
    x_dot.fixed_rows_mut::<3>(StateLayout::EULER).copy_from(&euler_rates(s.euler.x, s.euler.y, &s.omega));
    Ok(())
}
