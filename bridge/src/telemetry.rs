//! Telemetry: the plant's state samples as the MAVLink messages a ground station displays.
//!
//! Time stamps are simulation time (`time_boot_ms` = t in ms), so a message can be matched
//! with the plant's log row of the same time. Angles and rates are the plant's own (Euler
//! angles φ, θ, ψ; body rates p, q, r); velocities are the body-origin velocity turned to
//! NED; altitude is the plant's −Z (the ISA altitude, above mean sea level) and the relative
//! altitude is above the home point's elevation.

use mavlink::dialects::common::{
    GpsFixType, MavAutopilot, MavLandedState, MavMessage, MavModeFlag, MavProtocolCapability, MavState,
    MavSysStatusSensor, MavType, MavVtolState, ATTITUDE_DATA, AUTOPILOT_VERSION_DATA,
    EXTENDED_SYS_STATE_DATA, GLOBAL_POSITION_INT_DATA, GPS_RAW_INT_DATA, HEARTBEAT_DATA, HOME_POSITION_DATA,
    NAMED_VALUE_FLOAT_DATA, SERVO_OUTPUT_RAW_DATA, SYS_STATUS_DATA, VFR_HUD_DATA,
};
use mavlink::MessageData;
use schemas::config::{BridgeConfig, Home};
use schemas::wire::{plant_flags, PlantState, MAX_BEAMS};

use crate::geo::latitude_longitude;

/// Short beam names for NAMED_VALUE_FLOAT (at most 6 characters, the names are 10), in the
/// plant's sensor order.
pub const BEAM_NAMES: [&str; MAX_BEAMS] = ["fus", "rwing", "lwing", "rhtail", "lhtail", "vtail"];

/// The streams decimated from the plant's state samples by simulation time, in the order of
/// `BridgeRates::streams` (whose rates they start at).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum StreamKind {
    /// SYS_STATUS.
    SysStatus,
    /// ATTITUDE.
    Attitude,
    /// GLOBAL_POSITION_INT.
    GlobalPositionInt,
    /// VFR_HUD.
    VfrHud,
    /// SERVO_OUTPUT_RAW.
    ServoOutputRaw,
    /// NAMED_VALUE_FLOAT (several messages a sample).
    NamedValueFloat,
    /// GPS_RAW_INT.
    GpsRawInt,
    /// EXTENDED_SYS_STATE.
    ExtendedSysState,
    /// HOME_POSITION.
    HomePosition,
}

impl StreamKind {
    /// Every stream, in `BridgeRates::streams` order.
    pub const ALL: [StreamKind; 9] = [
        StreamKind::SysStatus,
        StreamKind::Attitude,
        StreamKind::GlobalPositionInt,
        StreamKind::VfrHud,
        StreamKind::ServoOutputRaw,
        StreamKind::NamedValueFloat,
        StreamKind::GpsRawInt,
        StreamKind::ExtendedSysState,
        StreamKind::HomePosition,
    ];

    /// The MAVLink message id the stream sends.
    pub fn message_id(self) -> u32 {
        match self {
            StreamKind::SysStatus => SYS_STATUS_DATA::ID,
            StreamKind::Attitude => ATTITUDE_DATA::ID,
            StreamKind::GlobalPositionInt => GLOBAL_POSITION_INT_DATA::ID,
            StreamKind::VfrHud => VFR_HUD_DATA::ID,
            StreamKind::ServoOutputRaw => SERVO_OUTPUT_RAW_DATA::ID,
            StreamKind::NamedValueFloat => NAMED_VALUE_FLOAT_DATA::ID,
            StreamKind::GpsRawInt => GPS_RAW_INT_DATA::ID,
            StreamKind::ExtendedSysState => EXTENDED_SYS_STATE_DATA::ID,
            StreamKind::HomePosition => HOME_POSITION_DATA::ID,
        }
    }

    /// The stream that sends message `id`.
    pub fn of_message(id: u32) -> Option<StreamKind> {
        Self::ALL.into_iter().find(|k| k.message_id() == id)
    }
}

/// What the telemetry messages are made of: the latest state, the flight's status, the
/// configuration and the control ranges.
#[derive(Clone, Copy)]
pub struct Snapshot<'a> {
    /// The latest state sample (none before the first).
    pub state: Option<&'a PlantState>,
    /// The heartbeat's and the system status's view of the flight.
    pub status: &'a FlightStatus,
    /// The bridge's configuration (home, stream settings).
    pub config: &'a BridgeConfig,
    /// The control ranges (thrust and surfaces), which scale throttle and servos.
    pub ranges: &'a [[f64; 2]; 4],
}

impl Snapshot<'_> {
    /// The one message of stream `kind` (`None` for NAMED_VALUE_FLOAT, which is several, and
    /// for the state's messages before the first state).
    pub fn message(&self, kind: StreamKind) -> Option<MavMessage> {
        let home = &self.config.home;
        match kind {
            StreamKind::SysStatus => return Some(sys_status(self.status)),
            StreamKind::ExtendedSysState => return Some(extended_sys_state(self.status)),
            StreamKind::HomePosition => return Some(home_position(home)),
            StreamKind::NamedValueFloat => return None,
            _ => {}
        }
        let s = self.state?;
        Some(match kind {
            StreamKind::Attitude => attitude(s),
            StreamKind::GlobalPositionInt => global_position(s, home),
            StreamKind::VfrHud => vfr_hud(s, self.ranges),
            StreamKind::ServoOutputRaw => servo_output(s, self.ranges),
            _ => gps_raw_int(s, home),
        })
    }
}

/// What the heartbeat and the system status say about the flight.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct FlightStatus {
    /// A state sample has arrived recently.
    pub plant_alive: bool,
    /// The latest state's flags ([`plant_flags`]).
    pub flags: u32,
    /// The law of the controller holding authority ([`schemas::config::Law::code`]), if known.
    pub law: Option<u32>,
    /// A controller holds authority over the plant.
    pub controlled: bool,
    /// Commands the plant rejected so far (all kinds).
    pub rejected_commands: u64,
    /// FAILSAFE episodes so far.
    pub failsafe_episodes: u64,
    /// Inbound MAVLink defects so far.
    pub link_errors: u64,
    /// Inbound MAVLink frames accepted so far.
    pub link_frames: u64,
}

impl FlightStatus {
    /// MAV_STATE: STANDBY without a plant, CRITICAL in FAILSAFE, POWEROFF once finished,
    /// ACTIVE otherwise.
    pub fn mav_state(&self) -> MavState {
        if !self.plant_alive {
            MavState::MAV_STATE_STANDBY
        } else if self.flags & plant_flags::FINISHED != 0 {
            MavState::MAV_STATE_POWEROFF
        } else if self.flags & plant_flags::FAILSAFE != 0 {
            MavState::MAV_STATE_CRITICAL
        } else {
            MavState::MAV_STATE_ACTIVE
        }
    }
}

/// HEARTBEAT: a fixed-wing aircraft with a generic autopilot, armed, stabilized and guided
/// (its setpoints come from the ground station's commands) while the plant flies. No custom
/// mode is flagged: ground stations decode a flagged one with a flight stack's mode names
/// (MAVProxy reads ArduPlane's for a fixed wing), which would misname the control law; the
/// law in authority is announced in STATUSTEXT instead.
pub fn heartbeat(status: &FlightStatus) -> MavMessage {
    let mut base_mode = MavModeFlag::empty();
    if status.plant_alive {
        base_mode |= MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED
            | MavModeFlag::MAV_MODE_FLAG_STABILIZE_ENABLED
            | MavModeFlag::MAV_MODE_FLAG_GUIDED_ENABLED;
    }
    MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        custom_mode: 0,
        mavtype: MavType::MAV_TYPE_FIXED_WING,
        autopilot: MavAutopilot::MAV_AUTOPILOT_GENERIC,
        base_mode,
        system_status: status.mav_state(),
        mavlink_version: 3,
    })
}

/// The plant's measured quantities, as the sensors that would give them: body rates (gyro),
/// specific force (accelerometer), heading (magnetometer), altitude (static pressure),
/// airspeed (pitot) and position (GPS). They are the simulation's truth.
const SENSORS: MavSysStatusSensor = MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_3D_GYRO
    .union(MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_3D_ACCEL)
    .union(MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_3D_MAG)
    .union(MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE)
    .union(MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_DIFFERENTIAL_PRESSURE)
    .union(MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_GPS)
    .union(MavSysStatusSensor::MAV_SYS_STATUS_AHRS);
/// The controller's loops: rates, attitude and altitude.
const CONTROL_LOOPS: MavSysStatusSensor = MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL
    .union(MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION)
    .union(MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL);
/// The engines and surfaces, and the pre-flight check (the plant started trimmed).
const PLANT: MavSysStatusSensor = MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
    .union(MavSysStatusSensor::MAV_SYS_STATUS_PREARM_CHECK);

/// SYS_STATUS. Present: the simulated sensors, the control loops, the engines and surfaces,
/// the pre-flight check. Enabled and healthy: the sensors, engines and surfaces and the
/// pre-flight check while the plant flies (a state within 2 s); the control loops while a
/// controller holds authority outside FAILSAFE (enabled, not healthy, in FAILSAFE). No
/// battery. `errors_comm` the inbound link's defects, `drop_rate_comm` their share (c%),
/// `errors_count1` the plant's rejected commands and `errors_count2` its FAILSAFE episodes
/// (saturating at 65 535).
pub fn sys_status(status: &FlightStatus) -> MavMessage {
    let failsafe = status.flags & plant_flags::FAILSAFE != 0;
    let flying = status.plant_alive && status.flags & plant_flags::FINISHED == 0;
    let none = MavSysStatusSensor::empty();
    let plant = if flying { SENSORS | PLANT } else { none };
    let loops_enabled = if flying && (status.controlled || failsafe) { CONTROL_LOOPS } else { none };
    let loops_healthy = if flying && status.controlled && !failsafe { CONTROL_LOOPS } else { none };
    let saturate = |n: u64| n.min(u64::from(u16::MAX)) as u16;
    let inbound = status.link_errors + status.link_frames;
    let drop_rate = (10_000 * status.link_errors).checked_div(inbound).unwrap_or(0).min(10_000) as u16;
    MavMessage::SYS_STATUS(SYS_STATUS_DATA {
        onboard_control_sensors_present: SENSORS | CONTROL_LOOPS | PLANT,
        onboard_control_sensors_enabled: plant | loops_enabled,
        onboard_control_sensors_health: plant | loops_healthy,
        load: 0,
        voltage_battery: u16::MAX,
        current_battery: -1,
        drop_rate_comm: drop_rate,
        errors_comm: saturate(status.link_errors),
        errors_count1: saturate(status.rejected_commands),
        errors_count2: saturate(status.failsafe_episodes),
        errors_count3: 0,
        errors_count4: 0,
        battery_remaining: -1,
        ..SYS_STATUS_DATA::default()
    })
}

/// EXTENDED_SYS_STATE: in the air while the plant flies (a fixed wing: no VTOL state).
pub fn extended_sys_state(status: &FlightStatus) -> MavMessage {
    let flying = status.plant_alive && status.flags & plant_flags::FINISHED == 0;
    MavMessage::EXTENDED_SYS_STATE(EXTENDED_SYS_STATE_DATA {
        vtol_state: MavVtolState::MAV_VTOL_STATE_UNDEFINED,
        landed_state: if flying {
            MavLandedState::MAV_LANDED_STATE_IN_AIR
        } else {
            MavLandedState::MAV_LANDED_STATE_UNDEFINED
        },
    })
}

/// HOME_POSITION: the NED origin `home` (its latitude, longitude and height above mean sea
/// level; in the local NED frame at sea level, home is at Z = −height), facing north.
pub fn home_position(home: &Home) -> MavMessage {
    MavMessage::HOME_POSITION(HOME_POSITION_DATA {
        latitude: (home.latitude_deg * 1e7).round() as i32,
        longitude: (home.longitude_deg * 1e7).round() as i32,
        altitude: (home.altitude_m * 1000.0).round() as i32,
        z: -home.altitude_m as f32,
        q: [1.0, 0.0, 0.0, 0.0],
        ..HOME_POSITION_DATA::default()
    })
}

/// GPS_RAW_INT: a 3-D fix at the true position (latitude and longitude about `home`, altitude
/// above mean sea level), ground speed and course over ground from the true velocity; the
/// dilutions of precision of an ideal constellation (1.0), the satellite count unknown.
pub fn gps_raw_int(s: &PlantState, home: &Home) -> MavMessage {
    let [north, east, _] = s.position_ned_m;
    let (lat, lon) = latitude_longitude(home, north, east);
    let [vn, ve, _] = velocity_ned(s);
    let ground_speed = vn.hypot(ve);
    let course = ve.atan2(vn).to_degrees().rem_euclid(360.0);
    MavMessage::GPS_RAW_INT(GPS_RAW_INT_DATA {
        time_usec: (s.header.sim_time_s * 1e6).round().max(0.0) as u64,
        fix_type: GpsFixType::GPS_FIX_TYPE_3D_FIX,
        lat: (lat * 1e7).round() as i32,
        lon: (lon * 1e7).round() as i32,
        alt: (s.altitude_m * 1000.0).round().clamp(f64::from(i32::MIN), f64::from(i32::MAX)) as i32,
        eph: 100,
        epv: 100,
        vel: (ground_speed * 100.0).round().clamp(0.0, f64::from(u16::MAX - 1)) as u16,
        cog: ((course * 100.0).round() as u16) % 36_000,
        satellites_visible: u8::MAX,
        ..GPS_RAW_INT_DATA::default()
    })
}

/// What the bridge can do, as AUTOPILOT_VERSION says: MAVLink 2, COMMAND_INT,
/// SET_ATTITUDE_TARGET, the mission protocol with integer positions (MISSION_ITEM_INT), and
/// the parameter protocol with whole numbers cast to floats.
pub const CAPABILITIES: MavProtocolCapability = MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_MAVLINK2
    .union(MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_COMMAND_INT)
    .union(MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_MISSION_INT)
    .union(MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET)
    .union(MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST);

/// AUTOPILOT_VERSION: [`CAPABILITIES`], and the bridge's version as the flight software's
/// (major, minor, patch, release type "official" in the four bytes, as MAVLink encodes it).
pub fn autopilot_version() -> MavMessage {
    let part = |s: &str| s.parse::<u32>().unwrap_or(0) & 0xff;
    let version = (part(env!("CARGO_PKG_VERSION_MAJOR")) << 24)
        | (part(env!("CARGO_PKG_VERSION_MINOR")) << 16)
        | (part(env!("CARGO_PKG_VERSION_PATCH")) << 8)
        | 0xff;
    MavMessage::AUTOPILOT_VERSION(AUTOPILOT_VERSION_DATA {
        capabilities: CAPABILITIES,
        flight_sw_version: version,
        ..AUTOPILOT_VERSION_DATA::default()
    })
}

/// Simulation time in ms, as MAVLink's `time_boot_ms`.
pub fn time_ms(s: &PlantState) -> u32 {
    (s.header.sim_time_s * 1000.0).round().clamp(0.0, f64::from(u32::MAX)) as u32
}

/// ATTITUDE: Euler angles and body rates.
pub fn attitude(s: &PlantState) -> MavMessage {
    let [roll, pitch, yaw] = s.euler_rad;
    let [p, q, r] = s.body_rates_rad_s;
    MavMessage::ATTITUDE(ATTITUDE_DATA {
        time_boot_ms: time_ms(s),
        roll: roll as f32,
        pitch: pitch as f32,
        yaw: yaw as f32,
        rollspeed: p as f32,
        pitchspeed: q as f32,
        yawspeed: r as f32,
    })
}

/// The body-origin velocity in NED, m/s: C_bnᵀ (u, v, w) with the 3-2-1 Euler angles.
pub fn velocity_ned(s: &PlantState) -> [f64; 3] {
    let [phi, theta, psi] = s.euler_rad;
    let [u, v, w] = s.body_velocity_m_s;
    let (sf, cf) = phi.sin_cos();
    let (st, ct) = theta.sin_cos();
    let (sp, cp) = psi.sin_cos();
    [
        ct * cp * u + (sf * st * cp - cf * sp) * v + (cf * st * cp + sf * sp) * w,
        ct * sp * u + (sf * st * sp + cf * cp) * v + (cf * st * sp - sf * cp) * w,
        -st * u + sf * ct * v + cf * ct * w,
    ]
}

/// Heading ψ in degrees, 0 to 360.
fn heading_deg(s: &PlantState) -> f64 {
    s.euler_rad[2].to_degrees().rem_euclid(360.0)
}

/// GLOBAL_POSITION_INT: latitude and longitude from `home`, altitude above mean sea level and
/// above home, NED velocity, heading.
pub fn global_position(s: &PlantState, home: &Home) -> MavMessage {
    let [north, east, _] = s.position_ned_m;
    let (lat, lon) = latitude_longitude(home, north, east);
    let [vn, ve, vd] = velocity_ned(s);
    let cm_s = |v: f64| (v * 100.0).round().clamp(f64::from(i16::MIN), f64::from(i16::MAX)) as i16;
    let mm = |h: f64| (h * 1000.0).round().clamp(f64::from(i32::MIN), f64::from(i32::MAX)) as i32;
    MavMessage::GLOBAL_POSITION_INT(GLOBAL_POSITION_INT_DATA {
        time_boot_ms: time_ms(s),
        lat: (lat * 1e7).round() as i32,
        lon: (lon * 1e7).round() as i32,
        alt: mm(s.altitude_m),
        relative_alt: mm(s.altitude_m - home.altitude_m),
        vx: cm_s(vn),
        vy: cm_s(ve),
        vz: cm_s(vd),
        hdg: ((heading_deg(s) * 100.0).round() as u16) % 36_000,
    })
}

/// VFR_HUD: airspeed, ground speed, altitude, climb rate, heading and throttle (% of the
/// thrust range).
pub fn vfr_hud(s: &PlantState, ranges: &[[f64; 2]; 4]) -> MavMessage {
    let [vn, ve, vd] = velocity_ned(s);
    let [lo, hi] = ranges[0];
    let throttle = ((s.applied_controls[0] - lo) / (hi - lo) * 100.0).clamp(0.0, 100.0);
    MavMessage::VFR_HUD(VFR_HUD_DATA {
        airspeed: s.airspeed_m_s as f32,
        groundspeed: vn.hypot(ve) as f32,
        alt: s.altitude_m as f32,
        climb: -vd as f32,
        heading: (heading_deg(s).round() as i16) % 360,
        throttle: throttle.round() as u16,
    })
}

/// SERVO_OUTPUT_RAW: servos 1–4 = aileron, elevator, throttle, rudder as pulse widths of
/// 1000–2000 µs over their ranges (the surfaces centred on 1500 µs at zero deflection).
pub fn servo_output(s: &PlantState, ranges: &[[f64; 2]; 4]) -> MavMessage {
    let surface = |k: usize| {
        let [lo, hi] = ranges[k];
        let half = hi.abs().max(lo.abs());
        (1500.0 + 500.0 * (s.applied_controls[k] / half)).clamp(1000.0, 2000.0).round() as u16
    };
    let [lo, hi] = ranges[0];
    let throttle =
        (1000.0 + 1000.0 * (s.applied_controls[0] - lo) / (hi - lo)).clamp(1000.0, 2000.0).round() as u16;
    MavMessage::SERVO_OUTPUT_RAW(SERVO_OUTPUT_RAW_DATA {
        time_usec: ((s.header.sim_time_s * 1e6).round() as u64 % (1 << 32)) as u32,
        servo1_raw: surface(1),
        servo2_raw: surface(2),
        servo3_raw: throttle,
        servo4_raw: surface(3),
        port: 0,
        ..SERVO_OUTPUT_RAW_DATA::default()
    })
}

/// NAMED_VALUE_FLOAT: `tip_<beam>` (m) and `rbm_<beam>` (N m) of every beam carried, then
/// `eta7`, `eta8`, … for the first `config.modal_amplitudes` elastic modes.
pub fn named_values(s: &PlantState, config: &BridgeConfig, out: &mut Vec<MavMessage>) {
    out.clear();
    let time_boot_ms = time_ms(s);
    let mut push = |name: &str, value: f64| {
        out.push(MavMessage::NAMED_VALUE_FLOAT(NAMED_VALUE_FLOAT_DATA {
            time_boot_ms,
            value: value as f32,
            name: name.into(),
        }));
    };
    let beams = (s.n_beams as usize).min(MAX_BEAMS);
    for (k, beam) in BEAM_NAMES.iter().enumerate().take(beams) {
        push(&format!("tip_{beam}"), s.tip_deflection_m[k]);
        push(&format!("rbm_{beam}"), s.root_bending_moment_nm[k]);
    }
    let modes = (s.n_modes as usize).min(config.modal_amplitudes);
    for k in 0..modes {
        push(&format!("eta{}", k + 7), s.modal_amplitude[k]);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn velocity_turns_with_the_euler_angles() {
        let mut s = PlantState { body_velocity_m_s: [200.0, 0.0, 10.0], ..PlantState::default() };
        // Level, heading north: u north, w down.
        let v = velocity_ned(&s);
        assert!((v[0] - 200.0).abs() < 1e-12 && v[1].abs() < 1e-12 && (v[2] - 10.0).abs() < 1e-12);
        // Heading east, pitched up by α = atan(w/u): flying level.
        s.euler_rad = [0.0, (10.0f64 / 200.0).atan(), std::f64::consts::FRAC_PI_2];
        let v = velocity_ned(&s);
        assert!(
            v[0].abs() < 1e-9 && (v[1] - 200.0f64.hypot(10.0)).abs() < 1e-9 && v[2].abs() < 1e-9,
            "{v:?}"
        );
        // Banked 90° right, heading north: the body z axis (w) points west.
        s.euler_rad = [std::f64::consts::FRAC_PI_2, 0.0, 0.0];
        let v = velocity_ned(&s);
        assert!((v[0] - 200.0).abs() < 1e-9 && (v[1] + 10.0).abs() < 1e-9 && v[2].abs() < 1e-9, "{v:?}");
    }

    #[test]
    fn the_streams_are_in_the_order_and_of_the_names_of_the_configured_rates() {
        use mavlink::Message;
        let rates = schemas::config::BridgeRates::default().streams();
        assert_eq!(rates.len(), StreamKind::ALL.len());
        for (k, kind) in StreamKind::ALL.into_iter().enumerate() {
            assert_eq!(kind as usize, k);
            let name = MavMessage::default_message_from_id(kind.message_id()).unwrap().message_name();
            assert_eq!(rates[k].0, format!("{}_hz", name.to_lowercase()));
            assert_eq!(StreamKind::of_message(kind.message_id()), Some(kind));
        }
    }
}
