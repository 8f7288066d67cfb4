//! What the flutter checks share: the sweep's report, the simulated growth rate and the
//! time domain checked against the eigenvalues across the flutter speed.

use nalgebra::DVector;
use plant::dynamics::{Atmosphere, Controls, Environment, StateLayout};
use plant::flutter::{flutter_sweep, FlutterAnalysis, FlutterRequest};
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

/// Flies the clamped `model` 5 % above and 5 % below the flutter speed that `sweep` finds and
/// checks the time domain against the eigenvalues: above, the response grows at the unstable
/// root's rate within 5 %; below, it decays. Prints both.
pub fn check_growth_across_flutter(name: &str, model: &Model, sweep: &FlutterRequest, seconds: f64) {
    let density = sweep.density_kg_m3;
    let flutter = flutter_sweep(model, sweep).unwrap().flutter().expect("flutter");
    let (below, above) = (0.95 * flutter.speed_m_s, 1.05 * flutter.speed_m_s);
    let request =
        FlutterRequest { density_kg_m3: density, speeds_m_s: vec![below, above], trim_altitude_m: None };
    let at = flutter_sweep(model, &request).unwrap();
    let rate = |k: usize| at.branches[flutter.branch].roots[k].re;
    let grown = simulated_growth_rate(model, density, above, seconds);
    let decayed = simulated_growth_rate(model, density, below, seconds);
    println!(
        "{name} 5 % above its flutter speed ({above:.2} m/s): simulated growth {grown:.4} 1/s, \
         eigenvalue {:.4} 1/s; 5 % below: {decayed:.4} 1/s (eigenvalue {:.4})",
        rate(1),
        rate(0)
    );
    assert!((grown / rate(1) - 1.0).abs() < 0.05, "grows at {grown} against {}", rate(1));
    assert!(decayed < 0.0 && rate(0) < 0.0, "below: {decayed}");
}
