//! Small dense kernels the hot paths need without allocating, and the one central-difference
//! rule of the finite-difference Jacobians.

use faer::linalg::matmul::matmul;
use faer::{Accum, ColMut, ColRef, MatRef, Par};
use nalgebra::{DMatrix, DVector};

/// y ← A x (`y` and `x` as slices of A's row and column counts), by faer's kernels on the
/// matrix's column-major storage: no allocation.
pub fn matvec_into(y: &mut [f64], a: &DMatrix<f64>, x: &[f64]) {
    let a = MatRef::from_column_major_slice(a.as_slice(), a.nrows(), a.ncols());
    let x = ColRef::from_slice(x);
    let y = ColMut::from_slice_mut(y);
    matmul(y.as_mat_mut(), Accum::Replace, a, x.as_mat(), 1.0, Par::Seq);
}

/// Σ aᵢ bᵢ over two slices of one length, with four partial sums, which the compiler keeps in
/// vector registers (a single running sum is a serial chain of additions it may not reorder).
pub fn dot(a: &[f64], b: &[f64]) -> f64 {
    let (a4, b4) = (a.chunks_exact(4), b.chunks_exact(4));
    let tail: f64 = a4.remainder().iter().zip(b4.remainder()).map(|(x, y)| x * y).sum();
    let mut sums = [0.0; 4];
    for (x, y) in a4.zip(b4) {
        for l in 0..4 {
            sums[l] += x[l] * y[l];
        }
    }
    (sums[0] + sums[1]) + (sums[2] + sums[3]) + tail
}

/// Factors the symmetric positive definite `a` in place (lower triangle becomes L, a = L Lᵀ).
/// Returns `false` when `a` is not positive definite.
pub fn cholesky_in_place(a: &mut DMatrix<f64>) -> bool {
    let n = a.nrows();
    for j in 0..n {
        let mut d = a[(j, j)];
        for k in 0..j {
            d -= a[(j, k)] * a[(j, k)];
        }
        if d <= 0.0 || !d.is_finite() {
            return false;
        }
        let d = d.sqrt();
        a[(j, j)] = d;
        for i in j + 1..n {
            let mut s = a[(i, j)];
            for k in 0..j {
                s -= a[(i, k)] * a[(j, k)];
            }
            a[(i, j)] = s / d;
        }
    }
    true
}

/// Solves L Lᵀ x = b in place, with L from [`cholesky_in_place`].
pub fn cholesky_solve_in_place(l: &DMatrix<f64>, b: &mut DVector<f64>) {
    let n = l.nrows();
    for i in 0..n {
        let mut s = b[i];
        for k in 0..i {
            s -= l[(i, k)] * b[k];
        }
        b[i] = s / l[(i, i)];
    }
    for i in (0..n).rev() {
        let mut s = b[i];
        for k in i + 1..n {
            s -= l[(k, i)] * b[k];
        }
        b[i] = s / l[(i, i)];
    }
}

/// The central difference (f(+h) − f(−h)) / (2 h · per): `f` is evaluated at the signed step
/// it is given (it applies the step itself, along a coordinate or a direction), and `per`
/// expresses the derivative per unit of something other than the step (1 for none; a dynamic
/// pressure for a derivative per unit q̄). The one rule of every finite-difference Jacobian
/// of the project (linearization, trim, the multi-rate integrator's aerodynamic matrices, the
/// baseline's reference input).
pub fn central_difference<T, E>(h: f64, per: f64, mut f: impl FnMut(f64) -> Result<T, E>) -> Result<T, E>
where
    T: std::ops::Sub<Output = T> + std::ops::Div<f64, Output = T>,
{
    let plus = f(h)?;
    let minus = f(-h)?;
    Ok((plus - minus) / (2.0 * h * per))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn solves_a_positive_definite_system() {
        let b = DMatrix::from_fn(5, 5, |i, j| ((i * 7 + j * 3) % 5) as f64 - 2.0);
        let a = &b * b.transpose() + DMatrix::identity(5, 5);
        let x = DVector::from_fn(5, |i, _| i as f64 - 1.5);
        let mut rhs = &a * &x;
        let mut l = a.clone();
        assert!(cholesky_in_place(&mut l));
        cholesky_solve_in_place(&l, &mut rhs);
        assert!((rhs - x).amax() < 1e-12);
        let mut indefinite = -a;
        assert!(!cholesky_in_place(&mut indefinite));
    }

    #[test]
    fn central_difference_is_second_order_and_per_unit() {
        let x = 0.7_f64;
        let derivative =
            |h: f64| central_difference(h, 1.0, |s| Ok::<_, ()>(DVector::from_element(1, (x + s).sin())));
        // The error is h²/6 · |f‴| ≈ h² cos(x) / 6: a tenth of the step, a hundredth of the error.
        let coarse = (derivative(1e-2).unwrap()[0] - x.cos()).abs();
        let fine = (derivative(1e-3).unwrap()[0] - x.cos()).abs();
        assert!((coarse / fine - 100.0).abs() < 1.0, "{coarse} {fine}");
        assert!((coarse - 1e-4 * x.cos() / 6.0).abs() < 1e-3 * coarse);
        // Per unit of 4: a quarter of the derivative.
        let quarter =
            central_difference(1e-3, 4.0, |s| Ok::<_, ()>(DVector::from_element(1, 3.0 * (x + s)))).unwrap();
        assert!((quarter[0] - 0.75).abs() < 1e-12);
        // An error of f stops it.
        assert_eq!(
            central_difference(1e-3, 1.0, |s| if s < 0.0 {
                Err("minus")
            } else {
                Ok(DVector::<f64>::zeros(1))
            }),
            Err("minus")
        );
    }
}
