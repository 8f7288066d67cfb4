//! Linearization about an equilibrium (docs/model.md §10, Eq. 58), eigenvalues, and static
//! aeroelastic divergence.
//!
//! A = ∂g/∂x and B = ∂g/∂u of ẋ = g(x, u) in the [q; V] state of [`crate::dynamics`] by
//! central differences over the one right-hand side. Eigenvalues are computed block by block:
//! states that influence only each other (position, and heading when the density is held
//! constant) form blocks of the block-triangular form, whose eigenvalues are exact; the
//! rest is balanced and handed to a Schur decomposition.

use std::f64::consts::TAU;
use std::fmt;

use nalgebra::{Complex, DMatrix, DVector, Schur};

use crate::dynamics::{
    force_balance, rhs, settle_lag_states, Controls, DynamicsError, Environment, Scratch, StateLayout,
};
use crate::linalg::central_difference;
use crate::model::Model;

/// A linear model ẋ = A δx + B δu about (x₀, u₀).
#[derive(Clone, Debug)]
pub struct LinearModel {
    /// State matrix (2N × 2N).
    pub a: DMatrix<f64>,
    /// Input matrix (2N × 4), columns [F_e, δa, δe, δr].
    pub b: DMatrix<f64>,
    /// Operating state.
    pub x0: DVector<f64>,
    /// Operating controls.
    pub u0: Controls,
    /// State names with units.
    pub state_names: Vec<String>,
    /// Input names with units.
    pub input_names: Vec<String>,
}

/// Central-difference step of state or input k: `relative_step` · max(|value|, 1).
fn step_for(value: f64, relative_step: f64) -> f64 {
    relative_step * value.abs().max(1.0)
}

/// Linearizes the model about (x₀, u₀) by central differences with `relative_step`.
pub fn linearize(
    model: &Model,
    x0: &DVector<f64>,
    u0: &Controls,
    env: &Environment,
    relative_step: f64,
) -> Result<LinearModel, DynamicsError> {
    let n = x0.len();
    let mut scratch = Scratch::new(model);
    let mut a = DMatrix::zeros(n, n);
    let mut x = x0.clone();
    for k in 0..n {
        let column = central_difference(step_for(x0[k], relative_step), 1.0, |h| {
            x[k] = x0[k] + h;
            let mut f = DVector::zeros(n);
            rhs(model, &x, u0, env, 0.0, &mut scratch, &mut f).map(|()| f)
        })?;
        x[k] = x0[k];
        a.set_column(k, &column);
    }
    let mut b = DMatrix::zeros(n, 4);
    let base = u0.to_array();
    for k in 0..4 {
        let column = central_difference(step_for(base[k], relative_step), 1.0, |h| {
            let mut u = base;
            u[k] += h;
            let mut f = DVector::zeros(n);
            rhs(model, x0, &Controls::from_array(u), env, 0.0, &mut scratch, &mut f).map(|()| f)
        })?;
        b.set_column(k, &column);
    }
    Ok(LinearModel {
        a,
        b,
        x0: x0.clone(),
        u0: *u0,
        state_names: StateLayout::of(model).names(),
        input_names: Controls::NAMES.iter().map(|s| s.to_string()).collect(),
    })
}

/// An eigenvalue with the quantities of the paper's Table 2.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Eigenvalue {
    /// λ, 1/s.
    pub value: Complex<f64>,
}

impl Eigenvalue {
    /// Natural frequency ωₙ = |λ|, rad/s.
    pub fn omega_n(&self) -> f64 {
        self.value.norm()
    }

    /// Damping ratio ζ = −Re λ / |λ| (1 for a stable real root, 0 for λ = 0).
    pub fn zeta(&self) -> f64 {
        let w = self.omega_n();
        if w == 0.0 {
            0.0
        } else {
            -self.value.re / w
        }
    }

    /// ωₙ in Hz.
    pub fn natural_hz(&self) -> f64 {
        self.omega_n() / TAU
    }

    /// Damped frequency |Im λ| in Hz.
    pub fn damped_hz(&self) -> f64 {
        self.value.im.abs() / TAU
    }
}

/// Eigenvalues could not be computed.
#[derive(Clone, Debug, PartialEq)]
pub struct EigenError {
    /// Size of the block whose Schur iteration failed.
    pub block: usize,
}

impl fmt::Display for EigenError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "the Schur iteration did not converge on a block of size {}", self.block)
    }
}

impl std::error::Error for EigenError {}

/// All eigenvalues of `a`, sorted by |λ| then by imaginary part.
pub fn eigenvalues(a: &DMatrix<f64>) -> Result<Vec<Eigenvalue>, EigenError> {
    let mut values = Vec::with_capacity(a.nrows());
    for block in strongly_connected_blocks(a) {
        if block.len() == 1 {
            values.push(Complex::new(a[(block[0], block[0])], 0.0));
            continue;
        }
        let sub = balance(DMatrix::from_fn(block.len(), block.len(), |i, j| a[(block[i], block[j])]));
        match Schur::try_new(sub.clone(), f64::EPSILON, 10_000) {
            Some(schur) => values.extend(schur.complex_eigenvalues().iter().copied()),
            None => values.extend(faer_eigenvalues(&sub).ok_or(EigenError { block: block.len() })?),
        }
    }
    values.sort_by(|x, y| x.norm().total_cmp(&y.norm()).then(x.im.total_cmp(&y.im)));
    Ok(values.into_iter().map(|value| Eigenvalue { value }).collect())
}

/// The eigenvalues by faer's Hessenberg QR with aggressive early deflation: where nalgebra's
/// Schur iteration gives up (larger blocks, such as those of unsteady strips' lag states).
fn faer_eigenvalues(a: &DMatrix<f64>) -> Option<Vec<Complex<f64>>> {
    let m = faer::Mat::from_fn(a.nrows(), a.ncols(), |i, j| a[(i, j)]);
    let values = m.eigenvalues().ok()?;
    Some(values.iter().map(|l| Complex::new(l.re, l.im)).collect())
}

/// The strongly connected components of the graph with an edge j → i where a[i, j] ≠ 0:
/// after a permutation, `a` is block triangular with these diagonal blocks (Tarjan).
fn strongly_connected_blocks(a: &DMatrix<f64>) -> Vec<Vec<usize>> {
    struct Tarjan<'a> {
        a: &'a DMatrix<f64>,
        index: Vec<Option<usize>>,
        low: Vec<usize>,
        on_stack: Vec<bool>,
        stack: Vec<usize>,
        next: usize,
        blocks: Vec<Vec<usize>>,
    }
    impl Tarjan<'_> {
        fn visit(&mut self, v: usize) {
            self.index[v] = Some(self.next);
            self.low[v] = self.next;
            self.next += 1;
            self.stack.push(v);
            self.on_stack[v] = true;
            for w in 0..self.a.nrows() {
                if w == v || self.a[(w, v)] == 0.0 {
                    continue;
                }
                match self.index[w] {
                    None => {
                        self.visit(w);
                        self.low[v] = self.low[v].min(self.low[w]);
                    }
                    Some(iw) if self.on_stack[w] => self.low[v] = self.low[v].min(iw),
                    Some(_) => {}
                }
            }
            if Some(self.low[v]) == self.index[v] {
                let mut block = Vec::new();
                while let Some(w) = self.stack.pop() {
                    self.on_stack[w] = false;
                    block.push(w);
                    if w == v {
                        break;
                    }
                }
                self.blocks.push(block);
            }
        }
    }
    let n = a.nrows();
    let mut t = Tarjan {
        a,
        index: vec![None; n],
        low: vec![0; n],
        on_stack: vec![false; n],
        stack: Vec::new(),
        next: 0,
        blocks: Vec::new(),
    };
    for v in 0..n {
        if t.index[v].is_none() {
            t.visit(v);
        }
    }
    t.blocks
}

/// Diagonal similarity D⁻¹ A D with powers of two that equalizes row and column norms
/// (Parlett–Reinsch), so that entries of order ω² ≈ 10⁸ and of order 1 do not spoil the
/// accuracy of the small eigenvalues.
fn balance(mut a: DMatrix<f64>) -> DMatrix<f64> {
    let n = a.nrows();
    let mut converged = false;
    while !converged {
        converged = true;
        for i in 0..n {
            let c: f64 = (0..n).filter(|&k| k != i).map(|k| a[(k, i)].abs()).sum();
            let r: f64 = (0..n).filter(|&k| k != i).map(|k| a[(i, k)].abs()).sum();
            if c == 0.0 || r == 0.0 {
                continue;
            }
            let mut f = 1.0;
            let (mut cs, rs) = (c, r);
            while cs < rs / 2.0 {
                cs *= 4.0;
                f *= 2.0;
            }
            while cs > rs * 2.0 {
                cs /= 4.0;
                f /= 2.0;
            }
            if (c * f + r / f) < 0.95 * (c + r) {
                converged = false;
                for k in 0..n {
                    a[(k, i)] *= f;
                    a[(i, k)] /= f;
                }
            }
        }
    }
    a
}

/// Static aeroelastic divergence of a clamped model held at its state `x0` (the body
/// moving at its speed through still air): the smallest dynamic pressure q̄ at which
/// K − ∂Q_e/∂q_e becomes singular. Q_e is linear in q̄, so with A₁ = (∂Q_e/∂q_e)/q̄ at the
/// reference state the answer is 1/μ for the largest positive real eigenvalue μ of K⁻¹A₁.
/// `None` when no divergence exists.
pub fn divergence_dynamic_pressure(
    model: &Model,
    x0: &DVector<f64>,
    env: &Environment,
) -> Result<Option<f64>, DynamicsError> {
    let layout = StateLayout::of(model);
    let n_e = layout.n_e;
    let v = x0.fixed_rows::<3>(layout.linear_velocity()).norm();
    let q_bar = 0.5 * env.atmosphere.density(-x0[StateLayout::POSITION + 2]) * v * v;
    let mut scratch = Scratch::new(model);
    let mut aero = DMatrix::zeros(n_e, n_e);
    let mut x = x0.clone();
    for k in 0..n_e {
        let i = StateLayout::ELASTIC + k;
        let column = central_difference(1e-6, 1.0, |h| {
            x[i] = x0[i] + h;
            settle_lag_states(model, &mut x, &Controls::default(), env, &mut scratch)?;
            force_balance(model, &x, &Controls::default(), env, 0.0, &mut scratch)?;
            Ok::<_, DynamicsError>(scratch.balance().rows(6, n_e).into_owned())
        })?;
        x[i] = x0[i];
        aero.set_column(k, &column);
    }
    // The balance holds −K q_e + Q_e: add K back to keep the aerodynamic part only.
    aero += &model.structure.stiffness;
    let k_inv_a =
        model.structure.stiffness.clone().lu().solve(&(aero / q_bar)).ok_or(DynamicsError::SingularMass)?;
    let mu = k_inv_a
        .complex_eigenvalues()
        .iter()
        .filter(|m| m.re > 0.0 && m.im.abs() <= 1e-9 * m.norm())
        .map(|m| m.re)
        .fold(0.0, f64::max);
    Ok((mu > 0.0).then(|| 1.0 / mu))
}
