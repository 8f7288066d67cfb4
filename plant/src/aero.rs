//! Strip aerodynamics: the paper's quasi-steady strips (docs/model.md §6, Eqs. 27–33 in
//! frame-free form), or unsteady ones with Jones' lag states and the apparent mass (§17).
//!
//! Each lifting beam is cut into streamwise strips from `strips_from`·L to L. A strip has a
//! normal n = ±(e_x × eᵢₓ)/|e_x × eᵢₓ| (n·eᵢ_z > 0), chord direction ĉ = e_x, area
//! dA = c |eᵢₓ × e_x| dx, and its reference point at the quarter chord, `ac_ahead_of_ea`·c
//! ahead of the elastic axis along e_x. With U = |v| and q̄ = ½ ρ U²:
//!
//!   α₀ = (v_P·n)/U,  α = α₀ + θ_s·(n × ĉ) + incidence,
//!   ℓ = q̄ (c_l0 + c_lα α + Σ c_lδ δ),  d = q̄ (c_d0 + c_dα α),
//!   f = dA [ ℓ (−n + α₀ ĉ) − d (ĉ + α₀ n) ],
//!
//! entering the generalized forces as J_Pᵀ f (Eqs. 19–26). The twist term θ_s·(n × ĉ)
//! carries the cos Λ factor and the bending-slope term that the paper's Eq. (29) leaves out.
//! A data set's span-wise `lift_factor` segments scale c_l0, c_lα and c_lδ of the strips
//! they cover (a damaged stretch of wing); the drag is left as it is.
//!
//! The strips' Jacobians are stacked by row, so one evaluation is a handful of
//! matrix–vector products over all strips: P_a q (a = x, y, z), (Σ n_a P_a) q̇,
//! (Σ (n × ĉ)_a G_a) q and the transposed products for Q_e.

use std::f64::consts::PI;

use nalgebra::{DMatrix, DVector, Vector3};

use crate::data::{AeroData, AircraftData, SurfaceInput};
use crate::structure::quadrature::{beam_rule, QuadratureOptions};
use crate::structure::Structure;

/// Which strip aerodynamics a model flies with (docs/model.md §17).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StripTheory {
    /// The paper's quasi-steady circulatory strips, downwash at the quarter chord (the default:
    /// the paper's figures).
    #[default]
    QuasiSteady,
    /// Circulation lagged by Wagner's function in Jones' two-state form, driven by the
    /// three-quarter-chord downwash, plus the apparent-mass lift and moment: two aerodynamic
    /// states per strip.
    Unsteady,
    /// The same unsteady strips with a four-state fit of Theodorsen's function
    /// ([`THEODORSEN_FOUR_STATE`]) in place of Jones' two states: four aerodynamic states per
    /// strip, within 0.16 % of the exact C(k) for k ≤ 2.
    UnsteadyFourState,
}

impl StripTheory {
    /// The name used in scenarios and on the command line.
    pub fn name(&self) -> &'static str {
        match self {
            Self::QuasiSteady => "quasi_steady",
            Self::Unsteady => "unsteady",
            Self::UnsteadyFourState => "unsteady_four_state",
        }
    }

    /// Parses [`StripTheory::name`].
    pub fn parse(name: &str) -> Option<Self> {
        [Self::QuasiSteady, Self::Unsteady, Self::UnsteadyFourState].into_iter().find(|t| t.name() == name)
    }

    /// The indicial lift's approximation φ(s) = 1 − Σ Aᵢ e^(−bᵢ s) as its pairs (Aᵢ, bᵢ), one
    /// lag state per pair and strip (docs/model.md §17); none for quasi-steady strips.
    pub fn wagner(&self) -> &'static [(f64, f64)] {
        match self {
            Self::QuasiSteady => &[],
            Self::Unsteady => &JONES_WAGNER,
            Self::UnsteadyFourState => &THEODORSEN_FOUR_STATE,
        }
    }

    /// Whether the strips carry lag states and the apparent mass.
    pub fn is_unsteady(&self) -> bool {
        !self.wagner().is_empty()
    }
}

/// Jones' approximation of Wagner's function, φ(s) = 1 − Σ Aᵢ e^(−bᵢ s) in the reduced time
/// s = U t / b: the pairs (Aᵢ, bᵢ) (docs/model.md §17).
pub const JONES_WAGNER: [(f64, f64); 2] = [(0.165, 0.0455), (0.335, 0.3)];

/// A four-state approximation of the same indicial function, fitted to Theodorsen's C(k) =
/// 1 − Σ Aᵢ ik/(ik + bᵢ) with Σ Aᵢ = ½ (so that C(0) = 1 and C(∞) = ½) by minimizing the
/// largest relative error over 0.005 ≤ k ≤ 2: 0.16 % against Jones' 2.3 % (docs/model.md §17).
pub const THEODORSEN_FOUR_STATE: [(f64, f64); 4] =
    [(0.0214, 0.00711), (0.1249, 0.0562), (0.2657, 0.2072), (0.0880, 0.6868)];

/// The strips of all lifting beams, with everything that does not change in flight.
#[derive(Clone, Debug)]
pub struct StripSet {
    /// The strip theory.
    pub theory: StripTheory,
    /// Index of the beam each strip belongs to.
    pub beam: Vec<usize>,
    /// Undeformed reference point (quarter chord), body axes, m.
    pub p0: Vec<Vector3<f64>>,
    /// Strip normal n (unit), body axes.
    pub normal: Vec<Vector3<f64>>,
    /// Strip area dA, m².
    pub area: Vec<f64>,
    /// Chord c, m.
    pub chord: Vec<f64>,
    /// The section's pitch axis s = n × ĉ (unit), body axes: a rotation about it raises α.
    pub pitch_axis: Vec<Vector3<f64>>,
    /// Section coefficients (c_l0, c_lα, c_d0, c_dα) and incidence (rad).
    pub coefficients: Vec<StripCoefficients>,
    /// Row a of every strip's P (strips × N_e).
    pub p_rows: [DMatrix<f64>; 3],
    /// Σ_a n_a P_a: the normal displacement per elastic coordinate (strips × N_e).
    pub normal_rows: DMatrix<f64>,
    /// Σ_a (n × ĉ)_a G_a: the twist that changes α per elastic coordinate (strips × N_e).
    pub twist_rows: DMatrix<f64>,
    /// The apparent mass per unit air density, N × N in the generalized velocities
    /// (docs/model.md §17, Eq. U6), at the undeformed geometry; empty for quasi-steady strips.
    pub added_mass_per_density: DMatrix<f64>,
    /// The same rows, compacted per beam to the columns that are not zero: a strip moves only
    /// with its own beam's and its ancestors' coordinates in the Galerkin basis, so the
    /// evaluation multiplies about a third of the columns (all of them in a modal basis).
    groups: Vec<StripGroup>,
}

/// Consecutive strips of one beam with their nonzero columns.
#[derive(Clone, Debug)]
struct StripGroup {
    /// First strip and count.
    start: usize,
    len: usize,
    /// Elastic coordinates that move these strips.
    columns: Vec<usize>,
    p_rows: [DMatrix<f64>; 3],
    normal_rows: DMatrix<f64>,
    twist_rows: DMatrix<f64>,
}

impl StripGroup {
    /// Groups the strips by beam and keeps only the columns that are not identically zero.
    fn all(
        beams: &[usize],
        p_rows: &[DMatrix<f64>; 3],
        normal_rows: &DMatrix<f64>,
        twist_rows: &DMatrix<f64>,
    ) -> Vec<Self> {
        let mut groups = Vec::new();
        let mut start = 0;
        while start < beams.len() {
            let len = beams[start..].iter().take_while(|b| **b == beams[start]).count();
            let used = |m: &DMatrix<f64>, c: usize| m.view((start, c), (len, 1)).iter().any(|v| *v != 0.0);
            let columns: Vec<usize> = (0..normal_rows.ncols())
                .filter(|&c| p_rows.iter().chain([normal_rows, twist_rows]).any(|m| used(m, c)))
                .collect();
            let compact =
                |m: &DMatrix<f64>| DMatrix::from_fn(len, columns.len(), |i, j| m[(start + i, columns[j])]);
            groups.push(StripGroup {
                start,
                len,
                p_rows: std::array::from_fn(|a| compact(&p_rows[a])),
                normal_rows: compact(normal_rows),
                twist_rows: compact(twist_rows),
                columns,
            });
            start += len;
        }
        groups
    }
}

/// Aerodynamic coefficients of one strip.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StripCoefficients {
    /// Lift coefficient at α = 0.
    pub cl0: f64,
    /// Lift-curve slope, 1/rad.
    pub cl_alpha: f64,
    /// Drag coefficient at α = 0.
    pub cd0: f64,
    /// Drag slope, 1/rad.
    pub cd_alpha: f64,
    /// Incidence, rad.
    pub incidence: f64,
    /// c_lδ for aileron, elevator and rudder (zero where no surface acts).
    pub cl_delta: [f64; 3],
}

impl StripCoefficients {
    /// The coefficients of a strip at fraction `xi` of the beam: the beam's section values,
    /// the c_lδ of the surfaces covering `xi`, and the lift (c_l0, c_lα, c_lδ; not the drag)
    /// scaled by the data's lift factor there.
    fn of(aero: &AeroData, xi: f64) -> Self {
        let lift = aero.lift_factor_at(xi);
        let mut cl_delta = [0.0; 3];
        for s in aero.surfaces.iter().filter(|s| (s.from..=s.to).contains(&xi)) {
            cl_delta[surface_index(s.input)] += lift * s.cl_delta;
        }
        StripCoefficients {
            cl0: lift * aero.cl0,
            cl_alpha: lift * aero.cl_alpha,
            cd0: aero.cd0,
            cd_alpha: aero.cd_alpha,
            incidence: aero.incidence,
            cl_delta,
        }
    }
}

/// The body x axis: the chord direction ĉ of every strip.
const CHORD_DIRECTION: Vector3<f64> = Vector3::new(1.0, 0.0, 0.0);

/// One strip before stacking: where it is and what it carries.
struct StripSpec {
    beam: usize,
    /// Station along the beam, m.
    x: f64,
    chord: f64,
    /// Reference point offset from the axis, body axes, m.
    offset: Vector3<f64>,
    normal: Vector3<f64>,
    area: f64,
    coefficients: StripCoefficients,
}

/// Index of a control input in the control vector's surface part (aileron, elevator, rudder).
pub fn surface_index(input: SurfaceInput) -> usize {
    match input {
        SurfaceInput::Aileron => 0,
        SurfaceInput::Elevator => 1,
        SurfaceInput::Rudder => 2,
    }
}

/// Why the strips of a beam cannot be built.
#[derive(Clone, Debug, PartialEq)]
pub struct AeroGeometryError {
    /// The component.
    pub component: String,
    /// Why.
    pub reason: String,
}

impl StripSet {
    /// Cuts every lifting beam into strips at the quadrature points of `quadrature` between the
    /// breaks (strip start, section stations, control-surface and lift-factor edges, tip).
    pub fn build(
        data: &AircraftData,
        structure: &Structure,
        quadrature: &QuadratureOptions,
        n_shape: usize,
        theory: StripTheory,
    ) -> Result<Self, AeroGeometryError> {
        let mut strips = Vec::new();
        for (i, c) in data.components.iter().enumerate() {
            let Some(aero) = &c.aero else { continue };
            let beam = &structure.skeleton.beams[i];
            let span = beam.e_x().cross(&CHORD_DIRECTION);
            if span.norm() < 1e-6 {
                return Err(AeroGeometryError {
                    component: c.name.clone(),
                    reason: "a lifting beam cannot run along the body x axis (no span)".into(),
                });
            }
            let mut normal = CHORD_DIRECTION.cross(&beam.e_x()) / span.norm();
            if normal.dot(&beam.e_z()) < 0.0 {
                normal = -normal;
            }
            let mut breaks: Vec<f64> = std::iter::once(aero.strips_from)
                .chain(c.sections.iter().map(|s| s.x))
                .chain(aero.surfaces.iter().flat_map(|s| [s.from, s.to]))
                .chain(aero.lift_factor.iter().flat_map(|s| [s.from, s.to]))
                .filter(|x| *x >= aero.strips_from)
                .collect();
            breaks.sort_by(f64::total_cmp);
            breaks.dedup();
            let rule =
                beam_rule(&breaks, c.length, quadrature.subintervals_for(n_shape), quadrature.gauss_points);
            for (&x, &w) in rule.x.iter().zip(&rule.w) {
                let xi = x / c.length;
                let chord = c.section_at(xi).chord.unwrap_or(0.0);
                let offset = CHORD_DIRECTION * (aero.ac_ahead_of_ea * chord);
                let coefficients = StripCoefficients::of(aero, xi);
                strips.push(StripSpec {
                    beam: i,
                    x,
                    chord,
                    offset,
                    normal,
                    area: chord * span.norm() * w,
                    coefficients,
                });
            }
        }
        Ok(Self::stack(structure, strips, theory))
    }

    fn stack(structure: &Structure, strips: Vec<StripSpec>, theory: StripTheory) -> Self {
        let (count, n_e) = (strips.len(), structure.n_e());
        let mut set = StripSet {
            theory,
            beam: Vec::with_capacity(count),
            p0: Vec::with_capacity(count),
            normal: Vec::with_capacity(count),
            area: Vec::with_capacity(count),
            chord: Vec::with_capacity(count),
            pitch_axis: Vec::with_capacity(count),
            coefficients: Vec::with_capacity(count),
            p_rows: std::array::from_fn(|_| DMatrix::zeros(count, n_e)),
            normal_rows: DMatrix::zeros(count, n_e),
            twist_rows: DMatrix::zeros(count, n_e),
            added_mass_per_density: DMatrix::zeros(0, 0),
            groups: Vec::new(),
        };
        for (k, StripSpec { beam, x, chord, offset, normal, area, coefficients }) in
            strips.into_iter().enumerate()
        {
            let point = structure.point(beam, x, &offset);
            let twist_direction = normal.cross(&CHORD_DIRECTION);
            for a in 0..3 {
                set.p_rows[a].row_mut(k).copy_from(&point.p.row(a));
            }
            set.normal_rows.row_mut(k).copy_from(&(normal.transpose() * &point.p));
            set.twist_rows.row_mut(k).copy_from(&(twist_direction.transpose() * &point.g));
            set.beam.push(beam);
            set.p0.push(point.p0);
            set.normal.push(normal);
            set.area.push(area);
            set.chord.push(chord);
            set.pitch_axis.push(twist_direction);
            set.coefficients.push(coefficients);
        }
        set.groups = StripGroup::all(&set.beam, &set.p_rows, &set.normal_rows, &set.twist_rows);
        if theory.is_unsteady() {
            set.added_mass_per_density = set.added_mass();
        }
        set
    }

    /// M_a/ρ = Σ π b² ds (a aᵀ + (b²/8) r rᵀ) (docs/model.md §17, Eq. U6): a maps the generalized
    /// velocity to the normal velocity of the strip's mid-chord, r to its pitch rate; at the
    /// undeformed geometry.
    fn added_mass(&self) -> DMatrix<f64> {
        let (count, n) = (self.len(), 6 + self.normal_rows.ncols());
        let mut plunge = DMatrix::zeros(count, n);
        let mut pitch = DMatrix::zeros(count, n);
        for k in 0..count {
            let (chord, n_k, s_k) = (self.chord[k], self.normal[k], self.pitch_axis[k]);
            if chord <= 0.0 {
                continue;
            }
            let b = 0.5 * chord;
            let mass = PI * b * b * self.area[k] / chord;
            let mid = self.p0[k] - CHORD_DIRECTION * (0.25 * chord);
            let (w_a, w_r) = (mass.sqrt(), (mass * b * b / 8.0).sqrt());
            let arm = mid.cross(&n_k);
            for a in 0..3 {
                plunge[(k, a)] = w_a * n_k[a];
                plunge[(k, 3 + a)] = w_a * arm[a];
                pitch[(k, 3 + a)] = w_r * s_k[a];
            }
            for j in 6..n {
                let (normal, twist) = (self.normal_rows[(k, j - 6)], self.twist_rows[(k, j - 6)]);
                plunge[(k, j)] = w_a * (normal + 0.25 * chord * twist);
                pitch[(k, j)] = w_r * twist;
            }
        }
        plunge.transpose() * &plunge + pitch.transpose() * &pitch
    }

    /// Number of aerodynamic lag states: one per strip and pair of [`StripTheory::wagner`] (none
    /// with quasi-steady strips), the pair's states of all strips together.
    pub fn lag_states(&self) -> usize {
        self.theory.wagner().len() * self.len()
    }

    /// The same strips in the basis q_e = D ζ.
    pub fn in_basis(&self, d: &DMatrix<f64>) -> Self {
        let p_rows = std::array::from_fn(|a| &self.p_rows[a] * d);
        let normal_rows = &self.normal_rows * d;
        let twist_rows = &self.twist_rows * d;
        StripSet {
            theory: self.theory,
            beam: self.beam.clone(),
            p0: self.p0.clone(),
            normal: self.normal.clone(),
            area: self.area.clone(),
            chord: self.chord.clone(),
            pitch_axis: self.pitch_axis.clone(),
            added_mass_per_density: velocity_basis(&self.added_mass_per_density, d),
            coefficients: self.coefficients.clone(),
            groups: StripGroup::all(&self.beam, &p_rows, &normal_rows, &twist_rows),
            p_rows,
            normal_rows,
            twist_rows,
        }
    }

    /// Number of strips.
    pub fn len(&self) -> usize {
        self.area.len()
    }

    /// Whether there are no strips.
    pub fn is_empty(&self) -> bool {
        self.area.is_empty()
    }
}

/// Tᵀ M T with T = diag(I₆, D): a matrix in the generalized velocities [v, ω, q̇_e] taken to
/// the basis q_e = D ζ (empty stays empty).
fn velocity_basis(m: &DMatrix<f64>, d: &DMatrix<f64>) -> DMatrix<f64> {
    if m.is_empty() {
        return m.clone();
    }
    let n = 6 + d.ncols();
    let mut t = DMatrix::zeros(m.nrows(), n);
    t.view_mut((0, 0), (6, 6)).fill_with_identity();
    t.view_mut((6, 6), (d.nrows(), d.ncols())).copy_from(d);
    t.transpose() * m * t
}

/// Working vectors of one aerodynamic evaluation (sized once per model).
#[derive(Clone, Debug)]
pub struct AeroScratch {
    displacement: [DVector<f64>; 3],
    normal_rate: DVector<f64>,
    twist: DVector<f64>,
    normal_force: DVector<f64>,
    chord_force: DVector<f64>,
    /// Unsteady strips: the twist rate, the pitching moment about the axis s that the
    /// apparent-mass terms add (N m), the three-quarter-chord angle of attack and the lag
    /// states' rates [λ̇₁; …; λ̇_P].
    twist_rate: DVector<f64>,
    pitch_moment: DVector<f64>,
    three_quarter_alpha: DVector<f64>,
    lag_rate: DVector<f64>,
    /// Per group: q_e and q̇_e gathered to its columns, and its share of Q_e.
    gathered: Vec<[DVector<f64>; 3]>,
}

impl AeroScratch {
    /// Buffers for `strips`.
    pub fn new(strips: &StripSet) -> Self {
        let s = strips.len();
        AeroScratch {
            displacement: std::array::from_fn(|_| DVector::zeros(s)),
            normal_rate: DVector::zeros(s),
            twist: DVector::zeros(s),
            normal_force: DVector::zeros(s),
            chord_force: DVector::zeros(s),
            twist_rate: DVector::zeros(s),
            pitch_moment: DVector::zeros(s),
            three_quarter_alpha: DVector::zeros(s),
            lag_rate: DVector::zeros(strips.lag_states()),
            gathered: strips
                .groups
                .iter()
                .map(|g| std::array::from_fn(|_| DVector::zeros(g.columns.len())))
                .collect(),
        }
    }
}

impl AeroScratch {
    /// No lag rates (no flow over the strips).
    pub(crate) fn clear_lag_rate(&mut self) {
        self.lag_rate.fill(0.0);
    }

    /// The lag states' rates [λ̇₁; …; λ̇_P] of the last evaluation (unsteady strips).
    pub fn lag_rate(&self) -> &DVector<f64> {
        &self.lag_rate
    }

    /// Each strip's three-quarter-chord angle of attack at the last evaluation (unsteady
    /// strips), rad: the lag states' steady value.
    pub fn three_quarter_alpha(&self) -> &DVector<f64> {
        &self.three_quarter_alpha
    }
}

/// The air the aircraft flies through at this instant.
pub struct Flow<'a> {
    /// Density, kg/m³.
    pub density_kg_m3: f64,
    /// Wind in body axes at each strip's reference point, m/s (`None`: still air).
    pub wind_body: Option<&'a [Vector3<f64>]>,
    /// Airspeed U = |v − wind at the body origin|, m/s.
    pub airspeed_m_s: f64,
}

/// Loads in generalized coordinates: Q = [F, M_o, Q_e].
#[derive(Clone, Debug, PartialEq)]
pub struct GeneralizedForce {
    /// Force F, body axes, N.
    pub force: Vector3<f64>,
    /// Moment about the body origin M_o, body axes, N m.
    pub moment: Vector3<f64>,
    /// Elastic generalized forces Q_e.
    pub elastic: DVector<f64>,
}

impl GeneralizedForce {
    /// All zero for `n_e` elastic coordinates.
    pub fn zeros(n_e: usize) -> Self {
        Self { force: Vector3::zeros(), moment: Vector3::zeros(), elastic: DVector::zeros(n_e) }
    }

    /// Resets to zero without reallocating.
    pub fn clear(&mut self) {
        self.force.fill(0.0);
        self.moment.fill(0.0);
        self.elastic.fill(0.0);
    }
}

/// Kinematic state the strips need: elastic coordinates and body velocities.
pub struct StripMotion<'a> {
    /// q_e.
    pub q: &'a DVector<f64>,
    /// q̇_e.
    pub q_dot: &'a DVector<f64>,
    /// Body-origin velocity v, body axes.
    pub v: &'a Vector3<f64>,
    /// Angular velocity ω, body axes.
    pub omega: &'a Vector3<f64>,
    /// The lag states [λ₁; …; λ_P] of unsteady strips (empty for quasi-steady ones).
    pub lag: &'a [f64],
}

/// Deformed strip reference points p = p₀ + P q_e, into `out` (one per strip).
pub fn strip_positions(
    strips: &StripSet,
    q: &DVector<f64>,
    scratch: &mut AeroScratch,
    out: &mut [Vector3<f64>],
) {
    for a in 0..3 {
        scratch.displacement[a].gemv(1.0, &strips.p_rows[a], q, 0.0);
    }
    for (k, p) in out.iter_mut().enumerate() {
        *p = strips.p0[k]
            + Vector3::new(
                scratch.displacement[0][k],
                scratch.displacement[1][k],
                scratch.displacement[2][k],
            );
    }
}

/// Adds the strip loads for surface deflections `delta` = [δa, δe, δr] (rad) to `out`; with
/// unsteady strips also the lag states' rates, into the scratch ([`AeroScratch::lag_rate`]).
pub fn add_strip_loads(
    strips: &StripSet,
    motion: &StripMotion,
    flow: &Flow,
    delta: &[f64; 3],
    scratch: &mut AeroScratch,
    out: &mut GeneralizedForce,
) {
    let unsteady = strips.theory.is_unsteady();
    if unsteady {
        scratch.lag_rate.fill(0.0);
    }
    if strips.is_empty() || flow.airspeed_m_s <= 0.0 {
        scratch.three_quarter_alpha.fill(0.0);
        return;
    }
    displace(strips, motion.q, Some(motion.q_dot), unsteady, scratch);
    let u = flow.airspeed_m_s;
    let dynamic_pressure = 0.5 * flow.density_kg_m3 * u * u;
    for k in 0..strips.len() {
        let d = &scratch.displacement;
        let p = strips.p0[k] + Vector3::new(d[0][k], d[1][k], d[2][k]);
        let n = &strips.normal[k];
        let mut v_p = motion.v + motion.omega.cross(&p);
        if let Some(wind) = flow.wind_body {
            v_p -= wind[k];
        }
        let alpha0 = (v_p.dot(n) + scratch.normal_rate[k]) / u;
        let c = &strips.coefficients[k];
        let (alpha, apparent_normal_force) = if unsteady {
            unsteady_strip(strips, motion, flow, k, alpha0 + scratch.twist[k] + c.incidence, scratch)
        } else {
            (alpha0 + scratch.twist[k] + c.incidence, 0.0)
        };
        let control: f64 = c.cl_delta.iter().zip(delta).map(|(cl, d)| cl * d).sum();
        let lift = dynamic_pressure * (c.cl0 + c.cl_alpha * alpha + control);
        let drag = dynamic_pressure * (c.cd0 + c.cd_alpha * alpha);
        let mut along_normal = strips.area[k] * (-lift - drag * alpha0);
        if unsteady {
            along_normal += apparent_normal_force;
            out.moment += strips.pitch_axis[k] * scratch.pitch_moment[k];
        }
        let along_chord = strips.area[k] * (lift * alpha0 - drag);
        let f = n * along_normal + CHORD_DIRECTION * along_chord;
        out.force += f;
        out.moment += p.cross(&f);
        scratch.normal_force[k] = along_normal;
        scratch.chord_force[k] = along_chord;
    }
    // Q_e += Σ Pᵀ f = (Σ n_a P_a)ᵀ f_n + P_xᵀ f_c (+ (Σ s_a G_a)ᵀ m_s), group by group.
    for (g, gathered) in strips.groups.iter().zip(&mut scratch.gathered) {
        let share = &mut gathered[2];
        share.gemv_tr(1.0, &g.normal_rows, &scratch.normal_force.rows(g.start, g.len), 0.0);
        share.gemv_tr(1.0, &g.p_rows[0], &scratch.chord_force.rows(g.start, g.len), 1.0);
        if unsteady {
            share.gemv_tr(1.0, &g.twist_rows, &scratch.pitch_moment.rows(g.start, g.len), 1.0);
        }
        for (j, &c) in g.columns.iter().enumerate() {
            out.elastic[c] += share[j];
        }
    }
}

/// Strip k's unsteady terms (docs/model.md §17), given its quarter-chord angle of attack
/// `alpha` (flow, twist and incidence): the three-quarter-chord angle α_¾ (Eq. U1), the lag
/// states' rates (Eq. U2), the pitching moment of the apparent mass about the section's pitch
/// axis into the scratch (Eq. U5), and returns the effective angle of the circulation (Eq. U3)
/// with the apparent mass's velocity-dependent force along n (Eq. U4).
fn unsteady_strip(
    strips: &StripSet,
    motion: &StripMotion,
    flow: &Flow,
    k: usize,
    alpha: f64,
    scratch: &mut AeroScratch,
) -> (f64, f64) {
    let (u, chord, count) = (flow.airspeed_m_s, strips.chord[k], strips.len());
    if chord <= 0.0 {
        scratch.three_quarter_alpha[k] = alpha;
        scratch.pitch_moment[k] = 0.0;
        return (alpha, 0.0);
    }
    let b = 0.5 * chord;
    let pitch_rate = motion.omega.dot(&strips.pitch_axis[k]) + scratch.twist_rate[k];
    let alpha_34 = alpha + b * pitch_rate / u;
    scratch.three_quarter_alpha[k] = alpha_34;
    let mut alpha_eff = alpha_34;
    for (i, &(a_i, b_i)) in strips.theory.wagner().iter().enumerate() {
        let lag = motion.lag[i * count + k];
        scratch.lag_rate[i * count + k] = b_i * u / b * (alpha_34 - lag);
        alpha_eff -= a_i * (alpha_34 - lag);
    }
    let apparent_mass = flow.density_kg_m3 * PI * b * b * strips.area[k] / chord;
    let normal_force = -apparent_mass * u * scratch.twist_rate[k];
    scratch.pitch_moment[k] = 0.5 * b * normal_force - apparent_mass * u * 0.5 * b * pitch_rate;
    (alpha_eff, normal_force)
}

/// P_a q_e of every strip (and, with q̇_e, the normal rate and the twist; with `twist_rate`
/// also the twist's rate), group by group.
fn displace(
    strips: &StripSet,
    q: &DVector<f64>,
    q_dot: Option<&DVector<f64>>,
    twist_rate: bool,
    scratch: &mut AeroScratch,
) {
    for (g, gathered) in strips.groups.iter().zip(&mut scratch.gathered) {
        let [q_g, q_dot_g, _] = gathered;
        for (j, &c) in g.columns.iter().enumerate() {
            q_g[j] = q[c];
        }
        for a in 0..3 {
            scratch.displacement[a].rows_mut(g.start, g.len).gemv(1.0, &g.p_rows[a], q_g, 0.0);
        }
        if let Some(q_dot) = q_dot {
            for (j, &c) in g.columns.iter().enumerate() {
                q_dot_g[j] = q_dot[c];
            }
            scratch.normal_rate.rows_mut(g.start, g.len).gemv(1.0, &g.normal_rows, q_dot_g, 0.0);
            scratch.twist.rows_mut(g.start, g.len).gemv(1.0, &g.twist_rows, q_g, 0.0);
            if twist_rate {
                scratch.twist_rate.rows_mut(g.start, g.len).gemv(1.0, &g.twist_rows, q_dot_g, 0.0);
            }
        }
    }
}
