//! Flutter: the elastic roots of a clamped wing, or of the free aircraft about its trim,
//! followed over airspeed at a fixed density, and where the first one crosses into the right
//! half-plane (docs/model.md §16).
//!
//! At each speed V a clamped wing is held, its body moving at V through still air, and the
//! elastic block of the one right-hand side is linearized by central differences:
//! A_e = ∂(q̇_e, q̈_e, λ̇)/∂(q_e, q̇_e, λ), 2N_e (+ N_λ, the lag states of unsteady strips)
//! square. A free aircraft is trimmed in level flight at V at the request's altitude and its
//! whole state linearized (docs/model.md §10); its rigid-body roots are there but no branch
//! starts from them. Its eigenvalues in the upper half-plane
//! (the complex pairs' upper roots, and every real root) are assigned to branches by
//! continuity: each branch starts at its vacuum mode's root iω_k at V = 0, and at every
//! further speed takes the root nearest its linear extrapolation (nearest pairs first). An
//! assignment that is not clear (a branch's root not at most half as far as the next nearest
//! root) halves the speed step, down to 1/1024 of it. A crossing is found between two speeds
//! where a branch's Re λ goes from at most the neutral tolerance to above it, and bisected
//! to 1e-6 of the speed.

use std::fmt;

use nalgebra::{Complex, DMatrix, DVector};

use crate::atmosphere::isa;
use crate::dynamics::{rhs, Atmosphere, Controls, DynamicsError, Environment, Scratch, StateLayout};
use crate::linalg::central_difference;
use crate::linear::{divergence_dynamic_pressure, eigenvalues, linearize, EigenError};
use crate::modal::describe_modes;
use crate::model::{Model, Support};
use crate::trim::{trim_level_flight, TrimRequest};

/// A root is neutral (on the imaginary axis) while |Re λ| ≤ this share of |λ|: the central
/// differences of the linearization are good to about 1e-8 of |λ|.
pub const NEUTRAL_SHARE: f64 = 1e-6;
/// Central-difference step on the elastic coordinates and their rates.
const STEP: f64 = 1e-6;
/// Speed-step halvings allowed where the assignment of roots is not clear.
const MAX_HALVINGS: u32 = 10;
/// Bisection of a crossing stops at this share of its speed.
const CROSSING_SHARE: f64 = 1e-6;

/// What to sweep: a fixed density and ascending positive airspeeds.
#[derive(Clone, Debug, PartialEq)]
pub struct FlutterRequest {
    /// Air density, kg/m³.
    pub density_kg_m3: f64,
    /// Airspeeds, m/s, ascending.
    pub speeds_m_s: Vec<f64>,
    /// A free aircraft's trim altitude, m (its density is `density_kg_m3`); none for a
    /// clamped wing.
    pub trim_altitude_m: Option<f64>,
}

impl FlutterRequest {
    /// Speeds from `from` to `to` (both included) every `step` m/s.
    pub fn every(density_kg_m3: f64, from: f64, to: f64, step: f64) -> Self {
        let count = if step > 0.0 { ((to - from) / step).floor().max(0.0) as usize + 1 } else { 0 };
        let speeds_m_s = (0..count).map(|k| from + step * k as f64).collect();
        Self { density_kg_m3, speeds_m_s, trim_altitude_m: None }
    }

    /// A free aircraft trimmed in level flight at `altitude_m` (ISA density there) at speeds
    /// from `from` to `to` every `step` m/s.
    pub fn trimmed(altitude_m: f64, from: f64, to: f64, step: f64) -> Self {
        let density = crate::atmosphere::isa(altitude_m).density_kg_m3;
        Self { trim_altitude_m: Some(altitude_m), ..Self::every(density, from, to, step) }
    }

    fn check(&self, support: Support) -> Result<(), FlutterError> {
        let refuse = |reason: String| Err(FlutterError::Request(reason));
        match (support, self.trim_altitude_m) {
            (Support::Clamped, Some(_)) => {
                return refuse("a clamped wing has no trim: leave the trim altitude out".into())
            }
            (Support::Free, None) => {
                return refuse("a free aircraft is swept about its trim: give the trim altitude".into())
            }
            _ => {}
        }
        if !(self.density_kg_m3.is_finite() && self.density_kg_m3 >= 0.0) {
            return refuse(format!("density {}: must be finite and not negative", self.density_kg_m3));
        }
        if self.speeds_m_s.len() < 2 {
            return refuse(format!("{} speeds: at least two are needed", self.speeds_m_s.len()));
        }
        if let Some(v) = self.speeds_m_s.iter().find(|v| !(v.is_finite() && **v > 0.0)) {
            return refuse(format!("speed {v}: must be finite and positive"));
        }
        if self.speeds_m_s.windows(2).any(|w| w[1] <= w[0]) {
            return refuse("the speeds must increase".into());
        }
        Ok(())
    }
}

/// One elastic root followed over the speeds.
#[derive(Clone, Debug, PartialEq)]
pub struct Branch {
    /// Its vacuum mode's number (1-based, as `gtm modes` numbers them).
    pub vacuum_mode: usize,
    /// Its vacuum frequency, rad/s.
    pub vacuum_rad_s: f64,
    /// The vacuum mode's largest strain-energy shares.
    pub description: String,
    /// λ at each requested speed, 1/s.
    pub roots: Vec<Complex<f64>>,
}

impl Branch {
    /// The damping g = 2 Re λ / |Im λ| at speed k (the V–g plot's ordinate; −2ζ for light
    /// damping), infinite for a real root.
    pub fn damping_g(&self, k: usize) -> f64 {
        let l = self.roots[k];
        2.0 * l.re / l.im.abs()
    }
}

/// A branch crossing into instability.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Crossing {
    /// Index of the branch.
    pub branch: usize,
    /// Airspeed of the crossing, m/s.
    pub speed_m_s: f64,
    /// |Im λ| there, rad/s (0: a real root, static divergence).
    pub frequency_rad_s: f64,
}

/// The sweep's result.
#[derive(Clone, Debug, PartialEq)]
pub struct FlutterAnalysis {
    /// The request.
    pub request: FlutterRequest,
    /// Every elastic branch, in vacuum-mode order.
    pub branches: Vec<Branch>,
    /// Every crossing found, by speed.
    pub crossings: Vec<Crossing>,
    /// Branches already unstable at the lowest speed (no crossing is reported for them there).
    pub unstable_at_lowest_speed: Vec<usize>,
    /// Static divergence speed at this density, m/s (none when the wing does not diverge).
    pub divergence_speed_m_s: Option<f64>,
}

impl FlutterAnalysis {
    /// The first crossing with an oscillatory root: the flutter point.
    pub fn flutter(&self) -> Option<Crossing> {
        self.crossings.iter().copied().find(|c| c.frequency_rad_s > 0.0)
    }
}

/// Why a sweep failed.
#[derive(Debug)]
pub enum FlutterError {
    /// The request or the model does not fit.
    Request(String),
    /// The right-hand side.
    Dynamics(DynamicsError),
    /// The eigenvalues.
    Eigen(EigenError),
}

impl fmt::Display for FlutterError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Request(reason) => write!(f, "flutter sweep: {reason}"),
            Self::Dynamics(e) => write!(f, "flutter sweep: {e}"),
            Self::Eigen(e) => write!(f, "flutter sweep: {e}"),
        }
    }
}

impl std::error::Error for FlutterError {}

impl From<DynamicsError> for FlutterError {
    fn from(e: DynamicsError) -> Self {
        Self::Dynamics(e)
    }
}

impl From<EigenError> for FlutterError {
    fn from(e: EigenError) -> Self {
        Self::Eigen(e)
    }
}

/// Sweeps a clamped wing, or a free aircraft about its trim, over the request's speeds.
pub fn flutter_sweep(model: &Model, request: &FlutterRequest) -> Result<FlutterAnalysis, FlutterError> {
    request.check(model.options.support)?;
    let modes = &model.modes;
    let descriptions = describe_modes(model, modes);
    let env = Environment {
        atmosphere: Atmosphere::Constant { density_kg_m3: request.density_kg_m3 },
        gravity: request.trim_altitude_m.is_some(),
        ..Environment::default()
    };
    let mut roots =
        Roots { model, env, trim_altitude_m: request.trim_altitude_m, scratch: Scratch::new(model) };
    let elastic = modes.rigid_modes;
    let descriptions = &descriptions[elastic..];
    let vacuum: Vec<Complex<f64>> =
        modes.omega_squared[elastic..].iter().map(|w2| Complex::new(0.0, w2.max(0.0).sqrt())).collect();
    // (speed, roots) of the last two points tracked: V = 0 (twice, no slope yet) at first. A
    // free aircraft has no trim below its lowest speed: its branches start there, at the
    // roots nearest the vacuum ones.
    let mut track = [(0.0, vacuum.clone()), (0.0, vacuum.clone())];
    if request.trim_altitude_m.is_some() {
        let v0 = request.speeds_m_s[0];
        let first = assign_nearest(&vacuum, &roots.at(v0)?);
        track = [(v0, first.clone()), (v0, first)];
    }
    let mut at_speeds = Vec::with_capacity(request.speeds_m_s.len());
    for &v in &request.speeds_m_s {
        if v > track[1].0 {
            advance(&mut roots, &mut track, v, 0)?;
        }
        at_speeds.push(track[1].1.clone());
    }
    let branches = vacuum
        .iter()
        .enumerate()
        .map(|(b, l)| Branch {
            vacuum_mode: descriptions[b].number,
            vacuum_rad_s: l.im,
            description: descriptions[b].summary(2),
            roots: at_speeds.iter().map(|r| r[b]).collect(),
        })
        .collect::<Vec<_>>();
    let unstable_at_lowest_speed = (0..branches.len()).filter(|&b| unstable(branches[b].roots[0])).collect();
    let mut crossings = Vec::new();
    for (b, branch) in branches.iter().enumerate() {
        let first = (1..request.speeds_m_s.len())
            .find(|&k| !unstable(branch.roots[k - 1]) && unstable(branch.roots[k]));
        if let Some(k) = first {
            let interval =
                [(request.speeds_m_s[k - 1], branch.roots[k - 1]), (request.speeds_m_s[k], branch.roots[k])];
            crossings.push(bisect(&mut roots, b, interval)?);
        }
    }
    crossings.sort_by(|a, b| a.speed_m_s.total_cmp(&b.speed_m_s));
    let divergence_speed_m_s = divergence_speed(&mut roots, request)?;
    Ok(FlutterAnalysis {
        request: request.clone(),
        branches,
        crossings,
        unstable_at_lowest_speed,
        divergence_speed_m_s,
    })
}

/// Whether λ lies right of the imaginary axis by more than the neutral tolerance.
fn unstable(l: Complex<f64>) -> bool {
    l.re > NEUTRAL_SHARE * l.norm()
}

/// The roots of a clamped wing or of a free aircraft about its trim at a speed.
struct Roots<'a> {
    model: &'a Model,
    env: Environment<'a>,
    /// The free aircraft's trim altitude.
    trim_altitude_m: Option<f64>,
    scratch: Scratch,
}

impl Roots<'_> {
    /// The upper half-plane eigenvalues at speed `v`: of the elastic block of a clamped wing,
    /// of the whole linear model of a free aircraft.
    fn at(&mut self, v: f64) -> Result<Vec<Complex<f64>>, FlutterError> {
        let a = match self.trim_altitude_m {
            None => self.elastic_matrix(v)?,
            Some(_) => {
                let (x0, u0) = self.trimmed_at(v)?;
                linearize(self.model, &x0, &u0, &self.env, LINEARIZATION_STEP)?.a
            }
        };
        Ok(eigenvalues(&a)?
            .into_iter()
            .map(|e| e.value)
            .filter(|l| l.im >= -1e-9 * l.norm().max(1.0))
            .collect())
    }

    /// A_e at speed `v`, about the undeformed wing: the elastic coordinates, their rates and
    /// the aerodynamic lag states of unsteady strips.
    fn elastic_matrix(&mut self, v: f64) -> Result<DMatrix<f64>, FlutterError> {
        let layout = StateLayout::of(self.model);
        let n_e = layout.n_e;
        let size = 2 * n_e + layout.n_lag;
        let index = |k: usize| match k {
            k if k < n_e => StateLayout::ELASTIC + k,
            k if k < 2 * n_e => layout.elastic_rate() + k - n_e,
            k => layout.lag() + k - 2 * n_e,
        };
        let x0 = moving_at(self.model, v);
        let mut x = x0.clone();
        let mut f = DVector::zeros(layout.len());
        let mut a = DMatrix::zeros(size, size);
        for k in 0..size {
            let i = index(k);
            let column = central_difference(STEP, 1.0, |h| {
                x[i] = x0[i] + h;
                rhs(self.model, &x, &Controls::default(), &self.env, 0.0, &mut self.scratch, &mut f)?;
                Ok::<_, DynamicsError>(DVector::from_fn(size, |r, _| f[index(r)]))
            })?;
            x[i] = x0[i];
            a.set_column(k, &column);
        }
        Ok(a)
    }
}

/// Follows every branch from the last tracked speed to `v`, halving the step while the
/// assignment is not clear.
fn advance(
    roots: &mut Roots,
    track: &mut [(f64, Vec<Complex<f64>>); 2],
    v: f64,
    depth: u32,
) -> Result<(), FlutterError> {
    let found = roots.at(v)?;
    let predicted = extrapolate(track, v);
    match assign(&predicted, &found) {
        Some(next) => {
            track.swap(0, 1);
            track[1] = (v, next);
            Ok(())
        }
        None if depth < MAX_HALVINGS => {
            advance(roots, track, 0.5 * (track[1].0 + v), depth + 1)?;
            advance(roots, track, v, depth + 1)
        }
        None => {
            let next = assign_nearest(&predicted, &found);
            track.swap(0, 1);
            track[1] = (v, next);
            Ok(())
        }
    }
}

/// Each branch's root at `v` extrapolated linearly from the last two tracked points.
fn extrapolate(track: &[(f64, Vec<Complex<f64>>); 2], v: f64) -> Vec<Complex<f64>> {
    let [(v0, r0), (v1, r1)] = track;
    let slope = if v1 > v0 { (v - v1) / (v1 - v0) } else { 0.0 };
    r0.iter().zip(r1).map(|(a, b)| b + (b - a) * slope).collect()
}

/// The roots assigned to the branches nearest pair first, when every branch's root is at
/// most half as far from its prediction as the next nearest root; none otherwise.
fn assign(predicted: &[Complex<f64>], found: &[Complex<f64>]) -> Option<Vec<Complex<f64>>> {
    let chosen = assign_nearest(predicted, found);
    let clear = predicted.iter().zip(&chosen).all(|(p, c)| {
        let d = (c - p).norm();
        let next = found.iter().filter(|r| *r != c).map(|r| (r - p).norm()).fold(f64::INFINITY, f64::min);
        d <= 0.5 * next
    });
    clear.then_some(chosen)
}

/// Greedy assignment, nearest (prediction, root) pairs first.
fn assign_nearest(predicted: &[Complex<f64>], found: &[Complex<f64>]) -> Vec<Complex<f64>> {
    let mut pairs: Vec<(f64, usize, usize)> = predicted
        .iter()
        .enumerate()
        .flat_map(|(b, p)| found.iter().enumerate().map(move |(r, l)| ((l - p).norm(), b, r)))
        .collect();
    pairs.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut chosen: Vec<Option<Complex<f64>>> = vec![None; predicted.len()];
    let mut used = vec![false; found.len()];
    for (_, b, r) in pairs {
        if chosen[b].is_none() && !used[r] {
            chosen[b] = Some(found[r]);
            used[r] = true;
        }
    }
    // Fewer roots than branches cannot happen (2N_e eigenvalues, N_e branches): keep the
    // prediction for safety.
    chosen.iter().zip(predicted).map(|(c, p)| c.unwrap_or(*p)).collect()
}

/// Bisects the crossing of branch `b` between `interval`'s two (speed, root) points: at
/// each midpoint the branch is the root nearest the mean of the bracketing ones.
fn bisect(roots: &mut Roots, b: usize, interval: [(f64, Complex<f64>); 2]) -> Result<Crossing, FlutterError> {
    let [(mut lo, mut r_lo), (mut hi, mut r_hi)] = interval;
    while hi - lo > CROSSING_SHARE * hi {
        let mid = 0.5 * (lo + hi);
        let guess = 0.5 * (r_lo + r_hi);
        let found = roots.at(mid)?;
        let r = found.iter().copied().min_by(|a, c| (a - guess).norm().total_cmp(&(c - guess).norm()));
        let Some(r) = r else { break };
        if unstable(r) {
            (hi, r_hi) = (mid, r);
        } else {
            (lo, r_lo) = (mid, r);
        }
    }
    Ok(Crossing { branch: b, speed_m_s: hi, frequency_rad_s: r_hi.im.abs() })
}

impl Roots<'_> {
    /// The free aircraft's trim in level flight at speed `v` and the sweep's altitude.
    fn trimmed_at(&self, v: f64) -> Result<(DVector<f64>, Controls), FlutterError> {
        let altitude_m = self.trim_altitude_m.unwrap_or_default();
        let request = TrimRequest {
            mach: v / isa(altitude_m).speed_of_sound_m_s,
            altitude_m,
            atmosphere: self.env.atmosphere,
            ..TrimRequest::default()
        };
        let trim = trim_level_flight(self.model, &request)
            .map_err(|e| FlutterError::Request(format!("trim at {v} m/s and {altitude_m} m: {e}")))?;
        Ok((trim.state, trim.controls))
    }
}

/// Relative step of the free aircraft's linearization (that of `gtm linearize`).
const LINEARIZATION_STEP: f64 = 1e-6;

/// The undeformed clamped model's state with its body moving at `v` along body x.
fn moving_at(model: &Model, v: f64) -> DVector<f64> {
    let layout = StateLayout::of(model);
    let mut x = DVector::zeros(layout.len());
    x[layout.linear_velocity()] = v;
    x
}

/// V_D = √(2 q_D/ρ) from the static divergence pressure: about the undeformed wing at the
/// highest speed, or about the free aircraft's trim there with its body held.
fn divergence_speed(roots: &mut Roots, request: &FlutterRequest) -> Result<Option<f64>, FlutterError> {
    if request.density_kg_m3 == 0.0 {
        return Ok(None);
    }
    let v = request.speeds_m_s[request.speeds_m_s.len() - 1];
    let x0 = match roots.trim_altitude_m {
        None => moving_at(roots.model, v),
        Some(_) => roots.trimmed_at(v)?.0,
    };
    let q_d = divergence_dynamic_pressure(roots.model, &x0, &roots.env)?;
    Ok(q_d.map(|q| (2.0 * q / request.density_kg_m3).sqrt()))
}
