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
use crate::mission;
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
    waypoints_reached: u64,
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
    /// The mission and its guidance (docs/runtime.md §11).
    mission: mission::Mission,
    /// A mission upload under way.
    upload: Option<mission::Upload>,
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
            mission: mission::Mission::default(),
            upload: None,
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
            self.retry_upload();
            self.guide()?;
            if Instant::now() >= next_heartbeat {
                let status = self.flight_status();
                self.send(&telemetry::heartbeat(&status), self.gcs);
                if !self.mission.items().is_empty() {
                    let current = self.mission_current();
                    self.send(&current, self.gcs);
                }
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
        if let (id, Some(code), _) = now {
            if id != 0 {
                // CTRL_LAW reads as the law in authority after a handover (a `gtm swap`, a
                // restarted controller, or the change CTRL_LAW itself asked for).
                self.parameters.follow(schemas::parameters::CTRL_LAW, f64::from(code));
            }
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
        let (command, result, replies) = match message {
            MavMessage::COMMAND_LONG(c) if self.for_us(c.target_system, c.target_component) => {
                let Some(answer) = self.request(c) else { return false };
                match answer {
                    Ok(replies) => (Some(c.command), MavResult::MAV_RESULT_ACCEPTED, replies),
                    Err(result) => (Some(c.command), result, Vec::new()),
                }
            }
            m if mission_target(m).is_some_and(|(s, c)| self.for_us(s, c)) => {
                (None, MavResult::MAV_RESULT_ACCEPTED, self.mission_reply(m, requester, to))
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

    /// The mission protocol (docs/runtime.md §11): the replies to `m` from `requester`.
    // MISSION_REQUEST, MISSION_ITEM and MISSION_SET_CURRENT are deprecated but still what
    // MAVProxy's `wp` module and older ground stations send: they are answered in kind.
    #[allow(deprecated)]
    fn mission_reply(&mut self, m: &MavMessage, requester: (u8, u8), to: SocketAddr) -> Vec<MavMessage> {
        use mavlink::dialects::common::MavMissionType;
        let ours = |t: MavMissionType| t == MavMissionType::MAV_MISSION_TYPE_MISSION;
        let ack = |t, result| vec![mission_ack(requester, t, result)];
        match m {
            MavMessage::MISSION_REQUEST_LIST(r) => {
                let count = if ours(r.mission_type) { self.mission.items().len() as u16 } else { 0 };
                vec![MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
                    count,
                    target_system: requester.0,
                    target_component: requester.1,
                    mission_type: r.mission_type,
                    opaque_id: if ours(r.mission_type) { self.mission.id } else { 0 },
                })]
            }
            MavMessage::MISSION_REQUEST_INT(r) => self.mission_item(r.seq, requester, true),
            MavMessage::MISSION_REQUEST(r) => self.mission_item(r.seq, requester, false),
            MavMessage::MISSION_COUNT(c) if !ours(c.mission_type) => {
                ack(c.mission_type, MavMissionResult::MAV_MISSION_UNSUPPORTED)
            }
            MavMessage::MISSION_COUNT(c) if usize::from(c.count) > mission::MAX_ITEMS => {
                ack(c.mission_type, MavMissionResult::MAV_MISSION_NO_SPACE)
            }
            MavMessage::MISSION_COUNT(c) if c.count == 0 => {
                self.upload = None;
                self.mission.replace(Vec::new());
                ack(c.mission_type, MavMissionResult::MAV_MISSION_ACCEPTED)
            }
            MavMessage::MISSION_COUNT(c) => {
                self.upload = Some(mission::Upload {
                    count: c.count,
                    items: Vec::with_capacity(usize::from(c.count)),
                    requester,
                    to,
                    asked_at: Instant::now(),
                    tries: 1,
                });
                vec![item_request(0, requester)]
            }
            MavMessage::MISSION_ITEM_INT(item) => self.mission_upload(item),
            MavMessage::MISSION_ITEM(item) => self.mission_upload(&item_int(item)),
            MavMessage::MISSION_CLEAR_ALL(c) => {
                if ours(c.mission_type) {
                    self.upload = None;
                    self.mission.replace(Vec::new());
                }
                ack(c.mission_type, MavMissionResult::MAV_MISSION_ACCEPTED)
            }
            MavMessage::MISSION_SET_CURRENT(c) => {
                if self.mission.start(usize::from(c.seq)) {
                    vec![self.mission_current()]
                } else {
                    ack(
                        MavMissionType::MAV_MISSION_TYPE_MISSION,
                        MavMissionResult::MAV_MISSION_INVALID_SEQUENCE,
                    )
                }
            }
            // The ground station's acknowledgement of a download: nothing to answer.
            _ => Vec::new(),
        }
    }

    /// Item `seq` of the mission, as MISSION_ITEM_INT (or the legacy MISSION_ITEM).
    #[allow(deprecated)]
    fn mission_item(&self, seq: u16, requester: (u8, u8), int: bool) -> Vec<MavMessage> {
        use mavlink::dialects::common::MavMissionType;
        let Some(item) = self.mission.items().get(usize::from(seq)) else {
            return vec![mission_ack(
                requester,
                MavMissionType::MAV_MISSION_TYPE_MISSION,
                MavMissionResult::MAV_MISSION_INVALID_SEQUENCE,
            )];
        };
        let current = self.mission.running() && self.mission.current() == usize::from(seq);
        let m = item.to_message(seq, current, requester);
        vec![if int { MavMessage::MISSION_ITEM_INT(m) } else { MavMessage::MISSION_ITEM(item_float(&m)) }]
    }

    /// An uploaded item: the next one asked for, or the mission taken (acknowledged and flown
    /// at once), or the upload refused.
    fn mission_upload(&mut self, m: &mavlink::dialects::common::MISSION_ITEM_INT_DATA) -> Vec<MavMessage> {
        use mavlink::dialects::common::MavMissionType;
        let Some(upload) = self.upload.as_mut() else { return Vec::new() };
        let (requester, expected) = (upload.requester, upload.items.len() as u16);
        if m.seq != expected {
            // A repeat or one out of order: ask again for the one expected.
            return vec![item_request(expected, requester)];
        }
        let item = match mission::Item::of(m) {
            Ok(item) => item,
            Err(result) => {
                self.upload = None;
                return vec![mission_ack(requester, MavMissionType::MAV_MISSION_TYPE_MISSION, result)];
            }
        };
        upload.items.push(item);
        if upload.items.len() < usize::from(upload.count) {
            upload.asked_at = Instant::now();
            upload.tries = 1;
            return vec![item_request(expected + 1, requester)];
        }
        let items = std::mem::take(&mut upload.items);
        self.upload = None;
        self.mission.replace(items);
        vec![
            mission_ack(
                requester,
                MavMissionType::MAV_MISSION_TYPE_MISSION,
                MavMissionResult::MAV_MISSION_ACCEPTED,
            ),
            self.mission_current(),
        ]
    }

    /// An upload waiting too long for an item asks for it again, and gives up after
    /// [`mission::UPLOAD_TRIES`] requests.
    fn retry_upload(&mut self) {
        let Some(upload) = self.upload.as_mut() else { return };
        if upload.asked_at.elapsed() < mission::UPLOAD_RETRY {
            return;
        }
        if upload.tries >= mission::UPLOAD_TRIES {
            self.upload = None;
            return;
        }
        upload.tries += 1;
        upload.asked_at = Instant::now();
        let (request, to) = (item_request(upload.items.len() as u16, upload.requester), upload.to);
        self.send(&request, to);
    }

    /// MISSION_CURRENT: the item flown, the mission's size and state.
    fn mission_current(&self) -> MavMessage {
        use mavlink::dialects::common::{MissionState, MISSION_CURRENT_DATA};
        let items = self.mission.items().len();
        let state = match (items, self.mission.running()) {
            (0, _) => MissionState::MISSION_STATE_NO_MISSION,
            (_, true) => MissionState::MISSION_STATE_ACTIVE,
            (_, false) => MissionState::MISSION_STATE_COMPLETE,
        };
        MavMessage::MISSION_CURRENT(MISSION_CURRENT_DATA {
            seq: self.mission.current() as u16,
            total: items as u16,
            mission_state: state,
            mission_id: self.mission.id,
            ..MISSION_CURRENT_DATA::default()
        })
    }

    /// Guidance on the last state: the mission's steering as setpoint changes, and its progress
    /// reported to the ground station. Run on every pass of the loop, it steers at once when
    /// a mission is loaded or started (a lockstep controller may be waiting for that first
    /// reference) and then at [`mission::GUIDANCE_HZ`] of simulated time.
    fn guide(&mut self) -> Result<(), BridgeError> {
        let Some(s) = self.writer.state().filter(|_| self.mission.running()) else { return Ok(()) };
        let [vn, ve, _] = telemetry::velocity_ned(s);
        let position = [s.position_ned_m[0], s.position_ned_m[1]];
        let track = mission::Track { position, velocity: [vn, ve], altitude_m: s.altitude_m };
        let Some(steering) = self.mission.update(s.header.sim_time_s, &track, &self.config.home) else {
            return Ok(());
        };
        let now = monotonic_ns();
        let change = |command, param1: f64, param2: f64| {
            MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
                command,
                param1: param1 as f32,
                param2: param2 as f32,
                target_system: self.config.system_id,
                target_component: 1,
                ..COMMAND_LONG_DATA::default()
            })
        };
        let mut changes = Vec::new();
        if let Some(v) = steering.airspeed_m_s {
            changes.push(change(MavCmd::MAV_CMD_DO_CHANGE_SPEED, 0.0, v));
        }
        if let Some(h) = steering.altitude_m {
            changes.push(change(MavCmd::MAV_CMD_DO_CHANGE_ALTITUDE, h, 0.0));
        }
        for c in &changes {
            if let Outcome::Profile(profile, _) = self.writer.handle(c, now) {
                self.reference_out.send(&profile)?;
                self.counters.profiles += 1;
            }
        }
        if let Some(profile) = steering.bank_rad.and_then(|phi| self.writer.steer(phi, now)) {
            self.reference_out.send(&profile)?;
            self.counters.profiles += 1;
        }
        for seq in steering.reached.into_iter().flatten() {
            let reached =
                MavMessage::MISSION_ITEM_REACHED(mavlink::dialects::common::MISSION_ITEM_REACHED_DATA {
                    seq,
                });
            self.send(&reached, self.gcs);
            self.counters.waypoints_reached += 1;
        }
        if steering.current_changed {
            let current = self.mission_current();
            self.send(&current, self.gcs);
        }
        Ok(())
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
            MavCmd::MAV_CMD_DO_SET_MISSION_CURRENT | MavCmd::MAV_CMD_MISSION_START => {
                match message_id(c.param1) {
                    Some(seq) if self.mission.start(seq as usize) => Ok(vec![self.mission_current()]),
                    _ => Err(MavResult::MAV_RESULT_DENIED),
                }
            }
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
        if heartbeat && rate < schemas::config::MIN_HEARTBEAT_HZ {
            return Err(MavResult::MAV_RESULT_DENIED);
        }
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
            mission_items: self.mission.items().len() as u64,
            waypoints_reached: c.waypoints_reached,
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

/// The target of a mission-protocol message (None for another message).
#[allow(deprecated)]
fn mission_target(m: &MavMessage) -> Option<(u8, u8)> {
    Some(match m {
        MavMessage::MISSION_REQUEST_LIST(r) => (r.target_system, r.target_component),
        MavMessage::MISSION_REQUEST_INT(r) => (r.target_system, r.target_component),
        MavMessage::MISSION_REQUEST(r) => (r.target_system, r.target_component),
        MavMessage::MISSION_COUNT(c) => (c.target_system, c.target_component),
        MavMessage::MISSION_ITEM_INT(i) => (i.target_system, i.target_component),
        MavMessage::MISSION_ITEM(i) => (i.target_system, i.target_component),
        MavMessage::MISSION_CLEAR_ALL(c) => (c.target_system, c.target_component),
        MavMessage::MISSION_SET_CURRENT(c) => (c.target_system, c.target_component),
        MavMessage::MISSION_ACK(a) => (a.target_system, a.target_component),
        _ => return None,
    })
}

/// MISSION_REQUEST_INT of item `seq` from `requester`.
fn item_request(seq: u16, requester: (u8, u8)) -> MavMessage {
    MavMessage::MISSION_REQUEST_INT(mavlink::dialects::common::MISSION_REQUEST_INT_DATA {
        seq,
        target_system: requester.0,
        target_component: requester.1,
        ..Default::default()
    })
}

/// MISSION_ITEM and MISSION_ITEM_INT carry the same fields, the latitude `x` and longitude
/// `y` in degrees as floats in one and as 1e7 integers in the other: item `$m` as a `$to`
/// with the position `$x`, `$y`.
macro_rules! mission_item_as {
    ($to:ident, $m:expr, $x:expr, $y:expr) => {
        mavlink::dialects::common::$to {
            param1: $m.param1,
            param2: $m.param2,
            param3: $m.param3,
            param4: $m.param4,
            x: $x,
            y: $y,
            z: $m.z,
            seq: $m.seq,
            command: $m.command,
            target_system: $m.target_system,
            target_component: $m.target_component,
            frame: $m.frame,
            current: $m.current,
            autocontinue: $m.autocontinue,
            mission_type: $m.mission_type,
        }
    };
}

/// A legacy MISSION_ITEM (degrees as floats) as MISSION_ITEM_INT.
#[allow(deprecated)]
fn item_int(
    m: &mavlink::dialects::common::MISSION_ITEM_DATA,
) -> mavlink::dialects::common::MISSION_ITEM_INT_DATA {
    let degrees =
        |v: f32| (f64::from(v) * 1e7).round().clamp(f64::from(i32::MIN), f64::from(i32::MAX)) as i32;
    mission_item_as!(MISSION_ITEM_INT_DATA, m, degrees(m.x), degrees(m.y))
}

/// MISSION_ITEM_INT as the legacy MISSION_ITEM.
#[allow(deprecated)]
fn item_float(
    m: &mavlink::dialects::common::MISSION_ITEM_INT_DATA,
) -> mavlink::dialects::common::MISSION_ITEM_DATA {
    mission_item_as!(MISSION_ITEM_DATA, m, (f64::from(m.x) * 1e-7) as f32, (f64::from(m.y) * 1e-7) as f32)
}
