//! One FMU instance: the FMI 2.0 co-simulation state machine around the plant library.
//!
//! The instance flies the same `sim::Flight` as `gtm sim` and the plant process (prepared by
//! `sim::prepare` from a scenario made of the parameters, with the multi-rate integrator) and
//! lays its outputs out with the same `sim::log_row_of`, so that an importer driving it with
//! the inputs of a scenario gets the scenario's log. Nothing is shared between instances.
//!
//! Errors carry the FMI status and a message naming the variable or the call; an error
//! moves the instance to its error phase, from which only gets, `fmi2Reset` and
//! `fmi2FreeInstance` lead on (FMI 2.0, section 4.2.4).

use std::fmt;
use std::path::{Path, PathBuf};

use crate::description::{self as fmi, vr};
use plant::aero::StripTheory;
use plant::dynamics::Controls;
use plant::integrate::Handoff;
use plant::sim::{self, scenario::Scenario, Flight, Integration, Prepared};

/// fmi2Status values.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(i32)]
pub enum Status {
    /// fmi2OK.
    Ok = 0,
    /// fmi2Warning.
    Warning = 1,
    /// fmi2Discard.
    Discard = 2,
    /// fmi2Error.
    Error = 3,
    /// fmi2Fatal.
    Fatal = 4,
}

/// A refused call: the status to return and the message for the logger.
#[derive(Clone, Debug, PartialEq)]
pub struct FmuError {
    /// fmi2Error, or fmi2Discard for a step the FMU cannot take.
    pub status: Status,
    /// What and why.
    pub message: String,
}

impl fmt::Display for FmuError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.message)
    }
}

/// An fmi2Error / fmi3Error with `message`.
pub fn error(message: impl Into<String>) -> FmuError {
    FmuError { status: Status::Error, message: message.into() }
}

/// Where the instance is in the FMI 2.0 co-simulation state machine.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Phase {
    /// After fmi2Instantiate or fmi2Reset.
    Instantiated,
    /// Between fmi2EnterInitializationMode and fmi2ExitInitializationMode.
    Initialization,
    /// Stepping.
    StepComplete,
    /// After fmi2Terminate.
    Terminated,
    /// After an error.
    Error,
}

/// The parameters, as set by the importer.
#[derive(Clone, Debug, PartialEq)]
struct Parameters {
    mach: f64,
    altitude_m: f64,
    coupling_rate_hz: f64,
    n: i32,
    reduced_modes: i32,
    elastic_substeps: i32,
    data_file: String,
    strip_theory: String,
}

impl Default for Parameters {
    fn default() -> Self {
        Self {
            mach: 0.8,
            altitude_m: 9144.0,
            coupling_rate_hz: 1000.0,
            n: 5,
            reduced_modes: 0,
            elastic_substeps: plant::integrate::DEFAULT_ELASTIC_SUBSTEPS as i32,
            data_file: String::new(),
            strip_theory: StripTheory::default().name().to_string(),
        }
    }
}

/// The flight being simulated, and its outputs.
struct Run {
    flight: Flight<Box<Prepared>>,
    /// Output slot of each log column after time (None: a column the FMU does not carry).
    slots: Vec<Option<usize>>,
    outputs: Vec<f64>,
    /// Whether `outputs` are those of the current state and inputs.
    fresh: bool,
    parameters: Parameters,
}

/// One instance.
pub struct Instance {
    resources: Option<PathBuf>,
    parameters: Parameters,
    inputs: [f64; 4],
    start_time: f64,
    phase: Phase,
    run: Option<Run>,
    output_count: usize,
}

impl Instance {
    /// A new instance whose resources (the notional GTM data set) are in `resources`.
    pub fn new(resources: Option<PathBuf>) -> Self {
        Self {
            resources,
            parameters: Parameters::default(),
            inputs: [0.0; 4],
            start_time: 0.0,
            phase: Phase::Instantiated,
            run: None,
            output_count: fmi::output_names().len(),
        }
    }

    /// The phase.
    pub fn phase(&self) -> Phase {
        self.phase
    }

    /// Simulation time: the start time plus the macro steps taken.
    pub fn time(&self) -> f64 {
        self.run.as_ref().map_or(self.start_time, |r| self.start_time + r.flight.time())
    }

    /// Runs `f`; an error moves the instance to its error phase.
    fn guarded<T>(&mut self, f: impl FnOnce(&mut Self) -> Result<T, FmuError>) -> Result<T, FmuError> {
        let result = f(self);
        if let Err(e) = &result {
            if e.status == Status::Error || e.status == Status::Fatal {
                self.phase = Phase::Error;
            }
        }
        result
    }

    fn expect_phase(&self, call: &str, allowed: &[Phase]) -> Result<(), FmuError> {
        if allowed.contains(&self.phase) {
            Ok(())
        } else {
            Err(error(format!("{call}: not allowed in the {:?} phase", self.phase)))
        }
    }

    /// fmi2SetupExperiment.
    pub fn setup_experiment(&mut self, start_time: f64, stop_time: Option<f64>) -> Result<(), FmuError> {
        self.guarded(|s| {
            s.expect_phase("SetupExperiment", &[Phase::Instantiated])?;
            if !start_time.is_finite() || stop_time.is_some_and(|t| !(t.is_finite() && t >= start_time)) {
                return Err(error(format!("SetupExperiment: start {start_time}, stop {stop_time:?}")));
            }
            s.start_time = start_time;
            Ok(())
        })
    }

    /// fmi2EnterInitializationMode.
    pub fn enter_initialization(&mut self) -> Result<(), FmuError> {
        self.guarded(|s| {
            s.expect_phase("EnterInitializationMode", &[Phase::Instantiated])?;
            s.phase = Phase::Initialization;
            Ok(())
        })
    }

    /// fmi2ExitInitializationMode: builds the model and trims it (the parameters are final).
    pub fn exit_initialization(&mut self) -> Result<(), FmuError> {
        self.guarded(|s| {
            s.expect_phase("ExitInitializationMode", &[Phase::Initialization])?;
            s.build()?;
            s.phase = Phase::StepComplete;
            Ok(())
        })
    }

    /// fmi2Terminate.
    pub fn terminate(&mut self) -> Result<(), FmuError> {
        self.guarded(|s| {
            s.expect_phase("Terminate", &[Phase::StepComplete])?;
            s.phase = Phase::Terminated;
            Ok(())
        })
    }

    /// fmi2Reset: as if just instantiated (parameters and inputs back to their start values).
    pub fn reset(&mut self) {
        *self = Self::new(self.resources.take());
    }

    /// The flight for the current parameters, built now if it is missing or stale.
    fn build(&mut self) -> Result<&mut Run, FmuError> {
        if self.run.as_ref().is_none_or(|r| r.parameters != self.parameters) {
            self.run = None;
            self.run = Some(self.new_run()?);
        }
        self.run.as_mut().ok_or_else(|| error("no flight"))
    }

    fn data_path(&self) -> Result<PathBuf, FmuError> {
        let p = &self.parameters;
        let resources = self.resources.as_deref();
        if p.data_file.is_empty() {
            let dir = resources.ok_or_else(|| {
                error("data_file: empty and no resource location given to fmi2Instantiate (the notional GTM is there)")
            })?;
            return Ok(dir.join("gtm_notional.json"));
        }
        let path = Path::new(&p.data_file);
        Ok(match resources {
            Some(dir) if path.is_relative() => dir.join(path),
            _ => path.to_path_buf(),
        })
    }

    /// The scenario the parameters describe (checked as a scenario file is: the error names
    /// the parameter).
    fn scenario(&self) -> Result<Scenario, FmuError> {
        let p = &self.parameters;
        for (name, v) in [
            ("trim_mach", p.mach),
            ("trim_altitude_m", p.altitude_m),
            ("coupling_rate_hz", p.coupling_rate_hz),
        ] {
            if !v.is_finite() {
                return Err(error(format!("{name} = {v}: not a finite number")));
            }
        }
        if p.n < 1 || p.reduced_modes < 0 || p.elastic_substeps < 1 {
            return Err(error(format!(
                "n = {}, reduced_modes = {}, elastic_substeps = {}: n and elastic_substeps must be positive, reduced_modes not negative",
                p.n, p.reduced_modes, p.elastic_substeps
            )));
        }
        let strip_theory = StripTheory::parse(&p.strip_theory).ok_or_else(|| {
            error(format!(
                "strip_theory = {:?}: not one of quasi_steady, unsteady, unsteady_four_state",
                p.strip_theory
            ))
        })?;
        let data = self.data_path()?;
        let reduced = if p.reduced_modes > 0 {
            format!("reduced_modes = {}\n", p.reduced_modes)
        } else {
            String::new()
        };
        let text = format!(
            "name = \"FMU\"\nduration_s = 1.0\n[model]\nn = {}\n{reduced}strip_theory = \"{}\"\ndata = {:?}\n[trim]\nmach = {:?}\naltitude_m = {:?}\n[integrator]\ncoupling_rate_hz = {:?}\nelastic_substeps = {}\n",
            p.n,
            strip_theory.name(),
            data.display().to_string(),
            p.mach,
            p.altitude_m,
            p.coupling_rate_hz,
            p.elastic_substeps
        );
        Scenario::from_toml_str(&text, "FMU parameters").map_err(|e| error(parameter_message(&e.to_string())))
    }

    fn new_run(&self) -> Result<Run, FmuError> {
        let scenario = self.scenario()?;
        let prepared = sim::prepare(scenario, "FMU parameters", Path::new("/"))
            .map_err(|e| error(parameter_message(&e.to_string())))?;
        let integration = Integration::Production { handoff: Handoff::PACED, elastic_core: None };
        let flight =
            Flight::new(Box::new(prepared), integration).map_err(|e| error(format!("integrator: {e}")))?;
        let names = fmi::output_names();
        let columns = sim::log_columns(&flight.prepared().model);
        let slots = columns[1..].iter().map(|c| names.iter().position(|n| n == c)).collect();
        Ok(Run {
            flight,
            slots,
            outputs: vec![0.0; self.output_count],
            fresh: false,
            parameters: self.parameters.clone(),
        })
    }

    /// The controls applied over the next step: trim plus the inputs.
    fn controls(trim: &Controls, inputs: &[f64; 4]) -> Controls {
        let mut u = trim.to_array();
        for (k, d) in inputs.iter().enumerate() {
            u[k] += d;
        }
        Controls::from_array(u)
    }

    /// fmi2DoStep from `t` over `h`: whole macro steps of the multi-rate integrator.
    pub fn do_step(&mut self, t: f64, h: f64) -> Result<(), FmuError> {
        self.guarded(|s| {
            s.expect_phase("DoStep", &[Phase::StepComplete])?;
            let start = s.start_time;
            let inputs = s.inputs;
            let run = s.run.as_mut().ok_or_else(|| error("DoStep: no flight"))?;
            let flight = &mut run.flight;
            let big_h = flight.macro_step();
            let now = start + flight.time();
            if !(t.is_finite() && (t - now).abs() <= 1e-6 * big_h) {
                return Err(error(format!("DoStep: communication point {t} s, but the FMU is at {now} s")));
            }
            let count = (h / big_h).round();
            if !(h.is_finite() && count >= 1.0 && (count * big_h - h).abs() <= 1e-6 * big_h) {
                return Err(error(format!(
                    "DoStep: step {h} s is not a whole number of macro steps of {big_h} s (1/coupling_rate_hz)"
                )));
            }
            let u = Self::controls(&flight.prepared().trim.controls, &inputs);
            for _ in 0..count as u64 {
                flight.apply(u);
                flight.advance().map_err(|e| error(format!("DoStep: {e}")))?;
            }
            if flight.diverged() {
                return Err(error(format!("DoStep: the flight diverged before {} s", start + flight.time())));
            }
            run.fresh = false;
            Ok(())
        })
    }

    /// Checks that the variable `value_reference` (a parameter or an input) may be set now.
    fn settable(&self, call: &str, value_reference: u32, parameter: bool) -> Result<(), FmuError> {
        let allowed: &[Phase] = if parameter {
            &[Phase::Instantiated, Phase::Initialization]
        } else {
            &[Phase::Instantiated, Phase::Initialization, Phase::StepComplete]
        };
        if allowed.contains(&self.phase) {
            Ok(())
        } else {
            let name = variable_name(value_reference, call == "SetReal");
            let kind = if parameter { "a parameter" } else { "an input" };
            Err(error(format!("{call} {name}: {kind} cannot be set in the {:?} phase", self.phase)))
        }
    }

    /// fmi2SetReal of one variable.
    pub fn set_real(&mut self, value_reference: u32, value: f64) -> Result<(), FmuError> {
        self.guarded(|s| {
            let name = variable_name(value_reference, true);
            if !value.is_finite() {
                return Err(error(format!("SetReal {name}: {value} is not a finite number")));
            }
            match value_reference {
                vr::MACH | vr::ALTITUDE | vr::COUPLING_RATE => {
                    s.settable("SetReal", value_reference, true)?;
                    let p = &mut s.parameters;
                    *match value_reference {
                        vr::MACH => &mut p.mach,
                        vr::ALTITUDE => &mut p.altitude_m,
                        _ => &mut p.coupling_rate_hz,
                    } = value;
                }
                r if (vr::INPUTS..vr::INPUTS + 4).contains(&r) => {
                    s.settable("SetReal", value_reference, false)?;
                    s.inputs[(r - vr::INPUTS) as usize] = value;
                    if let Some(run) = &mut s.run {
                        run.fresh = false;
                    }
                }
                _ => {
                    return Err(error(format!(
                        "SetReal {name}: not a settable Real (only parameters and inputs are)"
                    )))
                }
            }
            Ok(())
        })
    }

    /// fmi2SetInteger of one variable.
    pub fn set_integer(&mut self, value_reference: u32, value: i32) -> Result<(), FmuError> {
        self.guarded(|s| {
            s.settable("SetInteger", value_reference, true)?;
            let p = &mut s.parameters;
            *match value_reference {
                vr::N => &mut p.n,
                vr::REDUCED_MODES => &mut p.reduced_modes,
                vr::ELASTIC_SUBSTEPS => &mut p.elastic_substeps,
                _ => return Err(error(format!("SetInteger {value_reference}: no such Integer variable"))),
            } = value;
            Ok(())
        })
    }

    /// fmi2SetString of one variable.
    pub fn set_string(&mut self, value_reference: u32, value: &str) -> Result<(), FmuError> {
        self.guarded(|s| {
            s.settable("SetString", value_reference, true)?;
            *match value_reference {
                vr::DATA_FILE => &mut s.parameters.data_file,
                vr::STRIP_THEORY => &mut s.parameters.strip_theory,
                _ => return Err(error(format!("SetString {value_reference}: no such String variable"))),
            } = value.to_string();
            Ok(())
        })
    }

    /// fmi2GetReal of one variable.
    pub fn get_real(&mut self, value_reference: u32) -> Result<f64, FmuError> {
        self.guarded(|s| {
            let p = &s.parameters;
            match value_reference {
                vr::TIME => return Ok(s.time()),
                vr::MACH => return Ok(p.mach),
                vr::ALTITUDE => return Ok(p.altitude_m),
                vr::COUPLING_RATE => return Ok(p.coupling_rate_hz),
                r if (vr::INPUTS..vr::INPUTS + 4).contains(&r) => {
                    return Ok(s.inputs[(r - vr::INPUTS) as usize])
                }
                _ => {}
            }
            let is_trim = (vr::TRIM..vr::TRIM + 6).contains(&value_reference);
            let output =
                value_reference.checked_sub(vr::OUTPUTS).map(|k| k as usize).filter(|k| *k < s.output_count);
            if !is_trim && output.is_none() {
                return Err(error(format!("GetReal {value_reference}: no such Real variable")));
            }
            s.expect_phase(
                "GetReal of a calculated variable",
                &[Phase::Initialization, Phase::StepComplete, Phase::Terminated, Phase::Error],
            )?;
            let start = s.start_time;
            let inputs = s.inputs;
            let run = s.build()?;
            if is_trim {
                let t = &run.flight.prepared().trim;
                let c = t.controls.to_array();
                let values = [c[0], c[1], c[2], c[3], t.theta_rad, t.airspeed_m_s];
                return Ok(values[(value_reference - vr::TRIM) as usize]);
            }
            run.refresh(start, &inputs)?;
            Ok(run.outputs[output.unwrap_or(0)])
        })
    }

    /// fmi2GetInteger of one variable.
    pub fn get_integer(&self, value_reference: u32) -> Result<i32, FmuError> {
        let p = &self.parameters;
        match value_reference {
            vr::N => Ok(p.n),
            vr::REDUCED_MODES => Ok(p.reduced_modes),
            vr::ELASTIC_SUBSTEPS => Ok(p.elastic_substeps),
            _ => Err(error(format!("GetInteger {value_reference}: no such Integer variable"))),
        }
    }

    /// fmi2GetString of one variable.
    pub fn get_string(&self, value_reference: u32) -> Result<&str, FmuError> {
        match value_reference {
            vr::DATA_FILE => Ok(&self.parameters.data_file),
            vr::STRIP_THEORY => Ok(&self.parameters.strip_theory),
            _ => Err(error(format!("GetString {value_reference}: no such String variable"))),
        }
    }
}

impl Run {
    /// The outputs at the current state with the current inputs (one evaluation of
    /// `dynamics::outputs`, laid out by `sim::log_row_of`).
    fn refresh(&mut self, start_time: f64, inputs: &[f64; 4]) -> Result<(), FmuError> {
        if self.fresh {
            return Ok(());
        }
        let f = &mut self.flight;
        let u = Instance::controls(&f.prepared().trim.controls, inputs);
        let t = start_time + f.time();
        let o = f.outputs(&u).map_err(|e| error(format!("outputs at {t} s: {e}")))?;
        let row = sim::log_row_of(&f.prepared().model, f.state(), &u, t, &o);
        self.outputs.fill(0.0);
        for (value, slot) in row[1..].iter().zip(&self.slots) {
            if let Some(k) = slot {
                self.outputs[*k] = *value;
            }
        }
        let extra = [
            o.cg_position_ned_m.x,
            o.cg_position_ned_m.y,
            o.cg_position_ned_m.z,
            o.cg_velocity_ned_m_s.x,
            o.cg_velocity_ned_m_s.y,
            o.cg_velocity_ned_m_s.z,
            o.kinetic_energy_j,
            o.strain_energy_j,
        ];
        // The extra outputs come last ([`fmi::outputs`]).
        let first = self.outputs.len() - extra.len();
        self.outputs[first..].copy_from_slice(&extra);
        self.fresh = true;
        Ok(())
    }
}

/// A parameter error, with the scenario field named as the FMU's parameter.
fn parameter_message(message: &str) -> String {
    let renamed = message
        .replace("model.reduced_modes", "reduced_modes")
        .replace("model.n", "n")
        .replace("model.data", "data_file")
        .replace("trim.mach", "trim_mach")
        .replace("trim.altitude_m", "trim_altitude_m")
        .replace("integrator.coupling_rate_hz", "coupling_rate_hz")
        .replace("integrator.elastic_substeps", "elastic_substeps");
    format!("parameters: {renamed}")
}

/// The name of a variable for messages.
fn variable_name(value_reference: u32, real: bool) -> String {
    fmi::variables()
        .into_iter()
        .find(|v| {
            v.value_reference == value_reference
                && real == matches!(v.start, fmi::Start::Real(_) | fmi::Start::RealCalculated)
        })
        .map_or_else(|| format!("value reference {value_reference}"), |v| format!("'{}'", v.name))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn resources() -> Option<PathBuf> {
        Some(Path::new(env!("CARGO_MANIFEST_DIR")).join("../../plant/data"))
    }

    fn initialized() -> Instance {
        let mut i = Instance::new(resources());
        i.set_integer(vr::N, 2).unwrap();
        i.setup_experiment(0.0, None).unwrap();
        i.enter_initialization().unwrap();
        i.exit_initialization().unwrap();
        i
    }

    #[test]
    fn calls_out_of_order_and_bad_values_are_errors_with_a_message() {
        let mut i = Instance::new(resources());
        let e = i.do_step(0.0, 0.001).unwrap_err();
        assert!(e.message.contains("DoStep") && i.phase() == Phase::Error, "{e}");
        i.reset();
        i.set_integer(vr::N, 0).unwrap();
        i.enter_initialization().unwrap();
        let e = i.exit_initialization().unwrap_err();
        assert!(e.message.contains("n"), "{e}");
        i.reset();
        let e = i.set_real(vr::OUTPUTS, 1.0).unwrap_err();
        assert!(e.message.contains("X_m"), "{e}");
        let mut i = initialized();
        let e = i.set_real(vr::MACH, 0.7).unwrap_err();
        assert!(e.message.contains("cannot be set"), "{e}");
        let mut i = initialized();
        let e = i.do_step(0.0, 0.0015).unwrap_err();
        assert!(e.message.contains("whole number of macro steps"), "{e}");
    }

    #[test]
    fn the_fmu_starts_at_trim_and_holds_it() {
        let mut i = initialized();
        let theta0 = i.get_real(vr::OUTPUTS + 4).unwrap();
        assert!((theta0 - i.get_real(vr::TRIM + 4).unwrap()).abs() < 1e-12);
        // The centre of mass flies with the body origin, about 9 km up; the energy is that
        // of a transport at Mach 0.8.
        let first = vr::OUTPUTS + fmi::log_outputs() as u32;
        let (altitude, cg_down) = (i.get_real(vr::OUTPUTS + 2).unwrap(), i.get_real(first + 2).unwrap());
        assert!((altitude + cg_down).abs() < 30.0, "CG {cg_down} m down, altitude {altitude} m");
        let airspeed = i.get_real(vr::TRIM + 5).unwrap();
        let kinetic = i.get_real(first + 6).unwrap();
        assert!(kinetic > 0.5 * 1e4 * airspeed * airspeed, "kinetic energy {kinetic} J");
        for k in 0..20 {
            i.do_step(k as f64 * 0.005, 0.005).unwrap();
        }
        assert!((i.get_real(vr::OUTPUTS + 4).unwrap() - theta0).abs() < 1e-6);
    }
}
