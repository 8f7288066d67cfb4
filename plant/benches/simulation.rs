//! Real-time factor of the production multi-rate integrator (elastic thread included) against
//! the single-rate RK4 reference at its stability limit, measured in the same run; and the
//! real-time factor against the model order n = 1 … 12.
//! Run: `cargo bench -p plant --bench simulation`.

use std::time::Instant;

use plant::dynamics::{Controls, Environment};
use plant::integrate::{MultiRate, MultiRateOptions, Rk4};
use plant::modal::vacuum_modes;
use plant::trim::{trim_level_flight, TrimRequest};
use plant::{sample, Model, ModelOptions};

/// Simulated seconds per measurement.
const SIMULATED_S: f64 = 2.0;

fn doublet(trim: &Controls, t: f64) -> Controls {
    let offset = if (0.5..1.0).contains(&t) {
        0.0087
    } else if (1.0..1.5).contains(&t) {
        -0.0087
    } else {
        0.0
    };
    Controls { elevator_rad: trim.elevator_rad + offset, ..*trim }
}

/// Median and best real-time factor of three runs (this VM's timing noise is large).
fn spread(mut runs: Vec<f64>) -> (f64, f64) {
    runs.sort_by(f64::total_cmp);
    (runs[runs.len() / 2], runs[runs.len() - 1])
}

fn multirate_rtf(model: &Model) -> (f64, f64) {
    let t = trim_level_flight(model, &TrimRequest::default()).expect("trim");
    let env = Environment::default();
    let mut m =
        MultiRate::new(model, &t.state, &t.controls, &env, MultiRateOptions::default()).expect("integrator");
    let steps = (SIMULATED_S * 1000.0) as usize;
    let start = Instant::now();
    for k in 0..steps {
        m.step(model, &doublet(&t.controls, k as f64 * 1e-3), &env).expect("step");
    }
    (SIMULATED_S / start.elapsed().as_secs_f64(), m.stiffest_omega_h().1)
}

fn rk4_rtf(model: &Model, h: f64) -> f64 {
    let t = trim_level_flight(model, &TrimRequest::default()).expect("trim");
    let env = Environment::default();
    let mut rk4 = Rk4::new(model);
    let mut x = t.state.clone();
    let steps = (SIMULATED_S / h).round() as usize;
    let start = Instant::now();
    for k in 0..steps {
        let time = k as f64 * h;
        rk4.step(model, &mut x, &doublet(&t.controls, time), &env, time, h).expect("step");
    }
    SIMULATED_S / start.elapsed().as_secs_f64()
}

/// The largest RK4 step that stays inside the stability limit ω h < 2.8, on the 1 kHz grid.
fn stable_rk4_step(model: &Model) -> f64 {
    let omega = vacuum_modes(model).expect("modes").omega_squared.last().copied().unwrap_or(1.0).sqrt();
    let per_ms = (omega * 1e-3 / 2.8).ceil().max(1.0);
    1e-3 / per_ms
}

fn main() {
    let data = sample::gtm().expect("data");
    let full = Model::build(data.clone(), ModelOptions::with_n(5)).expect("model");
    let reduced = full.reduced(2).expect("reduced");
    println!("real-time factor, {SIMULATED_S} s of an elevator doublet from trim (2 cores)");
    println!("median (best) of three runs");
    println!(
        "{:<16} {:>20} {:>10} {:>15} {:>16} {:>8}",
        "model", "multirate RTF", "omega*h", "RK4 step [ms]", "RK4 RTF", "ratio"
    );
    for (name, model) in [("full n = 5", &full), ("reduced m = 2", &reduced)] {
        let omega_h = multirate_rtf(model).1;
        let (rtf, best) = spread((0..3).map(|_| multirate_rtf(model).0).collect());
        let h = stable_rk4_step(model);
        let (reference, reference_best) = spread((0..3).map(|_| rk4_rtf(model, h)).collect());
        println!(
            "{name:<16} {rtf:>12.1} ({best:>5.1}) {omega_h:>10.2} {:>15.4} {reference:>8.2} ({reference_best:>5.2}) {:>7.0}x",
            h * 1e3,
            rtf / reference
        );
    }
    println!("\nmulti-rate real-time factor against the model order (1 kHz, r = 4)");
    println!("{:>3} {:>5} {:>14} {:>10} {:>10}", "n", "N", "stiffest [Hz]", "omega*h", "RTF");
    for n in 1..=12 {
        let model = Model::build(data.clone(), ModelOptions::with_n(n)).expect("model");
        let stiffest = vacuum_modes(&model).expect("modes").frequencies_hz().last().copied().unwrap_or(0.0);
        let (rtf, omega_h) = multirate_rtf(&model);
        println!("{n:>3} {:>5} {stiffest:>14.1} {omega_h:>10.2} {rtf:>10.1}", model.n_dof());
    }
}
