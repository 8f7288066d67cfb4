//! Figures published by Tuzcu & Nguyen (AIAA 2010-2622), for the side-by-side report.
//!
//! The paper works in feet and pounds; its shape-function normalisation is not stated, so its
//! elastic coordinates are not directly comparable with this model's (∫U² dx = L here).

/// Metres per foot.
pub const METRES_PER_FOOT: f64 = 0.3048;
/// Newtons per pound-force.
pub const NEWTONS_PER_POUND: f64 = 4.448_221_615_260_5;

/// Eq. (64): elastic trim at Mach 0.8, 30,000 ft, n = 5.
pub mod trim_full {
    /// Pitch attitude, rad.
    pub const THETA_RAD: f64 = 0.0556;
    /// Thrust, lb.
    pub const THRUST_LB: f64 = 5326.2;
    /// Elevator, rad.
    pub const ELEVATOR_RAD: f64 = 0.0245;
    /// Fuselage bending coordinates, ft.
    pub const Q_FUSELAGE_FT: [f64; 5] = [-0.506497, -0.063472, -0.013547, -0.003964, -0.002508];
    /// Wing bending coordinates, ft.
    pub const Q_WING_FT: [f64; 5] = [-0.016129, 0.000492, 0.000069, 0.000013, 0.000001];
    /// Horizontal stabilizer bending coordinates, ft.
    pub const Q_STABILIZER_FT: [f64; 5] = [-0.000321, 0.000009, 0.000001, -0.000000, -0.000000];
    /// Wing torsion coordinates, rad.
    pub const XI_WING_RAD: [f64; 5] = [0.003503, -0.000537, -0.000075, -0.000030, -0.000010];
    /// Horizontal stabilizer torsion coordinates, rad.
    pub const XI_STABILIZER_RAD: [f64; 5] = [0.000430, -0.000048, -0.000000, 0.000004, 0.000005];
}

/// Eq. (65): trim of the reduced model, m = 2.
pub mod trim_reduced {
    /// Pitch attitude, rad.
    pub const THETA_RAD: f64 = 0.0543;
    /// Thrust, lb.
    pub const THRUST_LB: f64 = 5179.3;
    /// Elevator, rad.
    pub const ELEVATOR_RAD: f64 = 0.0302;
    /// Modal coordinates ζ, "ft" in the paper.
    pub const ZETA: [f64; 2] = [0.124781, -0.225485];
}

/// Fig. 3: the first two elastic vacuum modes, Hz (mode 7 bending, mode 8 torsion).
pub const VACUUM_MODES_HZ: [(usize, f64); 2] = [(7, 6.96), (8, 7.92)];

/// One row of Table 2: eigenvalue numbers, then either a real root σ or (ζ, ωₙ in Hz), and the
/// vacuum vibration frequency the row is associated with (Hz, 0 for rigid-body rows).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Table2Row {
    /// First and last eigenvalue number of the row (1-based).
    pub numbers: (usize, usize),
    /// Real root σ, 1/s (`None` for a complex pair).
    pub real: Option<f64>,
    /// Damping ratio of a complex pair.
    pub zeta: f64,
    /// Natural frequency of a complex pair, Hz.
    pub omega_n_hz: f64,
    /// Vacuum vibration frequency, Hz.
    pub vibration_hz: f64,
}

const fn pair(first: usize, zeta: f64, omega_n_hz: f64, vibration_hz: f64) -> Table2Row {
    Table2Row { numbers: (first, first + 1), real: None, zeta, omega_n_hz, vibration_hz }
}

const fn real(number: usize, sigma: f64) -> Table2Row {
    Table2Row { numbers: (number, number), real: Some(sigma), zeta: 0.0, omega_n_hz: 0.0, vibration_hz: 0.0 }
}

/// Table 2: the first 40 eigenvalues at the trim of Eq. (64), density held constant.
pub const TABLE_2: [Table2Row; 20] = [
    Table2Row { numbers: (1, 4), real: Some(0.0), zeta: 0.0, omega_n_hz: 0.0, vibration_hz: 0.0 },
    real(5, -0.0086),
    pair(6, 0.0082, 0.0088, 0.0),
    real(8, -1.1168),
    pair(9, 0.0658, 0.3701, 0.0),
    pair(11, 0.1713, 0.5171, 0.0),
    pair(13, 0.0096, 5.4227, 5.4848),
    pair(15, 0.0011, 7.0829, 7.2745),
    pair(17, 0.0010, 8.2958, 8.3496),
    pair(19, 0.0044, 8.5853, 8.5953),
    pair(21, 0.0100, 11.514, 11.495),
    pair(23, 0.0003, 11.661, 12.314),
    pair(25, 0.0157, 13.771, 13.620),
    pair(27, 0.0022, 14.525, 14.108),
    pair(29, 0.0006, 15.136, 14.188),
    pair(31, 0.0025, 17.025, 16.849),
    pair(33, 0.0006, 19.804, 19.905),
    pair(35, 0.0014, 21.426, 21.486),
    pair(37, 0.0022, 26.354, 25.292),
    pair(39, 0.0034, 30.802, 31.126),
];

/// Eigenvalues of the paper's linear model in all (n = 5): 2 (6 + 12n).
pub const EIGENVALUE_COUNT: usize = 132;
