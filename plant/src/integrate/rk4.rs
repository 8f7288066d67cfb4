//! Fixed-step integration of the equations of motion (the single-rate reference).

use nalgebra::DVector;

use crate::dynamics::{rhs, Controls, DynamicsError, Environment, Scratch};
use crate::model::Model;

/// Classical fourth-order Runge–Kutta over [`rhs`], with its stage buffers.
#[derive(Clone, Debug)]
pub struct Rk4 {
    k: [DVector<f64>; 4],
    stage: DVector<f64>,
    scratch: Scratch,
}

impl Rk4 {
    /// Buffers for `model`.
    pub fn new(model: &Model) -> Self {
        let n = crate::dynamics::StateLayout::of(model).len();
        Rk4 {
            k: std::array::from_fn(|_| DVector::zeros(n)),
            stage: DVector::zeros(n),
            scratch: Scratch::new(model),
        }
    }

    /// Advances `x` from `t` by `h` with the controls held.
    pub fn step(
        &mut self,
        model: &Model,
        x: &mut DVector<f64>,
        u: &Controls,
        env: &Environment,
        t: f64,
        h: f64,
    ) -> Result<(), DynamicsError> {
        let [k1, k2, k3, k4] = &mut self.k;
        rhs(model, x, u, env, t, &mut self.scratch, k1)?;
        self.stage.copy_from(x);
        self.stage.axpy(0.5 * h, k1, 1.0);
        rhs(model, &self.stage, u, env, t + 0.5 * h, &mut self.scratch, k2)?;
        self.stage.copy_from(x);
        self.stage.axpy(0.5 * h, k2, 1.0);
        rhs(model, &self.stage, u, env, t + 0.5 * h, &mut self.scratch, k3)?;
        self.stage.copy_from(x);
        self.stage.axpy(h, k3, 1.0);
        rhs(model, &self.stage, u, env, t + h, &mut self.scratch, k4)?;
        x.axpy(h / 6.0, k1, 1.0);
        x.axpy(h / 3.0, k2, 1.0);
        x.axpy(h / 3.0, k3, 1.0);
        x.axpy(h / 6.0, k4, 1.0);
        Ok(())
    }
}
