//! One service's crossing between the local iceoryx2 domain and Zenoh, the schema table the
//! gateways compare, and the waiting primitives of the thread that owns the ports.

use std::fmt;
use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use iceoryx2::identifiers::UniquePublisherId;
use iceoryx2::prelude::*;
use schemas::services::{self, Ipc, IpcError, Receiver, Sender};
use schemas::wire::{Command, ControllerStatus, ParameterTable, PlantState, PlantStatus, ReferenceProfile};
use zenoh::qos::{CongestionControl, Priority};

use crate::config::{Direction, GatewayConfig};

/// One service as the gateway moves it.
pub trait Crossing {
    /// The iceoryx2 service name.
    fn service(&self) -> &'static str;
    /// The payload's type name, with its schema version (e.g. `gtm.PlantState.v2`).
    fn type_name(&self) -> &'static str;
    /// The payload's size, bytes.
    fn size(&self) -> usize;
    /// Which way it crosses.
    fn direction(&self) -> Direction;
    /// Whether the service keeps the last sample for late subscribers (all but the command).
    fn keeps_history(&self) -> bool;
    /// Zenoh's congestion control and priority for it.
    fn qos(&self) -> (CongestionControl, Priority);
    /// The local event that wakes on a new sample, if the service has one.
    fn wake_descriptor(&self) -> Option<i32>;
    /// Every local sample waiting that the gateway did not publish itself, as bytes.
    fn drain(&mut self, out: &mut dyn FnMut(&[u8])) -> Result<(), IpcError>;
    /// Publishes a sample from Zenoh locally (`bytes` has the payload's size), unless it is the
    /// last one published again (its header's sequence and send time); returns whether it was.
    fn publish(&mut self, bytes: &[u8]) -> Result<bool, IpcError>;
    /// When nothing was published for [`REANNOUNCE`]: reaches the subscribers that appeared
    /// since (they get the last sample from the history) and wakes them, as the plant does
    /// while it waits.
    fn reannounce(&mut self) -> Result<(), IpcError>;
}

/// What a service carries, which sets its history, its waking and its Zenoh QoS.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Traffic {
    /// The plant's state: kept for late subscribers, waking, never dropped on the way.
    State,
    /// The commands: waking and never dropped, but not kept (a command answers one state).
    Command,
    /// A status: the latest value, kept; dropped under congestion, since a newer one follows.
    Status,
    /// A setting sent rarely (the reference profile, the parameters): kept, never dropped.
    Setting,
}

impl Traffic {
    fn keeps_history(self) -> bool {
        self != Self::Command
    }

    fn qos(self) -> (CongestionControl, Priority) {
        match self {
            Self::State | Self::Command => (CongestionControl::Block, Priority::RealTime),
            Self::Status => (CongestionControl::Drop, Priority::DataLow),
            Self::Setting => (CongestionControl::Block, Priority::Data),
        }
    }
}

/// How long an imported service stays quiet before its publisher reannounces.
pub const REANNOUNCE: Duration = Duration::from_millis(20);

/// A service's ports: a subscriber for what goes out, a publisher for what comes in.
struct Link<T: fmt::Debug + ZeroCopySend + Copy + 'static> {
    service: &'static str,
    direction: Direction,
    traffic: Traffic,
    receiver: Option<Receiver<T>>,
    sender: Option<Sender<T>>,
    own: Option<UniquePublisherId>,
    /// The sequence and send time of the last sample published (the header's first 16 bytes).
    last_in: [u8; 16],
    /// When it was published or last reannounced.
    announced: Option<Instant>,
}

impl<T: fmt::Debug + ZeroCopySend + Copy + 'static> Crossing for Link<T> {
    fn service(&self) -> &'static str {
        self.service
    }

    fn type_name(&self) -> &'static str {
        // SAFETY: `type_name` only returns the static name the derive wrote.
        unsafe { <T as ZeroCopySend>::type_name() }
    }

    fn size(&self) -> usize {
        std::mem::size_of::<T>()
    }

    fn direction(&self) -> Direction {
        self.direction
    }

    fn keeps_history(&self) -> bool {
        self.traffic.keeps_history()
    }

    fn qos(&self) -> (CongestionControl, Priority) {
        self.traffic.qos()
    }

    fn wake_descriptor(&self) -> Option<i32> {
        self.receiver.as_ref().and_then(|r| r.wake_descriptor())
    }

    fn drain(&mut self, out: &mut dyn FnMut(&[u8])) -> Result<(), IpcError> {
        let Some(receiver) = &self.receiver else { return Ok(()) };
        receiver.acknowledge()?;
        while let Some((value, from)) = receiver.try_receive_from()? {
            if Some(from) == self.own {
                continue;
            }
            out(bytes_of(&value));
        }
        Ok(())
    }

    fn publish(&mut self, bytes: &[u8]) -> Result<bool, IpcError> {
        let Some(sender) = &self.sender else { return Ok(false) };
        if bytes[..16] == self.last_in {
            return Ok(false);
        }
        self.last_in.copy_from_slice(&bytes[..16]);
        self.announced = Some(Instant::now());
        sender.refresh();
        sender.send(&from_bytes::<T>(bytes)).map(|_| true)
    }

    fn reannounce(&mut self) -> Result<(), IpcError> {
        let (Some(sender), Some(at)) = (&self.sender, self.announced) else { return Ok(()) };
        if at.elapsed() < REANNOUNCE {
            return Ok(());
        }
        self.announced = Some(Instant::now());
        sender.refresh();
        sender.notify()
    }
}

/// The bytes of a wire sample. Every wire type is `#[repr(C)]` with its padding spelled out as
/// fields (`schemas::wire`), so all its bytes are initialized.
fn bytes_of<T: Copy>(value: &T) -> &[u8] {
    // SAFETY: `value` is a live `T` of size_of::<T>() initialized bytes (see above).
    unsafe { std::slice::from_raw_parts((value as *const T).cast::<u8>(), std::mem::size_of::<T>()) }
}

/// A wire sample from its bytes. Every field of every wire type is an integer, a float or an
/// array of them, so any bytes are a valid value; the receiving process checks the values
/// (`schemas::check`) as it checks a local sample.
fn from_bytes<T: Copy>(bytes: &[u8]) -> T {
    assert_eq!(bytes.len(), std::mem::size_of::<T>(), "the caller checks the size");
    // SAFETY: the length is T's size and any bit pattern is a valid T (see above).
    unsafe { std::ptr::read_unaligned(bytes.as_ptr().cast::<T>()) }
}

fn link<T: fmt::Debug + ZeroCopySend + Copy + 'static>(
    node: &Node<Ipc>,
    service: &'static str,
    direction: Direction,
    traffic: Traffic,
    sender: fn(&Node<Ipc>) -> Result<Sender<T>, IpcError>,
    receiver: fn(&Node<Ipc>) -> Result<Receiver<T>, IpcError>,
) -> Result<Box<dyn Crossing>, IpcError> {
    let sender = if direction.imports() { Some(sender(node)?) } else { None };
    let own = sender.as_ref().map(Sender::id);
    let receiver = if direction.exports() { Some(receiver(node)?) } else { None };
    const { assert!(std::mem::size_of::<schemas::wire::SampleHeader>() >= 16) };
    Ok(Box::new(Link {
        service,
        direction,
        traffic,
        receiver,
        sender,
        own,
        last_in: [0; 16],
        announced: None,
    }))
}

/// The ports of every service that crosses, in [`crate::config::SERVICES`] order.
pub fn all(node: &Node<Ipc>, config: &GatewayConfig) -> Result<Vec<Box<dyn Crossing>>, IpcError> {
    let direction =
        |name: &str| config.directions.iter().find(|d| d.1 == name).map_or(Direction::Off, |d| d.2);
    let links = vec![
        link::<PlantState>(
            node,
            services::PLANT_STATE,
            direction(services::PLANT_STATE),
            Traffic::State,
            services::plant_state_sender,
            |n| services::plant_state_receiver(n, true),
        )?,
        link::<PlantStatus>(
            node,
            services::PLANT_STATUS,
            direction(services::PLANT_STATUS),
            Traffic::Status,
            services::plant_status_sender,
            services::plant_status_receiver,
        )?,
        link::<Command>(
            node,
            services::COMMAND,
            direction(services::COMMAND),
            Traffic::Command,
            services::command_sender,
            |n| services::command_receiver(n, true),
        )?,
        link::<ControllerStatus>(
            node,
            services::CONTROLLER_STATUS,
            direction(services::CONTROLLER_STATUS),
            Traffic::Status,
            services::controller_status_sender,
            services::controller_status_receiver,
        )?,
        link::<ReferenceProfile>(
            node,
            services::REFERENCE,
            direction(services::REFERENCE),
            Traffic::Setting,
            services::reference_sender,
            services::reference_receiver,
        )?,
        link::<ParameterTable>(
            node,
            services::PARAMETERS,
            direction(services::PARAMETERS),
            Traffic::Setting,
            services::parameters_sender,
            services::parameters_receiver,
        )?,
    ];
    Ok(links.into_iter().filter(|l| l.direction() != Direction::Off).collect())
}

/// The schema table a gateway announces: one line per service, `service type_name size`.
pub fn schema_table(links: &[Box<dyn Crossing>]) -> String {
    links.iter().map(|l| format!("{} {} {}\n", l.service(), l.type_name(), l.size())).collect()
}

/// Compares a peer's schema table with ours: every service both carry must have the same type
/// name and size. The error is the one a local process gets at connect.
pub fn compare_schemas(ours: &str, theirs: &str, peer: &str) -> Result<(), IpcError> {
    for line in ours.lines() {
        let mut ours = line.split(' ');
        let (Some(service), Some(type_name), Some(size)) = (ours.next(), ours.next(), ours.next()) else {
            continue;
        };
        let Some(their) = theirs.lines().find(|l| l.split(' ').next() == Some(service)) else { continue };
        let mut their = their.split(' ').skip(1);
        let (their_type, their_size) = (their.next().unwrap_or(""), their.next().unwrap_or(""));
        if their_type != type_name || their_size != size {
            let mut e = services::incompatible_schema(service, type_name);
            e.reason += &format!(" — Zenoh peer {peer} carries {their_type} ({their_size} bytes)");
            return Err(e);
        }
    }
    Ok(())
}

/// An eventfd that Zenoh's callback writes to wake the iceoryx2 thread.
pub struct EventFd(i32);

impl EventFd {
    /// A non-blocking eventfd.
    pub fn new() -> Result<Self, String> {
        // SAFETY: plain system call; the descriptor is owned by the returned value.
        let fd = unsafe { libc::eventfd(0, libc::EFD_NONBLOCK | libc::EFD_CLOEXEC) };
        if fd < 0 {
            return Err(format!("eventfd: {}", std::io::Error::last_os_error()));
        }
        Ok(EventFd(fd))
    }

    /// The descriptor, readable while signalled.
    pub fn descriptor(&self) -> i32 {
        self.0
    }

    /// Wakes the waiter.
    pub fn signal(&self) {
        let one: u64 = 1;
        // SAFETY: writes 8 bytes from a live u64 to our descriptor.
        let _ = unsafe { libc::write(self.0, (&one as *const u64).cast(), 8) };
    }

    /// Resets it (after a wake-up, before draining).
    pub fn clear(&self) {
        let mut value: u64 = 0;
        // SAFETY: reads 8 bytes into a live u64 from our non-blocking descriptor.
        let _ = unsafe { libc::read(self.0, (&mut value as *mut u64).cast(), 8) };
    }
}

impl Drop for EventFd {
    fn drop(&mut self) {
        // SAFETY: our descriptor, closed once.
        unsafe { libc::close(self.0) };
    }
}

/// Waits until one of `descriptors` is readable or `timeout` passes (a signal ends it early).
pub fn wait_any(descriptors: &[i32], timeout: Duration) {
    let mut fds: Vec<libc::pollfd> =
        descriptors.iter().map(|&fd| libc::pollfd { fd, events: libc::POLLIN, revents: 0 }).collect();
    let ts = libc::timespec {
        tv_sec: timeout.as_secs() as libc::time_t,
        tv_nsec: timeout.subsec_nanos() as libc::c_long,
    };
    // SAFETY: valid pollfds and timespec for the call; no signal mask change.
    unsafe { libc::ppoll(fds.as_mut_ptr(), fds.len() as libc::nfds_t, &ts, std::ptr::null()) };
}

/// Zenoh's user/password dictionary for the configured credentials: a file only this user can
/// read, removed when dropped.
pub struct Dictionary(PathBuf);

impl Dictionary {
    /// Its path.
    pub fn path(&self) -> &Path {
        &self.0
    }
}

impl Drop for Dictionary {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.0);
    }
}

/// Writes the dictionary that admits `user` with `password`.
pub fn dictionary(user: &str, password: &str) -> Result<Dictionary, String> {
    use std::os::unix::fs::OpenOptionsExt as _;
    let path = std::env::temp_dir().join(format!("gtm-gateway-{}.dictionary", std::process::id()));
    let mut file = std::fs::OpenOptions::new()
        .write(true)
        .create(true)
        .truncate(true)
        .mode(0o600)
        .open(&path)
        .map_err(|e| format!("{}: {e}", path.display()))?;
    writeln!(file, "{user}:{password}").map_err(|e| format!("{}: {e}", path.display()))?;
    Ok(Dictionary(path))
}
