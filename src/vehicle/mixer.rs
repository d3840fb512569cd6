//! The "X" mixer of Eq. (5) and its inverse, built from the airframe's rotor placement.

use crate::error::ConfigError;
use crate::math::Vec3;
use crate::vehicle::VehicleParams;
use nalgebra::{Matrix4, Vector4};

/// Collective thrust along body +z and torque about the body axes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Wrench {
    /// Collective thrust f (N), along body +z.
    pub thrust_n: f64,
    /// Body torque τ = (τ^φ, τ^θ, τ^ψ) (N·m), body FLU.
    pub torque_nm: Vec3,
}

/// Eq. (5): `[f, τ^φ, τ^θ, τ^ψ]ᵀ = M · [Ω₁², Ω₂², Ω₃², Ω₄²]ᵀ` (Ω in rpm).
///
/// Column i of `M` is `[C_T, y_i C_T, −x_i C_T, s_i C_D]` for rotor i at body position
/// (x_i, y_i) = L (cos a_i, sin a_i) with reaction-torque sign s_i, i.e. τ = r × F. For
/// the bundled cf2x file this is exactly the matrix printed as Eq. (5) (tested).
#[derive(Debug, Clone, PartialEq)]
pub struct Mixer {
    matrix: Matrix4<f64>,
    inverse: Matrix4<f64>,
    /// `inverse · [1, 0, 0, 0]ᵀ`: squared speeds per newton of pure thrust, computed once
    /// (by the same product [`Self::allocate`] used to compute on every call).
    thrust_col: Vector4<f64>,
}

impl Mixer {
    /// Builds the mixer of a vehicle.
    ///
    /// # Errors
    /// When the rotor layout gives a singular matrix (e.g. two rotors in one place).
    pub fn try_new(p: &VehicleParams) -> Result<Self, ConfigError> {
        if p.motors.len() != 4 {
            return Err(ConfigError(format!("a quadrotor mixer needs 4 rotors, got {}", p.motors.len())));
        }
        let ct = p.rotor.thrust_coefficient_n_per_rpm2;
        let cd = p.rotor.torque_coefficient_nm_per_rpm2;
        let l = p.body.arm_length_m;
        let mut matrix = Matrix4::zeros();
        for (i, m) in p.motors.iter().enumerate() {
            let a = m.angle_deg.to_radians();
            let (x, y) = (l * a.cos(), l * a.sin());
            matrix[(0, i)] = ct;
            matrix[(1, i)] = y * ct;
            matrix[(2, i)] = -x * ct;
            matrix[(3, i)] = f64::from(m.yaw_torque_sign) * cd;
        }
        let inverse = matrix
            .try_inverse()
            .ok_or_else(|| ConfigError("motors: the rotor layout gives a singular mixer (Eq. 5)".into()))?;
        if !inverse.iter().all(|v| v.is_finite()) {
            return Err(ConfigError("motors: the mixer inverse is not finite".into()));
        }
        let thrust_col = inverse * Vector4::new(1.0, 0.0, 0.0, 0.0);
        Ok(Self { matrix, inverse, thrust_col })
    }

    /// The matrix M of Eq. (5) (rows f, τ^φ, τ^θ, τ^ψ; columns Ω₁²…Ω₄²).
    pub fn matrix(&self) -> &Matrix4<f64> {
        &self.matrix
    }

    /// Thrust and torques from rotor speeds (rpm), Eq. (5).
    pub fn wrench(&self, rpm: &[f64; 4]) -> Wrench {
        let sq = Vector4::new(rpm[0] * rpm[0], rpm[1] * rpm[1], rpm[2] * rpm[2], rpm[3] * rpm[3]);
        let w = self.matrix * sq;
        Wrench { thrust_n: w[0], torque_nm: Vec3::new(w[1], w[2], w[3]) }
    }

    /// Squared rotor speeds (rpm²) that produce a wrench exactly: `M⁻¹ [f, τ]`. Entries may
    /// be negative or above the motors' range; see [`Self::allocate`] for a feasible answer.
    pub fn rpm_squared(&self, w: &Wrench) -> [f64; 4] {
        let v = self.inverse * Vector4::new(w.thrust_n, w.torque_nm.x, w.torque_nm.y, w.torque_nm.z);
        [v[0], v[1], v[2], v[3]]
    }

    /// Feasible rotor speeds (rpm) within `[rpm_min, rpm_max]` for a desired wrench, with
    /// priorities roll/pitch torque > thrust > yaw torque, the order PX4's multicopter
    /// mixer desaturates in:
    ///
    /// 1. the thrust is clamped to what four rotors in range can give;
    /// 2. roll/pitch torque is added; if that pushes a rotor out of range, the collective
    ///    thrust is shifted by the smallest amount that brings every rotor back, and only
    ///    when no shift can (the torque spans more than the range) is the torque scaled down;
    /// 3. yaw torque is scaled by the largest factor in [0, 1] that fits on top, without
    ///    moving the thrust again.
    ///
    /// A wrench inside the motors' envelope comes out exactly.
    pub fn allocate(&self, w: &Wrench, rpm_min: f64, rpm_max: f64) -> [f64; 4] {
        let (lo, hi) = (rpm_min * rpm_min, rpm_max * rpm_max);
        let col = |v: Vector4<f64>| self.inverse * v;
        // Squared speeds per newton of pure thrust (every entry > 0 for a real airframe).
        let thrust_col = self.thrust_col;
        let (f_lo, f_hi) = thrust_range(&thrust_col, lo, hi);
        let f = w.thrust_n.clamp(f_lo, f_hi);
        let base = thrust_col * f;
        let rp = col(Vector4::new(0.0, w.torque_nm.x, w.torque_nm.y, 0.0));
        // Largest torque scale for which some thrust shift fits (bisection on a monotone
        // test); the full torque (k = 1, `rp · 1` is `rp`), the common case, is tested once.
        let full = base + rp;
        let (u, shift) = match shift_interval(&full, &thrust_col, lo, hi) {
            Some(iv) => (full, Some(iv)),
            None => {
                let fits = |k: f64| shift_interval(&(base + rp * k), &thrust_col, lo, hi).is_some();
                let (mut a, mut b) = (0.0, 1.0);
                for _ in 0..40 {
                    let m = 0.5 * (a + b);
                    if fits(m) { a = m } else { b = m }
                }
                let u = base + rp * a;
                (u, shift_interval(&u, &thrust_col, lo, hi))
            }
        };
        let with_rp = match shift {
            Some((d0, d1)) => u + thrust_col * (0.0f64).clamp(d0, d1),
            None => u,
        };
        let yaw = col(Vector4::new(0.0, 0.0, 0.0, w.torque_nm.z));
        let s_y = max_scale(&with_rp, &yaw, lo, hi);
        let sq = with_rp + yaw * s_y;
        std::array::from_fn(|i| sq[i].clamp(lo, hi).sqrt())
    }
}

/// Thrust range for which `thrust_col · f` keeps every rotor in [lo, hi].
fn thrust_range(c: &Vector4<f64>, lo: f64, hi: f64) -> (f64, f64) {
    let mut r = (f64::NEG_INFINITY, f64::INFINITY);
    for i in 0..4 {
        if c[i] > 0.0 {
            r.0 = r.0.max(lo / c[i]);
            r.1 = r.1.min(hi / c[i]);
        }
    }
    if r.0 > r.1 { (r.0, r.0) } else { r }
}

/// Interval of thrust shifts δ with lo ≤ u + δ·c ≤ hi for every rotor, if any.
fn shift_interval(u: &Vector4<f64>, c: &Vector4<f64>, lo: f64, hi: f64) -> Option<(f64, f64)> {
    let (mut d0, mut d1) = (f64::NEG_INFINITY, f64::INFINITY);
    for i in 0..4 {
        if c[i] > 0.0 {
            d0 = d0.max((lo - u[i]) / c[i]);
            d1 = d1.min((hi - u[i]) / c[i]);
        } else if u[i] < lo || u[i] > hi {
            return None;
        }
    }
    (d0 <= d1).then_some((d0, d1))
}

/// Largest s in [0, 1] with lo ≤ base + s·d ≤ hi for every entry (base assumed in range).
fn max_scale(base: &Vector4<f64>, d: &Vector4<f64>, lo: f64, hi: f64) -> f64 {
    let mut s: f64 = 1.0;
    for i in 0..4 {
        if d[i] > 0.0 {
            s = s.min(((hi - base[i]) / d[i]).max(0.0));
        } else if d[i] < 0.0 {
            s = s.min(((lo - base[i]) / d[i]).max(0.0));
        }
    }
    if s.is_finite() { s } else { 0.0 }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cf2x() -> (VehicleParams, Mixer) {
        let p = VehicleParams::cf2x();
        let m = Mixer::try_new(&p).unwrap();
        (p, m)
    }

    #[test]
    fn eq5_matrix_matches_the_paper() {
        // GIVEN the bundled cf2x, WHEN the mixer is built from the rotor placement,
        // THEN it is the printed Eq. (5) with C_T = k_f, C_D = k_m, L/sqrt(2) arm terms.
        let (p, m) = cf2x();
        let ct = p.rotor.thrust_coefficient_n_per_rpm2;
        let cd = p.rotor.torque_coefficient_nm_per_rpm2;
        let a = p.body.arm_length_m / 2f64.sqrt() * ct;
        let eq5 = Matrix4::new(
            ct, ct, ct, ct, //
            -a, -a, a, a, //
            -a, a, a, -a, //
            -cd, cd, -cd, cd,
        );
        let err = (m.matrix() - eq5).abs().max();
        assert!(err < 1e-20, "max |M - Eq5| = {err:e}");
    }

    #[test]
    fn mixer_and_inverse_round_trip() {
        let (p, m) = cf2x();
        let rpm = [12_000.0, 15_500.0, 14_000.0, 17_250.0];
        let w = m.wrench(&rpm);
        let sq = m.rpm_squared(&w);
        for i in 0..4 {
            assert!((sq[i].sqrt() - rpm[i]).abs() < 1e-6, "rotor {i}");
        }
        // allocate() is exact inside the envelope.
        let (lo, hi) = p.pwm_rpm_range();
        let back = m.allocate(&w, lo, hi);
        for i in 0..4 {
            assert!((back[i] - rpm[i]).abs() < 1e-6);
        }
    }

    #[test]
    fn allocation_keeps_roll_pitch_then_thrust_then_yaw() {
        let (p, m) = cf2x();
        let (lo, hi) = p.pwm_rpm_range();
        let hover = p.weight_n();
        // A huge yaw demand on top of a modest roll: roll survives, yaw is cut, thrust kept.
        let want = Wrench { thrust_n: hover, torque_nm: Vec3::new(1e-3, 0.0, 1.0) };
        let rpm = m.allocate(&want, lo, hi);
        let got = m.wrench(&rpm);
        assert!((got.thrust_n - hover).abs() < 1e-9);
        assert!((got.torque_nm.x - 1e-3).abs() < 1e-9);
        assert!(got.torque_nm.z > 0.0 && got.torque_nm.z < 1.0);
        for r in rpm {
            assert!(r >= lo - 1e-9 && r <= hi + 1e-9);
        }
        // At minimum thrust a roll demand raises the collective instead of being dropped.
        let roll = 2e-3;
        let rpm = m.allocate(&Wrench { thrust_n: 0.0, torque_nm: Vec3::new(roll, 0.0, 0.0) }, lo, hi);
        let got = m.wrench(&rpm);
        assert!((got.torque_nm.x - roll).abs() < 1e-9, "{}", got.torque_nm.x);
        assert!(got.thrust_n > m.wrench(&[lo; 4]).thrust_n);
        // A roll demand larger than the whole range is scaled, never lost.
        let rpm = m.allocate(&Wrench { thrust_n: hover, torque_nm: Vec3::new(1.0, 0.0, 0.0) }, lo, hi);
        let got = m.wrench(&rpm);
        assert!(got.torque_nm.x > 0.9 * m.wrench(&[lo, lo, hi, hi]).torque_nm.x);
        // An impossible thrust is clamped to the top of the range.
        let rpm = m.allocate(&Wrench { thrust_n: 100.0, torque_nm: Vec3::zeros() }, lo, hi);
        for r in rpm {
            assert!((r - hi).abs() < 1e-6);
        }
    }
}
