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

use nalgebra::{DMatrix, DVector, DVectorView, Matrix3, Matrix3xX, RowDVector, Vector3};

use super::sparse::InterleavedParts;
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
    /// G_ab = H_ab + H_ba for the pairs a ≤ b, H_ab = Σ m P_aᵀ P_b (symmetric N_e × N_e), and
    /// W_a = H_bc − H_cb, (a, b, c) cyclic (antisymmetric N_e × N_e), stored together.
    parts: InterleavedParts,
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
        let w: [DMatrix<f64>; 3] = std::array::from_fn(|a| {
            let (b, c) = ((a + 1) % 3, (a + 2) % 3);
            &h[b][c] - &h[c][b]
        });
        let l_sym = PAIRS.map(|(a, b)| &l[a][b] + &l[b][a]);
        let g_dense = PAIRS.map(|(a, b)| &h[a][b] + &h[b][a]);
        let ee_translation = (&g_dense[0] + &g_dense[1] + &g_dense[2]) * 0.5;
        let interleaved = InterleavedParts::new(&g_dense, &w);
        let mut parts = MassMatrix {
            m0: DMatrix::zeros(6 + n_e, 6 + n_e),
            total_mass,
            first_moment0,
            s1,
            second_moment0,
            inertia_sum,
            l_sym,
            parts: interleaved,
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

    /// Forms the q_e-dependent products of the current evaluation into `terms`: the nine
    /// sparse products G_ab q_e, W_a q_e and W_a q̇_e (each formed once, then read by M(q_e), Ṁ V
    /// and ∂T/∂q_e alike), the first and second moments of mass and their rates.
    pub fn terms_into(&self, q: &DVector<f64>, q_dot: &DVector<f64>, terms: &mut MassTerms) {
        self.parts.products(q.as_slice(), q_dot.as_slice(), terms.products.as_mut_slice());
        terms.first_moment = self.first_moment(q);
        terms.first_moment_rate = &self.s1 * q_dot;
        // Σ m p pᵀ = S₀ + L q + (L q)ᵀ + [½ qᵀ G_ab q]; its rate with q̇ᵀ G_ab q (G symmetric).
        terms.second_moment = self.second_moment0;
        for (k, &(a, b)) in PAIRS.iter().enumerate() {
            let value = row_dot(&self.l_sym[k], q) + 0.5 * q.dot(&terms.g_q(k));
            let rate = row_dot(&self.l_sym[k], q_dot) + q_dot.dot(&terms.g_q(k));
            terms.second_moment[(a, b)] += value;
            terms.second_moment_rate[(a, b)] = rate;
            if a != b {
                terms.second_moment[(b, a)] += value;
                terms.second_moment_rate[(b, a)] = rate;
            }
        }
    }

    /// M(q_e) a into `out` (N), from the evaluation's `terms` without forming M: M₀ a plus the
    /// change of the ω rows and columns, whose v–ω block is −[Δc]×, ω–ω block
    /// tr(ΔS) I − ΔS and ω–q̇ rows −(W_a q)ᵀ (Δc, ΔS: the moments' change from q_e = 0).
    pub fn times(&self, terms: &MassTerms, a: &DVector<f64>, out: &mut DVector<f64>) {
        out.gemv(1.0, &self.m0, a, 0.0);
        self.add_change_times(terms, 1.0, a, out);
    }

    /// out += α (M(q_e) − M₀) a, from the evaluation's `terms` (O(N)).
    pub fn add_change_times(&self, terms: &MassTerms, alpha: f64, a: &DVector<f64>, out: &mut DVector<f64>) {
        let n_e = terms.n_e;
        let dc = terms.first_moment - self.first_moment0;
        let ds = terms.second_moment - self.second_moment0;
        let a_v: Vector3<f64> = a.fixed_rows::<3>(0).into_owned();
        let a_w: Vector3<f64> = a.fixed_rows::<3>(3).into_owned();
        let a_e = a.rows(6, n_e);
        let top = -dc.cross(&a_w);
        let mut middle = dc.cross(&a_v) + (Matrix3::identity() * ds.trace() - ds) * a_w;
        for k in 0..3 {
            middle[k] -= terms.w_q(k).dot(&a_e);
        }
        let mut rows = out.fixed_rows_mut::<3>(0);
        rows.axpy(alpha, &top, 1.0);
        let mut rows = out.fixed_rows_mut::<3>(3);
        rows.axpy(alpha, &middle, 1.0);
        let mut elastic = out.rows_mut(6, n_e);
        for k in 0..3 {
            elastic.axpy(-alpha * a_w[k], &terms.w_q(k), 1.0);
        }
    }

    /// The dense M(q_e) into `out` (N × N), Eq. (14), from the evaluation's `terms`: the
    /// ω–q̇ block is the constant part plus the rows qᵀ W_a = −(W_a q)ᵀ.
    pub fn assemble_into(&self, terms: &MassTerms, out: &mut DMatrix<f64>) {
        out.copy_from(&self.m0);
        self.write_rotation_blocks(out, terms.first_moment, terms.second_moment);
        let n = out.nrows();
        for a in 0..3 {
            for (k, w) in terms.w_q(a).iter().enumerate() {
                out[(6 + k, 3 + a)] -= w;
                out[(3 + a, 6 + k)] = out[(6 + k, 3 + a)];
            }
        }
        debug_assert_eq!(n, 6 + terms.n_e);
    }

    /// Ṁ V for V = [v, ω, q̇_e] into `out` (N), from the evaluation's `terms`: only the ω rows
    /// and columns of M vary, so with ċ = S₁ q̇ and Ṡ = d/dt Σ m p pᵀ:
    /// (ṀV)_v = −ċ × ω, (ṀV)_ω = ċ × v + (tr Ṡ I − Ṡ) ω, (ṀV)_e = −Σ_a ω_a W_a q̇.
    pub fn rate_times_velocity(
        &self,
        terms: &MassTerms,
        v: &Vector3<f64>,
        omega: &Vector3<f64>,
        out: &mut DVector<f64>,
    ) {
        let (c_dot, s_dot) = (terms.first_moment_rate, terms.second_moment_rate);
        let top = -c_dot.cross(omega);
        let middle = c_dot.cross(v) + (Matrix3::identity() * s_dot.trace() - s_dot) * omega;
        out.fixed_rows_mut::<3>(0).copy_from(&top);
        out.fixed_rows_mut::<3>(3).copy_from(&middle);
        let n_e = terms.n_e;
        let mut elastic = out.rows_mut(6, n_e);
        elastic.fill(0.0);
        for a in 0..3 {
            elastic.axpy(-omega[a], &terms.w_q_dot(a), 1.0);
        }
    }

    /// Σ m p at q_e: c₀ + S₁ q_e.
    pub fn first_moment(&self, q: &DVector<f64>) -> Vector3<f64> {
        self.first_moment0 + &self.s1 * q
    }

    /// M(q_e) as a new matrix (allocates; the equations of motion use [`Self::terms_into`]).
    pub fn eval(&self, q: &DVector<f64>) -> DMatrix<f64> {
        let mut terms = MassTerms::new(q.len());
        self.terms_into(q, &DVector::zeros(q.len()), &mut terms);
        let mut out = self.m0.clone();
        self.assemble_into(&terms, &mut out);
        out
    }

    /// ∂T/∂q_e = Σ m Pᵀ (v_P × ω) with v_P = v + ω × p + P q̇ (Eq. 35's centripetal and
    /// Coriolis terms), from the precomputed sums and the evaluation's `terms`:
    /// S₁ᵀ(v × ω) + Σ_ab Ω_ab (L_ba + H_ab q) + Σ_a ω_a W_a q̇, Ω = |ω|² I − ω ωᵀ.
    pub fn kinetic_gradient(
        &self,
        terms: &MassTerms,
        v: &Vector3<f64>,
        omega: &Vector3<f64>,
        out: &mut DVector<f64>,
    ) {
        out.gemv_tr(1.0, &self.s1, &v.cross(omega), 0.0);
        let big_omega = Matrix3::identity() * omega.norm_squared() - omega * omega.transpose();
        // Ω is symmetric: Σ_ab Ω_ab X_ab = Σ_{a≤b} Ω_ab (X_ab + X_ba) / (2 if a = b).
        for (k, &(a, b)) in PAIRS.iter().enumerate() {
            let weight = big_omega[(a, b)] * if a == b { 0.5 } else { 1.0 };
            for ((o, l), g) in out.iter_mut().zip(self.l_sym[k].iter()).zip(terms.g_q(k).iter()) {
                *o += weight * (l + g);
            }
        }
        for a in 0..3 {
            out.axpy(omega[a], &terms.w_q_dot(a), 1.0);
        }
    }

    /// Mass, CG and inertia at elastic coordinates q_e.
    pub fn mass_properties(&self, q: &DVector<f64>) -> MassProperties {
        let mass_kg = self.total_mass;
        let cg_m = self.first_moment(q) / mass_kg;
        let mut terms = MassTerms::new(q.len());
        self.terms_into(q, &DVector::zeros(q.len()), &mut terms);
        let s = terms.second_moment;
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

/// The products of M(q_e)'s varying parts with one evaluation's q_e and q̇_e
/// ([`MassMatrix::terms_into`]): sized once, no allocation per evaluation.
#[derive(Clone, Debug)]
pub struct MassTerms {
    /// G_ab q_e for the pairs a ≤ b (6), W_a q_e (3), W_a q̇_e (3), N_e numbers each.
    products: DVector<f64>,
    n_e: usize,
    /// c = Σ m p and ċ.
    first_moment: Vector3<f64>,
    first_moment_rate: Vector3<f64>,
    /// S = Σ m p pᵀ and Ṡ.
    second_moment: Matrix3<f64>,
    second_moment_rate: Matrix3<f64>,
}

impl MassTerms {
    /// Buffers for N_e elastic coordinates.
    pub fn new(n_e: usize) -> Self {
        MassTerms {
            products: DVector::zeros(12 * n_e),
            n_e,
            first_moment: Vector3::zeros(),
            first_moment_rate: Vector3::zeros(),
            second_moment: Matrix3::zeros(),
            second_moment_rate: Matrix3::zeros(),
        }
    }

    /// Σ m p at the evaluation's q_e.
    pub fn first_moment(&self) -> Vector3<f64> {
        self.first_moment
    }

    /// G_ab q_e for pair k of [`PAIRS`].
    fn g_q(&self, k: usize) -> DVectorView<'_, f64> {
        self.products.rows(k * self.n_e, self.n_e)
    }

    /// W_a q_e.
    fn w_q(&self, a: usize) -> DVectorView<'_, f64> {
        self.products.rows((6 + a) * self.n_e, self.n_e)
    }

    /// W_a q̇_e.
    fn w_q_dot(&self, a: usize) -> DVectorView<'_, f64> {
        self.products.rows((9 + a) * self.n_e, self.n_e)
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

/// A row times a column of the same length, without forming a transpose.
fn row_dot(row: &RowDVector<f64>, column: &DVector<f64>) -> f64 {
    crate::linalg::dot(row.as_slice(), column.as_slice())
}

/// The index pairs (a, b), a ≤ b, of the symmetric sums: diagonal first.
const PAIRS: [(usize, usize); 6] = [(0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2)];
