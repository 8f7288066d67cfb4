//! The baseline LQR on the GTM: closed-loop stability and damping of the design, robustness to
//! the elastic modes the design leaves out (the full linear model), closed-loop flights on the
//! full nonlinear model (n = 5) with the production multi-rate integrator at 1 kHz, the
//! bumpless start, refused inputs, and an allocation-free command.

mod common;

use std::sync::OnceLock;
use std::time::Instant;

use controller::baseline::{
    index, Baseline, BaselineDesign, BaselineWeights, CommandError, DesignError, Measurement,
    ModalProjection, Setpoint, AUGMENTED, DESIGN_STATES, INPUTS, RIGID_BODY_BAND_RAD_S,
};
use controller::lqr::zoh;
use nalgebra::{Complex, DMatrix, DVector};
use plant::dynamics::{Controls, Environment, StateLayout};
use plant::integrate::{MultiRate, MultiRateOptions};
use plant::linear::{eigenvalues, linearize};
use plant::trim::{trim_level_flight, Trim, TrimRequest};
use plant::{sample, Model, ModelOptions};

const DT: f64 = 1e-3;

/// The full n = 5 model and its trim (the plant), and the design on its reduced m = 2 model.
struct Fixture {
    full: Model,
    trim: Trim,
    design: BaselineDesign,
    projection: ModalProjection,
}

fn fixture() -> &'static Fixture {
    static FIXTURE: OnceLock<Fixture> = OnceLock::new();
    FIXTURE.get_or_init(|| {
        let full = Model::build(sample::gtm().unwrap(), ModelOptions::with_n(5)).unwrap();
        let reduced = full.reduced(2).unwrap();
        let reduced_trim = trim_level_flight(&reduced, &TrimRequest::default()).unwrap();
        let design = BaselineDesign::new(&reduced, &reduced_trim, DT, BaselineWeights::default()).unwrap();
        let trim = trim_level_flight(&full, &TrimRequest::default()).unwrap();
        let projection = ModalProjection::new(&full).unwrap();
        Fixture { full, trim, design, projection }
    })
}

fn deg(rad: f64) -> f64 {
    rad.to_degrees()
}

#[test]
fn dropped_states_do_not_couple() {
    // X, Y and ψ columns of A vanish in every kept row (exactly, with the shipped data).
    assert!(fixture().design.dropped_coupling < 1e-12, "{:e}", fixture().design.dropped_coupling);
}

#[test]
fn closed_loop_is_stable_and_rigid_body_modes_are_damped() {
    let design = &fixture().design;
    let phi_cl = DMatrix::from_fn(AUGMENTED, AUGMENTED, |i, j| design.closed_loop.phi_cl[(i, j)]);
    let z: Vec<Complex<f64>> = eigenvalues(&phi_cl).unwrap().iter().map(|e| e.value).collect();
    let radius = z.iter().map(|z| z.norm()).fold(0.0, f64::max);
    assert!(radius < 1.0 - 1e-6, "spectral radius {radius}");
    println!("closed-loop modes (continuous equivalents ln z / dt), slowest first:");
    println!("{:>12} {:>12} {:>12} {:>8}", "Re [1/s]", "Im [1/s]", "wn [rad/s]", "zeta");
    let mut modes: Vec<Complex<f64>> = z.iter().map(|z| Complex::new(z.norm().ln(), z.arg()) / DT).collect();
    modes.sort_by(|a, b| a.norm().total_cmp(&b.norm()));
    for l in &modes {
        let zeta = if l.norm() > 0.0 { -l.re / l.norm() } else { 1.0 };
        println!("{:>12.5} {:>12.5} {:>12.5} {:>8.4}", l.re, l.im, l.norm(), zeta);
        if l.norm() < RIGID_BODY_BAND_RAD_S {
            assert!(zeta >= 0.3, "rigid-body mode {l} has damping ratio {zeta:.3} < 0.3");
        }
    }
    // The library's own listing agrees.
    let listed = design.modes().unwrap();
    assert_eq!(listed.len(), AUGMENTED);
    assert!(listed.iter().all(|m| m.z.norm() < 1.0));
}

/// The largest decay rate ln|z|/Δt of the law closed around the full linear model with n
/// shape functions per displacement (every elastic mode, ZOH at 1 kHz), apart from the three
/// unit eigenvalues of X, Y and ψ, which nothing feeds back.
fn full_linear_closed_loop_growth(n: usize) -> f64 {
    let full = Model::build(sample::gtm().unwrap(), ModelOptions::with_n(n)).unwrap();
    let trim = trim_level_flight(&full, &TrimRequest::default()).unwrap();
    let lin = linearize(&full, &trim.state, &trim.controls, &Environment::default(), 1e-6).unwrap();
    let layout = StateLayout::of(&full);
    let nx = layout.len();
    // C: design state x_d from the full state (η with the canonical modal projection).
    let projection = ModalProjection::new(&full).unwrap();
    let mut c = DMatrix::zeros(DESIGN_STATES, nx);
    let (lv, av) = (layout.linear_velocity(), layout.angular_velocity());
    let rigid = [(index::Z, 2), (index::PHI, 3), (index::THETA, 4), (index::U, lv), (index::V, lv + 1)];
    let rigid2 = [(index::W, lv + 2), (index::P, av), (index::Q, av + 1), (index::R, av + 2)];
    for (i, j) in rigid.into_iter().chain(rigid2) {
        c[(i, j)] = 1.0;
    }
    for k in 0..layout.n_e {
        let mut x = DVector::zeros(nx);
        x[StateLayout::ELASTIC + k] = 1.0;
        let eta = projection.project(&x, StateLayout::ELASTIC);
        for m in 0..2 {
            c[(index::ETA + m, StateLayout::ELASTIC + k)] = eta[m];
            c[(index::ETA_DOT + m, layout.elastic_rate() + k)] = eta[m];
        }
    }
    let (phi, gamma) = zoh(&lin.a, &lin.b, DT).unwrap();
    let cl = &fixture().design.closed_loop;
    let a = cl.roll_off_pole;
    let k = DMatrix::from_fn(INPUTS, AUGMENTED, |i, j| cl.k[(i, j)]);
    // s = [x (nx), u_f (4), ξ (2)]; u = −K_x C x − K_f u_f − K_ξ ξ.
    let ns = nx + INPUTS + 2;
    let mut k_full = DMatrix::zeros(INPUTS, ns);
    k_full.view_mut((0, 0), (INPUTS, nx)).copy_from(&(k.columns(0, DESIGN_STATES) * &c));
    k_full.view_mut((0, nx), (INPUTS, INPUTS + 2)).copy_from(&k.columns(DESIGN_STATES, INPUTS + 2));
    let mut m = DMatrix::zeros(ns, ns);
    m.view_mut((0, 0), (nx, nx)).copy_from(&phi);
    m.view_mut((0, nx), (nx, INPUTS)).copy_from(&(&gamma * a));
    let mut g = DMatrix::zeros(ns, INPUTS);
    g.view_mut((0, 0), (nx, INPUTS)).copy_from(&(&gamma * (1.0 - a)));
    for i in 0..INPUTS {
        m[(nx + i, nx + i)] = a;
        g[(nx + i, i)] = 1.0 - a;
    }
    let (u0, w0) = (trim.state[lv], trim.state[lv + 2]);
    let v0 = u0.hypot(w0);
    m[(nx + 4, lv)] = DT * u0 / v0;
    m[(nx + 4, lv + 2)] = DT * w0 / v0;
    m[(nx + 4, nx + 4)] = 1.0;
    m[(nx + 5, StateLayout::POSITION + 2)] = -DT;
    m[(nx + 5, nx + 5)] = 1.0;
    let closed = &m - &g * &k_full;
    let values = eigenvalues(&closed).unwrap();
    let unit = values.iter().filter(|e| (e.value - Complex::new(1.0, 0.0)).norm() < 1e-9).count();
    assert_eq!(unit, 3, "X, Y and psi give three unit eigenvalues");
    values
        .iter()
        .filter(|e| (e.value - Complex::new(1.0, 0.0)).norm() >= 1e-9)
        .map(|e| e.value.norm().ln() / DT)
        .fold(f64::NEG_INFINITY, f64::max)
}

#[test]
fn full_linear_models_are_stabilized_despite_the_left_out_modes() {
    // n = 5 is the simulated plant; n = 3 and 8 check that the canonical modal signs keep the
    // modal feedback right when the plant's eigenvectors come out with other signs.
    for n in [3, 5, 8] {
        let growth = full_linear_closed_loop_growth(n);
        println!("n = {n}: slowest decay rate of the full linear closed loop {growth:.4e} 1/s");
        assert!(growth < -1e-3, "n = {n}: closed loop grows at {growth} 1/s");
    }
}

/// One closed-loop flight: what the checks look at.
struct Flight {
    time: Vec<f64>,
    theta: Vec<f64>,
    phi: Vec<f64>,
    altitude: Vec<f64>,
    airspeed: Vec<f64>,
    /// Largest |δa|, |δe|, |δr| applied, rad.
    peak_surfaces: [f64; 3],
    start: Setpoint,
}

/// Flies the full nonlinear model from its trim for `duration_s` with the law engaged
/// bumplessly at t = 0 and the setpoint `change(start)` from t = 0.
fn fly(duration_s: f64, change: impl Fn(&Setpoint) -> Setpoint) -> Flight {
    let f = fixture();
    let env = Environment::default();
    let layout = StateLayout::of(&f.full);
    let mut law = Baseline::new(f.design.clone());
    let m0 = Measurement::from_state(&layout, &f.projection, &f.trim.state, 0.0).unwrap();
    let start = law.reset_from(&m0, &f.trim.controls).unwrap();
    let setpoint = change(&start);
    let mut sim =
        MultiRate::new(&f.full, &f.trim.state, &f.trim.controls, &env, MultiRateOptions::default()).unwrap();
    let steps = (duration_s / DT).round() as usize;
    let mut flight = Flight {
        time: Vec::with_capacity(steps),
        theta: Vec::with_capacity(steps),
        phi: Vec::with_capacity(steps),
        altitude: Vec::with_capacity(steps),
        airspeed: Vec::with_capacity(steps),
        peak_surfaces: [0.0; 3],
        start,
    };
    for _ in 0..steps {
        let m = Measurement::from_state(&layout, &f.projection, sim.state(), sim.time()).unwrap();
        let u = law.command(&m, &setpoint).unwrap();
        for (peak, s) in flight.peak_surfaces.iter_mut().zip(u.surfaces()) {
            *peak = peak.max(s.abs());
        }
        sim.step(&f.full, &u, &env).unwrap();
        let m = Measurement::from_state(&layout, &f.projection, sim.state(), sim.time()).unwrap();
        flight.time.push(m.time_s);
        flight.theta.push(m.euler_rad[1]);
        flight.phi.push(m.euler_rad[0]);
        flight.altitude.push(m.altitude());
        flight.airspeed.push(m.airspeed());
    }
    flight
}

impl Flight {
    fn max_deviation(&self, series: &[f64], target: f64, from_s: f64) -> f64 {
        self.time
            .iter()
            .zip(series)
            .filter(|(t, _)| **t >= from_s - 1e-9)
            .map(|(_, v)| (v - target).abs())
            .fold(0.0, f64::max)
    }

    fn at(&self, series: &[f64], t_s: f64) -> f64 {
        let k = self.time.iter().position(|t| *t >= t_s - 1e-9).unwrap_or(self.time.len() - 1);
        series[k]
    }

    fn peak_surface_deg(&self) -> f64 {
        deg(self.peak_surfaces.iter().copied().fold(0.0, f64::max))
    }
}

const SURFACE_LIMIT_DEG: f64 = 15.0;

#[test]
fn trim_hold_stays_put() {
    let started = Instant::now();
    let flight = fly(10.0, |start| *start);
    let pitch = deg(flight.max_deviation(&flight.theta, flight.start.theta_rad, 0.0));
    let altitude = flight.max_deviation(&flight.altitude, flight.start.altitude_m, 0.0);
    println!(
        "trim hold 10 s: max |dtheta| {pitch:.2e} deg, max |dh| {altitude:.2e} m, max |dV| {:.2e} m/s ({:.1} s wall)",
        flight.max_deviation(&flight.airspeed, flight.start.airspeed_m_s, 0.0),
        started.elapsed().as_secs_f64()
    );
    assert!(pitch < 0.01, "pitch wandered {pitch} deg");
    assert!(altitude < 0.5, "altitude wandered {altitude} m");
}

#[test]
fn pitch_step_of_two_degrees_is_tracked() {
    let started = Instant::now();
    let step = 2f64.to_radians();
    let flight = fly(8.0, |start| Setpoint { theta_rad: start.theta_rad + step, ..*start });
    let target = flight.start.theta_rad + step;
    // Within 10 % of the step from 5 s on (to 8 s: later the altitude hold takes the
    // pitch back, by design).
    let error = flight.max_deviation(&flight.theta, target, 5.0);
    let rise =
        flight.time.iter().zip(&flight.theta).find(|(_, th)| **th - flight.start.theta_rad >= 0.9 * step);
    let overshoot = flight.theta.iter().map(|th| th - target).fold(f64::NEG_INFINITY, f64::max).max(0.0);
    println!(
        "pitch step 2 deg: 90 % at {:.2} s, overshoot {:.3} deg, dtheta(5 s) {:.3} deg, max error 5-8 s {:.3} deg, \
         dh(8 s) {:.1} m, peak surface {:.2} deg ({:.1} s wall)",
        rise.map(|(t, _)| *t).unwrap_or(f64::NAN),
        deg(overshoot),
        deg(flight.at(&flight.theta, 5.0) - flight.start.theta_rad),
        deg(error),
        flight.at(&flight.altitude, 8.0) - flight.start.altitude_m,
        flight.peak_surface_deg(),
        started.elapsed().as_secs_f64()
    );
    assert!(error <= 0.1 * step, "pitch error {} deg after 5 s", deg(error));
    assert!(flight.peak_surface_deg() <= SURFACE_LIMIT_DEG);
}

#[test]
fn thirty_degree_bank_is_tracked_at_constant_altitude_and_speed() {
    let started = Instant::now();
    let bank = 30f64.to_radians();
    let flight = fly(12.0, |start| Setpoint { phi_rad: bank, ..*start });
    let bank_error = flight.max_deviation(&flight.phi, bank, 10.0);
    let altitude = flight.max_deviation(&flight.altitude, flight.start.altitude_m, 0.0);
    let airspeed = flight.max_deviation(&flight.airspeed, flight.start.airspeed_m_s, 0.0);
    println!(
        "bank 30 deg: phi(5 s) {:.2} deg, phi(10 s) {:.2} deg, max |phi - 30| 10-12 s {:.3} deg, max |dh| {:.2} m, \
         max |dV| {:.3} m/s, peak |da| {:.2} |de| {:.2} |dr| {:.2} deg ({:.1} s wall)",
        deg(flight.at(&flight.phi, 5.0)),
        deg(flight.at(&flight.phi, 10.0)),
        deg(bank_error),
        altitude,
        airspeed,
        deg(flight.peak_surfaces[0]),
        deg(flight.peak_surfaces[1]),
        deg(flight.peak_surfaces[2]),
        started.elapsed().as_secs_f64()
    );
    assert!(deg(bank_error) <= 2.0, "bank error {} deg after 10 s", deg(bank_error));
    assert!(altitude <= 30.0, "altitude deviation {altitude} m");
    assert!(airspeed <= 3.0, "airspeed deviation {airspeed} m/s");
    assert!(flight.peak_surface_deg() <= SURFACE_LIMIT_DEG, "surface {} deg", flight.peak_surface_deg());
}

/// The excursions the design allows, for comparing commands channel by channel.
fn scaled_difference(a: &Controls, b: &Controls) -> f64 {
    let w = BaselineWeights::default();
    let scale = [w.thrust_n, w.aileron_rad, w.elevator_rad, w.rudder_rad];
    a.to_array().iter().zip(b.to_array()).zip(scale).map(|((x, y), s)| (x - y).abs() / s).fold(0.0, f64::max)
}

#[test]
fn bumpless_start_reproduces_the_last_command() {
    let f = fixture();
    let layout = StateLayout::of(&f.full);
    let m = Measurement::from_state(&layout, &f.projection, &f.trim.state, 0.0).unwrap();
    // At trim the first command equals the trim controls (the full model's trim differs from
    // the reduced design model's: the integrators absorb the difference).
    let mut law = Baseline::new(f.design.clone());
    let setpoint = law.reset_from(&m, &f.trim.controls).unwrap();
    let first = law.command(&m, &setpoint).unwrap();
    let bump = scaled_difference(&first, &f.trim.controls);
    println!("bumpless start at trim: {bump:.2e} of the allowed excursions; {first:?}");
    assert!(bump < 1e-9, "first command {first:?} against {:?}", f.trim.controls);
    let raw = first
        .to_array()
        .iter()
        .zip(f.trim.controls.to_array())
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    assert!(raw < 1e-6, "first command differs by {raw} (SI units)");
    // Also when the last command was off trim in the longitudinal channels.
    let last = Controls {
        thrust_n: f.trim.controls.thrust_n + 3000.0,
        elevator_rad: f.trim.controls.elevator_rad + 0.2f64.to_radians(),
        ..f.trim.controls
    };
    let mut law = Baseline::new(f.design.clone());
    let setpoint = law.reset_from(&m, &last).unwrap();
    let first = law.command(&m, &setpoint).unwrap();
    assert!(scaled_difference(&first, &last) < 1e-9, "first command {first:?} against {last:?}");
    // The following commands stay close: the bump left by the least squares fades with the
    // roll-off (the rudder and aileron carry small gains on the integrators, from the plant's
    // lateral-to-longitudinal coupling).
    let second = law.command(&m, &setpoint).unwrap();
    assert!(scaled_difference(&second, &last) < 1e-3, "second command {second:?} against {last:?}");
}

#[test]
fn bad_inputs_are_refused_and_leave_the_law_unchanged() {
    let f = fixture();
    let layout = StateLayout::of(&f.full);
    let m = Measurement::from_state(&layout, &f.projection, &f.trim.state, 0.0).unwrap();
    let mut law = Baseline::new(f.design.clone());
    let setpoint = law.reset_from(&m, &f.trim.controls).unwrap();
    let before = law.integrators();
    let mut bad = m;
    bad.body_rates_rad_s[1] = f64::NAN;
    assert!(matches!(
        law.command(&bad, &setpoint),
        Err(CommandError::Measurement { field: "body_rates_rad_s", .. })
    ));
    let mut bad = m;
    bad.airspeed_m_s = Some(f64::INFINITY);
    assert!(law.command(&bad, &setpoint).is_err());
    let steep = Setpoint { phi_rad: 80f64.to_radians(), ..setpoint };
    assert!(matches!(law.command(&m, &steep), Err(CommandError::Setpoint { field: "phi_rad", .. })));
    assert!(law.reset_from(&bad, &f.trim.controls).is_err());
    assert_eq!(law.integrators(), before);
    let mut x = f.trim.state.clone();
    x[layout.linear_velocity()] = f64::NAN;
    assert!(Measurement::from_state(&layout, &f.projection, &x, 0.0).is_err());
    // Design inputs.
    let reduced = f.full.reduced(2).unwrap();
    let trim = trim_level_flight(&reduced, &TrimRequest::default()).unwrap();
    let weights = BaselineWeights { pitch_rad: 0.0, ..BaselineWeights::default() };
    assert!(matches!(BaselineDesign::new(&reduced, &trim, DT, weights), Err(DesignError::Weight { .. })));
    assert!(matches!(
        BaselineDesign::new(&reduced, &trim, f64::NAN, BaselineWeights::default()),
        Err(DesignError::SamplePeriod(_))
    ));
    assert!(matches!(
        BaselineDesign::new(&f.full, &f.trim, DT, BaselineWeights::default()),
        Err(DesignError::Model { .. })
    ));
    let three = f.full.reduced(3).unwrap();
    let trim3 = trim_level_flight(&three, &TrimRequest::default()).unwrap();
    assert!(BaselineDesign::new(&three, &trim3, DT, BaselineWeights::default()).is_err());
}

#[test]
fn command_does_not_allocate() {
    let f = fixture();
    let layout = StateLayout::of(&f.full);
    let mut m = Measurement::from_state(&layout, &f.projection, &f.trim.state, 0.0).unwrap();
    let mut law = Baseline::new(f.design.clone());
    let start = law.reset_from(&m, &f.trim.controls).unwrap();
    // A bank setpoint: the shaped bank moves every sample, so the reference is recomputed
    // every sample (the most expensive path).
    let turn = Setpoint { phi_rad: 30f64.to_radians(), ..start };
    let calls = 5000;
    let before = common::allocations();
    let started = Instant::now();
    for k in 0..calls {
        m.time_s = k as f64 * DT;
        m.euler_rad[0] = law.shaped_bank()[0];
        let u = law.command(&m, &turn).unwrap();
        std::hint::black_box(u);
    }
    let per_call = started.elapsed().as_secs_f64() / calls as f64;
    let allocated = common::allocations() - before;
    // Cached reference (setpoint held, bank settled: the plain law).
    let held = start;
    law.command(&m, &held).unwrap();
    let before_held = common::allocations();
    let started = Instant::now();
    for _ in 0..calls {
        std::hint::black_box(law.command(&m, &held).unwrap());
    }
    let per_call_held = started.elapsed().as_secs_f64() / calls as f64;
    let allocated_held = common::allocations() - before_held;
    println!(
        "command: {:.2} us per call while the bank is shaped, {:.3} us with the reference cached",
        per_call * 1e6,
        per_call_held * 1e6
    );
    assert_eq!(allocated, 0, "{allocated} allocations in {calls} commands while the bank is shaped");
    assert_eq!(allocated_held, 0, "{allocated_held} allocations in {calls} commands");
}
