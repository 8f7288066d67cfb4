//! Real-time factor of the production multi-rate integrator (elastic thread included) against
//! the single-rate RK4 reference at its stability limit, measured in the same run; the
//! real-time factor against the model order n = 1 … 12; and where a macro step's time goes on
//! each thread.
//! Run: `cargo bench -p plant --bench simulation`.

use std::time::Instant;

use plant::dynamics::{Controls, Environment};
use plant::integrate::{MultiRate, MultiRateOptions, Rk4, StepTimes, DEFAULT_ELASTIC_SUBSTEPS};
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

/// One multi-rate flight of the doublet: real-time factor, ω h of the sub-step, where the time
/// went.
fn multirate_run(model: &Model, substeps: usize) -> (f64, f64, StepTimes) {
    let t = trim_level_flight(model, &TrimRequest::default()).expect("trim");
    let env = Environment::default();
    let options = MultiRateOptions { elastic_substeps: substeps, ..MultiRateOptions::default() };
    let mut m = MultiRate::new(model, &t.state, &t.controls, &env, options).expect("integrator");
    let steps = (SIMULATED_S * 1000.0) as usize;
    let start = Instant::now();
    for k in 0..steps {
        m.step(model, &doublet(&t.controls, k as f64 * 1e-3), &env).expect("step");
    }
    (SIMULATED_S / start.elapsed().as_secs_f64(), m.stiffest_omega_h().1, m.step_times())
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

fn gtm(n: usize) -> Model {
    Model::build(sample::gtm().expect("data"), ModelOptions::with_n(n)).expect("model")
}

fn main() {
    let full = gtm(5);
    let reduced = full.reduced(2).expect("reduced");
    let r = DEFAULT_ELASTIC_SUBSTEPS;
    println!("real-time factor, {SIMULATED_S} s of an elevator doublet from trim (2 cores, 1 kHz, r = {r})");
    println!("five rounds, each the multi-rate run then RK4 (the same machine state); medians, and the ratio's spread");
    println!(
        "{:<16} {:>14} {:>10} {:>15} {:>10} {:>22}",
        "model", "multirate RTF", "omega*h", "RK4 step [ms]", "RK4 RTF", "ratio median (range)"
    );
    for (name, model) in [("full n = 5", &full), ("reduced m = 2", &reduced)] {
        let omega_h = multirate_run(model, r).1;
        let h = stable_rk4_step(model);
        let rounds: Vec<(f64, f64)> =
            (0..5).map(|_| (multirate_run(model, r).0, rk4_rtf(model, h))).collect();
        let median = |mut v: Vec<f64>| {
            v.sort_by(f64::total_cmp);
            v[v.len() / 2]
        };
        let ratios: Vec<f64> = rounds.iter().map(|(m, k)| m / k).collect();
        let (low, high) = (
            ratios.iter().cloned().fold(f64::INFINITY, f64::min),
            ratios.iter().cloned().fold(0.0, f64::max),
        );
        println!(
            "{name:<16} {:>14.1} {omega_h:>10.2} {:>15.4} {:>10.2} {:>9.0}x ({low:.0}–{high:.0})",
            median(rounds.iter().map(|r| r.0).collect()),
            h * 1e3,
            median(rounds.iter().map(|r| r.1).collect()),
            median(ratios.clone())
        );
    }
    println!(
        "\nmulti-rate real-time factor against the model order (1 kHz), r = 1 and r = 4 sub-steps in use"
    );
    println!(
        "{:>3} {:>5} {:>14} {:>10} {:>10} {:>10}",
        "n", "N", "stiffest [Hz]", "omega*H", "RTF r=1", "RTF r=4"
    );
    for n in 1..=12 {
        let model = gtm(n);
        let stiffest = vacuum_modes(&model).expect("modes").frequencies_hz().last().copied().unwrap_or(0.0);
        let (one, omega_h, _) = multirate_run(&model, 1);
        let (four, _, _) = multirate_run(&model, 4);
        println!("{n:>3} {:>5} {stiffest:>14.1} {omega_h:>10.2} {one:>10.1} {four:>10.1}", model.n_dof());
    }
    println!("\nwhere a macro step's time goes, us per step (median run of three)");
    println!(
        "{:>3} {:>3} {:>8} | {:>13} {:>10} {:>12} | {:>12} {:>12}",
        "n", "r", "step", "force balance", "other", "waiting", "propagation", "waiting"
    );
    println!("{:>16} | {:^37} | {:^25}", "", "main thread", "elastic thread");
    for n in [5, 12] {
        let model = gtm(n);
        for r in [1, 4] {
            let mut runs: Vec<(f64, f64, StepTimes)> = (0..3).map(|_| multirate_run(&model, r)).collect();
            runs.sort_by(|a, b| a.0.total_cmp(&b.0));
            let [balance, other, waiting, propagation, idle, _] = runs[1].2.per_step_us();
            println!(
                "{n:>3} {r:>3} {:>8.1} | {balance:>13.1} {other:>10.1} {waiting:>12.1} | {propagation:>12.1} {idle:>12.1}",
                1e3 / runs[1].0
            );
        }
    }
}
