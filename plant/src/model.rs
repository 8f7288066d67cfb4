//! The immutable aircraft model: data, options and everything precomputed from them.
//!
//! A `Model` is built once and never mutated; trim, linearization, modes and the integrators
//! take it by shared reference (STYLE.md: MuJoCo's mjModel / mjData split).

use std::fmt;

use crate::data::AircraftData;
use crate::modal::{vacuum_modes, ModalError};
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
    /// Quadrature of the section integrals.
    pub quadrature: QuadratureOptions,
}

impl Default for ModelOptions {
    fn default() -> Self {
        Self {
            n_shape: DEFAULT_SHAPE_FUNCTIONS,
            support: Support::Free,
            quadrature: QuadratureOptions::default(),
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
        let q = &self.quadrature;
        if !(1..=32).contains(&q.gauss_points) {
            return Err(ModelError::Option {
                field: "quadrature.gauss_points",
                reason: format!("{}: must be 1 to 32", q.gauss_points),
            });
        }
        if q.subintervals_per_length == Some(0) {
            return Err(ModelError::Option {
                field: "quadrature.subintervals_per_length",
                reason: "must be at least 1".into(),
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
    /// The modal analysis behind a reduced model failed.
    Modal(ModalError),
}

impl fmt::Display for ModelError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Option { field, reason } => write!(f, "model option '{field}': {reason}"),
            Self::Data(e) => write!(f, "{e}"),
            Self::Modal(e) => write!(f, "{e}"),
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
}

impl Model {
    /// Builds the full Galerkin model; the data are validated again (they may come from code).
    pub fn build(data: AircraftData, options: ModelOptions) -> Result<Self, ModelError> {
        options.validate()?;
        data.validate("model data").map_err(ModelError::Data)?;
        let structure = Structure::build(&data, options.n_shape, &options.quadrature);
        Ok(Self { data, options, structure })
    }

    /// The reduced model on the first `m` elastic vacuum modes (MODEL.md §9): the same
    /// model in the basis q_e = D_e ζ.
    pub fn reduced(&self, m: usize) -> Result<Self, ModelError> {
        let modes = vacuum_modes(self).map_err(ModelError::Modal)?;
        let basis = modes.reduced_basis(m).map_err(ModelError::Modal)?;
        Ok(Self {
            data: self.data.clone(),
            options: self.options,
            structure: self.structure.in_basis(&basis),
        })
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
