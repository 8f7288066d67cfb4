//! Trim in steady level flight (docs/model.md §10, Eqs. 52–63).
//!
//! At Mach M and altitude h: v = V_X [cos θ, 0, sin θ], ω = 0, q̇_e = 0, δa = δr = 0. The
//! unknowns θ, F_e, δe and q_e make F_x = F_z = M_y = 0 and K q_e = Q_e (Eq. 63) hold; F_y,
//! M_x and M_z vanish by symmetry. Newton's method with a central-difference Jacobian and a
//! backtracking line search; the same code trims the full and the reduced model.

use std::fmt;

use nalgebra::{DMatrix, DVector};

use crate::atmosphere::isa;
use crate::dynamics::{
    force_balance, settle_lag_states, Atmosphere, ControlLimits, Controls, DynamicsError, Environment,
    Scratch, StateLayout,
};
use crate::frames::STANDARD_GRAVITY;
use crate::linalg::central_difference;
use crate::model::{Model, Support};

/// What to trim for.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TrimRequest {
    /// Flight Mach number.
    pub mach: f64,
    /// Altitude, m.
    pub altitude_m: f64,
    /// Density model (the trim itself is the same; it fixes ρ and a).
    pub atmosphere: Atmosphere,
    /// Control ranges the trim must respect.
    pub limits: ControlLimits,
    /// Convergence: scaled residual (forces / weight, moments / (weight · 1 m)).
    pub tolerance: f64,
    /// Newton iterations at most.
    pub max_iterations: usize,
}

impl Default for TrimRequest {
    fn default() -> Self {
        Self {
            mach: 0.8,
            altitude_m: 9144.0,
            atmosphere: Atmosphere::Isa,
            limits: ControlLimits::default(),
            tolerance: 1e-12,
            max_iterations: 40,
        }
    }
}

/// A trimmed flight condition.
#[derive(Clone, Debug)]
pub struct Trim {
    /// Pitch attitude θ = angle of attack in level flight, rad.
    pub theta_rad: f64,
    /// Trim controls (δa = δr = 0).
    pub controls: Controls,
    /// Elastic coordinates in the model's basis.
    pub q_e: DVector<f64>,
    /// The full state x at trim.
    pub state: DVector<f64>,
    /// True airspeed V_X, m/s.
    pub airspeed_m_s: f64,
    /// Weight m g, N.
    pub weight_n: f64,
    /// Max-norm of the generalized force balance at the solution (N, N m), all N equations.
    pub residual: f64,
    /// Newton iterations used.
    pub iterations: usize,
}

/// Why a trim failed.
#[derive(Clone, Debug, PartialEq)]
pub enum TrimError {
    /// The request is not meaningful.
    Request {
        /// Field.
        field: &'static str,
        /// Why.
        reason: String,
    },
    /// Newton's method did not converge.
    NotConverged {
        /// Iterations run.
        iterations: usize,
        /// Scaled residual reached.
        residual: f64,
    },
    /// The equilibrium needs a control outside its range.
    OutsideLimits {
        /// Control name.
        control: &'static str,
        /// Value needed.
        value: f64,
        /// The admissible range.
        range: [f64; 2],
    },
    /// The model could not be evaluated.
    Dynamics(DynamicsError),
}

impl fmt::Display for TrimError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Request { field, reason } => write!(f, "trim request '{field}': {reason}"),
            Self::NotConverged { iterations, residual } => write!(
                f,
                "trim did not converge in {iterations} Newton iterations (scaled residual {residual:.3e})"
            ),
            Self::OutsideLimits { control, value, range } => write!(
                f,
                "no trim within the control limits: {control} = {value:.6} needed, range [{}, {}]",
                range[0], range[1]
            ),
            Self::Dynamics(e) => write!(f, "trim: {e}"),
        }
    }
}

impl std::error::Error for TrimError {}

impl From<DynamicsError> for TrimError {
    fn from(e: DynamicsError) -> Self {
        Self::Dynamics(e)
    }
}

/// Reference length of the moment equations' scaling, m.
const MOMENT_SCALE_M: f64 = 1.0;

/// The level-flight state for unknowns z = [θ, F_e, δe, q_e].
struct LevelFlight<'m> {
    model: &'m Model,
    layout: StateLayout,
    airspeed: f64,
    altitude_m: f64,
}

impl LevelFlight<'_> {
    /// The state and controls of unknowns z, unsteady strips' lag states at their steady values.
    fn steady_state(
        &self,
        z: &DVector<f64>,
        env: &Environment,
        scratch: &mut Scratch,
    ) -> Result<(DVector<f64>, Controls), DynamicsError> {
        let (mut x, u) = self.state(z);
        settle_lag_states(self.model, &mut x, &u, env, scratch)?;
        Ok((x, u))
    }

    fn state(&self, z: &DVector<f64>) -> (DVector<f64>, Controls) {
        let theta = z[0];
        let mut x = DVector::zeros(self.layout.len());
        x[StateLayout::POSITION + 2] = -self.altitude_m;
        x[StateLayout::EULER + 1] = theta;
        x.rows_mut(StateLayout::ELASTIC, self.layout.n_e).copy_from(&z.rows(3, self.layout.n_e));
        let v = self.layout.linear_velocity();
        x[v] = self.airspeed * theta.cos();
        x[v + 2] = self.airspeed * theta.sin();
        let u = Controls { thrust_n: z[1], elevator_rad: z[2], ..Controls::default() };
        (x, u)
    }

    /// The square residual [F_x, F_z, M_y, f_e], scaled.
    fn residual(
        &self,
        z: &DVector<f64>,
        env: &Environment,
        scratch: &mut Scratch,
        weight: f64,
    ) -> Result<DVector<f64>, DynamicsError> {
        let (x, u) = self.steady_state(z, env, scratch)?;
        force_balance(self.model, &x, &u, env, 0.0, scratch)?;
        let b = scratch.balance();
        let n_e = self.layout.n_e;
        let mut r = DVector::zeros(3 + n_e);
        r[0] = b[0] / weight;
        r[1] = b[2] / weight;
        r[2] = b[4] / (weight * MOMENT_SCALE_M);
        for k in 0..n_e {
            r[3 + k] = b[6 + k] / weight;
        }
        Ok(r)
    }
}

/// Trims `model` in steady level flight.
pub fn trim_level_flight(model: &Model, request: &TrimRequest) -> Result<Trim, TrimError> {
    check_request(model, request)?;
    let air = isa(request.altitude_m);
    let flight = LevelFlight {
        model,
        layout: StateLayout::of(model),
        airspeed: request.mach * air.speed_of_sound_m_s,
        altitude_m: request.altitude_m,
    };
    let env = Environment { atmosphere: request.atmosphere, ..Environment::default() };
    let mut scratch = Scratch::new(model);
    let weight = model.structure.mass.total_mass() * STANDARD_GRAVITY;
    let n_e = model.n_e();
    let mut z = DVector::zeros(3 + n_e);
    z[0] = 0.05;
    z[1] = 0.05 * weight;
    let mut r = flight.residual(&z, &env, &mut scratch, weight)?;
    let mut iterations = 0;
    while r.amax() > request.tolerance {
        if iterations == request.max_iterations {
            return Err(TrimError::NotConverged { iterations, residual: r.amax() });
        }
        iterations += 1;
        let jacobian = residual_jacobian(&flight, &z, &env, &mut scratch, weight)?;
        let step =
            jacobian.lu().solve(&(-&r)).ok_or(TrimError::NotConverged { iterations, residual: r.amax() })?;
        let (next_z, next_r) = line_search(&flight, &z, &step, &r, &env, &mut scratch, weight)?;
        if next_r.amax() >= r.amax() {
            // No further progress: the residual is at round-off.
            break;
        }
        z = next_z;
        r = next_r;
    }
    if r.amax() > request.tolerance.max(1e-10) {
        return Err(TrimError::NotConverged { iterations, residual: r.amax() });
    }
    finish(&flight, z, iterations, weight, &env, &mut scratch, &request.limits)
}

fn check_request(model: &Model, request: &TrimRequest) -> Result<(), TrimError> {
    let bad = |field, reason: String| Err(TrimError::Request { field, reason });
    if model.options.support != Support::Free {
        return bad("model", "trim needs a free-flying model".into());
    }
    if !(request.mach.is_finite() && request.mach > 0.0 && request.mach < 1.0) {
        return bad("mach", format!("{}: must be in (0, 1) for this quasi-steady model", request.mach));
    }
    if !(request.altitude_m.is_finite() && (-1000.0..=20_000.0).contains(&request.altitude_m)) {
        return bad("altitude_m", format!("{} m: must be in [-1000, 20000]", request.altitude_m));
    }
    Ok(())
}

fn residual_jacobian(
    flight: &LevelFlight,
    z: &DVector<f64>,
    env: &Environment,
    scratch: &mut Scratch,
    weight: f64,
) -> Result<DMatrix<f64>, DynamicsError> {
    let n = z.len();
    let mut jacobian = DMatrix::zeros(n, n);
    for k in 0..n {
        let step = if k == 1 { 1e-6 * weight } else { 1e-7 };
        let column = central_difference(step, 1.0, |h| {
            let mut shifted = z.clone();
            shifted[k] += h;
            flight.residual(&shifted, env, scratch, weight)
        })?;
        jacobian.set_column(k, &column);
    }
    Ok(jacobian)
}

/// Halves the Newton step until the residual decreases (at most 30 halvings).
fn line_search(
    flight: &LevelFlight,
    z: &DVector<f64>,
    step: &DVector<f64>,
    r: &DVector<f64>,
    env: &Environment,
    scratch: &mut Scratch,
    weight: f64,
) -> Result<(DVector<f64>, DVector<f64>), DynamicsError> {
    let mut fraction = 1.0;
    loop {
        let candidate = z + step * fraction;
        let rc = flight.residual(&candidate, env, scratch, weight)?;
        if rc.norm() < r.norm() || fraction < 1e-9 {
            return Ok((candidate, rc));
        }
        fraction *= 0.5;
    }
}

fn finish(
    flight: &LevelFlight,
    z: DVector<f64>,
    iterations: usize,
    weight: f64,
    env: &Environment,
    scratch: &mut Scratch,
    limits: &ControlLimits,
) -> Result<Trim, TrimError> {
    let (state, controls) = flight.steady_state(&z, env, scratch)?;
    if let Some((control, value, range)) = limits.violation(controls.to_array()) {
        return Err(TrimError::OutsideLimits { control, value, range });
    }
    force_balance(flight.model, &state, &controls, env, 0.0, scratch)?;
    Ok(Trim {
        theta_rad: z[0],
        controls,
        q_e: z.rows(3, flight.layout.n_e).into_owned(),
        state,
        airspeed_m_s: flight.airspeed,
        weight_n: weight,
        residual: scratch.balance().amax(),
        iterations,
    })
}
