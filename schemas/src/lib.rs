//! What the GTM co-simulation's processes agree on: the fixed-layout wire types, the iceoryx2
//! services with their QoS, the checks every received sample passes, and the runtime
//! configuration shared by the plant and the controllers (docs/runtime.md).
//!
//! The iceoryx2 side (the services, and the `ZeroCopySend` marking of the wire types) is the
//! `ipc` feature: the process crates turn it on; the model library and the FMU, which only
//! read the layouts and the configuration, do without shared memory.

pub mod check;
pub mod config;
pub mod parameters;
#[cfg(feature = "ipc")]
pub mod services;
pub mod summary;
pub mod timing;
pub mod wire;

/// CLOCK_MONOTONIC in ns: the clock every sample's `sent_ns` is read from, comparable between
/// processes on one machine.
pub fn monotonic_ns() -> u64 {
    let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: `ts` is a valid, writable timespec; CLOCK_MONOTONIC always exists on Linux.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

/// Asks for SCHED_FIFO at `priority` (1–99) for the calling thread, and for the threads it
/// spawns afterwards (they inherit it). Needs root or CAP_SYS_NICE; the error says why it was
/// refused, and the caller goes on at normal priority.
pub fn request_realtime_priority(priority: i32) -> Result<(), String> {
    if !(1..=99).contains(&priority) {
        return Err(format!("priority {priority}: must be 1 to 99"));
    }
    let param = libc::sched_param { sched_priority: priority };
    // SAFETY: pid 0 is the calling thread; `param` is a valid sched_param.
    if unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) } != 0 {
        return Err(format!("SCHED_FIFO {priority} refused: {}", std::io::Error::last_os_error()));
    }
    Ok(())
}
