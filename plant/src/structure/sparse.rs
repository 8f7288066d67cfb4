//! Row-segment sparse matrices for the mass-matrix parts.
//!
//! In the Galerkin basis a beam's coordinates couple only with its own and its ancestors',
//! so the N_e × N_e sums H_ab and W_a are about 40 % full at n = 5. Each row keeps its runs
//! of nonzero columns; products cost the number of nonzeros, and a dense matrix (a modal
//! basis) becomes one run per row.

use nalgebra::DMatrix;

/// A matrix stored as runs of nonzero entries within each row.
#[derive(Clone, Debug, PartialEq)]
pub struct SparseRows {
    /// (row, first column, offset into `values`, length).
    runs: Vec<(usize, usize, usize, usize)>,
    values: Vec<f64>,
}

impl SparseRows {
    /// Keeps the entries of `m` that are not exactly zero.
    pub fn from_dense(m: &DMatrix<f64>) -> Self {
        let mut s = SparseRows { runs: Vec::new(), values: Vec::new() };
        for i in 0..m.nrows() {
            let mut j = 0;
            while j < m.ncols() {
                if m[(i, j)] == 0.0 {
                    j += 1;
                    continue;
                }
                let start = j;
                while j < m.ncols() && m[(i, j)] != 0.0 {
                    j += 1;
                }
                s.runs.push((i, start, s.values.len(), j - start));
                s.values.extend((start..j).map(|c| m[(i, c)]));
            }
        }
        s
    }

    /// Stored entries.
    pub fn nonzeros(&self) -> usize {
        self.values.len()
    }

    /// y += α M x.
    pub fn gemv_add(&self, alpha: f64, x: &[f64], y: &mut [f64]) {
        for &(row, col, offset, len) in &self.runs {
            y[row] += alpha * dot(&self.values[offset..offset + len], &x[col..col + len]);
        }
    }
}

/// Σ aᵢ bᵢ with four partial sums, which the compiler keeps in vector registers (a single
/// running sum is a serial chain of additions that it may not reorder).
fn dot(a: &[f64], b: &[f64]) -> f64 {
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

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::DVector;

    #[test]
    fn products_equal_the_dense_ones() {
        let m =
            DMatrix::from_fn(7, 7, |i, j| if (i + 2 * j) % 3 == 0 { (i * 7 + j) as f64 - 20.0 } else { 0.0 });
        let s = SparseRows::from_dense(&m);
        assert!(s.nonzeros() < 49);
        let x = DVector::from_fn(7, |i, _| (i as f64).sin());
        let mut out = vec![1.0; 7];
        s.gemv_add(2.0, x.as_slice(), &mut out);
        let expected = DVector::from_element(7, 1.0) + &m * &x * 2.0;
        assert!((DVector::from_vec(out) - expected).amax() < 1e-12);
    }
}
