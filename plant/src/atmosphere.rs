//! The International Standard Atmosphere (ICAO Doc 7488), troposphere and lower stratosphere.

use crate::frames::STANDARD_GRAVITY;

/// Specific gas constant of dry air, J/(kg K).
pub const GAS_CONSTANT_AIR: f64 = 287.052_87;
/// Ratio of specific heats of air.
pub const HEAT_CAPACITY_RATIO: f64 = 1.4;
/// Sea-level temperature, K.
pub const SEA_LEVEL_TEMPERATURE_K: f64 = 288.15;
/// Sea-level pressure, Pa.
pub const SEA_LEVEL_PRESSURE_PA: f64 = 101_325.0;
/// Temperature lapse rate of the troposphere, K/m.
pub const LAPSE_RATE_K_PER_M: f64 = 0.0065;
/// Tropopause altitude, m.
pub const TROPOPAUSE_M: f64 = 11_000.0;
/// Highest altitude modelled (top of the isothermal layer), m.
pub const CEILING_M: f64 = 20_000.0;
/// Lowest altitude accepted, m.
pub const FLOOR_M: f64 = -1_000.0;

/// Air properties at one altitude.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Air {
    /// Static temperature, K.
    pub temperature_k: f64,
    /// Static pressure, Pa.
    pub pressure_pa: f64,
    /// Density, kg/m³.
    pub density_kg_m3: f64,
    /// Speed of sound, m/s.
    pub speed_of_sound_m_s: f64,
}

/// ISA air at altitude `altitude_m`, taken as geopotential altitude as the standard tables are
/// (at 30,000 ft this gives the paper's a = 994.66 ft/s), clamped to −1 km … 20 km.
pub fn isa(altitude_m: f64) -> Air {
    let h = altitude_m.clamp(FLOOR_M, CEILING_M);
    let exponent = STANDARD_GRAVITY / (GAS_CONSTANT_AIR * LAPSE_RATE_K_PER_M);
    let t11 = SEA_LEVEL_TEMPERATURE_K - LAPSE_RATE_K_PER_M * TROPOPAUSE_M;
    let (temperature_k, pressure_pa) = if h <= TROPOPAUSE_M {
        let t = SEA_LEVEL_TEMPERATURE_K - LAPSE_RATE_K_PER_M * h;
        (t, SEA_LEVEL_PRESSURE_PA * (t / SEA_LEVEL_TEMPERATURE_K).powf(exponent))
    } else {
        let p11 = SEA_LEVEL_PRESSURE_PA * (t11 / SEA_LEVEL_TEMPERATURE_K).powf(exponent);
        (t11, p11 * (-STANDARD_GRAVITY * (h - TROPOPAUSE_M) / (GAS_CONSTANT_AIR * t11)).exp())
    };
    Air {
        temperature_k,
        pressure_pa,
        density_kg_m3: pressure_pa / (GAS_CONSTANT_AIR * temperature_k),
        speed_of_sound_m_s: (HEAT_CAPACITY_RATIO * GAS_CONSTANT_AIR * temperature_k).sqrt(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matches_the_standard_tables() {
        // ICAO standard atmosphere tables.
        let sea = isa(0.0);
        assert!((sea.density_kg_m3 - 1.225).abs() < 1e-4);
        assert!((sea.speed_of_sound_m_s - 340.294).abs() < 1e-2);
        let fl300 = isa(9144.0);
        assert!((fl300.temperature_k - 228.714).abs() < 1e-3);
        assert!((fl300.pressure_pa - 30_089.6).abs() < 2.0);
        assert!((fl300.density_kg_m3 - 0.458_3).abs() < 1e-3);
        let high = isa(15_000.0);
        assert!((high.temperature_k - 216.65).abs() < 1e-9);
        assert!((high.density_kg_m3 - 0.193_67).abs() < 1e-4);
    }
}
