//! Structural checks of docs/model.md §12 with explicit tolerances: analytic beam and shaft
//! frequencies, rigid-body modes, mass properties against an independent sum, invariances,
//! Galerkin convergence, the calibrated Fig. 3 frequencies, and the mass-matrix algebra.

mod support;
use support::pseudo_random;

use nalgebra::{DMatrix, DVector, Matrix3, Vector3};
use plant::data::AircraftData;
use plant::frames::direction_cosines;
use plant::modal::{describe_modes, vacuum_modes, Symmetry, VacuumModes};
use plant::sample::{self, UniformBeam};
use plant::structure::mass::MassTerms;
use plant::structure::quadrature::QuadratureOptions;
use plant::structure::shape::{clamped_free_root, MAX_SHAPE_FUNCTIONS};
use plant::{Model, ModelOptions, Support};

fn gtm_model(n: usize) -> Model {
    Model::build(sample::gtm().expect("shipped data"), ModelOptions::with_n(n)).expect("GTM builds")
}

fn modes_of(model: &Model) -> VacuumModes {
    vacuum_modes(model).expect("modes")
}

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs()
}

/// Independent roots of cos z cosh z = −1 by bisection (the library uses Newton).
fn beam_root_by_bisection(j: usize) -> f64 {
    let f = |z: f64| z.cos() * z.cosh() + 1.0;
    let centre = (2 * j - 1) as f64 * std::f64::consts::FRAC_PI_2;
    let (mut lo, mut hi) = (centre - 0.4, centre + 0.4);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if f(lo) * f(mid) <= 0.0 {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    0.5 * (lo + hi)
}

#[test]
fn tabulated_roots_agree_with_bisection() {
    for j in 1..=MAX_SHAPE_FUNCTIONS {
        assert!(rel(clamped_free_root(j), beam_root_by_bisection(j)) < 1e-14, "j={j}");
    }
}

#[test]
fn uniform_clamped_beam_and_shaft_frequencies_are_analytic_to_1e_9() {
    let beam = UniformBeam::default();
    for n in 1..=MAX_SHAPE_FUNCTIONS {
        let options = ModelOptions { support: Support::Clamped, ..ModelOptions::with_n(n) };
        let model = Model::build(sample::uniform_beam(&beam), options).expect("beam builds");
        let mut computed: Vec<f64> = modes_of(&model).omega_squared.iter().map(|w2| w2.sqrt()).collect();
        let mut analytic: Vec<f64> = (1..=n)
            .map(|j| beam.bending_omega(beam_root_by_bisection(j)))
            .chain((1..=n).map(|j| beam.torsion_omega(j)))
            .collect();
        computed.sort_by(f64::total_cmp);
        analytic.sort_by(f64::total_cmp);
        assert_eq!(computed.len(), 2 * n);
        for (k, (c, a)) in computed.iter().zip(&analytic).enumerate() {
            assert!(rel(*c, *a) < 1e-9, "n={n} mode {k}: {c} vs analytic {a} (rel {:.2e})", rel(*c, *a));
        }
    }
}

#[test]
fn gtm_has_exactly_six_rigid_modes_and_no_negative_eigenvalues() {
    for n in [1, 5, 12] {
        let modes = modes_of(&gtm_model(n));
        let largest = modes.omega_squared.iter().cloned().fold(0.0, f64::max);
        let tiny = 1e-10 * largest;
        let zeros = modes.omega_squared.iter().filter(|w2| w2.abs() < tiny).count();
        assert_eq!(zeros, 6, "n={n}: {:?}", &modes.omega_squared[..8]);
        assert!(modes.omega_squared.iter().all(|&w2| w2 > -tiny), "n={n}: negative eigenvalue");
        assert_eq!(modes.omega_squared.len(), 6 + 12 * n);
    }
}

#[test]
fn mass_matrix_is_symmetric_positive_definite() {
    for n in [1, 5, 12] {
        let m0 = gtm_model(n).structure.mass.m0().clone();
        let asym = (&m0 - m0.transpose()).amax() / m0.amax();
        assert!(asym < 1e-14, "n={n}: asymmetry {asym}");
        let eigen = m0.symmetric_eigenvalues();
        let (lo, hi) = (eigen.min(), eigen.max());
        assert!(lo > 0.0 && lo / hi > 1e-14, "n={n}: eigenvalues of M0 in [{lo}, {hi}]");
    }
}

#[test]
fn modes_are_mass_orthonormal() {
    let model = gtm_model(5);
    let modes = modes_of(&model);
    let gram = modes.shapes.transpose() * model.structure.mass.m0() * &modes.shapes;
    let error = (gram - DMatrix::identity(model.n_dof(), model.n_dof())).amax();
    assert!(error < 1e-10, "ΦᵀM₀Φ − I = {error}");
}

/// Mass, first and second moments of a beam by Simpson's rule per table interval (exact for
/// the cubic integrands of a piecewise-linear mass), plus the lumped masses.
fn direct_mass_properties(data: &AircraftData) -> (f64, Vector3<f64>, Matrix3<f64>) {
    let mut mass = 0.0;
    let mut first = Vector3::zeros();
    let mut second = Matrix3::zeros();
    let mut section_inertia = Matrix3::zeros();
    let roots = component_roots_in_body(data);
    for (c, (root, axes)) in data.components.iter().zip(&roots) {
        let e = axes.row(0).transpose();
        for pair in c.sections.windows(2) {
            let (a, b) = (pair[0].x * c.length, pair[1].x * c.length);
            let h = b - a;
            let m_at = |x: f64| pair[0].m + (pair[1].m - pair[0].m) * (x - a) / h;
            let simpson = |f: &dyn Fn(f64) -> f64| h / 6.0 * (f(a) + 4.0 * f(0.5 * (a + b)) + f(b));
            let (m0, m1, m2) = (simpson(&m_at), simpson(&|x| m_at(x) * x), simpson(&|x| m_at(x) * x * x));
            mass += m0;
            first += root * m0 + e * m1;
            second += root * root.transpose() * m0
                + (root * e.transpose() + e * root.transpose()) * m1
                + e * e.transpose() * m2;
            let mean = |f: fn(&plant::data::Section) -> f64| 0.5 * (f(&pair[0]) + f(&pair[1])) * h;
            let local = Matrix3::from_diagonal(&Vector3::new(mean(|s| s.ix), mean(|s| s.iy), mean(|s| s.iz)));
            section_inertia += axes.transpose() * local * axes;
        }
        for l in &c.lumped {
            let p = root + e * l.x + Vector3::from(l.offset);
            mass += l.mass;
            first += p * l.mass;
            second += p * p.transpose() * l.mass;
        }
    }
    let cg = first / mass;
    let origin = Matrix3::identity() * second.trace() - second + section_inertia;
    let about_cg = origin - (Matrix3::identity() * cg.norm_squared() - cg * cg.transpose()) * mass;
    (mass, cg, about_cg)
}

fn component_roots_in_body(data: &AircraftData) -> Vec<(Vector3<f64>, Matrix3<f64>)> {
    data.components
        .iter()
        .map(|c| {
            let [phi, theta, psi] = c.euler_deg.map(f64::to_radians);
            (Vector3::from(c.root), direction_cosines(phi, theta, psi))
        })
        .collect()
}

#[test]
fn mass_properties_equal_a_direct_sum() {
    let data = sample::gtm().unwrap();
    let (mass, cg, inertia) = direct_mass_properties(&data);
    for n in [1, 5, 12] {
        let model = gtm_model(n);
        let p = model.structure.mass.mass_properties(&DVector::zeros(model.n_e()));
        assert!(rel(p.mass_kg, mass) < 1e-13, "mass {} vs {mass}", p.mass_kg);
        assert!((p.cg_m - cg).norm() < 1e-12 * cg.norm(), "cg {} vs {cg}", p.cg_m);
        assert!(
            (p.inertia_cg_kgm2 - inertia).amax() < 1e-12 * inertia.amax(),
            "{} vs {inertia}",
            p.inertia_cg_kgm2
        );
    }
    assert!(rel(mass, 89_461.0) < 1e-5, "the data set's stated mass: {mass}");
}

fn elastic_frequencies(model: &Model) -> Vec<f64> {
    let modes = modes_of(model);
    modes.frequencies_hz()[modes.rigid_modes..].to_vec()
}

fn assert_same_frequencies(a: &[f64], b: &[f64], tolerance: f64, what: &str) {
    assert_eq!(a.len(), b.len());
    for (k, (x, y)) in a.iter().zip(b).enumerate() {
        assert!(rel(*x, *y) < tolerance, "{what}: elastic mode {k}: {x} vs {y}");
    }
}

#[test]
fn frequencies_are_unchanged_by_a_common_shift_of_all_roots() {
    let data = sample::gtm().unwrap();
    let mut shifted = data.clone();
    for c in &mut shifted.components {
        c.root = [c.root[0] - 13.7, c.root[1] + 0.9, c.root[2] - 2.4];
    }
    let options = ModelOptions::with_n(5);
    let a = elastic_frequencies(&Model::build(data, options).unwrap());
    let b = elastic_frequencies(&Model::build(shifted, options).unwrap());
    assert_same_frequencies(&a, &b, 1e-9, "shifted roots");
}

#[test]
fn frequencies_are_unchanged_when_right_and_left_swap_places() {
    let data = sample::gtm().unwrap();
    let mut swapped = data.clone();
    swapped.components.swap(1, 2);
    swapped.components.swap(3, 4);
    let options = ModelOptions::with_n(5);
    let a = elastic_frequencies(&Model::build(data, options).unwrap());
    let b = elastic_frequencies(&Model::build(swapped, options).unwrap());
    assert_same_frequencies(&a, &b, 1e-9, "right/left swapped");
}

#[test]
fn frequencies_fall_monotonically_with_n() {
    let mut previous: Option<Vec<f64>> = None;
    for n in 1..=MAX_SHAPE_FUNCTIONS {
        let f = elastic_frequencies(&gtm_model(n));
        if let Some(p) = &previous {
            for (k, (hi, lo)) in p.iter().zip(&f).enumerate() {
                assert!(*lo <= *hi * (1.0 + 1e-10), "n={n} elastic mode {k}: {lo} > {hi} at n-1");
            }
        }
        previous = Some(f);
    }
}

#[test]
fn calibrated_modes_7_and_8_match_fig_3() {
    let model = gtm_model(5);
    let modes = modes_of(&model);
    let f = modes.frequencies_hz();
    assert!(rel(f[6], 6.960) < 1e-3, "mode 7: {} Hz", f[6]);
    assert!(rel(f[7], 7.920) < 1e-3, "mode 8: {} Hz", f[7]);
    let d = describe_modes(&model, &modes);
    assert_eq!(d[6].symmetry, Symmetry::Symmetric, "mode 7 is symmetric bending");
    assert_eq!(d[7].symmetry, Symmetry::Antisymmetric, "mode 8 is antisymmetric torsion");
    assert_eq!(d[7].shares[0].component, "fuselage");
    for m in d.iter().filter(|m| !m.rigid) {
        let total: f64 = m.shares.iter().map(|s| s.share).sum();
        assert!((total - 1.0).abs() < 1e-12, "mode {} shares add to {total}", m.number);
        assert_ne!(m.symmetry, Symmetry::NotApplicable);
    }
}

#[test]
fn quadrature_is_converged() {
    let data = sample::gtm().unwrap();
    for n in [5, 12] {
        let fine = ModelOptions {
            quadrature: QuadratureOptions {
                gauss_points: 12,
                subintervals_per_length: Some(2 * (3 * n + 4)),
            },
            ..ModelOptions::with_n(n)
        };
        let a = elastic_frequencies(&Model::build(data.clone(), ModelOptions::with_n(n)).unwrap());
        let b = elastic_frequencies(&Model::build(data.clone(), fine).unwrap());
        assert_same_frequencies(&a, &b, 1e-9, &format!("quadrature doubled at n={n}"));
    }
}

#[test]
fn reduced_model_reproduces_the_retained_modes() {
    let full = gtm_model(5);
    let f_full = modes_of(&full).frequencies_hz();
    for m in [1, 2, 6] {
        let reduced = full.reduced(m).expect("reduced model");
        assert_eq!(reduced.n_e(), m);
        let f = modes_of(&reduced).frequencies_hz();
        assert_eq!(f.len(), 6 + m);
        for k in 6..6 + m {
            assert!(rel(f[k], f_full[k]) < 1e-9, "m={m} mode {}: {} vs {}", k + 1, f[k], f_full[k]);
        }
    }
    assert!(full.reduced(0).is_err() && full.reduced(61).is_err());
}

#[test]
fn precomputed_mass_matrix_and_gradient_equal_the_point_sums() {
    for n in [2, 5] {
        let model = gtm_model(n);
        let q = pseudo_random(model.n_e(), 7, 0.4);
        let v = pseudo_random(model.n_dof(), 11, 30.0);
        let (m_direct, grad_direct) = model.structure.mass_points.kinetic_terms_direct(&q, &v);
        let m = model.structure.mass.eval(&q);
        assert!((&m - &m_direct).amax() < 1e-11 * m_direct.amax(), "n={n}: M(q) differs");
        let mut grad = DVector::zeros(model.n_e());
        let (lin, omega) = (v.fixed_rows::<3>(0).into_owned(), v.fixed_rows::<3>(3).into_owned());
        let mut terms = MassTerms::new(model.n_e());
        model.structure.mass.terms_into(&q, &v.rows(6, model.n_e()).into_owned(), &mut terms);
        model.structure.mass.kinetic_gradient(&terms, &lin, &omega, &mut grad);
        // M(q) a from the terms, without M, equals the point sums' M times a.
        let mut m_v = DVector::zeros(model.n_dof());
        model.structure.mass.times(&terms, &v, &mut m_v);
        assert!((&m_v - &m_direct * &v).amax() < 1e-11 * (&m_direct * &v).amax(), "n={n}: M(q) V differs");
        assert!((&grad - &grad_direct).amax() < 1e-11 * grad_direct.amax(), "n={n}: ∂T/∂q differs");
    }
}

#[test]
fn kinetic_gradient_is_the_derivative_of_the_kinetic_energy() {
    let model = gtm_model(3);
    let q = pseudo_random(model.n_e(), 3, 0.2);
    let v = pseudo_random(model.n_dof(), 5, 10.0);
    let energy = |q: &DVector<f64>| 0.5 * v.dot(&(model.structure.mass.eval(q) * &v));
    let mut grad = DVector::zeros(model.n_e());
    let (lin, omega) = (v.fixed_rows::<3>(0).into_owned(), v.fixed_rows::<3>(3).into_owned());
    let mut terms = MassTerms::new(model.n_e());
    model.structure.mass.terms_into(&q, &v.rows(6, model.n_e()).into_owned(), &mut terms);
    model.structure.mass.kinetic_gradient(&terms, &lin, &omega, &mut grad);
    let h = 1e-3; // T is quadratic in q: central differences are exact up to round-off
    for k in 0..model.n_e() {
        let mut step = DVector::zeros(model.n_e());
        step[k] = h;
        let fd = (energy(&(&q + &step)) - energy(&(&q - &step))) / (2.0 * h);
        assert!((fd - grad[k]).abs() < 1e-6 * grad.amax(), "q[{k}]: {fd} vs {}", grad[k]);
    }
}
