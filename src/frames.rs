//! The one place where the paper's frames meet MAVLink's.
//!
//! | inside fieldpilot              | MAVLink                         |
//! |--------------------------------|---------------------------------|
//! | world ENU: x east, y north, z up | LOCAL_NED: x north, y east, z down |
//! | body FLU: x forward, y left, z up | BODY_FRD: x forward, y right, z down |
//! | yaw from east, counter-clockwise | yaw from north, clockwise       |
//!
//! `p_ned = (p_enu.y, p_enu.x, −p_enu.z)` and `v_frd = (v_flu.x, −v_flu.y, −v_flu.z)`;
//! both maps are their own inverse. Attitudes convert as
//! `R_ned←frd = R_ned←enu · R_enu←flu · R_flu←frd`. A positive pitch in NED/FRD is
//! nose up, as PX4 reports it; a positive pitch in the paper's frame is nose down.

use crate::math::{Vec3, wrap_pi};
use nalgebra::{Matrix3, Rotation3, UnitQuaternion};

/// World ENU vector → LOCAL_NED vector (also NED → ENU: the map is an involution).
pub fn enu_to_ned(v: &Vec3) -> Vec3 {
    Vec3::new(v.y, v.x, -v.z)
}

/// LOCAL_NED vector → world ENU vector.
pub fn ned_to_enu(v: &Vec3) -> Vec3 {
    enu_to_ned(v)
}

/// Body FLU vector → body FRD vector (also FRD → FLU).
pub fn flu_to_frd(v: &Vec3) -> Vec3 {
    Vec3::new(v.x, -v.y, -v.z)
}

/// Body FRD vector → body FLU vector.
pub fn frd_to_flu(v: &Vec3) -> Vec3 {
    flu_to_frd(v)
}

fn ned_from_enu() -> UnitQuaternion<f64> {
    let m = Matrix3::new(0.0, 1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, -1.0);
    UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(m))
}

fn flu_from_frd() -> UnitQuaternion<f64> {
    let m = Matrix3::new(1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, -1.0);
    UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(m))
}

/// Attitude body-FLU → world-ENU to attitude body-FRD → LOCAL_NED (the `q` of
/// ATTITUDE_QUATERNION and SET_ATTITUDE_TARGET; MAVLink sends it in w, x, y, z order).
pub fn attitude_enu_flu_to_ned_frd(q_enu_flu: &UnitQuaternion<f64>) -> UnitQuaternion<f64> {
    ned_from_enu() * q_enu_flu * flu_from_frd()
}

/// Attitude body-FRD → LOCAL_NED to attitude body-FLU → world-ENU.
pub fn attitude_ned_frd_to_enu_flu(q_ned_frd: &UnitQuaternion<f64>) -> UnitQuaternion<f64> {
    // Both constant rotations are 180° rotations, hence self-inverse.
    ned_from_enu() * q_ned_frd * flu_from_frd()
}

/// Yaw (rad) measured from east counter-clockwise → yaw from north clockwise, in (−π, π].
pub fn yaw_enu_to_ned(yaw_enu: f64) -> f64 {
    wrap_pi(std::f64::consts::FRAC_PI_2 - yaw_enu)
}

/// Yaw from north clockwise → yaw from east counter-clockwise, in (−π, π].
pub fn yaw_ned_to_enu(yaw_ned: f64) -> f64 {
    yaw_enu_to_ned(yaw_ned)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::{euler_zyx, quaternion_from_euler_zyx};
    use proptest::prelude::*;

    fn vec3() -> impl Strategy<Value = Vec3> {
        (-1e3..1e3f64, -1e3..1e3f64, -1e3..1e3f64).prop_map(|(x, y, z)| Vec3::new(x, y, z))
    }

    proptest! {
        #[test]
        fn vector_maps_are_involutions(v in vec3()) {
            prop_assert_eq!(ned_to_enu(&enu_to_ned(&v)), v);
            prop_assert_eq!(frd_to_flu(&flu_to_frd(&v)), v);
        }

        #[test]
        fn attitude_map_round_trips(r in -3.1..3.1f64, p in -1.5..1.5f64, y in -3.1..3.1f64) {
            let q = quaternion_from_euler_zyx(r, p, y);
            let back = attitude_ned_frd_to_enu_flu(&attitude_enu_flu_to_ned_frd(&q));
            prop_assert!(back.angle_to(&q) < 1e-9);
        }

        #[test]
        fn attitude_map_agrees_with_vector_maps(r in -3.1..3.1f64, p in -1.5..1.5f64, y in -3.1..3.1f64, v in vec3()) {
            // A body vector rotated into the world must be the same physical vector in both conventions.
            let q = quaternion_from_euler_zyx(r, p, y);
            let q_ned = attitude_enu_flu_to_ned_frd(&q);
            let world_enu = q * v;
            let world_ned = q_ned * flu_to_frd(&v);
            prop_assert!((enu_to_ned(&world_enu) - world_ned).norm() < 1e-9 * (1.0 + v.norm()));
        }

        #[test]
        fn yaw_map_is_involution(y in -10.0..10.0f64) {
            let back = yaw_ned_to_enu(yaw_enu_to_ned(y));
            prop_assert!(crate::math::wrap_pi(back - y).abs() < 1e-12);
        }
    }

    #[test]
    fn euler_signs_across_the_boundary() {
        // Paper frame: positive pitch = nose down. NED/FRD (PX4): positive pitch = nose up.
        let (r, p, y) = (0.2, 0.3, 0.4);
        let q_ned = attitude_enu_flu_to_ned_frd(&quaternion_from_euler_zyx(r, p, y));
        let (rn, pn, yn) = euler_zyx(&q_ned);
        assert!((rn - r).abs() < 1e-12, "roll keeps its sign");
        assert!((pn + p).abs() < 1e-12, "pitch flips sign");
        assert!((yn - yaw_enu_to_ned(y)).abs() < 1e-12, "yaw becomes pi/2 - yaw");
        // Nose down in the paper's frame: the body x axis points below the horizon.
        let nose = quaternion_from_euler_zyx(0.0, 0.3, 0.0) * Vec3::x();
        assert!(nose.z < 0.0);
    }

    #[test]
    fn level_east_facing_is_yaw_90_in_ned() {
        let q_ned = attitude_enu_flu_to_ned_frd(&UnitQuaternion::identity());
        let (r, p, y) = euler_zyx(&q_ned);
        assert!(r.abs() < 1e-12 && p.abs() < 1e-12);
        assert!((y - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
    }
}
