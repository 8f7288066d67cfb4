//! Checks of the reference model and the adaptive laws, in-process on the linear design
//! model (the cross-process flights of the full flexible aircraft are in tests/adaptive.rs).

mod common;

use std::sync::OnceLock;

use controller::adaptive::{AdaptiveDesign, FlightLaw};
use controller::baseline::{index, Measurement, AUGMENTED};
use controller::margins::{fly_linear, time_delay_margin, LinearTrial};
use controller::{BaselineDesign, BaselineWeights};
use nalgebra::{Complex, DMatrix};
use plant::linear::eigenvalues;
use schemas::config::{AdaptiveConfig, Law};

fn design() -> &'static BaselineDesign {
    static DESIGN: OnceLock<BaselineDesign> = OnceLock::new();
    DESIGN.get_or_init(|| {
        let data = plant::data::AircraftData::from_file_or_gtm(None).expect("embedded data");
        BaselineDesign::from_data(data, 5, 2, 0.8, 9144.0, 1e-3, BaselineWeights::default()).expect("design")
    })
}

fn trial(elevator: f64) -> LinearTrial {
    LinearTrial { effectiveness: [1.0, 1.0, elevator, 1.0], ..LinearTrial::default() }
}

#[test]
fn the_reference_model_is_the_baseline_closed_loop_on_the_design_model() {
    // Flown on the design model itself, the baseline follows its reference model to within
    // the second-order gravity terms of a 2° climb the model's forcing carries and the lag of
    // the structural filter, which is outside the design.
    let r = fly_linear(design(), Law::Baseline, &AdaptiveConfig::default(), &trial(1.0)).unwrap();
    println!(
        "baseline on the design model: ISE against the setpoint {:.3e}, against the model {:.3e}",
        r.pitch_ise, r.pitch_model_ise
    );
    assert!(!r.unstable);
    assert!(r.pitch_model_ise < 1e-3 * r.pitch_ise, "{r:?}");
}

#[test]
fn the_continuous_closed_loop_matches_the_discrete_one_in_the_rigid_body_band() {
    let d = design();
    let a = AdaptiveDesign::new(d, &AdaptiveConfig::default(), Law::Ocm).unwrap();
    let continuous = eigenvalues(&a.a_m).unwrap();
    let phi_cl = DMatrix::from_fn(AUGMENTED, AUGMENTED, |i, j| d.closed_loop.phi_cl[(i, j)]);
    let discrete: Vec<Complex<f64>> = eigenvalues(&phi_cl)
        .unwrap()
        .iter()
        .map(|e| Complex::new(e.value.norm().ln(), e.value.arg()) / d.dt_s)
        .collect();
    let band = 2.0 * std::f64::consts::PI * 3.0;
    let mut worst: f64 = 0.0;
    for l in discrete.iter().filter(|l| l.norm() < band) {
        let nearest = continuous.iter().map(|e| (e.value - l).norm()).fold(f64::INFINITY, f64::min);
        worst = worst.max(nearest / l.norm().max(0.05));
    }
    println!("largest relative distance of a rigid-body eigenvalue: {worst:.2e}");
    assert!(worst < 0.02, "A_m differs from ln(Φ_cl)/Δt by {worst}");
    assert!(continuous.iter().all(|e| e.value.re < 0.0), "A_m is not Hurwitz");
}

#[test]
fn the_optimal_control_modification_is_a_damping() {
    // sym(Bᵀ P A_m⁻¹ B) = −½ Bᵀ A_m⁻ᵀ A_m⁻¹ B < 0 (P from A_mᵀ P + P A_m = −I).
    let a = AdaptiveDesign::new(design(), &AdaptiveConfig::default(), Law::Ocm).unwrap();
    let sym = (a.m + a.m.transpose()) * 0.5;
    let largest = sym.symmetric_eigenvalues().max();
    println!("largest eigenvalue of sym(BᵀPA_m⁻¹B): {largest:.3e}");
    assert!(largest < 0.0);
}

#[test]
fn lyapunov_solution_satisfies_its_equation() {
    let a = DMatrix::from_row_slice(3, 3, &[-1.0, 2.0, 0.0, -0.5, -3.0, 1.0, 0.0, 0.2, -0.1]);
    let q = DMatrix::from_row_slice(3, 3, &[2.0, 0.5, 0.0, 0.5, 1.0, 0.0, 0.0, 0.0, 3.0]);
    let p = controller::lqr::lyap(&a, &q).unwrap();
    let residual = (a.transpose() * &p + &p * &a + &q).amax();
    assert!(residual < 1e-12, "residual {residual}");
    assert!(p.clone().symmetric_eigen().eigenvalues.min() > 0.0, "P not positive definite");
}

#[test]
fn ocm_recovers_most_of_the_halved_elevator_and_keeps_its_parameters_bounded() {
    let config = AdaptiveConfig::default();
    let base = fly_linear(design(), Law::Baseline, &config, &trial(0.5)).unwrap();
    let ocm = fly_linear(design(), Law::Ocm, &config, &trial(0.5)).unwrap();
    println!(
        "elevator halved, design model: against the model, baseline {:.3e}, OCM {:.3e}, ‖Θ‖ {:.3}",
        base.pitch_model_ise, ocm.pitch_model_ise, ocm.parameter_norm
    );
    assert!(!ocm.unstable);
    assert!(ocm.pitch_model_ise < 0.6 * base.pitch_model_ise);
    assert!(ocm.parameter_norm > 0.0 && ocm.parameter_norm <= 2.0 * config.theta_max + 1e-12);
}

#[test]
fn the_projection_holds_every_column_within_its_bound() {
    let config = AdaptiveConfig { gamma: 50.0, nu: 0.0, theta_max: 0.1, ..AdaptiveConfig::default() };
    let mut law = FlightLaw::new(design().clone(), Law::Mrac, &config).unwrap();
    let d = design();
    let trim = d.trim_setpoint();
    let mut m = Measurement::from_design_state(&d.x_trim, 0.0);
    law.reset_from_with(&m, &trim, &d.u_trim).unwrap();
    for k in 0..3000 {
        // A fixed error the law cannot remove: θ held 2° below the setpoint.
        m.time_s = k as f64 * d.dt_s;
        m.euler_rad[1] = trim.theta_rad - 2f64.to_radians();
        law.command(&m, &trim).unwrap();
        for column in law.adaptation().unwrap().parameters().column_iter() {
            assert!(column.norm() <= 0.1 + 1e-12, "column norm {}", column.norm());
        }
    }
    assert!(law.parameter_norm() > 0.09, "Θ did not adapt: {}", law.parameter_norm());
}

#[test]
fn every_law_starts_bumpless_and_commands_without_allocating() {
    let d = design();
    let mut x = d.x_trim;
    x[index::THETA] += 0.01;
    x[index::Q] += 0.002;
    let m = Measurement::from_design_state(&x, 0.0);
    let last = plant::dynamics::Controls::from_array([20_000.0, 0.001, 0.03, -0.002]);
    for law in Law::ALL {
        let mut flight = FlightLaw::new(d.clone(), law, &AdaptiveConfig::default()).unwrap();
        let sp = flight.reset_from(&m, &last).unwrap();
        let first = flight.command(&m, &sp).unwrap().to_array();
        for (a, b) in first.iter().zip(last.to_array()) {
            assert!(
                (a - b).abs() <= 1e-9 * b.abs().max(1.0),
                "{law:?}: first command {first:?} against {last:?}"
            );
        }
        let before = common::allocations();
        for k in 0..100 {
            let mut m = m;
            m.time_s = k as f64 * d.dt_s;
            flight.command(&m, &sp).unwrap();
        }
        assert_eq!(common::allocations() - before, 0, "{law:?} allocated in command()");
    }
}

#[test]
fn plain_mrac_loses_its_delay_margin_as_gamma_grows_and_ocm_keeps_one() {
    let d = design();
    let config = |gamma: f64, nu: f64| AdaptiveConfig { gamma, nu, ..AdaptiveConfig::default() };
    let t = trial(0.5);
    let mrac_low = time_delay_margin(d, Law::Mrac, &config(0.25, 0.0), &t, 0.4).unwrap();
    let mrac_high = time_delay_margin(d, Law::Mrac, &config(16.0, 0.0), &t, 0.4).unwrap();
    let ocm_high = time_delay_margin(d, Law::Ocm, &config(16.0, 2.0), &t, 0.4).unwrap();
    println!("time-delay margins: MRAC Γ 0.25 {mrac_low:.3} s, Γ 16 {mrac_high:.3} s; OCM ν 2, Γ 16 {ocm_high:.3} s");
    assert!(mrac_high < 0.5 * mrac_low);
    assert!(ocm_high > 0.1, "OCM's margin at Γ = 16 is {ocm_high} s");
}

#[test]
fn bad_adaptive_parameters_are_refused_with_their_field() {
    for (config, field) in [
        (AdaptiveConfig { gamma: -1.0, ..AdaptiveConfig::default() }, "controller.adaptive.gamma"),
        (AdaptiveConfig { nu: f64::NAN, ..AdaptiveConfig::default() }, "controller.adaptive.nu"),
        (AdaptiveConfig { theta_max: 0.0, ..AdaptiveConfig::default() }, "controller.adaptive.theta_max"),
        (
            AdaptiveConfig { filter_hz: f64::INFINITY, ..AdaptiveConfig::default() },
            "controller.adaptive.filter_hz",
        ),
    ] {
        let e = AdaptiveDesign::new(design(), &config, Law::Ocm).unwrap_err().to_string();
        assert!(e.contains(field), "{e}");
    }
}
