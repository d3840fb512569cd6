//! The paper's full controller: the avoidance layer (the APF of Eq. 17–25, shaped for
//! fieldpilot's method) feeding the DRL cascade (Eq. 10–15), in the variants 1, 2, 3 of §5.2.

use super::avoidance::{AvoidOutput, AvoidParams, Avoidance};
use super::drl::{C_T, DrlCascade, horizontal_state_from, tilt_towards};
use super::planner::{PlanInfo, Planner};
use super::predict::{DelayPredictor, ObserverParams};
use super::{Controller, PositionTarget};
use crate::error::ConfigError;
use crate::math::Vec3;
use crate::sensors::ProximityReading;
use crate::vehicle::{MotorCommand, RigidBodyState, Wrench};
use nalgebra::Matrix3;

/// APF + DRL for one vehicle.
#[derive(Debug, Clone)]
pub struct ApfDrlController {
    cascade: DrlCascade,
    avoid: Avoidance,
    planner: Option<Planner>,
    predictor: Option<DelayPredictor>,
    position_std_m: f64,
    obstacles: Vec<ProximityReading>,
    /// The readings moved with the predicted state (rule 8), rebuilt at each update.
    obstacles_now: Vec<ProximityReading>,
    last: Option<AvoidOutput>,
}

impl ApfDrlController {
    /// The controller with its avoidance's parameters (the APF's variant, λ, d, d_c, v̄, ṽ;
    /// the shaping, for fieldpilot's method).
    ///
    /// # Errors
    /// [`ConfigError`] for invalid parameters.
    pub fn try_new(cascade: DrlCascade, params: AvoidParams) -> Result<Self, ConfigError> {
        let planner = params.plan.map(Planner::try_new).transpose()?;
        let predictor = params.shaping.filter(|s| s.predict || s.observe_s > 0.0).map(|s| {
            let observer =
                (s.observe_s > 0.0).then(|| ObserverParams { time_constant_s: s.observe_s, ..Default::default() });
            let mut p = DelayPredictor::new(cascade.attitude().model().clone(), observer);
            p.set_predicting(s.predict);
            p
        });
        Ok(Self {
            cascade,
            avoid: Avoidance::try_new(params)?,
            planner,
            predictor,
            position_std_m: 0.0,
            obstacles: Vec::new(),
            obstacles_now: Vec::new(),
            last: None,
        })
    }

    /// [`Controller::reset`] but for the planner's map (see
    /// [`Planner::restart_keeping_map`]): the bridge's next goal, a take-over anew.
    pub fn reset_keeping_map(&mut self) {
        let planner = self.planner.take().map(|mut p| {
            p.restart_keeping_map();
            p
        });
        self.reset();
        self.planner = planner;
    }

    /// What the avoidance computed on the last update (for status messages and plots).
    pub fn last_output(&self) -> Option<&AvoidOutput> {
        self.last.as_ref()
    }

    /// What the planning layer decided on the last update, when on.
    pub fn plan_info(&self) -> Option<&PlanInfo> {
        self.planner.as_ref().and_then(Planner::last)
    }

    /// The estimate's horizontal position σ (m) from now on, when it is known (ODOMETRY's
    /// covariance): the planner's map keeps that much more clearance.
    pub fn set_position_std(&mut self, std_m: f64) {
        self.position_std_m = if std_m.is_finite() { std_m.max(0.0) } else { 0.0 };
    }

    /// How late the state handed to each update is (s; rule 8 flies it forward to now),
    /// with `dt_s` the control period.
    pub fn set_estimate_delay(&mut self, delay_s: f64, dt_s: f64) {
        if let Some(pr) = &mut self.predictor {
            pr.set_delay(delay_s, dt_s);
        }
    }

    /// How many control periods rule 8 flies the estimate forward (0: none).
    pub fn estimate_lag_steps(&self) -> usize {
        self.predictor.as_ref().map_or(0, DelayPredictor::lag_steps)
    }

    /// Rule 9's estimate of the disturbance (m/s², world; zero when off).
    pub fn disturbance_mps2(&self) -> Vec3 {
        self.predictor.as_ref().map_or(Vec3::zeros(), DelayPredictor::disturbance_mps2)
    }

    /// The avoidance's parameters.
    pub fn params(&self) -> &AvoidParams {
        self.avoid.params()
    }
}

/// The horizontal network's natural velocity bound ṽ at radial error `e_rad` (§4.2): the
/// approach speed at which μ_h([e_rad, −ṽ, 0, 0, 0, 0]) changes sign, found by scanning
/// 0–5 m/s in 1 cm/s steps and bisecting. The paper found ṽ = 1.5 m/s for its networks at
/// d_c = 0.5 m "through experiments"; this is that experiment for ours. `None` if the
/// network never decelerates in that range.
pub fn natural_velocity(cascade: &DrlCascade, e_rad: f64) -> Option<f64> {
    let mu = |v: f64| cascade.horizontal(&horizontal_state_from(e_rad, -v, 0.0, 0.0, 0.0, 0.0));
    let mut lo = 0.0;
    if mu(lo) >= 0.0 {
        return None;
    }
    for k in 1..=500 {
        let hi = f64::from(k) * 0.01;
        if mu(hi) >= 0.0 {
            let (mut a, mut b) = (lo, hi);
            for _ in 0..40 {
                let m = 0.5 * (a + b);
                if mu(m) >= 0.0 { b = m } else { a = m }
            }
            return Some(0.5 * (a + b));
        }
        lo = hi;
    }
    None
}

impl ApfDrlController {
    /// One control step without the motor mapping: the desired attitude (Eq. 14, body FLU →
    /// world ENU) and the wrench (Eq. 15) — what a companion computer sends as
    /// SET_ATTITUDE_TARGET. [`Controller::update`] is this plus the motor mapping.
    ///
    /// With rule 8 and a delay set, `late` is flown forward to now first (and the readings,
    /// placed by it, with it), and the motor command of the result is kept for the next
    /// prediction: the vehicle's own, or the stand-in for the autopilot's attitude loop when
    /// the bridge sends the attitude.
    pub fn attitude_target(
        &mut self,
        late: &RigidBodyState,
        target: &PositionTarget,
        dt: f64,
    ) -> (Matrix3<f64>, Wrench) {
        let (r_d, w, _) = self.step_inner(late, target, dt);
        (r_d, w)
    }

    /// [`Self::attitude_target`], and the motor command when rules 8 and 9 made it already.
    fn step_inner(
        &mut self,
        late: &RigidBodyState,
        target: &PositionTarget,
        dt: f64,
    ) -> (Matrix3<f64>, Wrench, Option<MotorCommand>) {
        if let Some(pr) = &mut self.predictor {
            pr.arrived(late);
        }
        let Some(pr) = self.predictor.as_ref().filter(|p| p.is_active()) else {
            let mut readings = std::mem::take(&mut self.obstacles);
            let (r_d, w) = self.target_from(late, &readings, target, dt);
            std::mem::swap(&mut self.obstacles, &mut readings);
            return (r_d, w, None);
        };
        let now = pr.predict(late);
        let shift = now.position_m - late.position_m;
        let mut readings = std::mem::take(&mut self.obstacles_now);
        readings.clear();
        readings.extend(
            self.obstacles.iter().map(|o| ProximityReading { closest_point_m: o.closest_point_m + shift, ..*o }),
        );
        let (r_d, w) = self.target_from(&now, &readings, target, dt);
        self.obstacles_now = readings;
        let cmd = self.cascade.attitude().motor_command(&w);
        if let Some(pr) = &mut self.predictor {
            pr.record(&cmd);
        }
        (r_d, w, Some(cmd))
    }

    fn target_from(
        &mut self,
        s: &RigidBodyState,
        obstacles: &[ProximityReading],
        target: &PositionTarget,
        dt: f64,
    ) -> (Matrix3<f64>, Wrench) {
        let p = s.position_m;
        let v = s.velocity_mps;
        // The planner, when on, picks the subgoal the avoidance flies to (issue #29).
        let goal = match &mut self.planner {
            Some(pl) => {
                let range = self.avoid.params().apf.sensing_range_m;
                pl.step(&p, obstacles, self.position_std_m, range, &target.position_m, dt)
            }
            None => target.position_m,
        };
        let e_d = p - goal;
        let out = self.avoid.step(&p, &v, &e_d, obstacles, dt);
        let e = &out.apf.errors;
        let (tilt_h, rate_h) = tilt_towards(s, &e.h);
        let (tilt_t, rate_t) = tilt_towards(s, &e.t);
        let s_rad = horizontal_state_from(e.e_rad, out.apf.velocity_rad, e_d.z, v.z, tilt_h, rate_h);
        let s_tan = horizontal_state_from(e.e_tan, out.apf.velocity_tan, e_d.z, v.z, tilt_t, rate_t);
        let m = self.cascade.attitude().model().params().body.mass_kg;
        let (mu_rad, mu_tan) = self.cascade.horizontal_pair(&s_rad, &s_tan);
        let f_h = (e.h * mu_rad + e.t * mu_tan) * (m * C_T);
        let mut f = Vec3::new(f_h.x, f_h.y, self.cascade.vertical_force(e_d.z, v.z));
        if let Some(pr) = &self.predictor {
            f -= pr.disturbance_mps2() * m;
        }
        self.last = Some(out);
        self.cascade.wrench_for_force(s, &f, target.yaw_rad)
    }

    /// The DRL cascade underneath (its attitude half maps wrenches to motors).
    pub fn cascade(&self) -> &DrlCascade {
        &self.cascade
    }
}

impl Controller for ApfDrlController {
    /// Eq. (25) states through the horizontal network, Eq. (20) forces, then Eq. (14)–(15).
    fn update(&mut self, s: &RigidBodyState, target: &PositionTarget, dt: f64) -> MotorCommand {
        match self.step_inner(s, target, dt) {
            (_, _, Some(cmd)) => cmd,
            (_, w, None) => self.cascade.attitude().motor_command(&w),
        }
    }

    fn reset(&mut self) {
        self.avoid.reset();
        if let Some(pl) = &mut self.planner {
            pl.reset();
        }
        self.obstacles.clear();
        self.last = None;
        if let Some(pr) = &mut self.predictor {
            pr.reset();
        }
    }

    fn sensing_range_m(&self) -> Option<f64> {
        Some(self.avoid.params().apf.sensing_range_m)
    }

    fn sense(&mut self, obstacles: &[ProximityReading]) {
        self.obstacles.clear();
        self.obstacles.extend_from_slice(obstacles);
    }

    fn set_position_std(&mut self, std_m: f64) {
        Self::set_position_std(self, std_m);
    }

    fn set_estimate_delay(&mut self, delay_s: f64, dt_s: f64) {
        Self::set_estimate_delay(self, delay_s, dt_s);
    }
}
