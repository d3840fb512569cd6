//! Offboard setpoints: what SET_ATTITUDE_TARGET, SET_POSITION_TARGET_LOCAL_NED and
//! FIELDPILOT_MOTOR_SETPOINT ask for, checked the way PX4's `mavlink_receiver.cpp` reads them,
//! and the setpoint in force with its proof-of-life time (COM_OF_LOSS_T). MAV_FRAME_BODY_NED
//! (superseded) is still sent by MAVSDK and accepted by PX4, so it is read on purpose.
#![allow(deprecated)]

use crate::frames::{attitude_ned_frd_to_enu_flu, frd_to_flu, ned_to_enu, yaw_ned_to_enu};
use crate::math::Vec3;
use crate::vehicle::RigidBodyState;
use crate::wire::dialect::{own, std_msgs as m};
use nalgebra::{Quaternion, UnitQuaternion};

/// Why a setpoint was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SetpointRejection {
    /// A NaN or infinite value in a used field.
    NonFinite,
    /// The attitude quaternion is not unit length (|‖q‖ − 1| > 1e-3).
    NonUnitQuaternion,
    /// Thrust or a motor value outside [0, 1].
    OutOfRange,
    /// A type_mask / frame combination this vehicle does not fly.
    Unsupported,
}

/// What an offboard client asked for.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) enum Setpoint {
    /// Attitude body FLU → world ENU and normalised collective thrust 0..1.
    Attitude { q: UnitQuaternion<f64>, thrust: f64 },
    /// Body rates FLU (rad/s) and normalised thrust.
    Rates { rates: Vec3, thrust: f64 },
    /// Position and/or velocity, world ENU.
    PosVel { p: Option<Vec3>, v: Option<Vec3>, yaw: Option<f64> },
    /// Per-motor commands 0..1 over the PWM range.
    Motors([f64; 4]),
}

/// |‖q‖ − 1| above this is not a unit quaternion.
const UNIT_TOLERANCE: f64 = 1e-3;

fn finite(v: &[f32]) -> bool {
    v.iter().all(|x| x.is_finite())
}

/// What became of a setpoint offered to [`Offboard::offer`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Offered {
    /// In force now.
    Taken,
    /// Older than the one in force (reordered or duplicated on the way): ignored, so a late
    /// copy never overrides a newer command.
    Stale,
    /// Refused.
    Rejected(SetpointRejection),
}

/// The offboard input of one vehicle.
#[derive(Debug, Clone, Default)]
pub(super) struct Offboard {
    setpoint: Option<Setpoint>,
    rx_s: f64,
    stamp_ms: u32,
    /// The attitude reference a rate setpoint is integrated into.
    pub(super) rate_attitude: Option<UnitQuaternion<f64>>,
    /// Lockstep gave up waiting for this vehicle's setpoints (it missed the timeout); it is
    /// waited for again as soon as it answers in time.
    pub(super) lockstep_paused: bool,
}

impl Offboard {
    /// The setpoint in force.
    pub(super) fn setpoint(&self) -> Option<Setpoint> {
        self.setpoint
    }

    /// time_boot_ms of the setpoint in force.
    pub(super) fn stamp_ms(&self) -> u32 {
        self.stamp_ms
    }

    /// A setpoint arrived no longer than `timeout_s` ago (PX4's COM_OF_LOSS_T; at least one
    /// control period).
    pub(super) fn fresh(&self, t: f64, timeout_s: f64) -> bool {
        self.setpoint.is_some() && t - self.rx_s <= timeout_s.max(0.02)
    }

    /// Offers a parsed setpoint stamped `stamp` (time_boot_ms) at simulated time `t`.
    pub(super) fn offer(&mut self, r: Result<Setpoint, SetpointRejection>, stamp: u32, t: f64) -> Offered {
        match r {
            Ok(_) if stamp < self.stamp_ms && self.setpoint.is_some() => Offered::Stale,
            Ok(sp) => {
                if !matches!(sp, Setpoint::Rates { .. }) {
                    self.rate_attitude = None;
                }
                self.setpoint = Some(sp);
                self.rx_s = t;
                self.stamp_ms = stamp;
                Offered::Taken
            }
            Err(why) => Offered::Rejected(why),
        }
    }
}

/// SET_ATTITUDE_TARGET: attitude + thrust (type_mask 7, MAVSDK's `set_attitude`) or body
/// rates + thrust (type_mask 128, `set_attitude_rate`); thrust_body and throttle-ignore are
/// not flown here.
///
/// # Errors
/// The [`SetpointRejection`].
pub(super) fn attitude(s: &m::SET_ATTITUDE_TARGET_DATA) -> Result<Setpoint, SetpointRejection> {
    use m::AttitudeTargetTypemask as T;
    let mask = s.type_mask;
    if mask.contains(T::ATTITUDE_TARGET_TYPEMASK_THRUST_BODY_SET)
        || mask.contains(T::ATTITUDE_TARGET_TYPEMASK_THROTTLE_IGNORE)
    {
        return Err(SetpointRejection::Unsupported);
    }
    if !s.thrust.is_finite() {
        return Err(SetpointRejection::NonFinite);
    }
    if !(0.0..=1.0).contains(&s.thrust) {
        return Err(SetpointRejection::OutOfRange);
    }
    let thrust = f64::from(s.thrust);
    if !mask.contains(T::ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE) {
        if !finite(&s.q) {
            return Err(SetpointRejection::NonFinite);
        }
        let q = Quaternion::new(f64::from(s.q[0]), f64::from(s.q[1]), f64::from(s.q[2]), f64::from(s.q[3]));
        if (q.norm() - 1.0).abs() > UNIT_TOLERANCE {
            return Err(SetpointRejection::NonUnitQuaternion);
        }
        let q_ned = UnitQuaternion::from_quaternion(q);
        return Ok(Setpoint::Attitude { q: attitude_ned_frd_to_enu_flu(&q_ned), thrust });
    }
    let rates_ignored = T::ATTITUDE_TARGET_TYPEMASK_BODY_ROLL_RATE_IGNORE
        | T::ATTITUDE_TARGET_TYPEMASK_BODY_PITCH_RATE_IGNORE
        | T::ATTITUDE_TARGET_TYPEMASK_BODY_YAW_RATE_IGNORE;
    if mask.intersects(rates_ignored) {
        return Err(SetpointRejection::Unsupported);
    }
    let r = [s.body_roll_rate, s.body_pitch_rate, s.body_yaw_rate];
    if !finite(&r) {
        return Err(SetpointRejection::NonFinite);
    }
    let frd = Vec3::new(f64::from(r[0]), f64::from(r[1]), f64::from(r[2]));
    if frd.norm() > 20.0 {
        return Err(SetpointRejection::OutOfRange);
    }
    Ok(Setpoint::Rates { rates: frd_to_flu(&frd), thrust })
}

/// SET_POSITION_TARGET_LOCAL_NED: position and/or velocity (no acceleration) in LOCAL_NED
/// (about `home`) or BODY_NED (about the vehicle, turned by its heading `state`).
///
/// # Errors
/// The [`SetpointRejection`].
pub(super) fn position(
    s: &m::SET_POSITION_TARGET_LOCAL_NED_DATA,
    state: &RigidBodyState,
    home: Vec3,
) -> Result<Setpoint, SetpointRejection> {
    use m::PositionTargetTypemask as T;
    let mask = s.type_mask;
    let pos_ignored = T::POSITION_TARGET_TYPEMASK_X_IGNORE
        | T::POSITION_TARGET_TYPEMASK_Y_IGNORE
        | T::POSITION_TARGET_TYPEMASK_Z_IGNORE;
    let vel_ignored = T::POSITION_TARGET_TYPEMASK_VX_IGNORE
        | T::POSITION_TARGET_TYPEMASK_VY_IGNORE
        | T::POSITION_TARGET_TYPEMASK_VZ_IGNORE;
    let acc_ignored = T::POSITION_TARGET_TYPEMASK_AX_IGNORE
        | T::POSITION_TARGET_TYPEMASK_AY_IGNORE
        | T::POSITION_TARGET_TYPEMASK_AZ_IGNORE;
    let use_pos = !mask.intersects(pos_ignored);
    let use_vel = !mask.intersects(vel_ignored);
    let partial = |all: T| mask.intersects(all) && !mask.contains(all);
    if partial(pos_ignored) || partial(vel_ignored) || !mask.contains(acc_ignored) || !(use_pos || use_vel) {
        return Err(SetpointRejection::Unsupported);
    }
    let body = match s.coordinate_frame {
        m::MavFrame::MAV_FRAME_LOCAL_NED => false,
        m::MavFrame::MAV_FRAME_BODY_NED => true,
        _ => return Err(SetpointRejection::Unsupported),
    };
    let yaw = if mask.contains(T::POSITION_TARGET_TYPEMASK_YAW_IGNORE) {
        None
    } else if s.yaw.is_finite() {
        Some(yaw_ned_to_enu(f64::from(s.yaw)))
    } else {
        return Err(SetpointRejection::NonFinite);
    };
    let heading = state.attitude.euler_angles().2;
    let to_world = |v_ned: Vec3| -> Vec3 {
        let enu = ned_to_enu(&v_ned);
        if body { nalgebra::Rotation3::from_axis_angle(&Vec3::z_axis(), heading) * enu } else { enu }
    };
    let p = if use_pos {
        if !finite(&[s.x, s.y, s.z]) {
            return Err(SetpointRejection::NonFinite);
        }
        let d = to_world(Vec3::new(f64::from(s.x), f64::from(s.y), f64::from(s.z)));
        Some(if body { state.position_m + d } else { home + d })
    } else {
        None
    };
    let v = if use_vel {
        if !finite(&[s.vx, s.vy, s.vz]) {
            return Err(SetpointRejection::NonFinite);
        }
        let v = to_world(Vec3::new(f64::from(s.vx), f64::from(s.vy), f64::from(s.vz)));
        if v.norm() > 10.0 {
            return Err(SetpointRejection::OutOfRange);
        }
        Some(v)
    } else {
        None
    };
    Ok(Setpoint::PosVel { p, v, yaw })
}

/// FIELDPILOT_MOTOR_SETPOINT: four motors, each 0..1 of the PWM range.
///
/// # Errors
/// The [`SetpointRejection`].
pub(super) fn motors(s: &own::FIELDPILOT_MOTOR_SETPOINT_DATA) -> Result<Setpoint, SetpointRejection> {
    if s.count != 4 {
        return Err(SetpointRejection::Unsupported);
    }
    let u = &s.motors[..4];
    if !finite(u) {
        return Err(SetpointRejection::NonFinite);
    }
    if u.iter().any(|x| !(0.0..=1.0).contains(x)) {
        return Err(SetpointRejection::OutOfRange);
    }
    Ok(Setpoint::Motors([f64::from(u[0]), f64::from(u[1]), f64::from(u[2]), f64::from(u[3])]))
}

#[cfg(test)]
mod tests {
    use super::*;
    use m::AttitudeTargetTypemask as T;

    fn att(mask: T, q: [f32; 4], thrust: f32) -> m::SET_ATTITUDE_TARGET_DATA {
        m::SET_ATTITUDE_TARGET_DATA { type_mask: mask, q, thrust, ..m::SET_ATTITUDE_TARGET_DATA::default() }
    }

    #[test]
    fn attitude_targets_are_read_as_px4_reads_them() {
        let rates = T::ATTITUDE_TARGET_TYPEMASK_BODY_ROLL_RATE_IGNORE
            | T::ATTITUDE_TARGET_TYPEMASK_BODY_PITCH_RATE_IGNORE
            | T::ATTITUDE_TARGET_TYPEMASK_BODY_YAW_RATE_IGNORE;
        // GIVEN MAVSDK's set_attitude (mask 7), level, half thrust WHEN read THEN attitude.
        assert!(matches!(attitude(&att(rates, [1.0, 0.0, 0.0, 0.0], 0.5)), Ok(Setpoint::Attitude { .. })));
        assert_eq!(attitude(&att(rates, [0.9, 0.0, 0.0, 0.0], 0.5)), Err(SetpointRejection::NonUnitQuaternion));
        assert_eq!(attitude(&att(rates, [1.0, 0.0, 0.0, 0.0], 1.5)), Err(SetpointRejection::OutOfRange));
        assert_eq!(attitude(&att(rates, [f32::NAN, 0.0, 0.0, 0.0], 0.5)), Err(SetpointRejection::NonFinite));
        // set_attitude_rate (mask 128) with rates, and a mix that ignores only some rates.
        let mut r = att(T::ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE, [0.0; 4], 0.5);
        r.body_roll_rate = 0.3;
        assert!(matches!(attitude(&r), Ok(Setpoint::Rates { .. })));
        let mixed = att(
            T::ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE | T::ATTITUDE_TARGET_TYPEMASK_BODY_ROLL_RATE_IGNORE,
            [0.0; 4],
            0.5,
        );
        assert_eq!(attitude(&mixed), Err(SetpointRejection::Unsupported));
    }

    #[test]
    fn an_older_setpoint_never_overrides_a_newer_one_and_freshness_times_out() {
        let mut o = Offboard::default();
        let level = attitude(&att(T::empty(), [1.0, 0.0, 0.0, 0.0], 0.4));
        assert_eq!(o.offer(level, 100, 0.1), Offered::Taken);
        assert_eq!(o.offer(level, 80, 0.12), Offered::Stale, "a late copy");
        assert_eq!(o.stamp_ms(), 100);
        assert!(o.fresh(1.0, 1.0) && !o.fresh(1.2, 1.0), "COM_OF_LOSS_T = 1 s after 0.1 s");
        assert_eq!(
            o.offer(Err(SetpointRejection::NonFinite), 120, 0.2),
            Offered::Rejected(SetpointRejection::NonFinite)
        );
    }

    #[test]
    fn motor_setpoints_need_four_motors_within_zero_to_one() {
        let mut s = own::FIELDPILOT_MOTOR_SETPOINT_DATA { count: 4, ..own::FIELDPILOT_MOTOR_SETPOINT_DATA::default() };
        s.motors[..4].copy_from_slice(&[0.5, 0.5, 0.5, 0.5]);
        assert!(motors(&s).is_ok());
        s.motors[2] = 1.2;
        assert_eq!(motors(&s), Err(SetpointRejection::OutOfRange));
        s.count = 6;
        assert_eq!(motors(&s), Err(SetpointRejection::Unsupported));
    }
}
