//! Round-trip latency of the co-simulation's hop, state → command → back, between two real
//! processes on one machine, paced at 1 kHz with each side idle between samples as in a
//! real-time flight, for three transports carrying the same bytes:
//!
//! 1. **iceoryx2, deadline-aware** (what `gtm-plant` and `gtm-controller` do in real time,
//!    docs/runtime.md §3): the sender wakes 200 µs before each deadline on an absolute timer
//!    and polls to it, sends, then polls for the answer for up to 300 µs before waiting on the
//!    event; the echo waits on the event until 200 µs before the next state is due (the last
//!    one's deadline plus the period, carried by the state) and polls from then on. The two
//!    sides run on a core each, as the flight's plant and controller do
//!    ([`schemas::timing::Placement`]).
//! 2. **iceoryx2, events only**: both sides sleep (the sender to each deadline) and block on
//!    the paired event listener ([`schemas::services::Receiver::wait`]); nobody polls.
//! 3. **iceoryx2 through a pair of Zenoh gateways** (docs/runtime.md §12): the sender in one
//!    iceoryx2 domain, the echo in another, `gtm-gateway --side plant` and `--side remote`
//!    between them as Zenoh peers over TCP on 127.0.0.1; both sides wait on events only, as in
//!    2. The gateways' CPU is printed below the table, as a share of a core each.
//! 4. **UDP loopback** (`127.0.0.1`, blocking `recv`, the sender sleeping to each deadline):
//!    the raw bytes of the same `#[repr(C)]` structs, as the baseline.
//!
//! One way goes a [`PlantState`] (2784 B), the way back a [`Command`] (80 B), exactly what the
//! plant and a controller exchange every step. The bench binary re-executes itself as the echo
//! peer (environment variable `LATENCY_BENCH_ECHO=<transport>:<prefix>`), waits for the peer's
//! `READY` line, then sends one state per millisecond on absolute deadlines (CLOCK_MONOTONIC,
//! `next += 1 ms`). A round trip is timed from just before the send
//! to the receipt of the command answering that state's sequence number (CLOCK_MONOTONIC, ns).
//! The first 200 round trips are discarded as warm-up; the next N are recorded in an HDR
//! histogram. A round trip without an answer within 2 s counts as lost (five in a row, or the
//! peer exiting, fail the transport). A transport that has not finished after 18 s (a loaded
//! machine) stops early and reports what it recorded. Every transport runs in its own iceoryx2
//! domain prefix (removed afterwards), and every peer is stopped and reaped.
//!
//! The table gives p50, p99 and p99.9 in µs and, per quantile, UDP's value divided by the
//! transport's (> 1: faster than UDP), and the CPU time both processes spent per round trip
//! (polling included: the price of the deadline-aware waiting). The maximum is printed for
//! information only: on a shared 2-core machine it measures the scheduler, not the transport.
//! The last column is the hypervisor's steal time during the transport's run, as a share of
//! the machine's CPU time: on a virtual machine whose host is busy, the polling transport's
//! tails grow with it (a run with 3–15 % steal gave p99 1–3.6 ms for the deadline-aware
//! transport against 27–44 µs in runs without), and no waiting strategy inside the machine
//! removes them.
//!
//! Run: `cargo bench -p system-tests --bench latency`; `LATENCY_BENCH_SAMPLES=<N>` sets the
//! number of recorded round trips per transport (default 5000, ≈ 5 s each).
//!
//! Exit status non-zero when a transport cannot be set up (peer not starting, port not created)
//! or its peer stops answering; the message names the transport.

use std::io::{BufRead, BufReader, ErrorKind, Write};
use std::net::UdpSocket;
use std::process::{Child, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use hdrhistogram::Histogram;
use iceoryx2::prelude::Node;
use schemas::monotonic_ns;
use schemas::services::{self, Ipc, Receiver, Sender};
use schemas::wire::{plant_flags, Command, PlantState, SampleHeader};

/// Selects the echo role and its transport and domain in the re-executed bench binary.
const ECHO_ENV: &str = "LATENCY_BENCH_ECHO";
/// Number of recorded round trips per transport.
const SAMPLES_ENV: &str = "LATENCY_BENCH_SAMPLES";
const DEFAULT_SAMPLES: usize = 5000;
/// Round trips discarded before recording.
const WARMUP: usize = 200;
/// Pacing period (1 kHz).
const PERIOD: Duration = Duration::from_millis(1);
/// Deadline-aware waiting: both sides wake this long before a sample is due and poll (the
/// defaults of the plant's `publish_lead_s` and the controller's `state_lead_s`).
const LEAD: Duration = Duration::from_micros(200);
/// Deadline-aware waiting: the poll after a sample was due (the plant's `command_poll_s`, the
/// controller's `state_poll_s`), then the event.
const POLL_WINDOW: Duration = Duration::from_micros(300);
/// An answer later than this is a lost sample.
const ROUND_TRIP_TIMEOUT: Duration = Duration::from_secs(2);
/// Lost samples in a row after which a transport is given up.
const MAX_LOST_IN_A_ROW: u32 = 5;
/// Time a peer has to print `READY`.
const READY_TIMEOUT: Duration = Duration::from_secs(10);
/// Time the first round trip may take (connections being established).
const CONNECT_TIMEOUT: Duration = Duration::from_secs(5);
/// Time a peer has to exit after the stop message before it is killed.
const STOP_TIMEOUT: Duration = Duration::from_secs(2);
/// Measuring time per transport after which it stops early (keeps a loaded machine's run short).
const TRANSPORT_BUDGET: Duration = Duration::from_secs(18);
/// An echo peer that hears nothing for this long assumes its parent is gone.
const ECHO_IDLE_TIMEOUT: Duration = Duration::from_secs(10);

type BenchResult<T> = Result<T, String>;

#[derive(Clone, Copy, PartialEq, Eq)]
enum Transport {
    IceDeadline,
    IceEvent,
    IceGateway,
    Udp,
}

impl Transport {
    const ALL: [Transport; 4] =
        [Transport::IceDeadline, Transport::IceEvent, Transport::IceGateway, Transport::Udp];

    fn name(self) -> &'static str {
        match self {
            Transport::IceDeadline => "iceoryx2 deadline-aware",
            Transport::IceEvent => "iceoryx2 events only",
            Transport::IceGateway => "iceoryx2 via 2 gateways",
            Transport::Udp => "UDP loopback",
        }
    }

    fn key(self) -> &'static str {
        match self {
            Transport::IceDeadline => "ice-deadline",
            Transport::IceEvent => "ice-event",
            Transport::IceGateway => "ice-gateway",
            Transport::Udp => "udp",
        }
    }

    fn from_key(key: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|t| t.key() == key)
    }
}

fn main() {
    // Every side of every transport is timed as the real-time processes are (1 µs timer slack,
    // a short scheduler slice), so that the transports differ only in how they wait.
    if let Err(e) = schemas::timing::prefer_low_latency() {
        eprintln!("latency bench: {e}");
    }
    let code = match std::env::var(ECHO_ENV) {
        Ok(role) => echo_main(&role),
        Err(_) => bench_main(),
    };
    std::process::exit(code);
}

// ---------------------------------------------------------------------------------------------
// Bytes on the wire (UDP)

/// Types whose every byte is initialised (no padding) and for which every bit pattern is a
/// valid value: the wire structs, made only of `u64`, `u32` and `f64` with explicit layout.
///
/// # Safety
/// Implement only for `#[repr(C)]` types without padding whose fields are all plain integers or
/// floats (or arrays of them).
unsafe trait Plain: Copy {}

// SAFETY: both are `#[repr(C)]`, padding-free (asserted in `schemas::wire`), integers and floats only.
unsafe impl Plain for PlantState {}
// SAFETY: as above.
unsafe impl Plain for Command {}

fn as_bytes<T: Plain>(value: &T) -> &[u8] {
    // SAFETY: `T: Plain` has no padding, so all `size_of::<T>()` bytes behind `value` are
    // initialised; the slice borrows `value`.
    unsafe { std::slice::from_raw_parts(value as *const T as *const u8, size_of::<T>()) }
}

fn from_bytes<T: Plain>(bytes: &[u8]) -> Option<T> {
    // SAFETY: the length is checked; any bit pattern is a valid `T: Plain`; unaligned read.
    (bytes.len() == size_of::<T>()).then(|| unsafe { std::ptr::read_unaligned(bytes.as_ptr() as *const T) })
}

// ---------------------------------------------------------------------------------------------
// Echo peer (child process)

fn echo_main(role: &str) -> i32 {
    let (key, prefix) = role.split_once(':').unwrap_or((role, ""));
    let result = match Transport::from_key(key) {
        Some(Transport::IceDeadline) => echo_ice(prefix, true),
        Some(Transport::IceEvent | Transport::IceGateway) => echo_ice(prefix, false),
        Some(Transport::Udp) => echo_udp(),
        None => Err(format!("unknown transport '{key}' in {ECHO_ENV}")),
    };
    match result {
        Ok(()) => 0,
        Err(e) => {
            eprintln!("latency bench echo ({key}): {e}");
            1
        }
    }
}

/// Tells the parent that the ports exist.
fn announce_ready(detail: &str) -> BenchResult<()> {
    let mut out = std::io::stdout().lock();
    writeln!(out, "READY {detail}").and_then(|_| out.flush()).map_err(|e| format!("stdout: {e}"))
}

/// Whether an echo peer should keep going: its parent is alive and still sending.
struct Liveness {
    parent: libc::pid_t,
    last_seen: Instant,
}

impl Liveness {
    fn new() -> Self {
        // SAFETY: getppid has no preconditions.
        Self { parent: unsafe { libc::getppid() }, last_seen: Instant::now() }
    }

    fn seen(&mut self) {
        self.last_seen = Instant::now();
    }

    fn check(&self) -> BenchResult<()> {
        // SAFETY: getppid has no preconditions.
        if unsafe { libc::getppid() } != self.parent {
            return Err("parent exited".into());
        }
        if self.last_seen.elapsed() > ECHO_IDLE_TIMEOUT {
            return Err(format!("nothing received for {ECHO_IDLE_TIMEOUT:?}"));
        }
        Ok(())
    }
}

fn is_stop(state: &PlantState) -> bool {
    state.flags & plant_flags::FINISHED != 0
}

/// The command answering `state`, as a controller would send it.
fn answer(state: &PlantState, sequence: u64) -> Command {
    let now = monotonic_ns();
    Command {
        header: SampleHeader { sequence, sent_ns: now, sim_time_s: state.header.sim_time_s },
        answers_state: state.header.sequence,
        state_received_ns: now,
        controller_id: 1,
        epoch: state.authority_epoch,
        controls: state.applied_controls,
    }
}

/// The controller's side over iceoryx2. With `anticipate`, as `gtm-controller` waits in real
/// time: on the state event until [`LEAD`] before the next state is due (the last one's
/// deadline plus the period, both carried by the state), then spinning on the queue
/// until it comes or [`POLL_WINDOW`] past the due time, then on the event. Without, on the
/// event only.
fn echo_ice(prefix: &str, anticipate: bool) -> BenchResult<()> {
    if anticipate {
        schemas::timing::pin_to_cores(&[schemas::timing::Placement::on_this_machine().controller])?;
    }
    let err = |e: services::IpcError| e.to_string();
    let node = services::node(prefix, "latency-echo").map_err(err)?;
    let rx = services::plant_state_receiver(&node, true).map_err(err)?;
    let tx = services::command_sender(&node).map_err(err)?;
    announce_ready("")?;
    let mut live = Liveness::new();
    let mut answered = 0u64;
    let mut window: Option<(u64, u64)> = None;
    let mut poller = schemas::timing::Poller::spinning();
    let mut polling = false;
    loop {
        if let Some(state) = rx.try_receive().map_err(err)? {
            if is_stop(&state) {
                return Ok(());
            }
            answered += 1;
            tx.send(&answer(&state, answered)).map_err(err)?;
            // Off the critical path: the notifications of the states taken while polling.
            rx.acknowledge().map_err(err)?;
            live.seen();
            let due = state.deadline_ns + state.period_ns;
            window = (anticipate && state.period_ns > 0)
                .then(|| (due - LEAD.as_nanos() as u64, due + POLL_WINDOW.as_nanos() as u64));
            polling = false;
            continue;
        }
        let now = monotonic_ns();
        match window {
            Some((wake, end)) if (wake..end).contains(&now) && poller.may_poll() => {
                if !polling {
                    poller.start();
                    polling = true;
                }
                poller.pause();
                continue;
            }
            Some((wake, _)) if now < wake => {
                rx.wait(Duration::from_nanos(wake - now)).map_err(err)?;
                continue;
            }
            _ => {
                if rx.wait(Duration::from_millis(100)).map_err(err)? {
                    continue;
                }
            }
        }
        if services::termination_requested() {
            return Err("interrupted".into());
        }
        live.check()?;
    }
}

fn echo_udp() -> BenchResult<()> {
    let socket = UdpSocket::bind("127.0.0.1:0").map_err(|e| format!("bind: {e}"))?;
    socket.set_read_timeout(Some(Duration::from_millis(200))).map_err(|e| format!("timeout: {e}"))?;
    let port = socket.local_addr().map_err(|e| format!("local address: {e}"))?.port();
    announce_ready(&port.to_string())?;
    let mut live = Liveness::new();
    let mut answered = 0u64;
    let mut buf = vec![0u8; size_of::<PlantState>() + 64];
    loop {
        match socket.recv_from(&mut buf) {
            Ok((n, from)) => {
                let Some(state) = from_bytes::<PlantState>(&buf[..n]) else { continue };
                if is_stop(&state) {
                    return Ok(());
                }
                answered += 1;
                socket
                    .send_to(as_bytes(&answer(&state, answered)), from)
                    .map_err(|e| format!("send: {e}"))?;
                live.seen();
            }
            Err(e) if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut) => live.check()?,
            Err(e) => return Err(format!("receive: {e}")),
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Echo peer handle (parent side)

/// A running echo peer; killed (if still running) and reaped when dropped.
struct Peer {
    child: Option<Child>,
}

impl Peer {
    /// Starts the echo for `transport` in domain `prefix` and returns it with the detail of its
    /// `READY` line (the UDP port) once it has its ports.
    fn spawn(transport: Transport, prefix: &str) -> BenchResult<(Peer, String)> {
        let exe = std::env::current_exe().map_err(|e| format!("own executable: {e}"))?;
        let mut child = std::process::Command::new(exe)
            .env(ECHO_ENV, format!("{}:{prefix}", transport.key()))
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .map_err(|e| format!("cannot start the echo peer: {e}"))?;
        let stdout = child.stdout.take().ok_or("echo peer has no stdout")?;
        let mut peer = Peer { child: Some(child) };
        let (tx, rx) = mpsc::channel();
        std::thread::spawn(move || {
            let mut line = String::new();
            let _ = BufReader::new(stdout).read_line(&mut line);
            let _ = tx.send(line);
        });
        match rx.recv_timeout(READY_TIMEOUT) {
            Ok(line) if line.starts_with("READY") => Ok((peer, line["READY".len()..].trim().to_string())),
            Ok(_) => Err(format!("echo peer exited before it was ready ({})", peer.reap())),
            Err(_) => Err(format!("echo peer not ready within {READY_TIMEOUT:?} ({})", peer.reap())),
        }
    }

    /// An error if the peer has exited.
    fn check_alive(&mut self) -> BenchResult<()> {
        match self.child.as_mut().map(Child::try_wait) {
            Some(Ok(Some(status))) => Err(format!("echo peer exited ({status})")),
            _ => Ok(()),
        }
    }

    /// Waits up to [`STOP_TIMEOUT`] for the peer to exit, then kills it; reaps it either way.
    fn stop(mut self) -> BenchResult<()> {
        let end = Instant::now() + STOP_TIMEOUT;
        while Instant::now() < end {
            if let Some(Ok(Some(status))) = self.child.as_mut().map(Child::try_wait) {
                self.child = None;
                return if status.success() { Ok(()) } else { Err(format!("echo peer failed ({status})")) };
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        Err(format!("echo peer ignored the stop message and was killed ({})", self.reap()))
    }

    /// Kills (if needed) and reaps the peer; describes how it ended.
    fn reap(&mut self) -> String {
        let Some(mut child) = self.child.take() else { return "already reaped".into() };
        if let Ok(Some(status)) = child.try_wait() {
            return status.to_string();
        }
        let _ = child.kill();
        match child.wait() {
            Ok(status) => format!("killed, {status}"),
            Err(e) => format!("wait failed: {e}"),
        }
    }
}

impl Drop for Peer {
    fn drop(&mut self) {
        self.reap();
    }
}

// ---------------------------------------------------------------------------------------------
// Measuring side

/// One side of a round trip: sends a state, waits for the command answering it.
trait Link {
    fn send(&mut self, state: &PlantState) -> BenchResult<()>;
    /// The command answering state `sequence`, or `None` after about `timeout`.
    fn await_answer(&mut self, sequence: u64, timeout: Duration) -> BenchResult<Option<Command>>;
}

struct IceLink {
    tx: Sender<PlantState>,
    rx: Receiver<Command>,
    /// Poll for the answer this long before waiting on the event (the plant's command poll).
    poll: Duration,
    poller: schemas::timing::Poller,
    _node: Node<Ipc>,
}

impl IceLink {
    fn open(prefix: &str, poll: Duration) -> BenchResult<Self> {
        let err = |e: services::IpcError| e.to_string();
        let node = services::node(prefix, "latency-bench").map_err(err)?;
        let tx = services::plant_state_sender(&node).map_err(err)?;
        let rx = services::command_receiver(&node, true).map_err(err)?;
        Ok(Self { tx, rx, poll, poller: schemas::timing::Poller::spinning(), _node: node })
    }
}

impl Link for IceLink {
    fn send(&mut self, state: &PlantState) -> BenchResult<()> {
        self.tx.send(state).map(|_| ()).map_err(|e| e.to_string())
    }

    fn await_answer(&mut self, sequence: u64, timeout: Duration) -> BenchResult<Option<Command>> {
        let start = Instant::now();
        let (deadline, poll_end) = (start + timeout, start + self.poll);
        self.poller.start();
        loop {
            while let Some(command) = self.rx.try_receive().map_err(|e| e.to_string())? {
                if command.answers_state == sequence {
                    return Ok(Some(command));
                }
            }
            let now = Instant::now();
            if now >= deadline {
                return Ok(None);
            }
            if now < poll_end && self.poller.may_poll() {
                self.poller.pause();
            } else {
                // Before blocking: the notifications of what was taken while polling.
                self.rx.acknowledge().map_err(|e| e.to_string())?;
                if let Some(command) = self.rx.try_receive().map_err(|e| e.to_string())? {
                    if command.answers_state == sequence {
                        return Ok(Some(command));
                    }
                }
                self.rx.wait(deadline - now).map_err(|e| e.to_string())?;
            }
        }
    }
}

struct UdpLink {
    socket: UdpSocket,
    timeout: Duration,
    buf: Vec<u8>,
}

impl UdpLink {
    fn open() -> BenchResult<Self> {
        let socket = UdpSocket::bind("127.0.0.1:0").map_err(|e| format!("bind: {e}"))?;
        Ok(Self { socket, timeout: Duration::ZERO, buf: vec![0u8; size_of::<Command>() + 64] })
    }

    fn connect(&mut self, port: &str) -> BenchResult<()> {
        let port: u16 = port.parse().map_err(|_| format!("echo peer announced no port ('{port}')"))?;
        self.socket.connect(("127.0.0.1", port)).map_err(|e| format!("connect to port {port}: {e}"))
    }

    /// Sets the receive timeout (one system call, only when it changes).
    fn set_timeout(&mut self, timeout: Duration) -> BenchResult<()> {
        if timeout != self.timeout {
            self.socket.set_read_timeout(Some(timeout)).map_err(|e| format!("receive timeout: {e}"))?;
            self.timeout = timeout;
        }
        Ok(())
    }
}

impl Link for UdpLink {
    fn send(&mut self, state: &PlantState) -> BenchResult<()> {
        self.socket.send(as_bytes(state)).map(|_| ()).map_err(|e| format!("send: {e}"))
    }

    fn await_answer(&mut self, sequence: u64, timeout: Duration) -> BenchResult<Option<Command>> {
        self.set_timeout(timeout)?;
        let start = Instant::now();
        while start.elapsed() < timeout {
            match self.socket.recv(&mut self.buf) {
                Ok(n) => match from_bytes::<Command>(&self.buf[..n]) {
                    Some(command) if command.answers_state == sequence => return Ok(Some(command)),
                    _ => continue,
                },
                Err(e) if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut) => return Ok(None),
                Err(e) => return Err(format!("receive: {e}")),
            }
        }
        Ok(None)
    }
}

/// Absolute-deadline pacing (CLOCK_MONOTONIC): sleeps until the next period boundary, with a
/// `lead` polling to it as the real-time plant does (0: sleep to it); after a long stall (a
/// lost sample) it restarts from now instead of sending a burst. Returns the deadline, ns.
struct Pacer {
    next_ns: u64,
    lead_ns: u64,
    poller: schemas::timing::Poller,
}

impl Pacer {
    fn new(lead: Duration) -> Self {
        Self {
            next_ns: monotonic_ns(),
            lead_ns: lead.as_nanos() as u64,
            poller: schemas::timing::Poller::spinning(),
        }
    }

    fn wait(&mut self) -> u64 {
        let period = PERIOD.as_nanos() as u64;
        self.next_ns += period;
        let now = monotonic_ns();
        if now > self.next_ns + period {
            self.next_ns = now;
        } else if self.lead_ns > 0 {
            schemas::timing::wait_until_ns(self.next_ns, self.lead_ns, &mut self.poller);
        } else {
            schemas::timing::sleep_until_ns(self.next_ns);
        }
        self.next_ns
    }
}

/// The state every round trip carries (non-zero contents; the sequence is set per send).
fn template_state() -> PlantState {
    let mut s = PlantState { flags: plant_flags::LOCKSTEP, authority_epoch: 1, ..PlantState::default() };
    s.n_elastic = s.elastic.len() as u32;
    for (i, (q, qd)) in s.elastic.iter_mut().zip(s.elastic_rate.iter_mut()).enumerate() {
        *q = i as f64 * 1e-3;
        *qd = -(i as f64) * 1e-2;
    }
    s.applied_controls = [1.0e4, 0.01, -0.02, 0.003];
    s
}

/// One round trip; its duration in ns, or `None` when no answer came within `timeout`.
fn round_trip(
    link: &mut dyn Link,
    state: &mut PlantState,
    sequence: u64,
    timeout: Duration,
) -> BenchResult<Option<u64>> {
    state.header.sequence = sequence;
    let start = monotonic_ns();
    state.header.sent_ns = start;
    link.send(state)?;
    Ok(link.await_answer(sequence, timeout)?.map(|_| monotonic_ns() - start))
}

/// Repeats short round trips until the first answer (connections established); returns the
/// last sequence used.
fn connect(link: &mut dyn Link, state: &mut PlantState) -> BenchResult<u64> {
    let start = Instant::now();
    let mut sequence = 0;
    while start.elapsed() < CONNECT_TIMEOUT {
        sequence += 1;
        if round_trip(link, state, sequence, Duration::from_millis(50))?.is_some() {
            return Ok(sequence);
        }
    }
    Err(format!("no answer from the echo peer within {CONNECT_TIMEOUT:?}"))
}

fn check_interrupt() -> BenchResult<()> {
    if services::termination_requested() {
        return Err("interrupted".into());
    }
    Ok(())
}

/// What one transport measured.
struct Outcome {
    histogram: Histogram<u64>,
    lost: u64,
    elapsed: Duration,
    /// CPU time of both processes per recorded round trip, µs.
    cpu_us: f64,
    /// The share of the machine's CPU time the hypervisor stole during the transport's run.
    steal: Option<f64>,
}

/// CPU time of this process (getrusage, µs resolution) and of the peer (/proc, clock ticks), s.
fn cpu_seconds(peer: &Peer) -> f64 {
    let own = schemas::timing::cpu_usage().process_s;
    own + peer.child.as_ref().map_or(0.0, |c| child_cpu_seconds(c.id()))
}

/// User and system time of process `pid` (/proc, clock ticks), s.
fn child_cpu_seconds(pid: u32) -> f64 {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).unwrap_or_default();
    let fields: Vec<&str> =
        stat.rsplit_once(')').map_or(Vec::new(), |(_, rest)| rest.split_whitespace().collect());
    let tick = |i: usize| fields.get(i).and_then(|f| f.parse::<f64>().ok()).unwrap_or(0.0);
    // SAFETY: sysconf has no preconditions.
    let ticks = unsafe { libc::sysconf(libc::_SC_CLK_TCK) }.max(1) as f64;
    (tick(11) + tick(12)) / ticks
}

/// Warm-up, then `samples` round trips paced with `lead` (0: a plain sleep to each deadline),
/// recorded in ns (fewer if the time budget runs out). Each state carries its deadline and the
/// period, as the real-time plant's do.
fn measure(link: &mut dyn Link, peer: &mut Peer, samples: usize, lead: Duration) -> BenchResult<Outcome> {
    let started = Instant::now();
    let steal_before = schemas::timing::host_steal_s();
    let mut state = template_state();
    let mut sequence = connect(link, &mut state)?;
    let mut histogram =
        Histogram::<u64>::new_with_bounds(1, 60_000_000_000, 3).map_err(|e| format!("histogram: {e}"))?;
    let (mut lost, mut lost_in_a_row) = (0u64, 0u32);
    let mut pacer = Pacer::new(lead);
    state.period_ns = PERIOD.as_nanos() as u64;
    let mut cpu_at_warm = 0.0;
    for i in 0..WARMUP + samples {
        if started.elapsed() > TRANSPORT_BUDGET {
            break;
        }
        if i == WARMUP {
            cpu_at_warm = cpu_seconds(peer);
        }
        state.deadline_ns = pacer.wait();
        check_interrupt()?;
        sequence += 1;
        match round_trip(link, &mut state, sequence, ROUND_TRIP_TIMEOUT)? {
            Some(ns) => {
                lost_in_a_row = 0;
                if i >= WARMUP {
                    histogram.saturating_record(ns);
                }
            }
            None => {
                lost += u64::from(i >= WARMUP);
                lost_in_a_row += 1;
                peer.check_alive()?;
                if lost_in_a_row >= MAX_LOST_IN_A_ROW {
                    return Err(format!("{lost_in_a_row} round trips in a row without an answer"));
                }
            }
        }
    }
    let cpu_us = (cpu_seconds(peer) - cpu_at_warm) * 1e6 / histogram.len().max(1) as f64;
    let elapsed = started.elapsed();
    let steal =
        schemas::timing::steal_share(steal_before, schemas::timing::host_steal_s(), elapsed.as_secs_f64());
    Ok(Outcome { histogram, lost, elapsed, cpu_us, steal })
}

/// Stops the peer (stop message, then reap) and merges its result with the measurement's.
fn finish(link: &mut dyn Link, peer: Peer, measured: BenchResult<Outcome>) -> BenchResult<Outcome> {
    let stop = PlantState { flags: plant_flags::FINISHED, ..PlantState::default() };
    let _ = link.send(&stop);
    let stopped = peer.stop();
    let outcome = measured?;
    stopped?;
    Ok(outcome)
}

fn run_ice(transport: Transport, prefix: &str, samples: usize) -> BenchResult<Outcome> {
    let anticipate = transport == Transport::IceDeadline;
    let mut link = IceLink::open(prefix, if anticipate { POLL_WINDOW } else { Duration::ZERO })?;
    let (mut peer, _) = Peer::spawn(transport, prefix)?;
    // Deadline-aware: placed as a real-time flight's plant and controller are, one core each.
    let cores = schemas::timing::allowed_cores();
    if anticipate {
        schemas::timing::pin_to_cores(&[schemas::timing::Placement::among(&cores).plant])?;
    }
    let measured = measure(&mut link, &mut peer, samples, if anticipate { LEAD } else { Duration::ZERO });
    let _ = schemas::timing::pin_to_cores(&cores);
    let result = finish(&mut link, peer, measured);
    drop(link);
    // The bench's own domain: its prefix carries this process's id, and both sides are gone.
    let _ = services::remove_domain(prefix);
    result
}

fn run_udp(samples: usize) -> BenchResult<Outcome> {
    let mut link = UdpLink::open()?;
    let (mut peer, port) = Peer::spawn(Transport::Udp, "")?;
    link.connect(&port)?;
    let measured = measure(&mut link, &mut peer, samples, Duration::ZERO);
    finish(&mut link, peer, measured)
}

/// The gateway pair: the plant side's in domain `<prefix>a`, listening on a free port of
/// 127.0.0.1, the remote side's in `<prefix>b`, connecting to it. Prints each gateway's CPU.
fn run_gateways(prefix: &str, samples: usize) -> BenchResult<Outcome> {
    let gateway = system_tests::profile_dir().join("gtm-gateway");
    if !gateway.is_file() {
        return Err(format!("{} is missing (cargo build --release --workspace)", gateway.display()));
    }
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map_err(|e| format!("a free port: {e}"))?
        .port();
    let (endpoint, a, b) = (format!("tcp/127.0.0.1:{port}"), format!("{prefix}a"), format!("{prefix}b"));
    let spawn = |domain: &str, side: &str, flag: &str| {
        std::process::Command::new(&gateway)
            .args(["--prefix", domain, "--side", side, "--flight", prefix, flag, &endpoint, "--quiet"])
            .stdout(Stdio::null())
            .spawn()
            .map(|child| Peer { child: Some(child) })
            .map_err(|e| format!("gtm-gateway: {e}"))
    };
    let gateways = [spawn(&a, "plant", "--listen")?, spawn(&b, "remote", "--connect")?];
    let pids: Vec<u32> = gateways.iter().filter_map(|g| g.child.as_ref().map(Child::id)).collect();
    let mut link = IceLink::open(&a, Duration::ZERO)?;
    let (mut peer, _) = Peer::spawn(Transport::IceGateway, &b)?;
    let (cpu_before, started) =
        (pids.iter().map(|&p| child_cpu_seconds(p)).collect::<Vec<_>>(), Instant::now());
    let measured = measure(&mut link, &mut peer, samples, Duration::ZERO);
    let wall = started.elapsed().as_secs_f64();
    for (side, (&pid, before)) in ["plant side", "remote side"].iter().zip(pids.iter().zip(&cpu_before)) {
        let cpu = child_cpu_seconds(pid) - before;
        println!(
            "  gateway, {side}: {:.1} % of a core ({:.1} µs of CPU per round trip)",
            100.0 * cpu / wall,
            cpu * 1e6 / (wall * 1e3)
        );
    }
    let result = finish(&mut link, peer, measured);
    drop(link);
    for g in gateways {
        if let Some(c) = &g.child {
            // SAFETY: a signal to our own, not yet reaped, child.
            unsafe { libc::kill(c.id() as i32, libc::SIGTERM) };
        }
        let _ = g.stop();
    }
    let _ = services::remove_domain(&a);
    let _ = services::remove_domain(&b);
    result
}

fn run(transport: Transport, index: usize, samples: usize) -> BenchResult<Outcome> {
    match transport {
        Transport::Udp => run_udp(samples),
        Transport::IceGateway => run_gateways(&format!("bench{}_{index}", std::process::id()), samples),
        _ => run_ice(transport, &format!("bench{}_{index}", std::process::id()), samples),
    }
}

// ---------------------------------------------------------------------------------------------
// Report

const QUANTILES: [(f64, &str); 3] = [(0.5, "p50"), (0.99, "p99"), (0.999, "p99.9")];

fn us(ns: u64) -> f64 {
    ns as f64 / 1e3
}

fn samples_from_env() -> BenchResult<usize> {
    match std::env::var(SAMPLES_ENV) {
        Ok(v) => v
            .trim()
            .parse()
            .ok()
            .filter(|&n| n > 0)
            .ok_or(format!("{SAMPLES_ENV}='{v}' is not a positive count")),
        Err(_) => Ok(DEFAULT_SAMPLES),
    }
}

fn print_header(samples: usize) {
    let cores = std::thread::available_parallelism().map_or(0, |n| n.get());
    println!(
        "latency bench: {cores} cores, {samples} round trips per transport (+{WARMUP} warm-up), paced at \
         {} Hz; out: PlantState {} B, back: Command {} B",
        1_000_000 / PERIOD.as_micros(),
        size_of::<PlantState>(),
        size_of::<Command>()
    );
}

fn print_table(results: &[(Transport, Outcome)]) {
    let baseline = results.iter().find(|(t, _)| *t == Transport::Udp).map(|(_, o)| &o.histogram);
    println!();
    println!(
        "{:<24} {:>9} {:>9} {:>9} | {:>22} | {:>10} | {:>9} {:>6} {:>5} {:>6} {:>6}",
        "transport",
        "p50 µs",
        "p99 µs",
        "p99.9 µs",
        "UDP/x  p50  p99 p99.9",
        "CPU µs/rt",
        "(max µs)",
        "n",
        "lost",
        "time",
        "steal"
    );
    for (transport, o) in results {
        let q: Vec<u64> = QUANTILES.iter().map(|(q, _)| o.histogram.value_at_quantile(*q)).collect();
        let ratios: Vec<String> = match baseline {
            Some(b) => QUANTILES
                .iter()
                .zip(&q)
                .map(|((quantile, _), &v)| {
                    format!("{:>5.2}", b.value_at_quantile(*quantile) as f64 / v.max(1) as f64)
                })
                .collect(),
            None => vec!["    -".into(); 3],
        };
        println!(
            "{:<24} {:>9.1} {:>9.1} {:>9.1} | {:>22} | {:>10.1} | {:>9.1} {:>6} {:>5} {:>5.1}s {:>6}",
            transport.name(),
            us(q[0]),
            us(q[1]),
            us(q[2]),
            ratios.join(" "),
            o.cpu_us,
            us(o.histogram.max()),
            o.histogram.len(),
            o.lost,
            o.elapsed.as_secs_f64(),
            o.steal.map_or("-".into(), |s| format!("{:.2}%", 100.0 * s))
        );
    }
    println!();
    println!("UDP/x: UDP's quantile divided by the transport's (>1 means faster than UDP).");
    println!("CPU µs/rt: CPU time of both processes (sender and echo) per round trip, polling included.");
    println!("max: information only (scheduler noise on a shared machine), never a criterion.");
    println!("steal: the machine's CPU time the hypervisor gave to others meanwhile (/proc/stat); above");
    println!("       a fraction of a percent, the tails measure the host, not the transport.");
    println!("n: round trips recorded (fewer than requested if the {TRANSPORT_BUDGET:?} budget ran out).");
}

fn bench_main() -> i32 {
    let started = Instant::now();
    let samples = match samples_from_env() {
        Ok(n) => n,
        Err(e) => {
            eprintln!("latency bench: {e}");
            return 2;
        }
    };
    print_header(samples);
    let mut results = Vec::new();
    for (index, transport) in Transport::ALL.into_iter().enumerate() {
        match run(transport, index, samples) {
            Ok(outcome) => results.push((transport, outcome)),
            Err(e) => {
                eprintln!("latency bench: {}: {e}", transport.name());
                return 1;
            }
        }
    }
    print_table(&results);
    closed_loop_lockstep();
    println!("total {:.1} s", started.elapsed().as_secs_f64());
    0
}

/// The closed loop's real-time factor in lockstep: `gtm-plant` and `gtm-controller` (built by
/// `cargo build --release --workspace`) flying 10 s of the full model (n = 5) at 1 kHz.
fn closed_loop_lockstep() {
    let dir = system_tests::profile_dir();
    if !(dir.join("gtm-plant").is_file() && dir.join("gtm-controller").is_file()) {
        println!("\nclosed loop: skipped (build the processes first: cargo build --release --workspace)");
        return;
    }
    let prefix = format!("bench{}_loop", std::process::id());
    let out = std::env::temp_dir().join(&prefix);
    let run = |name: &str, extra: &[&str]| {
        std::process::Command::new(dir.join(name))
            .args(["--prefix", &prefix, "--quiet", "--out"])
            .arg(&out)
            .args(extra)
            .stdout(Stdio::null())
            .spawn()
    };
    let (Ok(mut controller), Ok(mut plant)) = (
        run("gtm-controller", &["--reference-wait", "0"]),
        run("gtm-plant", &["--mode", "lockstep", "--duration", "10"]),
    ) else {
        println!("\nclosed loop: could not start the processes");
        return;
    };
    let ok = plant.wait().map(|s| s.success()).unwrap_or(false);
    let _ = controller.wait();
    let text = std::fs::read_to_string(out.join("plant_summary.json")).unwrap_or_default();
    let summary: serde_json::Value = serde_json::from_str(&text).unwrap_or_default();
    let field = |name: &str| summary[name].as_f64().map_or("?".to_string(), |v| format!("{v:.2}"));
    if ok {
        println!(
            "\nclosed loop, lockstep, full model n = 5, 10 s at 1 kHz: real-time factor {} ({} steps in {} s)",
            field("real_time_factor"),
            summary["steps"].as_u64().unwrap_or(0),
            field("wall_time_s")
        );
    } else {
        println!("\nclosed loop: gtm-plant failed");
    }
    let _ = std::fs::remove_dir_all(&out);
    let _ = services::remove_domain(&prefix);
}
