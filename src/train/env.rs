//! The three training environments of the paper's §4.1, on this crate's vehicle model:
//! angular (pitch as prototype), vertical, and horizontal (x as prototype, flown through
//! the trained angular and vertical networks). Reward Eq. (16): `r_t = |e_t| − |e_{t+1}|`.
//! No obstacles, free space (no floor); no disturbances unless [`Randomize`] (issue #28,
//! `fieldpilot train --randomize`) is on.

use crate::control::drl::{
    C_R, C_T, DrlAttitude, angular_states, desired_roll_pitch, horizontal_state, vertical_force, vertical_state,
};
use crate::estimate::{EstimateParams, EstimatePreset, Estimator};
use crate::math::{Vec3, rotation_from_euler_zyx};
use crate::nn::Policy;
use crate::rng::{ComponentRng, component_rng, uniform};
use crate::vehicle::{AeroParams, AirLoad, Quadrotor, RigidBodyState, Wrench};
use crate::wind::{Gusts, WindParams};

/// Domain randomisation of the training environments (issue #28): every episode flies a
/// vehicle whose mass and motor time constant differ from the model's, in a wind, and observes
/// its state through one of the estimate presets; the reward (Eq. 16) stays the true error's.
/// The controllers being trained, and the cascade they fly through, keep the nominal model.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Randomize {
    /// Mass drawn uniform within ± this share of the model's (0.1 = ±10 %).
    pub mass_share: f64,
    /// Motor time constant T_m drawn uniform within these factors of the model's.
    pub motor_factor: (f64, f64),
    /// Mean wind speed drawn uniform in [0, this] (m/s), from any direction, with the
    /// handbook's gusts.
    pub wind_max_mps: f64,
    /// The state observed through an estimate preset drawn among all four (else the truth).
    pub estimates: bool,
}

impl Default for Randomize {
    /// ±10 % mass, T_m × 0.5–1.5, winds up to 2 m/s, every estimate preset.
    fn default() -> Self {
        Self { mass_share: 0.1, motor_factor: (0.5, 1.5), wind_max_mps: 2.0, estimates: true }
    }
}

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

/// An environment whose step splits around its physics, so that a batch of them can step
/// their vehicles four at a time ([`super::batch::step_batch`]): [`Phased::command`] turns the
/// action into rotor speeds, the physics integrates one control step, [`Phased::conclude`]
/// observes and judges. `command`, the physics, `conclude` is exactly one `step`.
pub trait Phased {
    /// This step's steady-state rotor speeds for `action` (rpm).
    fn command(&mut self, action: &[f32]) -> [f64; 4];
    /// The vehicle.
    fn body(&self) -> &Body;
    /// The vehicle, to step.
    fn body_mut(&mut self) -> &mut Body;
    /// The step's result, after the physics.
    fn conclude(&mut self) -> Step;
    /// One whole step.
    fn step_phased(&mut self, action: &[f32]) -> Step {
        let rpm = self.command(action);
        self.body_mut().apply_rpm(&rpm);
        self.conclude()
    }
}

/// [`Phased`]'s accessors of an environment's `body` field.
macro_rules! body_access {
    () => {
        fn body(&self) -> &Body {
            &self.body
        }

        fn body_mut(&mut self) -> &mut Body {
            &mut self.body
        }
    };
}
pub(super) use body_access;

/// The accessors and the step's result of the paper's three environments: observe, then
/// reward Eq. (16) from the error before the step and after it.
macro_rules! paper_phased_parts {
    () => {
        body_access!();

        fn conclude(&mut self) -> Step {
            let state = self.observe();
            self.body.result(self.body.error_before, self.error, state, self.episode_steps())
        }
    };
}

/// Reward Eq. (16): positive when the error shrinks.
pub fn reward(e_now: f64, e_next: f64) -> f32 {
    (e_now.abs() - e_next.abs()) as f32
}

/// What every environment shares: the vehicle (the plant, randomised or the model), its true
/// state, what the controller sees of it, and the control timing. Opaque outside `train`.
#[derive(Debug, Clone)]
pub struct Body {
    /// The model the controllers are trained for.
    pub(super) nominal: Quadrotor,
    /// The vehicle flown this episode (the model unless randomised).
    pub(super) model: Quadrotor,
    pub(super) state: RigidBodyState,
    /// What the controller observes (the truth unless randomised).
    pub(super) seen: RigidBodyState,
    pub(super) control_dt: f64,
    pub(super) substeps: u32,
    pub(super) steps: usize,
    pub(super) randomize: Option<Randomize>,
    pub(super) air: Option<(Gusts, AirLoad)>,
    pub(super) estimator: Option<Estimator>,
    /// The tracked error before the step under way (Eq. 16's |e_t|).
    pub(super) error_before: f64,
}

impl Body {
    pub(super) fn new(model: Quadrotor, control_dt: f64, substeps: u32) -> Self {
        let h = model.params().hover_rpm();
        let s = RigidBodyState::at_rest(Vec3::zeros(), 0.0, h);
        Self {
            nominal: model.clone(),
            state: s,
            seen: s,
            model,
            control_dt,
            substeps,
            steps: 0,
            randomize: None,
            air: None,
            estimator: None,
            error_before: 0.0,
        }
    }

    /// A new episode: at rest at 10 m; with randomisation, this episode's vehicle, wind and
    /// estimate drawn from `rng` first (nothing is drawn without it).
    fn reset(&mut self, rng: &mut ComponentRng) {
        self.reset_at(rng, Vec3::new(0.0, 0.0, 10.0));
    }

    /// [`Body::reset`] at rest at `start`.
    pub(super) fn reset_at(&mut self, rng: &mut ComponentRng, start: Vec3) {
        if let Some(r) = self.randomize {
            let mut p = self.nominal.params().clone();
            p.body.mass_kg *= uniform(rng, 1.0 - r.mass_share, 1.0 + r.mass_share);
            p.motor.time_constant_s *= uniform(rng, r.motor_factor.0, r.motor_factor.1);
            self.model = Quadrotor::new(p);
            let wind = WindParams::new(uniform(rng, 0.0, r.wind_max_mps), uniform(rng, 0.0, 360.0));
            let seed = rand_core::Rng::next_u64(rng);
            let drag = if self.model.params().aero.has_drag() { [0.0; 3] } else { AeroParams::FORSTER_ROTOR_DRAG };
            self.air = Some((
                Gusts::new(&wind, self.control_dt, component_rng(seed, "train/wind")),
                AirLoad { air_world_mps: wind.mean_world_mps(), rotor_drag: drag },
            ));
            let preset = EstimatePreset::ALL[(uniform(rng, 0.0, 4.0) as usize).min(3)];
            self.estimator = (r.estimates && preset != EstimatePreset::Truth)
                .then(|| Estimator::new(EstimateParams::preset(preset), component_rng(seed, "train/estimate")));
        }
        let h = self.model.params().hover_rpm();
        self.state = RigidBodyState::at_rest(start, 0.0, h);
        self.seen = self.state;
        self.steps = 0;
    }

    /// Integrates one control step with steady-state rotor speeds `rpm` (the motors lag them
    /// by their time constant); then the controller's view of the new state.
    pub(super) fn apply_rpm(&mut self, rpm: &[f64; 4]) {
        let dt = self.physics_dt();
        self.begin_physics();
        for _ in 0..self.substeps {
            self.state = match &self.air {
                Some((_, a)) => self.model.step_in_air(&self.state, rpm, dt, a),
                None => self.model.step(&self.state, rpm, dt),
            };
        }
        self.end_physics();
    }

    /// One physics step (s).
    pub(super) fn physics_dt(&self) -> f64 {
        self.control_dt / f64::from(self.substeps)
    }

    /// Before a control step's physics: this step's gust.
    pub(super) fn begin_physics(&mut self) {
        if let Some((g, a)) = &mut self.air {
            a.air_world_mps = g.step();
        }
    }

    /// After a control step's physics: the controller's view of the new state.
    pub(super) fn end_physics(&mut self) {
        self.seen = match &mut self.estimator {
            Some(e) => e.step(&self.state, self.control_dt).state,
            None => self.state,
        };
        self.steps += 1;
    }

    /// Whether its physics is `Quadrotor::step` of the nominal model (no wind, not
    /// randomised), so that four of them may step together ([`super::batch`]).
    pub(super) fn is_plain(&self) -> bool {
        self.air.is_none() && self.randomize.is_none()
    }

    /// Rotor speeds for a wrench: inverse Eq. (5) in the PWM range.
    pub(super) fn allocate(&self, w: &Wrench) -> [f64; 4] {
        let (lo, hi) = self.model.params().pwm_rpm_range();
        self.model.mixer().allocate(w, lo, hi)
    }

    /// The weight of the model the controller believes in (N).
    fn hover_thrust(&self) -> f64 {
        self.nominal.params().weight_n()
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
        let rd = rotation_from_euler_zyx(0.0, self.target, 0.0);
        let state_of = |st: &RigidBodyState| {
            angular_states(st.attitude.to_rotation_matrix().matrix(), &rd, &st.body_rate_radps)[1]
        };
        self.error = f64::from(state_of(&self.body.state)[0]);
        state_of(&self.body.seen).to_vec()
    }
}

impl AngularEnv {
    /// The same environment with every episode randomised (or not: `None`).
    pub fn randomized(mut self, r: Option<Randomize>) -> Self {
        self.body.randomize = r;
        self
    }

    /// The vehicle's true state now.
    pub fn state(&self) -> &RigidBodyState {
        &self.body.state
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
        self.body.reset(rng);
        let half = std::f64::consts::FRAC_PI_2;
        self.target = uniform(rng, -half, half);
        self.observe()
    }

    fn step(&mut self, action: f32) -> Step {
        self.step_phased(&[action])
    }
}

impl Phased for AngularEnv {
    fn command(&mut self, action: &[f32]) -> [f64; 4] {
        self.body.error_before = self.error;
        let j = self.body.nominal.inertia();
        let w = Wrench {
            thrust_n: self.body.hover_thrust(),
            torque_nm: Vec3::new(0.0, j.y * C_R * f64::from(action[0]), 0.0),
        };
        self.body.allocate(&w)
    }

    paper_phased_parts!();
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
        self.error = self.body.state.position_m.z - self.target_z;
        let s = &self.body.seen;
        vertical_state(s.position_m.z - self.target_z, s.velocity_mps.z).to_vec()
    }
}

impl VerticalEnv {
    /// The same environment with every episode randomised (or not: `None`).
    pub fn randomized(mut self, r: Option<Randomize>) -> Self {
        self.body.randomize = r;
        self
    }

    /// The vehicle's true state now.
    pub fn state(&self) -> &RigidBodyState {
        &self.body.state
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
        self.body.reset(rng);
        self.target_z = self.body.state.position_m.z + uniform(rng, -5.0, 5.0);
        self.observe()
    }

    fn step(&mut self, action: f32) -> Step {
        self.step_phased(&[action])
    }
}

impl Phased for VerticalEnv {
    fn command(&mut self, action: &[f32]) -> [f64; 4] {
        self.body.error_before = self.error;
        let p = self.body.nominal.params();
        let thrust = p.body.mass_kg * (C_T * f64::from(action[0]) + p.body.gravity_mps2);
        self.body.allocate(&Wrench { thrust_n: thrust, torque_nm: Vec3::zeros() })
    }

    paper_phased_parts!();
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
        self.error = self.body.state.position_m.x - self.target.x;
        let s = &self.body.seen;
        let e = s.position_m - self.target;
        horizontal_state(s, &e, &s.velocity_mps, &Vec3::x()).to_vec()
    }
}

impl HorizontalEnv {
    /// The same environment with every episode randomised (or not: `None`).
    pub fn randomized(mut self, r: Option<Randomize>) -> Self {
        self.body.randomize = r;
        self
    }

    /// The vehicle's true state now.
    pub fn state(&self) -> &RigidBodyState {
        &self.body.state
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
        self.body.reset(rng);
        let p = self.body.state.position_m;
        self.target = Vec3::new(p.x + uniform(rng, -5.0, 5.0), p.y, p.z + uniform(rng, -2.5, 2.5));
        self.observe()
    }

    fn step(&mut self, action: f32) -> Step {
        self.step_phased(&[action])
    }
}

impl Phased for HorizontalEnv {
    fn command(&mut self, action: &[f32]) -> [f64; 4] {
        self.body.error_before = self.error;
        let s = self.body.seen;
        let m = self.body.nominal.params().body.mass_kg;
        let e = s.position_m - self.target;
        let fz = vertical_force(&self.vertical, &self.body.nominal, e.z, s.velocity_mps.z);
        let f = Vec3::new(m * C_T * f64::from(action[0]), 0.0, fz);
        let (roll, pitch) = desired_roll_pitch(&f, 0.0);
        let w = self.attitude.wrench(&s, &rotation_from_euler_zyx(roll, pitch, 0.0), fz);
        self.body.allocate(&w)
    }

    paper_phased_parts!();
}
