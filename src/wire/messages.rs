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
