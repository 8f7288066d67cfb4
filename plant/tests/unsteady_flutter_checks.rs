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
//! lowers the frequencies by 1–1.4 % from the exact function's. The four-state fit of
//! Theodorsen's function (`StripTheory::UnsteadyFourState`) closes that gap.

use plant::aero::StripTheory;
use plant::dynamics::StateLayout;
use plant::flutter::{flutter_sweep, FlutterRequest};
use plant::{sample, Model, ModelOptions, Support};

#[path = "support/flutter.rs"]
mod flutter_support;
use flutter_support::{check_growth_across_flutter, report};

fn clamped(data: plant::data::AircraftData, n: usize, strip_theory: StripTheory) -> Model {
    let options = ModelOptions { support: Support::Clamped, strip_theory, ..ModelOptions::with_n(n) };
    Model::build(data, options).unwrap()
}

fn unsteady(data: plant::data::AircraftData, n: usize) -> Model {
    clamped(data, n, StripTheory::Unsteady)
}

fn four_state(data: plant::data::AircraftData, n: usize) -> Model {
    clamped(data, n, StripTheory::UnsteadyFourState)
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
/// file's note), so the frequency is held to 2.5 % here instead of the 2 % the speed gets; the
/// four-state fit meets 2 % (the next test).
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
    let sweep = FlutterRequest::every(1.225, 10.0, 160.0, 10.0);
    check_growth_across_flutter("unsteady Goland wing", &model, &sweep, 8.0);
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

/// With the four-state fit of Theodorsen's function both wings land on the published flutter
/// points within 2 % and on the independent k-method solution with the exact C(k) (the file's
/// note: Goland 137.053 m/s / 70.037 rad/s, HALE 32.513 / 22.373) within 0.3 %.
#[test]
fn with_the_four_state_fit_both_wings_flutter_where_theodorsen_s_function_puts_them() {
    for (name, data, request, published, exact) in [
        (
            "Goland",
            sample::goland(),
            FlutterRequest::every(1.225, 100.0, 160.0, 10.0),
            (137.2, 70.7),
            (137.053, 70.037),
        ),
        (
            "HALE",
            sample::hale_wing(),
            FlutterRequest::every(0.0889, 20.0, 40.0, 2.0),
            (32.21, 22.61),
            (32.513, 22.373),
        ),
    ] {
        let model = four_state(data, 4);
        assert_eq!(StateLayout::of(&model).n_lag, 4 * model.aero.len());
        let a = flutter_sweep(&model, &request).unwrap();
        report(&format!("{name} wing, four-state unsteady strips"), &a);
        let f = a.flutter().expect("flutter");
        assert!(
            within(f.speed_m_s, published.0, 0.02) && within(f.frequency_rad_s, published.1, 0.02),
            "{f:?}"
        );
        assert!(within(f.speed_m_s, exact.0, 0.003) && within(f.frequency_rad_s, exact.1, 0.003), "{f:?}");
    }
}

/// Theodorsen's C(k) = H₁⁽²⁾/(H₁⁽²⁾ + i H₀⁽²⁾) from the Bessel functions' power series
/// (Abramowitz & Stegun 9.1.10–11; exact to round-off for k ≤ 2).
fn theodorsen(k: f64) -> (f64, f64) {
    const EULER_GAMMA: f64 = 0.577_215_664_901_532_9;
    let (mut j0, mut j1, mut y0_sum, mut y1_sum) = (0.0, 0.0, 0.0, 0.0);
    let (z, mut harmonic) = (k * k / 4.0, 0.0);
    let mut term0 = 1.0; // (−z)^m / (m!)²
    for m in 0..40 {
        let m_f = m as f64;
        if m > 0 {
            term0 *= -z / (m_f * m_f);
            harmonic += 1.0 / m_f;
        }
        let term1 = term0 * (k / 2.0) / (m_f + 1.0); // (−z)^m (k/2) / (m! (m+1)!)
        j0 += term0;
        j1 += term1;
        y0_sum += (harmonic - EULER_GAMMA) * term0 * 2.0;
        y1_sum += (2.0 * harmonic + 1.0 / (m_f + 1.0) - 2.0 * EULER_GAMMA) * term1;
    }
    let log = (k / 2.0).ln();
    let y0 = (2.0 * log * j0 - y0_sum) / std::f64::consts::PI;
    let y1 = (-2.0 / k + 2.0 * log * j1 - y1_sum) / std::f64::consts::PI;
    // H = J − iY; C = H₁ / (H₁ + i H₀) with H₁ + i H₀ = (J₁ + Y₀) + i (J₀ − Y₁).
    let (num_re, num_im, den_re, den_im) = (j1, -y1, j1 + y0, j0 - y1);
    let den = den_re * den_re + den_im * den_im;
    ((num_re * den_re + num_im * den_im) / den, (num_im * den_re - num_re * den_im) / den)
}

/// C(k) = 1 − Σ Aᵢ ik/(ik + bᵢ) of an approximation's pairs.
fn approximated(pairs: &[(f64, f64)], k: f64) -> (f64, f64) {
    pairs.iter().fold((1.0, 0.0), |(re, im), &(a, b)| {
        let d = k * k + b * b;
        (re - a * k * k / d, im - a * k * b / d)
    })
}

#[test]
fn the_indicial_approximations_follow_theodorsen_s_function() {
    // Theodorsen's table: C(0.1) = 0.8319 − 0.1723i, C(0.5) = 0.5979 − 0.1507i, C(1) = 0.5394 − 0.1003i.
    for (k, f, g) in [(0.1, 0.8319, -0.1723), (0.5, 0.5979, -0.1507), (1.0, 0.5394, -0.1003)] {
        let (re, im) = theodorsen(k);
        assert!((re - f).abs() < 1e-4 && (im - g).abs() < 1e-4, "C({k}) = {re} {im}");
    }
    let worst = |pairs: &[(f64, f64)]| {
        (0..=400)
            .map(|i| 0.005 * (2.0_f64 / 0.005).powf(i as f64 / 400.0))
            .map(|k| {
                let ((re, im), (a_re, a_im)) = (theodorsen(k), approximated(pairs, k));
                ((re - a_re).hypot(im - a_im) / re.hypot(im), k)
            })
            .fold((0.0, 0.0), |w, e| if e.0 > w.0 { e } else { w })
    };
    let (jones, four) =
        (worst(StripTheory::Unsteady.wagner()), worst(StripTheory::UnsteadyFourState.wagner()));
    println!("largest relative error of C(k), 0.005 ≤ k ≤ 2: Jones {:.4} at k = {:.3}, four-state {:.5} at k = {:.3}", jones.0, jones.1, four.0, four.1);
    assert!(jones.0 > 0.02 && jones.0 < 0.025, "Jones {jones:?}");
    assert!(four.0 < 0.0016, "four-state {four:?}");
    for theory in [StripTheory::Unsteady, StripTheory::UnsteadyFourState] {
        let sum: f64 = theory.wagner().iter().map(|p| p.0).sum();
        assert!((sum - 0.5).abs() < 1e-12, "{theory:?}: C(∞) = {}", 1.0 - sum);
    }
}
