//! Missions: MAVLink's mission protocol, and the guidance that flies a mission through the
//! controller's attitude, speed and altitude loops (docs/runtime.md §11).
//!
//! The bridge holds one mission (MAV_MISSION_TYPE_MISSION). A ground station uploads it
//! (MISSION_COUNT, then each MISSION_ITEM_INT the bridge requests, retried after 1.5 s, five
//! times), downloads it, clears it or sets its current item. A mission runs from its upload
//! on (MAV_CMD_MISSION_START starts it again from an item). Items: NAV_WAYPOINT,
//! NAV_LOITER_UNLIM, NAV_LOITER_TURNS, DO_CHANGE_SPEED, DO_CHANGE_ALTITUDE, in the global
//! frames (above mean sea level or above home, degrees as 1e7 integers or floats).
//!
//! Guidance runs in the bridge, five times a second of simulated time, on the state stream
//! it already reads: lateral path following by the L1 law (Park, Deyst and How), whose
//! lateral acceleration a = 2 V² sin η / L₁ toward a point L₁ ahead on the leg becomes a bank
//! setpoint φ = atan(a/g); corners are flown by on the circle tangent to both legs, and
//! loiters on their circle, with the same law's correction of the radial error; altitude and
//! speed changes are the bridge's climb pulse and speed ramp. The bridge is where the ground station's commands already become setpoints, so the
//! controller, the plant and their timing are untouched by it.

use mavlink::dialects::common::{MavCmd, MavFrame, MavMissionResult, MISSION_ITEM_INT_DATA};
use schemas::config::Home;

use crate::geo::{latitude_longitude, north_east};

/// The bank a mission commands at most, rad (25°, inside the setpoint limits).
pub const MAX_BANK_RAD: f64 = 0.436_332_3;
/// L1 distance of the path following, m. Small cross-track errors settle as a second-order
/// system of damping 1/√2 and natural frequency √2 V/L₁ (0.068 rad/s, a 92 s period, at
/// 240 m/s); the bank saturates beyond a heading error of about 11° at that speed.
pub const L1_M: f64 = 5000.0;
/// A waypoint without an acceptance radius of its own is reached within this distance at
/// least, m (the turn onto the next leg starts earlier, see [`Mission::update`]).
pub const ACCEPTANCE_M: f64 = 1500.0;
/// Fly-by turns are flown for changes of course up to this much, rad (120°).
const MAX_FLY_BY_TURN_RAD: f64 = 2.094_395_1;
/// A fly-by turn's bank, as a share of the largest: the rest is left for its correction.
const ARC_BANK_SHARE: f64 = 0.8;
/// Guidance updates per simulated second.
pub const GUIDANCE_HZ: f64 = 5.0;
/// Standard gravity, m/s².
const GRAVITY: f64 = 9.806_65;
/// Most items a mission may hold.
pub const MAX_ITEMS: usize = 256;

/// One mission item, as MISSION_ITEM_INT carries it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Item {
    /// Its command.
    pub command: MavCmd,
    /// Its frame.
    pub frame: MavFrame,
    /// Parameters 1 to 4.
    pub params: [f32; 4],
    /// Latitude, longitude (degrees × 1e7), altitude (m).
    pub x: i32,
    /// Longitude, degrees × 1e7.
    pub y: i32,
    /// Altitude, m (the frame says above what).
    pub z: f32,
}

impl Item {
    /// The item of a MISSION_ITEM_INT, or why it is refused.
    pub fn of(m: &MISSION_ITEM_INT_DATA) -> Result<Self, MavMissionResult> {
        let item = Self {
            command: m.command,
            frame: m.frame,
            params: [m.param1, m.param2, m.param3, m.param4],
            x: m.x,
            y: m.y,
            z: m.z,
        };
        item.check()?;
        Ok(item)
    }

    /// The MISSION_ITEM_INT of item `seq`.
    pub fn to_message(&self, seq: u16, current: bool, target: (u8, u8)) -> MISSION_ITEM_INT_DATA {
        let [param1, param2, param3, param4] = self.params;
        MISSION_ITEM_INT_DATA {
            param1,
            param2,
            param3,
            param4,
            x: self.x,
            y: self.y,
            z: self.z,
            seq,
            command: self.command,
            target_system: target.0,
            target_component: target.1,
            frame: self.frame,
            current: u8::from(current),
            autocontinue: 1,
            ..MISSION_ITEM_INT_DATA::default()
        }
    }

    fn is_nav(&self) -> bool {
        matches!(
            self.command,
            MavCmd::MAV_CMD_NAV_WAYPOINT
                | MavCmd::MAV_CMD_NAV_LOITER_UNLIM
                | MavCmd::MAV_CMD_NAV_LOITER_TURNS
        )
    }

    // The *_INT frames are deprecated synonyms that ground stations still send.
    #[allow(deprecated)]
    fn check(&self) -> Result<(), MavMissionResult> {
        let finite = self.params.iter().all(|p| p.is_finite() || p.is_nan()) && self.z.is_finite();
        if !finite {
            return Err(MavMissionResult::MAV_MISSION_INVALID);
        }
        match self.command {
            MavCmd::MAV_CMD_NAV_WAYPOINT
            | MavCmd::MAV_CMD_NAV_LOITER_UNLIM
            | MavCmd::MAV_CMD_NAV_LOITER_TURNS => {
                if !matches!(
                    self.frame,
                    MavFrame::MAV_FRAME_GLOBAL
                        | MavFrame::MAV_FRAME_GLOBAL_INT
                        | MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT
                        | MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
                ) {
                    return Err(MavMissionResult::MAV_MISSION_UNSUPPORTED_FRAME);
                }
                if !(-900_000_000..=900_000_000).contains(&self.x)
                    || !(-1_800_000_000..=1_800_000_000).contains(&self.y)
                {
                    return Err(MavMissionResult::MAV_MISSION_INVALID_PARAM5_X);
                }
                if self.command == MavCmd::MAV_CMD_NAV_LOITER_TURNS
                    && (self.params[0].is_nan() || self.params[0] <= 0.0)
                {
                    return Err(MavMissionResult::MAV_MISSION_INVALID_PARAM1);
                }
                Ok(())
            }
            MavCmd::MAV_CMD_DO_CHANGE_SPEED | MavCmd::MAV_CMD_DO_CHANGE_ALTITUDE => Ok(()),
            _ => Err(MavMissionResult::MAV_MISSION_UNSUPPORTED),
        }
    }

    /// The altitude above mean sea level the item asks for.
    #[allow(deprecated)]
    fn altitude_m(&self, home: &Home) -> f64 {
        let relative = matches!(
            self.frame,
            MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT | MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
        );
        f64::from(self.z) + if relative { home.altitude_m } else { 0.0 }
    }

    /// The item's point, NED north and east of home, m.
    fn point(&self, home: &Home) -> [f64; 2] {
        north_east(home, f64::from(self.x) * 1e-7, f64::from(self.y) * 1e-7)
    }
}

/// An upload under way: the items so far, who sends them, and when the next was asked for.
#[derive(Clone, Debug)]
pub struct Upload {
    /// Items announced.
    pub count: u16,
    /// Items received, in order.
    pub items: Vec<Item>,
    /// The sender's system and component.
    pub requester: (u8, u8),
    /// Its address.
    pub to: std::net::SocketAddr,
    /// When the next item was asked for.
    pub asked_at: std::time::Instant,
    /// Requests of the next item so far.
    pub tries: u32,
}

/// An unanswered item request is asked again after this long (QGroundControl's timeout).
pub const UPLOAD_RETRY: std::time::Duration = std::time::Duration::from_millis(1500);
/// At most this many requests of one item.
pub const UPLOAD_TRIES: u32 = 5;

/// What guidance asks of the setpoints after an update.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Steering {
    /// The bank setpoint, rad (none: leave it).
    pub bank_rad: Option<f64>,
    /// A new airspeed setpoint, m/s.
    pub airspeed_m_s: Option<f64>,
    /// A new altitude setpoint (above mean sea level), m.
    pub altitude_m: Option<f64>,
    /// Items reached at this update, in order.
    pub reached: [Option<u16>; 4],
    /// The current item changed.
    pub current_changed: bool,
}

/// The aircraft as guidance sees it: position north and east of home, ground velocity north
/// and east, altitude.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Track {
    /// North, east of home, m.
    pub position: [f64; 2],
    /// Ground velocity north, east, m/s.
    pub velocity: [f64; 2],
    /// Altitude above mean sea level, m.
    pub altitude_m: f64,
}

/// The mission held, and where it is.
#[derive(Clone, Debug, Default)]
pub struct Mission {
    items: Vec<Item>,
    current: usize,
    running: bool,
    /// The start of the leg being flown (where the aircraft was when it began it), m.
    leg_start: Option<[f64; 2]>,
    /// The altitude asked of the current item, already commanded.
    altitude_commanded: bool,
    /// The fly-by turn onto the current leg, while it is flown.
    arc: Option<Arc>,
    /// The fly-by turn onto the next leg, once its waypoint hands over.
    next_arc: Option<Arc>,
    /// Loiter turns: the angle swept about the centre so far and the last bearing, rad.
    swept: Option<(f64, f64)>,
    next_update_s: f64,
    /// Bumped whenever the mission changes (MISSION_CURRENT's `mission_id`).
    pub id: u32,
}

impl Mission {
    /// The items.
    pub fn items(&self) -> &[Item] {
        &self.items
    }

    /// The current item's index.
    pub fn current(&self) -> usize {
        self.current
    }

    /// Whether guidance is flying it.
    pub fn running(&self) -> bool {
        self.running
    }

    /// A new mission, flown from its first item (an empty one stops the guidance).
    pub fn replace(&mut self, items: Vec<Item>) {
        self.items = items;
        self.id = self.id.wrapping_add(1);
        self.running = false;
        self.current = 0;
        self.start(0);
    }

    /// Runs the mission from item `seq`; false (and nothing changes) when there is no such
    /// item.
    pub fn start(&mut self, seq: usize) -> bool {
        if seq >= self.items.len() {
            return false;
        }
        self.current = seq;
        self.running = true;
        self.next_update_s = f64::NEG_INFINITY;
        self.leg_start = None;
        self.arc = None;
        self.next_arc = None;
        self.begin_item();
        true
    }

    fn begin_item(&mut self) {
        self.altitude_commanded = false;
        self.swept = None;
    }

    /// One guidance update at simulated time `t` (none before its time comes).
    pub fn update(&mut self, t: f64, track: &Track, home: &Home) -> Option<Steering> {
        if t + 1.0 < self.next_update_s {
            // A new plant: its time starts again.
            self.next_update_s = t;
        }
        if !self.running || t < self.next_update_s {
            return None;
        }
        self.next_update_s = t + 1.0 / GUIDANCE_HZ;
        let mut steering = Steering::default();
        let mut reached = 0;
        // DO items take effect at once; a reached NAV item hands over to the next.
        for _ in 0..self.items.len() {
            let item = self.items[self.current];
            let done = match item.command {
                MavCmd::MAV_CMD_DO_CHANGE_SPEED => {
                    if item.params[1] > 0.0 {
                        steering.airspeed_m_s = Some(f64::from(item.params[1]));
                    }
                    true
                }
                MavCmd::MAV_CMD_DO_CHANGE_ALTITUDE => {
                    // Parameter 2: the frame, above mean sea level or above home.
                    let relative = item.params[1] == MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT as u32 as f32;
                    let base = if relative { home.altitude_m } else { 0.0 };
                    steering.altitude_m = Some(f64::from(item.params[0]) + base);
                    true
                }
                _ => {
                    let next =
                        self.items[self.current + 1..].iter().find(|i| i.is_nav()).map(|i| i.point(home));
                    self.fly(&item, next, track, home, &mut steering)
                }
            };
            if !done {
                break;
            }
            if item.is_nav() && reached < steering.reached.len() {
                steering.reached[reached] = Some(self.current as u16);
                reached += 1;
            }
            if self.current + 1 >= self.items.len() {
                // The end: level flight on the last course.
                self.running = false;
                steering.bank_rad = Some(0.0);
                steering.current_changed = true;
                break;
            }
            self.current += 1;
            steering.current_changed = true;
            if item.is_nav() {
                // The next leg starts at this item's point (DO items in between leave it).
                self.leg_start = Some(item.point(home));
                self.arc = self.next_arc.take();
            }
            self.begin_item();
        }
        Some(steering)
    }

    /// Steers toward NAV item `item`; true once it is done. A waypoint hands over to the leg
    /// toward `next` (the next NAV item's point) where a turn at the largest bank, started
    /// there, ends on that leg: R tan(Δψ/2) before it, R the turn radius and Δψ the change of
    /// course (a fly-by waypoint).
    fn fly(
        &mut self,
        item: &Item,
        next: Option<[f64; 2]>,
        track: &Track,
        home: &Home,
        steering: &mut Steering,
    ) -> bool {
        let target = item.point(home);
        let altitude = item.altitude_m(home);
        if !self.altitude_commanded {
            self.altitude_commanded = true;
            if (altitude - track.altitude_m).abs() > 10.0 {
                steering.altitude_m = Some(altitude);
            }
        }
        let start = *self.leg_start.get_or_insert(track.position);
        match item.command {
            MavCmd::MAV_CMD_NAV_WAYPOINT => {
                if let Some(arc) = self.arc {
                    if !arc.ended(track) {
                        steering.bank_rad = Some(loiter_bank(arc.centre, arc.radius, arc.clockwise, track));
                        return false;
                    }
                    self.arc = None;
                }
                steering.bank_rad = Some(l1_bank(start, target, track));
                let leg = [target[0] - start[0], target[1] - start[1]];
                let fly_by = (item.params[1] <= 0.0)
                    .then(|| next.and_then(|c| Arc::fly_by(start, target, c, track)))
                    .flatten();
                let radius = match (item.params[1] > 0.0, fly_by) {
                    (true, _) => f64::from(item.params[1]),
                    (false, Some((_, lead))) => ACCEPTANCE_M.max(lead),
                    (false, None) => ACCEPTANCE_M,
                };
                let [dn, de] = [target[0] - track.position[0], target[1] - track.position[1]];
                // Reached within the radius, or once past the waypoint along the leg.
                let reached = dn.hypot(de) <= radius || (leg[0] * dn + leg[1] * de) < 0.0;
                if reached {
                    self.next_arc = fly_by.map(|(arc, _)| arc);
                }
                reached
            }
            _ => {
                // Parameter 3 of both loiters: the radius, positive clockwise.
                let radius = item.params[2];
                let r =
                    if radius.abs() >= 100.0 { f64::from(radius.abs()) } else { 2.0 * turn_radius(track) };
                let clockwise = radius >= 0.0;
                steering.bank_rad = Some(loiter_bank(target, r, clockwise, track));
                let bearing = (track.position[1] - target[1]).atan2(track.position[0] - target[0]);
                let (swept, last) = self.swept.unwrap_or((0.0, bearing));
                let step = (bearing - last + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU)
                    - std::f64::consts::PI;
                let near = (track.position[0] - target[0]).hypot(track.position[1] - target[1]) < 1.5 * r;
                let swept = if near { swept + step.abs() } else { swept };
                self.swept = Some((swept, bearing));
                item.command == MavCmd::MAV_CMD_NAV_LOITER_TURNS
                    && swept >= f64::from(item.params[0]) * std::f64::consts::TAU
            }
        }
    }
}

/// A fly-by turn: the circle tangent to two legs, flown from the first to the second.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Arc {
    centre: [f64; 2],
    radius: f64,
    clockwise: bool,
    /// The second leg's direction (a unit vector) and the point where the circle touches it.
    exit_course: [f64; 2],
    exit: [f64; 2],
}

impl Arc {
    /// The turn at waypoint `b` from the leg a→b onto the leg b→c, at the aircraft's ground
    /// speed and a bank of [`ARC_BANK_SHARE`] of the largest, with the distance before `b`
    /// where it starts (R tan(Δψ/2)); none for a change of course under 5° or over 120°
    /// (those are left to the L1 law).
    fn fly_by(a: [f64; 2], b: [f64; 2], c: [f64; 2], track: &Track) -> Option<(Self, f64)> {
        let (u1, u2) = (unit([b[0] - a[0], b[1] - a[1]])?, unit([c[0] - b[0], c[1] - b[1]])?);
        let cross = u1[0] * u2[1] - u1[1] * u2[0];
        let turn = cross.atan2(u1[0] * u2[0] + u1[1] * u2[1]).abs();
        if !(5f64.to_radians()..=MAX_FLY_BY_TURN_RAD).contains(&turn) {
            return None;
        }
        let v2 = track.velocity[0].powi(2) + track.velocity[1].powi(2);
        let radius = v2 / (GRAVITY * ARC_BANK_SHARE * MAX_BANK_RAD.tan());
        let lead = radius * (0.5 * turn).tan();
        // The centre lies a radius to the side of the turn from where the circle meets the
        // first leg (north-east axes: the right of a direction (n, e) is (−e, n)).
        let side = if cross > 0.0 { 1.0 } else { -1.0 };
        let entry = [b[0] - lead * u1[0], b[1] - lead * u1[1]];
        let centre = [entry[0] - side * radius * u1[1], entry[1] + side * radius * u1[0]];
        let exit = [b[0] + lead * u2[0], b[1] + lead * u2[1]];
        Some((Self { centre, radius, clockwise: cross > 0.0, exit_course: u2, exit }, lead))
    }

    /// Whether the turn is over: the aircraft's course within 3° of the second leg's, or the
    /// aircraft past the point where the circle touches it.
    fn ended(&self, track: &Track) -> bool {
        let [vn, ve] = track.velocity;
        let speed = vn.hypot(ve).max(1.0);
        let aligned = (vn * self.exit_course[0] + ve * self.exit_course[1]) / speed > 3f64.to_radians().cos();
        let beyond = (track.position[0] - self.exit[0]) * self.exit_course[0]
            + (track.position[1] - self.exit[1]) * self.exit_course[1]
            >= 0.0;
        aligned || beyond
    }
}

/// The unit vector of `v` (none for a zero vector).
fn unit(v: [f64; 2]) -> Option<[f64; 2]> {
    let length = v[0].hypot(v[1]);
    (length > 1.0).then(|| [v[0] / length, v[1] / length])
}

/// The turn radius at the mission's largest bank, m.
fn turn_radius(track: &Track) -> f64 {
    let v2 = track.velocity[0].powi(2) + track.velocity[1].powi(2);
    v2 / (GRAVITY * MAX_BANK_RAD.tan())
}

/// The bank of the L1 law on the leg from `a` to `b`: toward the point of the leg L₁ ahead
/// of the aircraft (the waypoint itself once within L₁ of it).
pub fn l1_bank(a: [f64; 2], b: [f64; 2], track: &Track) -> f64 {
    let p = track.position;
    let leg = [b[0] - a[0], b[1] - a[1]];
    let length = leg[0].hypot(leg[1]);
    let aim = if length < 1.0 || (b[0] - p[0]).hypot(b[1] - p[1]) <= L1_M {
        b
    } else {
        let u = [leg[0] / length, leg[1] / length];
        let along = (p[0] - a[0]) * u[0] + (p[1] - a[1]) * u[1];
        let cross = (p[0] - a[0]) * u[1] - (p[1] - a[1]) * u[0];
        let ahead = (L1_M * L1_M - cross * cross).max(0.0).sqrt();
        let s = (along + ahead).min(length);
        [a[0] + s * u[0], a[1] + s * u[1]]
    };
    bank_toward(aim, track)
}

/// The bank that turns the ground velocity toward `aim`: a = 2 V² sin η / L₁.
fn bank_toward(aim: [f64; 2], track: &Track) -> f64 {
    let [vn, ve] = track.velocity;
    let d = [aim[0] - track.position[0], aim[1] - track.position[1]];
    let eta = (vn * d[1] - ve * d[0]).atan2(vn * d[0] + ve * d[1]);
    let v2 = vn * vn + ve * ve;
    let lateral = 2.0 * v2 * eta.sin() / L1_M;
    (lateral / GRAVITY).atan().clamp(-MAX_BANK_RAD, MAX_BANK_RAD)
}

/// The bank of a circle of radius `r` about `centre`. Near the circle (within L₁ of it):
/// the coordinated turn of the circle, with the radial error e and its rate ė corrected as
/// the L1 law corrects a cross-track error, a = V²/r + ω² e + 2ζω ė toward the centre,
/// ω = √2 V/L₁, ζ = 1/√2. From farther away: toward the point of the circle L₁ ahead.
pub fn loiter_bank(centre: [f64; 2], r: f64, clockwise: bool, track: &Track) -> f64 {
    let p = track.position;
    let radial = [p[0] - centre[0], p[1] - centre[1]];
    let d = radial[0].hypot(radial[1]).max(1.0);
    let sign = if clockwise { 1.0 } else { -1.0 };
    if (d - r).abs() >= L1_M {
        let angle = radial[1].atan2(radial[0]) + sign * (L1_M / r).min(1.0);
        return bank_toward([centre[0] + r * angle.cos(), centre[1] + r * angle.sin()], track);
    }
    let [vn, ve] = track.velocity;
    let v2 = vn * vn + ve * ve;
    let omega = std::f64::consts::SQRT_2 * v2.sqrt() / L1_M;
    let radial_rate = (vn * radial[0] + ve * radial[1]) / d;
    let inward = v2 / r + omega * omega * (d - r) + std::f64::consts::SQRT_2 * omega * radial_rate;
    (sign * inward / GRAVITY).atan().clamp(-MAX_BANK_RAD, MAX_BANK_RAD)
}

/// The latitude and longitude (degrees) of a point north and east of home, as mission items
/// carry them: for tests and tools.
pub fn item_position(home: &Home, north_m: f64, east_m: f64) -> (i32, i32) {
    let (lat, lon) = latitude_longitude(home, north_m, east_m);
    ((lat * 1e7).round() as i32, (lon * 1e7).round() as i32)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn heading_north_at(north: f64, east: f64) -> Track {
        Track { position: [north, east], velocity: [240.0, 0.0], altitude_m: 9144.0 }
    }

    fn waypoint(home: &Home, north: f64, east: f64) -> Item {
        let (x, y) = item_position(home, north, east);
        Item {
            command: MavCmd::MAV_CMD_NAV_WAYPOINT,
            frame: MavFrame::MAV_FRAME_GLOBAL,
            params: [0.0; 4],
            x,
            y,
            z: 9144.0,
        }
    }

    #[test]
    fn the_l1_bank_turns_toward_the_leg_and_saturates() {
        let (a, b) = ([0.0, 0.0], [20_000.0, 0.0]);
        assert!(l1_bank(a, b, &heading_north_at(1000.0, 0.0)).abs() < 1e-12);
        // East of the leg: bank left; west of it: bank right, by the same amount.
        let left = l1_bank(a, b, &heading_north_at(1000.0, 100.0));
        let right = l1_bank(a, b, &heading_north_at(1000.0, -100.0));
        assert!(left < 0.0 && (left + right).abs() < 1e-12, "{left} {right}");
        // sin η = 100/L₁ (L₁ ahead on the leg): a = 2 V² sin η / L₁, below the limit.
        let expected = (2.0 * 240.0f64.powi(2) * (100.0 / L1_M) / L1_M / GRAVITY).atan();
        assert!((right - expected).abs() < 1e-9, "{right} against {expected}");
        // A leg to the east from a northbound aircraft: the largest right bank.
        assert_eq!(l1_bank(a, [0.0, 20_000.0], &heading_north_at(0.0, 0.0)), MAX_BANK_RAD);
        // On a clockwise circle, flying its tangent: the circle's coordinated turn, to the right.
        let r = 15_000.0;
        let on_circle = Track { position: [0.0, -r], velocity: [240.0, 0.0], altitude_m: 9144.0 };
        let bank = loiter_bank([0.0, 0.0], r, true, &on_circle);
        assert!(bank > 0.0 && bank <= MAX_BANK_RAD, "{bank}");
    }

    #[test]
    fn a_mission_takes_its_do_items_at_once_and_reports_each_waypoint_reached() {
        let home = Home::default();
        let speed = Item {
            command: MavCmd::MAV_CMD_DO_CHANGE_SPEED,
            frame: MavFrame::MAV_FRAME_MISSION,
            params: [0.0, 230.0, -1.0, 0.0],
            x: 0,
            y: 0,
            z: 0.0,
        };
        let mut mission = Mission::default();
        mission.replace(vec![speed, waypoint(&home, 10_000.0, 0.0), waypoint(&home, 20_000.0, 0.0)]);
        let s = mission.update(0.0, &heading_north_at(0.0, 0.0), &home).unwrap();
        assert_eq!((s.airspeed_m_s, s.reached[0], mission.current()), (Some(230.0), None, 1));
        assert!(s.bank_rad.unwrap().abs() < 1e-6 && s.current_changed);
        // Not before its time (five updates a second).
        assert!(mission.update(0.1, &heading_north_at(24.0, 0.0), &home).is_none());
        // Within the acceptance radius of the first waypoint.
        let s = mission.update(0.2, &heading_north_at(9_000.0, 0.0), &home).unwrap();
        assert_eq!((s.reached[0], mission.current()), (Some(1), 2));
        // Past the last: the mission ends level.
        let s = mission.update(0.4, &heading_north_at(20_500.0, 0.0), &home).unwrap();
        assert_eq!((s.reached[0], s.bank_rad, mission.running()), (Some(2), Some(0.0), false));
        assert!(!mission.start(3) && mission.start(1) && mission.running());
        // A right angle: the turn onto the next leg starts one turn radius before the corner.
        let r = 240.0f64.powi(2) / (GRAVITY * ARC_BANK_SHARE * MAX_BANK_RAD.tan());
        mission.replace(vec![waypoint(&home, 50_000.0, 0.0), waypoint(&home, 50_000.0, 30_000.0)]);
        let s = mission.update(0.0, &heading_north_at(50_000.0 - r - 200.0, 0.0), &home).unwrap();
        assert_eq!((s.reached[0], mission.current()), (None, 0));
        let s = mission.update(0.2, &heading_north_at(50_000.0 - r + 50.0, 0.0), &home).unwrap();
        assert_eq!((s.reached[0], mission.current()), (Some(0), 1));
        // On the circle tangent to both legs, the bank of its coordinated turn, to the right.
        let coordinated = (ARC_BANK_SHARE * MAX_BANK_RAD.tan()).atan();
        assert!((s.bank_rad.unwrap() - coordinated).abs() < 0.02, "{:?} against {coordinated}", s.bank_rad);
        // Out of the turn, heading east on the new leg: the L1 law, wings level.
        let east = Track { position: [50_000.0, r + 100.0], velocity: [0.0, 240.0], altitude_m: 9144.0 };
        let s = mission.update(0.4, &east, &home).unwrap();
        assert!(s.bank_rad.unwrap().abs() < 1e-4 && mission.current() == 1, "{s:?}");
        // An item the bridge cannot fly is refused with the reason.
        let mut bad = waypoint(&home, 0.0, 0.0).to_message(0, false, (255, 190));
        bad.frame = MavFrame::MAV_FRAME_LOCAL_NED;
        assert_eq!(Item::of(&bad), Err(MavMissionResult::MAV_MISSION_UNSUPPORTED_FRAME));
        bad.command = MavCmd::MAV_CMD_NAV_RETURN_TO_LAUNCH;
        assert_eq!(Item::of(&bad), Err(MavMissionResult::MAV_MISSION_UNSUPPORTED));
    }
}
