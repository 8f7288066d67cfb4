//! The bridge process `gtm-bridge`: MAVLink 2 over UDP on one side, iceoryx2 on the other.
//!
//! Every loop it sleeps 2 ms (it does not listen on the plant's state event: a kHz wake-up
//! and one more notification per plant step would cost the real-time loop more than a
//! telemetry stream of at most a few hundred hertz needs), takes the new state samples
//! (each checked; a bad one is counted and dropped), sends the telemetry that is due in
//! simulation time, reads every datagram waiting on its socket, acts on the commands, and
//! sends the heartbeat when it is due in wall-clock time. It runs until SIGINT or SIGTERM,
//! then writes its summary.
//!
//! Exit codes: 0 stopped by a signal, 1 an error, 2 bad arguments.

use std::collections::BTreeMap;
use std::io::ErrorKind;
use std::net::{SocketAddr, UdpSocket};
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::{Duration, Instant};

use clap::Parser;
use mavlink::dialects::common::{
    MavCmd, MavMessage, MavMissionResult, MavResult, MavSeverity, COMMAND_INT_DATA, COMMAND_LONG_DATA,
    MESSAGE_INTERVAL_DATA, MISSION_ACK_DATA, MISSION_COUNT_DATA, STATUSTEXT_DATA,
};
use mavlink::{Message, MessageData};
use schemas::config::ProcessSections;
use schemas::config::{BridgeConfig, Law};
use schemas::monotonic_ns;
use schemas::services::{self, IpcError};
use schemas::summary::BridgeSummary;
use schemas::wire::{PlantState, PlantStatus};

use crate::commands::{Outcome, SetpointWriter};
use crate::frames::{
    encode, encode_unknown_command_ack, Defects, FrameReader, Inbound, RawCommand, Received, Sender,
};
use crate::parameters::{lookup, no_such_parameter, Store};
use crate::telemetry::{self, FlightStatus, Snapshot, StreamKind};

/// How long to sleep per loop (the state subscriber's buffer holds 4 samples: 4 ms at 1 kHz).
const WAIT: Duration = Duration::from_millis(2);
/// The plant counts as gone after this long without a state sample.
const PLANT_SILENCE: Duration = Duration::from_secs(2);
/// The fastest stream a ground station may ask for (MAV_CMD_SET_MESSAGE_INTERVAL), Hz: the
/// configuration's limit for the decimated streams.
const MAX_STREAM_HZ: f64 = 1000.0;
/// The fastest heartbeat, Hz (as the configuration's limit).
const MAX_HEARTBEAT_HZ: f64 = 10.0;

/// The GTM's MAVLink bridge: telemetry to a ground station, its commands to the controller.
/// Of the scenario it reads the `[bridge]` section and `[plant.limits]` (which scale throttle
/// and servos).
#[derive(Debug, Parser)]
#[command(name = "gtm-bridge", version)]
pub struct BridgeArgs {
    /// The arguments every process takes.
    #[command(flatten)]
    pub common: gtm_runtime::CommonArgs,
    /// Ground station address for telemetry, ip:port (the scenario's `bridge.gcs` when absent).
    #[arg(long)]
    pub gcs: Option<String>,
    /// The bridge's own UDP address, ip:port (the scenario's `bridge.bind` when absent;
    /// loopback unless told otherwise).
    #[arg(long)]
    pub bind: Option<String>,
    /// MAVLink system id (the scenario's `bridge.system_id` when absent).
    #[arg(long)]
    pub system_id: Option<u8>,
    /// A file holding the 64-hex-digit MAVLink 2 signing key (instead of `bridge.signing_key`).
    #[arg(long, value_name = "FILE")]
    pub signing_key_file: Option<PathBuf>,
}

/// Why the bridge stopped with an error.
#[derive(Debug, thiserror::Error)]
pub enum BridgeError {
    /// Configuration.
    #[error("{0}")]
    Setup(String),
    /// Shared memory.
    #[error("{0}")]
    Ipc(#[from] IpcError),
    /// The socket.
    #[error("{0}")]
    Socket(String),
}

/// Parses the arguments and runs the bridge.
pub fn main() -> ExitCode {
    gtm_runtime::process_main::<BridgeArgs, _>("gtm-bridge", run)
}

/// The configuration in force (the scenario's `[bridge]` with the command line's overrides),
/// the control ranges, and the live parameters' starting values.
pub fn configuration(args: &BridgeArgs) -> Result<(BridgeConfig, [[f64; 2]; 4], StartValues), BridgeError> {
    let scenario = match &args.common.scenario {
        Some(path) => ProcessSections::from_file(path).map_err(BridgeError::Setup)?,
        None => ProcessSections::default(),
    };
    let mut config = scenario.bridge.clone();
    if let Some(g) = &args.gcs {
        config.gcs = g.clone();
    }
    if let Some(b) = &args.bind {
        config.bind = b.clone();
    }
    if let Some(id) = args.system_id {
        config.system_id = id;
    }
    if let Some(path) = &args.signing_key_file {
        let text = std::fs::read_to_string(path)
            .map_err(|e| BridgeError::Setup(format!("{}: {e}", path.display())))?;
        config.signing_key = Some(text.trim().to_string());
    }
    config.validate().map_err(|e| BridgeError::Setup(format!("bridge configuration: {e}")))?;
    let values = schemas::parameters::initial_values(&ProcessSections { bridge: config.clone(), ..scenario });
    Ok((config, scenario.plant.command_limits().ranges(), values))
}

/// The live parameters' values at the start.
pub type StartValues = [f64; schemas::parameters::TABLE.len()];

/// Runs the bridge until SIGINT or SIGTERM.
pub fn run(args: &BridgeArgs) -> Result<(), BridgeError> {
    let (config, ranges, values) = configuration(args)?;
    let key = config
        .signing_key
        .as_deref()
        .map(schemas::config::signing_key)
        .transpose()
        .map_err(BridgeError::Setup)?;
    let parse = |field: &str, a: &str| {
        a.parse::<SocketAddr>().map_err(|e| BridgeError::Setup(format!("bridge.{field} '{a}': {e}")))
    };
    let (gcs, bind) = (parse("gcs", &config.gcs)?, parse("bind", &config.bind)?);
    let socket = UdpSocket::bind(bind).map_err(|e| BridgeError::Socket(format!("bind {bind}: {e}")))?;
    socket.set_nonblocking(true).map_err(|e| BridgeError::Socket(format!("{bind}: {e}")))?;
    let local = socket.local_addr().map_err(|e| BridgeError::Socket(e.to_string()))?;
    if !args.common.quiet {
        eprintln!(
            "gtm-bridge: MAVLink 2 on udp {local}, telemetry to {gcs}, system {}{}, iceoryx2 domain '{}'",
            config.system_id,
            if key.is_some() { ", signed" } else { "" },
            args.common.prefix
        );
    }
    let mut bridge = Bridge::new(&args.common.prefix, config, ranges, values, key, socket, gcs)?;
    bridge.fly()?;
    if let Some(dir) = &args.common.out {
        gtm_runtime::write_json(&dir.join("bridge_summary.json"), &bridge.summary(local))
            .map_err(BridgeError::Setup)?;
    }
    Ok(())
}

/// A telemetry stream decimated from the state samples by simulation time.
#[derive(Clone, Copy, Debug)]
struct Stream {
    rate_hz: f64,
    /// The index (⌊t · rate⌋) of the next sample to send.
    next: i64,
}

impl Stream {
    /// A new rate, from the next sample on (which is due at once: the count of samples
    /// sent restarts with the rate).
    fn set_rate(&mut self, rate_hz: f64) {
        if rate_hz != self.rate_hz {
            self.rate_hz = rate_hz;
            self.next = 0;
        }
    }

    /// Whether a sample at `t` is due (and if so, marks it sent).
    fn due(&mut self, t: f64) -> bool {
        if self.rate_hz <= 0.0 {
            return false;
        }
        let index = (t * self.rate_hz + 1e-9).floor() as i64;
        if index >= self.next {
            self.next = index + 1;
            true
        } else {
            false
        }
    }
}

/// What the bridge counts.
#[derive(Debug, Default)]
struct Counters {
    sent: BTreeMap<&'static str, u64>,
    send_errors: u64,
    received: BTreeMap<&'static str, u64>,
    acks: BTreeMap<String, u64>,
    answered: BTreeMap<&'static str, u64>,
    refused: BTreeMap<&'static str, u64>,
    profiles: u64,
    states: u64,
    bad_states: u64,
    datagrams: u64,
    defects: Defects,
}

struct Bridge {
    config: BridgeConfig,
    ranges: [[f64; 2]; 4],
    socket: UdpSocket,
    gcs: SocketAddr,
    reader: FrameReader,
    writer: SetpointWriter,
    states: services::Receiver<PlantState>,
    plant_status: services::Receiver<PlantStatus>,
    controller_status: services::Receiver<schemas::wire::ControllerStatus>,
    reference_in: services::Receiver<schemas::wire::ReferenceProfile>,
    reference_out: services::Sender<schemas::wire::ReferenceProfile>,
    parameters_out: services::Sender<schemas::wire::ParameterTable>,
    /// The live parameters.
    parameters: Store,
    /// The decimated streams, by [`StreamKind`].
    streams: [Stream; StreamKind::ALL.len()],
    heartbeat_hz: f64,
    /// The plant's flags and counts as last received (the rest of the status is derived).
    status: FlightStatus,
    laws: BTreeMap<u32, u32>,
    authority: u32,
    /// What STATUSTEXT last announced: the controller in authority and its law, FAILSAFE.
    announced: (u32, Option<u32>, bool),
    last_state: Option<(Instant, f64)>,
    sequence: u8,
    frame: Vec<u8>,
    named: Vec<MavMessage>,
    /// The frames of one datagram that passed the checks (reused).
    inbound: Vec<Inbound>,
    counters: Counters,
    /// When the bridge started (its CPU share is over the time since).
    started: Instant,
}

impl Bridge {
    fn new(
        prefix: &str,
        config: BridgeConfig,
        ranges: [[f64; 2]; 4],
        values: StartValues,
        key: Option<[u8; 32]>,
        socket: UdpSocket,
        gcs: SocketAddr,
    ) -> Result<Self, BridgeError> {
        let node = services::node(prefix, "gtm-bridge")?;
        let streams = config.rates.streams().map(|(_, rate_hz)| Stream { rate_hz, next: 0 });
        let heartbeat_hz = config.rates.heartbeat_hz;
        Ok(Self {
            writer: SetpointWriter::new(&config),
            reader: FrameReader::new(key),
            states: services::plant_state_receiver(&node, false)?,
            plant_status: services::plant_status_receiver(&node)?,
            controller_status: services::controller_status_receiver(&node)?,
            reference_in: services::reference_receiver(&node)?,
            reference_out: services::reference_sender(&node)?,
            parameters_out: services::parameters_sender(&node)?,
            parameters: Store::new(values),
            config,
            ranges,
            socket,
            gcs,
            streams,
            heartbeat_hz,
            status: FlightStatus::default(),
            laws: BTreeMap::new(),
            authority: 0,
            announced: (0, None, false),
            last_state: None,
            sequence: 0,
            frame: Vec::with_capacity(mavlink::consts::MAX_FRAME_SIZE),
            named: Vec::new(),
            inbound: Vec::new(),
            counters: Counters::default(),
            started: Instant::now(),
        })
    }

    fn fly(&mut self) -> Result<(), BridgeError> {
        let mut next_heartbeat = Instant::now();
        let mut datagram = [0u8; 65_536];
        while !services::termination_requested() {
            self.states.wait(WAIT)?;
            self.take_states()?;
            self.take_status()?;
            self.announce();
            self.read_socket(&mut datagram)?;
            if Instant::now() >= next_heartbeat {
                let status = self.flight_status();
                self.send(&telemetry::heartbeat(&status), self.gcs);
                let period = Duration::from_secs_f64(1.0 / self.heartbeat_hz);
                next_heartbeat += period;
                if next_heartbeat < Instant::now() {
                    next_heartbeat = Instant::now() + period;
                }
            }
        }
        Ok(())
    }

    /// The new state samples: checked, then the telemetry that is due.
    fn take_states(&mut self) -> Result<(), BridgeError> {
        self.states.refresh();
        while let Some(s) = self.states.try_receive()? {
            if s.check().is_err() {
                self.counters.bad_states += 1;
                continue;
            }
            let t = s.header.sim_time_s;
            if self.last_state.is_some_and(|(_, last)| t < last) {
                // A new plant: its time starts again.
                for stream in &mut self.streams {
                    stream.next = 0;
                }
            }
            self.counters.states += 1;
            self.last_state = Some((Instant::now(), t));
            self.status.flags = s.flags;
            self.authority = s.authority_controller;
            self.writer.observe_state(&s);
            self.send_telemetry(&s, t);
        }
        Ok(())
    }

    /// What the heartbeat and the system status report now: the plant's flags and counts as
    /// last received, with the liveness, the law in authority and the link's counts derived.
    fn flight_status(&self) -> FlightStatus {
        FlightStatus {
            plant_alive: self.last_state.is_some_and(|(at, _)| at.elapsed() < PLANT_SILENCE),
            law: self.laws.get(&self.authority).copied(),
            controlled: self.authority != 0,
            link_errors: self.counters.defects.total(),
            link_frames: self.counters.received.values().sum(),
            ..self.status
        }
    }

    /// The messages of a snapshot of the flight with state `state`.
    fn snapshot_message(&self, kind: StreamKind, state: Option<&PlantState>) -> Option<MavMessage> {
        let status = self.flight_status();
        Snapshot { state, status: &status, config: &self.config, ranges: &self.ranges }.message(kind)
    }

    fn send_telemetry(&mut self, s: &PlantState, t: f64) {
        for kind in StreamKind::ALL {
            if self.streams[kind as usize].due(t) {
                self.send_stream(kind, s, self.gcs);
            }
        }
    }

    /// The messages of stream `kind` at state `s`, to `to`.
    fn send_stream(&mut self, kind: StreamKind, s: &PlantState, to: SocketAddr) {
        if kind == StreamKind::NamedValueFloat {
            let mut named = std::mem::take(&mut self.named);
            telemetry::named_values(s, &self.config, &mut named);
            for m in &named {
                self.send(m, to);
            }
            self.named = named;
        } else if let Some(m) = self.snapshot_message(kind, Some(s)) {
            self.send(&m, to);
        }
    }

    /// STATUSTEXT to the ground station when the controller in authority, its law or FAILSAFE
    /// change (the heartbeat flags no custom mode, so the law is told here).
    fn announce(&mut self) {
        let failsafe = self.status.flags & schemas::wire::plant_flags::FAILSAFE != 0;
        let now = (self.authority, self.laws.get(&self.authority).copied(), failsafe);
        // A new holder is told once its law is known (from its status).
        if self.last_state.is_none() || now == self.announced || (now.0 != 0 && now.1.is_none() && !failsafe)
        {
            return;
        }
        let law = |code: Option<u32>| {
            code.and_then(|c| Law::ALL.iter().find(|l| l.code() == c)).map_or("unknown law", |l| l.name())
        };
        let (text, severity) = match now {
            (_, _, true) if !self.announced.2 => (
                "FAILSAFE: the plant holds its failsafe controls".to_string(),
                MavSeverity::MAV_SEVERITY_CRITICAL,
            ),
            (0, _, _) => ("no controller holds authority".to_string(), MavSeverity::MAV_SEVERITY_WARNING),
            (id, code, _) => {
                (format!("controller {id} ({}) holds authority", law(code)), MavSeverity::MAV_SEVERITY_INFO)
            }
        };
        self.announced = now;
        let message = MavMessage::STATUSTEXT(STATUSTEXT_DATA {
            severity,
            text: text.as_str().into(),
            ..STATUSTEXT_DATA::default()
        });
        self.send(&message, self.gcs);
    }

    /// The plant's and the controllers' status, and the profiles on the reference service.
    fn take_status(&mut self) -> Result<(), BridgeError> {
        self.plant_status.refresh();
        while let Some(p) = self.plant_status.try_receive()? {
            self.status.rejected_commands = p.rejected.iter().sum();
            self.status.failsafe_episodes = p.failsafe_episodes;
        }
        self.controller_status.refresh();
        while let Some(c) = self.controller_status.try_receive()? {
            if Law::ALL.iter().any(|l| l.code() == c.law) {
                self.laws.insert(c.controller_id, c.law);
            }
        }
        self.reference_in.refresh();
        while let Some(p) = self.reference_in.try_receive()? {
            if p.check().is_ok() {
                self.writer.observe_profile(&p);
            }
        }
        Ok(())
    }

    /// Every datagram waiting on the socket.
    fn read_socket(&mut self, datagram: &mut [u8]) -> Result<(), BridgeError> {
        loop {
            let (len, from) = match self.socket.recv_from(datagram) {
                Ok(r) => r,
                Err(e) if e.kind() == ErrorKind::WouldBlock => return Ok(()),
                // ICMP port unreachable for an earlier send, and the like: not fatal.
                Err(e)
                    if matches!(
                        e.kind(),
                        ErrorKind::ConnectionRefused | ErrorKind::ConnectionReset | ErrorKind::Interrupted
                    ) =>
                {
                    continue
                }
                Err(e) => return Err(BridgeError::Socket(format!("receive: {e}"))),
            };
            self.counters.datagrams += 1;
            let mut inbound = std::mem::take(&mut self.inbound);
            self.reader.scan(&datagram[..len], &mut self.counters.defects, |m| inbound.push(m));
            for m in inbound.drain(..) {
                self.act(m, from)?;
            }
            self.inbound = inbound;
        }
    }

    /// Whether a message for `system` and `component` is for this vehicle (0: broadcast; the
    /// autopilot is component 1).
    fn for_us(&self, system: u8, component: u8) -> bool {
        matches!(system, 0) || system == self.config.system_id && matches!(component, 0 | 1)
    }

    fn act(&mut self, m: Inbound, from: SocketAddr) -> Result<(), BridgeError> {
        *self.counters.received.entry(m.message.name()).or_default() += 1;
        let requester = (u8::try_from(m.system_id).unwrap_or(u8::MAX), m.component_id);
        let message = match m.message {
            Received::UnknownCommand(c) => {
                if self.for_us(c.target_system, c.target_component) {
                    self.acknowledge_unknown(&c, requester, from);
                }
                return Ok(());
            }
            Received::Message(MavMessage::COMMAND_INT(c)) => MavMessage::COMMAND_LONG(as_command_long(&c)),
            Received::Message(message) => message,
        };
        if self.answer(&message, requester, from) {
            return Ok(());
        }
        match self.writer.handle(&message, monotonic_ns()) {
            Outcome::Profile(profile, ack) => {
                self.reference_out.send(&profile)?;
                self.counters.profiles += 1;
                if let Some(ack) = ack {
                    self.acknowledge(ack, requester, from);
                }
            }
            Outcome::Ack(ack) => self.acknowledge(ack, requester, from),
            Outcome::Refused(why) => *self.counters.refused.entry(why).or_default() += 1,
            Outcome::Ignored => {}
        }
        Ok(())
    }

    /// Answers what the bridge itself serves: message requests and stream intervals, and the
    /// mission protocol (the bridge holds no mission: an empty list, uploads refused). True
    /// when the message was one of these.
    fn answer(&mut self, message: &MavMessage, requester: (u8, u8), to: SocketAddr) -> bool {
        let reply = |m: MavMessage| vec![m];
        let (command, result, replies) = match message {
            MavMessage::COMMAND_LONG(c) if self.for_us(c.target_system, c.target_component) => {
                let Some(answer) = self.request(c) else { return false };
                match answer {
                    Ok(replies) => (Some(c.command), MavResult::MAV_RESULT_ACCEPTED, replies),
                    Err(result) => (Some(c.command), result, Vec::new()),
                }
            }
            MavMessage::MISSION_REQUEST_LIST(r) if self.for_us(r.target_system, r.target_component) => {
                let count = MISSION_COUNT_DATA {
                    count: 0,
                    target_system: requester.0,
                    target_component: requester.1,
                    mission_type: r.mission_type,
                    ..MISSION_COUNT_DATA::default()
                };
                (None, MavResult::MAV_RESULT_ACCEPTED, reply(MavMessage::MISSION_COUNT(count)))
            }
            MavMessage::MISSION_COUNT(c) if self.for_us(c.target_system, c.target_component) => {
                let ack = mission_ack(requester, c.mission_type, MavMissionResult::MAV_MISSION_UNSUPPORTED);
                (None, MavResult::MAV_RESULT_ACCEPTED, reply(ack))
            }
            MavMessage::PARAM_REQUEST_LIST(r) if self.for_us(r.target_system, r.target_component) => {
                let all = (0..schemas::parameters::TABLE.len()).map(|k| self.parameters.param_value(k));
                (None, MavResult::MAV_RESULT_ACCEPTED, all.collect())
            }
            MavMessage::PARAM_REQUEST_READ(r) if self.for_us(r.target_system, r.target_component) => {
                let name = r.param_id.to_str().unwrap_or("");
                let reply = match lookup(r.param_index, name) {
                    Some(k) => self.parameters.param_value(k),
                    None => no_such_parameter(r.param_index, name, requester),
                };
                (None, MavResult::MAV_RESULT_ACCEPTED, vec![reply])
            }
            MavMessage::PARAM_SET(p) if self.for_us(p.target_system, p.target_component) => {
                let name = p.param_id.to_str().unwrap_or("").to_string();
                let reply = match lookup(-1, &name) {
                    Some(k) => {
                        self.set_parameter(k, f64::from(p.param_value));
                        self.parameters.param_value(k)
                    }
                    None => no_such_parameter(-1, &name, requester),
                };
                (None, MavResult::MAV_RESULT_ACCEPTED, vec![reply])
            }
            MavMessage::MISSION_CLEAR_ALL(c) if self.for_us(c.target_system, c.target_component) => {
                let ack = mission_ack(requester, c.mission_type, MavMissionResult::MAV_MISSION_ACCEPTED);
                (None, MavResult::MAV_RESULT_ACCEPTED, reply(ack))
            }
            _ => return false,
        };
        if let Some(command) = command {
            let ack = mavlink::dialects::common::COMMAND_ACK_DATA { command, result, ..Default::default() };
            self.acknowledge(MavMessage::COMMAND_ACK(ack), requester, to);
        }
        for m in &replies {
            *self.counters.answered.entry(m.message_name()).or_default() += 1;
            self.send(m, to);
        }
        true
    }

    /// A ground station's set of parameter `k`: the bridge applies its own, the table goes to
    /// the plant and the controllers; a refusal is told in STATUSTEXT (the PARAM_VALUE that
    /// answers it carries the value in force).
    fn set_parameter(&mut self, k: usize, value: f64) {
        let t = self.writer.state().map_or(0.0, |s| s.header.sim_time_s);
        if let Err(reason) = self.parameters.set(k, value, t) {
            let text = format!("refused {reason}");
            let text = &text[..text.len().min(50)];
            let severity = MavSeverity::MAV_SEVERITY_WARNING;
            let message =
                MavMessage::STATUSTEXT(STATUSTEXT_DATA { severity, text: text.into(), ..Default::default() });
            self.send(&message, self.gcs);
            return;
        }
        self.apply_own_parameters();
        let table = self.parameters.table(t, monotonic_ns());
        if self.parameters_out.send(&table).is_err() {
            self.counters.send_errors += 1;
        }
    }

    /// The bridge's own parameters in force: the setpoint limits and the telemetry rates.
    fn apply_own_parameters(&mut self) {
        use schemas::parameters::{SP_THETA_MIN, SR_HEARTBEAT, SR_STREAMS};
        let v = |k: usize| self.parameters.value(k);
        let k = SP_THETA_MIN;
        self.writer.set_limits([
            (v(k), v(k + 1)),
            (-v(k + 2), v(k + 2)),
            (v(k + 3), v(k + 4)),
            (v(k + 5), v(k + 6)),
        ]);
        self.heartbeat_hz = v(SR_HEARTBEAT);
        for (j, stream) in self.streams.iter_mut().enumerate() {
            stream.set_rate(self.parameters.value(SR_STREAMS + j));
        }
    }

    /// The answer to a request command: the messages to send after an ACCEPTED
    /// acknowledgement, or the refusal; `None` for a command that is not a request. The
    /// legacy requests that MAV_CMD_REQUEST_MESSAGE superseded are still answered: ground
    /// stations send them.
    #[allow(deprecated)]
    fn request(&mut self, c: &COMMAND_LONG_DATA) -> Option<Result<Vec<MavMessage>, MavResult>> {
        let asked = c.param1 == 1.0;
        Some(match c.command {
            MavCmd::MAV_CMD_REQUEST_MESSAGE => self.requested(c.param1),
            MavCmd::MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES => {
                Ok(asked.then(telemetry::autopilot_version).into_iter().collect())
            }
            MavCmd::MAV_CMD_GET_HOME_POSITION => Ok(vec![telemetry::home_position(&self.config.home)]),
            MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL => {
                self.set_interval(c.param1, c.param2).map(|()| Vec::new())
            }
            MavCmd::MAV_CMD_GET_MESSAGE_INTERVAL => Ok(vec![self.interval_of(c.param1)]),
            _ => return None,
        })
    }

    /// MAV_CMD_REQUEST_MESSAGE of message `id`: the message (several for NAMED_VALUE_FLOAT),
    /// TEMPORARILY_REJECTED for a state's message before the first state, UNSUPPORTED for a
    /// message the bridge does not send.
    fn requested(&self, id: f32) -> Result<Vec<MavMessage>, MavResult> {
        let id = message_id(id).ok_or(MavResult::MAV_RESULT_DENIED)?;
        let status = self.flight_status();
        match id {
            mavlink::dialects::common::HEARTBEAT_DATA::ID => return Ok(vec![telemetry::heartbeat(&status)]),
            mavlink::dialects::common::AUTOPILOT_VERSION_DATA::ID => {
                return Ok(vec![telemetry::autopilot_version()])
            }
            _ => {}
        }
        let kind = StreamKind::of_message(id).ok_or(MavResult::MAV_RESULT_UNSUPPORTED)?;
        let state = self.writer.state();
        if kind == StreamKind::NamedValueFloat {
            let s = state.ok_or(MavResult::MAV_RESULT_TEMPORARILY_REJECTED)?;
            let mut named = Vec::new();
            telemetry::named_values(s, &self.config, &mut named);
            return Ok(named);
        }
        self.snapshot_message(kind, state).map(|m| vec![m]).ok_or(MavResult::MAV_RESULT_TEMPORARILY_REJECTED)
    }

    /// MAV_CMD_SET_MESSAGE_INTERVAL: a stream's (or the heartbeat's) interval in µs, −1 to
    /// turn it off, 0 for its configured rate. DENIED faster than the limits, UNSUPPORTED
    /// for a message the bridge does not stream.
    fn set_interval(&mut self, id: f32, interval_us: f32) -> Result<(), MavResult> {
        let id = message_id(id).ok_or(MavResult::MAV_RESULT_DENIED)?;
        let heartbeat = id == mavlink::dialects::common::HEARTBEAT_DATA::ID;
        let kind = StreamKind::of_message(id);
        let configured = match (heartbeat, kind) {
            (true, _) => self.config.rates.heartbeat_hz,
            (false, Some(k)) => self.config.rates.streams()[k as usize].1,
            (false, None) => return Err(MavResult::MAV_RESULT_UNSUPPORTED),
        };
        let limit = if heartbeat { MAX_HEARTBEAT_HZ } else { MAX_STREAM_HZ };
        let rate = match interval_us {
            -1.0 if !heartbeat => 0.0,
            0.0 => configured,
            i if i.is_finite() && i > 0.0 && 1e6 / f64::from(i) <= limit => 1e6 / f64::from(i),
            _ => return Err(MavResult::MAV_RESULT_DENIED),
        };
        use schemas::parameters::{SR_HEARTBEAT, SR_STREAMS};
        match kind {
            Some(k) if !heartbeat => {
                self.streams[k as usize].set_rate(rate);
                self.parameters.follow(SR_STREAMS + k as usize, rate);
            }
            _ => {
                self.heartbeat_hz = rate;
                self.parameters.follow(SR_HEARTBEAT, rate);
            }
        }
        Ok(())
    }

    /// MESSAGE_INTERVAL of message `id`: its interval in µs, −1 when off, 0 when the bridge
    /// does not send it.
    fn interval_of(&self, id: f32) -> MavMessage {
        let id = message_id(id).unwrap_or(u32::MAX);
        let rate = if id == mavlink::dialects::common::HEARTBEAT_DATA::ID {
            Some(self.heartbeat_hz)
        } else {
            StreamKind::of_message(id).map(|k| self.streams[k as usize].rate_hz)
        };
        let interval_us = match rate {
            None => 0,
            Some(r) if r <= 0.0 => -1,
            Some(r) => (1e6 / r).round() as i32,
        };
        MavMessage::MESSAGE_INTERVAL(MESSAGE_INTERVAL_DATA {
            message_id: id.min(u32::from(u16::MAX)) as u16,
            interval_us,
        })
    }

    /// Sends a COMMAND_ACK addressed to the requester and counts its result.
    fn acknowledge(&mut self, mut ack: MavMessage, requester: (u8, u8), to: SocketAddr) {
        if let MavMessage::COMMAND_ACK(a) = &mut ack {
            (a.target_system, a.target_component) = requester;
            self.count_ack(a.result);
        }
        self.send(&ack, to);
    }

    /// UNSUPPORTED for a command the dialect does not know, with its own id.
    fn acknowledge_unknown(&mut self, command: &RawCommand, requester: (u8, u8), to: SocketAddr) {
        let result = MavResult::MAV_RESULT_UNSUPPORTED;
        self.count_ack(result);
        let from = Sender { system_id: self.config.system_id, sequence: self.next_sequence() };
        encode_unknown_command_ack(command, result, requester, from, self.reader.signing(), &mut self.frame);
        self.send_frame("COMMAND_ACK", to);
    }

    fn count_ack(&mut self, result: MavResult) {
        let name = format!("{result:?}");
        *self.counters.acks.entry(name.trim_start_matches("MAV_RESULT_").to_lowercase()).or_default() += 1;
        if result != MavResult::MAV_RESULT_ACCEPTED && result != MavResult::MAV_RESULT_UNSUPPORTED {
            *self.counters.refused.entry("command_long").or_default() += 1;
        }
    }

    fn next_sequence(&mut self) -> u8 {
        let s = self.sequence;
        self.sequence = s.wrapping_add(1);
        s
    }

    fn send(&mut self, message: &MavMessage, to: SocketAddr) {
        let from = Sender { system_id: self.config.system_id, sequence: self.next_sequence() };
        encode(message, from, self.reader.signing(), &mut self.frame);
        self.send_frame(message.message_name(), to);
    }

    /// Sends the encoded frame, counted as a `name`.
    fn send_frame(&mut self, name: &'static str, to: SocketAddr) {
        match self.socket.send_to(&self.frame, to) {
            Ok(_) => *self.counters.sent.entry(name).or_default() += 1,
            Err(_) => self.counters.send_errors += 1,
        }
    }

    fn summary(&self, local: SocketAddr) -> BridgeSummary {
        let c = &self.counters;
        let named = |m: &BTreeMap<&'static str, u64>| m.iter().map(|(k, n)| (k.to_string(), *n)).collect();
        BridgeSummary {
            local: local.to_string(),
            gcs: self.gcs.to_string(),
            system_id: self.config.system_id,
            signed: self.reader.signing().is_some(),
            states: c.states,
            bad_states: c.bad_states,
            sent: named(&c.sent),
            send_errors: c.send_errors,
            datagrams: c.datagrams,
            received: named(&c.received),
            defects: c.defects.counts().map(|(k, n)| (k.to_string(), n)).collect(),
            defects_total: c.defects.total(),
            acks: c.acks.clone(),
            answered: named(&c.answered),
            refused: named(&c.refused),
            profiles_published: c.profiles,
            parameter_sets: self.parameters.log().to_vec(),
            cpu: schemas::timing::cpu_usage().share(self.started.elapsed().as_secs_f64()),
        }
    }
}

/// A message id given as a float command parameter, when it is a whole number of 24 bits.
fn message_id(value: f32) -> Option<u32> {
    (value.is_finite() && value >= 0.0 && value.fract() == 0.0 && value < 16_777_216.0)
        .then_some(value as u32)
}

/// A COMMAND_INT as the COMMAND_LONG of the same command (x, y and z as parameters 5 to 7),
/// for the commands whose parameters do not depend on the frame (MAV_CMD_DO_CHANGE_SPEED,
/// MAV_CMD_DO_CHANGE_ALTITUDE, the requests).
fn as_command_long(c: &COMMAND_INT_DATA) -> COMMAND_LONG_DATA {
    COMMAND_LONG_DATA {
        param1: c.param1,
        param2: c.param2,
        param3: c.param3,
        param4: c.param4,
        param5: c.x as f32,
        param6: c.y as f32,
        param7: c.z,
        command: c.command,
        target_system: c.target_system,
        target_component: c.target_component,
        confirmation: 0,
    }
}

/// MISSION_ACK of `result` to the requester.
fn mission_ack(
    requester: (u8, u8),
    mission_type: mavlink::dialects::common::MavMissionType,
    result: MavMissionResult,
) -> MavMessage {
    MavMessage::MISSION_ACK(MISSION_ACK_DATA {
        target_system: requester.0,
        target_component: requester.1,
        mavtype: result,
        mission_type,
        ..MISSION_ACK_DATA::default()
    })
}
