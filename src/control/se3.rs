//! Geometric tracking control on SE(3) (Lee, Leok, McClamroch 2010; with the integral
//! term of Goodarzi, Lee, Lee 2013, the paper's ref. [45]). The yardstick for the DRL
//! controllers and the fallback inner loop of the simulator's autopilot modes.
//!
//! With e_x = p − p_d and e_v = v − v_d (world frame), per unit mass:
//!
//! ```text
//! a_cmd = −k_x sat(e_x) − k_v e_v − k_i ∫e_x dt + g e₃            (tilt-limited)
//! f     = m a_cmd · R e₃                                          thrust (N)
//! b₃d   = a_cmd / |a_cmd|,  b₂d = b₃d × b₁c / |·|,  b₁d = b₂d × b₃d,  b₁c = (cos ψ_d, sin ψ_d, 0)
//! e_R   = ½ (R_dᵀR − RᵀR_d)^∨,  e_ω = ω                          (Eq. 12 of the paper)
//! τ     = J(−k_R e_R − k_ω e_ω) + ω × Jω                          torque (N·m)
//! ```
//!
//! then rotor speeds by inverting Eq. (5) with roll/pitch > thrust > yaw priority
//! ([`crate::vehicle::Mixer::allocate`]), then PWM.
//! `sat` clamps the horizontal and vertical position error so that long flights cruise at
//! a bounded speed instead of demanding huge accelerations.

use super::{Controller, PositionTarget};
use crate::error::ConfigError;
use crate::math::{Vec3, attitude_error};
use crate::vehicle::{MotorCommand, Quadrotor, RigidBodyState, Wrench};
use nalgebra::Matrix3;

/// Gains and limits, normalised by mass and inertia (so they carry over between airframes).
#[derive(Debug, Clone, PartialEq)]
pub struct Se3Gains {
    /// k_x: position gain (1/s²). Default 6: with k_v = 4.5 a damping ratio ≈ 0.92 at 2.4 rad/s.
    pub position: f64,
    /// k_v: velocity gain (1/s). Default 4.5.
    pub velocity: f64,
    /// k_i: integral gain (1/s³). Default 0 (the model is exact); set it when the
    /// controller's mass or the vehicle's thrust is uncertain.
    pub integral: f64,
    /// Clamp of the integral term (m/s²). Default 2.
    pub integral_limit_mps2: f64,
    /// k_R: attitude gain (1/s²). Default 300 (≈ 17 rad/s, well under the 50 Hz loop).
    pub attitude: f64,
    /// k_ω: rate gain (1/s). Default 30 (damping ≈ 0.87).
    pub rate: f64,
    /// Horizontal position error clamp (m). Default 1.5: cruise ≈ k_x/k_v · 1.5 = 2 m/s,
    /// the paper's v̄.
    pub max_horizontal_error_m: f64,
    /// Vertical position error clamp (m). Default 1.
    pub max_vertical_error_m: f64,
    /// Largest commanded tilt (rad). Default 0.6 (34°).
    pub max_tilt_rad: f64,
}

impl Default for Se3Gains {
    fn default() -> Self {
        Self {
            position: 6.0,
            velocity: 4.5,
            integral: 0.0,
            integral_limit_mps2: 2.0,
            attitude: 300.0,
            rate: 30.0,
            max_horizontal_error_m: 1.5,
            max_vertical_error_m: 1.0,
            max_tilt_rad: 0.6,
        }
    }
}

impl Se3Gains {
    /// Checks the gains.
    ///
    /// # Errors
    /// A message naming the bad gain.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let named = [
            ("position", self.position),
            ("velocity", self.velocity),
            ("attitude", self.attitude),
            ("rate", self.rate),
            ("max_horizontal_error_m", self.max_horizontal_error_m),
            ("max_vertical_error_m", self.max_vertical_error_m),
            ("max_tilt_rad", self.max_tilt_rad),
        ];
        for (n, v) in named {
            if !(v.is_finite() && v > 0.0) {
                return Err(ConfigError(format!("se3.{n} must be finite and > 0 (got {v})")));
            }
        }
        if !(self.integral.is_finite()
            && self.integral >= 0.0
            && self.integral_limit_mps2.is_finite()
            && self.integral_limit_mps2 >= 0.0)
        {
            return Err(ConfigError("se3.integral and se3.integral_limit_mps2 must be finite and >= 0".into()));
        }
        if self.max_tilt_rad >= std::f64::consts::FRAC_PI_2 {
            return Err(ConfigError("se3.max_tilt_rad must be below pi/2".into()));
        }
        Ok(())
    }
}

/// The SE(3) geometric controller for one vehicle.
#[derive(Debug, Clone)]
pub struct Se3Controller {
    model: Quadrotor,
    gains: Se3Gains,
    integral: Vec3,
}

impl Se3Controller {
    /// A controller for `model` (whose parameters it believes) with `gains`.
    ///
    /// # Errors
    /// When the gains are invalid.
    pub fn try_new(model: Quadrotor, gains: Se3Gains) -> Result<Self, ConfigError> {
        gains.validate()?;
        Ok(Self { model, gains, integral: Vec3::zeros() })
    }

    /// Default gains.
    pub fn new(model: Quadrotor) -> Self {
        Self { model, gains: Se3Gains::default(), integral: Vec3::zeros() }
    }

    /// Desired thrust (N) and torque (N·m) for a state and target; advances the
    /// integrator by `dt`.
    pub fn wrench(&mut self, s: &RigidBodyState, t: &PositionTarget, dt: f64) -> Wrench {
        let g = &self.gains;
        let p = self.model.params();
        let (m, grav) = (p.body.mass_kg, p.body.gravity_mps2);
        let mut ex = s.position_m - t.position_m;
        let eh = ex.xy().norm();
        if eh > g.max_horizontal_error_m {
            let k = g.max_horizontal_error_m / eh;
            ex.x *= k;
            ex.y *= k;
        }
        ex.z = ex.z.clamp(-g.max_vertical_error_m, g.max_vertical_error_m);
        let ev = s.velocity_mps - t.velocity_mps;
        if g.integral > 0.0 {
            self.integral += ex * dt;
            let lim = g.integral_limit_mps2 / g.integral;
            self.integral = self.integral.map(|v| v.clamp(-lim, lim));
        }
        let mut a = -g.position * ex - g.velocity * ev - g.integral * self.integral + Vec3::new(0.0, 0.0, grav);
        // Keep the thrust pointing upwards and within the tilt limit.
        a.z = a.z.max(0.1 * grav);
        let ah = a.xy().norm();
        let ah_max = a.z * g.max_tilt_rad.tan();
        if ah > ah_max {
            a.x *= ah_max / ah;
            a.y *= ah_max / ah;
        }
        let r = *s.attitude.to_rotation_matrix().matrix();
        let thrust = m * a.dot(&r.column(2).into_owned());
        let b3 = a.normalize();
        let b1c = Vec3::new(t.yaw_rad.cos(), t.yaw_rad.sin(), 0.0);
        let b2 = b3.cross(&b1c).normalize();
        let b1 = b2.cross(&b3);
        let rd = Matrix3::from_columns(&[b1, b2, b3]);
        self.attitude_wrench(s, &rd, thrust)
    }

    /// The attitude loop on its own: `τ = J(−k_R e_R − k_ω ω) + ω × Jω` towards `r_d`
    /// (body → world), with the given collective thrust (N).
    pub fn attitude_wrench(&self, s: &RigidBodyState, r_d: &Matrix3<f64>, thrust_n: f64) -> Wrench {
        let g = &self.gains;
        let r = *s.attitude.to_rotation_matrix().matrix();
        let e_r = attitude_error(&r, r_d);
        let w = s.body_rate_radps;
        let j = self.model.inertia();
        let jw = j.component_mul(&w);
        let torque = j.component_mul(&(-g.attitude * e_r - g.rate * w)) + w.cross(&jw);
        Wrench { thrust_n: thrust_n.max(0.0), torque_nm: torque }
    }

    /// Motor command for a wrench (inverse Eq. 5, PX4 desaturation order, then PWM).
    pub fn motor_command(&self, w: &Wrench) -> MotorCommand {
        let p = self.model.params();
        let (lo, hi) = p.pwm_rpm_range();
        let rpm = self.model.mixer().allocate(w, lo, hi);
        MotorCommand::Pwm(rpm.map(|r| p.rpm_to_pwm(r)))
    }
}

impl Controller for Se3Controller {
    fn update(&mut self, state: &RigidBodyState, target: &PositionTarget, dt: f64) -> MotorCommand {
        let w = self.wrench(state, target, dt);
        self.motor_command(&w)
    }

    fn reset(&mut self) {
        self.integral = Vec3::zeros();
    }
}
