//! Shape functions of the Galerkin discretization (docs/model.md §3, Eq. 5).
//!
//! Bending: eigenfunctions of the uniform clamped-free beam,
//! U_j = cosh βx − cos βx − σ_j (sinh βx − sin βx), σ_j = (cosh βL + cos βL)/(sinh βL + sin βL).
//! Torsion: eigenfunctions of the uniform clamped-free shaft, Ψ_j = √2 sin((2j−1)πx/(2L)).
//! Both are normalised so that ∫₀ᴸ U_j² dx = ∫₀ᴸ Ψ_j² dx = L.
//!
//! `cosh z − σ sinh z` cancels catastrophically for large βL; it is evaluated as
//! ((1−σ) eᶻ + (1+σ) e⁻ᶻ)/2 with 1 − σ = (sin βL − cos βL − e^(−βL))/(sinh βL + sin βL),
//! and eᶻ/(sinh βL + sin βL) formed without overflow, which keeps n = 12 (βL ≈ 36) exact.

use std::f64::consts::{FRAC_PI_2, SQRT_2};

/// The largest number of shape functions per displacement supported.
pub const MAX_SHAPE_FUNCTIONS: usize = 12;

/// Tabulated roots β_jL of cos βL cosh βL = −1 (docs/model.md §3), used as Newton starting points.
const CLAMPED_FREE_ROOTS: [f64; 5] = [1.8751040687, 4.6940911330, 7.8547574382, 10.9955407349, 14.1371683910];

/// β_jL of the j-th (1-based) clamped-free beam mode: the j-th root of cos z cosh z + 1 = 0,
/// polished by Newton's method on cos z + 1/cosh z to machine precision.
pub fn clamped_free_root(j: usize) -> f64 {
    let mut z = CLAMPED_FREE_ROOTS.get(j - 1).copied().unwrap_or((2 * j - 1) as f64 * FRAC_PI_2);
    for _ in 0..50 {
        let f = z.cos() + 1.0 / z.cosh();
        let slope = -z.sin() - z.tanh() / z.cosh();
        let dz = f / slope;
        z -= dz;
        if dz.abs() <= 1e-16 * z {
            break;
        }
    }
    z
}

/// Values of all shape functions and their derivatives at one station.
#[derive(Clone, Copy, Debug)]
pub struct ShapeValues {
    /// U_j(x) (dimensionless).
    pub u: [f64; MAX_SHAPE_FUNCTIONS],
    /// U_j′(x), 1/m.
    pub du: [f64; MAX_SHAPE_FUNCTIONS],
    /// U_j″(x), 1/m².
    pub ddu: [f64; MAX_SHAPE_FUNCTIONS],
    /// Ψ_j(x) (dimensionless).
    pub psi: [f64; MAX_SHAPE_FUNCTIONS],
    /// Ψ_j′(x), 1/m.
    pub dpsi: [f64; MAX_SHAPE_FUNCTIONS],
}

/// Per-mode constants of the bending functions.
#[derive(Clone, Copy, Debug, Default)]
struct BendingMode {
    /// β_j, 1/m.
    beta: f64,
    /// β_j L.
    beta_l: f64,
    sigma: f64,
    /// (sin βL − cos βL − e^(−βL))/2, so that (1−σ)eᶻ/2 = this · eᶻ/(sinh βL + sin βL).
    half_numerator: f64,
}

/// The n bending and n torsion shape functions of one beam of length L.
#[derive(Clone, Debug)]
pub struct ShapeFunctions {
    n: usize,
    length: f64,
    bending: [BendingMode; MAX_SHAPE_FUNCTIONS],
    /// γ_j = (2j−1)π/(2L), 1/m.
    torsion: [f64; MAX_SHAPE_FUNCTIONS],
}

impl ShapeFunctions {
    /// Builds the functions; `n` must be in 1..=12 (checked by the model options).
    pub fn new(n: usize, length: f64) -> Self {
        let mut bending = [BendingMode::default(); MAX_SHAPE_FUNCTIONS];
        let mut torsion = [0.0; MAX_SHAPE_FUNCTIONS];
        for j in 0..n {
            let z = clamped_free_root(j + 1);
            bending[j] = BendingMode {
                beta: z / length,
                beta_l: z,
                sigma: (z.cosh() + z.cos()) / (z.sinh() + z.sin()),
                half_numerator: 0.5 * (z.sin() - z.cos() - (-z).exp()),
            };
            torsion[j] = (2 * j + 1) as f64 * FRAC_PI_2 / length;
        }
        Self { n, length, bending, torsion }
    }

    /// Number of functions per displacement.
    pub fn n(&self) -> usize {
        self.n
    }

    /// Beam length, m.
    pub fn length(&self) -> f64 {
        self.length
    }

    /// β_j (1/m) of bending function j (0-based).
    pub fn beta(&self, j: usize) -> f64 {
        self.bending[j].beta
    }

    /// γ_j = (2j−1)π/(2L) (1/m) of torsion function j (0-based).
    pub fn gamma(&self, j: usize) -> f64 {
        self.torsion[j]
    }

    /// All functions and derivatives at station x (m, 0 ≤ x ≤ L); entries past n are zero.
    pub fn eval(&self, x: f64) -> ShapeValues {
        let mut v = ShapeValues {
            u: [0.0; MAX_SHAPE_FUNCTIONS],
            du: [0.0; MAX_SHAPE_FUNCTIONS],
            ddu: [0.0; MAX_SHAPE_FUNCTIONS],
            psi: [0.0; MAX_SHAPE_FUNCTIONS],
            dpsi: [0.0; MAX_SHAPE_FUNCTIONS],
        };
        for j in 0..self.n {
            let b = &self.bending[j];
            let z = b.beta * x;
            let (s, c) = z.sin_cos();
            // eᶻ/(sinh βL + sin βL), formed from e^(βL−z) ≥ 1 so nothing overflows.
            let ez_over_den =
                1.0 / (0.5 * ((b.beta_l - z).exp() - (-b.beta_l - z).exp()) + b.beta_l.sin() * (-z).exp());
            let a = b.half_numerator * ez_over_den; // (1−σ)eᶻ/2
            let bb = 0.5 * (1.0 + b.sigma) * (-z).exp(); // (1+σ)e⁻ᶻ/2
            v.u[j] = a + bb - c + b.sigma * s;
            v.du[j] = b.beta * (a - bb + s + b.sigma * c);
            v.ddu[j] = b.beta * b.beta * (a + bb + c - b.sigma * s);
            let g = self.torsion[j];
            let (sg, cg) = (g * x).sin_cos();
            v.psi[j] = SQRT_2 * sg;
            v.dpsi[j] = SQRT_2 * g * cg;
        }
        v
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::structure::quadrature::beam_rule;

    #[test]
    fn roots_satisfy_the_frequency_equation() {
        for j in 1..=MAX_SHAPE_FUNCTIONS {
            let z = clamped_free_root(j);
            assert!((z.cos() + 1.0 / z.cosh()).abs() < 1e-15 * z, "j={j}: residual within a few ulp of z");
            assert!((z - (2 * j - 1) as f64 * FRAC_PI_2).abs() < 0.31, "j={j} is the j-th root");
        }
    }

    #[test]
    fn functions_meet_the_clamped_free_conditions_to_n_12() {
        let f = ShapeFunctions::new(MAX_SHAPE_FUNCTIONS, 3.0);
        let (root, tip) = (f.eval(0.0), f.eval(3.0));
        for j in 0..MAX_SHAPE_FUNCTIONS {
            assert!(root.u[j].abs() < 1e-12 && root.du[j].abs() < 1e-11, "root j={j}");
            let scale = f.beta(j).powi(2);
            assert!(tip.ddu[j].abs() < 1e-10 * scale, "tip moment j={j}: {}", tip.ddu[j]);
            assert!(root.psi[j].abs() < 1e-15 && tip.dpsi[j].abs() < 1e-12 * f.gamma(j));
        }
    }

    #[test]
    fn functions_are_orthonormal_with_norm_l() {
        let length = 7.5;
        let n = MAX_SHAPE_FUNCTIONS;
        let f = ShapeFunctions::new(n, length);
        let rule = beam_rule(&[0.0, 1.0], length, 3 * n + 4, 8);
        let mut gram_u = [[0.0; MAX_SHAPE_FUNCTIONS]; MAX_SHAPE_FUNCTIONS];
        let mut gram_psi = gram_u;
        for (x, w) in rule.x.iter().zip(&rule.w) {
            let v = f.eval(*x);
            for i in 0..n {
                for j in 0..n {
                    gram_u[i][j] += w * v.u[i] * v.u[j];
                    gram_psi[i][j] += w * v.psi[i] * v.psi[j];
                }
            }
        }
        for i in 0..n {
            for j in 0..n {
                let expected = if i == j { length } else { 0.0 };
                assert!((gram_u[i][j] - expected).abs() < 1e-11 * length, "U {i},{j}: {}", gram_u[i][j]);
                assert!((gram_psi[i][j] - expected).abs() < 1e-12 * length);
            }
        }
    }

    #[test]
    fn derivatives_match_finite_differences() {
        let f = ShapeFunctions::new(MAX_SHAPE_FUNCTIONS, 2.0);
        let h = 1e-6;
        for x in [0.1, 0.77, 1.5, 1.99] {
            let (lo, mid, hi) = (f.eval(x - h), f.eval(x), f.eval(x + h));
            for j in 0..MAX_SHAPE_FUNCTIONS {
                let du = (hi.u[j] - lo.u[j]) / (2.0 * h);
                let ddu = (hi.du[j] - lo.du[j]) / (2.0 * h);
                assert!((du - mid.du[j]).abs() < 1e-6 * f.beta(j), "x={x} j={j}");
                assert!((ddu - mid.ddu[j]).abs() < 1e-6 * f.beta(j).powi(2), "x={x} j={j}");
            }
        }
    }
}
