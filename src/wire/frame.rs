//! MAVLink v1/v2 framing for datagrams: decode every frame in a UDP payload, encode one
//! frame per message. Pure and panic-free on any input; every byte that is not part of a
//! valid, known frame is counted in [`RxStats`].
//!
//! Frame layouts (mavlink.io "Serialization"): v2 = `0xFD len incompat compat seq sys comp
//! msgid(3, LE) payload crc(2) [signature(13) if incompat & 1]`; v1 = `0xFE len seq sys comp
//! msgid payload crc(2)`. The CRC is X.25 over everything after the start byte up to the
//! end of the payload, then the message's CRC_EXTRA. v2 payloads may arrive with trailing
//! zeros truncated; the parser pads them.

use crate::wire::crc;
use crate::wire::dialect::Msg;
use mavlink::{MavHeader, MavlinkVersion, Message};

const STX_V1: u8 = 0xFE;
const STX_V2: u8 = 0xFD;
const SIGNATURE_LEN: usize = 13;

/// What the decoder did with the bytes it was given.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct RxStats {
    /// Frames decoded into messages.
    pub frames: u64,
    /// Frames with a checksum that did not match.
    pub crc_errors: u64,
    /// Frames with a valid layout whose message id neither dialect knows.
    pub unknown_ids: u64,
    /// Known frames whose payload would not decode (e.g. an out-of-range enum).
    pub parse_errors: u64,
    /// Start bytes whose frame would run past the end of the datagram (a frame cut short;
    /// the scan goes on after its start byte, so a whole frame behind it is still found).
    pub truncated: u64,
    /// Bytes skipped while looking for a start byte.
    pub skipped_bytes: u64,
    /// Signed frames whose signature did not verify (wrong key, replayed or stale
    /// timestamp) on a link that requires signing.
    pub bad_signatures: u64,
    /// Unsigned frames (MAVLink 1 included) refused on a link that requires signing.
    pub unsigned: u64,
}

impl RxStats {
    /// Everything rejected.
    pub fn rejected(&self) -> u64 {
        self.crc_errors + self.unknown_ids + self.parse_errors + self.truncated + self.bad_signatures + self.unsigned
    }

    /// Adds `o` to these counters.
    pub fn add(&mut self, o: &RxStats) {
        self.frames += o.frames;
        self.crc_errors += o.crc_errors;
        self.unknown_ids += o.unknown_ids;
        self.parse_errors += o.parse_errors;
        self.truncated += o.truncated;
        self.skipped_bytes += o.skipped_bytes;
        self.bad_signatures += o.bad_signatures;
        self.unsigned += o.unsigned;
    }
}

/// One decoded frame.
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    /// Sender and sequence.
    pub header: MavHeader,
    /// Wire version it came in.
    pub version: MavlinkVersion,
    /// The message.
    pub msg: Msg,
    /// True when the v2 frame carried a signature (not checked here).
    pub signed: bool,
}

fn known(id: u32) -> bool {
    Msg::default_message_from_id(id).is_some()
}

use crate::wire::ids::{COMMAND_ACK as COMMAND_ACK_ID, COMMAND_INT as COMMAND_INT_ID, COMMAND_LONG as COMMAND_LONG_ID};

/// A COMMAND_ACK for a command id the dialect cannot name (see [`UnknownCommand`]), built
/// byte by byte: COMMAND_ACK's wire payload is command (u16), result (u8), then the
/// extensions progress (u8), result_param2 (i32), target_system, target_component. Signed
/// when `signing` is given.
pub fn encode_unknown_command_ack(
    header: MavHeader,
    uc: &UnknownCommand,
    result: u8,
    signing: Option<&Signing>,
) -> Vec<u8> {
    let mut payload = [0u8; 10];
    payload[..2].copy_from_slice(&uc.command.to_le_bytes());
    payload[2] = result;
    payload[8] = uc.header.system_id as u8;
    payload[9] = uc.header.component_id;
    let len = payload.iter().rposition(|b| *b != 0).map_or(1, |k| k + 1);
    let mut b = Vec::new();
    push_v2(&mut b, header, header.system_id as u8, u8::from(signing.is_some()), COMMAND_ACK_ID, |buf| {
        buf[..len].copy_from_slice(&payload[..len]);
        len
    });
    match signing {
        Some(sg) => {
            b.extend_from_slice(&[0u8; SIGNATURE_LEN]);
            let mut raw = mavlink_core::MAVLinkV2MessageRaw::new();
            raw.as_mut_slice()[..b.len()].copy_from_slice(&b);
            sg.data.sign_message(&mut raw);
            raw.raw_bytes().to_vec()
        }
        None => b,
    }
}

/// Messages a signing link still takes unsigned: HEARTBEAT (link discovery) and RADIO_STATUS,
/// which telemetry radios inject themselves — PX4's list (`mavlink_sign_control.cpp`).
pub const UNSIGNED_ALLOWED: [u32; 2] = [crate::wire::ids::HEARTBEAT, crate::wire::ids::RADIO_STATUS];

/// MAVLink 2 message signing for one link (mavlink.io "Message Signing"), through
/// rust-mavlink's `mav2-message-signing`: a 32-byte secret key, outgoing frames signed with
/// this link id and a timestamp that only grows, incoming frames accepted only with a valid
/// signature whose timestamp is newer than the last one of its (link, system, component)
/// stream. Timestamps are wall-clock (10 µs since 2015-01-01), as the protocol defines.
pub struct Signing {
    data: mavlink_core::SigningData,
}

impl std::fmt::Debug for Signing {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("Signing { key: <secret> }")
    }
}

impl Signing {
    /// Signing with `key` on link `link_id`; unsigned frames are refused (except
    /// [`UNSIGNED_ALLOWED`]).
    pub fn new(key: [u8; 32], link_id: u8) -> Self {
        Self {
            data: mavlink_core::SigningData::from_config(mavlink_core::SigningConfig::new(key, link_id, true, false)),
        }
    }

    /// The key of a key file: 64 hexadecimal digits are the key itself; anything else is a
    /// passphrase, and the key is its SHA-256 (the convention of MAVProxy's `signing setup`
    /// and of pymavlink scripts). Surrounding whitespace is ignored.
    ///
    /// # Errors
    /// An empty file.
    pub fn key_from_file_text(text: &str) -> Result<[u8; 32], String> {
        let t = text.trim();
        if t.is_empty() {
            return Err("the signing key file is empty".into());
        }
        let mut key = [0u8; 32];
        if t.len() == 64 && t.bytes().all(|b| b.is_ascii_hexdigit()) {
            for (k, byte) in key.iter_mut().enumerate() {
                *byte = u8::from_str_radix(&t[2 * k..2 * k + 2], 16).map_err(|e| e.to_string())?;
            }
        } else {
            use sha2::Digest;
            key.copy_from_slice(&sha2::Sha256::digest(t.as_bytes()));
        }
        Ok(key)
    }

    fn verify(&self, frame: &[u8]) -> bool {
        let mut raw = mavlink_core::MAVLinkV2MessageRaw::new();
        let Some(dst) = raw.as_mut_slice().get_mut(..frame.len()) else { return false };
        dst.copy_from_slice(frame);
        self.data.verify_signature(&raw)
    }

    /// `msg` as one signed MAVLink 2 frame.
    pub fn encode(&self, header: MavHeader, msg: &Msg) -> Vec<u8> {
        let mut raw = mavlink_core::MAVLinkV2MessageRaw::new();
        raw.serialize_message_for_signing(header, msg);
        self.data.sign_message(&mut raw);
        raw.raw_bytes().to_vec()
    }
}

/// A COMMAND_LONG or COMMAND_INT with a valid frame whose payload would not decode — in
/// practice a command id missing from the MAVLink XML the dialect was generated from, which
/// rust-mavlink's `MavCmd` cannot hold. Kept so the autopilot can still answer it
/// (MAV_RESULT_UNSUPPORTED, as PX4 does for commands it does not know).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct UnknownCommand {
    /// Sender.
    pub header: MavHeader,
    /// The raw command id.
    pub command: u16,
    /// Addressed system.
    pub target_system: u8,
    /// Addressed component.
    pub target_component: u8,
}

/// Decodes every frame in `buf` (one UDP datagram, or a chunk of a serial stream),
/// appending them to `out`, and returns the counters. Garbage between frames is skipped.
pub fn decode(buf: &[u8], out: &mut Vec<Frame>) -> RxStats {
    decode_link(buf, out, &mut Vec::new(), None)
}

/// [`decode`], also collecting commands whose id the dialect does not know, on a link that
/// requires signing when `signing` is given: frames without a valid signature are dropped
/// and counted.
pub fn decode_link(
    buf: &[u8],
    out: &mut Vec<Frame>,
    unknown: &mut Vec<UnknownCommand>,
    signing: Option<&Signing>,
) -> RxStats {
    let mut st = RxStats::default();
    let mut i = 0;
    while i < buf.len() {
        let (header_len, version) = match buf[i] {
            STX_V2 => (10usize, MavlinkVersion::V2),
            STX_V1 => (6usize, MavlinkVersion::V1),
            _ => {
                st.skipped_bytes += 1;
                i += 1;
                continue;
            }
        };
        let rest = &buf[i..];
        if rest.len() < header_len {
            st.truncated += 1;
            break;
        }
        let len = usize::from(rest[1]);
        let (incompat, seq, sys, comp, id) = match version {
            MavlinkVersion::V2 => (
                rest[2],
                rest[4],
                rest[5],
                rest[6],
                u32::from(rest[7]) | (u32::from(rest[8]) << 8) | (u32::from(rest[9]) << 16),
            ),
            MavlinkVersion::V1 => (0, rest[2], rest[3], rest[4], u32::from(rest[5])),
        };
        let signed = version == MavlinkVersion::V2 && incompat & 1 == 1;
        let total = header_len + len + 2 + if signed { SIGNATURE_LEN } else { 0 };
        if rest.len() < header_len + len + 2 {
            st.truncated += 1;
            i += 1;
            continue;
        }
        if !known(id) {
            // Cannot check the CRC without CRC_EXTRA: skip this start byte and resync.
            st.unknown_ids += 1;
            i += 1;
            continue;
        }
        let crc_rx = u16::from(rest[header_len + len]) | (u16::from(rest[header_len + len + 1]) << 8);
        let crc = crc::frame_crc(&rest[1..header_len + len], Msg::extra_crc(id));
        if crc != crc_rx {
            st.crc_errors += 1;
            i += 1;
            continue;
        }
        if let Some(sg) = signing {
            let ok =
                if signed { rest.len() >= total && sg.verify(&rest[..total]) } else { UNSIGNED_ALLOWED.contains(&id) };
            if !ok {
                if signed {
                    st.bad_signatures += 1;
                } else {
                    st.unsigned += 1;
                }
                i += total.min(rest.len());
                continue;
            }
        }
        let payload = &rest[header_len..header_len + len];
        match Msg::parse(version, id, payload) {
            Ok(msg) => {
                st.frames += 1;
                out.push(Frame {
                    header: MavHeader { system_id: u32::from(sys), component_id: comp, sequence: seq },
                    version,
                    msg,
                    signed,
                });
            }
            Err(_) => {
                st.parse_errors += 1;
                if id == COMMAND_INT_ID || id == COMMAND_LONG_ID {
                    // Both put the command at byte 28 and the target at 30/31 (v2 payloads
                    // may arrive with trailing zeros cut: padded).
                    let mut p = [0u8; 32];
                    let n = payload.len().min(32);
                    p[..n].copy_from_slice(&payload[..n]);
                    unknown.push(UnknownCommand {
                        header: MavHeader { system_id: u32::from(sys), component_id: comp, sequence: seq },
                        command: u16::from_le_bytes([p[28], p[29]]),
                        target_system: p[30],
                        target_component: p[31],
                    });
                }
            }
        }
        i += total.min(rest.len());
    }
    st
}

/// The system a message is addressed to (`None` for broadcast-only messages).
pub fn target_system(m: &Msg) -> Option<u8> {
    m.target_system_id()
}

/// The component a message is addressed to (`None` when it has no target component).
pub fn target_component(m: &Msg) -> Option<u8> {
    m.target_component_id()
}

/// Encodes `msg` as one MAVLink 2 frame (unsigned), trailing payload zeros truncated.
pub fn encode_v2(header: MavHeader, msg: &Msg) -> Vec<u8> {
    let mut out = Vec::new();
    encode_v2_into(header, msg, &mut out);
    out
}

/// [`encode_v2`] appended to `out`: the bytes `mavlink_core`'s `serialize_message`
/// writes, with the checksum of [`crate::wire::crc`] and no buffer of its own (issue #16;
/// a test compares the two encoders). A system id above 255 (MAVLink 2's 32-bit system
/// id flag) goes through `mavlink_core` itself.
pub fn encode_v2_into(header: MavHeader, msg: &Msg, out: &mut Vec<u8>) {
    let Ok(sys) = u8::try_from(header.system_id) else {
        let mut raw = mavlink_core::MAVLinkV2MessageRaw::new();
        raw.serialize_message(header, msg);
        out.extend_from_slice(raw.raw_bytes());
        return;
    };
    push_v2(out, header, sys, 0, msg.message_id(), |buf| msg.ser(MavlinkVersion::V2, buf));
}

/// Appends one MAVLink 2 frame to `out`: the header, the payload that `write` puts into
/// the buffer it is given (returning its length, trailing zeros already dropped), and the
/// checksum over both. A signature, when `incompat` says one follows, is the caller's.
fn push_v2(
    out: &mut Vec<u8>,
    header: MavHeader,
    sys: u8,
    incompat: u8,
    id: u32,
    write: impl FnOnce(&mut [u8]) -> usize,
) {
    let idb = id.to_le_bytes();
    let start = out.len();
    out.extend_from_slice(&[STX_V2, 0, incompat, 0, header.sequence, sys, header.component_id, idb[0], idb[1], idb[2]]);
    let body = out.len();
    out.resize(body + mavlink_core::consts::MAX_PAYLOAD_LEN, 0);
    let len = write(&mut out[body..]);
    out.truncate(body + len);
    out[start + 1] = len as u8;
    let crc = crc::frame_crc(&out[start + 1..], Msg::extra_crc(id));
    out.extend_from_slice(&crc.to_le_bytes());
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::wire::MavId;
    use crate::wire::dialect::{own, std_msgs};
    use proptest::prelude::*;

    fn heartbeat() -> Msg {
        Msg::Std(std_msgs::MavMessage::HEARTBEAT(std_msgs::HEARTBEAT_DATA {
            custom_mode: 0x0004_0000 | (4 << 24),
            mavtype: std_msgs::MavType::MAV_TYPE_QUADROTOR,
            autopilot: std_msgs::MavAutopilot::MAV_AUTOPILOT_PX4,
            base_mode: std_msgs::MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
            system_status: std_msgs::MavState::MAV_STATE_STANDBY,
            mavlink_version: 3,
        }))
    }

    fn hdr(seq: u8) -> MavHeader {
        MavHeader { system_id: 1, component_id: 1, sequence: seq }
    }

    proptest! {
        // Issue #16: the encoder writes the bytes mavlink_core's serialize_message writes,
        // for messages with and without trailing zeros, every kind the sim streams most.
        #[test]
        fn the_encoder_writes_what_mavlink_core_writes(
            v in prop::array::uniform3(-50.0..50.0f32),
            zeros in any::<bool>(),
            seq: u8, sys in 0u32..300, comp: u8, t: u64,
        ) {
            use crate::wire::messages as wm;
            let v = if zeros { [0.0; 3] } else { v };
            let msgs = [
                heartbeat(),
                wm::odometry(t, v, [1.0, v[0], 0.0, v[2]], v, v),
                wm::position_target_local_ned(MavId::new(1, 1), v, v[1]),
                wm::set_message_interval(MavId::new(1, 1), 331, v[0]),
                wm::statustext(std_msgs::MavSeverity::MAV_SEVERITY_WARNING, "fieldpilot: no progress")[0].clone(),
                Msg::Std(std_msgs::MavMessage::OBSTACLE_DISTANCE(std_msgs::OBSTACLE_DISTANCE_DATA {
                    time_usec: t,
                    distances: std::array::from_fn(|k| if zeros { 0 } else { (k as u16) * 7 }),
                    increment: 5,
                    min_distance: 10,
                    max_distance: 400,
                    ..Default::default()
                })),
            ];
            let header = MavHeader { system_id: sys, component_id: comp, sequence: seq };
            for m in &msgs {
                let mut raw = mavlink_core::MAVLinkV2MessageRaw::new();
                raw.serialize_message(header, m);
                let mut out = vec![0xAA];
                encode_v2_into(header, m, &mut out);
                prop_assert_eq!(&out[1..], raw.raw_bytes());
                prop_assert_eq!(encode_v2(header, m), raw.raw_bytes().to_vec());
            }
        }
    }

    #[test]
    fn round_trip_standard_and_own_messages_in_one_datagram() {
        let own = Msg::Own(own::MavMessage::FIELDPILOT_MOTOR_SETPOINT(own::FIELDPILOT_MOTOR_SETPOINT_DATA {
            time_boot_ms: 1234,
            target_system: 1,
            target_component: 1,
            count: 4,
            flags: own::FieldpilotMotorSetpointFlags::empty(),
            motors: [0.5, 0.25, 1.0, 0.0, f32::NAN, f32::NAN, f32::NAN, f32::NAN],
        }));
        let mut buf = encode_v2(hdr(7), &heartbeat());
        buf.extend(encode_v2(hdr(8), &own));
        let mut out = Vec::new();
        let st = decode(&buf, &mut out);
        assert_eq!(st, RxStats { frames: 2, ..RxStats::default() });
        assert_eq!(out[0].msg, heartbeat());
        assert_eq!(out[0].header.sequence, 7);
        let Msg::Own(own::MavMessage::FIELDPILOT_MOTOR_SETPOINT(m)) = &out[1].msg else { panic!("{:?}", out[1]) };
        assert_eq!(m.time_boot_ms, 1234);
        assert_eq!(&m.motors[..4], &[0.5, 0.25, 1.0, 0.0]);
        assert!(m.motors[4].is_nan());
    }

    #[test]
    fn corrupt_truncated_and_unknown_frames_are_counted_not_decoded() {
        let good = encode_v2(hdr(1), &heartbeat());
        // A flipped payload byte: CRC error, then the next good frame is still found.
        let mut bad = good.clone();
        bad[12] ^= 0x55;
        let mut buf = bad.clone();
        buf.extend(&good);
        let mut out = Vec::new();
        let st = decode(&buf, &mut out);
        assert_eq!((st.frames, st.crc_errors), (1, 1));
        // Truncated.
        out.clear();
        let st = decode(&good[..good.len() - 3], &mut out);
        assert_eq!((st.frames, st.truncated), (0, 1));
        // A frame cut short in front of a whole one does not hide it.
        out.clear();
        let mut buf = good[..good.len() - 5].to_vec();
        buf.extend(&good);
        let st = decode(&buf, &mut out);
        assert_eq!(st.frames, 1);
        assert!(st.truncated + st.crc_errors >= 1, "{st:?}");
        // Unknown id 40000 with a plausible layout.
        let mut unk = good.clone();
        unk[7] = 0x40;
        unk[8] = 0x9c;
        out.clear();
        let st = decode(&unk, &mut out);
        assert_eq!((st.frames, st.unknown_ids), (0, 1));
    }

    #[test]
    fn a_command_the_dialect_does_not_know_is_kept_and_can_be_answered() {
        // COMMAND_LONG with command 42999 (not in the XML), built from a known command's bytes.
        let known = Msg::Std(std_msgs::MavMessage::COMMAND_LONG(std_msgs::COMMAND_LONG_DATA {
            command: std_msgs::MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            target_system: 1,
            target_component: 1,
            ..std_msgs::COMMAND_LONG_DATA::default()
        }));
        let mut f = encode_v2(MavHeader { system_id: 245, component_id: 190, sequence: 9 }, &known);
        let len = usize::from(f[1]);
        let mut payload = f[10..10 + len].to_vec();
        payload.resize(33, 0);
        payload[28..30].copy_from_slice(&42999u16.to_le_bytes());
        f.truncate(10);
        f[1] = 33;
        f.extend_from_slice(&payload);
        let crc = mavlink_core::calculate_crc(&f[1..], Msg::extra_crc(76));
        f.extend_from_slice(&crc.to_le_bytes());
        let (mut out, mut unknown) = (Vec::new(), Vec::new());
        let st = decode_link(&f, &mut out, &mut unknown, None);
        assert_eq!((st.frames, st.parse_errors), (0, 1));
        assert_eq!(unknown.len(), 1);
        assert_eq!((unknown[0].command, unknown[0].target_system, unknown[0].target_component), (42999, 1, 1));
        // The answer decodes as a COMMAND_ACK frame with a valid CRC; rust-mavlink cannot hold
        // the id either, so it counts as a bad payload here, while pymavlink reads it (tested
        // in tools/test_sim.py).
        let ack = encode_unknown_command_ack(hdr(1), &unknown[0], 3, None);
        assert_eq!(ack[7], 77);
        assert_eq!(u16::from_le_bytes([ack[10], ack[11]]), 42999);
        assert_eq!(ack[12], 3);
        let st = decode(&ack, &mut out);
        assert_eq!((st.crc_errors, st.parse_errors), (0, 1));
        let key = [7u8; 32];
        let signed = encode_unknown_command_ack(hdr(2), &unknown[0], 3, Some(&Signing::new(key, 0)));
        let st = decode_link(&signed, &mut out, &mut Vec::new(), Some(&Signing::new(key, 1)));
        assert_eq!((st.bad_signatures, st.parse_errors), (0, 1), "signature verified");
    }

    #[test]
    fn signed_frames_verify_with_the_key_and_nothing_else_gets_through() {
        let key = Signing::key_from_file_text("correct horse battery staple\n").unwrap();
        let (tx, rx) = (Signing::new(key, 3), Signing::new(key, 0));
        let mut out = Vec::new();
        // Signed with the key: accepted.
        let a = tx.encode(hdr(1), &heartbeat());
        assert_eq!(a[2] & 1, 1, "IFLAG_SIGNED");
        assert_eq!(decode_link(&a, &mut out, &mut Vec::new(), Some(&rx)).frames, 1);
        assert!(out[0].signed);
        // The same frame again (a replay): refused.
        let st = decode_link(&a, &mut out, &mut Vec::new(), Some(&rx));
        assert_eq!((st.frames, st.bad_signatures), (0, 1));
        // Another key, or a flipped signature byte: refused.
        let other = Signing::new(Signing::key_from_file_text(&"ab".repeat(32)).unwrap(), 3);
        let st = decode_link(&other.encode(hdr(2), &heartbeat()), &mut out, &mut Vec::new(), Some(&rx));
        assert_eq!((st.frames, st.bad_signatures), (0, 1));
        let mut b = tx.encode(hdr(3), &heartbeat());
        let n = b.len();
        b[n - 1] ^= 1;
        assert_eq!(decode_link(&b, &mut out, &mut Vec::new(), Some(&rx)).bad_signatures, 1);
        // Unsigned: refused, except HEARTBEAT and RADIO_STATUS (PX4's list); without signing
        // everything passes.
        let ping = Msg::Std(std_msgs::MavMessage::PARAM_REQUEST_LIST(std_msgs::PARAM_REQUEST_LIST_DATA::default()));
        let st = decode_link(&encode_v2(hdr(4), &ping), &mut out, &mut Vec::new(), Some(&rx));
        assert_eq!((st.frames, st.unsigned), (0, 1));
        assert_eq!(decode_link(&encode_v2(hdr(4), &heartbeat()), &mut out, &mut Vec::new(), Some(&rx)).frames, 1);
        let radio = Msg::Std(std_msgs::MavMessage::RADIO_STATUS(std_msgs::RADIO_STATUS_DATA::default()));
        assert_eq!(decode_link(&encode_v2(hdr(5), &radio), &mut out, &mut Vec::new(), Some(&rx)).frames, 1);
        assert_eq!(decode(&tx.encode(hdr(6), &heartbeat()), &mut out).frames, 1);
        // Key files: 64 hex digits are the key; anything else is hashed; empty is an error.
        assert_eq!(Signing::key_from_file_text(&"0f".repeat(32)).unwrap(), [0x0f; 32]);
        assert_ne!(Signing::key_from_file_text("0f").unwrap(), [0x0f; 32]);
        assert!(Signing::key_from_file_text(" \n").is_err());
        assert!(!format!("{rx:?}").contains("15"), "the key is not printed");
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 2000, ..ProptestConfig::default() })]
        #[test]
        fn random_bytes_never_panic_and_are_accounted_for(bytes in proptest::collection::vec(any::<u8>(), 0..600)) {
            let mut out = Vec::new();
            let st = decode(&bytes, &mut out);
            prop_assert_eq!(st.frames as usize, out.len());
            prop_assert!(st.skipped_bytes as usize <= bytes.len());
        }

        #[test]
        fn a_valid_frame_survives_garbage_around_it(pre in proptest::collection::vec(0u8..0xF0, 0..50), post in proptest::collection::vec(any::<u8>(), 0..50)) {
            let mut buf = pre.clone();
            buf.extend(encode_v2(hdr(3), &heartbeat()));
            buf.extend(&post);
            let mut out = Vec::new();
            decode(&buf, &mut out);
            prop_assert!(out.iter().any(|f| f.msg == heartbeat()));
        }
    }
}
