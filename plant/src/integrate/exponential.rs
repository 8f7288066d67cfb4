//! The φ-functions of a matrix, the coefficients of an exponential integrator
//! (docs/model.md §15).
//!
//! For ż = A z + g(t), the exact solution over a step h with a forcing polynomial in time,
//! g(τ) = g₀ + g₁ τ + g₂ τ², is
//!
//!   z(h) = φ₀(hA) z₀ + h φ₁(hA) g₀ + h² φ₂(hA) g₁ + 2 h³ φ₃(hA) g₂,
//!
//! with φ₀(X) = e^X and φ_k(X) = Σᵢ Xⁱ/(i + k)!, so that φ_k(X) = X φ_{k+1}(X) + I/k!. Its
//! integral over the step, ∫₀ʰ z dτ, takes one φ more: h φ₁ z₀ + h² φ₂ g₀ + h³ φ₃ g₁ + 2 h⁴ φ₄ g₂.
//!
//! They are computed by scaling and modified squaring: X is scaled by 2⁻ˢ until its 1-norm is
//! at most [`SCALED_NORM`], φ₄ of the scaled matrix is summed by Horner's rule from its Taylor
//! series, φ₃ … φ₀ follow by the recurrence, and s doublings
//!
//!   φ₀(2X) = φ₀(X)²,   φ_k(2X) = 2⁻ᵏ [φ₀(X) φ_k(X) + Σ_{j=1..k} φ_j(X)/(k − j)!]
//!
//! return to X (five products per doubling). The matrices are dense and the products are
//! faer's; this runs when the propagator is built or refreshed, never in the step.

use faer::linalg::matmul::matmul;
use faer::{Accum, Mat, MatRef, Par};

/// The largest 1-norm of the scaled matrix 2⁻ˢ X at which the Taylor series is summed.
pub const SCALED_NORM: f64 = 0.25;

/// Terms of the Taylor series of φ₄ beyond the constant: at ‖X‖ ≤ 1/4 the first neglected
/// term is below 4⁻¹¹/15! ≈ 2·10⁻¹⁹ of ‖φ₄‖.
const TAYLOR_TERMS: usize = 10;

/// The φ-functions φ₀ … φ₄ of X.
pub struct PhiFunctions {
    /// φ₀(X) = e^X, φ₁(X), …, φ₄(X).
    pub phi: [Mat<f64>; 5],
    /// The doublings used (X was scaled by 2⁻ˢ).
    pub doublings: u32,
}

fn factorial(k: usize) -> f64 {
    (1..=k).map(|i| i as f64).product()
}

/// The largest absolute column sum.
fn norm_1(x: MatRef<'_, f64>) -> f64 {
    (0..x.ncols()).map(|j| (0..x.nrows()).map(|i| x[(i, j)].abs()).sum::<f64>()).fold(0.0, f64::max)
}

/// a ← a + c I.
fn add_identity(a: &mut Mat<f64>, c: f64) {
    for i in 0..a.nrows() {
        a[(i, i)] += c;
    }
}

/// φ₀ … φ₄ of the square matrix `x` by scaling and modified squaring.
///
/// Returns `None` when `x` is not square or holds a value that is not finite.
pub fn phi_functions(x: MatRef<'_, f64>) -> Option<PhiFunctions> {
    let n = x.nrows();
    if x.ncols() != n || (0..n).any(|j| (0..n).any(|i| !x[(i, j)].is_finite())) {
        return None;
    }
    let norm = norm_1(x);
    let doublings = if norm > SCALED_NORM { (norm / SCALED_NORM).log2().ceil() as u32 } else { 0 };
    let scale = 0.5f64.powi(doublings as i32);
    let y = Mat::from_fn(n, n, |i, j| x[(i, j)] * scale);
    let mut phi: [Mat<f64>; 5] = std::array::from_fn(|_| Mat::zeros(n, n));
    let mut work = Mat::<f64>::zeros(n, n);
    // φ₄(Y) = Σᵢ Yⁱ/(i + 4)! by Horner's rule, then φ_k = Y φ_{k+1} + I/k!.
    add_identity(&mut phi[4], 1.0 / factorial(TAYLOR_TERMS + 4));
    for i in (0..TAYLOR_TERMS).rev() {
        matmul(work.as_mut(), Accum::Replace, y.as_ref(), phi[4].as_ref(), 1.0, Par::Seq);
        add_identity(&mut work, 1.0 / factorial(i + 4));
        std::mem::swap(&mut work, &mut phi[4]);
    }
    for k in (0..4).rev() {
        let (low, high) = phi.split_at_mut(k + 1);
        matmul(low[k].as_mut(), Accum::Replace, y.as_ref(), high[0].as_ref(), 1.0, Par::Seq);
        add_identity(&mut low[k], 1.0 / factorial(k));
    }
    for _ in 0..doublings {
        double(&mut phi, &mut work);
    }
    Some(PhiFunctions { phi, doublings })
}

/// φ_k(X) → φ_k(2X) for k = 4 … 0 (descending, so that each uses the φ_j, j < k, of X).
fn double(phi: &mut [Mat<f64>; 5], work: &mut Mat<f64>) {
    for k in (1..5).rev() {
        matmul(work.as_mut(), Accum::Replace, phi[0].as_ref(), phi[k].as_ref(), 1.0, Par::Seq);
        for (j, p) in phi[..=k].iter().enumerate().skip(1) {
            let c = 1.0 / factorial(k - j);
            let w = &mut *work;
            for col in 0..w.ncols() {
                for row in 0..w.nrows() {
                    w[(row, col)] += c * p[(row, col)];
                }
            }
        }
        let c = 0.5f64.powi(k as i32);
        for col in 0..work.ncols() {
            for row in 0..work.nrows() {
                phi[k][(row, col)] = c * work[(row, col)];
            }
        }
    }
    matmul(work.as_mut(), Accum::Replace, phi[0].as_ref(), phi[0].as_ref(), 1.0, Par::Seq);
    std::mem::swap(work, &mut phi[0]);
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The scalar φ-functions by their series (|x| small) or closed forms.
    fn scalar_phi(x: f64, k: usize) -> f64 {
        if x.abs() < 0.1 {
            (0..30).map(|i| x.powi(i as i32) / factorial(i + k)).sum()
        } else {
            let mut value = x.exp();
            for j in 0..k {
                value = (value - 1.0 / factorial(j)) / x;
            }
            value
        }
    }

    #[test]
    fn diagonal_matrices_give_the_scalar_functions() {
        let values = [-40.0, -3.0, -0.01, 0.0, 0.2, 2.5];
        let x = Mat::from_fn(values.len(), values.len(), |i, j| if i == j { values[i] } else { 0.0 });
        let f = phi_functions(x.as_ref()).unwrap();
        assert!(f.doublings > 0);
        for (i, v) in values.iter().enumerate() {
            for k in 0..5 {
                let expected = scalar_phi(*v, k);
                let got = f.phi[k][(i, i)];
                assert!(
                    (got - expected).abs() <= 1e-12 * expected.abs().max(1e-3),
                    "phi_{k}({v}) = {got}, expected {expected}"
                );
            }
        }
    }

    /// An undamped oscillator turned through many radians: φ₀ is the rotation, φ₁ its
    /// integral (the response to a unit step of the forcing).
    #[test]
    fn an_oscillator_over_many_periods() {
        let (w, h) = (2.0 * std::f64::consts::PI * 2051.0, 1e-3);
        let x = Mat::from_fn(2, 2, |i, j| match (i, j) {
            (0, 1) => w * h,
            (1, 0) => -w * h,
            _ => 0.0,
        });
        let f = phi_functions(x.as_ref()).unwrap();
        let (s, c) = (w * h).sin_cos();
        assert!((f.phi[0][(0, 0)] - c).abs() < 1e-12 && (f.phi[0][(0, 1)] - s).abs() < 1e-12);
        // h φ₁(hA) for A = [[0, ω], [−ω, 0]]: [[sin, 1 − cos], [cos − 1, sin]]/ω.
        assert!((f.phi[1][(0, 0)] - s / (w * h)).abs() < 1e-12);
        assert!((f.phi[1][(0, 1)] - (1.0 - c) / (w * h)).abs() < 1e-12);
    }

    /// A dense non-normal matrix against the exponential of the augmented matrix
    /// [[X, I, 0, 0, 0], [0, 0, I, 0, 0], …], whose first block row is [φ₀, φ₁, φ₂, φ₃, φ₄]
    /// (computed independently by nalgebra's Padé exponential).
    #[test]
    fn a_dense_matrix_against_the_augmented_exponential() {
        let n = 6;
        let x = Mat::from_fn(n, n, |i, j| {
            (((i * 7 + j * 3) % 11) as f64 - 5.0) * 0.9 + if i == j { -2.0 } else { 0.0 }
        });
        let f = phi_functions(x.as_ref()).unwrap();
        let mut big = nalgebra::DMatrix::<f64>::zeros(5 * n, 5 * n);
        for i in 0..n {
            for j in 0..n {
                big[(i, j)] = x[(i, j)];
            }
        }
        for b in 0..4 {
            for i in 0..n {
                big[(b * n + i, (b + 1) * n + i)] = 1.0;
            }
        }
        let e = big.exp();
        for k in 0..5 {
            let scale = f.phi[k].norm_max();
            for i in 0..n {
                for j in 0..n {
                    let d = (f.phi[k][(i, j)] - e[(i, k * n + j)]).abs();
                    assert!(
                        d < 1e-11 * scale,
                        "phi_{k}[{i},{j}]: {} against {}",
                        f.phi[k][(i, j)],
                        e[(i, k * n + j)]
                    );
                }
            }
        }
    }

    #[test]
    fn refuses_values_that_are_not_finite() {
        let x = Mat::from_fn(2, 2, |i, j| if i == j { f64::NAN } else { 0.0 });
        assert!(phi_functions(x.as_ref()).is_none());
    }
}
