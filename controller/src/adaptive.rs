//! Model-reference adaptive augmentation of the baseline law, with Nguyen's optimal control
//! modification (Nguyen, Krishnakumar & Boskovic, AIAA 2008-7283; the adaptive flexible GTM
//! of Tuzcu & Nguyen, AIAA 2010-2622).
//!
//! # Reference model
//!
//! The baseline closed loop on the reduced design model (m = 2 elastic modes), in the
//! augmented coordinates of [`crate::baseline::ClosedLoop`], z = [δx_d; δu_f; ξ] (19 states,
//! deviations from trim), stepped exactly as the design discretized it (zero-order hold at
//! the law's rate):
//!
//! ```text
//! z_m,k+1 = Φ_a z_m,k + Γ_a u_m,k + [Γ_I d_k; 0; −Δt C δx_ref,k]
//! u_m,k   = δu_ff − K_x (δx_m − δx_ref) − K_f (δu_f,m − δu_ff) − K_ξ ξ_m
//! ```
//!
//! where (x_ref, u_ff) is the baseline's reference of the shaped setpoint in force (the same
//! target the baseline regulates the aircraft to) and d = −(A δx'_ref + B δu_ff) is what the
//! linear design model misses at that reference (gravity and turn kinematics at bank). x'_ref
//! is x_ref without the roll rate φ̇_f of the shaped bank in its p, and the altitude row of d
//! is left out: the reference's intended motions (rolling to the new bank, a pitch setpoint's
//! climb) stay motions. With Γ_I = ∫₀^Δt e^{As} ds
//! the reference is an equilibrium of the model, so that in a steady turn the reference model
//! settles where the nonlinear aircraft does and the adaptation is not driven by the
//! linearization. The reference model runs for every law, so that the baseline's tracking of
//! it can be compared with the adaptive laws'.
//!
//! # Adaptive law
//!
//! With u = u_bl − Θᵀ Φ(x) (Nguyen's sign convention, e = x_m − x),
//!
//! ```text
//! Θ̇ = −Γ Φ(x) (eᵀ P B − ν Φ(x)ᵀ Θ Bᵀ P A_m⁻¹ B)          (OCM; ν = 0: MRAC)
//! ```
//!
//! integrated by forward Euler at the law's rate and projected column by column onto the
//! ball ‖θ_j‖ ≤ θ_max. The matrices are those of the continuous closed loop of the design
//! model with the same gain, A_m = A_c − B_c K over z (the roll-off u̇_f = ω_c (u − u_f),
//! ω_c = −ln a / Δt, and the integrators ξ̇ = C δx, whose ZOH/forward-Euler images are Φ_a);
//! P solves A_mᵀ P + P A_m = −I in the Bryson-scaled coordinates z/z_max of the baseline
//! design (so an error of one allowed excursion weighs 1), and B = [B_x; 0; 0] S_u is the
//! direction in which the controls act on the airframe, scaled by the control excursions
//! (the roll-off is the adaptive loop's actuator). The symmetric part of Bᵀ P A_m⁻¹ B is
//! −½ Bᵀ A_m⁻ᵀ A_m⁻¹ B < 0, so the modification is a damping of Θ along Φ Φᵀ that vanishes
//! with the regressor, not with the error.
//!
//! The regressor is Φ = [(x_R − x_R,ref) / x_R,max; (u_R − u₀) / u_max; 1]: the rigid-body
//! states about the baseline's reference (not about trim: in a 30° turn the bank alone would be
//! 15 allowed excursions, and the effective adaptation rate Γ ‖Φ‖² with it), the baseline's own
//! command without its modal feedback, u_R = u_bl + K_η (η − η_ref) (a loss of control
//! effectiveness Λ is matched by Θᵀ Φ = (I − Λ⁻¹)(u_R − u₀)), and a bias.
//!
//! # Keeping the elastic modes out of the adaptive loop
//!
//! Two measures, both here:
//!
//! 1. *Modal isolation*: the tracking error e and the regressor hold the rigid-body states
//!    only, x_R = (φ, θ, u, v, w, p, q, r), and the baseline command in the regressor is taken
//!    without the part that feeds back the modal amplitudes and rates (K_η); the modal states
//!    of the reference model and of the aircraft never enter the adaptive law. (With the
//!    modal feedback in the regressor, an adapted gain on it re-feeds the 7 Hz modes through
//!    the filter's phase lag and destabilizes them.)
//! 2. *Filtering*: the body rates of the flexible aircraft carry the vibration of every
//!    elastic mode (the body axes are attached to the deforming fuselage), so e and Φ pass
//!    through a second-order low-pass (two first-order stages, y_k+1 = b y_k + (1 − b) x_k,
//!    b = exp(−2π f_a Δt), f_a = 1.5 Hz by default) before they reach the law: 27 dB down
//!    at the first elastic mode (6.96 Hz). The adaptive command then goes through the
//!    baseline's 3 Hz roll-off with the rest of the command.
//!
//! Θ is block-diagonal by axis: the longitudinal regressors (θ, u, w, q, the thrust and elevator
//! commands) feed only the thrust and the elevator, the lateral ones (φ, v, p, r, the aileron
//! and rudder commands) only the aileron and the rudder; the bias feeds all four. An adapted
//! cross-axis gain couples the Dutch roll to the short period, and plain MRAC drives that
//! coupling unstable in the damage cases. The adaptation of a control channel is frozen while
//! the baseline clamps that channel.

use nalgebra::{DMatrix, SMatrix, SVector};
use schemas::config::{AdaptiveConfig, Law};

use crate::baseline::{
    index, Baseline, BaselineDesign, CommandError, DesignError, Measurement, Setpoint, AUGMENTED,
    DESIGN_STATES, INPUTS, INTEGRATORS,
};
use crate::lqr::{lyap, zoh};
use plant::dynamics::{ControlLimits, Controls};

/// The rigid-body states of the tracking error and the regressor, indices into x_d:
/// φ, θ, u, v, w, p, q, r.
pub const RIGID: [usize; RIGID_STATES] =
    [index::PHI, index::THETA, index::U, index::V, index::W, index::P, index::Q, index::R];
/// The modal states of x_d: η₁, η₂, η̇₁, η̇₂.
const MODAL: [usize; 4] = [index::ETA, index::ETA + 1, index::ETA_DOT, index::ETA_DOT + 1];
/// Whether regressor i is longitudinal (`Some(true)`), lateral (`Some(false)`) or the bias.
const REGRESSOR_AXIS: [Option<bool>; REGRESSORS] = [
    Some(false), // φ
    Some(true),  // θ
    Some(true),  // u
    Some(false), // v
    Some(true),  // w
    Some(false), // p
    Some(true),  // q
    Some(false), // r
    Some(true),  // F_e command
    Some(false), // δa command
    Some(true),  // δe command
    Some(false), // δr command
    None,        // bias
];
/// Whether control j is longitudinal: F_e, δa, δe, δr.
const INPUT_LONGITUDINAL: [bool; INPUTS] = [true, false, true, false];

/// Number of rigid-body states in the adaptive loop.
pub const RIGID_STATES: usize = 8;
/// Names of the rigid-body states, with units.
pub const RIGID_NAMES: [&str; RIGID_STATES] =
    ["phi_rad", "theta_rad", "u_m_s", "v_m_s", "w_m_s", "p_rad_s", "q_rad_s", "r_rad_s"];
/// Regressor entries: the rigid states, the baseline's command, a bias.
pub const REGRESSORS: usize = RIGID_STATES + INPUTS + 1;

type Aug = SVector<f64, AUGMENTED>;
type Rigid = SVector<f64, RIGID_STATES>;
type Regressor = SVector<f64, REGRESSORS>;
/// The adaptive parameters Θ (regressors × controls).
pub type Parameters = SMatrix<f64, REGRESSORS, INPUTS>;

/// The baseline closed loop on the design model, stepped beside the aircraft (see the
/// module notes).
#[derive(Clone, Debug)]
pub struct ReferenceModel {
    phi: SMatrix<f64, AUGMENTED, AUGMENTED>,
    gamma: SMatrix<f64, AUGMENTED, INPUTS>,
    gamma_i: SMatrix<f64, DESIGN_STATES, DESIGN_STATES>,
    a: SMatrix<f64, DESIGN_STATES, DESIGN_STATES>,
    b: SMatrix<f64, DESIGN_STATES, INPUTS>,
    k: SMatrix<f64, INPUTS, AUGMENTED>,
    x0: SVector<f64, DESIGN_STATES>,
    u0: SVector<f64, INPUTS>,
    /// z_m in deviations from trim.
    z: Aug,
}

impl ReferenceModel {
    /// The reference model of `design`, at trim.
    pub fn new(design: &BaselineDesign) -> Result<Self, DesignError> {
        let cl = &design.closed_loop;
        let a = DMatrix::from_fn(DESIGN_STATES, DESIGN_STATES, |i, j| cl.a[(i, j)]);
        let (_, gamma_i) = zoh(&a, &DMatrix::identity(DESIGN_STATES, DESIGN_STATES), cl.dt_s)?;
        Ok(Self {
            phi: cl.phi,
            gamma: cl.gamma,
            gamma_i: SMatrix::from_fn(|i, j| gamma_i[(i, j)]),
            a: cl.a,
            b: cl.b,
            k: cl.k,
            x0: design.x_trim,
            u0: SVector::from(design.u_trim.to_array()),
            z: Aug::zeros(),
        })
    }

    /// Starts the model at the aircraft's design state `x` (absolute) as the design model
    /// would fly there: its roll-off at the feed-forward controls `u_ff` of the reference in
    /// force and its integrators at zero. The tracking error starts at 0, and the model does
    /// not inherit what the aircraft needs beyond the design model (a failed aircraft trims
    /// with other controls; the bumpless start puts that into the baseline's integrators, and
    /// the reference model must not fly it).
    pub fn reset(&mut self, x: &SVector<f64, DESIGN_STATES>, u_ff: &SVector<f64, INPUTS>) {
        let dx = x - self.x0;
        let du = u_ff - self.u0;
        self.z = Aug::from_fn(|i, _| match i {
            i if i < DESIGN_STATES => dx[i],
            i if i < index::XI_AIRSPEED => du[i - index::FILTER],
            _ => 0.0,
        });
    }

    /// The model's design state x_m (absolute, canonical modal signs).
    pub fn design_state(&self) -> SVector<f64, DESIGN_STATES> {
        self.x0 + self.z.fixed_rows::<DESIGN_STATES>(0)
    }

    /// One period under the baseline law towards the reference (x_ref, u_ff) (absolute) whose
    /// roll rate includes the shaped bank's rate `bank_rate` (rad/s). Allocation-free.
    pub fn step(&mut self, x_ref: &SVector<f64, DESIGN_STATES>, u_ff: &SVector<f64, INPUTS>, bank_rate: f64) {
        let dx_ref = x_ref - self.x0;
        let du_ff = u_ff - self.u0;
        let mut target = Aug::zeros();
        target.fixed_rows_mut::<DESIGN_STATES>(0).copy_from(&dx_ref);
        target.fixed_rows_mut::<INPUTS>(index::FILTER).copy_from(&du_ff);
        let u = du_ff - self.k * (self.z - target);
        let mut steady = dx_ref;
        steady[index::P] -= bank_rate;
        let mut d = -(self.a * steady + self.b * du_ff);
        d[index::Z] = 0.0;
        let forcing = self.gamma_i * d;
        let mut next = self.phi * self.z + self.gamma * u;
        for i in 0..DESIGN_STATES {
            next[i] += forcing[i];
        }
        for j in 0..INTEGRATORS {
            let row = index::XI_AIRSPEED + j;
            let c_dx: f64 = (0..DESIGN_STATES).map(|i| self.phi[(row, i)] * dx_ref[i]).sum();
            next[row] -= c_dx;
        }
        self.z = next;
    }
}

/// The fixed data of the adaptive law (see the module notes).
#[derive(Clone, Debug)]
pub struct AdaptiveDesign {
    /// The configuration it was built from (ν as given; [`Law::Mrac`] runs it with ν = 0).
    pub config: AdaptiveConfig,
    /// Modification parameter in use.
    pub nu: f64,
    /// Continuous closed loop A_m of the design model with the baseline gain (19 × 19,
    /// physical units).
    pub a_m: DMatrix<f64>,
    /// The rigid rows of P B (scaled coordinates), 8 × 4.
    pub pb: SMatrix<f64, RIGID_STATES, INPUTS>,
    /// Bᵀ P A_m⁻¹ B (scaled), 4 × 4.
    pub m: SMatrix<f64, INPUTS, INPUTS>,
    /// The baseline's gains on the modal states [η₁, η₂, η̇₁, η̇₂] (K_η).
    k_modal: SMatrix<f64, INPUTS, 4>,
    rigid_scale: Rigid,
    u_scale: SVector<f64, INPUTS>,
    u0: SVector<f64, INPUTS>,
    filter_pole: f64,
    dt_s: f64,
}

impl AdaptiveDesign {
    /// The adaptive law on `design` with `config`; ν = 0 for [`Law::Mrac`], `config.nu` for
    /// [`Law::Ocm`].
    pub fn new(design: &BaselineDesign, config: &AdaptiveConfig, law: Law) -> Result<Self, DesignError> {
        config.validate().map_err(|e| DesignError::Model { reason: format!("adaptive law: {e}") })?;
        let nu = if law == Law::Mrac { 0.0 } else { config.nu };
        let cl = &design.closed_loop;
        let (z_max, u_max) = design.weights.excursions();
        let a_m = continuous_closed_loop(design);
        let hurwitz =
            plant::linear::eigenvalues(&a_m).map_err(DesignError::Eigen)?.iter().all(|e| e.value.re < 0.0);
        if !hurwitz {
            return Err(DesignError::Singular("the continuous closed loop A_m (not Hurwitz)"));
        }
        let a_s = DMatrix::from_fn(AUGMENTED, AUGMENTED, |i, j| a_m[(i, j)] * z_max[j] / z_max[i]);
        let b_s = DMatrix::from_fn(AUGMENTED, INPUTS, |i, j| {
            if i < DESIGN_STATES {
                cl.b[(i, j)] * u_max[j] / z_max[i]
            } else {
                0.0
            }
        });
        let p = lyap(&a_s, &DMatrix::identity(AUGMENTED, AUGMENTED))?;
        let a_inv = a_s.clone().try_inverse().ok_or(DesignError::Singular("A_m"))?;
        let pb = &p * &b_s;
        let m = b_s.transpose() * &p * a_inv * &b_s;
        Ok(Self {
            config: *config,
            nu,
            a_m,
            pb: SMatrix::from_fn(|i, j| pb[(RIGID[i], j)]),
            m: SMatrix::from_fn(|i, j| m[(i, j)]),
            k_modal: SMatrix::from_fn(|i, j| cl.k[(i, MODAL[j])]),
            rigid_scale: Rigid::from_fn(|i, _| z_max[RIGID[i]]),
            u_scale: SVector::from(u_max),
            u0: SVector::from(design.u_trim.to_array()),
            filter_pole: (-2.0 * std::f64::consts::PI * config.filter_hz * cl.dt_s).exp(),
            dt_s: cl.dt_s,
        })
    }

    /// Takes `config`'s rate, modification, bound and filter corner in flight (Θ and the
    /// filter states are kept): ν = 0 for [`Law::Mrac`] as at design.
    pub fn retune(&mut self, config: &AdaptiveConfig, law: Law) -> Result<(), DesignError> {
        config.validate().map_err(|e| DesignError::Model { reason: format!("adaptive law: {e}") })?;
        self.config = *config;
        self.nu = if law == Law::Mrac { 0.0 } else { config.nu };
        self.filter_pole = (-2.0 * std::f64::consts::PI * config.filter_hz * self.dt_s).exp();
        Ok(())
    }

    /// The regressor Φ of the design state `x`, the reference `x_ref` and the baseline's
    /// command `u_bl` (unfiltered).
    fn regressor(
        &self,
        x: &SVector<f64, DESIGN_STATES>,
        x_ref: &SVector<f64, DESIGN_STATES>,
        u_bl: &SVector<f64, INPUTS>,
    ) -> Regressor {
        let modal = SVector::<f64, 4>::from_fn(|j, _| x[MODAL[j]] - x_ref[MODAL[j]]);
        let u_rigid = u_bl + self.k_modal * modal;
        Regressor::from_fn(|i, _| match i {
            i if i < RIGID_STATES => (x[RIGID[i]] - x_ref[RIGID[i]]) / self.rigid_scale[i],
            i if i < RIGID_STATES + INPUTS => {
                let j = i - RIGID_STATES;
                (u_rigid[j] - self.u0[j]) / self.u_scale[j]
            }
            _ => 1.0,
        })
    }
}

/// A_m = A_c − B_c K of the design model (physical units) over z = [δx_d; δu_f; ξ]:
/// ẋ_d = A δx_d + B δu_f, u̇_f = ω_c (u − u_f), ξ̇ = C δx_d, u = −K z.
fn continuous_closed_loop(design: &BaselineDesign) -> DMatrix<f64> {
    let cl = &design.closed_loop;
    let omega_c = -cl.roll_off_pole.ln() / cl.dt_s;
    let mut a_c = DMatrix::<f64>::zeros(AUGMENTED, AUGMENTED);
    for i in 0..DESIGN_STATES {
        for j in 0..DESIGN_STATES {
            a_c[(i, j)] = cl.a[(i, j)];
        }
        for j in 0..INPUTS {
            a_c[(i, index::FILTER + j)] = cl.b[(i, j)];
        }
    }
    for j in 0..INPUTS {
        a_c[(index::FILTER + j, index::FILTER + j)] = -omega_c;
    }
    for r in [index::XI_AIRSPEED, index::XI_ALTITUDE] {
        for j in 0..DESIGN_STATES {
            a_c[(r, j)] = cl.phi[(r, j)] / cl.dt_s;
        }
    }
    for i in 0..INPUTS {
        for j in 0..AUGMENTED {
            a_c[(index::FILTER + i, j)] -= omega_c * cl.k[(i, j)];
        }
    }
    a_c
}

/// The running adaptive law: Θ and the filter states.
#[derive(Clone, Debug)]
pub struct Adaptation {
    design: AdaptiveDesign,
    theta: Parameters,
    error: [Rigid; 2],
    regressor: [Regressor; 2],
    primed: bool,
}

impl Adaptation {
    /// The law at Θ = 0.
    pub fn new(design: AdaptiveDesign) -> Self {
        Self {
            design,
            theta: Parameters::zeros(),
            error: [Rigid::zeros(); 2],
            regressor: [Regressor::zeros(); 2],
            primed: false,
        }
    }

    /// The design.
    pub fn design(&self) -> &AdaptiveDesign {
        &self.design
    }

    /// Θ.
    pub fn parameters(&self) -> &Parameters {
        &self.theta
    }

    /// Θ = 0; the filters start again from the next sample.
    pub fn reset(&mut self) {
        self.theta = Parameters::zeros();
        self.primed = false;
    }

    /// The adaptive command u_ad = S_u Θᵀ Φ_f (physical units) for the aircraft's design state
    /// `x`, the reference model's `x_m`, the baseline's reference `x_ref` and command `u_bl`,
    /// then the update of Θ; channels in `frozen` keep their parameters. Allocation-free.
    pub fn step(
        &mut self,
        x: &SVector<f64, DESIGN_STATES>,
        x_m: &SVector<f64, DESIGN_STATES>,
        x_ref: &SVector<f64, DESIGN_STATES>,
        u_bl: &SVector<f64, INPUTS>,
        frozen: &[bool; INPUTS],
    ) -> SVector<f64, INPUTS> {
        let d = &self.design;
        let e = Rigid::from_fn(|i, _| (x_m[RIGID[i]] - x[RIGID[i]]) / d.rigid_scale[i]);
        let phi = d.regressor(x, x_ref, u_bl);
        if !self.primed {
            self.error = [e; 2];
            self.regressor = [phi; 2];
            self.primed = true;
        }
        let b = d.filter_pole;
        self.error[0] = self.error[0] * b + e * (1.0 - b);
        self.error[1] = self.error[1] * b + self.error[0] * (1.0 - b);
        self.regressor[0] = self.regressor[0] * b + phi * (1.0 - b);
        self.regressor[1] = self.regressor[1] * b + self.regressor[0] * (1.0 - b);
        let (e_f, phi_f) = (self.error[1], self.regressor[1]);
        let u_ad = (self.theta.transpose() * phi_f).component_mul(&d.u_scale);
        let step = d.config.gamma * d.dt_s;
        let updated =
            implicit_update(&self.theta, &phi_f, &(e_f.transpose() * d.pb), &d.m, step, step * d.nu);
        for j in 0..INPUTS {
            if frozen[j] {
                continue;
            }
            let mut column = updated.column(j).into_owned();
            for (i, axis) in REGRESSOR_AXIS.iter().enumerate() {
                if axis.is_some_and(|longitudinal| longitudinal != INPUT_LONGITUDINAL[j]) {
                    column[i] = 0.0;
                }
            }
            let norm = column.norm();
            if norm > d.config.theta_max {
                column *= d.config.theta_max / norm;
            }
            self.theta.set_column(j, &column);
        }
        u_ad
    }
}

/// One step of the adaptive law from Θ_k: the gradient term by forward Euler, the OCM
/// damping implicitly (it is stiff: Γ ν ‖Φ‖² ‖M‖ Δt exceeds 2 at large Γ, where an explicit
/// step would amplify Θ instead of damping it),
///
///   Θ_k+1 = R + c Φ Φᵀ Θ_k+1 M,   R = Θ_k − s Φ (eᵀ P B),   s = Γ Δt,  c = Γ ν Δt.
///
/// With y = Φᵀ Θ_k+1 (a row), y (I − c ‖Φ‖² M) = Φᵀ R, so one 4 × 4 solve gives
/// Θ_k+1 = R + c Φ (y M). I − c‖Φ‖² M is invertible because the symmetric part of M is
/// negative definite; should it be singular numerically, the explicit step is taken.
fn implicit_update(
    theta: &Parameters,
    phi: &Regressor,
    epb: &SMatrix<f64, 1, INPUTS>,
    m: &SMatrix<f64, INPUTS, INPUTS>,
    s: f64,
    c: f64,
) -> Parameters {
    let r = theta - phi * epb * s;
    let system = SMatrix::<f64, INPUTS, INPUTS>::identity() - m * (c * phi.norm_squared());
    match system.try_inverse() {
        Some(inverse) => {
            let y = phi.transpose() * r * inverse;
            r + phi * (y * m) * c
        }
        None => r + phi * (phi.transpose() * theta) * m * c,
    }
}

/// A flight-control law as the controller process and batch studies run it: the baseline,
/// the reference model, and for [`Law::Mrac`] and [`Law::Ocm`] the adaptive augmentation.
#[derive(Clone, Debug)]
pub struct FlightLaw {
    law: Law,
    baseline: Baseline,
    reference: ReferenceModel,
    adaptation: Option<Adaptation>,
    /// x_m − x of the last command, rigid states (physical units).
    error: Rigid,
    /// The adaptive part of the last command, u_ad (physical units).
    adaptive_command: SVector<f64, INPUTS>,
}

impl FlightLaw {
    /// `law` on the baseline `design`, with `config` for the adaptive laws.
    pub fn new(design: BaselineDesign, law: Law, config: &AdaptiveConfig) -> Result<Self, DesignError> {
        let reference = ReferenceModel::new(&design)?;
        let adaptation = match law {
            Law::Baseline => None,
            Law::Mrac | Law::Ocm => Some(Adaptation::new(AdaptiveDesign::new(&design, config, law)?)),
        };
        Ok(Self {
            law,
            baseline: Baseline::new(design),
            reference,
            adaptation,
            error: Rigid::zeros(),
            adaptive_command: SVector::zeros(),
        })
    }

    /// With other control limits.
    pub fn with_limits(mut self, limits: ControlLimits) -> Self {
        self.baseline = self.baseline.with_limits(limits);
        self
    }

    /// Which law.
    pub fn law(&self) -> Law {
        self.law
    }

    /// The baseline inside.
    pub fn baseline(&self) -> &Baseline {
        &self.baseline
    }

    /// The adaptive augmentation, if any.
    pub fn adaptation(&self) -> Option<&Adaptation> {
        self.adaptation.as_ref()
    }

    /// The reference model.
    pub fn reference_model(&self) -> &ReferenceModel {
        &self.reference
    }

    /// x_m − x at the last command, rigid states [φ, θ, u, v, w, p, q, r] (rad, m/s, rad/s).
    pub fn model_error(&self) -> [f64; RIGID_STATES] {
        self.error.into()
    }

    /// The adaptive part u_ad of the last command (subtracted from the baseline's), physical
    /// units; zero for the baseline law.
    pub fn adaptive_command(&self) -> [f64; INPUTS] {
        self.adaptive_command.into()
    }

    /// The adaptive law's settings in force ([`AdaptiveConfig`] as given: ν is 0 in use for
    /// [`Law::Mrac`]); `None` for the baseline.
    pub fn adaptive_config(&self) -> Option<AdaptiveConfig> {
        self.adaptation.as_ref().map(|a| a.design.config)
    }

    /// Takes new adaptive settings in flight ([`AdaptiveDesign::retune`]); the baseline has
    /// none to take (Ok, nothing changes).
    pub fn retune(&mut self, config: &AdaptiveConfig) -> Result<(), DesignError> {
        match &mut self.adaptation {
            Some(a) => a.design.retune(config, self.law),
            None => Ok(()),
        }
    }

    /// ‖Θ‖ (Frobenius, scaled units); 0 for the baseline law.
    pub fn parameter_norm(&self) -> f64 {
        self.adaptation.as_ref().map_or(0.0, |a| a.parameters().norm())
    }

    /// The control for measurement `m` and setpoint `sp`: u = u_bl − u_ad through the
    /// baseline's clamp and roll-off; the reference model then advances one period.
    /// Allocation-free. Refused (state unchanged) as [`Baseline::command`].
    pub fn command(&mut self, m: &Measurement, sp: &Setpoint) -> Result<Controls, CommandError> {
        let frozen = self.baseline.saturated();
        let u_bl = self.baseline.unclamped(m, sp)?;
        let x = m.design_state();
        let x_m = self.reference.design_state();
        self.error = Rigid::from_fn(|i, _| x_m[RIGID[i]] - x[RIGID[i]]);
        let (x_ref, u_ff) = self.baseline.target();
        self.adaptive_command = match &mut self.adaptation {
            Some(a) => a.step(&x, &x_m, &x_ref, &u_bl, &frozen),
            None => SVector::zeros(),
        };
        self.reference.step(&x_ref, &u_ff, self.baseline.shaped_bank()[1]);
        Ok(self.baseline.advance(m, sp, &(u_bl - self.adaptive_command)))
    }

    /// Bumpless start with an explicit setpoint (see [`Baseline::reset_from_with`]); the
    /// reference model starts at the aircraft's state and Θ at 0.
    pub fn reset_from_with(
        &mut self,
        m: &Measurement,
        sp: &Setpoint,
        last_applied: &Controls,
    ) -> Result<(), CommandError> {
        self.baseline.reset_from_with(m, sp, last_applied)?;
        self.restart(m);
        Ok(())
    }

    /// Bumpless start holding the present flight condition (see [`Baseline::reset_from`]).
    pub fn reset_from(&mut self, m: &Measurement, last_applied: &Controls) -> Result<Setpoint, CommandError> {
        let sp = self.baseline.reset_from(m, last_applied)?;
        self.restart(m);
        Ok(sp)
    }

    fn restart(&mut self, m: &Measurement) {
        let b = &self.baseline;
        self.reference.reset(&m.design_state(), &b.target().1);
        if let Some(a) = &mut self.adaptation {
            a.reset();
        }
        self.error = Rigid::zeros();
        self.adaptive_command = SVector::zeros();
    }

    /// The shaped bank [φ_f, φ̇_f] the baseline's reference follows.
    pub fn shaped_bank(&self) -> [f64; 2] {
        self.baseline.shaped_bank()
    }
}
