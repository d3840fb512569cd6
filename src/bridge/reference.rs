//! The `--output position` path: the DRL cascade flies a model of the vehicle it was trained
//! on (the CF2X), and the autopilot's position controller tracks that model's position and
//! velocity.
//!
//! The shipped networks were trained on the CF2X, whose attitude follows its angular
//! networks within tens of milliseconds. Sent as attitude setpoints to another airframe
//! (PX4 SIH's 1 kg quad, ArduCopter's SITL quad) they meet a slower attitude loop, and the
//! position loop they close limit-cycles: on PX4 SIH the goal was held only to 0.33–0.38 m
//! while the attitude command swung ±34° between setpoints (issue #14). Here the whole
//! cascade — the APF target, the horizontal, vertical and angular networks — flies the model
//! exactly as it was trained to, one control period per autopilot state, and the autopilot
//! flies its own airframe along the model's path (position, with the model's velocity as the
//! feed-forward): at the model's speed, around the obstacles the APF chose, holding the goal
//! the model holds. The model starts from the vehicle's measured state when the bridge takes
//! over and starts again from it whenever the two part by more than `resync_m` (the
//! autopilot could not follow, or something else moved the vehicle). The vehicle's obstacle
//! readings are seen from the model's position (`sensors::seen_from`), each nearer by how far
//! the vehicle is from the model (`sensors::nearer_by`): the vehicle follows the model within
//! that distance, so the clearance the model keeps is the vehicle's less at most that much (on
//! PX4 SIH, whose estimate wanders 0.3 m, the vehicle passed a cylinder the model had cleared).
//!
//! An autopilot's position loop holds a still target off by a steady amount: the bias of its
//! velocity estimate over its position gain (ArduCopter SITL, P = 1/s: LOCAL_POSITION_NED
//! reported 0.03–0.1 m/s while the vehicle stood still, and it held 0.03–0.15 m off the
//! model). A slow trim moves the sent target by that amount, so that the vehicle holds where
//! the model is. It learns only once the model has been nearly still for a while and the
//! vehicle is nearly still too: the lag of a manoeuvre, and the overshoot of an autopilot
//! catching up with a model that stopped (ArduCopter: 0.4 m after a stop from 0.7 m/s), are
//! not an offset. It is bounded (`TRIM_MAX_M`) and forgotten with the model.
//!
//! Pure and deterministic.

use crate::control::{ApfDrlController, Controller, PositionTarget};
use crate::math::Vec3;
use crate::sensors::{ProximityReading, nearer_by, seen_from};
use crate::vehicle::{Quadrotor, RigidBodyState};

/// Physics steps per control period (1 kHz at the 50 Hz control rate, as the bundled
/// simulator and the paper integrate).
const SUBSTEPS: usize = 20;

/// The trim learns only while the model is slower than this (m/s).
const TRIM_BELOW_MPS: f64 = 0.25;

/// ... for at least this long (s) ...
const TRIM_AFTER_S: f64 = 1.5;

/// ... and while the vehicle is slower than this (m/s; above the velocity bias it corrects).
const TRIM_VEHICLE_BELOW_MPS: f64 = 0.15;

/// The largest trim (m): a steady offset, not a path.
const TRIM_MAX_M: f64 = 0.25;

/// What the autopilot is sent: the model's position moved by the trim, and its velocity.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Setpoint {
    pub(super) position_m: Vec3,
    pub(super) velocity_mps: Vec3,
}

/// The reference the autopilot tracks.
#[derive(Debug, Clone)]
pub(super) struct Reference {
    /// The vehicle the cascade was trained on.
    model: Quadrotor,
    model_state: Option<RigidBodyState>,
    readings: Vec<ProximityReading>,
    /// Added to the model's position in the setpoint (m).
    trim: Vec3,
    /// How long the model has been slower than `TRIM_BELOW_MPS` (s).
    still_s: f64,
    /// Times the model started again from the vehicle's state.
    pub(super) resyncs: u64,
}

impl Reference {
    pub(super) fn new(model: Quadrotor) -> Self {
        Self { model, model_state: None, readings: Vec::new(), trim: Vec3::zeros(), still_s: 0.0, resyncs: 0 }
    }

    /// Forgets the model: the next step starts it from the vehicle.
    pub(super) fn reset(&mut self) {
        self.model_state = None;
        self.forget_trim();
    }

    fn forget_trim(&mut self) {
        self.trim = Vec3::zeros();
        self.still_s = 0.0;
    }

    /// The trim now added to the model's position (m).
    #[cfg(test)]
    pub(super) fn trim(&self) -> Vec3 {
        self.trim
    }

    /// One control period of `dt_s`: the model starts from `here` if it has not started or
    /// is more than `resync_m` away, then the cascade (`ctrl`, chasing `target`, the vehicle's
    /// `readings` seen from the model) flies it for the period; the trim (time constant
    /// `trim_s`, 0 = none) learns the vehicle's offset from the still model. Returns the
    /// setpoint, or `None` (and forgets the model) if it left the finite numbers.
    #[allow(clippy::too_many_arguments)]
    pub(super) fn step(
        &mut self,
        ctrl: &mut ApfDrlController,
        here: &RigidBodyState,
        readings: &[ProximityReading],
        target: &PositionTarget,
        dt_s: f64,
        resync_m: f64,
        trim_s: f64,
    ) -> Option<Setpoint> {
        let apart = self.model_state.as_ref().is_none_or(|s| (s.position_m - here.position_m).norm() > resync_m);
        if apart {
            if self.model_state.is_some() {
                self.resyncs += 1;
            }
            self.forget_trim();
            let mut s = *here;
            // The autopilot does not report rotor speeds: hovering ones.
            s.rotor_rpm = [self.model.params().hover_rpm(); 4];
            self.model_state = Some(s);
        }
        let mut s = self.model_state.take()?;
        self.readings.clear();
        // The vehicle is within `lag` of the model: the model keeps that much more clearance.
        let lag = (s.position_m - here.position_m).xy().norm().min(resync_m);
        self.readings.extend(
            readings.iter().map(|r| nearer_by(&seen_from(r, &here.position_m, &s.position_m), &s.position_m, lag)),
        );
        ctrl.sense(&self.readings);
        let (_, w) = ctrl.attitude_target(&s, target, dt_s);
        let rpm = ctrl.cascade().attitude().motor_command(&w).steady_state_rpm(self.model.params()).ok()?;
        let h = dt_s / SUBSTEPS as f64;
        for _ in 0..SUBSTEPS {
            s = self.model.step(&s, &rpm, h);
        }
        if !s.is_finite() {
            self.forget_trim();
            return None;
        }
        self.still_s = if s.velocity_mps.norm() < TRIM_BELOW_MPS { self.still_s + dt_s } else { 0.0 };
        if trim_s > 0.0 && self.still_s >= TRIM_AFTER_S && here.velocity_mps.norm() < TRIM_VEHICLE_BELOW_MPS {
            let learnt = self.trim + (s.position_m - here.position_m) * (dt_s / trim_s);
            if learnt.iter().all(|x| x.is_finite()) {
                self.trim = learnt.cap_magnitude(TRIM_MAX_M);
            }
        }
        self.model_state = Some(s);
        Some(Setpoint { position_m: s.position_m + self.trim, velocity_mps: s.velocity_mps })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::DrlCascade;
    use crate::control::apf::ApfParams;
    use crate::math::Vec3;
    use crate::vehicle::VehicleParams;

    fn ctrl() -> (ApfDrlController, Quadrotor) {
        let model = Quadrotor::new(VehicleParams::cf2x());
        let k = ApfDrlController::try_new(DrlCascade::shipped(model.clone()), ApfParams::default()).unwrap();
        (k, model)
    }

    #[test]
    fn the_model_flies_to_the_goal_and_holds_it_while_the_vehicle_follows() {
        let (mut k, model) = ctrl();
        let goal = Vec3::new(3.0, 0.0, 2.5);
        let target = PositionTarget::hold(goal, 0.0);
        let mut r = Reference::new(model.clone());
        // A vehicle that follows the reference exactly, 0.1 s late.
        let mut here = RigidBodyState::at_rest(Vec3::new(0.0, 0.0, 2.5), 0.0, 0.0);
        let mut trail = std::collections::VecDeque::new();
        let mut speed_max: f64 = 0.0;
        for _ in 0..500 {
            let s = r.step(&mut k, &here, &[], &target, 0.02, 0.5, 0.0).unwrap();
            speed_max = speed_max.max(s.velocity_mps.norm());
            trail.push_back(RigidBodyState { position_m: s.position_m, velocity_mps: s.velocity_mps, ..here });
            if trail.len() > 5 {
                here = trail.pop_front().unwrap();
            }
        }
        let s = trail.back().unwrap();
        assert!((s.position_m - goal).norm() < 0.05, "{:?}", s.position_m);
        // The cascade's cruise with the paper's ṽ = 1.5 is v̄ · 0.59 / 1.5 ≈ 0.8 m/s (docs/experiments.md).
        assert!(speed_max > 0.5 && speed_max < 1.5, "{speed_max}");
        assert_eq!(r.resyncs, 0);
    }

    /// A vehicle whose position loop settles `bias` off what it is sent (first order, 0.3 s),
    /// flown to `goal` for `steps` periods with trim `trim_s`; the vehicle's last position
    /// and the largest trim seen while the model was still moving fast.
    fn biased_follower(bias: Vec3, trim_s: f64, steps: usize) -> (Vec3, f64, Reference) {
        let (mut k, model) = ctrl();
        let target = PositionTarget::hold(Vec3::new(3.0, 0.0, 2.5), 0.0);
        let mut r = Reference::new(model);
        let mut here = RigidBodyState::at_rest(Vec3::new(0.0, 0.0, 2.5), 0.0, 0.0);
        let mut trim_in_flight: f64 = 0.0;
        for _ in 0..steps {
            let sp = r.step(&mut k, &here, &[], &target, 0.02, 0.5, trim_s).unwrap();
            if sp.velocity_mps.norm() > TRIM_BELOW_MPS {
                trim_in_flight = trim_in_flight.max(r.trim().norm());
            }
            let p = here.position_m + (sp.position_m - bias - here.position_m) * (0.02 / 0.3);
            here = RigidBodyState { velocity_mps: (p - here.position_m) / 0.02, position_m: p, ..here };
        }
        (here.position_m, trim_in_flight, r)
    }

    #[test]
    fn the_trim_takes_out_the_steady_offset_of_the_autopilots_position_loop() {
        let goal = Vec3::new(3.0, 0.0, 2.5);
        let bias = Vec3::new(0.0, 0.12, -0.03);
        // Without it the vehicle holds the goal `bias` off (the model holds the goal itself).
        let (off, _, _) = biased_follower(bias, 0.0, 1500);
        assert!(((off - goal) + bias).norm() < 0.02, "{off:?}");
        let (held, in_flight, r) = biased_follower(bias, 2.0, 1500);
        assert!((held - goal).norm() < 0.02, "{held:?}");
        assert!((r.trim() - bias).norm() < 0.02, "{:?}", r.trim());
        // Nothing is learnt from the lag while the model moves fast (it starts from rest:
        // what was learnt before take-off speed is a few millimetres).
        assert!(in_flight < 0.01, "{in_flight}");
        assert_eq!(r.resyncs, 0);
        // A larger offset is taken out only up to the bound.
        let (_, _, r) = biased_follower(Vec3::new(0.0, 0.35, 0.0), 2.0, 1500);
        assert_eq!(r.resyncs, 0);
        assert!((r.trim().norm() - TRIM_MAX_M).abs() < 1e-9, "{:?}", r.trim());
    }

    #[test]
    fn the_trim_learns_nothing_while_the_vehicle_catches_up_with_a_model_that_stopped() {
        let (mut k, model) = ctrl();
        let goal = Vec3::new(3.0, 0.0, 2.5);
        let target = PositionTarget::hold(goal, 0.0);
        let mut r = Reference::new(model);
        // A vehicle 0.4 s behind what it is sent, without any offset: still moving at the
        // model's speed for 0.4 s after the model stopped.
        let mut here = RigidBodyState::at_rest(Vec3::new(0.0, 0.0, 2.5), 0.0, 0.0);
        let mut sent = std::collections::VecDeque::new();
        let mut trim_max: f64 = 0.0;
        for _ in 0..1500 {
            let sp = r.step(&mut k, &here, &[], &target, 0.02, 0.5, 2.0).unwrap();
            sent.push_back(sp);
            if sent.len() > 20 {
                let old = sent.pop_front().unwrap();
                here = RigidBodyState { position_m: old.position_m, velocity_mps: old.velocity_mps, ..here };
            }
            trim_max = trim_max.max(r.trim().norm());
        }
        assert!(trim_max < 0.01, "{trim_max}");
        assert!((here.position_m - goal).norm() < 0.05, "{:?}", here.position_m);
    }

    #[test]
    fn a_vehicle_that_does_not_follow_restarts_the_model_from_where_it_is() {
        let (mut k, model) = ctrl();
        let target = PositionTarget::hold(Vec3::new(5.0, 0.0, 2.5), 0.0);
        let mut r = Reference::new(model.clone());
        let stuck = RigidBodyState::at_rest(Vec3::new(0.0, 0.0, 2.5), 0.0, 0.0);
        for _ in 0..200 {
            let s = r.step(&mut k, &stuck, &[], &target, 0.02, 0.5, 2.0).unwrap();
            assert!((s.position_m - stuck.position_m).norm() < 0.6);
        }
        assert!(r.resyncs > 0);
    }
}
