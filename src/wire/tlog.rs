//! Telemetry logs as MAVProxy, QGroundControl and pymavlink write and read them (`.tlog`):
//! each record an 8-byte big-endian UNIX time in microseconds followed by one raw MAVLink
//! frame, with no file header and no separator (MAVLINK.md 8.1).

use super::frame::{Frame, RxStats, decode};
use std::io::Write;

/// One record: its time and the frame.
#[derive(Debug, Clone, PartialEq)]
pub struct Record {
    /// UNIX time (µs).
    pub time_us: u64,
    /// The decoded frame.
    pub frame: Frame,
}

/// Appends one record (`frame` is the frame's bytes as sent or received).
///
/// # Errors
/// The writer's.
pub fn write_record(w: &mut impl Write, time_us: u64, frame: &[u8]) -> std::io::Result<()> {
    w.write_all(&time_us.to_be_bytes())?;
    w.write_all(frame)
}

/// Length of the frame starting at `b[0]` (v1 or v2, signed or not), if its header is there.
fn frame_len(b: &[u8]) -> Option<usize> {
    match *b.first()? {
        0xFD => {
            let len = usize::from(*b.get(1)?);
            let signed = b.get(2)? & 1 == 1;
            Some(12 + len + if signed { 13 } else { 0 })
        }
        0xFE => Some(8 + usize::from(*b.get(1)?)),
        _ => None,
    }
}

/// Every record of a tlog's bytes, and what the decoder made of the frames (a record whose
/// frame does not decode is counted there and skipped; a torn last record ends the log).
pub fn read(bytes: &[u8]) -> (Vec<Record>, RxStats) {
    let (mut out, mut st, mut frames) = (Vec::new(), RxStats::default(), Vec::new());
    let mut i = 0;
    while i + 8 < bytes.len() {
        let mut t = [0u8; 8];
        t.copy_from_slice(&bytes[i..i + 8]);
        let Some(n) = frame_len(&bytes[i + 8..]) else { break };
        let Some(raw) = bytes.get(i + 8..i + 8 + n) else { break };
        frames.clear();
        st.add(&decode(raw, &mut frames));
        out.extend(frames.drain(..).map(|frame| Record { time_us: u64::from_be_bytes(t), frame }));
        i += 8 + n;
    }
    (out, st)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::wire::frame::encode_v2;
    use crate::wire::messages::px4_heartbeat;
    use crate::wire::{Msg, Px4Mode};
    use mavlink::MavHeader;

    #[test]
    fn records_round_trip_and_a_torn_tail_ends_the_log() {
        let hb: Msg = px4_heartbeat(
            Px4Mode::Loiter.custom_mode(),
            crate::wire::dialect::std_msgs::MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
            crate::wire::dialect::std_msgs::MavState::MAV_STATE_STANDBY,
        );
        let mut log = Vec::new();
        for k in 0..3u8 {
            let f = encode_v2(MavHeader { system_id: 1, component_id: 1, sequence: k }, &hb);
            write_record(&mut log, 1_000_000 + u64::from(k), &f).unwrap();
        }
        let (recs, st) = read(&log);
        assert_eq!((recs.len(), st.frames), (3, 3));
        assert_eq!(recs[2].time_us, 1_000_002);
        assert_eq!(recs[1].frame.header.sequence, 1);
        let (recs, _) = read(&log[..log.len() - 4]);
        assert_eq!(recs.len(), 2);
    }
}
