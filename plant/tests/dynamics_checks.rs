//! Dynamics checks of docs/model.md §6, §7, §10, §12: the calibrated trim, symmetry, static
//! divergence of the Goland wing, the linear model and its eigenvalues, sign conventions, and
//! the consistency of the velocity-form equations of motion.

mod support;
use support::pseudo_random;

use nalgebra::{DMatrix, DVector};
use plant::atmosphere::isa;
use plant::dynamics::{
    force_balance, rhs, Atmosphere, ControlLimits, Controls, Environment, Scratch, StateLayout,
};
use plant::frames::{direction_cosines, STANDARD_GRAVITY};
use plant::integrate::Rk4;
use plant::linear::{divergence_dynamic_pressure, eigenvalues, linearize, Eigenvalue, LinearModel};
use plant::modal::mirror_map;
use plant::structure::mass::MassTerms;
use plant::structure::quadrature::QuadratureOptions;
use plant::trim::{trim_level_flight, Trim, TrimError, TrimRequest};
use plant::{sample, Model, ModelOptions, Support};

fn gtm(n: usize) -> Model {
    Model::build(sample::gtm().unwrap(), ModelOptions::with_n(n)).unwrap()
}

fn trimmed(model: &Model) -> Trim {
    trim_level_flight(model, &TrimRequest::default()).expect("trim")
}

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs()
}

fn constant_density() -> Environment<'static> {
    Environment {
        atmosphere: Atmosphere::Constant { density_kg_m3: isa(9144.0).density_kg_m3 },
        ..Environment::default()
    }
}

#[test]
fn elastic_trim_reproduces_eq_64() {
    let t = trimmed(&gtm(5));
    assert!(rel(t.theta_rad, 0.0556) < 1e-3, "theta {}", t.theta_rad);
    assert!(rel(t.controls.thrust_n, 23_692.0) < 1e-3, "thrust {}", t.controls.thrust_n);
    assert!(rel(t.controls.elevator_rad, 0.0245) < 1e-3, "elevator {}", t.controls.elevator_rad);
    assert!(t.residual < 1e-8 * t.weight_n, "residual {} vs weight {}", t.residual, t.weight_n);
    assert!((t.airspeed_m_s - 0.8 * isa(9144.0).speed_of_sound_m_s).abs() < 1e-12);
}

#[test]
fn trim_is_symmetric() {
    let model = gtm(5);
    let t = trimmed(&model);
    assert_eq!((t.controls.aileron_rad, t.controls.rudder_rad), (0.0, 0.0));
    let mut scratch = Scratch::new(&model);
    force_balance(&model, &t.state, &t.controls, &Environment::default(), 0.0, &mut scratch).unwrap();
    let b = scratch.balance();
    for (k, name) in [(1, "F_y"), (3, "M_x"), (5, "M_z")] {
        assert!(b[k].abs() < 1e-9 * t.weight_n, "{name} = {}", b[k]);
    }
    let mirror = mirror_map(&model.structure.skeleton).expect("the GTM has a mirror plane");
    let image = DVector::from_fn(t.q_e.len(), |k, _| mirror[k].1 * t.q_e[mirror[k].0]);
    let antisymmetric = (&t.q_e - &image) * 0.5;
    assert!(antisymmetric.amax() < 1e-12 * t.q_e.amax(), "antisymmetric part {}", antisymmetric.amax());
    let fin = model.data.component_index("vertical_stabilizer").unwrap();
    let layout = model.structure.skeleton.layout;
    for k in layout.bending(fin).chain(layout.torsion(fin)) {
        assert!(t.q_e[k].abs() < 1e-12 * t.q_e.amax(), "fin coordinate {k} = {}", t.q_e[k]);
    }
}

#[test]
fn reduced_trim_converges_near_the_full_one() {
    let full = gtm(5);
    let reduced = full.reduced(2).unwrap();
    let (tf, tr) = (trimmed(&full), trimmed(&reduced));
    assert_eq!(tr.q_e.len(), 2);
    assert!(tr.residual < 1e-8 * tr.weight_n, "residual {}", tr.residual);
    assert!(rel(tr.theta_rad, tf.theta_rad) < 0.02, "{} vs {}", tr.theta_rad, tf.theta_rad);
    assert!(rel(tr.controls.thrust_n, tf.controls.thrust_n) < 0.01);
    assert!(tr.q_e[1].abs() < 1e-9 * tr.q_e[0].abs(), "the antisymmetric torsion mode stays at zero");
}

#[test]
fn aerodynamic_quadrature_is_converged() {
    let data = sample::gtm().unwrap();
    let fine = ModelOptions {
        aero_quadrature: QuadratureOptions {
            gauss_points: 6,
            subintervals_per_length: Some(2 * (3 * 5 + 4)),
        },
        ..ModelOptions::with_n(5)
    };
    let a = trimmed(&Model::build(data.clone(), ModelOptions::with_n(5)).unwrap());
    let b = trimmed(&Model::build(data, fine).unwrap());
    assert!(rel(a.theta_rad, b.theta_rad) < 1e-6, "{} vs {}", a.theta_rad, b.theta_rad);
    assert!(rel(a.controls.thrust_n, b.controls.thrust_n) < 1e-6);
    assert!(rel(a.controls.elevator_rad, b.controls.elevator_rad) < 1e-6);
}

#[test]
fn trim_failures_are_clear_errors() {
    let model = gtm(2);
    let tight = ControlLimits { elevator_rad: [-0.01, 0.01], ..ControlLimits::default() };
    let e = trim_level_flight(&model, &TrimRequest { limits: tight, ..TrimRequest::default() }).unwrap_err();
    assert!(matches!(e, TrimError::OutsideLimits { control: "elevator_rad", .. }), "{e}");
    assert!(e.to_string().contains("no trim within the control limits"), "{e}");
    let e = trim_level_flight(&model, &TrimRequest { mach: 1.4, ..TrimRequest::default() }).unwrap_err();
    assert!(matches!(e, TrimError::Request { field: "mach", .. }), "{e}");
    let e =
        trim_level_flight(&model, &TrimRequest { max_iterations: 1, ..TrimRequest::default() }).unwrap_err();
    assert!(matches!(e, TrimError::NotConverged { iterations: 1, .. }), "{e}");
    let slow = TrimRequest { mach: 0.12, altitude_m: 12_000.0, ..TrimRequest::default() };
    let e = trim_level_flight(&model, &slow).unwrap_err();
    assert!(matches!(e, TrimError::OutsideLimits { .. } | TrimError::NotConverged { .. }), "{e}");
}

#[test]
fn goland_wing_diverges_at_the_analytic_dynamic_pressure() {
    let options = ModelOptions { support: Support::Clamped, ..ModelOptions::with_n(4) };
    let model = Model::build(sample::goland(), options).unwrap();
    let layout = StateLayout::of(&model);
    let mut x = DVector::zeros(layout.len());
    x[layout.linear_velocity()] = 100.0;
    let env = Environment {
        atmosphere: Atmosphere::Constant { density_kg_m3: 1.225 },
        gravity: false,
        ..Environment::default()
    };
    let q_d = divergence_dynamic_pressure(&model, &x, &env).unwrap().expect("the wing diverges");
    let (l, c, e) = (sample::GOLAND_SPAN_M, sample::GOLAND_CHORD_M, sample::GOLAND_AC_AHEAD_OF_EA);
    let analytic = sample::GOLAND_GJ * (std::f64::consts::PI / (2.0 * l)).powi(2)
        / (e * c * c * 2.0 * std::f64::consts::PI);
    assert!(rel(q_d, analytic) < 5e-3, "q_D {q_d} vs analytic {analytic}");
    let v_d = (2.0 * q_d / 1.225).sqrt();
    assert!((v_d - 252.0).abs() < 2.0, "V_D {v_d} m/s");
}

fn linear_gtm(n: usize, env: &Environment, step: f64) -> (Model, Trim, LinearModel) {
    let model = gtm(n);
    let t = trimmed(&model);
    let lin = linearize(&model, &t.state, &t.controls, env, step).unwrap();
    (model, t, lin)
}

#[test]
fn linear_model_has_the_paper_shape_and_four_zero_eigenvalues() {
    let (model, _, lin) = linear_gtm(5, &constant_density(), 1e-6);
    assert_eq!(lin.a.shape(), (2 * (6 + 12 * 5), 2 * (6 + 12 * 5)));
    assert_eq!(lin.b.shape(), (2 * model.n_dof(), 4));
    assert_eq!(lin.state_names.len(), 132);
    let values = eigenvalues(&lin.a).unwrap();
    let zeros = values.iter().filter(|e| e.omega_n() < 1e-7).count();
    assert_eq!(zeros, 4, "first eigenvalues: {:?}", &values[..6]);
    for e in values.iter().filter(|e| e.omega_n() >= 1e-7) {
        assert!(e.value.re < 0.0, "unstable or neutral eigenvalue {}", e.value);
    }
}

#[test]
fn eigenvalues_do_not_depend_on_the_difference_step() {
    let env = constant_density();
    let (_, _, a) = linear_gtm(3, &env, 1e-6);
    let (_, _, b) = linear_gtm(3, &env, 1e-5);
    let (ea, eb) = (eigenvalues(&a.a).unwrap(), eigenvalues(&b.a).unwrap());
    assert_eq!(ea.len(), eb.len());
    let mut unmatched: Vec<&Eigenvalue> = eb.iter().collect();
    for x in &ea {
        let (k, distance) = unmatched
            .iter()
            .enumerate()
            .map(|(k, y)| (k, (x.value - y.value).norm()))
            .min_by(|p, q| p.1.total_cmp(&q.1))
            .unwrap();
        let tolerance = (1e-6 * x.omega_n()).max(1e-8);
        assert!(distance < tolerance, "λ = {} moved by {distance:e}", x.value);
        unmatched.remove(k);
    }
}

#[test]
fn linear_model_predicts_a_small_nonlinear_perturbation() {
    let full = gtm(5);
    let model = full.reduced(2).unwrap();
    let env = Environment::default();
    let t = trimmed(&model);
    let lin = linearize(&model, &t.state, &t.controls, &env, 1e-6).unwrap();
    let layout = StateLayout::of(&model);
    let mut dx0 = DVector::zeros(layout.len());
    dx0[layout.linear_velocity() + 2] = 0.3; // w: +1.2 mrad of angle of attack
    dx0[layout.angular_velocity() + 1] = 0.002; // q
    let (h, steps) = (2e-3, 2000);
    let mut x = &t.state + &dx0;
    let mut rk4 = Rk4::new(&model);
    let mut dx = dx0.clone();
    let stage = |d: &DVector<f64>| &lin.a * d;
    let (mut worst, mut peak) = (0.0_f64, 0.0_f64);
    let watched = [StateLayout::EULER + 1, layout.linear_velocity() + 2, layout.angular_velocity() + 1];
    for step in 0..steps {
        rk4.step(&model, &mut x, &t.controls, &env, step as f64 * h, h).unwrap();
        let (k1, k2, k3, k4) = {
            let k1 = stage(&dx);
            let k2 = stage(&(&dx + &k1 * (0.5 * h)));
            let k3 = stage(&(&dx + &k2 * (0.5 * h)));
            let k4 = stage(&(&dx + &k3 * h));
            (k1, k2, k3, k4)
        };
        dx += (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (h / 6.0);
        for &i in &watched {
            let nonlinear = x[i] - t.state[i];
            peak = peak.max(nonlinear.abs() / dx0.amax());
            worst = worst.max((nonlinear - dx[i]).abs() / dx0.amax());
        }
    }
    assert!(worst < 0.01 * peak, "linear prediction off by {worst:e} of a peak {peak:e} (relative to δx₀)");
}

/// The change of the applied force and of the moment about the centre of mass, [F; M_cg],
/// and of Q_e, when `change` is applied to the trim controls.
fn load_change(model: &Model, t: &Trim, change: fn(&mut Controls)) -> (DVector<f64>, DVector<f64>) {
    let env = Environment::default();
    let mut scratch = Scratch::new(model);
    force_balance(model, &t.state, &t.controls, &env, 0.0, &mut scratch).unwrap();
    let base = scratch.loads().clone();
    let mut u = t.controls;
    change(&mut u);
    force_balance(model, &t.state, &u, &env, 0.0, &mut scratch).unwrap();
    let l = scratch.loads();
    let cg = model.structure.mass.mass_properties(&t.q_e).cg_m;
    let force = l.force - base.force;
    let moment_cg = l.moment - base.moment - cg.cross(&force);
    let rigid = DVector::from_iterator(6, force.iter().chain(moment_cg.iter()).copied());
    (rigid, &l.elastic - &base.elastic)
}

#[test]
fn control_signs_follow_the_conventions() {
    let model = gtm(2);
    let t = trimmed(&model);
    let (d, _) = load_change(&model, &t, |u| u.elevator_rad += 0.01);
    assert!(
        d[4] < 0.0 && d[2] < 0.0,
        "positive elevator (trailing edge down): tail lift up, nose-down moment {d}"
    );
    let (d, _) = load_change(&model, &t, |u| u.aileron_rad += 0.01);
    assert!(d[3] > 0.0, "positive aileron: rolling moment to the right, M_x = {}", d[3]);
    let (d, _) = load_change(&model, &t, |u| u.rudder_rad += 0.01);
    assert!(d[5] < 0.0 && d[1] > 0.0, "positive rudder: yawing moment to the left, M_z = {}", d[5]);
    let (d, _) = load_change(&model, &t, |u| u.thrust_n += 10_000.0);
    assert!((d[0] - 10_000.0).abs() < 1e-6, "thrust acts along body x: {}", d[0]);
}

#[test]
fn aileron_rolls_the_aircraft_right() {
    let model = gtm(5).reduced(2).unwrap();
    let t = trimmed(&model);
    let layout = StateLayout::of(&model);
    let env = Environment::default();
    let mut rk4 = Rk4::new(&model);
    let mut x = t.state.clone();
    let u = Controls { aileron_rad: 0.02, ..t.controls };
    let h = 2e-3;
    for k in 0..1000 {
        rk4.step(&model, &mut x, &u, &env, k as f64 * h, h).unwrap();
    }
    let (phi, p) = (x[StateLayout::EULER], x[layout.angular_velocity()]);
    assert!(phi > 0.01 && p > 0.0, "after 2 s of right aileron: phi = {phi} rad, p = {p} rad/s");
}

#[test]
fn an_undeformed_aircraft_at_rest_falls_freely() {
    let model = gtm(3);
    let layout = StateLayout::of(&model);
    let mut x = DVector::zeros(layout.len());
    x[StateLayout::EULER] = 0.3;
    x[StateLayout::EULER + 1] = -0.2;
    let env = Environment { aerodynamics: false, ..Environment::default() };
    let mut x_dot = DVector::zeros(layout.len());
    rhs(&model, &x, &Controls::default(), &env, 0.0, &mut Scratch::new(&model), &mut x_dot).unwrap();
    let g_body = direction_cosines(0.3, -0.2, 0.0).column(2) * STANDARD_GRAVITY;
    let v_dot = x_dot.fixed_rows::<3>(layout.linear_velocity()).into_owned();
    assert!((v_dot - g_body).norm() < 1e-10, "v̇ = {v_dot}, g_b = {g_body}");
    let rest = x_dot.rows(layout.angular_velocity(), 3 + layout.n_e).amax();
    assert!(rest < 1e-10, "no rotation and no elastic excitation under uniform gravity: {rest}");
}

#[test]
fn mass_rate_term_is_the_derivative_of_the_mass_matrix() {
    let model = gtm(3);
    let mass = &model.structure.mass;
    let q = pseudo_random(model.n_e(), 1, 0.3);
    let v_all = pseudo_random(model.n_dof(), 2, 20.0);
    let (v, omega) = (v_all.fixed_rows::<3>(0).into_owned(), v_all.fixed_rows::<3>(3).into_owned());
    let q_dot = v_all.rows(6, model.n_e()).into_owned();
    let mut m_dot_v = DVector::zeros(model.n_dof());
    let mut terms = MassTerms::new(model.n_e());
    mass.terms_into(&q, &q_dot, &mut terms);
    mass.rate_times_velocity(&terms, &v, &omega, &mut m_dot_v);
    let h = 1e-4; // M is quadratic in q: central differences are exact to round-off
    let fd: DMatrix<f64> = (mass.eval(&(&q + &q_dot * h)) - mass.eval(&(&q - &q_dot * h))) / (2.0 * h);
    let expected = fd * &v_all;
    assert!((&m_dot_v - &expected).amax() < 1e-8 * expected.amax(), "ṀV differs");
    let mut gradient = DVector::zeros(model.n_e());
    mass.kinetic_gradient(&terms, &v, &omega, &mut gradient);
    let power = v_all.dot(&m_dot_v);
    assert!((power - 2.0 * q_dot.dot(&gradient)).abs() < 1e-10 * power.abs(), "VᵀṀV = 2 q̇ᵀ∂T/∂q");
}

#[test]
fn energy_is_stationary_in_vacuum() {
    let model = gtm(3);
    let layout = StateLayout::of(&model);
    let mut x = pseudo_random(layout.len(), 9, 0.2);
    x.rows_mut(layout.velocity(), layout.n_dof()).copy_from(&pseudo_random(layout.n_dof(), 4, 10.0));
    let env = Environment::vacuum();
    let mut x_dot = DVector::zeros(layout.len());
    rhs(&model, &x, &Controls::default(), &env, 0.0, &mut Scratch::new(&model), &mut x_dot).unwrap();
    let energy = |x: &DVector<f64>| {
        let q = x.rows(StateLayout::ELASTIC, layout.n_e).into_owned();
        let v = x.rows(layout.velocity(), layout.n_dof()).into_owned();
        0.5 * v.dot(&(model.structure.mass.eval(&q) * &v)) + 0.5 * q.dot(&(&model.structure.stiffness * &q))
    };
    let h = 1e-6;
    let rate = (energy(&(&x + &x_dot * h)) - energy(&(&x - &x_dot * h))) / (2.0 * h);
    let scale = x_dot.rows(layout.velocity(), layout.n_dof()).norm() * energy(&x).sqrt();
    assert!(rate.abs() < 1e-7 * scale, "dE/dt = {rate:e} (scale {scale:e})");
}

#[test]
fn clamped_wing_responds_only_elastically() {
    let options = ModelOptions { support: Support::Clamped, ..ModelOptions::with_n(3) };
    let model = Model::build(sample::goland(), options).unwrap();
    let layout = StateLayout::of(&model);
    let mut x = DVector::zeros(layout.len());
    x[layout.linear_velocity()] = 150.0;
    x[StateLayout::ELASTIC + layout.n_e / 2] = 0.01; // first torsion coordinate
    let env = Environment {
        atmosphere: Atmosphere::Constant { density_kg_m3: 1.225 },
        gravity: false,
        ..Environment::default()
    };
    let mut x_dot = DVector::zeros(layout.len());
    rhs(&model, &x, &Controls::default(), &env, 0.0, &mut Scratch::new(&model), &mut x_dot).unwrap();
    assert_eq!(x_dot.rows(0, 6).amax(), 0.0);
    assert_eq!(x_dot.rows(layout.velocity(), 6).amax(), 0.0);
    assert!(x_dot.rows(layout.elastic_rate(), layout.n_e).amax() > 0.0);
}
