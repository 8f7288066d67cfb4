//! The elastic thread of the multi-rate integrator: exact propagation of the elastic modes
//! with their aerodynamic stiffness and damping (docs/model.md §15).
//!
//! In the vacuum modes the elastic coordinates obey η̈ = −Ω² η + G_e, and the part of G_e that
//! moves with the elastic motion itself is the aeroelastic feedback q̄ J_η η + (q̄/U) J_η̇ η̇
//! (`J_η`, `J_η̇`: its derivatives per unit q̄ and per unit q̄/U, computed once at the start).
//! With z = [η; η̇] the elastic block is linear,
//!
//!   ż = A z + B g(t),   A = [[0, I], [−Ω² + q̄₀ J_η, (q̄₀/U₀) J_η̇]],   B = [0; I],
//!
//! exact at a reference flight condition (q̄₀, U₀). Over a sub-step h, g is the rest of G_e,
//! quadratic in time, plus the drift of the feedback from the reference,
//! (q̄ − q̄₀) J_η η + (q̄/U − q̄₀/U₀) J_η̇ η̇, held at its value at the sub-step's start. The
//! propagator [`ElasticPropagator`] is exact for that forcing: every mode's structural and
//! aerodynamic stiffness and damping and their coupling between modes are integrated exactly,
//! with no limit on ω h. The rigid rows of the feedback are integrated exactly over the
//! sub-step too, at the current q̄ and U, and returned as an impulse.
//!
//! The propagator is rebuilt for a new reference when q̄ or q̄/U drift from it by more than
//! [`REFRESH_TOLERANCE`]: on a worker thread of its own ([`PropagatorRefresh`]), requested at a
//! step and installed a fixed number of steps later, so that a run stays deterministic.

use std::thread::JoinHandle;
use std::time::Instant;

use crossbeam_channel::{bounded, Receiver, Sender};
use faer::Mat;
use nalgebra::{DMatrix, DVector, DVectorView, DVectorViewMut, Matrix3xX};

use super::exponential::phi_functions;
use super::multirate::MultiRateError;
use crate::linalg::matvec_into;

/// Relative drift of q̄ or of q̄/U from the propagator's reference beyond which it is rebuilt.
///
/// The drift's part of the feedback is held over each sub-step: a mode keeps the fraction
/// sin(ω h)/(ω h) of the drift's damping, so the damping of a stiff mode (ω h ≫ 1) is in error
/// by at most this fraction of its aerodynamic damping, and that of the modes with ω h ≪ 1 by
/// (ω h)²/6 of it.
pub const REFRESH_TOLERANCE: f64 = 0.01;

/// Simulated time between a refresh's request and its installation, s: the worker has this
/// long to build the propagator (tens of milliseconds of one core at n = 12); the step that
/// installs it waits for it if it is late, so the result never depends on the machine.
pub const REFRESH_LAG_S: f64 = 0.1;

/// A flight condition as the aeroelastic feedback sees it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AeroelasticCondition {
    /// q̄, Pa.
    pub dynamic_pressure: f64,
    /// q̄/U, Pa s/m.
    pub pressure_over_speed: f64,
}

impl AeroelasticCondition {
    /// The larger relative change of q̄ and of q̄/U from `reference` (infinite from a zero
    /// reference to a non-zero condition).
    pub fn drift_from(&self, reference: &AeroelasticCondition) -> f64 {
        let relative = |now: f64, then: f64| match (now == then, then == 0.0) {
            (true, _) => 0.0,
            (false, true) => f64::INFINITY,
            (false, false) => (now / then - 1.0).abs(),
        };
        relative(self.dynamic_pressure, reference.dynamic_pressure)
            .max(relative(self.pressure_over_speed, reference.pressure_over_speed))
    }
}

/// The modal aeroelastic feedback matrices: ∂G/∂η per unit q̄ and ∂G/∂η̇ per unit q̄/U.
#[derive(Clone, Debug)]
pub struct AeroelasticFeedback {
    /// ∂G/∂η per unit q̄ (N × N_e: rigid rows, then elastic rows).
    pub stiffness: DMatrix<f64>,
    /// ∂G/∂η̇ per unit q̄/U (N × N_e).
    pub damping: DMatrix<f64>,
    /// The applied force's resultant in body axes: ∂F/∂η per unit q̄ (3 × N_e).
    pub force_stiffness: Matrix3xX<f64>,
    /// ∂F/∂η̇ per unit q̄/U (3 × N_e).
    pub force_damping: Matrix3xX<f64>,
}

/// The exact propagator of the elastic block over one sub-step, at a reference condition.
///
/// With the extended vector e = [η; η̇; g₀; g₁; g₂] (5 N_e: the elastic state and the forcing
/// g₀ + g₁ τ + g₂ τ² over the sub-step), the state after the sub-step is `transition` e, and
/// the integral of the rigid rows of the feedback over it is q̄ (`impulse` e)[0..6] +
/// (q̄/U) (`impulse` e)[6..12].
pub struct ElasticPropagator {
    /// The condition at which the aerodynamic part of the block is exact.
    pub reference: AeroelasticCondition,
    /// [φ₀ | h φ₁ B, h² φ₂ B, 2 h³ φ₃ B] of hA (2 N_e × 5 N_e).
    transition: DMatrix<f64>,
    /// ([J_η^r, 0; 0, J_η̇^r] [h φ₁ | h² φ₂ B, h³ φ₃ B, 2 h⁴ φ₄ B])ᵀ (5 N_e × 12, stored
    /// transposed so that each of its 12 products is one contiguous dot product).
    impulse_t: DMatrix<f64>,
}

impl ElasticPropagator {
    /// Builds the propagator over sub-steps of `h` seconds for modes `omega_squared` (ω², one
    /// per elastic mode) with the aeroelastic `feedback` at `reference`.
    ///
    /// The φ-functions are computed in balanced coordinates [Ω η; η̇], in which ‖hA‖ is of
    /// the order of ω_max h, and transformed back.
    pub fn new(
        omega_squared: &[f64],
        feedback: &AeroelasticFeedback,
        reference: AeroelasticCondition,
        h: f64,
    ) -> Result<Self, MultiRateError> {
        let m = omega_squared.len();
        let scale: Vec<f64> =
            omega_squared.iter().map(|w2| if *w2 > 0.0 { w2.sqrt() } else { 1.0 }).collect();
        let balance = |i: usize| if i < m { scale[i] } else { 1.0 };
        let (q0, c0) = (reference.dynamic_pressure, reference.pressure_over_speed);
        let mut a = Mat::<f64>::zeros(2 * m, 2 * m);
        for i in 0..m {
            a[(i, m + i)] = h * scale[i];
            for j in 0..m {
                let structural = if i == j { omega_squared[i] } else { 0.0 };
                a[(m + i, j)] = h * (q0 * feedback.stiffness[(6 + i, j)] - structural) / scale[j];
                a[(m + i, m + j)] = h * c0 * feedback.damping[(6 + i, j)];
            }
        }
        let phi = phi_functions(a.as_ref()).ok_or_else(|| MultiRateError::Option {
            field: "flight condition",
            reason: format!("q̄ = {q0} Pa, q̄/U = {c0} Pa s/m: the elastic block is not finite"),
        })?;
        // φ_k(hA) = S⁻¹ φ_k(hÃ) S with S = diag(Ω, I); B picks the η̇ columns, where S is 1.
        let full = |k: usize, i: usize, j: usize| phi.phi[k][(i, j)] * balance(j) / balance(i);
        let forced = |k: usize, i: usize, j: usize| phi.phi[k][(i, m + j)] / balance(i);
        let mut transition = DMatrix::zeros(2 * m, 5 * m);
        let mut integral = DMatrix::zeros(2 * m, 5 * m);
        for i in 0..2 * m {
            for j in 0..2 * m {
                transition[(i, j)] = full(0, i, j);
                integral[(i, j)] = h * full(1, i, j);
            }
            for (l, (c_state, c_integral)) in
                [(h, h * h), (h * h, h * h * h), (2.0 * h * h * h, 2.0 * h * h * h * h)].iter().enumerate()
            {
                for j in 0..m {
                    transition[(i, (2 + l) * m + j)] = c_state * forced(l + 1, i, j);
                    integral[(i, (2 + l) * m + j)] = c_integral * forced(l + 2, i, j);
                }
            }
        }
        let mut rigid = DMatrix::zeros(12, 2 * m);
        rigid.view_mut((0, 0), (6, m)).copy_from(&feedback.stiffness.rows(0, 6));
        rigid.view_mut((6, m), (6, m)).copy_from(&feedback.damping.rows(0, 6));
        Ok(ElasticPropagator { reference, transition, impulse_t: (rigid * integral).transpose() })
    }

    /// One sub-step: the elastic state in `extended[..2 N_e]` is advanced in place under the
    /// forcing in `extended[2 N_e..]`; `next` (2 N_e) is working memory; the rigid impulse per
    /// unit q̄ and per unit q̄/U goes into `impulse` (12).
    fn step(&self, extended: &mut [f64], next: &mut [f64], impulse: &mut [f64; 12]) {
        let n2 = next.len();
        let e = DVectorView::from_slice(extended, extended.len());
        let mut i = DVectorViewMut::from_slice(impulse, 12);
        i.gemv_tr(1.0, &self.impulse_t, &e, 0.0);
        matvec_into(next, &self.transition, extended);
        extended[..n2].copy_from_slice(next);
    }
}

/// What crosses between the threads once per macro step (preallocated, passed back and forth).
pub(super) struct ElasticJob {
    /// G_e at t_k.
    pub forcing: DVector<f64>,
    /// Φ_eᵀ (∂b/∂u) Δu when the controls changed at this step (moves the history to them).
    pub history_shift: DVector<f64>,
    /// (η, η̇): at t_k on the way in, at t_{k+1} on the way back.
    pub eta: DVector<f64>,
    pub eta_dot: DVector<f64>,
    /// The step's flight condition.
    pub condition: AeroelasticCondition,
    /// Only record the history (the forcing is that of the step before the first one).
    pub prime: bool,
    /// A propagator to install before the step; on the way back, the one it replaced.
    pub install: Option<Box<ElasticPropagator>>,
    /// Out: ∫ of the rigid rows of the aeroelastic feedback over the step, the part of ṡ_r
    /// that moves with the elastic motion.
    pub rigid_impulse: [f64; 6],
    /// Out: how long the propagation took, s.
    pub propagation_s: f64,
    /// When the main thread handed it over.
    pub handed_at: Option<Instant>,
    /// Out: how long the elastic thread took to pick it up, s.
    pub pickup_s: f64,
}

impl ElasticJob {
    pub fn new(eta: DVector<f64>, eta_dot: DVector<f64>) -> Self {
        let n_e = eta.len();
        ElasticJob {
            forcing: DVector::zeros(n_e),
            history_shift: DVector::zeros(n_e),
            eta,
            eta_dot,
            condition: AeroelasticCondition { dynamic_pressure: 0.0, pressure_over_speed: 0.0 },
            prime: false,
            install: None,
            rigid_impulse: [0.0; 6],
            propagation_s: 0.0,
            handed_at: None,
            pickup_s: 0.0,
        }
    }
}

/// The elastic thread's state: its propagator, the feedback's elastic rows and its working
/// vectors.
pub(super) struct ElasticThread {
    macro_step: f64,
    substeps: usize,
    propagator: Box<ElasticPropagator>,
    /// J_ηᵀ and J_η̇ᵀ of the elastic rows (N_e × N_e each, transposed for contiguous dots).
    stiffness_t: DMatrix<f64>,
    damping_t: DMatrix<f64>,
    /// G̃ = G_e − feedback at t_k, and at the two steps before.
    rest: Vec<f64>,
    previous_rest: Vec<f64>,
    previous_rest2: Vec<f64>,
    /// How many previous steps the history holds (0, 1 or 2).
    history: usize,
    slope: Vec<f64>,
    curvature: Vec<f64>,
    /// [η; η̇; g₀; g₁; g₂] of the sub-step.
    extended: Vec<f64>,
    next: Vec<f64>,
    /// J_η η and J_η̇ η̇ at the sub-step's start (the feedback per unit q̄ and per unit q̄/U).
    per_pressure: DVector<f64>,
    per_pressure_over_speed: DVector<f64>,
}

impl ElasticThread {
    pub fn new(
        macro_step: f64,
        substeps: usize,
        propagator: Box<ElasticPropagator>,
        feedback: &AeroelasticFeedback,
    ) -> Self {
        let n_e = feedback.stiffness.ncols();
        ElasticThread {
            macro_step,
            substeps,
            propagator,
            stiffness_t: feedback.stiffness.rows(6, n_e).transpose(),
            damping_t: feedback.damping.rows(6, n_e).transpose(),
            rest: vec![0.0; n_e],
            previous_rest: vec![0.0; n_e],
            previous_rest2: vec![0.0; n_e],
            history: 0,
            slope: vec![0.0; n_e],
            curvature: vec![0.0; n_e],
            extended: vec![0.0; 5 * n_e],
            next: vec![0.0; 2 * n_e],
            per_pressure: DVector::zeros(n_e),
            per_pressure_over_speed: DVector::zeros(n_e),
        }
    }

    /// J_η η and J_η̇ η̇ of the elastic rows at the state in `self.extended`: the feedback at
    /// any condition is q̄ J_η η + (q̄/U) J_η̇ η̇ of these two.
    fn feedback_parts(&mut self) {
        let n_e = self.rest.len();
        let eta = DVectorView::from_slice(&self.extended[..n_e], n_e);
        self.per_pressure.gemv_tr(1.0, &self.stiffness_t, &eta, 0.0);
        let eta_dot = DVectorView::from_slice(&self.extended[n_e..2 * n_e], n_e);
        self.per_pressure_over_speed.gemv_tr(1.0, &self.damping_t, &eta_dot, 0.0);
    }

    /// The elastic rows of the feedback at a condition (a, b) = (q̄, q̄/U) or a difference of
    /// two, from the last [`Self::feedback_parts`].
    fn feedback(&self, k: usize, a: f64, b: f64) -> f64 {
        a * self.per_pressure[k] + b * self.per_pressure_over_speed[k]
    }

    /// Pushes the current G̃ into the history.
    fn remember_rest(&mut self) {
        std::mem::swap(&mut self.previous_rest, &mut self.previous_rest2);
        self.previous_rest.copy_from_slice(&self.rest);
        self.history = (self.history + 1).min(2);
    }

    /// Advances the job's (η, η̇) over one macro step in place.
    ///
    /// The forcing's part that does not move with the elastic motion, G̃ = G_e − feedback at
    /// (η_k, η̇_k), is extrapolated quadratically from the last three macro steps; the drift of
    /// the feedback from the propagator's reference is re-evaluated at every sub-step's start
    /// and held over it; the rest of the feedback is inside the propagator.
    pub fn advance(&mut self, job: &mut ElasticJob) {
        let started = Instant::now();
        job.pickup_s = job.handed_at.map_or(0.0, |at| (started - at).as_secs_f64());
        self.propagate(job);
        job.propagation_s = started.elapsed().as_secs_f64();
    }

    fn propagate(&mut self, job: &mut ElasticJob) {
        if let Some(mut new) = job.install.take() {
            std::mem::swap(&mut self.propagator, &mut new);
            job.install = Some(new);
        }
        let n_e = self.rest.len();
        let (big_h, h) = (self.macro_step, self.macro_step / self.substeps as f64);
        self.extended[..n_e].copy_from_slice(job.eta.as_slice());
        self.extended[n_e..2 * n_e].copy_from_slice(job.eta_dot.as_slice());
        let now = job.condition;
        self.feedback_parts();
        for k in 0..n_e {
            self.rest[k] = job.forcing[k] - self.feedback(k, now.dynamic_pressure, now.pressure_over_speed);
        }
        if job.prime {
            self.remember_rest();
            return;
        }
        for k in 0..n_e {
            self.previous_rest[k] += job.history_shift[k];
            self.previous_rest2[k] += job.history_shift[k];
        }
        // G̃(t_k + τ) ≈ G̃_k + a τ + b τ², extrapolated through the last two or three steps.
        for k in 0..n_e {
            let (g0, g1, g2) = (self.rest[k], self.previous_rest[k], self.previous_rest2[k]);
            (self.slope[k], self.curvature[k]) = match self.history {
                0 => (0.0, 0.0),
                1 => ((g0 - g1) / big_h, 0.0),
                _ => {
                    ((3.0 * g0 - 4.0 * g1 + g2) / (2.0 * big_h), (g0 - 2.0 * g1 + g2) / (2.0 * big_h * big_h))
                }
            };
        }
        self.remember_rest();
        let reference = self.propagator.reference;
        let drift = (
            now.dynamic_pressure - reference.dynamic_pressure,
            now.pressure_over_speed - reference.pressure_over_speed,
        );
        job.rigid_impulse = [0.0; 6];
        let mut impulse = [0.0; 12];
        for j in 0..self.substeps {
            let tau = j as f64 * h;
            if j > 0 {
                self.feedback_parts();
            }
            for k in 0..n_e {
                let (a, b) = (self.slope[k], self.curvature[k]);
                // Over the sub-step, in its own time: G̃_k + a (τ + s) + b (τ + s)², and the
                // drift of the feedback held at its value at the sub-step's start.
                let held = self.feedback(k, drift.0, drift.1);
                self.extended[2 * n_e + k] = self.rest[k] + (a + b * tau) * tau + held;
                self.extended[3 * n_e + k] = a + 2.0 * b * tau;
                self.extended[4 * n_e + k] = b;
            }
            self.propagator.step(&mut self.extended, &mut self.next, &mut impulse);
            for (i, out) in job.rigid_impulse.iter_mut().enumerate() {
                *out += now.dynamic_pressure * impulse[i] + now.pressure_over_speed * impulse[6 + i];
            }
        }
        job.eta.as_mut_slice().copy_from_slice(&self.extended[..n_e]);
        job.eta_dot.as_mut_slice().copy_from_slice(&self.extended[n_e..2 * n_e]);
    }
}

/// Rebuilds the elastic propagator for a new reference condition on a worker thread.
pub(super) struct PropagatorRefresh {
    /// A new reference, with the propagator retired at the last installation for the worker
    /// to free (so that no step frees memory).
    requests: Option<Sender<(AeroelasticCondition, Option<Box<ElasticPropagator>>)>>,
    results: Receiver<Result<Box<ElasticPropagator>, MultiRateError>>,
    thread: Option<JoinHandle<()>>,
    /// The reference of the propagator in use, or of the one requested.
    reference: AeroelasticCondition,
    /// The step at which the requested propagator is installed.
    install_at: Option<u64>,
    retired: Option<Box<ElasticPropagator>>,
    lag_steps: u64,
    refreshes: u64,
}

impl PropagatorRefresh {
    /// A worker that builds propagators over sub-steps of `h` for these modes and feedback;
    /// `reference` is the condition of the propagator in use.
    pub fn spawn(
        omega_squared: Vec<f64>,
        feedback: AeroelasticFeedback,
        h: f64,
        reference: AeroelasticCondition,
        macro_step: f64,
    ) -> Result<Self, MultiRateError> {
        let (request_tx, request_rx) = bounded::<(AeroelasticCondition, Option<Box<ElasticPropagator>>)>(1);
        let (result_tx, result_rx) = bounded(1);
        let thread = std::thread::Builder::new()
            .name("gtm-propagator".into())
            .spawn(move || {
                normal_priority();
                while let Ok((condition, retired)) = request_rx.recv() {
                    drop(retired);
                    let built = ElasticPropagator::new(&omega_squared, &feedback, condition, h).map(Box::new);
                    if result_tx.send(built).is_err() {
                        break;
                    }
                }
            })
            .map_err(|_| MultiRateError::ElasticThread)?;
        Ok(PropagatorRefresh {
            requests: Some(request_tx),
            results: result_rx,
            thread: Some(thread),
            reference,
            install_at: None,
            retired: None,
            lag_steps: (REFRESH_LAG_S / macro_step).ceil().max(1.0) as u64,
            refreshes: 0,
        })
    }

    /// At macro step `step` with the step's flight `condition`: installs a propagator that is
    /// due (into `job.install`), or requests one when the condition has drifted from the
    /// reference by more than [`REFRESH_TOLERANCE`].
    pub fn poll(
        &mut self,
        step: u64,
        condition: AeroelasticCondition,
        job: &mut ElasticJob,
    ) -> Result<(), MultiRateError> {
        match self.install_at {
            Some(due) if due == step => {
                let built = self.results.recv().map_err(|_| MultiRateError::ElasticThread)??;
                job.install = Some(built);
                self.install_at = None;
                self.refreshes += 1;
            }
            Some(_) => {}
            None if condition.drift_from(&self.reference) > REFRESH_TOLERANCE => {
                self.requests
                    .as_ref()
                    .ok_or(MultiRateError::ElasticThread)?
                    .send((condition, self.retired.take()))
                    .map_err(|_| MultiRateError::ElasticThread)?;
                self.reference = condition;
                self.install_at = Some(step + self.lag_steps);
            }
            None => {}
        }
        Ok(())
    }

    /// Keeps the propagator an installation replaced until the next request.
    pub fn retire(&mut self, propagator: Option<Box<ElasticPropagator>>) {
        if propagator.is_some() {
            self.retired = propagator;
        }
    }

    /// Propagators installed since the start.
    pub fn refreshes(&self) -> u64 {
        self.refreshes
    }
}

impl Drop for PropagatorRefresh {
    fn drop(&mut self) {
        self.requests = None;
        while self.results.try_recv().is_ok() {}
        if let Some(thread) = self.thread.take() {
            let _ = thread.join();
        }
    }
}

/// The refresh worker runs at normal priority even when the plant's threads run under
/// SCHED_FIFO (threads inherit their creator's policy and cores): it must never take a core
/// from them.
fn normal_priority() {
    let param = libc::sched_param { sched_priority: 0 };
    // SAFETY: pid 0 is the calling thread; `param` is a valid sched_param. A refusal leaves the
    // thread as it is, which is what it had before.
    unsafe {
        libc::sched_setscheduler(0, libc::SCHED_OTHER, &param);
    }
}
