//! The immutable aircraft model: data, options and everything precomputed from them.
//!
//! A `Model` is built once and never mutated; trim, linearization, modes and the integrators
//! take it by shared reference (after MuJoCo's mjModel / mjData split).

use std::fmt;

use nalgebra::DMatrix;

use crate::aero::{AeroGeometryError, StripSet, StripTheory};
use crate::data::AircraftData;
use crate::dynamics::{BeamSensor, Engine};
use crate::modal::{modal_projection, vacuum_modes_of, ModalError, VacuumModes};
use crate::structure::quadrature::QuadratureOptions;
use crate::structure::shape::MAX_SHAPE_FUNCTIONS;
use crate::structure::Structure;

/// Default number of shape functions per displacement (the paper's choice).
pub const DEFAULT_SHAPE_FUNCTIONS: usize = 5;

/// How the body axes are held.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Support {
    /// A free-flying aircraft: six rigid-body degrees of freedom.
    Free,
    /// The body axes are fixed to the ground (a cantilever test article; no rigid-body motion).
    Clamped,
}

/// How to build a model from a data set.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ModelOptions {
    /// Shape functions per displacement, n (1..=12).
    pub n_shape: usize,
    /// Free flight or clamped body axes.
    pub support: Support,
    /// Quadrature of the section integrals (mass, stiffness).
    pub quadrature: QuadratureOptions,
    /// Quadrature of the aerodynamic strips.
    pub aero_quadrature: QuadratureOptions,
    /// Modal structural damping ratio ζ_s of every elastic vacuum mode (0, as in the paper).
    pub structural_damping_ratio: f64,
    /// The strip aerodynamics: the paper's quasi-steady strips (default) or unsteady ones
    /// with their lag states (docs/model.md §17).
    pub strip_theory: StripTheory,
}

impl Default for ModelOptions {
    fn default() -> Self {
        Self {
            n_shape: DEFAULT_SHAPE_FUNCTIONS,
            support: Support::Free,
            quadrature: QuadratureOptions::default(),
            aero_quadrature: QuadratureOptions::aerodynamic(),
            structural_damping_ratio: 0.0,
            strip_theory: StripTheory::QuasiSteady,
        }
    }
}

impl ModelOptions {
    /// Free-flying model with `n` shape functions.
    pub fn with_n(n: usize) -> Self {
        Self { n_shape: n, ..Self::default() }
    }

    fn validate(&self) -> Result<(), ModelError> {
        if !(1..=MAX_SHAPE_FUNCTIONS).contains(&self.n_shape) {
            return Err(ModelError::Option {
                field: "n",
                reason: format!("{} shape functions: must be 1 to {MAX_SHAPE_FUNCTIONS}", self.n_shape),
            });
        }
        for (name, q) in [("quadrature", &self.quadrature), ("aero_quadrature", &self.aero_quadrature)] {
            if !(1..=32).contains(&q.gauss_points) {
                return Err(ModelError::Option {
                    field: name,
                    reason: format!("{} Gauss points: must be 1 to 32", q.gauss_points),
                });
            }
            if q.subintervals_per_length == Some(0) {
                return Err(ModelError::Option {
                    field: name,
                    reason: "at least one sub-interval is needed".into(),
                });
            }
        }
        let zeta = self.structural_damping_ratio;
        if !(zeta.is_finite() && (0.0..1.0).contains(&zeta)) {
            return Err(ModelError::Option {
                field: "structural_damping_ratio",
                reason: format!("{zeta}: must be in [0, 1)"),
            });
        }
        Ok(())
    }
}

/// A model that cannot be built.
#[derive(Clone, Debug, PartialEq)]
pub enum ModelError {
    /// An option is out of range.
    Option {
        /// The option's name.
        field: &'static str,
        /// Why it is refused.
        reason: String,
    },
    /// The data set failed validation.
    Data(crate::data::DataError),
    /// The modal analysis behind a reduced model or the damping failed.
    Modal(ModalError),
    /// A lifting beam's geometry does not allow strips.
    Aero(AeroGeometryError),
}

impl fmt::Display for ModelError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Option { field, reason } => write!(f, "model option '{field}': {reason}"),
            Self::Data(e) => write!(f, "{e}"),
            Self::Modal(e) => write!(f, "{e}"),
            Self::Aero(e) => write!(f, "component '{}': aero: {}", e.component, e.reason),
        }
    }
}

impl std::error::Error for ModelError {}

/// The aircraft model (immutable once built).
#[derive(Clone, Debug)]
pub struct Model {
    /// The data set it was built from.
    pub data: AircraftData,
    /// The options it was built with.
    pub options: ModelOptions,
    /// Structure: geometry, mass and stiffness.
    pub structure: Structure,
    /// Aerodynamic strips.
    pub aero: StripSet,
    /// Thrust points.
    pub engines: Vec<Engine>,
    /// Tip deflection and root bending moment maps, one per beam.
    pub sensors: Vec<BeamSensor>,
    /// Structural damping D (N_e × N_e) when ζ_s > 0.
    pub damping: Option<DMatrix<f64>>,
    /// The vacuum modes (docs/model.md §8), solved once when the model is built.
    pub modes: VacuumModes,
    /// η = P q_e, the logged modal amplitudes from the elastic coordinates
    /// ([`crate::modal::modal_projection`]).
    pub modal_projection: DMatrix<f64>,
}

impl Model {
    /// Builds the full Galerkin model; the data are validated again (they may come from code).
    pub fn build(data: AircraftData, options: ModelOptions) -> Result<Self, ModelError> {
        options.validate()?;
        data.validate("model data").map_err(ModelError::Data)?;
        let structure = Structure::build(&data, options.n_shape, &options.quadrature);
        let aero = StripSet::build(
            &data,
            &structure,
            &options.aero_quadrature,
            options.n_shape,
            options.strip_theory,
        )
        .map_err(ModelError::Aero)?;
        let engines = Engine::all(&data, &structure);
        let sensors = BeamSensor::all(&data, &structure);
        let model = Self::with_modes(data, options, structure, aero, engines, sensors, None)?;
        if options.structural_damping_ratio > 0.0 {
            let damping = modal_damping(&model, options.structural_damping_ratio);
            return Ok(Self { damping: Some(damping), ..model });
        }
        Ok(model)
    }

    /// The model of these parts, with its vacuum modes solved and its modal projection.
    fn with_modes(
        data: AircraftData,
        options: ModelOptions,
        structure: Structure,
        aero: StripSet,
        engines: Vec<Engine>,
        sensors: Vec<BeamSensor>,
        damping: Option<DMatrix<f64>>,
    ) -> Result<Self, ModelError> {
        let modes = vacuum_modes_of(&structure, options.support).map_err(ModelError::Modal)?;
        let empty = DMatrix::zeros(0, 0);
        let mut model = Self {
            data,
            options,
            structure,
            aero,
            engines,
            sensors,
            damping,
            modes,
            modal_projection: empty,
        };
        model.modal_projection = modal_projection(&model, &model.modes).map_err(ModelError::Modal)?;
        Ok(model)
    }

    /// The full model, or with `reduced = Some(m)` the reduced model on its first m elastic
    /// modes.
    pub fn build_full_or_reduced(
        data: AircraftData,
        options: ModelOptions,
        reduced: Option<usize>,
    ) -> Result<Self, ModelError> {
        let full = Self::build(data, options)?;
        match reduced {
            Some(m) => full.reduced(m),
            None => Ok(full),
        }
    }

    /// The reduced model on the first `m` elastic vacuum modes (docs/model.md §9): the same
    /// model in the basis q_e = D_e ζ.
    pub fn reduced(&self, m: usize) -> Result<Self, ModelError> {
        let basis = self.modes.reduced_basis(m).map_err(ModelError::Modal)?;
        self.in_basis(&basis)
    }

    /// The same model in the elastic basis q_e = D ζ (one code path for full and reduced),
    /// with the vacuum modes solved in that basis.
    pub fn in_basis(&self, d: &DMatrix<f64>) -> Result<Self, ModelError> {
        Self::with_modes(
            self.data.clone(),
            self.options,
            self.structure.in_basis(d),
            self.aero.in_basis(d),
            self.engines.iter().map(|e| e.in_basis(d)).collect(),
            self.sensors.iter().map(|s| s.in_basis(d)).collect(),
            self.damping.as_ref().map(|c| d.transpose() * c * d),
        )
    }

    /// Number of elastic coordinates N_e.
    pub fn n_e(&self) -> usize {
        self.structure.n_e()
    }

    /// Number of generalized velocities N = 6 + N_e.
    pub fn n_dof(&self) -> usize {
        6 + self.n_e()
    }

    /// Whether the elastic coordinates are a reduced modal basis.
    pub fn is_reduced(&self) -> bool {
        self.structure.basis.is_some()
    }
}

/// D = Σ_k 2 ζ ω_k (M₀ φ_k)_e (M₀ φ_k)_eᵀ over the elastic vacuum modes: modal damping ζ of
/// every mode, in the elastic rows (docs/model.md §5).
fn modal_damping(model: &Model, zeta: f64) -> DMatrix<f64> {
    let modes = &model.modes;
    let n_e = model.n_e();
    let m_phi = model.structure.mass.m0() * &modes.shapes;
    let first = m_phi.nrows() - n_e;
    let mut d = DMatrix::zeros(n_e, n_e);
    for k in modes.rigid_modes..modes.omega_squared.len() {
        let column = m_phi.view((first, k), (n_e, 1));
        let omega = modes.omega_squared[k].max(0.0).sqrt();
        d += column * column.transpose() * (2.0 * zeta * omega);
    }
    d
}
