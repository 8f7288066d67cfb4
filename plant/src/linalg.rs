//! Small dense kernels the hot paths need without allocating.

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
}
