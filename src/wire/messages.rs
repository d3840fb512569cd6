//! Builders of the messages more than one part of fieldpilot sends, with every field
//! explicit (rust-mavlink's `Default` of HEARTBEAT sets SAFETY_ARMED in base_mode).

use super::dialect::{Msg, std_msgs};

/// A STATUSTEXT (MAVLink holds 50 characters; longer text is cut there).
pub fn statustext(severity: std_msgs::MavSeverity, text: &str) -> Msg {
    let mut bytes = [0u8; 50];
    for (b, c) in bytes.iter_mut().zip(text.bytes()) {
        *b = c;
    }
    Msg::Std(std_msgs::MavMessage::STATUSTEXT(std_msgs::STATUSTEXT_DATA {
        severity,
        text: bytes.into(),
        id: 0,
        chunk_seq: 0,
    }))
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
pub fn command_long(target: (u8, u8), command: std_msgs::MavCmd, p: [f32; 7]) -> Msg {
    Msg::Std(std_msgs::MavMessage::COMMAND_LONG(std_msgs::COMMAND_LONG_DATA {
        param1: p[0],
        param2: p[1],
        param3: p[2],
        param4: p[3],
        param5: p[4],
        param6: p[5],
        param7: p[6],
        command,
        target_system: target.0,
        target_component: target.1,
        confirmation: 0,
    }))
}

/// SET_MESSAGE_INTERVAL of message `id` to `interval_us` (µs; 0 = default, −1 = off), for
/// `target`.
pub fn set_message_interval(target: (u8, u8), id: u32, interval_us: f32) -> Msg {
    command_long(
        target,
        std_msgs::MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
        [id as f32, interval_us, 0.0, 0.0, 0.0, 0.0, 0.0],
    )
}

/// SET_POSITION_TARGET_LOCAL_NED with a position only (type_mask 0x09F8: velocity,
/// acceleration and yaw rate ignored) in LOCAL_NED (m), for `target`; yaw NaN = keep.
pub fn position_target_local_ned(target: (u8, u8), position_ned_m: [f32; 3], yaw_rad: f32) -> Msg {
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
        target_system: target.0,
        target_component: target.1,
        coordinate_frame: std_msgs::MavFrame::MAV_FRAME_LOCAL_NED,
        type_mask: std_msgs::PositionTargetTypemask::from_bits_truncate(0x09F8),
    }))
}
