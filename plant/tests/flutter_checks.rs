//! Flutter of the sample wings with the quasi-steady strip aerodynamics (docs/model.md §16):
//! roots on the imaginary axis stay neutral, the branches start at the vacuum modes and are
//! followed by continuity, and the Goland and HALE wings' flutter and divergence speeds.

use plant::flutter::{flutter_sweep, FlutterRequest};
use plant::{sample, Model, ModelOptions, Support};

#[path = "support/flutter.rs"]
mod flutter_support;
use flutter_support::{check_growth_across_flutter, report};

fn clamped(data: plant::data::AircraftData, n: usize) -> Model {
    Model::build(data, ModelOptions { support: Support::Clamped, ..ModelOptions::with_n(n) }).unwrap()
}

#[test]
fn in_vacuum_every_root_stays_on_the_imaginary_axis_and_nothing_crosses() {
    let model = clamped(sample::goland(), 6);
    let a = flutter_sweep(&model, &FlutterRequest::every(0.0, 10.0, 300.0, 10.0)).unwrap();
    assert!(a.crossings.is_empty(), "{:?}", a.crossings);
    assert!(a.unstable_at_lowest_speed.is_empty() && a.divergence_speed_m_s.is_none());
    for b in &a.branches {
        for r in &b.roots {
            assert!((r.im - b.vacuum_rad_s).abs() < 1e-6 * b.vacuum_rad_s && r.re.abs() < 1e-6 * r.im, "{r}");
        }
    }
}

#[test]
fn the_goland_wing_flutters_below_its_divergence_speed() {
    let model = clamped(sample::goland(), 6);
    let a = flutter_sweep(&model, &FlutterRequest::every(1.225, 5.0, 300.0, 5.0)).unwrap();
    report("Goland wing, quasi-steady", &a);
    // The branches start at the vacuum modes and move continuously (the heavily damped
    // bending root moves fastest, about 0.11 of its vacuum frequency per 5 m/s) until a pair
    // meets on the real axis and splits there.
    for b in &a.branches {
        assert!((b.roots[0].im / b.vacuum_rad_s - 1.0).abs() < 0.05, "{} {}", b.roots[0], b.vacuum_rad_s);
        for w in b.roots.windows(2).filter(|w| w[1].im != 0.0) {
            assert!((w[1] - w[0]).norm() < 0.25 * b.vacuum_rad_s, "a jump from {} to {}", w[0], w[1]);
        }
    }
    // Static divergence: the analytic strip-theory value, V_D = √(2 q_D/ρ).
    let (l, c, e) = (sample::GOLAND_SPAN_M, sample::GOLAND_CHORD_M, sample::GOLAND_AC_AHEAD_OF_EA);
    let q_d =
        sample::GOLAND_GJ * (std::f64::consts::PI / (2.0 * l)).powi(2) / (e * c * c * std::f64::consts::TAU);
    let v_d = (2.0 * q_d / 1.225).sqrt();
    let divergence = a.divergence_speed_m_s.expect("the Goland wing diverges");
    assert!((divergence / v_d - 1.0).abs() < 5e-3, "V_D {divergence} against {v_d}");
    let flutter = a.flutter().expect("the Goland wing flutters");
    assert!(flutter.speed_m_s < divergence && flutter.frequency_rad_s > 0.0, "{flutter:?}");
    // At the crossing the branch's root is on the axis: just below stable, just above not.
    let b = &a.branches[flutter.branch];
    let k = a.request.speeds_m_s.iter().position(|v| *v > flutter.speed_m_s).unwrap();
    assert!(b.roots[k - 1].re <= 0.0 && b.roots[k].re > 0.0);
}

#[test]
fn the_hale_wing_flutters_below_its_divergence_speed() {
    let model = clamped(sample::hale_wing(), 6);
    let a = flutter_sweep(&model, &FlutterRequest::every(0.0889, 1.0, 60.0, 0.5)).unwrap();
    report("HALE wing, quasi-steady", &a);
    let divergence = a.divergence_speed_m_s.expect("the HALE wing diverges");
    // Analytic uniform-wing value: e = 0.25 c.
    let q_d = 1.0e4 * (std::f64::consts::PI / 32.0).powi(2) / (0.25 * std::f64::consts::TAU);
    let v_d = (2.0 * q_d / 0.0889).sqrt();
    assert!((divergence / v_d - 1.0).abs() < 5e-3, "V_D {divergence} against {v_d}");
    assert!(a.flutter().is_some_and(|f| f.speed_m_s < divergence), "{:?}", a.crossings);
    // The static divergence shows in the sweep too: the bending branch's real root crosses
    // at V_D.
    let real = a.crossings.iter().find(|c| c.frequency_rad_s == 0.0).expect("a real crossing");
    assert!((real.speed_m_s / divergence - 1.0).abs() < 1e-3, "{real:?} against {divergence}");
}

#[test]
fn the_simulated_goland_wing_grows_above_its_flutter_speed_at_the_eigenvalues_rate() {
    let model = clamped(sample::goland(), 6);
    check_growth_across_flutter("Goland wing", &model, &FlutterRequest::every(1.225, 5.0, 120.0, 5.0), 6.0);
}

#[test]
fn a_bad_request_is_refused_with_the_reason() {
    let model = clamped(sample::goland(), 2);
    for (request, reason) in [
        (
            FlutterRequest { density_kg_m3: -1.0, speeds_m_s: vec![1.0, 2.0], trim_altitude_m: None },
            "density",
        ),
        (FlutterRequest { density_kg_m3: 1.0, speeds_m_s: vec![1.0], trim_altitude_m: None }, "two"),
        (
            FlutterRequest { density_kg_m3: 1.0, speeds_m_s: vec![2.0, 1.0], trim_altitude_m: None },
            "increase",
        ),
        (
            FlutterRequest { density_kg_m3: 1.0, speeds_m_s: vec![0.0, 1.0], trim_altitude_m: None },
            "positive",
        ),
    ] {
        let e = flutter_sweep(&model, &request).unwrap_err().to_string();
        assert!(e.contains(reason), "{e}");
    }
    let free = Model::build(sample::goland(), ModelOptions::with_n(2));
    if let Ok(free) = free {
        let e = flutter_sweep(&free, &FlutterRequest::every(1.0, 1.0, 2.0, 1.0)).unwrap_err().to_string();
        assert!(e.contains("trim altitude"), "{e}");
    }
}

/// The Goland wing's quasi-steady flutter point against the number of shape functions per
/// displacement. These strips take the downwash at the quarter chord, as the paper's
/// model does (docs/model.md §6). The published quasi-steady strip results take it at the
/// three-quarter chord (64.3 m/s with apparent mass, 35.3 m/s without), so the speed found
/// here, about 90.9 m/s, is near neither of them. The unsteady option is the one to compare
/// with Goland's 137.2 m/s.
#[test]
fn the_goland_flutter_point_converges_with_the_number_of_shape_functions() {
    let mut rows = Vec::new();
    for n in [2, 3, 4, 6, 8, 10] {
        let a = flutter_sweep(&clamped(sample::goland(), n), &FlutterRequest::every(1.225, 40.0, 140.0, 5.0))
            .unwrap();
        let f = a.flutter().expect("flutter");
        rows.push((n, f.speed_m_s, f.frequency_rad_s));
    }
    println!("Goland wing, quasi-steady, ρ = 1.225: n, flutter speed m/s, frequency rad/s");
    for (n, v, w) in &rows {
        println!("  {n:>2}  {v:9.4}  {w:8.4}");
    }
    let [.., (_, v8, w8), (_, v10, w10)] = rows[..] else { unreachable!() };
    assert!((v10 / v8 - 1.0).abs() < 1e-3 && (w10 / w8 - 1.0).abs() < 1e-3, "{rows:?}");
    assert!((v10 - 90.9).abs() < 1.0, "{rows:?}");
}
