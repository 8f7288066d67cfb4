//! The iceoryx2 services, each defined in exactly one function so that every process opens it
//! with the same settings (an opener's settings are only minimum requirements; the creator's
//! win). Publish/subscribe has no wake-up of its own: each data service that a process waits on
//! is paired with an event service of the same name, whose notifier the publisher fires after
//! every send.
//!
//! | service | payload | history | subscriber buffer | publishers | event |
//! |---|---|---|---|---|---|
//! | `gtm/plant/state` | [`PlantState`] | 1 (a late controller gets the current state) | 32 (the bridge, waking every 2 ms, misses none of a lockstep flight up to 16x real time) | 1 | yes |
//! | `gtm/controller/command` | [`Command`] | 0 | 8 (none lost between two steps) | 8 | yes |
//! | `gtm/plant/status` | [`PlantStatus`] | 1 | 2 | 1 | no |
//! | `gtm/controller/status` | [`ControllerStatus`] | 1 | 4 | 8 | no |
//! | `gtm/reference` | [`ReferenceProfile`] | 1 (the profile in force) | 4 | 4 | no |
//! | `gtm/parameters` | [`ParameterTable`] | 1 (the table in force: a late controller gets it) | 4 | 4 | no |
//!
//! All use safe overflow: a full subscriber queue drops its oldest sample (latest-value
//! semantics), so a slow reader never blocks a writer.

use std::fmt;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use iceoryx2::config::Config;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::*;
use iceoryx2::service::builder::publish_subscribe::{
    PublishSubscribeOpenError, PublishSubscribeOpenOrCreateError,
};
use iceoryx2::service::port_factory::publish_subscribe::PortFactory as PubSubFactory;

use crate::wire::{Command, ControllerStatus, ParameterTable, PlantState, PlantStatus, ReferenceProfile};

/// The service type of every port: inter-process, shared memory.
pub type Ipc = ipc::Service;

/// Name of the plant's state service.
pub const PLANT_STATE: &str = "gtm/plant/state";
/// Name of the command service.
pub const COMMAND: &str = "gtm/controller/command";
/// Name of the plant's status service.
pub const PLANT_STATUS: &str = "gtm/plant/status";
/// Name of the controllers' status service.
pub const CONTROLLER_STATUS: &str = "gtm/controller/status";
/// Name of the reference service.
pub const REFERENCE: &str = "gtm/reference";
/// Name of the live parameters' service.
pub const PARAMETERS: &str = "gtm/parameters";

/// Nodes a service admits (plant, controllers during a swap, bridge, tools, tests).
const MAX_NODES: usize = 16;

/// An IPC failure, naming the service and what went wrong.
#[derive(Debug)]
pub struct IpcError {
    /// Service or port concerned.
    pub what: String,
    /// Reason.
    pub reason: String,
}

impl fmt::Display for IpcError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "iceoryx2 {}: {}", self.what, self.reason)
    }
}

impl std::error::Error for IpcError {}

fn ipc_error(what: impl Into<String>, reason: impl fmt::Debug) -> IpcError {
    IpcError { what: what.into(), reason: format!("{reason:?}") }
}

/// The iceoryx2 configuration for a domain: the global default with `prefix` for every file
/// it creates, so that runs (and tests) with different prefixes never see each other.
pub fn domain_config(prefix: &str) -> Result<Config, IpcError> {
    let valid = !prefix.is_empty()
        && prefix.len() <= 32
        && prefix.bytes().all(|b| b.is_ascii_alphanumeric() || b == b'_' || b == b'-');
    if !valid {
        return Err(IpcError {
            what: "prefix".into(),
            reason: format!("'{prefix}' must be 1 to 32 characters from [A-Za-z0-9_-]"),
        });
    }
    let mut config = Config::global_config().clone();
    config.global.prefix = FileName::new(format!("{prefix}_").as_bytes())
        .map_err(|e| ipc_error(format!("prefix '{prefix}'"), e))?;
    Ok(config)
}

/// Creates this process's node in the domain `prefix`. Dead nodes of crashed runs in the same
/// domain are cleaned up by iceoryx2 on node creation and on service open.
pub fn node(prefix: &str, name: &str) -> Result<Node<Ipc>, IpcError> {
    let config = domain_config(prefix)?;
    let node_name = NodeName::new(name).map_err(|e| ipc_error(format!("node name '{name}'"), e))?;
    NodeBuilder::new()
        .name(&node_name)
        .config(&config)
        .create::<Ipc>()
        .map_err(|e| ipc_error(format!("node '{name}' in domain '{prefix}'"), e))
}

/// Removes the resources of the dead nodes (crashed processes) of domain `prefix`; returns how
/// many were removed. iceoryx2 also does this on node creation; calling it first lets a
/// process say what it cleaned.
pub fn remove_dead_nodes(prefix: &str) -> Result<usize, IpcError> {
    let config = domain_config(prefix)?;
    let mut removed = 0;
    Node::<Ipc>::list(&config, |state| {
        if let NodeState::Dead(view) = state {
            if view.try_remove_stale_resources().is_ok() {
                removed += 1;
            }
        }
        CallbackProgression::Continue
    })
    .map_err(|e| ipc_error(format!("node list of domain '{prefix}'"), e))?;
    Ok(removed)
}

/// Removes what is left of domain `prefix` once its processes are gone: the resources of its
/// dead nodes (processes that were killed), then, when no node of the domain remains, the
/// per-domain management segment iceoryx2 keeps in /dev/shm (persistent by design, so that a
/// domain's processes can come and go). Returns whether the domain is gone. Call it only for
/// a domain of one's own, when none of its processes can start again.
pub fn remove_domain(prefix: &str) -> Result<bool, IpcError> {
    remove_dead_nodes(prefix)?;
    let config = domain_config(prefix)?;
    let mut nodes = 0;
    Node::<Ipc>::list(&config, |_| {
        nodes += 1;
        CallbackProgression::Continue
    })
    .map_err(|e| ipc_error(format!("node list of domain '{prefix}'"), e))?;
    if nodes > 0 {
        return Ok(false);
    }
    // SAFETY: no node of the domain remains, and its owner starts none again (see above).
    unsafe { iceoryx2::testing::remove_global_mgmt_segment::<Ipc>(&config) }
        .map_err(|e| ipc_error(format!("management segment of domain '{prefix}'"), e))?;
    Ok(true)
}

/// Whether SIGINT or SIGTERM was received since the process's first node was created (read
/// from iceoryx2's handler, which every node installs; latched, since reading resets it).
pub fn termination_requested() -> bool {
    static REQUESTED: AtomicBool = AtomicBool::new(false);
    if iceoryx2_bb_posix::signal::SignalHandler::termination_requested() {
        REQUESTED.store(true, Ordering::Relaxed);
    }
    REQUESTED.load(Ordering::Relaxed)
}

fn service_name(name: &str) -> Result<ServiceName, IpcError> {
    ServiceName::new(name).map_err(|e| ipc_error(format!("service name '{name}'"), e))
}

/// The error of a payload type that does not match the running service's: what a process
/// gets at connect, and what the Zenoh gateway reports of a peer built from another schema.
pub fn incompatible_schema(name: &str, payload: &str) -> IpcError {
    IpcError {
        what: format!("service '{name}'"),
        reason: format!(
            "incompatible schema: the running service carries a different payload type than \
             this process's {payload} (processes built from different schema versions cannot \
             talk; rebuild them from one checkout)"
        ),
    }
}

/// Maps an open failure to an error that says what a mismatch means.
fn open_error<T: ZeroCopySend>(name: &str, e: PublishSubscribeOpenOrCreateError) -> IpcError {
    // SAFETY: `type_name` only returns the static name the derive wrote.
    let payload = unsafe { <T as ZeroCopySend>::type_name() };
    match e {
        PublishSubscribeOpenOrCreateError::PublishSubscribeOpenError(
            PublishSubscribeOpenError::IncompatibleTypes,
        ) => incompatible_schema(name, payload),
        other => ipc_error(format!("service '{name}' ({payload})"), other),
    }
}

struct Qos {
    history: usize,
    buffer: usize,
    publishers: usize,
    subscribers: usize,
}

fn pubsub<T: fmt::Debug + ZeroCopySend>(
    node: &Node<Ipc>,
    name: &str,
    qos: Qos,
) -> Result<PubSubFactory<Ipc, T, ()>, IpcError> {
    node.service_builder(&service_name(name)?)
        .publish_subscribe::<T>()
        .history_size(qos.history)
        .subscriber_max_buffer_size(qos.buffer)
        .subscriber_max_borrowed_samples(2)
        .max_publishers(qos.publishers)
        .max_subscribers(qos.subscribers)
        .max_nodes(MAX_NODES)
        .enable_safe_overflow(true)
        .open_or_create()
        .map_err(|e| open_error::<T>(name, e))
}

/// `gtm/plant/state`.
pub fn plant_state(node: &Node<Ipc>) -> Result<PubSubFactory<Ipc, PlantState, ()>, IpcError> {
    pubsub(node, PLANT_STATE, Qos { history: 1, buffer: 32, publishers: 1, subscribers: 8 })
}

/// `gtm/controller/command`.
pub fn command(node: &Node<Ipc>) -> Result<PubSubFactory<Ipc, Command, ()>, IpcError> {
    pubsub(node, COMMAND, Qos { history: 0, buffer: 8, publishers: 8, subscribers: 4 })
}

/// `gtm/plant/status`.
pub fn plant_status(node: &Node<Ipc>) -> Result<PubSubFactory<Ipc, PlantStatus, ()>, IpcError> {
    pubsub(node, PLANT_STATUS, Qos { history: 1, buffer: 2, publishers: 1, subscribers: 8 })
}

/// `gtm/controller/status`.
pub fn controller_status(node: &Node<Ipc>) -> Result<PubSubFactory<Ipc, ControllerStatus, ()>, IpcError> {
    pubsub(node, CONTROLLER_STATUS, Qos { history: 1, buffer: 4, publishers: 8, subscribers: 8 })
}

/// `gtm/reference`.
pub fn reference(node: &Node<Ipc>) -> Result<PubSubFactory<Ipc, ReferenceProfile, ()>, IpcError> {
    pubsub(node, REFERENCE, Qos { history: 1, buffer: 4, publishers: 4, subscribers: 8 })
}

/// `gtm/parameters`.
pub fn parameters(node: &Node<Ipc>) -> Result<PubSubFactory<Ipc, ParameterTable, ()>, IpcError> {
    pubsub(node, PARAMETERS, Qos { history: 1, buffer: 4, publishers: 4, subscribers: 8 })
}

/// The event service paired with data service `name`.
fn event(
    node: &Node<Ipc>,
    name: &str,
) -> Result<iceoryx2::service::port_factory::event::PortFactory<Ipc>, IpcError> {
    node.service_builder(&service_name(name)?)
        .event()
        .max_notifiers(8)
        .max_listeners(8)
        .max_nodes(MAX_NODES)
        .open_or_create()
        .map_err(|e| ipc_error(format!("event service '{name}'"), e))
}

/// A publisher that wakes its subscribers: the data port and the paired event's notifier.
pub struct Sender<T: fmt::Debug + ZeroCopySend + 'static> {
    what: &'static str,
    publisher: Publisher<Ipc, T, ()>,
    notifier: Option<Notifier<Ipc>>,
}

impl<T: fmt::Debug + ZeroCopySend + Copy + 'static> Sender<T> {
    /// Sends a copy of `value` and, for a waking sender, notifies the listeners.
    /// Returns the number of subscribers reached.
    pub fn send(&self, value: &T) -> Result<usize, IpcError> {
        let sample = self.publisher.loan_uninit().map_err(|e| ipc_error(format!("{} loan", self.what), e))?;
        let reached =
            sample.write_payload(*value).send().map_err(|e| ipc_error(format!("{} send", self.what), e))?;
        if let Some(n) = &self.notifier {
            n.notify().map_err(|e| ipc_error(format!("{} notify", self.what), e))?;
        }
        Ok(reached)
    }

    /// The publisher's id, by which a receiver in the same domain recognizes its samples
    /// ([`Receiver::try_receive_from`]).
    pub fn id(&self) -> iceoryx2::identifiers::UniquePublisherId {
        self.publisher.id()
    }

    /// Wakes the listeners again without sending (for subscribers that connected late and got
    /// the last sample from the history).
    pub fn notify(&self) -> Result<(), IpcError> {
        if let Some(n) = &self.notifier {
            n.notify().map_err(|e| ipc_error(format!("{} notify", self.what), e))?;
        }
        Ok(())
    }

    /// Refreshes the connections so that subscribers that appeared since the last send are
    /// reached (and get the history) without waiting for the next send.
    pub fn refresh(&self) {
        let _ = self.publisher.update_connections();
        if let Some(n) = &self.notifier {
            let _ = n.update_connections();
        }
    }
}

/// A subscriber with the paired event's listener for waking.
pub struct Receiver<T: fmt::Debug + ZeroCopySend + 'static> {
    what: &'static str,
    subscriber: Subscriber<Ipc, T, ()>,
    listener: Option<Listener<Ipc>>,
}

impl<T: fmt::Debug + ZeroCopySend + Copy + 'static> Receiver<T> {
    /// The next queued sample, if any (copied out of shared memory).
    pub fn try_receive(&self) -> Result<Option<T>, IpcError> {
        match self.subscriber.receive() {
            Ok(Some(sample)) => Ok(Some(*sample.payload())),
            Ok(None) => Ok(None),
            Err(e) => Err(ipc_error(format!("{} receive", self.what), e)),
        }
    }

    /// The next queued sample with the id of the publisher that sent it.
    pub fn try_receive_from(
        &self,
    ) -> Result<Option<(T, iceoryx2::identifiers::UniquePublisherId)>, IpcError> {
        match self.subscriber.receive() {
            Ok(Some(sample)) => Ok(Some((*sample.payload(), sample.header().publisher_id()))),
            Ok(None) => Ok(None),
            Err(e) => Err(ipc_error(format!("{} receive", self.what), e)),
        }
    }

    /// The paired event's descriptor, for a caller that waits on it beside descriptors of its
    /// own (then [`Self::acknowledge`] before draining); `None` without a listener.
    pub fn wake_descriptor(&self) -> Option<i32> {
        // SAFETY: the descriptor stays owned by the listener; the caller only polls it.
        self.listener.as_ref().map(|l| unsafe { l.file_descriptor().native_handle() })
    }

    /// Consumes the pending notifications. Call it before draining the samples with
    /// [`Self::try_receive`]: a notification that arrives after it stays pending for the next
    /// [`Self::wait`], so no wake-up is lost; without it, notifications for samples taken
    /// without waiting pile up in the event socket until the notifier blocks.
    pub fn acknowledge(&self) -> Result<(), IpcError> {
        if let Some(l) = &self.listener {
            l.try_wait(|_| {}).map_err(|e| ipc_error(format!("{} acknowledge", self.what), e))?;
        }
        Ok(())
    }

    /// Blocks on the paired event until notified or `timeout` passes (no spinning), draining
    /// the pending notifications. Returns whether a notification arrived; a signal (EINTR)
    /// returns `false` early, for the caller to check [`termination_requested`]. Without a
    /// listener, sleeps for `timeout`.
    ///
    /// The wait is `ppoll` on the listener's socket: its timeout has the clock's resolution,
    /// whereas `Listener::timed_wait` sets a socket receive timeout, which Linux rounds up to
    /// whole scheduler ticks (4 ms with HZ = 250) — too coarse for a 1 ms step.
    pub fn wait(&self, timeout: Duration) -> Result<bool, IpcError> {
        let Some(l) = &self.listener else {
            std::thread::sleep(timeout);
            return Ok(false);
        };
        // SAFETY: the descriptor belongs to the listener, which outlives this call; ppoll only
        // reads it.
        let fd = unsafe { l.file_descriptor().native_handle() };
        let mut poll = libc::pollfd { fd, events: libc::POLLIN, revents: 0 };
        let ts = libc::timespec {
            tv_sec: timeout.as_secs().min(i64::MAX as u64) as libc::time_t,
            tv_nsec: timeout.subsec_nanos() as libc::c_long,
        };
        // SAFETY: one valid pollfd, a valid timespec, no signal mask change.
        let ready = unsafe { libc::ppoll(&mut poll, 1, &ts, std::ptr::null()) };
        if ready <= 0 {
            return Ok(false);
        }
        let mut woke = false;
        l.try_wait(|_| woke = true).map_err(|e| ipc_error(format!("{} wait", self.what), e))?;
        Ok(woke)
    }

    /// Refreshes the connections to publishers that appeared since.
    pub fn refresh(&self) {
        let _ = self.subscriber.update_connections();
    }
}

fn sender<T: fmt::Debug + ZeroCopySend + 'static>(
    node: &Node<Ipc>,
    what: &'static str,
    factory: PubSubFactory<Ipc, T, ()>,
    wake: bool,
) -> Result<Sender<T>, IpcError> {
    let publisher = factory
        .publisher_builder()
        .max_loaned_samples(2)
        .create()
        .map_err(|e| ipc_error(format!("{what} publisher"), e))?;
    let notifier = if wake {
        let e = event(node, what)?;
        Some(e.notifier_builder().create().map_err(|e| ipc_error(format!("{what} notifier"), e))?)
    } else {
        None
    };
    Ok(Sender { what, publisher, notifier })
}

fn receiver<T: fmt::Debug + ZeroCopySend + 'static>(
    node: &Node<Ipc>,
    what: &'static str,
    factory: PubSubFactory<Ipc, T, ()>,
    history: usize,
    wake: bool,
) -> Result<Receiver<T>, IpcError> {
    let mut builder = factory.subscriber_builder();
    if history > 0 {
        builder = builder.history_request(history);
    }
    let subscriber = builder.create().map_err(|e| ipc_error(format!("{what} subscriber"), e))?;
    let listener = if wake {
        let e = event(node, what)?;
        Some(e.listener_builder().create().map_err(|e| ipc_error(format!("{what} listener"), e))?)
    } else {
        None
    };
    Ok(Receiver { what, subscriber, listener })
}

/// Publishes the plant's state and wakes the controllers.
pub fn plant_state_sender(node: &Node<Ipc>) -> Result<Sender<PlantState>, IpcError> {
    sender(node, PLANT_STATE, plant_state(node)?, true)
}

/// Receives the plant's state; `wake` to be woken by each new state.
pub fn plant_state_receiver(node: &Node<Ipc>, wake: bool) -> Result<Receiver<PlantState>, IpcError> {
    receiver(node, PLANT_STATE, plant_state(node)?, 1, wake)
}

/// Publishes commands and wakes the plant.
pub fn command_sender(node: &Node<Ipc>) -> Result<Sender<Command>, IpcError> {
    sender(node, COMMAND, command(node)?, true)
}

/// Receives commands; `wake` to be woken by each.
pub fn command_receiver(node: &Node<Ipc>, wake: bool) -> Result<Receiver<Command>, IpcError> {
    receiver(node, COMMAND, command(node)?, 0, wake)
}

/// Publishes the plant's status.
pub fn plant_status_sender(node: &Node<Ipc>) -> Result<Sender<PlantStatus>, IpcError> {
    sender(node, PLANT_STATUS, plant_status(node)?, false)
}

/// Receives the plant's status (the latest one on connect).
pub fn plant_status_receiver(node: &Node<Ipc>) -> Result<Receiver<PlantStatus>, IpcError> {
    receiver(node, PLANT_STATUS, plant_status(node)?, 1, false)
}

/// Publishes a controller's status.
pub fn controller_status_sender(node: &Node<Ipc>) -> Result<Sender<ControllerStatus>, IpcError> {
    sender(node, CONTROLLER_STATUS, controller_status(node)?, false)
}

/// Receives the controllers' status.
pub fn controller_status_receiver(node: &Node<Ipc>) -> Result<Receiver<ControllerStatus>, IpcError> {
    receiver(node, CONTROLLER_STATUS, controller_status(node)?, 1, false)
}

/// Publishes reference profiles.
pub fn reference_sender(node: &Node<Ipc>) -> Result<Sender<ReferenceProfile>, IpcError> {
    sender(node, REFERENCE, reference(node)?, false)
}

/// Publishes the parameter table.
pub fn parameters_sender(node: &Node<Ipc>) -> Result<Sender<ParameterTable>, IpcError> {
    sender(node, PARAMETERS, parameters(node)?, false)
}

/// Receives the parameter table (the one in force on connect).
pub fn parameters_receiver(node: &Node<Ipc>) -> Result<Receiver<ParameterTable>, IpcError> {
    receiver(node, PARAMETERS, parameters(node)?, 1, false)
}

/// Takes every parameter table waiting on `receiver`: the newest that passes its check, and
/// how many failed it (to be counted; they are dropped).
pub fn newest_parameters(
    receiver: &Receiver<ParameterTable>,
) -> Result<(Option<ParameterTable>, u64), IpcError> {
    let (mut newest, mut refused) = (None::<ParameterTable>, 0);
    while let Some(table) = receiver.try_receive()? {
        match table.check() {
            Ok(()) if newest.is_none_or(|n| table.header.sequence >= n.header.sequence) => {
                newest = Some(table)
            }
            Ok(()) => {}
            Err(_) => refused += 1,
        }
    }
    Ok((newest, refused))
}

/// Receives reference profiles (the one in force on connect).
pub fn reference_receiver(node: &Node<Ipc>) -> Result<Receiver<ReferenceProfile>, IpcError> {
    receiver(node, REFERENCE, reference(node)?, 1, false)
}
