//! The production integrator: rigid body at the coupling rate, elastic modes on their own
//! thread, propagated exactly with their aerodynamic stiffness and damping (docs/runtime.md §4,
//! docs/model.md §13 and §15).
//!
//! # Scheme
//!
//! Write the equations of motion as M(q_e) V̇ = b(x, u) with b = f − ṀV (which holds −K q_e),
//! and split M = M_ref + ΔM(q_e) about the deformation at the start, M_ref = M(q_e,ref). In the
//! free-free modes Φ of K and M_ref (Φᵀ M_ref Φ = I; docs/model.md §8 with M_ref for M₀) the
//! generalized velocity is V = Φ s, s = [s_r; η̇], with q_e = D η (D: the elastic rows of the
//! elastic modes). Then, exactly,
//!
//!   ṡ_r = G_r,    η̈ + Ω² η = G_e,    G = Φᵀ (b − ΔM V̇) + [0; Ω² η],
//!
//! where G holds everything but the linear structural stiffness: aerodynamics, gravity, thrust,
//! and the gyroscopic, centripetal and Coriolis terms. The part of G that moves with the
//! elastic motion itself is the aeroelastic feedback q̄ J_η η + (q̄/U) J_η̇ η̇, whose matrices
//! per unit q̄ and per unit q̄/U are computed once at the start by central differences of the
//! aerodynamic forces. Each macro step H = 1/coupling rate:
//!
//! 1. G_k is at hand at the start of the step: it was evaluated during the previous step (or,
//!    on the first, now) through [`force_balance`], with ΔM V̇ resolved exactly: ΔM lives in
//!    the three ω rows and columns, so (I + Φᵀ ΔM Φ) ṡ = Φᵀ b is a rank-6 update of the
//!    identity, solved by Woodbury's identity (one 6 × 6 solve, three N × N products);
//! 2. it hands G_e,k and the step's q̄ and U to the elastic thread ([`super::elastic`]), which
//!    advances z = [η; η̇] over r sub-steps h = H/r by the exact solution of
//!    ż = A z + B g(t), A = [[0, I], [−Ω² + q̄₀ J_η^e, (q̄₀/U₀) J_η̇^e]]: the matrix exponential
//!    and φ-functions of hA ([`super::exponential`]) carry the structural stiffness, the modal
//!    aerodynamic stiffness and damping and their coupling between modes, at any ω h. The
//!    forcing g is the rest of G_e, G̃ = G_e − feedback, extrapolated quadratically from the
//!    last three macro steps, plus the drift of the feedback from the reference (q̄₀, U₀),
//!    re-evaluated at each sub-step's start and held over it. The rigid rows of the feedback
//!    are integrated exactly over the step and returned as an impulse;
//! 3. meanwhile the main thread advances s_r, R and Θ by fourth-order Adams–Bashforth over
//!    the macro step, on the part of ṡ_r that does not move with the elastic motion, predicts
//!    (η, η̇) at t_{k+1} by one oscillator step under G_e extrapolated linearly, and evaluates
//!    G_{k+1} at that predicted state — the expensive right-hand side overlaps the elastic
//!    propagation;
//! 4. the two meet at the step boundary (one exchange per macro step, through a pair of
//!    single-slot channels that pass preallocated buffers back and forth: no allocation in the
//!    loop), and G_{k+1} is corrected for the difference between the predicted and the
//!    propagated elastic state with the aeroelastic feedback matrices. The order of operations
//!    is fixed, so a run is deterministic: the same inputs give bit-identical states.
//!
//! When q̄ or q̄/U drift from the propagator's reference by more than
//! [`super::REFRESH_TOLERANCE`], a worker thread rebuilds the propagator for the new condition;
//! it is installed [`super::REFRESH_LAG_S`] of simulated time after the request (the step
//! waits for it if it is late), so that the result does not depend on the machine.
//!
//! # Error terms
//!
//! - The elastic block itself: none beyond round-off (no stability limit in ω h; an undamped
//!   mode keeps its energy, a damped or unstable one decays or grows at its eigenvalue's rate).
//! - The drift held over a sub-step: a mode keeps sin(ω h)/(ω h) of the drift's damping, so
//!   the damping of a mode with ω h ≫ 1 is in error by at most the refresh tolerance times its
//!   aerodynamic damping, and that of a mode with ω h ≪ 1 by (ω h)²/6 of it. Sub-steps shrink
//!   h for this term only; measured, they change nothing visible
//!   (`multirate_converges_to_the_reference`), hence one by default.
//! - The rest G̃ (rigid–elastic coupling, nonlinear aerodynamics, gravity, inertia): its
//!   quadratic extrapolation over H, O(H³) per step; the rigid body's Adams–Bashforth formula,
//!   O(H⁴) per step; the predicted state's error left after the linear correction, second
//!   order in the prediction error. Together O(H²) over a flight: the error halves from 1 to
//!   2 kHz by about four.
//! - The aeroelastic matrices are those of the start's state per unit q̄ and q̄/U: their
//!   dependence on the angle of attack and the deformation (drag terms, the strip geometry)
//!   is left to G̃. So is the stiffness force seen through the inertia change,
//!   Φᵀ ΔM Φ (I + Φᵀ ΔM Φ)⁻¹ [0; Ω² η], explicit and stiff: taking the frame at the start's
//!   deformation keeps ΔM to the change of the deformation since then.
//!
//! Control inputs are held over a macro step (zero-order hold); when they change, the
//! multistep histories, and G_k itself (evaluated during the previous step, with the controls
//! then), are moved to the new controls with the control effectiveness Φᵀ ∂b/∂u computed at
//! the start (lift is linear in the deflections; its weak dependence on the state is the error
//! left), so a step input costs no order. Before the first step the histories
//! are filled from x₀ − j H ẋ₀ (j = 1, 2).
//!
//! The stiffest retained mode's ω·h is reported by [`MultiRate::stiffest_omega_h`], the time a
//! step takes on each thread by [`MultiRate::step_times`].

use std::fmt;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use crossbeam_channel::{bounded, Receiver, Sender};
use faer::linalg::matmul::matmul;
use faer::{Accum, MatMut, MatRef, Par};
use nalgebra::{DMatrix, DVector, Matrix3xX, Matrix6, Vector3, Vector6};

pub use super::elastic::AeroelasticCondition;
use super::elastic::{AeroelasticFeedback, ElasticJob, ElasticPropagator, ElasticThread, PropagatorRefresh};
use crate::dynamics::{
    force_balance, Controls, DynamicsError, Environment, RigidState, Scratch, StateLayout,
};
use crate::frames::euler_rates;
use crate::linalg::{central_difference, dot};
use crate::modal::{symmetric_definite_eigen, ModalError};
use crate::model::{Model, Support};
use crate::structure::mass::MassTerms;

/// Rates of the production integrator.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MultiRateOptions {
    /// Coupling (rigid-body, macro-step) rate, Hz.
    pub coupling_rate_hz: f64,
    /// Elastic sub-steps per macro step, r: how often the drift of the aeroelastic feedback
    /// from the propagator's reference condition is re-evaluated (the propagation itself is
    /// exact at any step; [`MultiRate::elastic_substeps`] is the number in use).
    pub elastic_substeps: usize,
    /// How the elastic thread waits for the next macro step.
    pub handoff: Handoff,
    /// The core the elastic thread runs on (`None`: any).
    pub elastic_core: Option<usize>,
}

/// Elastic sub-steps per macro step unless asked otherwise: one. The elastic block is
/// propagated exactly, so sub-steps only re-evaluate the drift of the aeroelastic feedback from
/// the propagator's reference condition; measured against the RK4 reference, 4 or 16 of them
/// change the error of a doublet by less than 0.1 % (`multirate_converges_to_the_reference`).
pub const DEFAULT_ELASTIC_SUBSTEPS: usize = 1;

impl Default for MultiRateOptions {
    fn default() -> Self {
        Self {
            coupling_rate_hz: 1000.0,
            elastic_substeps: DEFAULT_ELASTIC_SUBSTEPS,
            handoff: Handoff::THROUGHPUT,
            elastic_core: None,
        }
    }
}

/// How long a thread polls a hand-off channel before it blocks: `spins` busy polls, then
/// `yields` polls that yield the processor. Polling saves the tens of microseconds a parked
/// thread takes to wake, which matters when steps follow each other back to back (batch runs,
/// lockstep); a real-time loop that sleeps most of each period should block almost at once, so
/// that the polling does not take a core from the other processes.
///
/// With `lead`, the elastic thread expects its jobs one macro step of wall time apart, as a
/// real-time plant sends them: it blocks until `lead` before the next is due and polls from
/// then on (for at most twice `lead`, then blocks), so that it is awake when the job comes —
/// waking a parked thread from an idle core took 100–200 µs on a 2-core VM, more than the
/// step's force balance it should overlap. Only for an elastic thread with a core of its own
/// (three cores or more): beside the controller, which polls for its state at the same time,
/// it blocks (`PACED`). Jobs that come earlier (lockstep faster than real time) find it
/// blocked and wake it as without `lead`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Handoff {
    /// Busy polls.
    pub spins: u32,
    /// Yielding polls after the busy ones.
    pub yields: u32,
    /// Real time: be polling this long before the next job is due.
    pub lead: Option<Duration>,
}

impl Handoff {
    /// Steps back to back: poll for a while.
    pub const THROUGHPUT: Self = Self { spins: 2_000, yields: 2_000, lead: None };
    /// Paced steps with idle time between: block after a short spin.
    pub const PACED: Self = Self { spins: 200, yields: 0, lead: None };
    /// Steps a short wait apart on a machine shared with other processes (a lockstep plant
    /// waits a round trip to its controller): poll yielding the processor, so that a thread
    /// that waits for a core gets it, then block.
    pub const YIELDING: Self = Self { spins: 0, yields: 3_000, lead: None };
    /// Real time at the coupling rate, on a core of its own: block, but be awake and polling
    /// 150 µs before the next job is due.
    pub const REAL_TIME: Self = Self { spins: 200, yields: 0, lead: Some(Duration::from_micros(150)) };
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

/// Where the macro steps' time goes, summed over the steps taken (s): the main thread's force
/// balance, the rest of its work, and its wait for the elastic thread; the elastic thread's
/// propagation and its wait for the next job. Each thread's three or two parts add up to the
/// wall time of the steps.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct StepTimes {
    /// Steps recorded.
    pub steps: u64,
    /// The next step's force balance (right-hand side and modal projection), main thread.
    pub force_balance_s: f64,
    /// Everything else on the main thread: the rigid body, predictor, hand-off, assembly.
    pub main_other_s: f64,
    /// The main thread waiting for the elastic result (beyond its own work).
    pub main_waiting_s: f64,
    /// The elastic thread propagating.
    pub elastic_propagation_s: f64,
    /// The elastic thread waiting for a job (or handing it back).
    pub elastic_waiting_s: f64,
    /// From the main thread's hand-over of a job to the elastic thread's start on it.
    pub elastic_pickup_s: f64,
}

impl StepTimes {
    fn record(
        &mut self,
        started: Instant,
        balancing: Instant,
        waiting: Instant,
        received: Instant,
        job: &ElasticJob,
    ) {
        let ended = Instant::now();
        let total = (ended - started).as_secs_f64();
        let balance = (waiting - balancing).as_secs_f64();
        let wait = (received - waiting).as_secs_f64();
        self.steps += 1;
        self.force_balance_s += balance;
        self.main_waiting_s += wait;
        self.main_other_s += total - balance - wait;
        self.elastic_propagation_s += job.propagation_s;
        self.elastic_pickup_s += job.pickup_s;
        self.elastic_waiting_s += (total - job.propagation_s).max(0.0);
    }

    /// Per step, µs: (force balance, other main work, main waiting, elastic propagation,
    /// elastic waiting, elastic pick-up).
    pub fn per_step_us(&self) -> [f64; 6] {
        let n = self.steps.max(1) as f64 / 1e6;
        [
            self.force_balance_s / n,
            self.main_other_s / n,
            self.main_waiting_s / n,
            self.elastic_propagation_s / n,
            self.elastic_waiting_s / n,
            self.elastic_pickup_s / n,
        ]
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

/// The free-free modal frame of the aircraft deformed as at the start, q_e,ref.
///
/// M(q_e) depends on q_e through the ω rows and columns; about the vacuum modes of M₀ the
/// inertia change of a statically deformed aircraft, ΔM = M(q_e) − M₀, would couple the
/// elastic modes' stiffness forces into the forcing G explicitly, a term of the size
/// ‖Φᵀ ΔM Φ‖ Ω² η (0.02 Ω² η for the notional GTM; with two fixed-point passes for ΔM V̇, a
/// wing at 3 % of its bending stiffness, ‖Φᵀ ΔM Φ‖ = 0.66, grew tenfold every 20 ms). The
/// modes of K x = λ M(q_e,ref) x leave only the change from the start's deformation,
/// M(q_e) − M(q_e,ref), to the forcing.
struct ModalFrame {
    /// Φ (N × N), M_ref-orthonormal modes, rigid ones first.
    phi: DMatrix<f64>,
    /// Φᵀ M_ref: s = Φᵀ M_ref V.
    phi_t_m: DMatrix<f64>,
    /// D (N_e × N_e): q_e = D η.
    d: DMatrix<f64>,
    /// ω_k² of the elastic modes.
    omega_squared: DVector<f64>,
    /// M(q_e,ref)'s varying parts, to subtract M_ref − M₀ from the evaluations' M(q_e) − M₀.
    reference: MassTerms,
}

impl ModalFrame {
    /// The frame at deformation `q_ref`, with unsteady strips' apparent mass at `density`.
    fn new(model: &Model, q_ref: &DVector<f64>, density: f64) -> Result<Self, MultiRateError> {
        let n_e = model.n_e();
        let mass = &model.structure.mass;
        let mut reference = MassTerms::new(n_e);
        mass.terms_into(q_ref, &DVector::zeros(n_e), &mut reference);
        let mut m_ref = mass.m0().clone();
        mass.assemble_into(&reference, &mut m_ref);
        if model.aero.lag_states() > 0 {
            m_ref += &model.aero.added_mass_per_density * density;
        }
        let mut k = DMatrix::zeros(6 + n_e, 6 + n_e);
        k.view_mut((6, 6), (n_e, n_e)).copy_from(&model.structure.stiffness);
        let (values, phi) = symmetric_definite_eigen(&k, &m_ref).map_err(MultiRateError::Modal)?;
        let phi_t_m = phi.transpose() * m_ref;
        let d = phi.view((6, 6), (n_e, n_e)).into_owned();
        let omega_squared = DVector::from_iterator(n_e, values[6..].iter().map(|w| w.max(0.0)));
        Ok(ModalFrame { phi, phi_t_m, d, omega_squared, reference })
    }
}

/// The change of the mass matrix from the frame's M_ref in the modal accelerations, solved
/// exactly by its low rank.
///
/// ΔM = M(q_e) − M_ref is nonzero only in the three ω rows and columns: with C = ΔM E_ω
/// (its ω columns) and R₀ = C − E_ω B (B the ω–ω block, counted once), ΔM = C E_ωᵀ + E_ω R₀ᵀ.
/// In the modes, Φᵀ ΔM Φ = P Q with P = [Φᵀ C, Φ_ωᵀ] (N × 6) and Q = [Φ_ω; R₀ᵀ Φ] (6 × N),
/// Φ_ω the ω rows of Φ, and (I + P Q)⁻¹ = I − P (I₆ + Q P)⁻¹ Q (Woodbury): one 6 × 6 solve and
/// three N × N products per evaluation, no lag and no iteration, for any size of ΔM.
struct InertiaCoupling {
    column: DVector<f64>,
    unit: DVector<f64>,
    /// C (N × 3).
    c: DMatrix<f64>,
    /// P = [Φᵀ C, Φ_ωᵀ] (N × 6).
    p: DMatrix<f64>,
    /// Qᵀ = [Φ_ωᵀ, Φᵀ R₀] (N × 6): its columns contiguous for the dot products.
    q_t: DMatrix<f64>,
}

impl InertiaCoupling {
    fn new(frame: &ModalFrame) -> Self {
        let n = frame.phi.nrows();
        let phi_omega_t = frame.phi.rows(3, 3).transpose();
        let mut p = DMatrix::zeros(n, 6);
        p.columns_mut(3, 3).copy_from(&phi_omega_t);
        let mut q_t = DMatrix::zeros(n, 6);
        q_t.columns_mut(0, 3).copy_from(&phi_omega_t);
        InertiaCoupling {
            column: DVector::zeros(n),
            unit: DVector::zeros(n),
            c: DMatrix::zeros(n, 3),
            p,
            q_t,
        }
    }

    /// `modal` ← (I + Φᵀ ΔM Φ)⁻¹ `modal`, ΔM at the q_e of the scratch's last evaluation.
    fn solve(&mut self, model: &Model, scratch: &Scratch, frame: &ModalFrame, modal: &mut DVector<f64>) {
        let (mass, n) = (&model.structure.mass, frame.phi.nrows());
        for j in 0..3 {
            self.unit[3 + j] = 1.0;
            self.column.fill(0.0);
            scratch.add_mass_change_times(model, 1.0, &self.unit, &mut self.column);
            mass.add_change_times(&frame.reference, -1.0, &self.unit, &mut self.column);
            self.unit[3 + j] = 0.0;
            self.c.set_column(j, &self.column);
        }
        // P[:, 0..3] = Φᵀ C.
        let phi = MatRef::from_column_major_slice(frame.phi.as_slice(), n, n);
        let c = MatRef::from_column_major_slice(self.c.as_slice(), n, 3);
        let p = MatMut::from_column_major_slice_mut(&mut self.p.as_mut_slice()[..3 * n], n, 3);
        matmul(p, Accum::Replace, phi.transpose(), c, 1.0, Par::Seq);
        // Φᵀ R₀ = Φᵀ C − Φ_ωᵀ B.
        for j in 0..3 {
            for i in 0..n {
                let correction: f64 = (0..3).map(|l| self.c[(3 + l, j)] * self.q_t[(i, l)]).sum();
                self.q_t[(i, 3 + j)] = self.p[(i, j)] - correction;
            }
        }
        let (p, q_t) = (self.p.as_slice(), self.q_t.as_slice());
        let k = Matrix6::from_fn(|i, j| {
            dot(&q_t[i * n..(i + 1) * n], &p[j * n..(j + 1) * n]) + if i == j { 1.0 } else { 0.0 }
        });
        let z = Vector6::from_fn(|i, _| dot(&q_t[i * n..(i + 1) * n], modal.as_slice()));
        if let Some(solved) = k.lu().solve(&z) {
            modal.gemv(-1.0, &self.p, &solved, 1.0);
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

/// How long each thread of the integrator blocks on an empty channel when it starts.
const WARM_UP_WAIT: Duration = Duration::from_micros(200);

/// Waits for a job due one `period` after `last` ([`Handoff::lead`]): blocks until `lead`
/// before it is due, then spins (`poller`, on a core of its own) until `lead` after it, then
/// blocks; blocks at once while the poller backs off.
fn receive_anticipating<T>(
    rx: &Receiver<T>,
    last: Instant,
    period: Duration,
    lead: Duration,
    poller: &mut schemas::timing::Poller,
) -> Result<T, crossbeam_channel::RecvError> {
    if !poller.may_poll() {
        return rx.recv();
    }
    let due = last + period;
    match rx.recv_deadline(due.checked_sub(lead).unwrap_or(due)) {
        Ok(value) => return Ok(value),
        Err(crossbeam_channel::RecvTimeoutError::Disconnected) => return Err(crossbeam_channel::RecvError),
        Err(crossbeam_channel::RecvTimeoutError::Timeout) => {}
    }
    let give_up = due + lead;
    poller.start();
    loop {
        match rx.try_recv() {
            Ok(value) => return Ok(value),
            Err(crossbeam_channel::TryRecvError::Disconnected) => return Err(crossbeam_channel::RecvError),
            Err(crossbeam_channel::TryRecvError::Empty) if Instant::now() < give_up => poller.pause(),
            Err(crossbeam_channel::TryRecvError::Empty) => return rx.recv(),
        }
    }
}

fn spawn_elastic_thread(
    mut elastic: ElasticThread,
    jobs: Receiver<Box<ElasticJob>>,
    results: Sender<Box<ElasticJob>>,
    ready: Sender<()>,
    handoff: Handoff,
    period: Duration,
    core: Option<usize>,
) -> std::io::Result<JoinHandle<()>> {
    std::thread::Builder::new().name("gtm-elastic".into()).spawn(move || {
        if let Some(core) = core {
            // Real time: its own core, and close timing of its wakes.
            if let Err(e) = schemas::timing::pin_to_cores(&[core]) {
                eprintln!("gtm-elastic: not pinned, {e}");
            }
            if let Err(e) = schemas::timing::prefer_low_latency() {
                eprintln!("gtm-elastic: {e}");
            }
        }
        // A thread's first blocking wait on a channel allocates its waiting context: wait once
        // here, before any job can come (the main thread waits for `ready`), not in a step.
        let _ = jobs.recv_timeout(WARM_UP_WAIT);
        if ready.send(()).is_err() {
            return;
        }
        let mut last: Option<Instant> = None;
        let mut poller = schemas::timing::Poller::spinning();
        loop {
            let received = match (handoff.lead, last) {
                (Some(lead), Some(at)) => receive_anticipating(&jobs, at, period, lead, &mut poller),
                _ => receive_spinning(&jobs, handoff),
            };
            let Ok(mut job) = received else { break };
            last = Some(Instant::now());
            elastic.advance(&mut job);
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
    /// Resolves the change of the mass matrix from M_ref in the modal accelerations.
    inertia: InertiaCoupling,
    x: DVector<f64>,
    modal: DVector<f64>,
    work: DVector<f64>,
    scratch: Scratch,
    job: Option<Box<ElasticJob>>,
    jobs: Option<Sender<Box<ElasticJob>>>,
    results: Receiver<Box<ElasticJob>>,
    thread: Option<JoinHandle<()>>,
    /// Rebuilds the elastic propagator when the flight condition drifts.
    refresh: PropagatorRefresh,
    times: StepTimes,
    /// [`Self::applied_force`].
    applied_force: Vector3<f64>,
    omega_max: f64,
    /// Φᵀ ∂b/∂u at the start (N × 4): surface columns per unit q̄, thrust column as is.
    control_effect: DMatrix<f64>,
    /// The aeroelastic feedback matrices (N × N_e): the rigid rows of the part of ṡ_r that
    /// the elastic thread integrates, and the correction of the predicted forcing.
    feedback: AeroelasticFeedback,
    /// Per mode over one macro step: cos ωH, sin ωH / ω, ω sin ωH, (1 − cos ωH)/ω²,
    /// (H − sin ωH/ω)/ω².
    macro_propagator: Vec<[f64; 6]>,
    /// G_e of the previous step (moved to the current controls), for the predictor's slope.
    previous_elastic_forcing: Option<DVector<f64>>,
    /// The predicted (η, η̇) at the end of the step in progress; then its error.
    predicted: (DVector<f64>, DVector<f64>),
    /// Unsteady strips' lag states and their driving three-quarter-chord angles.
    lags: LagStates,
    /// Whether `modal` holds G at the current state (evaluated during the last step).
    forcing_ready: bool,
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
        let layout = StateLayout::of(model);
        let density = match env.aerodynamics {
            true => env.atmosphere.density(-x0[StateLayout::POSITION + 2]),
            false => 0.0,
        };
        let frame =
            ModalFrame::new(model, &x0.rows(StateLayout::ELASTIC, model.n_e()).into_owned(), density)?;
        let macro_step = 1.0 / options.coupling_rate_hz;
        let mut scratch = Scratch::new(model);
        let feedback = aeroelastic_feedback(model, &frame, x0, u0, env, &mut scratch)?;
        let control_effect = control_effectiveness(model, &frame, x0, u0, env, &mut scratch)?;
        let omega_max = frame.omega_squared.iter().cloned().fold(0.0, f64::max).sqrt();
        let substeps = options.elastic_substeps;
        let macro_propagator: Vec<[f64; 6]> =
            frame.omega_squared.iter().map(|w2| propagator(*w2, macro_step)).collect();
        let sub_step = macro_step / substeps as f64;
        let condition = flight_condition(x0, &layout, env, 0.0);
        let omega_squared = frame.omega_squared.as_slice().to_vec();
        let propagator = ElasticPropagator::new(&omega_squared, &feedback, condition, sub_step)?;
        let elastic = ElasticThread::new(macro_step, substeps, Box::new(propagator), &feedback);
        let refresh =
            PropagatorRefresh::spawn(omega_squared, feedback.clone(), sub_step, condition, macro_step)?;
        let (job_tx, job_rx) = bounded::<Box<ElasticJob>>(1);
        let (result_tx, result_rx) = bounded::<Box<ElasticJob>>(1);
        let (ready_tx, ready_rx) = bounded::<()>(1);
        let thread = spawn_elastic_thread(
            elastic,
            job_rx,
            result_tx,
            ready_tx,
            options.handoff,
            Duration::from_secs_f64(macro_step),
            options.elastic_core,
        )
        .map_err(|_| MultiRateError::ElasticThread)?;
        // The same once-only allocation on this side (no job is in flight yet).
        ready_rx.recv().map_err(|_| MultiRateError::ElasticThread)?;
        let _ = result_rx.recv_timeout(WARM_UP_WAIT);
        let n_e = layout.n_e;
        let rigid = RigidState::of(&layout, x0);
        let s = &frame.phi_t_m * x0.rows(layout.velocity(), layout.n_dof());
        let eta = frame
            .d
            .clone()
            .lu()
            .solve(&x0.rows(StateLayout::ELASTIC, n_e).into_owned())
            .ok_or(MultiRateError::Modal(ModalError::MassNotPositiveDefinite))?;
        let job = ElasticJob::new(eta, s.rows(6, n_e).into_owned());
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
            inertia: InertiaCoupling::new(&frame),
            x: x0.clone(),
            modal: DVector::zeros(n),
            work: DVector::zeros(n),
            scratch,
            job: Some(Box::new(job)),
            jobs: Some(job_tx),
            results: result_rx,
            thread: Some(thread),
            refresh,
            times: StepTimes::default(),
            applied_force: Vector3::zeros(),
            omega_max,
            frame,
            control_effect,
            feedback,
            macro_propagator,
            previous_elastic_forcing: None,
            predicted: (DVector::zeros(n_e), DVector::zeros(n_e)),
            lags: LagStates::new(x0.rows(layout.lag(), layout.n_lag).into_owned(), layout.lag_strips()),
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
        let initial_force = self.scratch.loads().force;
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
            let condition = flight_condition(&self.x, &self.layout, env, t);
            let eta = &d_inverse * self.x.rows(StateLayout::ELASTIC, n_e);
            let eta_dot =
                (self.frame.phi_t_m.rows(6, n_e) * self.x.rows(self.layout.velocity(), n)).into_owned();
            self.modal_forcing(model, u0, env, t, &eta)?;
            let rest = self.rigid_rest(condition, &eta, &eta_dot);
            let rigid = RigidState::of(&self.layout, &self.x);
            history[j - 1] = Some(RigidRates {
                momentum: rest,
                position: rigid.direction_cosines().transpose() * rigid.v,
                euler: euler_rates(rigid.euler.x, rigid.euler.y, &rigid.omega),
            });
            self.prime_elastic_history(eta, eta_dot, condition)?;
        }
        self.rigid_history = history;
        self.x = x0;
        self.applied_force = initial_force;
        self.previous_controls = Some(*u0);
        Ok(())
    }

    /// Hands the elastic thread the forcing of the step before the first one.
    fn prime_elastic_history(
        &mut self,
        eta: DVector<f64>,
        eta_dot: DVector<f64>,
        condition: AeroelasticCondition,
    ) -> Result<(), MultiRateError> {
        let n_e = self.layout.n_e;
        let mut job = self.job.take().ok_or(MultiRateError::ElasticThread)?;
        let (eta_now, eta_dot_now) = (job.eta.clone(), job.eta_dot.clone());
        job.forcing.copy_from(&self.modal.rows(6, n_e));
        job.eta.copy_from(&eta);
        job.eta_dot.copy_from(&eta_dot);
        job.condition = condition;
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

    /// Elastic sub-steps per macro step in use: the options' number (the propagation is exact
    /// at any ω h; the sub-steps re-evaluate the drift of the aeroelastic feedback from the
    /// propagator's reference condition).
    pub fn elastic_substeps(&self) -> usize {
        self.substeps
    }

    /// How many times the elastic propagator was rebuilt for a new flight condition.
    pub fn propagator_refreshes(&self) -> u64 {
        self.refresh.refreshes()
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
    /// sub-step (the exact propagation of the elastic block has no stability limit in either).
    pub fn stiffest_omega_h(&self) -> (f64, f64) {
        (self.omega_max * self.macro_step, self.omega_max * self.macro_step / self.substeps as f64)
    }

    /// Frequency of the stiffest retained elastic mode, Hz.
    pub fn stiffest_mode_hz(&self) -> f64 {
        self.omega_max / std::f64::consts::TAU
    }

    /// Advances one macro step with the controls `u` held.
    pub fn step(&mut self, model: &Model, u: &Controls, env: &Environment) -> Result<(), MultiRateError> {
        let started = Instant::now();
        let n_e = self.layout.n_e;
        let condition = flight_condition(&self.x, &self.layout, env, self.time);
        let mut job = self.job.take().ok_or(MultiRateError::ElasticThread)?;
        self.refresh.poll(self.steps, condition, &mut job)?;
        let changed = self.shift_history_to(u, condition.dynamic_pressure, &mut job.history_shift);
        if !self.forcing_ready {
            self.modal_forcing(model, u, env, self.time, &job.eta)?;
        } else if changed {
            // G_k was evaluated, during the last step, with the controls held then.
            self.modal += &self.control_change;
        }
        job.forcing.copy_from(&self.modal.rows(6, n_e));
        job.condition = condition;
        let rigid_rest = self.rigid_rest(condition, &job.eta, &job.eta_dot);
        let predicted_impulse = (self.modal.fixed_rows::<6>(0) - rigid_rest) * self.macro_step;
        self.predict_elastic(&job.eta, &job.eta_dot, changed);
        job.handed_at = Some(Instant::now());
        self.jobs
            .as_ref()
            .ok_or(MultiRateError::ElasticThread)?
            .send(job)
            .map_err(|_| MultiRateError::ElasticThread)?;
        // While the elastic thread works: the rigid part, and the forcing of the next step at a
        // predicted elastic state (this step's forcing held over H), corrected with the
        // aeroelastic feedback matrices once the sub-stepped result is back.
        self.advance_rigid(rigid_rest);
        self.lags.advance(model, self.macro_step, condition);
        let (eta_p, eta_dot_p) =
            (std::mem::take(&mut self.predicted.0), std::mem::take(&mut self.predicted.1));
        self.assemble(&eta_p, &eta_dot_p, self.rigid_momentum + predicted_impulse);
        let next = self.time + self.macro_step;
        let balancing = Instant::now();
        self.modal_forcing(model, u, env, next, &eta_p)?;
        let at_next = flight_condition(&self.x, &self.layout, env, next);
        let waiting = Instant::now();
        let mut job = receive_spinning(&self.results, Handoff::THROUGHPUT)
            .map_err(|_| MultiRateError::ElasticThread)?;
        let received = Instant::now();
        self.refresh.retire(job.install.take());
        self.rigid_momentum += Vector6::from_column_slice(&job.rigid_impulse);
        self.predicted = (eta_p, eta_dot_p);
        self.predicted.0 -= &job.eta;
        self.predicted.1 -= &job.eta_dot;
        self.modal.gemv(-at_next.dynamic_pressure, &self.feedback.stiffness, &self.predicted.0, 1.0);
        self.modal.gemv(-at_next.pressure_over_speed, &self.feedback.damping, &self.predicted.1, 1.0);
        self.applied_force.gemv(
            -at_next.dynamic_pressure,
            &self.feedback.force_stiffness,
            &self.predicted.0,
            1.0,
        );
        self.applied_force.gemv(
            -at_next.pressure_over_speed,
            &self.feedback.force_damping,
            &self.predicted.1,
            1.0,
        );
        self.assemble(&job.eta, &job.eta_dot, self.rigid_momentum);
        self.times.record(started, balancing, waiting, received, &job);
        self.job = Some(job);
        self.forcing_ready = true;
        self.time = next;
        self.steps += 1;
        Ok(())
    }

    /// The applied loads' force resultant (gravity, thrust, aerodynamics) in body axes at the
    /// current state, N, as the integrator's forcing has it: evaluated at the predicted state
    /// of the step's force balance and corrected with the aeroelastic feedback for the
    /// difference from the propagated elastic state. What is left is the rigid part of the
    /// prediction (its impulse differs from the propagated one by O(H²): 10⁻⁵ of the weight
    /// in a 0.5° elevator doublet). Before the first step, at the initial state. It saves a
    /// second force balance per step for the air data and load factor a plant publishes.
    pub fn applied_force(&self) -> Vector3<f64> {
        self.applied_force
    }

    /// Where the steps' time went so far, summed over the steps.
    pub fn step_times(&self) -> StepTimes {
        self.times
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
        self.applied_force = self.scratch.loads().force;
        self.lags.drive(self.scratch.aero().three_quarter_alpha());
        // ṡ = Φᵀ M_ref V̇ from M(q_e) V̇ = b, exactly: (I + Φᵀ ΔM Φ) ṡ = Φᵀ b.
        self.modal.gemv_tr(1.0, &self.frame.phi, self.scratch.balance(), 0.0);
        self.inertia.solve(model, &self.scratch, &self.frame, &mut self.modal);
        for k in 0..eta.len() {
            self.modal[6 + k] += self.frame.omega_squared[k] * eta[k];
        }
        Ok(())
    }

    /// The part of ṡ_r that does not move with the elastic motion: G_r minus the rigid rows of
    /// the aeroelastic feedback at (η, η̇), which the elastic thread integrates instead.
    fn rigid_rest(
        &self,
        condition: AeroelasticCondition,
        eta: &DVector<f64>,
        eta_dot: &DVector<f64>,
    ) -> Vector6<f64> {
        let mut rest: Vector6<f64> = self.modal.fixed_rows::<6>(0).into_owned();
        rest.gemv(-condition.dynamic_pressure, &self.feedback.stiffness.fixed_rows::<6>(0), eta, 1.0);
        rest.gemv(-condition.pressure_over_speed, &self.feedback.damping.fixed_rows::<6>(0), eta_dot, 1.0);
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
        self.x.rows_mut(layout.lag(), layout.n_lag).copy_from(&self.lags.value);
    }
}

/// Unsteady strips' lag states λ = [λ₁; …; λ_P] on the main thread, advanced over each macro
/// step exactly for their own decay, λ̇ᵢ = βᵢ (α_¾ − λᵢ) with βᵢ = bᵢ U/b at the step's
/// airspeed, under α_¾ extrapolated linearly from its last two evaluations (docs/model.md
/// §17): stable at any βᵢ H, second order in the drive.
struct LagStates {
    value: DVector<f64>,
    /// α_¾ at the last two evaluations of the forcing, newest first (none: quasi-steady).
    drive: [DVector<f64>; 2],
    evaluations: usize,
}

impl LagStates {
    fn new(value: DVector<f64>, strips: usize) -> Self {
        LagStates { value, drive: [DVector::zeros(strips), DVector::zeros(strips)], evaluations: 0 }
    }

    /// Records the α_¾ of an evaluation of the forcing.
    fn drive(&mut self, alpha: &DVector<f64>) {
        if self.value.is_empty() {
            return;
        }
        self.drive.swap(0, 1);
        self.drive[0].copy_from(alpha);
        self.evaluations += 1;
    }

    /// λ over one step h at the step's flight condition.
    fn advance(&mut self, model: &Model, h: f64, condition: AeroelasticCondition) {
        if self.value.is_empty() || condition.pressure_over_speed <= 0.0 {
            return;
        }
        let speed = condition.dynamic_pressure / condition.pressure_over_speed;
        let strips = self.drive[0].len();
        let has_slope = self.evaluations >= 2;
        for (i, (_, b_i)) in model.aero.theory.wagner().iter().enumerate() {
            for k in 0..strips {
                let chord = model.aero.chord[k];
                if chord <= 0.0 {
                    continue;
                }
                let beta = b_i * speed / (0.5 * chord);
                let decay = (-beta * h).exp();
                let (now, before) = (self.drive[0][k], self.drive[1][k]);
                let slope = if has_slope { (now - before) / h } else { 0.0 };
                let lag = &mut self.value[i * strips + k];
                *lag = decay * *lag + (1.0 - decay) * now + slope * (h - (1.0 - decay) / beta);
            }
        }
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

/// q̄ and q̄/U from the airspeed U at the body origin (zero without aerodynamics).
fn flight_condition(
    x: &DVector<f64>,
    layout: &StateLayout,
    env: &Environment,
    t: f64,
) -> AeroelasticCondition {
    let rigid = RigidState::of(layout, x);
    let wind =
        env.wind.map(|w| rigid.direction_cosines() * w.velocity_ned(&rigid.position, t)).unwrap_or_default();
    let speed = (rigid.v - wind).norm();
    let dynamic_pressure = 0.5 * env.atmosphere.density(-rigid.position.z) * speed * speed;
    match env.aerodynamics && speed > 0.0 {
        true => AeroelasticCondition { dynamic_pressure, pressure_over_speed: dynamic_pressure / speed },
        false => AeroelasticCondition { dynamic_pressure: 0.0, pressure_over_speed: 0.0 },
    }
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
    let q_bar = flight_condition(x0, &layout, env, 0.0).dynamic_pressure;
    let mut effect = DMatrix::zeros(layout.n_dof(), 4);
    let base = u0.to_array();
    for k in 0..4 {
        let delta = if k == 0 { 1.0 } else { 1e-4 };
        let scale = if k == 0 { 1.0 } else { q_bar };
        if scale <= 0.0 {
            continue;
        }
        // The central difference accumulated as s f(+δ) − s f(−δ), s = 1/(2 δ q̄), rather
        // than by `linalg::central_difference`'s (f(+δ) − f(−δ))/(2 δ q̄): the two differ in
        // the last bit, and the production integrator's logs are kept bit-identical.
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
) -> Result<AeroelasticFeedback, MultiRateError> {
    let layout = StateLayout::of(model);
    let n_e = layout.n_e;
    let condition = flight_condition(x0, &layout, env, 0.0);
    let (q_bar, over_speed) = (condition.dynamic_pressure, condition.pressure_over_speed);
    if q_bar <= 0.0 {
        let (zero, force) = (DMatrix::zeros(layout.n_dof(), n_e), Matrix3xX::zeros(n_e));
        return Ok(AeroelasticFeedback {
            stiffness: zero.clone(),
            damping: zero,
            force_stiffness: force.clone(),
            force_damping: force,
        });
    }
    let d_inverse =
        frame.d.clone().try_inverse().ok_or(MultiRateError::Modal(ModalError::MassNotPositiveDefinite))?;
    let aero_only = Environment { gravity: false, ..*env };
    let thrustless = Controls { thrust_n: 0.0, ..*u0 };
    let n = layout.n_dof();
    // [G; F]: the modal forcing and the applied force's resultant in body axes.
    let mut elastic_forcing = |x: &DVector<f64>| -> Result<DVector<f64>, MultiRateError> {
        force_balance(model, x, &thrustless, &aero_only, 0.0, scratch)?;
        let mut out = DVector::zeros(n + 3);
        out.rows_mut(0, n).gemv_tr(1.0, &frame.phi, scratch.balance(), 0.0);
        let eta = &d_inverse * x.rows(StateLayout::ELASTIC, n_e);
        for k in 0..n_e {
            out[6 + k] += frame.omega_squared[k] * eta[k];
        }
        out.fixed_rows_mut::<3>(n).copy_from(&scratch.loads().force);
        Ok(out)
    };
    let mut stiffness = DMatrix::zeros(n + 3, n_e);
    let mut damping = DMatrix::zeros(n + 3, n_e);
    let delta = 1e-4;
    for k in 0..n_e {
        let d = central_difference(delta, q_bar, |h| {
            let mut x = x0.clone();
            x.rows_mut(StateLayout::ELASTIC, n_e).axpy(h, &frame.d.column(k), 1.0);
            elastic_forcing(&x)
        })?;
        stiffness.set_column(k, &d);
        let d = central_difference(delta, over_speed, |h| {
            let mut x = x0.clone();
            x.rows_mut(layout.velocity(), layout.n_dof()).axpy(h, &frame.phi.column(6 + k), 1.0);
            elastic_forcing(&x)
        })?;
        damping.set_column(k, &d);
    }
    Ok(AeroelasticFeedback {
        force_stiffness: stiffness.fixed_rows::<3>(n).into_owned(),
        force_damping: damping.fixed_rows::<3>(n).into_owned(),
        stiffness: stiffness.rows(0, n).into_owned(),
        damping: damping.rows(0, n).into_owned(),
    })
}
