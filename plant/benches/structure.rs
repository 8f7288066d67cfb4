//! Cost of the structural model against its order n (issue: plant core).
//!
//! For n = 1 … 12 it prints the time to build the model, to evaluate M(q_e) once from the
//! precomputed parts (against the direct sum over mass points, measured in the same run, as
//! the baseline) and to solve the vacuum modes. Run: `cargo bench -p plant --bench structure`.

use std::hint::black_box;
use std::time::Duration;

mod support;
use support::median_time;

use nalgebra::{DMatrix, DVector};
use plant::modal::vacuum_modes;
use plant::structure::mass::MassTerms;
use plant::{sample, Model, ModelOptions};

fn micros(d: Duration) -> f64 {
    d.as_secs_f64() * 1e6
}

fn main() {
    let data = sample::gtm().expect("shipped data");
    let budget = Duration::from_millis(300);
    println!("structural model of the notional GTM (median wall times)");
    println!(
        "{:>3} {:>5} {:>7} {:>12} {:>12} {:>14} {:>8} {:>12}",
        "n", "N", "points", "build [ms]", "M(q) [us]", "M direct [us]", "ratio", "modes [ms]"
    );
    for n in 1..=12 {
        let options = ModelOptions::with_n(n);
        let build = median_time(budget, || {
            black_box(Model::build(data.clone(), options).expect("builds"));
        });
        let model = Model::build(data.clone(), options).expect("builds");
        let q = DVector::from_fn(model.n_e(), |i, _| 1e-2 * ((i as f64) * 0.37).sin());
        let velocity = DVector::from_fn(model.n_dof(), |i, _| ((i as f64) * 0.11).cos());
        let mut m = DMatrix::zeros(model.n_dof(), model.n_dof());
        let mut terms = MassTerms::new(model.n_e());
        let q_dot = DVector::zeros(model.n_e());
        let eval = median_time(budget, || {
            model.structure.mass.terms_into(black_box(&q), &q_dot, &mut terms);
            model.structure.mass.assemble_into(&terms, &mut m);
        });
        let direct = median_time(budget, || {
            black_box(model.structure.mass_points.kinetic_terms_direct(black_box(&q), &velocity));
        });
        let modes = median_time(budget, || {
            black_box(vacuum_modes(&model).expect("modes"));
        });
        println!(
            "{n:>3} {:>5} {:>7} {:>12.2} {:>12.2} {:>14.1} {:>7.0}x {:>12.2}",
            model.n_dof(),
            model.structure.mass_points.len(),
            micros(build) / 1e3,
            micros(eval),
            micros(direct),
            direct.as_secs_f64() / eval.as_secs_f64(),
            micros(modes) / 1e3
        );
    }
}
