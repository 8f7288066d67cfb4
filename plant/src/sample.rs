//! Canonical sample models, shared by tests, benchmarks and documentation (after
//! AeroBeams.jl's SampleModels).

use crate::data::{AeroData, AircraftData, ComponentData, DataError, Section};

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

/// The Goland wing (Goland 1945, as used across aeroelasticity benchmarks): a uniform
/// cantilever, L = 6.096 m, c = 1.8288 m, elastic axis at 33 % chord (aerodynamic centre
/// 0.08 c ahead of it), m = 35.71 kg/m, I_α = 8.64 kg m, EI = 9.77e6 N m², GJ = 0.987e6 N m²,
/// c_lα = 2π, laid along body y without sweep. Build it with `Support::Clamped`.
pub fn goland() -> AircraftData {
    let row = |x: f64| Section {
        x,
        m: 35.71,
        ix: 8.64,
        iy: 0.0,
        iz: 0.0,
        ei: 9.77e6,
        gj: 0.987e6,
        chord: Some(GOLAND_CHORD_M),
    };
    AircraftData {
        name: "Goland wing".into(),
        units: Some("SI".into()),
        flight_condition: None,
        components: vec![ComponentData {
            name: "wing".into(),
            parent: None,
            station: 0.0,
            root: [0.0; 3],
            euler_deg: [0.0, 0.0, 90.0],
            length: GOLAND_SPAN_M,
            sections: vec![row(0.0), row(1.0)],
            lumped: Vec::new(),
            aero: Some(AeroData {
                cl_alpha: 2.0 * std::f64::consts::PI,
                cl0: 0.0,
                cd0: 0.0,
                cd_alpha: 0.0,
                incidence: 0.0,
                ac_ahead_of_ea: GOLAND_AC_AHEAD_OF_EA,
                strips_from: 0.0,
                surfaces: Vec::new(),
                lift_factor: Vec::new(),
            }),
        }],
    }
}

/// Goland wing semi-span, m.
pub const GOLAND_SPAN_M: f64 = 6.096;
/// Goland wing chord, m.
pub const GOLAND_CHORD_M: f64 = 1.8288;
/// Aerodynamic centre ahead of the elastic axis, fraction of the chord.
pub const GOLAND_AC_AHEAD_OF_EA: f64 = 0.08;
