//! Thrust points and beam sensors: the parts of the model that live at single stations.

use nalgebra::{DMatrix, DVector, Matrix3xX, RowDVector, Vector3};

use crate::aero::GeneralizedForce;
use crate::data::AircraftData;
use crate::structure::Structure;

/// An engine: a share of the total thrust F_e, along body x, at its lumped mass's point.
#[derive(Clone, Debug)]
pub struct Engine {
    /// Name of the lumped mass.
    pub name: String,
    /// Share of F_e.
    pub thrust_share: f64,
    /// Undeformed point, body axes, m.
    pub p0: Vector3<f64>,
    /// P of the point (3 × N_e).
    pub p: Matrix3xX<f64>,
}

impl Engine {
    /// Every lumped mass with a thrust share.
    pub fn all(data: &AircraftData, structure: &Structure) -> Vec<Engine> {
        let mut engines = Vec::new();
        for (i, c) in data.components.iter().enumerate() {
            for l in c.lumped.iter().filter(|l| l.thrust_share > 0.0) {
                let point = structure.point(i, l.x, &Vector3::from(l.offset));
                engines.push(Engine {
                    name: l.name.clone(),
                    thrust_share: l.thrust_share,
                    p0: point.p0,
                    p: point.p,
                });
            }
        }
        engines
    }

    /// The same engine in the basis q_e = D ζ.
    pub fn in_basis(&self, d: &DMatrix<f64>) -> Self {
        Engine { name: self.name.clone(), thrust_share: self.thrust_share, p0: self.p0, p: &self.p * d }
    }

    /// Adds J_Pᵀ f for f = share F_e e_x at the deformed point p₀ + P q_e.
    pub fn add_thrust(&self, thrust_n: f64, q: &DVector<f64>, out: &mut GeneralizedForce) {
        if thrust_n == 0.0 {
            return;
        }
        let f = Vector3::new(self.thrust_share * thrust_n, 0.0, 0.0);
        let p = self.p0 + &self.p * q;
        out.force += f;
        out.moment += p.cross(&f);
        out.elastic.gemv_tr(1.0, &self.p, &f, 1.0);
    }
}

/// Per beam, the linear maps from q_e to its tip bending deflection and root bending moment.
#[derive(Clone, Debug)]
pub struct BeamSensor {
    /// Component name.
    pub component: String,
    /// w_i(L) = U_i(L)ᵀ q_i: the beam's own bending at the tip along zᵢ, m per coordinate.
    pub tip_deflection: RowDVector<f64>,
    /// EI_i(0) w_i″(0): the bending moment at the root, N m per coordinate.
    pub root_bending_moment: RowDVector<f64>,
}

impl BeamSensor {
    /// The tip deflection at elastic coordinates `q_e`, m (allocation-free).
    pub fn tip_deflection_of(&self, q_e: &[f64]) -> f64 {
        self.tip_deflection.iter().zip(q_e.iter()).map(|(a, b)| a * b).sum()
    }

    /// The root bending moment at elastic coordinates `q_e`, N m (allocation-free).
    pub fn root_bending_moment_of(&self, q_e: &[f64]) -> f64 {
        self.root_bending_moment.iter().zip(q_e.iter()).map(|(a, b)| a * b).sum()
    }

    /// One sensor per beam.
    pub fn all(data: &AircraftData, structure: &Structure) -> Vec<BeamSensor> {
        let layout = structure.skeleton.layout;
        data.components
            .iter()
            .enumerate()
            .map(|(i, c)| {
                let shapes = &structure.skeleton.shapes[i];
                let (tip, root) = (shapes.eval(c.length), shapes.eval(0.0));
                let ei_root = c.sections[0].ei;
                let mut tip_row = RowDVector::zeros(layout.len());
                let mut moment_row = RowDVector::zeros(layout.len());
                for (j, k) in layout.bending(i).enumerate() {
                    tip_row[k] = tip.u[j];
                    moment_row[k] = ei_root * root.ddu[j];
                }
                let to_model = |row: RowDVector<f64>| match &structure.basis {
                    Some(b) => row * b,
                    None => row,
                };
                BeamSensor {
                    component: c.name.clone(),
                    tip_deflection: to_model(tip_row),
                    root_bending_moment: to_model(moment_row),
                }
            })
            .collect()
    }

    /// The same sensor in the basis q_e = D ζ.
    pub fn in_basis(&self, d: &DMatrix<f64>) -> Self {
        BeamSensor {
            component: self.component.clone(),
            tip_deflection: &self.tip_deflection * d,
            root_bending_moment: &self.root_bending_moment * d,
        }
    }
}
