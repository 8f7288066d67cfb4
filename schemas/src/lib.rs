//! What the GTM co-simulation's processes agree on: the fixed-layout wire types, the iceoryx2
//! services with their QoS, the checks every received sample passes, and the runtime
//! configuration shared by the plant and the controllers (SYSTEM.md).

pub mod check;
pub mod config;
pub mod services;
pub mod wire;

/// CLOCK_MONOTONIC in ns: the clock every sample's `sent_ns` is read from, comparable between
/// processes on one machine.
pub fn monotonic_ns() -> u64 {
    let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: `ts` is a valid, writable timespec; CLOCK_MONOTONIC always exists on Linux.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}
