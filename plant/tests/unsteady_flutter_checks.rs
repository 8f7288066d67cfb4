//! Flutter of the sample wings with unsteady strips (docs/model.md §17): circulation lagged
//! by Jones' approximation of Wagner's function, driven by the three-quarter-chord downwash,
//! and the apparent mass. Published values: Goland's 137.2 m/s and 70.7 rad/s; the
//! Patil–Hodges–Cesnik HALE wing's 32.21 m/s and 22.61 rad/s; the analytic divergence speeds.
//!
//! An independent Rayleigh–Ritz model of the same two wings (a numpy script outside the
//! project, with the same Jones states, and with Theodorsen's exact C(k) by the k-method)
//! gave Goland 137.435 m/s / 69.364 rad/s with Jones' states (137.053 / 70.037 exact) and
//! HALE 32.656 / 22.071 (32.513 / 22.373 exact): this model agrees with the first to the
//! digits printed, and Jones' fit, 1.0–1.3° too much phase lag at k = 0.3–0.5, is what
//! lowers the frequencies by 1–1.4 % from the exact function's.

use plant::aero::StripTheory;
use plant::dynamics::StateLayout;
use plant::flutter::{flutter_sweep, FlutterRequest};
use plant::{sample, Model, ModelOptions, Support};

#[path = "support/flutter.rs"]
mod flutter_support;
use flutter_support::{report, simulated_growth_rate};

fn clamped(data: plant::data::AircraftData, n: usize, strip_theory: StripTheory) -> Model {
    let options = ModelOptions { support: Support::Clamped, strip_theory, ..ModelOptions::with_n(n) };
    Model::build(data, options).unwrap()
}

fn unsteady(data: plant::data::AircraftData, n: usize) -> Model {
    clamped(data, n, StripTheory::Unsteady)
}

fn within(value: f64, reference: f64, share: f64) -> bool {
    (value / reference - 1.0).abs() <= share
}

#[test]
fn the_unsteady_goland_wing_flutters_at_goland_s_speed_and_frequency() {
    let model = unsteady(sample::goland(), 4);
    assert_eq!(StateLayout::of(&model).n_lag, 2 * model.aero.len());
    let a = flutter_sweep(&model, &FlutterRequest::every(1.225, 5.0, 300.0, 5.0)).unwrap();
    report("Goland wing, unsteady strips", &a);
    let flutter = a.flutter().expect("the Goland wing flutters");
    assert!(within(flutter.speed_m_s, 137.2, 0.015), "{flutter:?}");
    assert!(within(flutter.frequency_rad_s, 70.7, 0.02), "{flutter:?}");
    assert!(a.branches[flutter.branch].description.starts_with("wing torsion"), "{flutter:?}");
    let divergence = a.divergence_speed_m_s.expect("the Goland wing diverges");
    assert!(within(divergence, 252.35, 0.005), "V_D {divergence}");
    assert!(a.unstable_at_lowest_speed.is_empty());
    // The quasi-steady strips of the paper, for comparison: the same divergence speed (the
    // lag states settle to the quasi-steady circulation), and a flutter speed near none of the
    // published ones (quarter-chord downwash, no apparent mass).
    let qs = flutter_sweep(
        &clamped(sample::goland(), 4, StripTheory::QuasiSteady),
        &FlutterRequest::every(1.225, 5.0, 300.0, 5.0),
    )
    .unwrap();
    let qs_flutter = qs.flutter().expect("quasi-steady flutter");
    println!("  quasi-steady: {:.3} m/s, {:.3} rad/s", qs_flutter.speed_m_s, qs_flutter.frequency_rad_s);
    assert!((qs.divergence_speed_m_s.unwrap() / divergence - 1.0).abs() < 1e-9);
    assert!((qs_flutter.speed_m_s - 90.9).abs() < 1.0);
}

/// Jones' fit puts the frequency 2.4 % below the published value (its phase error; see the
/// file's note), so the frequency is held to 2.5 % here instead of the 2 % the speed gets.
#[test]
fn the_unsteady_hale_wing_flutters_at_the_published_speed() {
    let model = unsteady(sample::hale_wing(), 4);
    let a = flutter_sweep(&model, &FlutterRequest::every(0.0889, 1.0, 60.0, 1.0)).unwrap();
    report("HALE wing, unsteady strips", &a);
    let flutter = a.flutter().expect("the HALE wing flutters");
    assert!(within(flutter.speed_m_s, 32.21, 0.02), "{flutter:?}");
    assert!(within(flutter.frequency_rad_s, 22.61, 0.025), "{flutter:?}");
    assert!((flutter.speed_m_s - 32.656).abs() < 0.01 && (flutter.frequency_rad_s - 22.071).abs() < 0.01);
    let divergence = a.divergence_speed_m_s.expect("the HALE wing diverges");
    assert!(within(divergence, 37.29, 0.01) && within(divergence, 37.15, 0.01), "V_D {divergence}");
}

#[test]
fn the_simulated_unsteady_goland_wing_grows_above_its_flutter_speed_at_the_eigenvalues_rate() {
    let model = unsteady(sample::goland(), 4);
    let flutter = flutter_sweep(&model, &FlutterRequest::every(1.225, 10.0, 160.0, 10.0))
        .unwrap()
        .flutter()
        .expect("flutter");
    let (below, above) = (0.95 * flutter.speed_m_s, 1.05 * flutter.speed_m_s);
    let at = flutter_sweep(
        &model,
        &FlutterRequest { density_kg_m3: 1.225, speeds_m_s: vec![below, above], trim_altitude_m: None },
    )
    .unwrap();
    let rate = |k: usize| at.branches[flutter.branch].roots[k].re;
    let grown = simulated_growth_rate(&model, 1.225, above, 8.0);
    let decayed = simulated_growth_rate(&model, 1.225, below, 8.0);
    println!(
        "unsteady Goland wing 5 % above its flutter speed ({above:.2} m/s): simulated growth {grown:.4} 1/s, \
         eigenvalue {:.4} 1/s; 5 % below: {decayed:.4} 1/s (eigenvalue {:.4})",
        rate(1),
        rate(0)
    );
    assert!((grown / rate(1) - 1.0).abs() < 0.05, "grows at {grown} against {}", rate(1));
    assert!(decayed < 0.0 && rate(0) < 0.0, "below: {decayed}");
}

#[test]
fn the_unsteady_flutter_points_converge_with_the_number_of_shape_functions() {
    let mut rows = Vec::new();
    for n in [2, 3, 4, 6, 8] {
        for (name, data, request) in [
            ("Goland", sample::goland(), FlutterRequest::every(1.225, 100.0, 160.0, 10.0)),
            ("HALE", sample::hale_wing(), FlutterRequest::every(0.0889, 20.0, 40.0, 2.0)),
        ] {
            let f = flutter_sweep(&unsteady(data, n), &request).unwrap().flutter().expect("flutter");
            rows.push((name, n, f.speed_m_s, f.frequency_rad_s));
        }
    }
    println!("unsteady strips: wing, n, flutter speed m/s, frequency rad/s");
    for (name, n, v, w) in &rows {
        println!("  {name:<6} {n:>2}  {v:9.4}  {w:8.4}");
    }
    for name in ["Goland", "HALE"] {
        let of: Vec<_> = rows.iter().filter(|r| r.0 == name).collect();
        let (last, before) = (of[of.len() - 1], of[of.len() - 2]);
        assert!(within(last.2, before.2, 1e-3) && within(last.3, before.3, 1e-3), "{of:?}");
    }
}
