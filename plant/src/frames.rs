//! Frames and attitude (docs/model.md §1).
//!
//! Inertial axes XYZ are north-east-down; body axes xyz have x forward, y right, z down.

use nalgebra::{Matrix3, Vector3};

/// Standard gravity, m/s², along +Z (down).
pub const STANDARD_GRAVITY: f64 = 9.80665;

/// The 3-2-1 direction-cosine matrix C(φ, θ, ψ) of Eq. (3): it maps components in the parent
/// axes (XYZ, or the body axes for a component) to components in the rotated axes.
///
/// C = R₁(φ) R₂(θ) R₃(ψ); its rows are the rotated axes expressed in the parent axes.
pub fn direction_cosines(phi: f64, theta: f64, psi: f64) -> Matrix3<f64> {
    let (sf, cf) = phi.sin_cos();
    let (st, ct) = theta.sin_cos();
    let (sp, cp) = psi.sin_cos();
    Matrix3::new(
        ct * cp,
        ct * sp,
        -st,
        sf * st * cp - cf * sp,
        sf * st * sp + cf * cp,
        sf * ct,
        cf * st * cp + sf * sp,
        cf * st * sp - sf * cp,
        cf * ct,
    )
}

/// Euler-angle rates Θ̇ = E(φ, θ)⁻¹ ω for the 3-2-1 angles of Eq. (3) (singular at θ = ±90°).
pub fn euler_rates(phi: f64, theta: f64, omega: &Vector3<f64>) -> Vector3<f64> {
    let (sf, cf) = phi.sin_cos();
    let (st, ct) = theta.sin_cos();
    let (p, q, r) = (omega.x, omega.y, omega.z);
    let lateral = q * sf + r * cf;
    Vector3::new(p + lateral * st / ct, q * cf - r * sf, lateral / ct)
}

/// The cross-product matrix [a]×, so that [a]× b = a × b.
pub fn skew(a: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -a.z, a.y, a.z, 0.0, -a.x, -a.y, a.x, 0.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn direction_cosines_is_the_product_of_elementary_rotations() {
        let (phi, theta, psi): (f64, f64, f64) = (0.3, -0.7, 2.1);
        let r1 = Matrix3::new(1.0, 0.0, 0.0, 0.0, phi.cos(), phi.sin(), 0.0, -phi.sin(), phi.cos());
        let r2 = Matrix3::new(theta.cos(), 0.0, -theta.sin(), 0.0, 1.0, 0.0, theta.sin(), 0.0, theta.cos());
        let r3 = Matrix3::new(psi.cos(), psi.sin(), 0.0, -psi.sin(), psi.cos(), 0.0, 0.0, 0.0, 1.0);
        let c = direction_cosines(phi, theta, psi);
        assert!((c - r1 * r2 * r3).norm() < 1e-15);
        assert!((c * c.transpose() - Matrix3::identity()).norm() < 1e-15);
    }

    #[test]
    fn swept_dihedral_wing_axis_points_right_aft_and_up() {
        // Right wing of the GTM data: θ = 5.16° dihedral, ψ = 110.55° (20.55° sweep).
        let c = direction_cosines(0.0, 5.16f64.to_radians(), 110.55f64.to_radians());
        let e_x = c.row(0).transpose();
        assert!(e_x.x < 0.0 && e_x.y > 0.0 && e_x.z < 0.0);
        assert!((e_x.z + 5.16f64.to_radians().sin()).abs() < 1e-15);
    }

    #[test]
    fn euler_rates_invert_the_rate_matrix() {
        let (phi, theta): (f64, f64) = (0.4, -0.3);
        let rates = Vector3::new(0.1, -0.2, 0.3);
        // ω = E Θ̇ with E from Eq. (3): p = φ̇ − ψ̇ sθ, q = θ̇ cφ + ψ̇ sφ cθ, r = −θ̇ sφ + ψ̇ cφ cθ.
        let omega = Vector3::new(
            rates.x - rates.z * theta.sin(),
            rates.y * phi.cos() + rates.z * phi.sin() * theta.cos(),
            -rates.y * phi.sin() + rates.z * phi.cos() * theta.cos(),
        );
        assert!((euler_rates(phi, theta, &omega) - rates).norm() < 1e-15);
    }

    #[test]
    fn skew_is_the_cross_product() {
        let a = Vector3::new(1.0, -2.0, 0.5);
        let b = Vector3::new(0.3, 0.1, -4.0);
        assert!((skew(&a) * b - a.cross(&b)).norm() < 1e-15);
    }
}
