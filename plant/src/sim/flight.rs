//! One flight of a prepared scenario, stepped one coupling period at a time: the integrator,
//! the control path's input delay and the evaluation of what the aircraft shows. `gtm sim`
//! ([`super::run`]), the plant process and the FMU all step this type, so that they fly the
//! same aircraft the same way (docs/model.md §15, docs/runtime.md §1).

use std::borrow::Borrow;

use nalgebra::DVector;

use super::inputs::controls_at;
use super::{initial_state, log_row_of, ControlDelay, Prepared, SimError};
use crate::dynamics::{air_data, flight_data, outputs, Controls, Environment, FlightData, Outputs, Scratch};
use crate::integrate::{DormandPrince, Handoff, MultiRate, MultiRateOptions, Rk4, Tolerances};
use crate::sim::scenario::IntegratorKind;

/// Which integrator a flight uses.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Integration {
    /// The scenario's `[integrator]`: the multi-rate one, or a reference (`gtm sim`).
    AsScenario,
    /// The multi-rate integrator whatever the scenario names, its elastic thread handing off
    /// jobs as `handoff` says and pinned to `elastic_core` (the plant process, the FMU).
    Production {
        /// How the elastic thread waits for its jobs.
        handoff: Handoff,
        /// The core the elastic thread pins itself to.
        elastic_core: Option<usize>,
    },
}

/// The integrator driven one macro step at a time (controls held over the step).
enum Driver {
    MultiRate(Box<MultiRate>),
    Rk4 { rk4: Box<Rk4>, x: DVector<f64>, substeps: usize, h: f64 },
    Dopri { dp: Box<DormandPrince>, x: DVector<f64> },
}

impl Driver {
    fn state(&self) -> &DVector<f64> {
        match self {
            Self::MultiRate(m) => m.state(),
            Self::Rk4 { x, .. } | Self::Dopri { x, .. } => x,
        }
    }
}

/// A flight: the prepared scenario `P` (borrowed or owned), its integrator at the state of
/// step [`Flight::steps`], and the controls that reach the aircraft over the next step.
///
/// A step is two calls: [`Flight::apply`] passes the commanded controls through the
/// scenario's input delay, and [`Flight::advance`] integrates one coupling period with them.
/// Between the two, the outputs ([`Flight::log_row`], [`Flight::flight_data`]) are those of
/// the current state under the controls applied.
pub struct Flight<P: Borrow<Prepared>> {
    prepared: P,
    driver: Driver,
    delay: ControlDelay,
    applied: Controls,
    scratch: Scratch,
    macro_step: f64,
    steps: u64,
    name: &'static str,
}

impl<P: Borrow<Prepared>> Flight<P> {
    /// The flight of `prepared` from its initial state (trim plus `[initial]`), with the trim
    /// controls applied.
    pub fn new(prepared: P, integration: Integration) -> Result<Self, SimError> {
        let p: &Prepared = prepared.borrow();
        let macro_step = 1.0 / p.scenario.integrator.coupling_rate_hz;
        let (driver, name) = driver_for(p, integration, macro_step)?;
        Ok(Self {
            driver,
            delay: p.control_delay(),
            applied: p.trim.controls,
            scratch: Scratch::new(&p.model),
            macro_step,
            steps: 0,
            name,
            prepared,
        })
    }

    /// The prepared scenario flown.
    pub fn prepared(&self) -> &Prepared {
        self.prepared.borrow()
    }

    /// The flight's environment ([`Prepared::environment`]).
    pub fn environment(&self) -> Environment<'_> {
        self.prepared().environment()
    }

    /// The coupling period, s.
    pub fn macro_step(&self) -> f64 {
        self.macro_step
    }

    /// Coupling periods flown.
    pub fn steps(&self) -> u64 {
        self.steps
    }

    /// Simulated time of the current state, s.
    pub fn time(&self) -> f64 {
        self.steps as f64 * self.macro_step
    }

    /// The current state.
    pub fn state(&self) -> &DVector<f64> {
        self.driver.state()
    }

    /// Whether a state variable is no longer finite.
    pub fn diverged(&self) -> bool {
        self.state().iter().any(|v| !v.is_finite())
    }

    /// The controls the scenario's open-loop inputs give at the current time (trim plus the
    /// `[[input]]` signals).
    pub fn open_loop_controls(&self) -> Controls {
        let p = self.prepared();
        controls_at(&p.trim.controls, &p.inputs, self.time())
    }

    /// Takes the controls commanded for the next step and returns those that reach the
    /// aircraft over it: `u` of the input delay's periods earlier (`u` itself without delay).
    pub fn apply(&mut self, u: Controls) -> Controls {
        self.applied = self.delay.pass(u);
        self.applied
    }

    /// The controls applied over the next step.
    pub fn applied(&self) -> Controls {
        self.applied
    }

    /// Integrates one coupling period with the applied controls.
    pub fn advance(&mut self) -> Result<(), SimError> {
        let p: &Prepared = self.prepared.borrow();
        let env = p.environment();
        let (u, t, h) = (&self.applied, self.time(), self.macro_step);
        match &mut self.driver {
            Driver::MultiRate(m) => m.step(&p.model, u, &env).map_err(SimError::Integrator)?,
            Driver::Rk4 { rk4, x, substeps, h: inner } => {
                for k in 0..*substeps {
                    rk4.step(&p.model, x, u, &env, t + k as f64 * *inner, *inner)
                        .map_err(SimError::Dynamics)?;
                }
            }
            Driver::Dopri { dp, x } => {
                dp.advance(&p.model, x, u, &env, t, t + h).map_err(SimError::Dynamics)?
            }
        }
        self.steps += 1;
        Ok(())
    }

    /// The outputs at the current state under `u`.
    pub fn outputs(&mut self, u: &Controls) -> Result<Outputs, SimError> {
        let p: &Prepared = self.prepared.borrow();
        outputs(
            &p.model,
            self.driver.state(),
            u,
            &p.environment(),
            self.steps as f64 * self.macro_step,
            &mut self.scratch,
        )
        .map_err(SimError::Dynamics)
    }

    /// The log row ([`super::log_columns`]) of the current state under the applied controls.
    pub fn log_row(&mut self) -> Result<Vec<f64>, SimError> {
        let u = self.applied;
        let o = self.outputs(&u)?;
        Ok(log_row_of(&self.prepared().model, self.state(), &u, self.time(), &o))
    }

    /// The air data and load factor of the current state under the applied controls. The
    /// multi-rate integrator knows the force it applied over the last step, which saves a
    /// force balance (allocation-free then); the reference integrators evaluate one.
    pub fn flight_data(&mut self) -> Result<FlightData, SimError> {
        let p: &Prepared = self.prepared.borrow();
        let env = p.environment();
        let t = self.steps as f64 * self.macro_step;
        match &self.driver {
            Driver::MultiRate(m) => Ok(air_data(&p.model, m.state(), &m.applied_force(), &env, t)),
            Driver::Rk4 { x, .. } | Driver::Dopri { x, .. } => {
                flight_data(&p.model, x, &self.applied, &env, t, &mut self.scratch)
                    .map_err(SimError::Dynamics)
            }
        }
    }

    /// The multi-rate integrator, when the flight uses it (for its timing and statistics).
    pub fn multirate(&self) -> Option<&MultiRate> {
        match &self.driver {
            Driver::MultiRate(m) => Some(m),
            _ => None,
        }
    }

    /// The integrator's name: `multirate`, `rk4` or `dopri5`.
    pub fn integrator_name(&self) -> &'static str {
        self.name
    }

    /// Innermost steps per coupling period: the elastic sub-steps in use, the RK4 steps, 1
    /// for the adaptive reference (whose own steps are its business).
    pub fn inner_steps(&self) -> usize {
        match &self.driver {
            Driver::MultiRate(m) => m.elastic_substeps(),
            Driver::Rk4 { substeps, .. } => *substeps,
            Driver::Dopri { .. } => 1,
        }
    }

    /// Circular frequency of the stiffest retained vacuum mode, rad/s.
    pub fn stiffest_omega(&self) -> f64 {
        self.prepared().model.modes.omega_squared.last().copied().unwrap_or(0.0).max(0.0).sqrt()
    }

    /// ω_max times the coupling period and times the innermost step.
    pub fn omega_h(&self) -> (f64, f64) {
        let omega_h = self.stiffest_omega() * self.macro_step;
        (omega_h, omega_h / self.inner_steps() as f64)
    }
}

fn driver_for(
    p: &Prepared,
    integration: Integration,
    macro_step: f64,
) -> Result<(Driver, &'static str), SimError> {
    let i = &p.scenario.integrator;
    let x0 = initial_state(p);
    let env = p.environment();
    let multirate = |handoff, elastic_core| -> Result<(Driver, &'static str), SimError> {
        let options = MultiRateOptions {
            coupling_rate_hz: i.coupling_rate_hz,
            elastic_substeps: i.elastic_substeps,
            handoff,
            elastic_core,
        };
        let m =
            MultiRate::new(&p.model, &x0, &p.trim.controls, &env, options).map_err(SimError::Integrator)?;
        Ok((Driver::MultiRate(Box::new(m)), "multirate"))
    };
    match (integration, i.kind) {
        (Integration::Production { handoff, elastic_core }, _) => multirate(handoff, elastic_core),
        (Integration::AsScenario, IntegratorKind::Multirate) => {
            multirate(MultiRateOptions::default().handoff, None)
        }
        (Integration::AsScenario, IntegratorKind::Rk4) => {
            let substeps = (macro_step / i.rk4_step_s).round() as usize;
            let h = macro_step / substeps as f64;
            Ok((Driver::Rk4 { rk4: Box::new(Rk4::new(&p.model)), x: x0, substeps, h }, "rk4"))
        }
        (Integration::AsScenario, IntegratorKind::Dopri5) => {
            let tolerances = Tolerances { relative: i.relative_tolerance, absolute: i.absolute_tolerance };
            Ok((Driver::Dopri { dp: Box::new(DormandPrince::new(&p.model, tolerances)), x: x0 }, "dopri5"))
        }
    }
}
