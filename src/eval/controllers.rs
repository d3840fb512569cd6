//! Controller report: step-response metrics of the DRL cascade and the SE(3) baseline
//! side by side on the same seeded targets (`fieldpilot eval controllers`).
//!
//! Every case starts from hover at rest at (0, 0, 2.5) m, yaw 0, in free space, and is
//! flown at 50 Hz control / 500 Hz physics on the vehicle model.
//!
//! Definitions (the same for both controllers):
//! - *settling time* — the first time after which the error stays within the band (0.05
//!   rad for attitude, 0.1 m for position) until the end of the run; `None` if it never
//!   settles;
//! - *overshoot* — the largest excursion past the target along the direction of the step
//!   (0 if it never passes the target);
//! - *final error* — the error at the end of the run (angle between R and R_d for attitude,
//!   distance for position).

use crate::control::{Controller, DrlCascade, HorizontalFrame, PositionTarget, Se3Controller};
use crate::math::{Vec3, quaternion_from_euler_zyx, rotation_from_euler_zyx};
use crate::rng::{component_rng, uniform};
use crate::vehicle::{MotorCommand, Quadrotor, RigidBodyState};
use std::fmt::Write as _;

/// Which controller a row is about.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Which {
    /// The paper's DRL cascade, isotropic horizontal frame (Eq. 17–20), the default.
    Drl,
    /// The DRL cascade with Eq. (10)'s per-axis horizontal states.
    DrlAxes,
    /// The SE(3) geometric baseline.
    Se3,
}

impl Which {
    fn name(self) -> &'static str {
        match self {
            Self::Drl => "DRL cascade (isotropic, Eq. 17-20)",
            Self::DrlAxes => "DRL cascade (x/y axes, Eq. 10)",
            Self::Se3 => "SE(3)",
        }
    }
}

/// One response.
#[derive(Debug, Clone, PartialEq)]
pub struct Response {
    /// Step size (rad or m) or, for 3-D flights, the distance.
    pub step: f64,
    /// Settling time (s).
    pub settling_s: Option<f64>,
    /// Overshoot (rad or m).
    pub overshoot: f64,
    /// Final error (rad or m).
    pub final_error: f64,
}

/// Aggregates of a set of responses.
#[derive(Debug, Clone, PartialEq)]
pub struct Summary {
    /// Cases.
    pub n: usize,
    /// Cases that settled.
    pub settled: usize,
    /// Cases meeting the acceptance test (settled before the deadline and overshoot below the limit).
    pub passed: usize,
    /// Median / worst settling time over settled cases (s).
    pub settling_median_s: f64,
    /// Worst settling time (s).
    pub settling_max_s: f64,
    /// Worst overshoot.
    pub overshoot_max: f64,
    /// Worst final error.
    pub final_error_max: f64,
}

fn summarise(r: &[Response], deadline_s: f64, overshoot_limit: f64) -> Summary {
    let mut t: Vec<f64> = r.iter().filter_map(|x| x.settling_s).collect();
    t.sort_by(f64::total_cmp);
    Summary {
        n: r.len(),
        settled: t.len(),
        passed: r
            .iter()
            .filter(|x| x.settling_s.is_some_and(|s| s < deadline_s) && x.overshoot < overshoot_limit)
            .count(),
        settling_median_s: t.get(t.len() / 2).copied().unwrap_or(f64::NAN),
        settling_max_s: t.last().copied().unwrap_or(f64::NAN),
        overshoot_max: r.iter().map(|x| x.overshoot).fold(0.0, f64::max),
        final_error_max: r.iter().map(|x| x.final_error).fold(0.0, f64::max),
    }
}

/// First time after which `err[k] <= band` for every later k (sample k at k·dt).
fn settling(err: &[f64], band: f64, dt: f64) -> Option<f64> {
    let last_out = err.iter().rposition(|e| *e > band);
    match last_out {
        None => Some(0.0),
        Some(k) if k + 1 < err.len() => Some((k + 1) as f64 * dt),
        Some(_) => None,
    }
}

const DT: f64 = 0.02;
const SUBSTEPS: usize = 10;

fn start() -> Vec3 {
    Vec3::new(0.0, 0.0, 2.5)
}

fn integrate(model: &Quadrotor, s: &RigidBodyState, cmd: &MotorCommand) -> RigidBodyState {
    let rpm = cmd.steady_state_rpm(model.params()).unwrap_or(s.rotor_rpm);
    (0..SUBSTEPS).fold(*s, |st, _| model.step(&st, &rpm, DT / SUBSTEPS as f64))
}

/// A position flight from hover at `start()` to `target`, `steps` control steps.
fn fly(model: &Quadrotor, ctrl: &mut dyn Controller, target: Vec3, steps: usize) -> Vec<RigidBodyState> {
    let mut s = RigidBodyState::at_rest(start(), 0.0, model.params().hover_rpm());
    let t = PositionTarget::hold(target, 0.0);
    let mut out = vec![s];
    for _ in 0..steps {
        let c = ctrl.update(&s, &t, DT);
        s = integrate(model, &s, &c);
        out.push(s);
    }
    out
}

fn position_response(traj: &[RigidBodyState], target: Vec3) -> Response {
    let p0 = traj[0].position_m;
    let d = target - p0;
    let u = if d.norm() > 0.0 { d / d.norm() } else { Vec3::z() };
    let err: Vec<f64> = traj.iter().map(|s| (s.position_m - target).norm()).collect();
    let overshoot = traj.iter().map(|s| (s.position_m - target).dot(&u)).fold(0.0, f64::max);
    Response {
        step: d.norm(),
        settling_s: settling(&err, 0.1, DT),
        overshoot,
        final_error: *err.last().unwrap_or(&f64::NAN),
    }
}

fn controller(which: Which, model: &Quadrotor, drl: &DrlCascade) -> Box<dyn Controller> {
    match which {
        Which::Drl => Box::new(drl.clone().with_frame(HorizontalFrame::Isotropic)),
        Which::DrlAxes => Box::new(drl.clone().with_frame(HorizontalFrame::Axes)),
        Which::Se3 => Box::new(Se3Controller::new(model.clone())),
    }
}

/// Pitch steps: R_d = Euler(0, θ_d, 0) with hover thrust, 2 s each.
fn pitch_steps(which: Which, model: &Quadrotor, drl: &DrlCascade, targets: &[f64]) -> Vec<Response> {
    let se3 = Se3Controller::new(model.clone());
    targets
        .iter()
        .map(|&th| {
            let mut s = RigidBodyState::at_rest(start(), 0.0, model.params().hover_rpm());
            let rd = rotation_from_euler_zyx(0.0, th, 0.0);
            let qd = quaternion_from_euler_zyx(0.0, th, 0.0);
            let mut err = vec![s.attitude.angle_to(&qd)];
            let mut overshoot: f64 = 0.0;
            for _ in 0..100 {
                let thrust = model.params().weight_n();
                let c = match which {
                    Which::Drl | Which::DrlAxes => drl.attitude().command(&s, &qd, thrust),
                    Which::Se3 => se3.motor_command(&se3.attitude_wrench(&s, &rd, thrust)),
                };
                s = integrate(model, &s, &c);
                err.push(s.attitude.angle_to(&qd));
                let (_, pitch, _) = crate::math::euler_zyx(&s.attitude);
                overshoot = overshoot.max((pitch - th) * th.signum());
            }
            let tail = &err[err.len() - 10..];
            Response {
                step: th,
                settling_s: settling(&err, 0.05, DT),
                overshoot,
                final_error: tail.iter().sum::<f64>() / tail.len() as f64,
            }
        })
        .collect()
}

/// The whole report.
#[derive(Debug, Clone)]
pub struct Report {
    /// Seed of the targets.
    pub seed: u64,
    /// (section, controller, responses, summary).
    pub sections: Vec<(String, Which, Vec<Response>, Summary)>,
}

/// Runs every section for both controllers on targets drawn from `seed`:
/// `n_steps` attitude/vertical/horizontal steps and `n_flights` 3-D flights.
pub fn run(model: &Quadrotor, drl: &DrlCascade, seed: u64, n_steps: usize, n_flights: usize) -> Report {
    let mut rng = component_rng(seed, "eval/controllers");
    let half = std::f64::consts::FRAC_PI_2;
    let pitch: Vec<f64> = (0..n_steps).map(|_| uniform(&mut rng, -half * 0.999, half * 0.999)).collect();
    let dz: Vec<f64> = (0..n_steps).map(|_| uniform(&mut rng, -5.0, 5.0)).collect();
    let dx: Vec<f64> = (0..n_steps).map(|_| uniform(&mut rng, -5.0, 5.0)).collect();
    let flights: Vec<Vec3> = (0..n_flights)
        .map(|_| {
            let r = uniform(&mut rng, 0.0, 5.0);
            let a = uniform(&mut rng, 0.0, std::f64::consts::TAU);
            start() + Vec3::new(r * a.cos(), r * a.sin(), uniform(&mut rng, -2.0, 2.0))
        })
        .collect();
    let mut sections = Vec::new();
    for which in [Which::Drl, Which::Se3] {
        let r = pitch_steps(which, model, drl, &pitch);
        let s = summarise(&r, 1.0, f64::INFINITY);
        sections.push(("pitch steps, |θ_d| < π/2, 2 s, band 0.05 rad (pass: settled < 1 s)".to_string(), which, r, s));
    }
    let pos = |which: Which, targets: &[Vec3], steps: usize| -> Vec<Response> {
        targets
            .iter()
            .map(|t| {
                let mut c = controller(which, model, drl);
                position_response(&fly(model, c.as_mut(), *t, steps), *t)
            })
            .collect()
    };
    let vt: Vec<Vec3> = dz.iter().map(|d| start() + Vec3::new(0.0, 0.0, *d)).collect();
    let ht: Vec<Vec3> = dx.iter().map(|d| start() + Vec3::new(*d, 0.0, 0.0)).collect();
    let position_sections: [(&str, &[Vec3], usize); 3] = [
        (
            "vertical steps, |Δz| ≤ 5 m (free space, no floor), 10 s, band 0.1 m (pass: settled < 10 s, overshoot < 0.3 m)",
            &vt,
            500,
        ),
        ("horizontal steps, |Δx| ≤ 5 m, 10 s, band 0.1 m (pass: settled < 10 s, overshoot < 0.3 m)", &ht, 500),
        (
            "3-D point-to-point, ≤ 5 m horizontal, ≤ 2 m vertical, 15 s (pass: within 0.1 m for good before 10 s, overshoot < 0.3 m)",
            &flights,
            750,
        ),
    ];
    for (title, targets, steps) in position_sections {
        for which in [Which::Drl, Which::DrlAxes, Which::Se3] {
            let r = pos(which, targets, steps);
            let s = summarise(&r, 10.0, 0.3);
            sections.push((title.to_string(), which, r, s));
        }
    }
    Report { seed, sections }
}

/// A 3-D flight like [`fly`], the controller seeing its state through `realism`'s estimate
/// and the vehicle flying in its wind (noise and gusts from `seed`): the true states, and the
/// rms of the estimate's position error over the flight.
fn fly_in(
    model: &Quadrotor,
    ctrl: &mut dyn Controller,
    target: Vec3,
    steps: usize,
    realism: &crate::sim::Realism,
    seed: u64,
) -> (Vec<RigidBodyState>, f64) {
    use crate::estimate::Estimator;
    use crate::vehicle::{AeroParams, AirLoad};
    let mut s = RigidBodyState::at_rest(start(), 0.0, model.params().hover_rpm());
    let mut est = (!realism.estimate.is_truth())
        .then(|| Estimator::new(realism.estimate, component_rng(seed, "estimate/vehicle/0")));
    let mut gusts = realism.wind.map(|w| crate::wind::Gusts::new(&w, DT, component_rng(seed, "wind/vehicle/0")));
    let drag = if model.params().aero.has_drag() { [0.0; 3] } else { AeroParams::FORSTER_ROTOR_DRAG };
    let t = PositionTarget::hold(target, 0.0);
    let (mut seen, mut out, mut sq) = (s, vec![s], 0.0);
    for _ in 0..steps {
        let c = ctrl.update(&seen, &t, DT);
        let rpm = c.steady_state_rpm(model.params()).unwrap_or(s.rotor_rpm);
        let air = gusts.as_mut().map(|g| AirLoad { air_world_mps: g.step(), rotor_drag: drag });
        for _ in 0..SUBSTEPS {
            s = match &air {
                Some(a) => model.step_in_air(&s, &rpm, DT / SUBSTEPS as f64, a),
                None => model.step(&s, &rpm, DT / SUBSTEPS as f64),
            };
        }
        seen = est.as_mut().map_or(s, |e| e.step(&s, DT).state);
        sq += (seen.position_m - s.position_m).norm_squared();
        out.push(s);
    }
    (out, (sq / steps.max(1) as f64).sqrt())
}

/// One row of [`RealismReport`].
#[derive(Debug, Clone, PartialEq)]
pub struct RealismRow {
    /// The conditions (estimate spec, wind).
    pub conditions: String,
    /// Which policies (`under test` or `shipped`).
    pub policies: String,
    /// The flights' summary, judged on the true state.
    pub summary: Summary,
    /// Rms of the estimate's position error over all flights (m).
    pub estimate_rms_m: f64,
}

/// The DRL cascade's 3-D point-to-point flights under each estimate preset and in wind
/// (issue #28), for the policies under test beside the shipped ones.
#[derive(Debug, Clone, PartialEq)]
pub struct RealismReport {
    /// Seed of the targets and the noise.
    pub seed: u64,
    /// Rows, two per condition when both policies are shown.
    pub rows: Vec<RealismRow>,
}

/// Flies `n_flights` seeded 3-D flights (as [`run`]'s) with `under_test` and, when given,
/// `shipped`, under every estimate preset in still air and under `uwb` in 2 m/s of wind.
pub fn run_realism(
    model: &Quadrotor,
    under_test: &DrlCascade,
    shipped: Option<&DrlCascade>,
    seed: u64,
    n_flights: usize,
) -> RealismReport {
    use crate::estimate::{EstimateParams, EstimatePreset};
    use crate::sim::Realism;
    let mut rng = component_rng(seed, "eval/controllers/realism");
    let flights: Vec<Vec3> = (0..n_flights)
        .map(|_| {
            let r = uniform(&mut rng, 0.0, 5.0);
            let a = uniform(&mut rng, 0.0, std::f64::consts::TAU);
            start() + Vec3::new(r * a.cos(), r * a.sin(), uniform(&mut rng, -2.0, 2.0))
        })
        .collect();
    let mut conditions: Vec<Realism> =
        EstimatePreset::ALL.iter().map(|&p| Realism { estimate: EstimateParams::preset(p), wind: None }).collect();
    conditions.push(Realism {
        estimate: EstimateParams::preset(EstimatePreset::Uwb),
        wind: Some(crate::wind::WindParams::new(2.0, 0.0)),
    });
    let mut rows = Vec::new();
    for r in &conditions {
        let sets: Vec<(&str, &DrlCascade)> =
            std::iter::once(("under test", under_test)).chain(shipped.map(|s| ("shipped", s))).collect();
        for (name, drl) in sets {
            let mut rms2 = 0.0;
            let responses: Vec<Response> = flights
                .iter()
                .enumerate()
                .map(|(k, t)| {
                    let mut c = drl.clone().with_frame(HorizontalFrame::Isotropic);
                    let (traj, rms) =
                        fly_in(model, &mut c, *t, 750, r, crate::rng::derive_seed(seed, &format!("flight/{k}")));
                    rms2 += rms * rms;
                    position_response(&traj, *t)
                })
                .collect();
            rows.push(RealismRow {
                conditions: r.describe(),
                policies: name.into(),
                summary: summarise(&responses, 10.0, 0.3),
                estimate_rms_m: (rms2 / flights.len().max(1) as f64).sqrt(),
            });
        }
    }
    RealismReport { seed, rows }
}

impl RealismReport {
    /// A Markdown table.
    pub fn to_markdown(&self) -> String {
        let mut s = String::from(
            "\n## 3-D point-to-point under each estimate preset and in wind (issue #28)\n\nThe same flights as above (≤ 5 m horizontal, ≤ 2 m vertical, 15 s), the cascade seeing its state through the estimate; judged on the true state (pass: within 0.1 m for good before 10 s, overshoot < 0.3 m). Estimate rms: the position estimate's error over the flights.\n\n| conditions | policies | cases | settled | passed | median settling (s) | worst overshoot | worst final error | estimate rms (m) |\n|---|---|---|---|---|---|---|---|---|\n",
        );
        for r in &self.rows {
            let m = &r.summary;
            let _ = writeln!(
                s,
                "| {} | {} | {} | {} | {} | {:.2} | {:.3} | {:.4} | {:.4} |",
                r.conditions,
                r.policies,
                m.n,
                m.settled,
                m.passed,
                m.settling_median_s,
                m.overshoot_max,
                m.final_error_max,
                r.estimate_rms_m
            );
        }
        s
    }
}

fn num(v: f64) -> String {
    if v.is_finite() { format!("{v}") } else { "null".into() }
}

impl Report {
    /// Markdown tables.
    pub fn to_markdown(&self) -> String {
        let mut s = format!("# Controller report (seed {})\n\n", self.seed);
        s.push_str("Command: `fieldpilot eval controllers --seed ");
        let _ =
            writeln!(s, "{}`. Free space, start at rest at (0, 0, 2.5) m; 50 Hz control, 500 Hz physics.\n", self.seed);
        let mut last = String::new();
        for (title, which, _, sm) in &self.sections {
            if *title != last {
                let _ = writeln!(s, "\n## {title}\n");
                s.push_str("| controller | cases | settled | passed | median settling (s) | worst settling (s) | worst overshoot | worst final error |\n|---|---|---|---|---|---|---|---|\n");
                last = title.clone();
            }
            let _ = writeln!(
                s,
                "| {} | {} | {} | {} | {:.2} | {:.2} | {:.3} | {:.4} |",
                which.name(),
                sm.n,
                sm.settled,
                sm.passed,
                sm.settling_median_s,
                sm.settling_max_s,
                sm.overshoot_max,
                sm.final_error_max
            );
        }
        s
    }

    /// Every case as JSON.
    pub fn to_json(&self) -> String {
        let mut s = format!("{{\n  \"seed\": {},\n  \"sections\": [\n", self.seed);
        for (k, (title, which, rs, sm)) in self.sections.iter().enumerate() {
            let _ = write!(
                s,
                "    {{\"title\": {:?}, \"controller\": {:?}, \"summary\": {{\"n\": {}, \"settled\": {}, \"passed\": {}, \"settling_median_s\": {}, \"settling_max_s\": {}, \"overshoot_max\": {}, \"final_error_max\": {}}}, \"cases\": [",
                title,
                which.name(),
                sm.n,
                sm.settled,
                sm.passed,
                num(sm.settling_median_s),
                num(sm.settling_max_s),
                num(sm.overshoot_max),
                num(sm.final_error_max)
            );
            for (j, r) in rs.iter().enumerate() {
                let _ = write!(
                    s,
                    "{}{{\"step\": {}, \"settling_s\": {}, \"overshoot\": {}, \"final_error\": {}}}",
                    if j == 0 { "" } else { ", " },
                    num(r.step),
                    r.settling_s.map_or("null".into(), num),
                    num(r.overshoot),
                    num(r.final_error)
                );
            }
            s.push_str(if k + 1 == self.sections.len() { "]}\n" } else { "]},\n" });
        }
        s.push_str("  ]\n}\n");
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn settling_time_definition() {
        assert_eq!(settling(&[1.0, 0.5, 0.01, 0.2, 0.01, 0.0], 0.1, 0.02), Some(0.08));
        assert_eq!(settling(&[0.0, 0.0], 0.1, 0.02), Some(0.0));
        assert_eq!(settling(&[0.0, 0.5], 0.1, 0.02), None);
    }
}
