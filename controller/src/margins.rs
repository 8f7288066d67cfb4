//! Batch studies of the laws on the linear reduced design model: a loss of control
//! effectiveness and an input delay, and from them a time-delay margin estimate.
//!
//! The plant is the design model itself, x_d,k+1 = Φ δx_d,k + Γ Λ u_k−N (exact ZOH at the
//! law's rate, Λ = diag of the control effectiveness, N whole periods of input delay), flown
//! by the same [`FlightLaw`] the controller process runs. The time-delay margin of a law is
//! the largest delay for which the flight stays bounded and its oscillations do not grow,
//! found by bisection on whole periods. This is an empirical estimate on the linear model
//! (the closed loop is nonlinear in Θ), not a proof: for OCM it levels off as Γ grows, for
//! plain MRAC it falls.

use std::collections::VecDeque;

use nalgebra::{DMatrix, SMatrix, SVector};
use schemas::config::{AdaptiveConfig, Law};
use serde::Serialize;

use crate::adaptive::FlightLaw;
use crate::baseline::{index, BaselineDesign, DesignError, Measurement, Setpoint, DESIGN_STATES, INPUTS};
use crate::lqr::zoh;

/// What to fly on the design model.
#[derive(Clone, Copy, Debug)]
pub struct LinearTrial {
    /// Control effectiveness Λ per control [F_e, δa, δe, δr] (1: nominal).
    pub effectiveness: [f64; INPUTS],
    /// Input delay, whole periods.
    pub delay_steps: usize,
    /// Flight time, s.
    pub duration_s: f64,
    /// Pitch doublet amplitude about trim, rad (+ from 1 s, − from 4 s, trim from 7 s).
    pub pitch_doublet_rad: f64,
    /// Bank setpoint from 8 s to 12 s, rad (0: none).
    pub bank_rad: f64,
}

impl Default for LinearTrial {
    fn default() -> Self {
        Self {
            effectiveness: [1.0, 1.0, 0.5, 1.0],
            delay_steps: 0,
            duration_s: 16.0,
            pitch_doublet_rad: 2f64.to_radians(),
            bank_rad: 0.0,
        }
    }
}

/// What a trial gave.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct TrialResult {
    /// ∫ (θ_ref − θ)² dt against the setpoint, rad² s.
    pub pitch_ise: f64,
    /// ∫ (θ_m − θ)² dt against the reference model, rad² s.
    pub pitch_model_ise: f64,
    /// ∫ (φ_m − φ)² dt against the reference model, rad² s.
    pub bank_model_ise: f64,
    /// ‖Θ‖ at the end.
    pub parameter_norm: f64,
    /// Whether the flight left the bounds or its oscillation grew.
    pub unstable: bool,
}

/// The design model's discrete plant.
struct LinearPlant {
    phi: SMatrix<f64, DESIGN_STATES, DESIGN_STATES>,
    gamma: SMatrix<f64, DESIGN_STATES, INPUTS>,
}

impl LinearPlant {
    fn new(design: &BaselineDesign) -> Result<Self, DesignError> {
        let cl = &design.closed_loop;
        let a = DMatrix::from_fn(DESIGN_STATES, DESIGN_STATES, |i, j| cl.a[(i, j)]);
        let b = DMatrix::from_fn(DESIGN_STATES, INPUTS, |i, j| cl.b[(i, j)]);
        let (phi, gamma) = zoh(&a, &b, cl.dt_s)?;
        Ok(Self { phi: SMatrix::from_fn(|i, j| phi[(i, j)]), gamma: SMatrix::from_fn(|i, j| gamma[(i, j)]) })
    }
}

/// Flies `trial` with `law` (and `config` for the adaptive laws) on the design model of
/// `design`.
pub fn fly_linear(
    design: &BaselineDesign,
    law: Law,
    config: &AdaptiveConfig,
    trial: &LinearTrial,
) -> Result<TrialResult, DesignError> {
    let plant = LinearPlant::new(design)?;
    let mut flight = FlightLaw::new(design.clone(), law, config)?;
    let dt = design.dt_s;
    let trim = design.trim_setpoint();
    let mut x = design.x_trim;
    let lambda = SVector::<f64, INPUTS>::from(trial.effectiveness);
    let u0 = design.u_trim_vector();
    let mut line: VecDeque<SVector<f64, INPUTS>> = std::iter::repeat_n(u0, trial.delay_steps).collect();
    flight
        .reset_from_with(&Measurement::from_design_state(&x, 0.0), &trim, &design.u_trim)
        .map_err(command_error)?;
    let steps = (trial.duration_s / dt).round() as usize;
    let (mut pitch_ise, mut pitch_model_ise, mut bank_model_ise) = (0.0, 0.0, 0.0);
    let (mut middle, mut last) = (0.0, 0.0);
    let mut unstable = false;
    for k in 0..steps {
        let t = k as f64 * dt;
        let sp = Setpoint {
            theta_rad: trim.theta_rad + doublet(t, trial.pitch_doublet_rad),
            phi_rad: if (8.0..12.0).contains(&t) { trial.bank_rad } else { 0.0 },
            ..trim
        };
        let m = Measurement::from_design_state(&x, t);
        let Ok(u) = flight.command(&m, &sp) else {
            unstable = true;
            break;
        };
        line.push_back(SVector::from(u.to_array()));
        let applied = line.pop_front().unwrap_or(u0);
        let du = (applied - u0).component_mul(&lambda);
        x = design.x_trim + plant.phi * (x - design.x_trim) + plant.gamma * du;
        let e = sp.theta_rad - x[index::THETA];
        pitch_ise += e * e * dt;
        pitch_model_ise += flight.model_error()[1].powi(2) * dt;
        bank_model_ise += flight.model_error()[0].powi(2) * dt;
        let rates = (x[index::Q].powi(2) + x[index::P].powi(2)) * dt;
        if 3 * k >= 2 * steps {
            last += rates;
        } else if 3 * k >= steps {
            middle += rates;
        }
        let bounded = (x - design.x_trim).iter().all(|v| v.is_finite())
            && (x[index::THETA] - trim.theta_rad).abs() < 0.5
            && x[index::PHI].abs() < 1.0;
        if !bounded {
            unstable = true;
            break;
        }
    }
    // A growing oscillation: more rate energy in the last third than in the middle one, and
    // more than a settled flight has (1e-8 rad²/s: a 0.1 mrad/s residual).
    unstable |= last > 1.5 * middle && last > 1e-8 * trial.duration_s;
    Ok(TrialResult {
        pitch_ise,
        pitch_model_ise,
        bank_model_ise,
        parameter_norm: flight.parameter_norm(),
        unstable,
    })
}

fn command_error(e: crate::baseline::CommandError) -> DesignError {
    DesignError::Model { reason: format!("linear trial: {e}") }
}

/// The pitch doublet of a [`LinearTrial`]: +a from 1 s, −a from 4 s, 0 from 7 s.
fn doublet(t: f64, a: f64) -> f64 {
    match t {
        t if (1.0..4.0).contains(&t) => a,
        t if (4.0..7.0).contains(&t) => -a,
        _ => 0.0,
    }
}

/// The largest input delay (s, whole periods, at most `max_delay_s`) for which `trial` flown
/// with `law` stays stable; 0 when even the undelayed flight is unstable.
pub fn time_delay_margin(
    design: &BaselineDesign,
    law: Law,
    config: &AdaptiveConfig,
    trial: &LinearTrial,
    max_delay_s: f64,
) -> Result<f64, DesignError> {
    let stable = |n: usize| -> Result<bool, DesignError> {
        Ok(!fly_linear(design, law, config, &LinearTrial { delay_steps: n, ..*trial })?.unstable)
    };
    let (mut lo, mut hi) = (0usize, (max_delay_s / design.dt_s).round() as usize);
    if !stable(lo)? {
        return Ok(0.0);
    }
    if stable(hi)? {
        return Ok(hi as f64 * design.dt_s);
    }
    while hi - lo > 1 {
        let mid = (lo + hi) / 2;
        if stable(mid)? {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    Ok(lo as f64 * design.dt_s)
}

/// One cell of a margin sweep.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct MarginCell {
    /// The law (`mrac` rows have ν = 0).
    pub law: &'static str,
    /// Γ.
    pub gamma: f64,
    /// ν.
    pub nu: f64,
    /// Estimated time-delay margin, s.
    pub time_delay_margin_s: f64,
    /// The undelayed trial.
    pub undelayed: TrialResult,
}

/// Time-delay margins of OCM over `nus` × `gammas` and of MRAC over `gammas`, each on
/// `trial` (the baseline's margin first, Γ = ν = 0).
pub fn margin_sweep(
    design: &BaselineDesign,
    base: &AdaptiveConfig,
    trial: &LinearTrial,
    gammas: &[f64],
    nus: &[f64],
    max_delay_s: f64,
) -> Result<Vec<MarginCell>, DesignError> {
    let cell = |law: Law, gamma: f64, nu: f64| -> Result<MarginCell, DesignError> {
        let config = AdaptiveConfig { gamma: gamma.max(1e-9), nu, ..*base };
        Ok(MarginCell {
            law: law.name(),
            gamma,
            nu,
            time_delay_margin_s: time_delay_margin(design, law, &config, trial, max_delay_s)?,
            undelayed: fly_linear(design, law, &config, trial)?,
        })
    };
    let mut cells = vec![cell(Law::Baseline, 0.0, 0.0)?];
    for &gamma in gammas {
        cells.push(cell(Law::Mrac, gamma, 0.0)?);
        for &nu in nus {
            cells.push(cell(Law::Ocm, gamma, nu)?);
        }
    }
    Ok(cells)
}

/// Γ of the margin study (the default Γ is 0.25).
pub const STUDY_GAMMAS: [f64; 4] = [0.25, 1.0, 4.0, 16.0];
/// ν of the margin study.
pub const STUDY_NUS: [f64; 3] = [0.1, 0.5, 2.0];
/// Largest delay the study looks for, s.
pub const STUDY_MAX_DELAY_S: f64 = 0.4;

/// The trial of a margin study, as reported.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct StudyTrial {
    /// Control effectiveness per control.
    pub effectiveness: [f64; INPUTS],
    /// Flight time, s.
    pub duration_s: f64,
    /// Pitch doublet amplitude, rad.
    pub pitch_doublet_rad: f64,
    /// Largest delay looked for, s.
    pub max_delay_s: f64,
}

/// The time-delay margins of the baseline, MRAC and OCM over [`STUDY_GAMMAS`] × [`STUDY_NUS`]
/// on the default [`LinearTrial`] (elevator effectiveness halved): what `gtm compare` tables
/// and `gtm-controller --margins` writes.
#[derive(Clone, Debug, Serialize)]
pub struct MarginStudy {
    /// The trial.
    pub trial: StudyTrial,
    /// The adaptive parameter bound.
    pub theta_max: f64,
    /// The adaptive input filter, Hz.
    pub filter_hz: f64,
    /// The cells, baseline first.
    pub cells: Vec<MarginCell>,
}

impl MarginStudy {
    /// Runs the study on `design` with the other adaptive settings of `base`.
    pub fn run(design: &BaselineDesign, base: &AdaptiveConfig) -> Result<Self, DesignError> {
        let trial = LinearTrial::default();
        let cells = margin_sweep(design, base, &trial, &STUDY_GAMMAS, &STUDY_NUS, STUDY_MAX_DELAY_S)?;
        Ok(Self {
            trial: StudyTrial {
                effectiveness: trial.effectiveness,
                duration_s: trial.duration_s,
                pitch_doublet_rad: trial.pitch_doublet_rad,
                max_delay_s: STUDY_MAX_DELAY_S,
            },
            theta_max: base.theta_max,
            filter_hz: base.filter_hz,
            cells,
        })
    }
}
