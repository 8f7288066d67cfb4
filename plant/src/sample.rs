//! Canonical sample models, shared by tests, benchmarks and documentation (after
//! AeroBeams.jl's SampleModels).

use crate::data::{AircraftData, ComponentData, DataError, Section};

/// The notional full-scale GTM shipped with the project (docs/model.md §11).
pub fn gtm() -> Result<AircraftData, DataError> {
    AircraftData::from_file_or_gtm(None)
}

/// Properties of a uniform beam (SI).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct UniformBeam {
    /// Length, m.
    pub length: f64,
    /// Mass per length, kg/m.
    pub m: f64,
    /// Torsional inertia per length, kg m.
    pub ix: f64,
    /// Rotary inertia per length about y (0 for the Euler–Bernoulli analytic case), kg m.
    pub iy: f64,
    /// Flexural rigidity, N m².
    pub ei: f64,
    /// Torsional rigidity, N m².
    pub gj: f64,
}

impl Default for UniformBeam {
    fn default() -> Self {
        Self { length: 10.0, m: 100.0, ix: 5.0, iy: 0.0, ei: 1.0e7, gj: 1.0e6 }
    }
}

impl UniformBeam {
    /// Bending frequency j (1-based), rad/s: (βL)² √(EI/(m L⁴)).
    pub fn bending_omega(&self, beta_l: f64) -> f64 {
        beta_l * beta_l * (self.ei / (self.m * self.length.powi(4))).sqrt()
    }

    /// Torsion frequency j (1-based), rad/s: (2j−1)(π/2L) √(GJ/i_x).
    pub fn torsion_omega(&self, j: usize) -> f64 {
        (2 * j - 1) as f64 * std::f64::consts::FRAC_PI_2 / self.length * (self.gj / self.ix).sqrt()
    }
}

/// A single uniform beam along the body x axis; build it with `Support::Clamped` for the
/// cantilever checks of docs/model.md §12.
pub fn uniform_beam(beam: &UniformBeam) -> AircraftData {
    let row = |x: f64| Section {
        x,
        m: beam.m,
        ix: beam.ix,
        iy: beam.iy,
        iz: beam.iy,
        ei: beam.ei,
        gj: beam.gj,
        chord: None,
        cg_aft_of_ea: 0.0,
    };
    AircraftData {
        name: "uniform clamped beam".into(),
        units: Some("SI".into()),
        flight_condition: None,
        components: vec![ComponentData {
            name: "beam".into(),
            parent: None,
            station: 0.0,
            root: [0.0; 3],
            euler_deg: [0.0; 3],
            length: beam.length,
            sections: vec![row(0.0), row(1.0)],
            lumped: Vec::new(),
            aero: None,
        }],
    }
}

/// The Goland wing (Goland 1945, as used across aeroelasticity benchmarks; `data/goland_wing.json`):
/// a uniform cantilever, L = 6.096 m, c = 1.8288 m, elastic axis at 33 % chord, centre of
/// mass at 43 % (0.10 c aft of the axis), aerodynamic centre at the quarter chord (0.08 c
/// ahead of the axis), m = 35.71 kg/m, I_α = 8.64 kg m about the elastic axis,
/// EI = 9.77e6 N m², GJ = 0.988e6 N m², c_lα = 2π, laid along body y without sweep. Build it
/// with `Support::Clamped`.
pub fn goland() -> AircraftData {
    AircraftData::from_json_str(GOLAND_JSON, "data/goland_wing.json")
        .expect("the shipped Goland wing is valid")
}

/// The high-aspect-ratio wing of Patil, Hodges and Cesnik (2001; `data/hale_wing.json`): a
/// uniform cantilever, L = 16 m, c = 1 m, elastic axis and centre of mass at 50 % chord
/// (aerodynamic centre 0.25 c ahead of them), m = 0.75 kg/m, I = 0.1 kg m, EI (flapwise)
/// = 2e4 N m², GJ = 1e4 N m², c_lα = 2π, flown at ρ = 0.0889 kg/m³ (20 km). Build it with
/// `Support::Clamped`.
pub fn hale_wing() -> AircraftData {
    AircraftData::from_json_str(HALE_JSON, "data/hale_wing.json").expect("the shipped HALE wing is valid")
}

/// The Goland wing's data file.
pub const GOLAND_JSON: &str = include_str!("../data/goland_wing.json");
/// The HALE wing's data file.
pub const HALE_JSON: &str = include_str!("../data/hale_wing.json");
/// Goland wing torsional rigidity, N m².
pub const GOLAND_GJ: f64 = 0.988e6;

/// Goland wing semi-span, m.
pub const GOLAND_SPAN_M: f64 = 6.096;
/// Goland wing chord, m.
pub const GOLAND_CHORD_M: f64 = 1.8288;
/// Aerodynamic centre ahead of the elastic axis, fraction of the chord.
pub const GOLAND_AC_AHEAD_OF_EA: f64 = 0.08;
