//! Dormand–Prince 5(4): adaptive embedded Runge–Kutta with error control, over [`rhs`].
//!
//! Seven stages (first-same-as-last), local extrapolation (the 5th-order solution is kept),
//! error estimated from the embedded 4th-order one, mixed absolute/relative tolerances per
//! state scaled by [`Tolerances`], and a standard step-size controller (safety 0.9, growth in
//! [0.2, 5]).

use nalgebra::DVector;

use crate::dynamics::{rhs, Controls, DynamicsError, Environment, Scratch};
use crate::model::Model;

const C: [f64; 7] = [0.0, 1.0 / 5.0, 3.0 / 10.0, 4.0 / 5.0, 8.0 / 9.0, 1.0, 1.0];
const A: [[f64; 6]; 7] = [
    [0.0; 6],
    [1.0 / 5.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    [3.0 / 40.0, 9.0 / 40.0, 0.0, 0.0, 0.0, 0.0],
    [44.0 / 45.0, -56.0 / 15.0, 32.0 / 9.0, 0.0, 0.0, 0.0],
    [19372.0 / 6561.0, -25360.0 / 2187.0, 64448.0 / 6561.0, -212.0 / 729.0, 0.0, 0.0],
    [9017.0 / 3168.0, -355.0 / 33.0, 46732.0 / 5247.0, 49.0 / 176.0, -5103.0 / 18656.0, 0.0],
    [35.0 / 384.0, 0.0, 500.0 / 1113.0, 125.0 / 192.0, -2187.0 / 6784.0, 11.0 / 84.0],
];
/// 5th-order weights (the same as the last stage's row).
const B5: [f64; 7] = [35.0 / 384.0, 0.0, 500.0 / 1113.0, 125.0 / 192.0, -2187.0 / 6784.0, 11.0 / 84.0, 0.0];
/// 4th-order embedded weights.
const B4: [f64; 7] =
    [5179.0 / 57600.0, 0.0, 7571.0 / 16695.0, 393.0 / 640.0, -92097.0 / 339200.0, 187.0 / 2100.0, 1.0 / 40.0];

/// Error tolerances: a component passes when |error| ≤ absolute + relative·|x|.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Tolerances {
    /// Relative tolerance.
    pub relative: f64,
    /// Absolute tolerance (state units).
    pub absolute: f64,
}

impl Default for Tolerances {
    fn default() -> Self {
        Self { relative: 1e-9, absolute: 1e-10 }
    }
}

/// Step statistics of an adaptive integration.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct AdaptiveStats {
    /// Accepted steps.
    pub accepted: usize,
    /// Rejected steps.
    pub rejected: usize,
}

/// The adaptive integrator and its buffers.
#[derive(Clone, Debug)]
pub struct DormandPrince {
    k: [DVector<f64>; 7],
    stage: DVector<f64>,
    candidate: DVector<f64>,
    scratch: Scratch,
    /// Tolerances.
    pub tolerances: Tolerances,
    /// Step statistics so far.
    pub stats: AdaptiveStats,
    step: f64,
}

impl DormandPrince {
    /// Buffers for `model`.
    pub fn new(model: &Model, tolerances: Tolerances) -> Self {
        let n = crate::dynamics::StateLayout::of(model).len();
        DormandPrince {
            k: std::array::from_fn(|_| DVector::zeros(n)),
            stage: DVector::zeros(n),
            candidate: DVector::zeros(n),
            scratch: Scratch::new(model),
            tolerances,
            stats: AdaptiveStats::default(),
            step: 1e-4,
        }
    }

    /// Advances `x` from `t` to `t_end` with the controls held, adapting the step.
    pub fn advance(
        &mut self,
        model: &Model,
        x: &mut DVector<f64>,
        u: &Controls,
        env: &Environment,
        t: f64,
        t_end: f64,
    ) -> Result<(), DynamicsError> {
        let mut time = t;
        rhs(model, x, u, env, time, &mut self.scratch, &mut self.k[0])?;
        while time < t_end {
            let h = self.step.min(t_end - time);
            let error = self.attempt(model, x, u, env, time, h)?;
            let factor = (0.9 * error.powf(-0.2)).clamp(0.2, 5.0);
            if error <= 1.0 {
                time += h;
                x.copy_from(&self.candidate);
                let [first, .., last] = &mut self.k;
                std::mem::swap(first, last);
                self.stats.accepted += 1;
                if h == self.step || factor < 1.0 {
                    self.step = h * factor;
                }
            } else {
                self.stats.rejected += 1;
                self.step = h * factor.min(1.0);
            }
        }
        Ok(())
    }

    /// One trial step of size `h` from (t, x) with k[0] = g(x); returns the scaled error norm.
    fn attempt(
        &mut self,
        model: &Model,
        x: &DVector<f64>,
        u: &Controls,
        env: &Environment,
        t: f64,
        h: f64,
    ) -> Result<f64, DynamicsError> {
        for s in 1..7 {
            self.stage.copy_from(x);
            for (j, a) in A[s].iter().enumerate().take(s) {
                if *a != 0.0 {
                    self.stage.axpy(h * a, &self.k[j], 1.0);
                }
            }
            let (_, rest) = self.k.split_at_mut(s);
            rhs(model, &self.stage, u, env, t + C[s] * h, &mut self.scratch, &mut rest[0])?;
        }
        // The last stage was evaluated at the 5th-order solution itself (FSAL).
        self.candidate.copy_from(&self.stage);
        let mut worst: f64 = 0.0;
        for i in 0..x.len() {
            let err: f64 = (0..7).map(|s| (B5[s] - B4[s]) * self.k[s][i]).sum::<f64>() * h;
            let scale =
                self.tolerances.absolute + self.tolerances.relative * x[i].abs().max(self.candidate[i].abs());
            worst = worst.max((err / scale).abs());
        }
        Ok(worst)
    }
}
