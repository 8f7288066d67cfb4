//! Control time histories and atmospheric disturbances of a scenario.
//!
//! Controls: steps, pulses, doublets, linear frequency sweeps and CSV tables, each added to
//! the trim value of one control. Wind: the CS-25.341 "1 − cos" discrete gust and frozen von
//! Kármán turbulence (spectral synthesis with a seeded generator), both fixed in space so
//! that the tail meets them after the nose.

use std::f64::consts::{PI, TAU};

use nalgebra::Vector3;

use crate::dynamics::{Controls, WindField};

/// Which control an input drives.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ControlChannel {
    /// Total thrust F_e, N.
    Thrust,
    /// δa, rad.
    Aileron,
    /// δe, rad.
    Elevator,
    /// δr, rad.
    Rudder,
}

impl ControlChannel {
    /// The names accepted in scenario files.
    pub const NAMES: [&'static str; 4] = ["thrust", "aileron", "elevator", "rudder"];

    /// Parses a scenario name.
    pub fn from_name(name: &str) -> Option<Self> {
        match name {
            "thrust" => Some(Self::Thrust),
            "aileron" => Some(Self::Aileron),
            "elevator" => Some(Self::Elevator),
            "rudder" => Some(Self::Rudder),
            _ => None,
        }
    }

    fn add(self, u: &mut Controls, value: f64) {
        match self {
            Self::Thrust => u.thrust_n += value,
            Self::Aileron => u.aileron_rad += value,
            Self::Elevator => u.elevator_rad += value,
            Self::Rudder => u.rudder_rad += value,
        }
    }
}

/// The time shape of an input.
#[derive(Clone, Debug, PartialEq)]
pub enum Shape {
    /// 0 before `start`, `amplitude` after.
    Step,
    /// `amplitude` during [start, start + duration).
    Pulse,
    /// +`amplitude` for the first half of the duration, −`amplitude` for the second.
    Doublet,
    /// amplitude · sin(2π ∫ f dt), f rising linearly from `f_start_hz` to `f_end_hz`.
    Sweep {
        /// Start frequency, Hz.
        f_start_hz: f64,
        /// End frequency, Hz.
        f_end_hz: f64,
    },
    /// Linear interpolation in a (time after start, value) table; held at its ends.
    Table {
        /// Times, s (strictly increasing).
        times_s: Vec<f64>,
        /// Values.
        values: Vec<f64>,
    },
}

/// One control input of a scenario.
#[derive(Clone, Debug, PartialEq)]
pub struct ControlInput {
    /// The control.
    pub channel: ControlChannel,
    /// The shape.
    pub shape: Shape,
    /// Start time, s.
    pub start_s: f64,
    /// Duration, s (pulse, doublet, sweep).
    pub duration_s: f64,
    /// Amplitude (N or rad); the table's values are scaled by it.
    pub amplitude: f64,
}

impl ControlInput {
    /// The input's value at time `t`.
    pub fn value(&self, t: f64) -> f64 {
        let s = t - self.start_s;
        if s < 0.0 {
            return 0.0;
        }
        let inside = s < self.duration_s;
        let a = self.amplitude;
        match &self.shape {
            Shape::Step => a,
            Shape::Pulse => {
                if inside {
                    a
                } else {
                    0.0
                }
            }
            Shape::Doublet if !inside => 0.0,
            Shape::Doublet => {
                if s < 0.5 * self.duration_s {
                    a
                } else {
                    -a
                }
            }
            Shape::Sweep { .. } if !inside => 0.0,
            Shape::Sweep { f_start_hz, f_end_hz } => {
                let rate = (f_end_hz - f_start_hz) / self.duration_s;
                a * (TAU * (f_start_hz * s + 0.5 * rate * s * s)).sin()
            }
            Shape::Table { times_s, values } => a * interpolate(times_s, values, s),
        }
    }
}

fn interpolate(times: &[f64], values: &[f64], t: f64) -> f64 {
    let k = times.partition_point(|x| *x <= t);
    if k == 0 {
        return values[0];
    }
    if k == times.len() {
        return values[values.len() - 1];
    }
    let (t0, t1) = (times[k - 1], times[k]);
    values[k - 1] + (values[k] - values[k - 1]) * (t - t0) / (t1 - t0)
}

/// The controls at time `t`: trim plus every input.
pub fn controls_at(trim: &Controls, inputs: &[ControlInput], t: f64) -> Controls {
    let mut u = *trim;
    for input in inputs {
        input.channel.add(&mut u, input.value(t));
    }
    u
}

/// CS-25.341(a)(5) reference gust velocity U_ref (EAS, m/s) at an altitude: 17.07 m/s at sea
/// level, linear to 13.41 m/s at 4572 m, then linear to 6.36 m/s at 18288 m.
pub fn reference_gust_velocity(altitude_m: f64) -> f64 {
    let h = altitude_m.clamp(0.0, 18_288.0);
    if h <= 4572.0 {
        17.07 + (13.41 - 17.07) * h / 4572.0
    } else {
        13.41 + (6.36 - 13.41) * (h - 4572.0) / (18_288.0 - 4572.0)
    }
}

/// CS-25.341(a)(2): design gust velocity U_ds = U_ref F_g (H / 107 m)^(1/6) (EAS), converted
/// to true airspeed with the density ratio.
pub fn design_gust_velocity(gradient_m: f64, altitude_m: f64, alleviation: f64, density_ratio: f64) -> f64 {
    reference_gust_velocity(altitude_m) * alleviation * (gradient_m / 107.0).powf(1.0 / 6.0)
        / density_ratio.sqrt()
}

/// Direction of a discrete gust.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum GustDirection {
    /// Upward (raises the angle of attack).
    Vertical,
    /// From the right (towards −Y: raises the sideslip).
    Lateral,
}

/// A "1 − cos" discrete gust fixed in space: U(s) = (U_ds/2)(1 − cos(π s/H)) for 0 ≤ s ≤ 2H,
/// s the distance along the inertial X axis past the gust front.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DiscreteGust {
    /// Gust front, inertial X, m.
    pub front_x_m: f64,
    /// Gradient distance H, m (CS-25: 9 m to 107 m).
    pub gradient_m: f64,
    /// Design velocity U_ds (true), m/s.
    pub amplitude_m_s: f64,
    /// Direction.
    pub direction: GustDirection,
}

impl DiscreteGust {
    fn speed(&self, x: f64) -> f64 {
        let s = x - self.front_x_m;
        if !(0.0..=2.0 * self.gradient_m).contains(&s) {
            return 0.0;
        }
        0.5 * self.amplitude_m_s * (1.0 - (PI * s / self.gradient_m).cos())
    }
}

/// Frozen von Kármán turbulence along inertial X: each component is a sum of cosines with
/// the von Kármán spectrum's amplitudes and seeded random phases (Shinozuka's method).
#[derive(Clone, Debug, PartialEq)]
pub struct Turbulence {
    /// Wavenumbers, rad/m.
    wavenumbers: Vec<f64>,
    /// Amplitudes of the three components at each wavenumber, m/s.
    amplitudes: Vec<[f64; 3]>,
    /// Phases, rad.
    phases: Vec<[f64; 3]>,
    /// The field sampled along X for fast look-up: (first X, spacing, samples).
    table: Option<(f64, f64, Vec<Vector3<f64>>)>,
}

impl Turbulence {
    /// Turbulence of standard deviation `sigma_m_s` and scale `length_m` over wavelengths from
    /// 2 m to 50 L, with `components` cosines per axis and a seeded generator.
    pub fn von_karman(sigma_m_s: f64, length_m: f64, components: usize, seed: u64) -> Self {
        let (k_min, k_max) = (TAU / (50.0 * length_m), TAU / 2.0);
        let ratio = (k_max / k_min).powf(1.0 / components as f64);
        let mut rng = SplitMix64(seed);
        let mut t =
            Turbulence { wavenumbers: Vec::new(), amplitudes: Vec::new(), phases: Vec::new(), table: None };
        for i in 0..components {
            let (lo, hi) = (k_min * ratio.powi(i as i32), k_min * ratio.powi(i as i32 + 1));
            let k = (lo * hi).sqrt();
            let dk = hi - lo;
            let kl = k * length_m * 1.339;
            // One-sided spectra Φ(k), longitudinal and transverse (MIL-HDBK-1797 form).
            let longitudinal = sigma_m_s.powi(2) * 2.0 * length_m / PI / (1.0 + kl * kl).powf(5.0 / 6.0);
            let transverse = sigma_m_s.powi(2) * length_m / PI * (1.0 + 8.0 / 3.0 * kl * kl)
                / (1.0 + kl * kl).powf(11.0 / 6.0);
            let a = |phi: f64| (2.0 * phi * dk).sqrt();
            t.wavenumbers.push(k);
            t.amplitudes.push([a(longitudinal), a(transverse), a(transverse)]);
            t.phases.push([rng.angle(), rng.angle(), rng.angle()]);
        }
        t
    }

    /// Samples the field every `spacing_m` over [x_min, x_max] (linear interpolation between
    /// samples afterwards; outside the range the sum is evaluated directly). The shortest
    /// wavelength is 2 m, so a 0.1 m spacing keeps the interpolation error near 1 % there.
    pub fn tabulate(mut self, x_min: f64, x_max: f64, spacing_m: f64) -> Self {
        let count = ((x_max - x_min) / spacing_m).ceil().max(1.0) as usize + 1;
        let samples = (0..count).map(|i| self.sum(x_min + i as f64 * spacing_m)).collect();
        self.table = Some((x_min, spacing_m, samples));
        self
    }

    fn velocity(&self, x: f64) -> Vector3<f64> {
        if let Some((x0, dx, samples)) = &self.table {
            let s = (x - x0) / dx;
            if s >= 0.0 && s < (samples.len() - 1) as f64 {
                let i = s.floor() as usize;
                let f = s - i as f64;
                return samples[i] * (1.0 - f) + samples[i + 1] * f;
            }
        }
        self.sum(x)
    }

    fn sum(&self, x: f64) -> Vector3<f64> {
        let mut w = Vector3::zeros();
        for ((k, a), p) in self.wavenumbers.iter().zip(&self.amplitudes).zip(&self.phases) {
            for axis in 0..3 {
                w[axis] += a[axis] * (k * x + p[axis]).cos();
            }
        }
        w
    }
}

/// SplitMix64: a small, seeded, reproducible generator (no global state).
struct SplitMix64(u64);

impl SplitMix64 {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    fn angle(&mut self) -> f64 {
        TAU * (self.next() >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// The wind of a scenario: an optional gust and optional turbulence, added.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ScenarioWind {
    /// Discrete gust.
    pub gust: Option<DiscreteGust>,
    /// Turbulence.
    pub turbulence: Option<Turbulence>,
}

impl WindField for ScenarioWind {
    fn velocity_ned(&self, position_ned: &Vector3<f64>, _t: f64) -> Vector3<f64> {
        let mut w = Vector3::zeros();
        if let Some(g) = &self.gust {
            let u = g.speed(position_ned.x);
            match g.direction {
                GustDirection::Vertical => w.z -= u,
                GustDirection::Lateral => w.y -= u,
            }
        }
        if let Some(t) = &self.turbulence {
            w += t.velocity(position_ned.x);
        }
        w
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn input(shape: Shape) -> ControlInput {
        ControlInput {
            channel: ControlChannel::Elevator,
            shape,
            start_s: 1.0,
            duration_s: 2.0,
            amplitude: 0.5,
        }
    }

    #[test]
    fn shapes_have_their_documented_values() {
        let d = input(Shape::Doublet);
        assert_eq!([d.value(0.9), d.value(1.5), d.value(2.5), d.value(3.1)], [0.0, 0.5, -0.5, 0.0]);
        let p = input(Shape::Pulse);
        assert_eq!([p.value(0.9), p.value(2.9), p.value(3.0)], [0.0, 0.5, 0.0]);
        assert_eq!(input(Shape::Step).value(100.0), 0.5);
        let t = input(Shape::Table { times_s: vec![0.0, 1.0], values: vec![0.0, 2.0] });
        assert_eq!([t.value(1.5), t.value(5.0)], [0.5, 1.0]);
        let s = input(Shape::Sweep { f_start_hz: 1.0, f_end_hz: 1.0 });
        assert!((s.value(1.25) - 0.5).abs() < 1e-12);
    }

    #[test]
    fn gust_has_the_cs25_shape_and_magnitude() {
        let g = DiscreteGust {
            front_x_m: 100.0,
            gradient_m: 50.0,
            amplitude_m_s: 10.0,
            direction: GustDirection::Vertical,
        };
        let wind = ScenarioWind { gust: Some(g), turbulence: None };
        let at = |x: f64| wind.velocity_ned(&Vector3::new(x, 0.0, 0.0), 0.0);
        assert_eq!(at(99.0), Vector3::zeros());
        assert!((at(150.0).z + 10.0).abs() < 1e-12, "peak, upward, at s = H");
        assert!(at(200.0).z.abs() < 1e-12 && at(201.0) == Vector3::zeros());
        assert!((reference_gust_velocity(0.0) - 17.07).abs() < 1e-12);
        assert!((design_gust_velocity(107.0, 4572.0, 1.0, 1.0) - 13.41).abs() < 1e-12);
    }

    #[test]
    fn turbulence_has_the_requested_intensity_and_is_reproducible() {
        let t = Turbulence::von_karman(2.0, 500.0, 200, 7);
        let samples: Vec<Vector3<f64>> = (0..200_000).map(|i| t.velocity(i as f64 * 1.0)).collect();
        for axis in 0..3 {
            let var = samples.iter().map(|w| w[axis] * w[axis]).sum::<f64>() / samples.len() as f64;
            assert!((var.sqrt() - 2.0).abs() < 0.3, "axis {axis}: sigma {}", var.sqrt());
        }
        assert_eq!(t, Turbulence::von_karman(2.0, 500.0, 200, 7));
        let table = t.clone().tabulate(-100.0, 5000.0, 0.1);
        for x in [-100.0, 12.34, 2500.05, 4999.9, 6000.0] {
            assert!((table.velocity(x) - t.velocity(x)).norm() < 0.02 * 2.0, "x = {x}");
        }
    }
}
