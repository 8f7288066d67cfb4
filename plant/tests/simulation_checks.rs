//! Time simulation (issue: multi-rate integrator): conservation in vacuum, trim hold, the
//! linear model's doublet response, convergence to the single-rate reference, full against
//! reduced model, determinism.

use std::f64::consts::TAU;

use nalgebra::{Complex, DMatrix, DVector, Vector3};
use plant::aero::StripTheory;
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
        for r in [1, 4, 16] {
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
    // The elastic coordinates converge with the coupling rate, at second order or better.
    for r in [1, 4, 16] {
        assert!(at(2000.0, r).3 < at(1000.0, r).3 / 3.0, "r = {r}: no second-order gain from 1 to 2 kHz");
    }
    // The elastic block is propagated exactly, so the sub-steps, which only re-evaluate the drift
    // of the aeroelastic feedback from its reference condition, change the error by less than
    // 1 %: the coupling rate sets it.
    for rate in [1000.0, 2000.0] {
        for r in [4, 16] {
            let (one, more) = (at(rate, 1).3, at(rate, r).3);
            assert!((more - one).abs() < 0.01 * one, "{rate} Hz: r = {r} gives {more}, r = 1 {one}");
        }
    }
    // The attitude error is already small (it is set by the rigid body's multistep formula).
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

/// An eigenvalue of the linear model with its right and left eigenvectors.
struct Eigenpair {
    value: Complex<f64>,
    right: DVector<Complex<f64>>,
    left: DVector<Complex<f64>>,
}

/// The diagonal d of Osborne's balancing: D⁻¹ A D has rows and columns of equal norms. The
/// state mixes metres, radians and their rates over five decades of frequency; without it the
/// rounding of a factorization mixes the zero eigenvalues into the stiff modes' eigenvectors.
fn balancing(a: &DMatrix<f64>) -> DVector<f64> {
    let n = a.nrows();
    let mut d = DVector::from_element(n, 1.0);
    for _ in 0..50 {
        for i in 0..n {
            let column: f64 = (0..n).filter(|&k| k != i).map(|k| (a[(k, i)] * d[i] / d[k]).abs()).sum();
            let row: f64 = (0..n).filter(|&k| k != i).map(|k| (a[(i, k)] * d[k] / d[i]).abs()).sum();
            if column > 0.0 && row > 0.0 {
                d[i] *= (row / column).sqrt();
            }
        }
    }
    d
}

/// Right and left eigenvectors of `value` by inverse iteration on the balanced D⁻¹ A D − λ I
/// and its transpose (complex; the shift is moved off λ by 10⁻⁹ |λ| so that the factorization
/// is regular), mapped back to A: v = D v_B, w = D⁻¹ w_B.
fn eigenpair(a: &DMatrix<f64>, value: Complex<f64>) -> Eigenpair {
    let n = a.nrows();
    let d = balancing(a);
    let shift = value * (1.0 + 1e-9);
    let inverse_iteration = |transpose: bool| {
        let m = DMatrix::from_fn(n, n, |i, j| {
            let b = a[(i, j)] * d[j] / d[i];
            let (i2, j2) = if transpose { (j, i) } else { (i, j) };
            let entry = if transpose { a[(i2, j2)] * d[j2] / d[i2] } else { b };
            Complex::new(entry, 0.0) - if i == j { shift } else { Complex::new(0.0, 0.0) }
        });
        let lu = m.lu();
        let mut y = DVector::from_fn(n, |i, _| Complex::new(1.0 + 0.1 * i as f64, 0.3));
        for _ in 0..3 {
            y = lu.solve(&y).expect("regular shift");
            let scale = y.iter().map(|z| z.norm()).fold(0.0, f64::max);
            y /= Complex::new(scale, 0.0);
        }
        y
    };
    let right = inverse_iteration(false).component_mul(&d.map(|x| Complex::new(x, 0.0)));
    // wᴴ A = λ wᴴ: w̄ is a right eigenvector of Aᵀ.
    let left = inverse_iteration(true).component_div(&d.map(|x| Complex::new(x, 0.0))).map(|z| z.conj());
    Eigenpair { value, right, left }
}

/// The eigenvalue the integrator gives the mode: displaced from trim along the real part of
/// its right eigenvector (elastic amplitude 10 µm), flown open loop, its modal amplitude
/// c_k = wᴴ (x_k − x_trim) read from the integrator's state at every macro step. The decay rate
/// is the slope of ln |c_k|; the frequency comes from the mean phase advance per step, whose
/// multiple of 2π (the samples alias modes above 500 Hz) is the one nearest the linear model's.
fn integrated_eigenvalue(
    model: &Model,
    t: &Trim,
    mode: &Eigenpair,
    options: MultiRateOptions,
    duration_s: f64,
) -> Complex<f64> {
    let layout = StateLayout::of(model);
    let n_e = layout.n_e;
    let re: DVector<f64> = mode.right.map(|z| z.re);
    let scale = 1e-5 / re.rows(StateLayout::ELASTIC, n_e).amax();
    let x0 = &t.state + &re * scale;
    let env = Environment::default();
    let h = 1.0 / options.coupling_rate_hz;
    let mut m = MultiRate::new(model, &x0, &t.controls, &env, options).unwrap();
    let steps = (duration_s / h).round() as usize;
    let mut amplitudes = Vec::with_capacity(steps);
    for _ in 0..steps {
        m.step(model, &t.controls, &env).unwrap();
        let mut dx = m.state() - &t.state;
        // Nothing depends on X and Y: the left eigenvector of λ ≠ 0 has no part along them.
        dx[0] = 0.0;
        dx[1] = 0.0;
        amplitudes.push(mode.left.iter().zip(dx.iter()).map(|(w, d)| w.conj() * d).sum::<Complex<f64>>());
    }
    let skip = 5;
    let samples: Vec<(f64, f64)> =
        amplitudes.iter().enumerate().skip(skip).map(|(k, c)| ((k + 1) as f64 * h, c.norm().ln())).collect();
    let count = samples.len() as f64;
    let (mean_t, mean_y) =
        (samples.iter().map(|s| s.0).sum::<f64>() / count, samples.iter().map(|s| s.1).sum::<f64>() / count);
    let slope = samples.iter().map(|(t, y)| (t - mean_t) * (y - mean_y)).sum::<f64>()
        / samples.iter().map(|(t, _)| (t - mean_t).powi(2)).sum::<f64>();
    let advance: Complex<f64> =
        amplitudes.windows(2).skip(skip).map(|w| w[1] * w[0].conj() / (w[1].norm() * w[0].norm())).sum();
    let aliased = advance.arg() / h;
    let turns = ((mode.value.im - aliased) * h / TAU).round();
    Complex::new(slope, aliased + turns * TAU / h)
}

/// Every elastic mode rings at the frequency and decays at the rate of its eigenvalue in the
/// linear model (`gtm linearize`), at the default 1 kHz and one elastic sub-step, whatever its
/// ω h: the first ten elastic modes and the stiffest (11 138 Hz at n = 12, ω H = 70 rad).
/// Before the exact propagation, the aeroelastic feedback held over a sub-step kept only
/// sin(ω h)/(ω h) of a mode's damping and fed the modes beyond ω h = π.
#[test]
fn elastic_modes_decay_and_ring_at_their_eigenvalues() {
    let options = MultiRateOptions { elastic_substeps: 1, ..MultiRateOptions::default() };
    println!(
        "{:>3} {:>5} {:>12} {:>12} {:>10} {:>12} {:>12} {:>9}",
        "n", "mode", "vacuum [Hz]", "sigma lin", "sigma sim", "err sigma", "f lin [Hz]", "err f"
    );
    let mut worst = (0.0_f64, 0.0_f64);
    for n in [1, 5, 8, 12] {
        let model = gtm(n);
        let t = trimmed(&model);
        let lin = linearize(&model, &t.state, &t.controls, &Environment::default(), 1e-6).unwrap();
        let eigen: Vec<Complex<f64>> = plant::linear::eigenvalues(&lin.a)
            .unwrap()
            .iter()
            .map(|e| e.value)
            .filter(|v| v.im > 1.0)
            .collect();
        let modes = plant::modal::vacuum_modes(&model).unwrap();
        let elastic = modes.omega_squared.len() - 6;
        let mut used = vec![false; eigen.len()];
        for j in (0..10.min(elastic)).chain([elastic - 1]) {
            let omega = modes.omega_squared[6 + j].sqrt();
            let (index, value) = eigen
                .iter()
                .enumerate()
                .filter(|(i, _)| !used[*i])
                .min_by(|a, b| {
                    (a.1 - Complex::new(0.0, omega))
                        .norm()
                        .total_cmp(&(b.1 - Complex::new(0.0, omega)).norm())
                })
                .unwrap();
            used[index] = true;
            let mode = eigenpair(&lin.a, *value);
            let duration = (1.0 / value.re.abs()).clamp(0.3, 2.0);
            let measured = integrated_eigenvalue(&model, &t, &mode, options, duration);
            let (err_sigma, err_f) =
                ((measured.re - value.re) / value.re, (measured.im - value.im) / value.im);
            println!(
                "{n:>3} {:>5} {:>12.2} {:>12.4} {:>10.4} {:>11.3}% {:>12.2} {:>8.4}%",
                7 + j,
                omega / TAU,
                value.re,
                measured.re,
                100.0 * err_sigma,
                value.im / TAU,
                100.0 * err_f
            );
            assert!(
                value.re < 0.0,
                "n = {n}, mode {}: the linear model says it is unstable ({value})",
                7 + j
            );
            assert!(
                err_sigma.abs() < 0.02,
                "n = {n}, mode {}: decays at {} 1/s, eigenvalue {value}",
                7 + j,
                measured.re
            );
            assert!(
                err_f.abs() < 0.005,
                "n = {n}, mode {}: rings at {} rad/s, eigenvalue {value}",
                7 + j,
                measured.im
            );
            worst = (worst.0.max(err_sigma.abs()), worst.1.max(err_f.abs()));
        }
    }
    println!("largest errors: decay rate {:.3} %, frequency {:.4} %", 100.0 * worst.0, 100.0 * worst.1);
}

/// Beyond the flutter boundary the simulation grows at the rate of the unstable eigenvalue.
/// The sample: the notional GTM with the torsional stiffness GJ of both wings at 1 % (EI
/// unchanged), at the paper's trim point (Mach 0.8, 9144 m), where one wing bending–torsion
/// pair flutters (7.09 Hz, growing at 1.48 1/s) and nothing else is unstable.
#[test]
fn a_fluttering_wing_grows_at_its_unstable_eigenvalue() {
    let mut data = sample::gtm().unwrap();
    for wing in data.components.iter_mut().filter(|c| c.name.ends_with("_wing")) {
        for section in wing.sections.iter_mut() {
            section.gj *= 0.01;
        }
    }
    let model = Model::build(data, ModelOptions::with_n(5)).unwrap();
    let t = trimmed(&model);
    let lin = linearize(&model, &t.state, &t.controls, &Environment::default(), 1e-6).unwrap();
    let eigen = plant::linear::eigenvalues(&lin.a).unwrap();
    let unstable: Vec<Complex<f64>> = eigen.iter().map(|e| e.value).filter(|v| v.re > 1e-3).collect();
    assert!(
        unstable.len() == 2 && unstable.iter().all(|v| v.im.abs() > TAU),
        "expected one fluttering pair and nothing else unstable: {unstable:?}"
    );
    let value = unstable.iter().find(|v| v.im > 0.0).copied().unwrap();
    let mode = eigenpair(&lin.a, value);
    let measured = integrated_eigenvalue(&model, &t, &mode, MultiRateOptions::default(), 2.0 / value.re);
    let error = (measured.re - value.re) / value.re;
    println!(
        "flutter at {:.3} Hz: the eigenvalue grows at {:.4} 1/s, the simulation at {:.4} 1/s ({:+.3} %), rings at {:.3} Hz",
        value.im / TAU,
        value.re,
        measured.re,
        100.0 * error,
        measured.im / TAU
    );
    assert!(error.abs() < 0.05, "flutter at {value}: the simulation grows at {}", measured.re);
    assert!(((measured.im - value.im) / value.im).abs() < 0.005);
}

/// Ten minutes of open-loop flight from a trim disturbed in every elastic mode: every modal
/// amplitude decays, none grows (the old held-feedback scheme fed the stiffest mode at
/// e^(0.045 t), a factor of 10¹¹ in 600 s), at n = 5 and at n = 12.
#[test]
fn ten_minutes_open_loop_stay_bounded() {
    for n in [5, 12] {
        let model = gtm(n);
        let t = trimmed(&model);
        let env = Environment::default();
        let layout = StateLayout::of(&model);
        let n_e = layout.n_e;
        let modes = plant::modal::vacuum_modes(&model).unwrap();
        let mut x0 = t.state.clone();
        for k in 0..n_e {
            x0.rows_mut(StateLayout::ELASTIC, n_e).axpy(1e-4, &modes.elastic_part(6 + k), 1.0);
        }
        let d = modes.shapes.view((6, 6), (n_e, n_e)).into_owned().lu();
        let trim_shape = t.state.rows(StateLayout::ELASTIC, n_e).into_owned();
        let mut m = MultiRate::new(&model, &x0, &t.controls, &env, MultiRateOptions::default()).unwrap();
        let window = 10_000;
        let minute = 60_000;
        let (mut first, mut last) = (vec![0.0_f64; n_e], vec![0.0_f64; n_e]);
        let steps = 10 * minute;
        let start = std::time::Instant::now();
        for k in 0..steps {
            m.step(&model, &t.controls, &env).unwrap();
            let into = if k < window {
                &mut first
            } else if k >= steps - window {
                &mut last
            } else {
                continue;
            };
            let eta = d.solve(&(m.state().rows(StateLayout::ELASTIC, n_e) - &trim_shape)).unwrap();
            for (peak, e) in into.iter_mut().zip(eta.iter()) {
                *peak = peak.max(e.abs());
            }
        }
        let growth = first.iter().zip(&last).map(|(a, b)| b / a).fold(0.0, f64::max);
        println!(
            "n = {n}: 600 s in {:.1} s; largest modal amplitude over the last 10 s / first 10 s: {growth:.2e}; theta {:.6} rad (trim {:.6})",
            start.elapsed().as_secs_f64(),
            m.state()[4],
            t.theta_rad
        );
        assert!(m.state().iter().all(|v| v.is_finite()));
        assert!(growth < 1.0, "n = {n}: a modal amplitude grew by {growth}");
    }
}

/// The integrator's applied force (what the plant publishes as specific force and load factor,
/// without a force balance of its own) equals the force balance's at the state it reaches: to
/// round-off at trim, and through an elevator doublet to 5·10⁻⁵ of the weight (the resultant
/// itself is zero at trim). What is left is the rigid part of the predicted state, whose
/// impulse differs from the propagated one by O(H²).
#[test]
fn applied_force_is_that_of_the_state() {
    let model = gtm(5);
    let t = trimmed(&model);
    let env = Environment::default();
    let mut m = MultiRate::new(&model, &t.state, &t.controls, &env, MultiRateOptions::default()).unwrap();
    let mut scratch = plant::dynamics::Scratch::new(&model);
    let weight = model.structure.mass.total_mass() * plant::frames::STANDARD_GRAVITY;
    let mut worst = 0.0_f64;
    for k in 0..2500 {
        let u = doublet(&t.controls, k as f64 * 1e-3);
        m.step(&model, &u, &env).unwrap();
        if k % 10 == 0 {
            plant::dynamics::force_balance(&model, m.state(), &u, &env, m.time(), &mut scratch).unwrap();
            let exact = scratch.loads().force;
            worst = worst.max((m.applied_force() - exact).norm() / weight);
        }
    }
    println!("applied force against the state's force balance: largest difference {worst:.2e} of the weight");
    assert!(worst < 5e-5, "{worst}");
}

/// A very flexible aircraft (both wings at 2 % of their bending stiffness, trimmed with
/// a metre and more of tip deflection, so that its inertia differs from the undeformed one's
/// by ρ(M₀⁻¹ ΔM) ≈ 1) flies the elevator doublet as RK4 does. Its modal frame is taken at the
/// trim's deformation and the inertia change is solved exactly; about the undeformed modes with
/// the change iterated twice (the scheme before), a wing at 3 % already grew tenfold every
/// 20 ms.
#[test]
fn a_very_flexible_aircraft_follows_the_reference() {
    let mut data = sample::gtm().unwrap();
    for wing in data.components.iter_mut().filter(|c| c.name.ends_with("_wing")) {
        for section in wing.sections.iter_mut() {
            section.ei *= 0.02;
        }
    }
    let model = Model::build(data, ModelOptions::with_n(5)).unwrap();
    let t = trimmed(&model);
    let env = Environment::default();
    let duration = 3.0;
    let states =
        fly_multirate(&model, &t.state, &t.controls, &env, MultiRateOptions::default(), duration, |s| {
            doublet(&t.controls, s)
        });
    let mut rk4 = Rk4::new(&model);
    let mut x = t.state.clone();
    let (h, layout) = (1e-4, StateLayout::of(&model));
    let (mut peak, mut worst, mut elastic_peak, mut elastic_worst) = (0.0_f64, 0.0_f64, 0.0_f64, 0.0_f64);
    for k in 0..(duration * 1e3) as usize {
        let u = doublet(&t.controls, k as f64 * 1e-3);
        for j in 0..10 {
            rk4.step(&model, &mut x, &u, &env, (k * 10 + j) as f64 * h, h).unwrap();
        }
        let m = &states[k + 1];
        peak = peak.max((x[4] - t.theta_rad).abs());
        worst = worst.max((m[4] - x[4]).abs());
        let elastic =
            x.rows(StateLayout::ELASTIC, layout.n_e) - t.state.rows(StateLayout::ELASTIC, layout.n_e);
        elastic_peak = elastic_peak.max(elastic.amax());
        elastic_worst = elastic_worst.max(
            (m.rows(StateLayout::ELASTIC, layout.n_e) - x.rows(StateLayout::ELASTIC, layout.n_e)).amax(),
        );
    }
    println!(
        "wing EI at 2 %: pitch differs from RK4 by {:.3} % of its peak {peak:.3e} rad, the elastic coordinates by {:.3} % of theirs {elastic_peak:.3e}",
        100.0 * worst / peak,
        100.0 * elastic_worst / elastic_peak
    );
    assert!(worst < 0.01 * peak && elastic_worst < 0.01 * elastic_peak);
}

/// Unsteady strips (docs/model.md §17): the multi-rate integrator carries the lag states (on
/// the main thread, exact in their decay) and the apparent mass (in its modal frame); its
/// doublet converges to RK4 over the whole state, lag states included, with either indicial
/// approximation.
#[test]
fn multirate_flies_unsteady_strips_as_the_reference_does() {
    multirate_against_rk4_with(StripTheory::Unsteady);
}

#[test]
fn multirate_flies_four_state_unsteady_strips_as_the_reference_does() {
    multirate_against_rk4_with(StripTheory::UnsteadyFourState);
}

fn multirate_against_rk4_with(strip_theory: StripTheory) {
    let options = ModelOptions { strip_theory, ..ModelOptions::with_n(2) };
    let model = Model::build(sample::gtm().unwrap(), options).unwrap();
    let t = trimmed(&model);
    let layout = StateLayout::of(&model);
    let lag = t.state.rows(layout.lag(), layout.n_lag);
    // At trim the lag states are the strips' steady angles of attack (the fin's are zero).
    assert!(layout.n_lag > 0 && lag.amax() > 1e-3 && lag.amax() < 0.2, "trim lag states {lag}");
    let env = Environment::default();
    let (duration, h_ref) = (2.0_f64, 2.5e-5);
    let mut reference = t.state.clone();
    let mut rk4 = Rk4::new(&model);
    for k in 0..(duration / h_ref).round() as usize {
        let time = k as f64 * h_ref;
        rk4.step(&model, &mut reference, &doublet(&t.controls, time), &env, time, h_ref).unwrap();
    }
    let lag_moved = (reference.rows(layout.lag(), layout.n_lag) - lag).amax();
    let mut errors = Vec::new();
    for rate in [1000.0, 2000.0, 4000.0, 8000.0] {
        let options = MultiRateOptions { coupling_rate_hz: rate, ..MultiRateOptions::default() };
        let x = fly_multirate(&model, &t.state, &t.controls, &env, options, duration, |s| {
            doublet(&t.controls, s)
        })
        .pop()
        .unwrap();
        let part = |from: usize, len: usize| (x.rows(from, len) - reference.rows(from, len)).amax();
        let e = (
            part(StateLayout::ELASTIC, layout.n_e),
            part(layout.lag(), layout.n_lag),
            (x[4] - reference[4]).abs(),
        );
        println!("{} strips, {rate} Hz against RK4 at {h_ref} s: |dq_e| {:.3e}, |dlag| {:.3e} (moved {lag_moved:.3e}), |dtheta| {:.3e}", strip_theory.name(), e.0, e.1, e.2);
        errors.push(e);
    }
    // Second order in the elastic state from 1 kHz; the lag states' fastest pole (β = 0.687 U/b
    // with the four-state fit) follows the elastic content of α_¾ closely and reaches its
    // asymptotic order only from 4 kHz, so the lag states are held to 1 % of their motion at
    // 1 kHz and a fourfold drop over the three octaves.
    assert!(errors[1].0 < errors[0].0 / 3.0 && errors[3].0 < errors[2].0 / 3.0, "{errors:?}");
    assert!(errors[3].1 < errors[0].1 / 4.0, "{errors:?}");
    assert!(errors[0].1 < 1e-2 * lag_moved && errors[0].2 < 1e-5, "{errors:?}");
}
