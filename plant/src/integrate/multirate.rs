//! The production integrator: rigid body at the coupling rate, elastic modes on their own
//! thread at r times that rate (SYSTEM.md "Threads in the plant", MODEL.md §13).
//!
//! # Scheme
//!
//! Write the equations of motion as M(q_e) V̇ = b(x, u) with b = f − ṀV (which holds −K q_e),
//! and split M = M₀ + ΔM(q_e). In the free-free vacuum modes Φ (Φᵀ M₀ Φ = I, MODEL.md §8) the
//! generalized velocity is V = Φ s, s = [s_r; η̇], with q_e = D η (D: the elastic rows of the
//! elastic modes). Then, exactly,
//!
//!   ṡ_r = G_r,    η̈ + Ω² η = G_e,    G = Φᵀ (b − ΔM V̇) + [0; Ω² η],
//!
//! where G holds everything but the linear structural stiffness: aerodynamics, gravity, thrust,
//! and the gyroscopic, centripetal and Coriolis terms. Each macro step H = 1/coupling rate:
//!
//! 1. G_k is at hand at the start of the step: it was evaluated during the previous step (or,
//!    on the first, now) through [`force_balance`], with ΔM V̇ resolved by two fixed-point
//!    passes;
//! 2. it hands G_e,k and the dynamic pressure to the elastic thread, which advances
//!    (η, η̇) over r sub-steps h = H/r: each mode's oscillator η̈ + ω² η = F(t) is integrated
//!    exactly for a forcing quadratic in time (no numerical dissipation: the energy of an
//!    undamped mode is kept at any ω·h); the forcing is the aeroelastic feedback of the elastic
//!    motion itself, q̄ J_η η + (q̄/U) J_η̇ η̇, evaluated at every sub-step's start and held over
//!    it (the modal aerodynamic stiffness and damping J_η, J_η̇ per unit q̄ are computed once at
//!    the start), plus the rest of G_e, extrapolated quadratically from the last three macro
//!    steps. The held feedback is what limits h: r is raised until the stiffest mode turns by
//!    at most [`MAX_SUBSTEP_TURN_RAD`] per sub-step, where it keeps 84 % of its aerodynamic
//!    damping (beyond ω·h = π it would feed the mode instead);
//! 3. meanwhile the main thread advances s_r, R and Θ by fourth-order Adams–Bashforth over
//!    the macro step, on the part of ṡ_r that does not move with the elastic motion (the
//!    elastic thread integrates the rigid rows of the aeroelastic feedback over its sub-steps
//!    and returns them as an impulse), predicts (η, η̇) at t_{k+1} by one exact oscillator step
//!    under G_e extrapolated linearly, and evaluates G_{k+1} at that predicted state — the
//!    expensive right-hand side overlaps the elastic thread's sub-steps;
//! 4. the two meet at the step boundary (one exchange per macro step, through a pair of
//!    single-slot channels that pass preallocated buffers back and forth: no allocation in the
//!    loop), and G_{k+1} is corrected for the difference between the predicted and the
//!    sub-stepped elastic state with the aeroelastic feedback matrices. The order of
//!    operations is fixed, so a run is deterministic: the same inputs give bit-identical
//!    states.
//!
//! Control inputs are held over a macro step (zero-order hold); when they change, the
//! multistep histories, and G_k itself (evaluated during the previous step, with the controls
//! then), are moved to the new controls with the control effectiveness Φᵀ ∂b/∂u computed at
//! the start (lift is linear in the deflections; its weak dependence on the state is the error
//! left), so a step input costs no order. Before the first step the histories
//! are filled from x₀ − j H ẋ₀ (j = 1, 2).
//!
//! The scheme converges to the single-rate reference as H → 0 and r → ∞ (measured in
//! `tests/simulation_checks.rs`; O(H²) for smooth inputs). The stiffest retained mode's ω·h is
//! reported by [`MultiRate::stiffest_omega_h`].

use std::fmt;
use std::thread::JoinHandle;

use crossbeam_channel::{bounded, Receiver, Sender};
use nalgebra::{DMatrix, DVector, Vector3, Vector6};

use crate::dynamics::{
    force_balance, Controls, DynamicsError, Environment, RigidState, Scratch, StateLayout,
};
use crate::frames::euler_rates;
use crate::modal::{vacuum_modes, ModalError};
use crate::model::{Model, Support};

/// Rates of the production integrator.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MultiRateOptions {
    /// Coupling (rigid-body, macro-step) rate, Hz.
    pub coupling_rate_hz: f64,
    /// Elastic sub-steps per macro step, r, at least: the integrator raises it until the
    /// stiffest mode turns by at most [`MAX_SUBSTEP_TURN_RAD`] per sub-step
    /// ([`MultiRate::elastic_substeps`] is the number in use).
    pub elastic_substeps: usize,
    /// How the elastic thread waits for the next macro step.
    pub handoff: Handoff,
}

/// The largest phase ω h the stiffest mode may turn through in one elastic sub-step.
///
/// Within a sub-step the aeroelastic feedback is held at its value at the sub-step's start, so
/// a mode's aerodynamic damping c η̇ does work −c A² ω sin(ω h) / 2 per sub-step on an
/// oscillation of amplitude A, instead of −c A² ω² h / 2: the held feedback keeps the fraction
/// sin(ω h)/(ω h) of the damping. The fraction falls to zero at ω h = π and is negative beyond,
/// where the scheme feeds energy into the mode. With the notional GTM at n = 5 the stiffest mode
/// (2051 Hz) turns 3.22 rad in a 4 kHz sub-step: it grew by e^(0.045 t) instead of decaying by
/// e^(−1.97 t), and a closed-loop flight diverged after 287 s. One radian keeps 84 % of the
/// stiffest mode's damping and all but a fraction (ω h)²/6 of the others'.
pub const MAX_SUBSTEP_TURN_RAD: f64 = 1.0;

impl Default for MultiRateOptions {
    fn default() -> Self {
        Self { coupling_rate_hz: 1000.0, elastic_substeps: 4, handoff: Handoff::THROUGHPUT }
    }
}

/// How long a thread polls a hand-off channel before it blocks: `spins` busy polls, then
/// `yields` polls that yield the processor. Polling saves the tens of microseconds a parked
/// thread takes to wake, which matters when steps follow each other back to back (batch runs,
/// lockstep); a real-time loop that sleeps most of each period should block almost at once, so
/// that the polling does not take a core from the other processes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Handoff {
    /// Busy polls.
    pub spins: u32,
    /// Yielding polls after the busy ones.
    pub yields: u32,
}

impl Handoff {
    /// Steps back to back: poll for a while.
    pub const THROUGHPUT: Self = Self { spins: 2_000, yields: 2_000 };
    /// Paced steps with idle time between: block after a short spin.
    pub const PACED: Self = Self { spins: 200, yields: 0 };
}

/// Why the production integrator cannot run.
#[derive(Clone, Debug, PartialEq)]
pub enum MultiRateError {
    /// Only free-flying models are supported (use the reference integrators for clamped ones).
    Support,
    /// An option is out of range.
    Option {
        /// Field.
        field: &'static str,
        /// Why.
        reason: String,
    },
    /// The vacuum modes could not be computed.
    Modal(ModalError),
    /// The equations of motion could not be evaluated.
    Dynamics(DynamicsError),
    /// The elastic thread stopped.
    ElasticThread,
}

impl fmt::Display for MultiRateError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Support => write!(f, "the multi-rate integrator needs a free-flying model"),
            Self::Option { field, reason } => write!(f, "integrator option '{field}': {reason}"),
            Self::Modal(e) => write!(f, "{e}"),
            Self::Dynamics(e) => write!(f, "{e}"),
            Self::ElasticThread => write!(f, "the elastic-mode thread stopped unexpectedly"),
        }
    }
}

impl std::error::Error for MultiRateError {}

impl From<DynamicsError> for MultiRateError {
    fn from(e: DynamicsError) -> Self {
        Self::Dynamics(e)
    }
}

/// Rates of the rigid-body variables at one macro step.
#[derive(Clone, Copy, Debug)]
struct RigidRates {
    momentum: Vector6<f64>,
    position: Vector3<f64>,
    euler: Vector3<f64>,
}

impl RigidRates {
    /// c₀ self + c₁ a + c₂ b + c₃ d.
    fn combine(&self, a: &Self, b: &Self, d: &Self, c: [f64; 4]) -> Self {
        RigidRates {
            momentum: self.momentum * c[0] + a.momentum * c[1] + b.momentum * c[2] + d.momentum * c[3],
            position: self.position * c[0] + a.position * c[1] + b.position * c[2] + d.position * c[3],
            euler: self.euler * c[0] + a.euler * c[1] + b.euler * c[2] + d.euler * c[3],
        }
    }
}

/// The free-free modal frame.
struct ModalFrame {
    /// Φ (N × N), M₀-orthonormal vacuum modes, rigid ones first.
    phi: DMatrix<f64>,
    /// Φᵀ M₀: s = Φᵀ M₀ V.
    phi_t_m0: DMatrix<f64>,
    /// D (N_e × N_e): q_e = D η.
    d: DMatrix<f64>,
    /// ω_k² of the elastic modes.
    omega_squared: DVector<f64>,
}

impl ModalFrame {
    fn new(model: &Model) -> Result<Self, MultiRateError> {
        let modes = vacuum_modes(model).map_err(MultiRateError::Modal)?;
        let n_e = model.n_e();
        let phi = modes.shapes;
        let phi_t_m0 = phi.transpose() * model.structure.mass.m0();
        let d = phi.view((6, 6), (n_e, n_e)).into_owned();
        let omega_squared = DVector::from_iterator(n_e, modes.omega_squared[6..].iter().map(|w| w.max(0.0)));
        Ok(ModalFrame { phi, phi_t_m0, d, omega_squared })
    }
}

/// What crosses between the threads once per macro step (preallocated, passed back and forth).
struct ElasticJob {
    /// G_e at t_k.
    forcing: DVector<f64>,
    /// Φ_eᵀ (∂b/∂u) Δu when the controls changed at this step (moves the history to them).
    history_shift: DVector<f64>,
    /// (η, η̇): at t_k on the way in, at t_{k+1} on the way back.
    eta: DVector<f64>,
    eta_dot: DVector<f64>,
    /// q̄ and q̄/U of the step.
    dynamic_pressure: f64,
    pressure_over_speed: f64,
    /// Only record the history (the forcing is that of the step before the first one).
    prime: bool,
    /// Out: ∫ of the rigid rows of the aeroelastic feedback over the step (trapezoids over
    /// the sub-steps), the part of ṡ_r that moves with the elastic motion.
    rigid_impulse: DVector<f64>,
}

/// The elastic thread's fixed data: exact sub-step propagators and the aeroelastic feedback.
struct ElasticOscillators {
    macro_step: f64,
    substeps: usize,
    /// Per mode: cos ωh, sin ωh / ω, ω sin ωh, (1 − cos ωh)/ω², (h − sin ωh/ω)/ω² (the
    /// exact responses over a sub-step to a forcing constant and linear in time).
    cos: DVector<f64>,
    sin_over_omega: DVector<f64>,
    omega_sin: DVector<f64>,
    one_minus_cos_over_omega2: DVector<f64>,
    ramp: DVector<f64>,
    /// (h² − 2(1 − cos ωh)/ω²)/ω²: the response to a forcing growing as τ².
    quadratic: DVector<f64>,
    /// ∂G/∂η per unit q̄, ∂G/∂η̇ per unit q̄/U (N × N_e: rigid rows, then elastic rows).
    stiffness_feedback: DMatrix<f64>,
    damping_feedback: DMatrix<f64>,
}

impl ElasticOscillators {
    fn new(
        omega_squared: &DVector<f64>,
        macro_step: f64,
        substeps: usize,
        stiffness_feedback: DMatrix<f64>,
        damping_feedback: DMatrix<f64>,
    ) -> Self {
        let h = macro_step / substeps as f64;
        let n = omega_squared.len();
        let mut o = ElasticOscillators {
            macro_step,
            substeps,
            cos: DVector::zeros(n),
            sin_over_omega: DVector::zeros(n),
            omega_sin: DVector::zeros(n),
            one_minus_cos_over_omega2: DVector::zeros(n),
            ramp: DVector::zeros(n),
            quadratic: DVector::zeros(n),
            stiffness_feedback,
            damping_feedback,
        };
        for k in 0..n {
            let [c, s_w, w_s, omc, ramp, quadratic] = propagator(omega_squared[k], h);
            o.cos[k] = c;
            o.sin_over_omega[k] = s_w;
            o.omega_sin[k] = w_s;
            o.one_minus_cos_over_omega2[k] = omc;
            o.ramp[k] = ramp;
            o.quadratic[k] = quadratic;
        }
        o
    }

    /// q̄ J_η η + (q̄/U) J_η̇ η̇ into `out` (N: rigid rows, then elastic rows).
    fn feedback(&self, job: &ElasticJob, eta: &DVector<f64>, eta_dot: &DVector<f64>, out: &mut DVector<f64>) {
        out.gemv(job.dynamic_pressure, &self.stiffness_feedback, eta, 0.0);
        out.gemv(job.pressure_over_speed, &self.damping_feedback, eta_dot, 1.0);
    }

    /// Advances the job's (η, η̇) over one macro step in place.
    ///
    /// The forcing is split into its aeroelastic feedback on the elastic motion itself, which
    /// is re-evaluated at every sub-step, and the rest, G̃ = G_e − feedback(η_k, η̇_k), which is
    /// extrapolated quadratically from the last three macro steps. The rigid rows of the feedback are
    /// integrated over the sub-steps too and handed back as an impulse.
    fn advance(&self, job: &mut ElasticJob, work: &mut ElasticWork) {
        let (big_h, n_e) = (self.macro_step, job.eta.len());
        let h = big_h / self.substeps as f64;
        self.feedback(job, &job.eta, &job.eta_dot, &mut work.feedback);
        work.rest.copy_from(&job.forcing);
        work.rest -= work.feedback.rows(6, n_e);
        if job.prime {
            work.remember_rest();
            return;
        }
        for previous in [&mut work.previous_rest, &mut work.previous_rest2] {
            *previous += &job.history_shift;
        }
        // G̃(t_k + τ) ≈ G̃_k + a τ + b τ², extrapolated through the last two or three steps.
        for k in 0..n_e {
            let (g0, g1, g2) = (work.rest[k], work.previous_rest[k], work.previous_rest2[k]);
            (work.slope[k], work.curvature[k]) = match work.history {
                0 => (0.0, 0.0),
                1 => ((g0 - g1) / big_h, 0.0),
                _ => {
                    ((3.0 * g0 - 4.0 * g1 + g2) / (2.0 * big_h), (g0 - 2.0 * g1 + g2) / (2.0 * big_h * big_h))
                }
            };
        }
        work.remember_rest();
        job.rigid_impulse.fill(0.0);
        for j in 0..self.substeps {
            let tau = j as f64 * h;
            // work.feedback holds the feedback at this sub-step's start.
            job.rigid_impulse.axpy(0.5 * h, &work.feedback.rows(0, 6), 1.0);
            for k in 0..n_e {
                let (a, b) = (work.slope[k], work.curvature[k]);
                let f0 = work.rest[k] + (a + b * tau) * tau + work.feedback[6 + k];
                let f1 = a + 2.0 * b * tau;
                let (eta, rate) = (job.eta[k], job.eta_dot[k]);
                job.eta[k] = self.cos[k] * eta
                    + self.sin_over_omega[k] * rate
                    + self.one_minus_cos_over_omega2[k] * f0
                    + self.ramp[k] * f1
                    + self.quadratic[k] * b;
                job.eta_dot[k] = -self.omega_sin[k] * eta
                    + self.cos[k] * rate
                    + self.sin_over_omega[k] * f0
                    + self.one_minus_cos_over_omega2[k] * f1
                    + 2.0 * self.ramp[k] * b;
            }
            self.feedback(job, &job.eta, &job.eta_dot, &mut work.feedback);
            job.rigid_impulse.axpy(0.5 * h, &work.feedback.rows(0, 6), 1.0);
        }
    }
}

/// The exact response of η̈ + ω² η = F₀ + F₁ τ + F₂ τ² over a step h, per unit of each term:
/// [cos ωh, sin ωh / ω, ω sin ωh, (1 − cos ωh)/ω², (h − sin ωh/ω)/ω², (h² − 2(1 − cos ωh)/ω²)/ω²].
fn propagator(omega_squared: f64, h: f64) -> [f64; 6] {
    let w = omega_squared.sqrt();
    let (s, c) = (w * h).sin_cos();
    let one_minus_cos = (1.0 - c) / omega_squared;
    [
        c,
        s / w,
        w * s,
        one_minus_cos,
        (h - s / w) / omega_squared,
        (h * h - 2.0 * one_minus_cos) / omega_squared,
    ]
}

/// The elastic thread's working vectors.
struct ElasticWork {
    rest: DVector<f64>,
    previous_rest: DVector<f64>,
    previous_rest2: DVector<f64>,
    /// How many previous steps the history holds (0, 1 or 2).
    history: usize,
    slope: DVector<f64>,
    curvature: DVector<f64>,
    feedback: DVector<f64>,
}

impl ElasticWork {
    fn new(n: usize) -> Self {
        ElasticWork {
            rest: DVector::zeros(n),
            previous_rest: DVector::zeros(n),
            previous_rest2: DVector::zeros(n),
            history: 0,
            slope: DVector::zeros(n),
            curvature: DVector::zeros(n),
            feedback: DVector::zeros(6 + n),
        }
    }

    /// Pushes the current G̃ into the history.
    fn remember_rest(&mut self) {
        std::mem::swap(&mut self.previous_rest, &mut self.previous_rest2);
        self.previous_rest.copy_from(&self.rest);
        self.history = (self.history + 1).min(2);
    }
}

/// Polls before blocking ([`Handoff`]): a parked thread takes tens of microseconds to wake on
/// this class of machine, longer than a macro step's work, so each side polls for a bounded
/// time first — spinning briefly, then yielding, so that an oversubscribed machine still makes
/// progress. The main thread waits only for the elastic thread's sub-steps and always polls
/// with [`Handoff::THROUGHPUT`].
fn receive_spinning<T>(rx: &Receiver<T>, handoff: Handoff) -> Result<T, crossbeam_channel::RecvError> {
    for poll in 0..handoff.spins + handoff.yields {
        match rx.try_recv() {
            Ok(value) => return Ok(value),
            Err(crossbeam_channel::TryRecvError::Disconnected) => return Err(crossbeam_channel::RecvError),
            Err(crossbeam_channel::TryRecvError::Empty) if poll < handoff.spins => std::hint::spin_loop(),
            Err(crossbeam_channel::TryRecvError::Empty) => std::thread::yield_now(),
        }
    }
    rx.recv()
}

fn spawn_elastic_thread(
    oscillators: ElasticOscillators,
    jobs: Receiver<Box<ElasticJob>>,
    results: Sender<Box<ElasticJob>>,
    handoff: Handoff,
) -> std::io::Result<JoinHandle<()>> {
    std::thread::Builder::new().name("gtm-elastic".into()).spawn(move || {
        let mut work = ElasticWork::new(oscillators.cos.len());
        while let Ok(mut job) = receive_spinning(&jobs, handoff) {
            oscillators.advance(&mut job, &mut work);
            if results.send(job).is_err() {
                break;
            }
        }
    })
}

/// The production integrator with its elastic thread.
pub struct MultiRate {
    options: MultiRateOptions,
    /// Elastic sub-steps per macro step in use (at least the options').
    substeps: usize,
    macro_step: f64,
    frame: ModalFrame,
    layout: StateLayout,
    time: f64,
    steps: u64,
    position: Vector3<f64>,
    euler: Vector3<f64>,
    rigid_momentum: Vector6<f64>,
    /// Rates of s_r, R and Θ at the last three macro steps, newest first (Adams–Bashforth).
    rigid_history: [Option<RigidRates>; 3],
    modal_acceleration: DVector<f64>,
    velocity_rate: DVector<f64>,
    x: DVector<f64>,
    modal: DVector<f64>,
    balance: DVector<f64>,
    work: DVector<f64>,
    scratch: Scratch,
    job: Option<Box<ElasticJob>>,
    jobs: Option<Sender<Box<ElasticJob>>>,
    results: Receiver<Box<ElasticJob>>,
    thread: Option<JoinHandle<()>>,
    omega_max: f64,
    /// Φᵀ ∂b/∂u at the start (N × 4): surface columns per unit q̄, thrust column as is.
    control_effect: DMatrix<f64>,
    /// The aeroelastic feedback matrices (N × N_e), for correcting the predicted forcing.
    feedback_full: (DMatrix<f64>, DMatrix<f64>),
    /// Per mode over one macro step: cos ωH, sin ωH / ω, ω sin ωH, (1 − cos ωH)/ω²,
    /// (H − sin ωH/ω)/ω².
    macro_propagator: Vec<[f64; 6]>,
    /// G_e of the previous step (moved to the current controls), for the predictor's slope.
    previous_elastic_forcing: Option<DVector<f64>>,
    /// The predicted (η, η̇) at the end of the step in progress; then its error.
    predicted: (DVector<f64>, DVector<f64>),
    /// Whether `modal` holds G at the current state (evaluated during the last step).
    forcing_ready: bool,
    /// The rigid rows of the aeroelastic feedback matrices (6 × N_e each).
    rigid_feedback: (DMatrix<f64>, DMatrix<f64>),
    previous_controls: Option<Controls>,
    control_change: DVector<f64>,
}

impl MultiRate {
    /// Sets up the integrator at state `x0`; the aeroelastic feedback matrices are computed
    /// there with controls `u0` in `env`.
    pub fn new(
        model: &Model,
        x0: &DVector<f64>,
        u0: &Controls,
        env: &Environment,
        options: MultiRateOptions,
    ) -> Result<Self, MultiRateError> {
        check_options(model, &options)?;
        let frame = ModalFrame::new(model)?;
        let layout = StateLayout::of(model);
        let macro_step = 1.0 / options.coupling_rate_hz;
        let mut scratch = Scratch::new(model);
        let (stiffness_feedback, damping_feedback) =
            aeroelastic_feedback(model, &frame, x0, u0, env, &mut scratch)?;
        let control_effect = control_effectiveness(model, &frame, x0, u0, env, &mut scratch)?;
        let omega_max = frame.omega_squared.iter().cloned().fold(0.0, f64::max).sqrt();
        let substeps = elastic_substeps(&options, omega_max);
        let rigid_feedback =
            (stiffness_feedback.rows(0, 6).into_owned(), damping_feedback.rows(0, 6).into_owned());
        let feedback_full = (stiffness_feedback.clone(), damping_feedback.clone());
        let macro_propagator: Vec<[f64; 6]> =
            frame.omega_squared.iter().map(|w2| propagator(*w2, macro_step)).collect();
        let oscillators = ElasticOscillators::new(
            &frame.omega_squared,
            macro_step,
            substeps,
            stiffness_feedback,
            damping_feedback,
        );
        let (job_tx, job_rx) = bounded::<Box<ElasticJob>>(1);
        let (result_tx, result_rx) = bounded::<Box<ElasticJob>>(1);
        let thread = spawn_elastic_thread(oscillators, job_rx, result_tx, options.handoff)
            .map_err(|_| MultiRateError::ElasticThread)?;
        let n_e = layout.n_e;
        let rigid = RigidState::of(&layout, x0);
        let s = &frame.phi_t_m0 * x0.rows(layout.velocity(), layout.n_dof());
        let eta = frame
            .d
            .clone()
            .lu()
            .solve(&x0.rows(StateLayout::ELASTIC, n_e).into_owned())
            .ok_or(MultiRateError::Modal(ModalError::MassNotPositiveDefinite))?;
        let job = ElasticJob {
            forcing: DVector::zeros(n_e),
            history_shift: DVector::zeros(n_e),
            eta,
            eta_dot: s.rows(6, n_e).into_owned(),
            dynamic_pressure: 0.0,
            pressure_over_speed: 0.0,
            prime: false,
            rigid_impulse: DVector::zeros(6),
        };
        let n = layout.n_dof();
        let mut integrator = MultiRate {
            options,
            substeps,
            macro_step,
            layout,
            time: 0.0,
            steps: 0,
            position: rigid.position,
            euler: rigid.euler,
            rigid_momentum: s.fixed_rows::<6>(0).into_owned(),
            rigid_history: [None, None, None],
            modal_acceleration: DVector::zeros(n),
            velocity_rate: DVector::zeros(n),
            x: x0.clone(),
            modal: DVector::zeros(n),
            balance: DVector::zeros(n),
            work: DVector::zeros(n),
            scratch,
            job: Some(Box::new(job)),
            jobs: Some(job_tx),
            results: result_rx,
            thread: Some(thread),
            omega_max,
            frame,
            control_effect,
            rigid_feedback,
            feedback_full,
            macro_propagator,
            previous_elastic_forcing: None,
            predicted: (DVector::zeros(n_e), DVector::zeros(n_e)),
            forcing_ready: false,
            previous_controls: None,
            control_change: DVector::zeros(n),
        };
        integrator.assemble_state();
        integrator.bootstrap(model, u0, env)?;
        Ok(integrator)
    }

    /// Fills the multistep histories before the first step, so that it is not an Euler step:
    /// the forcing one and two macro steps back is evaluated at x₀ − j H ẋ₀ (j = 1, 2), and V̇₀
    /// comes from the full right-hand side.
    fn bootstrap(&mut self, model: &Model, u0: &Controls, env: &Environment) -> Result<(), MultiRateError> {
        let (n, n_e) = (self.layout.n_dof(), self.layout.n_e);
        let x0 = self.x.clone();
        let mut x_dot = DVector::zeros(x0.len());
        crate::dynamics::rhs(model, &x0, u0, env, 0.0, &mut self.scratch, &mut x_dot)?;
        self.velocity_rate.copy_from(&x_dot.rows(self.layout.velocity(), n));
        let d_inverse = self
            .frame
            .d
            .clone()
            .try_inverse()
            .ok_or(MultiRateError::Modal(ModalError::MassNotPositiveDefinite))?;
        let mut history = [None, None, None];
        for j in [2usize, 1] {
            let back = -(j as f64) * self.macro_step;
            self.x = &x0 + &x_dot * back;
            let t = back;
            let (dynamic_pressure, speed) = flight_pressure(&self.x, &self.layout, env, t);
            let pressure_over_speed = if speed > 0.0 { dynamic_pressure / speed } else { 0.0 };
            let eta = &d_inverse * self.x.rows(StateLayout::ELASTIC, n_e);
            let eta_dot =
                (self.frame.phi_t_m0.rows(6, n_e) * self.x.rows(self.layout.velocity(), n)).into_owned();
            self.modal_forcing(model, u0, env, t, &eta)?;
            let rest = self.rigid_rest(dynamic_pressure, pressure_over_speed, &eta, &eta_dot);
            let rigid = RigidState::of(&self.layout, &self.x);
            history[j - 1] = Some(RigidRates {
                momentum: rest,
                position: rigid.direction_cosines().transpose() * rigid.v,
                euler: euler_rates(rigid.euler.x, rigid.euler.y, &rigid.omega),
            });
            self.prime_elastic_history(eta, eta_dot, dynamic_pressure, pressure_over_speed)?;
        }
        self.rigid_history = history;
        self.x = x0;
        self.previous_controls = Some(*u0);
        Ok(())
    }

    /// Hands the elastic thread the forcing of the step before the first one.
    fn prime_elastic_history(
        &mut self,
        eta: DVector<f64>,
        eta_dot: DVector<f64>,
        dynamic_pressure: f64,
        pressure_over_speed: f64,
    ) -> Result<(), MultiRateError> {
        let n_e = self.layout.n_e;
        let mut job = self.job.take().ok_or(MultiRateError::ElasticThread)?;
        let (eta_now, eta_dot_now) = (job.eta.clone(), job.eta_dot.clone());
        job.forcing.copy_from(&self.modal.rows(6, n_e));
        job.eta.copy_from(&eta);
        job.eta_dot.copy_from(&eta_dot);
        job.dynamic_pressure = dynamic_pressure;
        job.pressure_over_speed = pressure_over_speed;
        job.prime = true;
        self.jobs
            .as_ref()
            .ok_or(MultiRateError::ElasticThread)?
            .send(job)
            .map_err(|_| MultiRateError::ElasticThread)?;
        let mut job = receive_spinning(&self.results, Handoff::THROUGHPUT)
            .map_err(|_| MultiRateError::ElasticThread)?;
        job.prime = false;
        job.eta.copy_from(&eta_now);
        job.eta_dot.copy_from(&eta_dot_now);
        self.job = Some(job);
        Ok(())
    }

    /// The options in force.
    pub fn options(&self) -> MultiRateOptions {
        self.options
    }

    /// Elastic sub-steps per macro step in use: the options' number, raised until the stiffest
    /// mode turns by at most [`MAX_SUBSTEP_TURN_RAD`] per sub-step.
    pub fn elastic_substeps(&self) -> usize {
        self.substeps
    }

    /// Simulation time, s.
    pub fn time(&self) -> f64 {
        self.time
    }

    /// Macro steps taken.
    pub fn steps(&self) -> u64 {
        self.steps
    }

    /// The model state x at the current time.
    pub fn state(&self) -> &DVector<f64> {
        &self.x
    }

    /// (ω_max H, ω_max h): the stiffest retained mode against the macro step and the elastic
    /// sub-step (the exact oscillator propagation has no stability limit; the feedback held over
    /// a sub-step keeps ω_max h within [`MAX_SUBSTEP_TURN_RAD`]).
    pub fn stiffest_omega_h(&self) -> (f64, f64) {
        (self.omega_max * self.macro_step, self.omega_max * self.macro_step / self.substeps as f64)
    }

    /// Frequency of the stiffest retained elastic mode, Hz.
    pub fn stiffest_mode_hz(&self) -> f64 {
        self.omega_max / std::f64::consts::TAU
    }

    /// Advances one macro step with the controls `u` held.
    pub fn step(&mut self, model: &Model, u: &Controls, env: &Environment) -> Result<(), MultiRateError> {
        let n_e = self.layout.n_e;
        let (dynamic_pressure, speed) = flight_pressure(&self.x, &self.layout, env, self.time);
        let pressure_over_speed = if speed > 0.0 { dynamic_pressure / speed } else { 0.0 };
        let mut job = self.job.take().ok_or(MultiRateError::ElasticThread)?;
        let changed = self.shift_history_to(u, dynamic_pressure, &mut job.history_shift);
        if !self.forcing_ready {
            self.modal_forcing(model, u, env, self.time, &job.eta)?;
        } else if changed {
            // G_k was evaluated, during the last step, with the controls held then.
            self.modal += &self.control_change;
        }
        job.forcing.copy_from(&self.modal.rows(6, n_e));
        job.dynamic_pressure = dynamic_pressure;
        job.pressure_over_speed = pressure_over_speed;
        let rigid_rest = self.rigid_rest(dynamic_pressure, pressure_over_speed, &job.eta, &job.eta_dot);
        let predicted_impulse = (self.modal.fixed_rows::<6>(0) - rigid_rest) * self.macro_step;
        // Modal accelerations at t_k, for ΔM V̇ of the next step.
        self.modal_acceleration.copy_from(&self.modal);
        for k in 0..n_e {
            self.modal_acceleration[6 + k] -= self.frame.omega_squared[k] * job.eta[k];
        }
        self.predict_elastic(&job.eta, &job.eta_dot, changed);
        self.jobs
            .as_ref()
            .ok_or(MultiRateError::ElasticThread)?
            .send(job)
            .map_err(|_| MultiRateError::ElasticThread)?;
        // While the elastic thread works: the rigid part, and the forcing of the next step at a
        // predicted elastic state (this step's forcing held over H), corrected with the
        // aeroelastic feedback matrices once the sub-stepped result is back.
        self.advance_rigid(rigid_rest);
        self.velocity_rate.gemv(1.0, &self.frame.phi, &self.modal_acceleration, 0.0);
        let (eta_p, eta_dot_p) =
            (std::mem::take(&mut self.predicted.0), std::mem::take(&mut self.predicted.1));
        self.assemble(&eta_p, &eta_dot_p, self.rigid_momentum + predicted_impulse);
        let next = self.time + self.macro_step;
        self.modal_forcing(model, u, env, next, &eta_p)?;
        let (q_next, speed_next) = flight_pressure(&self.x, &self.layout, env, next);
        let job = receive_spinning(&self.results, Handoff::THROUGHPUT)
            .map_err(|_| MultiRateError::ElasticThread)?;
        self.rigid_momentum += job.rigid_impulse.fixed_rows::<6>(0);
        self.predicted = (eta_p, eta_dot_p);
        self.predicted.0 -= &job.eta;
        self.predicted.1 -= &job.eta_dot;
        let over_speed = if speed_next > 0.0 { q_next / speed_next } else { 0.0 };
        self.modal.gemv(-q_next, &self.feedback_full.0, &self.predicted.0, 1.0);
        self.modal.gemv(-over_speed, &self.feedback_full.1, &self.predicted.1, 1.0);
        self.assemble(&job.eta, &job.eta_dot, self.rigid_momentum);
        self.job = Some(job);
        self.forcing_ready = true;
        self.time = next;
        self.steps += 1;
        Ok(())
    }

    /// (η, η̇) one macro step ahead under this step's forcing extrapolated linearly from the
    /// last two steps: the predictor of the next step's evaluation (into `self.predicted`).
    fn predict_elastic(&mut self, eta: &DVector<f64>, eta_dot: &DVector<f64>, changed: bool) {
        let n_e = eta.len();
        if let (Some(previous), true) = (&mut self.previous_elastic_forcing, changed) {
            *previous += self.control_change.rows(6, n_e);
        }
        let (p, pd) = (&mut self.predicted.0, &mut self.predicted.1);
        for (k, [c, s_w, w_s, omc, ramp, _]) in self.macro_propagator.iter().enumerate() {
            let f = self.modal[6 + k];
            let slope = self.previous_elastic_forcing.as_ref().map_or(0.0, |g| (f - g[k]) / self.macro_step);
            p[k] = c * eta[k] + s_w * eta_dot[k] + omc * f + ramp * slope;
            pd[k] = -w_s * eta[k] + c * eta_dot[k] + s_w * f + omc * slope;
        }
        let current = self.modal.rows(6, n_e);
        match &mut self.previous_elastic_forcing {
            Some(previous) => previous.copy_from(&current),
            None => self.previous_elastic_forcing = Some(current.into_owned()),
        }
    }

    /// G = Φᵀ (b − ΔM V̇) + [0; Ω² η] at the current `self.x` (elastic coordinates `eta`), into
    /// `self.modal`; ΔM V̇ uses the previous step's V̇ (moved to the new controls).
    fn modal_forcing(
        &mut self,
        model: &Model,
        u: &Controls,
        env: &Environment,
        t: f64,
        eta: &DVector<f64>,
    ) -> Result<(), MultiRateError> {
        force_balance(model, &self.x, u, env, t, &mut self.scratch)?;
        // M₀ V̇ = b − ΔM V̇: one fixed-point pass from the previous step's V̇, then one more
        // with the V̇ it gives (ΔM is of the order of the deformation, so the error left is
        // of order ΔM² and does not lag).
        for pass in 0..2 {
            self.balance.copy_from(self.scratch.balance());
            let (m, m0) = (self.scratch.mass_matrix(), model.structure.mass.m0());
            subtract_mass_change(m, m0, &self.velocity_rate, &mut self.balance);
            self.modal.gemv_tr(1.0, &self.frame.phi, &self.balance, 0.0);
            if pass == 0 {
                // ṡ = G − [0; Ω² η] with G = Φᵀ(b − ΔM V̇), and V̇ = Φ ṡ.
                self.velocity_rate.gemv(1.0, &self.frame.phi, &self.modal, 0.0);
            }
        }
        for k in 0..eta.len() {
            self.modal[6 + k] += self.frame.omega_squared[k] * eta[k];
        }
        Ok(())
    }

    /// The part of ṡ_r that does not move with the elastic motion: G_r minus the rigid rows of
    /// the aeroelastic feedback at (η, η̇), which the elastic thread integrates instead.
    fn rigid_rest(
        &self,
        dynamic_pressure: f64,
        pressure_over_speed: f64,
        eta: &DVector<f64>,
        eta_dot: &DVector<f64>,
    ) -> Vector6<f64> {
        let mut rest: Vector6<f64> = self.modal.fixed_rows::<6>(0).into_owned();
        rest.gemv(-dynamic_pressure, &self.rigid_feedback.0, eta, 1.0);
        rest.gemv(-pressure_over_speed, &self.rigid_feedback.1, eta_dot, 1.0);
        rest
    }

    /// When the controls change between steps (a zero-order-hold input), the forcing history of
    /// the multistep formulas is moved to the new controls, G_{k−1} += Φᵀ (∂b/∂u) Δu, so that
    /// the extrapolation sees only the state's evolution and a step input costs no order.
    fn shift_history_to(
        &mut self,
        u: &Controls,
        dynamic_pressure: f64,
        elastic_shift: &mut DVector<f64>,
    ) -> bool {
        elastic_shift.fill(0.0);
        let previous = self.previous_controls.replace(*u);
        let Some(previous) = previous else { return false };
        if previous == *u {
            return false;
        }
        let (now, before) = (u.to_array(), previous.to_array());
        self.control_change.fill(0.0);
        for k in 0..4 {
            let scale = if k == 0 { 1.0 } else { dynamic_pressure };
            self.control_change.axpy((now[k] - before[k]) * scale, &self.control_effect.column(k), 1.0);
        }
        let n_e = self.layout.n_e;
        for rates in self.rigid_history.iter_mut().flatten() {
            rates.momentum += self.control_change.fixed_rows::<6>(0);
        }
        // The accelerations jump with the controls: V̇ = Φ ṡ moves by Φ Δṡ.
        self.velocity_rate.gemv(1.0, &self.frame.phi, &self.control_change, 1.0);
        elastic_shift.copy_from(&self.control_change.rows(6, n_e));
        true
    }

    /// Fourth-order Adams–Bashforth for s_r (the part of its forcing that does not move with
    /// the elastic motion), R and Θ over the macro step (lower orders while the history fills).
    fn advance_rigid(&mut self, forcing: Vector6<f64>) {
        let rigid = RigidState::of(&self.layout, &self.x);
        let now = RigidRates {
            momentum: forcing,
            position: rigid.direction_cosines().transpose() * rigid.v,
            euler: euler_rates(rigid.euler.x, rigid.euler.y, &rigid.omega),
        };
        let h = self.macro_step;
        let step = match &self.rigid_history {
            [Some(a), Some(b), Some(c)] => {
                now.combine(a, b, c, [55.0 / 24.0, -59.0 / 24.0, 37.0 / 24.0, -9.0 / 24.0])
            }
            [Some(a), Some(b), None] => now.combine(a, b, b, [23.0 / 12.0, -16.0 / 12.0, 5.0 / 12.0, 0.0]),
            [Some(a), None, _] => now.combine(a, a, a, [1.5, -0.5, 0.0, 0.0]),
            _ => now.combine(&now, &now, &now, [1.0, 0.0, 0.0, 0.0]),
        };
        self.rigid_momentum += step.momentum * h;
        self.position += step.position * h;
        self.euler += step.euler * h;
        self.rigid_history = [Some(now), self.rigid_history[0], self.rigid_history[1]];
    }

    /// x = [R, Θ, D η, Φ (s_r, η̇)].
    fn assemble_state(&mut self) {
        let Some(job) = self.job.take() else { return };
        self.assemble(&job.eta, &job.eta_dot, self.rigid_momentum);
        self.job = Some(job);
    }

    /// x = [R, Θ, D η, Φ (s_r, η̇)] for the given elastic state and rigid modal momentum.
    fn assemble(&mut self, eta: &DVector<f64>, eta_dot: &DVector<f64>, rigid_momentum: Vector6<f64>) {
        let (n_e, layout) = (self.layout.n_e, self.layout);
        self.x.fixed_rows_mut::<3>(StateLayout::POSITION).copy_from(&self.position);
        self.x.fixed_rows_mut::<3>(StateLayout::EULER).copy_from(&self.euler);
        self.x.rows_mut(StateLayout::ELASTIC, n_e).gemv(1.0, &self.frame.d, eta, 0.0);
        self.work.fixed_rows_mut::<6>(0).copy_from(&rigid_momentum);
        self.work.rows_mut(6, n_e).copy_from(eta_dot);
        self.x.rows_mut(layout.velocity(), layout.n_dof()).gemv(1.0, &self.frame.phi, &self.work, 0.0);
    }
}

impl Drop for MultiRate {
    fn drop(&mut self) {
        self.jobs = None;
        if let Some(thread) = self.thread.take() {
            let _ = thread.join();
        }
    }
}

/// out −= (M − M₀) V̇, using that M − M₀ is zero outside the ω rows and columns (3..6).
fn subtract_mass_change(m: &DMatrix<f64>, m0: &DMatrix<f64>, v_dot: &DVector<f64>, out: &mut DVector<f64>) {
    let n = m.nrows();
    for i in 0..n {
        let change: f64 = if (3..6).contains(&i) {
            (0..n).map(|j| (m[(i, j)] - m0[(i, j)]) * v_dot[j]).sum()
        } else {
            (3..6).map(|j| (m[(i, j)] - m0[(i, j)]) * v_dot[j]).sum()
        };
        out[i] -= change;
    }
}

fn check_options(model: &Model, options: &MultiRateOptions) -> Result<(), MultiRateError> {
    if model.options.support != Support::Free {
        return Err(MultiRateError::Support);
    }
    let rate = options.coupling_rate_hz;
    if !(rate.is_finite() && (10.0..=100_000.0).contains(&rate)) {
        return Err(MultiRateError::Option {
            field: "coupling_rate_hz",
            reason: format!("{rate}: must be in [10, 100000] Hz"),
        });
    }
    if !(1..=64).contains(&options.elastic_substeps) {
        return Err(MultiRateError::Option {
            field: "elastic_substeps",
            reason: format!("{}: must be 1 to 64", options.elastic_substeps),
        });
    }
    Ok(())
}

/// The sub-steps in use: the options' number, or more so that ω_max h ≤ [`MAX_SUBSTEP_TURN_RAD`].
fn elastic_substeps(options: &MultiRateOptions, omega_max: f64) -> usize {
    let turn = omega_max / options.coupling_rate_hz;
    let needed = (turn / MAX_SUBSTEP_TURN_RAD).ceil();
    if needed.is_finite() && needed > options.elastic_substeps as f64 {
        needed as usize
    } else {
        options.elastic_substeps
    }
}

/// q̄ and the airspeed at the body origin.
fn flight_pressure(x: &DVector<f64>, layout: &StateLayout, env: &Environment, t: f64) -> (f64, f64) {
    if !env.aerodynamics {
        return (0.0, 0.0);
    }
    let rigid = RigidState::of(layout, x);
    let wind =
        env.wind.map(|w| rigid.direction_cosines() * w.velocity_ned(&rigid.position, t)).unwrap_or_default();
    let speed = (rigid.v - wind).norm();
    (0.5 * env.atmosphere.density(-rigid.position.z) * speed * speed, speed)
}

/// Φᵀ ∂b/∂u at x0 (N × 4) by central differences: the surface columns per unit q̄ (lift is
/// linear in the deflections), the thrust column as it is.
fn control_effectiveness(
    model: &Model,
    frame: &ModalFrame,
    x0: &DVector<f64>,
    u0: &Controls,
    env: &Environment,
    scratch: &mut Scratch,
) -> Result<DMatrix<f64>, MultiRateError> {
    let layout = StateLayout::of(model);
    let (q_bar, _) = flight_pressure(x0, &layout, env, 0.0);
    let mut effect = DMatrix::zeros(layout.n_dof(), 4);
    let base = u0.to_array();
    for k in 0..4 {
        let delta = if k == 0 { 1.0 } else { 1e-4 };
        let scale = if k == 0 { 1.0 } else { q_bar };
        if scale <= 0.0 {
            continue;
        }
        let mut column = DVector::zeros(layout.n_dof());
        for sign in [1.0, -1.0] {
            let mut u = base;
            u[k] += sign * delta;
            force_balance(model, x0, &Controls::from_array(u), env, 0.0, scratch)?;
            column.axpy(sign / (2.0 * delta * scale), scratch.balance(), 1.0);
        }
        effect.set_column(k, &(frame.phi.transpose() * column));
    }
    Ok(effect)
}

/// ∂G/∂η per unit q̄ and ∂G/∂η̇ per unit q̄/U at x0 (N × N_e), by central differences of the
/// aerodynamic forces alone (gravity off, the structural stiffness excluded by construction).
fn aeroelastic_feedback(
    model: &Model,
    frame: &ModalFrame,
    x0: &DVector<f64>,
    u0: &Controls,
    env: &Environment,
    scratch: &mut Scratch,
) -> Result<(DMatrix<f64>, DMatrix<f64>), MultiRateError> {
    let layout = StateLayout::of(model);
    let n_e = layout.n_e;
    let (q_bar, speed) = flight_pressure(x0, &layout, env, 0.0);
    if q_bar <= 0.0 {
        return Ok((DMatrix::zeros(layout.n_dof(), n_e), DMatrix::zeros(layout.n_dof(), n_e)));
    }
    let d_inverse =
        frame.d.clone().try_inverse().ok_or(MultiRateError::Modal(ModalError::MassNotPositiveDefinite))?;
    let aero_only = Environment { gravity: false, ..*env };
    let thrustless = Controls { thrust_n: 0.0, ..*u0 };
    let mut elastic_forcing = |x: &DVector<f64>| -> Result<DVector<f64>, MultiRateError> {
        force_balance(model, x, &thrustless, &aero_only, 0.0, scratch)?;
        let b = scratch.balance().clone();
        let mut g = frame.phi.transpose() * b;
        let eta = &d_inverse * x.rows(StateLayout::ELASTIC, n_e);
        for k in 0..n_e {
            g[6 + k] += frame.omega_squared[k] * eta[k];
        }
        Ok(g)
    };
    let mut stiffness = DMatrix::zeros(layout.n_dof(), n_e);
    let mut damping = DMatrix::zeros(layout.n_dof(), n_e);
    let delta = 1e-4;
    for k in 0..n_e {
        let mut plus = x0.clone();
        let mut minus = x0.clone();
        let column = frame.d.column(k);
        plus.rows_mut(StateLayout::ELASTIC, n_e).axpy(delta, &column, 1.0);
        minus.rows_mut(StateLayout::ELASTIC, n_e).axpy(-delta, &column, 1.0);
        let d = (elastic_forcing(&plus)? - elastic_forcing(&minus)?) / (2.0 * delta * q_bar);
        stiffness.set_column(k, &d);
        let mut plus = x0.clone();
        let mut minus = x0.clone();
        let velocity = frame.phi.column(6 + k);
        plus.rows_mut(layout.velocity(), layout.n_dof()).axpy(delta, &velocity, 1.0);
        minus.rows_mut(layout.velocity(), layout.n_dof()).axpy(-delta, &velocity, 1.0);
        let d = (elastic_forcing(&plus)? - elastic_forcing(&minus)?) / (2.0 * delta * q_bar / speed);
        damping.set_column(k, &d);
    }
    Ok((stiffness, damping))
}
