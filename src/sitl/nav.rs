//! The position reference of the autopilot's own modes (takeoff, hold, mission, return,
//! land): a carrot that moves towards the target at the cruise speeds and that the inner loop
//! tracks, as PX4's flight tasks feed a smooth setpoint to its position controller.

use crate::control::PositionTarget;
use crate::math::Vec3;
use crate::vehicle::RigidBodyState;

/// Cruise speeds (m/s): horizontal, up, down (PX4's MPC_XY_CRUISE, MPC_Z_VEL_MAX_UP/DN), and
/// the heading rate (rad/s, MPC_YAWRAUTO_MAX).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Speeds {
    /// Horizontal.
    pub(super) xy: f64,
    /// Climbing.
    pub(super) up: f64,
    /// Descending.
    pub(super) down: f64,
    /// Turning (rad/s).
    pub(super) yaw: f64,
}

/// PX4's `math::gradual`: `y0` at and below `x0`, `y1` at and above `x1`, linear between.
pub(super) fn gradual(x: f64, x0: f64, x1: f64, y0: f64, y1: f64) -> f64 {
    if x <= x0 || x1 <= x0 {
        y0
    } else if x >= x1 {
        y1
    } else {
        y0 + (y1 - y0) * (x - x0) / (x1 - x0)
    }
}

/// `a - b` wrapped to (−π, π].
pub(super) fn wrap_pi(a: f64) -> f64 {
    let t = (a + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI;
    if t <= -std::f64::consts::PI { t + std::f64::consts::TAU } else { t }
}

/// Never further than this ahead of the vehicle (m), so the inner loop sees errors of the
/// size it was trained on.
const MAX_LEAD_M: f64 = 1.5;

/// Target, carrot and heading.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Nav {
    /// Where the mode is going.
    pub(super) target: Vec3,
    /// Where the inner loop is told to be now.
    pub(super) carrot: Vec3,
    /// Heading held (rad, ENU).
    pub(super) yaw: f64,
    /// Heading to turn to at the turn rate, if any (rad, ENU).
    pub(super) yaw_target: Option<f64>,
}

impl Nav {
    /// A reference standing at the vehicle's position and heading.
    pub(super) fn here(s: &RigidBodyState) -> Self {
        Self { target: s.position_m, carrot: s.position_m, yaw: s.attitude.euler_angles().2, yaw_target: None }
    }

    /// A reference at `target`, starting from the vehicle's position and heading.
    pub(super) fn to(target: Vec3, s: &RigidBodyState) -> Self {
        Self { target, ..Self::here(s) }
    }

    /// Moves the carrot one control period `dt` towards the target at `speeds` (descending at
    /// `descend_mps` when given) and returns the position target.
    pub(super) fn advance(
        &mut self,
        s: &RigidBodyState,
        dt: f64,
        speeds: Speeds,
        descend_mps: Option<f64>,
    ) -> PositionTarget {
        let d = self.target - self.carrot;
        let dxy = Vec3::new(d.x, d.y, 0.0);
        let step_xy = if dxy.norm() > speeds.xy * dt { dxy * (speeds.xy * dt / dxy.norm()) } else { dxy };
        let vz = if d.z > 0.0 { speeds.up } else { descend_mps.unwrap_or(speeds.down) };
        let step_z = d.z.clamp(-vz * dt, vz * dt);
        let next = self.carrot + step_xy + Vec3::new(0.0, 0.0, step_z);
        if (next - s.position_m).norm() <= MAX_LEAD_M
            || (next - s.position_m).norm() < (self.carrot - s.position_m).norm()
        {
            self.carrot = next;
        }
        if let Some(want) = self.yaw_target {
            let e = wrap_pi(want - self.yaw);
            let step = speeds.yaw * dt;
            self.yaw = if e.abs() <= step { want } else { wrap_pi(self.yaw + step * e.signum()) };
        }
        PositionTarget::hold(self.carrot, self.yaw)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_carrot_moves_at_the_cruise_speeds_and_stays_close_to_the_vehicle() {
        let s = RigidBodyState::at_rest(Vec3::new(0.0, 0.0, 2.0), 0.0, 0.0);
        let mut n = Nav { target: Vec3::new(10.0, 0.0, 2.0), ..Nav::here(&s) };
        let speeds = Speeds { xy: 1.0, up: 1.0, down: 0.5, yaw: 1.0 };
        // GIVEN a vehicle at rest WHEN the carrot advances for 2 s THEN it is 1.5 m ahead at most.
        for _ in 0..100 {
            n.advance(&s, 0.02, speeds, None);
        }
        assert!((n.carrot.x - 1.5).abs() < 0.021, "{}", n.carrot);
        // Descending: at the descent speed given.
        let mut d = Nav { target: Vec3::new(0.0, 0.0, 0.0), ..Nav::here(&s) };
        d.advance(&s, 0.1, speeds, Some(0.2));
        assert!((d.carrot.z - 1.98).abs() < 1e-12);
        // Turning: at the turn rate, the short way round.
        let mut t = Nav { yaw_target: Some(3.0), ..Nav::here(&s) };
        t.yaw = -3.0;
        t.advance(&s, 0.1, speeds, None);
        assert!((wrap_pi(t.yaw - (-3.0 - 0.1))).abs() < 1e-12, "{}", t.yaw);
    }

    #[test]
    fn gradual_and_wrap() {
        assert_eq!(gradual(2.0, 5.0, 10.0, 0.5, 0.7), 0.5);
        assert_eq!(gradual(12.0, 5.0, 10.0, 0.5, 0.7), 0.7);
        assert!((gradual(7.5, 5.0, 10.0, 0.5, 0.7) - 0.6).abs() < 1e-12);
        assert!((wrap_pi(3.5) - (3.5 - std::f64::consts::TAU)).abs() < 1e-12);
        assert_eq!(wrap_pi(std::f64::consts::PI), std::f64::consts::PI);
    }
}
