//! Vacuum modes (docs/model.md §8, Eqs. 36–38), their description, and the reduced basis (§9).
//!
//! At q = 0, V = 0 the linearized free vibration is M₀ q̈ + K q = 0 with K = blockdiag(0₆, K_e).
//! K x = λ M₀ x is solved by M₀ = L Lᵀ and the symmetric eigenproblem of L⁻¹ K L⁻ᵀ; the
//! modes come out M₀-orthonormal and sorted by ω² = λ.

use std::f64::consts::TAU;
use std::fmt;

use nalgebra::{DMatrix, DVector, SymmetricEigen};

use crate::model::{Model, Support};
use crate::structure::kinematics::{BeamGeometry, Skeleton};
use crate::structure::Structure;

/// A modal analysis that cannot be carried out.
#[derive(Clone, Debug, PartialEq)]
pub enum ModalError {
    /// The mass matrix is not positive definite (Cholesky failed).
    MassNotPositiveDefinite,
    /// The elastic rows of the elastic modes are singular: no modal amplitudes from the
    /// elastic coordinates.
    SingularElasticRows,
    /// More modes were asked for than exist.
    TooManyModes {
        /// Modes asked for.
        requested: usize,
        /// Elastic modes available.
        available: usize,
    },
}

impl fmt::Display for ModalError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::MassNotPositiveDefinite => write!(f, "the mass matrix M0 is not positive definite"),
            Self::SingularElasticRows => {
                write!(f, "the elastic rows of the elastic vacuum modes are singular")
            }
            Self::TooManyModes { requested, available } => {
                write!(f, "{requested} elastic modes requested, the model has {available}")
            }
        }
    }
}

impl std::error::Error for ModalError {}

/// The vacuum modes of a model.
#[derive(Clone, Debug)]
pub struct VacuumModes {
    /// ω² (rad²/s²), ascending; rigid-body ones are zero to round-off.
    pub omega_squared: Vec<f64>,
    /// Mode shapes as columns, M-orthonormal: over [v, ω, q_e] for a free model, over q_e
    /// for a clamped one.
    pub shapes: DMatrix<f64>,
    /// Number of rigid-body modes (6 free, 0 clamped).
    pub rigid_modes: usize,
}

impl VacuumModes {
    /// Natural frequencies in Hz (negative round-off shown as 0).
    pub fn frequencies_hz(&self) -> Vec<f64> {
        self.omega_squared.iter().map(|w2| w2.max(0.0).sqrt() / TAU).collect()
    }

    /// The elastic part (q_e) of mode k (0-based).
    pub fn elastic_part(&self, k: usize) -> DVector<f64> {
        let rows = self.shapes.nrows();
        let start = rows - self.n_e();
        self.shapes.view((start, k), (self.n_e(), 1)).column(0).into_owned()
    }

    /// Number of elastic coordinates the shapes span.
    pub fn n_e(&self) -> usize {
        self.shapes.nrows() - self.rigid_modes
    }

    /// D_e: the elastic parts of the first `m` elastic modes (modes 7 … 6+m when free), Eq. (49).
    pub fn reduced_basis(&self, m: usize) -> Result<DMatrix<f64>, ModalError> {
        let available = self.omega_squared.len() - self.rigid_modes;
        if m == 0 || m > available {
            return Err(ModalError::TooManyModes { requested: m, available });
        }
        let columns: Vec<DVector<f64>> =
            (self.rigid_modes..self.rigid_modes + m).map(|k| self.elastic_part(k)).collect();
        Ok(DMatrix::from_columns(&columns))
    }
}

/// Solves K x = λ M x for symmetric K and symmetric positive definite M.
/// Returns λ ascending and M-orthonormal eigenvectors as columns.
pub fn symmetric_definite_eigen(
    k: &DMatrix<f64>,
    m: &DMatrix<f64>,
) -> Result<(Vec<f64>, DMatrix<f64>), ModalError> {
    let l = m.clone().cholesky().ok_or(ModalError::MassNotPositiveDefinite)?.unpack();
    let half = l.solve_lower_triangular(k).ok_or(ModalError::MassNotPositiveDefinite)?;
    let c = l.solve_lower_triangular(&half.transpose()).ok_or(ModalError::MassNotPositiveDefinite)?;
    let eigen = SymmetricEigen::new((&c + c.transpose()) * 0.5);
    let mut order: Vec<usize> = (0..eigen.eigenvalues.len()).collect();
    order.sort_by(|&a, &b| eigen.eigenvalues[a].total_cmp(&eigen.eigenvalues[b]));
    let values = order.iter().map(|&i| eigen.eigenvalues[i]).collect();
    let sorted =
        DMatrix::from_columns(&order.iter().map(|&i| eigen.eigenvectors.column(i)).collect::<Vec<_>>());
    let shapes = l.transpose().solve_upper_triangular(&sorted).ok_or(ModalError::MassNotPositiveDefinite)?;
    Ok((values, shapes))
}

/// The vacuum modes of `model` (Eqs. 36–38), solved afresh: a model holds its own in
/// [`Model::modes`], solved once when it was built.
pub fn vacuum_modes(model: &Model) -> Result<VacuumModes, ModalError> {
    vacuum_modes_of(&model.structure, model.options.support)
}

/// The vacuum modes of structure `s` with `support` (Eqs. 36–38).
pub fn vacuum_modes_of(s: &Structure, support: Support) -> Result<VacuumModes, ModalError> {
    let n_e = s.n_e();
    let m0 = s.mass.m0();
    let (values, shapes) = match support {
        Support::Free => {
            let mut k = DMatrix::zeros(6 + n_e, 6 + n_e);
            k.view_mut((6, 6), (n_e, n_e)).copy_from(&s.stiffness);
            symmetric_definite_eigen(&k, m0)?
        }
        Support::Clamped => {
            symmetric_definite_eigen(&s.stiffness, &m0.view((6, 6), (n_e, n_e)).into_owned())?
        }
    };
    let rigid_modes = if support == Support::Free { 6 } else { 0 };
    Ok(VacuumModes { omega_squared: values, shapes, rigid_modes })
}

/// Bending or torsion.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Displacement {
    /// Bending w_i along z_i.
    Bending,
    /// Torsion ϕ_i about x_i.
    Torsion,
}

impl Displacement {
    /// Lower-case name.
    pub fn name(self) -> &'static str {
        match self {
            Self::Bending => "bending",
            Self::Torsion => "torsion",
        }
    }
}

/// Symmetry of a mode about the aircraft's x–z plane.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Symmetry {
    /// Unchanged by the mirror image.
    Symmetric,
    /// Changes sign under the mirror image.
    Antisymmetric,
    /// Neither (a near-degenerate pair mixed, or an asymmetric data set).
    Mixed,
    /// Rigid-body mode, or the data set has no mirror plane.
    NotApplicable,
}

impl Symmetry {
    /// Short name for tables.
    pub fn name(self) -> &'static str {
        match self {
            Self::Symmetric => "sym",
            Self::Antisymmetric => "anti",
            Self::Mixed => "mixed",
            Self::NotApplicable => "-",
        }
    }
}

/// A share of a mode's strain energy.
#[derive(Clone, Debug, PartialEq)]
pub struct EnergyShare {
    /// Component name.
    pub component: String,
    /// Which displacement.
    pub displacement: Displacement,
    /// Fraction of the mode's strain energy, 0..1.
    pub share: f64,
}

/// What a mode is: frequency, symmetry and where its strain energy sits.
#[derive(Clone, Debug, PartialEq)]
pub struct ModeDescription {
    /// 1-based mode number (rigid modes included, as in the paper's Fig. 3).
    pub number: usize,
    /// Natural frequency, Hz.
    pub frequency_hz: f64,
    /// Whether it is a rigid-body mode.
    pub rigid: bool,
    /// Symmetry about the x–z plane.
    pub symmetry: Symmetry,
    /// Strain-energy shares by component and displacement, largest first (empty when rigid).
    pub shares: Vec<EnergyShare>,
}

impl ModeDescription {
    /// "fuselage bending 52%, right_wing bending 20%, …" for the largest `count` shares.
    pub fn summary(&self, count: usize) -> String {
        if self.rigid {
            return "rigid body".into();
        }
        let parts: Vec<String> = self
            .shares
            .iter()
            .take(count)
            .map(|s| format!("{} {} {:.0}%", s.component, s.displacement.name(), 100.0 * s.share))
            .collect();
        parts.join(", ")
    }
}

/// Symmetry measures above this (in magnitude) classify a mode as symmetric or antisymmetric.
const SYMMETRY_THRESHOLD: f64 = 0.99;

/// Describes every mode of `modes` for `model`.
pub fn describe_modes(model: &Model, modes: &VacuumModes) -> Vec<ModeDescription> {
    let s = &model.structure;
    let mirror = mirror_map(&s.skeleton);
    let freqs = modes.frequencies_hz();
    (0..modes.omega_squared.len())
        .map(|k| {
            let rigid = k < modes.rigid_modes;
            let full = match &s.basis {
                Some(b) => b * modes.elastic_part(k),
                None => modes.elastic_part(k),
            };
            let (shares, symmetry) = if rigid {
                (Vec::new(), Symmetry::NotApplicable)
            } else {
                (energy_shares(model, &full), classify(&s.stiffness_full, &full, mirror.as_deref()))
            };
            ModeDescription { number: k + 1, frequency_hz: freqs[k], rigid, symmetry, shares }
        })
        .collect()
}

/// Strain energy ½ φ_bᵀ K_b φ_b of each beam's bending and torsion block, normalised.
fn energy_shares(model: &Model, phi: &DVector<f64>) -> Vec<EnergyShare> {
    let s = &model.structure;
    let layout = s.skeleton.layout;
    let k = &s.stiffness_full;
    let mut shares = Vec::new();
    for (i, beam) in s.skeleton.beams.iter().enumerate() {
        for (displacement, range) in
            [(Displacement::Bending, layout.bending(i)), (Displacement::Torsion, layout.torsion(i))]
        {
            let block = k.view((range.start, range.start), (range.len(), range.len()));
            let part = phi.rows(range.start, range.len());
            let energy = part.dot(&(block * part));
            shares.push(EnergyShare { component: beam.name.clone(), displacement, share: energy });
        }
    }
    let total: f64 = shares.iter().map(|s| s.share).sum();
    if total > 0.0 {
        shares.iter_mut().for_each(|s| s.share /= total);
    }
    shares.sort_by(|a, b| b.share.total_cmp(&a.share));
    shares
}

/// φᵀ K R φ / φᵀ K φ in [−1, 1]: +1 symmetric, −1 antisymmetric.
fn classify(k: &DMatrix<f64>, phi: &DVector<f64>, mirror: Option<&[(usize, f64)]>) -> Symmetry {
    let Some(mirror) = mirror else {
        return Symmetry::NotApplicable;
    };
    let image = DVector::from_fn(phi.len(), |row, _| {
        let (source, sign) = mirror[row];
        sign * phi[source]
    });
    let k_phi = k * phi;
    let measure = image.dot(&k_phi) / phi.dot(&k_phi);
    if measure > SYMMETRY_THRESHOLD {
        Symmetry::Symmetric
    } else if measure < -SYMMETRY_THRESHOLD {
        Symmetry::Antisymmetric
    } else {
        Symmetry::Mixed
    }
}

/// The mirror image y → −y as a signed permutation of the full elastic coordinates:
/// entry k = (source index, sign). Bending maps with the sign of (M e_z)·e_z′; torsion, a
/// rotation (pseudovector), with −(M e_x)·e_x′, M = diag(1, −1, 1). `None` when some beam has
/// no mirror partner.
pub fn mirror_map(skeleton: &Skeleton) -> Option<Vec<(usize, f64)>> {
    let layout = skeleton.layout;
    let mut map = vec![(0, 0.0); layout.len()];
    for (i, beam) in skeleton.beams.iter().enumerate() {
        let j = skeleton.beams.iter().position(|other| is_mirror_image(beam, other))?;
        let partner = &skeleton.beams[j];
        let bending_sign = mirrored(&beam.e_z()).dot(&partner.e_z()).round();
        let torsion_sign = -mirrored(&beam.e_x()).dot(&partner.e_x()).round();
        for (src, dst) in layout.bending(i).zip(layout.bending(j)) {
            map[dst] = (src, bending_sign);
        }
        for (src, dst) in layout.torsion(i).zip(layout.torsion(j)) {
            map[dst] = (src, torsion_sign);
        }
    }
    Some(map)
}

fn mirrored(v: &nalgebra::Vector3<f64>) -> nalgebra::Vector3<f64> {
    nalgebra::Vector3::new(v.x, -v.y, v.z)
}

fn is_mirror_image(a: &BeamGeometry, b: &BeamGeometry) -> bool {
    let scale = 1e-9 * (1.0 + a.root.norm() + a.length);
    (mirrored(&a.root) - b.root).norm() < scale
        && (mirrored(&a.e_x()) - b.e_x()).norm() < 1e-9
        && (a.length - b.length).abs() < scale
        && (a.station - b.station).abs() < scale
        && mirrored(&a.e_z()).dot(&b.e_z()).abs() > 1.0 - 1e-9
}

/// Relative tip deflection below which a beam does not decide a mode's sign.
const SIGN_THRESHOLD: f64 = 1e-3;

/// The canonical signs s_k (±1) of the first `count` elastic vacuum modes: s_k makes the tip
/// bending deflection of the first beam (in data order) that mode k deflects by more than
/// 1e-3 of its largest tip deflection positive along that beam's z axis. Modal amplitudes
/// multiplied by s_k no longer depend on the eigensolver's arbitrary sign, hence on n or on
/// whether the model is full or reduced (the shipped GTM: mode 7 signed by the fuselage,
/// mode 8, antisymmetric, by the right wing).
pub fn canonical_signs(model: &Model, modes: &VacuumModes, count: usize) -> Vec<f64> {
    let elastic = modes.omega_squared.len() - modes.rigid_modes;
    (0..count.min(elastic))
        .map(|k| {
            let shape = modes.elastic_part(modes.rigid_modes + k);
            let tips: Vec<f64> =
                model.sensors.iter().map(|s| s.tip_deflection_of(shape.as_slice())).collect();
            let largest = tips.iter().fold(0.0f64, |m, t| m.max(t.abs()));
            tips.iter().find(|t| t.abs() > SIGN_THRESHOLD * largest).map_or(1.0, |t| t.signum())
        })
        .collect()
}

/// The logged modal amplitudes from the elastic coordinates, η = P q_e with P = S D⁻¹ (its
/// first [`crate::sim::LOGGED_MODES`] rows): D the elastic rows of the elastic modes and S
/// their canonical signs ([`canonical_signs`]), so that the amplitudes mean the same for every
/// n and for the full and the reduced model (docs/model.md §8). [`Model::modal_projection`]
/// holds the model's own.
pub fn modal_projection(model: &Model, modes: &VacuumModes) -> Result<DMatrix<f64>, ModalError> {
    let n_e = model.n_e();
    let logged = crate::sim::LOGGED_MODES;
    let d = modes.shapes.view((modes.rigid_modes, modes.rigid_modes), (n_e, n_e)).into_owned();
    let inverse = d.try_inverse().ok_or(ModalError::SingularElasticRows)?;
    let mut projection = inverse.rows(0, n_e.min(logged)).into_owned();
    for (k, sign) in canonical_signs(model, modes, logged).iter().enumerate() {
        projection.row_mut(k).scale_mut(*sign);
    }
    Ok(projection)
}
