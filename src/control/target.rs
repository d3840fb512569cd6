//! What every controller is driven with: a target, and one trait.

use crate::math::Vec3;
use crate::vehicle::{MotorCommand, RigidBodyState};

/// Where a position controller should go.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PositionTarget {
    /// Target position, world frame (m).
    pub position_m: Vec3,
    /// Feed-forward target velocity, world frame (m/s); zero for a fixed point.
    pub velocity_mps: Vec3,
    /// Target heading (rad, world, counter-clockwise from +x).
    pub yaw_rad: f64,
}

impl PositionTarget {
    /// A fixed point with a heading.
    pub fn hold(position_m: Vec3, yaw_rad: f64) -> Self {
        Self { position_m, velocity_mps: Vec3::zeros(), yaw_rad }
    }
}

/// A position + yaw controller producing motor commands.
pub trait Controller {
    /// One control step: `dt` (s) is the control period. Must return finite commands for
    /// finite inputs.
    fn update(&mut self, state: &RigidBodyState, target: &PositionTarget, dt: f64) -> MotorCommand;
    /// Forgets internal state (integrators, filters) before a new flight.
    fn reset(&mut self);
    /// The range within which this controller wants obstacles reported (m), or `None` if
    /// it does not use them. Runners that sense call [`Self::sense`] before each update.
    fn sensing_range_m(&self) -> Option<f64> {
        None
    }
    /// The obstacles sensed for the coming update.
    fn sense(&mut self, _obstacles: &[crate::sensors::ProximityReading]) {}

    /// The estimate's horizontal position σ (m) from now on, as the trial or the bridge knows
    /// it (the estimator's variance, ODOMETRY's covariance): margins that grow with it (the
    /// planner's) use it. Controllers without one ignore it.
    fn set_position_std(&mut self, _std_m: f64) {}

    /// How late the state handed to [`Self::update`] is (s), as the trial's estimator or the
    /// bridge's `FP_EST_DELAY` knows it: controllers that compensate latency predict the
    /// state now from it. Controllers without that ignore it.
    fn set_estimate_delay(&mut self, _delay_s: f64, _dt_s: f64) {}
}

/// A boxed controller is a controller (so that a trial steps `Box<dyn Controller>`s and
/// concrete ones alike).
impl<T: Controller + ?Sized> Controller for Box<T> {
    fn update(&mut self, state: &RigidBodyState, target: &PositionTarget, dt: f64) -> MotorCommand {
        (**self).update(state, target, dt)
    }

    fn reset(&mut self) {
        (**self).reset();
    }

    fn sensing_range_m(&self) -> Option<f64> {
        (**self).sensing_range_m()
    }

    fn sense(&mut self, obstacles: &[crate::sensors::ProximityReading]) {
        (**self).sense(obstacles);
    }

    fn set_position_std(&mut self, std_m: f64) {
        (**self).set_position_std(std_m);
    }

    fn set_estimate_delay(&mut self, delay_s: f64, dt_s: f64) {
        (**self).set_estimate_delay(delay_s, dt_s);
    }
}
