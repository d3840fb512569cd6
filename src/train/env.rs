//! The three training environments of the paper's §4.1, on this crate's vehicle model:
//! angular (pitch as prototype), vertical, and horizontal (x as prototype, flown through
//! the trained angular and vertical networks). Reward Eq. (16): `r_t = |e_t| − |e_{t+1}|`.
//! No obstacles, no disturbances, free space (no floor).

use crate::control::drl::{
    C_R, C_T, DrlAttitude, angular_states, desired_roll_pitch, horizontal_state, vertical_force, vertical_state,
};
use crate::math::{Vec3, rotation_from_euler_zyx};
use crate::nn::Policy;
use crate::rng::{ComponentRng, uniform};
use crate::vehicle::{Quadrotor, RigidBodyState, Wrench};

/// One environment step's result.
#[derive(Debug, Clone, PartialEq)]
pub struct Step {
    /// Next state s_{t+1}.
    pub state: Vec<f32>,
    /// Reward r_t, Eq. (16).
    pub reward: f32,
    /// The episode ended in a terminal state (no bootstrap): only a non-finite vehicle state.
    pub terminated: bool,
    /// The episode hit its step limit (bootstrap through it).
    pub truncated: bool,
}

/// A training environment with one action in (−1, 1).
pub trait Env {
    /// Length of the state vector.
    fn state_dim(&self) -> usize;
    /// Steps per episode.
    fn episode_steps(&self) -> usize;
    /// Starts an episode with a fresh random target; returns s_0.
    fn reset(&mut self, rng: &mut ComponentRng) -> Vec<f32>;
    /// Applies the action for one control step.
    fn step(&mut self, action: f32) -> Step;
}

/// Reward Eq. (16): positive when the error shrinks.
pub fn reward(e_now: f64, e_next: f64) -> f32 {
    (e_now.abs() - e_next.abs()) as f32
}

/// What every environment shares: the vehicle, its state and the control timing.
#[derive(Debug, Clone)]
struct Body {
    model: Quadrotor,
    state: RigidBodyState,
    control_dt: f64,
    substeps: u32,
    steps: usize,
}

impl Body {
    fn new(model: Quadrotor, control_dt: f64, substeps: u32) -> Self {
        let h = model.params().hover_rpm();
        Self { state: RigidBodyState::at_rest(Vec3::zeros(), 0.0, h), model, control_dt, substeps, steps: 0 }
    }

    fn reset(&mut self) {
        let h = self.model.params().hover_rpm();
        self.state = RigidBodyState::at_rest(Vec3::new(0.0, 0.0, 10.0), 0.0, h);
        self.steps = 0;
    }

    /// Allocates the wrench (inverse Eq. 5, PWM range) and integrates one control step.
    fn apply(&mut self, w: &Wrench) {
        let p = self.model.params();
        let (lo, hi) = p.pwm_rpm_range();
        let rpm = self.model.mixer().allocate(w, lo, hi);
        let dt = self.control_dt / f64::from(self.substeps);
        for _ in 0..self.substeps {
            self.state = self.model.step(&self.state, &rpm, dt);
        }
        self.steps += 1;
    }

    fn hover_thrust(&self) -> f64 {
        self.model.params().weight_n()
    }

    /// The step's result after `apply`: reward Eq. (16) from the error before (`e0`) and
    /// after (`e1`), termination on a non-finite state, truncation at `limit` steps.
    fn result(&self, e0: f64, e1: f64, state: Vec<f32>, limit: usize) -> Step {
        Step { reward: reward(e0, e1), state, terminated: !self.state.is_finite(), truncated: self.steps >= limit }
    }
}

/// Angular environment (pitch prototype): target θ_d uniform in (−π/2, π/2), 100 steps,
/// state `[e^θ, ω^θ]`, action → τ^θ = I^θ c_r a (Eq. 15) with τ^φ = τ^ψ = 0.
///
/// The paper sets f_d = 0 while training this controller. With motors that cannot spin
/// backwards, zero thrust leaves no room for any torque through Eq. (5), so fieldpilot
/// holds the hover thrust m g instead; the attitude dynamics do not depend on translation.
#[derive(Debug, Clone)]
pub struct AngularEnv {
    body: Body,
    target: f64,
    error: f64,
}

impl AngularEnv {
    /// On `model`, control step `control_dt` with `substeps` physics steps each.
    pub fn new(model: Quadrotor, control_dt: f64, substeps: u32) -> Self {
        Self { body: Body::new(model, control_dt, substeps), target: 0.0, error: 0.0 }
    }

    fn observe(&mut self) -> Vec<f32> {
        let r = *self.body.state.attitude.to_rotation_matrix().matrix();
        let rd = rotation_from_euler_zyx(0.0, self.target, 0.0);
        let s = angular_states(&r, &rd, &self.body.state.body_rate_radps)[1];
        self.error = f64::from(s[0]);
        s.to_vec()
    }
}

impl Env for AngularEnv {
    fn state_dim(&self) -> usize {
        2
    }

    fn episode_steps(&self) -> usize {
        100
    }

    fn reset(&mut self, rng: &mut ComponentRng) -> Vec<f32> {
        self.body.reset();
        let half = std::f64::consts::FRAC_PI_2;
        self.target = uniform(rng, -half, half);
        self.observe()
    }

    fn step(&mut self, action: f32) -> Step {
        let e0 = self.error;
        let j = self.body.model.inertia();
        let w = Wrench {
            thrust_n: self.body.hover_thrust(),
            torque_nm: Vec3::new(0.0, j.y * C_R * f64::from(action), 0.0),
        };
        self.body.apply(&w);
        let state = self.observe();
        self.body.result(e0, self.error, state, self.episode_steps())
    }
}

/// Vertical environment: target height change uniform in [−5, 5] m, 500 steps, state
/// `[e^z, v^z]`, action → f_d = m (c_t a + g) (level, so c_φ c_θ = 1), torques zero.
#[derive(Debug, Clone)]
pub struct VerticalEnv {
    body: Body,
    target_z: f64,
    error: f64,
}

impl VerticalEnv {
    /// On `model`, control step `control_dt` with `substeps` physics steps each.
    pub fn new(model: Quadrotor, control_dt: f64, substeps: u32) -> Self {
        Self { body: Body::new(model, control_dt, substeps), target_z: 0.0, error: 0.0 }
    }

    fn observe(&mut self) -> Vec<f32> {
        let s = &self.body.state;
        self.error = s.position_m.z - self.target_z;
        vertical_state(self.error, s.velocity_mps.z).to_vec()
    }
}

impl Env for VerticalEnv {
    fn state_dim(&self) -> usize {
        2
    }

    fn episode_steps(&self) -> usize {
        500
    }

    fn reset(&mut self, rng: &mut ComponentRng) -> Vec<f32> {
        self.body.reset();
        self.target_z = self.body.state.position_m.z + uniform(rng, -5.0, 5.0);
        self.observe()
    }

    fn step(&mut self, action: f32) -> Step {
        let e0 = self.error;
        let p = self.body.model.params();
        let thrust = p.body.mass_kg * (C_T * f64::from(action) + p.body.gravity_mps2);
        self.body.apply(&Wrench { thrust_n: thrust, torque_nm: Vec3::zeros() });
        let state = self.observe();
        self.body.result(e0, self.error, state, self.episode_steps())
    }
}

/// Horizontal environment (x prototype), trained after the angular and vertical networks:
/// target x uniform in [−5, 5] m and a height change uniform in [−2.5, 2.5] m
/// (fieldpilot's choice: the paper gives [−5, 5] for translational targets and says s^x
/// carries height information; ±2.5 m covers every height change from mid-height of the
/// paper's 5 m room, and with ±1 m the network overshot horizontally by up to 1 m on
/// climbs of 1.5–2 m, whose sign(e) e^z inputs it had never seen), 500 steps, state s^x of
/// Eq. (10).
/// The action gives f^x = m c_t a; f^y = 0 (y target 0); f^z from the vertical network;
/// roll/pitch from Eq. (14); thrust and torques from Eq. (15) through the same
/// [`DrlAttitude`] that flies the vehicle later.
#[derive(Debug, Clone)]
pub struct HorizontalEnv {
    body: Body,
    attitude: DrlAttitude,
    vertical: Policy,
    target: Vec3,
    error: f64,
}

impl HorizontalEnv {
    /// On `model` with the trained angular and vertical networks.
    pub fn new(model: Quadrotor, control_dt: f64, substeps: u32, angular: Policy, vertical: Policy) -> Self {
        Self {
            attitude: DrlAttitude::new(model.clone(), angular),
            body: Body::new(model, control_dt, substeps),
            vertical,
            target: Vec3::zeros(),
            error: 0.0,
        }
    }

    fn observe(&mut self) -> Vec<f32> {
        let s = &self.body.state;
        let e = s.position_m - self.target;
        self.error = e.x;
        horizontal_state(s, &e, &s.velocity_mps, &Vec3::x()).to_vec()
    }
}

impl Env for HorizontalEnv {
    fn state_dim(&self) -> usize {
        6
    }

    fn episode_steps(&self) -> usize {
        500
    }

    fn reset(&mut self, rng: &mut ComponentRng) -> Vec<f32> {
        self.body.reset();
        let p = self.body.state.position_m;
        self.target = Vec3::new(p.x + uniform(rng, -5.0, 5.0), p.y, p.z + uniform(rng, -2.5, 2.5));
        self.observe()
    }

    fn step(&mut self, action: f32) -> Step {
        let e0 = self.error;
        let s = self.body.state;
        let m = self.body.model.params().body.mass_kg;
        let e = s.position_m - self.target;
        let fz = vertical_force(&self.vertical, &self.body.model, e.z, s.velocity_mps.z);
        let f = Vec3::new(m * C_T * f64::from(action), 0.0, fz);
        let (roll, pitch) = desired_roll_pitch(&f, 0.0);
        let w = self.attitude.wrench(&s, &rotation_from_euler_zyx(roll, pitch, 0.0), fz);
        self.body.apply(&w);
        let state = self.observe();
        self.body.result(e0, self.error, state, self.episode_steps())
    }
}
