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
use mavlink::dialects::common::{MavMessage, MavResult};
use mavlink::Message;
use schemas::config::ProcessSections;
use schemas::config::{BridgeConfig, Law};
use schemas::monotonic_ns;
use schemas::services::{self, IpcError};
use schemas::summary::BridgeSummary;
use schemas::wire::{PlantState, PlantStatus};

use crate::commands::{Outcome, SetpointWriter};
use crate::frames::{encode, Defects, FrameReader, Inbound};
use crate::telemetry::{self, FlightStatus};

/// How long to sleep per loop (the state subscriber's buffer holds 4 samples: 4 ms at 1 kHz).
const WAIT: Duration = Duration::from_millis(2);
/// The plant counts as gone after this long without a state sample.
const PLANT_SILENCE: Duration = Duration::from_secs(2);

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

/// The configuration in force: the scenario's `[bridge]` with the command line's overrides.
pub fn configuration(args: &BridgeArgs) -> Result<(BridgeConfig, [[f64; 2]; 4]), BridgeError> {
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
    Ok((config, scenario.plant.command_limits().ranges()))
}

/// Runs the bridge until SIGINT or SIGTERM.
pub fn run(args: &BridgeArgs) -> Result<(), BridgeError> {
    let (config, ranges) = configuration(args)?;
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
    let mut bridge = Bridge::new(&args.common.prefix, config, ranges, key, socket, gcs)?;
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
    streams: [Stream; 6],
    /// The plant's flags and counts as last received (the rest of the status is derived).
    status: FlightStatus,
    laws: BTreeMap<u32, u32>,
    authority: u32,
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
        key: Option<[u8; 32]>,
        socket: UdpSocket,
        gcs: SocketAddr,
    ) -> Result<Self, BridgeError> {
        let node = services::node(prefix, "gtm-bridge")?;
        let streams = config.rates.streams().map(|(_, rate_hz)| Stream { rate_hz, next: 0 });
        Ok(Self {
            writer: SetpointWriter::new(&config),
            reader: FrameReader::new(key),
            states: services::plant_state_receiver(&node, false)?,
            plant_status: services::plant_status_receiver(&node)?,
            controller_status: services::controller_status_receiver(&node)?,
            reference_in: services::reference_receiver(&node)?,
            reference_out: services::reference_sender(&node)?,
            config,
            ranges,
            socket,
            gcs,
            streams,
            status: FlightStatus::default(),
            laws: BTreeMap::new(),
            authority: 0,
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
        let period = Duration::from_secs_f64(1.0 / self.config.rates.heartbeat_hz);
        let mut next_heartbeat = Instant::now();
        let mut datagram = [0u8; 65_536];
        while !services::termination_requested() {
            self.states.wait(WAIT)?;
            self.take_states()?;
            self.take_status()?;
            self.read_socket(&mut datagram)?;
            if Instant::now() >= next_heartbeat {
                let status = self.flight_status();
                self.send(&telemetry::heartbeat(&status), self.gcs);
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
            link_errors: self.counters.defects.total(),
            link_frames: self.counters.received.values().sum(),
            ..self.status
        }
    }

    fn send_telemetry(&mut self, s: &PlantState, t: f64) {
        let gcs = self.gcs;
        if self.streams[0].due(t) {
            let status = self.flight_status();
            self.send(&telemetry::sys_status(&status), gcs);
        }
        if self.streams[1].due(t) {
            self.send(&telemetry::attitude(s), gcs);
        }
        if self.streams[2].due(t) {
            self.send(&telemetry::global_position(s, &self.config.home), gcs);
        }
        if self.streams[3].due(t) {
            self.send(&telemetry::vfr_hud(s, &self.ranges), gcs);
        }
        if self.streams[4].due(t) {
            self.send(&telemetry::servo_output(s, &self.ranges), gcs);
        }
        if self.streams[5].due(t) {
            let mut named = std::mem::take(&mut self.named);
            telemetry::named_values(s, &self.config, &mut named);
            for m in &named {
                self.send(m, gcs);
            }
            self.named = named;
        }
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

    fn act(&mut self, m: Inbound, from: SocketAddr) -> Result<(), BridgeError> {
        *self.counters.received.entry(m.message.message_name()).or_default() += 1;
        match self.writer.handle(&m.message, monotonic_ns()) {
            Outcome::Profile(profile, ack) => {
                self.reference_out.send(&profile)?;
                self.counters.profiles += 1;
                if let Some(ack) = ack {
                    self.acknowledge(&ack, from);
                }
            }
            Outcome::Ack(ack) => self.acknowledge(&ack, from),
            Outcome::Refused(why) => *self.counters.refused.entry(why).or_default() += 1,
            Outcome::Ignored => {}
        }
        Ok(())
    }

    fn acknowledge(&mut self, ack: &MavMessage, to: SocketAddr) {
        if let MavMessage::COMMAND_ACK(a) = ack {
            let name = format!("{:?}", a.result);
            *self.counters.acks.entry(name.trim_start_matches("MAV_RESULT_").to_lowercase()).or_default() +=
                1;
            if a.result != MavResult::MAV_RESULT_ACCEPTED && a.result != MavResult::MAV_RESULT_UNSUPPORTED {
                *self.counters.refused.entry("command_long").or_default() += 1;
            }
        }
        self.send(ack, to);
    }

    fn send(&mut self, message: &MavMessage, to: SocketAddr) {
        encode(message, self.config.system_id, self.sequence, self.reader.signing(), &mut self.frame);
        self.sequence = self.sequence.wrapping_add(1);
        match self.socket.send_to(&self.frame, to) {
            Ok(_) => *self.counters.sent.entry(message.message_name()).or_default() += 1,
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
            refused: named(&c.refused),
            profiles_published: c.profiles,
            cpu: schemas::timing::cpu_usage().share(self.started.elapsed().as_secs_f64()),
        }
    }
}
