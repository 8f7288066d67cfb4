//! Batch simulation of a scenario in one process (the simulator the plant process and the FMU
//! drive): the faulty aircraft of `[fault]`, trim, inputs (through the input delay) and wind,
//! the chosen integrator, a decimated log and a summary.

mod flight;
pub mod inputs;
pub mod scenario;
pub mod signals;

use std::fmt;
use std::path::Path;
use std::time::Instant;

use nalgebra::DVector;

use crate::atmosphere::isa;
use crate::data::{AircraftData, AircraftFault};
use crate::dynamics::{outputs, Controls, DynamicsError, Environment, Outputs, Scratch, StateLayout};
use crate::integrate::MultiRateError;
use crate::model::{Model, ModelError, ModelOptions};
use crate::trim::{trim_level_flight, Trim, TrimError, TrimRequest};
use inputs::{design_gust_velocity, ControlInput, DiscreteGust, GustDirection, ScenarioWind, Turbulence};
use scenario::{Scenario, ScenarioError};

pub use flight::{Flight, Integration};

/// Elastic modal amplitudes written to the log.
pub use signals::LOGGED_MODES;

/// Why a simulation could not run.
#[derive(Debug)]
pub enum SimError {
    /// The scenario is invalid.
    Scenario(ScenarioError),
    /// The data set or the model.
    Model(ModelError),
    /// The trim.
    Trim(TrimError),
    /// The production integrator.
    Integrator(MultiRateError),
    /// The equations of motion.
    Dynamics(DynamicsError),
}

impl fmt::Display for SimError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Scenario(e) => write!(f, "{e}"),
            Self::Model(e) => write!(f, "{e}"),
            Self::Trim(e) => write!(f, "{e}"),
            Self::Integrator(e) => write!(f, "{e}"),
            Self::Dynamics(e) => write!(f, "{e}"),
        }
    }
}

impl std::error::Error for SimError {}

impl From<ScenarioError> for SimError {
    fn from(e: ScenarioError) -> Self {
        Self::Scenario(e)
    }
}

/// A scenario made ready to fly: model, trim, inputs and wind.
pub struct Prepared {
    /// The scenario.
    pub scenario: Scenario,
    /// The model flown (with the scenario's fault).
    pub model: Model,
    /// Its trim.
    pub trim: Trim,
    /// Control inputs.
    pub inputs: Vec<ControlInput>,
    /// Gust and turbulence.
    pub wind: ScenarioWind,
    /// The fault the model and the control path carry.
    pub fault: Fault,
}

/// The scenario's `[fault]`, resolved: what was applied to the data set, and the control delay.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Fault {
    /// Applied to the data set before the model was built.
    pub aircraft: AircraftFault,
    /// Transport delay of the controls, s (a whole number of coupling periods).
    pub input_delay_s: f64,
    /// The same delay in coupling periods.
    pub input_delay_steps: usize,
}

impl Prepared {
    /// The flight's environment: ISA, gravity, aerodynamics, and the scenario's gust and
    /// turbulence when it has any (in calm air no strip's wind is evaluated).
    pub fn environment(&self) -> Environment<'_> {
        let calm = self.wind.gust.is_none() && self.wind.turbulence.is_none();
        let wind: Option<&dyn crate::dynamics::WindField> = if calm { None } else { Some(&self.wind) };
        Environment { wind, ..Environment::default() }
    }

    /// A delay line for the controls reaching the integrator, holding the trim controls
    /// until the scenario's input delay has passed.
    pub fn control_delay(&self) -> ControlDelay {
        ControlDelay::new(self.fault.input_delay_steps, self.trim.controls)
    }
}

/// A pure transport delay of whole coupling periods: a ring buffer sized once, so that
/// passing the controls through it allocates nothing.
#[derive(Clone, Debug, PartialEq)]
pub struct ControlDelay {
    /// The controls of the last `len` periods; `next` is the oldest.
    buffer: Vec<Controls>,
    next: usize,
}

impl ControlDelay {
    /// A delay of `steps` periods, initially full of `initial`.
    pub fn new(steps: usize, initial: Controls) -> Self {
        Self { buffer: vec![initial; steps], next: 0 }
    }

    /// Takes this period's controls and returns those of `steps` periods earlier.
    pub fn pass(&mut self, u: Controls) -> Controls {
        let Some(slot) = self.buffer.get_mut(self.next) else {
            return u;
        };
        let delayed = std::mem::replace(slot, u);
        self.next = (self.next + 1) % self.buffer.len();
        delayed
    }
}

/// Builds the model (with the scenario's fault), trims it and resolves the inputs (files
/// relative to `base_dir`).
pub fn prepare(scenario: Scenario, source: &str, base_dir: &Path) -> Result<Prepared, SimError> {
    let fault = Fault {
        aircraft: scenario.fault.aircraft_fault(),
        input_delay_s: scenario.fault.input_delay_s.unwrap_or(0.0),
        input_delay_steps: scenario.fault.input_delay_steps(scenario.integrator.coupling_rate_hz),
    };
    let model = faulty_model(&scenario, &fault.aircraft, source, base_dir)?;
    let request = TrimRequest {
        mach: scenario.trim.mach,
        altitude_m: scenario.trim.altitude_m,
        ..TrimRequest::default()
    };
    let trim = trim_level_flight(&model, &request).map_err(SimError::Trim)?;
    let inputs = scenario.control_inputs(source, base_dir).map_err(SimError::Scenario)?;
    let wind = scenario_wind(&scenario, &trim, &model);
    Ok(Prepared { scenario, model, trim, inputs, wind, fault })
}

/// The scenario's data set with `fault` applied, built as the full or the reduced model.
fn faulty_model(
    scenario: &Scenario,
    fault: &AircraftFault,
    source: &str,
    base_dir: &Path,
) -> Result<Model, SimError> {
    let path = scenario.model.data.as_ref().map(|p| base_dir.join(p));
    let nominal =
        AircraftData::from_file_or_gtm(path.as_deref()).map_err(|e| SimError::Model(ModelError::Data(e)))?;
    let data = fault.apply(&nominal).map_err(|e| ScenarioError {
        source: source.into(),
        field: format!("fault.{}", e.field),
        reason: e.reason,
    })?;
    let options =
        ModelOptions { strip_theory: scenario.model.strip_theory, ..ModelOptions::with_n(scenario.model.n) };
    Model::build_full_or_reduced(data, options, scenario.model.reduced_modes).map_err(SimError::Model)
}

fn scenario_wind(s: &Scenario, trim: &Trim, model: &Model) -> ScenarioWind {
    let altitude = s.trim.altitude_m;
    let nose_x = model.structure.mass_points.p0.iter().map(|p| p.x).fold(f64::NEG_INFINITY, f64::max);
    let gust = s.gust.as_ref().map(|g| {
        let density_ratio = isa(altitude).density_kg_m3 / isa(0.0).density_kg_m3;
        DiscreteGust {
            front_x_m: trim.airspeed_m_s * g.start_s + nose_x,
            gradient_m: g.gradient_m,
            amplitude_m_s: g.amplitude_m_s.unwrap_or_else(|| {
                design_gust_velocity(g.gradient_m, altitude, g.alleviation_factor, density_ratio)
            }),
            direction: if g.direction == "lateral" {
                GustDirection::Lateral
            } else {
                GustDirection::Vertical
            },
        }
    });
    // The aircraft covers about V·T along X; tabulate that stretch with margins, at 0.1 m or
    // coarser so that the table stays under a million samples.
    let (start, end) = (-200.0, 1.5 * trim.airspeed_m_s * s.duration_s + 200.0);
    let spacing = ((end - start) / 1e6).max(0.1);
    let turbulence = s.turbulence.map(|t| {
        Turbulence::von_karman(t.intensity_m_s, t.length_scale_m, t.components, t.seed)
            .tabulate(start, end, spacing)
    });
    ScenarioWind { gust, turbulence }
}

/// Time histories: column names (with units) and rows.
#[derive(Clone, Debug, PartialEq)]
pub struct Log {
    /// Column names, units as suffixes.
    pub columns: Vec<String>,
    /// One row per logged instant.
    pub rows: Vec<Vec<f64>>,
}

impl Log {
    /// The values of the named column.
    pub fn column(&self, name: &str) -> Option<Vec<f64>> {
        let k = self.columns.iter().position(|c| c == name)?;
        Some(self.rows.iter().map(|r| r[k]).collect())
    }

    /// Reads the CSV text [`Self::to_csv`] writes; errors name `source`, the line and the reason.
    pub fn from_csv(text: &str, source: &str) -> Result<Self, String> {
        let mut lines = text.lines();
        let header = lines.next().ok_or_else(|| format!("{source}: empty file"))?;
        let columns: Vec<String> = header.split(',').map(str::to_string).collect();
        let mut rows = Vec::new();
        for (k, line) in lines.enumerate() {
            let row: Result<Vec<f64>, _> = line.split(',').map(str::parse::<f64>).collect();
            let row = row.map_err(|e| format!("{source}: line {}: {e}", k + 2))?;
            if row.len() != columns.len() {
                return Err(format!(
                    "{source}: line {}: {} values for {} columns",
                    k + 2,
                    row.len(),
                    columns.len()
                ));
            }
            rows.push(row);
        }
        Ok(Self { columns, rows })
    }

    /// CSV text with a header line; full precision, so that identical runs give identical files.
    pub fn to_csv(&self) -> String {
        let mut out = self.columns.join(",");
        out.push('\n');
        for row in &self.rows {
            let cells: Vec<String> = row.iter().map(|v| format!("{v:e}")).collect();
            out.push_str(&cells.join(","));
            out.push('\n');
        }
        out
    }
}

/// What a run reports.
#[derive(Clone, Debug, PartialEq)]
pub struct Summary {
    /// Simulated time, s.
    pub sim_time_s: f64,
    /// Wall time of the integration loop, s.
    pub wall_time_s: f64,
    /// Macro steps.
    pub steps: u64,
    /// Integrator name.
    pub integrator: &'static str,
    /// Frequency of the stiffest retained mode, Hz.
    pub stiffest_mode_hz: f64,
    /// ω_max times the macro step and times the innermost step.
    pub omega_h: (f64, f64),
    /// Innermost steps per macro step: the elastic sub-steps in use, the RK4 steps, 1 for the
    /// adaptive reference (whose own steps are its business).
    pub inner_steps: usize,
}

impl Summary {
    /// Simulated over wall time.
    pub fn real_time_factor(&self) -> f64 {
        self.sim_time_s / self.wall_time_s.max(1e-12)
    }
}

/// Runs a prepared scenario ([`Flight`] with the scenario's integrator); `progress` is called
/// with the fraction done (0..1) about a hundred times.
pub fn run(p: &Prepared, progress: &mut dyn FnMut(f64)) -> Result<(Log, Summary), SimError> {
    let s = &p.scenario;
    let mut flight = Flight::new(p, Integration::AsScenario)?;
    let steps = (s.duration_s / flight.macro_step()).round() as u64;
    let log_every = ((s.integrator.coupling_rate_hz / s.output.log_rate_hz).round() as u64).max(1);
    let mut log = Log { columns: log_columns(&p.model), rows: Vec::new() };
    let start = Instant::now();
    let report_every = (steps / 100).max(1);
    for k in 0..=steps {
        flight.apply(flight.open_loop_controls());
        if k % log_every == 0 {
            log.rows.push(flight.log_row()?);
        }
        if k == steps {
            break;
        }
        flight.advance()?;
        if k % report_every == 0 {
            progress(k as f64 / steps as f64);
        }
    }
    progress(1.0);
    let summary = Summary {
        sim_time_s: flight.time(),
        wall_time_s: start.elapsed().as_secs_f64(),
        steps,
        integrator: flight.integrator_name(),
        stiffest_mode_hz: flight.stiffest_omega() / std::f64::consts::TAU,
        omega_h: flight.omega_h(),
        inner_steps: flight.inner_steps(),
    };
    Ok((log, summary))
}

/// The trim state plus the scenario's `[initial]` perturbation.
pub fn initial_state(p: &Prepared) -> DVector<f64> {
    let layout = StateLayout::of(&p.model);
    let mut x = p.trim.state.clone();
    let i = &p.scenario.initial;
    for k in 0..3 {
        x[StateLayout::POSITION + k] += i.position_m[k];
        x[StateLayout::EULER + k] += i.euler_rad[k];
        x[layout.linear_velocity() + k] += i.body_velocity_m_s[k];
        x[layout.angular_velocity() + k] += i.body_rates_rad_s[k];
    }
    x
}

/// The log's signals for `model` ([`signals::log_signals`] with its sensors and up to
/// [`LOGGED_MODES`] modal amplitudes).
pub fn log_signals(model: &Model) -> Vec<signals::Signal> {
    let components = model.sensors.iter().map(|s| s.component.as_str());
    signals::log_signals(components, model.n_e().min(LOGGED_MODES))
}

/// The log's columns, units as suffixes ([`log_signals`]' names).
pub fn log_columns(model: &Model) -> Vec<String> {
    log_signals(model).into_iter().map(|s| s.name).collect()
}

/// One row of the log ([`log_columns`]) at state `x` with controls `u` at time `t`.
pub fn log_row(
    model: &Model,
    x: &DVector<f64>,
    u: &Controls,
    env: &Environment,
    t: f64,
    scratch: &mut Scratch,
) -> Result<Vec<f64>, SimError> {
    let o = outputs(model, x, u, env, t, scratch).map_err(SimError::Dynamics)?;
    Ok(log_row_of(model, x, u, t, &o))
}

/// The log row of [`log_row`] from the outputs `o` already evaluated at `x`, `u`, `t`.
pub fn log_row_of(model: &Model, x: &DVector<f64>, u: &Controls, t: f64, o: &Outputs) -> Vec<f64> {
    let tip: Vec<f64> = o.tip_deflection_m.iter().map(|(_, v)| *v).collect();
    let root: Vec<f64> = o.root_bending_moment_nm.iter().map(|(_, v)| *v).collect();
    let modal = &model.modal_projection * x.rows(StateLayout::ELASTIC, model.n_e());
    let mut row = Vec::with_capacity(24 + tip.len() + root.len() + modal.len());
    signals::SignalValues {
        time_s: t,
        position_ned_m: o.position_ned_m.into(),
        altitude_m: o.altitude_m,
        euler_rad: o.euler_rad.into(),
        body_velocity_m_s: o.body_velocity_m_s.into(),
        body_rates_rad_s: o.body_rates_rad_s.into(),
        alpha_rad: o.alpha_rad,
        beta_rad: o.beta_rad,
        airspeed_m_s: o.airspeed_m_s,
        mach: o.mach,
        load_factor: o.load_factor,
        controls: u.to_array(),
        tip_deflection_m: &tip,
        root_bending_moment_nm: &root,
        modal_amplitude: modal.as_slice(),
    }
    .push_row(&mut row);
    row
}
