//! What the bridge sends to fly: the controller's desired attitude and thrust as
//! SET_ATTITUDE_TARGET (type_mask 7: attitude + thrust, the combination PX4 OFFBOARD and
//! ArduPilot GUIDED take), or its motor commands as FIELDPILOT_MOTOR_SETPOINT, each stamped
//! with the state's time_boot_ms so a lockstep simulator advances once per answer; and
//! FIELDPILOT_APF_STATUS, what the APF is doing. A value that is not finite is never sent.

use crate::control::apf::{ApfOutput, ApfVariant};
use crate::frames::{attitude_enu_flu_to_ned_frd, enu_to_ned};
use crate::math::Vec3;
use crate::vehicle::{MotorCommand, Quadrotor, Wrench};
use crate::wire::Msg;
use crate::wire::dialect::{own, std_msgs as m};
use nalgebra::Matrix3;
use nalgebra::UnitQuaternion;

/// The tilt of `q` limited to `max` (heading kept).
pub(super) fn limit_tilt(q: &UnitQuaternion<f64>, max: f64) -> UnitQuaternion<f64> {
    let z = q * Vec3::z();
    let tilt = z.z.clamp(-1.0, 1.0).acos();
    if tilt <= max {
        return *q;
    }
    let axis = Vec3::z().cross(&z);
    let yaw = q.euler_angles().2;
    let Some(axis) = nalgebra::Unit::try_new(axis, 1e-12) else { return *q };
    let tilt_q = UnitQuaternion::from_axis_angle(&axis, max);
    tilt_q * UnitQuaternion::from_euler_angles(0.0, 0.0, yaw)
}

/// SET_ATTITUDE_TARGET for the desired attitude `r_d` (body FLU → ENU) and the wrench's
/// thrust, tilt limited to `max_tilt_rad`, thrust normalised to the vehicle's maximum; `None`
/// when anything is not finite.
pub(super) fn attitude_target(
    r_d: &Matrix3<f64>,
    w: &Wrench,
    model: &Quadrotor,
    max_tilt_rad: f64,
    boot_ms: u32,
    target_system: u8,
) -> Option<Msg> {
    // nalgebra's `from_matrix` iterates until it converges, which a non-finite matrix never
    // does (found by the long fuzz run): bounded, and refused below.
    let finite = r_d.iter().all(|x| x.is_finite());
    let r = if finite {
        nalgebra::Rotation3::from_matrix_eps(r_d, f64::EPSILON, 100, nalgebra::Rotation3::identity())
    } else {
        nalgebra::Rotation3::identity()
    };
    let q = limit_tilt(&UnitQuaternion::from_rotation_matrix(&r), max_tilt_rad);
    let max_thrust = model.params().rotor.thrust_to_weight * model.params().weight_n();
    let thrust = (w.thrust_n / max_thrust).clamp(0.0, 1.0);
    let q_ned = attitude_enu_flu_to_ned_frd(&q);
    let qv = [q_ned.w as f32, q_ned.i as f32, q_ned.j as f32, q_ned.k as f32];
    if !(finite && qv.iter().all(|x| x.is_finite()) && thrust.is_finite()) {
        return None;
    }
    use m::AttitudeTargetTypemask as T;
    Some(Msg::Std(m::MavMessage::SET_ATTITUDE_TARGET(m::SET_ATTITUDE_TARGET_DATA {
        time_boot_ms: boot_ms,
        q: qv,
        body_roll_rate: 0.0,
        body_pitch_rate: 0.0,
        body_yaw_rate: 0.0,
        thrust: thrust as f32,
        target_system,
        target_component: 1,
        type_mask: T::ATTITUDE_TARGET_TYPEMASK_BODY_ROLL_RATE_IGNORE
            | T::ATTITUDE_TARGET_TYPEMASK_BODY_PITCH_RATE_IGNORE
            | T::ATTITUDE_TARGET_TYPEMASK_BODY_YAW_RATE_IGNORE,
        thrust_body: [0.0; 3],
    })))
}

/// FIELDPILOT_MOTOR_SETPOINT for motor command `cmd`, each motor 0..1 of the PWM range;
/// `None` when a value is not finite.
pub(super) fn motor_setpoint(cmd: MotorCommand, model: &Quadrotor, boot_ms: u32, target_system: u8) -> Option<Msg> {
    let mp = &model.params().motor;
    let pwm = match cmd {
        MotorCommand::Pwm(u) => u,
        MotorCommand::Rpm(r) => r.map(|x| model.params().rpm_to_pwm(x)),
    };
    let u = pwm.map(|x| ((x - mp.pwm_min) / (mp.pwm_max - mp.pwm_min)).clamp(0.0, 1.0));
    if !u.iter().all(|x| x.is_finite()) {
        return None;
    }
    let mut motors = [f32::NAN; 8];
    for (k, x) in u.iter().enumerate() {
        motors[k] = *x as f32;
    }
    Some(Msg::Own(own::MavMessage::FIELDPILOT_MOTOR_SETPOINT(own::FIELDPILOT_MOTOR_SETPOINT_DATA {
        time_boot_ms: boot_ms,
        target_system,
        target_component: 1,
        count: 4,
        flags: own::FieldpilotMotorSetpointFlags::FIELDPILOT_MOTOR_SETPOINT_FLAGS_LOCKSTEP,
        motors,
    })))
}

/// FIELDPILOT_APF_STATUS: the goal pushed by the repulsion, the repulsive force, the target
/// velocity (all NED), the nearest obstacle and how many are in range.
pub(super) fn apf_status(
    boot_ms: u32,
    goal: Vec3,
    o: &ApfOutput,
    nearest_m: f64,
    obstacle_count: usize,
    variant: ApfVariant,
) -> Msg {
    let pushed = goal + Vec3::new(o.repulsive_force.x, o.repulsive_force.y, 0.0);
    let ned = |v: Vec3| {
        let n = enu_to_ned(&v);
        [n.x as f32, n.y as f32, n.z as f32]
    };
    let variant = match variant {
        ApfVariant::Full => own::FieldpilotApfVariant::FIELDPILOT_APF_VARIANT_FULL,
        ApfVariant::NoRadialCancellation => own::FieldpilotApfVariant::FIELDPILOT_APF_VARIANT_NO_RADIAL_CANCELLATION,
        ApfVariant::NoVelocity => own::FieldpilotApfVariant::FIELDPILOT_APF_VARIANT_NO_VELOCITY,
    };
    Msg::Own(own::MavMessage::FIELDPILOT_APF_STATUS(own::FIELDPILOT_APF_STATUS_DATA {
        time_boot_ms: boot_ms,
        pushed_target: ned(pushed),
        repulsive_force: ned(o.repulsive_force),
        target_velocity: ned(o.target_velocity),
        nearest_obstacle_distance: if nearest_m.is_finite() { nearest_m as f32 } else { f32::NAN },
        obstacle_count: obstacle_count.min(255) as u8,
        variant,
    }))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tilt_is_limited_and_heading_kept() {
        let q = UnitQuaternion::from_euler_angles(0.9, 0.0, 0.4);
        let l = limit_tilt(&q, 0.6);
        let z = l * Vec3::z();
        assert!((z.z.acos() - 0.6).abs() < 1e-9);
        assert!((l.euler_angles().2 - 0.4).abs() < 1e-2);
        let small = UnitQuaternion::from_euler_angles(0.1, 0.0, 0.4);
        assert_eq!(limit_tilt(&small, 0.6), small);
    }
}
