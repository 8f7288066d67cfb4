//! The gateway process `gtm-gateway`: the iceoryx2 services of one host's flight, across
//! hosts through Zenoh (docs/runtime.md §12).
//!
//! One gateway runs in each host's iceoryx2 domain. It subscribes to the local services that go
//! out and puts every sample on Zenoh as its fixed-layout bytes, under `gtm/<flight>/<service>`
//! with the payload's type name (its schema version) attached; it publishes what it hears from
//! its peers into the local services, so that a controller or a bridge on the other host runs
//! unchanged, with the same authority protocol and the same FAILSAFE.
//!
//! - **No loops**: the Zenoh subscriber takes remote samples only, and a local sample sent by
//!   the gateway's own publisher (one that came from Zenoh) is never sent back.
//! - **Schemas**: each gateway answers `gtm/<flight>/@schema/<id>` with its services' type
//!   names and sizes and asks every new peer for its own. A mismatch stops it with the error
//!   a local process gets at connect. A sample whose type name or size is not the local one is
//!   counted and dropped.
//! - **Late joiners**: when a gateway meets a new peer (or one that came back), it sends it
//!   again the last sample of each service it exports that keeps a history (all but the
//!   command), as iceoryx2's history gives a late subscriber the current sample. A sample
//!   that arrives twice (same sequence and send time as the last one published) is published
//!   once.
//! - **Waking**: the thread that owns the iceoryx2 ports waits in one `ppoll` on the events of
//!   the waking services it exports (the plant's state, or the commands) and on an eventfd
//!   that Zenoh's callback writes when a sample arrives, so both directions cross without
//!   a polling delay; the other services are drained every millisecond.
//!
//! Exit codes: 0 stopped by a signal, 1 an error, 2 bad arguments.

pub mod config;
mod link;

use std::collections::{BTreeMap, BTreeSet};
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use clap::Parser;
use crossbeam_channel::{Receiver, Sender, TrySendError};
use schemas::services::{self, IpcError};
use zenoh::sample::Locality;
use zenoh::Wait;

use crate::config::{ConfigError, GatewayConfig, GatewayFile, Overrides, Side};
use crate::link::{Crossing, EventFd};

/// The gateway between a host's iceoryx2 domain and Zenoh.
#[derive(Debug, Parser)]
#[command(name = "gtm-gateway", version)]
pub struct GatewayArgs {
    /// iceoryx2 domain of this host's processes.
    #[arg(long, default_value = "gtm")]
    pub prefix: String,
    /// Directory for the gateway's summary (`gateway_summary.json`).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// No messages on stderr but errors.
    #[arg(long)]
    pub quiet: bool,
    /// The gateway's configuration (TOML; docs/formats.md): side, flight, endpoints, services,
    /// TLS, authentication.
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// This host's side: plant (the plant runs here) or remote (a controller or bridge does).
    #[arg(long, value_enum)]
    pub side: Option<Side>,
    /// The flight's name on Zenoh (default: the prefix): both ends must agree.
    #[arg(long)]
    pub flight: Option<String>,
    /// An endpoint to listen on, e.g. tcp/127.0.0.1:7447 (repeatable; replaces the file's).
    #[arg(long, value_name = "ENDPOINT")]
    pub listen: Vec<String>,
    /// An endpoint to connect to, e.g. tcp/10.0.0.2:7447 (repeatable; replaces the file's).
    #[arg(long, value_name = "ENDPOINT")]
    pub connect: Vec<String>,
}

/// Why the gateway stopped with an error.
#[derive(Debug, thiserror::Error)]
pub enum GatewayError {
    /// Configuration.
    #[error("{0}")]
    Config(#[from] ConfigError),
    /// Shared memory.
    #[error("{0}")]
    Ipc(#[from] IpcError),
    /// Zenoh.
    #[error("zenoh {what}: {reason}")]
    Zenoh {
        /// What failed.
        what: String,
        /// Zenoh's reason.
        reason: String,
    },
    /// A peer built from another schema.
    #[error("{0}")]
    Schema(IpcError),
    /// The process's own resources: the eventfd, the watcher thread, the credentials file, the
    /// summary.
    #[error("{0}")]
    Setup(String),
}

fn zenoh_error(what: impl Into<String>) -> impl FnOnce(zenoh::Error) -> GatewayError {
    let what = what.into();
    move |e| GatewayError::Zenoh { what, reason: e.to_string() }
}

/// Parses the arguments and runs the gateway.
pub fn main() -> ExitCode {
    gtm_runtime::process_main::<GatewayArgs, _>("gtm-gateway", run)
}

/// The configuration in force: the file's with the command line's overrides.
pub fn configuration(args: &GatewayArgs) -> Result<GatewayConfig, GatewayError> {
    let (file, source) = match &args.config {
        Some(path) => (GatewayFile::read(path)?, path.display().to_string()),
        None => (GatewayFile::default(), "command line".to_string()),
    };
    let overrides = Overrides {
        side: args.side,
        flight: args.flight.clone(),
        listen: args.listen.clone(),
        connect: args.connect.clone(),
    };
    Ok(GatewayConfig::resolve(file, &source, &overrides, &args.prefix)?)
}

/// What reaches the iceoryx2 thread from Zenoh's threads.
enum Inbound {
    /// A sample: its key, payload and attachment (the type name).
    Sample { key: String, payload: Vec<u8>, type_name: Vec<u8> },
    /// A peer answered the schema query with a table that does not match.
    Mismatch(IpcError),
    /// A new peer was seen.
    Peer(String),
}

/// Counts of one service, for the summary.
#[derive(Clone, Debug, Default, serde::Serialize)]
struct ServiceCounts {
    direction: config::Direction,
    /// Local samples put on Zenoh.
    sent: u64,
    /// Samples from Zenoh published locally.
    received: u64,
    /// Samples from Zenoh that arrived a second time (published once).
    duplicates: u64,
}

/// `gateway_summary.json` (docs/formats.md §3).
#[derive(Clone, Debug, serde::Serialize)]
struct GatewaySummary {
    side: &'static str,
    flight: String,
    zenoh_id: String,
    listen: Vec<String>,
    connect: Vec<String>,
    peers: Vec<String>,
    services: BTreeMap<&'static str, ServiceCounts>,
    /// Samples from Zenoh refused, by reason: `schema` (another type name), `size`,
    /// `unknown_key`, `queue_full`.
    refused: BTreeMap<&'static str, u64>,
    wall_time_s: f64,
}

/// How often the thread that owns the ports drains the services that do not wake it.
const DRAIN_PERIOD: Duration = Duration::from_millis(1);
/// How often the peer watcher looks for new peers.
const PEER_SCAN: Duration = Duration::from_millis(100);
/// How long a schema query waits for its reply.
const QUERY_TIMEOUT: Duration = Duration::from_secs(2);
/// Samples from Zenoh waiting for the iceoryx2 thread (beyond: counted and dropped).
const INBOUND_QUEUE: usize = 4096;

/// Runs the gateway until SIGINT or SIGTERM.
pub fn run(args: &GatewayArgs) -> Result<(), GatewayError> {
    let config = configuration(args)?;
    let removed = services::remove_dead_nodes(&args.prefix)?;
    let node = services::node(&args.prefix, "gtm-gateway")?;
    let mut links = link::all(&node, &config)?;
    let dictionary = match &config.auth {
        Some((user, password)) => Some(link::dictionary(user, password).map_err(GatewayError::Setup)?),
        None => None,
    };
    let json5 = config.zenoh_json5(dictionary.as_ref().map(|d| d.path()));
    let zenoh_config = zenoh::Config::from_json5(&json5).map_err(zenoh_error("configuration"))?;
    let session = zenoh::open(zenoh_config).wait().map_err(zenoh_error("session"))?;
    let zid = session.zid().to_string();
    if !args.quiet {
        eprintln!(
            "gtm-gateway: domain '{}', flight '{}', {} side, Zenoh id {zid}; listening on {:?}, connecting to {:?}{}",
            args.prefix,
            config.flight,
            config.side.name(),
            config.listen,
            config.connect,
            if removed > 0 { format!("; removed {removed} dead node(s)") } else { String::new() }
        );
    }
    let (inbox, rx) = Inbox::new()?;
    let prefix = format!("gtm/{}", config.flight);
    let schema = link::schema_table(&links);
    let declared = declare(&session, &config, &links, &prefix, &schema, &inbox)?;
    let watcher = std::thread::Builder::new()
        .name("gtm-gateway-peers".into())
        .spawn({
            let (session, inbox) = (session.clone(), inbox.clone());
            move || watch_peers(&session, &prefix, &schema, &inbox)
        })
        .map_err(|e| GatewayError::Setup(format!("peer watcher thread: {e}")))?;
    let started = Instant::now();
    let mut summary = GatewaySummary {
        side: config.side.name(),
        flight: config.flight.clone(),
        zenoh_id: zid,
        listen: config.listen.clone(),
        connect: config.connect.clone(),
        peers: Vec::new(),
        services: links
            .iter()
            .map(|l| (l.service(), ServiceCounts { direction: l.direction(), ..Default::default() }))
            .collect(),
        refused: ["schema", "size", "unknown_key", "queue_full"].into_iter().map(|r| (r, 0)).collect(),
        wall_time_s: 0.0,
    };
    let mut descriptors: Vec<i32> = vec![inbox.wake.descriptor()];
    descriptors.extend(links.iter().filter(|l| l.direction().exports()).filter_map(|l| l.wake_descriptor()));
    let result = forward_loop(
        &mut links,
        &declared.publishers,
        &config,
        &rx,
        &inbox.wake,
        &descriptors,
        &mut summary,
        args.quiet,
    );
    summary.wall_time_s = started.elapsed().as_secs_f64();
    *summary.refused.entry("queue_full").or_default() += inbox.refused.load(Ordering::Relaxed);
    drop(declared);
    let _ = session.close().wait();
    let _ = watcher.join();
    if let Some(out) = &args.out {
        std::fs::create_dir_all(out).map_err(|e| GatewayError::Setup(format!("{}: {e}", out.display())))?;
        gtm_runtime::write_json(&out.join("gateway_summary.json"), &summary).map_err(GatewayError::Setup)?;
    }
    if !args.quiet {
        eprintln!("gtm-gateway: stopped; {}", serde_json::to_string(&summary.services).unwrap_or_default());
    }
    result
}

/// How Zenoh's threads hand messages to the iceoryx2 thread: a bounded queue, the eventfd
/// that wakes that thread, and the count of messages dropped because the queue was full.
#[derive(Clone)]
struct Inbox {
    tx: Sender<Inbound>,
    wake: Arc<EventFd>,
    refused: Arc<AtomicU64>,
}

impl Inbox {
    fn new() -> Result<(Self, Receiver<Inbound>), GatewayError> {
        let wake = Arc::new(EventFd::new().map_err(GatewayError::Setup)?);
        let (tx, rx) = crossbeam_channel::bounded::<Inbound>(INBOUND_QUEUE);
        Ok((Self { tx, wake, refused: Arc::new(AtomicU64::new(0)) }, rx))
    }

    /// Hands a message to the iceoryx2 thread and wakes it; a full queue drops and counts it.
    fn forward(&self, message: Inbound) {
        match self.tx.try_send(message) {
            Ok(()) => self.wake.signal(),
            Err(TrySendError::Full(_)) => {
                self.refused.fetch_add(1, Ordering::Relaxed);
            }
            Err(TrySendError::Disconnected(_)) => {}
        }
    }
}

/// What the gateway declared on its Zenoh session; undeclared when dropped.
struct Declared {
    _subscriber: zenoh::pubsub::Subscriber<()>,
    _schema_queryable: zenoh::query::Queryable<()>,
    /// One per link, in their order: the publisher of a service that goes out.
    publishers: Vec<Option<zenoh::pubsub::Publisher<'static>>>,
}

/// Declares on the session the subscriber to the flight's keys (samples from peers go to the
/// inbox), the queryable that answers with our schema table, and a publisher per service that
/// goes out.
fn declare(
    session: &zenoh::Session,
    config: &GatewayConfig,
    links: &[Box<dyn Crossing>],
    prefix: &str,
    schema: &str,
    inbox: &Inbox,
) -> Result<Declared, GatewayError> {
    let subscriber = session
        .declare_subscriber(format!("{prefix}/**"))
        .allowed_origin(Locality::Remote)
        .callback({
            let inbox = inbox.clone();
            move |sample| {
                let key = sample.key_expr().as_str().to_string();
                if key.contains("/@") {
                    return;
                }
                let payload = sample.payload().to_bytes().into_owned();
                let type_name = sample.attachment().map(|a| a.to_bytes().into_owned()).unwrap_or_default();
                inbox.forward(Inbound::Sample { key, payload, type_name });
            }
        })
        .wait()
        .map_err(zenoh_error("subscriber"))?;
    // Declared after the subscriber: a peer that has our schema table has our subscriber too,
    // so what it sends when it meets us reaches us.
    let schema_queryable = session
        .declare_queryable(format!("{prefix}/@schema/{}", session.zid()))
        .callback({
            let schema = schema.to_string();
            move |query| {
                let _ = query.reply(query.key_expr().clone(), schema.clone()).wait();
            }
        })
        .wait()
        .map_err(zenoh_error("schema queryable"))?;
    let mut publishers = Vec::with_capacity(links.len());
    for l in links {
        let publisher = if l.direction().exports() {
            let key = config.key(l.service());
            let (congestion, priority) = l.qos();
            Some(
                session
                    .declare_publisher(key.clone())
                    .congestion_control(congestion)
                    .priority(priority)
                    .express(true)
                    .wait()
                    .map_err(zenoh_error(format!("publisher '{key}'")))?,
            )
        } else {
            None
        };
        publishers.push(publisher);
    }
    Ok(Declared { _subscriber: subscriber, _schema_queryable: schema_queryable, publishers })
}

/// The iceoryx2 side: until a signal, waits for a local sample or one from Zenoh, publishes
/// those from Zenoh locally and puts the local ones on Zenoh.
#[allow(clippy::too_many_arguments)]
fn forward_loop(
    links: &mut [Box<dyn Crossing>],
    publishers: &[Option<zenoh::pubsub::Publisher<'static>>],
    config: &GatewayConfig,
    rx: &Receiver<Inbound>,
    wake: &EventFd,
    descriptors: &[i32],
    summary: &mut GatewaySummary,
    quiet: bool,
) -> Result<(), GatewayError> {
    let keys: Vec<String> = links.iter().map(|l| config.key(l.service())).collect();
    let mut last: Vec<Option<Vec<u8>>> = vec![None; links.len()];
    let mut logged = BTreeSet::new();
    while !services::termination_requested() {
        link::wait_any(descriptors, DRAIN_PERIOD);
        wake.clear();
        while let Ok(message) = rx.try_recv() {
            match message {
                Inbound::Mismatch(error) => return Err(GatewayError::Schema(error)),
                Inbound::Peer(id) => {
                    if !quiet {
                        eprintln!("gtm-gateway: peer {id} connected, schemas match");
                    }
                    if !summary.peers.contains(&id) {
                        summary.peers.push(id);
                    }
                    for (k, bytes) in last.iter().enumerate() {
                        if let (Some(bytes), Some(publisher)) = (bytes, &publishers[k]) {
                            put(publisher, bytes, links[k].type_name(), &keys[k])?;
                        }
                    }
                }
                Inbound::Sample { key, payload, type_name } => {
                    let Some(k) =
                        keys.iter().position(|k| *k == key).filter(|&k| links[k].direction().imports())
                    else {
                        *summary.refused.entry("unknown_key").or_default() += 1;
                        continue;
                    };
                    let l = &mut links[k];
                    if type_name != l.type_name().as_bytes() {
                        *summary.refused.entry("schema").or_default() += 1;
                        if logged.insert(k) {
                            eprintln!(
                                "gtm-gateway: {} (a sample from Zenoh carries '{}'; refused)",
                                services::incompatible_schema(l.service(), l.type_name()),
                                String::from_utf8_lossy(&type_name)
                            );
                        }
                        continue;
                    }
                    if payload.len() != l.size() {
                        *summary.refused.entry("size").or_default() += 1;
                        continue;
                    }
                    let published = l.publish(&payload)?;
                    if let Some(c) = summary.services.get_mut(l.service()) {
                        if published {
                            c.received += 1;
                        } else {
                            c.duplicates += 1;
                        }
                    }
                }
            }
        }
        for (k, l) in links.iter_mut().enumerate() {
            l.reannounce()?;
            let Some(publisher) = &publishers[k] else { continue };
            let (type_name, keeps_history) = (l.type_name(), l.keeps_history());
            let (mut sent, mut failed) = (0, None);
            l.drain(&mut |bytes| {
                if let Err(e) = put(publisher, bytes, type_name, &keys[k]) {
                    failed.get_or_insert(e);
                }
                if keeps_history {
                    last[k] = Some(bytes.to_vec());
                }
                sent += 1;
            })?;
            if let Some(e) = failed {
                return Err(e);
            }
            if let Some(c) = summary.services.get_mut(l.service()) {
                c.sent += sent;
            }
        }
    }
    Ok(())
}

/// Puts one sample's bytes on Zenoh with its type name attached.
fn put(
    publisher: &zenoh::pubsub::Publisher<'static>,
    bytes: &[u8],
    type_name: &str,
    key: &str,
) -> Result<(), GatewayError> {
    publisher
        .put(bytes.to_vec())
        .attachment(type_name.as_bytes().to_vec())
        .wait()
        .map_err(zenoh_error(format!("put on '{key}'")))
}

/// The peer watcher: every [`PEER_SCAN`], asks each new peer for its schema table; a match is
/// announced to the iceoryx2 thread (which sends the peer the last samples), a mismatch stops
/// the gateway.
fn watch_peers(session: &zenoh::Session, prefix: &str, schema: &str, inbox: &Inbox) {
    let mut known = BTreeSet::new();
    while !session.is_closed() {
        std::thread::sleep(PEER_SCAN);
        let peers: Vec<String> = session.info().peers_zid().wait().map(|z| z.to_string()).collect();
        // A peer that went away is asked again when it comes back (it may have restarted).
        known.retain(|k| peers.contains(k));
        for peer in peers {
            if known.contains(&peer) {
                continue;
            }
            match peer_schema(session, prefix, &peer) {
                Some(table) => match link::compare_schemas(schema, &table, &peer) {
                    Err(mismatch) => {
                        inbox.forward(Inbound::Mismatch(mismatch));
                        return;
                    }
                    Ok(()) => {
                        known.insert(peer.clone());
                        inbox.forward(Inbound::Peer(peer.clone()));
                    }
                },
                // Not a gateway of this flight (yet): asked again at the next scan.
                None => continue,
            }
        }
    }
}

/// The schema table of gateway `peer` of this flight, if it answers.
fn peer_schema(session: &zenoh::Session, prefix: &str, peer: &str) -> Option<String> {
    let replies = session.get(format!("{prefix}/@schema/{peer}")).timeout(QUERY_TIMEOUT).wait().ok()?;
    while let Ok(reply) = replies.recv() {
        if let Ok(sample) = reply.into_result() {
            return sample.payload().try_to_string().ok().map(|s| s.into_owned());
        }
    }
    None
}
