//! Inbound MAVLink: every datagram scanned frame by frame, every defect counted by kind.
//!
//! A datagram may hold several frames, or noise. The scanner looks for the MAVLink 2 start
//! byte, checks the header, the length against what is left of the datagram, the message id
//! against the common dialect, the checksum (with the message's CRC extra), the payload's
//! decoding and, with a signing key, the signature. A defect drops the frame (or the byte it
//! started at) and counts it; nothing that fails a check reaches the commands.
//!
//! One exception to "the payload must decode": a COMMAND_LONG or COMMAND_INT whose command
//! id (or another enumerated field) the dialect does not know passes as a
//! [`Received::UnknownCommand`] with the fields an acknowledgement needs, read from the
//! payload itself, so that every command addressed to the vehicle is answered (a ground
//! station retries an unanswered one).

use mavlink::dialects::common::{
    MavMessage, MavResult, COMMAND_ACK_DATA, COMMAND_INT_DATA, COMMAND_LONG_DATA,
};
use mavlink::{MAVLinkV2MessageRaw, MavlinkVersion, Message, MessageData, SigningConfig, SigningData};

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
    pub message: Received,
}

/// What a frame carried. (The message is kept inline: the frames of a datagram go into a
/// reused buffer, and boxing would allocate one per frame.)
#[derive(Clone, Debug, PartialEq)]
#[allow(clippy::large_enum_variant)]
pub enum Received {
    /// A message of the common dialect.
    Message(MavMessage),
    /// A COMMAND_LONG or COMMAND_INT the dialect cannot decode.
    UnknownCommand(RawCommand),
}

impl Received {
    /// The message name (for the counts of received messages).
    pub fn name(&self) -> &'static str {
        match self {
            Self::Message(m) => m.message_name(),
            Self::UnknownCommand(c) if c.message_id == COMMAND_INT_DATA::ID => "COMMAND_INT",
            Self::UnknownCommand(_) => "COMMAND_LONG",
        }
    }
}

/// The command id and target of a COMMAND_LONG or COMMAND_INT, read from its payload: both
/// put the command (uint16) at byte 28 and the target system and component at bytes 30 and
/// 31 (MAVLink 2 drops trailing zero bytes, which read as zeros).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct RawCommand {
    /// COMMAND_LONG's or COMMAND_INT's message id.
    pub message_id: u32,
    /// The command id.
    pub command: u16,
    /// Target system.
    pub target_system: u8,
    /// Target component.
    pub target_component: u8,
}

impl RawCommand {
    /// The command fields of `payload`, when `message_id` is COMMAND_LONG's or COMMAND_INT's.
    fn of(message_id: u32, payload: &[u8]) -> Option<Self> {
        if message_id != COMMAND_LONG_DATA::ID && message_id != COMMAND_INT_DATA::ID {
            return None;
        }
        let byte = |k: usize| payload.get(k).copied().unwrap_or(0);
        Some(Self {
            message_id,
            command: u16::from_le_bytes([byte(28), byte(29)]),
            target_system: byte(30),
            target_component: byte(31),
        })
    }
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
        let message = match MavMessage::parse(MavlinkVersion::V2, id, raw.payload()) {
            Ok(m) => Received::Message(m),
            Err(_) => {
                Received::UnknownCommand(RawCommand::of(id, raw.payload()).ok_or((Defect::Malformed, len))?)
            }
        };
        Ok((Inbound { system_id: raw.system_id(), component_id: raw.component_id(), message }, len))
    }
}

/// The length of the MAVLink 1 frame at the start of `bytes` (start, 5 header bytes, payload,
/// checksum), or what is left of the datagram.
fn frame_v1_len(bytes: &[u8]) -> usize {
    bytes.get(1).map_or(bytes.len(), |&n| (8 + n as usize).min(bytes.len()))
}

/// The sender of outbound frames: system id, component 1 (the autopilot), sequence.
#[derive(Clone, Copy, Debug)]
pub struct Sender {
    /// MAVLink system id.
    pub system_id: u8,
    /// The frame's sequence number.
    pub sequence: u8,
}

/// Serializes `message` as a MAVLink 2 frame into `out` (signed when `signing` is given).
pub fn encode(message: &MavMessage, from: Sender, signing: Option<&SigningData>, out: &mut Vec<u8>) {
    let mut raw = serialized(message, from, signing.is_some());
    finish(&mut raw, signing, out);
}

/// Serializes the COMMAND_ACK of a command the dialect does not know into `out`. The
/// dialect's COMMAND_ACK cannot carry an unknown command id, so the frame is that of another
/// acknowledgement with its payload written here: command (uint16), result, progress 0,
/// result_param2 0, target system and component, trailing zeros dropped as MAVLink 2 does,
/// and the checksum computed again.
pub fn encode_unknown_command_ack(
    command: &RawCommand,
    result: MavResult,
    requester: (u8, u8),
    from: Sender,
    signing: Option<&SigningData>,
    out: &mut Vec<u8>,
) {
    let ack = MavMessage::COMMAND_ACK(COMMAND_ACK_DATA { result, ..COMMAND_ACK_DATA::default() });
    let mut raw = serialized(&ack, from, signing.is_some());
    let mut payload = [0u8; 10];
    payload[..2].copy_from_slice(&command.command.to_le_bytes());
    payload[2] = result as u32 as u8;
    (payload[8], payload[9]) = requester;
    let len = payload.iter().rposition(|b| *b != 0).map_or(1, |k| k + 1);
    let bytes = raw.as_mut_slice();
    bytes[1] = len as u8;
    bytes[HEADER_LEN..HEADER_LEN + len].copy_from_slice(&payload[..len]);
    let crc = mavlink::calculate_crc(&bytes[1..HEADER_LEN + len], COMMAND_ACK_DATA::EXTRA_CRC);
    bytes[HEADER_LEN + len..HEADER_LEN + len + CHECKSUM_LEN].copy_from_slice(&crc.to_le_bytes());
    finish(&mut raw, signing, out);
}

fn serialized(message: &MavMessage, from: Sender, signed: bool) -> MAVLinkV2MessageRaw {
    let header =
        mavlink::MavHeader { system_id: u32::from(from.system_id), component_id: 1, sequence: from.sequence };
    let mut raw = MAVLinkV2MessageRaw::new();
    if signed {
        raw.serialize_message_for_signing(header, message);
    } else {
        raw.serialize_message(header, message);
    }
    raw
}

/// Signs `raw` when `signing` is given and copies the frame into `out`.
fn finish(raw: &mut MAVLinkV2MessageRaw, signing: Option<&SigningData>, out: &mut Vec<u8>) {
    if let Some(s) = signing {
        s.sign_message(raw);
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
        encode(&command(), Sender { system_id: 255, sequence: 7 }, None, &mut frame);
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
        encode(&command(), Sender { system_id: 255, sequence: 0 }, None, &mut unsigned);
        let other_key = SigningData::from_config(SigningConfig::new([4u8; 32], 0, true, false));
        encode(&command(), Sender { system_id: 255, sequence: 1 }, Some(&other_key), &mut other);
        let right_key = SigningData::from_config(SigningConfig::new(key, 0, true, false));
        encode(&command(), Sender { system_id: 255, sequence: 2 }, Some(&right_key), &mut good);
        let (accepted, defects) = scan(&reader, &[unsigned, other, good.clone()].concat());
        assert_eq!(accepted.len(), 1);
        assert_eq!((defects.of(Defect::Unsigned), defects.of(Defect::BadSignature)), (1, 1));
        // A replay of the accepted frame (its timestamp is not newer) is refused.
        let (accepted, defects) = scan(&reader, &good);
        assert!(accepted.is_empty() && defects.of(Defect::BadSignature) == 1, "{defects:?}");
    }

    /// A COMMAND_LONG frame whose command id is `id` (written over a known one's, the
    /// checksum computed again), addressed to system 1, component 1.
    fn command_with_id(id: u16) -> Vec<u8> {
        let mut frame = Vec::new();
        encode(&command(), Sender { system_id: 255, sequence: 3 }, None, &mut frame);
        let len = usize::from(frame[1]);
        frame[HEADER_LEN + 28..HEADER_LEN + 30].copy_from_slice(&id.to_le_bytes());
        let crc = mavlink::calculate_crc(&frame[1..HEADER_LEN + len], COMMAND_LONG_DATA::EXTRA_CRC);
        frame[HEADER_LEN + len..].copy_from_slice(&crc.to_le_bytes());
        frame
    }

    #[test]
    fn a_command_the_dialect_does_not_know_passes_with_its_id_and_is_acknowledged_with_it() {
        let reader = FrameReader::new(None);
        let (accepted, defects) = scan(&reader, &command_with_id(45_000));
        assert_eq!(defects.total(), 0, "{defects:?}");
        let expected = RawCommand {
            message_id: COMMAND_LONG_DATA::ID,
            command: 45_000,
            target_system: 1,
            target_component: 1,
        };
        assert_eq!(accepted[0].message, Received::UnknownCommand(expected));
        assert_eq!(accepted[0].message.name(), "COMMAND_LONG");
        for (result, requester, key) in [
            (MavResult::MAV_RESULT_UNSUPPORTED, (255, 190), None),
            (MavResult::MAV_RESULT_ACCEPTED, (0, 0), None),
            (MavResult::MAV_RESULT_UNSUPPORTED, (255, 0), Some([5u8; 32])),
        ] {
            let signing = key.map(|k| SigningData::from_config(SigningConfig::new(k, 0, true, false)));
            let mut ack = Vec::new();
            let from = Sender { system_id: 1, sequence: 9 };
            encode_unknown_command_ack(&expected, result, requester, from, signing.as_ref(), &mut ack);
            let mut buffer = [0u8; mavlink::consts::MAX_FRAME_SIZE];
            buffer[..ack.len()].copy_from_slice(&ack);
            let raw = MAVLinkV2MessageRaw::from_bytes_unparsed(buffer);
            assert_eq!(raw.raw_bytes().len(), ack.len());
            assert!(raw.has_valid_crc::<MavMessage>(), "{result:?}");
            assert_eq!(raw.message_id(), COMMAND_ACK_DATA::ID);
            let mut payload = raw.payload().to_vec();
            payload.resize(10, 0);
            assert_eq!(u16::from_le_bytes([payload[0], payload[1]]), 45_000);
            assert_eq!((payload[2], payload[8], payload[9]), (result as u32 as u8, requester.0, requester.1));
            if let Some(k) = key {
                let verifier = SigningData::from_config(SigningConfig::new(k, 0, true, false));
                assert!(verifier.verify_signature(&raw));
            }
        }
    }
}
