//! Math shared by the whole core: the hat/vee maps (paper Eq. 2), the z-y-x Euler
//! rotation (Eq. 1) and the SO(3) attitude error (Eq. 12).
//!
//! Frames inside fieldpilot are the paper's: world z up, body x forward, z up. The
//! world is taken as ENU (x east, y north, z up) and the body as FLU (forward, left,
//! up) so that the MAVLink boundary ([`crate::frames`]) has one fixed conversion.

use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector3};

/// A 3-vector of `f64` (SI units; the frame is in the name of whatever holds it).
pub type Vec3 = Vector3<f64>;

/// Hat map, Eq. (2): `hat(a) * b == a × b`.
///
/// # Example
/// ```
/// use fieldpilot::math::{hat, Vec3};
/// let a = Vec3::new(1.0, 2.0, 3.0);
/// let b = Vec3::new(-0.5, 0.25, 4.0);
/// assert!((hat(&a) * b - a.cross(&b)).norm() < 1e-15);
/// ```
pub fn hat(a: &Vec3) -> Matrix3<f64> {
    Matrix3::new(0.0, -a.z, a.y, a.z, 0.0, -a.x, -a.y, a.x, 0.0)
}

/// Vee map, the inverse of [`hat`] on skew-symmetric matrices.
pub fn vee(m: &Matrix3<f64>) -> Vec3 {
    Vec3::new(m[(2, 1)], m[(0, 2)], m[(1, 0)])
}

/// Rotation body → world from intrinsic z-y-x Euler angles, Eq. (1):
/// `R = Rz(yaw) · Ry(pitch) · Rx(roll)`, angles in rad.
pub fn rotation_from_euler_zyx(roll: f64, pitch: f64, yaw: f64) -> Matrix3<f64> {
    let (sf, cf) = roll.sin_cos();
    let (st, ct) = pitch.sin_cos();
    let (sp, cp) = yaw.sin_cos();
    Matrix3::new(
        ct * cp,
        cp * st * sf - sp * cf,
        cp * st * cf + sp * sf,
        ct * sp,
        sp * st * sf + cp * cf,
        sp * st * cf - cp * sf,
        -st,
        sf * ct,
        cf * ct,
    )
}

/// Unit quaternion body → world from z-y-x Euler angles (rad), the same rotation as Eq. (1).
pub fn quaternion_from_euler_zyx(roll: f64, pitch: f64, yaw: f64) -> UnitQuaternion<f64> {
    UnitQuaternion::from_euler_angles(roll, pitch, yaw)
}

/// z-y-x Euler angles `(roll, pitch, yaw)` in rad of a body → world rotation; pitch in
/// [−π/2, π/2], roll and yaw in (−π, π].
pub fn euler_zyx(q: &UnitQuaternion<f64>) -> (f64, f64, f64) {
    q.euler_angles()
}

/// SO(3) attitude error, Eq. (12): `e_R = ½ (R_dᵀ R − Rᵀ R_d)^∨`.
///
/// For a small rotation error it equals the rotation vector taking `R_d` to `R`
/// expressed in the body frame; it is zero when `R == R_d`.
pub fn attitude_error(r: &Matrix3<f64>, r_d: &Matrix3<f64>) -> Vec3 {
    0.5 * vee(&(r_d.transpose() * r - r.transpose() * r_d))
}

/// Wraps an angle to (−π, π].
pub fn wrap_pi(a: f64) -> f64 {
    let two_pi = std::f64::consts::TAU;
    let mut x = a % two_pi;
    if x <= -std::f64::consts::PI {
        x += two_pi;
    } else if x > std::f64::consts::PI {
        x -= two_pi;
    }
    x
}

/// Rotation about world z by `yaw` (rad).
pub fn yaw_rotation(yaw: f64) -> Rotation3<f64> {
    Rotation3::from_axis_angle(&Vec3::z_axis(), yaw)
}

/// Whether the point `(dx, dy)` from a centre is certainly farther than `reach` from it:
/// `dx² + dy² > (reach (1 + 10⁻⁹))²`. A cheap test before `hypot` (a libm call, the
/// largest single cost of a trial before issue #16): the margin is far above the few ulps
/// by which the two can disagree, so a caller that skips on `true` and computes exactly
/// otherwise takes the same decisions bit for bit. NaN or infinite inputs give `false`.
#[inline]
pub fn surely_beyond(dx: f64, dy: f64, reach: f64) -> bool {
    let r = reach * (1.0 + 1e-9);
    dx * dx + dy * dy > r * r
}

/// The other side of [`surely_beyond`]: whether `(dx, dy)` is certainly nearer than
/// `reach` (`dx² + dy² < (reach (1 − 10⁻⁹))²`), for callers that decide both ways before
/// the exact test. NaN or infinite inputs give `false`.
#[inline]
pub fn surely_within(dx: f64, dy: f64, reach: f64) -> bool {
    let r = reach * (1.0 - 1e-9);
    r > 0.0 && dx * dx + dy * dy < r * r
}

/// Eq. (17): `h = e_h / |e_h|` and `T(h) = h × [0, 0, −1]` for the horizontal error
/// `e_h` (position − target). At the target (|e_h| < 1 µm) h falls back to world x.
pub fn radial_tangential(e: &Vec3) -> (Vec3, Vec3) {
    let n = e.x.hypot(e.y);
    let h = if n > 1e-6 { Vec3::new(e.x / n, e.y / n, 0.0) } else { Vec3::x() };
    let t = h.cross(&Vec3::new(0.0, 0.0, -1.0));
    (h, t)
}

#[cfg(test)]
mod tests {
    use super::*;

    proptest::proptest! {
        // The quick distance tests never contradict hypot, at random and a hair's breadth
        // (down to 1e-12 relative) on either side of the reach.
        #[test]
        fn the_quick_distance_tests_agree_with_hypot(
            angle in 0.0..std::f64::consts::TAU,
            reach in 1e-3..50.0f64,
            rel in proptest::sample::select(vec![0.0, 1e-12, -1e-12, 1e-10, -1e-10, 2e-9, -2e-9, 1e-3, -1e-3, 0.5, -0.5]),
        ) {
            let d = reach * (1.0 + rel);
            let (dx, dy) = (d * angle.cos(), d * angle.sin());
            let h = dx.hypot(dy);
            if surely_beyond(dx, dy, reach) { proptest::prop_assert!(h > reach, "{h} {reach}"); }
            if surely_within(dx, dy, reach) { proptest::prop_assert!(h < reach, "{h} {reach}"); }
        }
    }

    #[test]
    fn eq1_matches_nalgebra_zyx_composition() {
        // GIVEN arbitrary Euler angles
        let (r, p, y) = (0.3, -0.7, 2.1);
        // WHEN Eq. (1) is evaluated and compared with Rz*Ry*Rx
        let eq1 = rotation_from_euler_zyx(r, p, y);
        let comp = *quaternion_from_euler_zyx(r, p, y).to_rotation_matrix().matrix();
        // THEN they agree, and the angles come back
        assert!((eq1 - comp).norm() < 1e-14);
        let (r2, p2, y2) = euler_zyx(&quaternion_from_euler_zyx(r, p, y));
        assert!((r - r2).abs() < 1e-12 && (p - p2).abs() < 1e-12 && (y - y2).abs() < 1e-12);
    }

    #[test]
    fn hat_vee_are_inverse() {
        let a = Vec3::new(0.1, -2.0, 3.5);
        assert_eq!(vee(&hat(&a)), a);
    }

    #[test]
    fn eq12_attitude_error_is_zero_at_target_and_small_angle_rotation_vector() {
        let rd = rotation_from_euler_zyx(0.1, 0.2, 0.3);
        assert!(attitude_error(&rd, &rd).norm() < 1e-15);
        // A small extra roll of 1e-4 rad about body x shows up as e_R ≈ (1e-4, 0, 0).
        let r = rd * rotation_from_euler_zyx(1e-4, 0.0, 0.0);
        let e = attitude_error(&r, &rd);
        assert!((e - Vec3::new(1e-4, 0.0, 0.0)).norm() < 1e-11);
    }

    #[test]
    fn wrap_pi_range() {
        for k in -20..20 {
            let a = f64::from(k) * 0.7;
            let w = wrap_pi(a);
            assert!(w > -std::f64::consts::PI && w <= std::f64::consts::PI);
            assert!(((a - w) / std::f64::consts::TAU).round() * std::f64::consts::TAU - (a - w) < 1e-9);
        }
    }
}
