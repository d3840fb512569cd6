//! Builders of the messages more than one part of fieldpilot sends, with every field
//! explicit (rust-mavlink's `Default` of HEARTBEAT sets SAFETY_ARMED in base_mode).

use super::MavId;
use super::dialect::{Msg, std_msgs};

/// Characters one STATUSTEXT holds.
pub const STATUSTEXT_LEN: usize = 50;

/// STATUSTEXT of `text`, as many messages as it takes (MAVLink 2's id/chunk_seq, as PX4's
/// `streams/STATUSTEXT.hpp` sends long text): up to 50 bytes, one message with id 0 ("the only
/// chunk"); longer, 50-byte chunks with chunk_seq 0, 1, … sharing one nonzero id, the last
/// one ending in a NUL (an empty last chunk when the text is a multiple of 50 bytes). The id
/// is a hash of the text, not a counter: a sender's chunks go out back to back, so two texts
/// never interleave, and the function stays pure.
pub fn statustext(severity: std_msgs::MavSeverity, text: &str) -> Vec<Msg> {
    let bytes = text.as_bytes();
    let one = |chunk: &[u8], id: u16, chunk_seq: u8| {
        let mut b = [0u8; STATUSTEXT_LEN];
        b[..chunk.len()].copy_from_slice(chunk);
        Msg::Std(std_msgs::MavMessage::STATUSTEXT(std_msgs::STATUSTEXT_DATA {
            severity,
            text: b.into(),
            id,
            chunk_seq,
        }))
    };
    if bytes.len() <= STATUSTEXT_LEN {
        return vec![one(bytes, 0, 0)];
    }
    // FNV-1a, folded to 16 bits; 0 is reserved for single messages.
    let h = bytes.iter().fold(0x811c_9dc5u32, |h, b| (h ^ u32::from(*b)).wrapping_mul(0x0100_0193));
    let id = ((h >> 16) ^ (h & 0xffff)) as u16;
    let id = if id == 0 { 1 } else { id };
    // chunk_seq is a u8: at most 255 full chunks plus the terminating one.
    let bytes = &bytes[..bytes.len().min(255 * STATUSTEXT_LEN)];
    let mut out: Vec<Msg> = bytes.chunks(STATUSTEXT_LEN).enumerate().map(|(k, c)| one(c, id, k as u8)).collect();
    if bytes.len().is_multiple_of(STATUSTEXT_LEN) {
        out.push(one(&[], id, (bytes.len() / STATUSTEXT_LEN) as u8));
    }
    out
}

/// A parameter name as MAVLink's 16-byte `param_id` (NUL-padded, cut at 16).
pub fn param_id(name: &str) -> [u8; 16] {
    let mut id = [0u8; 16];
    for (b, c) in id.iter_mut().zip(name.bytes()) {
        *b = c;
    }
    id
}

/// The text of a STATUSTEXT chunk (up to its first NUL) and whether it is the last chunk.
pub fn statustext_chunk(s: &std_msgs::STATUSTEXT_DATA) -> (String, bool) {
    let bytes: Vec<u8> = s.text.iter().copied().take_while(|b| *b != 0).collect();
    let last = s.id == 0 || bytes.len() < STATUSTEXT_LEN;
    (String::from_utf8_lossy(&bytes).into_owned(), last)
}

/// Puts chunked STATUSTEXT back together per sender: [`TextAssembler::push`] returns the whole
/// text when its last chunk arrives (at once for a single message). Partial texts are kept
/// for at most 16 senders' ids; a chunk lost on the way leaves its text out.
#[derive(Debug, Default, Clone)]
pub struct TextAssembler {
    open: Vec<((MavId, u16), u8, String)>,
}

impl TextAssembler {
    /// Adds a chunk from `from`.
    pub fn push(&mut self, from: MavId, s: &std_msgs::STATUSTEXT_DATA) -> Option<String> {
        let (text, last) = statustext_chunk(s);
        if s.id == 0 {
            return Some(text);
        }
        let key = (from, s.id);
        let k = match self.open.iter().position(|o| o.0 == key) {
            Some(k) if s.chunk_seq == self.open[k].1 + 1 => k,
            _ if s.chunk_seq == 0 => {
                self.open.retain(|o| o.0 != key);
                if self.open.len() >= 16 {
                    self.open.remove(0);
                }
                self.open.push((key, 0, String::new()));
                self.open.len() - 1
            }
            _ => return None,
        };
        self.open[k].1 = s.chunk_seq;
        self.open[k].2.push_str(&text);
        last.then(|| self.open.remove(k).2)
    }
}

/// ODOMETRY as PX4 (and `fieldpilot sim`) sends it: position in LOCAL_NED, attitude
/// quaternion (w, x, y, z) NED → body FRD, velocity and body rates in BODY_FRD, covariances
/// unknown (first element NaN, as the message defines), quality 100.
pub fn odometry(
    time_usec: u64,
    position_ned: [f32; 3],
    q: [f32; 4],
    velocity_frd: [f32; 3],
    rates_frd: [f32; 3],
) -> Msg {
    let mut cov = [0.0f32; 21];
    cov[0] = f32::NAN;
    Msg::Std(std_msgs::MavMessage::ODOMETRY(std_msgs::ODOMETRY_DATA {
        time_usec,
        x: position_ned[0],
        y: position_ned[1],
        z: position_ned[2],
        q,
        vx: velocity_frd[0],
        vy: velocity_frd[1],
        vz: velocity_frd[2],
        rollspeed: rates_frd[0],
        pitchspeed: rates_frd[1],
        yawspeed: rates_frd[2],
        pose_covariance: cov,
        velocity_covariance: cov,
        frame_id: std_msgs::MavFrame::MAV_FRAME_LOCAL_NED,
        child_frame_id: std_msgs::MavFrame::MAV_FRAME_BODY_FRD,
        reset_counter: 0,
        estimator_type: std_msgs::MavEstimatorType::MAV_ESTIMATOR_TYPE_NAIVE,
        quality: 100,
    }))
}

/// Fills ODOMETRY's covariances from an estimate's variances (NED, m², (m/s)², rad²): the
/// diagonals of the upper-triangular 6 × 6 matrices (row-major: x, y, z, roll, pitch, yaw at
/// indices 0, 6, 11, 15, 18, 20), zero off the diagonal. The velocity's are given in the world
/// axes, which for a horizontally isotropic estimate are the body's too.
pub fn odometry_covariance(
    o: &mut std_msgs::ODOMETRY_DATA,
    pos_var_ned: crate::math::Vec3,
    vel_var_ned: crate::math::Vec3,
    (att_var, rate_var): (f64, f64),
    estimator_type: std_msgs::MavEstimatorType,
) {
    let fill = |c: &mut [f32; 21], a: crate::math::Vec3, b: f64| {
        *c = [0.0; 21];
        for (k, v) in [0usize, 6, 11].into_iter().zip(a.iter()) {
            c[k] = *v as f32;
        }
        for k in [15usize, 18, 20] {
            c[k] = b as f32;
        }
    };
    fill(&mut o.pose_covariance, pos_var_ned, att_var);
    fill(&mut o.velocity_covariance, vel_var_ned, rate_var);
    o.estimator_type = estimator_type;
}

/// A PX4 quadrotor's HEARTBEAT with every field explicit (rust-mavlink's `Default` sets
/// SAFETY_ARMED in base_mode): PX4's custom_mode (main mode in byte 2, sub mode in byte 3).
pub fn px4_heartbeat(custom_mode: u32, base_mode: std_msgs::MavModeFlag, system_status: std_msgs::MavState) -> Msg {
    Msg::Std(std_msgs::MavMessage::HEARTBEAT(std_msgs::HEARTBEAT_DATA {
        custom_mode,
        mavtype: std_msgs::MavType::MAV_TYPE_QUADROTOR,
        autopilot: std_msgs::MavAutopilot::MAV_AUTOPILOT_PX4,
        base_mode,
        system_status,
        mavlink_version: 3,
    }))
}

/// COMMAND_LONG `command` with params `p`, for `target` (system, component).
pub fn command_long(target: MavId, command: std_msgs::MavCmd, p: [f32; 7]) -> Msg {
    Msg::Std(std_msgs::MavMessage::COMMAND_LONG(std_msgs::COMMAND_LONG_DATA {
        param1: p[0],
        param2: p[1],
        param3: p[2],
        param4: p[3],
        param5: p[4],
        param6: p[5],
        param7: p[6],
        command,
        target_system: target.system,
        target_component: target.component,
        confirmation: 0,
    }))
}

/// SET_MESSAGE_INTERVAL of message `id` to `interval_us` (µs; 0 = default, −1 = off), for
/// `target`.
pub fn set_message_interval(target: MavId, id: u32, interval_us: f32) -> Msg {
    command_long(
        target,
        std_msgs::MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
        [id as f32, interval_us, 0.0, 0.0, 0.0, 0.0, 0.0],
    )
}

/// SET_POSITION_TARGET_LOCAL_NED with a position only (type_mask 0x09F8: velocity,
/// acceleration and yaw rate ignored) in LOCAL_NED (m), for `target`; yaw NaN = keep.
pub fn position_target_local_ned(target: MavId, position_ned_m: [f32; 3], yaw_rad: f32) -> Msg {
    Msg::Std(std_msgs::MavMessage::SET_POSITION_TARGET_LOCAL_NED(std_msgs::SET_POSITION_TARGET_LOCAL_NED_DATA {
        time_boot_ms: 0,
        x: position_ned_m[0],
        y: position_ned_m[1],
        z: position_ned_m[2],
        vx: 0.0,
        vy: 0.0,
        vz: 0.0,
        afx: 0.0,
        afy: 0.0,
        afz: 0.0,
        yaw: yaw_rad,
        yaw_rate: 0.0,
        target_system: target.system,
        target_component: target.component,
        coordinate_frame: std_msgs::MavFrame::MAV_FRAME_LOCAL_NED,
        type_mask: std_msgs::PositionTargetTypemask::from_bits_truncate(0x09F8),
    }))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn chunks(msgs: &[Msg]) -> Vec<(u16, u8, String, bool)> {
        msgs.iter()
            .map(|m| match m {
                Msg::Std(std_msgs::MavMessage::STATUSTEXT(s)) => {
                    let (t, last) = statustext_chunk(s);
                    (s.id, s.chunk_seq, t, last)
                }
                other => panic!("{other:?}"),
            })
            .collect()
    }

    #[test]
    fn statustext_fits_in_one_message_or_is_chunked_with_a_shared_id() {
        let sev = std_msgs::MavSeverity::MAV_SEVERITY_INFO;
        assert_eq!(chunks(&statustext(sev, "Armed")), vec![(0, 0, "Armed".to_string(), true)]);
        let fifty = "x".repeat(50);
        assert_eq!(chunks(&statustext(sev, &fifty)), vec![(0, 0, fifty.clone(), true)]);
        // 51 bytes: two chunks, one id, the second short (so it ends in a NUL).
        let long = format!("{fifty}y");
        let c = chunks(&statustext(sev, &long));
        assert_eq!(c.len(), 2);
        assert!(c[0].0 != 0 && c[0].0 == c[1].0);
        assert_eq!((c[0].1, c[1].1), (0, 1));
        assert_eq!((c[0].3, c[1].3), (false, true));
        assert_eq!(c.iter().map(|x| x.2.as_str()).collect::<String>(), long);
        // Exactly 100 bytes: an empty terminating chunk.
        let c = chunks(&statustext(sev, &"z".repeat(100)));
        assert_eq!(c.len(), 3);
        assert_eq!(c[2].2, "");
        assert!(c[2].3);
    }

    #[test]
    fn the_assembler_returns_whole_texts_and_drops_a_text_that_lost_a_chunk() {
        let sev = std_msgs::MavSeverity::MAV_SEVERITY_INFO;
        let long = "a".repeat(70);
        let mut a = TextAssembler::default();
        let data = |m: &Msg| match m {
            Msg::Std(std_msgs::MavMessage::STATUSTEXT(s)) => s.clone(),
            _ => unreachable!(),
        };
        let parts: Vec<_> = statustext(sev, &long).iter().map(data).collect();
        assert_eq!(a.push(MavId::new(1, 1), &parts[0]), None);
        assert_eq!(a.push(MavId::new(1, 1), &parts[1]), Some(long.clone()));
        assert_eq!(a.push(MavId::new(1, 1), &data(&statustext(sev, "short")[0])), Some("short".into()));
        // The first chunk lost: nothing.
        assert_eq!(a.push(MavId::new(1, 1), &parts[1]), None);
    }
}
