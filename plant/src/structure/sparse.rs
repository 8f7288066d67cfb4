//! Row-segment sparse matrices for the mass-matrix parts.
//!
//! In the Galerkin basis a beam's coordinates couple only with its own and its ancestors',
//! so the N_e × N_e sums H_ab and W_a are about 40 % full at n = 5. Each row keeps its runs
//! of nonzero columns; products cost the number of nonzeros, and a dense matrix (a modal
//! basis) becomes one run per row.

use nalgebra::DMatrix;

use crate::linalg::dot;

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

/// The nine N_e × N_e parts of the mass matrix that multiply q_e (G_ab, six) and q_e and q̇_e
/// (W_a, three), stored together: the runs of the union of their patterns, each entry holding
/// the nine values side by side. One pass forms all twelve products, the inner loops over the
/// nine values vectorized: a fifth of the time of twelve separate sparse products at n = 5,
/// where each run is one beam's five functions.
#[derive(Clone, Debug, PartialEq)]
pub struct InterleavedParts {
    /// (row, first column, offset into `values`, length).
    runs: Vec<(usize, usize, usize, usize)>,
    values: Vec<[f64; 9]>,
    n: usize,
}

impl InterleavedParts {
    /// From the six G_ab and the three W_a (square, of one size); keeps the entries where any
    /// of them is not exactly zero.
    pub fn new(g: &[DMatrix<f64>; 6], w: &[DMatrix<f64>; 3]) -> Self {
        let n = g[0].nrows();
        let value = |i: usize, j: usize| -> [f64; 9] {
            std::array::from_fn(|k| if k < 6 { g[k][(i, j)] } else { w[k - 6][(i, j)] })
        };
        let mut parts = InterleavedParts { runs: Vec::new(), values: Vec::new(), n };
        for i in 0..n {
            let mut j = 0;
            while j < n {
                if value(i, j).iter().all(|v| *v == 0.0) {
                    j += 1;
                    continue;
                }
                let start = j;
                while j < n && value(i, j).iter().any(|v| *v != 0.0) {
                    j += 1;
                }
                parts.runs.push((i, start, parts.values.len(), j - start));
                parts.values.extend((start..j).map(|c| value(i, c)));
            }
        }
        parts
    }

    /// `out` = [G_0 q, …, G_5 q, W_0 q, W_1 q, W_2 q, W_0 q̇, W_1 q̇, W_2 q̇] (12 N_e), overwritten.
    pub fn products(&self, q: &[f64], q_dot: &[f64], out: &mut [f64]) {
        let n = self.n;
        out[..12 * n].fill(0.0);
        for &(row, col, offset, len) in &self.runs {
            let mut by_q = [0.0; 9];
            let mut by_rate = [0.0; 3];
            let (x, xd) = (&q[col..col + len], &q_dot[col..col + len]);
            for (v, (x, xd)) in self.values[offset..offset + len].iter().zip(x.iter().zip(xd)) {
                for k in 0..9 {
                    by_q[k] += v[k] * x;
                }
                for k in 0..3 {
                    by_rate[k] += v[6 + k] * xd;
                }
            }
            for (k, value) in by_q.iter().chain(&by_rate).enumerate() {
                out[k * n + row] += value;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::DVector;

    #[test]
    fn interleaved_products_equal_the_dense_ones() {
        let pattern = |seed: usize| {
            DMatrix::from_fn(9, 9, move |i, j| {
                if (i / 3 == j / 3 || j < 3) && !(i * 5 + j * 3 + seed).is_multiple_of(7) {
                    ((i * 7 + j * 11 + seed * 13) % 17) as f64 - 8.0
                } else {
                    0.0
                }
            })
        };
        let g: [DMatrix<f64>; 6] = std::array::from_fn(pattern);
        let w: [DMatrix<f64>; 3] = std::array::from_fn(|a| pattern(6 + a));
        let parts = InterleavedParts::new(&g, &w);
        let q = DVector::from_fn(9, |i, _| (i as f64 * 0.3).sin());
        let q_dot = DVector::from_fn(9, |i, _| (i as f64 * 0.7).cos());
        let mut out = vec![f64::NAN; 12 * 9];
        parts.products(q.as_slice(), q_dot.as_slice(), &mut out);
        let expected: Vec<DVector<f64>> =
            g.iter().chain(&w).map(|m| m * &q).chain(w.iter().map(|m| m * &q_dot)).collect();
        for (k, e) in expected.iter().enumerate() {
            let got = DVector::from_column_slice(&out[k * 9..(k + 1) * 9]);
            assert!((got - e).amax() < 1e-12, "product {k}");
        }
    }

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
