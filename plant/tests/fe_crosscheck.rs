//! The Galerkin model against an independent discretization of the same data
//! (tests/support/hermite_fe.rs: cubic Hermite bending and quadratic Lagrange torsion
//! elements, sharing no code with the plant library). docs/model.md §12, Galerkin convergence.
//!
//! Measured on the notional GTM (32 elements per beam, converged to ~1e-5): at n = 12 the
//! bending-dominated modes among the first ten elastic ones are within 1 %, the
//! fuselage-torsion-dominated ones (modes 8, 10, 13, 14) 1.05–1.70 % high: smooth global
//! shaft functions cannot represent the kinks that the wing and tail roots put into the
//! fuselage's twist, so the Galerkin error falls only like 1/n there. The bound asserted
//! at n = 12 is therefore 2 %, with the gap required to shrink with n.

mod support;

use plant::modal::vacuum_modes;
use plant::structure::shape::MAX_SHAPE_FUNCTIONS;
use plant::{sample, Model, ModelOptions};
use support::hermite_fe::{frequencies_hz, FeOptions};

/// Elastic modes compared (modes 7 … 16).
const COMPARED: usize = 10;
/// Elements per beam of the reference: converged to about 1e-5 relative on these modes.
const REFERENCE_ELEMENTS: usize = 32;

fn reference_elastic_hz() -> Vec<f64> {
    let options = FeOptions { elements_per_beam: REFERENCE_ELEMENTS, clamped: false };
    let f = frequencies_hz(plant::data::GTM_NOTIONAL_JSON, &options).expect("reference FE");
    f[6..6 + COMPARED].to_vec()
}

fn galerkin_elastic_hz(n: usize) -> Vec<f64> {
    let model = Model::build(sample::gtm().unwrap(), ModelOptions::with_n(n)).unwrap();
    vacuum_modes(&model).unwrap().frequencies_hz()[6..6 + COMPARED].to_vec()
}

#[test]
fn galerkin_converges_to_the_finite_element_reference() {
    let reference = reference_elastic_hz();
    let gaps: Vec<Vec<f64>> = (1..=MAX_SHAPE_FUNCTIONS)
        .map(|n| galerkin_elastic_hz(n).iter().zip(&reference).map(|(g, r)| g / r - 1.0).collect())
        .collect();
    println!(
        "relative gap Galerkin/FE − 1 of elastic modes 7–16 (FE: {REFERENCE_ELEMENTS} elements per beam)"
    );
    println!("  FE Hz  {}", reference.iter().map(|f| format!("{f:8.4}")).collect::<String>());
    for (n, row) in gaps.iter().enumerate() {
        println!(
            "  n={:<2}   {}",
            n + 1,
            row.iter().map(|g| format!("{:7.3}%", 100.0 * g)).collect::<String>()
        );
    }
    for (n, row) in gaps.iter().enumerate() {
        for (k, gap) in row.iter().enumerate() {
            // Rayleigh–Ritz: the Galerkin frequencies bound the (converged) reference from above.
            assert!(*gap > -1e-4, "n={} mode {}: Galerkin below the reference by {gap:e}", n + 1, k + 7);
        }
    }
    for (n, pair) in gaps.windows(2).enumerate() {
        for (k, (coarse, fine)) in pair[0].iter().zip(&pair[1]).enumerate() {
            assert!(fine <= &(coarse + 1e-9), "gap of mode {} grew from n={} to n={}", k + 7, n + 1, n + 2);
        }
    }
    let worst = |row: &Vec<f64>| row.iter().cloned().fold(0.0, f64::max);
    let (at5, at12) = (worst(&gaps[4]), worst(&gaps[MAX_SHAPE_FUNCTIONS - 1]));
    assert!(at12 < 0.02, "n=12: worst gap {:.3} % of the first ten elastic modes", 100.0 * at12);
    assert!(at12 < 0.5 * at5, "the worst gap must at least halve from n=5 ({at5}) to n=12 ({at12})");
    let bending_dominated = [0, 2, 4, 5, 8, 9]; // modes 7, 9, 11, 12, 15, 16
    for k in bending_dominated {
        let gap = gaps[MAX_SHAPE_FUNCTIONS - 1][k];
        assert!(gap < 0.01, "n=12: bending-dominated mode {} is {:.3} % high", k + 7, 100.0 * gap);
    }
}

#[test]
fn uniform_beam_agrees_with_the_reference() {
    let beam = sample::UniformBeam::default();
    let options = ModelOptions { support: plant::Support::Clamped, ..ModelOptions::with_n(6) };
    let model = Model::build(sample::uniform_beam(&beam), options).unwrap();
    let galerkin = vacuum_modes(&model).unwrap().frequencies_hz();
    let json = r#"{"components": [{"name": "beam", "parent": null, "root": [0, 0, 0],
        "euler_deg": [0, 0, 0], "length": 10.0, "sections": [
        {"x": 0.0, "m": 100.0, "ix": 5.0, "iy": 0.0, "iz": 0.0, "EI": 1.0e7, "GJ": 1.0e6},
        {"x": 1.0, "m": 100.0, "ix": 5.0, "iy": 0.0, "iz": 0.0, "EI": 1.0e7, "GJ": 1.0e6}]}]}"#;
    let fe = frequencies_hz(json, &FeOptions { elements_per_beam: 32, clamped: true }).unwrap();
    for k in 0..6 {
        assert!((galerkin[k] / fe[k] - 1.0).abs() < 1e-4, "mode {k}: {} vs {}", galerkin[k], fe[k]);
    }
}

/// The Goland wing's centre of mass, 0.1 c aft of its elastic axis, couples bending and
/// torsion through the mass matrix: the Galerkin model agrees with the reference, and the
/// coupling moves the frequencies (a model that dropped the offset would disagree).
#[test]
fn goland_wing_with_its_offset_centre_of_mass_agrees_with_the_reference() {
    let options = ModelOptions { support: plant::Support::Clamped, ..ModelOptions::with_n(8) };
    let rad_s = |hz: Vec<f64>| hz.iter().map(|f| f * std::f64::consts::TAU).collect::<Vec<f64>>();
    let galerkin =
        rad_s(vacuum_modes(&Model::build(sample::goland(), options).unwrap()).unwrap().frequencies_hz());
    let fe_options = FeOptions { elements_per_beam: 32, clamped: true };
    let fe = rad_s(frequencies_hz(sample::GOLAND_JSON, &fe_options).unwrap());
    let on_axis = sample::GOLAND_JSON.replace("\"cg_aft_of_ea\": 0.10", "\"cg_aft_of_ea\": 0.0");
    let uncoupled = rad_s(frequencies_hz(&on_axis, &fe_options).unwrap());
    println!("Goland wing, rad/s:  Galerkin n=8 {:.2?}", &galerkin[..4]);
    println!("                     FE (32 elements) {:.2?}", &fe[..4]);
    println!("     centre of mass on the axis (FE) {:.2?}", &uncoupled[..4]);
    for k in 0..4 {
        assert!((galerkin[k] / fe[k] - 1.0).abs() < 1e-3, "mode {k}: {} vs {}", galerkin[k], fe[k]);
    }
    // The first torsion mode (the second) moves by more than 5 % with the offset.
    assert!((fe[1] / uncoupled[1] - 1.0).abs() > 0.05, "{} vs {}", fe[1], uncoupled[1]);
}
