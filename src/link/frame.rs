//! MAVLink v1/v2 framing for datagrams: decode every frame in a UDP payload, encode one
//! frame per message. Pure and panic-free on any input; every byte that is not part of a
//! valid, known frame is counted in [`RxStats`].
//!
//! Frame layouts (mavlink.io "Serialization"): v2 = `0xFD len incompat compat seq sys comp
//! msgid(3, LE) payload crc(2) [signature(13) if incompat & 1]`; v1 = `0xFE len seq sys comp
//! msgid payload crc(2)`. The CRC is X.25 over everything after the start byte up to the
//! end of the payload, then the message's CRC_EXTRA. v2 payloads may arrive with trailing
//! zeros truncated; the parser pads them.

use super::dialect::Msg;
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
}

impl RxStats {
    /// Everything rejected.
    pub fn rejected(&self) -> u64 {
        self.crc_errors + self.unknown_ids + self.parse_errors + self.truncated
    }

    /// Adds `o` to these counters.
    pub fn add(&mut self, o: &RxStats) {
        self.frames += o.frames;
        self.crc_errors += o.crc_errors;
        self.unknown_ids += o.unknown_ids;
        self.parse_errors += o.parse_errors;
        self.truncated += o.truncated;
        self.skipped_bytes += o.skipped_bytes;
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

/// Decodes every frame in `buf` (one UDP datagram, or a chunk of a serial stream),
/// appending them to `out`, and returns the counters. Garbage between frames is skipped.
pub fn decode(buf: &[u8], out: &mut Vec<Frame>) -> RxStats {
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
        let crc = mavlink_core::calculate_crc(&rest[1..header_len + len], Msg::extra_crc(id));
        if crc != crc_rx {
            st.crc_errors += 1;
            i += 1;
            continue;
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
            Err(_) => st.parse_errors += 1,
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
    let mut raw = mavlink_core::MAVLinkV2MessageRaw::new();
    raw.serialize_message(header, msg);
    raw.raw_bytes().to_vec()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::link::dialect::{own, std_msgs};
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
