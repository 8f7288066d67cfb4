//! `sim::Flight`, the one flight `gtm sim`, the plant process and the FMU step: what it
//! reports between two steps is what the equations of motion say of its state.

use std::path::Path;

use plant::dynamics::{flight_data, Scratch};
use plant::integrate::Handoff;
use plant::sim::scenario::Scenario;
use plant::sim::{prepare, Flight, Integration, Prepared};

/// One second of an elevator step on the n = 3 GTM, with `integrator` TOML.
fn elevator_step(integrator: &str) -> Prepared {
    let text = format!(
        "duration_s = 1.0\n[model]\nn = 3\n[output]\nplots = false\n{integrator}\n\
         [[input]]\ncontrol = \"elevator\"\nshape = \"step\"\nstart_s = 0.1\namplitude = 0.01\n"
    );
    prepare(Scenario::from_toml_str(&text, "t").unwrap(), "t", Path::new(".")).unwrap()
}

/// The largest |n_z − n_z of a force balance| over the flight, and whether the air data
/// of the state (airspeed, α, β, Mach) were equal to the bit.
fn load_factor_error(p: &Prepared, integration: Integration) -> (f64, bool) {
    let mut flight = Flight::new(p, integration).unwrap();
    let mut scratch = Scratch::new(&p.model);
    let (mut worst, mut air_equal) = (0.0_f64, true);
    let steps = (p.scenario.duration_s / flight.macro_step()).round() as u64;
    for _ in 0..steps {
        flight.apply(flight.open_loop_controls());
        flight.advance().unwrap();
        let shown = flight.flight_data().unwrap();
        let env = flight.environment();
        let balance =
            flight_data(&p.model, flight.state(), &flight.applied(), &env, flight.time(), &mut scratch);
        let balance = balance.unwrap();
        worst = worst.max((shown.load_factor - balance.load_factor).abs());
        air_equal &= (shown.airspeed_m_s, shown.alpha_rad, shown.beta_rad, shown.mach)
            == (balance.airspeed_m_s, balance.alpha_rad, balance.beta_rad, balance.mach);
    }
    assert!(!flight.diverged());
    (worst, air_equal)
}

#[test]
fn the_production_flight_shows_the_load_factor_of_its_applied_force() {
    // The multi-rate integrator's applied force differs from the end-of-step force balance by
    // O(H²) of the weight (docs/model.md §15); the reference integrators evaluate the balance.
    let p = elevator_step("");
    let production = Integration::Production { handoff: Handoff::THROUGHPUT, elastic_core: None };
    let (error, air_equal) = load_factor_error(&p, production);
    println!("multirate: worst load-factor difference from a force balance {error:.3e} g");
    assert!(air_equal);
    assert!(error > 0.0 && error < 1e-4, "{error}");
    let rk4 = elevator_step("[integrator]\nkind = \"rk4\"");
    let (error, air_equal) = load_factor_error(&rk4, Integration::AsScenario);
    assert!(air_equal);
    assert_eq!(error, 0.0);
}

#[test]
fn a_flight_reports_its_integrator_and_steps() {
    let p = elevator_step("[integrator]\nkind = \"rk4\"\nrk4_step_s = 0.00025");
    let mut flight = Flight::new(&p, Integration::AsScenario).unwrap();
    assert_eq!((flight.integrator_name(), flight.inner_steps()), ("rk4", 4));
    assert!(flight.multirate().is_none());
    let (macro_h, inner_h) = flight.omega_h();
    assert!((macro_h / inner_h - 4.0).abs() < 1e-12);
    for _ in 0..10 {
        flight.apply(flight.open_loop_controls());
        flight.advance().unwrap();
    }
    assert_eq!(flight.steps(), 10);
    assert!((flight.time() - 0.01).abs() < 1e-15);
    // The production integration ignores the scenario's kind.
    let production = Integration::Production { handoff: Handoff::PACED, elastic_core: None };
    let flight = Flight::new(&p, production).unwrap();
    assert_eq!(flight.integrator_name(), "multirate");
    assert!(flight.multirate().is_some_and(|m| m.elastic_substeps() == flight.inner_steps()));
}
