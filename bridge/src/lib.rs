//! The MAVLink 2 bridge of the flexible GTM (docs/runtime.md §6).
//!
//! `gtm-bridge` subscribes to the plant's state and status samples over iceoryx2 and speaks
//! MAVLink 2 over UDP to a ground station: telemetry decimated from the kHz stream
//! ([`telemetry`]), and commands that become reference setpoints for the controller
//! ([`commands`]). Every datagram is checked frame by frame ([`frames`]): random bytes,
//! truncated frames, bad checksums, unknown messages and (with a signing key) unsigned or
//! wrongly signed frames are counted by kind and dropped.

pub mod commands;
pub mod frames;
pub mod geo;
pub mod mission;
pub mod parameters;
pub mod process;
pub mod telemetry;
