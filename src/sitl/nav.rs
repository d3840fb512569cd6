//! The position reference of the autopilot's own modes (takeoff, hold, mission, return,
//! land): a carrot that moves towards the target at the cruise speeds and that the inner loop
//! tracks, as PX4's flight tasks feed a smooth setpoint to its position controller.

use crate::control::PositionTarget;
use crate::math::Vec3;
use crate::vehicle::RigidBodyState;

/// Cruise speeds (m/s): horizontal, up, down (PX4's MPC_XY_CRUISE, MPC_Z_VEL_MAX_UP/DN).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Speeds {
    /// Horizontal.
    pub(super) xy: f64,
    /// Climbing.
    pub(super) up: f64,
    /// Descending.
    pub(super) down: f64,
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
}

/// Phases of RTL and of landing inside a mission.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Phase {
    /// Climbing to the return (or approach) altitude.
    Climb,
    /// Flying to the point above the landing spot.
    Transit,
    /// Descending.
    Descend,
}

impl Nav {
    /// A reference standing at the vehicle's position and heading.
    pub(super) fn here(s: &RigidBodyState) -> Self {
        Self { target: s.position_m, carrot: s.position_m, yaw: s.attitude.euler_angles().2 }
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
        PositionTarget::hold(self.carrot, self.yaw)
    }

    /// The carrot is on the target and the vehicle within `radius` of it horizontally and
    /// max(`radius`, 0.3 m) vertically.
    pub(super) fn reached(&self, s: &RigidBodyState, radius: f64) -> bool {
        let e = s.position_m - self.target;
        (self.carrot - self.target).norm() < 1e-9 && e.xy().norm() <= radius && e.z.abs() <= radius.max(0.3)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_carrot_moves_at_the_cruise_speeds_and_stays_close_to_the_vehicle() {
        let s = RigidBodyState::at_rest(Vec3::new(0.0, 0.0, 2.0), 0.0, 0.0);
        let mut n = Nav { target: Vec3::new(10.0, 0.0, 2.0), ..Nav::here(&s) };
        let speeds = Speeds { xy: 1.0, up: 1.0, down: 0.5 };
        // GIVEN a vehicle at rest WHEN the carrot advances for 2 s THEN it is 1.5 m ahead at most.
        for _ in 0..100 {
            n.advance(&s, 0.02, speeds, None);
        }
        assert!((n.carrot.x - 1.5).abs() < 0.021, "{}", n.carrot);
        assert!(!n.reached(&s, 0.3));
        // Descending: at the descent speed given.
        let mut d = Nav { target: Vec3::new(0.0, 0.0, 0.0), ..Nav::here(&s) };
        d.advance(&s, 0.1, speeds, Some(0.2));
        assert!((d.carrot.z - 1.98).abs() < 1e-12);
    }
}
