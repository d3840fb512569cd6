//! Hover and waypoint tasks at the action levels of gym-pybullet-drones (issue #32), on the
//! same vehicle, randomisation and estimate presets as the paper's training environments
//! ([`super::env`]), for users who train their own controllers (the Python package's
//! `fieldpilot/Hover-v0` and `fieldpilot/Waypoint-v0`).
//!
//! Conventions (fieldpilot's, stated where gym-pybullet-drones differs in docs/python.md):
//! world ENU, body FLU; the observation is
//! `[p − p_target (3, m), roll, pitch, yaw (3, rad, intrinsic z-y-x), v (3, m/s, world),
//! ω (3, rad/s, body)]` of the state the controller sees (the estimate when one is set);
//! every action entry is in [−1, 1]; the reward is gym-pybullet-drones' HoverAviary's,
//! `max(0, 2 − |p_target − p|⁴)`, of the true position.

use super::env::{Body, Phased, Randomize, Step, body_access};
use crate::control::drl::{DrlAttitude, DrlCascade, DrlPolicies};
use crate::control::{Controller, PositionTarget};
use crate::math::{Vec3, rotation_from_euler_zyx};
use crate::rng::{ComponentRng, uniform};
use crate::vehicle::Quadrotor;

/// What an action commands.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ActionLevel {
    /// Four rotor speeds: `Ω_i = Ω_hover (1 + 0.05 a_i)` (gym-pybullet-drones' `RPM`); the
    /// motors follow with their time constant.
    Rpm,
    /// Roll and pitch `a·0.35 rad`, yaw `a·π`, vertical force `m g (1 + 0.5 a)`, flown by the
    /// paper's trained angular network (Eq. 15) — the level of MAVLink's SET_ATTITUDE_TARGET.
    Attitude,
    /// A position target `p + a · 1 m` from where the vehicle is seen, flown by the paper's
    /// whole DRL cascade (Eq. 10–15); gym-pybullet-drones' `PID` moves its target by 0.1 m.
    Position,
}

impl ActionLevel {
    /// Entries of an action.
    pub fn dim(self) -> usize {
        match self {
            Self::Rpm | Self::Attitude => 4,
            Self::Position => 3,
        }
    }

    /// The level called `name` (`rpm`, `attitude`, `position`).
    pub fn from_name(name: &str) -> Option<Self> {
        match name {
            "rpm" => Some(Self::Rpm),
            "attitude" => Some(Self::Attitude),
            "position" => Some(Self::Position),
            _ => None,
        }
    }
}

/// The largest roll or pitch the attitude level commands (rad): below the 0.4 rad at which an
/// episode ends.
pub const MAX_TILT_CMD_RAD: f64 = 0.35;
/// Tilt beyond which an episode ends (rad; gym-pybullet-drones' HoverAviary: 0.4).
pub const MAX_TILT_RAD: f64 = 0.4;
/// How far from its target, per axis, the vehicle may stray before the episode ends (m;
/// HoverAviary: 1.5 m horizontally).
pub const MAX_ERROR_M: f64 = 1.5;

/// One hover or waypoint task.
#[derive(Debug, Clone)]
pub struct HoverTask {
    body: Body,
    level: ActionLevel,
    waypoint: bool,
    cascade: DrlCascade,
    attitude: DrlAttitude,
    target: Vec3,
    episode_steps: usize,
}

impl HoverTask {
    /// On `model`, one control step `control_dt` (s) of `substeps` physics steps, episodes of
    /// `episode_s` (HoverAviary: 8 s). `waypoint`: start at rest at (0, 0, 1) m with a target
    /// drawn within ±1 m horizontally and ±0.5 m vertically; else start at (0, 0, 0.1125) m
    /// (HoverAviary's) with the target at (0, 0, 1) m. The attitude and position levels fly
    /// `policies` (the shipped networks by default).
    pub fn new(
        model: Quadrotor,
        level: ActionLevel,
        waypoint: bool,
        timing: (f64, u32, f64),
        policies: DrlPolicies,
    ) -> Self {
        let (control_dt, substeps, episode_s) = timing;
        Self {
            attitude: DrlAttitude::new(model.clone(), policies.angular.clone()),
            cascade: DrlCascade::new(model.clone(), policies),
            body: Body::new(model, control_dt, substeps),
            level,
            waypoint,
            target: Vec3::new(0.0, 0.0, 1.0),
            episode_steps: (episode_s / control_dt).round().max(1.0) as usize,
        }
    }

    /// The same task with every episode randomised (or not: `None`), as `fieldpilot train
    /// --randomize`.
    pub fn randomized(mut self, r: Option<Randomize>) -> Self {
        self.body.randomize = r;
        self
    }

    /// Length of the observation.
    pub const OBS_DIM: usize = 12;

    /// The action level.
    pub fn level(&self) -> ActionLevel {
        self.level
    }

    /// Steps per episode.
    pub fn episode_steps(&self) -> usize {
        self.episode_steps
    }

    /// The true state now.
    pub fn state(&self) -> &crate::vehicle::RigidBodyState {
        &self.body.state
    }

    /// The target of this episode (world ENU, m).
    pub fn target(&self) -> Vec3 {
        self.target
    }

    /// Starts an episode (the randomised vehicle first, then the target, from `rng`).
    pub fn reset(&mut self, rng: &mut ComponentRng) -> Vec<f32> {
        if self.waypoint {
            self.body.reset_at(rng, Vec3::new(0.0, 0.0, 1.0));
            self.target = Vec3::new(uniform(rng, -1.0, 1.0), uniform(rng, -1.0, 1.0), 1.0 + uniform(rng, -0.5, 0.5));
        } else {
            self.body.reset_at(rng, Vec3::new(0.0, 0.0, 0.1125));
            self.target = Vec3::new(0.0, 0.0, 1.0);
        }
        self.cascade.reset();
        self.observe()
    }

    /// Applies `action` (entries beyond [−1, 1] are clipped; a non-finite entry counts as 0)
    /// for one control step.
    ///
    /// # Panics
    /// If `action` is shorter than the level's [`ActionLevel::dim`].
    pub fn step(&mut self, action: &[f32]) -> Step {
        self.step_phased(action)
    }

    fn observe(&self) -> Vec<f32> {
        let s = &self.body.seen;
        let e = s.position_m - self.target;
        let (r, p, y) = s.attitude.euler_angles();
        let (v, w) = (s.velocity_mps, s.body_rate_radps);
        [e.x, e.y, e.z, r, p, y, v.x, v.y, v.z, w.x, w.y, w.z].iter().map(|&x| x as f32).collect()
    }
}

impl Phased for HoverTask {
    fn command(&mut self, action: &[f32]) -> [f64; 4] {
        let a: Vec<f64> = action[..self.level.dim()]
            .iter()
            .map(|&x| if x.is_finite() { f64::from(x).clamp(-1.0, 1.0) } else { 0.0 })
            .collect();
        let s = self.body.seen;
        let p = self.body.nominal.params();
        match self.level {
            ActionLevel::Rpm => {
                let (lo, hi) = p.rpm_command_range();
                let h = p.hover_rpm();
                [0, 1, 2, 3].map(|i| (h * (1.0 + 0.05 * a[i])).clamp(lo, hi))
            }
            ActionLevel::Attitude => {
                let r_d = rotation_from_euler_zyx(
                    a[0] * MAX_TILT_CMD_RAD,
                    a[1] * MAX_TILT_CMD_RAD,
                    a[2] * std::f64::consts::PI,
                );
                let f_z = p.weight_n() * (1.0 + 0.5 * a[3]);
                self.body.allocate(&self.attitude.wrench(&s, &r_d, f_z))
            }
            ActionLevel::Position => {
                let t = PositionTarget::hold(s.position_m + Vec3::new(a[0], a[1], a[2]), 0.0);
                self.body.allocate(&self.cascade.wrench(&s, &t).1)
            }
        }
    }

    body_access!();

    fn conclude(&mut self) -> Step {
        let state = self.observe();
        let truth = &self.body.state;
        let e = truth.position_m - self.target;
        let (roll, pitch, _) = truth.attitude.euler_angles();
        let out = e.x.abs() > MAX_ERROR_M
            || e.y.abs() > MAX_ERROR_M
            || e.z.abs() > MAX_ERROR_M
            || roll.abs() > MAX_TILT_RAD
            || pitch.abs() > MAX_TILT_RAD;
        let reward = (2.0 - e.norm().powi(4)).max(0.0);
        Step {
            state,
            reward: if reward.is_finite() { reward as f32 } else { 0.0 },
            terminated: out || !truth.is_finite(),
            truncated: self.body.steps >= self.episode_steps,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::component_rng;
    use crate::vehicle::VehicleParams;

    fn task(level: ActionLevel, waypoint: bool) -> HoverTask {
        let m = Quadrotor::new(VehicleParams::cf2x());
        HoverTask::new(m, level, waypoint, (0.02, 10, 8.0), DrlPolicies::shipped())
    }

    #[test]
    fn hovering_rotors_hold_the_start_and_the_episode_is_truncated_at_eight_seconds() {
        let mut t = task(ActionLevel::Rpm, false);
        let o = t.reset(&mut component_rng(1, "t"));
        assert!((o[2] - (0.1125 - 1.0) as f32).abs() < 1e-6, "{o:?}");
        let mut steps = 0;
        loop {
            let s = t.step(&[0.0; 4]);
            steps += 1;
            assert!(!s.terminated, "hover rpm stays put, step {steps}");
            if s.truncated {
                break;
            }
        }
        assert_eq!(steps, 400);
        assert!((t.state().position_m.z - 0.1125).abs() < 1e-6, "{}", t.state().position_m.z);
    }

    #[test]
    fn full_rpm_on_one_side_tilts_the_vehicle_past_the_limit_and_terminates() {
        let mut t = task(ActionLevel::Rpm, false);
        t.reset(&mut component_rng(1, "t"));
        let end = (0..400).map(|_| t.step(&[1.0, -1.0, -1.0, 1.0])).find(|s| s.terminated || s.truncated);
        assert!(end.is_some_and(|s| s.terminated && !s.truncated));
    }

    #[test]
    fn the_position_level_flies_the_cascade_to_the_waypoint_and_collects_reward() {
        let mut t = task(ActionLevel::Position, true);
        t.reset(&mut component_rng(3, "t"));
        let mut total = 0.0;
        for _ in 0..400 {
            // Ask for the target itself (clipped to 1 m away): the cascade flies there.
            let e = t.target() - t.state().position_m;
            let s = t.step(&[e.x as f32, e.y as f32, e.z as f32]);
            total += f64::from(s.reward);
            assert!(!s.terminated);
        }
        assert!((t.state().position_m - t.target()).norm() < 0.1, "{}", (t.state().position_m - t.target()).norm());
        assert!(total > 600.0, "{total}");
    }

    #[test]
    fn the_attitude_level_tilts_the_way_it_is_told_and_a_level_command_climbs_with_more_force() {
        let mut t = task(ActionLevel::Attitude, true);
        t.reset(&mut component_rng(3, "t"));
        for _ in 0..25 {
            t.step(&[0.0, 0.5, 0.0, 0.0]);
        }
        let (_, pitch, _) = t.state().attitude.euler_angles();
        assert!((pitch - 0.5 * MAX_TILT_CMD_RAD).abs() < 0.03, "{pitch}");
        assert!(t.state().velocity_mps.x > 0.1, "a positive pitch (FLU: nose down) accelerates towards +x");
        let mut t = task(ActionLevel::Attitude, true);
        t.reset(&mut component_rng(3, "t"));
        for _ in 0..10 {
            t.step(&[0.0, 0.0, 0.0, 0.4]);
        }
        assert!(t.state().velocity_mps.z > 0.2);
    }

    #[test]
    fn same_seed_same_episode_and_nan_actions_are_zero() {
        let run = |a: f32| {
            let mut t = task(ActionLevel::Rpm, true).randomized(Some(Randomize::default()));
            let mut obs = vec![t.reset(&mut component_rng(9, "t"))];
            for _ in 0..50 {
                obs.push(t.step(&[a, 0.0, 0.0, 0.0]).state);
            }
            obs
        };
        assert_eq!(run(0.0), run(0.0));
        assert_eq!(run(f32::NAN), run(0.0));
    }
}
