//! Discrete-time linear-quadratic regulator: exact zero-order-hold discretization, the
//! discrete algebraic Riccati equation (DARE) by the structured doubling algorithm, and the
//! optimal state-feedback gain.
//!
//! For x_{k+1} = Φ x_k + Γ u_k and the cost J = Σ_k (x_kᵀ Q x_k + u_kᵀ R u_k), the optimal
//! law is u_k = −K x_k with
//!
//!   K = (R + Γᵀ P Γ)⁻¹ Γᵀ P Φ,
//!
//! where P is the stabilizing solution of the DARE
//!
//!   P = Φᵀ P Φ − Φᵀ P Γ (R + Γᵀ P Γ)⁻¹ Γᵀ P Φ + Q.
//!
//! Everything here runs at design time on heap matrices; the control law itself is
//! evaluated elsewhere with fixed-size matrices.

use std::fmt;

use nalgebra::{Cholesky, DMatrix, DVector, SymmetricEigen};

/// Iterations of the structured doubling algorithm at most. Each doubles the horizon, so 60
/// covers 2⁶⁰ sample periods: far beyond the slowest closed-loop time constant of any design.
pub const MAX_DOUBLINGS: usize = 60;

/// Relative change ‖H_{k+1} − H_k‖ / ‖H_{k+1}‖ (Frobenius) below which the doubling stops.
pub const CONVERGENCE_TOLERANCE: f64 = 1e-13;

/// Largest relative DARE residual ‖Res‖ / max(‖P‖, ‖Q‖, 1e-300) accepted for a solution.
pub const RESIDUAL_TOLERANCE: f64 = 1e-8;

/// Why a discretization or a Riccati solution failed.
#[derive(Clone, Debug, PartialEq)]
pub enum LqrError {
    /// Matrix sizes do not fit together.
    Dimension {
        /// Which matrix.
        matrix: &'static str,
        /// Expected rows × columns.
        expected: (usize, usize),
        /// Found rows × columns.
        found: (usize, usize),
    },
    /// A matrix or the sample period holds NaN or ±∞, or the sample period is not positive.
    NotFinite {
        /// Which input.
        what: &'static str,
    },
    /// A weight that must be symmetric is not.
    NotSymmetric {
        /// Which matrix.
        matrix: &'static str,
        /// max |M − Mᵀ| / max |M|.
        asymmetry: f64,
    },
    /// Q (or the solution P) has a negative eigenvalue beyond round-off.
    NotPositiveSemidefinite {
        /// Which matrix.
        matrix: &'static str,
        /// Its smallest eigenvalue.
        min_eigenvalue: f64,
    },
    /// R is not positive definite (its Cholesky factorization failed).
    NotPositiveDefinite {
        /// Which matrix.
        matrix: &'static str,
    },
    /// A matrix that has to be inverted during the iteration is singular.
    Singular {
        /// What was being solved.
        what: &'static str,
        /// Doubling iteration.
        iteration: usize,
    },
    /// The doubling did not settle (no stabilizing solution: (Φ, Γ) not stabilizable or
    /// (Φ, Q^½) has an unobservable mode on the unit circle).
    NotConverged {
        /// Iterations run.
        iterations: usize,
        /// Relative change at the last iteration.
        relative_change: f64,
    },
    /// The converged P does not satisfy the DARE to the tolerance.
    Residual {
        /// ‖Res‖ / max(‖P‖, ‖Q‖).
        relative: f64,
    },
    /// The closed loop Φ − ΓK is not stable.
    NotStabilizing {
        /// Its spectral radius.
        spectral_radius: f64,
    },
}

impl fmt::Display for LqrError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Dimension { matrix, expected, found } => write!(
                f,
                "matrix {matrix} is {}×{}, expected {}×{}",
                found.0, found.1, expected.0, expected.1
            ),
            Self::NotFinite { what } => write!(f, "{what} holds a non-finite value or is not positive"),
            Self::NotSymmetric { matrix, asymmetry } => {
                write!(f, "weight {matrix} is not symmetric (relative asymmetry {asymmetry:.3e})")
            }
            Self::NotPositiveSemidefinite { matrix, min_eigenvalue } => write!(
                f,
                "{matrix} is not positive semidefinite (smallest eigenvalue {min_eigenvalue:.3e})"
            ),
            Self::NotPositiveDefinite { matrix } => write!(f, "weight {matrix} is not positive definite"),
            Self::Singular { what, iteration } => {
                write!(f, "DARE doubling: {what} is singular at iteration {iteration}")
            }
            Self::NotConverged { iterations, relative_change } => write!(
                f,
                "DARE doubling did not converge in {iterations} iterations (relative change {relative_change:.3e}): \
                 no stabilizing solution (unstabilizable, or an undetectable mode on the unit circle)"
            ),
            Self::Residual { relative } => write!(
                f,
                "DARE solution has relative residual {relative:.3e} (tolerance {RESIDUAL_TOLERANCE:.0e})"
            ),
            Self::NotStabilizing { spectral_radius } => write!(
                f,
                "the Riccati gain does not stabilize: spectral radius of Φ − ΓK is {spectral_radius:.9}"
            ),
        }
    }
}

impl std::error::Error for LqrError {}

fn check_shape(matrix: &'static str, m: &DMatrix<f64>, rows: usize, columns: usize) -> Result<(), LqrError> {
    if m.shape() != (rows, columns) {
        return Err(LqrError::Dimension { matrix, expected: (rows, columns), found: m.shape() });
    }
    if m.iter().any(|v| !v.is_finite()) {
        return Err(LqrError::NotFinite { what: matrix });
    }
    Ok(())
}

/// Exact zero-order-hold discretization of ẋ = A x + B u over the sample period `dt` (s):
///
///   Φ = e^{A dt},  Γ = ∫₀^dt e^{A s} ds B,
///
/// both read off one matrix exponential, exp([[A, B], [0, 0]] dt) = [[Φ, Γ], [0, I]].
pub fn zoh(a: &DMatrix<f64>, b: &DMatrix<f64>, dt: f64) -> Result<(DMatrix<f64>, DMatrix<f64>), LqrError> {
    let n = a.nrows();
    check_shape("A", a, n, n)?;
    let m = b.ncols();
    check_shape("B", b, n, m)?;
    if !(dt.is_finite() && dt > 0.0) {
        return Err(LqrError::NotFinite { what: "sample period dt" });
    }
    let mut augmented = DMatrix::zeros(n + m, n + m);
    augmented.view_mut((0, 0), (n, n)).copy_from(&(a * dt));
    augmented.view_mut((0, n), (n, m)).copy_from(&(b * dt));
    let e = augmented.exp();
    let phi = e.view((0, 0), (n, n)).into_owned();
    let gamma = e.view((0, n), (n, m)).into_owned();
    if phi.iter().chain(gamma.iter()).any(|v| !v.is_finite()) {
        return Err(LqrError::NotFinite { what: "matrix exponential of [[A, B], [0, 0]] dt" });
    }
    Ok((phi, gamma))
}

/// The solution P of the continuous Lyapunov equation Aᵀ P + P A = −Q for a Hurwitz A and a
/// symmetric Q, by the Kronecker form (I ⊗ Aᵀ + Aᵀ ⊗ I) vec P = −vec Q (one LU of an n² × n²
/// matrix: meant for the design-time sizes here, n ≤ 30). The result is symmetrized and its
/// residual checked to 1e-9 of max(‖P‖, ‖Q‖).
pub fn lyap(a: &DMatrix<f64>, q: &DMatrix<f64>) -> Result<DMatrix<f64>, LqrError> {
    let n = a.nrows();
    check_shape("A", a, n, n)?;
    check_shape("Q", q, n, n)?;
    if a.iter().chain(q.iter()).any(|v| !v.is_finite()) {
        return Err(LqrError::NotFinite { what: "A or Q of the Lyapunov equation" });
    }
    let at = a.transpose();
    let mut kron = DMatrix::<f64>::zeros(n * n, n * n);
    // vec(Aᵀ P + P A) in column-major order: entry (i, j) of the result is row i + n j.
    for j in 0..n {
        for i in 0..n {
            let row = i + n * j;
            for k in 0..n {
                kron[(row, k + n * j)] += at[(i, k)];
                kron[(row, i + n * k)] += a[(k, j)];
            }
        }
    }
    let rhs = DVector::from_iterator(n * n, q.iter().map(|v| -v));
    let solution =
        kron.lu().solve(&rhs).ok_or(LqrError::Singular { what: "Lyapunov equation", iteration: 0 })?;
    let mut p = DMatrix::from_column_slice(n, n, solution.as_slice());
    symmetrize(&mut p);
    let residual = (&at * &p + &p * a + q).amax() / p.amax().max(q.amax()).max(f64::MIN_POSITIVE);
    if residual.is_nan() || residual > 1e-9 {
        return Err(LqrError::Residual { relative: residual });
    }
    Ok(p)
}

fn asymmetry(m: &DMatrix<f64>) -> f64 {
    let scale = m.amax().max(f64::MIN_POSITIVE);
    (m - m.transpose()).amax() / scale
}

fn symmetrize(m: &mut DMatrix<f64>) {
    let t = m.transpose();
    *m += t;
    *m *= 0.5;
}

fn min_eigenvalue(m: &DMatrix<f64>) -> f64 {
    SymmetricEigen::new(m.clone()).eigenvalues.iter().copied().fold(f64::INFINITY, f64::min)
}

/// A symmetric matrix is accepted as positive semidefinite when its smallest eigenvalue is
/// above −1e-10 · max|eigenvalue| (round-off).
fn check_semidefinite(matrix: &'static str, m: &DMatrix<f64>) -> Result<(), LqrError> {
    let eigen = SymmetricEigen::new(m.clone()).eigenvalues;
    let largest = eigen.amax();
    let smallest = eigen.iter().copied().fold(f64::INFINITY, f64::min);
    if smallest < -1e-10 * largest.max(f64::MIN_POSITIVE) {
        return Err(LqrError::NotPositiveSemidefinite { matrix, min_eigenvalue: smallest });
    }
    Ok(())
}

fn check_weights(
    phi: &DMatrix<f64>,
    gamma: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
) -> Result<Cholesky<f64, nalgebra::Dyn>, LqrError> {
    let n = phi.nrows();
    check_shape("Φ", phi, n, n)?;
    let m = gamma.ncols();
    check_shape("Γ", gamma, n, m)?;
    check_shape("Q", q, n, n)?;
    check_shape("R", r, m, m)?;
    for (name, w) in [("Q", q), ("R", r)] {
        let a = asymmetry(w);
        if a > 1e-12 {
            return Err(LqrError::NotSymmetric { matrix: name, asymmetry: a });
        }
    }
    check_semidefinite("Q", q)?;
    let mut r_sym = r.clone();
    symmetrize(&mut r_sym);
    Cholesky::new(r_sym).ok_or(LqrError::NotPositiveDefinite { matrix: "R" })
}

/// The stabilizing solution P of the DARE
///
///   P = Φᵀ P Φ − Φᵀ P Γ (R + Γᵀ P Γ)⁻¹ Γᵀ P Φ + Q
///
/// by the structured doubling algorithm (Chu, Fan & Lin 2005): with G₀ = Γ R⁻¹ Γᵀ,
/// H₀ = Q, A₀ = Φ and W_k = I + G_k H_k,
///
///   A_{k+1} = A_k W_k⁻¹ A_k,
///   G_{k+1} = G_k + A_k W_k⁻¹ G_k A_kᵀ,
///   H_{k+1} = H_k + A_kᵀ H_k W_k⁻¹ A_k,
///
/// H_k → P quadratically (H_k is the 2ᵏ-step Riccati value, A_k the 2ᵏ-th power of the
/// closed loop). Q must be symmetric positive semidefinite and R symmetric positive definite.
/// The result is checked: convergence, symmetry, positive semidefiniteness, the relative
/// residual (below [`RESIDUAL_TOLERANCE`]) and the stability of Φ − ΓK.
pub fn dare(
    phi: &DMatrix<f64>,
    gamma: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
) -> Result<DMatrix<f64>, LqrError> {
    let r_chol = check_weights(phi, gamma, q, r)?;
    let n = phi.nrows();
    let identity = DMatrix::<f64>::identity(n, n);
    let mut g = gamma * r_chol.solve(&gamma.transpose());
    symmetrize(&mut g);
    let mut h = q.clone();
    symmetrize(&mut h);
    let mut a = phi.clone();
    let mut relative_change = f64::INFINITY;
    for iteration in 0..MAX_DOUBLINGS {
        let w = (&identity + &g * &h).lu();
        let w_inv_a = w.solve(&a).ok_or(LqrError::Singular { what: "I + G H", iteration })?;
        let w_inv_g = w.solve(&g).ok_or(LqrError::Singular { what: "I + G H", iteration })?;
        let mut h_next = &h + a.transpose() * &h * &w_inv_a;
        let mut g_next = &g + &a * w_inv_g * a.transpose();
        symmetrize(&mut h_next);
        symmetrize(&mut g_next);
        a = &a * w_inv_a;
        if h_next.iter().chain(g_next.iter()).chain(a.iter()).any(|v| !v.is_finite()) {
            return Err(LqrError::NotConverged { iterations: iteration + 1, relative_change });
        }
        relative_change = (&h_next - &h).norm() / h_next.norm().max(f64::MIN_POSITIVE);
        h = h_next;
        g = g_next;
        if relative_change < CONVERGENCE_TOLERANCE {
            return verified(h, phi, gamma, q, r);
        }
    }
    Err(LqrError::NotConverged { iterations: MAX_DOUBLINGS, relative_change })
}

fn verified(
    p: DMatrix<f64>,
    phi: &DMatrix<f64>,
    gamma: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
) -> Result<DMatrix<f64>, LqrError> {
    let a = asymmetry(&p);
    if a > 1e-10 {
        return Err(LqrError::NotSymmetric { matrix: "P", asymmetry: a });
    }
    let smallest = min_eigenvalue(&p);
    if smallest < -1e-9 * p.amax().max(f64::MIN_POSITIVE) {
        return Err(LqrError::NotPositiveSemidefinite { matrix: "P", min_eigenvalue: smallest });
    }
    let relative = dare_residual(&p, phi, gamma, q, r)?;
    if relative > RESIDUAL_TOLERANCE {
        return Err(LqrError::Residual { relative });
    }
    let k = gain_from(&p, phi, gamma, r)?;
    let radius = spectral_radius(&(phi - gamma * k));
    if radius.is_nan() || radius >= 1.0 {
        return Err(LqrError::NotStabilizing { spectral_radius: radius });
    }
    Ok(p)
}

/// The relative DARE residual ‖Φᵀ P Φ − P − Φᵀ P Γ (R + Γᵀ P Γ)⁻¹ Γᵀ P Φ + Q‖ / max(‖P‖, ‖Q‖)
/// (Frobenius norms).
pub fn dare_residual(
    p: &DMatrix<f64>,
    phi: &DMatrix<f64>,
    gamma: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
) -> Result<f64, LqrError> {
    let pg = p * gamma;
    let s = r + gamma.transpose() * &pg;
    let correction = s
        .lu()
        .solve(&(pg.transpose() * phi))
        .ok_or(LqrError::Singular { what: "R + Γᵀ P Γ", iteration: 0 })?;
    let residual = phi.transpose() * p * phi - p - phi.transpose() * pg * correction + q;
    Ok(residual.norm() / p.norm().max(q.norm()).max(1e-300))
}

fn gain_from(
    p: &DMatrix<f64>,
    phi: &DMatrix<f64>,
    gamma: &DMatrix<f64>,
    r: &DMatrix<f64>,
) -> Result<DMatrix<f64>, LqrError> {
    let pg = p * gamma;
    (r + gamma.transpose() * &pg)
        .lu()
        .solve(&(pg.transpose() * phi))
        .ok_or(LqrError::Singular { what: "R + Γᵀ P Γ", iteration: 0 })
}

/// Largest eigenvalue modulus of a square matrix (∞ if the Schur iteration fails).
pub fn spectral_radius(m: &DMatrix<f64>) -> f64 {
    match m.clone().try_schur(f64::EPSILON, 10_000) {
        Some(schur) => schur.complex_eigenvalues().iter().map(|z| z.norm()).fold(0.0, f64::max),
        None => f64::INFINITY,
    }
}

/// A discrete LQR design: the gain K of u = −K x and the Riccati solution P.
#[derive(Clone, Debug)]
pub struct Lqr {
    /// State-feedback gain K = (R + Γᵀ P Γ)⁻¹ Γᵀ P Φ (inputs × states).
    pub k: DMatrix<f64>,
    /// Stabilizing DARE solution P (states × states); x₀ᵀ P x₀ is the optimal cost.
    pub p: DMatrix<f64>,
}

/// The optimal discrete gain K with u_k = −K x_k for x_{k+1} = Φ x_k + Γ u_k and the cost
/// Σ (xᵀ Q x + uᵀ R u): K = (R + Γᵀ P Γ)⁻¹ Γᵀ P Φ with P from [`dare`].
pub fn dlqr(
    phi: &DMatrix<f64>,
    gamma: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
) -> Result<Lqr, LqrError> {
    let p = dare(phi, gamma, q, r)?;
    let k = gain_from(&p, phi, gamma, r)?;
    Ok(Lqr { k, p })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scalar(v: f64) -> DMatrix<f64> {
        DMatrix::from_element(1, 1, v)
    }

    /// Scalar DARE: b² P² + (r (1 − a²) − q b²) P − q r = 0, the positive root.
    #[test]
    fn scalar_case_matches_the_closed_form() {
        for &(a, b, q, r) in
            &[(1.2f64, 0.5f64, 2.0f64, 0.3f64), (0.9, 1.0, 1.0, 1.0), (1.0, 0.01, 1e-3, 10.0)]
        {
            let c = r * (1.0 - a * a) - q * b * b;
            let exact = (-c + (c * c + 4.0 * b * b * q * r).sqrt()) / (2.0 * b * b);
            let p = dare(&scalar(a), &scalar(b), &scalar(q), &scalar(r)).unwrap()[(0, 0)];
            assert!((p - exact).abs() <= 1e-12 * exact, "a = {a}: P = {p}, closed form {exact}");
            let k = dlqr(&scalar(a), &scalar(b), &scalar(q), &scalar(r)).unwrap().k[(0, 0)];
            assert!((k - exact * b * a / (r + b * b * exact)).abs() < 1e-12 * k.abs());
        }
    }

    /// A double integrator discretized at 0.1 s against 200 000 steps of the Riccati
    /// difference equation P ← Q + Φᵀ P Φ − Φᵀ P Γ (R + Γᵀ P Γ)⁻¹ Γᵀ P Φ from P = Q.
    #[test]
    fn double_integrator_matches_the_fixed_point_iteration() {
        let a = DMatrix::from_row_slice(2, 2, &[0.0, 1.0, 0.0, 0.0]);
        let b = DMatrix::from_row_slice(2, 1, &[0.0, 1.0]);
        let dt = 0.1;
        let (phi, gamma) = zoh(&a, &b, dt).unwrap();
        let exact_phi = DMatrix::from_row_slice(2, 2, &[1.0, dt, 0.0, 1.0]);
        let exact_gamma = DMatrix::from_row_slice(2, 1, &[0.5 * dt * dt, dt]);
        assert!((&phi - exact_phi).amax() < 1e-15);
        assert!((&gamma - exact_gamma).amax() < 1e-15);
        let q = DMatrix::from_diagonal(&nalgebra::DVector::from_vec(vec![1.0, 0.5]));
        let r = scalar(0.2);
        let p = dare(&phi, &gamma, &q, &r).unwrap();
        let mut fixed = q.clone();
        for _ in 0..200_000 {
            let pg = &fixed * &gamma;
            let s = &r + gamma.transpose() * &pg;
            let corr = s.lu().solve(&(pg.transpose() * &phi)).unwrap();
            fixed = &q + phi.transpose() * &fixed * &phi - phi.transpose() * pg * corr;
        }
        assert!((&p - &fixed).amax() <= 1e-10 * fixed.amax(), "SDA {p}, fixed point {fixed}");
    }

    /// A lightly damped oscillator plus an unstable real mode, three states and two inputs:
    /// the DARE residual of the solution is below 1e-9 relative and the closed loop is
    /// stable.
    #[test]
    fn residual_is_small_for_a_coupled_system() {
        let a = DMatrix::from_row_slice(3, 3, &[0.0, 1.0, 0.0, -400.0, -0.4, 2.0, 0.0, 0.5, 0.3]);
        let b = DMatrix::from_row_slice(3, 2, &[0.0, 0.0, 1.0, 0.0, 0.2, 1.0]);
        let (phi, gamma) = zoh(&a, &b, 1e-3).unwrap();
        let q = DMatrix::from_diagonal(&nalgebra::DVector::from_vec(vec![10.0, 0.1, 1.0]));
        let r = DMatrix::from_row_slice(2, 2, &[1e-2, 1e-3, 1e-3, 2e-2]);
        let lqr = dlqr(&phi, &gamma, &q, &r).unwrap();
        let relative = dare_residual(&lqr.p, &phi, &gamma, &q, &r).unwrap();
        assert!(relative < 1e-9, "relative residual {relative:e}");
        assert!(spectral_radius(&(&phi - &gamma * &lqr.k)) < 1.0);
    }

    #[test]
    fn bad_inputs_are_errors() {
        let phi = scalar(1.0);
        assert!(matches!(
            dare(&phi, &scalar(1.0), &scalar(-1.0), &scalar(1.0)),
            Err(LqrError::NotPositiveSemidefinite { matrix: "Q", .. })
        ));
        assert!(matches!(
            dare(&phi, &scalar(1.0), &scalar(1.0), &scalar(0.0)),
            Err(LqrError::NotPositiveDefinite { matrix: "R" })
        ));
        assert!(matches!(
            dare(&phi, &scalar(f64::NAN), &scalar(1.0), &scalar(1.0)),
            Err(LqrError::NotFinite { .. })
        ));
        // Unstable and uncontrollable: no stabilizing solution.
        assert!(dare(&scalar(1.5), &scalar(0.0), &scalar(1.0), &scalar(1.0)).is_err());
        assert!(matches!(zoh(&phi, &scalar(1.0), -1.0), Err(LqrError::NotFinite { .. })));
        assert!(matches!(
            zoh(&DMatrix::zeros(2, 3), &scalar(1.0), 0.1),
            Err(LqrError::Dimension { matrix: "A", .. })
        ));
    }
}
