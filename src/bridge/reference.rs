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

use super::kill_safe::{LossReaction, room_ahead_m};
use crate::control::{ApfDrlController, Controller, PositionTarget};
use crate::math::Vec3;
use crate::sensors::{ProximityReading, nearer_by, seen_from};
use crate::vehicle::{Quadrotor, RigidBodyState};
use std::collections::VecDeque;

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

/// What the autopilot is sent: the model's position moved by the trim, its velocity and its
/// acceleration (the feed-forward PX4's `trajectory_setpoint` and ArduCopter's
/// `set_destination_posvelaccel` take).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Setpoint {
    pub(super) position_m: Vec3,
    pub(super) velocity_mps: Vec3,
    pub(super) accel_mps2: Vec3,
}

/// The kill-safe speed bound (`kill_safe.rs`): what the autopilot does when the setpoints stop
/// and the room it must leave.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct SpeedBound {
    pub(super) reaction: LossReaction,
    /// Kept free beyond the reaction's travel (m).
    pub(super) margin_m: f64,
    /// The sensing range (m): nothing is known beyond it, so the room ahead is never more —
    /// an obstacle that comes into view there is one the vehicle can still stop short of.
    pub(super) range_m: f64,
}

/// What one control period of the reference needs.
#[derive(Debug, Clone, Copy)]
pub(super) struct StepInput<'a> {
    /// The vehicle's estimate.
    pub(super) here: &'a RigidBodyState,
    /// Its obstacle readings, seen from `here`.
    pub(super) readings: &'a [ProximityReading],
    pub(super) target: &'a PositionTarget,
    pub(super) dt_s: f64,
    /// The model starts again from the vehicle when they are this far apart (m).
    pub(super) resync_m: f64,
    /// The trim's time constant (s; 0 = none).
    pub(super) trim_s: f64,
    /// The kill-safe bound, when it holds.
    pub(super) bound: Option<&'a SpeedBound>,
    /// The autopilot's own horizontal position σ (m), when it says.
    pub(super) position_std_m: Option<f64>,
}

/// How long the tracking wander's peak takes to decay by e (s): the autopilot's position loop
/// is judged by its worst recent error, forgotten over tens of seconds.
const WANDER_DECAY_S: f64 = 10.0;

/// How fast the playback may speed up again after a bound let go (1/s: from stopped to the
/// model's own speed in 0.5 s).
const PLAYBACK_SPEED_UP_PER_S: f64 = 2.0;

/// How much more clearance the model keeps: how far the vehicle may wander from what it is
/// sent (`uncertainty_m`), and the most it keeps before readings of a thin obstacle would fall
/// to distance 0 around the model (`resync_m`).
#[derive(Debug, Clone, Copy)]
struct Slack {
    uncertainty_m: f64,
    resync_m: f64,
}

/// One state of the model, at its own time.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Sample {
    t_s: f64,
    position_m: Vec3,
    velocity_mps: Vec3,
    accel_mps2: Vec3,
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
    /// The model's path (its own time), from just before the playback time to its newest
    /// state: played back at `rate` ≤ 1 when a speed bound holds it back.
    path: VecDeque<Sample>,
    /// The time the setpoint is taken at, on the model's clock (s).
    play_s: f64,
    /// The playback rate (model seconds per second).
    rate: f64,
    /// Times the model started again from the vehicle's state.
    pub(super) resyncs: u64,
    /// The lowest playback rate the speed bound has asked for (1 = never held back).
    pub(super) slowest_rate: f64,
    /// The last setpoint's position and velocity, to measure how far the vehicle is from what
    /// it was sent.
    last_sent: Option<(Vec3, Vec3)>,
    /// The decaying peak of the vehicle's horizontal distance from its last setpoint (m): how
    /// closely the autopilot tracks, and so how far from its own stop point its own hold may
    /// leave the vehicle (PX4 SIH's Hold wandered 1.1 m from its setpoint after a kill).
    pub(super) wander_m: f64,
}

impl Reference {
    pub(super) fn new(model: Quadrotor) -> Self {
        Self {
            model,
            model_state: None,
            readings: Vec::new(),
            trim: Vec3::zeros(),
            still_s: 0.0,
            path: VecDeque::new(),
            play_s: 0.0,
            rate: 1.0,
            resyncs: 0,
            slowest_rate: 1.0,
            last_sent: None,
            wander_m: 0.0,
        }
    }

    /// How far from the model the vehicle may be (m): the tracking wander plus the estimate's
    /// own σ.
    pub(super) fn uncertainty_m(&self, position_std_m: Option<f64>) -> f64 {
        self.wander_m + position_std_m.unwrap_or(0.0)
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

    /// Where the model the vehicle tracks is now (what the last setpoint was taken from, less
    /// the trim), when it is flying.
    pub(super) fn position(&self) -> Option<Vec3> {
        self.model_state?;
        self.played().map(|s| s.position_m)
    }

    /// The trim now added to the model's position (m).
    #[cfg(test)]
    pub(super) fn trim(&self) -> Vec3 {
        self.trim
    }

    /// The model's state where the setpoint is taken: the newest sample, or between two.
    fn played(&self) -> Option<Sample> {
        let i = self.path.iter().position(|s| s.t_s >= self.play_s)?;
        let b = self.path[i];
        if i == 0 || b.t_s == self.play_s {
            return Some(b);
        }
        let a = self.path[i - 1];
        let k = (self.play_s - a.t_s) / (b.t_s - a.t_s);
        Some(Sample {
            t_s: self.play_s,
            position_m: a.position_m.lerp(&b.position_m, k),
            velocity_mps: a.velocity_mps.lerp(&b.velocity_mps, k),
            accel_mps2: a.accel_mps2.lerp(&b.accel_mps2, k),
        })
    }

    /// One control period of `dt_s`: the model starts from `here` if it has not started or
    /// is more than `resync_m` away, then the cascade (`ctrl`, chasing `target`, the vehicle's
    /// `readings` seen from the model) flies it for the period; the trim (time constant
    /// `trim_s`, 0 = none) learns the vehicle's offset from the still model. With a `bound`,
    /// the model's path is played back slower wherever its speed would let a vehicle whose
    /// bridge died run into an obstacle (`kill_safe.rs`): the setpoint is the path at the
    /// playback time, its velocity and acceleration scaled by the playback rate (and its
    /// square). Returns the setpoint, or `None` (and forgets the model) if it left the finite
    /// numbers.
    pub(super) fn step(&mut self, ctrl: &mut ApfDrlController, i: &StepInput<'_>) -> Option<Setpoint> {
        let StepInput { here, readings, target, dt_s, resync_m, trim_s, bound, position_std_m } = *i;
        if let Some((sent, v)) = self.last_sent {
            // Off the setpoint: all of it while the setpoint is still, across the way while it
            // moves (a position loop's lag along the way is not wander: the vehicle behind its
            // target stops short of where the target stops).
            let d = (sent - here.position_m).xy();
            let v = v.xy();
            let off = if v.norm() < TRIM_BELOW_MPS { d.norm() } else { (d.x * v.y - d.y * v.x).abs() / v.norm() };
            if off.is_finite() {
                self.wander_m = off.max(self.wander_m * (-dt_s / WANDER_DECAY_S).exp());
            }
        }
        let uncertainty = self.uncertainty_m(position_std_m);
        let shown = self.played().filter(|_| self.model_state.is_some()).map(|p| p.position_m);
        let apart = shown.is_none_or(|p| (p - here.position_m).norm() > resync_m);
        if apart {
            if self.model_state.is_some() {
                self.resyncs += 1;
            }
            self.forget_trim();
            let mut s = *here;
            // The autopilot does not report rotor speeds: hovering ones.
            s.rotor_rpm = [self.model.params().hover_rpm(); 4];
            self.model_state = Some(s);
            self.path.clear();
            self.path.push_back(Sample {
                t_s: 0.0,
                position_m: s.position_m,
                velocity_mps: s.velocity_mps,
                accel_mps2: Vec3::zeros(),
            });
            self.play_s = 0.0;
            self.rate = 1.0;
        }
        // The playback rate: the model's own speed unless the bound holds it back.
        let wanted = match (bound, self.played()) {
            (Some(b), Some(now)) => {
                let sent = now.position_m + self.trim;
                let v = now.velocity_mps.xy().norm();
                self.readings.clear();
                self.readings.extend(readings.iter().map(|r| seen_from(r, &here.position_m, &sent)));
                // The autopilot's own stop may end as far from its stop point as it tracks, and
                // the estimate is only as good as its σ: both are room the vehicle needs.
                let room =
                    room_ahead_m(&self.readings, &sent, &now.velocity_mps).min(b.range_m) - b.margin_m - uncertainty;
                let allowed = b.reaction.max_speed_mps(room);
                if v > 1e-6 { (allowed / v).min(1.0) } else { 1.0 }
            }
            _ => 1.0,
        };
        self.rate = wanted.min(self.rate + PLAYBACK_SPEED_UP_PER_S * dt_s);
        self.slowest_rate = self.slowest_rate.min(self.rate);
        self.play_s += self.rate * dt_s;
        let newest = self.path.back().map_or(0.0, |s| s.t_s);
        if newest < self.play_s - 1e-9 {
            self.fly_model(ctrl, here, readings, target, dt_s, Slack { uncertainty_m: uncertainty, resync_m })?;
        }
        while self.path.len() > 2 && self.path[1].t_s <= self.play_s {
            self.path.pop_front();
        }
        let p = self.played()?;
        let v_still = p.velocity_mps.norm() < TRIM_BELOW_MPS;
        self.still_s = if v_still { self.still_s + dt_s } else { 0.0 };
        if trim_s > 0.0 && self.still_s >= TRIM_AFTER_S && here.velocity_mps.norm() < TRIM_VEHICLE_BELOW_MPS {
            let learnt = self.trim + (p.position_m - here.position_m) * (dt_s / trim_s);
            if learnt.iter().all(|x| x.is_finite()) {
                self.trim = learnt.cap_magnitude(TRIM_MAX_M);
            }
        }
        let sp = Setpoint {
            position_m: p.position_m + self.trim,
            velocity_mps: p.velocity_mps * self.rate,
            accel_mps2: p.accel_mps2 * (self.rate * self.rate),
        };
        self.last_sent = Some((sp.position_m, sp.velocity_mps));
        Some(sp)
    }

    /// One control period of the model, at its own clock: appended to the path. The model
    /// keeps more clearance by how far the vehicle is from it or may wander from it
    /// (`uncertainty_m`), up to `resync_m`: beyond, readings of a thin obstacle fall to
    /// distance 0 around the model and the field has no direction left (measured on PX4 SIH,
    /// whose 0.6 m wander + 0.2 m σ uncapped sent the model through a 0.15 m cylinder).
    fn fly_model(
        &mut self,
        ctrl: &mut ApfDrlController,
        here: &RigidBodyState,
        readings: &[ProximityReading],
        target: &PositionTarget,
        dt_s: f64,
        slack: Slack,
    ) -> Option<()> {
        let Slack { uncertainty_m, resync_m } = slack;
        let mut s = self.model_state.take()?;
        self.readings.clear();
        // The vehicle is within `lag` of the model (and may wander `uncertainty_m` from what it
        // is sent): the model keeps that much more clearance.
        let lag = (s.position_m - here.position_m).xy().norm().max(uncertainty_m).min(resync_m);
        self.readings.extend(
            readings.iter().map(|r| nearer_by(&seen_from(r, &here.position_m, &s.position_m), &s.position_m, lag)),
        );
        ctrl.sense(&self.readings);
        let (_, w) = ctrl.attitude_target(&s, target, dt_s);
        let rpm = ctrl.cascade().attitude().motor_command(&w).steady_state_rpm(self.model.params()).ok()?;
        let h = dt_s / SUBSTEPS as f64;
        let before = s.velocity_mps;
        for _ in 0..SUBSTEPS {
            s = self.model.step(&s, &rpm, h);
        }
        if !s.is_finite() {
            self.forget_trim();
            self.path.clear();
            return None;
        }
        let t_s = self.path.back().map_or(0.0, |p| p.t_s) + dt_s;
        let accel_mps2 = (s.velocity_mps - before) / dt_s;
        self.path.push_back(Sample { t_s, position_m: s.position_m, velocity_mps: s.velocity_mps, accel_mps2 });
        self.model_state = Some(s);
        Some(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::{AvoidParams, DrlCascade};
    use crate::math::Vec3;
    use crate::vehicle::VehicleParams;

    /// A control period of 20 ms, resync at 0.5 m, no σ from the autopilot.
    fn input<'a>(
        here: &'a RigidBodyState,
        readings: &'a [ProximityReading],
        target: &'a PositionTarget,
        trim_s: f64,
        bound: Option<&'a SpeedBound>,
    ) -> StepInput<'a> {
        StepInput { here, readings, target, dt_s: 0.02, resync_m: 0.5, trim_s, bound, position_std_m: None }
    }

    fn ctrl() -> (ApfDrlController, Quadrotor) {
        let model = Quadrotor::new(VehicleParams::cf2x());
        let k = ApfDrlController::try_new(DrlCascade::shipped(model.clone()), AvoidParams::default()).unwrap();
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
            let s = r.step(&mut k, &input(&here, &[], &target, 0.0, None)).unwrap();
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
            let sp = r.step(&mut k, &input(&here, &[], &target, trim_s, None)).unwrap();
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
            let sp = r.step(&mut k, &input(&here, &[], &target, 2.0, None)).unwrap();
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
            let s = r.step(&mut k, &input(&stuck, &[], &target, 2.0, None)).unwrap();
            assert!((s.position_m - stuck.position_m).norm() < 0.6);
        }
        assert!(r.resyncs > 0);
    }

    /// Where a target left at `sp` ends when ArduCopter's loss reaction takes it: on with its
    /// velocity for `delay_s`, then stopped along it by a jerk-limited profile (acceleration
    /// ≤ `accel`, jerk ≤ `jerk`), integrated in 1 ms steps — an implementation of
    /// `AC_PosControl`'s shaping for a straight stop, apart from the formula it is judged with.
    fn stopped_at(sp: &Setpoint, delay_s: f64, accel: f64, jerk: f64) -> Vec3 {
        let v0 = sp.velocity_mps.xy().norm();
        let mut p = sp.position_m + Vec3::new(sp.velocity_mps.x, sp.velocity_mps.y, 0.0) * delay_s;
        if v0 < 1e-9 {
            return p;
        }
        let u = Vec3::new(sp.velocity_mps.x / v0, sp.velocity_mps.y / v0, 0.0);
        let (mut v, mut a, h) = (v0, 0.0f64, 1e-3);
        while v > 0.0 {
            // Decelerate harder until the speed left is what easing off the deceleration at
            // the jerk limit runs down (a²/2j), then ease off.
            a = if v > a * a / (2.0 * jerk) { (a + jerk * h).min(accel) } else { (a - jerk * h).max(jerk * h) };
            v -= a * h;
            p += u * (v.max(0.0) * h);
        }
        p
    }

    #[test]
    fn with_the_bound_a_bridge_killed_at_any_instant_stops_short_of_the_cylinder() {
        use crate::world::{Cylinder, World};
        // A cylinder 0.3 m in radius on the way from (0, 0) to (6, 0), just off the line, flown
        // by the paper's controller 1 (which passes closer than fieldpilot's method).
        let world = World::new("t", vec![], vec![Cylinder { x_m: 3.0, y_m: 0.05, radius_m: 0.3, height_m: 5.0 }]);
        let target = PositionTarget::hold(Vec3::new(6.0, 0.0, 2.5), 0.0);
        // A PX4-like reaction, COM_OF_LOSS_T set to 2 s (PX4's default 1 s leaves this path
        // clear at the model's 0.8 m/s), MPC_ACC_HOR 3 m/s², 0.6 s to build up (a jerk of
        // 2.5 m/s³ in the straight stop below).
        let (delay, accel, jerk) = (2.0, 3.0, 2.5);
        let reaction = LossReaction { delay_s: delay, accel_mps2: accel, ramp_s: accel / (2.0 * jerk) };
        let bound = SpeedBound { reaction, margin_m: 0.2, range_m: 2.0 };
        let fly = |bound: Option<&SpeedBound>| {
            let model = Quadrotor::new(VehicleParams::cf2x());
            let mut k = ApfDrlController::try_new(DrlCascade::shipped(model.clone()), AvoidParams::default()).unwrap();
            let mut r = Reference::new(model);
            let mut here = RigidBodyState::at_rest(Vec3::new(0.0, 0.0, 2.5), 0.0, 0.0);
            let mut trail = std::collections::VecDeque::new();
            let mut readings = Vec::new();
            // The deepest a kill's end gets inside the cylinder, and the most the travel after
            // a kill exceeds the room ahead less 0.1 m (the target).
            let (mut deepest, mut excess): (f64, f64) = (f64::NEG_INFINITY, f64::NEG_INFINITY);
            let c = Vec3::new(3.0, 0.05, 2.5);
            for _ in 0..2000 {
                crate::sensors::ideal_proximity(&world, &here.position_m, &[], 2.0, &mut readings);
                let sp = r.step(&mut k, &input(&here, &readings, &target, 0.0, bound)).unwrap();
                let end = stopped_at(&sp, delay, accel, jerk);
                deepest = deepest.max(0.3 - (end - c).xy().norm());
                let mut seen = Vec::new();
                crate::sensors::ideal_proximity(&world, &sp.position_m, &[], 2.0, &mut seen);
                let room = room_ahead_m(&seen, &sp.position_m, &sp.velocity_mps);
                if room.is_finite() {
                    excess = excess.max((end - sp.position_m).xy().norm() - (room - 0.1));
                }
                trail.push_back(RigidBodyState { position_m: sp.position_m, velocity_mps: sp.velocity_mps, ..here });
                if trail.len() > 5 {
                    here = trail.pop_front().unwrap();
                }
            }
            (deepest, excess, (here.position_m - target.position_m).norm(), r.slowest_rate)
        };
        let (deepest, excess, off, slowest) = fly(Some(&bound));
        let free = fly(None);
        eprintln!("bound: deepest {deepest:.3} excess {excess:.3} off {off:.3} slowest {slowest:.3}; free: {free:?}");
        assert!(deepest < 0.0, "a kill ends {deepest:.3} m inside the cylinder");
        assert!(excess <= 1e-3, "travel after a kill exceeds the room ahead less 0.1 m by {excess:.3} m");
        assert!(slowest < 0.9, "the bound slowed the model: rate down to {slowest:.2}");
        assert!(off < 0.1, "and it still arrives: {off:.3} m off the goal");
        // Without it, killed at the wrong instant the target runs into the cylinder.
        assert!(free.0 > 0.0 && free.1 > 0.0, "the case is one the bound matters in: {free:?}");
        assert_eq!(free.3, 1.0);
    }

    #[test]
    fn the_wander_is_the_recent_worst_off_the_setpoint_across_the_way_and_decays() {
        let (mut k, model) = ctrl();
        let goal = Vec3::new(0.0, 0.0, 2.5);
        let target = PositionTarget::hold(goal, 0.0);
        let mut r = Reference::new(model);
        // A vehicle holding 0.3 m beside a still setpoint (as PX4 SIH's Hold wanders).
        let beside = RigidBodyState::at_rest(Vec3::new(0.0, 0.3, 2.5), 0.0, 0.0);
        for _ in 0..100 {
            r.step(&mut k, &StepInput { resync_m: 1.0, ..input(&beside, &[], &target, 0.0, None) }).unwrap();
        }
        // (0.3 m and the model's own overshoot as it settles on the goal, from the vehicle.)
        assert!((0.28..0.4).contains(&r.wander_m), "{}", r.wander_m);
        assert!((r.uncertainty_m(Some(0.2)) - r.wander_m - 0.2).abs() < 1e-12);
        // Back on it: the peak fades with its 10 s time constant.
        let on = RigidBodyState::at_rest(r.position().unwrap(), 0.0, 0.0);
        for _ in 0..500 {
            r.step(&mut k, &StepInput { resync_m: 1.0, ..input(&on, &[], &target, 0.0, None) }).unwrap();
        }
        let peak = 0.4f64;
        assert!(r.wander_m < peak * (-1.0f64).exp(), "{}", r.wander_m);
    }
}
