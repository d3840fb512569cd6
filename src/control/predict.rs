//! Latency compensation (issue #29, item 3): an estimate that arrives `τ` late describes where
//! the vehicle was, not where it is, and a cascade that closes its loops on it (attitude
//! included) oscillates — with the `uwb` preset's 40 ms the mixed forests lost half their
//! vehicles to collisions, with no delay none (docs/fieldpilot.md, "Rule 8"). The predictor
//! keeps the motor commands sent over the last `τ` and flies them through the vehicle's own
//! model from the late estimate: the state now, up to what the model does not know (wind,
//! the estimate's own error). This is a Smith predictor's idea, and what EKF2's output
//! predictor does with its IMU between a delayed fusion horizon and now.
//!
//! Rule 9 rides on the same flights: each period's command, flown from the previous estimate,
//! says where the model expected the next one; what it does not explain of the velocity is a
//! disturbance (the wind's drag most of all), low-passed, that the cascade's force leans
//! against ([`ObserverParams`]). Where the model is the vehicle (in-process, the truth, still
//! air) the flight is the simulator's own step and the observer sees exactly zero.
//!
//! Pure: the model, the commands and the states in, the predicted state and the disturbance
//! out.

use crate::math::Vec3;
use crate::vehicle::{MotorCommand, Quadrotor, RigidBodyState};
use std::collections::VecDeque;

/// Integration steps per control period: the simulator's own (10 RK4 steps at 50 Hz, 500 Hz),
/// so that where the model is the vehicle (in-process, the truth, still air) a prediction is
/// the simulator's step bit for bit and the observer sees exactly nothing.
pub const PREDICT_SUBSTEPS: u32 = 10;

/// Rule 9's disturbance observer: what the model cannot explain of the estimate's velocity
/// from one period to the next, low-passed — the wind's drag, a payload, a model error.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ObserverParams {
    /// The low-pass filter's time constant (s).
    pub time_constant_s: f64,
    /// The estimated acceleration is at most this (m/s², horizontal).
    pub max_mps2: f64,
}

impl Default for ObserverParams {
    fn default() -> Self {
        Self { time_constant_s: 1.0, max_mps2: 2.0 }
    }
}

/// The commands of the last `τ` and the model that flies them.
#[derive(Debug, Clone)]
pub struct DelayPredictor {
    model: Quadrotor,
    lag_steps: usize,
    predicting: bool,
    dt_s: f64,
    /// Up to lag + 1 commands (steady-state rpm), oldest first: the oldest acted between the
    /// previous estimate and the latest one, the others since.
    sent: VecDeque<[f64; 4]>,
    /// The previous estimate that arrived.
    prev: Option<RigidBodyState>,
    /// The rotors' speeds at `prev` (rpm): the predictor's own, flown by the model with the
    /// commands, since an estimate over MAVLink carries none.
    rotors: Option<[f64; 4]>,
    observer: Option<ObserverParams>,
    accel: Vec3,
}

impl DelayPredictor {
    /// A predictor with the vehicle's model; no delay until [`Self::set_delay`]; the
    /// disturbance observer on with `observer`.
    pub fn new(model: Quadrotor, observer: Option<ObserverParams>) -> Self {
        Self {
            model,
            lag_steps: 0,
            predicting: true,
            dt_s: 0.02,
            sent: VecDeque::new(),
            prev: None,
            rotors: None,
            observer,
            accel: Vec3::zeros(),
        }
    }

    /// Rule 8 on or off (on by default): off, a delay set is not flown through (the
    /// observer, if on, still runs).
    pub fn set_predicting(&mut self, on: bool) {
        self.predicting = on;
        if !on {
            self.lag_steps = 0;
            self.trim();
        }
    }

    /// The estimate's delay from now on (s), in whole control periods of `dt_s` as the
    /// estimate arrives (rounded). A delay that is not finite or not positive turns the
    /// prediction off (the observer stays on).
    pub fn set_delay(&mut self, delay_s: f64, dt_s: f64) {
        if !(dt_s.is_finite() && dt_s > 0.0) {
            return;
        }
        let lag = if self.predicting && delay_s.is_finite() && delay_s > 0.0 { (delay_s / dt_s).round() } else { 0.0 };
        // At most a second of commands: a delay longer than that is not one to fly through.
        self.lag_steps = (lag as usize).min((1.0 / dt_s).ceil() as usize);
        self.dt_s = dt_s;
        self.trim();
    }

    /// Whether it does anything: a delay to fly through, or the observer.
    pub fn is_active(&self) -> bool {
        self.lag_steps > 0 || self.observer.is_some()
    }

    /// The delay it compensates, in control periods.
    pub fn lag_steps(&self) -> usize {
        self.lag_steps
    }

    /// Rule 9: the horizontal acceleration the model does not explain (m/s², world), zero
    /// without the observer.
    pub fn disturbance_mps2(&self) -> Vec3 {
        self.accel
    }

    /// More commands kept than the delay needs (it shrank, or estimates stopped coming):
    /// the oldest leave, the rotors follow them by Eq. (4) exactly, Ω → Ω_ss + (Ω − Ω_ss)
    /// e^(−dt/T_m).
    fn trim(&mut self) {
        let tm = self.model.params().motor.time_constant_s;
        let keep = if tm > 0.0 { (-self.dt_s / tm).exp() } else { 0.0 };
        while self.sent.len() > self.lag_steps + 1 {
            if let (Some(rpm_ss), Some(r)) = (self.sent.pop_front(), self.rotors.as_mut()) {
                for (w, ss) in r.iter_mut().zip(rpm_ss) {
                    *w = ss + (*w - ss) * keep;
                }
            }
        }
    }

    fn fly(&self, from: &RigidBodyState, rotors: [f64; 4], commands: impl Iterator<Item = [f64; 4]>) -> RigidBodyState {
        // The simulator's physics step, 1 / (control rate × substeps), computed as it does.
        let h = 1.0 / ((1.0 / self.dt_s).round() * f64::from(PREDICT_SUBSTEPS));
        let mut s = RigidBodyState { rotor_rpm: rotors, ..*from };
        for rpm in commands {
            for _ in 0..PREDICT_SUBSTEPS {
                s = self.model.step(&s, &rpm, h);
            }
        }
        s
    }

    /// An estimate `late` came (call once per estimate, before [`Self::predict`]): the
    /// oldest command kept, which acted between the previous estimate and this one, is flown
    /// from the previous one, and leaves; the observer compares where it took the model with
    /// `late`. The same estimate again changes nothing.
    pub fn arrived(&mut self, late: &RigidBodyState) {
        if self.prev.as_ref() == Some(late) {
            return;
        }
        if let (Some(prev), Some(rotors)) = (self.prev, self.rotors)
            && self.sent.len() == self.lag_steps + 1
            && let Some(cmd) = self.sent.pop_front()
        {
            let expected = self.fly(&prev, rotors, std::iter::once(cmd));
            if expected.is_finite() {
                self.rotors = Some(expected.rotor_rpm);
                if let Some(o) = self.observer {
                    let mut seen = (late.velocity_mps - expected.velocity_mps) / self.dt_s;
                    seen.z = 0.0;
                    if seen.iter().all(|c| c.is_finite()) {
                        self.accel += (seen - self.accel) * (self.dt_s / o.time_constant_s.max(self.dt_s));
                        let n = self.accel.norm();
                        if n > o.max_mps2 {
                            self.accel *= o.max_mps2 / n;
                        }
                    }
                }
            }
        }
        self.prev = Some(*late);
    }

    /// The state now from the estimate `late` (τ old): the commands sent since, each held for
    /// one control period, flown through the model in still air from the rotor speeds the
    /// predictor keeps. `late` itself when there is no delay or the prediction is not
    /// finite.
    pub fn predict(&self, late: &RigidBodyState) -> RigidBodyState {
        let Some(rotors) = self.rotors.filter(|_| self.lag_steps > 0) else {
            return *late;
        };
        let s = self.fly(late, rotors, self.sent.iter().copied());
        if s.is_finite() { RigidBodyState { rotor_rpm: late.rotor_rpm, ..s } } else { *late }
    }

    /// The command just sent (it acts from now for one period).
    pub fn record(&mut self, cmd: &MotorCommand) {
        // A command the vehicle refuses (not finite) leaves the rotors where they were.
        let rpm = match cmd.steady_state_rpm(self.model.params()) {
            Ok(r) => r,
            Err(_) => match self.sent.back() {
                Some(r) => *r,
                None => return,
            },
        };
        // The first command after a reset: the rotors as the estimate has them (the
        // simulator's do), else at this command's steady state.
        if self.rotors.is_none() {
            let known = self.prev.map(|p| p.rotor_rpm).filter(|r| r.iter().all(|w| w.is_finite() && *w > 0.0));
            self.rotors = Some(known.unwrap_or(rpm));
        }
        self.sent.push_back(rpm);
        self.trim();
    }

    /// Forgets the commands and the observer's estimate (a new flight).
    pub fn reset(&mut self) {
        self.sent.clear();
        self.prev = None;
        self.rotors = None;
        self.accel = Vec3::zeros();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::vehicle::{AeroParams, AirLoad, VehicleParams};

    const DT: f64 = 0.02;

    /// Steady-state rpm of control step `k`: about hover, each rotor its own wave, so the
    /// vehicle tilts, turns and climbs.
    fn rpm_at(k: usize, hover: f64) -> [f64; 4] {
        let t = k as f64 * DT;
        std::array::from_fn(|i| hover * (1.0 + 0.04 * (3.0 * t + i as f64 * 1.3).sin()))
    }

    /// The simulator's way: each command for a control period in 10 RK4 substeps, in `air`.
    fn truth_run(model: &Quadrotor, steps: usize, air: Option<&AirLoad>) -> Vec<RigidBodyState> {
        let hover = model.params().hover_rpm();
        let mut s = RigidBodyState::at_rest(Vec3::new(0.0, 0.0, 1.0), 0.3, hover);
        let mut out = vec![s];
        for k in 0..steps {
            let rpm = rpm_at(k, hover);
            for _ in 0..10 {
                s = match air {
                    Some(a) => model.step_in_air(&s, &rpm, DT / 10.0, a),
                    None => model.step(&s, &rpm, DT / 10.0),
                };
            }
            out.push(s);
        }
        out
    }

    fn rpm_cmd(k: usize, model: &Quadrotor) -> MotorCommand {
        MotorCommand::Rpm(rpm_at(k, model.params().hover_rpm()))
    }

    #[test]
    fn without_a_delay_the_state_is_the_estimate_itself() {
        let model = Quadrotor::new(VehicleParams::cf2x());
        let mut p = DelayPredictor::new(model.clone(), None);
        let states = truth_run(&model, 10, None);
        for (k, s) in states.iter().enumerate().take(10) {
            p.set_delay(0.0, DT);
            p.arrived(s);
            assert_eq!(p.predict(s), *s);
            p.record(&rpm_cmd(k, &model));
        }
        // A delay that is not a number, or rule 8 off, predicts nothing either.
        p.set_delay(f64::NAN, DT);
        assert_eq!(p.lag_steps(), 0);
        p.set_predicting(false);
        p.set_delay(0.04, DT);
        assert_eq!(p.lag_steps(), 0);
        assert!(!p.is_active());
    }

    #[test]
    fn a_late_estimate_is_flown_to_where_the_vehicle_is_now() {
        // The estimate arrives 2 periods (40 ms, the `uwb` preset's) late; the commands of
        // those periods flown through the model land on the true state now, rotors from the
        // predictor's own motor model (an estimate over MAVLink has no rpm: zeros here).
        let model = Quadrotor::new(VehicleParams::cf2x());
        let states = truth_run(&model, 200, None);
        let mut p = DelayPredictor::new(model.clone(), None);
        p.set_delay(0.04, DT);
        assert_eq!(p.lag_steps(), 2);
        let (mut worst_p, mut worst_v, mut worst_late) = (0.0_f64, 0.0_f64, 0.0_f64);
        for k in 0..200 {
            // Update k sees the state after step k − 1 − lag and answers with command k; the
            // rotors, taken at the first command's steady state, settle within 0.4 s.
            if k >= 2 {
                p.arrived(&RigidBodyState { rotor_rpm: [0.0; 4], ..states[k - 2] });
            }
            if k >= 20 {
                let late = RigidBodyState { rotor_rpm: [0.0; 4], ..states[k - 2] };
                let now = p.predict(&late);
                let truth = &states[k];
                worst_p = worst_p.max((now.position_m - truth.position_m).norm());
                worst_v = worst_v.max((now.velocity_mps - truth.velocity_mps).norm());
                worst_late = worst_late.max((late.position_m - truth.position_m).norm());
                assert!(now.attitude.angle_to(&truth.attitude) < 1e-6, "step {k}");
            }
            p.record(&rpm_cmd(k, &model));
        }
        assert!(worst_p < 1e-6, "position off by {worst_p} m");
        assert!(worst_v < 1e-5, "velocity off by {worst_v} m/s");
        assert!(worst_late > 0.01, "the late estimate itself is {worst_late} m behind");
    }

    #[test]
    fn the_observer_finds_the_winds_drag_and_nothing_in_still_air() {
        // Level flight (every rotor at hover) in a 2 m/s wind through the Crazyflie's rotor
        // drag: the observer's estimate is the drag the air added over each period, low-passed
        // as it says.
        let model = Quadrotor::new(VehicleParams::cf2x());
        let hover = model.params().hover_rpm();
        let air = AirLoad { air_world_mps: Vec3::new(0.0, -2.0, 0.0), rotor_drag: AeroParams::FORSTER_ROTOR_DRAG };
        for windy in [false, true] {
            let step = |s: &RigidBodyState, a: Option<&AirLoad>| {
                let mut s = *s;
                for _ in 0..10 {
                    s = match a {
                        Some(a) => model.step_in_air(&s, &[hover; 4], DT / 10.0, a),
                        None => model.step(&s, &[hover; 4], DT / 10.0),
                    };
                }
                s
            };
            let mut p = DelayPredictor::new(model.clone(), Some(ObserverParams::default()));
            p.set_delay(0.0, DT);
            let mut s = RigidBodyState::at_rest(Vec3::new(0.0, 0.0, 1.0), 0.0, hover);
            let mut filtered = Vec3::zeros();
            for k in 0..150 {
                p.arrived(&s);
                p.record(&MotorCommand::uniform_rpm(hover));
                let next = step(&s, windy.then_some(&air));
                if k >= 1 {
                    let mut drag = (next.velocity_mps - step(&s, None).velocity_mps) / DT;
                    drag.z = 0.0;
                    filtered += (drag - filtered) * (DT / ObserverParams::default().time_constant_s);
                }
                s = next;
            }
            p.arrived(&s);
            let seen = p.disturbance_mps2();
            if windy {
                assert!(filtered.norm() > 0.05 && filtered.y < 0.0, "the drag is {filtered}");
                assert!((seen - filtered).norm() < 0.02 * filtered.norm(), "seen {seen}, drag {filtered}");
            } else {
                assert!(seen.norm() < 1e-6, "still air, yet {seen}");
            }
            p.reset();
            assert_eq!(p.disturbance_mps2(), Vec3::zeros());
        }
    }

    #[test]
    fn a_refused_command_leaves_the_rotors_as_they_were() {
        let model = Quadrotor::new(VehicleParams::cf2x());
        let mut p = DelayPredictor::new(model.clone(), None);
        p.set_delay(0.04, DT);
        let s = RigidBodyState::at_rest(Vec3::new(0.0, 0.0, 1.0), 0.0, 0.0);
        p.record(&MotorCommand::Rpm([f64::NAN; 4]));
        assert_eq!(p.predict(&s), s, "nothing recorded yet");
        let hover = model.params().hover_rpm();
        p.record(&MotorCommand::uniform_rpm(hover));
        p.record(&MotorCommand::Rpm([f64::NAN; 4]));
        let now = p.predict(&s);
        assert!(now.is_finite());
        assert!((now.position_m - s.position_m).norm() < 1e-3, "hovering: {}", now.position_m);
    }
}
