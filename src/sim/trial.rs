//! One trial: fly every vehicle of a world to its target with a controller each, and
//! score it as the paper does (§5.2): success = within 0.1 m of the target without a
//! collision within 3000 control steps of 0.02 s.

use super::{Sim, SimConfig, VehicleStatus};
use crate::control::{Controller, PositionTarget};
use crate::estimate::{Estimate, EstimateParams, Estimator};
use crate::math::{Vec3, surely_beyond};
use crate::rng::{ComponentRng, component_rng};
use crate::sensors::{ClusterParams, ScanConfig, ideal_proximity, scan, scan_obstacles};
use crate::sensors::{ProximityReading, seen_by_estimate};
use crate::sim::metrics::{SHARP_TURN_CURVATURE, curvatures, mean_abs, sharp_turns};
use crate::vehicle::{MotorCommand, Quadrotor, RigidBodyState};
use crate::wind::WindParams;
use crate::world::{Hit, World, horizontal_clearance, shape_clearance_below};

/// When a trial ends and what counts as reaching.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrialLimits {
    /// Control steps before the trial is cut off (the paper: 3000).
    pub max_steps: u64,
    /// Distance to the target that counts as reached (m; the paper: 0.1).
    pub reach_radius_m: f64,
    /// Control steps to keep flying after every vehicle has an outcome (0 = stop at
    /// once, the paper's protocol); lets `final_error_m` show where the vehicles settle.
    pub settle_steps: u64,
}

impl Default for TrialLimits {
    fn default() -> Self {
        Self { max_steps: 3000, reach_radius_m: 0.1, settle_steps: 0 }
    }
}

/// What the sensing controllers are fed.
#[derive(Debug, Clone, PartialEq)]
pub enum Sensing {
    /// The paper's model: the exact closest point of every obstacle within range.
    Ideal,
    /// A 72-sector OBSTACLE_DISTANCE-shaped scan (cm truncation, optional noise and
    /// dropout) clustered into obstacles — what the bridge gets from a real sensor.
    Scan {
        /// The scanner (its `max_distance_m` should be the controller's sensing range).
        config: ScanConfig,
        /// Sector clustering.
        cluster: ClusterParams,
        /// Seed of the scanners' noise (vehicle i draws from `(seed, "scan/vehicle/i")`).
        seed: u64,
    },
}

/// What a trial adds to the paper's ideal world (issue #28): controllers that see an estimate
/// instead of the truth, and wind. [`Realism::OFF`] (the truth in still air) is the paper's,
/// bit for bit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Realism {
    /// The estimate the controllers see.
    pub estimate: EstimateParams,
    /// Wind, if any.
    pub wind: Option<WindParams>,
}

impl Realism {
    /// The truth in still air.
    pub const OFF: Self = Self { estimate: EstimateParams::TRUTH, wind: None };

    /// True when nothing is added.
    pub fn is_off(&self) -> bool {
        self.estimate.is_truth() && self.wind.is_none()
    }

    /// The conditions a world file asks for (its `[environment]`).
    ///
    /// # Errors
    /// [`crate::error::ConfigError`] naming a bad estimate spec or wind value.
    pub fn of_environment(e: &crate::world::Environment) -> Result<Self, crate::error::ConfigError> {
        let estimate = match &e.estimate {
            Some(spec) => EstimateParams::parse(spec)?,
            None => EstimateParams::TRUTH,
        };
        let wind = e
            .wind_mps
            .map(|v| WindParams { gust_mps: e.gusts_mps, ..WindParams::new(v, e.wind_from_deg.unwrap_or(0.0)) });
        if let Some(w) = &wind {
            w.validate()?;
        }
        Ok(Self { estimate, wind })
    }

    /// As a short text: `estimate px4-sih, wind 2 m/s from 90°, gusts σ 0.39 m/s`.
    pub fn describe(&self) -> String {
        let mut s = format!("estimate {}", self.estimate.spec());
        if let Some(w) = &self.wind {
            let ((_, _), (su, _)) = w.dryden();
            s.push_str(&format!(", wind {} m/s from {}°, gusts σ {su:.2} m/s", w.speed_mps, w.from_deg));
        }
        s
    }
}

/// Everything about a trial besides the world, the vehicle and the controllers.
#[derive(Debug, Clone, PartialEq)]
pub struct TrialSetup {
    /// Control and physics rates.
    pub config: SimConfig,
    /// When it ends.
    pub limits: TrialLimits,
    /// What the sensing controllers are fed.
    pub sensing: Sensing,
    /// The estimate and the wind.
    pub realism: Realism,
    /// Seed of the estimate's noise and of the gusts: vehicle i draws from
    /// `(seed, "estimate/vehicle/i")` and `(seed, "wind/vehicle/i")`.
    pub realism_seed: u64,
}

impl TrialSetup {
    /// The paper's: ideal proximity, the truth, still air.
    pub fn new(config: SimConfig, limits: TrialLimits) -> Self {
        Self { config, limits, sensing: Sensing::Ideal, realism: Realism::OFF, realism_seed: 0 }
    }
}

/// How one vehicle's flight ended.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Outcome {
    /// Came within the reach radius of its target (3-D distance) without colliding.
    Reached {
        /// Time of the first control step within the radius (s).
        time_s: f64,
    },
    /// Collided before reaching.
    Collided {
        /// What it hit.
        hit: Hit,
        /// When (s).
        time_s: f64,
    },
    /// Neither reached nor collided within the step limit.
    TimedOut,
    /// Its state stopped being finite.
    Diverged {
        /// When (s).
        time_s: f64,
    },
}

impl Outcome {
    /// True for [`Outcome::Reached`].
    pub fn is_success(&self) -> bool {
        matches!(self, Self::Reached { .. })
    }
}

impl std::fmt::Display for Outcome {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Reached { time_s } => write!(f, "reached at {time_s:.2} s"),
            Self::Collided { hit, time_s } => write!(f, "collided with {hit} at {time_s:.2} s"),
            Self::TimedOut => write!(f, "timed out"),
            Self::Diverged { time_s } => write!(f, "diverged at {time_s:.2} s"),
        }
    }
}

/// One vehicle's result.
#[derive(Debug, Clone, PartialEq)]
pub struct VehicleResult {
    /// Name from the world file.
    pub name: String,
    /// How it ended.
    pub outcome: Outcome,
    /// Distance to the target at the end of the trial (m).
    pub final_error_m: f64,
    /// Smallest gap between its collision sphere and any cylinder or other vehicle's
    /// sphere, sampled every control step (m; negative = overlap).
    pub min_clearance_m: f64,
    /// Sharp turns (|κ| > 1000, Eq. 26) from the start until it reached (or the end).
    pub sharp_turns: usize,
    /// Mean |κ| over the same stretch (1/m).
    pub mean_abs_curvature: f64,
    /// Positions at every control step, starting with the initial one (m).
    pub path_m: Vec<Vec3>,
}

/// All vehicles' results.
#[derive(Debug, Clone, PartialEq)]
pub struct TrialResult {
    /// Per vehicle, in world order.
    pub vehicles: Vec<VehicleResult>,
    /// Control steps simulated.
    pub steps: u64,
}

impl TrialResult {
    /// True when every vehicle reached its target.
    pub fn all_reached(&self) -> bool {
        self.vehicles.iter().all(|v| v.outcome.is_success())
    }

    /// True when any vehicle collided.
    pub fn any_collision(&self) -> bool {
        self.vehicles.iter().any(|v| matches!(v.outcome, Outcome::Collided { .. }))
    }
}

fn clearance(sim: &Sim, i: usize) -> f64 {
    clearance_below(sim, i, f64::INFINITY)
}

/// `bound.min(clearance(sim, i))`, skipping the square root of every cylinder that is
/// surely farther than `bound` (issue #16: the trial's running minimum; the same value,
/// as a minimum does not depend on the order it is taken in). Boxes and prisms count by
/// their exact clearance ([`shape_clearance_below`]).
fn clearance_below(sim: &Sim, i: usize, bound: f64) -> f64 {
    let v = &sim.vehicles()[i];
    let p = v.state().position_m;
    let r = v.model().params().body.collision_radius_m;
    let mut m = bound;
    for c in &sim.world().cylinders {
        if !surely_beyond(p.x - c.x_m, p.y - c.y_m, m + c.radius_m + r) {
            m = m.min(horizontal_clearance(&p, c) - r);
        }
    }
    if sim.world().has_shapes() {
        m = shape_clearance_below(sim.world(), &p, r, m);
    }
    for (j, o) in sim.vehicles().iter().enumerate() {
        if j != i {
            m = m.min((o.state().position_m - p).norm() - r - o.model().params().body.collision_radius_m);
        }
    }
    m
}

/// Flies `world` with `controllers[i]` steering vehicle i to its target until every
/// vehicle has reached or failed, or `limits.max_steps` control steps have passed, then
/// `limits.settle_steps` more.
/// Vehicles that reached keep holding their target (and stay obstacles for the others).
/// Controllers that ask for obstacles ([`Controller::sensing_range_m`]) get the ideal
/// proximity readings (cylinders and the other vehicles) before every update.
///
/// # Panics
/// If there is not one controller per vehicle.
pub fn run_trial(
    world: &World,
    model: &Quadrotor,
    controllers: &mut [Box<dyn Controller>],
    config: SimConfig,
    limits: TrialLimits,
) -> TrialResult {
    run_trial_sensed(world, model, controllers, config, limits, &Sensing::Ideal)
}

/// [`run_trial`] with a choice of what the sensing controllers are fed.
///
/// # Panics
/// If there is not one controller per vehicle, or the scan configuration is invalid.
pub fn run_trial_sensed(
    world: &World,
    model: &Quadrotor,
    controllers: &mut [Box<dyn Controller>],
    config: SimConfig,
    limits: TrialLimits,
    sensing: &Sensing,
) -> TrialResult {
    let setup = TrialSetup { sensing: sensing.clone(), ..TrialSetup::new(config, limits) };
    run_trial_with(world, model, controllers, &setup)
}

/// [`run_trial`] with everything of [`TrialSetup`]: what the controllers sense, the estimate they
/// see and the wind. With an estimate, every controller gets its vehicle's estimated state,
/// and the obstacles it senses are measured from the true pose and placed in the world by the
/// estimated one ([`seen_by_estimate`]; the scan's clusters from the estimated position and
/// heading); collisions, reaching and every record are judged on the truth.
///
/// # Panics
/// If there is not one controller per vehicle, or the scan configuration is invalid.
pub fn run_trial_with(
    world: &World,
    model: &Quadrotor,
    controllers: &mut [Box<dyn Controller>],
    setup: &TrialSetup,
) -> TrialResult {
    let (config, limits, sensing) = (setup.config, setup.limits, &setup.sensing);
    assert_eq!(controllers.len(), world.vehicles.len(), "one controller per vehicle");
    let mut sim = Sim::new(world.clone(), model, config);
    sim.set_wind(setup.realism.wind.as_ref(), setup.realism_seed);
    let n = world.vehicles.len();
    let targets: Vec<PositionTarget> =
        world.vehicles.iter().map(|v| PositionTarget::hold(Vec3::from(v.target_m), v.target_yaw_rad)).collect();
    let mut outcome: Vec<Option<Outcome>> = vec![None; n];
    let mut paths: Vec<Vec<Vec3>> = sim.vehicles().iter().map(|v| vec![v.state().position_m]).collect();
    let mut reach_step: Vec<Option<usize>> = vec![None; n];
    let mut min_clear: Vec<f64> = (0..n).map(|i| clearance(&sim, i)).collect();
    for c in controllers.iter_mut() {
        c.reset();
    }
    let dt = config.control_dt();
    let mut commands = vec![MotorCommand::uniform_rpm(model.params().hover_rpm()); n];
    let mut scratch = Scratch::default();
    let mut scan_rngs: Vec<ComponentRng> = match sensing {
        Sensing::Ideal => Vec::new(),
        Sensing::Scan { seed, .. } => (0..n).map(|i| component_rng(*seed, &format!("scan/vehicle/{i}"))).collect(),
    };
    let est_params = setup.realism.estimate;
    let mut estimators: Vec<Estimator> = if est_params.is_truth() {
        Vec::new()
    } else {
        (0..n)
            .map(|i| Estimator::new(est_params, component_rng(setup.realism_seed, &format!("estimate/vehicle/{i}"))))
            .collect()
    };
    let mut estimates: Vec<Estimate> = sim.vehicles().iter().map(|v| Estimate::truth(v.state())).collect();
    let mut steps = 0;
    let mut settle_left = limits.settle_steps;
    loop {
        if steps >= limits.max_steps.saturating_add(limits.settle_steps) {
            break;
        }
        if steps >= limits.max_steps || outcome.iter().all(Option::is_some) {
            if settle_left == 0 {
                break;
            }
            settle_left -= 1;
        }
        for i in 0..n {
            if sim.vehicles()[i].status() == VehicleStatus::Flying {
                let truth = sim.vehicles()[i].state();
                let seen = if estimators.is_empty() { truth } else { &estimates[i].state };
                if let Some(range) = controllers[i].sensing_range_m() {
                    let estimated = (!estimators.is_empty()).then_some(seen);
                    sense(&sim, i, estimated, range, sensing, scan_rngs.get_mut(i), &mut scratch);
                    controllers[i].sense(&scratch.sensed);
                }
                commands[i] = controllers[i].update(seen, &targets[i], dt);
            }
        }
        sim.step(&commands);
        for (i, e) in estimators.iter_mut().enumerate() {
            estimates[i] = e.step(sim.vehicles()[i].state(), dt);
        }
        steps += 1;
        for i in 0..n {
            let v = &sim.vehicles()[i];
            paths[i].push(v.state().position_m);
            min_clear[i] = clearance_below(&sim, i, min_clear[i]);
            if outcome[i].is_some() || steps > limits.max_steps {
                continue;
            }
            outcome[i] = judge(v, &targets[i], limits.reach_radius_m, steps as f64 * dt);
            if outcome[i].is_some_and(|o| matches!(o, Outcome::Reached { .. })) {
                reach_step[i] = Some(paths[i].len());
            }
        }
    }
    let vehicles = (0..n)
        .map(|i| {
            let error = (sim.vehicles()[i].state().position_m - targets[i].position_m).norm();
            let path = std::mem::take(&mut paths[i]);
            let upto = reach_step[i].unwrap_or(path.len());
            vehicle_result(&world.vehicles[i].name, outcome[i], error, min_clear[i], path, upto, dt)
        })
        .collect();
    TrialResult { vehicles, steps }
}

/// Buffers reused from step to step.
#[derive(Default)]
struct Scratch {
    others: Vec<crate::sensors::Vehicle2d>,
    sensed: Vec<ProximityReading>,
}

/// What vehicle `i` senses this step, into `scratch.sensed`: the ideal closest points (seen
/// from where its estimate puts it, when it flies on one) or the 72-sector scan clustered
/// about its estimate.
fn sense(
    sim: &Sim,
    i: usize,
    estimate: Option<&RigidBodyState>,
    range: f64,
    sensing: &Sensing,
    scan_rng: Option<&mut ComponentRng>,
    scratch: &mut Scratch,
) {
    let truth = sim.vehicles()[i].state();
    let seen = estimate.unwrap_or(truth);
    sim.others_2d(i, &mut scratch.others);
    let (others, sensed) = (&scratch.others, &mut scratch.sensed);
    match (sensing, scan_rng) {
        (Sensing::Scan { config, cluster, .. }, Some(rng)) => {
            let yaw = truth.attitude.euler_angles().2;
            let s = scan(sim.world(), &truth.position_m, yaw, others, config, rng);
            scan_obstacles(&s, &seen.position_m, seen.attitude.euler_angles().2, cluster, range, sensed);
        }
        _ => {
            ideal_proximity(sim.world(), &truth.position_m, others, range, sensed);
            if estimate.is_some() {
                for r in sensed.iter_mut() {
                    *r = seen_by_estimate(r, truth, seen);
                }
            }
        }
    }
}

/// A vehicle's outcome after a step at `time_s`, if it has one: collided, diverged, or within
/// the reach radius of its target.
fn judge(v: &crate::sim::SimVehicle, target: &PositionTarget, reach_radius_m: f64, time_s: f64) -> Option<Outcome> {
    match v.status() {
        VehicleStatus::Crashed { hit, time_s } => Some(Outcome::Collided { hit, time_s }),
        VehicleStatus::Diverged { time_s } => Some(Outcome::Diverged { time_s }),
        VehicleStatus::Flying | VehicleStatus::Landed => {
            let d = (v.state().position_m - target.position_m).norm();
            (d <= reach_radius_m).then_some(Outcome::Reached { time_s })
        }
    }
}

/// One vehicle's result: its outcome (timed out if none), final error, clearance, and the
/// path's curvature up to `upto` (the step it reached its target).
fn vehicle_result(
    name: &str,
    outcome: Option<Outcome>,
    final_error_m: f64,
    min_clearance_m: f64,
    path: Vec<Vec3>,
    upto: usize,
    dt: f64,
) -> VehicleResult {
    let kappa = curvatures(&path[..upto], dt);
    VehicleResult {
        name: name.to_string(),
        outcome: outcome.unwrap_or(Outcome::TimedOut),
        final_error_m,
        min_clearance_m,
        sharp_turns: sharp_turns(&kappa, SHARP_TURN_CURVATURE),
        mean_abs_curvature: mean_abs(&kappa),
        path_m: path,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::{ApfDrlController, DrlCascade};
    use crate::estimate::EstimatePreset;
    use crate::vehicle::VehicleParams;
    use crate::world::scenario::{CrossingParams, crossing};

    fn fly(realism: Realism, seed: u64) -> TrialResult {
        let model = Quadrotor::new(VehicleParams::cf2x());
        let w = crossing(&CrossingParams::paper(0.9, 9), 3).unwrap().only_vehicle(0);
        let mut c: Vec<Box<dyn Controller>> = vec![Box::new(
            ApfDrlController::try_new(DrlCascade::shipped(model.clone()), crate::control::AvoidParams::fieldpilot())
                .unwrap(),
        )];
        let limits = TrialLimits { max_steps: 600, ..TrialLimits::default() };
        let setup = TrialSetup { realism, realism_seed: seed, ..TrialSetup::new(SimConfig::default(), limits) };
        run_trial_with(&w, &model, &mut c, &setup)
    }

    #[test]
    fn realism_off_is_the_papers_trial_and_an_estimate_is_seeded() {
        // The truth in still air: the same trial as the plain runner, bit for bit.
        let model = Quadrotor::new(VehicleParams::cf2x());
        let w = crossing(&CrossingParams::paper(0.9, 9), 3).unwrap().only_vehicle(0);
        let mut c: Vec<Box<dyn Controller>> = vec![Box::new(
            ApfDrlController::try_new(DrlCascade::shipped(model.clone()), crate::control::AvoidParams::fieldpilot())
                .unwrap(),
        )];
        let plain = run_trial(
            &w,
            &model,
            &mut c,
            SimConfig::default(),
            TrialLimits { max_steps: 600, ..TrialLimits::default() },
        );
        assert_eq!(fly(Realism::OFF, 9), plain);
        // An estimate: the same seed gives the same flight, another seed another, and the
        // flight is judged on the truth (its path is the true one, not the estimate's).
        let uwb = Realism { estimate: EstimateParams::preset(EstimatePreset::Uwb), wind: None };
        let (a, b, c) = (fly(uwb, 1), fly(uwb, 1), fly(uwb, 2));
        assert_eq!(a, b);
        assert_ne!(a.vehicles[0].path_m, c.vehicles[0].path_m);
        assert_ne!(a.vehicles[0].path_m, plain.vehicles[0].path_m);
        assert!(Realism::OFF.is_off() && !uwb.is_off());
        assert!(uwb.describe().contains("uwb"));
    }
}
