//! Aircraft data sets (docs/model.md §2, §11): typed structures, loading from JSON, validation.
//!
//! A data set describes the aircraft as beams ("components"). Every number is SI. The JSON
//! field names are the ones of docs/model.md §11 and are what error messages quote, so a user can
//! find the offending entry in the file.

mod fault;
mod reader;
mod validate;

use std::fmt;
use std::path::Path;

pub use fault::{AircraftFault, FaultError};
pub use reader::parse_aircraft;

/// The notional full-scale GTM shipped with the project (docs/model.md §11), embedded in the binary.
pub const GTM_NOTIONAL_JSON: &str = include_str!("../../data/gtm_notional.json");
/// The source name used in errors about the embedded data set.
pub const GTM_NOTIONAL_SOURCE: &str = "gtm_notional.json (embedded)";

/// A whole aircraft: its beams and an optional nominal flight condition.
#[derive(Clone, Debug, PartialEq)]
pub struct AircraftData {
    /// Free-text name of the data set.
    pub name: String,
    /// Unit system statement; only SI is accepted.
    pub units: Option<String>,
    /// The nominal flight condition of the data set (trim point), if it states one.
    pub flight_condition: Option<FlightCondition>,
    /// The beams, in the order that fixes the elastic coordinates (docs/model.md §3, Eq. 11).
    pub components: Vec<ComponentData>,
}

/// Nominal flight condition stored with a data set.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FlightCondition {
    /// Flight Mach number.
    pub mach: f64,
    /// Geometric altitude above sea level, m.
    pub altitude_m: f64,
}

/// One beam: fuselage, a wing half, a stabilizer half or the fin (docs/model.md §2).
#[derive(Clone, Debug, PartialEq)]
pub struct ComponentData {
    /// Unique name; children refer to their parent by it.
    pub name: String,
    /// The component this one is clamped to; `None` for the one root component (the fuselage).
    pub parent: Option<String>,
    /// Where the root is attached, m along the parent's axis (0 for the root component).
    pub station: f64,
    /// Root position r_i in body axes, m.
    pub root: [f64; 3],
    /// Euler angles (φ, θ, ψ) of the beam axes relative to the body axes, degrees (3-2-1).
    pub euler_deg: [f64; 3],
    /// Length L_i of the elastic axis, m.
    pub length: f64,
    /// Section properties over x/L, linearly interpolated; x runs from 0 to 1.
    pub sections: Vec<Section>,
    /// Lumped masses (engines) attached to the beam.
    pub lumped: Vec<LumpedMass>,
    /// Aerodynamic data of a lifting beam.
    pub aero: Option<AeroData>,
}

/// Section properties at one station of a beam's table.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Section {
    /// Station as a fraction of the beam length, 0..1.
    pub x: f64,
    /// Mass per unit length, kg/m.
    pub m: f64,
    /// Section mass moment of inertia per length about the beam (elastic) axis, torsional,
    /// kg m; with a centre of mass off the axis this includes its m d² (docs/model.md §5).
    pub ix: f64,
    /// Section mass moment of inertia per length about y_i (rotary inertia of bending), kg m.
    pub iy: f64,
    /// Section mass moment of inertia per length about z_i, kg m.
    pub iz: f64,
    /// Flexural rigidity for bending along z_i, N m².
    pub ei: f64,
    /// Torsional rigidity, N m².
    pub gj: f64,
    /// Streamwise chord, m (lifting beams only).
    pub chord: Option<f64>,
    /// The section's centre of mass aft of the elastic axis, along body x, as a fraction of
    /// the chord (0: on the axis; needs `chord` otherwise), docs/model.md §5.
    pub cg_aft_of_ea: f64,
}

/// A rigidly attached point mass (an engine).
#[derive(Clone, Debug, PartialEq)]
pub struct LumpedMass {
    /// Name, for reports.
    pub name: String,
    /// Station along the beam, m (not a fraction).
    pub x: f64,
    /// Mass, kg.
    pub mass: f64,
    /// Rigid offset d from the axis point, body axes, m.
    pub offset: [f64; 3],
    /// Share of the total thrust F_e applied at this mass (0 for a non-engine).
    pub thrust_share: f64,
}

/// Quasi-steady strip aerodynamics of a lifting beam (docs/model.md §6).
#[derive(Clone, Debug, PartialEq)]
pub struct AeroData {
    /// Section lift-curve slope, 1/rad (tails include their downwash factor).
    pub cl_alpha: f64,
    /// Section lift coefficient at zero angle of attack.
    pub cl0: f64,
    /// Section drag coefficient at zero angle of attack.
    pub cd0: f64,
    /// Drag coefficient slope, 1/rad.
    pub cd_alpha: f64,
    /// Incidence of the strips relative to the beam axes, rad (0 when absent).
    pub incidence: f64,
    /// Distance of the quarter-chord point ahead of the elastic axis, fraction of the chord.
    pub ac_ahead_of_ea: f64,
    /// Strips cover x_i from `strips_from`·L to L.
    pub strips_from: f64,
    /// Control surfaces on this beam.
    pub surfaces: Vec<ControlSurface>,
    /// Span-wise factors on the section lift (c_l0, c_lα and every c_lδ; drag unchanged), e.g.
    /// a damaged stretch of wing; where segments overlap their factors multiply. Empty when
    /// absent (the whole span at factor 1).
    pub lift_factor: Vec<LiftFactor>,
}

/// A span-wise segment of a lifting beam whose section lift is scaled.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LiftFactor {
    /// Start of the segment, fraction of L.
    pub from: f64,
    /// End of the segment, fraction of L.
    pub to: f64,
    /// Factor on c_l0, c_lα and the c_lδ of the strips in the segment (≥ 0).
    pub factor: f64,
}

impl AeroData {
    /// The product of the lift factors of the segments containing `xi` (fraction of L); 1
    /// outside every segment.
    pub fn lift_factor_at(&self, xi: f64) -> f64 {
        self.lift_factor.iter().filter(|s| (s.from..=s.to).contains(&xi)).map(|s| s.factor).product()
    }
}

/// A span-wise segment where a control input changes the section lift.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ControlSurface {
    /// Which input drives it.
    pub input: SurfaceInput,
    /// Start of the segment, fraction of L.
    pub from: f64,
    /// End of the segment, fraction of L.
    pub to: f64,
    /// Lift coefficient per radian of deflection (the aileron's sign differs between wings).
    pub cl_delta: f64,
}

/// The control inputs u = [F_e, δa, δe, δr] that act on surfaces (docs/model.md §6).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum SurfaceInput {
    /// δa, positive rolls right.
    Aileron,
    /// δe, positive is trailing edge down.
    Elevator,
    /// δr, positive yaws left.
    Rudder,
}

impl SurfaceInput {
    /// The names accepted in data files.
    pub const NAMES: [&'static str; 3] = ["aileron", "elevator", "rudder"];

    /// Parses a data-file input name.
    pub fn from_name(name: &str) -> Option<Self> {
        match name {
            "aileron" => Some(Self::Aileron),
            "elevator" => Some(Self::Elevator),
            "rudder" => Some(Self::Rudder),
            _ => None,
        }
    }

    /// The data-file name of the input.
    pub fn name(self) -> &'static str {
        match self {
            Self::Aileron => "aileron",
            Self::Elevator => "elevator",
            Self::Rudder => "rudder",
        }
    }
}

/// A data set that could not be read or is not physically meaningful.
#[derive(Clone, Debug, PartialEq)]
pub struct DataError {
    /// The file (or embedded source) the data came from.
    pub source: String,
    /// The component the error is in, when it is in one.
    pub component: Option<String>,
    /// The field, as a JSON path relative to the component (or the top level).
    pub field: String,
    /// What is wrong.
    pub reason: String,
}

impl fmt::Display for DataError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}: ", self.source)?;
        if let Some(c) = &self.component {
            write!(f, "component '{c}': ")?;
        }
        if self.field.is_empty() {
            write!(f, "{}", self.reason)
        } else {
            write!(f, "field '{}': {}", self.field, self.reason)
        }
    }
}

impl std::error::Error for DataError {}

impl AircraftData {
    /// Reads, parses and validates a data file.
    pub fn from_file(path: &Path) -> Result<Self, DataError> {
        let source = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|e| DataError {
            source: source.clone(),
            component: None,
            field: String::new(),
            reason: format!("cannot read the file: {e}"),
        })?;
        Self::from_json_str(&text, &source)
    }

    /// Parses and validates JSON text; `source` names it in errors.
    pub fn from_json_str(text: &str, source: &str) -> Result<Self, DataError> {
        let data = parse_aircraft(text, source)?;
        data.validate(source)?;
        Ok(data)
    }

    /// The data set from `path`, or the embedded notional GTM when `None`.
    pub fn from_file_or_gtm(path: Option<&Path>) -> Result<Self, DataError> {
        match path {
            Some(p) => Self::from_file(p),
            None => Self::from_json_str(GTM_NOTIONAL_JSON, GTM_NOTIONAL_SOURCE),
        }
    }

    /// The index of a component by name.
    pub fn component_index(&self, name: &str) -> Option<usize> {
        self.components.iter().position(|c| c.name == name)
    }
}

impl Section {
    /// Linear interpolation between two table rows at fraction `t` in [0, 1].
    pub fn lerp(&self, other: &Section, t: f64) -> Section {
        let mix = |a: f64, b: f64| a + (b - a) * t;
        Section {
            x: mix(self.x, other.x),
            m: mix(self.m, other.m),
            ix: mix(self.ix, other.ix),
            iy: mix(self.iy, other.iy),
            iz: mix(self.iz, other.iz),
            ei: mix(self.ei, other.ei),
            gj: mix(self.gj, other.gj),
            chord: match (self.chord, other.chord) {
                (Some(a), Some(b)) => Some(mix(a, b)),
                _ => None,
            },
            cg_aft_of_ea: mix(self.cg_aft_of_ea, other.cg_aft_of_ea),
        }
    }

    /// The centre of mass's distance aft of the elastic axis, m.
    pub fn cg_offset_m(&self) -> f64 {
        self.cg_aft_of_ea * self.chord.unwrap_or(0.0)
    }
}

impl ComponentData {
    /// The mean aerodynamic chord c̄ = ∫c² dx / ∫c dx over the whole beam (root to tip), m,
    /// exact for the linearly interpolated chord table; `None` when the sections carry no
    /// chord. For a straight beam dx is proportional to the span-wise dy, so this is the
    /// planform's ∫c² dy / ∫c dy.
    pub fn mean_aerodynamic_chord(&self) -> Option<f64> {
        let (mut area, mut second) = (0.0, 0.0);
        for pair in self.sections.windows(2) {
            let (a, b) = (pair[0].chord?, pair[1].chord?);
            let h = (pair[1].x - pair[0].x) * self.length;
            area += 0.5 * h * (a + b);
            second += h * (a * a + a * b + b * b) / 3.0;
        }
        (area > 0.0).then(|| second / area)
    }

    /// Section properties at fraction `xi` of the length (linear interpolation, clamped to the table).
    pub fn section_at(&self, xi: f64) -> Section {
        let s = &self.sections;
        let k = s.partition_point(|row| row.x <= xi).clamp(1, s.len() - 1);
        let (a, b) = (&s[k - 1], &s[k]);
        a.lerp(b, ((xi - a.x) / (b.x - a.x)).clamp(0.0, 1.0))
    }
}
