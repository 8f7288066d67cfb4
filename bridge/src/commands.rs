//! Ground-station commands as reference setpoints for the controller.
//!
//! A command replaces the reference profile in force from the current simulation time on:
//! the new profile starts at the setpoint then in force and moves to the commanded one
//! (future points of the scenario's profile are superseded; the other quantities hold).
//!
//! - COMMAND_LONG `MAV_CMD_DO_CHANGE_SPEED` (speed type 0, airspeed): the airspeed ramps at
//!   `speed_rate_m_s2`.
//! - COMMAND_LONG `MAV_CMD_DO_CHANGE_ALTITUDE` (frame `MAV_FRAME_GLOBAL`, above mean sea
//!   level, or `MAV_FRAME_GLOBAL_RELATIVE_ALT`, above home): a climb or descent at
//!   `climb_rate_m_s`. The controller reads a pitch setpoint away from level flight as a climb
//!   on γ = θ − θ_level and holds altitude only loosely (`controller::baseline`), so the
//!   altitude change is flown as a pitch pulse: θ rises by γ = asin(ḣ/V) over τ = 2 s, holds,
//!   and returns over τ, timed so that V ∫ sin γ dt is the change, while the altitude
//!   setpoint follows the same path (a short change lowers γ instead).
//! - SET_ATTITUDE_TARGET (unless its type mask ignores the attitude): the pitch and bank of
//!   its quaternion, reached at `attitude_rate_rad_s`.
//! - MANUAL_CONTROL: pitch (x, forward = nose down) and roll (y, right = right bank) sticks
//!   of ±1000 as pitch offsets of ±`manual_pitch_rad` from the pitch setpoint when the
//!   sticks were first moved and bank angles of ±`manual_bank_rad`.
//!
//! Every COMMAND_LONG addressed to this system is answered with a COMMAND_ACK:
//! `ACCEPTED`, `DENIED` (a value outside the setpoint limits of
//! [`schemas::check::SETPOINT_LIMITS`]), `TEMPORARILY_REJECTED` (no plant state yet) or
//! `UNSUPPORTED` (another command, speed type or frame).

use mavlink::dialects::common::{
    AttitudeTargetTypemask, MavCmd, MavFrame, MavMessage, MavResult, COMMAND_ACK_DATA, COMMAND_LONG_DATA,
    MANUAL_CONTROL_DATA, SET_ATTITUDE_TARGET_DATA,
};
use schemas::check::Setpoint;
use schemas::config::BridgeConfig;
use schemas::wire::{PlantState, ReferenceProfile, SampleHeader, SetpointPoint};

/// The pitch ramp of a climb, s.
const CLIMB_PITCH_RAMP_S: f64 = 2.0;
/// MANUAL_CONTROL sticks fall back to the setpoint in force after this much silence, s.
const MANUAL_TIMEOUT_S: f64 = 1.0;

/// What became of an inbound message.
#[derive(Clone, Debug, PartialEq)]
pub enum Outcome {
    /// A new reference profile to publish (and, for a COMMAND_LONG, its acknowledgement).
    Profile(Box<ReferenceProfile>, Option<MavMessage>),
    /// Only an acknowledgement (the command was refused or changes nothing).
    Ack(MavMessage),
    /// Refused without an answer (MANUAL_CONTROL and SET_ATTITUDE_TARGET have none).
    Refused(&'static str),
    /// Not for this system, or a message the bridge does not act on.
    Ignored,
}

/// Turns commands into reference profiles, from the profile and the state in force.
pub struct SetpointWriter {
    config: BridgeConfig,
    system_id: u8,
    profile: Option<ReferenceProfile>,
    state: Option<PlantState>,
    sequence: u64,
    /// The pitch setpoint the sticks offset, and the simulation time of the last stick input.
    manual: Option<(f64, f64)>,
    /// The ground station's setpoint limits (θ, φ, airspeed, altitude), within
    /// [`schemas::check::SETPOINT_LIMITS`].
    limits: [(f64, f64); 4],
}

impl SetpointWriter {
    /// A writer for `config` (validated).
    pub fn new(config: &BridgeConfig) -> Self {
        Self {
            config: config.clone(),
            system_id: config.system_id,
            profile: None,
            state: None,
            sequence: 0,
            manual: None,
            limits: schemas::check::SETPOINT_LIMITS.map(|(_, low, high)| (low, high)),
        }
    }

    /// Narrows the commands taken to `limits` (the SP_* parameters).
    pub fn set_limits(&mut self, limits: [(f64, f64); 4]) {
        self.limits = limits;
    }

    /// Whether the commanded point `p` is within the ground station's setpoint limits.
    fn within_limits(&self, p: &SetpointPoint) -> bool {
        let values = [p.theta_rad, p.phi_rad, p.airspeed_m_s, p.altitude_m];
        values.iter().zip(&self.limits).all(|(v, (low, high))| (low..=high).contains(&v))
    }

    /// A profile seen on the reference service: kept when it is the latest sent.
    pub fn observe_profile(&mut self, profile: &ReferenceProfile) {
        if self.profile.is_none_or(|p| profile.header.sent_ns >= p.header.sent_ns) {
            self.profile = Some(*profile);
        }
    }

    /// The latest plant state.
    pub fn observe_state(&mut self, state: &PlantState) {
        self.state = Some(*state);
    }

    /// The latest plant state observed.
    pub fn state(&self) -> Option<&PlantState> {
        self.state.as_ref()
    }

    /// The setpoint in force at `t`: the profile's, or (without one) the state's own attitude,
    /// airspeed and altitude.
    fn setpoint_at(&self, state: &PlantState) -> Setpoint {
        let t = state.header.sim_time_s;
        self.profile.as_ref().and_then(|p| p.at(t)).unwrap_or(Setpoint {
            theta_rad: state.euler_rad[1],
            phi_rad: state.euler_rad[0],
            airspeed_m_s: state.airspeed_m_s,
            altitude_m: state.altitude_m,
        })
    }

    /// Acts on one message from system `sender` (already checked by the frame reader);
    /// `now_ns` is the monotonic clock for the profile's header.
    pub fn handle(&mut self, message: &MavMessage, now_ns: u64) -> Outcome {
        match message {
            MavMessage::COMMAND_LONG(c) => self.command_long(c, now_ns),
            MavMessage::SET_ATTITUDE_TARGET(a) => self.attitude_target(a, now_ns),
            MavMessage::MANUAL_CONTROL(m) => self.manual_control(m, now_ns),
            _ => Outcome::Ignored,
        }
    }

    fn for_us(&self, target_system: u8) -> bool {
        target_system == 0 || target_system == self.system_id
    }

    fn command_long(&mut self, c: &COMMAND_LONG_DATA, now_ns: u64) -> Outcome {
        if !self.for_us(c.target_system) || !matches!(c.target_component, 0 | 1) {
            return Outcome::Ignored;
        }
        let ack = |result| {
            MavMessage::COMMAND_ACK(COMMAND_ACK_DATA {
                command: c.command,
                result,
                ..COMMAND_ACK_DATA::default()
            })
        };
        let Some(state) = self.state else {
            return Outcome::Ack(ack(MavResult::MAV_RESULT_TEMPORARILY_REJECTED));
        };
        let current = self.setpoint_at(&state);
        let points = match c.command {
            MavCmd::MAV_CMD_DO_CHANGE_SPEED => {
                if c.param1 != 0.0 {
                    return Outcome::Ack(ack(MavResult::MAV_RESULT_UNSUPPORTED));
                }
                let speed = f64::from(c.param2);
                if speed == -1.0 || speed == -2.0 {
                    return Outcome::Ack(ack(MavResult::MAV_RESULT_ACCEPTED));
                }
                let target = Setpoint { airspeed_m_s: speed, ..current };
                let ramp = (speed - current.airspeed_m_s).abs() / self.config.speed_rate_m_s2;
                vec![point(state.header.sim_time_s, ramp, &target)]
            }
            MavCmd::MAV_CMD_DO_CHANGE_ALTITUDE => {
                let altitude = match c.param2 {
                    f if f == MavFrame::MAV_FRAME_GLOBAL as u32 as f32 => f64::from(c.param1),
                    f if f == MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT as u32 as f32 => {
                        f64::from(c.param1) + self.config.home.altitude_m
                    }
                    _ => return Outcome::Ack(ack(MavResult::MAV_RESULT_UNSUPPORTED)),
                };
                // Out of the setpoint limits: the profile's check refuses it (DENIED) below.
                self.climb(state.header.sim_time_s, &current, altitude)
            }
            _ => return Outcome::Ack(ack(MavResult::MAV_RESULT_UNSUPPORTED)),
        };
        match self.publish(state.header.sim_time_s, &current, &points, now_ns) {
            Some(profile) => Outcome::Profile(Box::new(profile), Some(ack(MavResult::MAV_RESULT_ACCEPTED))),
            None => Outcome::Ack(ack(MavResult::MAV_RESULT_DENIED)),
        }
    }

    /// The points of a climb (or descent) from `current` to `altitude` starting at `t`.
    fn climb(&self, t: f64, current: &Setpoint, altitude: f64) -> Vec<SetpointPoint> {
        let change = altitude - current.altitude_m;
        let tau = CLIMB_PITCH_RAMP_S;
        // Climb rate: the configured one, or less when the change is shorter than τ of it.
        let rate = self.config.climb_rate_m_s.min(change.abs() / tau) * change.signum();
        if rate == 0.0 {
            return vec![point(t, 0.0, &Setpoint { altitude_m: altitude, ..*current })];
        }
        let gamma = (rate / current.airspeed_m_s).clamp(-1.0, 1.0).asin();
        let hold = change / rate - tau;
        let climbing = Setpoint { theta_rad: current.theta_rad + gamma, ..*current };
        let h1 = current.altitude_m + rate * tau / 2.0;
        let h2 = h1 + rate * hold;
        vec![
            point(t, tau, &Setpoint { altitude_m: h1, ..climbing }),
            point(t + tau, hold, &Setpoint { altitude_m: h2, ..climbing }),
            point(t + tau + hold, tau, &Setpoint { altitude_m: altitude, ..*current }),
        ]
    }

    fn attitude_target(&mut self, a: &SET_ATTITUDE_TARGET_DATA, now_ns: u64) -> Outcome {
        if !self.for_us(a.target_system) {
            return Outcome::Ignored;
        }
        if a.type_mask.contains(AttitudeTargetTypemask::ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE) {
            return Outcome::Refused("attitude_ignored");
        }
        let q = a.q.map(f64::from);
        let norm = q.iter().map(|c| c * c).sum::<f64>().sqrt();
        if !(norm.is_finite() && (0.9..=1.1).contains(&norm)) {
            return Outcome::Refused("bad_quaternion");
        }
        let [w, x, y, z] = q.map(|c| c / norm);
        let phi = (2.0 * (w * x + y * z)).atan2(1.0 - 2.0 * (x * x + y * y));
        let theta = (2.0 * (w * y - z * x)).clamp(-1.0, 1.0).asin();
        self.attitude(phi, theta, now_ns)
    }

    fn manual_control(&mut self, m: &MANUAL_CONTROL_DATA, now_ns: u64) -> Outcome {
        if !self.for_us(m.target) {
            return Outcome::Ignored;
        }
        if m.x.unsigned_abs() > 1000 || m.y.unsigned_abs() > 1000 {
            return Outcome::Refused("stick_out_of_range");
        }
        let Some(state) = self.state else { return Outcome::Refused("no_plant") };
        let t = state.header.sim_time_s;
        let base = match self.manual {
            Some((base, last)) if t - last <= MANUAL_TIMEOUT_S => base,
            _ => self.setpoint_at(&state).theta_rad,
        };
        self.manual = Some((base, t));
        let theta = base - f64::from(m.x) / 1000.0 * self.config.manual_pitch_rad;
        let phi = f64::from(m.y) / 1000.0 * self.config.manual_bank_rad;
        self.attitude(phi, theta, now_ns)
    }

    /// The profile in force from now on with the bank setpoint `phi` (a mission's guidance,
    /// docs/runtime.md §11): the setpoint now with φ, then the profile's later points with φ
    /// (a climb under way goes on). The controller shapes the step in φ itself.
    pub fn steer(&mut self, phi: f64, now_ns: u64) -> Option<ReferenceProfile> {
        let state = self.state?;
        let t = state.header.sim_time_s;
        let current = Setpoint { phi_rad: phi, ..self.setpoint_at(&state) };
        let later: Vec<SetpointPoint> = match &self.profile {
            Some(p) => p
                .used()
                .iter()
                .filter(|q| q.time_s > t)
                .map(|q| SetpointPoint { phi_rad: phi, ..*q })
                .collect(),
            None => Vec::new(),
        };
        self.publish(t, &current, &later, now_ns)
    }

    /// A profile to bank `phi` and pitch `theta` at the configured attitude rate.
    fn attitude(&mut self, phi: f64, theta: f64, now_ns: u64) -> Outcome {
        let Some(state) = self.state else { return Outcome::Refused("no_plant") };
        let current = self.setpoint_at(&state);
        let target = Setpoint { theta_rad: theta, phi_rad: phi, ..current };
        let change = (theta - current.theta_rad).abs().max((phi - current.phi_rad).abs());
        let ramp = change / self.config.attitude_rate_rad_s;
        let points = [point(state.header.sim_time_s, ramp, &target)];
        match self.publish(state.header.sim_time_s, &current, &points, now_ns) {
            Some(profile) => Outcome::Profile(Box::new(profile), None),
            None => Outcome::Refused("setpoint_out_of_range"),
        }
    }

    /// The profile [current at t, points…], if every commanded point is within the ground
    /// station's setpoint limits and the profile passes its check; it becomes the profile in
    /// force.
    fn publish(
        &mut self,
        t: f64,
        current: &Setpoint,
        points: &[SetpointPoint],
        now_ns: u64,
    ) -> Option<ReferenceProfile> {
        let mut profile =
            ReferenceProfile { n_points: 1 + points.len() as u32, ..ReferenceProfile::default() };
        if !points.iter().all(|p| self.within_limits(p)) {
            return None;
        }
        profile.points[0] = point(t, 0.0, current);
        profile.points[1..=points.len()].copy_from_slice(points);
        self.sequence += 1;
        profile.header = SampleHeader { sequence: self.sequence, sent_ns: now_ns, sim_time_s: t };
        profile.check().ok()?;
        self.profile = Some(profile);
        Some(profile)
    }
}

/// A profile point at `time_s` reached over `ramp_s`.
fn point(time_s: f64, ramp_s: f64, s: &Setpoint) -> SetpointPoint {
    SetpointPoint {
        time_s,
        ramp_s,
        theta_rad: s.theta_rad,
        phi_rad: s.phi_rad,
        airspeed_m_s: s.airspeed_m_s,
        altitude_m: s.altitude_m,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mavlink::dialects::common::MavCmd;

    fn writer_in_flight() -> SetpointWriter {
        let mut w = SetpointWriter::new(&BridgeConfig::default());
        let state = PlantState {
            header: SampleHeader { sequence: 1, sent_ns: 1, sim_time_s: 5.0 },
            euler_rad: [0.0, 0.0556, 0.0],
            airspeed_m_s: 242.5,
            altitude_m: 9144.0,
            ..PlantState::default()
        };
        w.observe_state(&state);
        w
    }

    fn change_altitude(altitude: f32, frame: f32) -> MavMessage {
        MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
            command: MavCmd::MAV_CMD_DO_CHANGE_ALTITUDE,
            param1: altitude,
            param2: frame,
            target_system: 1,
            target_component: 1,
            ..COMMAND_LONG_DATA::default()
        })
    }

    #[test]
    fn a_climb_is_a_pitch_pulse_whose_path_gains_the_commanded_height() {
        let mut w = writer_in_flight();
        let Outcome::Profile(profile, Some(MavMessage::COMMAND_ACK(ack))) =
            w.handle(&change_altitude(9244.0, 0.0), 7)
        else {
            panic!("no profile")
        };
        assert_eq!(ack.result, MavResult::MAV_RESULT_ACCEPTED);
        let p = profile.used();
        assert_eq!(p.len(), 4);
        let gamma = (10.0f64 / 242.5).asin();
        assert!((p[1].theta_rad - (0.0556 + gamma)).abs() < 1e-12 && (p[3].theta_rad - 0.0556).abs() < 1e-12);
        // The altitude setpoint climbs as the pitch pulse does: 10 m/s on the plateau, half
        // that on average over each 2 s pitch ramp, 100 m in 12 s from t = 5 s.
        assert!((p[3].time_s + p[3].ramp_s - 17.0).abs() < 1e-9 && p[3].altitude_m == 9244.0);
        let sp = profile.at(10.0).unwrap();
        assert!((sp.altitude_m - (9144.0 + 10.0 + 30.0)).abs() < 1e-9, "{}", sp.altitude_m);
    }

    #[test]
    fn commands_out_of_range_unsupported_or_too_early_are_answered_so() {
        let mut early = SetpointWriter::new(&BridgeConfig::default());
        let result = |o: Outcome| match o {
            Outcome::Ack(MavMessage::COMMAND_ACK(a)) => a.result,
            other => panic!("{other:?}"),
        };
        assert_eq!(
            result(early.handle(&change_altitude(9244.0, 0.0), 1)),
            MavResult::MAV_RESULT_TEMPORARILY_REJECTED
        );
        let mut w = writer_in_flight();
        assert_eq!(result(w.handle(&change_altitude(20_000.0, 0.0), 1)), MavResult::MAV_RESULT_DENIED);
        assert_eq!(result(w.handle(&change_altitude(100.0, 10.0), 1)), MavResult::MAV_RESULT_UNSUPPORTED);
        let other = MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
            command: MavCmd::MAV_CMD_NAV_LOITER_UNLIM,
            target_system: 1,
            ..COMMAND_LONG_DATA::default()
        });
        assert_eq!(result(w.handle(&other, 1)), MavResult::MAV_RESULT_UNSUPPORTED);
        // Addressed to another system: no answer.
        let elsewhere =
            MavMessage::COMMAND_LONG(COMMAND_LONG_DATA { target_system: 9, ..COMMAND_LONG_DATA::default() });
        assert_eq!(w.handle(&elsewhere, 1), Outcome::Ignored);
    }
}
