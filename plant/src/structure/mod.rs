//! The structural model (docs/model.md §2–5): beams, shape functions, kinematics, mass and stiffness.

pub mod kinematics;
pub mod mass;
pub mod quadrature;
pub mod shape;
pub mod sparse;

use nalgebra::{DMatrix, Matrix3, Vector3};

use crate::data::AircraftData;
use kinematics::{BeamGeometry, ElasticLayout, PointJacobian, Skeleton};
use mass::{MassMatrix, PointSet};
use quadrature::{beam_rule, BeamRule, QuadratureOptions};
use shape::ShapeFunctions;
use sparse::SparseRows;

/// The assembled structure: geometry, mass points, mass matrix parts and stiffness, in the
/// model's elastic basis (the full Galerkin coordinates, or a reduced modal basis).
#[derive(Clone, Debug)]
pub struct Structure {
    /// Beams, shape functions and the full elastic layout.
    pub skeleton: Skeleton,
    /// q_e(full) = basis · q_e(model); `None` for the full Galerkin coordinates (Eq. 49).
    pub basis: Option<DMatrix<f64>>,
    /// Quadrature rule of each beam.
    pub rules: Vec<BeamRule>,
    /// Mass points (beam quadrature points, then lumped masses) in the model's basis.
    pub mass_points: PointSet,
    /// The precomputed parts of M(q_e).
    pub mass: MassMatrix,
    /// K in the model's basis (N_e × N_e), Eqs. (16)–(18).
    pub stiffness: DMatrix<f64>,
    /// K in the full Galerkin coordinates: block-diagonal by beam and displacement.
    pub stiffness_full: DMatrix<f64>,
    /// `stiffness` with its zeros dropped (block-diagonal in the Galerkin basis), for K q_e
    /// in the right-hand side.
    pub stiffness_sparse: SparseRows,
}

impl Structure {
    /// Assembles the full Galerkin structure of `data` with `n` shape functions per displacement.
    pub fn build(data: &AircraftData, n: usize, quadrature: &QuadratureOptions) -> Self {
        let skeleton = skeleton(data, n);
        let rules: Vec<BeamRule> = data
            .components
            .iter()
            .map(|c| {
                let breaks: Vec<f64> = c.sections.iter().map(|s| s.x).collect();
                beam_rule(&breaks, c.length, quadrature.subintervals_for(n), quadrature.gauss_points)
            })
            .collect();
        let mass_points = mass_points(data, &skeleton, &rules);
        let stiffness_full = stiffness(data, &skeleton, &rules);
        Structure {
            mass: MassMatrix::from_points(&mass_points),
            stiffness: stiffness_full.clone(),
            stiffness_sparse: SparseRows::from_dense(&stiffness_full),
            stiffness_full,
            skeleton,
            basis: None,
            rules,
            mass_points,
        }
    }

    /// The same structure in the basis q_e = D ζ (Eqs. 39–51): P → P D, G → G D, K → Dᵀ K D.
    /// `d` maps this structure's coordinates to the new ones (N_e × m).
    pub fn in_basis(&self, d: &DMatrix<f64>) -> Self {
        let stiffness = d.transpose() * &self.stiffness * d;
        let p = &self.mass_points;
        let mass_points = PointSet {
            p0: p.p0.clone(),
            mass: p.mass.clone(),
            inertia: p.inertia.clone(),
            p_rows: std::array::from_fn(|a| &p.p_rows[a] * d),
            g_rows: std::array::from_fn(|a| &p.g_rows[a] * d),
        };
        let basis = match &self.basis {
            Some(b) => b * d,
            None => d.clone(),
        };
        Structure {
            skeleton: self.skeleton.clone(),
            basis: Some(basis),
            rules: self.rules.clone(),
            mass: MassMatrix::from_points(&mass_points),
            mass_points,
            stiffness_sparse: SparseRows::from_dense(&stiffness),
            stiffness,
            stiffness_full: self.stiffness_full.clone(),
        }
    }

    /// Number of elastic coordinates of the model.
    pub fn n_e(&self) -> usize {
        self.stiffness.nrows()
    }

    /// A point's position and Jacobians in the model's basis.
    pub fn point(&self, beam: usize, x: f64, offset: &Vector3<f64>) -> PointJacobian {
        Skeleton::in_basis(self.skeleton.point(beam, x, offset), self.basis.as_ref())
    }
}

fn skeleton(data: &AircraftData, n: usize) -> Skeleton {
    let beams: Vec<BeamGeometry> =
        data.components.iter().map(|c| BeamGeometry::new(c, |name| data.component_index(name))).collect();
    let shapes = data.components.iter().map(|c| ShapeFunctions::new(n, c.length)).collect();
    let layout = ElasticLayout { n_shape: n, n_beams: beams.len() };
    Skeleton { beams, shapes, layout }
}

/// Section inertia per length in body axes: C_iᵀ diag(i_x, i_y, i_z) C_i.
fn section_inertia(beam: &BeamGeometry, ix: f64, iy: f64, iz: f64) -> Matrix3<f64> {
    beam.axes.transpose() * Matrix3::from_diagonal(&Vector3::new(ix, iy, iz)) * beam.axes
}

/// Beam quadrature points (mass m dx, inertia I_P dx) followed by the lumped masses. A
/// section's mass sits at its centre of mass, d = `cg_aft_of_ea`·c aft of the elastic axis
/// (along −x body), moving with the section as a rigid offset; its own torsional inertia is
/// then i_x − m d², the rest of i_x being the offset mass's (docs/model.md §5).
fn mass_points(data: &AircraftData, skeleton: &Skeleton, rules: &[BeamRule]) -> PointSet {
    let mut points = Vec::new();
    for (i, (c, rule)) in data.components.iter().zip(rules).enumerate() {
        let beam = &skeleton.beams[i];
        for (&x, &w) in rule.x.iter().zip(&rule.w) {
            let s = c.section_at(x / c.length);
            let d = s.cg_offset_m();
            let inertia = section_inertia(beam, s.ix - s.m * d * d, s.iy, s.iz) * w;
            let offset = Vector3::new(-d, 0.0, 0.0);
            points.push((skeleton.point(i, x, &offset), s.m * w, inertia));
        }
    }
    for (i, c) in data.components.iter().enumerate() {
        for l in &c.lumped {
            points.push((skeleton.point(i, l.x, &Vector3::from(l.offset)), l.mass, Matrix3::zeros()));
        }
    }
    PointSet::new(points, skeleton.layout.len())
}

/// K_e = blockdiag over beams of ∫ EI U″U″ᵀ dx and ∫ GJ Ψ′Ψ′ᵀ dx (Eqs. 16–18).
fn stiffness(data: &AircraftData, skeleton: &Skeleton, rules: &[BeamRule]) -> DMatrix<f64> {
    let layout = skeleton.layout;
    let n = layout.n_shape;
    let mut k = DMatrix::zeros(layout.len(), layout.len());
    for (i, (c, rule)) in data.components.iter().zip(rules).enumerate() {
        let (bending, torsion) = (layout.bending(i).start, layout.torsion(i).start);
        for (&x, &w) in rule.x.iter().zip(&rule.w) {
            let s = c.section_at(x / c.length);
            let v = skeleton.shapes[i].eval(x);
            for a in 0..n {
                for b in 0..n {
                    k[(bending + a, bending + b)] += w * s.ei * v.ddu[a] * v.ddu[b];
                    k[(torsion + a, torsion + b)] += w * s.gj * v.dpsi[a] * v.dpsi[b];
                }
            }
        }
    }
    k
}
