//! What the flutter checks share: the sweep's report and the simulated growth rate.

use nalgebra::DVector;
use plant::dynamics::{Atmosphere, Controls, Environment, StateLayout};
use plant::flutter::FlutterAnalysis;
use plant::integrate::Rk4;
use plant::Model;

/// Prints every crossing, the divergence speed and the roots unstable at the lowest speed.
pub fn report(name: &str, a: &FlutterAnalysis) {
    println!("{name} at ρ = {} kg/m³:", a.request.density_kg_m3);
    for c in &a.crossings {
        let b = &a.branches[c.branch];
        println!(
            "  crossing of branch {} (vacuum mode {}, {:.2} rad/s, {}) at {:.3} m/s, {:.3} rad/s",
            c.branch, b.vacuum_mode, b.vacuum_rad_s, b.description, c.speed_m_s, c.frequency_rad_s
        );
    }
    println!(
        "  divergence {:?} m/s; unstable at the lowest speed: {:?}",
        a.divergence_speed_m_s, a.unstable_at_lowest_speed
    );
}

/// The envelope growth rate of the elastic coordinates of the clamped `model` flown at `v`
/// from a small deformation: ln(peak over the last window / peak over an earlier one) / Δt,
/// RK4 at 0.1 ms over the whole state (the lag states of unsteady strips included).
pub fn simulated_growth_rate(model: &Model, density: f64, v: f64, seconds: f64) -> f64 {
    let layout = StateLayout::of(model);
    let mut x = DVector::zeros(layout.len());
    x[layout.linear_velocity()] = v;
    for k in 0..layout.n_e {
        x[StateLayout::ELASTIC + k] = 1e-6;
    }
    let env = Environment {
        atmosphere: Atmosphere::Constant { density_kg_m3: density },
        gravity: false,
        ..Environment::default()
    };
    let (h, window) = (1e-4, 0.5);
    let steps = (seconds / h).round() as usize;
    let per_window = (window / h).round() as usize;
    let mut peaks = vec![0.0_f64; steps / per_window];
    let mut rk4 = Rk4::new(model);
    for k in 0..peaks.len() * per_window {
        rk4.step(model, &mut x, &Controls::default(), &env, k as f64 * h, h).unwrap();
        let size = x.rows(StateLayout::ELASTIC, layout.n_e).amax();
        peaks[k / per_window] = peaks[k / per_window].max(size);
    }
    let (early, late) = (peaks.len() / 2, peaks.len() - 1);
    (peaks[late] / peaks[early]).ln() / ((late - early) as f64 * window)
}
