//! Runtime configuration shared by the processes, as TOML sections (`[plant]`, `[controller]`
//! of a flight scenario), checked on load: errors name the field and the reason.

use serde::Deserialize;

/// What the plant holds while in FAILSAFE.
#[derive(Clone, Copy, Debug, Default, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum FailsafeHold {
    /// The trim command.
    #[default]
    Trim,
    /// The last valid command.
    Last,
}

/// The controls' names in their order u = [F_e, δa, δe, δr] (wire, logs, ranges).
pub const CONTROL_NAMES: [&str; 4] = ["thrust_n", "aileron_rad", "elevator_rad", "rudder_rad"];

/// Admissible ranges of the controls, [min, max] each: the plant's clamp, the trim's bounds
/// and the controllers' saturation, and `[plant.limits]` in a scenario. The defaults are those
/// of a 757-class twin.
#[derive(Clone, Copy, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ControlLimits {
    /// Total thrust, N.
    pub thrust_n: [f64; 2],
    /// Aileron, rad.
    pub aileron_rad: [f64; 2],
    /// Elevator, rad.
    pub elevator_rad: [f64; 2],
    /// Rudder, rad.
    pub rudder_rad: [f64; 2],
}

impl Default for ControlLimits {
    fn default() -> Self {
        let surface = 25f64.to_radians();
        Self {
            thrust_n: [0.0, 380_000.0],
            aileron_rad: [-surface, surface],
            elevator_rad: [-surface, surface],
            rudder_rad: [-30f64.to_radians(), 30f64.to_radians()],
        }
    }
}

impl ControlLimits {
    /// The ranges in control order [F_e, δa, δe, δr].
    pub fn ranges(&self) -> [[f64; 2]; 4] {
        [self.thrust_n, self.aileron_rad, self.elevator_rad, self.rudder_rad]
    }

    /// The first of `u` (control order) outside its range: (name, value, [min, max]).
    pub fn violation(&self, u: [f64; 4]) -> Option<(&'static str, f64, [f64; 2])> {
        CONTROL_NAMES
            .iter()
            .zip(u)
            .zip(self.ranges())
            .find(|((_, value), [lo, hi])| !(lo..=hi).contains(&value))
            .map(|((name, value), range)| (*name, value, range))
    }
}

/// `[plant]`: the plant process's timing and command handling.
#[derive(Clone, Copy, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct PlantRuntime {
    /// Real time: FAILSAFE when no valid command arrived for this long, s.
    pub failsafe_timeout_s: f64,
    /// Lockstep: how long to wait for the answer to a state before holding the failsafe
    /// command for that step, s.
    pub lockstep_timeout_s: f64,
    /// What FAILSAFE holds.
    pub failsafe_hold: FailsafeHold,
    /// Status publication rate, Hz.
    pub status_rate_hz: f64,
    /// Command limits; [`ControlLimits::default`] when absent.
    pub limits: Option<ControlLimits>,
    /// Real time: the answer to a state is in time when it arrives within this long after the
    /// state's deadline; the next step is integrated then at the latest, with the freshest
    /// valid command, s (half a period when absent; less than a period).
    pub command_window_s: Option<f64>,
    /// Real time: the plant sleeps until this long before a state's deadline on an absolute
    /// timer and polls from then on, so that the state leaves at its deadline although a wake
    /// from sleep is late by tens to hundreds of µs, s (0: sleep to the deadline itself).
    pub publish_lead_s: f64,
    /// Real time: after publishing a state the plant polls for its answer this long, then
    /// waits on the command event until the end of the window, s.
    pub command_poll_s: f64,
    /// Real time: run the plant's main thread and its elastic thread on the cores of
    /// [`crate::timing::Placement`] (threads that poll around one deadline must not share a core).
    pub pin_to_cores: bool,
}

impl Default for PlantRuntime {
    fn default() -> Self {
        Self {
            failsafe_timeout_s: 0.02,
            lockstep_timeout_s: 10.0,
            failsafe_hold: FailsafeHold::Trim,
            status_rate_hz: 10.0,
            limits: None,
            command_window_s: None,
            publish_lead_s: 200e-6,
            command_poll_s: 300e-6,
            pin_to_cores: true,
        }
    }
}

/// A configuration value out of its range: the field (TOML path) and why.
#[derive(Clone, Debug, PartialEq)]
pub struct ConfigError {
    /// The field, e.g. `plant.failsafe_timeout_s`.
    pub field: String,
    /// Why it is refused.
    pub reason: String,
}

impl std::fmt::Display for ConfigError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "field '{}': {}", self.field, self.reason)
    }
}

impl std::error::Error for ConfigError {}

fn refuse(field: &str, reason: String) -> ConfigError {
    ConfigError { field: field.to_string(), reason }
}

fn positive(field: &str, v: f64, max: f64) -> Result<(), ConfigError> {
    if v.is_finite() && v > 0.0 && v <= max {
        Ok(())
    } else {
        Err(refuse(field, format!("{v}: must be positive and at most {max}")))
    }
}

fn within(field: &str, v: f64, lo: f64, hi: f64) -> Result<(), ConfigError> {
    if v.is_finite() && (lo..=hi).contains(&v) {
        Ok(())
    } else {
        Err(refuse(field, format!("{v}: must be {lo} to {hi}")))
    }
}

impl PlantRuntime {
    /// The command window for a coupling period `period_s`: the configured one, or half the
    /// period.
    pub fn command_window(&self, period_s: f64) -> f64 {
        self.command_window_s.unwrap_or(0.5 * period_s)
    }

    /// Checks the timing against the coupling period: the window must end before the next
    /// deadline, and the lead and the poll fit in a period.
    pub fn validate_timing(&self, period_s: f64) -> Result<(), ConfigError> {
        let window = self.command_window(period_s);
        if window >= period_s {
            return Err(refuse(
                "plant.command_window_s",
                format!("{window}: must be shorter than the coupling period ({period_s} s)"),
            ));
        }
        for (field, v) in
            [("plant.publish_lead_s", self.publish_lead_s), ("plant.command_poll_s", self.command_poll_s)]
        {
            if v >= period_s {
                return Err(refuse(
                    field,
                    format!("{v}: must be shorter than the coupling period ({period_s} s)"),
                ));
            }
        }
        Ok(())
    }

    /// The admissible command ranges: `[plant.limits]`, or the defaults.
    pub fn command_limits(&self) -> ControlLimits {
        self.limits.unwrap_or_default()
    }

    /// Checks the ranges; the error names the field.
    pub fn validate(&self) -> Result<(), ConfigError> {
        positive("plant.failsafe_timeout_s", self.failsafe_timeout_s, 10.0)?;
        positive("plant.lockstep_timeout_s", self.lockstep_timeout_s, 3600.0)?;
        positive("plant.status_rate_hz", self.status_rate_hz, 1000.0)?;
        if let Some(w) = self.command_window_s {
            positive("plant.command_window_s", w, 1.0)?;
        }
        within("plant.publish_lead_s", self.publish_lead_s, 0.0, 0.01)?;
        within("plant.command_poll_s", self.command_poll_s, 0.0, 0.01)?;
        if let Some(l) = &self.limits {
            for (name, [lo, hi]) in CONTROL_NAMES.iter().zip(l.ranges()) {
                if !(lo.is_finite() && hi.is_finite() && lo < hi) {
                    return Err(refuse(
                        &format!("plant.limits.{name}"),
                        format!("[{lo}, {hi}]: need finite min < max"),
                    ));
                }
            }
        }
        Ok(())
    }
}

/// Control laws a controller process can run.
#[derive(Clone, Copy, Debug, Default, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum Law {
    /// LQR with integral action on the reduced model.
    #[default]
    Baseline,
    /// The baseline augmented by direct model-reference adaptive control (ν = 0).
    Mrac,
    /// The baseline augmented by MRAC with Nguyen's optimal control modification (ν > 0).
    Ocm,
}

impl Law {
    /// The code carried in [`crate::wire::ControllerStatus::law`].
    pub fn code(self) -> u32 {
        match self {
            Self::Baseline => 1,
            Self::Mrac => 2,
            Self::Ocm => 3,
        }
    }

    /// Lower-case name.
    pub fn name(self) -> &'static str {
        match self {
            Self::Baseline => "baseline",
            Self::Mrac => "mrac",
            Self::Ocm => "ocm",
        }
    }

    /// All laws, in code order.
    pub const ALL: [Self; 3] = [Self::Baseline, Self::Mrac, Self::Ocm];

    /// The law of a lower-case name (as `--law` takes it); the error lists the names.
    pub fn parse(name: &str) -> Result<Self, String> {
        Self::ALL.into_iter().find(|l| l.name() == name).ok_or_else(|| {
            let names: Vec<&str> = Self::ALL.iter().map(|l| l.name()).collect();
            format!("'{name}': not a control law (one of {})", names.join(", "))
        })
    }
}

/// `[controller.adaptive]`: the adaptive augmentation of the MRAC and OCM laws,
///
///   Θ̇ = −Γ Φ(x) (eᵀ P B − ν Φ(x)ᵀ Θ Bᵀ P A_m⁻¹ B),   u = u_bl − Θᵀ Φ(x),
///
/// with e the rigid-body tracking error against the reference model and Φ the regressor,
/// both in the Bryson-scaled units of the baseline design (an error of one allowed
/// excursion is 1). The defaults are the ones `gtm compare` is run with.
#[derive(Clone, Copy, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct AdaptiveConfig {
    /// Adaptation rate Γ = γ I, 1/s.
    pub gamma: f64,
    /// OCM modification parameter ν of the `ocm` law (the `mrac` law uses ν = 0).
    pub nu: f64,
    /// Projection bound: every column θ_j of Θ stays in the ball ‖θ_j‖ ≤ theta_max.
    pub theta_max: f64,
    /// Corner frequency of the second-order low-pass through which the tracking error and
    /// the regressor pass before they reach the adaptive law, Hz: below the first elastic
    /// mode, so that structural vibration does not drive the adaptation.
    pub filter_hz: f64,
}

impl Default for AdaptiveConfig {
    fn default() -> Self {
        Self { gamma: 0.25, nu: 0.5, theta_max: 1.5, filter_hz: 1.5 }
    }
}

impl AdaptiveConfig {
    /// Checks the ranges; the error names the field.
    pub fn validate(&self) -> Result<(), ConfigError> {
        positive("controller.adaptive.gamma", self.gamma, 1e6)?;
        if !(self.nu.is_finite() && (0.0..=100.0).contains(&self.nu)) {
            return Err(refuse("controller.adaptive.nu", format!("{}: must be 0 to 100", self.nu)));
        }
        positive("controller.adaptive.theta_max", self.theta_max, 1e3)?;
        positive("controller.adaptive.filter_hz", self.filter_hz, 100.0)
    }
}

/// `[controller]`: which law, on which design model.
#[derive(Clone, Copy, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct ControllerRuntime {
    /// The law.
    pub law: Law,
    /// Elastic modes of the reduced design model.
    pub reduced_modes: usize,
    /// How long to wait at start for a reference profile before holding trim, s.
    pub reference_wait_s: f64,
    /// The adaptive augmentation (laws `mrac` and `ocm`).
    pub adaptive: AdaptiveConfig,
    /// Real time: the controller sleeps until this long before the next state is due (the
    /// last state's deadline plus the period) and polls from then on, s (0: wait on the event).
    pub state_lead_s: f64,
    /// Real time: it polls at most this long past the state's due time, then waits on the
    /// state event, s.
    pub state_poll_s: f64,
    /// A delay the controller adds before answering, s: to try a plant's command window
    /// (0 in flight).
    pub answer_delay_s: f64,
    /// Real time: run on the controller's core of [`crate::timing::Placement`].
    pub pin_to_core: bool,
}

impl Default for ControllerRuntime {
    fn default() -> Self {
        Self {
            law: Law::Baseline,
            reduced_modes: 2,
            reference_wait_s: 0.0,
            adaptive: AdaptiveConfig::default(),
            state_lead_s: 200e-6,
            state_poll_s: 300e-6,
            answer_delay_s: 0.0,
            pin_to_core: true,
        }
    }
}

impl ControllerRuntime {
    /// Checks the ranges; the error names the field.
    pub fn validate(&self) -> Result<(), ConfigError> {
        if !(1..=8).contains(&self.reduced_modes) {
            return Err(refuse(
                "controller.reduced_modes",
                format!("{}: must be 1 to 8", self.reduced_modes),
            ));
        }
        if !(self.reference_wait_s.is_finite() && (0.0..=60.0).contains(&self.reference_wait_s)) {
            let reason = format!("{}: must be 0 to 60", self.reference_wait_s);
            return Err(refuse("controller.reference_wait_s", reason));
        }
        within("controller.state_lead_s", self.state_lead_s, 0.0, 0.01)?;
        within("controller.state_poll_s", self.state_poll_s, 0.0, 0.01)?;
        within("controller.answer_delay_s", self.answer_delay_s, 0.0, 0.1)?;
        self.adaptive.validate()
    }
}

/// Where the ground station's map puts the body origin's NED origin.
#[derive(Clone, Copy, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct Home {
    /// Geodetic latitude, degrees north.
    pub latitude_deg: f64,
    /// Longitude, degrees east.
    pub longitude_deg: f64,
    /// Height of the NED origin above mean sea level, m (the plant's altitude is −Z above it).
    pub altitude_m: f64,
}

impl Default for Home {
    /// NASA Wallops Flight Facility, where the AirSTAR GTM flew; the origin at sea level.
    fn default() -> Self {
        Self { latitude_deg: 37.9402, longitude_deg: -75.4664, altitude_m: 0.0 }
    }
}

/// The slowest heartbeat, Hz (one every 10 s: ground stations call a vehicle lost after
/// a few seconds of silence already).
pub const MIN_HEARTBEAT_HZ: f64 = 0.1;

/// `[bridge.rates]`: telemetry rates, Hz of simulated time (decimated from the plant's
/// stream; 0 turns a message off). The heartbeat is in wall-clock time.
#[derive(Clone, Copy, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct BridgeRates {
    /// HEARTBEAT, Hz of wall-clock time.
    pub heartbeat_hz: f64,
    /// SYS_STATUS.
    pub sys_status_hz: f64,
    /// ATTITUDE.
    pub attitude_hz: f64,
    /// GLOBAL_POSITION_INT.
    pub global_position_int_hz: f64,
    /// VFR_HUD.
    pub vfr_hud_hz: f64,
    /// SERVO_OUTPUT_RAW.
    pub servo_output_raw_hz: f64,
    /// NAMED_VALUE_FLOAT: tip deflections, root bending moments, modal amplitudes (each name
    /// at this rate).
    pub named_value_float_hz: f64,
    /// GPS_RAW_INT.
    pub gps_raw_int_hz: f64,
    /// EXTENDED_SYS_STATE.
    pub extended_sys_state_hz: f64,
    /// HOME_POSITION.
    pub home_position_hz: f64,
}

impl Default for BridgeRates {
    fn default() -> Self {
        Self {
            heartbeat_hz: 1.0,
            sys_status_hz: 2.0,
            attitude_hz: 50.0,
            global_position_int_hz: 10.0,
            vfr_hud_hz: 10.0,
            servo_output_raw_hz: 10.0,
            named_value_float_hz: 10.0,
            gps_raw_int_hz: 5.0,
            extended_sys_state_hz: 1.0,
            home_position_hz: 0.5,
        }
    }
}

impl BridgeRates {
    /// (field, rate) of the streams decimated from the plant's samples.
    pub fn streams(&self) -> [(&'static str, f64); 9] {
        [
            ("sys_status_hz", self.sys_status_hz),
            ("attitude_hz", self.attitude_hz),
            ("global_position_int_hz", self.global_position_int_hz),
            ("vfr_hud_hz", self.vfr_hud_hz),
            ("servo_output_raw_hz", self.servo_output_raw_hz),
            ("named_value_float_hz", self.named_value_float_hz),
            ("gps_raw_int_hz", self.gps_raw_int_hz),
            ("extended_sys_state_hz", self.extended_sys_state_hz),
            ("home_position_hz", self.home_position_hz),
        ]
    }
}

/// `[bridge]`: the MAVLink bridge `gtm-bridge` (docs/runtime.md §6).
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct BridgeConfig {
    /// MAVLink system id of the aircraft (1…255).
    pub system_id: u8,
    /// Where telemetry goes (`udpout`), `ip:port`.
    pub gcs: String,
    /// The bridge's own UDP socket, where commands arrive, `ip:port` (port 0: any free one).
    /// Loopback by default; another address is the user's explicit choice.
    pub bind: String,
    /// The NED origin on the map.
    pub home: Home,
    /// Telemetry rates.
    pub rates: BridgeRates,
    /// Modal amplitudes sent as NAMED_VALUE_FLOAT `eta7`, `eta8`, … (0…8).
    pub modal_amplitudes: usize,
    /// MAVLink 2 signing key, 64 hex digits (32 bytes); when set, unsigned or wrongly signed
    /// messages are refused and counted, and the telemetry is signed.
    pub signing_key: Option<String>,
    /// Climb or descent rate of an altitude change, m/s (the setpoint ramps at it).
    pub climb_rate_m_s: f64,
    /// Acceleration of a speed change, m/s².
    pub speed_rate_m_s2: f64,
    /// Rate of an attitude setpoint change, rad/s.
    pub attitude_rate_rad_s: f64,
    /// MANUAL_CONTROL: pitch attitude offset at full stick (x = ±1000), rad.
    pub manual_pitch_rad: f64,
    /// MANUAL_CONTROL: bank angle at full stick (y = ±1000), rad.
    pub manual_bank_rad: f64,
}

impl Default for BridgeConfig {
    fn default() -> Self {
        Self {
            system_id: 1,
            gcs: "127.0.0.1:14550".into(),
            bind: "127.0.0.1:0".into(),
            home: Home::default(),
            rates: BridgeRates::default(),
            modal_amplitudes: 4,
            signing_key: None,
            climb_rate_m_s: 10.0,
            speed_rate_m_s2: 1.0,
            attitude_rate_rad_s: 0.05,
            manual_pitch_rad: 10f64.to_radians(),
            manual_bank_rad: 30f64.to_radians(),
        }
    }
}

impl BridgeConfig {
    /// Checks the ranges and formats; the error names the field.
    pub fn validate(&self) -> Result<(), ConfigError> {
        if self.system_id == 0 {
            return Err(refuse("bridge.system_id", "0 is the broadcast id: must be 1 to 255".into()));
        }
        for (field, address) in [("bridge.gcs", &self.gcs), ("bridge.bind", &self.bind)] {
            if address.parse::<std::net::SocketAddr>().is_err() {
                return Err(refuse(field, format!("'{address}': not an ip:port address")));
            }
        }
        let h = &self.home;
        if !(h.latitude_deg.is_finite() && h.latitude_deg.abs() <= 85.0) {
            return Err(refuse(
                "bridge.home.latitude_deg",
                format!("{}: must be within ±85", h.latitude_deg),
            ));
        }
        if !(h.longitude_deg.is_finite() && h.longitude_deg.abs() <= 180.0) {
            let reason = format!("{}: must be within ±180", h.longitude_deg);
            return Err(refuse("bridge.home.longitude_deg", reason));
        }
        if !(h.altitude_m.is_finite() && (-500.0..=10_000.0).contains(&h.altitude_m)) {
            return Err(refuse("bridge.home.altitude_m", format!("{}: must be -500 to 10000", h.altitude_m)));
        }
        within("bridge.rates.heartbeat_hz", self.rates.heartbeat_hz, MIN_HEARTBEAT_HZ, 10.0)?;
        for (field, rate) in self.rates.streams() {
            if !(rate.is_finite() && (0.0..=1000.0).contains(&rate)) {
                return Err(refuse(&format!("bridge.rates.{field}"), format!("{rate}: must be 0 to 1000")));
            }
        }
        if self.modal_amplitudes > crate::wire::MAX_MODES {
            let reason = format!("{}: at most {}", self.modal_amplitudes, crate::wire::MAX_MODES);
            return Err(refuse("bridge.modal_amplitudes", reason));
        }
        if let Some(key) = &self.signing_key {
            signing_key(key).map_err(|reason| refuse("bridge.signing_key", reason))?;
        }
        positive("bridge.climb_rate_m_s", self.climb_rate_m_s, 100.0)?;
        positive("bridge.speed_rate_m_s2", self.speed_rate_m_s2, 20.0)?;
        positive("bridge.attitude_rate_rad_s", self.attitude_rate_rad_s, 1.0)?;
        positive("bridge.manual_pitch_rad", self.manual_pitch_rad, std::f64::consts::FRAC_PI_6)?;
        positive("bridge.manual_bank_rad", self.manual_bank_rad, std::f64::consts::FRAC_PI_3)
    }
}

/// A MAVLink 2 signing key from its 64 hex digits.
pub fn signing_key(hex: &str) -> Result<[u8; 32], String> {
    let hex = hex.trim();
    if hex.len() != 64 {
        return Err(format!("{} characters: a key is 64 hex digits (32 bytes)", hex.len()));
    }
    let mut key = [0u8; 32];
    for (k, byte) in key.iter_mut().enumerate() {
        let pair = hex.get(2 * k..2 * k + 2).ok_or("not ASCII hex digits")?;
        *byte = u8::from_str_radix(pair, 16).map_err(|_| format!("'{pair}' at {}: not hex digits", 2 * k))?;
    }
    Ok(key)
}

/// The closed-loop sections of a flight scenario, `[plant]`, `[controller]` and `[bridge]`,
/// read without the model library by a process that needs only them (`gtm-bridge`); the
/// other sections are left to the plant, which reads and checks the whole file.
#[derive(Clone, Debug, Default, Deserialize, PartialEq)]
pub struct ProcessSections {
    /// `[plant]`.
    #[serde(default)]
    pub plant: PlantRuntime,
    /// `[controller]`.
    #[serde(default)]
    pub controller: ControllerRuntime,
    /// `[bridge]`.
    #[serde(default)]
    pub bridge: BridgeConfig,
}

/// A TOML parse error on one line (the parser's message spans several, with a caret under
/// the offending token), for errors that name their source first.
pub fn toml_error_line(e: &toml::de::Error) -> String {
    e.to_string().trim().replace('\n', " ")
}

impl ProcessSections {
    /// Reads the sections from a scenario file and checks them; the error names the file
    /// and the field.
    pub fn from_file(path: &std::path::Path) -> Result<Self, String> {
        let source = path.display();
        let text = std::fs::read_to_string(path).map_err(|e| format!("{source}: {e}"))?;
        let sections: Self =
            toml::from_str(&text).map_err(|e| format!("{source}: {}", toml_error_line(&e)))?;
        sections.validate().map_err(|e| format!("{source}: {e}"))?;
        Ok(sections)
    }

    /// Checks each section's ranges.
    pub fn validate(&self) -> Result<(), ConfigError> {
        self.plant.validate()?;
        self.controller.validate()?;
        self.bridge.validate()
    }
}
