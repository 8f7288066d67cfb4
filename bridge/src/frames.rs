//! Inbound MAVLink: every datagram scanned frame by frame, every defect counted by kind.
//!
//! A datagram may hold several frames, or noise. The scanner looks for the MAVLink 2 start
//! byte, checks the header, the length against what is left of the datagram, the message id
//! against the common dialect, the checksum (with the message's CRC extra), the payload's
//! decoding and, with a signing key, the signature. A defect drops the frame (or the byte it
//! started at) and counts it; nothing that fails a check reaches the commands.

use mavlink::dialects::common::MavMessage;
use mavlink::{MAVLinkV2MessageRaw, MavlinkVersion, Message, SigningConfig, SigningData};

/// The MAVLink 2 start-of-frame byte.
const STX_V2: u8 = 0xFD;
/// The MAVLink 1 start-of-frame byte.
const STX_V1: u8 = 0xFE;
/// Start byte and the nine header bytes.
const HEADER_LEN: usize = 10;
/// Checksum bytes.
const CHECKSUM_LEN: usize = 2;
/// Link id, 6-byte timestamp and 6-byte signature.
const SIGNATURE_LEN: usize = 13;
/// The incompatibility flag of a signed frame.
const FLAG_SIGNED: u8 = 0x01;

/// Why inbound bytes were dropped.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Defect {
    /// Bytes outside any frame (one count per run of such bytes).
    Noise,
    /// A frame cut short by the end of its datagram.
    Truncated,
    /// Incompatibility flags this bridge does not know.
    UnknownFlags,
    /// A message id not in the common dialect.
    UnknownMessage,
    /// The checksum does not match.
    BadChecksum,
    /// The payload does not decode (an enum value out of its range, for instance).
    Malformed,
    /// A MAVLink 1 frame (the bridge speaks MAVLink 2 only).
    Mavlink1,
    /// Unsigned, while a signing key is configured.
    Unsigned,
    /// Signed with another key, replayed, or with a stale timestamp.
    BadSignature,
}

impl Defect {
    /// Every kind, in the order of [`Defects::counts`].
    pub const ALL: [Defect; 9] = [
        Defect::Noise,
        Defect::Truncated,
        Defect::UnknownFlags,
        Defect::UnknownMessage,
        Defect::BadChecksum,
        Defect::Malformed,
        Defect::Mavlink1,
        Defect::Unsigned,
        Defect::BadSignature,
    ];

    /// Name in summaries.
    pub fn name(self) -> &'static str {
        match self {
            Defect::Noise => "noise",
            Defect::Truncated => "truncated",
            Defect::UnknownFlags => "unknown_flags",
            Defect::UnknownMessage => "unknown_message",
            Defect::BadChecksum => "bad_checksum",
            Defect::Malformed => "malformed",
            Defect::Mavlink1 => "mavlink1",
            Defect::Unsigned => "unsigned",
            Defect::BadSignature => "bad_signature",
        }
    }
}

/// Counts of dropped input by [`Defect`].
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Defects {
    counts: [u64; Defect::ALL.len()],
}

impl Defects {
    /// Counts one.
    pub fn count(&mut self, defect: Defect) {
        let k = Defect::ALL.iter().position(|d| *d == defect).unwrap_or(0);
        self.counts[k] += 1;
    }

    /// The count of one kind.
    pub fn of(&self, defect: Defect) -> u64 {
        Defect::ALL.iter().position(|d| *d == defect).map_or(0, |k| self.counts[k])
    }

    /// All of them.
    pub fn total(&self) -> u64 {
        self.counts.iter().sum()
    }

    /// (name, count) of every kind.
    pub fn counts(&self) -> impl Iterator<Item = (&'static str, u64)> + '_ {
        Defect::ALL.iter().zip(&self.counts).map(|(d, c)| (d.name(), *c))
    }
}

/// A frame that passed every check.
#[derive(Clone, Debug)]
pub struct Inbound {
    /// Sender system id.
    pub system_id: u32,
    /// Sender component id.
    pub component_id: u8,
    /// The message.
    pub message: MavMessage,
}

/// The inbound checks, with the signing state (the replay protection of signed streams).
pub struct FrameReader {
    signing: Option<SigningData>,
}

impl FrameReader {
    /// A reader that requires signatures made with `key`, or accepts unsigned frames (and
    /// ignores signatures) without one.
    pub fn new(key: Option<[u8; 32]>) -> Self {
        let signing = key.map(|k| SigningData::from_config(SigningConfig::new(k, 0, true, false)));
        Self { signing }
    }

    /// Whether signatures are required.
    pub fn signing(&self) -> Option<&SigningData> {
        self.signing.as_ref()
    }

    /// Scans one datagram: the frames that pass go to `accept`, the defects to `defects`.
    pub fn scan(&self, datagram: &[u8], defects: &mut Defects, mut accept: impl FnMut(Inbound)) {
        let mut at = 0;
        let mut in_noise = false;
        while at < datagram.len() {
            let rest = &datagram[at..];
            let outcome = match rest[0] {
                STX_V2 => self.frame_v2(rest),
                STX_V1 => Err((Defect::Mavlink1, frame_v1_len(rest))),
                _ => {
                    if !in_noise {
                        defects.count(Defect::Noise);
                    }
                    in_noise = true;
                    at += 1;
                    continue;
                }
            };
            in_noise = false;
            match outcome {
                Ok((inbound, len)) => {
                    accept(inbound);
                    at += len;
                }
                Err((defect, skip)) => {
                    defects.count(defect);
                    at += skip.max(1);
                }
            }
        }
    }

    /// Checks the MAVLink 2 frame at the start of `bytes`: the message and the frame's length,
    /// or the defect and how many bytes to skip (the whole frame when its checksum held, so
    /// that a refused signed frame is not rescanned; one byte otherwise).
    fn frame_v2(&self, bytes: &[u8]) -> Result<(Inbound, usize), (Defect, usize)> {
        if bytes.len() < HEADER_LEN {
            return Err((Defect::Truncated, bytes.len()));
        }
        let (payload_len, flags) = (bytes[1] as usize, bytes[2]);
        if flags & !FLAG_SIGNED != 0 {
            return Err((Defect::UnknownFlags, 1));
        }
        let signed = flags & FLAG_SIGNED != 0;
        let len = HEADER_LEN + payload_len + CHECKSUM_LEN + if signed { SIGNATURE_LEN } else { 0 };
        if bytes.len() < len {
            return Err((Defect::Truncated, bytes.len()));
        }
        let mut buffer = [0u8; mavlink::consts::MAX_FRAME_SIZE];
        buffer[..len].copy_from_slice(&bytes[..len]);
        let raw = MAVLinkV2MessageRaw::from_bytes_unparsed(buffer);
        let id = raw.message_id();
        if MavMessage::default_message_from_id(id).is_none() {
            return Err((Defect::UnknownMessage, 1));
        }
        if !raw.has_valid_crc::<MavMessage>() {
            return Err((Defect::BadChecksum, 1));
        }
        if let Some(signing) = &self.signing {
            if !signed {
                return Err((Defect::Unsigned, len));
            }
            if !signing.verify_signature(&raw) {
                return Err((Defect::BadSignature, len));
            }
        }
        let message =
            MavMessage::parse(MavlinkVersion::V2, id, raw.payload()).map_err(|_| (Defect::Malformed, len))?;
        Ok((Inbound { system_id: raw.system_id(), component_id: raw.component_id(), message }, len))
    }
}

/// The length of the MAVLink 1 frame at the start of `bytes` (start, 5 header bytes, payload,
/// checksum), or what is left of the datagram.
fn frame_v1_len(bytes: &[u8]) -> usize {
    bytes.get(1).map_or(bytes.len(), |&n| (8 + n as usize).min(bytes.len()))
}

/// Serializes `message` as a MAVLink 2 frame into `out` (signed when `signing` is given).
pub fn encode(
    message: &MavMessage,
    system_id: u8,
    sequence: u8,
    signing: Option<&SigningData>,
    out: &mut Vec<u8>,
) {
    let header = mavlink::MavHeader { system_id: u32::from(system_id), component_id: 1, sequence };
    let mut raw = MAVLinkV2MessageRaw::new();
    match signing {
        Some(s) => {
            raw.serialize_message_for_signing(header, message);
            s.sign_message(&mut raw);
        }
        None => raw.serialize_message(header, message),
    }
    out.clear();
    out.extend_from_slice(raw.raw_bytes());
}

#[cfg(test)]
mod tests {
    use super::*;
    use mavlink::dialects::common::{MavCmd, COMMAND_LONG_DATA};

    fn command() -> MavMessage {
        MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
            command: MavCmd::MAV_CMD_DO_CHANGE_SPEED,
            param2: 240.0,
            target_system: 1,
            target_component: 1,
            ..COMMAND_LONG_DATA::default()
        })
    }

    fn scan(reader: &FrameReader, bytes: &[u8]) -> (Vec<Inbound>, Defects) {
        let (mut accepted, mut defects) = (Vec::new(), Defects::default());
        reader.scan(bytes, &mut defects, |m| accepted.push(m));
        (accepted, defects)
    }

    #[test]
    fn frames_between_noise_pass_and_every_defect_is_counted() {
        let reader = FrameReader::new(None);
        let mut frame = Vec::new();
        encode(&command(), 255, 7, None, &mut frame);
        let mut datagram = vec![1, 2, 3];
        datagram.extend_from_slice(&frame);
        datagram.extend_from_slice(&[9, 9]);
        datagram.extend_from_slice(&frame);
        let (accepted, defects) = scan(&reader, &datagram);
        assert_eq!(accepted.len(), 2);
        assert_eq!(accepted[0].system_id, 255);
        assert_eq!((defects.of(Defect::Noise), defects.total()), (2, 2));
        // Cut short, and with a flipped payload bit.
        let (accepted, defects) = scan(&reader, &frame[..frame.len() - 1]);
        assert!(accepted.is_empty() && defects.of(Defect::Truncated) == 1, "{defects:?}");
        let mut bad = frame.clone();
        bad[12] ^= 0x10;
        let (accepted, defects) = scan(&reader, &bad);
        assert!(accepted.is_empty() && defects.of(Defect::BadChecksum) == 1, "{defects:?}");
    }

    #[test]
    fn with_a_key_only_frames_signed_with_it_pass() {
        let key = [3u8; 32];
        let reader = FrameReader::new(Some(key));
        let (mut unsigned, mut other, mut good) = (Vec::new(), Vec::new(), Vec::new());
        encode(&command(), 255, 0, None, &mut unsigned);
        let other_key = SigningData::from_config(SigningConfig::new([4u8; 32], 0, true, false));
        encode(&command(), 255, 1, Some(&other_key), &mut other);
        let right_key = SigningData::from_config(SigningConfig::new(key, 0, true, false));
        encode(&command(), 255, 2, Some(&right_key), &mut good);
        let (accepted, defects) = scan(&reader, &[unsigned, other, good.clone()].concat());
        assert_eq!(accepted.len(), 1);
        assert_eq!((defects.of(Defect::Unsigned), defects.of(Defect::BadSignature)), (1, 1));
        // A replay of the accepted frame (its timestamp is not newer) is refused.
        let (accepted, defects) = scan(&reader, &good);
        assert!(accepted.is_empty() && defects.of(Defect::BadSignature) == 1, "{defects:?}");
    }
}
