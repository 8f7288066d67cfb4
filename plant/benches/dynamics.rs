//! Cost of the dynamics: one right-hand side (full n = 5 and reduced m = 2), a trim and a
//! linearization, with the reduced/full ratio and the linearization's cost in right-hand sides
//! measured in the same run. Run: `cargo bench -p plant --bench dynamics`.

use std::hint::black_box;
use std::time::Duration;

mod support;
use support::median_time;

use nalgebra::DVector;
use plant::dynamics::{rhs, Environment, Scratch};
use plant::linear::linearize;
use plant::trim::{trim_level_flight, TrimRequest};
use plant::{sample, Model, ModelOptions};

struct Costs {
    rhs: Duration,
    trim: Duration,
    linearize: Duration,
}

fn measure(model: &Model) -> Costs {
    let budget = Duration::from_millis(500);
    let request = TrimRequest::default();
    let t = trim_level_flight(model, &request).expect("trim");
    let env = Environment::default();
    let mut scratch = Scratch::new(model);
    let mut x_dot = DVector::zeros(t.state.len());
    let rhs_time = median_time(budget, || {
        rhs(model, black_box(&t.state), &t.controls, &env, 0.0, &mut scratch, &mut x_dot).expect("rhs");
    });
    let trim_time = median_time(budget, || {
        black_box(trim_level_flight(model, &request).expect("trim"));
    });
    let lin_time = median_time(budget, || {
        black_box(linearize(model, &t.state, &t.controls, &env, 1e-6).expect("linearize"));
    });
    Costs { rhs: rhs_time, trim: trim_time, linearize: lin_time }
}

fn main() {
    let full = Model::build(sample::gtm().expect("data"), ModelOptions::with_n(5)).expect("model");
    let reduced = full.reduced(2).expect("reduced");
    println!("dynamics of the notional GTM (median wall times)");
    println!(
        "{:<22} {:>6} {:>7} {:>10} {:>10} {:>14} {:>10}",
        "model", "N", "strips", "rhs [us]", "trim [ms]", "linearize [ms]", "lin/rhs"
    );
    let mut results = Vec::new();
    for (name, model) in [("full n = 5", &full), ("reduced m = 2", &reduced)] {
        let c = measure(model);
        println!(
            "{name:<22} {:>6} {:>7} {:>10.2} {:>10.3} {:>14.3} {:>10.0}",
            model.n_dof(),
            model.aero.len(),
            c.rhs.as_secs_f64() * 1e6,
            c.trim.as_secs_f64() * 1e3,
            c.linearize.as_secs_f64() * 1e3,
            c.linearize.as_secs_f64() / c.rhs.as_secs_f64()
        );
        results.push(c);
    }
    println!(
        "full/reduced: rhs {:.1}x, trim {:.1}x, linearize {:.1}x",
        results[0].rhs.as_secs_f64() / results[1].rhs.as_secs_f64(),
        results[0].trim.as_secs_f64() / results[1].trim.as_secs_f64(),
        results[0].linearize.as_secs_f64() / results[1].linearize.as_secs_f64()
    );
}
