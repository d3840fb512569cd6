//! Rigid-body dynamics on SE(3), Eq. (3), driven by the motor model Eq. (4) and the
//! mixer Eq. (5), integrated with fixed-step RK4.

use crate::math::Vec3;
use crate::vehicle::{Mixer, VehicleParams};
use nalgebra::{Quaternion, UnitQuaternion, Vector4};

/// Full state of one quadrotor, in the paper's frames (world ENU z up, body FLU).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RigidBodyState {
    /// Position p of the centre of mass, world frame (m).
    pub position_m: Vec3,
    /// Velocity v, world frame (m/s).
    pub velocity_mps: Vec3,
    /// Attitude R as a unit quaternion, body → world.
    pub attitude: UnitQuaternion<f64>,
    /// Body angular rate ω, body frame (rad/s).
    pub body_rate_radps: Vec3,
    /// Rotor speeds Ω₁…Ω₄ (rpm).
    pub rotor_rpm: [f64; 4],
}

impl RigidBodyState {
    /// At rest at `position_m`, level, heading `yaw_rad`, rotors at `rotor_rpm`.
    pub fn at_rest(position_m: Vec3, yaw_rad: f64, rotor_rpm: f64) -> Self {
        Self {
            position_m,
            velocity_mps: Vec3::zeros(),
            attitude: UnitQuaternion::from_euler_angles(0.0, 0.0, yaw_rad),
            body_rate_radps: Vec3::zeros(),
            rotor_rpm: [rotor_rpm; 4],
        }
    }

    /// True when every component is finite.
    pub fn is_finite(&self) -> bool {
        self.position_m.iter().all(|v| v.is_finite())
            && self.velocity_mps.iter().all(|v| v.is_finite())
            && self.attitude.coords.iter().all(|v| v.is_finite())
            && self.body_rate_radps.iter().all(|v| v.is_finite())
            && self.rotor_rpm.iter().all(|v| v.is_finite())
    }
}

/// Time derivative of the state (the quaternion part is unnormalised).
#[derive(Debug, Clone, Copy)]
struct Deriv {
    p: Vec3,
    v: Vec3,
    q: Quaternion<f64>,
    w: Vec3,
    rpm: Vector4<f64>,
}

/// The air the vehicle flies through over a step (issue #28): the wind's velocity and the
/// rotor drag it acts through.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AirLoad {
    /// Velocity of the air, world frame (m/s).
    pub air_world_mps: Vec3,
    /// Rotor drag coefficients, body frame (N per m/s per rad/s of summed rotor speed),
    /// added to the vehicle file's (see [`super::AeroParams`]).
    pub rotor_drag: [f64; 3],
}

/// The vehicle model: parameters plus the precomputed mixer.
#[derive(Debug, Clone, PartialEq)]
pub struct Quadrotor {
    params: VehicleParams,
    mixer: Mixer,
    inertia: Vec3,
    inv_inertia: Vec3,
}

impl Quadrotor {
    /// Builds the model of a validated vehicle.
    ///
    /// # Panics
    /// Never for a `VehicleParams` that passed `validate()` (which checks the mixer).
    pub fn new(params: VehicleParams) -> Self {
        let mixer = Mixer::try_new(&params).unwrap_or_else(|e| panic!("unvalidated vehicle params: {e}"));
        let j = params.body.inertia_kg_m2;
        Self {
            inertia: Vec3::new(j[0], j[1], j[2]),
            inv_inertia: Vec3::new(1.0 / j[0], 1.0 / j[1], 1.0 / j[2]),
            params,
            mixer,
        }
    }

    /// The vehicle's parameters.
    pub fn params(&self) -> &VehicleParams {
        &self.params
    }

    /// The mixer of Eq. (5).
    pub fn mixer(&self) -> &Mixer {
        &self.mixer
    }

    /// Diagonal of the inertia matrix J (kg·m²).
    pub fn inertia(&self) -> Vec3 {
        self.inertia
    }

    /// Its reciprocals, as the dynamics multiply by them (`vehicle::lanes` uses the same).
    pub(super) fn inv_inertia(&self) -> Vec3 {
        self.inv_inertia
    }

    /// Eq. (3) and (4): derivative of the state for steady-state rotor targets `rpm_ss`.
    ///
    /// - ṗ = v
    /// - m v̇ = R F − m g, F = [0, 0, f] (+ optional body drag; in `air`, of the airspeed
    ///   v − w with the rotor drag −diag(k)(Σ Ω)·v_air,body too)
    /// - Ṙ = R ω̂, as q̇ = ½ q ⊗ (0, ω)
    /// - J ω̇ = −ω × Jω + τ   (the gyroscopic term is −ω × Jω)
    /// - T_m Ω̇ = Ω_ss − Ω    (Ω frozen at Ω_ss when T_m = 0)
    // Inlined into the four RK4 stages: 190 → 130 ns per step (issue #16), same bits.
    #[inline(always)]
    fn derivative(
        &self,
        v: &Vec3,
        q: &Quaternion<f64>,
        w: &Vec3,
        rpm: &[f64; 4],
        rpm_ss: &[f64; 4],
        air: Option<&AirLoad>,
    ) -> Deriv {
        let body = &self.params.body;
        let wrench = self.mixer.wrench(rpm);
        let uq = UnitQuaternion::new_unchecked(*q);
        let mut force_body = Vec3::new(0.0, 0.0, wrench.thrust_n);
        let drag = &self.params.aero.linear_drag_n_per_mps;
        match air {
            None => {
                if drag.iter().any(|k| *k != 0.0) {
                    let v_body = uq.inverse_transform_vector(v);
                    force_body -= Vec3::new(drag[0] * v_body.x, drag[1] * v_body.y, drag[2] * v_body.z);
                }
            }
            Some(a) => {
                let v_body = uq.inverse_transform_vector(&(v - a.air_world_mps));
                let omega: f64 = rpm.iter().map(|r| r.abs()).sum::<f64>() * (std::f64::consts::TAU / 60.0);
                let rd = &self.params.aero.rotor_drag_n_per_mps_per_radps;
                let k = |i: usize| drag[i] + (rd[i] + a.rotor_drag[i]) * omega;
                force_body -= Vec3::new(k(0) * v_body.x, k(1) * v_body.y, k(2) * v_body.z);
            }
        }
        let acc = uq.transform_vector(&force_body) / body.mass_kg - Vec3::new(0.0, 0.0, body.gravity_mps2);
        let jw = self.inertia.component_mul(w);
        let w_dot = (wrench.torque_nm - w.cross(&jw)).component_mul(&self.inv_inertia);
        let q_dot = q * Quaternion::new(0.0, w.x, w.y, w.z) * 0.5;
        let tm = self.params.motor.time_constant_s;
        let rpm_dot = if tm > 0.0 {
            Vector4::from_fn(|i, _| super::motor::rotor_acceleration(rpm[i], rpm_ss[i], tm))
        } else {
            Vector4::zeros()
        };
        Deriv { p: *v, v: acc, q: q_dot, w: w_dot, rpm: rpm_dot }
    }

    /// Advances the state by `dt` seconds with classic RK4, holding the steady-state rotor
    /// targets `rpm_ss` (rpm, already clamped) constant over the step. With T_m = 0 the rotors
    /// jump to `rpm_ss` at the start of the step. The quaternion is renormalised afterwards.
    pub fn step(&self, s: &RigidBodyState, rpm_ss: &[f64; 4], dt: f64) -> RigidBodyState {
        self.rk4(s, rpm_ss, dt, None)
    }

    /// [`Self::step`] through moving air (issue #28: wind and drag).
    pub fn step_in_air(&self, s: &RigidBodyState, rpm_ss: &[f64; 4], dt: f64, air: &AirLoad) -> RigidBodyState {
        self.rk4(s, rpm_ss, dt, Some(air))
    }

    #[inline(always)]
    fn rk4(&self, s: &RigidBodyState, rpm_ss: &[f64; 4], dt: f64, air: Option<&AirLoad>) -> RigidBodyState {
        let rpm0 = if self.params.motor.time_constant_s > 0.0 { s.rotor_rpm } else { *rpm_ss };
        let (p0, v0, q0, w0) = (s.position_m, s.velocity_mps, *s.attitude.quaternion(), s.body_rate_radps);
        let r0 = Vector4::from(rpm0);
        let arr = |r: Vector4<f64>| [r[0], r[1], r[2], r[3]];
        let k1 = self.derivative(&v0, &q0, &w0, &rpm0, rpm_ss, air);
        let h2 = dt * 0.5;
        let k2 = self.derivative(
            &(v0 + k1.v * h2),
            &(q0 + k1.q * h2),
            &(w0 + k1.w * h2),
            &arr(r0 + k1.rpm * h2),
            rpm_ss,
            air,
        );
        let k3 = self.derivative(
            &(v0 + k2.v * h2),
            &(q0 + k2.q * h2),
            &(w0 + k2.w * h2),
            &arr(r0 + k2.rpm * h2),
            rpm_ss,
            air,
        );
        let k4 = self.derivative(
            &(v0 + k3.v * dt),
            &(q0 + k3.q * dt),
            &(w0 + k3.w * dt),
            &arr(r0 + k3.rpm * dt),
            rpm_ss,
            air,
        );
        let h6 = dt / 6.0;
        let q = q0 + (k1.q + k2.q * 2.0 + k3.q * 2.0 + k4.q) * h6;
        RigidBodyState {
            position_m: p0 + (k1.p + k2.p * 2.0 + k3.p * 2.0 + k4.p) * h6,
            velocity_mps: v0 + (k1.v + k2.v * 2.0 + k3.v * 2.0 + k4.v) * h6,
            attitude: UnitQuaternion::from_quaternion(q),
            body_rate_radps: w0 + (k1.w + k2.w * 2.0 + k3.w * 2.0 + k4.w) * h6,
            rotor_rpm: arr(r0 + (k1.rpm + k2.rpm * 2.0 + k3.rpm * 2.0 + k4.rpm) * h6),
        }
    }

    /// Linear acceleration (world, m/s²) and angular acceleration (body, rad/s²) of a
    /// state whose rotors spin at `rotor_rpm`: Eq. (3) evaluated once.
    pub fn accelerations(&self, s: &RigidBodyState) -> (Vec3, Vec3) {
        let d = self.derivative(
            &s.velocity_mps,
            s.attitude.quaternion(),
            &s.body_rate_radps,
            &s.rotor_rpm,
            &s.rotor_rpm,
            None,
        );
        (d.v, d.w)
    }
}
