//! Self-checks of the independent Hermite finite-element reference (tests/support/hermite_fe.rs):
//! exact uniform-beam frequencies, six rigid modes of the free GTM, and mesh convergence.

mod support;
use support::hermite_fe::*;

use std::f64::consts::PI;

/// A single uniform clamped-free beam: L = 10 m, m = 100 kg/m, ix = 5, EI = 1e7, GJ = 1e6.
const UNIFORM_BEAM: &str = r#"{
  "components": [ {
    "name": "beam", "parent": null, "root": [0.0, 0.0, 0.0], "euler_deg": [0.0, 0.0, 0.0],
    "length": 10.0,
    "sections": [
      {"x": 0.0, "m": 100.0, "ix": 5.0, "iy": 0.0, "iz": 0.0, "EI": 1.0e7, "GJ": 1.0e6},
      {"x": 1.0, "m": 100.0, "ix": 5.0, "iy": 0.0, "iz": 0.0, "EI": 1.0e7, "GJ": 1.0e6}
    ]
  } ]
}"#;

/// Exact circular frequencies (rad/s) of the uniform beam: 4 bending, then 4 torsion.
fn uniform_exact() -> Vec<f64> {
    let (l, m, ix, ei, gj): (f64, f64, f64, f64, f64) = (10.0, 100.0, 5.0, 1.0e7, 1.0e6);
    let beta_l = [1.8751040687, 4.6940911330, 7.8547574382, 10.9955407349];
    let mut out: Vec<f64> = beta_l.iter().map(|b| b * b * (ei / (m * l.powi(4))).sqrt()).collect();
    out.extend((1..=4).map(|j| (2 * j - 1) as f64 * PI / (2.0 * l) * (gj / ix).sqrt()));
    out
}

/// Relative errors of the 8 exact frequencies against the nearest computed ones.
fn uniform_errors(elements: usize) -> Vec<f64> {
    let opts = FeOptions { elements_per_beam: elements, clamped: true };
    let omega: Vec<f64> =
        eigenvalues(UNIFORM_BEAM, &opts).expect("uniform beam").iter().map(|l| l.max(0.0).sqrt()).collect();
    uniform_exact()
        .iter()
        .map(|&w| {
            let near = omega.iter().copied().min_by(|a, b| (a - w).abs().total_cmp(&(b - w).abs()));
            (near.expect("some eigenvalue") - w).abs() / w
        })
        .collect()
}

#[test]
fn uniform_cantilever_converges_to_exact_modes() {
    let counts = [4, 8, 16, 32];
    let errors: Vec<Vec<f64>> = counts.iter().map(|&n| uniform_errors(n)).collect();
    println!("relative frequency errors (bending 1-4, torsion 1-4):");
    for (n, e) in counts.iter().zip(&errors) {
        let row: Vec<String> = e.iter().map(|v| format!("{v:9.2e}")).collect();
        println!("  {n:3} elements: {}", row.join(" "));
    }
    for pair in errors.windows(2) {
        for (coarse, fine) in pair[0].iter().zip(&pair[1]) {
            assert!(fine < coarse || *coarse < 1e-11, "error did not decrease: {coarse} -> {fine}");
        }
    }
    let finest = errors.last().expect("rows");
    assert!(finest.iter().all(|&e| e < 1e-4), "32 elements not within 1e-4: {finest:?}");
}

/// The notional GTM data set of the plant crate.
fn gtm_json() -> String {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/data/gtm_notional.json");
    std::fs::read_to_string(path).expect("read data/gtm_notional.json")
}

#[test]
fn gtm_free_has_exactly_six_rigid_modes() {
    let opts = FeOptions { elements_per_beam: 12, clamped: false };
    // The rigid DOFs come first and K vanishes on them, so L^-1 K L^-T has an exact zero
    // 6x6 block: the six zeros are structural; a seventh would mean a singular K_e.
    let lambda = eigenvalues(&gtm_json(), &opts).expect("GTM eigenvalues");
    let max = lambda.last().copied().expect("non-empty");
    let tol = 1e-10 * max;
    let zero = lambda.iter().filter(|l| l.abs() < tol).count();
    println!("lambda_max = {max:.3e}, first 8 = {:?}", &lambda[..8]);
    assert_eq!(zero, 6, "rigid-body eigenvalues: {:?}", &lambda[..8]);
    assert!(lambda[0] > -tol, "negative eigenvalue {}", lambda[0]);
}

#[test]
fn gtm_elastic_frequencies_converge() {
    let counts = [8, 16, 32];
    let json = gtm_json();
    let table: Vec<Vec<f64>> = counts
        .iter()
        .map(|&n| {
            let opts = FeOptions { elements_per_beam: n, clamped: false };
            let f = frequencies_hz(&json, &opts).expect("GTM frequencies");
            f[6..18].to_vec()
        })
        .collect();
    println!("GTM elastic frequencies (Hz), modes 7-18, by elements per beam:");
    println!("  mode {}", counts.map(|n| format!("{n:>12}")).join(""));
    for k in 0..12 {
        let row: String = table.iter().map(|t| format!("{:12.5}", t[k])).collect();
        println!("  {:4} {row}", k + 7);
    }
    for pair in table.windows(2) {
        for (k, (c, f)) in pair[0].iter().zip(&pair[1]).enumerate() {
            assert!(*f <= c * (1.0 + 1e-6), "mode {} rose with refinement: {c} -> {f}", k + 7);
        }
    }
    let (a, b) = (&table[table.len() - 2], &table[table.len() - 1]);
    // Reference Galerkin (n = 5) figures of docs/model.md section 11: the converged FE modes 7
    // (symmetric bending) and 8 (torsion) must lie at or below them, within 1 % and 5 %.
    for (k, galerkin, spread) in [(0, 6.960, 0.01), (1, 7.920, 0.05)] {
        assert!(
            b[k] <= galerkin && b[k] > galerkin * (1.0 - spread),
            "mode {} = {} Hz vs Galerkin {galerkin} Hz",
            k + 7,
            b[k]
        );
    }
    for k in 0..12 {
        let rel = (a[k] - b[k]).abs() / b[k];
        assert!(rel < 2e-3, "mode {} differs by {rel:.2e} between the finest meshes", k + 7);
    }
}

#[test]
fn gtm_frequencies_invariant_under_root_shift_and_side_swap() {
    let json = gtm_json();
    let opts = FeOptions { elements_per_beam: 6, clamped: false };
    let base = frequencies_hz(&json, &opts).expect("GTM frequencies");
    let mut data: serde_json::Value = serde_json::from_str(&json).expect("JSON");
    let comps = data["components"].as_array_mut().expect("components");
    for c in comps.iter_mut() {
        for (k, dv) in [0.7, -1.3, 2.1].iter().enumerate() {
            let v = c["root"][k].as_f64().expect("root");
            c["root"][k] = serde_json::json!(v + dv);
        }
    }
    comps.swap(1, 2); // right and left wing
    comps.swap(3, 4); // right and left stabilizer
    let moved = frequencies_hz(&data.to_string(), &opts).expect("moved GTM frequencies");
    for (a, b) in base[6..].iter().zip(&moved[6..]) {
        assert!((a - b).abs() <= 1e-9 * a, "frequency changed: {a} -> {b}");
    }
}
