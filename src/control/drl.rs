//! The paper's DRL motion-control cascade (§4.1, Eq. 10–15) as one pure controller:
//! position + yaw target (+ target velocity) → desired forces from the horizontal and
//! vertical networks (Eq. 13) → desired roll and pitch (Eq. 14) → thrust and torques from
//! the angular network (Eq. 15) → rotor speeds by inverting Eq. (5) → PWM.
//!
//! The state builders here are the only place the networks' inputs are assembled; the
//! training environments use them too, so training and flight see identical inputs.

use super::{Controller, PositionTarget};
use crate::error::DataError;
use crate::math::{Vec3, attitude_error, radial_tangential, rotation_from_euler_zyx};
use crate::nn::{Policy, PolicyFile};
use crate::vehicle::{MotorCommand, Quadrotor, RigidBodyState, Wrench};
use nalgebra::Matrix3;
use std::path::Path;

/// The shipped angular policy (`policies/angular.toml`).
pub const ANGULAR_POLICY: &str = include_str!("../../policies/angular.toml");
/// The shipped vertical policy (`policies/vertical.toml`).
pub const VERTICAL_POLICY: &str = include_str!("../../policies/vertical.toml");
/// The shipped horizontal policy (`policies/horizontal.toml`).
pub const HORIZONTAL_POLICY: &str = include_str!("../../policies/horizontal.toml");

/// Maximum translational acceleration c_t of Eq. (13) (m/s²; the paper: 5).
pub const C_T: f64 = 5.0;
/// Maximum angular acceleration c_r of Eq. (15) (rad/s²; the paper: 20).
pub const C_R: f64 = 20.0;

/// Input names of each network, in order (written into the policy files).
pub fn input_names(controller: &str) -> Vec<String> {
    let v: &[&str] = match controller {
        "angular" => &["e_xi (rad, Eq. 12)", "omega_xi (rad/s)"],
        "vertical" => &["e_z (m)", "v_z (m/s)"],
        _ => &[
            "e_h (m)",
            "v_h (m/s)",
            "sign(e_h) e_z (m)",
            "sign(e_h) v_z (m/s)",
            "tilt towards h, Eq. 11 (rad)",
            "tilt rate (rad/s)",
        ],
    };
    v.iter().map(|s| (*s).to_string()).collect()
}

/// The three actor networks.
#[derive(Debug, Clone, PartialEq)]
pub struct DrlPolicies {
    /// α_a: shared by roll, pitch and yaw; input [e^ξ, ω^ξ].
    pub angular: Policy,
    /// α_v: input [e^z, v^z].
    pub vertical: Policy,
    /// α_h: shared by x and y; input of Eq. (10).
    pub horizontal: Policy,
}

impl DrlPolicies {
    /// The weights shipped in `policies/`.
    ///
    /// # Panics
    /// If a shipped file is corrupt (the tests load them).
    pub fn shipped() -> Self {
        let load = |t: &str, n: &str| {
            PolicyFile::from_toml_str(t, n)
                .and_then(|f| {
                    f.policy().map_err(|reason| crate::nn::PolicyFileError::Invalid { what: n.into(), reason })
                })
                .unwrap_or_else(|e| panic!("shipped policy is corrupt: {e}"))
        };
        Self {
            angular: load(ANGULAR_POLICY, "policies/angular.toml"),
            vertical: load(VERTICAL_POLICY, "policies/vertical.toml"),
            horizontal: load(HORIZONTAL_POLICY, "policies/horizontal.toml"),
        }
    }

    /// Loads `angular.toml`, `vertical.toml` and `horizontal.toml` from a directory.
    ///
    /// # Errors
    /// A [`DataError`] naming the file that could not be read or is invalid.
    pub fn from_dir(dir: &Path) -> Result<Self, DataError> {
        Ok(Self {
            angular: load_policy(dir, "angular", 2)?,
            vertical: load_policy(dir, "vertical", 2)?,
            horizontal: load_policy(dir, "horizontal", 6)?,
        })
    }
}

/// Loads `dir/<name>.toml` and checks it has `inputs` inputs and one output.
///
/// # Errors
/// A [`DataError`] naming the file that could not be read or is invalid.
pub fn load_policy(dir: &Path, name: &str, inputs: usize) -> Result<Policy, DataError> {
    let path = dir.join(format!("{name}.toml"));
    let what = path.display().to_string();
    let f =
        PolicyFile::from_file(&path).map_err(|e| DataError::Invalid { what: what.clone(), reason: e.to_string() })?;
    let net = f.policy().map_err(|reason| DataError::Invalid { what: what.clone(), reason })?;
    if net.inputs() != inputs || net.outputs() != 1 {
        return Err(DataError::Invalid {
            what,
            reason: format!("expected {inputs} inputs and 1 output, found {} and {}", net.inputs(), net.outputs()),
        });
    }
    Ok(net)
}

/// One policy evaluation with a single output.
pub fn eval(policy: &Policy, x: &[f32]) -> f64 {
    f64::from(policy.eval1(x))
}

/// sign(x) with sign(0) = 0.
fn sgn(x: f64) -> f64 {
    if x > 0.0 {
        1.0
    } else if x < 0.0 {
        -1.0
    } else {
        0.0
    }
}

/// Angular states of Eq. (10) for ξ = φ, θ, ψ: `[e^ξ, ω^ξ]` with e_R from Eq. (12).
pub fn angular_states(r: &Matrix3<f64>, r_d: &Matrix3<f64>, body_rate: &Vec3) -> [[f32; 2]; 3] {
    let e = attitude_error(r, r_d);
    std::array::from_fn(|k| [e[k] as f32, body_rate[k] as f32])
}

/// Vertical state of Eq. (10): `[e^z, v^z]` (error = position − target).
pub fn vertical_state(e_z: f64, v_z: f64) -> [f32; 2] {
    [e_z as f32, v_z as f32]
}

/// Horizontal state of Eq. (10) along the horizontal unit vector `u` (x̂ for s^x, ŷ for
/// s^y; h and T(h) for Eq. 18): `[e_u, v_u, sign(e_u) e^z, sign(e_u) v^z, tilt, tilt rate]`
/// where tilt = arctan(z_bᵀu / z_b^z) (Eq. 11) and its rate follows from Ṙ = R ω̂.
/// `e` is position − target and `v` the velocity error, world frame.
pub fn horizontal_state(s: &RigidBodyState, e: &Vec3, v: &Vec3, u: &Vec3) -> [f32; 6] {
    let (tilt, rate) = tilt_towards(s, u);
    horizontal_state_from(e.dot(u), v.dot(u), e.z, v.z, tilt, rate)
}

/// Tilt of the body z axis towards the horizontal unit vector `u`, arctan(z_bᵀu / z_b^z)
/// (Eq. 11, 19), and its rate from Ṙ = R ω̂ (rad, rad/s).
pub fn tilt_towards(s: &RigidBodyState, u: &Vec3) -> (f64, f64) {
    let r = s.attitude.to_rotation_matrix();
    let zb = r * Vec3::z();
    let w = s.body_rate_radps;
    let zb_dot = r * Vec3::new(w.y, -w.x, 0.0);
    let (a, b) = (zb.dot(u), zb.z);
    let (ad, bd) = (zb_dot.dot(u), zb_dot.z);
    ((a / b).atan(), (b * ad - a * bd) / (a * a + b * b))
}

/// `[e_u, v_u, sign(e_u) e^z, sign(e_u) v^z, tilt, tilt rate]` from its parts: Eq. (10)
/// with per-axis errors, Eq. (18)/(25) with the APF's pushed errors and velocity entries.
pub fn horizontal_state_from(e_u: f64, v_u: f64, e_z: f64, v_z: f64, tilt: f64, tilt_rate: f64) -> [f32; 6] {
    let sg = sgn(e_u);
    [e_u as f32, v_u as f32, (sg * e_z) as f32, (sg * v_z) as f32, tilt as f32, tilt_rate as f32]
}

/// Desired roll and pitch from desired world forces and yaw, Eq. (14).
pub fn desired_roll_pitch(f: &Vec3, yaw: f64) -> (f64, f64) {
    let (s, c) = yaw.sin_cos();
    let norm = f.norm().max(1e-9);
    let roll = ((s * f.x - c * f.y) / norm).clamp(-1.0, 1.0).asin();
    let pitch = ((c * f.x + s * f.y) / f.z.max(1e-9)).atan();
    (roll, pitch)
}

/// The attitude half of the cascade (Eq. 15): desired attitude + vertical force → thrust
/// and torques → motor command. On its own it is the simulator's inner loop for
/// SET_ATTITUDE_TARGET; the horizontal training environment flies through it too.
#[derive(Debug, Clone)]
pub struct DrlAttitude {
    model: Quadrotor,
    angular: Policy,
}

impl DrlAttitude {
    /// An attitude controller for `model` with the angular network α_a.
    pub fn new(model: Quadrotor, angular: Policy) -> Self {
        Self { model, angular }
    }

    /// The vehicle model it controls.
    pub fn model(&self) -> &Quadrotor {
        &self.model
    }

    /// Thrust and torques for a desired attitude `r_d` and desired vertical force `f_z`
    /// (N), Eq. (15): `f = f^z / (c_φ c_θ)` with the vehicle's current tilt, and
    /// `τ^ξ = I^ξ c_r μ_a(s^ξ)`.
    pub fn wrench(&self, s: &RigidBodyState, r_d: &Matrix3<f64>, f_z: f64) -> Wrench {
        let r = *s.attitude.to_rotation_matrix().matrix();
        let states = angular_states(&r, r_d, &s.body_rate_radps);
        let j = self.model.inertia();
        let mu = self.angular.eval_n([&states[0], &states[1], &states[2]]).map(f64::from);
        let torque = Vec3::new(j.x * C_R * mu[0], j.y * C_R * mu[1], j.z * C_R * mu[2]);
        // c_φ c_θ = z_b^z; below 0.2 (tilt > 78°) the division would explode: hold it there.
        let thrust = f_z.max(0.0) / r[(2, 2)].max(0.2);
        Wrench { thrust_n: thrust, torque_nm: torque }
    }

    /// Rotor speeds (rpm) for a wrench: inverse of Eq. (5) with PX4's desaturation order,
    /// inside the PWM range.
    pub fn rotor_rpm(&self, w: &Wrench) -> [f64; 4] {
        let (lo, hi) = self.model.params().pwm_rpm_range();
        self.model.mixer().allocate(w, lo, hi)
    }

    /// PWM motor command for a wrench.
    pub fn motor_command(&self, w: &Wrench) -> MotorCommand {
        let p = self.model.params();
        MotorCommand::Pwm(self.rotor_rpm(w).map(|r| p.rpm_to_pwm(r)))
    }

    /// Desired attitude (body → world) and collective thrust (N, along body z) → motor
    /// command.
    pub fn command(&self, s: &RigidBodyState, attitude: &nalgebra::UnitQuaternion<f64>, thrust_n: f64) -> MotorCommand {
        let r_d = *attitude.to_rotation_matrix().matrix();
        let mut w = self.wrench(s, &r_d, 0.0);
        w.thrust_n = thrust_n.max(0.0);
        self.motor_command(&w)
    }
}

/// How the horizontal network sees the horizontal plane.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum HorizontalFrame {
    /// Eq. (10)–(11) as written: one evaluation along world x (s^x), one along world y (s^y).
    Axes,
    /// The isotropic frame of Eq. (17)–(20): radial h = e_h/|e_h| and tangential
    /// T(h) = h × [0, 0, −1], so the response to a target does not depend on its bearing.
    /// Without the APF's clipping (d_c) and velocity scaling, which the APF layer adds.
    #[default]
    Isotropic,
}

/// The whole cascade for one vehicle.
#[derive(Debug, Clone)]
pub struct DrlCascade {
    attitude: DrlAttitude,
    vertical: Policy,
    horizontal: Policy,
    frame: HorizontalFrame,
}

impl DrlCascade {
    /// A cascade for `model` with `policies`.
    pub fn new(model: Quadrotor, policies: DrlPolicies) -> Self {
        Self {
            attitude: DrlAttitude::new(model, policies.angular),
            vertical: policies.vertical,
            horizontal: policies.horizontal,
            frame: HorizontalFrame::default(),
        }
    }

    /// The same cascade with another horizontal frame.
    pub fn with_frame(mut self, frame: HorizontalFrame) -> Self {
        self.frame = frame;
        self
    }

    /// The horizontal frame in use.
    pub fn frame(&self) -> HorizontalFrame {
        self.frame
    }

    /// The shipped policies on `model`.
    pub fn shipped(model: Quadrotor) -> Self {
        Self::new(model, DrlPolicies::shipped())
    }

    /// The attitude half.
    pub fn attitude(&self) -> &DrlAttitude {
        &self.attitude
    }

    /// Desired world force from the translational networks, Eq. (13):
    /// `f^z = m (c_t μ_v(s^z) + g)` and, horizontally, `f^x = m c_t μ_h(s^x)`,
    /// `f^y = m c_t μ_h(s^y)` ([`HorizontalFrame::Axes`]) or Eq. (20)
    /// `m c_t μ_h(s^rad) h + m c_t μ_h(s^tan) T(h)` ([`HorizontalFrame::Isotropic`]).
    /// The velocity slots carry v − v_target, so a moving target (the APF's) is tracked.
    pub fn desired_force(&self, s: &RigidBodyState, t: &PositionTarget) -> Vec3 {
        let p = self.attitude.model.params();
        let m = p.body.mass_kg;
        let e = s.position_m - t.position_m;
        let v = s.velocity_mps - t.velocity_mps;
        let (u1, u2) = match self.frame {
            HorizontalFrame::Axes => (Vec3::x(), Vec3::y()),
            HorizontalFrame::Isotropic => radial_tangential(&e),
        };
        let mu = self.horizontal_pair(&horizontal_state(s, &e, &v, &u1), &horizontal_state(s, &e, &v, &u2));
        let fh = u1 * (m * C_T * mu.0) + u2 * (m * C_T * mu.1);
        Vec3::new(fh.x, fh.y, vertical_force(&self.vertical, &self.attitude.model, e.z, v.z))
    }

    /// Desired attitude (Eq. 14) and wrench (Eq. 15) for a position target.
    pub fn wrench(&self, s: &RigidBodyState, t: &PositionTarget) -> (Matrix3<f64>, Wrench) {
        self.wrench_for_force(s, &self.desired_force(s, t), t.yaw_rad)
    }

    /// Desired attitude (Eq. 14) and wrench (Eq. 15) for a desired world force and yaw.
    pub fn wrench_for_force(&self, s: &RigidBodyState, f: &Vec3, yaw: f64) -> (Matrix3<f64>, Wrench) {
        let (roll, pitch) = desired_roll_pitch(f, yaw);
        let r_d = rotation_from_euler_zyx(roll, pitch, yaw);
        let w = self.attitude.wrench(s, &r_d, f.z);
        (r_d, w)
    }

    /// μ_h(s) (the horizontal network).
    pub fn horizontal(&self, state: &[f32; 6]) -> f64 {
        eval(&self.horizontal, state)
    }

    /// μ_h of two states in one interleaved pass, bitwise the two [`Self::horizontal`]s.
    pub fn horizontal_pair(&self, a: &[f32; 6], b: &[f32; 6]) -> (f64, f64) {
        let [x, y] = self.horizontal.eval_n([a, b]);
        (f64::from(x), f64::from(y))
    }

    /// `f^z` of Eq. (13) for a vertical error and velocity (N).
    pub fn vertical_force(&self, e_z: f64, v_z: f64) -> f64 {
        vertical_force(&self.vertical, &self.attitude.model, e_z, v_z)
    }
}

/// `f^z = m (c_t μ_v([e^z, v^z]) + g)` of Eq. (13) (N).
pub fn vertical_force(vertical: &Policy, model: &Quadrotor, e_z: f64, v_z: f64) -> f64 {
    let p = model.params();
    p.body.mass_kg * (C_T * eval(vertical, &vertical_state(e_z, v_z)) + p.body.gravity_mps2)
}

impl Controller for DrlCascade {
    fn update(&mut self, state: &RigidBodyState, target: &PositionTarget, _dt: f64) -> MotorCommand {
        let (_, w) = self.wrench(state, target);
        self.attitude.motor_command(&w)
    }

    fn reset(&mut self) {}
}
