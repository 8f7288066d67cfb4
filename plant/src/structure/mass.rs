//! Kinetic energy: the mass matrix M(q_e) and ∂T/∂q_e (docs/model.md §5, Eqs. 12–15, 35).
//!
//! T = ½ Vᵀ M(q_e) V, M = Σ ( m J_Pᵀ J_P + Ĝᵀ I_P Ĝ ) over the mass points. Only the
//! −[p]× terms depend on q_e (p = p₀ + P q_e), so M is at most quadratic in q_e and its parts
//! are precomputed once from the point set; evaluating M(q_e) or ∂T/∂q_e then costs O(N_e²)
//! and never visits a quadrature point.
//!
//! With P_a the row a of every point's P stacked over points, the precomputed sums are
//! c₀ = Σ m p₀, S₁ = Σ m P, S₀ = Σ m p₀ p₀ᵀ, L_ab = Σ m p₀_a P_b (a row of N_e numbers),
//! H_ab = P_aᵀ diag(m) P_b (N_e × N_e), W_a = H_bc − H_cb for (a, b, c) cyclic.

use nalgebra::{DMatrix, DVector, Matrix3, Matrix3xX, RowDVector, Vector3};

use super::sparse::SparseRows;
use crate::frames::skew;

/// Mass points: beam quadrature points and lumped masses, with their Jacobians stacked by row.
#[derive(Clone, Debug)]
pub struct PointSet {
    /// Undeformed positions p₀, body axes, m.
    pub p0: Vec<Vector3<f64>>,
    /// Masses (quadrature weight included), kg.
    pub mass: Vec<f64>,
    /// Section inertia tensors in body axes (quadrature weight included), kg m².
    pub inertia: Vec<Matrix3<f64>>,
    /// Row a of every point's P, one point per row (points × N_e).
    pub p_rows: [DMatrix<f64>; 3],
    /// Row a of every point's G, one point per row (points × N_e).
    pub g_rows: [DMatrix<f64>; 3],
}

impl PointSet {
    /// Stacks the points (p₀, P, G, m, I_P).
    pub fn new(points: Vec<(super::kinematics::PointJacobian, f64, Matrix3<f64>)>, n_e: usize) -> Self {
        let count = points.len();
        let mut set = PointSet {
            p0: Vec::with_capacity(count),
            mass: Vec::with_capacity(count),
            inertia: Vec::with_capacity(count),
            p_rows: std::array::from_fn(|_| DMatrix::zeros(count, n_e)),
            g_rows: std::array::from_fn(|_| DMatrix::zeros(count, n_e)),
        };
        for (k, (jac, mass, inertia)) in points.into_iter().enumerate() {
            for a in 0..3 {
                set.p_rows[a].row_mut(k).copy_from(&jac.p.row(a));
                set.g_rows[a].row_mut(k).copy_from(&jac.g.row(a));
            }
            set.p0.push(jac.p0);
            set.mass.push(mass);
            set.inertia.push(inertia);
        }
        set
    }

    /// Number of points.
    pub fn len(&self) -> usize {
        self.mass.len()
    }

    /// Whether the set is empty.
    pub fn is_empty(&self) -> bool {
        self.mass.is_empty()
    }

    /// Number of elastic coordinates N_e.
    pub fn n_e(&self) -> usize {
        self.p_rows[0].ncols()
    }

    /// P (3 × N_e) of point k.
    pub fn p_of(&self, k: usize) -> Matrix3xX<f64> {
        Matrix3xX::from_fn(self.n_e(), |a, j| self.p_rows[a][(k, j)])
    }

    /// G (3 × N_e) of point k.
    pub fn g_of(&self, k: usize) -> Matrix3xX<f64> {
        Matrix3xX::from_fn(self.n_e(), |a, j| self.g_rows[a][(k, j)])
    }
}

impl PointSet {
    /// M(q_e) and ∂T/∂q_e summed point by point straight from the definitions
    /// (M = Σ m J_Pᵀ J_P + Ĝᵀ I_P Ĝ, ∂T/∂q_e = Σ m Pᵀ (v_P × ω)): the slow reference that
    /// [`MassMatrix`] is validated and benchmarked against. `velocity` is V = [v, ω, q̇_e].
    pub fn kinetic_terms_direct(
        &self,
        q: &DVector<f64>,
        velocity: &DVector<f64>,
    ) -> (DMatrix<f64>, DVector<f64>) {
        let n_e = self.n_e();
        let n = 6 + n_e;
        let mut m = DMatrix::zeros(n, n);
        let mut gradient = DVector::zeros(n_e);
        let v = velocity.fixed_rows::<3>(0).into_owned();
        let omega = velocity.fixed_rows::<3>(3).into_owned();
        let q_dot = velocity.rows(6, n_e);
        let mut j = DMatrix::zeros(3, n);
        let mut g_hat = DMatrix::zeros(3, n);
        j.view_mut((0, 0), (3, 3)).copy_from(&Matrix3::identity());
        g_hat.view_mut((0, 3), (3, 3)).copy_from(&Matrix3::identity());
        for k in 0..self.len() {
            let (pk, gk) = (self.p_of(k), self.g_of(k));
            let p = self.p0[k] + &pk * q;
            j.view_mut((0, 3), (3, 3)).copy_from(&-skew(&p));
            j.view_mut((0, 6), (3, n_e)).copy_from(&pk);
            g_hat.view_mut((0, 6), (3, n_e)).copy_from(&gk);
            let inertia = DMatrix::from_column_slice(3, 3, self.inertia[k].as_slice());
            m += j.transpose() * &j * self.mass[k] + g_hat.transpose() * inertia * &g_hat;
            let v_p = v + omega.cross(&p) + &pk * q_dot;
            gradient += pk.transpose() * v_p.cross(&omega) * self.mass[k];
        }
        (m, gradient)
    }
}

/// Mass, centre of mass and inertia of the aircraft.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MassProperties {
    /// Total mass, kg.
    pub mass_kg: f64,
    /// Centre of mass, body axes, m.
    pub cg_m: Vector3<f64>,
    /// Inertia tensor about the body origin, body axes, kg m².
    pub inertia_origin_kgm2: Matrix3<f64>,
    /// Inertia tensor about the centre of mass, body axes, kg m².
    pub inertia_cg_kgm2: Matrix3<f64>,
}

/// The precomputed constant, linear and quadratic parts of M(q_e).
#[derive(Clone, Debug)]
pub struct MassMatrix {
    /// M(0), N × N with N = 6 + N_e.
    m0: DMatrix<f64>,
    total_mass: f64,
    /// c₀ = Σ m p₀.
    first_moment0: Vector3<f64>,
    /// S₁ = Σ m P (3 × N_e): the v–q̇ block and the linear part of the first moment.
    s1: Matrix3xX<f64>,
    /// S₀ = Σ m p₀ p₀ᵀ.
    second_moment0: Matrix3<f64>,
    /// Σ I_P.
    inertia_sum: Matrix3<f64>,
    /// L_ab + L_ba for the pairs a ≤ b of [`PAIRS`], L_ab = Σ m p₀_a P_b.
    l_sym: [RowDVector<f64>; 6],
    /// G_ab = H_ab + H_ba for the pairs a ≤ b, H_ab = Σ m P_aᵀ P_b (symmetric N_e × N_e).
    g_sym: [SparseRows; 6],
    /// W_a = H_bc − H_cb, (a, b, c) cyclic (antisymmetric N_e × N_e).
    w: [SparseRows; 3],
    /// The ω–q̇ block at q_e = 0 (3 × N_e).
    omega_e0: Matrix3xX<f64>,
}

impl MassMatrix {
    /// Precomputes every part from the point set (the only place that loops over points).
    pub fn from_points(points: &PointSet) -> Self {
        let n_e = points.n_e();
        let m = DVector::from_column_slice(&points.mass);
        let total_mass = m.sum();
        let first_moment0 = points.p0.iter().zip(&points.mass).map(|(p, m)| p * *m).sum();
        let second_moment0 = points.p0.iter().zip(&points.mass).map(|(p, m)| p * p.transpose() * *m).sum();
        let inertia_sum = points.inertia.iter().sum();
        let weighted_rows = |a: usize| -> DMatrix<f64> {
            let mut rows = points.p_rows[a].clone();
            for (mut r, mk) in rows.row_iter_mut().zip(m.iter()) {
                r *= *mk;
            }
            rows
        };
        let mp: [DMatrix<f64>; 3] = std::array::from_fn(weighted_rows);
        let s1 = Matrix3xX::from_rows(&std::array::from_fn::<_, 3, _>(|a| mp[a].row_sum()));
        let mp0: [DVector<f64>; 3] = std::array::from_fn(|a| {
            DVector::from_iterator(points.len(), points.p0.iter().zip(m.iter()).map(|(p, mk)| p[a] * mk))
        });
        let l: [[RowDVector<f64>; 3]; 3] =
            std::array::from_fn(|a| std::array::from_fn(|b| mp0[a].transpose() * &points.p_rows[b]));
        let h: [[DMatrix<f64>; 3]; 3] =
            std::array::from_fn(|a| std::array::from_fn(|b| points.p_rows[a].transpose() * &mp[b]));
        let w = std::array::from_fn(|a| {
            let (b, c) = ((a + 1) % 3, (a + 2) % 3);
            SparseRows::from_dense(&(&h[b][c] - &h[c][b]))
        });
        let l_sym = PAIRS.map(|(a, b)| &l[a][b] + &l[b][a]);
        let g_dense = PAIRS.map(|(a, b)| &h[a][b] + &h[b][a]);
        let ee_translation = (&g_dense[0] + &g_dense[1] + &g_dense[2]) * 0.5;
        let g_sym = g_dense.map(|g| SparseRows::from_dense(&g));
        let mut parts = MassMatrix {
            m0: DMatrix::zeros(6 + n_e, 6 + n_e),
            total_mass,
            first_moment0,
            s1,
            second_moment0,
            inertia_sum,
            l_sym,
            g_sym,
            w,
            omega_e0: Matrix3xX::zeros(n_e),
        };
        parts.omega_e0 = omega_e_constant(points, &l);
        parts.m0 = parts.assemble_m0(points, ee_translation);
        parts
    }

    /// M(0).
    pub fn m0(&self) -> &DMatrix<f64> {
        &self.m0
    }

    /// M(0); `ee_translation` = Σ_a H_aa, the translational part of the q̇–q̇ block.
    fn assemble_m0(&self, points: &PointSet, ee_translation: DMatrix<f64>) -> DMatrix<f64> {
        let n_e = points.n_e();
        let mut m0 = DMatrix::zeros(6 + n_e, 6 + n_e);
        m0.view_mut((0, 0), (3, 3)).copy_from(&(Matrix3::identity() * self.total_mass));
        m0.view_mut((0, 6), (3, n_e)).copy_from(&self.s1);
        m0.view_mut((6, 0), (n_e, 3)).copy_from(&self.s1.transpose());
        let mut ee = ee_translation;
        for a in 0..3 {
            for b in 0..3 {
                let mut weighted = points.g_rows[b].clone();
                for (mut r, i) in weighted.row_iter_mut().zip(&points.inertia) {
                    r *= i[(a, b)];
                }
                ee += points.g_rows[a].transpose() * weighted;
            }
        }
        m0.view_mut((6, 6), (n_e, n_e)).copy_from(&ee);
        m0.view_mut((3, 6), (3, n_e)).copy_from(&self.omega_e0);
        m0.view_mut((6, 3), (n_e, 3)).copy_from(&self.omega_e0.transpose());
        self.write_rotation_blocks(&mut m0, self.first_moment0, self.second_moment0);
        m0
    }

    /// Writes the v–ω and ω–ω blocks for the given first and second moments of mass.
    fn write_rotation_blocks(
        &self,
        out: &mut DMatrix<f64>,
        first_moment: Vector3<f64>,
        second_moment: Matrix3<f64>,
    ) {
        let v_omega = -skew(&first_moment);
        out.view_mut((0, 3), (3, 3)).copy_from(&v_omega);
        out.view_mut((3, 0), (3, 3)).copy_from(&v_omega.transpose());
        let omega_omega = Matrix3::identity() * second_moment.trace() - second_moment + self.inertia_sum;
        out.view_mut((3, 3), (3, 3)).copy_from(&omega_omega);
    }

    /// Total mass, kg.
    pub fn total_mass(&self) -> f64 {
        self.total_mass
    }

    /// S₁ = Σ m P (3 × N_e).
    pub fn s1(&self) -> &Matrix3xX<f64> {
        &self.s1
    }

    /// Ṁ V for V = [v, ω, q̇_e] at q_e, into `out` (N): only the ω rows and columns of M vary,
    /// so with ċ = S₁ q̇ and Ṡ = d/dt Σ m p pᵀ:
    /// (ṀV)_v = −ċ × ω, (ṀV)_ω = ċ × v + (tr Ṡ I − Ṡ) ω, (ṀV)_e = −Σ_a ω_a W_a q̇.
    pub fn rate_times_velocity(
        &self,
        q: &DVector<f64>,
        v: &Vector3<f64>,
        omega: &Vector3<f64>,
        q_dot: &DVector<f64>,
        out: &mut DVector<f64>,
    ) {
        let c_dot = &self.s1 * q_dot;
        let mut s_dot = Matrix3::zeros();
        for (k, &(a, b)) in PAIRS.iter().enumerate() {
            let value = self.l_sym[k].dot(&q_dot.transpose())
                + self.g_sym[k].bilinear(q_dot.as_slice(), q.as_slice());
            s_dot[(a, b)] = value;
            s_dot[(b, a)] = value;
        }
        let top = -c_dot.cross(omega);
        let middle = c_dot.cross(v) + (Matrix3::identity() * s_dot.trace() - s_dot) * omega;
        out.fixed_rows_mut::<3>(0).copy_from(&top);
        out.fixed_rows_mut::<3>(3).copy_from(&middle);
        let elastic = &mut out.as_mut_slice()[6..6 + q.len()];
        elastic.fill(0.0);
        for a in 0..3 {
            if omega[a] != 0.0 {
                self.w[a].gemv_add(-omega[a], q_dot.as_slice(), elastic);
            }
        }
    }

    /// Σ m p at q_e: c₀ + S₁ q_e.
    pub fn first_moment(&self, q: &DVector<f64>) -> Vector3<f64> {
        self.first_moment0 + &self.s1 * q
    }

    /// Σ m p pᵀ at q_e: S₀ + L q + (L q)ᵀ + [qᵀ H_ab q], with qᵀ H_ab q = ½ qᵀ G_ab q.
    pub fn second_moment(&self, q: &DVector<f64>) -> Matrix3<f64> {
        let mut s = self.second_moment0;
        for (k, &(a, b)) in PAIRS.iter().enumerate() {
            let value =
                self.l_sym[k].dot(&q.transpose()) + 0.5 * self.g_sym[k].bilinear(q.as_slice(), q.as_slice());
            s[(a, b)] += value;
            if a != b {
                s[(b, a)] += value;
            }
        }
        s
    }

    /// M(q_e) into `out` (N × N), Eq. (14); no loop over points and no allocation.
    ///
    /// The ω–q̇ block is the constant part plus the rows qᵀ W_a = −(W_a q)ᵀ.
    pub fn eval_into(&self, q: &DVector<f64>, out: &mut DMatrix<f64>) {
        out.copy_from(&self.m0);
        self.write_rotation_blocks(out, self.first_moment(q), self.second_moment(q));
        let (n, n_e) = (out.nrows(), q.len());
        for a in 0..3 {
            // The q̇–ω column a gains −W_a q (contiguous in column-major storage); mirror it.
            let column = &mut out.as_mut_slice()[(3 + a) * n + 6..(3 + a) * n + 6 + n_e];
            self.w[a].gemv_add(-1.0, q.as_slice(), column);
            for k in 0..n_e {
                out[(3 + a, 6 + k)] = out[(6 + k, 3 + a)];
            }
        }
    }

    /// M(q_e) as a new matrix.
    pub fn eval(&self, q: &DVector<f64>) -> DMatrix<f64> {
        let mut out = self.m0.clone();
        self.eval_into(q, &mut out);
        out
    }

    /// ∂T/∂q_e = Σ m Pᵀ (v_P × ω) with v_P = v + ω × p + P q̇ (Eq. 35's centripetal and
    /// Coriolis terms), from the precomputed sums:
    /// S₁ᵀ(v × ω) + Σ_ab Ω_ab (L_ba + H_ab q) + Σ_a ω_a W_a q̇, Ω = |ω|² I − ω ωᵀ.
    pub fn kinetic_gradient(
        &self,
        q: &DVector<f64>,
        v: &Vector3<f64>,
        omega: &Vector3<f64>,
        q_dot: &DVector<f64>,
        out: &mut DVector<f64>,
    ) {
        out.gemv_tr(1.0, &self.s1, &v.cross(omega), 0.0);
        let big_omega = Matrix3::identity() * omega.norm_squared() - omega * omega.transpose();
        // Ω is symmetric: Σ_ab Ω_ab X_ab = Σ_{a≤b} Ω_ab (X_ab + X_ba) / (2 if a = b).
        for (k, &(a, b)) in PAIRS.iter().enumerate() {
            let weight = big_omega[(a, b)] * if a == b { 0.5 } else { 1.0 };
            if weight != 0.0 {
                out.axpy(weight, &self.l_sym[k].transpose(), 1.0);
                self.g_sym[k].gemv_add(weight, q.as_slice(), out.as_mut_slice());
            }
        }
        for a in 0..3 {
            if omega[a] != 0.0 {
                self.w[a].gemv_add(omega[a], q_dot.as_slice(), out.as_mut_slice());
            }
        }
    }

    /// Mass, CG and inertia at elastic coordinates q_e.
    pub fn mass_properties(&self, q: &DVector<f64>) -> MassProperties {
        let mass_kg = self.total_mass;
        let cg_m = self.first_moment(q) / mass_kg;
        let s = self.second_moment(q);
        let inertia_origin_kgm2 = Matrix3::identity() * s.trace() - s + self.inertia_sum;
        let parallel_axis = (Matrix3::identity() * cg_m.norm_squared() - cg_m * cg_m.transpose()) * mass_kg;
        MassProperties {
            mass_kg,
            cg_m,
            inertia_origin_kgm2,
            inertia_cg_kgm2: inertia_origin_kgm2 - parallel_axis,
        }
    }
}

/// The constant ω–q̇ block: Σ m [p₀]× P + Σ I_P G.
fn omega_e_constant(points: &PointSet, l: &[[RowDVector<f64>; 3]; 3]) -> Matrix3xX<f64> {
    let n_e = points.n_e();
    let mut block = Matrix3xX::zeros(n_e);
    for a in 0..3 {
        let (b, c) = ((a + 1) % 3, (a + 2) % 3);
        let mut row = &l[b][c] - &l[c][b];
        for bb in 0..3 {
            let weights = DVector::from_iterator(points.len(), points.inertia.iter().map(|i| i[(a, bb)]));
            row += weights.transpose() * &points.g_rows[bb];
        }
        block.set_row(a, &row);
    }
    block
}

/// The index pairs (a, b), a ≤ b, of the symmetric sums: diagonal first.
const PAIRS: [(usize, usize); 6] = [(0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2)];
