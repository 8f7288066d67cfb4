//! Point kinematics, first order in the elastic coordinates (docs/model.md §4, Eqs. 7–8).
//!
//! Every material point has body-frame position p = p₀ + P q_e and section rotation
//! θ_s = G q_e with constant P, G (3 × N_e). Its velocity is J_P V, J_P = [I₃, −[p]×, P], and
//! its section's angular velocity Ĝ V, Ĝ = [0, I₃, G].

use std::ops::Range;

use nalgebra::{DMatrix, Matrix3, Matrix3xX, Vector3};

use super::shape::ShapeFunctions;
use crate::data::ComponentData;
use crate::frames::direction_cosines;

/// Where each beam's coordinates sit in q_e (Eq. 11):
/// q_e = [q_1 … q_B (bending), ξ_1 … ξ_B (torsion)], n each.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ElasticLayout {
    /// Shape functions per displacement.
    pub n_shape: usize,
    /// Number of beams.
    pub n_beams: usize,
}

impl ElasticLayout {
    /// N_e = 2 n B.
    pub fn len(&self) -> usize {
        2 * self.n_shape * self.n_beams
    }

    /// Whether there are no elastic coordinates.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Indices of beam `i`'s bending coordinates q_i.
    pub fn bending(&self, i: usize) -> Range<usize> {
        i * self.n_shape..(i + 1) * self.n_shape
    }

    /// Indices of beam `i`'s torsion coordinates ξ_i.
    pub fn torsion(&self, i: usize) -> Range<usize> {
        let start = (self.n_beams + i) * self.n_shape;
        start..start + self.n_shape
    }
}

/// The undeformed geometry of one beam.
#[derive(Clone, Debug)]
pub struct BeamGeometry {
    /// The component's name.
    pub name: String,
    /// Index of the parent beam.
    pub parent: Option<usize>,
    /// Attachment station on the parent's axis, m.
    pub station: f64,
    /// Root position r_i, body axes, m.
    pub root: Vector3<f64>,
    /// C_i: maps body components to beam components (rows are eᵢₓ, eᵢᵧ, eᵢ_z).
    pub axes: Matrix3<f64>,
    /// Length L_i, m.
    pub length: f64,
}

impl BeamGeometry {
    /// Geometry of component `c`; `index_of` resolves the parent's name (validated data).
    pub fn new(c: &ComponentData, index_of: impl Fn(&str) -> Option<usize>) -> Self {
        let [phi, theta, psi] = c.euler_deg.map(f64::to_radians);
        Self {
            name: c.name.clone(),
            parent: c.parent.as_deref().and_then(index_of),
            station: c.station,
            root: Vector3::from(c.root),
            axes: direction_cosines(phi, theta, psi),
            length: c.length,
        }
    }

    /// eᵢₓ, the beam axis (root to tip), in body components.
    pub fn e_x(&self) -> Vector3<f64> {
        self.axes.row(0).transpose()
    }

    /// eᵢᵧ in body components.
    pub fn e_y(&self) -> Vector3<f64> {
        self.axes.row(1).transpose()
    }

    /// eᵢ_z, the bending direction, in body components.
    pub fn e_z(&self) -> Vector3<f64> {
        self.axes.row(2).transpose()
    }

    /// The undeformed axis point at station x (m).
    pub fn axis_point(&self, x: f64) -> Vector3<f64> {
        self.root + self.e_x() * x
    }
}

/// Position and elastic Jacobians of one material point.
#[derive(Clone, Debug)]
pub struct PointJacobian {
    /// Undeformed position p₀, body axes, m.
    pub p0: Vector3<f64>,
    /// P: ∂p/∂q_e (3 × N_e).
    pub p: Matrix3xX<f64>,
    /// G: ∂θ_s/∂q_e (3 × N_e).
    pub g: Matrix3xX<f64>,
}

/// The beams of an aircraft with their shape functions: what the kinematics needs.
#[derive(Clone, Debug)]
pub struct Skeleton {
    /// Beam geometry, in data order.
    pub beams: Vec<BeamGeometry>,
    /// Shape functions of each beam.
    pub shapes: Vec<ShapeFunctions>,
    /// The elastic coordinate layout.
    pub layout: ElasticLayout,
}

impl Skeleton {
    /// The point at station `x` (m) of beam `beam`, rigidly offset by `offset` (body axes).
    ///
    /// Own motion: translation eᵢ_z Uᵀq_i, rotation eᵢₓ Ψᵀξ_i − eᵢᵧ U′ᵀq_i; an offset d adds
    /// G × d. A child adds its parent's motion at the attachment station s: the parent's
    /// translation, its section rotation acting on the lever arm from the parent's axis point
    /// to this point, and that rotation itself (Eq. 8's Ω_fi and α_fi terms).
    pub fn point(&self, beam: usize, x: f64, offset: &Vector3<f64>) -> PointJacobian {
        let geometry = &self.beams[beam];
        let n_e = self.layout.len();
        let mut p = Matrix3xX::zeros(n_e);
        let mut g = Matrix3xX::zeros(n_e);
        let shapes = self.shapes[beam].eval(x);
        let (e_x, e_y, e_z) = (geometry.e_x(), geometry.e_y(), geometry.e_z());
        for (j, k) in self.layout.bending(beam).enumerate() {
            p.set_column(k, &(e_z * shapes.u[j]));
            g.set_column(k, &(-e_y * shapes.du[j]));
        }
        for (j, k) in self.layout.torsion(beam).enumerate() {
            g.set_column(k, &(e_x * shapes.psi[j]));
        }
        add_rotation_lever(&mut p, &g, offset);
        let p0 = geometry.axis_point(x) + offset;
        if let Some(parent) = geometry.parent {
            let base = self.point(parent, geometry.station, &Vector3::zeros());
            p += &base.p;
            add_rotation_lever(&mut p, &base.g, &(p0 - base.p0));
            g += &base.g;
        }
        PointJacobian { p0, p, g }
    }

    /// The same point's Jacobians expressed in another basis: P → P D, G → G D.
    pub fn in_basis(point: PointJacobian, basis: Option<&DMatrix<f64>>) -> PointJacobian {
        match basis {
            None => point,
            Some(d) => PointJacobian { p0: point.p0, p: &point.p * d, g: &point.g * d },
        }
    }
}

/// P[:, k] += G[:, k] × lever for every column.
fn add_rotation_lever(p: &mut Matrix3xX<f64>, g: &Matrix3xX<f64>, lever: &Vector3<f64>) {
    if lever.norm_squared() == 0.0 {
        return;
    }
    for (mut pk, gk) in p.column_iter_mut().zip(g.column_iter()) {
        pk += gk.cross(lever);
    }
}
