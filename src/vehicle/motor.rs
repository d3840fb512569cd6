//! Motor commands and the first-order motor model of Eq. (4).

use crate::vehicle::VehicleParams;

/// What the four motors are told to do, in the order Ω₁…Ω₄ of Eq. (5).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum MotorCommand {
    /// PWM counts `u` of Eq. (4); clamped to [pwm_min, pwm_max] of the vehicle file.
    Pwm([f64; 4]),
    /// Steady-state rotor speeds (rpm), clamped to [0, max_rpm]. The tool for replaying
    /// schedules from logs or other simulators, which speak rpm rather than PWM.
    Rpm([f64; 4]),
}

/// A motor command had a NaN or infinite entry and was not applied.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[error("motor command for rotor {rotor} is not finite ({value})")]
pub struct NonFiniteCommand {
    /// Index (0-based) of the first bad entry.
    pub rotor: usize,
    /// The bad value.
    pub value: f64,
}

impl MotorCommand {
    /// All motors at `rpm`.
    pub fn uniform_rpm(rpm: f64) -> Self {
        Self::Rpm([rpm; 4])
    }

    /// The steady-state rotor speeds `Ω_ss = k_m u + b_m` (rpm) the command asks for,
    /// after clamping to the vehicle's range.
    ///
    /// # Errors
    /// [`NonFiniteCommand`] if any entry is NaN or infinite; nothing is clamped then.
    pub fn steady_state_rpm(&self, p: &VehicleParams) -> Result<[f64; 4], NonFiniteCommand> {
        let raw = match self {
            Self::Pwm(u) | Self::Rpm(u) => u,
        };
        if let Some((rotor, &value)) = raw.iter().enumerate().find(|(_, v)| !v.is_finite()) {
            return Err(NonFiniteCommand { rotor, value });
        }
        Ok(match self {
            Self::Pwm(u) => u.map(|v| p.pwm_to_rpm(v)),
            Self::Rpm(r) => {
                let (lo, hi) = p.rpm_command_range();
                r.map(|v| v.clamp(lo, hi))
            }
        })
    }
}

/// Right-hand side of Eq. (4) for one rotor: `Ω̇ = (Ω_ss − Ω) / T_m` (rpm/s), with
/// `Ω_ss = k_m u + b_m`. Only called when `T_m > 0`.
#[inline]
pub fn rotor_acceleration(rpm: f64, steady_state_rpm: f64, time_constant_s: f64) -> f64 {
    (steady_state_rpm - rpm) / time_constant_s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nan_commands_are_rejected() {
        let p = VehicleParams::cf2x();
        let e = MotorCommand::Pwm([30_000.0, f64::NAN, 0.0, 0.0]).steady_state_rpm(&p).unwrap_err();
        assert_eq!(e.rotor, 1);
        assert!(MotorCommand::Rpm([f64::INFINITY; 4]).steady_state_rpm(&p).is_err());
    }

    #[test]
    fn commands_are_clamped_to_the_vehicle_range() {
        let p = VehicleParams::cf2x();
        let r = MotorCommand::Rpm([-5.0, 1e9, 100.0, 14_000.0]).steady_state_rpm(&p).unwrap();
        assert_eq!(r, [0.0, p.max_rpm(), 100.0, 14_000.0]);
        let (lo, hi) = p.pwm_rpm_range();
        let r = MotorCommand::Pwm([0.0, 1e9, 20_000.0, 65_535.0]).steady_state_rpm(&p).unwrap();
        assert_eq!(r, [lo, hi, lo, hi]);
    }
}
