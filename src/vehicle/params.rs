//! Vehicle parameters, read from a TOML vehicle file (`missions/vehicles/*.toml`).

use crate::error::{DataError, check_finite, check_non_negative, check_positive};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// The bundled Crazyflie 2.0 vehicle file (`missions/vehicles/cf2x.toml`).
pub const CF2X_TOML: &str = include_str!("../../missions/vehicles/cf2x.toml");

/// Rigid-body parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BodyParams {
    /// Mass m (kg).
    pub mass_kg: f64,
    /// Principal moments of inertia diag(I_φ, I_θ, I_ψ) (kg·m²), Eq. (3).
    pub inertia_kg_m2: [f64; 3],
    /// Arm length L (m): centre of mass to each rotor axis, Eq. (5).
    pub arm_length_m: f64,
    /// Radius of the collision sphere (m).
    pub collision_radius_m: f64,
    /// Gravitational acceleration g (m/s²).
    pub gravity_mps2: f64,
}

/// Rotor aerodynamics, Eq. (5).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RotorParams {
    /// Thrust coefficient C_T (N/rpm²).
    pub thrust_coefficient_n_per_rpm2: f64,
    /// Torque coefficient C_D (N·m/rpm²).
    pub torque_coefficient_nm_per_rpm2: f64,
    /// Maximum total thrust over weight; sets the top rotor speed.
    pub thrust_to_weight: f64,
}

/// Motor model, Eq. (4): `T_m Ω̇ = k_m u + b_m − Ω`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MotorParams {
    /// Time constant T_m (s); 0 = the rotor reaches its commanded speed at once.
    pub time_constant_s: f64,
    /// k_m (rpm per PWM count).
    pub rpm_per_pwm: f64,
    /// b_m (rpm at PWM 0 on the line; only reached inside [pwm_min, pwm_max]).
    pub rpm_at_zero_pwm: f64,
    /// Lowest PWM command; lower commands are clamped.
    pub pwm_min: f64,
    /// Highest PWM command; higher commands are clamped.
    pub pwm_max: f64,
}

/// One rotor of the airframe.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MotorPlacement {
    /// Direction of the arm from body +x towards +y (deg, counter-clockwise seen from above).
    pub angle_deg: f64,
    /// Sign (±1) of the rotor's reaction torque about body +z.
    pub yaw_torque_sign: i8,
}

/// Optional aerodynamic effects that the paper's model leaves out.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AeroParams {
    /// Body-frame linear drag coefficients (N per m/s); force = −diag(k)·v_body. Default 0.
    #[serde(default)]
    pub linear_drag_n_per_mps: [f64; 3],
    /// Body-frame rotor drag coefficients (N per m/s of airspeed per rad/s of summed rotor
    /// speed): force = −diag(k)·(Σ Ω_i)·v_air,body, the induced drag of spinning rotors that
    /// dominates a small quadrotor's. Default 0; the sim's wind (issue #28) uses
    /// [`AeroParams::FORSTER_ROTOR_DRAG`] when the vehicle file sets no drag at all.
    #[serde(default)]
    pub rotor_drag_n_per_mps_per_radps: [f64; 3],
}

impl AeroParams {
    /// The Crazyflie 2.0's rotor drag identified by J. Förster, *System Identification of the
    /// Crazyflie 2.0 Nano Quadrocopter* (ETH Zurich, 2015), as gym-pybullet-drones carries it
    /// (`DRAG_COEFF_XY`, `DRAG_COEFF_Z`): 9.1785e-7, 9.1785e-7, 10.311e-7 N·s/m per rad/s. At
    /// hover (4 × 1515 rad/s) that is 5.6 mN per m/s of airspeed sideways: 2 m/s of wind pushes
    /// the 27 g vehicle with 0.41 m/s².
    pub const FORSTER_ROTOR_DRAG: [f64; 3] = [9.1785e-7, 9.1785e-7, 10.311e-7];

    /// True when some drag is set.
    pub fn has_drag(&self) -> bool {
        self.linear_drag_n_per_mps.iter().chain(&self.rotor_drag_n_per_mps_per_radps).any(|k| *k != 0.0)
    }
}

/// A quadrotor airframe: everything Eq. (3)–(5) need.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VehicleParams {
    /// Must be `"fieldpilot-vehicle"`.
    pub format: String,
    /// Schema version, currently 1.
    pub version: u32,
    /// Short name (e.g. `cf2x`).
    pub name: String,
    /// Free text.
    #[serde(default)]
    pub description: String,
    /// Rigid body.
    pub body: BodyParams,
    /// Rotor coefficients.
    pub rotor: RotorParams,
    /// Motor model.
    pub motor: MotorParams,
    /// The four rotors, in the order Ω₁…Ω₄ of Eq. (5).
    pub motors: Vec<MotorPlacement>,
    /// Optional aerodynamics (off by default).
    #[serde(default)]
    pub aero: AeroParams,
}

impl VehicleParams {
    /// The bundled Crazyflie 2.0 (`cf2x`).
    pub fn cf2x() -> Self {
        Self::from_toml_str(CF2X_TOML, "bundled cf2x.toml")
            .unwrap_or_else(|e| panic!("the bundled vehicle file is invalid: {e}"))
    }

    /// Parses and validates a vehicle file's text; `what` names it in errors.
    ///
    /// # Errors
    /// [`DataError::Parse`] for malformed TOML or unknown keys, [`DataError::Invalid`]
    /// for values out of range.
    pub fn from_toml_str(text: &str, what: &str) -> Result<Self, DataError> {
        let p: Self = toml::from_str(text)
            .map_err(|e| DataError::Parse { what: format!("vehicle file {what}"), source: Box::new(e) })?;
        p.validate().map_err(|reason| DataError::Invalid { what: format!("vehicle file {what}"), reason })?;
        Ok(p)
    }

    /// Reads and validates a vehicle file.
    ///
    /// # Errors
    /// As [`Self::from_toml_str`], plus [`DataError::Read`].
    pub fn from_file(path: &Path) -> Result<Self, DataError> {
        let text = std::fs::read_to_string(path).map_err(|source| DataError::Read { path: path.to_owned(), source })?;
        Self::from_toml_str(&text, &path.display().to_string())
    }

    /// Checks every value; the error names the key.
    ///
    /// # Errors
    /// A message naming the first invalid key.
    pub fn validate(&self) -> Result<(), String> {
        if self.format != "fieldpilot-vehicle" {
            return Err(format!("format must be \"fieldpilot-vehicle\" (got {:?})", self.format));
        }
        if self.version != 1 {
            return Err(format!("version {} is not supported (this build reads 1)", self.version));
        }
        let b = &self.body;
        check_positive("body.mass_kg", b.mass_kg)?;
        for (i, j) in b.inertia_kg_m2.iter().enumerate() {
            check_positive(&format!("body.inertia_kg_m2[{i}]"), *j)?;
        }
        check_positive("body.arm_length_m", b.arm_length_m)?;
        check_positive("body.collision_radius_m", b.collision_radius_m)?;
        check_positive("body.gravity_mps2", b.gravity_mps2)?;
        let r = &self.rotor;
        check_positive("rotor.thrust_coefficient_n_per_rpm2", r.thrust_coefficient_n_per_rpm2)?;
        check_positive("rotor.torque_coefficient_nm_per_rpm2", r.torque_coefficient_nm_per_rpm2)?;
        check_positive("rotor.thrust_to_weight", r.thrust_to_weight)?;
        if r.thrust_to_weight <= 1.0 {
            return Err(format!("rotor.thrust_to_weight must exceed 1 to hover (got {})", r.thrust_to_weight));
        }
        let m = &self.motor;
        check_non_negative("motor.time_constant_s", m.time_constant_s)?;
        check_positive("motor.rpm_per_pwm", m.rpm_per_pwm)?;
        check_finite("motor.rpm_at_zero_pwm", m.rpm_at_zero_pwm)?;
        check_non_negative("motor.pwm_min", m.pwm_min)?;
        check_positive("motor.pwm_max", m.pwm_max)?;
        if m.pwm_min >= m.pwm_max {
            return Err(format!("motor.pwm_min ({}) must be below motor.pwm_max ({})", m.pwm_min, m.pwm_max));
        }
        if self.pwm_to_rpm(m.pwm_min) < 0.0 {
            return Err("motor.pwm_min maps to a negative rotor speed".into());
        }
        if self.motors.len() != 4 {
            return Err(format!("motors must list exactly 4 rotors (got {})", self.motors.len()));
        }
        for (i, mp) in self.motors.iter().enumerate() {
            check_finite(&format!("motors[{i}].angle_deg"), mp.angle_deg)?;
            if mp.yaw_torque_sign != 1 && mp.yaw_torque_sign != -1 {
                return Err(format!("motors[{i}].yaw_torque_sign must be 1 or -1 (got {})", mp.yaw_torque_sign));
            }
        }
        for (i, k) in self.aero.linear_drag_n_per_mps.iter().enumerate() {
            check_non_negative(&format!("aero.linear_drag_n_per_mps[{i}]"), *k)?;
        }
        for (i, k) in self.aero.rotor_drag_n_per_mps_per_radps.iter().enumerate() {
            check_non_negative(&format!("aero.rotor_drag_n_per_mps_per_radps[{i}]"), *k)?;
        }
        if self.hover_rpm() > self.pwm_to_rpm(m.pwm_max).min(self.max_rpm()) {
            return Err("the vehicle cannot hover: hover rpm exceeds the top rotor speed".into());
        }
        crate::vehicle::Mixer::try_new(self).map_err(|e| e.0)?;
        Ok(())
    }

    /// Weight m·g (N).
    pub fn weight_n(&self) -> f64 {
        self.body.mass_kg * self.body.gravity_mps2
    }

    /// Rotor speed at which four rotors carry the weight: `sqrt(m g / (4 C_T))` (rpm).
    pub fn hover_rpm(&self) -> f64 {
        (self.weight_n() / (4.0 * self.rotor.thrust_coefficient_n_per_rpm2)).sqrt()
    }

    /// Top rotor speed from the thrust-to-weight ratio: `sqrt(t2w · m g / (4 C_T))` (rpm).
    pub fn max_rpm(&self) -> f64 {
        (self.rotor.thrust_to_weight * self.weight_n() / (4.0 * self.rotor.thrust_coefficient_n_per_rpm2)).sqrt()
    }

    /// Steady-state rotor speed of a PWM command, `k_m u + b_m` of Eq. (4), after clamping
    /// `u` to [pwm_min, pwm_max] (rpm).
    pub fn pwm_to_rpm(&self, pwm: f64) -> f64 {
        let m = &self.motor;
        m.rpm_per_pwm * pwm.clamp(m.pwm_min, m.pwm_max) + m.rpm_at_zero_pwm
    }

    /// PWM command whose steady-state speed is `rpm`, clamped to [pwm_min, pwm_max].
    pub fn rpm_to_pwm(&self, rpm: f64) -> f64 {
        let m = &self.motor;
        ((rpm - m.rpm_at_zero_pwm) / m.rpm_per_pwm).clamp(m.pwm_min, m.pwm_max)
    }

    /// Range of steady-state rotor speeds reachable with PWM commands (rpm).
    pub fn pwm_rpm_range(&self) -> (f64, f64) {
        (self.pwm_to_rpm(self.motor.pwm_min), self.pwm_to_rpm(self.motor.pwm_max))
    }

    /// Range of rotor speeds accepted as direct rpm commands: [0, max_rpm] (rpm).
    pub fn rpm_command_range(&self) -> (f64, f64) {
        (0.0, self.max_rpm())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bundled_cf2x_matches_design_numbers() {
        let p = VehicleParams::cf2x();
        assert_eq!(p.body.mass_kg, 0.027);
        assert_eq!(p.body.arm_length_m, 0.0397);
        assert_eq!(p.rotor.thrust_coefficient_n_per_rpm2, 3.16e-10);
        assert_eq!(p.rotor.torque_coefficient_nm_per_rpm2, 7.94e-12);
        assert_eq!(p.body.inertia_kg_m2, [1.4e-5, 1.4e-5, 2.17e-5]);
        // DESIGN.md §3: max ≈ 21 703 rpm.
        assert!((p.max_rpm() - 21_703.0).abs() < 1.0, "max rpm {}", p.max_rpm());
        // PWM→rpm: rpm = 0.2685·pwm + 4070.3.
        assert!((p.pwm_to_rpm(30_000.0) - (0.2685 * 30_000.0 + 4070.3)).abs() < 1e-9);
    }

    #[test]
    fn pwm_rpm_round_trip_inside_range_and_clamps_outside() {
        let p = VehicleParams::cf2x();
        for pwm in [20_000.0, 31_234.5, 65_535.0] {
            assert!((p.rpm_to_pwm(p.pwm_to_rpm(pwm)) - pwm).abs() < 1e-9);
        }
        assert_eq!(p.pwm_to_rpm(0.0), p.pwm_to_rpm(20_000.0));
        assert_eq!(p.pwm_to_rpm(1e9), p.pwm_to_rpm(65_535.0));
    }

    #[test]
    fn bad_files_are_rejected_with_the_key_named() {
        let bad_mass = CF2X_TOML.replace("mass_kg = 0.027", "mass_kg = -1.0");
        let e = VehicleParams::from_toml_str(&bad_mass, "t").unwrap_err().to_string();
        assert!(e.contains("body.mass_kg"), "{e}");
        let unknown = format!("{CF2X_TOML}\n[extra]\nfoo = 1\n");
        assert!(VehicleParams::from_toml_str(&unknown, "t").is_err());
        let three = CF2X_TOML.replacen("[[motors]]\nangle_deg = 45.0", "[[skip]]\nangle_deg = 45.0", 1);
        assert!(VehicleParams::from_toml_str(&three, "t").is_err());
        let weak = CF2X_TOML.replace("thrust_to_weight = 2.25", "thrust_to_weight = 0.9");
        assert!(VehicleParams::from_toml_str(&weak, "t").unwrap_err().to_string().contains("thrust_to_weight"));
        let nan = CF2X_TOML.replace("time_constant_s = 0.015", "time_constant_s = nan");
        assert!(VehicleParams::from_toml_str(&nan, "t").unwrap_err().to_string().contains("time_constant_s"));
    }
}
