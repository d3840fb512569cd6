//! The avoidance layer above the DRL cascade: the paper's APF (Eq. 17–25, [`super::apf`]),
//! and, for fieldpilot's method, its force shaped ([`super::shaping`]). The paper's APF
//! knows nothing of the method: the method wraps it here, so that each can be read, tested
//! and changed on its own, and a planning layer can sit above both.

use super::apf::{Apf, ApfOutput, ApfParams, Push};
use super::planner::PlanParams;
use super::shaping::{ShapeInfo, Shaper, ShapingParams};
use crate::error::ConfigError;
use crate::math::Vec3;
use crate::sensors::ProximityReading;

/// The avoidance's parameters: the paper's APF, and the shaping that makes it fieldpilot's
/// method (`None`: the paper's method as it is).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct AvoidParams {
    /// The paper's APF layer (variant, λ, d, d_c, v̄, ṽ; its §6.1 extras).
    pub apf: ApfParams,
    /// fieldpilot's force shaping (corridor, chosen side, escape, brake, bounds).
    pub shaping: Option<ShapingParams>,
    /// The planning layer above (issue #29; `None`: the goal is flown to directly).
    pub plan: Option<PlanParams>,
}

impl AvoidParams {
    /// The paper's method with `apf`.
    pub fn paper(apf: ApfParams) -> Self {
        Self { apf, shaping: None, plan: None }
    }

    /// fieldpilot's method (issue #15): controller 1 (Eq. 22–25 with the radial cancellation)
    /// with the shaping at its defaults.
    pub fn fieldpilot() -> Self {
        Self { apf: ApfParams::default(), shaping: Some(ShapingParams::default()), plan: None }
    }

    /// Checks every value.
    ///
    /// # Errors
    /// [`ConfigError`] naming the bad parameter.
    pub fn validate(&self) -> Result<(), ConfigError> {
        self.apf.validate()?;
        if let Some(s) = &self.shaping {
            s.validate()?;
        }
        if let Some(p) = &self.plan {
            p.validate()?;
        }
        Ok(())
    }
}

/// What the avoidance computed for one control step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AvoidOutput {
    /// The APF layer's forces, errors and DRL state entries.
    pub apf: ApfOutput,
    /// What the shaping decided, when on.
    pub shape: Option<ShapeInfo>,
}

/// The avoidance of one vehicle, with its memory (the previous force, the shaping's side,
/// progress and escape).
#[derive(Debug, Clone)]
pub struct Avoidance {
    params: AvoidParams,
    apf: Apf,
    shaper: Option<Shaper>,
}

impl Avoidance {
    /// An avoidance layer with validated parameters.
    ///
    /// # Errors
    /// [`ConfigError`] for invalid parameters.
    pub fn try_new(params: AvoidParams) -> Result<Self, ConfigError> {
        params.validate()?;
        Ok(Self { params, apf: Apf::try_new(params.apf)?, shaper: params.shaping.map(Shaper::new) })
    }

    /// The parameters.
    pub fn params(&self) -> &AvoidParams {
        &self.params
    }

    /// Forgets everything (start of a flight).
    pub fn reset(&mut self) {
        self.apf.reset();
        if let Some(s) = &mut self.shaper {
            s.reset();
        }
    }

    /// One control step at position `p`, velocity `v`, error `e_d = p − p_d`, with the
    /// obstacles sensed now; `dt` is the control period.
    pub fn step(&mut self, p: &Vec3, v: &Vec3, e_d: &Vec3, obstacles: &[ProximityReading], dt: f64) -> AvoidOutput {
        match &mut self.shaper {
            Some(s) => {
                let (f, rate, info) = s.force(p, v, e_d, obstacles, self.apf.params(), dt);
                let apf = self.apf.step_with(p, v, e_d, obstacles, Push { force: f, rate: Some(rate) }, dt);
                AvoidOutput { apf, shape: Some(info) }
            }
            None => AvoidOutput { apf: self.apf.step(p, v, e_d, obstacles, dt), shape: None },
        }
    }
}
