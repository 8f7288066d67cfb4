//! Time simulation (issue: multi-rate integrator): conservation in vacuum, trim hold, the
//! linear model's doublet response, convergence to the single-rate reference, full against
//! reduced model, determinism.

use std::f64::consts::TAU;

use nalgebra::{DMatrix, DVector, Vector3};
use plant::dynamics::{Controls, Environment, StateLayout};
use plant::frames::direction_cosines;
use plant::integrate::{DormandPrince, MultiRate, MultiRateOptions, Rk4, Tolerances};
use plant::linear::linearize;
use plant::trim::{trim_level_flight, Trim, TrimRequest};
use plant::{sample, Model, ModelOptions};

fn gtm(n: usize) -> Model {
    Model::build(sample::gtm().unwrap(), ModelOptions::with_n(n)).unwrap()
}

fn trimmed(model: &Model) -> Trim {
    trim_level_flight(model, &TrimRequest::default()).unwrap()
}

/// A 0.5° elevator doublet starting at 1 s, 0.5 s up and 0.5 s down, on top of the trim.
fn doublet(trim: &Controls, t: f64) -> Controls {
    let amplitude = 0.5f64.to_radians();
    let offset = if (1.0..1.5).contains(&t) {
        amplitude
    } else if (1.5..2.0).contains(&t) {
        -amplitude
    } else {
        0.0
    };
    Controls { elevator_rad: trim.elevator_rad + offset, ..*trim }
}

/// States every macro step of a multi-rate run (index 0 = initial state).
fn fly_multirate(
    model: &Model,
    x0: &DVector<f64>,
    trim: &Controls,
    env: &Environment,
    options: MultiRateOptions,
    duration_s: f64,
    controls: impl Fn(f64) -> Controls,
) -> Vec<DVector<f64>> {
    let mut m = MultiRate::new(model, x0, trim, env, options).unwrap();
    let h = 1.0 / options.coupling_rate_hz;
    let steps = (duration_s / h).round() as usize;
    let mut states = vec![m.state().clone()];
    for k in 0..steps {
        m.step(model, &controls(k as f64 * h), env).unwrap();
        states.push(m.state().clone());
    }
    states
}

/// Energy, inertial linear momentum, and angular momentum about the inertial origin and about
/// the centre of mass (both conserved in vacuum).
fn invariants(model: &Model, x: &DVector<f64>) -> (f64, Vector3<f64>, Vector3<f64>, Vector3<f64>) {
    let layout = StateLayout::of(model);
    let q = x.rows(StateLayout::ELASTIC, layout.n_e).into_owned();
    let v = x.rows(layout.velocity(), layout.n_dof()).into_owned();
    let mass = &model.structure.mass;
    let p = mass.eval(&q) * &v;
    let energy = 0.5 * v.dot(&p) + 0.5 * q.dot(&(&model.structure.stiffness * &q));
    let c = direction_cosines(x[3], x[4], x[5]);
    let linear = c.transpose() * p.fixed_rows::<3>(0);
    let r = x.fixed_rows::<3>(0).into_owned();
    let about_origin = r.cross(&linear) + c.transpose() * p.fixed_rows::<3>(3);
    let cg = r + c.transpose() * (mass.first_moment(&q) / mass.total_mass());
    (energy, linear, about_origin, about_origin - cg.cross(&linear))
}

#[test]
fn energy_and_momentum_are_conserved_in_vacuum() {
    // Flying at 240 m/s, tumbling at 8°/s and vibrating in its first four elastic modes.
    let model = gtm(5);
    let layout = StateLayout::of(&model);
    let mut x0 = DVector::zeros(layout.len());
    let v = layout.velocity();
    x0.rows_mut(v, 6).copy_from(&DVector::from_vec(vec![240.0, 3.0, 12.0, 0.05, 0.1, -0.08]));
    let modes = plant::modal::vacuum_modes(&model).unwrap();
    for k in 0..4 {
        x0.rows_mut(StateLayout::ELASTIC, layout.n_e).axpy(0.05, &modes.elastic_part(6 + k), 1.0);
    }
    let env = Environment::vacuum();
    let mut drift = Vec::new();
    for rate in [1000.0, 2000.0] {
        let options = MultiRateOptions { coupling_rate_hz: rate, ..MultiRateOptions::default() };
        let states =
            fly_multirate(&model, &x0, &Controls::default(), &env, options, 10.0, |_| Controls::default());
        let (e0, l0, h0, g0) = invariants(&model, &states[0]);
        let (e1, l1, h1, g1) = invariants(&model, states.last().unwrap());
        let d = [
            (e1 - e0).abs() / e0,
            (l1 - l0).norm() / l0.norm(),
            (g1 - g0).norm() / g0.norm(),
            (h1 - h0).norm() / h0.norm(),
        ];
        println!(
            "{rate} Hz, 10 s: energy {:.2e}, linear momentum {:.2e}, angular momentum about the CG {:.2e} (about the inertial origin {:.2e})",
            d[0], d[1], d[2], d[3]
        );
        drift.push(d);
    }
    let [energy, linear, angular, _] = drift[0];
    assert!(energy < 1e-6 && linear < 1e-6 && angular < 1e-6, "default 1 kHz: {:?}", drift[0]);
    // About a far-away point the position error of the CG enters through R × L; it converges.
    assert!(drift[1][3] < drift[0][3] / 2.0, "angular momentum about the origin must converge with H");
}

#[test]
fn trim_is_held_for_a_minute() {
    let model = gtm(5);
    let t = trimmed(&model);
    let env = Environment::default();
    let mut m = MultiRate::new(&model, &t.state, &t.controls, &env, MultiRateOptions::default()).unwrap();
    let (mut worst_theta, mut worst_h) = (0.0_f64, 0.0_f64);
    for _ in 0..60_000 {
        m.step(&model, &t.controls, &env).unwrap();
        worst_theta = worst_theta.max((m.state()[4] - t.theta_rad).abs());
        worst_h = worst_h.max((m.state()[2] - t.state[2]).abs());
    }
    println!("60 s at trim: max |dtheta| = {worst_theta:.2e} rad, max |dh| = {worst_h:.3e} m");
    assert!(worst_theta < 1e-4 && worst_h < 0.1, "theta {worst_theta:e} rad, h {worst_h:e} m");
}

/// Exact zero-order-hold discretization of the linear model: [Φ Γ] = exp([A B; 0 0] h).
fn discretize(a: &DMatrix<f64>, b: &DMatrix<f64>, h: f64) -> (DMatrix<f64>, DMatrix<f64>) {
    let (n, m) = (a.nrows(), b.ncols());
    let mut augmented = DMatrix::zeros(n + m, n + m);
    augmented.view_mut((0, 0), (n, n)).copy_from(&(a * h));
    augmented.view_mut((0, n), (n, m)).copy_from(&(b * h));
    let e = augmented.exp();
    (e.view((0, 0), (n, n)).into_owned(), e.view((0, n), (n, m)).into_owned())
}

/// Centred moving average over `window` samples (shorter at the ends).
fn moving_average(x: &[f64], window: usize) -> Vec<f64> {
    (0..x.len())
        .map(|i| {
            let (lo, hi) = (i.saturating_sub(window / 2), (i + window / 2 + 1).min(x.len()));
            x[lo..hi].iter().sum::<f64>() / (hi - lo) as f64
        })
        .collect()
}

#[test]
fn elevator_doublet_follows_the_linear_model() {
    let model = gtm(5);
    let t = trimmed(&model);
    let env = Environment::default();
    let lin = linearize(&model, &t.state, &t.controls, &env, 1e-6).unwrap();
    let h = 1e-3;
    let (phi, gamma) = discretize(&lin.a, &lin.b, h);
    let states = fly_multirate(&model, &t.state, &t.controls, &env, MultiRateOptions::default(), 10.0, |s| {
        doublet(&t.controls, s)
    });
    let layout = StateLayout::of(&model);
    let channels = [
        ("theta [rad]", StateLayout::EULER + 1),
        ("w [m/s]", layout.linear_velocity() + 2),
        ("altitude [m]", StateLayout::POSITION + 2),
        ("q [rad/s]", layout.angular_velocity() + 1),
    ];
    let mut dx = DVector::zeros(t.state.len());
    let mut nonlinear = vec![Vec::new(); channels.len()];
    let mut linear = vec![Vec::new(); channels.len()];
    for (k, x) in states.iter().enumerate().skip(1) {
        let u = doublet(&t.controls, (k - 1) as f64 * h);
        let du = DVector::from_iterator(4, (0..4).map(|i| u.to_array()[i] - t.controls.to_array()[i]));
        dx = &phi * &dx + &gamma * du;
        for (j, (_, i)) in channels.iter().enumerate() {
            nonlinear[j].push(x[*i] - t.state[*i]);
            linear[j].push(dx[*i]);
        }
    }
    let worst = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(p, q)| (p - q).abs()).fold(0.0, f64::max);
    let peak = |a: &[f64]| a.iter().map(|v| v.abs()).fold(0.0, f64::max);
    for (j, (name, _)) in channels.iter().enumerate() {
        let (e, p) = (worst(&nonlinear[j], &linear[j]), peak(&linear[j]));
        println!(
            "{name:>14}: peak {p:.4e}, largest deviation from the linear model {e:.4e} ({:.2} %)",
            100.0 * e / p
        );
        if j < 3 {
            assert!(e < 0.02 * p, "{name}: {e} of a peak {p}");
        }
    }
    // The body-axis pitch rate at the aft fuselage also carries the ringing of the stiff modes
    // the doublet's steps excite (up to 2 kHz at n = 5); its rigid-body content, averaged over
    // 50 ms, is what the 2 % applies to.
    let (q_nl, q_lin) = (moving_average(&nonlinear[3], 50), moving_average(&linear[3], 50));
    let (e, p) = (worst(&q_nl, &q_lin), peak(&q_lin));
    println!("q, 50 ms average: peak {p:.4e}, largest deviation {e:.4e} ({:.2} %)", 100.0 * e / p);
    assert!(e < 0.02 * p, "averaged q: {e} of a peak {p}");
}

#[test]
fn multirate_converges_to_the_reference() {
    let model = gtm(2);
    let t = trimmed(&model);
    let env = Environment::default();
    let duration: f64 = 2.0;
    let h_ref: f64 = 2.5e-5;
    let mut reference = t.state.clone();
    let mut rk4 = Rk4::new(&model);
    for k in 0..(duration / h_ref).round() as usize {
        let time = k as f64 * h_ref;
        // The same zero-order hold as the multi-rate runs (all switch times are on both grids).
        rk4.step(&model, &mut reference, &doublet(&t.controls, time), &env, time, h_ref).unwrap();
    }
    let layout = StateLayout::of(&model);
    println!("error at t = {duration} s against RK4 at h = {h_ref} s (n = 2)");
    println!("{:>9} {:>3} {:>12} {:>12}", "rate [Hz]", "r", "|dtheta|", "max |dq_e|");
    let mut table = Vec::new();
    for rate in [1000.0, 2000.0] {
        for r in [4, 8, 16] {
            let options = MultiRateOptions {
                coupling_rate_hz: rate,
                elastic_substeps: r,
                ..MultiRateOptions::default()
            };
            let in_use =
                MultiRate::new(&model, &t.state, &t.controls, &env, options).unwrap().elastic_substeps();
            assert_eq!(in_use, r, "{rate} Hz: {r} sub-steps asked, {in_use} used");
            let x = fly_multirate(&model, &t.state, &t.controls, &env, options, duration, |s| {
                doublet(&t.controls, s)
            })
            .pop()
            .unwrap();
            let theta = (x[4] - reference[4]).abs();
            let elastic = (x.rows(StateLayout::ELASTIC, layout.n_e)
                - reference.rows(StateLayout::ELASTIC, layout.n_e))
            .amax();
            println!("{rate:>9} {r:>3} {theta:>12.3e} {elastic:>12.3e}");
            table.push((rate, r, theta, elastic));
        }
    }
    let at = |rate: f64, r: usize| table.iter().find(|e| e.0 == rate && e.1 == r).copied().unwrap();
    // The elastic coordinates converge monotonically in both r and the coupling rate.
    for r in [4, 8, 16] {
        assert!(at(2000.0, r).3 < at(1000.0, r).3, "r = {r}: no gain from 1 to 2 kHz");
    }
    for rate in [1000.0, 2000.0] {
        for (r0, r1) in [(4, 8), (8, 16)] {
            assert!(at(rate, r1).3 < at(rate, r0).3, "{rate} Hz: no gain from r = {r0} to {r1}");
        }
    }
    // The attitude error is already small (it is set by the rigid body's multistep formula, not
    // by the sub-steps).
    assert!(table.iter().all(|e| e.2 < 1e-6), "theta errors above 1e-6 rad");
}

#[test]
fn full_and_reduced_models_agree_on_the_rigid_body_doublet() {
    let full = gtm(5);
    let reduced = full.reduced(2).unwrap();
    let env = Environment::default();
    let mut histories = Vec::new();
    for model in [&full, &reduced] {
        let t = trimmed(model);
        let states =
            fly_multirate(model, &t.state, &t.controls, &env, MultiRateOptions::default(), 10.0, |s| {
                doublet(&t.controls, s)
            });
        histories.push(states.iter().map(|x| (x[4] - t.theta_rad, -(x[2] - t.state[2]))).collect::<Vec<_>>());
    }
    let peak_theta = histories[0].iter().map(|s| s.0.abs()).fold(0.0, f64::max);
    let peak_h = histories[0].iter().map(|s| s.1.abs()).fold(0.0, f64::max);
    let diff_theta =
        histories[0].iter().zip(&histories[1]).map(|(a, b)| (a.0 - b.0).abs()).fold(0.0, f64::max);
    let diff_h = histories[0].iter().zip(&histories[1]).map(|(a, b)| (a.1 - b.1).abs()).fold(0.0, f64::max);
    println!(
        "full n=5 vs reduced m=2: dtheta {:.2} % of its peak {peak_theta:.3e} rad, dh {:.2} % of its peak {peak_h:.3} m",
        100.0 * diff_theta / peak_theta,
        100.0 * diff_h / peak_h
    );
    assert!(diff_theta < 0.05 * peak_theta, "pitch attitude differs by {diff_theta} (peak {peak_theta})");
    assert!(diff_h < 0.05 * peak_h, "altitude differs by {diff_h} (peak {peak_h})");
}

#[test]
fn multirate_runs_are_bit_identical() {
    let model = gtm(3);
    let t = trimmed(&model);
    let env = Environment::default();
    let run = || {
        fly_multirate(&model, &t.state, &t.controls, &env, MultiRateOptions::default(), 1.5, |s| {
            doublet(&t.controls, s)
        })
    };
    let (a, b) = (run(), run());
    assert!(a.iter().zip(&b).all(|(x, y)| x.iter().zip(y.iter()).all(|(p, q)| p.to_bits() == q.to_bits())));
}

#[test]
fn adaptive_reference_agrees_with_rk4() {
    let model = gtm(1);
    let t = trimmed(&model);
    let env = Environment::default();
    let mut a = t.state.clone();
    let mut b = t.state.clone();
    let mut rk4 = Rk4::new(&model);
    let mut dp = DormandPrince::new(&model, Tolerances { relative: 1e-10, absolute: 1e-11 });
    let h = 1e-3;
    for k in 0..2000 {
        let time = k as f64 * h;
        let u = doublet(&t.controls, time);
        for j in 0..10 {
            rk4.step(&model, &mut a, &u, &env, time + j as f64 * h / 10.0, h / 10.0).unwrap();
        }
        dp.advance(&model, &mut b, &u, &env, time, time + h).unwrap();
    }
    let diff = (&a - &b).rows(0, 6).amax();
    assert!(diff < 1e-7, "RK4 and Dormand–Prince differ by {diff}");
    assert!(dp.stats.accepted > 0);
}

#[test]
fn multirate_refuses_bad_options() {
    let model = gtm(1);
    let t = trimmed(&model);
    let env = Environment::default();
    for options in [
        MultiRateOptions { coupling_rate_hz: 0.0, ..MultiRateOptions::default() },
        MultiRateOptions { elastic_substeps: 0, ..MultiRateOptions::default() },
    ] {
        assert!(MultiRate::new(&model, &t.state, &t.controls, &env, options).is_err());
    }
}

/// The stiffest retained mode (2051 Hz at n = 5) must lose its energy at the rate of its
/// aerodynamic damping (the linear model's eigenvalue) times what the held feedback keeps of
/// it, not gain it: the aeroelastic
/// feedback held over an elastic sub-step keeps only sin(ω h)/(ω h) of a mode's damping, which
/// turns negative beyond ω h = π (at the old fixed 4 sub-steps, ω h = 3.22, and the mode grew by
/// e^(0.045 t)). The integrator raises the sub-steps until ω h ≤ 1 rad.
#[test]
fn stiffest_mode_decays_at_its_aerodynamic_rate() {
    let model = gtm(5);
    let t = trimmed(&model);
    let env = Environment::default();
    let layout = StateLayout::of(&model);
    let (n, n_e) = (layout.n_dof(), layout.n_e);
    let modes = plant::modal::vacuum_modes(&model).unwrap();
    let last = n - 1;
    let omega = modes.omega_squared[last].sqrt();
    let lin = linearize(&model, &t.state, &t.controls, &env, 1e-6).unwrap();
    let sigma = plant::linear::eigenvalues(&lin.a)
        .unwrap()
        .iter()
        .min_by(|a, b| (a.value.im.abs() - omega).abs().total_cmp(&(b.value.im.abs() - omega).abs()))
        .unwrap()
        .value
        .re;
    // Displace the mode by η = 1e-3 (√kg·m): its elastic part in q_e.
    let mut x0 = t.state.clone();
    x0.rows_mut(StateLayout::ELASTIC, n_e).axpy(1e-3, &modes.elastic_part(last), 1.0);
    let options = MultiRateOptions::default();
    let m = MultiRate::new(&model, &x0, &t.controls, &env, options).unwrap();
    let (_, omega_h) = m.stiffest_omega_h();
    println!(
        "stiffest mode {:.1} Hz: {} sub-steps, omega*h = {omega_h:.3}",
        omega / TAU,
        m.elastic_substeps()
    );
    assert!(m.elastic_substeps() >= options.elastic_substeps && omega_h <= 1.0 + 1e-12);
    drop(m);
    let duration = 2.0;
    let states = fly_multirate(&model, &x0, &t.controls, &env, options, duration, |_| t.controls);
    let d = modes.shapes.view((6, 6), (n_e, n_e)).into_owned().lu();
    let to_modal = modes.shapes.transpose() * model.structure.mass.m0();
    let energy = |x: &DVector<f64>| {
        let eta = d.solve(&x.rows(StateLayout::ELASTIC, n_e).into_owned()).unwrap()[n_e - 1];
        let rate = (to_modal.row(last) * x.rows(layout.velocity(), n))[0];
        0.5 * (rate * rate + omega * omega * eta * eta)
    };
    // Energies averaged over the first and last 0.1 s (the mode exchanges a little energy with
    // the others over its period).
    let window = 100;
    let mean = |s: &[DVector<f64>]| s.iter().map(&energy).sum::<f64>() / s.len() as f64;
    let (start, end) = (mean(&states[..window]), mean(&states[states.len() - window..]));
    let measured = (end / start).ln() / (2.0 * (duration - 0.1));
    // The held feedback keeps the fraction sin(ω h)/(ω h) of the damping (0.84 at 1 rad).
    let expected = sigma * omega_h.sin() / omega_h;
    println!(
        "energy decay rate {measured:.3} 1/s; linear model's eigenvalue real part {sigma:.3} 1/s, \
         times sin(wh)/(wh): {expected:.3} 1/s"
    );
    assert!(sigma < 0.0, "the linear model says the mode is damped ({sigma})");
    assert!(
        (measured - expected).abs() < 0.1 * expected.abs(),
        "the stiffest mode's energy decays at {measured} 1/s, expected {expected} (eigenvalue {sigma})"
    );
}
